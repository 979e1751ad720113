//! The paper's Simulation 1 (Section 4) and run determinism.

use swarm_sim::World;
use swarm_sim::report::Summary;
use swarm_tests::shipped;

#[test]
fn paper_sim1_converges_without_collision() {
    let s = shipped("paper-sim1");
    assert_eq!(
        (s.robots, s.seed, s.exchange.enabled, s.platform.saturate),
        (48, 1, false, false)
    );
    let r = World::new(s.clone()).unwrap().run(None).unwrap();
    let f = &r.figures;
    assert_eq!(f.collisions, 0);
    assert!(f.min_pair_distance_m > 0.3, "{}", f.min_pair_distance_m);
    assert!(f.convergence_time_s.is_some(), "not converged: {f:?}");
    assert_eq!(f.faults, 0);
    // The robots did have to avoid each other.
    assert!(f.last_freeze_end_s.is_some_and(|t| t > 10.0));
}

#[test]
fn same_seed_gives_identical_summary_and_trace() {
    let mut s = shipped("paper-sim1");
    s.duration_s = 30.0;
    let run = |s: &swarm_sim::Scenario| {
        let mut trace = Vec::new();
        let r = World::new(s.clone()).unwrap().run(Some(&mut trace)).unwrap();
        (Summary::new(s, &r, 0.0).deterministic_json(), trace)
    };
    let (a, ta) = run(&s);
    let (b, tb) = run(&s);
    assert_eq!(a, b);
    assert!(ta.len() > 10_000);
    assert!(ta == tb, "traces differ");
    // And a different seed gives a different run.
    s.seed = 2;
    let (c, tc) = run(&s);
    assert_ne!(a, c);
    assert!(ta != tc);
}
