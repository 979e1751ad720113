//! The lockstep world: N firmware controllers over an exact f64 plant.
//!
//! Each tick at t_k, in robot-id order:
//! 1. every robot senses the world *as it is at t_k* (own pose, as from motion
//!    capture, and the positions of robots within sensing range);
//! 2. every robot's firmware computes its wheel command;
//! 3. the plant integrates every robot over dt with its command held.
//!
//! Sensing for all robots happens before any robot moves, so the id order
//! cannot favour anyone.

use crate::metrics::{Figures, Metrics};
use crate::plant::PlantState;
use crate::scenario::{Assignment, Scenario, ScenarioError};
use firmware::{Controller, Output, Point, Pose, Reference, Sensors};
use protocol::Instant;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io::{self, Write};

/// The simulated swarm.
pub struct World {
    scenario: Scenario,
    plants: Vec<PlantState>,
    controllers: Vec<Controller>,
    /// Goal index of each robot: the host's copy of P (eq. 30).
    goal_of: Vec<usize>,
    sensors: Vec<Sensors>,
    outputs: Vec<Output>,
    step: u64,
    metrics: Metrics,
}

/// The outcome of a run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// Steps simulated.
    pub steps: u64,
    /// Simulated seconds.
    pub sim_time_s: f64,
    /// Measured figures.
    pub figures: Figures,
}

/// Initial poses and assignment drawn from the seed, in this order: start
/// positions (rejection sampled), headings, then the permutation.
pub fn initial_state(s: &Scenario) -> Result<(Vec<PlantState>, Vec<usize>), ScenarioError> {
    let mut rng = ChaCha8Rng::seed_from_u64(s.seed);
    let plants = match &s.start {
        Some(v) => v
            .iter()
            .map(|p| PlantState {
                x_m: p[0],
                y_m: p[1],
                theta_rad: p[2],
            })
            .collect(),
        None => random_starts(s, &mut rng)?,
    };
    let mut goal_of: Vec<usize> = (0..s.robots).collect();
    match &s.assignment {
        Assignment::Random => goal_of.shuffle(&mut rng),
        Assignment::Identity => {}
        Assignment::Explicit(p) => goal_of.clone_from(p),
    }
    Ok((plants, goal_of))
}

fn random_starts(s: &Scenario, rng: &mut ChaCha8Rng) -> Result<Vec<PlantState>, ScenarioError> {
    let w = s.start_half_width_m;
    let sep2 = s.start_min_separation_m * s.start_min_separation_m;
    let mut pos: Vec<[f64; 2]> = Vec::with_capacity(s.robots);
    let mut attempts = 0u64;
    while pos.len() < s.robots {
        attempts += 1;
        if attempts > 1_000_000 {
            return Err(ScenarioError {
                key: "swarm.start_half_width_m".into(),
                message: format!(
                    "cannot place {} robots at least {} m apart in a square of half width {w} m (placed {} after 10⁶ draws)",
                    s.robots,
                    s.start_min_separation_m,
                    pos.len()
                ),
            });
        }
        let p = [rng.random_range(-w..w), rng.random_range(-w..w)];
        if pos
            .iter()
            .all(|q| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) >= sep2)
        {
            pos.push(p);
        }
    }
    let pi = std::f64::consts::PI;
    Ok(pos
        .into_iter()
        .map(|p| PlantState {
            x_m: p[0],
            y_m: p[1],
            theta_rad: rng.random_range(-pi..pi),
        })
        .collect())
}

impl World {
    /// A world at t = 0 for the scenario.
    pub fn new(scenario: Scenario) -> Result<Self, ScenarioError> {
        let (plants, goal_of) = initial_state(&scenario)?;
        let controller = Controller::new(scenario.control, scenario.platform).map_err(|e| ScenarioError {
            key: e.param.into(),
            message: e.reason.into(),
        })?;
        let n = scenario.robots;
        let metrics = Metrics::new(
            n,
            scenario.control.collision_radius_m as f64,
            scenario.convergence_tolerance_m,
            scenario.coarse_convergence_tolerance_m,
        );
        Ok(World {
            controllers: vec![controller; n],
            sensors: plants.iter().map(|_| Sensors::new(Pose::default())).collect(),
            outputs: vec![Output::default(); n],
            plants,
            goal_of,
            step: 0,
            metrics,
            scenario,
        })
    }

    /// The scenario being run.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Current simulated time.
    pub fn now(&self) -> Instant {
        Instant::from_micros(self.step * self.scenario.dt.micros)
    }

    fn t_s(&self) -> f64 {
        self.now().micros as f64 * 1e-6
    }

    /// Robot poses, in id order.
    pub fn plants(&self) -> &[PlantState] {
        &self.plants
    }

