//! The paper's Simulations 2 and 3 (Sections 10, 11): distributed goal
//! exchange over the simulated radio, with the checkers watching.

use swarm_sim::sweep::sweep;
use swarm_sim::{RunResult, Scenario, World};
use swarm_tests::shipped;

fn assert_clean(r: &RunResult, what: &str) {
    let x = &r.exchange;
    assert_eq!(x.assignment_violations, 0, "{what}: {:?}", x.breaches);
    assert_eq!(x.proposition_violations, 0, "{what}: {:?}", x.breaches);
    assert_eq!(r.figures.collisions, 0, "{what}");
    assert!(r.figures.min_pair_distance_m > 0.3, "{what}");
}

#[test]
fn paper_sim2_converges_with_clean_checkers() {
    let s = shipped("paper-sim2");
    assert!(s.exchange.enabled && !s.platform.saturate);
    let r = World::new(s).unwrap().run(None).unwrap();
    assert_clean(&r, "paper-sim2 seed 1");
    assert!(r.figures.convergence_time_s.is_some(), "{:?}", r.figures);
    assert!(r.exchange.goal_swaps > 20, "{}", r.exchange.goal_swaps);
    // Every frame went through the simulated radio as bytes.
    assert!(r.net.frames_sent > 1000 && r.net.bytes_sent > 10 * r.net.frames_sent);
    assert_eq!(r.exchange.frames_rejected, 0);
    assert_flash_lasts(&r);
}

/// Issue 11, item 4: durable writes only where safety needs them. At most
/// 3 swap-record writes per robot per committed swap it takes part in, plus
/// one per boot (the first block of sequence numbers); the sealer's epoch
/// once per boot; and the formation, once converged, writes nothing for the
/// rest of the run (here about 110 s); and the flash lasts 10 years.
fn assert_flash_lasts(r: &RunResult) {
    let robots = r.flash_wear.as_ref().map_or(0, Vec::len) as u64;
    assert!(robots > 0, "the flash is in this process");
    let f = swarm_sim::wear::FlashReport::new(
        r.sim_time_s,
        robots as usize,
        &r.writes,
        r.flash_wear.as_deref(),
        r.exchange.goal_swaps,
        r.figures.convergence_time_s,
    );
    let swaps = r.exchange.goal_swaps;
    assert!(f.writes.swap_record <= 3 * 2 * swaps + robots, "{f:?}");
    assert_eq!(f.writes.sealer_record, robots, "one epoch per boot");
    let t = r.figures.convergence_time_s.expect("converges");
    assert!(r.sim_time_s - t > 60.0, "a long converged tail: {t}");
    assert_eq!(f.writes_after_convergence, Some(0), "{f:?}");
    // The target: 10 years of a 10 000-cycle part at this rate, kept up
    // around the clock, on the store's stated layout.
    assert_eq!((f.layout.pages_per_robot, f.layout.page_bytes), (64, 4096));
    assert!(f.projected_lifetime_years.is_some_and(|y| y >= 10.0), "{f:?}");
}

#[test]
fn paper_sim3_keeps_wheels_within_limits() {
    let s = shipped("paper-sim3");
    assert!(s.exchange.enabled && s.platform.saturate);
    let r = World::new(s).unwrap().run(None).unwrap();
    assert_clean(&r, "paper-sim3 seed 1");
    assert!(
        r.figures.max_wheel_speed_radps <= 48.6 * (1.0 + 1e-6),
        "{}",
        r.figures.max_wheel_speed_radps
    );
    assert!(r.figures.convergence_time_s.is_some());
}

#[test]
fn exchange_beats_no_exchange_over_twenty_seeds() {
    let seeds: Vec<u64> = (1..=20).collect();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let one = sweep(&shipped("paper-sim1"), &seeds, threads).unwrap();
    let two = sweep(&shipped("paper-sim2"), &seeds, threads).unwrap();
    for r in &two.runs {
        assert_eq!(
            (r.assignment_violations, r.proposition_violations, r.collisions),
            (0, 0, 0),
            "seed {}",
            r.seed
        );
    }
    let (c1, c2) = (
        one.convergence_time_s.median.unwrap(),
        two.convergence_time_s.median.unwrap(),
    );
    let (f1, f2) = (
        one.last_freeze_end_s.median.unwrap(),
        two.last_freeze_end_s.median.unwrap(),
    );
    assert!(c2 <= 0.9 * c1, "median convergence: sim2 {c2} vs sim1 {c1}");
    assert!(f2 <= 0.8 * f1, "median last freeze end: sim2 {f2} vs sim1 {f1}");
}

fn faulty(text: &str) -> Scenario {
    let mut s = shipped("paper-sim2");
    let f = Scenario::parse("faulty", text).unwrap();
    s.exchange.net = f.exchange.net;
    s.duration_s = 120.0;
    s
}

#[test]
fn lossy_duplicating_reordering_radio_keeps_ownership_a_permutation() {
    let s = faulty("[exchange]\nloss = 0.3\nduplicate = 0.3\nlatency_s = 0.05\njitter_s = 0.1\n");
    let r = World::new(s).unwrap().run(None).unwrap();
    assert_clean(&r, "lossy radio");
    assert!(r.net.frames_lost > 100 && r.net.frames_duplicated > 100, "{:?}", r.net);
    assert!(
        r.exchange.goal_swaps > 0,
        "exchange still works: {}",
        r.exchange.goal_swaps
    );
    assert!(r.figures.coarse_convergence_time_s.is_some());
}

#[test]
fn limited_radio_range_still_exchanges() {
    let s = faulty("[exchange]\nrange_m = 5.0\n");
    let r = World::new(s).unwrap().run(None).unwrap();
    assert_clean(&r, "range 5 m");
    assert!(r.net.frames_out_of_range > 0);
    assert!(r.exchange.goal_swaps > 10);
}

#[test]
fn reboots_keep_only_flash_and_break_nothing() {
    let mut s = faulty("[exchange]\nloss = 0.1\nlatency_s = 0.02\n");
    s.duration_s = 60.0;
    let mut w = World::new(s).unwrap();
    let mut rng = 12345u64;
    let mut reboots = 0;
    for _ in 0..3000 {
        w.step();
        rng = rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        if (rng >> 33).is_multiple_of(20) {
            w.reboot(((rng >> 40) % 48) as usize);
            reboots += 1;
        }
        assert!(w.check_ownership().is_empty(), "{:?}", w.check_ownership());
    }
    assert!(reboots > 100);
    let r = w.run(None).unwrap();
    assert_clean(&r, "reboots");
    assert_eq!(r.exchange.reboots, reboots);
    assert!(r.exchange.goal_swaps > 10);
}
