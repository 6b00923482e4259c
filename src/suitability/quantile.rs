//! Quantiles of the Beta distribution with a fixed worst-case cost.
//!
//! statrs' `inv_beta_reg` iterates until it converges, and for lopsided
//! parameters such as Beta(1e7, 2) it never does. Here every loop has a
//! fixed bound: Newton steps safeguarded by a bisection over the bit
//! patterns of the f64 values in [0, 1] (at most 62 halvings find the exact
//! float; see [`MAX_STEPS`]), each step evaluating the regularised
//! incomplete beta by a continued fraction of at most [`CF_MAX_TERMS`]
//! terms. When both parameters are large, where the Beta is nearly normal,
//! a Cornish-Fisher expansion is used instead.

use std::cell::RefCell;
use std::collections::HashMap;

use statrs::function::{erf::erfc_inv, gamma::ln_gamma};

/// Terms of the continued fraction before it counts as not converged.
const CF_MAX_TERMS: u32 = 400;

/// Relative change of the continued fraction that counts as converged.
const CF_EPS: f64 = 1e-15;

/// Above this for both parameters the Cornish-Fisher expansion is used
/// directly: the skewness is below 2 / sqrt(LARGE), and the expansion
/// agrees with the solver to a thousandth of a standard deviation there
/// (tested), at a fraction of the cost. The continued fraction stops
/// converging within its bound only far above (both parameters near 1e7).
const LARGE: f64 = 10_000.0;

/// ln B(a, b).
pub(super) fn ln_beta(a: f64, b: f64) -> f64 {
    ln_gamma(a) + ln_gamma(b) - ln_gamma(a + b)
}

/// The continued fraction of I_x(a, b) (modified Lentz), which converges
/// quickly for x < (a + 1) / (a + b + 2). `None` when it has not converged
/// within [`CF_MAX_TERMS`] terms.
fn continued_fraction(a: f64, b: f64, x: f64) -> Option<f64> {
    continued_fraction_within(a, b, x, CF_MAX_TERMS)
}

/// [`continued_fraction`] within `max_terms` terms instead.
pub(super) fn continued_fraction_within(a: f64, b: f64, x: f64, max_terms: u32) -> Option<f64> {
    const TINY: f64 = 1e-300;
    let clamp = |v: f64| if v.abs() < TINY { TINY } else { v };
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let mut d = 1.0 / clamp(1.0 - qab * x / qap);
    let mut h = d;
    for m in 1..=max_terms {
        let m = f64::from(m);
        let m2 = 2.0 * m;
        let even = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 / clamp(1.0 + even * d);
        c = clamp(1.0 + even / c);
        h *= d * c;
        let odd = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 / clamp(1.0 + odd * d);
        c = clamp(1.0 + odd / c);
        let delta = d * c;
        h *= delta;
        if (delta - 1.0).abs() <= CF_EPS {
            return h.is_finite().then_some(h);
        }
    }
    None
}

/// The regularised incomplete beta I_x(a, b), with y = 1 - x passed
/// separately so that x close to 1 keeps its precision, and ln B(a, b)
/// passed in because the solver needs it at every step. `None` when the
/// continued fraction does not converge in its bound.
pub(super) fn regularised_incomplete_beta(
    a: f64,
    b: f64,
    ln_b: f64,
    x: f64,
    y: f64,
) -> Option<f64> {
    if x <= 0.0 {
        return Some(0.0);
    }
    if y <= 0.0 {
        return Some(1.0);
    }
    let front = (a * x.ln() + b * y.ln() - ln_b).exp();
    let value = if x < (a + 1.0) / (a + b + 2.0) {
        front * continued_fraction(a, b, x)? / a
    } else {
        1.0 - front * continued_fraction(b, a, y)? / b
    };
    Some(value.clamp(0.0, 1.0))
}

/// Steps of [`solve`]. A Newton step is taken only while the steps at
/// least halve, otherwise the bracket is halved: 62 halvings of the bit
/// range find the exact float, and a run of halving Newton steps falls
/// below f64 resolution within 64, so 128 leave a wide margin. The loop
/// ends there in any case, with the bracket's upper end.
const MAX_STEPS: u32 = 128;

