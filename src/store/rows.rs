//! The rows both engines read, decoded into domain types in one place, and
//! the keyset bound both engines page with.
//!
//! `#[derive(FromRow)]` is generic over the engine, so a struct here serves
//! SQLite and PostgreSQL alike as long as both queries name the same
//! columns; the SQL itself stays in each engine's module.

use sqlx::FromRow;

use super::catalog::OntologyRecord;
use super::{
    ActionRecord, ExportRow, IdempotencyRecord, KeyUse, ModelRecord, OutcomeRecord, OutcomeRow,
    SelectionRecord, SelectionRef, StoreError,
};
use crate::suitability::{Decision, Hyperparameters, Policy, PolicyKind, PosteriorForm};

/// Decodes a JSON text column, naming the column when it is corrupt.
pub(crate) fn json_column<T: serde::de::DeserializeOwned>(
    column: &str,
    text: &str,
) -> Result<T, StoreError> {
    serde_json::from_str(text).map_err(|e| StoreError::Corrupt(format!("{column}: {e}")))
}

/// The id to bind in a keyset page's `id > ?` (oldest first) or `id < ?`
/// (newest first) condition: newest first without a cursor (0) starts
/// above every id.
pub(crate) fn keyset_bound(after_id: i64, newest_first: bool) -> i64 {
    if newest_first && after_id <= 0 {
        i64::MAX
    } else {
        after_id
    }
}

/// A decision as the audit log stores it; only `Decision::as_str` writes
/// that column, so anything else is damage, not input.
pub(crate) fn decision_column(text: &str) -> Result<Decision, StoreError> {
    Decision::parse(text)
        .ok_or_else(|| StoreError::Corrupt(format!("selections.decision: '{text}'")))
}

/// The columns both engines read a used key with: the key's row, and the
/// first response from the key (an outcome's) or from the selection it
/// names (`LEFT JOIN selections s ON s.id = k.selection_id`).
pub(crate) const IDEMPOTENCY_COLUMNS: &str = "k.key, k.request_hash, k.outcome_id, \
    k.selection_id, COALESCE(k.response, s.response) AS response, k.created_at";

/// A used `Idempotency-Key` as stored.
#[derive(FromRow)]
pub(crate) struct IdempotencyRow {
    pub(crate) key: String,
    pub(crate) request_hash: String,
    pub(crate) outcome_id: Option<i64>,
    pub(crate) selection_id: Option<i64>,
    pub(crate) response: Option<String>,
    pub(crate) created_at: String,
}

impl TryFrom<IdempotencyRow> for IdempotencyRecord {
    type Error = StoreError;
    fn try_from(r: IdempotencyRow) -> Result<Self, StoreError> {
        // The schema's CHECK makes exactly one of the two set.
        let used_for = match (r.outcome_id, r.selection_id) {
            (Some(id), None) => KeyUse::Outcome(id),
            (None, Some(id)) => KeyUse::Selection(id),
            _ => {
                return Err(StoreError::Corrupt(format!(
                    "idempotency_keys: key '{}' names neither one outcome nor one selection",
                    r.key
                )));
            }
        };
        let response = r.response.ok_or_else(|| {
            StoreError::Corrupt(format!("idempotency_keys: key '{}' has no response", r.key))
        })?;
        Ok(IdempotencyRecord {
            key: r.key,
            request_hash: r.request_hash,
            used_for,
            response,
            created_at: r.created_at,
        })
    }
}

/// What an outcome report reads of its selection, with the id of the
/// outcome already reported for it (`LEFT JOIN outcomes ... AS outcome_id`).
#[derive(FromRow)]
pub(crate) struct SelectionRefRow {
    id: i64,
    action: String,
    mode: String,
    object_class: String,
    robot_id: Option<String>,
    decision: String,
    model_id: Option<i64>,
    model_class: Option<String>,
    outcome_id: Option<i64>,
}

