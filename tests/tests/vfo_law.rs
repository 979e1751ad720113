//! The VFO law (`firmware::vfo`, `control.law = "vfo"`) in closed loop with
//! the host's exact plant: its stated error dynamics, free-space convergence
//! to a moving and to a still reference, convergence while frozen, and
//! head-on pairs.

use firmware::{ControlParams, Controller, Law, Platform, Point, Pose, Reference, Sensors};
use protocol::{Duration, Instant};
use swarm_sim::leader::Leader;
use swarm_sim::plant::PlantState;

const DT_S: f64 = 0.01;

fn vfo() -> ControlParams {
    ControlParams::vfo()
}

fn k_p() -> f64 {
    match vfo().law {
        Law::Vfo(g) => g.k_p as f64,
        Law::Paper => unreachable!(),
    }
}

fn sensors(plant: &PlantState, neighbours: &[[f32; 2]]) -> Sensors {
    let mut s = Sensors::new(Pose {
        x_m: plant.x_m as f32,
        y_m: plant.y_m as f32,
        theta_rad: plant.theta_rad as f32,
    });
    for n in neighbours {
        s.neighbours.insert(s.pose.position(), Point { x_m: n[0], y_m: n[1] });
    }
    s
}

fn reference(leader: &Leader, t_s: f64, d: [f64; 2]) -> Reference {
    Reference {
        leader: leader.state_at(t_s),
        displacement: Point {
            x_m: d[0] as f32,
            y_m: d[1] as f32,
        },
    }
}

/// One robot, no neighbours, run for `seconds`; returns the position error
/// every control step.
fn free_space(
    params: ControlParams,
    saturate: bool,
    leader: Leader,
    d: [f64; 2],
    start: PlantState,
    seconds: f64,
) -> Vec<f64> {
    let mut ctl = Controller::new(params, Platform::paper(saturate)).unwrap();
    let mut plant = start;
    let mut errs = Vec::new();
    for k in 0..(seconds / DT_S) as u64 {
        let t = k as f64 * DT_S;
        let out = ctl.step(
            Instant::from_micros(k * 10_000),
            &sensors(&plant, &[]),
            &reference(&leader, t, d),
        );
        assert!(out.fault.is_none() && !out.frozen);
        assert!(!saturate || out.wheels.max_abs_radps() <= 48.6 + 1e-3);
        plant.advance(out.applied.v_mps as f64, out.applied.omega_radps as f64, DT_S);
        let (lx, ly, _) = leader.pose_at(t + DT_S);
        errs.push(((lx + d[0] - plant.x_m).powi(2) + (ly + d[1] - plant.y_m).powi(2)).sqrt());
    }
    errs
}

const CIRCLE: Leader = Leader {
    x_m: 0.0,
    y_m: 0.0,
    theta_rad: 0.0,
    v_mps: 0.1,
    omega_radps: 0.01,
};

const STILL: Leader = Leader {
    x_m: 0.0,
    y_m: 0.0,
    theta_rad: 0.0,
    v_mps: 0.0,
    omega_radps: 0.0,
};

#[test]
fn vfo_free_space_converges_to_moving_reference_faster_than_eq16() {
    // The start of closed_loop.rs's eq. (16) test: 4 m off, facing away.
    let start = PlantState {
        x_m: -2.0,
        y_m: 2.0,
        theta_rad: 2.5,
    };
    let within = |errs: &[f64]| {
        errs.iter()
            .rposition(|&e| e >= 0.05)
            .map_or(0.0, |k| (k + 1) as f64 * DT_S)
    };
    for saturate in [false, true] {
        let vfo_errs = free_space(vfo(), saturate, CIRCLE, [2.0, -1.0], start, 60.0);
        let paper_errs = free_space(ControlParams::paper(), saturate, CIRCLE, [2.0, -1.0], start, 60.0);
        let last = *vfo_errs.last().unwrap();
        assert!(last < 1e-3, "saturate {saturate}: VFO error after 60 s {last}");
        // 4.5 m at 0.595 m/s is 7.6 s; allow the turn and the final approach.
        let t_vfo = within(&vfo_errs);
        assert!(t_vfo < 15.0, "saturate {saturate}: within 0.05 m after {t_vfo} s");
        assert!(
            t_vfo < within(&paper_errs),
            "saturate {saturate}: VFO {t_vfo} s, eq. (16) {} s",
            within(&paper_errs)
        );
    }
}

