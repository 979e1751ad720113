//! The robot agent: the controller plus the goal-exchange protocol.
//!
//! The agent holds its own goal index (its column of the paper's permutation
//! matrix P, eq. 30, kept locally by each robot; no global permutation exists
//! anywhere) and hands the controller the goal it *durably* owns. While it is
//! in doubt about an exchange it keeps tracking that last durably owned goal.
//!
//! # Exchange schedule
//!
//! Every `period` (default 0.1 s) an idle robot proposes an exchange to one
//! partner drawn uniformly at random from the other robots of the roster
//! (ids `0..roster`). Robots know each other's addresses in advance
//! (Section 7: "robots need to know the network addresses of other robots").
//! A partner out of radio range simply never answers, and that attempt
//! aborts after the protocol's retransmissions, costing only time. The
//! first attempt is offset by a random fraction of the period so that robots
//! do not all propose in the same tick. The random draws come from a small
//! xorshift generator seeded from the robot id and a swarm seed; it is part of
//! the agent, not of the protocol state machine, which has no randomness.
//!
//! # Call order, each control period
//!
//! 1. [`Robot::begin_tick`] with the time, own pose and the leader: timeouts and
//!    the scheduled proposal.
//! 2. Exchange frames: [`Robot::handle_frame`] for each received frame; drain
//!    [`Robot::poll_persist`] (write to flash, then [`Robot::handle_persisted`]),
//!    then [`Robot::poll_transmit`] and [`Robot::poll_event`].
//! 3. [`Robot::control`] with the sensors: the controller tracks the owned goal.

use crate::controller::{Controller, Output};
use crate::params::{ControlParams, ParamError, Platform};
use crate::types::{LeaderState, Point, Pose, Reference, Sensors};
use heapless::Vec;
use protocol::record::DurableRecord;
use protocol::swap::{Event, FrameError, GoalPositions, Swap, SwapConfig, View};
use protocol::{Duration, GoalId, Instant, RobotId};

/// The formation: the displacement d_m of every goal from the leader (eq. 29),
/// shared by all robots.
#[derive(Clone, Debug)]
pub struct Formation<const GOALS: usize> {
    displacements: Vec<Point, GOALS>,
}

/// Why a formation or agent cannot be built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AgentError {
    /// More goals than the compile-time capacity.
    TooManyGoals,
    /// A displacement is not finite.
    NonFiniteGoal,
    /// The durable record names a goal outside the formation.
    GoalOutOfRange,
    /// The roster is empty or smaller than the formation.
    BadRoster,
    /// A controller parameter is invalid.
    Param(ParamError),
}

impl core::fmt::Display for AgentError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            AgentError::TooManyGoals => f.write_str("more goals than the formation capacity"),
            AgentError::NonFiniteGoal => f.write_str("a goal displacement is not finite"),
            AgentError::GoalOutOfRange => f.write_str("the durable record names a goal outside the formation"),
            AgentError::BadRoster => f.write_str("the roster must list at least one robot"),
            AgentError::Param(e) => write!(f, "{e}"),
        }
    }
}

impl<const GOALS: usize> Formation<GOALS> {
    /// A formation from goal displacements.
    pub fn new(displacements: &[Point]) -> Result<Self, AgentError> {
        Self::from_points(displacements.iter().copied())
    }

    /// A formation from goal displacements produced one by one (for example
    /// decoded from bytes), without a slice of them in memory first.
    pub fn from_points(displacements: impl IntoIterator<Item = Point>) -> Result<Self, AgentError> {
        let mut v = Vec::new();
        for d in displacements {
            if !d.is_finite() {
                return Err(AgentError::NonFiniteGoal);
            }
            v.push(d).map_err(|_| AgentError::TooManyGoals)?;
        }
        Ok(Formation { displacements: v })
    }

    /// Number of goals.
    pub fn len(&self) -> usize {
        self.displacements.len()
    }

    /// True when there is no goal.
    pub fn is_empty(&self) -> bool {
        self.displacements.is_empty()
    }

    /// Displacement d_m of goal m.
    pub fn displacement(&self, goal: GoalId) -> Option<Point> {
        self.displacements.get(goal.index()).copied()
    }
}

