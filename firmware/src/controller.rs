//! One control step of one robot: the whole chain of Section 2.
//!
//! ```text
//! errors (5)(6) → APF (3)(4) → corrections (15) → control (16)
//!   → freeze (Assumption 2) → minimum speed (Assumption 3) → wheels (41)–(43)
//! ```
//!
//! With `Law::Vfo` the step from (15) on is (V1)–(V5) of [`crate::vfo`]
//! instead of (16) and Assumption 3; the rest of the chain is the same.
//!
//! The freeze is decided first in the code (it needs only the neighbour
//! distances) because it chooses the reference the errors are taken against.

use crate::apf::{self, Apf};
use crate::freeze::Freeze;
use crate::math;
use crate::params::{ControlParams, Law, ParamError, Platform};
use crate::tracking::{self, ControlTerms, Errors, Gains};
use crate::types::{LeaderState, Point, Reference, Sensors, Unicycle, Wheels};
use crate::vfo;
use crate::wheels;
use core::fmt;
use nalgebra::Vector2;
use protocol::Instant;

carried! {
    /// Why a step stopped the wheels.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    pub enum Fault {
        /// The robot's own pose had a NaN or infinite component.
        NonFinitePose,
        /// A sensed neighbour position had a NaN or infinite component.
        NonFiniteNeighbour,
        /// The leader reference or goal displacement was not finite.
        NonFiniteReference,
        /// The computed command was not finite (overflow); never sent to motors.
        NonFiniteOutput,
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Fault::NonFinitePose => "own pose is not finite",
            Fault::NonFiniteNeighbour => "a neighbour position is not finite",
            Fault::NonFiniteReference => "leader reference or goal displacement is not finite",
            Fault::NonFiniteOutput => "computed wheel command is not finite",
        })
    }
}

impl core::error::Error for Fault {}

/// Everything one step computed, term by term.
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Output {
    /// Set when the step stopped the wheels; every other field is then zero
    /// except `frozen`, `scale` (1) and `nearest_neighbour_m` (+∞).
    pub fault: Option<Fault>,
    /// Assumption 2: the reference is frozen (Fig. 5g).
    pub frozen: bool,
    /// The goal position tracked this step, eq. (2), frozen or live.
    pub goal: Point,
    /// Eqs. (5), (6).
    pub errors: Errors,
    /// Σ_j [∂V_ij/∂e_ix, ∂V_ij/∂e_iy], eqs. (12)–(15).
    #[cfg_attr(feature = "serde", serde(with = "crate::types::vec2"))]
    pub repulsion_e: Vector2<f32>,
    /// Eq. (15): [E_ix, E_iy] = e + Σ∇_e V.
    #[cfg_attr(feature = "serde", serde(with = "crate::types::vec2"))]
    pub correction: Vector2<f32>,
    /// Eq. (16), split into its tracking and repulsion parts.
    pub terms: ControlTerms,
    /// The unicycle command after Assumption 3.
    pub command: Unicycle,
    /// Wheel speeds for `command`, before eq. (41).
    pub wheels_unscaled: Wheels,
    /// s_i of eq. (42).
    pub scale: f32,
    /// Eq. (41): the wheel speeds sent to the motors.
    pub wheels: Wheels,
    /// The unicycle motion the scaled wheels produce.
    pub applied: Unicycle,
    /// Distance to the nearest sensed neighbour, metres (+∞ if none).
    pub nearest_neighbour_m: f32,
}

/// The per-robot controller. Its only state is the freeze of Assumption 2.
#[derive(Clone, Debug)]
pub struct Controller {
    params: ControlParams,
    platform: Platform,
    apf: Apf,
    freeze: Freeze,
}

impl Controller {
    /// A controller with validated parameters; the error names the bad one.
    pub fn new(params: ControlParams, platform: Platform) -> Result<Self, ParamError> {
        params.validate()?;
        platform.validate()?;
        Ok(Controller {
            apf: Apf::new(
                params.collision_radius_m,
                params.avoidance_radius_m,
                params.apf_inner_margin_m,
            ),
            params,
            platform,
            freeze: Freeze::Live,
        })
    }

