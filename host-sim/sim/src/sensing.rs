//! What a real robot senses and how its wheels respond: pose and neighbour
//! noise, sensing latency, dropped samples (`[sensing]`), and the wheel
//! acceleration limit of the plant (`platform.wheel_accel_max_radps2`).
//!
//! The model, stated (every default is the ideal of the paper's simulations,
//! and with all of them at their default the run is bit for bit what it was
//! without this module):
//!
//! - **Latency** L = `latency_s`, rounded to whole control periods: what a
//!   robot senses at t_k is the world at t_{k−L}, its own pose and its
//!   neighbours' positions alike, as from one delayed motion-capture frame.
//!   Before t = L the first frame is used.
//! - **Noise**: independent zero-mean Gaussians, σ = `pose_noise_m` on the
//!   robot's own x and y, `heading_noise_rad` on its θ, and
//!   `neighbour_noise_m` on each coordinate of each neighbour it senses. A
//!   neighbour is sensed if its delayed true distance is within
//!   `swarm.sensing_range_m`.
//! - **Dropouts**: with probability `dropout` per robot per control period
//!   the sample is lost, and the robot's firmware is handed its previous
//!   sample again (what a control loop on a real robot does when a frame
//!   does not arrive).
//! - **Wheels**: the plant's wheel speed moves toward the commanded one by at
//!   most `wheel_accel_max_radps2`·dt per control period, then is held over
//!   the period; the motion integrates the wheel speed the plant has.
//!
//! The noise comes from its own seeded stream, so the other draws of a run
//! (starts, assignment, radio) do not move when sensing noise is turned on.
//! The metrics and checkers always use the true state.

use crate::plant::PlantState;
use firmware::{Point, Pose, Wheels};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::collections::VecDeque;

/// `[sensing]` and the wheel limit, validated.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, Default)]
pub struct SensingModel {
    /// σ of the own x and y, metres.
    pub pose_noise_m: f64,
    /// σ of the own heading, radians.
    pub heading_noise_rad: f64,
    /// σ of each neighbour coordinate, metres.
    pub neighbour_noise_m: f64,
    /// Sensing latency, whole control periods.
    pub latency_steps: u32,
    /// Probability that a robot's sample is lost in a control period.
    pub dropout: f64,
    /// Largest wheel acceleration, rad/s²; None: the command is reached at once.
    pub wheel_accel_max_radps2: Option<f64>,
}

impl SensingModel {
    /// True when the robots sense the world exactly, at once, always.
    pub fn senses_ideally(&self) -> bool {
        self.pose_noise_m == 0.0
            && self.heading_noise_rad == 0.0
            && self.neighbour_noise_m == 0.0
            && self.latency_steps == 0
            && self.dropout == 0.0
    }
}

/// The sensing model of one run, with its random stream and its memory.
#[derive(Clone, Debug)]
pub struct Sensing {
    model: SensingModel,
    rng: ChaCha8Rng,
    /// The last L + 1 true states, oldest first.
    history: VecDeque<Vec<PlantState>>,
    /// The wheel speeds each robot's plant has (for the acceleration limit).
    wheels: Vec<Wheels>,
}

impl Sensing {
    /// The model for a run of `robots` robots with seed `seed`.
    pub fn new(model: SensingModel, seed: u64, robots: usize) -> Self {
        Sensing {
            model,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x7365_6e73_696e_6721),
            history: VecDeque::new(),
            wheels: vec![Wheels::default(); robots],
        }
    }

    /// The model.
    pub fn model(&self) -> &SensingModel {
        &self.model
    }

    /// Records this tick's true states and returns the ones the robots
    /// sense: those of L ticks ago (or the oldest kept, early in the run).
    pub fn delayed(&mut self, plants: &[PlantState]) -> Vec<PlantState> {
        self.history.push_back(plants.to_vec());
        while self.history.len() > self.model.latency_steps as usize + 1 {
            self.history.pop_front();
        }
        self.history.front().cloned().unwrap_or_else(|| plants.to_vec())
    }

    fn gauss(&mut self, sigma: f64) -> f64 {
        if sigma == 0.0 {
            return 0.0;
        }
        let z: f64 = StandardNormal.sample(&mut self.rng);
        sigma * z
    }

    /// The robot's own pose as it senses it.
    pub fn own_pose(&mut self, p: &PlantState) -> Pose {
        let (sp, sh) = (self.model.pose_noise_m, self.model.heading_noise_rad);
        Pose {
            x_m: (p.x_m + self.gauss(sp)) as f32,
            y_m: (p.y_m + self.gauss(sp)) as f32,
            theta_rad: (p.theta_rad + self.gauss(sh)) as f32,
        }
    }

    /// A neighbour's position as a robot senses it.
    pub fn neighbour(&mut self, p: &PlantState) -> Point {
        let s = self.model.neighbour_noise_m;
        Point {
            x_m: (p.x_m + self.gauss(s)) as f32,
            y_m: (p.y_m + self.gauss(s)) as f32,
        }
    }

    /// True if this robot's sample is lost this control period.
    pub fn dropped(&mut self) -> bool {
        self.model.dropout > 0.0 && self.rng.random_bool(self.model.dropout.clamp(0.0, 1.0))
    }

    /// The wheel speeds robot `i`'s plant reaches this control period when
    /// `commanded`: at most `wheel_accel_max_radps2`·dt away from the last.
    pub fn wheels(&mut self, i: usize, commanded: &Wheels, dt_s: f64) -> Wheels {
        let (limit, wheels) = self.wheel_limit(dt_s);
        match wheels.get_mut(i) {
            Some(w) => limit.reach(w, commanded),
            None => *commanded,
        }
    }

    /// The acceleration limit over one period of `dt_s`, and every robot's
    /// plant wheel speeds: [`Sensing::wheels`] for all robots at once, each
    /// independent of the others (a large swarm's run on every core).
    pub fn wheel_limit(&mut self, dt_s: f64) -> (WheelLimit, &mut [Wheels]) {
        let step_radps = self.model.wheel_accel_max_radps2.map(|a| (a * dt_s) as f32);
        (WheelLimit { step_radps }, &mut self.wheels)
    }
}

