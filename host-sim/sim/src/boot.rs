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
    if let Some(grid) = &scenario.grid {
        return grid.formation();
    }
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
        partners: s.exchange.partners,
        start_quiet: s.exchange.start_quiet,
        start_hold_max: s.exchange.start_hold_max,
    }
}

/// The entropy of boot number `boot` (0 the first) of robot `i` in a run of
/// `seed`: what the MCU's hardware RNG gives at that boot, drawn instead from
/// the seed so that a run is reproducible (splitmix64 over the three). It
/// salts the robot's link (`protocol::auth`), so every boot must get new bits.
pub fn boot_entropy(seed: u64, i: usize, boot: u64) -> u64 {
    let mut z = seed ^ 0x656e_7472_6f70_7921;
    for word in [i as u64, boot] {
        z = z.wrapping_add(word).wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
    }
    z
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
