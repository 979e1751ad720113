//! What the harness measures from outside the robots: convergence, freezes,
//! distances and collisions, wheel speeds. Nothing here reaches into a robot.

/// Running measurements over one run.
#[derive(Debug, Clone)]
pub struct Metrics {
    n: usize,
    collision_radius_m: f64,
    tolerance_m: f64,
    coarse_tolerance_m: f64,
    /// Last sample time at which some robot's error was ≥ the tolerance.
    last_miss_s: Option<f64>,
    last_coarse_miss_s: Option<f64>,
    /// Sample time following each miss: candidate convergence times.
    first_hit_after_miss_s: Option<f64>,
    first_coarse_hit_after_miss_s: Option<f64>,
    last_sample_s: f64,
    was_frozen: Vec<bool>,
    frozen_samples: Vec<u64>,
    control_samples: u64,
    last_freeze_end_s: Option<f64>,
    min_pair_distance_m: f64,
    /// Pairs (i < j) that came within r: a set, not an N × N table, so that
    /// memory grows with the collisions, not with N².
    collided: std::collections::BTreeSet<(usize, usize)>,
    collisions: usize,
    max_wheel_speed_radps: f64,
    last_max_error_m: f64,
    faults: u64,
}

/// Final figures.
#[derive(Debug, Clone, PartialEq)]
pub struct Figures {
    /// Earliest t after which every robot stays within the tolerance.
    pub convergence_time_s: Option<f64>,
    /// The same at the coarse tolerance.
    pub coarse_convergence_time_s: Option<f64>,
    /// When the last freeze ended (None: no robot ever froze).
    pub last_freeze_end_s: Option<f64>,
    /// Robots still frozen at the end.
    pub robots_frozen_at_end: usize,
    /// Mean over robots of the fraction of control steps spent frozen.
    pub frozen_fraction: f64,
    /// Smallest distance between any two robots at any sample.
    pub min_pair_distance_m: f64,
    /// Pairs that ever came within r.
    pub collisions: usize,
    /// Largest |ω_R|, |ω_L| sent to any motor.
    pub max_wheel_speed_radps: f64,
    /// Largest position error at the last sample.
    pub final_max_error_m: f64,
    /// Control steps that ended in a fault (motors stopped).
    pub faults: u64,
}

impl Metrics {
    /// Measurements for `n` robots.
    pub fn new(n: usize, collision_radius_m: f64, tolerance_m: f64, coarse_tolerance_m: f64) -> Self {
        Metrics {
            n,
            collision_radius_m,
            tolerance_m,
            coarse_tolerance_m,
            last_miss_s: None,
            last_coarse_miss_s: None,
            first_hit_after_miss_s: Some(0.0),
            first_coarse_hit_after_miss_s: Some(0.0),
            last_sample_s: 0.0,
            was_frozen: vec![false; n],
            frozen_samples: vec![0; n],
            control_samples: 0,
            last_freeze_end_s: None,
            min_pair_distance_m: f64::INFINITY,
            collided: std::collections::BTreeSet::new(),
            collisions: 0,
            max_wheel_speed_radps: 0.0,
            last_max_error_m: 0.0,
            faults: 0,
        }
    }

    /// One pair distance at a sample (i < j).
    #[inline]
    pub fn pair(&mut self, i: usize, j: usize, distance_m: f64) {
        if distance_m < self.min_pair_distance_m {
            self.min_pair_distance_m = distance_m;
        }
        if distance_m < self.collision_radius_m && self.collided.insert((i, j)) {
            self.collisions += 1;
        }
    }

    /// [`Self::pair`] from the squared distance, taking the square root only
    /// when the pair could set the closest approach or collide: most pairs
    /// cannot, and the root is most of a pair's cost. The margin keeps the
    /// test conservative under rounding, so the result is `pair`'s exactly
    /// (a NaN distance, which `pair` ignores, is skipped).
    #[inline]
    pub fn pair_squared(&mut self, i: usize, j: usize, distance2_m2: f64) {
        if distance2_m2 <= self.pair_threshold_m2() {
            self.pair(i, j, distance2_m2.sqrt());
        }
    }

    /// The squared distance above which a pair changes nothing: a caller
    /// scanning many pairs may hold it and call [`Self::pair`] only below it
    /// (refreshing it after each call), as [`Self::pair_squared`] does.
    #[inline]
    pub fn pair_threshold_m2(&self) -> f64 {
        let t = self.min_pair_distance_m.max(self.collision_radius_m);
        t * t * (1.0 + 1e-9)
    }

    /// The closest approach so far (+∞ before any pair was measured).
    pub fn min_pair_distance_m(&self) -> f64 {
        self.min_pair_distance_m
    }

    /// The largest position error over robots at sample time `t_s`.
    pub fn errors(&mut self, t_s: f64, max_error_m: f64) {
        self.last_sample_s = t_s;
        self.last_max_error_m = max_error_m;
        track(
            max_error_m,
            self.tolerance_m,
            t_s,
            &mut self.last_miss_s,
            &mut self.first_hit_after_miss_s,
        );
        track(
            max_error_m,
            self.coarse_tolerance_m,
            t_s,
            &mut self.last_coarse_miss_s,
            &mut self.first_coarse_hit_after_miss_s,
        );
    }

