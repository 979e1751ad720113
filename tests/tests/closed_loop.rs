//! The firmware controller in closed loop with the host's exact plant.

use firmware::{ControlParams, Controller, Platform, Point, Pose, Reference, Sensors};
use protocol::Instant;
use swarm_sim::leader::Leader;
use swarm_sim::plant::PlantState;

/// Tracking errors (5), (6) computed in f64 from the true plant state.
fn errors(p: &PlantState, goal: [f64; 2], theta_l: f64) -> [f64; 3] {
    let (px, py) = (goal[0] - p.x_m, goal[1] - p.y_m);
    let (s, c) = p.theta_rad.sin_cos();
    let mut eth = theta_l - p.theta_rad;
    eth -= (2.0 * std::f64::consts::PI) * (eth / (2.0 * std::f64::consts::PI)).round();
    [c * px + s * py, -s * px + c * py, eth]
}

/// What the controller is given at time `t`: the true plant pose (no
/// neighbours) and the leader with goal displacement `d`, in f32.
fn inputs(plant: &PlantState, leader: &Leader, t: f64, d: [f64; 2]) -> (Sensors, Reference) {
    let sensors = Sensors::new(Pose {
        x_m: plant.x_m as f32,
        y_m: plant.y_m as f32,
        theta_rad: plant.theta_rad as f32,
    });
    let reference = Reference {
        leader: leader.state_at(t),
        displacement: Point {
            x_m: d[0] as f32,
            y_m: d[1] as f32,
        },
    };
    (sensors, reference)
}

#[test]
fn free_space_robot_converges_to_moving_reference() {
    // The result the controller comes from (de Wit et al.): one robot, no
    // neighbours, a leader on a 10 m circle, started 4 m off and facing away.
    let leader = Leader {
        x_m: 0.0,
        y_m: 0.0,
        theta_rad: 0.0,
        v_mps: 0.1,
        omega_radps: 0.01,
    };
    let d = [2.0, -1.0];
    let mut ctl = Controller::new(ControlParams::paper(), Platform::paper(false)).unwrap();
    let mut plant = PlantState {
        x_m: -2.0,
        y_m: 2.0,
        theta_rad: 2.5,
    };
    let dt_s = 0.01;
    let mut last_err = [0.0; 3];
    for k in 0..30_000u64 {
        let t = k as f64 * dt_s;
        let (sensors, reference) = inputs(&plant, &leader, t, d);
        let out = ctl.step(Instant::from_micros(k * 10_000), &sensors, &reference);
        assert!(out.fault.is_none() && !out.frozen);
        plant.advance(out.applied.v_mps as f64, out.applied.omega_radps as f64, dt_s);
        let (lx, ly, lth) = leader.pose_at(t + dt_s);
        last_err = errors(&plant, [lx + d[0], ly + d[1]], lth);
    }
    let pos = (last_err[0].powi(2) + last_err[1].powi(2)).sqrt();
    assert!(pos < 0.01, "position error after 300 s: {pos}");
    assert!(
        last_err[2].abs() < 0.01,
        "orientation error after 300 s: {}",
        last_err[2]
    );
}

#[test]
fn closed_loop_reproduces_error_dynamics_eq7() {
    // Integrate the real controller over the exact plant and compare the
    // numerical derivative of the errors with the right-hand side of eq. (7).
    let leader = Leader {
        x_m: 0.0,
        y_m: 0.0,
        theta_rad: 0.3,
        v_mps: 0.2,
        omega_radps: 0.05,
    };
    let d = [1.0, 0.5];
    let mut ctl = Controller::new(ControlParams::paper(), Platform::paper(false)).unwrap();
    let mut plant = PlantState {
        x_m: -1.5,
        y_m: 1.0,
        theta_rad: -0.7,
    };
    let dt_s = 1e-4;
    let mut checked = 0;
    let mut largest_rate = 0.0f64;
    for k in 0..200_000u64 {
        let t = k as f64 * dt_s;
        let (lx, ly, lth) = leader.pose_at(t);
        let e0 = errors(&plant, [lx + d[0], ly + d[1]], lth);
        let (sensors, reference) = inputs(&plant, &leader, t, d);
        let out = ctl.step(Instant::from_micros(k * 100), &sensors, &reference);
        let (v, w) = (out.applied.v_mps as f64, out.applied.omega_radps as f64);
        plant.advance(v, w, dt_s);
        let (lx1, ly1, lth1) = leader.pose_at(t + dt_s);
        let e1 = errors(&plant, [lx1 + d[0], ly1 + d[1]], lth1);
        if k % 5000 == 0 {
            // Eq. (7) at the midpoint of the step (the command is held).
            let e = [(e0[0] + e1[0]) / 2.0, (e0[1] + e1[1]) / 2.0, (e0[2] + e1[2]) / 2.0];
            let rhs = [
                e[1] * w - v + leader.v_mps * e[2].cos(),
                -e[0] * w + leader.v_mps * e[2].sin(),
                leader.omega_radps - w,
            ];
            for a in 0..3 {
                let fd = (e1[a] - e0[a]) / dt_s;
                assert!(
                    (fd - rhs[a]).abs() < 1e-3 * (1.0 + rhs[a].abs()),
                    "t={t} axis {a}: d/dt {fd} vs eq. (7) {}",
                    rhs[a]
                );
                largest_rate = largest_rate.max(rhs[a].abs());
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 40);
    // Not vacuous: the errors really were moving.
    assert!(largest_rate > 0.5, "{largest_rate}");
}

fn head_on(saturate: bool) -> swarm_sim::RunResult {
    // Two robots driven straight at each other along one line: each one's
    // goal is behind the other. Both share the leader's heading (+x), so
    // robot 0 drives forward and robot 1 reverses into it (v = k1·e_x < 0).
    let tables = format!("[platform]\nsaturate = {saturate}\n[sim]\nduration_s = 120.0\n");
    swarm_tests::head_on(0.0, 0.0, &tables)
}

#[test]
fn head_on_robots_never_come_within_r() {
    for saturate in [false, true] {
        let r = head_on(saturate);
        assert_eq!(r.figures.collisions, 0, "saturate = {saturate}");
        assert!(
            r.figures.min_pair_distance_m > 0.3,
            "saturate = {saturate}: {}",
            r.figures.min_pair_distance_m
        );
        // They did interact: each entered the other's avoidance region.
        assert!(r.figures.min_pair_distance_m < 1.2);
        assert!(r.figures.last_freeze_end_s.is_some());
    }
}

#[test]
fn head_on_with_offset_passes_and_converges() {
    // Slightly offset lanes: the robots get past each other and then track
    // their goals, which move with the leader.
    let r = swarm_tests::head_on(0.2, 0.0, "[sim]\nduration_s = 200.0\n");
    assert_eq!(r.figures.collisions, 0);
    assert!(r.figures.min_pair_distance_m > 0.3);
    assert!(r.figures.coarse_convergence_time_s.is_some(), "{:?}", r.figures);
}
