//! The tapes the MCU image replays (`firmware/mcu/tape/*.tape`, one per entry
//! of `swarm_tests::mcu::TAPES`: paper-sim2 for eq. (16), fast-sim3 for the
//! VFO law) are the ones the current code records, and each one's replay on
//! the host is what its End event promises.
//!
//! After a deliberate change to the firmware or the simulator, regenerate them:
//! `UPDATE_MCU_TAPE=1 cargo test -p swarm-tests --release --test mcu_tape -- --test-threads=1`
//! (one thread, so that the other tests read the tapes only once they are written).

use firmware::Law;
use firmware::replay::Tape;
use swarm_tests::mcu::{self, TAPES};

#[test]
fn committed_tapes_are_the_ones_the_code_records() {
    let mut stale = Vec::new();
    for spec in &TAPES {
        let fresh = mcu::record_tape(spec).unwrap();
        let path = spec.path();
        if std::env::var_os("UPDATE_MCU_TAPE").is_some() {
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(&path, &fresh).unwrap();
        }
        let committed = std::fs::read(&path).unwrap_or_default();
        if committed != fresh {
            stale.push(format!(
                "{} (robot {}, {} s of {})",
                path.display(),
                spec.robot,
                spec.seconds,
                spec.scenario
            ));
        }
    }
    assert!(
        stale.is_empty(),
        "stale: {stale:?}; regenerate with \
         UPDATE_MCU_TAPE=1 cargo test -p swarm-tests --release --test mcu_tape -- --test-threads=1"
    );
}

#[test]
fn host_replay_of_each_committed_tape_matches_its_end_event() {
    for spec in &TAPES {
        let tape = std::fs::read(spec.path()).unwrap();
        let (records, summary) = mcu::host_replay(&tape).unwrap();
        assert!(summary.matches(), "{}: {summary:?}", spec.scenario);
        assert_eq!(mcu::digest(&records), summary.digest, "{}", spec.scenario);
        let facts = mcu::tape_facts(&tape).unwrap();
        println!("{}: {facts:?} {summary:?}", spec.scenario);
        assert_eq!(facts.control_steps as u32, summary.control_steps, "{}", spec.scenario);
        assert!(
            facts.frames_in > 10,
            "{} exercises the protocol: {facts:?}",
            spec.scenario
        );
        assert!(
            facts.max_in_region > 0,
            "{} exercises the APF: {facts:?}",
            spec.scenario
        );
    }
}

#[test]
fn the_tapes_cover_both_laws() {
    let law = |spec: &mcu::TapeSpec| {
        let bytes = std::fs::read(spec.path()).unwrap();
        Tape::parse(&bytes).unwrap().header.params.law
    };
    assert_eq!(law(&mcu::PAPER_SIM2), Law::Paper);
    assert!(matches!(law(&mcu::FAST_SIM3), Law::Vfo(_)));
    let fast = std::fs::read(mcu::FAST_SIM3.path()).unwrap();
    let fast = Tape::parse(&fast).unwrap();
    assert!(
        fast.header.platform.saturate,
        "fast-sim3 scales the wheels (eqs. 41-43)"
    );
}

/// A target log as the image prints it: a banner, then per tape an `R` line,
/// its `O` lines and an `S` line.
fn target_log(tapes: &[(&str, &[Vec<u8>])]) -> String {
    let mut log = String::from("I banner\n");
    for (name, records) in tapes {
        log += &format!("R tape={name} law=x\n");
        for r in *records {
            log += &format!("O {}\n", r.iter().map(|b| format!("{b:02x}")).collect::<String>());
        }
        log += "S done\n";
    }
    log
}

#[test]
fn a_target_log_is_split_by_tape_and_compared_record_by_record() {
    let paper = mcu::host_replay(&std::fs::read(mcu::PAPER_SIM2.path()).unwrap())
        .unwrap()
        .0;
    let fast = mcu::host_replay(&std::fs::read(mcu::FAST_SIM3.path()).unwrap())
        .unwrap()
        .0;
    let target = mcu::parse_target_log(&target_log(&[("paper-sim2", &paper), ("fast-sim3", &fast)])).unwrap();
    assert_eq!(target.len(), 2);
    for (name, host) in [("paper-sim2", &paper), ("fast-sim3", &fast)] {
        let c = mcu::compare(host, &target[name]);
        assert!(c.identical() && c.max_ulps == 0, "{name}: {c:?}");
    }
    // The two tapes' streams differ, so a log with them swapped is caught.
    assert!(!mcu::compare(&paper, &target["fast-sim3"]).identical());
    // One wheel speed one ulp off is seen as such: a Control record without a
    // fault is [variant 0, None 0, frozen, ω_R f32 LE, ω_L f32 LE].
    let k = fast.iter().position(|r| r[0] == 0 && r[1] == 0).unwrap();
    let mut off = target["fast-sim3"].clone();
    off[k][3] ^= 1;
    let c = mcu::compare(&fast, &off);
    assert_eq!(
        (c.differing_records, c.max_ulps, c.differing_protocol_records),
        (1, 1, 0)
    );
}

#[test]
fn a_target_log_with_records_outside_a_tape_or_a_tape_twice_is_refused() {
    assert!(mcu::parse_target_log("I banner\nO 00\n").is_err());
    assert!(mcu::parse_target_log("R tape=a\nO 00\nR tape=a\n").is_err());
    assert!(mcu::parse_target_log("R law=paper\n").is_err());
    let one = mcu::parse_target_log("R tape=a\nO 0001\nR tape=b\n").unwrap();
    assert_eq!((one["a"].clone(), one["b"].len()), (vec![vec![0, 1]], 0));
}
