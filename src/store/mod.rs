//! Persistence behind a backend-neutral interface.
//!
//! [`Store`] speaks in use cases ("store this selection with the P_{t+1} it
//! computed", "record this outcome and bump its pair's counts") and in
//! domain types only, so that a second engine is one more implementation
//! and no caller changes. The computation that must see a consistent state
//! (Algorithm 1 on P_t and the pair counts, the response that contains the
//! id the database gives) is handed in as a plan the engine runs inside its
//! transaction: [`SelectionPlan`], [`OutcomePlan`].
//!
//! The engines (`sqlite`, `postgres`) are the only modules that speak SQL;
//! [`Engine::parse`] picks one from the `--database` value.

pub mod catalog;
pub mod postgres;
pub mod reads;
mod rows;
pub mod sqlite;
pub mod ticket;

use std::collections::HashMap;
use std::fmt;

use futures_util::future::BoxFuture;
use thiserror::Error;

use crate::suitability::{Counts, Decision, Policy, Propensity, SuitabilityState};

pub use catalog::*;
pub use postgres::{PgConfig, PgStore};
pub use reads::*;
pub use sqlite::*;
pub use ticket::WriteTicket;

/// A storage failure, classified so the API can answer 409 for constraint
/// conflicts, 503 for back-pressure and 500 (logged, not shown) for the rest.
#[derive(Debug, Error)]
pub enum StoreError {
    /// A UNIQUE constraint rejected the write (something already exists).
    #[error("conflict: {0}")]
    Conflict(String),
    /// A CHECK, NOT NULL or foreign-key constraint rejected the write: a
    /// domain rule the caller should have enforced first.
    #[error("constraint violated: {0}")]
    Constraint(String),
    /// Stored data that does not decode into a domain value.
    #[error("corrupt stored data: {0}")]
    Corrupt(String),
    /// The engine failed to run a statement.
    #[error("database error: {0}")]
    Database(String),
    /// Too many writes are waiting; the caller should retry later.
    #[error("too many writes are waiting: {0}")]
    Busy(String),
    /// The store is shut down or its writer is gone.
    #[error("the store is unavailable: {0}")]
    Unavailable(String),
    /// A commit was under way when the connection failed: it may or may
    /// not have happened. Only a retry with the same idempotency key is
    /// safe.
    #[error("the outcome of the write is unknown: {0}")]
    Unknown(String),
    /// Another replica changed the catalog after the plan resolved its
    /// names: nothing was stored, and the caller plans again on the new
    /// catalog.
    #[error("the catalog changed while the write was planned")]
    CatalogMoved,
    /// A plan refused to go on (the request is invalid against the current
    /// state); nothing of it was stored.
    #[error("{0}")]
    Rejected(Rejection),
    /// The `--database` URL names an engine suitgraph does not have.
    #[error(
        "unsupported database scheme '{0}://': use a file path or an sqlite: URL (SQLite), \
         or a postgres:// URL (PostgreSQL)"
    )]
    UnsupportedEngine(String),
    /// An SQLite database in memory: the writer, its lookups and the readers
    /// each open the database on their own, which needs a file.
    #[error(
        "an in-memory SQLite database ('{0}') is not supported: the writer and the readers \
         open the database on connections of their own, which needs a file; give a file path \
         (a temporary folder will do)"
    )]
    InMemory(String),
    #[error("migration failed: {0}")]
    Migrate(String),
    #[error("cannot create the database folder {path}: {source}")]
    Folder {
        path: String,
        source: std::io::Error,
    },
}

/// The engine a `--database` value names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Engine {
    /// A file path or an `sqlite:` URL: the embedded engine.
    Sqlite(String),
    /// A `postgres://` or `postgresql://` URL: a server shared by replicas.
    Postgres(String),
}

impl Engine {
    /// Picks the engine from the value's scheme. A value without a scheme is
    /// a path; a scheme other than SQLite's or PostgreSQL's is refused, so
    /// that `mysql://…` is not taken for a folder named `mysql:`.
    pub fn parse(database: &str) -> Result<Engine, StoreError> {
        let lower = database.to_ascii_lowercase();
        if lower.starts_with("postgres://") || lower.starts_with("postgresql://") {
            return Ok(Engine::Postgres(database.to_string()));
        }
        if lower.starts_with("sqlite:") {
            return Ok(Engine::Sqlite(database.to_string()));
        }
        if let Some((scheme, _)) = database.split_once("://")
            && !scheme.is_empty()
            && scheme
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '+' | '-' | '.'))
        {
            return Err(StoreError::UnsupportedEngine(scheme.to_string()));
        }
        Ok(Engine::Sqlite(database.to_string()))
    }
}

