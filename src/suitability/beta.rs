//! Success probability P(S | õ, o) as a Beta posterior over Bernoulli trials.

use std::fmt;
use std::str::FromStr;

use rand::Rng;
use rand_distr::Distribution;
use serde::{Deserialize, Serialize};

use super::SuitabilityError;

/// A number in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Serialize)]
#[serde(transparent)]
pub struct Probability(f64);

impl Probability {
    pub fn new(name: &'static str, value: f64) -> Result<Self, SuitabilityError> {
        if (0.0..=1.0).contains(&value) {
            Ok(Self(value))
        } else {
            Err(SuitabilityError::NotAProbability { name, value })
        }
    }

    pub fn get(self) -> f64 {
        self.0
    }
}

/// How outcome counts turn into Beta parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PosteriorForm {
    /// Beta(alpha0 + N+ - 1, beta0 + N- - 1), paper Eq. 3 and its reference
    /// implementation; needs alpha0 > 1 and beta0 > 1.
    #[default]
    Paper,
    /// Beta(alpha0 + N+, beta0 + N-), the textbook conjugate update.
    Conjugate,
}

impl PosteriorForm {
    pub fn as_str(self) -> &'static str {
        match self {
            PosteriorForm::Paper => "paper",
            PosteriorForm::Conjugate => "conjugate",
        }
    }
}

impl fmt::Display for PosteriorForm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for PosteriorForm {
    type Err = SuitabilityError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "paper" => Ok(PosteriorForm::Paper),
            "conjugate" => Ok(PosteriorForm::Conjugate),
            other => Err(SuitabilityError::UnknownPosterior(other.to_string())),
        }
    }
}

/// Outcome counts N+ and N- of one (object class, model class) pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Counts {
    pub successes: u64,
    pub failures: u64,
}

impl Counts {
    pub fn new(successes: u64, failures: u64) -> Self {
        Self {
            successes,
            failures,
        }
    }

    pub fn executions(self) -> u64 {
        self.successes.saturating_add(self.failures)
    }
}

/// Per-action settings of the model: the Beta prior, the threshold tau of
/// both heuristics, the sample count |B| of the selection estimate, and the
/// posterior form.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Hyperparameters {
    alpha0: f64,
    beta0: f64,
    tau: Probability,
    samples: u32,
    posterior: PosteriorForm,
}

impl Default for Hyperparameters {
    /// The paper's experimental values: alpha0 = beta0 = 3, tau = 0.6, |B| = 100.
    fn default() -> Self {
        Self {
            alpha0: 3.0,
            beta0: 3.0,
            tau: Probability(0.6),
            samples: 100,
            posterior: PosteriorForm::Paper,
        }
    }
}

impl Hyperparameters {
    /// The largest accepted |B|: a selection draws |B| samples per candidate.
    pub const MAX_SAMPLES: u32 = 100_000;

    /// The smallest accepted alpha0 and beta0 (and, with the `paper`
    /// posterior, alpha0 - 1 and beta0 - 1). Below it the Beta sampler's
    /// constants overflow (it divides by the smaller parameter) and its
    /// quantiles underflow to 0; 0.01 is well below Jeffreys' 0.5.
    pub const MIN_PRIOR: f64 = 0.01;

    /// The largest accepted alpha0 and beta0: a prior worth a million
    /// trials. With counts up to 10^9 on top, every posterior parameter stays
    /// where the interval and the sampler are tested to finish with finite
    /// values.
    pub const MAX_PRIOR: f64 = 1_000_000.0;

    pub fn new(
        alpha0: f64,
        beta0: f64,
        tau: f64,
        samples: u64,
        posterior: PosteriorForm,
    ) -> Result<Self, SuitabilityError> {
        for (name, value) in [("alpha0", alpha0), ("beta0", beta0)] {
            if !(Self::MIN_PRIOR..=Self::MAX_PRIOR).contains(&value) {
                return Err(SuitabilityError::PriorOutOfRange {
                    name,
                    min: Self::MIN_PRIOR,
                    max: Self::MAX_PRIOR,
                    value,
                });
            }
        }
        let paper_min = 1.0 + Self::MIN_PRIOR;
        if posterior == PosteriorForm::Paper && (alpha0 < paper_min || beta0 < paper_min) {
            return Err(SuitabilityError::PaperPriorTooSmall { alpha0, beta0 });
        }
        let tau = Probability::new("tau", tau)?;
        let samples = match u32::try_from(samples) {
            Ok(s) if (1..=Self::MAX_SAMPLES).contains(&s) => s,
            _ => {
                return Err(SuitabilityError::Samples {
                    value: samples,
                    max: Self::MAX_SAMPLES,
                });
            }
        };
        Ok(Self {
            alpha0,
            beta0,
            tau,
            samples,
            posterior,
        })
    }

