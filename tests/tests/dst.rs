//! Deterministic fault simulation: reproducibility and a short sweep (the
//! full 200-seed sweep runs from the command line in the test script).

use swarm_sim::dst::{Failure, plan, run_seed};
use swarm_tests::shipped;

#[test]
fn same_seed_gives_same_trace_hash_and_report() {
    let base = shipped("paper-sim3");
    let a = run_seed(&base, 7, 20.0);
    let b = run_seed(&base, 7, 20.0);
    assert_eq!(a.trace_hash, b.trace_hash);
    assert_eq!(a.faults, b.faults);
    assert_eq!(a.goal_swaps, b.goal_swaps);
    let c = run_seed(&base, 8, 20.0);
    assert_ne!(a.trace_hash, c.trace_hash);
}

#[test]
fn fault_rates_are_drawn_from_the_seed_within_their_ranges() {
    for seed in 1..200 {
        let p = plan(seed, 48, 120.0);
        assert!((0.0..0.3).contains(&p.loss));
        assert!((0.0..0.5).contains(&p.duplicate));
        assert!((0.0..0.3).contains(&p.delay_mean_s));
        assert!(p.deaths.len() <= 2 && p.deaths.iter().all(|(r, t)| *r < 48 && *t < 60.0));
        assert!(p.start_quiet_s == 0.0 || (1.0..3.0).contains(&p.start_quiet_s));
        assert_eq!(p, plan(seed, 48, 120.0));
    }
    assert_ne!(plan(1, 48, 120.0), plan(2, 48, 120.0));
    let held = (1..200)
        .filter(|&seed| plan(seed, 48, 120.0).start_quiet_s > 0.0)
        .count();
    assert!(
        (60..140).contains(&held),
        "the start-up hold in {held} of 199 seeds, not about half"
    );
}

#[test]
fn short_sweep_holds_every_invariant_and_injects_every_fault() {
    let base = shipped("paper-sim3");
    let mut injected = swarm_sim::dst::DstTotals::default();
    for seed in 1..=6 {
        let r = run_seed(&base, seed, 40.0);
        let hard: Vec<_> = r.failures.iter().filter(|(f, _)| *f != Failure::Convergence).collect();
        assert!(hard.is_empty(), "seed {seed}: {hard:?}");
        injected.add(&r);
    }
    assert!(injected.held_seeds > 0, "no seed of 1–6 ran with the start-up hold");
    let f = &injected.faults;
    assert!(
        f.lost > 0 && f.duplicated > 0 && f.partitions > 0 && f.reboots > 0,
        "{f:?}"
    );
    assert!(f.torn_writes > 0 && f.crashes_after_write > 0, "{f:?}");
}

#[test]
fn progress_check_fires_when_nothing_is_exchanged() {
    // A planted no-progress case: the exchange off, so nothing can commit
    // while the faults last; five copies of the seed make a band.
    let mut base = shipped("paper-sim3");
    base.exchange.enabled = false;
    let r = run_seed(&base, 3, 4.0);
    assert_eq!(r.commits_during_faults, 0);
    assert!(
        (r.robot_minutes_during_faults - 48.0 * 2.0 / 60.0).abs() < 1e-9,
        "{}",
        r.robot_minutes_during_faults
    );
    let mut totals = swarm_sim::dst::DstTotals::default();
    for _ in 0..swarm_sim::dst::PROGRESS_MIN_SEEDS {
        totals.add(&r);
    }
    let slow = totals.progress_failures();
    assert_eq!(slow.len(), 1, "{slow:?}");
    assert!(slow[0].contains("0 exchanges committed"), "{slow:?}");
    assert!(totals.progress_table().contains("robot-min"));
}
