//! Propensities: the probability that a policy chooses what it chose, given
//! what it chose from (issue 20). The derivation, the error bound and the
//! cost bound are in docs/off-policy.md; this module is the arithmetic.
//!
//! Every Thompson-family policy draws θ_j from each eligible candidate's Beta
//! and takes the argmax of the key ln θ_j + l_j (l_j the candidate's
//! log-weight), exact ties uniformly at random. With K_j the key of j,
//! P(i) = ∫ f_i(θ) Π_{j≠i} P(K_j < ln θ + l_i) dθ, one dimension whatever
//! the size of C_o, computed by adaptive Gauss–Kronrod quadrature. The
//! sampler returns exactly 1 (or 0) for θ too close to 1 (or 0) to
//! represent, which makes keys tie with positive probability: those atoms
//! are added in closed form, so the propensities of all candidates sum to 1
//! for the sampler as it is, not only for the Beta of the textbook.

use std::f64::consts::{LN_2, SQRT_2};

use rand::Rng;
use rand_distr::Distribution;
use statrs::function::erf::erfc;

use statrs::function::gamma::ln_gamma;

use super::quantile::continued_fraction_within;
use super::recursive::{LOG_FLOOR, argmax_random_tie, ln_floor};
use super::{BetaParams, Candidate, Hyperparameters, Policy, SuitabilityError, SuitabilityState};

/// How a propensity was obtained; stored beside it as [`PropensityMethod::as_str`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PropensityMethod {
    /// Certain (an own model, a single eligible candidate), or the
    /// quadrature within its error bound.
    Exact,
    /// `paper` with |B| > 1: each candidate's |B|-draw mean replaced by its
    /// normal approximation, whose argmax probability is then integrated as
    /// in the exact case.
    Normal,
    /// The mean, over re-drawn rivals, of the chosen candidate's exact
    /// probability of beating them (a cluster beyond [`MAX_EXACT_ARMS`] or a
    /// quadrature over its budget).
    ConditionalMc,
    /// The frequency of the choice over re-drawn selections, counting the
    /// logged one (parameters where no distribution function converges).
    Redraws,
}

impl PropensityMethod {
    pub const ALL: [PropensityMethod; 4] = [
        PropensityMethod::Exact,
        PropensityMethod::Normal,
        PropensityMethod::ConditionalMc,
        PropensityMethod::Redraws,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            PropensityMethod::Exact => "exact",
            PropensityMethod::Normal => "estimated:normal",
            PropensityMethod::ConditionalMc => "estimated:conditional-mc",
            PropensityMethod::Redraws => "estimated:redraws",
        }
    }

    /// The method a stored [`PropensityMethod::as_str`] names.
    pub fn parse(text: &str) -> Option<PropensityMethod> {
        Self::ALL.into_iter().find(|m| m.as_str() == text)
    }
}

/// The probability of one choice under the policy that made it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Propensity {
    /// In [0, 1].
    pub value: f64,
    pub method: PropensityMethod,
    /// `Exact`: a bound on |value − P| (see docs/off-policy.md); Monte
    /// Carlo: the standard error; `Normal`: `None`, the approximation's own
    /// error has no bound.
    pub error: Option<f64>,
}

impl Propensity {
    /// A choice the policy could not have made otherwise.
    pub const CERTAIN: Propensity = Propensity {
        value: 1.0,
        method: PropensityMethod::Exact,
        error: Some(0.0),
    };

    /// A choice the policy never makes (an excluded candidate).
    pub const IMPOSSIBLE: Propensity = Propensity {
        value: 0.0,
        method: PropensityMethod::Exact,
        error: Some(0.0),
    };
}

/// One member of C_o as a Thompson-family policy draws from it: the key of
/// its draw θ ~ `beta` is ln θ + `log_weight`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arm {
    pub beta: BetaParams,
    /// Finite, or −∞ for a candidate that can only win a tie of −∞ keys.
    pub log_weight: f64,
    pub eligible: bool,
}

/// Above this many eligible candidates the propensity is estimated by
/// conditional Monte Carlo: the quadrature's cost grows with the square of
/// the cluster, the estimate's only linearly.
pub const MAX_EXACT_ARMS: usize = 32;

/// Terms of the incomplete beta's continued fraction before it counts as
/// not converged. Near the mean it needs about √(min(a, b)) terms; this many
/// reach both parameters near 10⁶, against `quantile`'s 400 (10⁴), at a
/// cost the evaluation budget bounds.
const CF_TERMS: u32 = 4000;

/// Re-drawn rivals of a Monte Carlo estimate.
pub const MC_DRAWS: u32 = 200;

/// Distribution-function evaluations one quadrature may spend (a few
/// milliseconds); past them it gives way to Monte Carlo.
const MAX_EVALS: usize = 20_000;

/// The quadrature stops once its error bound is below
/// max([`ABS_TOL`], [`REL_TOL`] · value).
const ABS_TOL: f64 = 1e-11;
const REL_TOL: f64 = 1e-8;

/// A quadrature that ran out of budget still counts as exact when its
/// bound is within this (absolute, and relative to the value).
const ACCEPT_ABS: f64 = 1e-9;
const ACCEPT_REL: f64 = 1e-6;

/// Added to every exact bound: the distribution functions' rounding beyond
/// [`cdf_accuracy`] (the property tests over the accepted range found sums
/// off by up to 6e-10 where that alone allowed less), and the mass outside
/// ±10 sd of a normal.
const ROUNDING: f64 = 1e-9;

/// Half the spacing of the floats just below 1: a θ within it of 1 is 1.
const MIN_TOP_GAP: f64 = f64::EPSILON / 4.0;

/// ln(2^-1075): a θ whose log is below this underflows to 0.
const LN_UNDERFLOW: f64 = -1075.0 * LN_2;

/// The log-weight `thompson` with weight `w` gives a candidate of similarity
/// `similarity`, exactly as its key is formed (NaN weight as the default,
/// clamped to the accepted range; w = 0 ignores even a zero similarity).
pub fn thompson_log_weight(similarity: f64, w: f64) -> f64 {
    let w = if w.is_nan() {
        Policy::DEFAULT_SIMILARITY_WEIGHT
    } else {
        w.clamp(0.0, Policy::MAX_SIMILARITY_WEIGHT)
    };
    if w == 0.0 {
        return 0.0;
    }
    let s = if similarity.is_nan() {
        0.0
    } else {
        similarity.clamp(0.0, 1.0)
    };
    w * s.ln()
}

/// The propensity of `chosen` under a Thompson-family policy over `arms`.
/// `rng` is used only when the cluster is too large for the quadrature.
pub fn thompson_family<R: Rng + ?Sized>(
    arms: &[Arm],
    chosen: usize,
    rng: &mut R,
) -> Result<Propensity, SuitabilityError> {
    check(arms.len(), chosen, arms.iter().map(|a| a.eligible))?;
    let problem = Problem::thompson(arms);
    Ok(problem.propensity(chosen, rng))
}

/// [`thompson_family`] for every arm (an excluded one gets
/// [`Propensity::IMPOSSIBLE`]).
pub fn thompson_family_all<R: Rng + ?Sized>(
    arms: &[Arm],
    rng: &mut R,
) -> Result<Vec<Propensity>, SuitabilityError> {
    if !arms.iter().any(|a| a.eligible) {
        return Err(SuitabilityError::AllExcluded);
    }
    let problem = Problem::thompson(arms);
    Ok((0..arms.len())
        .map(|i| problem.propensity(i, rng))
        .collect())
}

