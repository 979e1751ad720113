//! The virtual leader of Section 2: constant v_l and ω_l from a start pose,
//! evaluated in closed form so every robot and checker sees the same value at
//! the same instant.

use crate::plant::sinc;
use firmware::LeaderState;

/// Leader start pose and velocities.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Leader {
    /// x_l(0), metres.
    pub x_m: f64,
    /// y_l(0), metres.
    pub y_m: f64,
    /// θ_l(0), radians.
    pub theta_rad: f64,
    /// v_l, metres per second.
    pub v_mps: f64,
    /// ω_l, radians per second.
    pub omega_radps: f64,
}

impl Leader {
    /// Position and heading at time `t_s`: (x, y, θ), exact for the arc.
    pub fn pose_at(&self, t_s: f64) -> (f64, f64, f64) {
        let half = 0.5 * self.omega_radps * t_s;
        let chord = self.v_mps * t_s * sinc(half);
        let mid = self.theta_rad + half;
        (
            self.x_m + chord * mid.cos(),
            self.y_m + chord * mid.sin(),
            self.theta_rad + self.omega_radps * t_s,
        )
    }

    /// The leader state the robots receive at `t_s`, in f32. The heading is
    /// wrapped to [−π, π] before the cast so it keeps its precision on long runs.
    pub fn state_at(&self, t_s: f64) -> LeaderState {
        let (x, y, th) = self.pose_at(t_s);
        let wrapped = th - (2.0 * std::f64::consts::PI) * (th / (2.0 * std::f64::consts::PI)).round();
        LeaderState {
            x_m: x as f32,
            y_m: y as f32,
            theta_rad: wrapped as f32,
            v_mps: self.v_mps as f32,
            omega_radps: self.omega_radps as f32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_paper_leader_circle() {
        let l = Leader {
            x_m: 0.0,
            y_m: 0.0,
            theta_rad: 0.0,
            v_mps: 0.1,
            omega_radps: 0.01,
        };
        let (x, y, th) = l.pose_at(std::f64::consts::PI / 0.01 / 2.0);
        assert!((x - 10.0).abs() < 1e-9 && (y - 10.0).abs() < 1e-9);
        assert!((th - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }
}
