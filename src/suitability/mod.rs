//! The paper's probabilistic model, with no I/O: Beta success posteriors
//! (Eq. 3), the recursive suitability update and model selection (Eq. 1,
//! Algorithm 1), Thompson sampling as an alternative policy, and the
//! generalisation and specification heuristics.
//!
//! Every random draw comes from an RNG the caller passes in, so a seeded
//! caller gets a reproducible result.

mod beta;
mod decision;
mod heuristics;
mod policy;
mod propensity;
#[cfg(test)]
mod properties;
mod quantile;
mod recursive;

pub use beta::{BetaParams, Counts, Hyperparameters, PosteriorForm, Probability};
pub use decision::Decision;
pub use heuristics::{
    Generalisation, GeneralisationReason, Specification, SpecificationReason, best_generalising,
    generalisation, specification,
};
pub use policy::{
    Policy, PolicyKind, PolicySelection, ThompsonScored, ThompsonSelection, thompson,
};
pub use propensity::{
    Arm, MAX_EXACT_ARMS, MC_DRAWS, Propensity, PropensityMethod, of_choice, of_policy,
    thompson_family, thompson_family_all, thompson_log_weight,
};
pub use recursive::{Candidate, Scored, Selection, SuitabilityState, select};

use thiserror::Error;

/// A value outside the domain of the model.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SuitabilityError {
    #[error("{name} must be a probability in [0, 1], got {value}")]
    NotAProbability { name: &'static str, value: f64 },
    #[error("{name} must be a finite number greater than {min}, got {value}")]
    OutOfRange {
        name: &'static str,
        min: f64,
        value: f64,
    },
    #[error("{name} must be a number between {min} and {max}, got {value}")]
    PriorOutOfRange {
        name: &'static str,
        min: f64,
        max: f64,
        value: f64,
    },
    #[error(
        "the 'paper' posterior Beta(alpha0 + N+ - 1, beta0 + N- - 1) needs alpha0 > 1 and beta0 > 1, in fact at least 1.01 so that its prior Beta(alpha0 - 1, beta0 - 1) has parameters of at least 0.01 (got alpha0 = {alpha0}, beta0 = {beta0}); use larger values or the 'conjugate' posterior"
    )]
    PaperPriorTooSmall { alpha0: f64, beta0: f64 },
    #[error("samples must be between 1 and {max}, got {value}")]
    Samples { value: u64, max: u32 },
    #[error("unknown posterior form '{0}': use 'paper' or 'conjugate'")]
    UnknownPosterior(String),
    #[error("unknown policy '{0}': use 'paper', 'thompson' or 'thompson:w=W'")]
    UnknownPolicy(String),
    #[error("similarity_weight applies only to the 'thompson' policy")]
    WeightWithoutThompson,
    #[error("every candidate model is excluded; nothing is left to select")]
    AllExcluded,
    #[error("candidate {index} is not one of the {len} candidates")]
    UnknownCandidate { index: usize, len: usize },
}
