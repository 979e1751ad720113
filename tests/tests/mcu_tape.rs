//! The tape the MCU image replays (`firmware/mcu/tape/paper-sim2.tape`) is
//! the one the current code records, and its replay on the host is what the
//! tape's End event promises.
//!
//! After a deliberate change to the firmware or the simulator, regenerate it:
//! `UPDATE_MCU_TAPE=1 cargo test -p swarm-tests --release --test mcu_tape -- --test-threads=1`
//! (one thread, so that the other tests read the tape only once it is written).

use swarm_tests::mcu::{self, TAPE_ROBOT, TAPE_SECONDS};

#[test]
fn committed_tape_is_the_one_the_code_records() {
    let fresh = mcu::record_tape().unwrap();
    let path = mcu::tape_path();
    if std::env::var_os("UPDATE_MCU_TAPE").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &fresh).unwrap();
    }
    let committed = std::fs::read(&path).unwrap_or_default();
    assert!(
        committed == fresh,
        "{} is stale (robot {TAPE_ROBOT}, {TAPE_SECONDS} s of paper-sim2); regenerate it with \
         UPDATE_MCU_TAPE=1 cargo test -p swarm-tests --release --test mcu_tape -- --test-threads=1",
        path.display()
    );
}

#[test]
fn host_replay_of_the_committed_tape_matches_its_end_event() {
    let tape = std::fs::read(mcu::tape_path()).unwrap();
    let (records, summary) = mcu::host_replay(&tape).unwrap();
    assert!(summary.matches(), "{summary:?}");
    assert_eq!(mcu::digest(&records), summary.digest);
    let facts = mcu::tape_facts(&tape).unwrap();
    println!("{facts:?} {summary:?}");
    assert_eq!(facts.control_steps as u32, summary.control_steps);
    assert!(facts.frames_in > 10, "the tape exercises the protocol: {facts:?}");
    assert!(facts.max_in_region > 0, "the tape exercises the APF: {facts:?}");
}

#[test]
fn a_target_log_is_parsed_and_compared_record_by_record() {
    let tape = std::fs::read(mcu::tape_path()).unwrap();
    let (records, _) = mcu::host_replay(&tape).unwrap();
    let log: String = records
        .iter()
        .map(|r| format!("O {}\n", r.iter().map(|b| format!("{b:02x}")).collect::<String>()))
        .collect();
    let target = mcu::parse_target_log(&format!("banner\n{log}S done\n")).unwrap();
    let c = mcu::compare(&records, &target);
    assert!(c.identical() && c.max_ulps == 0, "{c:?}");
    // One wheel speed one ulp off is seen as such: a Control record without a
    // fault is [variant 0, None 0, frozen, ω_R f32 LE, ω_L f32 LE].
    let k = records.iter().position(|r| r[0] == 0 && r[1] == 0).unwrap();
    let mut off = target.clone();
    off[k][3] ^= 1;
    let c = mcu::compare(&records, &off);
    assert_eq!(
        (c.differing_records, c.max_ulps, c.differing_protocol_records),
        (1, 1, 0)
    );
}
