//! The scenarios past the paper: the VFO law against the physical limit
//! (fast-sim2, fast-sim3, still-sim3), and both laws under the stated
//! realistic sensing and wheels (mocap-fast-sim3, host-sim/sim/src/sensing.rs).
//! And large swarms: the parallel control step gives the same run on any
//! number of threads, and a grid swarm far larger than the link's window
//! table runs with the exchange on and no checker firing.

use swarm_sim::fleet::{Fleet, InProcess, Rewind};
use swarm_sim::{RunResult, Scenario, World};
use swarm_tests::shipped;

fn run(s: &Scenario) -> RunResult {
    World::new(s.clone()).unwrap().run(None).unwrap()
}

fn assert_safe(r: &RunResult, what: &str) {
    assert_eq!(r.figures.collisions, 0, "{what}: collisions");
    assert!(
        r.figures.min_pair_distance_m > 0.3,
        "{what}: {}",
        r.figures.min_pair_distance_m
    );
    assert_eq!(r.figures.faults, 0, "{what}: faults");
    assert_eq!(r.exchange.assignment_violations, 0, "{what}");
    assert_eq!(r.exchange.proposition_violations, 0, "{what}");
}

#[test]
fn fast_sim3_converges_within_twice_the_physical_limit() {
    let r = run(&shipped("fast-sim3"));
    assert_safe(&r, "fast-sim3");
    assert!(r.figures.max_wheel_speed_radps <= 48.6 + 1e-3);
    let t = r.figures.convergence_time_s.expect("converges");
    let lb = r.lower_bound.expect("saturated wheels give a top speed").time_s;
    assert!(lb > 10.0, "the bound is the real one (about 15 s), not 0: {lb}");
    assert!(t >= lb, "nothing beats the limit: {t} < {lb}");
    assert!(t <= 2.0 * lb, "{t} s against a limit of {lb} s");
}

#[test]
fn fast_sim2_meets_the_papers_headline() {
    let r = run(&shipped("fast-sim2"));
    assert_safe(&r, "fast-sim2");
    let t = r.figures.convergence_time_s.expect("converges");
    assert!(t < 20.0, "convergence {t} s");
    assert!(r.figures.last_freeze_end_s.expect("robots froze") < 13.0);
}

#[test]
fn still_formation_forms() {
    let s = shipped("still-sim3");
    assert_eq!((s.leader.v_mps, s.leader.omega_radps), (0.0, 0.0));
    let r = run(&s);
    assert_safe(&r, "still-sim3");
    assert!(r.figures.convergence_time_s.is_some(), "{:?}", r.figures);
    assert!(r.figures.final_max_error_m < 0.05);
}

#[test]
fn still_formation_does_not_form_under_eq16() {
    // The weakness the second law removes (issue 12): the paper's law with a
    // still leader stays far from its goals.
    let mut s = shipped("still-sim3");
    s.control.law = firmware::Law::Paper;
    s.duration_s = 60.0;
    let r = run(&s);
    assert!(r.figures.coarse_convergence_time_s.is_none(), "{:?}", r.figures);
}

#[test]
fn realistic_sensing_keeps_both_laws_safe_and_the_vfo_law_fast() {
    let mocap = shipped("mocap-fast-sim3");
    assert!(!mocap.sensing.senses_ideally() && mocap.sensing.wheel_accel_max_radps2 == Some(100.0));
    let noisy = run(&mocap);
    assert_safe(&noisy, "mocap, VFO");
    let ideal = run(&shipped("fast-sim3"));
    let (t_noisy, t_ideal) = (
        noisy.figures.convergence_time_s.expect("converges under noise"),
        ideal.figures.convergence_time_s.unwrap(),
    );
    assert!(t_noisy <= 1.2 * t_ideal, "{t_noisy} s against {t_ideal} s ideal");
    let mut paper = mocap.clone();
    paper.control.law = firmware::Law::Paper;
    assert_safe(&run(&paper), "mocap, eq. (16)");
}