    /// One robot's control step at `t_s`.
    pub fn control(&mut self, robot: usize, t_s: f64, frozen: bool, wheel_abs_radps: f64, fault: bool) {
        if robot == 0 {
            self.control_samples += 1;
        }
        if let (Some(was), Some(count)) = (self.was_frozen.get_mut(robot), self.frozen_samples.get_mut(robot)) {
            if *was && !frozen {
                self.last_freeze_end_s = Some(t_s);
            }
            *was = frozen;
            *count += frozen as u64;
        }
        if wheel_abs_radps > self.max_wheel_speed_radps {
            self.max_wheel_speed_radps = wheel_abs_radps;
        }
        self.faults += fault as u64;
    }

    /// The figures, with `end_s` the end of the run.
    pub fn figures(&self, end_s: f64) -> Figures {
        let frozen_at_end = self.was_frozen.iter().filter(|f| **f).count();
        let steps = self.control_samples.max(1) as f64;
        Figures {
            convergence_time_s: self.first_hit_after_miss_s,
            coarse_convergence_time_s: self.first_coarse_hit_after_miss_s,
            last_freeze_end_s: if frozen_at_end > 0 {
                Some(end_s)
            } else {
                self.last_freeze_end_s
            },
            robots_frozen_at_end: frozen_at_end,
            frozen_fraction: self.frozen_samples.iter().map(|&c| c as f64 / steps).sum::<f64>() / self.n.max(1) as f64,
            min_pair_distance_m: self.min_pair_distance_m,
            collisions: self.collisions,
            max_wheel_speed_radps: self.max_wheel_speed_radps,
            final_max_error_m: self.last_max_error_m,
            faults: self.faults,
        }
    }
}

/// Convergence bookkeeping: after a miss at t, the candidate convergence time is
/// unknown until the next sample within tolerance.
fn track(err: f64, tol: f64, t_s: f64, last_miss: &mut Option<f64>, first_hit: &mut Option<f64>) {
    if err >= tol {
        *last_miss = Some(t_s);
        *first_hit = None;
    } else if first_hit.is_none() {
        *first_hit = Some(t_s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_convergence_is_first_time_after_last_miss() {
        let mut m = Metrics::new(1, 0.3, 0.05, 0.5);
        for (t, e) in [(0.0, 1.0), (1.0, 0.01), (2.0, 0.06), (3.0, 0.04), (4.0, 0.01)] {
            m.errors(t, e);
        }
        let f = m.figures(4.0);
        assert_eq!(f.convergence_time_s, Some(3.0));
        assert_eq!(f.coarse_convergence_time_s, Some(1.0));
        m.errors(5.0, 0.07);
        assert_eq!(m.figures(5.0).convergence_time_s, None);
    }

    #[test]
    fn test_collisions_count_pairs_once() {
        let mut m = Metrics::new(3, 0.3, 0.05, 0.5);
        m.pair(0, 1, 0.2);
        m.pair(0, 1, 0.1);
        m.pair(1, 2, 0.5);
        let f = m.figures(1.0);
        assert_eq!(f.collisions, 1);
        assert_eq!(f.min_pair_distance_m, 0.1);
    }

    #[test]
    fn test_pair_squared_records_what_pair_records() {
        // Squared distances around both thresholds (r = 0.3 m, and the
        // closest approach so far) and far away, in an order that moves the
        // closest approach down past r and then tries to undercut it by ulps.
        let d2s = [
            25.0,
            0.0961,
            0.09,
            f64::from_bits(0.09f64.to_bits() + 1),
            0.0081,
            0.01,
            0.01,
        ];
        let (mut a, mut b) = (Metrics::new(9, 0.3, 0.05, 0.5), Metrics::new(9, 0.3, 0.05, 0.5));
        let mut last = 0.0f64;
        for (k, d2) in d2s.iter().chain(&[f64::from_bits(0.0081f64.to_bits() - 1)]).enumerate() {
            a.pair(k, k + 1, d2.sqrt());
            b.pair_squared(k, k + 1, *d2);
            let (fa, fb) = (a.figures(1.0), b.figures(1.0));
            assert_eq!(fa.collisions, fb.collisions, "after {d2}");
            assert_eq!(fa.min_pair_distance_m.to_bits(), fb.min_pair_distance_m.to_bits());
            last = fb.min_pair_distance_m;
        }
        assert!(last < 0.09, "{last}");
    }

    #[test]
    fn test_last_freeze_end() {
        let mut m = Metrics::new(2, 0.3, 0.05, 0.5);
        m.control(0, 0.0, true, 0.0, false);
        m.control(1, 0.0, false, 0.0, false);
        m.control(0, 1.0, false, 0.0, false);
        m.control(1, 1.0, true, 0.0, false);
        m.control(0, 2.0, false, 0.0, false);
        m.control(1, 2.0, false, 0.0, false);
        let f = m.figures(2.0);
        assert_eq!(f.last_freeze_end_s, Some(2.0));
        assert_eq!(f.robots_frozen_at_end, 0);
        assert!((f.frozen_fraction - (1.0 / 3.0)).abs() < 1e-12);
    }
}