/// The propensity of `chosen` under `policy` on these candidates and P_t,
/// as [`Policy::select`] would choose.
pub fn of_choice<R: Rng + ?Sized>(
    policy: Policy,
    state: &SuitabilityState,
    candidates: &[Candidate<'_>],
    hyper: &Hyperparameters,
    chosen: usize,
    rng: &mut R,
) -> Result<Propensity, SuitabilityError> {
    check(
        candidates.len(),
        chosen,
        candidates.iter().map(|c| c.eligible),
    )?;
    Ok(Problem::of_policy(policy, state, candidates, hyper).propensity(chosen, rng))
}

/// [`of_choice`] for every candidate: the policy's whole distribution over C_o.
pub fn of_policy<R: Rng + ?Sized>(
    policy: Policy,
    state: &SuitabilityState,
    candidates: &[Candidate<'_>],
    hyper: &Hyperparameters,
    rng: &mut R,
) -> Result<Vec<Propensity>, SuitabilityError> {
    if !candidates.iter().any(|c| c.eligible) {
        return Err(SuitabilityError::AllExcluded);
    }
    let problem = Problem::of_policy(policy, state, candidates, hyper);
    Ok((0..candidates.len())
        .map(|i| problem.propensity(i, rng))
        .collect())
}

fn check(
    len: usize,
    chosen: usize,
    mut eligible: impl Iterator<Item = bool>,
) -> Result<(), SuitabilityError> {
    if chosen >= len {
        return Err(SuitabilityError::UnknownCandidate { index: chosen, len });
    }
    if !eligible.any(|e| e) {
        return Err(SuitabilityError::AllExcluded);
    }
    Ok(())
}

/// How a policy floors its keys.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Floor {
    /// θ = 0 gives the key −∞ (Thompson: ln 0).
    Underflow,
    /// ln θ below this counts as this (`paper`'s floored logarithm).
    Log(f64),
}

#[derive(Debug, Clone, Copy)]
enum Kind {
    Beta { a: f64, b: f64, ln_b: f64 },
    Normal { mu: f64, sigma: f64 },
}

/// One eligible candidate's key distribution.
#[derive(Debug, Clone, Copy)]
struct Law {
    kind: Kind,
    weight: f64,
    /// P(θ is so close to 1 that its key is exactly `weight`).
    top: f64,
    /// 1 − θ below which that happens.
    gap: f64,
    /// P(the key is at the floor: θ = 0, or ln θ below `Floor::Log`).
    bottom: f64,
    mean: f64,
    /// 1 − mean, computed where it keeps its precision.
    fail: f64,
    sd: f64,
    /// A bound on the absolute error of its distribution function.
    accuracy: f64,
}

impl Law {
    fn beta(beta: BetaParams, weight: f64, floor: Floor) -> Option<Law> {
        let (a, b) = (beta.alpha(), beta.beta());
        let ln_b = ln_beta_precise(a, b);
        if !ln_b.is_finite() {
            return None;
        }
        // A key ln θ + l rounds to l once |ln θ| ≈ 1 − θ is below half the
        // spacing of floats at l.
        let gap = if weight.is_finite() && weight != 0.0 {
            let u = weight.abs();
            (0.5 * (f64::from_bits(u.to_bits() + 1) - u)).max(MIN_TOP_GAP)
        } else {
            MIN_TOP_GAP
        };
        let tiny = |x: f64| ((x.ln(), x), ((-x).ln_1p(), 1.0 - x));
        let (lx, lomx) = tiny(gap);
        let top = incomplete_beta_logs(b, a, ln_b, lx, lomx)?;
        let bottom = match floor {
            Floor::Underflow => incomplete_beta_logs(a, b, ln_b, (LN_UNDERFLOW, 0.0), (0.0, 1.0))?,
            Floor::Log(l) => {
                let x = l.exp();
                incomplete_beta_logs(a, b, ln_b, (l, x), ((-x).ln_1p(), 1.0 - x))?
            }
        };
        let n = a + b;
        Some(Law {
            kind: Kind::Beta { a, b, ln_b },
            weight,
            top,
            gap,
            bottom,
            mean: beta.mean(),
            fail: beta.mean_failure(),
            sd: (beta.mean() * beta.mean_failure() / (n + 1.0)).sqrt(),
            accuracy: cdf_accuracy(a, b),
        })
    }

    /// `paper`'s mean of `samples` draws as a normal of the same mean and
    /// variance.
    fn normal(beta: BetaParams, samples: u32, weight: f64, floor: f64) -> Law {
        let n = beta.alpha() + beta.beta();
        let mu = beta.mean();
        let var = mu * beta.mean_failure() / (n + 1.0) / f64::from(samples.max(1));
        // A variance that underflows leaves a point mass; a tiny positive
        // sd keeps the integrand defined and the point where it should be.
        let sigma = var.sqrt().max(1e-300);
        Law {
            kind: Kind::Normal { mu, sigma },
            weight,
            top: 0.0,
            gap: 0.0,
            bottom: normal_cdf((floor.exp() - mu) / sigma),
            mean: mu,
            fail: beta.mean_failure(),
            sd: sigma,
            accuracy: 1e-15,
        }
    }

    /// P(K < ln y + weight), for y given by ln y and 1 − y (the latter
    /// exact where it matters: keys that compare at the top). `None` when
    /// the incomplete beta does not converge.
    fn below(&self, ln_y: f64, one_minus_y: f64, floor: Floor) -> Option<f64> {
        if ln_y.is_nan() {
            return Some(0.0);
        }
        match floor {
            Floor::Log(l) if ln_y <= l => return Some(0.0),
            Floor::Underflow if ln_y < LN_UNDERFLOW => return Some(self.bottom),
            _ => {}
        }
        match self.kind {
            Kind::Beta { a, b, ln_b } => {
                if ln_y > 0.0 {
                    Some(1.0)
                } else if one_minus_y < self.gap {
                    Some(1.0 - self.top)
                } else {
                    let y = ln_y.exp();
                    // ln(1 − y) from y itself while y is small: 1 − y
                    // rounds there, and b · ln(1 − y) may still count.
                    let ln_omy = if y < 0.5 {
                        (-y).ln_1p()
                    } else {
                        one_minus_y.ln()
                    };
                    incomplete_beta_logs(a, b, ln_b, (ln_y, y), (ln_omy, one_minus_y))
                }
            }
            Kind::Normal { mu, sigma } => Some(normal_cdf((ln_y.exp() - mu) / sigma)),
        }
    }

    /// The spread of the key ln θ + l: about sd / mean.
    fn key_sd(&self) -> f64 {
        self.sd / self.mean.max(f64::MIN_POSITIVE)
    }
}

/// I_x(a, b) from ln x, x, ln(1 − x) and 1 − x, each exact where the
/// others are not: `quantile`'s version takes x alone, and near x = 1 the
/// rounding of x to the floats there moves a · ln x by a · 1e-16, a relative
/// error of 1e-7 in the result at a = 10⁹, which no quadrature converges
/// through (and near x = 0, 1 − x rounds while b · ln(1 − x) still counts).
/// `None` when the continued fraction does not converge.
fn incomplete_beta_logs(
    a: f64,
    b: f64,
    ln_b: f64,
    (ln_x, x): (f64, f64),
    (ln_omx, one_minus_x): (f64, f64),
) -> Option<f64> {
    // x may underflow to 0 with ln x finite: the continued fraction's
    // limit there is what it computes at 0.
    if ln_x == f64::NEG_INFINITY || x < 0.0 {
        return Some(0.0);
    }
    if one_minus_x <= 0.0 {
        return Some(1.0);
    }
    let front = (a * ln_x + b * ln_omx - ln_b).exp();
    let value = if x < (a + 1.0) / (a + b + 2.0) {
        front * continued_fraction_within(a, b, x, CF_TERMS)? / a
    } else {
        1.0 - front * continued_fraction_within(b, a, one_minus_x, CF_TERMS)? / b
    };
    Some(value.clamp(0.0, 1.0))
}

/// ln B(a, b) to near full relative precision of the density's exponent
/// even for lopsided parameters: ln Γ(a + b) − ln Γ(a) taken as one
/// Stirling difference, since as a difference of two ln Γ near 2·10¹⁰ it
/// loses 10⁻⁶ at a = 10⁹.
fn ln_beta_precise(a: f64, b: f64) -> f64 {
    let (big, small) = if a >= b { (a, b) } else { (b, a) };
    if big < 1000.0 {
        return ln_gamma(a) + ln_gamma(b) - ln_gamma(a + b);
    }
    // ω(x) = ln Γ(x) − [(x − ½) ln x − x + ½ ln 2π], its asymptotic series
    // to x⁻⁷: the first omitted term is below 1e-30 for x ≥ 1000.
    let omega = |x: f64| {
        let r = 1.0 / x;
        let r2 = r * r;
        r * (1.0 / 12.0 - r2 * (1.0 / 360.0 - r2 * (1.0 / 1260.0 - r2 / 1680.0)))
    };
    let sum = big + small;
    let diff =
        (big - 0.5) * (small / big).ln_1p() + small * sum.ln() - small + omega(sum) - omega(big);
    ln_gamma(small) - diff
}

/// The absolute accuracy of [`incomplete_beta_logs`] for Beta(a, b): the
/// continued fraction's rounding grows with the parameters. Measured as the
/// disagreement of its two branches where they meet (1e-9 at a = b = 10⁶
/// and at a = 9, b = 10⁹; `the_distribution_function_is_as_accurate_as_stated`
/// holds it to this), with a factor of 4 to spare.
fn cdf_accuracy(a: f64, b: f64) -> f64 {
    4.0 * (1e-15 + 1e-15 * a.min(b) + 4e-18 * a.max(b))
}

fn normal_cdf(z: f64) -> f64 {
    if z.is_nan() {
        return 0.5;
    }
    0.5 * erfc(-z / SQRT_2)
}

/// How Monte Carlo re-draws a candidate's θ.
#[derive(Debug, Clone, Copy)]
enum Draw {
    /// One draw from the Beta, exactly as `thompson` draws it.
    Beta(BetaParams),
}

impl Draw {
    fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        match self {
            Draw::Beta(beta) => match rand_distr::Beta::new(beta.alpha(), beta.beta()) {
                Ok(dist) => {
                    let x: f64 = dist.sample(rng);
                    if x.is_nan() {
                        beta.mean()
                    } else {
                        x.clamp(0.0, 1.0)
                    }
                }
                Err(_) => beta.mean(),
            },
        }
    }
}

