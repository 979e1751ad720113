//! Tracking errors (5), (6) and the control law (16) with the minimum speed of
//! Assumption 3.

use crate::math;
use crate::types::{Point, Pose, Unicycle};
use nalgebra::Vector2;

/// The tracking errors of one robot.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Errors {
    /// Eq. (5): [p_ix, p_iy] = goal − position, global frame, metres.
    #[cfg_attr(feature = "serde", serde(with = "crate::types::vec2"))]
    pub p: Vector2<f32>,
    /// Eq. (6): [e_ix, e_iy], the same error in the robot frame, metres.
    #[cfg_attr(feature = "serde", serde(with = "crate::types::vec2"))]
    pub e: Vector2<f32>,
    /// Eqs. (5), (6): e_iθ = p_iθ = θ_l − θ_i, wrapped to [−π, π].
    pub e_theta_rad: f32,
}

impl Errors {
    /// Eqs. (5) and (6) for a robot at `pose` tracking `goal` with heading
    /// `theta_l_rad`. `sin_theta`, `cos_theta` are those of θ_i, computed once
    /// per step by the caller.
    pub fn new(pose: &Pose, goal: Point, theta_l_rad: f32, sin_theta: f32, cos_theta: f32) -> Self {
        // Eq. (5).
        let p = Vector2::new(goal.x_m - pose.x_m, goal.y_m - pose.y_m);
        // Eq. (6): rotation into the robot frame.
        let e = Vector2::new(cos_theta * p.x + sin_theta * p.y, -sin_theta * p.x + cos_theta * p.y);
        let e_theta_rad = math::wrap_angle(theta_l_rad - pose.theta_rad);
        Errors { p, e, e_theta_rad }
    }
}

/// sgn(v_l) in eq. (16).
///
/// While the reference is frozen (Assumption 2) v_l is replaced by 0, and the
/// usual sgn(0) = 0 would remove the lateral correction k2·E_y entirely: a
/// robot pushed sideways by a neighbour could then only rotate toward its
/// goal through k3·e_θ. We take sgn(0) = +1, as Assumption 3 does with S(v).
/// A prototype with sgn(0) = 0 failed to converge in 60 runs out of 60.
pub fn sgn_leader(v_l_mps: f32) -> f32 {
    if v_l_mps < 0.0 { -1.0 } else { 1.0 }
}

carried! {
    /// The two parts of eq. (16), kept apart so plots and tests can see them.
    #[derive(Clone, Copy, Debug, Default, PartialEq)]
    pub struct ControlTerms {
        /// The tracking part: v_l cos e_θ + k1 e_x and ω_l + k2 sgn(v_l) e_y + k3 e_θ.
        pub tracking: Unicycle,
        /// The repulsion part: k1 Σ∂V/∂e_x and k2 sgn(v_l) Σ∂V/∂e_y.
        pub repulsion: Unicycle,
        /// Their sum, eq. (16) itself, before Assumption 3.
        pub total: Unicycle,
    }
}

/// Gains of eq. (16).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gains {
    /// k1.
    pub k1: f32,
    /// k2.
    pub k2: f32,
    /// k3.
    pub k3: f32,
}

/// Eq. (16) with the corrections of eq. (15), E = e + Σ∇_e V:
/// v = v_l cos e_θ + k1 E_x, ω = ω_l + k2 sgn(v_l) E_y + k3 e_θ.
pub fn control(
    gains: &Gains,
    err: &Errors,
    repulsion_e: Vector2<f32>,
    v_l_mps: f32,
    omega_l_radps: f32,
) -> ControlTerms {
    let sgn = sgn_leader(v_l_mps);
    let (_, cos_e_theta) = math::sin_cos(err.e_theta_rad);
    let tracking = Unicycle {
        v_mps: v_l_mps * cos_e_theta + gains.k1 * err.e.x,
        omega_radps: omega_l_radps + gains.k2 * sgn * err.e.y + gains.k3 * err.e_theta_rad,
    };
    let repulsion = Unicycle {
        v_mps: gains.k1 * repulsion_e.x,
        omega_radps: gains.k2 * sgn * repulsion_e.y,
    };
    let total = Unicycle {
        v_mps: tracking.v_mps + repulsion.v_mps,
        omega_radps: tracking.omega_radps + repulsion.omega_radps,
    };
    ControlTerms {
        tracking,
        repulsion,
        total,
    }
}

