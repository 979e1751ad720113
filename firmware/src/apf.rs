//! Artificial potential functions for inter-robot collision avoidance:
//! eqs. (3) and (4), and their gradient (8) in the global frame and
//! (12)–(15) in the robot frame.
//!
//! # Inside the collision radius
//!
//! Eq. (3) sets B = 0 for l < r, so a robot that a discrete step carries past
//! r would feel no repulsion at all and could pass straight through its
//! neighbour. This implementation departs from the paper there: for
//! l < r + margin (`apf_inner_margin_m`, default 0.01 m) the gradient keeps
//! the magnitude it has at l = r + margin and points directly away from the
//! neighbour. The repulsion is therefore continuous at l = r + margin, bounded,
//! and strongest exactly where a collision has happened. If the two centres
//! coincide, so that no direction exists, the robot is pushed backwards along
//! its own heading. The potential V itself (reported, not used for control)
//! follows eq. (4) and is +∞ for l ≤ r.

use crate::math;
use nalgebra::Vector2;

/// The potential of eqs. (3) and (4) for one collision radius r and avoidance
/// radius R.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Apf {
    r_m: f32,
    big_r_m: f32,
    floor_m: f32,
}

impl Apf {
    /// The APF for radii r < R; the gradient is held constant below
    /// `r + inner_margin_m`. Parameters are validated by
    /// [`crate::ControlParams::validate`].
    pub const fn new(r_m: f32, big_r_m: f32, inner_margin_m: f32) -> Self {
        Apf {
            r_m,
            big_r_m,
            floor_m: r_m + inner_margin_m,
        }
    }

    /// R, the outer edge of the avoidance region.
    pub fn avoidance_radius_m(&self) -> f32 {
        self.big_r_m
    }

    /// The exponent (l − r)/(l − R) of eq. (3), ≤ 0 on [r, R).
    fn exponent(&self, l_m: f32) -> f32 {
        (l_m - self.r_m) / (l_m - self.big_r_m)
    }

    /// Eq. (3): B(l) = exp((l − r)/(l − R)) for r ≤ l < R, else 0.
    pub fn b(&self, l_m: f32) -> f32 {
        if l_m < self.r_m || l_m >= self.big_r_m {
            return 0.0;
        }
        math::exp(self.exponent(l_m))
    }

    /// Eq. (4): V(l) = B/(1 − B), rising from 0 at R to +∞ at r. Inside the
    /// collision radius the paper's B is 0; we report +∞ instead, since that
    /// is a collision (the controller never uses V itself, only its gradient).
    pub fn potential(&self, l_m: f32) -> f32 {
        if l_m >= self.big_r_m {
            return 0.0;
        }
        if l_m <= self.r_m {
            return f32::INFINITY;
        }
        let z = self.exponent(l_m);
        // 1 − B = −expm1(z), exact to the last bit when B is close to 1.
        math::exp(z) / -math::expm1(z)
    }

    /// dV/dl, the derivative of eq. (4) composed with eq. (3):
    /// dV/dl = B·(r − R) / ((l − R)²·(1 − B)²), ≤ 0 (repulsive).
    /// Below r + margin it is held at its value there (module doc).
    pub fn dv_dl(&self, l_m: f32) -> f32 {
        if l_m >= self.big_r_m {
            return 0.0;
        }
        let l = if l_m < self.floor_m { self.floor_m } else { l_m };
        let z = self.exponent(l);
        let (b, one_minus_b) = Self::b_and_one_minus_b(z);
        let d = l - self.big_r_m;
        b * (self.r_m - self.big_r_m) / (d * d * one_minus_b * one_minus_b)
    }

    /// B = e^z of eq. (3) and 1 − B, with one exponential instead of two
    /// (this runs once per neighbour, the largest part of a control step on
    /// the MCU). For z < −ln 2, B < 1/2 and 1 − B has no cancellation; for
    /// z ≥ −ln 2, B ≥ 1/2, so B = 1 + expm1(z) loses nothing and
    /// 1 − B = −expm1(z) keeps every bit where B is close to 1. Either way
    /// both are within 1.5 ulp of exact.
    fn b_and_one_minus_b(z: f32) -> (f32, f32) {
        if z < -core::f32::consts::LN_2 {
            let b = math::exp(z);
            (b, 1.0 - b)
        } else {
            let m = math::expm1(z);
            (1.0 + m, -m)
        }
    }

    /// One term of the sums in eq. (8): [∂V_ij/∂x_i, ∂V_ij/∂y_i] in the global
    /// frame, for robot i at `own` and neighbour j at `other`. `heading_rad` is
    /// θ_i, used only when the two positions coincide (module doc).
    pub fn gradient_xy(&self, own: Vector2<f32>, other: Vector2<f32>, heading_rad: f32) -> Vector2<f32> {
        let delta = own - other;
        let l2 = delta.norm_squared();
        let big_r2 = self.big_r_m * self.big_r_m;
        if l2 >= big_r2 {
            return Vector2::zeros();
        }
        let l = math::sqrt(l2);
        // ∂l/∂x_i = (x_i − x_j)/l: the unit vector from j to i.
        let away = if l > 1e-6 {
            delta / l
        } else {
            let (s, c) = math::sin_cos(heading_rad);
            Vector2::new(-c, -s)
        };
        away * self.dv_dl(l)
    }
}

