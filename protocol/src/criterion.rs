//! The goal-switching function σ of the paper: eq. (32) for n = 2 and its
//! generalisation eq. (40) for any exponent n (Section 8).
//!
//! Notation as in Section 5: robot `k` holds goal `m`, robot `l` holds goal
//! `n`, and `p_ij = goal_i − position_j` (eq. 32, "where p_ij = …"). σ = 1 means
//! exchanging the two goals (eq. 33) lowers the criterion; for n = 2 that is a
//! strict decrease of the Lyapunov-like function (20) (Proposition 2) and of the
//! sum of squared position errors (Proposition 3).
//!
//! ```
//! use protocol::criterion::swap_helps;
//! // Fig. 7: two robots with crossing assignments of equal length.
//! let (r1, r2) = ([0.0, 0.0], [0.0, 2.0]);
//! let (g1, g2) = ([2.0, 0.0], [2.0, 2.0]);
//! // R1 holds G2 and R2 holds G1: the swap helps under both criteria.
//! assert!(swap_helps(2, r1, g2, r2, g1));
//! assert!(swap_helps(1, r1, g2, r2, g1));
//! ```

/// Eq. (40) (and eq. (32) when `exponent_n == 2`): σ = 1, returned as `true`,
/// when ‖p_mk‖ⁿ + ‖p_nl‖ⁿ > ‖p_nk‖ⁿ + ‖p_ml‖ⁿ, with strict inequality so that
/// a tie never triggers an exchange (the paper's "0 otherwise").
///
/// Any non-finite coordinate gives `false`: a goal exchange is never made on
/// bad data. If a power overflows to infinity on both sides the comparison is
/// also `false`, which is the safe answer (no exchange).
#[inline]
pub fn sigma(exponent_n: u8, p_mk: [f32; 2], p_nl: [f32; 2], p_nk: [f32; 2], p_ml: [f32; 2]) -> bool {
    if !all_finite([p_mk, p_nl, p_nk, p_ml]) {
        return false;
    }
    // Eq. (40), left-hand side: the criterion for the current assignment (31).
    let current = norm_pow(p_mk, exponent_n) + norm_pow(p_nl, exponent_n);
    // Eq. (40), right-hand side: the criterion after the exchange (35).
    let swapped = norm_pow(p_nk, exponent_n) + norm_pow(p_ml, exponent_n);
    current > swapped
}

/// σ of eq. (40) from positions: robot `k` at `pos_k` holds goal `m` at
/// `goal_m`, robot `l` at `pos_l` holds goal `n` at `goal_n`. `true` when
/// exchanging the goals lowers the criterion.
pub fn swap_helps(exponent_n: u8, pos_k: [f32; 2], goal_m: [f32; 2], pos_l: [f32; 2], goal_n: [f32; 2]) -> bool {
    // Eq. (32): p_ij = [x̄_id − x_j, ȳ_id − y_j]ᵀ, goal i minus position of robot j.
    let p_mk = difference(goal_m, pos_k);
    let p_nl = difference(goal_n, pos_l);
    let p_nk = difference(goal_n, pos_k);
    let p_ml = difference(goal_m, pos_l);
    sigma(exponent_n, p_mk, p_nl, p_nk, p_ml)
}

/// How much exchanging the goals would lower criterion (40): its left-hand
/// side minus its right-hand side, in mⁿ, for robot `k` at `pos_k` holding
/// goal `m` at `goal_m` and robot `l` at `pos_l` holding goal `n` at
/// `goal_n`. Positive exactly when [`swap_helps`] is true for finite inputs;
/// non-finite data gives negative infinity, never a candidate. Used to rank
/// partners before proposing (`firmware::agent`); the decision itself is
/// always [`swap_helps`] at its instant.
///
/// A robot of a dense swarm works this out for every beacon it weighs, tens
/// of millions of times a simulated second at 10 000 robots, hence inline
/// and branch-light.
#[inline]
pub fn gain(exponent_n: u8, pos_k: [f32; 2], goal_m: [f32; 2], pos_l: [f32; 2], goal_n: [f32; 2]) -> f32 {
    let p_mk = difference(goal_m, pos_k);
    let p_nl = difference(goal_n, pos_l);
    let p_nk = difference(goal_n, pos_k);
    let p_ml = difference(goal_m, pos_l);
    if !all_finite([p_mk, p_nl, p_nk, p_ml]) {
        return f32::NEG_INFINITY;
    }
    // Eq. (40): the current assignment's criterion (31) minus the exchanged one's (35).
    let g = (norm_pow(p_mk, exponent_n) + norm_pow(p_nl, exponent_n))
        - (norm_pow(p_nk, exponent_n) + norm_pow(p_ml, exponent_n));
    if g.is_nan() { f32::NEG_INFINITY } else { g }
}