    /// The controller parameters.
    pub fn params(&self) -> &ControlParams {
        &self.params
    }

    /// The platform constants.
    pub fn platform(&self) -> &Platform {
        &self.platform
    }

    /// True while the reference is frozen (Assumption 2).
    pub fn is_frozen(&self) -> bool {
        self.freeze.is_frozen()
    }

    /// Forgets the freeze state, as after a reboot.
    pub fn reset(&mut self) {
        self.freeze = Freeze::Live;
    }

    /// One control period. `now` must not go backwards.
    pub fn step(&mut self, now: Instant, sensors: &Sensors, reference: &Reference) -> Output {
        if let Some(fault) = Self::check_inputs(sensors, reference) {
            return self.stopped(fault);
        }
        let pose = &sensors.pose;
        let (grad_xy, nearest2) = self.repulsion_xy(sensors);
        let big_r = self.apf.avoidance_radius_m();
        // Assumption 2: frozen while inside any neighbour's avoidance region.
        let in_region = nearest2 < big_r * big_r;
        let leader = self
            .freeze
            .update(now, in_region, &reference.leader, self.params.refresh_period);
        let goal = Point {
            x_m: leader.x_m + reference.displacement.x_m,
            y_m: leader.y_m + reference.displacement.y_m,
        };
        let (sin_t, cos_t) = math::sin_cos(pose.theta_rad);
        let errors = Errors::new(pose, goal, leader.theta_rad, sin_t, cos_t);
        // Eq. (13), applied once to the sum (it is linear).
        let repulsion_e = apf::gradient_robot_frame(grad_xy, sin_t, cos_t);
        // Eq. (15).
        let correction = errors.e + repulsion_e;
        // Eq. (16) with Assumption 3, or (V1)–(V5).
        let (terms, command) = self.law(&errors, repulsion_e, &leader);
        let wheels_unscaled = wheels::from_unicycle(command, &self.platform);
        // Eqs. (42), (43), then (41).
        let scale = wheels::scale_factor(wheels_unscaled, &self.platform);
        let scaled = wheels::scale(wheels_unscaled, scale);
        // The applied motion is checked too: finite wheel speeds near f32::MAX
        // can still overflow in their sum (found by the controller fuzz target).
        let applied = wheels::to_unicycle(scaled, &self.platform);
        if !scaled.is_finite() || !scale.is_finite() || !applied.is_finite() {
            return self.stopped(Fault::NonFiniteOutput);
        }
        Output {
            fault: None,
            frozen: self.freeze.is_frozen(),
            goal,
            errors,
            repulsion_e,
            correction,
            terms,
            command,
            wheels_unscaled,
            scale,
            wheels: scaled,
            applied,
            nearest_neighbour_m: math::sqrt(nearest2),
        }
    }

    /// The tracking law the parameters choose, and the unicycle command it
    /// gives (after Assumption 3 for eq. 16).
    fn law(&self, errors: &Errors, repulsion_e: Vector2<f32>, leader: &LeaderState) -> (ControlTerms, Unicycle) {
        match self.params.law {
            Law::Paper => {
                let gains = Gains {
                    k1: self.params.k1,
                    k2: self.params.k2,
                    k3: self.params.k3,
                };
                // Eq. (16).
                let terms = tracking::control(&gains, errors, repulsion_e, leader.v_mps, leader.omega_radps);
                // Assumption 3.
                let command = Unicycle {
                    v_mps: tracking::min_speed(terms.total.v_mps, self.params.min_speed_mps),
                    ..terms.total
                };
                (terms, command)
            }
            Law::Vfo(gains) => {
                // (V2): never ask for more than the wheels can give.
                let cap = if self.platform.saturate {
                    libm::fminf(gains.speed_cap_mps, self.platform.top_speed_mps())
                } else {
                    gains.speed_cap_mps
                };
                // (V1)–(V5); no Assumption 3 (crate::vfo explains why).
                let terms = vfo::control(&gains, cap, errors, repulsion_e, leader.v_mps, leader.omega_radps);
                (terms, terms.total)
            }
        }
    }

