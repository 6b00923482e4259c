//! Reporting the outcome of an execution: store it and add it to its pair's
//! counts (and so its Beta posterior), atomically, once per selection and
//! once per idempotency key.

use std::sync::Arc;

use serde_json::Value;

use super::actions::{MAX_SUGGESTIONS, require_action, require_mode, suggest_names};
use super::idempotency::{self, Endpoint, IdempotencyKey};
use super::{CATALOG_ATTEMPTS, Service, ServiceError, catalog_kept_moving, resolve};
use crate::catalog::{Catalog, Knowledge};
use crate::store::{
    OutcomeOp, OutcomePlan, OutcomeRow, Rejection, Reported, SelectionRef, StoreError,
};
use crate::suitability::Counts;

/// What an outcome is about.
#[derive(Debug, Clone)]
pub enum OutcomeTarget {
    /// The execution a selection answered.
    Selection(i64),
    /// A pair named directly (IRIs or unique local names); action and mode
    /// already checked.
    Pair {
        action: String,
        mode: String,
        object_class: String,
        model_class: String,
    },
}

#[derive(Debug, Clone)]
pub struct ReportRequest {
    pub target: OutcomeTarget,
    pub success: bool,
    pub robot_id: Option<String>,
    pub details: Value,
}

/// A stored outcome, as the response is rendered from it.
#[derive(Debug)]
pub struct Recorded<'a> {
    pub outcome_id: i64,
    pub created_at: &'a str,
    pub row: &'a OutcomeRow,
    /// The pair's counts with this outcome.
    pub counts: Counts,
}