/// `a − b`, component-wise.
fn difference(a: [f32; 2], b: [f32; 2]) -> [f32; 2] {
    let [ax, ay] = a;
    let [bx, by] = b;
    [ax - bx, ay - by]
}

/// Every coordinate finite: one test of all eight, with no early exit
/// (`&`, not `&&`), which the common all-finite case does not need.
#[inline]
fn all_finite(ps: [[f32; 2]; 4]) -> bool {
    let [[a, b], [c, d], [e, f], [g, h]] = ps;
    a.is_finite()
        & b.is_finite()
        & c.is_finite()
        & d.is_finite()
        & e.is_finite()
        & f.is_finite()
        & g.is_finite()
        & h.is_finite()
}

/// ‖p‖ⁿ, the term of eq. (40). Computed from ‖p‖² so that the paper's n = 2
/// (eq. 32) needs no square root and is exact up to one rounding per
/// operation; odd n multiply in one square root.
#[inline]
fn norm_pow(p: [f32; 2], exponent_n: u8) -> f32 {
    let [x, y] = p;
    let squared = x * x + y * y;
    if exponent_n == 2 {
        // The paper's n, the hot case: what the general path below gives,
        // without its tests.
        return squared;
    }
    // ‖p‖^(2h) for h = ⌊n/2⌋ by repeated multiplication: n ≤ 255, so bounded.
    // It starts from ‖p‖² itself (1 · x is x, to the bit).
    let h = exponent_n / 2;
    let mut power = if h == 0 { 1.0_f32 } else { squared };
    for _ in 1..h {
        power *= squared;
    }
    if exponent_n % 2 == 1 {
        power *= libm::sqrtf(squared);
    }
    power
}

#[cfg(test)]
mod tests {
    use super::*;

    // Fig. 7 (Section 8): R1 and R2 equally far from their goals, the initial
    // assignment (dashed arrows) crosses, the exchange gives parallel paths.
    const FIG7_R1: [f32; 2] = [0.0, 0.0];
    const FIG7_R2: [f32; 2] = [0.0, 2.0];
    const FIG7_G1: [f32; 2] = [2.0, 0.0];
    const FIG7_G2: [f32; 2] = [2.0, 2.0];

    #[test]
    fn test_gain_is_the_drop_of_eq40_and_agrees_with_sigma() {
        // Fig. 7: both crossing paths are √8 long, both parallel ones 2.
        assert_eq!(gain(2, FIG7_R1, FIG7_G2, FIG7_R2, FIG7_G1), 8.0 + 8.0 - 4.0 - 4.0);
        assert_eq!(gain(2, FIG7_R1, FIG7_G1, FIG7_R2, FIG7_G2), -8.0);
        let pts = [-3.0f32, -0.5, 0.0, 0.25, 2.0, 7.5];
        for n in [1, 2, 3] {
            for &a in &pts {
                for &b in &pts {
                    for &c in &pts {
                        let (k, m, l, g) = ([a, b], [b, c], [c, a], [a + c, b]);
                        assert_eq!(
                            gain(n, k, m, l, g) > 0.0,
                            swap_helps(n, k, m, l, g),
                            "{n} {k:?} {m:?} {l:?} {g:?}"
                        );
                    }
                }
            }
        }
        assert_eq!(gain(2, [f32::NAN, 0.0], FIG7_G2, FIG7_R2, FIG7_G1), f32::NEG_INFINITY);
        assert_eq!(
            gain(255, [1e30, 0.0], [-1e30, 0.0], [1e30, 1.0], [-1e30, 1.0]),
            f32::NEG_INFINITY
        );
    }

