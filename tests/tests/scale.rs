//! Large swarms: the parallel control step gives the same run on any
//! number of threads, and a grid swarm far larger than the link's window
//! table runs with the exchange on and no checker firing.

use swarm_sim::{RunResult, Scenario, World};

/// `scenarios/grid-10k.toml` at `robots` robots (same density), `duration_s`.
fn grid(robots: usize, duration_s: f64) -> Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/grid-10k.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    swarm_sim::scale::scenario_at("grid-10k", &text, path.parent(), robots, true, duration_s).unwrap()
}

/// One run on a pool of `threads` threads: the trace's bytes and the result.
fn run_on(threads: usize, s: &Scenario) -> (Vec<u8>, RunResult) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let mut trace = Vec::new();
        let r = World::new(s.clone()).unwrap().run(Some(&mut trace)).unwrap();
        (trace, r)
    })
}

#[test]
fn control_on_one_or_two_threads_gives_the_same_run_byte_for_byte() {
    let s = grid(400, 3.0);
    assert!(
        s.robots >= swarm_sim::fleet::PARALLEL_CONTROL_MIN,
        "the parallel path runs"
    );
    let (one, r1) = run_on(1, &s);
    let (two, r2) = run_on(2, &s);
    assert!(!one.is_empty());
    assert!(one == two, "the trace differs between 1 and 2 threads");
    assert_eq!(format!("{:?}", r1.exchange), format!("{:?}", r2.exchange));
    assert_eq!(format!("{:?}", r1.figures), format!("{:?}", r2.figures));
    assert!(!r1.exchange.swaps.is_empty(), "the exchange ran");
}

#[test]
fn a_grid_of_2000_robots_exchanges_goals_safely_with_64_windows_each() {
    let s = grid(2_000, 2.0);
    let r = World::new(s).unwrap().run(None).unwrap();
    let x = &r.exchange;
    assert!(x.swaps.len() > 1_000, "{} swaps", x.swaps.len());
    assert_eq!((x.assignment_violations, x.proposition_violations), (0, 0));
    assert_eq!(r.figures.collisions, 0);
}
