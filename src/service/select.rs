//! Selecting an execution model for an object class (paper Algorithm 1, or
//! Thompson sampling when the action's policy says so).
//!
//! The request is resolved and Algorithm 1 computed inside the store's
//! transaction ([`SelectionPlan`]), on the catalog current at that moment
//! and the object's P_t as the store serialises it, so a selection never
//! runs on a catalog older than the last committed change and two
//! selections of one object always see each other's P_t.

use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use serde_json::Value;

use super::actions::{require_action, require_mode};
use super::answer::Assessed;
pub use super::answer::{Decision, NextStep, ScoredCandidate};
use super::explain;
use super::idempotency::{self, Endpoint, IdempotencyKey};
use super::{CATALOG_ATTEMPTS, Service, ServiceError, catalog_kept_moving, resolve};
use crate::catalog::{Catalog, Knowledge, ModelGroup};
use crate::ontology::{ClassId, ClusterMember, Taxonomy};
use crate::store::{
    ByLineage, ModelRecord, ObjectKey, Rejection, SelectionDecided, SelectionOp, SelectionPlan,
    SelectionRow, SelectionStored, SelectionTarget, StoreError, now,
};
use crate::suitability::{
    self, BetaParams, Candidate, Counts, Hyperparameters, Policy, PolicySelection, Propensity,
    SpecificationReason, SuitabilityState,
};

/// Upper bound on `exclude`, so a request cannot make the writer resolve an
/// arbitrary number of names.
pub const MAX_EXCLUDE: usize = 1000;

/// A selection request; names are already checked (action, mode, robot).
#[derive(Debug, Clone)]
pub struct SelectRequest {
    pub action: String,
    pub mode: String,
    /// IRI or unique local name.
    pub object_class: String,
    pub robot_id: Option<String>,
    pub seed: u64,
    /// Model classes not to use this time (IRIs or unique local names).
    pub exclude: Vec<String>,
}

/// An answered selection, as the response is rendered from it.
#[derive(Debug)]
pub struct Selected<'a> {
    pub id: i64,
    pub action: &'a str,
    pub mode: &'a str,
    pub object: ClassId,
    pub robot_id: Option<&'a str>,
    pub decision: Decision,
    /// The action's policy, which made this selection.
    pub policy: Policy,
    /// The probability that `policy` chooses `model` on these inputs
    /// (certain for an own model, a single candidate or none at all).
    pub propensity: Propensity,
    pub model: Option<&'a ModelRecord>,
    /// Updates applied to the object's P_t, this one included.
    pub t: u64,
    /// C_o with each member's scores; empty for `own_model`.
    pub candidates: Vec<ScoredCandidate>,
    pub reason: Option<SpecificationReason>,
    pub seed: u64,
    pub created_at: &'a str,
    /// One sentence for a person, built from the numbers above.
    pub explanation: String,
    /// The action's τ this selection was made with.
    pub tau: f64,
}

impl Selected<'_> {
    pub fn next_step(&self) -> NextStep {
        NextStep::of(self.model.is_some(), self.reason.is_some())
    }
}