/// The lower-tail quantile of Beta(a, b) at p in (0, 0.5]: the float x
/// with I_x(a, b) = p, by Newton steps from the Cornish-Fisher guess,
/// safeguarded by a bracket over the bit patterns of the floats in [0, 1]
/// (after rtsafe, Numerical Recipes 9.4). `None` when a continued fraction
/// does not converge.
fn solve(a: f64, b: f64, p: f64) -> Option<f64> {
    let ln_b = ln_beta(a, b);
    // Non-negative floats are ordered like their bit patterns, so halving
    // the bit range homes in on the exact float in at most 62 steps,
    // however close to 0 the quantile lies. Invariant: I(lo) < p <= I(hi).
    let (mut lo, mut hi) = (0u64, 1.0f64.to_bits());
    let midpoint = |lo: u64, hi: u64| f64::from_bits(lo + (hi - lo) / 2);
    let guess = cornish_fisher(a, b, p);
    let mut x = if guess > 0.0 && guess < 1.0 {
        guess
    } else {
        midpoint(lo, hi)
    };
    let mut last_step = f64::INFINITY;
    for _ in 0..MAX_STEPS {
        let f = regularised_incomplete_beta(a, b, ln_b, x, 1.0 - x)? - p;
        if f < 0.0 {
            lo = x.to_bits();
        } else {
            hi = x.to_bits();
        }
        if f == 0.0 || hi - lo <= 1 {
            return Some(f64::from_bits(hi));
        }
        let density = ((a - 1.0) * x.ln() + (b - 1.0) * (-x).ln_1p() - ln_b).exp();
        let newton = x - f / density;
        let step = (newton - x).abs();
        let inside = newton > f64::from_bits(lo) && newton < f64::from_bits(hi);
        if inside && step <= last_step / 2.0 {
            if step <= 1e-15 * x {
                return Some(newton);
            }
            last_step = step;
            x = newton;
        } else {
            let mid = midpoint(lo, hi);
            last_step = (mid - x).abs();
            x = mid;
        }
    }
    Some(f64::from_bits(hi))
}

/// The Cornish-Fisher expansion of the quantile at p from the mean,
/// variance, skewness and excess kurtosis of Beta(a, b).
fn cornish_fisher(a: f64, b: f64, p: f64) -> f64 {
    let n = a + b;
    let mean = a / n;
    let sd = (mean * (b / n) / (n + 1.0)).sqrt();
    let skew = 2.0 * (b - a) / (n + 2.0) * ((n + 1.0) / a / b).sqrt();
    let kurt =
        6.0 * ((a - b) * (a - b) * (n + 1.0) / (a * b) - (n + 2.0)) / ((n + 2.0) * (n + 3.0));
    let z = -std::f64::consts::SQRT_2 * erfc_inv(2.0 * p);
    let w = z + (z * z - 1.0) * skew / 6.0 + (z * z * z - 3.0 * z) * kurt / 24.0
        - (2.0 * z * z * z - 5.0 * z) * skew * skew / 36.0;
    let x = mean + sd * w;
    if x.is_finite() {
        x.clamp(0.0, 1.0)
    } else {
        mean
    }
}

/// Whether the solver, where it is used, converges for these parameters;
/// the property tests check it does over the accepted range.
#[cfg(test)]
pub(super) fn exact_path_converges(a: f64, b: f64, tail: f64) -> bool {
    a.min(b) > LARGE || (solve(a, b, tail).is_some() && solve(b, a, tail).is_some())
}

/// The lower-tail quantile at p in (0, 0.5].
fn lower_quantile(a: f64, b: f64, p: f64) -> f64 {
    if a.min(b) > LARGE {
        return cornish_fisher(a, b, p);
    }
    solve(a, b, p).unwrap_or_else(|| cornish_fisher(a, b, p))
}

/// The equal-tailed interval [q(tail), q(1 - tail)] of Beta(a, b), for a
/// and b finite and > 0 and tail in (0, 0.5]. The upper end is taken as
/// 1 - q'(tail) of Beta(b, a), so both ends are computed where the
/// incomplete beta is far from 1 and keeps its relative precision.
pub(super) fn equal_tailed(a: f64, b: f64, tail: f64) -> [f64; 2] {
    if tail <= 0.0 {
        return [0.0, 1.0];
    }
    let tail = tail.min(0.5);
    let key = (a.to_bits(), b.to_bits(), tail.to_bits());
    if let Some(hit) = MEMO.with(|m| m.borrow().get(&key).copied()) {
        return hit;
    }
    let interval = solve_interval(a, b, tail);
    MEMO.with(|m| {
        let mut m = m.borrow_mut();
        if m.len() >= MEMO_ENTRIES {
            m.clear();
        }
        m.insert(key, interval);
    });
    interval
}

/// Intervals remembered per thread; past this many the memo starts over,
/// so it costs at most a few hundred KiB per thread.
const MEMO_ENTRIES: usize = 4096;

/// (a, b, tail) as bits -> the interval.
type Memo = HashMap<(u64, u64, u64), [f64; 2], foldhash::fast::RandomState>;

thread_local! {
    /// Every response shows the interval of each candidate's posterior, and
    /// a pair's counts change only when an outcome for it arrives, so most
    /// intervals are asked for again and again with the same parameters.
    /// A solve costs several continued fractions of O(sqrt(a + b)) terms:
    /// it was the largest single cost of the selection write path.
    static MEMO: RefCell<Memo> = RefCell::new(HashMap::default());
}