/// One choice among C_o, in the terms every policy here reduces to.
#[derive(Debug)]
struct Problem {
    /// Per candidate; `None` for an excluded one.
    eligible: Vec<bool>,
    /// Per candidate; `None` where excluded or where its distribution
    /// function does not converge (then only re-draws can estimate).
    laws: Vec<Option<Law>>,
    weights: Vec<f64>,
    draws: Vec<Option<Draw>>,
    floor: Floor,
    /// The method of an exact-path answer (`Normal` for `paper` with |B| > 1).
    method: PropensityMethod,
}

impl Problem {
    fn thompson(arms: &[Arm]) -> Problem {
        let floor = Floor::Underflow;
        Problem {
            eligible: arms.iter().map(|a| a.eligible).collect(),
            laws: arms
                .iter()
                .map(|a| {
                    a.eligible
                        .then(|| Law::beta(a.beta, a.log_weight, floor))
                        .flatten()
                })
                .collect(),
            weights: arms.iter().map(|a| a.log_weight).collect(),
            draws: arms
                .iter()
                .map(|a| a.eligible.then_some(Draw::Beta(a.beta)))
                .collect(),
            floor,
            method: PropensityMethod::Exact,
        }
    }

    fn of_policy(
        policy: Policy,
        state: &SuitabilityState,
        candidates: &[Candidate<'_>],
        hyper: &Hyperparameters,
    ) -> Problem {
        match policy {
            Policy::Thompson { similarity_weight } => {
                let arms: Vec<Arm> = candidates
                    .iter()
                    .map(|c| Arm {
                        beta: c.beta,
                        log_weight: thompson_log_weight(c.similarity, similarity_weight),
                        eligible: c.eligible,
                    })
                    .collect();
                Problem::thompson(&arms)
            }
            Policy::Paper => {
                // Eq. 1's argmax compares ln s + ln p̂ + ln P_t, floored as
                // `select` floors them; P_{t+1}'s normalisation shifts every
                // score alike.
                let prior = state.carried_log(candidates.iter().map(|c| c.key));
                let weights: Vec<f64> = candidates
                    .iter()
                    .zip(&prior)
                    .map(|(c, lp)| ln_floor(c.similarity) + lp)
                    .collect();
                let floor = Floor::Log(LOG_FLOOR);
                let samples = hyper.samples();
                let (laws, method) = if samples == 1 {
                    let laws = candidates
                        .iter()
                        .zip(&weights)
                        .map(|(c, &l)| c.eligible.then(|| Law::beta(c.beta, l, floor)).flatten())
                        .collect();
                    (laws, PropensityMethod::Exact)
                } else {
                    let laws = candidates
                        .iter()
                        .zip(&weights)
                        .map(|(c, &l)| {
                            c.eligible
                                .then(|| Law::normal(c.beta, samples, l, LOG_FLOOR))
                        })
                        .collect();
                    (laws, PropensityMethod::Normal)
                };
                Problem {
                    eligible: candidates.iter().map(|c| c.eligible).collect(),
                    laws,
                    weights,
                    // One draw is `paper` exactly only with |B| = 1; with
                    // more, the normal path never needs re-draws.
                    draws: candidates
                        .iter()
                        .map(|c| (c.eligible && samples == 1).then_some(Draw::Beta(c.beta)))
                        .collect(),
                    floor,
                    method,
                }
            }
        }
    }

    fn propensity<R: Rng + ?Sized>(&self, chosen: usize, rng: &mut R) -> Propensity {
        if !self.eligible.get(chosen).copied().unwrap_or(false) {
            return Propensity::IMPOSSIBLE;
        }
        let eligible = self.eligible.iter().filter(|e| **e).count();
        if eligible == 1 {
            return Propensity::CERTAIN;
        }
        let all_laws = self
            .eligible
            .iter()
            .zip(&self.laws)
            .all(|(e, l)| !e || l.is_some());
        if all_laws && (eligible <= MAX_EXACT_ARMS || self.method == PropensityMethod::Normal) {
            if let Some(p) = self.exact(chosen, eligible) {
                return p;
            }
            // Of two, either one's distribution function may be the one that
            // does not converge (both parameters in the millions, near its
            // mean): the other's propensity is then the complement.
            if eligible == 2 {
                let other = (0..self.eligible.len()).find(|&j| j != chosen && self.eligible[j]);
                if let Some(p) = other.and_then(|j| self.exact(j, eligible)) {
                    return Propensity {
                        value: 1.0 - p.value,
                        ..p
                    };
                }
            }
            if self.method == PropensityMethod::Normal {
                // No incomplete beta is involved, so only the budget can
                // stop it: answer what it reached, without a bound.
                if let Some(p) = self.exact_unbounded(chosen, eligible) {
                    return p;
                }
            }
        }
        let estimate = self.monte_carlo(chosen, rng);
        // Of two, the other's estimate may be the precise one (its rival's
        // distribution function is the one that converges).
        if eligible == 2 {
            let other = (0..self.eligible.len()).find(|&j| j != chosen && self.eligible[j]);
            if let Some(o) = other.map(|j| self.monte_carlo(j, rng))
                && o.error < estimate.error
                && o.method == PropensityMethod::ConditionalMc
            {
                return Propensity {
                    value: 1.0 - o.value,
                    ..o
                };
            }
        }
        estimate
    }

    /// The rivals of `chosen` with a finite key somewhere, as (law, Δ = l_i − l_j).
    fn rivals(&self, chosen: usize) -> Vec<(Law, f64)> {
        let li = self.weights[chosen];
        self.laws
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != chosen && self.eligible[j])
            .filter_map(|(_, l)| *l)
            .filter(|l| l.weight > f64::NEG_INFINITY)
            .map(|l| (l, li - l.weight))
            .collect()
    }

