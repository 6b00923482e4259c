//! The pieces of an answer that the use cases and their explanations
//! share. They sit below `select`, `heuristics` and `explain`, so that the
//! sentences can be built from them without `explain` depending on the use
//! cases that call it.

use crate::ontology::{ClassId, ClusterMember};
pub use crate::suitability::Decision;
use crate::suitability::{BetaParams, Counts};

/// What the robot should do with a selection, from the paper's rules:
/// Algorithm 1 picks the model, the specification heuristic says whether a
/// new one is needed.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum NextStep {
    /// A model was selected and no new one is needed: execute it and report.
    Execute,
    /// A model was selected, but every candidate's failure mean is ≥ τ:
    /// execute it (it is still the best there is) and also learn a model.
    ExecuteAndLearn,
    /// No model (C_o is empty or fully excluded): learn one and register it.
    Learn,
}

impl NextStep {
    pub fn of(has_model: bool, new_model_needed: bool) -> NextStep {
        match (has_model, new_model_needed) {
            (false, _) => NextStep::Learn,
            (true, true) => NextStep::ExecuteAndLearn,
            (true, false) => NextStep::Execute,
        }
    }
}

/// One member of C_o with its model and the counts of that model on o.
#[derive(Debug, Clone, Copy)]
pub struct Assessed {
    pub member: ClusterMember,
    pub model_id: i64,
    pub counts: Counts,
    pub beta: BetaParams,
}

/// One member õ of C_o as a selection scored it.
#[derive(Debug, Clone)]
pub struct ScoredCandidate {
    /// õ, its model and the Beta of that model used on o.
    pub assessed: Assessed,
    /// The |B|-draw estimate of P(S=1 | õ, o) (the exact mean for an
    /// excluded candidate, which is not updated, and under `thompson`,
    /// which draws no such estimate).
    pub p_success: f64,
    pub prior: f64,
    /// P_{t+1}; equal to `prior` under `thompson`, which leaves P_t alone.
    pub posterior: f64,
    /// Thompson's draw θ from the Beta posterior and θ · s^w; `None` under
    /// `paper` and for an excluded candidate.
    pub theta: Option<f64>,
    pub score: Option<f64>,
    pub chosen: bool,
    pub excluded: bool,
}

/// M_o used on one sibling of o.
#[derive(Debug, Clone, Copy)]
pub struct SiblingCheck {
    pub class: ClassId,
    pub counts: Counts,
    pub beta: BetaParams,
    /// Whether the posterior mean meets tau.
    pub meets: bool,
}