/// Eq. (13): rotates a global-frame gradient [∂V/∂x_i, ∂V/∂y_i] into the robot
/// frame, [∂V/∂e_ix, ∂V/∂e_iy] = [[−cos θ, −sin θ], [sin θ, −cos θ]]·∇V.
/// The map is linear, so it may be applied once to the sum over neighbours.
pub fn gradient_robot_frame(grad_xy: Vector2<f32>, sin_theta: f32, cos_theta: f32) -> Vector2<f32> {
    Vector2::new(
        -cos_theta * grad_xy.x - sin_theta * grad_xy.y,
        sin_theta * grad_xy.x - cos_theta * grad_xy.y,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const R_SMALL: f32 = 0.3;
    const R_BIG: f32 = 1.2;

    fn apf() -> Apf {
        Apf::new(R_SMALL, R_BIG, 0.01)
    }

    #[test]
    fn test_eq3_by_hand() {
        // l = 0.75: (0.45)/(−0.45) = −1, B = e^−1.
        assert!((apf().b(0.75) - (-1.0f32).exp()).abs() < 1e-6);
        // l = r: exponent 0, B = 1. Outside [r, R): 0.
        assert!((apf().b(0.3) - 1.0).abs() < 1e-6);
        assert_eq!(apf().b(0.29), 0.0);
        assert_eq!(apf().b(1.2), 0.0);
        assert_eq!(apf().b(5.0), 0.0);
    }

    #[test]
    fn test_eq4_by_hand() {
        let e = (-1.0f32).exp();
        assert!((apf().potential(0.75) - e / (1.0 - e)).abs() < 1e-6);
        assert_eq!(apf().potential(1.2), 0.0);
        assert_eq!(apf().potential(0.3), f32::INFINITY);
        // Monotone decreasing on (r, R).
        let mut last = f32::INFINITY;
        for i in 1..100 {
            let l = R_SMALL + (R_BIG - R_SMALL) * i as f32 / 100.0;
            let v = apf().potential(l);
            assert!(v < last && v >= 0.0, "l = {l}");
            last = v;
        }
    }

    #[test]
    fn test_dv_dl_matches_finite_difference() {
        let a = apf();
        for i in 1..60 {
            let l = 0.33 + (R_BIG - 0.34) * i as f32 / 60.0;
            let h = 1e-6f64;
            // Central difference in f64 of the same closed form.
            let v = |l: f64| {
                let z = (l - R_SMALL as f64) / (l - R_BIG as f64);
                z.exp() / (1.0 - z.exp())
            };
            let fd = (v(l as f64 + h) - v(l as f64 - h)) / (2.0 * h);
            let an = a.dv_dl(l) as f64;
            assert!((an - fd).abs() <= 1e-3 * fd.abs().max(1e-3), "l={l} an={an} fd={fd}");
        }
    }

    #[test]
    fn test_gradient_xy_matches_finite_difference_of_potential() {
        let a = apf();
        let other = Vector2::new(0.2f32, -0.1);
        for (x, y) in [(0.9f32, 0.2f32), (0.1, 0.6), (-0.5, -0.3), (0.6, -0.8)] {
            let own = Vector2::new(x, y);
            let g = a.gradient_xy(own, other, 0.0);
            let h = 1e-3f32;
            let pot = |p: Vector2<f32>| a.potential((p - other).norm()) as f64;
            let fx = (pot(own + Vector2::new(h, 0.0)) - pot(own - Vector2::new(h, 0.0))) / (2.0 * h as f64);
            let fy = (pot(own + Vector2::new(0.0, h)) - pot(own - Vector2::new(0.0, h))) / (2.0 * h as f64);
            let tol = 2e-2 * (fx.abs() + fy.abs()).max(1e-2);
            assert!(
                (g.x as f64 - fx).abs() < tol && (g.y as f64 - fy).abs() < tol,
                "{g:?} vs ({fx}, {fy})"
            );
        }
    }

    #[test]
    fn test_gradient_is_zero_outside_avoidance_region() {
        let g = apf().gradient_xy(Vector2::new(1.2, 0.0), Vector2::zeros(), 0.0);
        assert_eq!(g, Vector2::zeros());
    }

    #[test]
    fn test_inside_collision_radius_repulsion_is_bounded_and_away() {
        let a = apf();
        let floor = a.dv_dl(0.31);
        assert!(floor.is_finite() && floor < -1000.0, "large finite bound, got {floor}");
        for l in [0.309f32, 0.3, 0.2, 0.05, 1e-3] {
            assert_eq!(a.dv_dl(l), floor, "held below r + margin at l = {l}");
            // Neighbour on the +x side: repulsion (−∇V) pushes toward −x.
            let g = a.gradient_xy(Vector2::new(0.0, 0.0), Vector2::new(l, 0.0), 0.0);
            assert!(g.x > 0.0 && g.y.abs() < 1e-3 * g.x, "l = {l}: {g:?}");
        }
        // Continuity at the floor.
        assert!((a.dv_dl(0.3101) / floor - 1.0).abs() < 0.05);
    }

    #[test]
    fn test_coincident_robots_push_backwards_along_heading() {
        let g = apf().gradient_xy(
            Vector2::new(1.0, 1.0),
            Vector2::new(1.0, 1.0),
            core::f32::consts::FRAC_PI_2,
        );
        // −∇V points along −heading = −y.
        assert!(g.y > 0.0 && g.x.abs() < 1e-3 * g.y, "{g:?}");
    }

    #[test]
    fn test_eq13_rotation_by_hand() {
        // θ = 90°: robot looks along +y. A global gradient along +x becomes
        // (−cos, sin)·gx = (0, gx).
        let g = gradient_robot_frame(Vector2::new(2.0, 0.0), 1.0, 0.0);
        assert!((g.x).abs() < 1e-6 && (g.y - 2.0).abs() < 1e-6);
        let g = gradient_robot_frame(Vector2::new(0.0, 3.0), 0.0, 1.0);
        assert!((g.x).abs() < 1e-6 && (g.y + 3.0).abs() < 1e-6);
    }

    #[test]
    fn test_eq13_rotation_by_hand_at_thirty_degrees() {
        // θ = 30°: sin θ = 1/2, cos θ = √3/2; ∇V = (1, 2) in the global frame.
        // ∂V/∂e_x = −cos θ·1 − sin θ·2 = −√3/2 − 1 ≈ −1.8660254,
        // ∂V/∂e_y = sin θ·1 − cos θ·2 = 1/2 − √3 ≈ −1.2320508.
        let half_sqrt3 = 0.866_025_4f32;
        let g = gradient_robot_frame(Vector2::new(1.0, 2.0), 0.5, half_sqrt3);
        assert!((g.x + 1.866_025_4).abs() < 1e-6, "{g:?}");
        assert!((g.y + 1.232_050_8).abs() < 1e-6, "{g:?}");
    }

    #[test]
    fn test_b_and_one_minus_b_are_accurate_on_both_branches() {
        // Eqs. (3), (4): B = e^z and 1 − B, both within 2 ulp of the f64
        // values on either side of z = −ln 2 (the doc claims 1.5 ulp). Where B
        // is close to 1 (z near 0) a plain 1 − e^z would be off by up to half
        // an ulp of 1, far more than 2 ulp of 1 − B.
        for z in [
            -20.0f32, -5.0, -1.0, -0.7, -0.69, -0.5, -0.1, -1e-2, -1e-3, -1e-4, -3e-5,
        ] {
            let (b, one_minus_b) = Apf::b_and_one_minus_b(z);
            let b_exact = (z as f64).exp();
            let one_minus_b_exact = -(z as f64).exp_m1();
            let ulp2 = |x: f64| 2.0 * f32::EPSILON as f64 * x;
            assert!((b as f64 - b_exact).abs() <= ulp2(b_exact), "z = {z}: B = {b}");
            assert!(
                (one_minus_b as f64 - one_minus_b_exact).abs() <= ulp2(one_minus_b_exact),
                "z = {z}: 1 − B = {one_minus_b}"
            );
        }
    }

    #[test]
    fn test_gradient_xy_is_dv_dl_along_the_unit_vector_from_the_neighbour() {
        // Eq. (8)'s term: ∇_xy V = dV/dl·∂l/∂(x_i, y_i), with ∂l/∂(x_i, y_i) =
        // (i − j)/l, here (0.6, 0.8), across the avoidance region up to R.
        let a = apf();
        let other = Vector2::new(1.0f32, 2.0);
        let unit = Vector2::new(0.6f32, 0.8);
        for l in [0.5f32, 0.9, 1.1, 1.15] {
            let g = a.gradient_xy(other + unit * l, other, 0.0);
            let expected = unit * a.dv_dl(l);
            assert!(expected.norm() > 0.0, "l = {l}");
            assert!(
                (g - expected).norm() <= 1e-4 * expected.norm(),
                "l = {l}: {g:?} vs {expected:?}"
            );
        }
    }

    #[test]
    fn test_coincident_robots_push_backwards_at_any_heading() {
        // θ = 60°: the push −∇V is along −(cos θ, sin θ), with the magnitude
        // held below r + margin, so ∇V = −dV/dl(0)·(cos θ, sin θ).
        let a = apf();
        let theta = core::f32::consts::FRAC_PI_3;
        let p = Vector2::new(-2.0f32, 0.5);
        let g = a.gradient_xy(p, p, theta);
        let expected = Vector2::new(0.5f32, 0.866_025_4) * -a.dv_dl(0.0);
        assert!((g - expected).norm() <= 1e-5 * expected.norm(), "{g:?} vs {expected:?}");
    }
}