#[test]
fn realistic_sensing_is_reproducible_from_the_seed() {
    let mut s = shipped("mocap-fast-sim3");
    s.duration_s = 5.0;
    let a = swarm_sim::report::Summary::new(&s, &run(&s), 0.0).deterministic_json();
    let b = swarm_sim::report::Summary::new(&s, &run(&s), 0.0).deterministic_json();
    assert_eq!(a, b);
    // And the noise is really there: an ideal run differs.
    let mut ideal = s.clone();
    ideal.sensing = Default::default();
    let c = swarm_sim::report::Summary::new(&ideal, &run(&ideal), 0.0).deterministic_json();
    assert_ne!(a, c);
}

// ----- the exchange over a slow radio (issue 11) -----

#[test]
fn the_start_up_hold_trades_the_goals_before_driving_over_a_100_ms_radio() {
    let held = shipped("paper-sim2-latency100");
    assert!(held.exchange.start_quiet.as_micros() > 0, "the shipped scenario holds");
    let mut driving = held.clone();
    driving.exchange.start_quiet = protocol::Duration::ZERO;
    let (h, d) = (run(&held), run(&driving));
    assert_safe(&h, "held");
    let (ch, cd) = (h.assignment_cost_ratio.unwrap(), d.assignment_cost_ratio.unwrap());
    // Seed 1: about 1.0 and 4.5 times the optimal assignment's total distance.
    assert!(ch < 1.25 && ch < 0.5 * cd, "cost over optimal: held {ch}, driving {cd}");
    assert!(
        h.exchange.swaps.len() > d.exchange.swaps.len(),
        "{} swaps held, {} driving",
        h.exchange.swaps.len(),
        d.exchange.swaps.len()
    );
    let (th, td) = (
        h.figures.convergence_time_s.unwrap(),
        d.figures.convergence_time_s.unwrap(),
    );
    assert!(
        th < 1.1 * td,
        "the hold costs at most 10 % of convergence: {th} s against {td} s"
    );
}

#[test]
fn a_lossy_300_ms_radio_waits_longer_for_quiet_and_gets_a_far_better_assignment_within_the_flash_budget() {
    let patient = shipped("paper-sim2-radio300");
    assert_eq!(
        patient.exchange.start_quiet.as_micros(),
        10_000_000,
        "the shipped quiet time"
    );
    let mut hasty = patient.clone();
    hasty.exchange.start_quiet = protocol::Duration::from_millis(3000);
    hasty.exchange.start_hold_max = protocol::Duration::from_millis(12_000);
    let (p, h) = (run(&patient), run(&hasty));
    assert_safe(&p, "10 s quiet");
    let (cp, ch) = (p.assignment_cost_ratio.unwrap(), h.assignment_cost_ratio.unwrap());
    // Seed 1: about 2.3 and 6.9 times the optimal assignment's total distance.
    assert!(cp < 0.5 * ch, "cost over optimal: 10 s quiet {cp}, 3 s quiet {ch}");
    // Every swap-record write, each boot's first reservation included, over
    // the robots taking part in swaps: at most 3 (seed 1: 2.44).
    let parties = 2 * p.exchange.goal_swaps;
    let writes = p
        .writes
        .writes
        .iter()
        .filter(|w| w.2 == firmware::agent::RecordKind::Swap)
        .count() as u64;
    assert!(
        writes <= 3 * parties,
        "{writes} swap-record writes for {parties} swap parties"
    );
    // The ideal radio's seed 1 converges in 90.0 s; this one in 115.5 s
    // (the median over seeds 1-20 is 1.15 times the ideal radio's).
    let t = p.figures.convergence_time_s.expect("converges");
    assert!(t < 125.0, "converges in {t} s");
}

// ----- large swarms (issue 14) -----

/// `scenarios/grid-10k.toml` at `robots` robots (same density), `duration_s`.
fn grid(robots: usize, duration_s: f64) -> Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/grid-10k.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    swarm_sim::scale::scenario_at("grid-10k", &text, path.parent(), robots, true, duration_s).unwrap()
}