/// Assumption 3 and eq. (17): if |v| < v_t, v becomes S(v)·v_t with
/// S(v) = −1 for v < 0 and +1 for v ≥ 0.
pub fn min_speed(v_mps: f32, v_t_mps: f32) -> f32 {
    if libm::fabsf(v_mps) < v_t_mps {
        if v_mps < 0.0 { -v_t_mps } else { v_t_mps }
    } else {
        v_mps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Section 4's gains.
    const PAPER_GAINS: Gains = Gains {
        k1: 0.5,
        k2: 0.5,
        k3: 1.0,
    };
    use core::f32::consts::{FRAC_PI_2, PI};

    #[test]
    fn test_eq5_eq6_by_hand() {
        // Robot at (1, 2) facing +y; goal at (1, 5): 3 m straight ahead.
        let pose = Pose {
            x_m: 1.0,
            y_m: 2.0,
            theta_rad: FRAC_PI_2,
        };
        let (s, c) = math::sin_cos(pose.theta_rad);
        let err = Errors::new(&pose, Point { x_m: 1.0, y_m: 5.0 }, 0.0, s, c);
        assert!((err.p - Vector2::new(0.0, 3.0)).norm() < 1e-6);
        assert!((err.e - Vector2::new(3.0, 0.0)).norm() < 1e-6);
        assert!((err.e_theta_rad + FRAC_PI_2).abs() < 1e-6);
        // Goal at (0, 2): 1 m to the robot's left, e_y = +1.
        let err = Errors::new(&pose, Point { x_m: 0.0, y_m: 2.0 }, 0.0, s, c);
        assert!((err.e - Vector2::new(0.0, 1.0)).norm() < 1e-6);
    }

    #[test]
    fn test_orientation_error_is_wrapped() {
        let pose = Pose {
            x_m: 0.0,
            y_m: 0.0,
            theta_rad: -PI + 0.1,
        };
        let (s, c) = math::sin_cos(pose.theta_rad);
        let err = Errors::new(&pose, Point::default(), PI - 0.1, s, c);
        assert!((err.e_theta_rad + 0.2).abs() < 1e-5, "{}", err.e_theta_rad);
    }

    #[test]
    fn test_eq16_by_hand() {
        let gains = PAPER_GAINS;
        let err = Errors {
            p: Vector2::zeros(),
            e: Vector2::new(2.0, -1.0),
            e_theta_rad: 0.5,
        };
        let terms = control(&gains, &err, Vector2::new(0.4, 0.2), 0.1, 0.01);
        let v_track = 0.1 * 0.5f32.cos() + 0.5 * 2.0;
        let w_track = 0.01 - 0.5 * 1.0 + 1.0 * 0.5;
        assert!((terms.tracking.v_mps - v_track).abs() < 1e-6);
        assert!((terms.tracking.omega_radps - w_track).abs() < 1e-6);
        assert!((terms.repulsion.v_mps - 0.2).abs() < 1e-6);
        assert!((terms.repulsion.omega_radps - 0.1).abs() < 1e-6);
        assert!((terms.total.v_mps - (v_track + 0.2)).abs() < 1e-6);
        assert!((terms.total.omega_radps - (w_track + 0.1)).abs() < 1e-6);
    }

    #[test]
    fn test_sgn_is_plus_one_when_leader_is_frozen() {
        assert_eq!(sgn_leader(0.0), 1.0);
        assert_eq!(sgn_leader(0.1), 1.0);
        assert_eq!(sgn_leader(-0.1), -1.0);
        // With v_l = 0 the lateral correction is still there.
        let gains = PAPER_GAINS;
        let err = Errors {
            p: Vector2::zeros(),
            e: Vector2::new(0.0, 1.0),
            e_theta_rad: 0.0,
        };
        assert!((control(&gains, &err, Vector2::zeros(), 0.0, 0.0).total.omega_radps - 0.5).abs() < 1e-6);
        // Reversing leader flips the lateral correction.
        assert!((control(&gains, &err, Vector2::zeros(), -0.1, 0.0).total.omega_radps + 0.5).abs() < 1e-6);
    }

    #[test]
    fn test_assumption3_minimum_speed() {
        assert_eq!(min_speed(0.0, 0.01), 0.01);
        assert_eq!(min_speed(0.005, 0.01), 0.01);
        assert_eq!(min_speed(-0.005, 0.01), -0.01);
        assert_eq!(min_speed(-0.02, 0.01), -0.02);
        assert_eq!(min_speed(0.3, 0.01), 0.3);
    }
}