    fn check_inputs(sensors: &Sensors, reference: &Reference) -> Option<Fault> {
        if !sensors.pose.is_finite() {
            Some(Fault::NonFinitePose)
        } else if sensors.neighbours.saw_non_finite() {
            Some(Fault::NonFiniteNeighbour)
        } else if !reference.is_finite() {
            Some(Fault::NonFiniteReference)
        } else {
            None
        }
    }

    /// Σ_j ∇_{x_i,y_i} V_ij (the sums of eq. 8) and the squared distance to
    /// the nearest neighbour.
    fn repulsion_xy(&self, sensors: &Sensors) -> (Vector2<f32>, f32) {
        let own = sensors.pose.position().vector();
        let mut sum = Vector2::zeros();
        let mut nearest2 = f32::INFINITY;
        for n in sensors.neighbours.iter() {
            let other = n.vector();
            let d2 = (own - other).norm_squared();
            if d2 < nearest2 {
                nearest2 = d2;
            }
            sum += self.apf.gradient_xy(own, other, sensors.pose.theta_rad);
        }
        (sum, nearest2)
    }

    /// Motors at zero, fault raised; the freeze state is left as it was.
    fn stopped(&self, fault: Fault) -> Output {
        Output {
            fault: Some(fault),
            frozen: self.freeze.is_frozen(),
            scale: 1.0,
            nearest_neighbour_m: f32::INFINITY,
            ..Output::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::types::Pose;

    fn ctl(saturate: bool) -> Controller {
        Controller::new(ControlParams::paper(), Platform::paper(saturate)).unwrap()
    }

    /// One step of `c` (at t = 0) from `s` towards `r` is the fault `fault`,
    /// with the wheels stopped.
    fn assert_stops_with(c: &mut Controller, s: &Sensors, r: &Reference, fault: Fault) {
        let out = c.step(Instant::ZERO, s, r);
        assert_eq!(out.fault, Some(fault));
        assert_eq!(out.wheels, Wheels::default());
    }

    fn sensors_at(x: f32, y: f32, theta: f32, neighbours: &[(f32, f32)]) -> Sensors {
        let mut s = Sensors::new(Pose {
            x_m: x,
            y_m: y,
            theta_rad: theta,
        });
        for &(nx, ny) in neighbours {
            s.neighbours.insert(s.pose.position(), Point { x_m: nx, y_m: ny });
        }
        s
    }

    #[test]
    fn test_bad_parameter_is_rejected_by_name() {
        let mut p = ControlParams::paper();
        p.k2 = f32::NAN;
        assert_eq!(Controller::new(p, Platform::paper(true)).unwrap_err().param, "k2");
        let mut plat = Platform::paper(true);
        plat.wheel_base_m = -1.0;
        assert_eq!(
            Controller::new(ControlParams::paper(), plat).unwrap_err().param,
            "wheel_base_m"
        );
    }

    #[test]
    fn test_non_finite_pose_stops_wheels() {
        let mut c = ctl(true);
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let s = sensors_at(bad, 0.0, 0.0, &[]);
            assert_stops_with(&mut c, &s, &Reference::fixed_goal(1.0, 1.0), Fault::NonFinitePose);
            let s = sensors_at(0.0, 0.0, bad, &[]);
            assert_eq!(
                c.step(Instant::ZERO, &s, &Reference::fixed_goal(1.0, 1.0)).fault,
                Some(Fault::NonFinitePose)
            );
        }
    }

    #[test]
    fn test_fault_leaves_freeze_state_unchanged() {
        let mut c = ctl(true);
        let r = Reference::fixed_goal(3.0, 0.0);
        // Freeze: a neighbour 1 m away.
        assert!(
            c.step(Instant::ZERO, &sensors_at(0.0, 0.0, 0.0, &[(1.0, 0.0)]), &r)
                .frozen
        );
        let before = c.clone();
        let bad = c.step(Instant::from_millis(10), &sensors_at(f32::NAN, 0.0, 0.0, &[]), &r);
        assert!(bad.fault.is_some() && bad.frozen);
        assert_eq!(
            format!("{before:?}"),
            format!("{c:?}"),
            "a rejected input changes nothing"
        );
        let bad = c.step(
            Instant::from_millis(20),
            &sensors_at(0.0, 0.0, 0.0, &[(f32::NAN, 1.0)]),
            &r,
        );
        assert_eq!(bad.fault, Some(Fault::NonFiniteNeighbour));
        assert_eq!(format!("{before:?}"), format!("{c:?}"));
    }

    #[test]
    fn test_non_finite_neighbour_stops_wheels() {
        let mut c = ctl(true);
        let s = sensors_at(0.0, 0.0, 0.0, &[(1.0, 0.0), (f32::NAN, 0.5)]);
        assert_stops_with(&mut c, &s, &Reference::fixed_goal(1.0, 1.0), Fault::NonFiniteNeighbour);
    }

    #[test]
    fn test_non_finite_reference_stops_wheels() {
        let mut c = ctl(true);
        let s = sensors_at(0.0, 0.0, 0.0, &[]);
        let mut r = Reference::fixed_goal(1.0, 1.0);
        r.leader.omega_radps = f32::NAN;
        assert_stops_with(&mut c, &s, &r, Fault::NonFiniteReference);
        let mut r = Reference::fixed_goal(1.0, 1.0);
        r.displacement.x_m = f32::INFINITY;
        assert_eq!(c.step(Instant::ZERO, &s, &r).fault, Some(Fault::NonFiniteReference));
    }

    #[test]
    fn test_vfo_bad_input_stops_wheels() {
        let mut c = Controller::new(ControlParams::vfo(), Platform::paper(true)).unwrap();
        let goal = Reference::fixed_goal(1.0, 1.0);
        let cases = [
            (sensors_at(f32::NAN, 0.0, 0.0, &[]), goal, Fault::NonFinitePose),
            (sensors_at(0.0, 0.0, f32::INFINITY, &[]), goal, Fault::NonFinitePose),
            (
                sensors_at(0.0, 0.0, 0.0, &[(f32::NAN, 0.5)]),
                goal,
                Fault::NonFiniteNeighbour,
            ),
            (
                sensors_at(0.0, 0.0, 0.0, &[]),
                Reference::fixed_goal(f32::NAN, 0.0),
                Fault::NonFiniteReference,
            ),
        ];
        for (s, r, fault) in cases {
            assert_stops_with(&mut c, &s, &r, fault);
        }
        // A goal 3e38 m away is no fault for this law: the field is capped,
        // so the robot drives toward it within the wheel limit.
        let out = c.step(
            Instant::ZERO,
            &sensors_at(0.0, 0.0, 0.0, &[]),
            &Reference::fixed_goal(3e38, 0.0),
        );
        assert_eq!(out.fault, None);
        assert!(out.wheels.max_abs_radps() <= 48.6 && out.applied.v_mps > 0.5, "{out:?}");
    }

    #[test]
    fn test_vfo_caps_speed_at_the_platform_top_speed() {
        // Saturated: the cap is min(1 m/s, 0.595 m/s); a goal straight ahead
        // gives both wheels exactly ω_max.
        let mut c = Controller::new(ControlParams::vfo(), Platform::paper(true)).unwrap();
        let out = c.step(
            Instant::ZERO,
            &sensors_at(0.0, 0.0, 0.0, &[]),
            &Reference::fixed_goal(5.0, 0.0),
        );
        assert!((out.command.v_mps - 0.01225 * 48.6).abs() < 1e-5, "{out:?}");
        assert!((out.wheels.right_radps - 48.6).abs() < 1e-3 && (out.wheels.left_radps - 48.6).abs() < 1e-3);
        // Unsaturated: the law's own 1 m/s.
        let mut c = Controller::new(ControlParams::vfo(), Platform::paper(false)).unwrap();
        let out = c.step(
            Instant::ZERO,
            &sensors_at(0.0, 0.0, 0.0, &[]),
            &Reference::fixed_goal(5.0, 0.0),
        );
        assert!((out.command.v_mps - 1.0).abs() < 1e-6);
    }

    #[test]
    fn test_overflowing_command_is_a_fault_not_infinity() {
        // A goal 1e38 m away overflows v = k1·e_x·(1/ρ) in the wheel conversion.
        let mut c = ctl(false);
        let s = sensors_at(0.0, 0.0, 0.0, &[]);
        assert_stops_with(&mut c, &s, &Reference::fixed_goal(3e38, 0.0), Fault::NonFiniteOutput);
    }

    #[test]
    fn test_output_terms_add_up() {
        let mut c = ctl(true);
        let s = sensors_at(0.0, 0.0, 0.3, &[(0.6, 0.2), (-0.3, -0.8), (5.0, 5.0)]);
        let r = Reference {
            leader: LeaderState {
                x_m: 1.0,
                y_m: 2.0,
                theta_rad: 0.1,
                v_mps: 0.1,
                omega_radps: 0.01,
            },
            displacement: Point { x_m: 3.0, y_m: -1.0 },
        };
        let out = c.step(Instant::ZERO, &s, &r);
        assert!(out.fault.is_none() && out.frozen);
        assert!((out.correction - (out.errors.e + out.repulsion_e)).norm() < 1e-5);
        assert!((out.terms.total.v_mps - out.terms.tracking.v_mps - out.terms.repulsion.v_mps).abs() < 1e-5);
        assert!(out.scale < 1.0, "strong repulsion saturates");
        assert!(out.wheels.max_abs_radps() <= 48.6 * (1.0 + 1e-6));
        assert!((out.wheels.right_radps - out.scale * out.wheels_unscaled.right_radps).abs() < 1e-3);
        let expected_nearest = (0.6f32 * 0.6 + 0.2 * 0.2).sqrt();
        assert!((out.nearest_neighbour_m - expected_nearest).abs() < 1e-6);
    }

    #[test]
    fn test_freeze_zeroes_leader_velocity_in_control() {
        let mut c = ctl(false);
        // Robot exactly on its goal, facing the leader heading; neighbour far.
        let leader = LeaderState {
            x_m: 0.0,
            y_m: 0.0,
            theta_rad: 0.0,
            v_mps: 0.1,
            omega_radps: 0.01,
        };
        let r = Reference {
            leader,
            displacement: Point::default(),
        };
        let out = c.step(Instant::ZERO, &sensors_at(0.0, 0.0, 0.0, &[(10.0, 0.0)]), &r);
        assert!(!out.frozen);
        assert!((out.command.v_mps - 0.1).abs() < 1e-6 && (out.command.omega_radps - 0.01).abs() < 1e-6);
        // Neighbour at 1.19 m behind: frozen, leader velocities replaced by 0,
        // only the (small) repulsion and Assumption 3 act.
        let out = c.step(
            Instant::from_millis(10),
            &sensors_at(0.0, 0.0, 0.0, &[(-1.19, 0.0)]),
            &r,
        );
        assert!(out.frozen);
        assert_eq!(out.terms.tracking.v_mps, 0.0);
        assert_eq!(out.terms.tracking.omega_radps, 0.0);
        assert!(out.command.v_mps >= 0.01, "Assumption 3 keeps a minimum speed");
    }

    #[test]
    fn test_goal_is_leader_position_plus_displacement() {
        // Eq. (2): x_id = x_l + d_ix = 1 + 3 = 4, y_id = y_l + d_iy = 2 + (−1) = 1.
        // Eq. (5) then gives p = goal − position = (4 − 0.5, 1 − 0.25).
        let mut c = ctl(true);
        let r = Reference {
            leader: LeaderState {
                x_m: 1.0,
                y_m: 2.0,
                theta_rad: 0.0,
                v_mps: 0.0,
                omega_radps: 0.0,
            },
            displacement: Point { x_m: 3.0, y_m: -1.0 },
        };
        let out = c.step(Instant::ZERO, &sensors_at(0.5, 0.25, 0.0, &[]), &r);
        assert_eq!(out.fault, None);
        assert_eq!(out.goal, Point { x_m: 4.0, y_m: 1.0 });
        assert_eq!(out.goal, r.goal_position());
        assert_eq!(out.errors.p, Vector2::new(3.5, 0.75));
    }

    #[test]
    fn test_repulsion_is_rotated_into_the_robot_frame_at_its_heading() {
        // Robot at the origin looking along +y (θ = 90°), neighbour 0.75 m
        // straight ahead. Eq. (8)'s term: ∇_xy V = dV/dl·(i − j)/l =
        // dV/dl·(0, −1) = (0, g) with g = −dV/dl > 0. Eq. (13):
        // ∂V/∂e_x = −cos θ·0 − sin θ·g = −g, ∂V/∂e_y = sin θ·0 − cos θ·g ≈ 0.
        // So the repulsion slows the robot (eq. 16: k1·(−g) < 0) and does not
        // turn it.
        let mut c = ctl(false);
        let theta = core::f32::consts::FRAC_PI_2;
        let s = sensors_at(0.0, 0.0, theta, &[(0.0, 0.75)]);
        let out = c.step(Instant::ZERO, &s, &Reference::fixed_goal(0.0, 0.0));
        let g = -c.apf.dv_dl(0.75);
        assert!(g > 0.0);
        let (sin_t, cos_t) = math::sin_cos(theta);
        let rep = out.repulsion_e;
        assert!((rep.x + sin_t * g).abs() <= 1e-6 * g, "{rep:?}");
        assert!((rep.y + cos_t * g).abs() <= 1e-6 * g, "{rep:?}");
        assert!((out.terms.repulsion.v_mps + 0.5 * g).abs() <= 1e-6 * g);
    }

    #[test]
    fn test_overflow_of_applied_speed_alone_is_a_fault() {
        // Goal 4.9e36 m straight ahead: v = k1·e_x = 2.45e36 m/s (eq. 16),
        // both wheels v/ρ = 2e38 rad/s, finite, but ρ·(ω_R + ω_L)/2 overflows
        // in the sum, while ρ·(ω_R − ω_L)/b = 0 stays finite: only the applied
        // speed is not finite.
        let command = Unicycle {
            v_mps: 0.5 * 4.9e36,
            omega_radps: 0.0,
        };
        assert_overflow_of_applied_is_a_fault((4.9e36, 0.0), command, (false, true));
    }

    #[test]
    fn test_overflow_of_applied_turn_rate_alone_is_a_fault() {
        // Goal 6.6e37 m to the left: ω = k2·e_y = 3.3e37 rad/s (eq. 16), v is
        // raised to v_t (Assumption 3); the wheels ±ω·b/(2ρ) ≈ ±2e38 rad/s are
        // finite and sum to 0, but their difference overflows: only the
        // applied turn rate is not finite.
        let command = Unicycle {
            v_mps: 0.01,
            omega_radps: 0.5 * 6.6e37,
        };
        assert_overflow_of_applied_is_a_fault((0.0, 6.6e37), command, (true, false));
    }

    /// A fixed goal at `goal` for which the law commands `command`: its
    /// wheels are finite, the motion they apply is finite in (v, ω) as
    /// `finite` says, and the step is a [`Fault::NonFiniteOutput`] with the
    /// wheels stopped.
    fn assert_overflow_of_applied_is_a_fault(goal: (f32, f32), command: Unicycle, finite: (bool, bool)) {
        let mut c = ctl(false);
        let s = sensors_at(0.0, 0.0, 0.0, &[]);
        let r = Reference::fixed_goal(goal.0, goal.1);
        let w = wheels::from_unicycle(command, c.platform());
        let applied = wheels::to_unicycle(w, c.platform());
        assert!(w.is_finite());
        assert_eq!((applied.v_mps.is_finite(), applied.omega_radps.is_finite()), finite);
        assert_stops_with(&mut c, &s, &r, Fault::NonFiniteOutput);
    }

    #[test]
    fn test_reset_forgets_the_freeze() {
        // Assumption 2: a neighbour 1 m away (< R) freezes the reference,
        // holding the leader at x_l = 0.
        let mut c = ctl(true);
        let near = sensors_at(0.0, 0.0, 0.0, &[(0.0, 1.0)]);
        let leader_at = |x_m: f32| Reference {
            leader: LeaderState {
                x_m,
                ..LeaderState::default()
            },
            displacement: Point { x_m: 2.0, y_m: 0.0 },
        };
        assert!(!c.is_frozen());
        assert!(c.step(Instant::ZERO, &near, &leader_at(0.0)).frozen);
        assert!(c.is_frozen());
        // Still frozen 10 ms later (t_u = 1 s): the held leader is used.
        assert_eq!(c.step(Instant::from_millis(10), &near, &leader_at(0.5)).goal.x_m, 2.0);
        c.reset();
        assert!(!c.is_frozen());
        // After the reset the freeze starts over from the live leader.
        let out = c.step(Instant::from_millis(20), &near, &leader_at(0.5));
        assert!(out.frozen && c.is_frozen());
        assert_eq!(out.goal.x_m, 2.5);
    }

    #[test]
    fn test_fault_is_an_error_with_its_message() {
        let e: &dyn core::error::Error = &Fault::NonFiniteOutput;
        assert_eq!(format!("{e}"), "computed wheel command is not finite");
        assert!(e.source().is_none());
    }

    #[test]
    fn test_neighbour_exactly_at_avoidance_radius_does_not_freeze() {
        // Eq. (3): B = 0 for l ≥ R, and Assumption 2's avoidance region is
        // r < l < R, so a neighbour at exactly R = 1.2 m leaves the reference
        // live; 1.19 m freezes it.
        let mut c = ctl(true);
        let r = Reference::fixed_goal(3.0, 0.0);
        let out = c.step(Instant::ZERO, &sensors_at(0.0, 0.0, 0.0, &[(1.2, 0.0)]), &r);
        assert!(!out.frozen);
        assert_eq!(out.repulsion_e, Vector2::zeros());
        let out = c.step(Instant::from_millis(10), &sensors_at(0.0, 0.0, 0.0, &[(1.19, 0.0)]), &r);
        assert!(out.frozen);
    }

    #[test]
    fn test_nearest_neighbour_distance_is_measured_from_the_robot() {
        // l_ij = ‖(x_j, y_j) − (x_i, y_i)‖ (text after eq. 3): from (2, 1) to
        // (2.5, 1) is 0.5 m, to (2, 3) is 2 m.
        let mut c = ctl(true);
        let s = sensors_at(2.0, 1.0, 0.0, &[(2.0, 3.0), (2.5, 1.0)]);
        let out = c.step(Instant::ZERO, &s, &Reference::fixed_goal(0.0, 0.0));
        assert_eq!(out.nearest_neighbour_m, 0.5);
        assert!(out.frozen);
    }

    #[test]
    fn test_fault_output_reports_no_scaling_and_no_neighbour() {
        // A stopped step: wheels and every term zero, s_i = 1 (eq. 42: nothing
        // was scaled), no neighbour distance measured (+∞).
        let mut c = ctl(true);
        let s = sensors_at(f32::NAN, 0.0, 0.0, &[(0.5, 0.0)]);
        let out = c.step(Instant::ZERO, &s, &Reference::fixed_goal(1.0, 1.0));
        let expected = Output {
            fault: Some(Fault::NonFinitePose),
            frozen: false,
            scale: 1.0,
            nearest_neighbour_m: f32::INFINITY,
            ..Output::default()
        };
        assert_eq!(out, expected);
    }
}
