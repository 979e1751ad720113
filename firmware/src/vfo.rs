//! A second tracking law: vector-field orientation (VFO) on the APF-corrected
//! error, chosen with `control.law = "vfo"`.
//!
//! # Why a second law
//!
//! Eq. (16) steers through ω = ω_l + k2·sgn(v_l)·E_y + k3·e_θ. Linearised
//! about the reference, its lateral error falls with a pole at k2·v_l/k3
//! (0.05 s⁻¹ for the paper's gains at v_l = 0.1 m/s), so a 1 m sideways error
//! takes about a minute to fade; with v_l = 0 (a still formation, or any
//! frozen reference of Assumption 2) the pole is at 0 and the lateral error
//! never closes. The law below, after Michałek and Kozłowski's VFO controller
//! (IEEE TCST 18(1), 2010) and its APF variant by Michałek, Kowalczyk and
//! Kozłowski, steers the heading onto a *convergence vector field* instead, so
//! the position error falls at a rate k_p set by the designer, whatever v_l.
//!
//! # The equations (robot frame, the frame of eq. 6)
//!
//! With E = e + Σ_j ∇_e V_ij the corrected error of eq. (15), e_θ of eq. (5)
//! and the reference (v_l, ω_l), held at (·, 0, 0) while frozen (Assumption 2):
//!
//! ```text
//! (V1)  h   = k_p·E + v_l·[cos e_θ, sin e_θ]          convergence vector
//! (V2)  h_c = h·min(1, v_cap/|h|)                      speed cap, direction kept
//! (V3)  α   = atan2(h_y, h_x)                          heading error to the field
//! (V4)  ω   = ω_l + k_a·α·min(1, |h|/h_gate)
//! (V5)  v   = h_c,x                                    projection on the heading
//! ```
//!
//! then the wheels and their scaling, eqs. (41)–(43), exactly as for eq. (16).
//! In the global frame h = k_p·(p − Σ_j ∇_{x,y} V_ij) + ṗ_d, with ṗ_d the
//! goal's velocity: the formation's displacements are constant (eq. 2), so
//! the goal moves as the leader does, v_l·[cos θ_l, sin θ_l].
//!
//! Without the cap, (V5) is eq. (16)'s own v with k1 = k_p: the two laws
//! differ in ω. (V4) turns the robot toward h at the rate k_a, and ω_l feeds
//! forward the turning of h once the robot tracks. The gate stops a robot
//! that sits on a still goal (h → 0, where the direction of h is noise) from
//! spinning: below |h| = h_gate the turn fades out linearly.
//!
//! # Error dynamics
//!
//! Once α ≈ 0 and |h| < v_cap, the robot moves with ṗ = h, so away from
//! neighbours ė = ṗ_d − ṗ = −k_p·e: each position error falls as e^(−k_p·t),
//! with or without a moving reference. α obeys α̇ = θ̇_h − ω_l − k_a·α, so it
//! falls at k_a once θ̇_h ≈ ω_l; k_a > k_p keeps the heading ahead of the
//! position loop. Far from the goal |h| is capped and the robot drives at
//! v_cap along h: the straight line to the goal at the top speed, which is
//! what the physical lower bound assumes.
//!
//! # No collision (the argument of Section 3, restated)
//!
//! While two robots are within R of each other both are frozen (Assumption 2
//! is symmetric in their distance), so for each of them ṗ_d = 0 and
//! h_i = −k_p·∂L/∂p_i for L = Σ_i ½|p_i|² + Σ_{pairs} V_ij, whose pair terms
//! are eq. (4) and grow without bound as l → r. The robot moves along its
//! heading u_i with speed v_i = c_i·(h_i·u_i), c_i = min(1, v_cap/|h_i|)·s_i > 0
//! (the cap and the wheel factor s_i of eq. 42 are both positive), so
//!
//! ```text
//! dL/dt = Σ_i ∂L/∂p_i · v_i·u_i = −(1/k_p)·Σ_i c_i·(h_i·u_i)² ≤ 0,
//! ```
//!
//! whatever ω does. L cannot grow, so no V_ij can reach +∞: no pair reaches
//! r while they stay frozen. The freeze's periodic refresh (every t_u) and a
//! goal exchange move p_i by a bounded step, as in the paper. Assumption 3's
//! minimum speed is not applied: eq. (16) needs v ≠ 0 for its lateral term
//! to act, but here the heading is steered directly, and a still formation
//! must be able to stop. (With it, v = ±v_t keeps the sign of h·u, so the
//! argument would hold as well.)