    /// The last controller outputs, in id order.
    pub fn outputs(&self) -> &[Output] {
        &self.outputs
    }

    /// Goal index of each robot.
    pub fn goal_of(&self) -> &[usize] {
        &self.goal_of
    }

    /// Senses every pair once: pair metrics, and the neighbour sets.
    fn sense(&mut self) {
        let range2 = self.scenario.sensing_range_m * self.scenario.sensing_range_m;
        for (s, p) in self.sensors.iter_mut().zip(&self.plants) {
            s.pose = Pose {
                x_m: p.x_m as f32,
                y_m: p.y_m as f32,
                theta_rad: p.theta_rad as f32,
            };
            s.neighbours.clear();
        }
        let n = self.plants.len();
        for i in 0..n {
            for j in i + 1..n {
                let (a, b) = (self.plants[i], self.plants[j]);
                let d2 = (a.x_m - b.x_m).powi(2) + (a.y_m - b.y_m).powi(2);
                self.metrics.pair(i, j, d2.sqrt());
                if d2 <= range2 {
                    let (pa, pb) = (self.sensors[i].pose.position(), self.sensors[j].pose.position());
                    self.sensors[i].neighbours.insert(pa, pb);
                    self.sensors[j].neighbours.insert(pb, pa);
                }
            }
        }
    }

    /// Largest distance from a robot to its live (unfrozen) goal at `t_s`.
    fn max_error_m(&self, t_s: f64) -> f64 {
        let (lx, ly, _) = self.scenario.leader.pose_at(t_s);
        self.plants
            .iter()
            .zip(&self.goal_of)
            .map(|(p, &g)| {
                let d = self.scenario.goals[g];
                ((lx + d[0] - p.x_m).powi(2) + (ly + d[1] - p.y_m).powi(2)).sqrt()
            })
            .fold(0.0, f64::max)
    }

    /// One lockstep tick: sense, control, integrate.
    pub fn step(&mut self) {
        let now = self.now();
        let t_s = self.t_s();
        self.sense();
        let err = self.max_error_m(t_s);
        self.metrics.errors(t_s, err);
        let leader = self.scenario.leader.state_at(t_s);
        for i in 0..self.plants.len() {
            let d = self.scenario.goals[self.goal_of[i]];
            let reference = Reference {
                leader,
                displacement: Point {
                    x_m: d[0] as f32,
                    y_m: d[1] as f32,
                },
            };
            let out = self.controllers[i].step(now, &self.sensors[i], &reference);
            self.metrics.control(
                i,
                t_s,
                out.frozen,
                out.wheels.max_abs_radps() as f64,
                out.fault.is_some(),
            );
            self.outputs[i] = out;
        }
        let dt_s = self.scenario.dt.micros as f64 * 1e-6;
        for (p, o) in self.plants.iter_mut().zip(&self.outputs) {
            p.advance(o.applied.v_mps as f64, o.applied.omega_radps as f64, dt_s);
        }
        self.step += 1;
    }

    /// One trace row per robot for the current outputs, at the time they were computed.
    fn write_trace(&self, t_s: f64, before: &[PlantState], out: &mut dyn Write) -> io::Result<()> {
        for (i, (p, o)) in before.iter().zip(&self.outputs).enumerate() {
            writeln!(
                out,
                "{t_s:.2},{i},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.4},{:.4},{}",
                p.x_m,
                p.y_m,
                p.theta_rad,
                o.goal.x_m,
                o.goal.y_m,
                o.applied.v_mps,
                o.applied.omega_radps,
                o.wheels.right_radps,
                o.wheels.left_radps,
                o.frozen as u8
            )?;
        }
        Ok(())
    }

    /// Runs to the end of the scenario, writing the trace if asked.
    pub fn run(mut self, mut trace: Option<&mut dyn Write>) -> io::Result<RunResult> {
        let steps = self.scenario.steps();
        if let Some(t) = trace.as_deref_mut() {
            writeln!(t, "t,id,x,y,theta,x_d,y_d,v,omega,omega_r,omega_l,freeze")?;
        }
        let mut before = Vec::with_capacity(self.plants.len());
        while self.step < steps {
            let sample = self.step.is_multiple_of(self.scenario.trace_every_steps);
            let t_s = self.t_s();
            if sample && trace.is_some() {
                before.clone_from(&self.plants);
            }
            self.step();
            if let (true, Some(t)) = (sample, trace.as_deref_mut()) {
                self.write_trace(t_s, &before, t)?;
            }
        }
        // Final observation at t_end: distances and errors, no control.
        let t_end = self.t_s();
        self.sense();
        let err = self.max_error_m(t_end);
        self.metrics.errors(t_end, err);
        Ok(RunResult {
            steps,
            sim_time_s: t_end,
            figures: self.metrics.figures(t_end),
        })
    }
}
