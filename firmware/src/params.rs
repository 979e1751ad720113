//! Gains, radii and platform constants, validated once at construction so the
//! control step never meets a bad parameter.

use crate::vfo::VfoGains;
use core::fmt;
use protocol::Duration;

carried! {
    /// Which tracking law steers the robot.
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub enum Law {
        /// Eq. (16) with gains k1, k2, k3 and Assumption 3 ([`crate::tracking`]).
        Paper,
        /// Vector-field orientation on the APF-corrected error ([`crate::vfo`]).
        Vfo(VfoGains),
    }

    /// Controller parameters (Sections 2 and 4).
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct ControlParams {
        /// k1 of eq. (16): gain on the longitudinal correction E_x.
        pub k1: f32,
        /// k2 of eq. (16): gain on the lateral correction E_y.
        pub k2: f32,
        /// k3 of eq. (16): gain on the orientation error e_θ.
        pub k3: f32,
        /// t_u of Assumption 2: refresh period of a frozen reference.
        pub refresh_period: Duration,
        /// r of eq. (3): collision radius, metres.
        pub collision_radius_m: f32,
        /// R of eq. (3): avoidance radius, metres; R > r.
        pub avoidance_radius_m: f32,
        /// v_t of Assumption 3: minimum linear speed, metres per second.
        pub min_speed_mps: f32,
        /// Where eq. (3) leaves the implementation a choice: for l < r + margin the
        /// APF gradient is held at its value at l = r + margin. See [`crate::apf`].
        pub apf_inner_margin_m: f32,
        /// The tracking law; [`Law::Paper`] in the paper's scenarios.
        pub law: Law,
    }

    /// The differential-drive platform (Section 11).
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct Platform {
        /// Wheel radius, metres. The paper gives a wheel *diameter* of 0.0245 m, so
        /// the radius is 0.01225 m; reading 0.0245 m as the radius would double the
        /// platform's top speed (v = r·ω).
        pub wheel_radius_m: f32,
        /// Distance between the wheels, metres.
        pub wheel_base_m: f32,
        /// ω_max of eq. (42): largest wheel angular speed, radians per second.
        pub wheel_speed_max_radps: f32,
        /// Apply the scaling of eqs. (41)–(43). Off in the paper's Simulations 1 and 2.
        pub saturate: bool,
    }
}

/// A parameter that cannot be used, named.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParamError {
    /// Name of the offending parameter, as in the struct field.
    pub param: &'static str,
    /// What is wrong with it.
    pub reason: &'static str,
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "parameter `{}` {}", self.param, self.reason)
    }
}

impl core::error::Error for ParamError {}

fn positive(param: &'static str, value: f32) -> Result<(), ParamError> {
    if !value.is_finite() {
        return Err(ParamError {
            param,
            reason: "is not a finite number",
        });
    }
    if value <= 0.0 {
        return Err(ParamError {
            param,
            reason: "must be positive",
        });
    }
    Ok(())
}

impl ControlParams {
    /// The settings of the paper's Section 4: k1 = 0.5, k2 = 0.5, k3 = 1.0,
    /// t_u = 1 s, r = 0.3 m, R = 1.2 m; and v_t = 0.01 m/s, which the paper
    /// does not give.
    pub const fn paper() -> Self {
        ControlParams {
            k1: 0.5,
            k2: 0.5,
            k3: 1.0,
            refresh_period: Duration::from_millis(1000),
            collision_radius_m: 0.3,
            avoidance_radius_m: 1.2,
            min_speed_mps: 0.01,
            apf_inner_margin_m: 0.01,
            law: Law::Paper,
        }
    }

    /// The paper's settings with the VFO law and its default gains.
    pub const fn vfo() -> Self {
        let mut p = Self::paper();
        p.law = Law::Vfo(VfoGains::default_gains());
        p
    }