/// `scenarios/grid-10k-local.toml` (the scale benchmark's base) at `robots`
/// robots, `duration_s`.
fn local_grid(robots: usize, duration_s: f64) -> Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/grid-10k-local.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    swarm_sim::scale::scenario_at("grid-10k-local", &text, path.parent(), robots, true, duration_s).unwrap()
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
fn sensing_and_control_on_one_or_two_threads_give_the_same_run_byte_for_byte() {
    let s = grid(400, 3.0);
    assert!(
        s.robots >= swarm_sim::fleet::PARALLEL_CONTROL_MIN && s.robots >= swarm_sim::world::PARALLEL_SENSE_MIN,
        "the parallel paths run"
    );
    let (one, r1) = run_on(1, &s);
    let (two, r2) = run_on(2, &s);
    assert!(!one.is_empty());
    assert!(one == two, "the trace differs between 1 and 2 threads");
    assert_eq!(format!("{:?}", r1.exchange), format!("{:?}", r2.exchange));
    assert_eq!(format!("{:?}", r1.figures), format!("{:?}", r2.figures));
    assert!(!r1.exchange.swaps.is_empty(), "the exchange ran");
}

/// One run of `s` with its agents in a loop on one thread (`serial`) or
/// spread over the pool's threads: the trace's bytes and the result.
fn run_fleet(serial: bool, s: &Scenario) -> (Vec<u8>, RunResult) {
    let world = World::with_fleet(s.clone(), |s, boots| {
        InProcess::boot(s, boots).map(|f| Box::new(if serial { f.serial() } else { f }) as Box<dyn Fleet>)
    })
    .unwrap();
    let mut trace = Vec::new();
    let r = world.run(Some(&mut trace)).unwrap();
    (trace, r)
}

#[test]
fn deliveries_drains_and_control_in_parallel_give_the_serial_run_byte_for_byte() {
    let s = grid(400, 3.0);
    let (serial, r1) = run_fleet(true, &s);
    let (parallel, r2) = run_fleet(false, &s);
    assert!(!serial.is_empty());
    assert!(
        serial == parallel,
        "the trace differs between the serial and the parallel fleet"
    );
    assert_eq!(format!("{:?}", r1.exchange), format!("{:?}", r2.exchange));
    assert_eq!(format!("{:?}", r1.figures), format!("{:?}", r2.figures));
    assert!(
        r1.exchange.swaps.len() > 100,
        "the exchange ran: {} swaps",
        r1.exchange.swaps.len()
    );
}

/// The same comparison while robots are re-flashed mid-run: each wipe gives
/// its robot a new salt and makes its peers start new sessions (their links
/// rotate), so the serial replay learns salts anew, which the checks the
/// parallel drain prepares must leave to the replay (`Env::prepare_checks`).
#[test]
fn robots_wiped_mid_run_leave_the_parallel_fleet_as_the_serial_one() {
    let s = grid(300, 2.0);
    let mut worlds: Vec<World> = [true, false]
        .into_iter()
        .map(|serial| {
            World::with_fleet(s.clone(), |s, boots| {
                InProcess::boot(s, boots).map(|f| Box::new(if serial { f.serial() } else { f }) as Box<dyn Fleet>)
            })
            .unwrap()
        })
        .collect();
    for k in 0..200 {
        for w in worlds.iter_mut() {
            if k % 10 == 5 {
                w.rewind_flash((k * 37) % 300, Rewind::Wipe);
            }
            w.step();
        }
    }
    let [serial, parallel] = [&worlds[0], &worlds[1]];
    assert_eq!(serial.exchange_stats().flash_wipes, 20);
    assert_eq!(
        format!("{:?}", serial.exchange_stats()),
        format!("{:?}", parallel.exchange_stats())
    );
    assert_eq!(serial.plants(), parallel.plants());
    assert_eq!(serial.goal_of(), parallel.goal_of());
}

