//! Helpers shared by the cross-crate tests.

use swarm_sim::Scenario;

/// Reads a scenario shipped in `scenarios/`.
pub fn shipped(name: &str) -> Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(format!("{name}.toml"));
    match Scenario::load(&path) {
        Ok(s) => s,
        Err(e) => panic!("{}: {e}", path.display()),
    }
}

/// Parses an inline scenario.
pub fn inline(text: &str) -> Scenario {
    match Scenario::parse("inline", text) {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    }
}

/// Runs two robots driven straight at each other along the x axis: robot 0
/// starts at (-5, y) heading +x, robot 1 at (5, -y) with heading
/// `theta1_rad`, y = `offset_m`, and each one's goal is where the other
/// starts; the leader moves along +x at 0.1 m/s. `tables` (TOML such as
/// `[control]`, `[platform]` and `[sim]`) completes the scenario.
pub fn head_on(offset_m: f64, theta1_rad: f64, tables: &str) -> swarm_sim::RunResult {
    let text = format!(
        r#"
[swarm]
robots = 2
goals = [[5.0, {offset_m}], [-5.0, -{offset_m}]]
start = [[-5.0, {offset_m}, 0.0], [5.0, -{offset_m}, {theta1_rad}]]
assignment = "identity"
[leader]
v_mps = 0.1
omega_radps = 0.0
{tables}"#
    );
    swarm_sim::World::new(inline(&text)).unwrap().run(None).unwrap()
}

pub mod budget;
pub mod mcu;
