//! Response pieces shared by several resources.

use serde::Serialize;
use utoipa::ToSchema;

use super::ClassDto;
use crate::ontology::Taxonomy;
use crate::service::answer::Assessed;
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

/// What every endpoint shows of one member õ of C_o; each endpoint's
/// candidate flattens it and adds only its own fields, so the shared ones
/// keep one name, one order and one meaning everywhere.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CandidateCore {
    pub object_class: ClassDto,
    /// `ancestor`, `sibling` or `child` (the first that applies).
    pub relation: RelationDto,
    /// s(o, õ).
    pub similarity: f64,
    pub model_id: i64,
    /// Outcomes of this candidate's model on o, with the exact posterior
    /// mean and its 90% credible interval.
    #[serde(flatten)]
    pub stats: PairStats,
}

impl CandidateCore {
    pub fn new(t: &Taxonomy, a: &Assessed) -> Self {
        CandidateCore {
            object_class: ClassDto::new(t, a.member.class),
            relation: a.member.relation.into(),
            similarity: a.member.similarity,
            model_id: a.model_id,
            stats: PairStats::from_beta(a.counts, a.beta),
        }
    }
}

/// How a cluster member is related to the object class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = Relation)]
pub enum RelationDto {
    Ancestor,
    Sibling,
    Child,
}

impl From<crate::ontology::Relation> for RelationDto {
    fn from(r: crate::ontology::Relation) -> Self {
        use crate::ontology::Relation;
        match r {
            Relation::Ancestor => RelationDto::Ancestor,
            Relation::Sibling => RelationDto::Sibling,
            Relation::Child => RelationDto::Child,
        }
    }
}

/// Why the specification heuristic says o needs (or does not need) a model
/// of its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum NewModelReason {
    /// C_o is empty (or every member was excluded).
    EmptyCluster,
    /// Every candidate has p_failure >= tau.
    AllUnsuitable,
    /// o has its own model, so none is needed (heuristics and dashboards only).
    OwnModel,
}

impl From<crate::suitability::SpecificationReason> for NewModelReason {
    fn from(r: crate::suitability::SpecificationReason) -> Self {
        use crate::suitability::SpecificationReason;
        match r {
            SpecificationReason::EmptyCluster => NewModelReason::EmptyCluster,
            SpecificationReason::AllUnsuitable => NewModelReason::AllUnsuitable,
        }
    }
}

/// The verdict of the generalisation heuristic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
#[schema(as = GeneralisationReason)]
pub enum GeneralisationReasonDto {
    AllSiblingsMeetTau,
    NoSiblings,
    SiblingsBelowTau,
}

impl From<crate::suitability::GeneralisationReason> for GeneralisationReasonDto {
    fn from(r: crate::suitability::GeneralisationReason) -> Self {
        use crate::suitability::GeneralisationReason;
        match r {
            GeneralisationReason::AllSiblingsMeetTau => GeneralisationReasonDto::AllSiblingsMeetTau,
            GeneralisationReason::NoSiblings => GeneralisationReasonDto::NoSiblings,
            GeneralisationReason::SiblingsBelowTau => GeneralisationReasonDto::SiblingsBelowTau,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text<T: Serialize>(v: &T) -> String {
        serde_json::to_string(v).unwrap_or_default()
    }

    #[test]
    fn dto_enums_serialise_as_the_domain_strings() {
        use crate::ontology::Relation;
        use crate::suitability::{GeneralisationReason, SpecificationReason};
        for r in [Relation::Ancestor, Relation::Sibling, Relation::Child] {
            assert_eq!(text(&RelationDto::from(r)), format!("\"{}\"", r.as_str()));
        }
        for r in [
            SpecificationReason::EmptyCluster,
            SpecificationReason::AllUnsuitable,
        ] {
            assert_eq!(
                text(&NewModelReason::from(r)),
                format!("\"{}\"", r.as_str())
            );
        }
        assert_eq!(text(&NewModelReason::OwnModel), "\"own_model\"");
        for r in [
            GeneralisationReason::AllSiblingsMeetTau,
            GeneralisationReason::NoSiblings,
            GeneralisationReason::SiblingsBelowTau,
        ] {
            assert_eq!(
                text(&GeneralisationReasonDto::from(r)),
                format!("\"{}\"", r.as_str())
            );
        }
    }
}