    fn exact(&self, chosen: usize, eligible: usize) -> Option<Propensity> {
        let (value, error) = self.integrate(chosen, eligible, true)?;
        Some(Propensity {
            value: value.clamp(0.0, 1.0),
            method: self.method,
            error: (self.method == PropensityMethod::Exact).then_some(error),
        })
    }

    fn exact_unbounded(&self, chosen: usize, eligible: usize) -> Option<Propensity> {
        let (value, _) = self.integrate(chosen, eligible, false)?;
        Some(Propensity {
            value: value.clamp(0.0, 1.0),
            method: self.method,
            error: None,
        })
    }

    /// P(chosen) and its error bound: the continuous part by quadrature
    /// plus the atoms. `None` when an incomplete beta does not converge or
    /// (with `bounded`) the budget runs out first.
    fn integrate(&self, chosen: usize, eligible: usize, bounded: bool) -> Option<(f64, f64)> {
        let law = self.laws[chosen]?;
        let floor = self.floor;
        // Candidates whose key is −∞ whatever they draw (similarity 0 with
        // w > 0): they only tie with −∞.
        let sunk = self
            .laws
            .iter()
            .enumerate()
            .filter(|&(j, l)| {
                j != chosen && self.eligible[j] && l.is_some_and(|l| l.weight == f64::NEG_INFINITY)
            })
            .count();
        if law.weight == f64::NEG_INFINITY {
            // Always −∞: it wins only when every key is −∞, then one in
            // `eligible`.
            let all_sunk: f64 = self.rivals(chosen).iter().map(|(l, _)| l.bottom).product();
            return Some((all_sunk / eligible as f64, ROUNDING));
        }
        let rivals = self.rivals(chosen);
        let mut quad = Quadrature::new(&law, &rivals, floor, bounded);
        let continuous = quad.run()?;
        let top = if law.top > 0.0 {
            law.top * tie_share(rivals.iter().map(|&(l, d)| top_factor(&l, d, floor)))?
        } else {
            0.0
        };
        let bottom = if law.bottom > 0.0 {
            match floor {
                Floor::Underflow => {
                    let share = tie_share(
                        rivals
                            .iter()
                            .map(|(l, _)| Some((0.0, l.bottom)))
                            .chain((0..sunk).map(|_| Some((0.0, 1.0)))),
                    )?;
                    law.bottom * share
                }
                Floor::Log(fl) => {
                    law.bottom
                        * tie_share(rivals.iter().map(|&(l, d)| {
                            if d == 0.0 {
                                Some((0.0, l.bottom))
                            } else {
                                l.below(fl + d, -(fl + d).exp_m1(), floor).map(|b| (b, 0.0))
                            }
                        }))?
                }
            }
        } else {
            0.0
        };
        Some((continuous.value + top + bottom, continuous.error + ROUNDING))
    }

    /// Conditional Monte Carlo: per re-draw of the rivals, the chosen
    /// candidate's exact probability of beating them; or, without its
    /// distribution function, the plain frequency over re-drawn selections.
    fn monte_carlo<R: Rng + ?Sized>(&self, chosen: usize, rng: &mut R) -> Propensity {
        let n = self.eligible.len();
        let key = |j: usize, theta: f64| -> f64 {
            let lt = match self.floor {
                Floor::Underflow => theta.ln(),
                Floor::Log(_) => ln_floor(theta),
            };
            lt + self.weights[j]
        };
        let chosen_law = self.laws[chosen];
        let mut conditional = chosen_law.is_some();
        let mut keys = vec![f64::NEG_INFINITY; n];
        let (mut sum, mut sum_sq, mut wins) = (0.0, 0.0, 0u32);
        for _ in 0..MC_DRAWS {
            for (j, k) in keys.iter_mut().enumerate() {
                if let (true, Some(d)) = (self.eligible[j], self.draws[j]) {
                    *k = key(j, d.sample(rng));
                }
            }
            if let (true, Some(law)) = (conditional, chosen_law) {
                match self.beats(&law, chosen, &keys) {
                    Some(p) => {
                        sum += p;
                        sum_sq += p * p;
                    }
                    None => conditional = false,
                }
            }
            let winner = argmax_random_tie(
                (0..n).filter(|&j| self.eligible[j]).map(|j| (j, keys[j])),
                rng,
            );
            wins += u32::from(winner == chosen);
        }
        let k = f64::from(MC_DRAWS);
        if conditional {
            let mean = sum / k;
            let var = (sum_sq / k - mean * mean).max(0.0) / (k - 1.0);
            // Draws that all gave the same value say nothing of an event
            // rarer than 1 in K: its standard error is not below 1 / K.
            let se = if var * k * k < 1.0 {
                var.sqrt().max(1.0 / k)
            } else {
                var.sqrt()
            };
            return Propensity {
                value: mean.clamp(0.0, 1.0),
                method: PropensityMethod::ConditionalMc,
                error: Some(se),
            };
        }
        // The logged selection chose it once: counted with the re-draws,
        // the estimate is never 0 for a choice that was made.
        let k = k + 1.0;
        let p = (f64::from(wins) + 1.0) / k;
        Propensity {
            value: p,
            method: PropensityMethod::Redraws,
            error: Some((p * (1.0 - p) / k).sqrt()),
        }
    }