/// Goal positions at one instant: eq. (29), x̄_md = x_l + d_mx, ȳ_md = y_l + d_my,
/// with the live leader (a goal's position does not depend on who owns it or on
/// anyone's freeze).
struct GoalsAt<'a, const GOALS: usize> {
    formation: &'a Formation<GOALS>,
    leader: LeaderState,
}

impl<const GOALS: usize> GoalPositions for GoalsAt<'_, GOALS> {
    fn goal_position_m(&self, goal: GoalId) -> Option<[f32; 2]> {
        let d = self.formation.displacement(goal)?;
        Some([self.leader.x_m + d.x_m, self.leader.y_m + d.y_m])
    }
}

/// When and with whom a robot proposes exchanges.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedule {
    /// Propose at all (false in the paper's Simulation 1).
    pub enabled: bool,
    /// One attempt per period when idle.
    pub period: Duration,
    /// Robot ids are `0..roster`.
    pub roster: u16,
    /// Seed of the partner draws, shared by the swarm (each robot mixes in its id).
    pub seed: u32,
}

/// One robot: controller, protocol, formation and schedule.
#[derive(Clone, Debug)]
pub struct Robot<const GOALS: usize> {
    id: RobotId,
    controller: Controller,
    swap: Swap,
    formation: Formation<GOALS>,
    schedule: Schedule,
    next_attempt: Instant,
    rng: u32,
    /// The latest pose and leader, used to evaluate σ when frames arrive.
    position_m: [f32; 2],
    leader: LeaderState,
}

impl<const GOALS: usize> Robot<GOALS> {
    /// Boots a robot from its durable record (a fresh robot: `DurableRecord::new(goal)`).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        id: RobotId,
        params: ControlParams,
        platform: Platform,
        formation: Formation<GOALS>,
        schedule: Schedule,
        swap_config: SwapConfig,
        record: DurableRecord,
        now: Instant,
    ) -> Result<Self, AgentError> {
        let controller = Controller::new(params, platform).map_err(AgentError::Param)?;
        if record.goal.index() >= formation.len() {
            return Err(AgentError::GoalOutOfRange);
        }
        if schedule.roster == 0 {
            return Err(AgentError::BadRoster);
        }
        let mut rng = (schedule.seed ^ (id.0 as u32).wrapping_mul(0x9E37_79B9)) | 1;
        let offset_us = if schedule.period.micros > 0 {
            xorshift(&mut rng) as u64 % schedule.period.micros
        } else {
            0
        };
        Ok(Robot {
            id,
            controller,
            swap: Swap::new(id, swap_config, record, now),
            formation,
            schedule,
            next_attempt: now + Duration::from_micros(offset_us),
            rng,
            position_m: [f32::NAN, f32::NAN],
            leader: LeaderState::default(),
        })
    }

    /// This robot's id.
    pub fn id(&self) -> RobotId {
        self.id
    }

    /// The goal this robot durably owns, which the controller tracks.
    pub fn owned_goal(&self) -> GoalId {
        self.swap.owned_goal()
    }

    /// The protocol state machine (read only).
    pub fn swap(&self) -> &Swap {
        &self.swap
    }

    /// The controller (read only).
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// Step 1 of a control period: remember pose and leader, fire due
    /// protocol timeouts, and propose if the schedule says so.
    pub fn begin_tick(&mut self, now: Instant, pose: &Pose, leader: &LeaderState) {
        self.position_m = [pose.x_m, pose.y_m];
        self.leader = *leader;
        if self.swap.poll_timeout().is_some_and(|t| t <= now) {
            self.swap.handle_timeout(now);
        }
        if !self.schedule.enabled || now < self.next_attempt || !pose.is_finite() || !leader.is_finite() {
            return;
        }
        self.next_attempt = now + self.schedule.period;
        if self.schedule.roster < 2 || !self.swap.is_idle() {
            return;
        }
        let others = self.schedule.roster as u32 - 1;
        let k = xorshift(&mut self.rng) % others;
        let peer = RobotId(((self.id.0 as u32 + 1 + k) % self.schedule.roster as u32) as u16);
        let goals = GoalsAt {
            formation: &self.formation,
            leader: self.leader,
        };
        let view = View {
            position_m: self.position_m,
            goals: &goals,
        };
        // Busy is the only failure and is checked above; an error costs one period.
        let _ = self.swap.propose(now, peer, &view);
    }

    /// Step 2: one received frame. A rejected frame changes nothing but a
    /// counter in the protocol.
    pub fn handle_frame(&mut self, now: Instant, from: RobotId, frame: &[u8]) -> Result<(), FrameError> {
        let goals = GoalsAt {
            formation: &self.formation,
            leader: self.leader,
        };
        let view = View {
            position_m: self.position_m,
            goals: &goals,
        };
        self.swap.handle(now, from, frame, &view)
    }

    /// The next record to write to flash, with its token.
    pub fn poll_persist(&mut self) -> Option<(u32, DurableRecord)> {
        self.swap.poll_persist()
    }

    /// The record with this token is durable.
    pub fn handle_persisted(&mut self, token: u32) {
        self.swap.handle_persisted(token)
    }

    /// The next frame to send: (receiver, length written into `buf`).
    pub fn poll_transmit(&mut self, now: Instant, buf: &mut [u8]) -> Option<(RobotId, usize)> {
        self.swap.poll_transmit(now, buf)
    }

    /// The next protocol event (swap committed or aborted).
    pub fn poll_event(&mut self) -> Option<Event> {
        self.swap.poll_event()
    }

    /// Step 3: one control step toward the durably owned goal.
    pub fn control(&mut self, now: Instant, sensors: &Sensors) -> Output {
        // The record's goal was range-checked at boot and every goal the
        // protocol hands out comes from a peer's record; an unknown one stops
        // the wheels through a non-finite reference rather than panicking.
        let displacement = self.formation.displacement(self.owned_goal()).unwrap_or(Point {
            x_m: f32::NAN,
            y_m: f32::NAN,
        });
        let reference = Reference {
            leader: self.leader,
            displacement,
        };
        self.controller.step(now, sensors, &reference)
    }
}

