//! Replays, on stable, every committed input of every fuzz target: the seed
//! corpus (`fuzz/corpus/<target>/`) and the inputs that once crashed a target
//! (`fuzz/regressions/<target>/`; copy a new crash file from
//! `fuzz/artifacts/<target>/` there when fixing it).

use std::fs;
use std::path::Path;

type Target = fn(&[u8]);

const TARGETS: [(&str, Target); 5] = [
    ("decode_roundtrip", fuzz_harness::decode_roundtrip),
    ("swap_sequence", fuzz_harness::swap_sequence),
    ("controller_step", fuzz_harness::controller_step),
    ("link_sequence", fuzz_harness::link_sequence),
    ("agent_swarm", fuzz_harness::agent_swarm),
];

fn replay(dir: &Path, target: Target) -> usize {
    let Ok(entries) = fs::read_dir(dir) else {
        return 0;
    };
    let mut count = 0;
    for entry in entries {
        let path = entry.expect("readable directory").path();
        if path.is_file() {
            let data = fs::read(&path).expect("readable input");
            println!("replaying {}", path.display());
            target(&data);
            count += 1;
        }
    }
    count
}

#[test]
fn corpus_and_regressions_replay_clean() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for (name, target) in TARGETS {
        let corpus = replay(&root.join("corpus").join(name), target);
        let regressions = replay(&root.join("regressions").join(name), target);
        println!("{name}: {corpus} corpus inputs, {regressions} regressions");
        assert!(corpus > 0, "{name}: no committed corpus");
    }
}

#[test]
fn targets_accept_empty_and_short_inputs() {
    for (_, target) in TARGETS {
        for len in 0..64 {
            target(&vec![0xA5; len]);
            target(&vec![0x00; len]);
            target(&vec![0xFF; len]);
        }
    }
}

/// A finding of the `controller_step` target: without saturation, a pose
/// about 1e37 m from its goal gives finite wheel speeds (about 2e38 rad/s)
/// whose sum overflowed, so `Output::applied.v_mps` was infinite while
/// `fault` was `None`. The firmware now reports it as `Fault::NonFiniteOutput`
/// with the wheels stopped.
#[test]
fn applied_overflow_without_saturation_is_a_fault() {
    use firmware::{ControlParams, Controller, Fault, LeaderState, Platform, Point, Pose, Reference, Sensors};
    let mut controller = Controller::new(ControlParams::paper(), Platform::paper(false)).unwrap();
    // 8e36 m behind the goal: eq. (16) asks for v = k1·E_x = 4e36 m/s.
    let sensors = Sensors::new(Pose {
        x_m: -8e36,
        y_m: 0.0,
        theta_rad: 0.0,
    });
    let reference = Reference {
        leader: LeaderState::default(),
        displacement: Point { x_m: 0.0, y_m: 0.0 },
    };
    let out = controller.step(protocol::Instant::ZERO, &sensors, &reference);
    assert_eq!(out.fault, Some(Fault::NonFiniteOutput), "{out:?}");
    assert_eq!((out.wheels.right_radps, out.wheels.left_radps), (0.0, 0.0));
    assert!(out.applied.v_mps.is_finite());
}