    /// P(the chosen key beats the rivals' `keys`, ties shared).
    fn beats(&self, law: &Law, chosen: usize, keys: &[f64]) -> Option<f64> {
        let mut m = f64::NEG_INFINITY;
        let mut tied = 0u32;
        let mut any = false;
        for (j, &k) in keys.iter().enumerate() {
            if j == chosen || !self.eligible[j] {
                continue;
            }
            if !any || k > m {
                m = k;
                tied = 1;
                any = true;
            } else if k == m {
                tied += 1;
            }
        }
        let li = law.weight;
        if li == f64::NEG_INFINITY {
            return Some(if m == f64::NEG_INFINITY {
                1.0 / f64::from(tied + 1)
            } else {
                0.0
            });
        }
        let ln_y = m - li;
        let below = if m == f64::NEG_INFINITY {
            0.0
        } else {
            law.below(ln_y, -ln_y.exp_m1(), self.floor)?
        };
        let at = if m == li {
            law.top
        } else if (m == f64::NEG_INFINITY && self.floor == Floor::Underflow)
            || matches!(self.floor, Floor::Log(fl) if m == fl + li)
        {
            law.bottom
        } else {
            0.0
        };
        Some(((1.0 - below - at).max(0.0) + at / f64::from(tied + 1)).clamp(0.0, 1.0))
    }
}

/// A rival's (P(below), P(equal)) at the chosen candidate's top atom (θ = 1,
/// key l_i).
fn top_factor(l: &Law, delta: f64, floor: Floor) -> Option<(f64, f64)> {
    if delta == 0.0 {
        Some((1.0 - l.top, l.top))
    } else {
        l.below(delta, -delta.exp_m1(), floor).map(|b| (b, 0.0))
    }
}

/// E[1{no rival above} / (1 + rivals tied)] for independent rivals with
/// (P(below), P(tied)) each: ∫₀¹ Π (b + e·u) du, since 1/(1+T) = ∫₀¹ u^T du.
fn tie_share(factors: impl Iterator<Item = Option<(f64, f64)>>) -> Option<f64> {
    let mut constant = 1.0;
    // Coefficients of the polynomial part, allocated only when a tie is
    // possible at all.
    let mut poly: Vec<f64> = Vec::new();
    for f in factors {
        let (b, e) = f?;
        if e == 0.0 {
            constant *= b;
            if constant == 0.0 {
                return Some(0.0);
            }
            continue;
        }
        if poly.is_empty() {
            poly.push(1.0);
        }
        poly.push(0.0);
        for k in (0..poly.len()).rev() {
            let lower = if k > 0 { poly[k - 1] } else { 0.0 };
            poly[k] = b * poly[k] + e * lower;
        }
    }
    if poly.is_empty() {
        return Some(constant);
    }
    let integral: f64 = poly
        .iter()
        .enumerate()
        .map(|(k, c)| c / (k as f64 + 1.0))
        .sum();
    Some(constant * integral)
}

/// The variable a panel integrates over.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Coord {
    /// t = ln θ, for θ ≤ 1/2: keeps θ near 0 resolved however small.
    Lower,
    /// s = ln(1 − θ), for θ > 1/2: keeps 1 − θ near 0 resolved.
    Upper,
    /// θ itself (a normal).
    Linear,
}

#[derive(Debug, Clone, Copy)]
struct Panel {
    coord: Coord,
    lo: f64,
    hi: f64,
    /// The chosen candidate's distribution function (in the coordinate's
    /// order) at `lo` and `hi`.
    cdf_lo: f64,
    cdf_hi: f64,
    value: f64,
    /// |Kronrod − Gauss| of the integrand, plus |Kronrod of the density
    /// alone − the exact mass of the panel|: a panel whose nodes miss where
    /// the chosen θ lies shows it in the second term, whatever the first.
    error: f64,
}

#[derive(Debug, Clone, Copy)]
struct Integral {
    value: f64,
    error: f64,
}

/// Gauss–Kronrod 7/15 abscissae on [-1, 1] (QUADPACK's qk15) and weights.
const XGK: [f64; 8] = [
    0.991_455_371_120_812_6,
    0.949_107_912_342_758_5,
    0.864_864_423_359_769_1,
    0.741_531_185_599_394_4,
    0.586_087_235_467_691_1,
    0.405_845_151_377_397_2,
    0.207_784_955_007_898_5,
    0.0,
];
const WGK: [f64; 8] = [
    0.022_935_322_010_529_22,
    0.063_092_092_629_978_55,
    0.104_790_010_322_250_2,
    0.140_653_259_715_525_9,
    0.169_004_726_639_267_9,
    0.190_350_578_064_785_4,
    0.204_432_940_075_298_9,
    0.209_482_141_084_727_8,
];
/// The 7-point Gauss weights, at XGK[1], XGK[3], XGK[5], XGK[7].
const WG: [f64; 4] = [
    0.129_484_966_168_869_7,
    0.279_705_391_489_276_7,
    0.381_830_050_505_118_9,
    0.417_959_183_673_469_4,
];

/// The adaptive quadrature of the continuous part of one propensity.
struct Quadrature<'a> {
    law: &'a Law,
    rivals: &'a [(Law, f64)],
    floor: Floor,
    bounded: bool,
    evals: usize,
    budget: usize,
    /// What the distribution functions' rounding alone may contribute: no
    /// tolerance below it can be met.
    noise: f64,
}

impl<'a> Quadrature<'a> {
    fn new(law: &'a Law, rivals: &'a [(Law, f64)], floor: Floor, bounded: bool) -> Self {
        Quadrature {
            law,
            rivals,
            floor,
            bounded,
            evals: 0,
            // At least 450 nodes whatever the cluster's size, so that a
            // large cluster (only `paper`'s normal path takes one here)
            // still gets its bulk resolved.
            budget: MAX_EVALS + 450 * rivals.len().max(1),
            noise: law.accuracy + rivals.iter().map(|(r, _)| r.accuracy).sum::<f64>(),
        }
    }

    /// The chosen θ's ln θ, 1 − θ and density per unit of the coordinate.
    fn point(&self, coord: Coord, v: f64) -> (f64, f64, f64) {
        match (coord, self.law.kind) {
            (Coord::Lower, Kind::Beta { a, b, ln_b }) => {
                let omt = -v.exp_m1();
                let ln_omt = (-v.exp()).ln_1p();
                (v, omt, (a * v + (b - 1.0) * ln_omt - ln_b).exp())
            }
            (Coord::Upper, Kind::Beta { a, b, ln_b }) => {
                let omt = v.exp();
                let lt = (-omt).ln_1p();
                (lt, omt, ((a - 1.0) * lt + b * v - ln_b).exp())
            }
            (_, Kind::Normal { mu, sigma }) => {
                let z = (v - mu) / sigma;
                let density = (-0.5 * z * z).exp() / (sigma * (2.0 * std::f64::consts::PI).sqrt());
                (v.ln(), 1.0 - v, density)
            }
            (Coord::Linear, Kind::Beta { .. }) => (v.ln(), 1.0 - v, 0.0),
        }
    }

    /// The integrand at `v` and the density alone.
    fn integrand(&mut self, coord: Coord, v: f64) -> Option<(f64, f64)> {
        self.evals += 1;
        let (lt, omt, density) = self.point(coord, v);
        if density == 0.0 || !density.is_finite() {
            return Some((0.0, 0.0));
        }
        let mut p = density;
        for &(rival, delta) in self.rivals {
            let ln_y = lt + delta;
            let omy = if delta == 0.0 { omt } else { -ln_y.exp_m1() };
            self.evals += 1;
            p *= rival.below(ln_y, omy, self.floor)?;
            if p == 0.0 {
                break;
            }
        }
        Some((p, density))
    }