/// Renders the response document of a stored outcome.
pub type RenderOutcome = fn(&Catalog, &Recorded<'_>) -> Result<String, ServiceError>;

/// The answer to a report.
#[derive(Debug, Clone, PartialEq)]
pub enum ReportAnswer {
    /// Stored now: the response document.
    Created(String),
    /// A retry with a used key: the first response, nothing stored.
    Replayed(String),
}

impl Service {
    /// Records an outcome. With a key, `canonical` is the request as the
    /// client sent it, hashed to tell a retry from a different request.
    pub async fn report(
        &self,
        request: ReportRequest,
        key: Option<(IdempotencyKey, &Value)>,
        render: RenderOutcome,
    ) -> Result<ReportAnswer, ServiceError> {
        let claim = key.map(|(k, canonical)| k.claim(canonical));
        let request = Arc::new(request);
        let mut attempt = 1;
        loop {
            let plan = Plan {
                knowledge: Arc::clone(&self.knowledge),
                request: Arc::clone(&request),
                render,
                catalog: None,
            };
            let op = OutcomeOp {
                claim: claim.clone(),
                plan: Box::new(plan),
            };
            match self.store.report(op).await {
                Ok(Reported::Recorded(text)) => return Ok(ReportAnswer::Created(text)),
                Ok(Reported::KeyUsed(used)) => {
                    let Some(claim) = &claim else {
                        return Err(ServiceError::Internal(
                            "the store found a key for a report without one".into(),
                        ));
                    };
                    return idempotency::replay(claim, used, Endpoint::Outcome)
                        .map(ReportAnswer::Replayed);
                }
                // As for a selection: nothing was stored; plan again.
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

struct Plan {
    knowledge: Arc<Knowledge>,
    request: Arc<ReportRequest>,
    render: RenderOutcome,
    /// The catalog `resolve` used, with its version.
    catalog: Option<(Arc<Catalog>, u64)>,
}

impl OutcomePlan for Plan {
    fn catalog_version(&self) -> Option<u64> {
        self.catalog.as_ref().map(|(_, v)| *v)
    }

    fn selection_id(&self) -> Option<i64> {
        match self.request.target {
            OutcomeTarget::Selection(id) => Some(id),
            OutcomeTarget::Pair { .. } => None,
        }
    }

    fn resolve(&mut self, selection: Option<&SelectionRef>) -> Result<OutcomeRow, Rejection> {
        let (catalog, version) = self.knowledge.snapshot_at();
        // Kept before any refusal: one on a catalog another replica has
        // changed since may be wrong, and the store checks the version.
        self.catalog = Some((Arc::clone(&catalog), version));
        let r = &self.request;
        let row = match &r.target {
            OutcomeTarget::Selection(id) => {
                let s = selection
                    .ok_or_else(|| ServiceError::NotFound(format!("no selection with id {id}")))?;
                let Some(model_class) = s.model_class.as_ref().filter(|_| s.model_id.is_some())
                else {
                    return Err(ServiceError::Conflict(format!(
                        "selection {id} found no model (decision '{}'); there is no execution to report",
                        s.decision.as_str()
                    ))
                    .into());
                };
                // A report names the robot that executed, and that is the
                // robot the selection was made for; another id is a mix-up
                // (wrong selection id or a shared token), not a hand-over.
                if let (Some(reported), Some(selected)) = (&r.robot_id, &s.robot_id)
                    && reported != selected
                {
                    return Err(ServiceError::Conflict(format!(
                        "selection {id} was made for robot '{selected}', not '{reported}'; report it as '{selected}' or without robot_id"
                    ))
                    .into());
                }
                if let Some(outcome) = s.outcome_id {
                    return Err(ServiceError::Conflict(format!(
                        "selection {id} already has an outcome ({outcome}); a selection accepts one"
                    ))
                    .into());
                }
                // A selection made before the upload of the active version
                // names IRIs that upload may have carried to new ones: the
                // outcome counts, and is recorded, under the new IRIs (the
                // selection keeps its own).
                let carried = &catalog.ontology;
                // The executed model's lineage, even if it was replaced or
                // retired since: the outcome is its evidence, not its
                // successor's (unless the successor carried it).
                let model_id = s.model_id.unwrap_or_default();
                let lineage = catalog
                    .lineage_of(&s.action, &s.mode, model_id)
                    .ok_or_else(|| {
                        ServiceError::Internal(format!(
                            "selection {id} names model {model_id}, which the catalog does not know"
                        ))
                    })?;
                OutcomeRow {
                    selection_id: Some(*id),
                    action: s.action.clone(),
                    mode: s.mode.clone(),
                    object_class: carried.carried(&s.object_class).to_string(),
                    model_class: carried.carried(model_class).to_string(),
                    model_id: s.model_id,
                    lineage,
                    success: r.success,
                    robot_id: r.robot_id.clone().or_else(|| s.robot_id.clone()),
                    details: r.details.clone(),
                }
            }
            OutcomeTarget::Pair {
                action,
                mode,
                object_class,
                model_class,
            } => {
                let t = catalog.taxonomy();
                require_action(&catalog, action)?;
                require_mode(&catalog, action, mode)?;
                let object = resolve(&catalog, "object_class", object_class)?;
                let class = resolve(&catalog, "model_class", model_class)?;
                // Evidence for a model that does not exist would count for
                // nothing now and for an unrelated model registered later.
                let model = catalog
                    .group(action, mode)
                    .model(class)
                    .ok_or_else(|| no_model_for_outcome(&catalog, action, mode, class))?;
                OutcomeRow {
                    selection_id: None,
                    action: action.clone(),
                    mode: mode.clone(),
                    object_class: t.iri(object).to_string(),
                    model_class: t.iri(class).to_string(),
                    model_id: Some(model.id),
                    lineage: model.lineage,
                    success: r.success,
                    robot_id: r.robot_id.clone(),
                    details: r.details.clone(),
                }
            }
        };
        Ok(row)
    }

    fn render(
        self: Box<Self>,
        outcome_id: i64,
        created_at: &str,
        row: &OutcomeRow,
        counts: Counts,
    ) -> Result<String, Rejection> {
        let catalog = self
            .catalog
            .map_or_else(|| self.knowledge.snapshot(), |(c, _)| c);
        let recorded = Recorded {
            outcome_id,
            created_at,
            row,
            counts,
        };
        Ok((self.render)(&catalog, &recorded)?)
    }
}

/// The refusal of a direct outcome whose `model_class` has no active model
/// in (action, mode), with the classes of that group it may have meant. A
/// retired model's class is refused too: a retired model is never
/// selected again, and its pending selections still take their outcome
/// (`selection_id`), which counts for its own lineage.
fn no_model_for_outcome(
    catalog: &Catalog,
    action: &str,
    mode: &str,
    class: crate::ontology::ClassId,
) -> ServiceError {
    let t = catalog.taxonomy();
    let group = catalog.group(action, mode);
    let names: Vec<&str> = group.classes.iter().map(|c| t.name(c)).collect();
    ServiceError::NoModel {
        detail: format!(
            "model_class {} has no active model for action '{action}', mode '{mode}', so the \
             outcome would be evidence for no model; name a class with one, or report a \
             selection's outcome by its selection_id",
            t.iri(class)
        ),
        suggestions: suggest_names(t.name(class), names, MAX_SUGGESTIONS),
    }
}
