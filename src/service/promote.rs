//! Promotion of a model to its class's parents when the generalisation
//! heuristic holds.

use thiserror::Error;

use super::heuristics::{GeneralisationCheck, assess_generalisation};
use super::{Service, ServiceError};
use crate::store::{Inserted, ModelRecord, NewModel, StoreError};
use crate::suitability::GeneralisationReason;

/// Why a promotion did not happen.
#[derive(Debug, Error)]
pub enum PromoteError {
    /// Refused on the evidence or the catalog; `reason` is machine-readable.
    #[error("{detail}")]
    Refused {
        reason: &'static str,
        detail: String,
    },
    #[error(transparent)]
    Service(#[from] ServiceError),
}

impl From<StoreError> for PromoteError {
    fn from(e: StoreError) -> Self {
        PromoteError::Service(e.into())
    }
}

/// The new models, one per parent, and the heuristic as it held.
#[derive(Debug, Clone)]
pub struct Promotion {
    pub promoted_from: i64,
    pub models: Vec<ModelRecord>,
    pub check: GeneralisationCheck,
}

fn refused(reason: &'static str, detail: String) -> PromoteError {
    PromoteError::Refused { reason, detail }
}

impl Service {
    /// Registers a copy of model `id` (same action, mode, parameters, uri and
    /// training figures; the name gets a ` (promoted to Parent)` suffix) for
    /// every parent of its class, in one change, when the generalisation
    /// heuristic holds; otherwise a refusal says why.
    pub async fn promote(&self, id: i64) -> Result<Promotion, PromoteError> {
        let promotion = self
            .change(async |tx, catalog| -> Result<_, PromoteError> {
                let t = catalog.taxonomy();
                let source = match tx.model(id).await? {
                    Some(m) if m.retired_at.is_none() => m,
                    Some(_) => {
                        return Err(ServiceError::NotFound(format!("model {id} is retired")).into());
                    }
                    None => {
                        return Err(ServiceError::NotFound(format!("no model with id {id}")).into());
                    }
                };
                let (action, mode) = (source.action.as_str(), source.mode.as_str());
                let o = match t.lookup(&source.object_class) {
                    Ok(c) if t.iri(c) == source.object_class => c,
                    _ => {
                        return Err(refused(
                            "class_not_in_ontology",
                            format!(
                                "model {id} is for class {}, which the active ontology does not contain",
                                source.object_class
                            ),
                        ));
                    }
                };
                let parents = t.parents(o).to_vec();
                if parents.contains(&t.root()) {
                    return Err(refused(
                        "parent_is_root",
                        format!(
                            "the parent of {} is owl:Thing, the root; a model is not promoted to everything",
                            t.iri(o)
                        ),
                    ));
                }
                let counts = tx
                    .counts_for_model_class(action, mode, &source.object_class)
                    .await?;
                let check = assess_generalisation(
                    catalog.clone(),
                    action,
                    mode,
                    o,
                    (id, source.lineage),
                    &counts,
                );
                if !check.verdict.general {
                    if check.siblings.is_empty() {
                        return Err(refused(
                            GeneralisationReason::NoSiblings.as_str(),
                            format!(
                                "{} has no siblings, so nothing shows the model generalises",
                                t.iri(o)
                            ),
                        ));
                    }
                    let below: Vec<&str> = check
                        .siblings
                        .iter()
                        .filter(|s| !s.meets)
                        .map(|s| t.name(s.class))
                        .collect();
                    return Err(refused(
                        GeneralisationReason::SiblingsBelowTau.as_str(),
                        format!(
                            "the generalisation heuristic does not hold: siblings below tau = {}: {}",
                            check.tau,
                            below.join(", ")
                        ),
                    ));
                }
                let mut created = Vec::with_capacity(parents.len());
                for &p in &parents {
                    let new = NewModel {
                        action: source.action.clone(),
                        mode: source.mode.clone(),
                        object_class: t.iri(p).to_string(),
                        name: format!("{} (promoted to {})", source.name, t.name(p)),
                        parameters: source.parameters.clone(),
                        uri: source.uri.clone(),
                        training_executions: source.training_executions,
                        training_successes: source.training_successes,
                        promoted_from: Some(id),
                        // A promoted model is a new model of another class:
                        // its record on objects starts from the prior.
                        carry_evidence: false,
                    };
                    // The slot is checked inside the change; an occupied one
                    // drops the change, and with it the parents done so far.
                    match tx.insert_model(&new, false).await? {
                        Inserted::Model { model, .. } => created.push(model),
                        Inserted::Occupied(m) => {
                            return Err(refused(
                                "parent_has_model",
                                format!(
                                    "parent {} already has an active model ({}) for action '{}', mode '{}'",
                                    t.iri(p),
                                    m.id,
                                    action,
                                    mode
                                ),
                            ));
                        }
                    }
                }
                let next = catalog.with_models(created.iter().cloned());
                Ok((
                    Promotion {
                        promoted_from: id,
                        models: created,
                        check,
                    },
                    next,
                ))
            })
            .await?;
        tracing::info!(
            from = id,
            to = ?promotion.models.iter().map(|m| m.id).collect::<Vec<_>>(),
            "model promoted"
        );
        Ok(promotion)
    }
}
