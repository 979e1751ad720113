//! The few scalar functions the controller needs, in one place so the maths
//! backend can be swapped: libm by default, micromath behind the `micromath`
//! feature (faster, approximate; `firmware/mcu/README.md` compares the two).
//!
//! Two functions do not come straight from libm, because on the Cortex-M4F
//! (single-precision FPU only) libm's versions were the bulk of a control
//! step's instruction count:
//!
//! * [`sqrt`] uses the FPU's `VSQRT.F32` on a hard-float Arm target. Like
//!   libm's `sqrtf` it is the correctly rounded IEEE 754 square root, so the
//!   result is the same bit pattern on the host and on the MCU.
//! * [`sin_cos`] is a single-precision Cody–Waite reduction and polynomial
//!   (the Cephes `sinf`/`cosf` scheme). libm's `sincosf` evaluates its
//!   kernels in `f64`, which the M4F does in software: about 2 200
//!   instructions a call against about 60 here. It is pure `f32` arithmetic,
//!   so host and MCU agree bit for bit; its error is within 2 ulp of the
//!   exact value on the angles a controller sees (tested below).

/// e^x.
#[inline]
pub fn exp(x: f32) -> f32 {
    #[cfg(feature = "micromath")]
    {
        micromath::F32Ext::exp(x)
    }
    #[cfg(not(feature = "micromath"))]
    {
        libm::expf(x)
    }
}

/// e^x − 1, accurate near 0. Needed for 1 − B in eq. (4) when B is close to 1.
#[inline]
pub fn expm1(x: f32) -> f32 {
    libm::expm1f(x)
}

/// Square root.
#[inline]
pub fn sqrt(x: f32) -> f32 {
    #[cfg(feature = "micromath")]
    {
        micromath::F32Ext::sqrt(x)
    }
    #[cfg(all(not(feature = "micromath"), target_arch = "arm", target_abi = "eabihf"))]
    {
        hard_sqrt(x)
    }
    #[cfg(all(not(feature = "micromath"), not(all(target_arch = "arm", target_abi = "eabihf"))))]
    {
        libm::sqrtf(x)
    }
}

/// `VSQRT.F32`: the IEEE 754 correctly rounded square root, in one FPU
/// instruction (every hard-float Arm FPU has it).
///
/// Rust's `sreg` operands need the `vfp2` feature, which also means a
/// double-precision FPU and so is off on the M4F; the operand therefore goes
/// through a core register and `s0`, saved and restored around it.
#[cfg(all(not(feature = "micromath"), target_arch = "arm", target_abi = "eabihf"))]
#[inline]
#[allow(unsafe_code)]
fn hard_sqrt(x: f32) -> f32 {
    let bits: u32;
    // SAFETY: FPU instructions on registers only; s0 is pushed before and
    // popped after, so no register the compiler uses changes, and the only
    // memory touched is the 4 bytes pushed on and popped off our own stack.
    // A hard-float target always has the FPU enabled.
    unsafe {
        core::arch::asm!(
            "vpush {{s0}}",
            "vmov s0, {x}",
            "vsqrt.f32 s0, s0",
            "vmov {y}, s0",
            "vpop {{s0}}",
            x = in(reg) x.to_bits(),
            y = lateout(reg) bits,
            options(pure, nomem, preserves_flags),
        );
    }
    f32::from_bits(bits)
}

/// Beyond this |x| the Cody–Waite reduction of [`sin_cos`] is no longer
/// exact, and x is first wrapped into [−π, π] by `remainderf(x, 2π)`. A
/// heading or an angle error is never near it.
const SIN_COS_FAST_MAX_RAD: f32 = 4096.0;

/// π/2 split into three parts for the Cody–Waite reduction: the first two
/// have few significant bits, so k·C1 and k·C2 are exact for |k| < 2¹²
/// (|x| < [`SIN_COS_FAST_MAX_RAD`]).
const PIO2_1: f32 = 1.570_312_5;
const PIO2_2: f32 = 4.837_513e-4;
const PIO2_3: f32 = 7.549_79e-8;

/// Minimax coefficients on [−π/4, π/4] (Cephes `sinf`, `cosf`):
/// sin r ≈ r + r³(S1 + r²(S2 + r²·S3)), cos r ≈ 1 − r²/2 + r⁴(C1 + r²(C2 + r²·C3)).
const SIN_1: f32 = -1.666_665_5e-1;
const SIN_2: f32 = 8.332_161e-3;
const SIN_3: f32 = -1.951_529_6e-4;
const COS_1: f32 = 4.166_664_6e-2;
const COS_2: f32 = -1.388_731_6e-3;
const COS_3: f32 = 2.443_315_7e-5;

/// (sin x, cos x).
///
/// x = k·π/2 + r with |r| ≤ π/4 (Cody–Waite, three parts of π/2), then odd
/// and even minimax polynomials in r (Cephes' single-precision coefficients),
/// swapped and negated by the quadrant k mod 4. Non-finite x gives NaNs.
///
/// For |x| > 4096 rad, x is wrapped first with the f32 value of 2π; that
/// adds an error of about |x|·2.8·10⁻⁸ rad, less than one ulp of x itself,
/// so the result is as good as the input. (libm's exact reduction would cost
/// 10 KiB of flash for angles a robot never has.)
#[inline]
pub fn sin_cos(x: f32) -> (f32, f32) {
    let x = if libm::fabsf(x) <= SIN_COS_FAST_MAX_RAD {
        x
    } else {
        // NaN and ±∞ come out of remainderf as NaN, and stay NaN below.
        libm::remainderf(x, 2.0 * core::f32::consts::PI)
    };
    if !x.is_finite() {
        return (f32::NAN, f32::NAN);
    }
    let kf = x * core::f32::consts::FRAC_2_PI;
    // Round half away from zero; |kf| < 2¹² so the cast is exact.
    let k = (kf + if kf < 0.0 { -0.5 } else { 0.5 }) as i32;
    let kr = k as f32;
    let r = ((x - kr * PIO2_1) - kr * PIO2_2) - kr * PIO2_3;
    let r2 = r * r;
    let sin_r = r + r * r2 * (SIN_1 + r2 * (SIN_2 + r2 * SIN_3));
    let cos_r = 1.0 - 0.5 * r2 + r2 * r2 * (COS_1 + r2 * (COS_2 + r2 * COS_3));
    match k & 3 {
        0 => (sin_r, cos_r),
        1 => (cos_r, -sin_r),
        2 => (-sin_r, -cos_r),
        _ => (-cos_r, sin_r),
    }
}