#[test]
fn vfo_free_space_converges_to_still_reference_from_any_heading() {
    // Goal ahead, to the side and behind; eq. (16) has no lateral action at
    // v_l = 0 and does not get there (issue 12), the VFO law must.
    for theta in [0.0, 1.0, 2.0, 3.1, -1.5, -3.0] {
        let start = PlantState {
            x_m: 0.0,
            y_m: 0.0,
            theta_rad: theta,
        };
        let errs = free_space(vfo(), true, STILL, [3.0, 2.0], start, 30.0);
        let last = *errs.last().unwrap();
        assert!(last < 0.01, "θ0 = {theta}: error after 30 s {last}");
    }
}

#[test]
fn vfo_closed_loop_position_error_falls_at_k_p() {
    // Below the speed cap and with the heading on the field, the module doc
    // states ė = −k_p·e whatever v_l. Start on the goal's line, facing it,
    // 0.6 m behind a moving goal (|h| < 1 m/s): after the heading settles the
    // error must fall by e^(−k_p) each second, within 3 %.
    for leader in [CIRCLE, STILL] {
        let start = PlantState {
            x_m: 1.4,
            y_m: 0.0,
            theta_rad: 0.0,
        };
        let errs = free_space(vfo(), false, leader, [2.0, 0.0], start, 4.0);
        let at = |t: f64| errs[(t / DT_S) as usize - 1];
        for t in [1.0, 2.0] {
            let ratio = at(t + 1.0) / at(t);
            let expected = (-k_p()).exp();
            assert!(
                (ratio - expected).abs() < 0.03 * expected,
                "v_l = {}: e({})/e({t}) = {ratio}, e^(−k_p) = {expected}",
                leader.v_mps,
                t + 1.0
            );
        }
    }
}

#[test]
fn vfo_converges_while_the_reference_is_frozen() {
    // A still neighbour 0.9 m from the robot keeps it inside R (frozen), with
    // t_u so long that the held reference never refreshes, while the leader
    // runs on. The robot must settle where the corrected error E of eq. (15)
    // vanishes, on the held goal pushed out by the APF.
    let mut params = vfo();
    params.refresh_period = Duration::from_millis(1_000_000);
    let mut ctl = Controller::new(params, Platform::paper(true)).unwrap();
    let mut plant = PlantState {
        x_m: 0.0,
        y_m: 0.0,
        theta_rad: 2.0,
    };
    let neighbour = [[0.9f32, 0.0]];
    let mut last = None;
    for k in 0..3000u64 {
        let t = k as f64 * DT_S;
        let out = ctl.step(
            Instant::from_micros(k * 10_000),
            &sensors(&plant, &neighbour),
            &reference(&CIRCLE, t, [0.5, 0.8]),
        );
        assert!(out.fault.is_none());
        plant.advance(out.applied.v_mps as f64, out.applied.omega_radps as f64, DT_S);
        last = Some(out);
    }
    let out = last.unwrap();
    assert!(out.frozen, "still inside R of the neighbour");
    assert!(out.nearest_neighbour_m > 0.3);
    let e = out.correction.norm();
    assert!(e < 0.01, "corrected error while frozen after 30 s: {e}");
}

// Robot 1 faces robot 0, about -x: 3.14159 rad as the scenario always said.
#[allow(clippy::approx_constant)]
fn head_on(law: &str, offset_m: f64, saturate: bool) -> swarm_sim::RunResult {
    let tables = format!("[control]\nlaw = \"{law}\"\n[platform]\nsaturate = {saturate}\n[sim]\nduration_s = 120.0\n");
    swarm_tests::head_on(offset_m, 3.14159, &tables)
}

#[test]
fn vfo_head_on_robots_never_come_within_r() {
    for offset in [0.0, 0.05, 0.2] {
        for saturate in [false, true] {
            let r = head_on("vfo", offset, saturate);
            assert_eq!(r.figures.collisions, 0, "offset {offset}, saturate {saturate}");
            assert!(
                r.figures.min_pair_distance_m > 0.3,
                "offset {offset}, saturate {saturate}: {}",
                r.figures.min_pair_distance_m
            );
            assert!(r.figures.min_pair_distance_m < 1.2, "they did meet");
        }
    }
}

#[test]
fn vfo_head_on_with_offset_passes_and_converges() {
    let r = head_on("vfo", 0.2, true);
    assert!(r.figures.convergence_time_s.is_some(), "{:?}", r.figures);
}
