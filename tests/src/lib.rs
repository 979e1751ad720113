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

pub mod budget;
pub mod mcu;