    pub fn alpha0(&self) -> f64 {
        self.alpha0
    }

    pub fn beta0(&self) -> f64 {
        self.beta0
    }

    pub fn tau(&self) -> f64 {
        self.tau.get()
    }

    pub fn samples(&self) -> u32 {
        self.samples
    }

    pub fn posterior_form(&self) -> PosteriorForm {
        self.posterior
    }

    /// The Beta posterior for these counts (paper Eq. 3, or the conjugate form).
    pub fn posterior(&self, counts: Counts) -> BetaParams {
        // Counts beyond 2^53 lose precision in f64; no robot gets there.
        let (s, f) = (counts.successes as f64, counts.failures as f64);
        let (alpha, beta) = match self.posterior {
            PosteriorForm::Paper => (self.alpha0 + s - 1.0, self.beta0 + f - 1.0),
            PosteriorForm::Conjugate => (self.alpha0 + s, self.beta0 + f),
        };
        // Both are > 0: new() rejects priors that would allow anything else.
        BetaParams { alpha, beta }
    }
}

/// Parameters of a Beta distribution, both finite and > 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BetaParams {
    alpha: f64,
    beta: f64,
}

impl BetaParams {
    pub fn new(alpha: f64, beta: f64) -> Result<Self, SuitabilityError> {
        for (name, value) in [("alpha", alpha), ("beta", beta)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(SuitabilityError::OutOfRange {
                    name,
                    min: 0.0,
                    value,
                });
            }
        }
        Ok(Self { alpha, beta })
    }

    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    pub fn beta(&self) -> f64 {
        self.beta
    }

    /// The exact posterior mean alpha / (alpha + beta) = E[P(S=1)].
    pub fn mean(&self) -> f64 {
        self.alpha / (self.alpha + self.beta)
    }

    /// E[P(S=0)] = beta / (alpha + beta), used by the specification heuristic.
    pub fn mean_failure(&self) -> f64 {
        self.beta / (self.alpha + self.beta)
    }

    /// The paper's selection estimate of P(S=1): the mean of `samples` draws
    /// from the Beta, which adds a little exploration between close posteriors.
    pub fn sample_mean<R: Rng + ?Sized>(&self, rng: &mut R, samples: u32) -> f64 {
        let Ok(dist) = rand_distr::Beta::new(self.alpha, self.beta) else {
            // Unreachable for validated parameters; the exact mean is the
            // estimate's limit, so it is the honest fallback.
            return self.mean();
        };
        let n = samples.max(1);
        let sum: f64 = (0..n).map(|_| dist.sample(rng)).sum();
        sum / f64::from(n)
    }

    /// The equal-tailed credible interval holding `level` of the mass, e.g.
    /// 0.9 gives the 5% and 95% quantiles.
    ///
    /// Its cost is bounded for any parameters (see `quantile`); a NaN level
    /// gives the whole of [0, 1].
    pub fn interval(&self, level: f64) -> [f64; 2] {
        let level = if level.is_nan() {
            1.0
        } else {
            level.clamp(0.0, 1.0)
        };
        super::quantile::equal_tailed(self.alpha, self.beta, (1.0 - level) / 2.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn paper_posterior_subtracts_one() {
        let h = Hyperparameters::default();
        let b = h.posterior(Counts::new(7, 3));
        assert_eq!((b.alpha(), b.beta()), (9.0, 5.0));
        let prior = h.posterior(Counts::default());
        assert_eq!((prior.alpha(), prior.beta()), (2.0, 2.0));
        assert_eq!(prior.mean(), 0.5);
    }

    #[test]
    fn conjugate_posterior_adds_counts() {
        let h = Hyperparameters::new(1.0, 1.0, 0.8, 10, PosteriorForm::Conjugate).expect("valid");
        let b = h.posterior(Counts::new(3, 0));
        assert_eq!((b.alpha(), b.beta()), (4.0, 1.0));
        assert!((b.mean() - 0.8).abs() < 1e-12);
    }

    #[test]
    fn invalid_hyperparameters_are_rejected_with_a_reason() {
        use PosteriorForm::*;
        let cases: &[(f64, f64, f64, u64, PosteriorForm, &str)] = &[
            (1.0, 3.0, 0.6, 100, Paper, "alpha0 > 1"),
            (3.0, 0.5, 0.6, 100, Paper, "beta0 > 1"),
            (0.0, 1.0, 0.6, 100, Conjugate, "alpha0"),
            (-1.0, 1.0, 0.6, 100, Conjugate, "alpha0"),
            (f64::NAN, 3.0, 0.6, 100, Paper, "alpha0"),
            (3.0, f64::INFINITY, 0.6, 100, Paper, "beta0"),
            (3.0, 3.0, 1.5, 100, Paper, "tau"),
            (3.0, 3.0, -0.1, 100, Paper, "tau"),
            (3.0, 3.0, f64::NAN, 100, Paper, "tau"),
            (3.0, 3.0, 0.6, 0, Paper, "samples"),
            (3.0, 3.0, 0.6, 1_000_000, Paper, "samples"),
            // The findings of issue 7: a lopsided prior that hung the
            // interval, and subnormal priors that panicked statrs.
            (1e7, 3.0, 0.6, 100, Paper, "between 0.01 and 1000000"),
            (3.0, 1e7, 0.6, 100, Conjugate, "beta0 must be"),
            (
                5e-324,
                5e-324,
                0.6,
                100,
                Conjugate,
                "between 0.01 and 1000000",
            ),
            (0.009, 1.0, 0.6, 100, Conjugate, "alpha0"),
            (1.005, 3.0, 0.6, 100, Paper, "at least 1.01"),
        ];
        for &(a, b, t, s, p, needle) in cases {
            let err = Hyperparameters::new(a, b, t, s, p).expect_err("invalid");
            assert!(
                err.to_string().contains(needle),
                "{err} should mention {needle}"
            );
        }
        assert!(Hyperparameters::new(0.5, 0.5, 0.0, 1, Conjugate).is_ok());
        assert!(Hyperparameters::new(0.01, 1e6, 1.0, 100_000, Conjugate).is_ok());
        assert!(Hyperparameters::new(1.01, 1e6, 0.6, 1, Paper).is_ok());
        assert!("bayes".parse::<PosteriorForm>().is_err());
        assert_eq!("conjugate".parse::<PosteriorForm>(), Ok(Conjugate));
    }

    #[test]
    fn sample_mean_is_seeded_and_close_to_the_mean() {
        let b = BetaParams::new(9.0, 5.0).expect("valid");
        let mut r1 = ChaCha8Rng::seed_from_u64(7);
        let mut r2 = ChaCha8Rng::seed_from_u64(7);
        let x = b.sample_mean(&mut r1, 100);
        assert_eq!(x, b.sample_mean(&mut r2, 100));
        // sd of the mean of 100 draws is about 0.013; 0.06 is over 4 sd.
        assert!((x - b.mean()).abs() < 0.06, "{x}");
        let many = b.sample_mean(&mut r1, 100_000);
        assert!((many - b.mean()).abs() < 0.005, "{many}");
    }

    #[test]
    fn credible_interval_matches_known_quantiles() {
        // Beta(1,1) is uniform: the 90% interval is [0.05, 0.95].
        let u = BetaParams::new(1.0, 1.0).expect("valid").interval(0.9);
        assert!(
            (u[0] - 0.05).abs() < 1e-9 && (u[1] - 0.95).abs() < 1e-9,
            "{u:?}"
        );
        // Beta(2,2): CDF 3x^2 - 2x^3 = 0.05 at x = 0.135350...
        let b = BetaParams::new(2.0, 2.0).expect("valid").interval(0.9);
        assert!((b[0] - 0.135_350_0).abs() < 1e-6, "{b:?}");
        assert!((b[1] - 0.864_650_0).abs() < 1e-6, "{b:?}");
        let w = BetaParams::new(9.0, 5.0).expect("valid");
        let [lo, hi] = w.interval(0.9);
        assert!(lo < w.mean() && w.mean() < hi);
    }
}
