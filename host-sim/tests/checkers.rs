//! Test the tester: every checker of the DST, shown to fire. Each test plants
//! one deliberately broken robot (`swarm_sim::planted`) and runs the DST as
//! a user would, asserting that it fails with that checker's exit code and
//! names that failure. A healthy seed is run beside them, so a checker that
//! fires on everything would be caught too.

use std::path::PathBuf;
use std::process::{Command, Output};

fn scenario() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/paper-sim3.toml"))
}

fn dst(scenario: &std::path::Path, seed: &str, duration_s: &str, plant: Option<&str>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_host-sim"));
    c.args(["dst", "--seed", seed, "--duration-s", duration_s, "--scenario"])
        .arg(scenario);
    if let Some(p) = plant {
        c.args(["--plant", p]);
    }
    c.output().unwrap()
}

/// Runs the DST with `plant`; asserts exit `code` and that stderr names `failure`.
fn assert_fires(plant: &str, code: i32, failure: &str, scenario: &std::path::Path) {
    let o = dst(scenario, "3", "20", Some(plant));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(
        o.status.code(),
        Some(code),
        "--plant {plant}: expected exit {code}\nstdout: {}\nstderr: {stderr}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(
        stderr.contains(failure),
        "--plant {plant}: stderr does not name {failure}: {stderr}"
    );
}

#[test]
fn test_a_healthy_seed_passes() {
    let o = dst(&scenario(), "3", "20", None);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A test that `--plant $plant` on the paper-sim3 DST fails with `$code`, naming `$failure`.
macro_rules! fires {
    ($name:ident, $plant:literal, $code:literal, $failure:literal) => {
        #[test]
        fn $name() {
            assert_fires($plant, $code, $failure, &scenario());
        }
    };
}

fires!(
    test_ownership_checker_fires_on_a_corrupted_record,
    "corrupt-record",
    10,
    "Assignment"
);
fires!(
    test_proposition_checker_fires_on_decisions_from_false_positions,
    "mirrored-position",
    11,
    "Proposition"
);
fires!(test_collision_checker_fires_on_blind_robots, "blind", 12, "Collision");
fires!(
    test_in_doubt_checker_fires_on_a_deaf_participant,
    "deaf-when-prepared",
    13,
    "InDoubt"
);
fires!(
    test_convergence_checker_fires_on_stuck_wheels,
    "stuck-wheels",
    15,
    "Convergence"
);
fires!(
    test_at_most_once_checker_fires_on_a_link_whose_ram_rolls_back,
    "link-rollback",
    16,
    "LinkBreach"
);
fires!(
    test_nonce_checker_fires_on_a_robot_whose_rng_repeats_after_a_wipe,
    "constant-entropy",
    18,
    "NonceReuse"
);
fires!(
    test_invariant_checker_fires_on_a_robot_booted_from_an_impossible_record,
    "impossible-record",
    17,
    "Invariant"
);

#[test]
fn test_shared_goal_checker_fires_on_a_robot_with_a_wrong_goal() {
    // Without exchange no record is ever written, so the durable assignment
    // stays a permutation while two robots track one goal.
    let dir = std::env::temp_dir().join(format!("host-sim-checkers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let base = std::fs::read_to_string(scenario()).unwrap();
    let key = scenario().with_file_name("simulation.key");
    let text = base
        .replace("[exchange]\nenabled = true", "[exchange]\nenabled = false")
        .replace(
            "key_file = \"simulation.key\"",
            &format!("key_file = {:?}", key.display().to_string()),
        );
    assert_ne!(text, base);
    let path = dir.join("no-exchange.toml");
    std::fs::write(&path, text).unwrap();
    assert_fires("wrong-goal", 14, "SharedGoal", &path);
}

#[test]
fn test_an_unknown_planted_fault_is_a_usage_error_naming_it() {
    let o = dst(&scenario(), "3", "20", Some("gremlins"));
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("gremlins") && stderr.contains("corrupt-record"),
        "{stderr}"
    );
}
