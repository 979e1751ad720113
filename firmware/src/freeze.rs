//! The reference freeze of Assumption 2.
//!
//! While robot i is inside the avoidance region of any neighbour (l_ij < R),
//! its reference is frozen: the leader sample it tracks is held and v_l, ω_l
//! are replaced by 0 (text before eq. 19). While it stays inside, the held
//! sample is refreshed every t_u. The step it leaves, it tracks the live
//! leader again.
//!
//! What is held is the *leader* sample, not the goal position: if the robot's
//! goal changes during a freeze (goal exchange), it aims at the new goal's
//! displacement from the held leader at once.

use crate::types::LeaderState;
use protocol::{Duration, Instant};

/// Freeze state: one enum, so no flag can disagree with the data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Freeze {
    /// Tracking the live leader.
    Live,
    /// Tracking a held leader sample.
    Frozen {
        /// The leader as sampled at freeze time or at the last refresh.
        held: LeaderState,
        /// When the held sample is next refreshed (t_u after the last one).
        refresh_at: Instant,
    },
}

impl Freeze {
    /// Advances the freeze by one control step and returns the leader the
    /// controller must track: the live one, or the held one with v_l = ω_l = 0.
    pub fn update(
        &mut self,
        now: Instant,
        in_avoidance_region: bool,
        live: &LeaderState,
        t_u: Duration,
    ) -> LeaderState {
        if !in_avoidance_region {
            // Assumption 2: "If the robot leaves the avoidance area its desired
            // coordinates are immediately updated."
            *self = Freeze::Live;
            return *live;
        }
        let held = match *self {
            Freeze::Frozen { held, refresh_at } if now < refresh_at => held,
            Freeze::Frozen { refresh_at, .. } => {
                // Assumption 2: periodic update every t_u while inside. Keep
                // the refresh grid even if a step was late.
                let mut next = refresh_at + t_u;
                if next <= now {
                    next = now + t_u;
                }
                *self = Freeze::Frozen {
                    held: *live,
                    refresh_at: next,
                };
                *live
            }
            Freeze::Live => {
                *self = Freeze::Frozen {
                    held: *live,
                    refresh_at: now + t_u,
                };
                *live
            }
        };
        LeaderState {
            v_mps: 0.0,
            omega_radps: 0.0,
            ..held
        }
    }

    /// True while the reference is frozen: the signal of the paper's Fig. 5g.
    pub fn is_frozen(&self) -> bool {
        matches!(self, Freeze::Frozen { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leader_at(t_s: f32) -> LeaderState {
        LeaderState {
            x_m: 0.1 * t_s,
            y_m: 0.0,
            theta_rad: 0.0,
            v_mps: 0.1,
            omega_radps: 0.0,
        }
    }

    const T_U: Duration = Duration::from_millis(1000);

    /// An update at `now` (`t_s` seconds) outside the region: the output is
    /// the live leader, and `f` is not frozen.
    fn assert_live_after_update(f: &mut Freeze, now: Instant, t_s: f32) {
        let out = f.update(now, false, &leader_at(t_s), T_U);
        assert_eq!(out, leader_at(t_s));
        assert!(!f.is_frozen());
    }

    #[test]
    fn test_live_outside_region() {
        assert_live_after_update(&mut Freeze::Live, Instant::from_millis(500), 0.5);
    }

    #[test]
    fn test_frozen_holds_and_zeroes_velocities_then_refreshes_every_tu() {
        let mut f = Freeze::Live;
        let t0 = Instant::from_millis(2000);
        let out = f.update(t0, true, &leader_at(2.0), T_U);
        assert!(f.is_frozen());
        assert_eq!((out.x_m, out.v_mps, out.omega_radps), (0.2, 0.0, 0.0));
        // Still inside, 0.99 s later: the held sample is unchanged.
        let out = f.update(Instant::from_millis(2990), true, &leader_at(2.99), T_U);
        assert_eq!(out.x_m, 0.2);
        // t_u after freezing: refreshed to the live sample, still with v_l = 0.
        let out = f.update(Instant::from_millis(3000), true, &leader_at(3.0), T_U);
        assert!((out.x_m - 0.3).abs() < 1e-6 && out.v_mps == 0.0);
        let out = f.update(Instant::from_millis(3500), true, &leader_at(3.5), T_U);
        assert!((out.x_m - 0.3).abs() < 1e-6);
    }

    #[test]
    fn test_leaving_region_updates_at_once() {
        let mut f = Freeze::Live;
        f.update(Instant::from_millis(0), true, &leader_at(0.0), T_U);
        assert_live_after_update(&mut f, Instant::from_millis(10), 0.01);
    }

    #[test]
    fn test_late_step_does_not_refresh_twice() {
        let mut f = Freeze::Live;
        f.update(Instant::from_millis(0), true, &leader_at(0.0), T_U);
        f.update(Instant::from_millis(5000), true, &leader_at(5.0), T_U);
        match f {
            Freeze::Frozen { refresh_at, .. } => assert_eq!(refresh_at, Instant::from_millis(6000)),
            Freeze::Live => panic!("should be frozen"),
        }
    }

    #[test]
    fn test_refresh_keeps_its_grid_after_a_slightly_late_step() {
        // Assumption 2: refreshes every t_u while inside. Frozen at 0 s, the
        // refresh due at 1 s happens at 1.005 s; the next is still due at 2 s.
        let mut f = Freeze::Live;
        f.update(Instant::from_millis(0), true, &leader_at(0.0), T_U);
        let out = f.update(Instant::from_millis(1005), true, &leader_at(1.005), T_U);
        assert!((out.x_m - 0.1005).abs() < 1e-6);
        match f {
            Freeze::Frozen { refresh_at, .. } => assert_eq!(refresh_at, Instant::from_millis(2000)),
            Freeze::Live => panic!("should be frozen"),
        }
        let out = f.update(Instant::from_millis(2000), true, &leader_at(2.0), T_U);
        assert!((out.x_m - 0.2).abs() < 1e-6);
    }
}