/// A still formation of hundreds must form, not only the paper's 48
/// (grid-10k's VFO law; under eq. (16) such a grid never does, docs/choices.md),
/// and its time is judged against the physical limit, which is computed at
/// this size (a sparse bottleneck matching, `swarm_sim::limit`).
#[test]
fn a_still_grid_of_400_robots_forms_within_three_times_its_physical_limit() {
    let s = grid(400, 25.0);
    let r = World::new(s).unwrap().run(None).unwrap();
    let lb = r.lower_bound.expect("saturated wheels give a top speed").time_s;
    let t = r.figures.convergence_time_s.expect("the grid forms within 25 s");
    // Seed 1 converges at 2.4x its limit here (and 1000 robots at 2.1x).
    assert!(lb > 1.0 && t < 3.0 * lb, "converged at {t} s, limit {lb} s");
    assert_eq!(r.figures.collisions, 0);
    assert_eq!(
        (r.exchange.assignment_violations, r.exchange.proposition_violations),
        (0, 0)
    );
}

/// The scale benchmark's swarm, whose disorder stays local: its physical
/// limit is the same at 400 and 900 robots (a swarm of 25-robot tiles),
/// each size forms within twice that limit, and its final assignment is
/// within 1.6 times the optimum's cost, as grid-10k's is at 1000 robots.
#[test]
fn a_grid_whose_disorder_is_local_forms_within_twice_a_limit_that_does_not_grow_with_it() {
    let mut limits = Vec::new();
    for robots in [400, 900] {
        let r = World::new(local_grid(robots, 20.0)).unwrap().run(None).unwrap();
        let lb = r.lower_bound.expect("saturated wheels give a top speed").time_s;
        let t = r.figures.convergence_time_s.expect("the grid forms within 20 s");
        // Seed 1: 1.32 times its limit at 400 robots, 1.41 at 1000.
        assert!(lb > 1.0 && t < 2.0 * lb, "{robots}: converged at {t} s, limit {lb} s");
        let cost = r.assignment_cost_ratio.expect("the optimum is computed");
        assert!(cost < 1.6, "{robots}: final cost {cost} times the optimum");
        assert_eq!(r.figures.collisions, 0);
        assert_eq!(
            (r.exchange.assignment_violations, r.exchange.proposition_violations),
            (0, 0)
        );
        limits.push(lb);
    }
    assert!((limits[1] / limits[0] - 1.0).abs() < 0.1, "limits {limits:?}");
}

/// The same grid when every robot hears all the others. With 64 link
/// windows (`firmware::agent::LINK_PEERS` before) a robot heard more peers
/// than it had windows for, the windows churned, and the grid took 5.6
/// times its limit (20.0 s; docs/choices.md); with 256 it takes 3.0.
#[test]
fn a_still_grid_of_400_robots_that_all_hear_each_other_forms_within_four_times_its_physical_limit() {
    let mut s = grid(400, 25.0);
    s.exchange.net.range_m = None;
    let r = World::new(s).unwrap().run(None).unwrap();
    let lb = r.lower_bound.expect("saturated wheels give a top speed").time_s;
    let t = r.figures.convergence_time_s.expect("the grid forms within 25 s");
    assert!(lb > 1.0 && t < 4.0 * lb, "converged at {t} s, limit {lb} s");
    assert_eq!(
        (r.exchange.assignment_violations, r.exchange.proposition_violations),
        (0, 0)
    );
}

/// 2000 robots that each hear about as many: far more peers than link
/// windows, so windows are given up all the time, and no goal is lost or
/// held twice.
#[test]
fn a_grid_of_2000_robots_exchanges_goals_safely_while_giving_up_link_windows() {
    let mut s = grid(2_000, 2.0);
    s.exchange.net.range_m = Some(40.0);
    let mut w = World::new(s).unwrap();
    for _ in 0..200 {
        w.step();
    }
    let evicted: u64 = w.robots().iter().map(|r| u64::from(r.auth_counters().evicted)).sum();
    assert!(evicted > 1_000, "{evicted} windows given up");
    let x = w.exchange_stats();
    assert!(x.goal_swaps > 500, "{} swaps", x.goal_swaps);
    assert_eq!((x.assignment_violations, x.proposition_violations), (0, 0));
    assert!(w.check_ownership().is_empty(), "{:?}", w.check_ownership());
}