/// Why a plan stopped, in the caller's own error type.
pub struct Rejection(pub Box<dyn std::error::Error + Send + Sync>);

impl fmt::Debug for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Rejection({})", self.0)
    }
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

/// The current time as RFC 3339 UTC with milliseconds, the format of every
/// stored timestamp (so that text order is time order).
pub fn now() -> String {
    chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Millis, true)
}

/// The (action, mode, object class) whose P_t and pair counts a selection
/// reads and an outcome updates. Classes are IRIs.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ObjectKey {
    pub action: String,
    pub mode: String,
    pub object_class: String,
}

/// Outcome counts of one pair (object class, model class) per model
/// lineage, lowest lineage first: several only once a model of the class
/// was replaced without carrying its evidence.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ByLineage(Vec<(i64, Counts)>);

impl ByLineage {
    /// The counts of `lineage` (none yet: zero).
    pub fn of(&self, lineage: i64) -> Counts {
        self.0
            .iter()
            .find(|(l, _)| *l == lineage)
            .map(|(_, c)| *c)
            .unwrap_or_default()
    }

    /// Sets the counts of `lineage`.
    pub fn set(&mut self, lineage: i64, counts: Counts) {
        match self.0.binary_search_by_key(&lineage, |(l, _)| *l) {
            Ok(i) => self.0[i].1 = counts,
            Err(i) => self.0.insert(i, (lineage, counts)),
        }
    }

    /// Adds one outcome to `lineage`; the counts with it.
    pub fn record(&mut self, lineage: i64, success: bool) -> Counts {
        let c = self.of(lineage);
        let next = if success {
            Counts::new(c.successes + 1, c.failures)
        } else {
            Counts::new(c.successes, c.failures + 1)
        };
        self.set(lineage, next);
        next
    }

    /// (lineage, counts), lowest lineage first.
    pub fn iter(&self) -> impl Iterator<Item = (i64, Counts)> + '_ {
        self.0.iter().copied()
    }
}

/// Collects `(key, lineage, counts)` rows into counts per key.
pub(crate) fn by_lineage(
    rows: impl IntoIterator<Item = (String, i64, Counts)>,
) -> HashMap<String, ByLineage> {
    let mut out: HashMap<String, ByLineage> = HashMap::new();
    for (key, lineage, counts) in rows {
        out.entry(key).or_default().set(lineage, counts);
    }
    out
}

/// What a plan resolved a selection request to.
#[derive(Debug, Clone)]
pub struct SelectionTarget {
    pub key: ObjectKey,
    /// The plan needs the pair counts of the object (not for an own model).
    pub needs_counts: bool,
}

/// One selection to append to the audit log.
#[derive(Debug, Clone)]
pub struct SelectionRow {
    /// `own_model`, `generalised` or `none`.
    pub decision: Decision,
    pub robot_id: Option<String>,
    pub model_id: Option<i64>,
    pub model_class: Option<String>,
    pub t: u64,
    /// The policy that made the selection (the action's at that moment).
    pub policy: Policy,
    /// The probability that the policy makes this choice on these inputs,
    /// and how it was obtained.
    pub propensity: Propensity,
    /// The response document, JSON text; it contains the selection's id.
    pub response: String,
    pub created_at: String,
}

/// A plan's decision: the row to store and, when P_t was updated, P_{t+1}.
#[derive(Debug, Clone)]
pub struct SelectionDecided {
    pub row: SelectionRow,
    pub next: Option<SuitabilityState>,
}

/// A selection computed inside the store's transaction.
///
/// The engine calls [`SelectionPlan::target`] once it is serialised with
/// every other write of that object, reads P_t (and the counts if asked),
/// picks the id and calls [`SelectionPlan::decide`]; then it stores the row
/// and P_{t+1} atomically. An error from either call stores nothing.
pub trait SelectionPlan: Send {
    fn target(&mut self) -> Result<SelectionTarget, Rejection>;
    /// The catalog version [`SelectionPlan::target`] resolved on, for an
    /// engine shared by replicas to check inside its transaction (`None`:
    /// no check).
    fn catalog_version(&self) -> Option<u64> {
        None
    }