use crate::math;
use crate::tracking::{ControlTerms, Errors};
use crate::types::Unicycle;
use nalgebra::Vector2;

carried! {
    /// Gains and limits of the VFO law.
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct VfoGains {
        /// k_p of (V1): the rate of the position error, 1/s.
        pub k_p: f32,
        /// k_a of (V4): the rate of the heading error, 1/s; larger than k_p.
        pub k_a: f32,
        /// v_cap of (V2): the largest speed the field asks for, m/s. The
        /// controller lowers it to the platform's top speed when the wheels
        /// saturate.
        pub speed_cap_mps: f32,
        /// h_gate of (V4): below this |h| the turn fades out, m/s.
        pub heading_gate_mps: f32,
    }
}

impl VfoGains {
    /// The defaults the `fast-*` scenarios use: errors fall at 1 s⁻¹, the
    /// heading at 5 s⁻¹, the field is capped at 1 m/s and a robot stops
    /// turning when it asks for less than 5 mm/s.
    pub const fn default_gains() -> Self {
        VfoGains {
            k_p: 1.0,
            k_a: 5.0,
            speed_cap_mps: 1.0,
            heading_gate_mps: 0.005,
        }
    }
}

/// (V1) without the cap: the convergence vector in the robot frame.
pub fn field(k_p: f32, correction_e: Vector2<f32>, e_theta_rad: f32, v_l_mps: f32) -> Vector2<f32> {
    let (s, c) = math::sin_cos(e_theta_rad);
    Vector2::new(k_p * correction_e.x + v_l_mps * c, k_p * correction_e.y + v_l_mps * s)
}

/// |h| and h/|h|, without overflow: a goal 10³⁸ m away must still give a
/// direction (|h|² is +∞ above about 1.8·10¹⁹, and |h| itself may exceed
/// f32::MAX, where it is +∞ but the direction is still exact). None for h = 0.
fn polar(h: Vector2<f32>) -> Option<(f32, Vector2<f32>)> {
    let n2 = h.norm_squared();
    if n2.is_finite() {
        let n = math::sqrt(n2);
        return if n > 0.0 { Some((n, h / n)) } else { None };
    }
    let m = libm::fmaxf(libm::fabsf(h.x), libm::fabsf(h.y));
    let s = h / m;
    let l = math::sqrt(s.norm_squared());
    Some((m * l, s / l))
}

/// (V3), (V4): the turn rate that brings the heading onto `h`.
pub fn turn_rate(gains: &VfoGains, h: Vector2<f32>, omega_l_radps: f32) -> f32 {
    let Some((norm, _)) = polar(h) else {
        // No field, no direction: only the feed-forward.
        return omega_l_radps;
    };
    let alpha = math::atan2(h.y, h.x);
    let gate = if norm < gains.heading_gate_mps {
        norm / gains.heading_gate_mps
    } else {
        1.0
    };
    omega_l_radps + gains.k_a * alpha * gate
}

/// (V2), (V5): the forward speed, the capped field projected on the heading.
pub fn speed(h: Vector2<f32>, v_cap_mps: f32) -> f32 {
    match polar(h) {
        Some((norm, unit)) if norm > v_cap_mps => unit.x * v_cap_mps,
        _ => h.x,
    }
}