impl TryFrom<SelectionRefRow> for SelectionRef {
    type Error = StoreError;
    fn try_from(r: SelectionRefRow) -> Result<Self, StoreError> {
        Ok(SelectionRef {
            decision: decision_column(&r.decision)?,
            id: r.id,
            action: r.action,
            mode: r.mode,
            object_class: r.object_class,
            robot_id: r.robot_id,
            model_id: r.model_id,
            model_class: r.model_class,
            outcome_id: r.outcome_id,
        })
    }
}

/// The columns of [`SelectionRefRow`], for `FROM selections s LEFT JOIN
/// outcomes o ON o.selection_id = s.id`.
pub(crate) const SELECTION_REF_COLUMNS: &str = "s.id, s.action, s.mode, s.object_class, \
     s.robot_id, s.decision, s.model_id, s.model_class, o.id AS outcome_id";

/// A selection with the id of its outcome (`LEFT JOIN outcomes`).
#[derive(FromRow)]
pub(crate) struct SelectionDbRow {
    id: i64,
    action: String,
    mode: String,
    object_class: String,
    robot_id: Option<String>,
    decision: String,
    model_id: Option<i64>,
    model_class: Option<String>,
    t: i64,
    policy: String,
    propensity: Option<f64>,
    propensity_method: Option<String>,
    response: String,
    created_at: String,
    outcome_id: Option<i64>,
}

impl TryFrom<SelectionDbRow> for SelectionRecord {
    type Error = StoreError;
    fn try_from(r: SelectionDbRow) -> Result<Self, StoreError> {
        Ok(SelectionRecord {
            decision: decision_column(&r.decision)?,
            id: r.id,
            action: r.action,
            mode: r.mode,
            object_class: r.object_class,
            robot_id: r.robot_id,
            model_id: r.model_id,
            model_class: r.model_class,
            t: r.t,
            policy: r.policy,
            propensity: r.propensity,
            propensity_method: r.propensity_method,
            response: r.response,
            created_at: r.created_at,
            outcome_id: r.outcome_id,
        })
    }
}

/// An outcome row. SQLite stores `success` as 0/1 and PostgreSQL as a
/// BOOLEAN; sqlx decodes both into `bool`.
#[derive(FromRow)]
pub(crate) struct OutcomeDbRow {
    id: i64,
    selection_id: Option<i64>,
    action: String,
    mode: String,
    object_class: String,
    model_class: String,
    model_id: Option<i64>,
    /// The lineage of `model_id`, from a join with `models` (0 without a
    /// model): `COALESCE(m.lineage, m.id, 0) AS lineage`.
    lineage: i64,
    success: bool,
    robot_id: Option<String>,
    details: String,
    created_at: String,
}

impl TryFrom<OutcomeDbRow> for OutcomeRecord {
    type Error = StoreError;
    fn try_from(r: OutcomeDbRow) -> Result<Self, StoreError> {
        Ok(OutcomeRecord {
            id: r.id,
            row: OutcomeRow {
                details: json_column("outcomes.details", &r.details)?,
                selection_id: r.selection_id,
                action: r.action,
                mode: r.mode,
                object_class: r.object_class,
                model_class: r.model_class,
                model_id: r.model_id,
                lineage: r.lineage,
                success: r.success,
                robot_id: r.robot_id,
            },
            created_at: r.created_at,
        })
    }
}

/// An outcome with the decision and t of its selection, for the export.
#[derive(FromRow)]
pub(crate) struct ExportDbRow {
    outcome_id: i64,
    created_at: String,
    robot_id: Option<String>,
    action: String,
    mode: String,
    object_class: String,
    model_class: String,
    model_id: Option<i64>,
    success: bool,
    selection_id: Option<i64>,
    decision: Option<String>,
    selection_t: Option<i64>,
    policy: Option<String>,
    propensity: Option<f64>,
    propensity_method: Option<String>,
    selection_response: Option<String>,
    details: String,
}