/// Renders the stored response document of a selection.
pub type RenderSelection = fn(&Taxonomy, &Selected<'_>) -> Result<String, ServiceError>;

/// The answer to a selection request.
#[derive(Debug, Clone, PartialEq)]
pub enum SelectionAnswer {
    /// Stored now: its response document and decision.
    Created {
        response: String,
        decision: Decision,
    },
    /// A retry with a used key: the first response, nothing stored.
    Replayed(String),
}

impl Service {
    /// Selects a model, stores the answer with P_{t+1}, and returns it.
    /// With a key, `canonical` is the request as the client sent it,
    /// hashed to tell a retry from a different request.
    pub async fn select(
        &self,
        request: SelectRequest,
        key: Option<(IdempotencyKey, &Value)>,
        render: RenderSelection,
    ) -> Result<SelectionAnswer, ServiceError> {
        if request.exclude.len() > MAX_EXCLUDE {
            return Err(ServiceError::Invalid(format!(
                "'exclude' lists more than {MAX_EXCLUDE} classes"
            )));
        }
        let claim = key.map(|(k, canonical)| k.claim(canonical));
        let request = Arc::new(request);
        let mut attempt = 1;
        loop {
            let plan = Plan {
                knowledge: Arc::clone(&self.knowledge),
                request: Arc::clone(&request),
                render,
                resolved: None,
                version: None,
            };
            let op = SelectionOp {
                claim: claim.clone(),
                plan: Box::new(plan),
            };
            match self.store.select(op).await {
                Ok(SelectionStored::Recorded(row)) => {
                    return Ok(SelectionAnswer::Created {
                        response: row.response,
                        decision: row.decision,
                    });
                }
                Ok(SelectionStored::KeyUsed(used)) => {
                    let Some(claim) = &claim else {
                        return Err(ServiceError::Internal(
                            "the store found a key for a selection without one".into(),
                        ));
                    };
                    return idempotency::replay(claim, used, Endpoint::Selection)
                        .map(SelectionAnswer::Replayed);
                }
                // Another replica changed the catalog after this plan
                // resolved its names: nothing was stored; plan again on
                // the new catalog.
                Err(StoreError::CatalogMoved) if attempt < CATALOG_ATTEMPTS => {
                    attempt += 1;
                    self.refresh_catalog().await?;
                }
                Err(StoreError::CatalogMoved) => return Err(catalog_kept_moving()),
                Err(e) => return Err(e.into()),
            }
        }
    }
}

struct Resolved {
    catalog: Arc<Catalog>,
    object: ClassId,
    excluded: Vec<ClassId>,
}

struct Plan {
    knowledge: Arc<Knowledge>,
    request: Arc<SelectRequest>,
    render: RenderSelection,
    resolved: Option<Resolved>,
    /// The catalog version `target` resolved on, kept when it refused too:
    /// a refusal on a catalog another replica has changed since may be
    /// wrong (a model or mode registered meanwhile), so the store tells.
    version: Option<u64>,
}

impl SelectionPlan for Plan {
    fn catalog_version(&self) -> Option<u64> {
        self.version
    }

    fn target(&mut self) -> Result<SelectionTarget, Rejection> {
        // Taken now, inside the store's serialisation, not when the request
        // arrived: a catalog change committed before this point is visible
        // (on PostgreSQL the store checks the version again inside its
        // transaction).
        let (catalog, version) = self.knowledge.snapshot_at();
        self.version = Some(version);
        let r = &self.request;
        require_action(&catalog, &r.action)?;
        require_mode(&catalog, &r.action, &r.mode)?;
        let object = resolve(&catalog, "object_class", &r.object_class)?;
        let mut excluded = r
            .exclude
            .iter()
            .map(|e| resolve(&catalog, "exclude", e))
            .collect::<Result<Vec<ClassId>, ServiceError>>()?;
        excluded.sort_unstable();
        excluded.dedup();
        let own = own_model(&catalog, r, object, &excluded).is_some();
        let key = ObjectKey {
            action: r.action.clone(),
            mode: r.mode.clone(),
            object_class: catalog.taxonomy().iri(object).to_string(),
        };
        self.resolved = Some(Resolved {
            catalog,
            object,
            excluded,
        });
        Ok(SelectionTarget {
            key,
            needs_counts: !own,
        })
    }

    fn decide(
        self: Box<Self>,
        id: i64,
        state: &SuitabilityState,
        counts: &HashMap<String, ByLineage>,
    ) -> Result<SelectionDecided, Rejection> {
        let Some(resolved) = &self.resolved else {
            return Err(
                ServiceError::Internal("selection decided before its target".into()).into(),
            );
        };
        let r = &self.request;
        let catalog = &resolved.catalog;
        let t = catalog.taxonomy();
        // From the same in-memory catalog as the models: no query, and never
        // a policy newer or older than the hyperparameters beside it.
        let policy = catalog.policy(&r.action);
        let answer = match own_model(catalog, r, resolved.object, &resolved.excluded) {
            Some(model) => Answer {
                decision: Decision::OwnModel,
                model: Some(model),
                t: state.t,
                candidates: Vec::new(),
                reason: None,
                next: None,
                propensity: Propensity::CERTAIN,
            },
            None => {
                let inputs = Inputs {
                    taxonomy: t,
                    group: catalog.group(&r.action, &r.mode),
                    hyper: catalog.hyper(&r.action),
                    policy,
                    object: resolved.object,
                    excluded: &resolved.excluded,
                    seed: r.seed,
                };
                generalise(&inputs, state, counts)?
            }
        };
        let created_at = now();
        let tau = catalog.hyper(&r.action).tau();
        let explanation = explain::selection(
            t,
            resolved.object,
            answer.decision,
            &answer.candidates,
            answer.reason,
            tau,
        );
        let selected = Selected {
            id,
            action: &r.action,
            mode: &r.mode,
            object: resolved.object,
            robot_id: r.robot_id.as_deref(),
            decision: answer.decision,
            policy,
            propensity: answer.propensity,
            model: answer.model.map(AsRef::as_ref),
            t: answer.t,
            candidates: answer.candidates,
            reason: answer.reason,
            seed: r.seed,
            created_at: &created_at,
            explanation,
            tau,
        };
        let response = (self.render)(t, &selected)?;
        let row = SelectionRow {
            decision: answer.decision,
            robot_id: r.robot_id.clone(),
            model_id: answer.model.map(|m| m.id),
            model_class: answer.model.map(|m| m.object_class.clone()),
            t: answer.t,
            policy,
            propensity: answer.propensity,
            response,
            created_at,
        };
        Ok(SelectionDecided {
            row,
            next: answer.next,
        })
    }
}

/// The object's own active model, unless the request excludes it.
fn own_model<'c>(
    catalog: &'c Catalog,
    r: &SelectRequest,
    object: ClassId,
    excluded: &[ClassId],
) -> Option<&'c Arc<ModelRecord>> {
    catalog
        .group(&r.action, &r.mode)
        .model(object)
        .filter(|_| excluded.binary_search(&object).is_err())
}