    #[test]
    fn test_fig7_crossing_assignment_swaps_for_n1_and_n2() {
        // Initially R1 holds G2 and R2 holds G1 (crossing, both of length √8).
        assert!(swap_helps(1, FIG7_R1, FIG7_G2, FIG7_R2, FIG7_G1));
        assert!(swap_helps(2, FIG7_R1, FIG7_G2, FIG7_R2, FIG7_G1));
    }

    #[test]
    fn test_fig7_parallel_assignment_is_kept_for_n1_and_n2() {
        // After the exchange neither criterion asks to swap back: the
        // assignment is optimal for both (no oscillation).
        assert!(!swap_helps(1, FIG7_R1, FIG7_G1, FIG7_R2, FIG7_G2));
        assert!(!swap_helps(2, FIG7_R1, FIG7_G1, FIG7_R2, FIG7_G2));
    }

    /// Fig. 8: robots and goals on one line, in the order R2, R1, G2, G1, at
    /// unit spacing along `dir`. R1 holds G2 (length 1) and sits on the path of
    /// R2, which holds G1 (length 3). Swapped: lengths 2 and 2.
    fn fig8(dir: [f32; 2]) -> ([f32; 2], [f32; 2], [f32; 2], [f32; 2]) {
        let at = |t: f32| [dir[0] * t, dir[1] * t];
        (at(1.0), at(0.0), at(3.0), at(2.0)) // (R1, R2, G1, G2)
    }

    #[test]
    fn test_fig8_collinear_swaps_for_n2_only() {
        // Along x, and along the 3-4-5 diagonal so every norm is exact in f32.
        for dir in [[1.0, 0.0], [3.0, 4.0]] {
            let (r1, r2, g1, g2) = fig8(dir);
            // n = 1: 1 + 3 = 2 + 2, the sums are equal, so no swap (strict >).
            assert!(!swap_helps(1, r1, g2, r2, g1), "n = 1 must be indifferent");
            // n = 2: 1 + 9 > 4 + 4, the quadratic criterion swaps.
            assert!(swap_helps(2, r1, g2, r2, g1), "n = 2 must swap");
            // n = 1 is also indifferent to swapping back; n = 2 is not.
            assert!(!swap_helps(1, r1, g1, r2, g2));
            assert!(!swap_helps(2, r1, g1, r2, g2));
        }
    }

    /// Points on a circle of `radius_m` around `centre`, for region tests.
    fn circle(centre: [f32; 2], radius_m: f32) -> impl Iterator<Item = [f32; 2]> {
        (0..16).map(move |i| {
            let angle = i as f32 * core::f32::consts::TAU / 16.0;
            [
                centre[0] + radius_m * libm::cosf(angle),
                centre[1] + radius_m * libm::sinf(angle),
            ]
        })
    }

    #[test]
    fn test_fig9_robot_at_own_goal_swaps_for_n2_in_region_behind_it() {
        // R1 sits exactly on G2, its goal; G1 is assigned to R2. For n = 2 the
        // swap holds iff (G1 − G2)·(R2 − G2) < 0, i.e. R2 behind R1 as seen from
        // G1 (expand eq. 40); we sample a disc inside that region.
        let (g1, g2) = ([2.0, 0.0], [0.0, 0.0]);
        let r1 = g2;
        for r2 in circle([-1.5, 0.3], 1.0).chain([[-1.5, 0.3]]) {
            assert!(swap_helps(2, r1, g2, r2, g1), "n = 2 swaps for R2 at {r2:?}");
            // n = 1 never swaps here (triangle inequality): R2 may then have to
            // pass R1, the collision interaction the paper points out.
            assert!(!swap_helps(1, r1, g2, r2, g1), "n = 1 keeps R2 at {r2:?}");
        }
        // In front of R1 (towards G1) the quadratic criterion keeps the assignment.
        for r2 in circle([3.0, 0.5], 0.5) {
            assert!(!swap_helps(2, r1, g2, r2, g1));
        }
    }