    /// `counts` holds the object's pair counts by model class IRI.
    fn decide(
        self: Box<Self>,
        id: i64,
        state: &SuitabilityState,
        counts: &HashMap<String, ByLineage>,
    ) -> Result<SelectionDecided, Rejection>;
}

/// The part of a stored selection an outcome report needs.
#[derive(Debug, Clone, PartialEq)]
pub struct SelectionRef {
    pub id: i64,
    pub action: String,
    pub mode: String,
    pub object_class: String,
    pub robot_id: Option<String>,
    pub decision: Decision,
    pub model_id: Option<i64>,
    pub model_class: Option<String>,
    /// The outcome already reported for it, if any.
    pub outcome_id: Option<i64>,
}

/// One outcome to append, as a plan resolved it.
#[derive(Debug, Clone, PartialEq)]
pub struct OutcomeRow {
    pub selection_id: Option<i64>,
    pub action: String,
    pub mode: String,
    pub object_class: String,
    pub model_class: String,
    pub model_id: Option<i64>,
    /// The lineage of `model_id`, whose pair counts the outcome adds to (not
    /// stored with the outcome: it is the model's). 0 for an outcome stored
    /// without a model, which only happened before the lineage migration (SQLite 0006, PostgreSQL 0005).
    pub lineage: i64,
    pub success: bool,
    pub robot_id: Option<String>,
    pub details: serde_json::Value,
}

/// An outcome report computed inside the store's transaction.
///
/// The engine looks up the selection named by [`OutcomePlan::selection_id`]
/// (if any) and hands it to [`OutcomePlan::resolve`]; then it appends the
/// outcome, adds it to its pair's counts and calls [`OutcomePlan::render`]
/// with the new id and counts. An error stores nothing.
pub trait OutcomePlan: Send {
    fn selection_id(&self) -> Option<i64>;
    fn resolve(&mut self, selection: Option<&SelectionRef>) -> Result<OutcomeRow, Rejection>;
    /// The catalog version [`OutcomePlan::resolve`] resolved on (`None`:
    /// no check); see [`SelectionPlan::catalog_version`].
    fn catalog_version(&self) -> Option<u64> {
        None
    }
    /// The response document to answer and remember for the key.
    fn render(
        self: Box<Self>,
        outcome_id: i64,
        created_at: &str,
        row: &OutcomeRow,
        counts: Counts,
    ) -> Result<String, Rejection>;
}

/// An `Idempotency-Key` with the hash of the request that used it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IdempotencyClaim {
    pub key: String,
    /// SHA-256 (hex) of the canonical request body.
    pub request_hash: String,
}

/// What an `Idempotency-Key` was used for. Selection and outcome keys
/// share one namespace: a key names one request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyUse {
    Selection(i64),
    Outcome(i64),
}

/// A used `Idempotency-Key`: the request it was used with and the first
/// response. A selection's key stores only a reference to the selection,
/// whose row holds the response; an outcome's key stores its response.
#[derive(Debug, Clone, PartialEq)]
pub struct IdempotencyRecord {
    pub key: String,
    /// SHA-256 (hex) of the canonical request body.
    pub request_hash: String,
    pub used_for: KeyUse,
    /// The first response, JSON text.
    pub response: String,
    pub created_at: String,
}

/// A selection request for the store.
pub struct SelectionOp {
    pub claim: Option<IdempotencyClaim>,
    pub plan: Box<dyn SelectionPlan>,
}

impl fmt::Debug for SelectionOp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SelectionOp")
            .field("claim", &self.claim)
            .finish_non_exhaustive()
    }
}

impl SelectionOp {
    /// A selection without an idempotency key.
    pub fn new(plan: Box<dyn SelectionPlan>) -> Self {
        SelectionOp { claim: None, plan }
    }
}

/// What became of a selection request.
#[derive(Debug, Clone)]
pub enum SelectionStored {
    /// Stored: the row, with the response document.
    Recorded(SelectionRow),
    /// The key was used before (nothing stored now): what it was used with.
    KeyUsed(IdempotencyRecord),
}

