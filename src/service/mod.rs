//! The application layer: every write use case and its transaction.
//!
//! Handlers in `src/api` parse a request into the types here, call one
//! function and map its answer to a DTO. This layer knows the catalog and
//! the [`Store`] interface, never HTTP and never an engine: the store runs
//! the plans built here inside its own transaction (see [`crate::store`]).

/// Setting an action's hyperparameters.
pub mod actions;
/// The answer pieces shared by the use cases and their sentences.
pub mod answer;
/// Catalog changes: one function for lock, write, rebuild, commit, swap;
/// the start-up load.
pub mod catalog;
/// One readable sentence per selection and heuristic answer.
pub mod explain;
/// The generalisation and specification heuristics as read views.
pub mod heuristics;
/// `Idempotency-Key` handling of selections and outcome reports.
pub mod idempotency;
/// Carrying experience across a change of class IRIs on an upload.
pub mod irimap;
/// Registering, replacing, retiring and reading models.
pub mod models;
/// Uploading and listing ontology versions.
pub mod ontology;
/// Promoting a model to its class's parents.
pub mod promote;
/// Reporting an outcome.
pub mod report;
/// Selecting a model (paper Algorithm 1).
pub mod select;
/// The read views: lists, dashboards, taxonomy standing, histogram, export.
pub mod views;

use std::sync::Arc;

use thiserror::Error;

use crate::catalog::{Catalog, Knowledge};
use crate::ontology::{ClassId, LookupError, OntologyError};
use crate::store::{Rejection, Store, StoreError};
use crate::suitability::SuitabilityError;

/// Why a use case failed.
#[derive(Debug, Error)]
pub enum ServiceError {
    /// The request is malformed (for example a bad idempotency key).
    #[error("{0}")]
    Malformed(String),
    /// A field is well-formed but invalid.
    #[error("{0}")]
    Invalid(String),
    /// A class reference names no class, or more than one.
    #[error(transparent)]
    Lookup(#[from] LookupError),
    #[error("{0}")]
    NotFound(String),
    /// An action that is not in use (no stored hyperparameters, no active
    /// model), with the names it may have meant.
    #[error("{}", unknown_action(.action, .suggestions))]
    UnknownAction {
        action: String,
        suggestions: Vec<String>,
    },
    /// A mode that is not known for the action (no model of it was ever
    /// registered in it, and it is not `default`), with the modes it may
    /// have meant. `action` is empty for a read over every action.
    #[error("{}", unknown_mode(.action, .mode, .suggestions))]
    UnknownMode {
        action: String,
        mode: String,
        suggestions: Vec<String>,
    },
    /// A class without an active model where the request needs one, with
    /// the classes of that (action, mode) that have one and that it may
    /// have meant.
    #[error("{detail}")]
    NoModel {
        detail: String,
        suggestions: Vec<String>,
    },
    /// The request conflicts with what is stored.
    #[error("{0}")]
    Conflict(String),
    /// An ontology change would orphan active models or experience and was
    /// not confirmed; nothing was stored.
    #[error(
        "this ontology would orphan {}: they would be kept but no selection could use them; \
         confirm with ?orphan=allow, or carry them to the new classes with an iri_map \
         (or equivalent_classes)",
        .0.summary()
    )]
    Orphans(Box<ontology::Orphans>),
    #[error(transparent)]
    Suitability(#[from] SuitabilityError),
    /// An uploaded ontology does not load.
    #[error(transparent)]
    Ontology(#[from] OntologyError),
    /// Too many writes are waiting: retry later.
    #[error("{0}")]
    Busy(String),
    #[error(transparent)]
    Store(StoreError),
    /// A bug: something the code guarantees did not hold.
    #[error("{0}")]
    Internal(String),
}

impl From<StoreError> for ServiceError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::Rejected(Rejection(inner)) => match inner.downcast::<ServiceError>() {
                Ok(e) => *e,
                Err(other) => ServiceError::Internal(other.to_string()),
            },
            StoreError::Busy(m) => ServiceError::Busy(m),
            other => ServiceError::Store(other),
        }
    }
}

impl From<ServiceError> for Rejection {
    fn from(e: ServiceError) -> Self {
        Rejection(Box::new(e))
    }
}

/// How many times a selection or report is planned when other replicas
/// keep changing the catalog under it (each time nothing was stored).
const CATALOG_ATTEMPTS: u32 = 3;

/// The answer when the catalog changed under every attempt.
fn catalog_kept_moving() -> ServiceError {
    ServiceError::Busy(
        "the catalog kept changing while this write was planned (other replicas' changes); \
         nothing was stored: retry"
            .into(),
    )
}

/// The use cases, over a store and the in-memory catalog.
#[derive(Debug, Clone)]
pub struct Service {
    store: Arc<dyn Store>,
    knowledge: Arc<Knowledge>,
    /// Parser bounds for an ontology version another replica stored.
    ontology_limits: crate::ontology::Limits,
}

impl Service {
    pub fn new(store: Arc<dyn Store>, knowledge: Arc<Knowledge>) -> Self {
        Service {
            store,
            knowledge,
            ontology_limits: crate::ontology::Limits::default(),
        }
    }

    /// The parser bounds a rebuild after another replica's ontology upload
    /// uses (those the process reads its own files with).
    pub fn with_ontology_limits(mut self, limits: crate::ontology::Limits) -> Self {
        self.ontology_limits = limits;
        self
    }

    pub fn store(&self) -> &Arc<dyn Store> {
        &self.store
    }

    pub fn knowledge(&self) -> &Arc<Knowledge> {
        &self.knowledge
    }
}

pub(crate) fn unknown_action(action: &str, suggestions: &[String]) -> String {
    let mut text = format!(
        "unknown action '{action}': it has no stored hyperparameters and no registered model"
    );
    if !suggestions.is_empty() {
        let quoted: Vec<String> = suggestions.iter().map(|s| format!("'{s}'")).collect();
        text.push_str(&format!("; did you mean {}?", quoted.join(" or ")));
    }
    text
}

pub(crate) fn unknown_mode(action: &str, mode: &str, suggestions: &[String]) -> String {
    let mut text = if action.is_empty() {
        format!("unknown mode '{mode}': no action in use has a model in it")
    } else {
        format!(
            "unknown mode '{mode}' for action '{action}': no model of '{action}' was ever \
             registered in it (a mode starts with its first model, POST /v1/models; \
             'default' is always known)"
        )
    };
    if !suggestions.is_empty() {
        let quoted: Vec<String> = suggestions.iter().map(|s| format!("'{s}'")).collect();
        text.push_str(&format!("; did you mean {}?", quoted.join(" or ")));
    }
    text
}

/// Resolves a class reference (IRI or unique local name) in the catalog's
/// taxonomy; `field` names the request field in the error.
pub fn resolve(catalog: &Catalog, field: &str, reference: &str) -> Result<ClassId, ServiceError> {
    if reference.is_empty() {
        return Err(ServiceError::Invalid(format!(
            "'{field}' must name a class"
        )));
    }
    Ok(catalog.taxonomy().lookup(reference)?)
}