    #[test]
    fn test_fig10_robot_on_others_goal_n1_swaps_n2_keeps_two_short_paths() {
        // The opposite situation: R1 stands on G1, which is R2's goal, and R1
        // holds G2. n = 1 swaps (R1 stays, R2 drives the long way to G2); n = 2
        // keeps two shorter paths instead of one long one.
        let (g1, g2) = ([0.0, 0.0], [2.0, 0.0]);
        let r1 = g1;
        for r2 in circle([-1.5, 0.3], 1.0) {
            assert!(swap_helps(1, r1, g2, r2, g1), "n = 1 swaps for R2 at {r2:?}");
            assert!(!swap_helps(2, r1, g2, r2, g1), "n = 2 keeps R2 at {r2:?}");
        }
    }

    #[test]
    fn test_sigma_is_strict_on_ties() {
        let p = [1.0, 1.0];
        for n in [0, 1, 2, 3, 7] {
            assert!(!sigma(n, p, p, p, p));
        }
    }

    #[test]
    fn test_sigma_rejects_non_finite_input() {
        let big = [10.0, 0.0];
        let small = [0.0, 0.0];
        assert!(sigma(2, big, big, small, small));
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            assert!(!sigma(2, [bad, 0.0], big, small, small));
            assert!(!sigma(2, big, big, [0.0, bad], small));
            assert!(!swap_helps(2, [bad, 0.0], big, small, small));
        }
    }

    #[test]
    fn test_any_one_non_finite_coordinate_is_never_a_swap_nor_a_gain() {
        // A swap that helps by far, so that only the bad coordinate can stop it.
        let ps = [[10.0f32, 0.0], [10.0, 0.0], [0.0, 0.0], [0.0, 0.0]];
        assert!(sigma(2, ps[0], ps[1], ps[2], ps[3]));
        let (k, m, l, g) = ([0.0f32, 0.0], [10.0, 0.0], [10.0, 0.0], [0.0, 0.0]);
        assert!(gain(2, k, m, l, g) > 0.0);
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            for n in [1, 2, 3] {
                for slot in 0..8 {
                    let mut q = ps;
                    q[slot / 2][slot % 2] = bad;
                    assert!(!sigma(n, q[0], q[1], q[2], q[3]), "sigma, {bad} at {slot}, n = {n}");
                    let mut r = [k, m, l, g];
                    r[slot / 2][slot % 2] = bad;
                    assert_eq!(
                        gain(n, r[0], r[1], r[2], r[3]),
                        f32::NEG_INFINITY,
                        "gain, {bad} at {slot}, n = {n}"
                    );
                }
            }
        }
    }

    #[test]
    fn test_sigma_overflow_on_both_sides_does_not_swap() {
        let huge = [1.0e30, 0.0];
        assert!(!sigma(4, huge, huge, huge, [1.0, 0.0]));
    }

    #[test]
    fn test_sigma_matches_generic_power() {
        let (a, b, c, d) = ([3.0, 4.0], [1.0, 0.0], [0.0, 2.0], [2.0, 2.0]);
        assert_eq!(norm_pow(a, 1), 5.0);
        assert_eq!(norm_pow(a, 2), 25.0);
        assert_eq!(norm_pow(a, 3), 125.0);
        // 5 + 1 > 2 + √8 for n = 1; 25 + 1 > 4 + 8 for n = 2.
        assert!(sigma(1, a, b, c, d));
        assert!(sigma(2, a, b, c, d));
    }

    #[test]
    fn test_norm_pow_is_repeated_multiplication_from_one_to_the_bit() {
        let reference = |p: [f32; 2], n: u8| {
            let squared = p[0] * p[0] + p[1] * p[1];
            let mut power = 1.0_f32;
            for _ in 0..n / 2 {
                power *= squared;
            }
            if n % 2 == 1 {
                power *= libm::sqrtf(squared);
            }
            power
        };
        let points = [
            [3.0, 4.0],
            [0.1, -0.7],
            [1e-20, 0.0],
            [1e19, 1e19],
            [0.0, -0.0],
            [-2.5, 1e-3],
        ];
        for p in points {
            for n in 0..=12 {
                assert_eq!(norm_pow(p, n).to_bits(), reference(p, n).to_bits(), "{p:?}, n = {n}");
            }
        }
        assert_eq!(norm_pow([3.0, 4.0], 0), 1.0);
    }
}