    /// The chosen candidate's mass below `v`, in the coordinate's order
    /// (for `Upper`, the mass of 1 − θ below e^v).
    fn cdf(&self, coord: Coord, v: f64) -> Option<f64> {
        match (coord, self.law.kind) {
            (Coord::Lower, Kind::Beta { a, b, ln_b }) => {
                let x = v.exp();
                incomplete_beta_logs(a, b, ln_b, (v, x), ((-x).ln_1p(), -v.exp_m1()))
            }
            (Coord::Upper, Kind::Beta { a, b, ln_b }) => {
                let x = v.exp();
                incomplete_beta_logs(b, a, ln_b, (v, x), ((-x).ln_1p(), -v.exp_m1()))
            }
            (_, Kind::Normal { mu, sigma }) => Some(normal_cdf((v - mu) / sigma)),
            (Coord::Linear, Kind::Beta { .. }) => Some(0.0),
        }
    }

    fn gk15(
        &mut self,
        coord: Coord,
        (lo, cdf_lo): (f64, f64),
        (hi, cdf_hi): (f64, f64),
    ) -> Option<Panel> {
        let c = 0.5 * (lo + hi);
        let h = 0.5 * (hi - lo);
        let (fc, dc) = self.integrand(coord, c)?;
        let mut kronrod = fc * WGK[7];
        let mut gauss = fc * WG[3];
        let mut mass = dc * WGK[7];
        for k in 0..7 {
            let dx = h * XGK[k];
            let (f1, d1) = self.integrand(coord, c - dx)?;
            let (f2, d2) = self.integrand(coord, c + dx)?;
            let f = f1 + f2;
            kronrod += WGK[k] * f;
            mass += WGK[k] * (d1 + d2);
            if k % 2 == 1 {
                gauss += WG[k / 2] * f;
            }
        }
        // Beyond the rounding of the distribution function itself (its
        // exponent a · ln x carries 1e-16 · |a ln x|).
        let exact_mass = (cdf_hi - cdf_lo).abs();
        let missed = ((mass * h - exact_mass).abs() - 2.0 * self.law.accuracy).max(0.0);
        Some(Panel {
            coord,
            lo,
            hi,
            cdf_lo,
            cdf_hi,
            value: kronrod * h,
            error: ((kronrod - gauss) * h).abs() + missed,
        })
    }

    /// The panels' break points: the chosen candidate's bulk (mean ± k sd)
    /// and log-scale tails, and the bulk of every rival much narrower than
    /// it, whose distribution function would otherwise be a step inside one
    /// panel.
    fn breaks(&self) -> Vec<(Coord, Vec<f64>)> {
        const SPREAD: [f64; 9] = [-8.0, -4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 4.0, 8.0];
        const RIVAL_SPREAD: [f64; 5] = [-4.0, -2.0, 0.0, 2.0, 4.0];
        const TAIL: [f64; 5] = [1.0, 4.0, 12.0, 30.0, 60.0];
        let law = self.law;
        let half = -LN_2;
        match law.kind {
            Kind::Beta { a, b, .. } => {
                let t_lo = match self.floor {
                    Floor::Underflow => LN_UNDERFLOW,
                    Floor::Log(l) => l,
                };
                let s_lo = law.gap.ln();
                let mut lower = vec![t_lo, half];
                let mut upper = vec![s_lo, half];
                // (θ, 1 − θ) of each landmark, placed in the coordinate of
                // its half of [0, 1].
                let mut marks: Vec<(f64, f64)> = SPREAD
                    .iter()
                    .map(|k| (law.mean + k * law.sd, law.fail - k * law.sd))
                    .collect();
                if law.mean - 8.0 * law.sd <= 0.0 {
                    let t0 = law.mean.ln().min(half);
                    lower.extend(TAIL.iter().map(|m| t0 - m / a));
                }
                if law.mean + 8.0 * law.sd >= 1.0 {
                    let s0 = law.fail.ln().min(half);
                    upper.extend(TAIL.iter().map(|m| s0 - m / b));
                }
                let width = law.key_sd();
                for &(rival, delta) in self.rivals {
                    if rival.key_sd() >= 0.25 * width {
                        continue;
                    }
                    for k in RIVAL_SPREAD {
                        let theta_j = rival.mean + k * rival.sd;
                        if theta_j <= 0.0 {
                            continue;
                        }
                        let lt = theta_j.ln() - delta;
                        let one_minus = if delta == 0.0 {
                            rival.fail - k * rival.sd
                        } else {
                            -lt.exp_m1()
                        };
                        marks.push((lt.exp(), one_minus));
                    }
                }
                for (theta, one_minus) in marks {
                    if theta > 0.0 && theta <= 0.5 {
                        lower.push(theta.ln());
                    } else if theta > 0.5 && one_minus > 0.0 {
                        upper.push(one_minus.ln());
                    }
                }
                lower.retain(|&t| t >= t_lo && t <= half);
                upper.retain(|&s| s >= s_lo && s <= half);
                vec![(Coord::Lower, lower), (Coord::Upper, upper)]
            }
            Kind::Normal { mu, sigma } => {
                let x_lo = match self.floor {
                    Floor::Log(l) => l.exp(),
                    Floor::Underflow => 0.0,
                }
                .max(mu - 10.0 * sigma);
                let x_hi = mu + 10.0 * sigma;
                if x_hi <= x_lo {
                    return Vec::new();
                }
                let mut points = vec![x_lo, x_hi];
                for k in SPREAD {
                    points.push(mu + k * sigma);
                }
                let width = law.key_sd();
                for &(rival, delta) in self.rivals {
                    if rival.key_sd() >= 0.25 * width {
                        continue;
                    }
                    for k in RIVAL_SPREAD {
                        let theta_j = rival.mean + k * rival.sd;
                        if theta_j > 0.0 {
                            points.push((theta_j.ln() - delta).exp());
                        }
                    }
                }
                points.retain(|&x| x >= x_lo && x <= x_hi);
                vec![(Coord::Linear, points)]
            }
        }
    }