    /// Checks every parameter; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("k1", self.k1)?;
        positive("k2", self.k2)?;
        positive("k3", self.k3)?;
        if self.refresh_period.as_micros() == 0 {
            return Err(ParamError {
                param: "refresh_period",
                reason: "must be positive",
            });
        }
        positive("collision_radius_m", self.collision_radius_m)?;
        positive("avoidance_radius_m", self.avoidance_radius_m)?;
        if self.avoidance_radius_m <= self.collision_radius_m {
            return Err(ParamError {
                param: "avoidance_radius_m",
                reason: "must be greater than collision_radius_m (R > r, eq. 3)",
            });
        }
        positive("min_speed_mps", self.min_speed_mps)?;
        positive("apf_inner_margin_m", self.apf_inner_margin_m)?;
        if self.collision_radius_m + self.apf_inner_margin_m >= self.avoidance_radius_m {
            return Err(ParamError {
                param: "apf_inner_margin_m",
                reason: "must be smaller than avoidance_radius_m - collision_radius_m",
            });
        }
        if let Law::Vfo(g) = self.law {
            positive("vfo.k_p", g.k_p)?;
            positive("vfo.k_a", g.k_a)?;
            positive("vfo.speed_cap_mps", g.speed_cap_mps)?;
            positive("vfo.heading_gate_mps", g.heading_gate_mps)?;
        }
        Ok(())
    }
}

impl Platform {
    /// The paper's platform (Section 11): wheel diameter 0.0245 m, wheel base
    /// 0.148 m, ω_max = 48.6 rad/s.
    pub const fn paper(saturate: bool) -> Self {
        Platform {
            wheel_radius_m: 0.0245 / 2.0,
            wheel_base_m: 0.148,
            wheel_speed_max_radps: 48.6,
            saturate,
        }
    }

    /// Checks every parameter; the error names the first bad one.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("wheel_radius_m", self.wheel_radius_m)?;
        positive("wheel_base_m", self.wheel_base_m)?;
        positive("wheel_speed_max_radps", self.wheel_speed_max_radps)
    }

    /// The top linear speed, ρ·ω_max (both wheels at ω_max), m/s.
    pub fn top_speed_mps(&self) -> f32 {
        self.wheel_radius_m * self.wheel_speed_max_radps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_paper_values_are_valid() {
        assert_eq!(ControlParams::paper().validate(), Ok(()));
        assert_eq!(Platform::paper(true).validate(), Ok(()));
        assert!((Platform::paper(true).wheel_radius_m - 0.01225).abs() < 1e-7);
    }

    #[test]
    fn test_each_bad_parameter_is_named() {
        type Break = fn(&mut ControlParams);
        let cases: [(Break, &str); 9] = [
            (|p| p.k1 = f32::NAN, "k1"),
            (|p| p.k2 = 0.0, "k2"),
            (|p| p.k3 = -1.0, "k3"),
            (|p| p.refresh_period = Duration::ZERO, "refresh_period"),
            (|p| p.collision_radius_m = f32::INFINITY, "collision_radius_m"),
            (|p| p.avoidance_radius_m = 0.3, "avoidance_radius_m"),
            (|p| p.avoidance_radius_m = 0.2, "avoidance_radius_m"),
            (|p| p.min_speed_mps = 0.0, "min_speed_mps"),
            (|p| p.apf_inner_margin_m = 1.0, "apf_inner_margin_m"),
        ];
        for (break_it, name) in cases {
            let mut p = ControlParams::paper();
            break_it(&mut p);
            assert_eq!(p.validate().map_err(|e| e.param), Err(name));
        }
        type BreakVfo = fn(&mut VfoGains);
        let cases: [(BreakVfo, &str); 4] = [
            (|g| g.k_p = 0.0, "vfo.k_p"),
            (|g| g.k_a = f32::NAN, "vfo.k_a"),
            (|g| g.speed_cap_mps = -1.0, "vfo.speed_cap_mps"),
            (|g| g.heading_gate_mps = f32::INFINITY, "vfo.heading_gate_mps"),
        ];
        for (break_it, name) in cases {
            let mut g = VfoGains::default_gains();
            break_it(&mut g);
            let mut p = ControlParams::vfo();
            p.law = Law::Vfo(g);
            assert_eq!(p.validate().map_err(|e| e.param), Err(name));
        }
        assert_eq!(ControlParams::vfo().validate(), Ok(()));
        let mut plat = Platform::paper(true);
        plat.wheel_radius_m = f32::NAN;
        assert_eq!(plat.validate().map_err(|e| e.param), Err("wheel_radius_m"));
        plat = Platform::paper(true);
        plat.wheel_speed_max_radps = 0.0;
        assert_eq!(plat.validate().map_err(|e| e.param), Err("wheel_speed_max_radps"));
    }

    #[test]
    fn test_param_error_names_the_parameter_and_the_reason() {
        let mut p = ControlParams::paper();
        p.k2 = 0.0;
        let e = p.validate().unwrap_err();
        assert_eq!(std::format!("{e}"), std::format!("parameter `k2` {}", e.reason));
        assert!(!e.reason.is_empty());
    }
}