thread_local! {
    /// C_o is rebuilt for every selection; reusing the buffer keeps the hot
    /// path from allocating it each time.
    static CLUSTER: RefCell<Vec<ClusterMember>> = const { RefCell::new(Vec::new()) };
}

/// The in-memory inputs of one selection.
struct Inputs<'a> {
    taxonomy: &'a Taxonomy,
    group: &'a ModelGroup,
    hyper: Hyperparameters,
    policy: Policy,
    object: ClassId,
    excluded: &'a [ClassId],
    seed: u64,
}

/// The decision, and the state to store when it updated P_t.
struct Answer<'c> {
    decision: Decision,
    model: Option<&'c Arc<ModelRecord>>,
    t: u64,
    candidates: Vec<ScoredCandidate>,
    reason: Option<SpecificationReason>,
    next: Option<SuitabilityState>,
    propensity: Propensity,
}

/// Algorithm 1 after `getModel(o)` found nothing, with the action's policy
/// choosing among C_o. Runs with no I/O on the P_t and pair counts the
/// store read in its transaction.
fn generalise<'c>(
    inputs: &Inputs<'c>,
    state: &SuitabilityState,
    counts: &HashMap<String, ByLineage>,
) -> Result<Answer<'c>, ServiceError> {
    let t = inputs.taxonomy;
    CLUSTER.with_borrow_mut(|members| {
        t.cluster_into(inputs.object, &inputs.group.classes, members);
        // C_o only holds classes with a model, so every member is kept; the
        // model and counts ride along in a parallel vector because `select`
        // takes the candidates as a plain slice.
        let mut cands: Vec<Candidate<'_>> = Vec::with_capacity(members.len());
        let mut extra: Vec<(&ClusterMember, &'c Arc<ModelRecord>, Counts)> =
            Vec::with_capacity(members.len());
        for m in members.iter() {
            let Some(model) = inputs.group.model(m.class) else {
                continue;
            };
            let key = t.iri(m.class);
            // The record of this model's lineage only: a model that
            // replaced another without its evidence starts from the prior.
            let c = counts
                .get(key)
                .map_or_else(Counts::default, |p| p.of(model.lineage));
            cands.push(Candidate {
                key,
                similarity: m.similarity,
                beta: inputs.hyper.posterior(c),
                eligible: inputs.excluded.binary_search(&m.class).is_err(),
            });
            extra.push((m, model, c));
        }
        let scored = |i: usize, p_success: f64, prior: f64, posterior: f64, chosen: bool| {
            let (cand, (m, model, c)) = (&cands[i], &extra[i]);
            ScoredCandidate {
                assessed: Assessed {
                    member: **m,
                    model_id: model.id,
                    counts: *c,
                    beta: cand.beta,
                },
                p_success,
                prior,
                posterior,
                theta: None,
                score: None,
                chosen,
                excluded: !cand.eligible,
            }
        };

        if !cands.iter().any(|c| c.eligible) {
            // Nothing to choose from: P_t stays as it is, and o needs a model
            // of its own (an excluded cluster is as good as an empty one here).
            let keys: Vec<&str> = cands.iter().map(|c| c.key).collect();
            let candidates = state
                .carried_over(&keys)
                .into_iter()
                .enumerate()
                .map(|(i, p)| scored(i, cands[i].beta.mean(), p, p, false))
                .collect();
            return Ok(Answer {
                decision: Decision::None,
                model: None,
                t: state.t,
                candidates,
                reason: Some(SpecificationReason::EmptyCluster),
                next: None,
                // Nothing to choose: no policy could have answered otherwise.
                propensity: Propensity::CERTAIN,
            });
        }

        let mut rng = ChaCha8Rng::seed_from_u64(inputs.seed);
        let selection = inputs
            .policy
            .select(state, &cands, &inputs.hyper, &mut rng)?;
        let betas: Vec<BetaParams> = cands.iter().map(|c| c.beta).collect();
        let spec = suitability::specification(&betas, inputs.hyper.tau());
        let chosen = selection.chosen();
        // From the inputs the policy chose from (P_t before this update),
        // drawing, if at all, after the selection's own draws.
        let propensity = suitability::of_choice(
            inputs.policy,
            state,
            &cands,
            &inputs.hyper,
            chosen,
            &mut rng,
        )?;
        let model = extra
            .get(chosen)
            .map(|e| e.1)
            .ok_or_else(|| ServiceError::Internal("chosen candidate has no model".into()))?;
        let (candidates, next) = match selection {
            PolicySelection::Paper(s) => {
                let candidates = s
                    .scored
                    .iter()
                    .enumerate()
                    .map(|(i, x)| scored(i, x.p_success, x.prior, x.posterior, i == chosen))
                    .collect();
                (candidates, Some(s.next))
            }
            PolicySelection::Thompson(s) => {
                // P_t is shown as the next `paper` selection would start from
                // it, and stays as stored: Thompson neither reads nor moves it.
                let keys: Vec<&str> = cands.iter().map(|c| c.key).collect();
                let candidates = state
                    .carried_over(&keys)
                    .into_iter()
                    .zip(&s.scored)
                    .enumerate()
                    .map(|(i, (p, x))| ScoredCandidate {
                        theta: x.theta,
                        score: x.score,
                        ..scored(i, cands[i].beta.mean(), p, p, i == chosen)
                    })
                    .collect();
                (candidates, None)
            }
        };
        Ok(Answer {
            decision: Decision::Generalised,
            model: Some(model),
            t: next.as_ref().map_or(state.t, |n| n.t),
            candidates,
            reason: spec.reason,
            next,
            propensity,
        })
    })
}