/// atan2(y, x) in [−π, π]: libm's `atan2f`, pure `f32`, so host and MCU agree
/// bit for bit. Used by the VFO law (V3).
#[inline]
pub fn atan2(y: f32, x: f32) -> f32 {
    libm::atan2f(y, x)
}

/// Wraps an angle to [−π, π].
///
/// The orientation error p_θ of eq. (5) is a difference of angles; without the
/// wrap a leader that has turned a full circle would make the robot spin back.
///
/// An angle already within [−π, π] (most of them: a difference of two
/// headings a step apart) is returned as it is, which is what the IEEE
/// remainder gives for it, to the bit: its quotient by 2π rounds to 0
/// (half of the f32 2π is the f32 π exactly, and ±π rounds to the even 0).
#[inline]
pub fn wrap_angle(rad: f32) -> f32 {
    if rad.abs() <= core::f32::consts::PI {
        return rad;
    }
    libm::remainderf(rad, 2.0 * core::f32::consts::PI)
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::PI;

    #[test]
    fn test_sin_cos_is_within_two_ulp_of_exact() {
        // Every 1/4096 rad over ±8π, plus the quadrant edges, against f64.
        let one_ulp = f32::EPSILON as f64;
        let mut worst = 0.0f64;
        let edges = (-16..=16).map(|k| k as f32 * core::f32::consts::FRAC_PI_2);
        for x in (-102_944..=102_944).map(|i| i as f32 / 4096.0).chain(edges) {
            let (s, c) = sin_cos(x);
            let (es, ec) = (x as f64).sin_cos();
            // Absolute error in units of ulp(1): sin and cos are bounded by 1.
            worst = worst
                .max((s as f64 - es).abs() / one_ulp)
                .max((c as f64 - ec).abs() / one_ulp);
        }
        assert!(worst <= 2.0, "worst error {worst} ulp(1)");
        std::println!("sin_cos: worst absolute error {worst:.3} ulp(1) over ±8π");
        // Near zero the error is relative.
        for x in [1e-30f32, -1e-20, 1e-7, 3e-4, 0.01] {
            let (s, c) = sin_cos(x);
            let rel = ((s as f64 - (x as f64).sin()) / (x as f64).sin()).abs();
            assert!(rel <= one_ulp, "sin({x}): relative error {rel}");
            assert!((c as f64 - (x as f64).cos()).abs() <= one_ulp / 2.0, "cos({x})");
        }
    }

    #[test]
    fn test_sin_cos_edges() {
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
        let (s, c) = sin_cos(f32::NAN);
        assert!(s.is_nan() && c.is_nan());
        let (s, c) = sin_cos(f32::INFINITY);
        assert!(s.is_nan() && c.is_nan());
        // Beyond the fast range the error stays below one ulp of x.
        for x in [4000.0f32, 4097.0, -1e5, 1e6, 3e7] {
            let (s, c) = sin_cos(x);
            let ulp_x = (x.abs().next_up() - x.abs()) as f64;
            let tol = ulp_x.max(1e-6);
            assert!((s as f64 - (x as f64).sin()).abs() < tol, "sin({x})");
            assert!((c as f64 - (x as f64).cos()).abs() < tol, "cos({x})");
        }
    }

    #[test]
    fn test_sqrt_is_correctly_rounded() {
        for x in [0.0f32, 0.0961, 0.5, 1.44, 2.0, 9.0, 1e-30, 3e38] {
            assert_eq!(sqrt(x), (x as f64).sqrt() as f32, "{x}");
        }
    }

    #[test]
    fn test_wrap_angle_is_the_ieee_remainder_to_the_bit() {
        let remainder = |x: f32| libm::remainderf(x, 2.0 * PI);
        let mut checked = 0;
        // Every f32 within ±8 whose bits step by 4099, the values at and
        // around ±π and ±0 one by one, and some far outside.
        let around_pi = (-8..=8).map(|k| f32::from_bits((PI.to_bits() as i32 + k) as u32));
        let specials = [
            0.0,
            -0.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            1e30,
            -1e30,
            7.0,
            -7.0,
        ];
        let stepped = (0..=8.0f32.to_bits()).step_by(4099).map(f32::from_bits);
        for x in stepped.chain(around_pi).chain(specials) {
            for x in [x, -x] {
                assert_eq!(wrap_angle(x).to_bits(), remainder(x).to_bits(), "{x:e}");
                checked += 1;
            }
        }
        assert!(checked > 500_000, "{checked}");
    }

    #[test]
    fn test_wrap_angle_maps_into_range() {
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-6);
        assert!((wrap_angle(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-6);
        assert!((wrap_angle(0.3) - 0.3).abs() < 1e-7);
        assert!((wrap_angle(0.3 + 20.0 * PI) - 0.3).abs() < 1e-4);
    }
}
