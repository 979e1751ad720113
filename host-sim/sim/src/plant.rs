//! The unicycle of eq. (1), in f64, integrated exactly over a control period
//! with the command held (zero-order hold).
//!
//! With v and ω constant over dt the motion is an arc, and
//! Δx = v·dt·sinc(ω·dt/2)·cos(θ + ω·dt/2), Δy = v·dt·sinc(ω·dt/2)·sin(θ + ω·dt/2),
//! Δθ = ω·dt. This form is exact for every ω, including ω = 0, with no
//! division by ω. Euler integration would add an error of order v·ω·dt² per
//! step that accumulates over a 200 s run.

/// The plant's own differential drive, in f64, built from the scenario's
/// platform. The plant integrates the wheel speeds the firmware sends to its
/// motors through this model, never the firmware's own f32 forward
/// kinematics, so a kinematics bug in the firmware shows in the motion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DiffDrive {
    /// Wheel radius ρ, metres.
    pub wheel_radius_m: f64,
    /// Wheel base b, metres.
    pub wheel_base_m: f64,
}

impl DiffDrive {
    /// The drive of `platform` (the paper's: ρ = 0.01225 m, b = 0.148 m).
    pub fn of(platform: &firmware::Platform) -> Self {
        DiffDrive {
            wheel_radius_m: f64::from(platform.wheel_radius_m),
            wheel_base_m: f64::from(platform.wheel_base_m),
        }
    }

    /// Forward kinematics: v = ρ(ω_R + ω_L)/2 and ω = ρ(ω_R − ω_L)/b, as (v, ω).
    pub fn unicycle(&self, right_radps: f64, left_radps: f64) -> (f64, f64) {
        let v_mps = self.wheel_radius_m * 0.5 * (right_radps + left_radps);
        let omega_radps = self.wheel_radius_m * (right_radps - left_radps) / self.wheel_base_m;
        (v_mps, omega_radps)
    }
}

/// Pose of one simulated robot, global frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantState {
    /// x, metres.
    pub x_m: f64,
    /// y, metres.
    pub y_m: f64,
    /// θ, radians, unwrapped.
    pub theta_rad: f64,
}

/// sin(a)/a, with the Taylor series near 0 where the quotient loses precision.
pub fn sinc(a: f64) -> f64 {
    if a.abs() < 1e-4 { 1.0 - a * a / 6.0 } else { a.sin() / a }
}

impl PlantState {
    /// Advances eq. (1) by `dt_s` with constant `v_mps`, `omega_radps`.
    pub fn advance(&mut self, v_mps: f64, omega_radps: f64, dt_s: f64) {
        let half = 0.5 * omega_radps * dt_s;
        let chord = v_mps * dt_s * sinc(half);
        let mid = self.theta_rad + half;
        self.x_m += chord * mid.cos();
        self.y_m += chord * mid.sin();
        self.theta_rad += omega_radps * dt_s;
    }

    /// Advances by `dt_s` with the wheels of `drive` held at `wheels`.
    pub fn advance_wheels(&mut self, drive: &DiffDrive, wheels: &firmware::Wheels, dt_s: f64) {
        let (v_mps, omega_radps) = drive.unicycle(f64::from(wheels.right_radps), f64::from(wheels.left_radps));
        self.advance(v_mps, omega_radps, dt_s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_straight_line() {
        let mut p = PlantState {
            x_m: 1.0,
            y_m: 2.0,
            theta_rad: std::f64::consts::FRAC_PI_2,
        };
        p.advance(0.5, 0.0, 2.0);
        assert!((p.x_m - 1.0).abs() < 1e-12 && (p.y_m - 3.0).abs() < 1e-12);
    }

    #[test]
    fn test_arc_is_exact_whatever_the_step() {
        // v = 0.1, ω = 0.01: a circle of radius 10 m. After π/ω seconds, the
        // robot is on the far side: (0, 20).
        let t_half = std::f64::consts::PI / 0.01;
        let mut one = PlantState {
            x_m: 0.0,
            y_m: 0.0,
            theta_rad: 0.0,
        };
        one.advance(0.1, 0.01, t_half);
        let mut many = PlantState {
            x_m: 0.0,
            y_m: 0.0,
            theta_rad: 0.0,
        };
        let n = 31416;
        for _ in 0..n {
            many.advance(0.1, 0.01, t_half / n as f64);
        }
        for p in [one, many] {
            assert!(p.x_m.abs() < 1e-9 && (p.y_m - 20.0).abs() < 1e-9, "{p:?}");
        }
    }
}
