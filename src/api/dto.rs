//! Response pieces shared by several resources.

use serde::Serialize;
use utoipa::ToSchema;

use crate::suitability::{BetaParams, Counts, Hyperparameters};

/// Level of the credible interval on every candidate.
pub const INTERVAL_LEVEL: f64 = 0.9;

/// The Beta posterior of one (object class, model class) pair.
#[derive(Debug, Clone, Copy, Serialize, ToSchema, PartialEq)]
pub struct PairStats {
    pub successes: u64,
    pub failures: u64,
    pub alpha: f64,
    pub beta: f64,
    /// Exact posterior mean alpha / (alpha + beta).
    pub mean: f64,
    /// 90% equal-tailed credible interval [lo, hi] of the Beta.
    pub interval: [f64; 2],
}

impl PairStats {
    pub fn new(hyper: &Hyperparameters, counts: Counts) -> Self {
        let b = hyper.posterior(counts);
        Self::from_beta(counts, b)
    }

    pub fn from_beta(counts: Counts, b: BetaParams) -> Self {
        PairStats {
            successes: counts.successes,
            failures: counts.failures,
            alpha: b.alpha(),
            beta: b.beta(),
            mean: b.mean(),
            interval: b.interval(INTERVAL_LEVEL),
        }
    }
}
