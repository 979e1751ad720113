//! Differential-drive wheel speeds and the scaling of eqs. (41)–(43).

use crate::params::Platform;
use crate::types::{Unicycle, Wheels};

/// Inverse kinematics of a differential drive: ω_R = (v + ω·b/2)/ρ and
/// ω_L = (v − ω·b/2)/ρ, with wheel radius ρ and wheel base b.
pub fn from_unicycle(u: Unicycle, platform: &Platform) -> Wheels {
    let half_base = 0.5 * platform.wheel_base_m;
    Wheels {
        right_radps: (u.v_mps + u.omega_radps * half_base) / platform.wheel_radius_m,
        left_radps: (u.v_mps - u.omega_radps * half_base) / platform.wheel_radius_m,
    }
}

/// Forward kinematics: v = ρ(ω_R + ω_L)/2, ω = ρ(ω_R − ω_L)/b.
pub fn to_unicycle(w: Wheels, platform: &Platform) -> Unicycle {
    Unicycle {
        v_mps: platform.wheel_radius_m * 0.5 * (w.right_radps + w.left_radps),
        omega_radps: platform.wheel_radius_m * (w.right_radps - w.left_radps) / platform.wheel_base_m,
    }
}

/// Eqs. (42) and (43): s_i = ω_max/ω_io if ω_io = max(|ω_R|, |ω_L|) > ω_max,
/// else 1. Without saturation the factor is always 1.
pub fn scale_factor(w: Wheels, platform: &Platform) -> f32 {
    let omega_o = w.max_abs_radps();
    if platform.saturate && omega_o > platform.wheel_speed_max_radps {
        platform.wheel_speed_max_radps / omega_o
    } else {
        1.0
    }
}

/// Eq. (41): u_iws = s_i·u_iw. Both wheels get the same factor, so the ratio
/// ω_R/ω_L, and with it the path curvature ω/v, is kept.
pub fn scale(w: Wheels, s: f32) -> Wheels {
    Wheels {
        right_radps: s * w.right_radps,
        left_radps: s * w.left_radps,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The wheel speeds for v = `v_mps`, ω = `omega_radps` on `p`.
    fn wheels_for(v_mps: f32, omega_radps: f32, p: &Platform) -> Wheels {
        from_unicycle(Unicycle { v_mps, omega_radps }, p)
    }

    #[test]
    fn test_kinematics_round_trip_by_hand() {
        let p = Platform::paper(false);
        // Pure rotation at 1 rad/s: wheels ±(0.074/0.01225).
        let w = wheels_for(0.0, 1.0, &p);
        assert!((w.right_radps - 0.074 / 0.01225).abs() < 1e-4);
        assert!((w.left_radps + 0.074 / 0.01225).abs() < 1e-4);
        let u = to_unicycle(wheels_for(0.3, -0.7, &p), &p);
        assert!((u.v_mps - 0.3).abs() < 1e-6 && (u.omega_radps + 0.7).abs() < 1e-5);
    }

    #[test]
    fn test_scaling_bounds_wheels_and_keeps_ratio() {
        let p = Platform::paper(true);
        for (v, w) in [
            (5.0f32, 0.3f32),
            (-2.0, 40.0),
            (0.1, -100.0),
            (0.59, 0.0),
            (1000.0, 1000.0),
        ] {
            let raw = wheels_for(v, w, &p);
            let s = scale_factor(raw, &p);
            let out = scale(raw, s);
            assert!(out.max_abs_radps() <= 48.6 * (1.0 + 1e-6), "v={v} w={w}: {out:?}");
            assert!(s > 0.0 && s <= 1.0);
            // Same ratio, hence same curvature.
            assert!(
                (out.right_radps * raw.left_radps - out.left_radps * raw.right_radps).abs()
                    <= 1e-3 * raw.max_abs_radps()
            );
            let (u0, u1) = (to_unicycle(raw, &p), to_unicycle(out, &p));
            assert!(
                (u0.omega_radps * u1.v_mps - u1.omega_radps * u0.v_mps).abs()
                    < 1e-3 * (u0.v_mps.abs() + u0.omega_radps.abs())
            );
        }
    }

    #[test]
    fn test_no_scaling_below_limit_or_when_disabled() {
        let p = Platform::paper(true);
        let raw = wheels_for(0.1, 0.1, &p);
        assert_eq!(scale_factor(raw, &p), 1.0);
        let fast = wheels_for(5.0, 0.0, &p);
        assert_eq!(scale_factor(fast, &Platform::paper(false)), 1.0);
        // Top speed of the paper's platform: ω_max·ρ = 48.6 × 0.01225 ≈ 0.595 m/s.
        let top = to_unicycle(scale(fast, scale_factor(fast, &p)), &p);
        assert!((top.v_mps - 48.6 * 0.01225).abs() < 1e-4);
    }
}