/// The whole law, (V1)–(V5), for errors `err` (eqs. 5, 6), the APF part of the
/// correction `repulsion_e` (eq. 15) and the reference (v_l, ω_l).
///
/// The terms are split as for eq. (16): `tracking` is the law with the APF
/// left out, and `repulsion` is what the APF changes (ω is not a sum here, so
/// its part is a difference); `total` is the command.
pub fn control(
    gains: &VfoGains,
    v_cap_mps: f32,
    err: &Errors,
    repulsion_e: Vector2<f32>,
    v_l_mps: f32,
    omega_l_radps: f32,
) -> ControlTerms {
    let law = |correction: Vector2<f32>| {
        let h = field(gains.k_p, correction, err.e_theta_rad, v_l_mps);
        Unicycle {
            v_mps: speed(h, v_cap_mps),
            omega_radps: turn_rate(gains, h, omega_l_radps),
        }
    };
    let total = law(err.e + repulsion_e);
    let tracking = law(err.e);
    ControlTerms {
        tracking,
        repulsion: Unicycle {
            v_mps: total.v_mps - tracking.v_mps,
            omega_radps: total.omega_radps - tracking.omega_radps,
        },
        total,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f32::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    const G: VfoGains = VfoGains {
        k_p: 1.0,
        k_a: 5.0,
        speed_cap_mps: 1.0,
        heading_gate_mps: 0.005,
    };

    fn errors(ex: f32, ey: f32, e_theta: f32) -> Errors {
        Errors {
            p: Vector2::zeros(),
            e: Vector2::new(ex, ey),
            e_theta_rad: e_theta,
        }
    }

    #[test]
    fn test_field_v1_by_hand() {
        // k_p = 2, E = (0.3, −0.4), e_θ = π/2, v_l = 0.1: h = (0.6 + 0, −0.8 + 0.1).
        let h = field(2.0, Vector2::new(0.3, -0.4), FRAC_PI_2, 0.1);
        assert!((h.x - 0.6).abs() < 1e-6 && (h.y + 0.7).abs() < 1e-6, "{h:?}");
    }

    #[test]
    fn test_goal_straight_ahead_drives_straight() {
        let t = control(&G, 1.0, &errors(0.5, 0.0, 0.0), Vector2::zeros(), 0.0, 0.0);
        assert!((t.total.v_mps - 0.5).abs() < 1e-6);
        assert_eq!(t.total.omega_radps, 0.0);
    }

    #[test]
    fn test_v2_cap_keeps_direction() {
        // h = (3, 4), |h| = 5, cap 1: h_c = (0.6, 0.8); v = 0.6;
        // α = atan2(4, 3), ω = 5·α.
        let t = control(&G, 1.0, &errors(3.0, 4.0, 0.0), Vector2::zeros(), 0.0, 0.0);
        assert!((t.total.v_mps - 0.6).abs() < 1e-6);
        assert!((t.total.omega_radps - 5.0 * 4.0f32.atan2(3.0)).abs() < 1e-5);
    }

    #[test]
    fn test_v3_v4_goal_behind_turns_and_backs() {
        // Goal 1 m straight behind: α = π, v = −1 (capped at 1 m/s exactly).
        let t = control(&G, 1.0, &errors(-1.0, 1e-7, 0.0), Vector2::zeros(), 0.0, 0.0);
        assert!((t.total.v_mps + 1.0).abs() < 1e-5);
        assert!((t.total.omega_radps - 5.0 * PI).abs() < 1e-4);
        // Goal to the left at 45°: α = π/4.
        let t = control(&G, 1.0, &errors(0.1, 0.1, 0.0), Vector2::zeros(), 0.0, 0.0);
        assert!((t.total.omega_radps - 5.0 * FRAC_PI_4).abs() < 1e-5);
        assert!((t.total.v_mps - 0.1).abs() < 1e-6);
    }

    #[test]
    fn test_v4_gate_fades_turn_near_a_still_goal() {
        // |h| = 0.001 < h_gate = 0.005: turn scaled by 0.2.
        let t = control(&G, 1.0, &errors(0.0, 0.001, 0.0), Vector2::zeros(), 0.0, 0.0);
        assert!((t.total.omega_radps - 5.0 * FRAC_PI_2 * 0.2).abs() < 1e-5);
        // h = 0 exactly: only the feed-forward, no NaN.
        let t = control(&G, 1.0, &errors(0.0, 0.0, 0.0), Vector2::zeros(), 0.0, 0.03);
        assert_eq!(t.total.omega_radps, 0.03);
        assert_eq!(t.total.v_mps, 0.0);
    }

    #[test]
    fn test_tracked_reference_gives_feed_forward_only() {
        // On the goal, heading aligned: v = v_l, ω = ω_l.
        let t = control(&G, 1.0, &errors(0.0, 0.0, 0.0), Vector2::zeros(), 0.1, 0.01);
        assert!((t.total.v_mps - 0.1).abs() < 1e-7);
        assert!((t.total.omega_radps - 0.01).abs() < 1e-7);
    }

    #[test]
    fn test_repulsion_part_is_the_difference() {
        let rep = Vector2::new(-0.2, 0.3);
        let t = control(&G, 1.0, &errors(0.5, 0.1, 0.2), rep, 0.1, 0.0);
        let alone = control(&G, 1.0, &errors(0.5, 0.1, 0.2), Vector2::zeros(), 0.1, 0.0);
        assert_eq!(t.tracking, alone.total);
        assert!((t.tracking.v_mps + t.repulsion.v_mps - t.total.v_mps).abs() < 1e-6);
        assert!((t.tracking.omega_radps + t.repulsion.omega_radps - t.total.omega_radps).abs() < 1e-6);
        // The APF pushes back (E_x smaller) and left (E_y larger).
        assert!(t.repulsion.v_mps < 0.0 && t.repulsion.omega_radps > 0.0);
    }

    #[test]
    fn test_huge_field_keeps_its_direction() {
        // |h|² overflows f32; the cap and the angle must not.
        let h = Vector2::new(3e38, 3e38);
        assert!((speed(h, 1.0) - core::f32::consts::FRAC_1_SQRT_2).abs() < 1e-6);
        assert!((turn_rate(&G, h, 0.0) - 5.0 * FRAC_PI_4).abs() < 1e-5);
    }

    #[test]
    fn test_polar_of_a_field_whose_square_overflows_is_its_norm_and_direction() {
        // |h|² = 2.5·10³⁹ is +∞ in f32; |h| = 5·10¹⁹ is not.
        let (norm, unit) = polar(Vector2::new(3e19, 4e19)).unwrap();
        assert!((norm / 5e19 - 1.0).abs() < 1e-6, "{norm}");
        assert!((unit.x - 0.6).abs() < 1e-6 && (unit.y - 0.8).abs() < 1e-6, "{unit:?}");
        let (norm, unit) = polar(Vector2::new(3.0, -4.0)).unwrap();
        assert!((norm - 5.0).abs() < 1e-6 && (unit.y + 0.8).abs() < 1e-6);
        assert_eq!(polar(Vector2::zeros()), None);
    }

    #[test]
    fn test_speed_projection_has_the_sign_of_h_on_heading() {
        // The no-collision argument needs v·(h·u) ≥ 0 for every h.
        for i in 0..64 {
            let a = i as f32 * PI / 32.0;
            for norm in [0.001f32, 0.5, 3.0, 100.0] {
                let h = Vector2::new(norm * a.cos(), norm * a.sin());
                let v = speed(h, 0.6);
                assert!(v * h.x >= 0.0, "h = {h:?}, v = {v}");
                assert!(v.abs() <= 0.6 + 1e-6);
            }
        }
    }
}