/// xorshift32 (Marsaglia): tiny, deterministic, good enough to pick partners.
fn xorshift(state: &mut u32) -> u32 {
    let mut x = *state;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    *state = x;
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::swap::SwapConfig;

    fn formation() -> Formation<8> {
        Formation::new(&[Point { x_m: 0.0, y_m: 0.0 }, Point { x_m: 3.0, y_m: 0.0 }]).unwrap()
    }

    fn robot(id: u16, goal: u16, enabled: bool) -> Robot<8> {
        let schedule = Schedule {
            enabled,
            period: Duration::from_millis(100),
            roster: 2,
            seed: 7,
        };
        Robot::new(
            RobotId(id),
            ControlParams::paper(),
            Platform::paper(true),
            formation(),
            schedule,
            SwapConfig::DEFAULT,
            DurableRecord::new(GoalId(goal)),
            Instant::ZERO,
        )
        .unwrap()
    }

    fn pose(x: f32) -> Pose {
        Pose {
            x_m: x,
            y_m: 0.0,
            theta_rad: 0.0,
        }
    }

    /// One robot's outputs: persists everything, then delivers its frames to `other`.
    fn pump(me: &mut Robot<8>, other: &mut Robot<8>, now: Instant) -> usize {
        let mut frames = 0;
        while let Some((token, _)) = me.poll_persist() {
            me.handle_persisted(token);
            frames += 1;
        }
        let mut buf = [0u8; 64];
        while let Some((_, len)) = me.poll_transmit(now, &mut buf) {
            let _ = other.handle_frame(now, me.id(), &buf[..len]);
            frames += 1;
        }
        while me.poll_event().is_some() {}
        frames
    }

    /// Runs two robots with an ideal link until quiet; returns frames and persists.
    fn settle(a: &mut Robot<8>, b: &mut Robot<8>, now: Instant) -> usize {
        let mut total = 0;
        for _ in 0..20 {
            let moved = pump(a, b, now) + pump(b, a, now);
            total += moved;
            if moved == 0 {
                break;
            }
        }
        total
    }

    #[test]
    fn test_formation_rejects_bad_input() {
        assert_eq!(
            Formation::<1>::new(&[Point::default(), Point::default()]).unwrap_err(),
            AgentError::TooManyGoals
        );
        assert_eq!(
            Formation::<4>::new(&[Point {
                x_m: f32::NAN,
                y_m: 0.0
            }])
            .unwrap_err(),
            AgentError::NonFiniteGoal
        );
    }

    #[test]
    fn test_record_naming_unknown_goal_is_rejected() {
        let schedule = Schedule {
            enabled: true,
            period: Duration::from_millis(100),
            roster: 2,
            seed: 1,
        };
        let r = Robot::new(
            RobotId(0),
            ControlParams::paper(),
            Platform::paper(true),
            formation(),
            schedule,
            SwapConfig::DEFAULT,
            DurableRecord::new(GoalId(5)),
            Instant::ZERO,
        );
        assert_eq!(r.unwrap_err(), AgentError::GoalOutOfRange);
    }

    #[test]
    fn test_disabled_schedule_never_sends() {
        let (mut a, mut b) = (robot(0, 0, false), robot(1, 1, false));
        let leader = LeaderState::default();
        for k in 0..100u64 {
            let now = Instant::from_millis(10 * k);
            a.begin_tick(now, &pose(3.0), &leader);
            b.begin_tick(now, &pose(0.0), &leader);
            assert_eq!(settle(&mut a, &mut b, now), 0);
        }
        assert_eq!((a.owned_goal(), b.owned_goal()), (GoalId(0), GoalId(1)));
    }

    #[test]
    fn test_swap_happens_when_it_helps_and_controller_follows() {
        // Robot 0 stands on goal 1 and robot 1 on goal 0: criterion (32) says swap.
        let (mut a, mut b) = (robot(0, 0, true), robot(1, 1, true));
        let leader = LeaderState::default();
        let mut swapped_at = None;
        for k in 0..100u64 {
            let now = Instant::from_millis(10 * k);
            a.begin_tick(now, &pose(3.0), &leader);
            b.begin_tick(now, &pose(0.0), &leader);
            settle(&mut a, &mut b, now);
            if a.owned_goal() == GoalId(1) && swapped_at.is_none() {
                swapped_at = Some(k);
            }
        }
        assert!(
            swapped_at.is_some_and(|k| k < 20),
            "one attempt per 0.1 s: {swapped_at:?}"
        );
        assert_eq!((a.owned_goal(), b.owned_goal()), (GoalId(1), GoalId(0)));
        // The controller now tracks the new goal: robot 0 is on it, so v is small.
        let out = a.control(Instant::from_millis(1000), &Sensors::new(pose(3.0)));
        assert!(out.errors.p.norm() < 1e-6, "{:?}", out.errors.p);
    }

    #[test]
    fn test_no_swap_when_it_does_not_help() {
        let (mut a, mut b) = (robot(0, 0, true), robot(1, 1, true));
        let leader = LeaderState::default();
        for k in 0..100u64 {
            let now = Instant::from_millis(10 * k);
            a.begin_tick(now, &pose(0.1), &leader);
            b.begin_tick(now, &pose(2.9), &leader);
            settle(&mut a, &mut b, now);
        }
        assert_eq!((a.owned_goal(), b.owned_goal()), (GoalId(0), GoalId(1)));
    }

    #[test]
    fn test_non_finite_pose_does_not_propose() {
        let (mut a, mut b) = (robot(0, 0, true), robot(1, 1, true));
        let leader = LeaderState::default();
        for k in 0..50u64 {
            let now = Instant::from_millis(10 * k);
            a.begin_tick(
                now,
                &Pose {
                    x_m: f32::NAN,
                    y_m: 0.0,
                    theta_rad: 0.0,
                },
                &leader,
            );
            let mut buf = [0u8; 64];
            assert!(a.poll_transmit(now, &mut buf).is_none());
            b.begin_tick(now, &pose(0.0), &leader);
        }
        let _ = settle(&mut a, &mut b, Instant::from_millis(500));
        assert_eq!(a.owned_goal(), GoalId(0));
    }
}