/// An outcome report for the store.
pub struct OutcomeOp {
    pub claim: Option<IdempotencyClaim>,
    pub plan: Box<dyn OutcomePlan>,
}

impl fmt::Debug for OutcomeOp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("OutcomeOp")
            .field("claim", &self.claim)
            .finish_non_exhaustive()
    }
}

/// What became of an outcome report.
#[derive(Debug, Clone, PartialEq)]
pub enum Reported {
    /// Stored; the response document.
    Recorded(String),
    /// The key was used before (nothing stored now): what it was used with.
    KeyUsed(IdempotencyRecord),
}

/// Counters of the engine's write path, for `/metrics`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WriteStats {
    /// (upper bound, batches of at most that many operations), cumulative.
    pub batch_sizes: Vec<(u64, u64)>,
    pub batches: u64,
    pub operations: u64,
}

/// The storage interface of the use cases.
///
/// A trait object (`Arc<dyn Store>`) rather than an enum over engines: the
/// engines share no code, a test can wrap one, and the boxed future per call
/// is noise next to a transaction. The futures are boxed by hand
/// ([`BoxFuture`]) so that no macro crate is needed.
///
/// [`Store::select`] and [`Store::report`] claim the calling task's
/// [`WriteTicket`] at their point of no return, and store nothing when
/// the request gave it up first.
pub trait Store: ReadStore + CatalogStore + Send + Sync + fmt::Debug {
    /// Runs a selection plan and stores its decision atomically (the row
    /// holds the response text the plan rendered), unless its idempotency
    /// key was used before.
    fn select(&self, op: SelectionOp) -> BoxFuture<'_, Result<SelectionStored, StoreError>>;

    /// Records an outcome, unless its idempotency key was used before.
    fn report(&self, op: OutcomeOp) -> BoxFuture<'_, Result<Reported, StoreError>>;

    /// A stored selection's response document.
    fn selection_response(&self, id: i64) -> BoxFuture<'_, Result<Option<String>, StoreError>>;

    /// Whether the database answers.
    fn ping(&self) -> BoxFuture<'_, bool>;

    /// Closes the engine's connections, waiting for in-flight queries.
    fn close(&self) -> BoxFuture<'_, ()>;

    fn write_stats(&self) -> WriteStats;
}

/// Runs an engine's plan code so that a bug in it (a panic) fails its own
/// operation with an error, not the writer task or the connection, and with
/// them every later write of the process. Shared by every engine.
pub(crate) fn guarded<T>(f: impl FnOnce() -> Result<T, Rejection>) -> Result<T, StoreError> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(result) => result.map_err(StoreError::Rejected),
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            tracing::error!(panic = %what, "a write operation panicked; it was refused");
            Err(StoreError::Database(format!(
                "the operation panicked: {what}"
            )))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scheme_picks_the_engine() {
        for (value, engine) in [
            ("suitgraph.db", Engine::Sqlite("suitgraph.db".into())),
            ("/var/lib/x/s.db", Engine::Sqlite("/var/lib/x/s.db".into())),
            ("sqlite://s.db", Engine::Sqlite("sqlite://s.db".into())),
            ("sqlite::memory:", Engine::Sqlite("sqlite::memory:".into())),
            (
                "postgres://postgres@127.0.0.1/x",
                Engine::Postgres("postgres://postgres@127.0.0.1/x".into()),
            ),
            (
                "PostgreSQL://h/x",
                Engine::Postgres("PostgreSQL://h/x".into()),
            ),
            // A folder whose name contains "://" after a slash is a path.
            ("data/a://b.db", Engine::Sqlite("data/a://b.db".into())),
        ] {
            assert_eq!(Engine::parse(value).ok(), Some(engine), "{value}");
        }
    }

    #[test]
    fn other_schemes_are_refused_by_name() {
        for (value, scheme) in [
            ("mysql://root@localhost/x", "mysql"),
            ("http://example.org/db", "http"),
            ("redis+tls://h", "redis+tls"),
        ] {
            match Engine::parse(value) {
                Err(e @ StoreError::UnsupportedEngine(_)) => {
                    assert!(e.to_string().contains(&format!("'{scheme}://'")), "{e}");
                }
                other => panic!("{value}: {other:?}"),
            }
        }
    }
}