/// How far a plant's wheel speeds may move towards their command in one
/// control period ([`Sensing::wheel_limit`]); `None`: all the way.
#[derive(Debug, Clone, Copy)]
pub struct WheelLimit {
    step_radps: Option<f32>,
}

impl WheelLimit {
    /// The speeds plant wheels at `last` reach when `commanded`, kept in `last`.
    pub fn reach(&self, last: &mut Wheels, commanded: &Wheels) -> Wheels {
        let Some(step) = self.step_radps else {
            return *commanded;
        };
        let slew = |from: f32, to: f32| from + (to - from).clamp(-step, step);
        *last = Wheels {
            right_radps: slew(last.right_radps, commanded.right_radps),
            left_radps: slew(last.left_radps, commanded.left_radps),
        };
        *last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64) -> PlantState {
        PlantState {
            x_m: x,
            y_m: 0.0,
            theta_rad: 0.0,
        }
    }

    #[test]
    fn test_latency_hands_out_the_state_of_l_ticks_ago() {
        let model = SensingModel {
            latency_steps: 2,
            ..SensingModel::default()
        };
        let mut s = Sensing::new(model, 1, 1);
        let seen: Vec<f64> = (0..5).map(|k| s.delayed(&[at(k as f64)])[0].x_m).collect();
        assert_eq!(seen, [0.0, 0.0, 0.0, 1.0, 2.0]);
    }

    #[test]
    fn test_noise_has_the_stated_sigma() {
        let model = SensingModel {
            pose_noise_m: 0.001,
            ..SensingModel::default()
        };
        let mut s = Sensing::new(model, 7, 1);
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| s.own_pose(&at(0.0)).x_m as f64).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        assert!(mean.abs() < 3e-5, "{mean}");
        assert!((sd - 0.001).abs() < 3e-5, "{sd}");
        // The heading had no noise asked for.
        assert_eq!(s.own_pose(&at(0.0)).theta_rad, 0.0);
    }

    #[test]
    fn test_dropout_rate() {
        let model = SensingModel {
            dropout: 0.01,
            ..SensingModel::default()
        };
        let mut s = Sensing::new(model, 3, 1);
        let lost = (0..100_000).filter(|_| s.dropped()).count();
        assert!((800..1200).contains(&lost), "{lost}");
        assert!(!Sensing::new(SensingModel::default(), 3, 1).dropped());
    }

    #[test]
    fn test_wheels_slew_at_the_acceleration_limit() {
        let model = SensingModel {
            wheel_accel_max_radps2: Some(100.0),
            ..SensingModel::default()
        };
        let mut s = Sensing::new(model, 1, 1);
        let cmd = Wheels {
            right_radps: 48.6,
            left_radps: -2.5,
        };
        // 1 rad/s per 10 ms step: the left wheel gets there in 3 steps, the
        // right in 49.
        let w = s.wheels(0, &cmd, 0.01);
        assert!((w.right_radps - 1.0).abs() < 1e-6 && (w.left_radps + 1.0).abs() < 1e-6);
        for _ in 0..47 {
            s.wheels(0, &cmd, 0.01);
        }
        let w = s.wheels(0, &cmd, 0.01);
        assert!((w.right_radps - 48.6).abs() < 1e-4 && w.left_radps == -2.5, "{w:?}");
        // Without a limit the command is reached at once.
        assert_eq!(Sensing::new(SensingModel::default(), 1, 1).wheels(0, &cmd, 0.01), cmd);
    }
}