impl TryFrom<ExportDbRow> for ExportRow {
    type Error = StoreError;
    fn try_from(r: ExportDbRow) -> Result<Self, StoreError> {
        Ok(ExportRow {
            details: json_column("outcomes.details", &r.details)?,
            decision: r.decision.as_deref().map(decision_column).transpose()?,
            outcome_id: r.outcome_id,
            created_at: r.created_at,
            robot_id: r.robot_id,
            action: r.action,
            mode: r.mode,
            object_class: r.object_class,
            model_class: r.model_class,
            model_id: r.model_id,
            success: r.success,
            selection_id: r.selection_id,
            selection_t: r.selection_t,
            policy: r.policy,
            propensity: r.propensity,
            propensity_method: r.propensity_method,
            selection_response: r.selection_response,
        })
    }
}

/// A model row.
#[derive(FromRow)]
pub(crate) struct ModelRow {
    id: i64,
    action: String,
    mode: String,
    object_class: String,
    name: String,
    parameters: String,
    uri: Option<String>,
    training_executions: i64,
    training_successes: i64,
    promoted_from: Option<i64>,
    /// Nullable on SQLite only (see its migration 0006), where every insert
    /// writes it all the same: NULL would be the model's own lineage.
    lineage: Option<i64>,
    created_at: String,
    retired_at: Option<String>,
}

impl TryFrom<ModelRow> for ModelRecord {
    type Error = StoreError;
    fn try_from(r: ModelRow) -> Result<Self, StoreError> {
        Ok(ModelRecord {
            parameters: json_column("models.parameters", &r.parameters)?,
            id: r.id,
            action: r.action,
            mode: r.mode,
            object_class: r.object_class,
            name: r.name,
            uri: r.uri,
            training_executions: r.training_executions,
            training_successes: r.training_successes,
            promoted_from: r.promoted_from,
            lineage: r.lineage.unwrap_or(r.id),
            created_at: r.created_at,
            retired_at: r.retired_at,
        })
    }
}

/// An action's stored hyperparameters and policy, validated as they are
/// read: a row no `PUT` could have written is corrupt.
#[derive(FromRow)]
pub(crate) struct ActionRow {
    action: String,
    alpha0: f64,
    beta0: f64,
    tau: f64,
    samples: i64,
    posterior: String,
    policy: String,
    similarity_weight: Option<f64>,
    updated_at: String,
}

impl TryFrom<ActionRow> for ActionRecord {
    type Error = StoreError;
    fn try_from(r: ActionRow) -> Result<Self, StoreError> {
        let corrupt = |e: crate::suitability::SuitabilityError| {
            StoreError::Corrupt(format!("actions row '{}': {e}", r.action))
        };
        let form: PosteriorForm = r.posterior.parse().map_err(corrupt)?;
        let samples = u64::try_from(r.samples).unwrap_or(0);
        let hyper =
            Hyperparameters::new(r.alpha0, r.beta0, r.tau, samples, form).map_err(corrupt)?;
        let kind: PolicyKind = r.policy.parse().map_err(corrupt)?;
        let policy = Policy::from_parts(kind, r.similarity_weight).map_err(corrupt)?;
        Ok(ActionRecord {
            action: r.action,
            hyper,
            policy,
            updated_at: r.updated_at,
        })
    }
}

/// A stored ontology version without its source. SQLite keeps `active` as
/// 0 or 1, which sqlx decodes as a bool like PostgreSQL's boolean.
#[derive(FromRow)]
pub(crate) struct OntologyRow {
    id: i64,
    sha256: String,
    format: String,
    classes: i64,
    subclass_edges: i64,
    max_depth: i64,
    multi_parent_classes: i64,
    warnings: String,
    active: bool,
    created_at: String,
}

impl TryFrom<OntologyRow> for OntologyRecord {
    type Error = StoreError;
    fn try_from(r: OntologyRow) -> Result<Self, StoreError> {
        Ok(OntologyRecord {
            warnings: json_column("ontologies.warnings", &r.warnings)?,
            id: r.id,
            sha256: r.sha256,
            format: r.format,
            classes: r.classes,
            subclass_edges: r.subclass_edges,
            max_depth: r.max_depth,
            multi_parent_classes: r.multi_parent_classes,
            active: r.active,
            created_at: r.created_at,
        })
    }
}
