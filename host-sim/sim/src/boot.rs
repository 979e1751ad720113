//! How a simulated robot is built from its scenario: the one place the host
//! turns a [`Scenario`] into a firmware agent. A leaf module: the world's
//! in-process fleet and the UDP robot process both boot through it, and
//! neither needs the other to do so.

use crate::scenario::{Scenario, ScenarioError};
use firmware::Point;
use firmware::agent::{AgentError, BootRecords, Formation, Robot, Schedule};
use protocol::{Instant, RobotId};

/// Goal capacity of each simulated robot's formation table.
pub const HOST_MAX_GOALS: usize = 1024;

/// The agent type the host runs: the real firmware agent.
pub type HostRobot = Robot<HOST_MAX_GOALS>;

/// The goals' displacements d_m from the leader (eq. 29), in f32 as on the robot.
pub fn displacements(scenario: &Scenario) -> Vec<Point> {
    scenario
        .goals
        .iter()
        .map(|d| Point {
            x_m: d[0] as f32,
            y_m: d[1] as f32,
        })
        .collect()
}

/// The formation every robot of the scenario holds (eq. 29), in f32 as on the robot.
pub fn formation_of(scenario: &Scenario) -> Result<Formation<HOST_MAX_GOALS>, ScenarioError> {
    Formation::new(&displacements(scenario)).map_err(|e| ScenarioError {
        key: "swarm.robots".into(),
        message: format!("{e} (at most {HOST_MAX_GOALS})"),
    })
}

/// The exchange schedule of robot agents in scenario `s`.
pub fn schedule_of(s: &Scenario) -> Schedule {
    Schedule {
        enabled: s.exchange.enabled,
        period: s.exchange.period,
        roster: s.robots as u16,
        seed: (s.seed as u32) ^ ((s.seed >> 32) as u32),
    }
}

/// Boots robot `i` of scenario `s` from `records` at `now`.
pub fn boot(
    s: &Scenario,
    formation: &Formation<HOST_MAX_GOALS>,
    i: usize,
    records: BootRecords,
    now: Instant,
) -> Result<HostRobot, AgentError> {
    Robot::new(
        RobotId(i as u16),
        s.control,
        s.platform,
        formation.clone(),
        schedule_of(s),
        s.exchange.swap,
        &s.security.key,
        records,
        now,
    )
}
