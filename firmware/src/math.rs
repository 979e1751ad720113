//! The few scalar functions the controller needs, in one place so the maths
//! backend can be swapped: libm by default, micromath behind the `micromath`
//! feature (faster, approximate; see issue on MCU budgets for the comparison).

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
    #[cfg(not(feature = "micromath"))]
    {
        libm::sqrtf(x)
    }
}

/// (sin x, cos x).
#[inline]
pub fn sin_cos(x: f32) -> (f32, f32) {
    libm::sincosf(x)
}

/// Wraps an angle to [−π, π].
///
/// The orientation error p_θ of eq. (5) is a difference of angles; without the
/// wrap a leader that has turned a full circle would make the robot spin back.
#[inline]
pub fn wrap_angle(rad: f32) -> f32 {
    libm::remainderf(rad, 2.0 * core::f32::consts::PI)
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::PI;

    #[test]
    fn test_wrap_angle_maps_into_range() {
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-6);
        assert!((wrap_angle(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-6);
        assert!((wrap_angle(0.3) - 0.3).abs() < 1e-7);
        assert!((wrap_angle(0.3 + 20.0 * PI) - 0.3).abs() < 1e-4);
    }
}