fn solve_interval(a: f64, b: f64, tail: f64) -> [f64; 2] {
    let lo = lower_quantile(a, b, tail);
    let hi = 1.0 - lower_quantile(b, a, tail);
    // Rounding can cross the two ends of a very narrow interval at 0.5.
    if lo <= hi { [lo, hi] } else { [hi, lo] }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn incomplete_beta_matches_closed_forms() {
        // I_x(1, 1) = x; I_x(2, 2) = 3x^2 - 2x^3; I_x(a, 1) = x^a.
        for x in [0.01, 0.2, 0.5, 0.77, 0.999] {
            let i = |a, b| {
                regularised_incomplete_beta(a, b, ln_beta(a, b), x, 1.0 - x).expect("converges")
            };
            assert!((i(1.0, 1.0) - x).abs() < 1e-14);
            assert!((i(2.0, 2.0) - (3.0 * x * x - 2.0 * x * x * x)).abs() < 1e-14);
            assert!((i(0.3, 1.0) - x.powf(0.3)).abs() < 1e-13);
            assert!((i(1.0, 5e8) - (1.0 - (1.0 - x).powf(5e8))).abs() < 1e-9);
        }
    }

    /// Reference quantiles computed with mpmath at 60 digits (bisection on
    /// its `betainc`, and on the closed form x^a (1 + a (1 - x)) of
    /// I_x(a, 2) for the lopsided cases).
    #[test]
    fn remembered_intervals_equal_solved_ones_past_the_memo_bound() {
        // Fill the memo past its bound twice, then ask for early entries
        // again: each answer must be the solver's, bit for bit.
        let params = |i: usize| (1.0 + i as f64, 2.0 + (i % 7) as f64);
        for round in 0..2 {
            for i in 0..(MEMO_ENTRIES + 10) {
                let (a, b) = params(i);
                let got = equal_tailed(a, b, 0.05);
                assert_eq!(got, solve_interval(a, b, 0.05), "round {round}, {a}, {b}");
            }
        }
        let len = MEMO.with(|m| m.borrow().len());
        assert!(len <= MEMO_ENTRIES, "memo holds {len}");
    }

    #[test]
    fn interval_matches_reference_quantiles() {
        let cases: &[(f64, f64, [f64; 2], f64)] = &[
            (
                5.0,
                9.0,
                [0.165_659_426_715_071_72, 0.572_619_339_408_212_5],
                1e-13,
            ),
            (
                0.5,
                0.5,
                [0.006_155_829_702_431_137, 0.993_844_170_297_568_9],
                1e-13,
            ),
            (0.01, 0.01, [9.839_180_614_936_14e-101, 1.0], 1e-112),
            (
                0.01,
                3.0,
                [1.771_156_265_056_334_5e-131, 0.001_332_793_278_761_402_8],
                1e-14,
            ),
            (
                1e7,
                2.0,
                [0.999_999_525_613_684_4, 0.999_999_964_463_851_3],
                1e-14,
            ),
            (
                2.0,
                1e7,
                [3.553_614_866_164_984e-8, 4.743_863_155_985_141_6e-7],
                1e-14,
            ),
            (
                1e9 + 2.0,
                2.0,
                [0.999_999_995_256_135_5, 0.999_999_999_644_638_5],
                1e-14,
            ),
        ];
        for &(a, b, [lo, hi], tol) in cases {
            let got = equal_tailed(a, b, 0.05);
            assert!(
                (got[0] - lo).abs() <= tol && (got[1] - hi).abs() <= tol,
                "Beta({a}, {b}): {got:?}, expected [{lo}, {hi}]"
            );
        }
    }

    #[test]
    fn extreme_parameters_give_finite_ordered_intervals() {
        let big = u64::MAX as f64;
        for (a, b) in [
            (big, 0.01),
            (0.01, big),
            (big, big),
            (1e12, 1e3),
            (1e-3, 1e-3),
        ] {
            let [lo, hi] = equal_tailed(a, b, 0.05);
            assert!(lo.is_finite() && hi.is_finite(), "Beta({a}, {b})");
            assert!(
                (0.0..=1.0).contains(&lo) && lo <= hi && hi <= 1.0,
                "Beta({a}, {b})"
            );
        }
        assert_eq!(equal_tailed(2.0, 3.0, 0.0), [0.0, 1.0]);
        let [m1, m2] = equal_tailed(2.0, 2.0, 0.5);
        assert!((m1 - 0.5).abs() < 1e-15 && (m2 - 0.5).abs() < 1e-15);
    }

    #[test]
    fn cornish_fisher_agrees_with_the_solver_where_both_work() {
        for (a, b) in [
            (12_000.0, 15_000.0),
            (20_000.0, 11_000.0),
            (3e4, 3e4),
            (11_000.0, 1e9),
            (1e6, 10_500.0),
        ] {
            let exact = solve(a, b, 0.05).expect("converges");
            let approx = cornish_fisher(a, b, 0.05);
            let sd = (a * b / ((a + b) * (a + b) * (a + b + 1.0))).sqrt();
            assert!(
                (exact - approx).abs() < 1e-3 * sd,
                "Beta({a}, {b}): {exact} vs {approx}"
            );
        }
    }
}