    fn run(&mut self) -> Option<Integral> {
        let mut panels: Vec<Panel> = Vec::new();
        for (coord, mut points) in self.breaks() {
            points.sort_by(f64::total_cmp);
            points.dedup();
            let mut cdfs = Vec::with_capacity(points.len());
            for &v in &points {
                cdfs.push(self.cdf(coord, v)?);
            }
            for k in 1..points.len() {
                if points[k] > points[k - 1] {
                    let panel =
                        self.gk15(coord, (points[k - 1], cdfs[k - 1]), (points[k], cdfs[k]))?;
                    panels.push(panel);
                }
            }
        }
        loop {
            let value: f64 = panels.iter().map(|p| p.value).sum();
            let error: f64 = panels.iter().map(|p| p.error).sum();
            if error <= ABS_TOL.max(REL_TOL * value.abs()).max(self.noise) {
                return Some(Integral {
                    value,
                    error: error + self.noise,
                });
            }
            let Some((worst, _)) = panels
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.error.total_cmp(&b.1.error))
            else {
                return Some(Integral {
                    value,
                    error: error + self.noise,
                });
            };
            let p = panels[worst];
            let mid = 0.5 * (p.lo + p.hi);
            // A panel that cannot be halved any more keeps its error.
            if !(mid > p.lo && mid < p.hi) || self.evals > self.budget {
                let accept = error <= ACCEPT_ABS.max(ACCEPT_REL * value.abs());

                return (accept || !self.bounded).then_some(Integral { value, error });
            }
            let cdf_mid = self.cdf(p.coord, mid)?;
            let left = self.gk15(p.coord, (p.lo, p.cdf_lo), (mid, cdf_mid))?;
            let right = self.gk15(p.coord, (mid, cdf_mid), (p.hi, p.cdf_hi))?;
            panels[worst] = left;
            panels.push(right);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use crate::suitability::{select, thompson};

    fn arm(a: f64, b: f64, log_weight: f64) -> Arm {
        Arm {
            beta: BetaParams::new(a, b).expect("valid"),
            log_weight,
            eligible: true,
        }
    }

    fn rng(seed: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(seed)
    }

    fn exact(arms: &[Arm], i: usize) -> Propensity {
        let p = thompson_family(arms, i, &mut rng(1)).expect("valid");
        assert_eq!(p.method, PropensityMethod::Exact, "{arms:?}");
        p
    }

    /// P(X_B > X_A) for integer Beta parameters, in closed form (the sum
    /// over the binomial expansion of X_B's distribution function).
    fn b_beats_a(aa: u32, ba: u32, ab: u32, bb: u32) -> f64 {
        let (aa, ba, bb) = (f64::from(aa), f64::from(ba), f64::from(bb));
        (0..ab)
            .map(|k| {
                let k = f64::from(k);
                (ln_beta_precise(aa + k, ba + bb)
                    - (bb + k).ln()
                    - ln_beta_precise(1.0 + k, bb)
                    - ln_beta_precise(aa, ba))
                .exp()
            })
            .sum()
    }

    #[test]
    fn closed_forms_are_reproduced() {
        // Two uniforms, the second's key lowered by ln r: it wins with r / 2.
        for r in [1.0, 0.9, 0.5, 0.01] {
            let arms = [arm(1.0, 1.0, 0.0), arm(1.0, 1.0, f64::ln(r))];
            let p = exact(&arms, 1);
            let bound = p.error.expect("bound");
            assert!((p.value - r / 2.0).abs() <= bound, "{r}: {p:?}");
            assert!(
                bound <= REL_TOL * p.value + ABS_TOL + ROUNDING,
                "{r}: {p:?}"
            );
        }
        // Beta(a, 1) has the distribution function x^a: X beats Y with
        // a / (a + c).
        for (a, c) in [(1.0, 2.0), (0.3, 5.0), (7.5, 0.05), (0.01, 0.02)] {
            let arms = [arm(a, 1.0, 0.0), arm(c, 1.0, 0.0)];
            let p = exact(&arms, 0);
            let bound = p.error.expect("bound");
            assert!((p.value - a / (a + c)).abs() <= bound, "{a}, {c}: {p:?}");
        }
        for (aa, ba, ab, bb) in [(2, 2, 3, 1), (9, 5, 5, 9), (30, 12, 28, 14), (1, 40, 2, 1)] {
            let want = b_beats_a(aa, ba, ab, bb);
            let arms = [
                arm(f64::from(aa), f64::from(ba), 0.0),
                arm(f64::from(ab), f64::from(bb), 0.0),
            ];
            let p = exact(&arms, 1);
            assert!(
                (p.value - want).abs() <= p.error.expect("bound").max(1e-12) + 1e-12,
                "{aa} {ba} {ab} {bb}: {p:?} vs {want}"
            );
        }
    }

    #[test]
    fn certain_and_impossible_choices() {
        let mut arms = [arm(2.0, 3.0, 0.0), arm(5.0, 1.0, -0.1), arm(1.0, 1.0, 0.0)];
        arms[1].eligible = false;
        arms[2].eligible = false;
        assert_eq!(exact(&arms, 0), Propensity::CERTAIN);
        assert_eq!(exact(&arms, 1), Propensity::IMPOSSIBLE);
        assert_eq!(
            thompson_family(&arms, 3, &mut rng(0)),
            Err(SuitabilityError::UnknownCandidate { index: 3, len: 3 })
        );
        arms[0].eligible = false;
        assert_eq!(
            thompson_family(&arms, 0, &mut rng(0)),
            Err(SuitabilityError::AllExcluded)
        );
    }

    /// The frequency of each choice of `thompson` over `n` seeded runs.
    fn thompson_frequencies(c: &[Candidate<'_>], w: f64, n: u32) -> Vec<f64> {
        let mut counts = vec![0u32; c.len()];
        let mut r = rng(77);
        for _ in 0..n {
            counts[thompson(c, w, &mut r).expect("selects").chosen] += 1;
        }
        counts
            .iter()
            .map(|&k| f64::from(k) / f64::from(n))
            .collect()
    }

    fn cand(key: &str, similarity: f64, a: f64, b: f64) -> Candidate<'_> {
        Candidate {
            key,
            similarity,
            beta: BetaParams::new(a, b).expect("valid"),
            eligible: true,
        }
    }

    /// Propensities match the policy's own frequencies within 4.5 standard
    /// errors, on ordinary posteriors and on the extremes where the sampler
    /// rounds θ to 1 or 0 and keys tie.
    #[test]
    fn propensities_match_the_policys_frequencies() {
        let big = Hyperparameters::MAX_PRIOR + 1e9;
        let min = Hyperparameters::MIN_PRIOR;
        let cases: Vec<(Vec<Candidate<'_>>, f64)> = vec![
            (
                vec![cand("A", 0.9, 2.0, 8.0), cand("B", 0.5, 8.0, 2.0)],
                1.0,
            ),
            (
                vec![
                    cand("A", 0.7, 5.0, 3.0),
                    cand("B", 0.9, 3.0, 4.0),
                    cand("C", 0.6, 12.0, 9.0),
                ],
                0.5,
            ),
            // Ties at θ = 1: both round to 1 most of the time.
            (
                vec![cand("A", 0.5, big, min), cand("B", 0.5, 10.0, min)],
                1.0,
            ),
            // Ties at θ = 0 (−∞ keys), and a zero similarity with w > 0.
            (
                vec![
                    cand("A", 0.8, min, 1e6),
                    cand("B", 0.8, min, 3e5),
                    cand("C", 0.0, 3.0, 3.0),
                ],
                1.0,
            ),
            (
                vec![cand("A", 0.0, 2.0, 2.0), cand("B", 0.3, 2.0, 2.0)],
                0.0,
            ),
            (
                vec![cand("A", 0.75, 1e6, 1e6), cand("B", 0.75, 3.0, 3.0)],
                2.0,
            ),
        ];
        let n = 40_000;
        for (c, w) in &cases {
            let freq = thompson_frequencies(c, *w, n);
            let policy = Policy::thompson(*w).expect("valid");
            let state = SuitabilityState::default();
            let h = Hyperparameters::default();
            let all = of_policy(policy, &state, c, &h, &mut rng(2)).expect("valid");
            let total: f64 = all.iter().map(|p| p.value).sum();
            let bound: f64 = all.iter().map(|p| p.error.expect("bounded")).sum();
            assert!((total - 1.0).abs() <= bound, "{c:?}: sum {total}");
            for (p, f) in all.iter().zip(&freq) {
                assert_eq!(p.method, PropensityMethod::Exact, "{c:?}");
                let se = (p.value * (1.0 - p.value) / f64::from(n)).sqrt().max(1e-4);
                assert!(
                    (p.value - f).abs() <= 4.5 * se,
                    "{c:?} w={w}: propensity {p:?}, frequency {f}"
                );
            }
        }
    }

    #[test]
    fn paper_with_one_sample_is_exact_and_with_more_is_close() {
        let c = [
            cand("A", 0.9, 3.0, 5.0),
            cand("B", 0.7, 6.0, 3.0),
            cand("C", 0.8, 4.0, 4.0),
        ];
        let state = SuitabilityState {
            t: 5,
            log_p: vec![
                ("A".into(), 0.5f64.ln()),
                ("B".into(), 0.2f64.ln()),
                ("C".into(), 0.3f64.ln()),
            ],
        };
        for (samples, tol, method) in [
            (1u64, 0.0, PropensityMethod::Exact),
            (5, 0.01, PropensityMethod::Normal),
            (100, 0.01, PropensityMethod::Normal),
        ] {
            let h =
                Hyperparameters::new(3.0, 3.0, 0.6, samples, Default::default()).expect("valid");
            let n = 20_000u32;
            let mut counts = [0u32; 3];
            let mut r = rng(5);
            for _ in 0..n {
                counts[select(&state, &c, &h, &mut r).expect("selects").chosen] += 1;
            }
            let all = of_policy(Policy::Paper, &state, &c, &h, &mut rng(3)).expect("valid");
            let total: f64 = all.iter().map(|p| p.value).sum();
            assert!((total - 1.0).abs() < 1e-6, "|B| = {samples}: {total}");
            for (p, k) in all.iter().zip(counts) {
                assert_eq!(p.method, method);
                let f = f64::from(k) / f64::from(n);
                let se = (p.value * (1.0 - p.value) / f64::from(n)).sqrt().max(1e-4);
                assert!(
                    (p.value - f).abs() <= 4.5 * se + tol,
                    "|B| = {samples}: {p:?} vs {f}"
                );
            }
        }
    }

    #[test]
    fn a_large_cluster_is_estimated_by_conditional_monte_carlo() {
        let c: Vec<Candidate<'_>> = (0..(MAX_EXACT_ARMS + 8))
            .map(|i| {
                let x = i as f64;
                cand("K", 0.5 + 0.01 * x, 2.0 + x, 30.0 - 0.5 * x)
            })
            .collect();
        let freq = thompson_frequencies(&c, 0.5, 20_000);
        let policy = Policy::thompson(0.5).expect("valid");
        let h = Hyperparameters::default();
        let state = SuitabilityState::default();
        for i in [c.len() - 1, c.len() - 3, 10] {
            let p = of_choice(policy, &state, &c, &h, i, &mut rng(i as u64)).expect("valid");
            assert_eq!(p.method, PropensityMethod::ConditionalMc);
            let se = p.error.expect("standard error");
            let fse = (freq[i] * (1.0 - freq[i]) / 20_000.0).sqrt();
            assert!(
                (p.value - freq[i]).abs() <= 4.5 * (se * se + fse * fse).sqrt() + 1e-4,
                "{i}: {p:?} vs {}",
                freq[i]
            );
        }
    }

    #[test]
    fn the_tie_share_integrates_the_polynomial_exactly() {
        // One rival tied with probability e: E[1/(1+T)] = (1 - e) + e/2.
        let e = 0.3;
        let v = tie_share([Some((1.0 - e, e))].into_iter()).expect("finite");
        assert!((v - (1.0 - e / 2.0)).abs() < 1e-15);
        // Two certain ties: 1/3.
        let v = tie_share([Some((0.0, 1.0)), Some((0.0, 1.0))].into_iter()).expect("finite");
        assert!((v - 1.0 / 3.0).abs() < 1e-15);
        assert_eq!(tie_share([Some((0.5, 0.0))].into_iter()), Some(0.5));
        assert_eq!(tie_share([None, Some((0.5, 0.0))].into_iter()), None);
    }

    #[test]
    fn method_names_parse_back() {
        for m in PropensityMethod::ALL {
            assert_eq!(PropensityMethod::parse(m.as_str()), Some(m));
        }
        assert_eq!(PropensityMethod::parse("estimated"), None);
    }

    mod properties {
        use super::*;
        use proptest::prelude::*;

        /// A posterior parameter over the accepted range: prior (0.01 to
        /// 10⁶) plus counts (0 to 10⁹), ends drawn often.
        fn parameter() -> impl Strategy<Value = f64> {
            prop_oneof![
                1 => Just(Hyperparameters::MIN_PRIOR),
                1 => Just(Hyperparameters::MAX_PRIOR + 1e9),
                2 => 0.01..20.0f64,
                4 => (Hyperparameters::MIN_PRIOR.ln()..(1e9f64).ln()).prop_map(f64::exp),
            ]
        }

        fn arms() -> impl Strategy<Value = Vec<Arm>> {
            let one = (
                parameter(),
                parameter(),
                prop_oneof![Just(0.0), Just(1.0), 0.0..1.0f64],
                any::<bool>(),
            );
            (
                prop::collection::vec(one, 2..5),
                prop_oneof![Just(0.0), 0.0..10.0f64],
            )
                .prop_map(|(v, w)| {
                    let mut arms: Vec<Arm> = v
                        .into_iter()
                        .map(|(a, b, s, e)| Arm {
                            beta: BetaParams::new(a, b).expect("positive"),
                            log_weight: thompson_log_weight(s, w),
                            eligible: e,
                        })
                        .collect();
                    arms[0].eligible = true;
                    arms
                })
        }

        proptest! {
            #![proptest_config(ProptestConfig::with_cases(48))]

            /// Finite, in [0, 1], and summing to 1 within the stated bounds
            /// (or the Monte Carlo standard errors), over the accepted range.
            #[test]
            fn propensities_are_finite_and_sum_to_one(arms in arms(), seed in any::<u64>()) {
                let all = thompson_family_all(&arms, &mut rng(seed)).expect("one is eligible");
                let mut total = 0.0;
                let mut bound = 0.0;
                let mut var = 0.0;
                for (p, a) in all.iter().zip(&arms) {
                    prop_assert!(p.value.is_finite() && (0.0..=1.0).contains(&p.value), "{p:?}");
                    if !a.eligible {
                        prop_assert_eq!(*p, Propensity::IMPOSSIBLE);
                    }
                    total += p.value;
                    match p.method {
                        PropensityMethod::Exact => bound += p.error.expect("bounded"),
                        _ => var += p.error.expect("standard error").powi(2),
                    }
                }
                prop_assert!(
                    (total - 1.0).abs() <= bound + 6.0 * var.sqrt() + 1e-12,
                    "{arms:?}: {all:?} sum to {total}"
                );
            }
        }
    }

    #[test]
    fn the_distribution_function_is_as_accurate_as_stated() {
        // Where the continued fraction's two branches meet, each is as far
        // from the truth as they are from each other, at least.
        for (a, b) in [
            (2.0, 3.0),
            (9.0, 1e5),
            (9.0, 1e9),
            (0.01, 1e9),
            (100.0, 1e9),
            (1e4, 1e9),
            (1e5, 1e5),
            (1e6, 1e6),
            (1e6, 1e9),
            (0.5, 1e6),
        ] {
            let ln_b = ln_beta_precise(a, b);
            let x: f64 = (a + 1.0) / (a + b + 2.0);
            let front = (a * x.ln() + b * (-x).ln_1p() - ln_b).exp();
            let lower =
                front * continued_fraction_within(a, b, x, CF_TERMS).expect("converges") / a;
            let upper = 1.0
                - front * continued_fraction_within(b, a, 1.0 - x, CF_TERMS).expect("converges")
                    / b;
            assert!(
                (lower - upper).abs() <= cdf_accuracy(a, b) / 2.0,
                "Beta({a}, {b}): {lower} vs {upper}, stated {}",
                cdf_accuracy(a, b)
            );
        }
    }
}
