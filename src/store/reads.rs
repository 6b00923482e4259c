//! The read side of the storage interface: every query behind the views
//! (lists, dashboards, the taxonomy standing, the histogram, the export),
//! in domain types only, so that each engine answers them the same way.
//!
//! Nothing here writes. Filters are owned values so that a call is one
//! boxed future without borrowed arguments; `None` in a filter matches
//! anything.

use std::collections::HashMap;

use futures_util::future::BoxFuture;

use super::{ByLineage, ObjectKey, OutcomeRow, StoreError};
use crate::suitability::{Counts, Decision, SuitabilityState};

/// A stored selection with the outcome reported for it, if any.
#[derive(Debug, Clone, PartialEq)]
pub struct SelectionRecord {
    pub id: i64,
    pub action: String,
    pub mode: String,
    pub object_class: String,
    pub robot_id: Option<String>,
    pub decision: Decision,
    pub model_id: Option<i64>,
    pub model_class: Option<String>,
    pub t: i64,
    /// The policy that made it, in its text form (`paper`, `thompson:w=W`).
    pub policy: String,
    /// Its propensity and the method's name (`exact`, `estimated:…`);
    /// `None` for selections stored before they were recorded.
    pub propensity: Option<f64>,
    pub propensity_method: Option<String>,
    /// The response document as answered, JSON text.
    pub response: String,
    pub created_at: String,
    pub outcome_id: Option<i64>,
}

/// Filters of [`ReadStore::list_selections`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SelectionFilter {
    pub action: Option<String>,
    pub mode: Option<String>,
    /// An IRI.
    pub object_class: Option<String>,
    pub robot_id: Option<String>,
    /// `Some(true)`: selections with a model and no outcome yet;
    /// `Some(false)`: the others.
    pub pending: Option<bool>,
    /// Only ids greater than this (keyset pagination); newest first, only
    /// ids smaller than this, 0 meaning from the newest.
    pub after_id: i64,
    /// Order by id descending.
    pub newest_first: bool,
    pub limit: i64,
}

/// A stored outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct OutcomeRecord {
    pub id: i64,
    /// What was appended.
    pub row: OutcomeRow,
    pub created_at: String,
}

/// Filters of [`ReadStore::list_outcomes`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OutcomeFilter {
    pub action: Option<String>,
    pub mode: Option<String>,
    /// An IRI.
    pub object_class: Option<String>,
    /// An IRI.
    pub model_class: Option<String>,
    pub robot_id: Option<String>,
    /// Only outcomes created at or after this RFC 3339 UTC timestamp in the
    /// stored format (milliseconds, `Z`), so that text order is time order.
    pub since: Option<String>,
    /// Only ids greater than this (keyset pagination); newest first, only
    /// ids smaller than this, 0 meaning from the newest.
    pub after_id: i64,
    /// Order by id descending.
    pub newest_first: bool,
    pub limit: i64,
}

/// A bucket width. Timestamps are stored as RFC 3339 UTC
/// (`2026-12-14T17:51:43.123Z`) in every engine, so a bucket is a prefix of
/// the timestamp and both engines cut it at the same place.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bucket {
    Minute,
    Hour,
    Day,
}

impl Bucket {
    /// Characters of the stored timestamp that name the bucket.
    pub fn prefix_len(self) -> i64 {
        match self {
            Bucket::Minute => 16,
            Bucket::Hour => 13,
            Bucket::Day => 10,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Bucket::Minute => "minute",
            Bucket::Hour => "hour",
            Bucket::Day => "day",
        }
    }
}

/// What [`ReadStore::outcome_histogram`] counts.
#[derive(Debug, Clone, PartialEq)]
pub struct HistogramQuery {
    pub bucket: Bucket,
    pub action: Option<String>,
    pub mode: Option<String>,
    /// Only the latest this many buckets.
    pub max_buckets: i64,
}

/// Outcomes reported in one bucket.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BucketCounts {
    /// The timestamp prefix: `2026-12-14T17:51`, `2026-12-14T17` or `2026-12-14`.
    pub bucket: String,
    pub successes: i64,
    pub failures: i64,
}

/// What one robot has done, from the audit log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RobotActivity {
    pub robot_id: String,
    pub selections: i64,
    pub outcomes: i64,
    pub successes: i64,
    pub failures: i64,
    /// Time of its latest selection or outcome.
    pub last_seen: Option<String>,
}

/// Which page of the robot list to read: robots after `after_robot_id` in
/// byte order, at most `limit`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RobotPage {
    pub after_robot_id: Option<String>,
    pub limit: i64,
}

/// An (action, mode) whose experience a view reads.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct GroupKey {
    pub action: String,
    pub mode: String,
}

/// The pair counts and P_t of one (action, mode), read together.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GroupSnapshot {
    /// Keyed by (object IRI, model IRI).
    pub counts: HashMap<(String, String), ByLineage>,
    /// Keyed by object IRI.
    pub states: HashMap<String, SuitabilityState>,
}

/// Filters of the outcome export; `None` matches anything.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExportFilter {
    pub action: Option<String>,
    pub mode: Option<String>,
    /// Only outcomes with an id up to this one, so that an export is a
    /// snapshot of the log when it started even while robots keep reporting.
    pub up_to_id: i64,
}

/// One outcome with the selection it answers, if any.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportRow {
    pub outcome_id: i64,
    pub created_at: String,
    pub robot_id: Option<String>,
    pub action: String,
    pub mode: String,
    pub object_class: String,
    pub model_class: String,
    pub model_id: Option<i64>,
    pub success: bool,
    pub selection_id: Option<i64>,
    pub decision: Option<Decision>,
    /// t of the selection, as stored with it.
    pub selection_t: Option<i64>,
    /// The selection's policy (text form), propensity and its method.
    pub policy: Option<String>,
    pub propensity: Option<f64>,
    pub propensity_method: Option<String>,
    /// The selection's response document: what it chose from (the export
    /// shows its candidates).
    pub selection_response: Option<String>,
    pub details: serde_json::Value,
}

/// The key of one pair's counts: the export's keyset position.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct PairKey {
    pub action: String,
    pub mode: String,
    /// An IRI.
    pub object_class: String,
    /// An IRI.
    pub model_class: String,
    /// The model lineage the counts are the evidence of (0: outcomes
    /// stored without a model, before the lineage migration).
    pub lineage: i64,
}

/// Filters of [`ReadStore::pair_counts_page`]; `None` matches anything.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PairFilter {
    pub action: Option<String>,
    pub mode: Option<String>,
    /// Only keys after this one, in byte order of (action, mode, object
    /// class, model class), then by lineage.
    pub after: Option<PairKey>,
    pub limit: i64,
}

/// The outcome counts of one (action, mode, object class, model class,
/// lineage).
#[derive(Debug, Clone, PartialEq)]
pub struct PairCounts {
    pub key: PairKey,
    pub counts: Counts,
}

/// The queries of the read views. Every list is ordered by id (or by the
/// text of its key), so that equal writes give equal answers on every
/// engine.
pub trait ReadStore: Send + Sync {
    /// Selections matching the filter, by id (descending with
    /// `newest_first`), at most `filter.limit`.
    fn list_selections(
        &self,
        filter: SelectionFilter,
    ) -> BoxFuture<'_, Result<Vec<SelectionRecord>, StoreError>>;

    /// One selection with its outcome id.
    fn get_selection(&self, id: i64) -> BoxFuture<'_, Result<Option<SelectionRecord>, StoreError>>;

    /// Outcomes matching the filter, by id (descending with
    /// `newest_first`), at most `filter.limit`.
    fn list_outcomes(
        &self,
        filter: OutcomeFilter,
    ) -> BoxFuture<'_, Result<Vec<OutcomeRecord>, StoreError>>;

    /// Outcome counts per bucket, oldest first; buckets without outcomes
    /// are left out.
    fn outcome_histogram(
        &self,
        query: HistogramQuery,
    ) -> BoxFuture<'_, Result<Vec<BucketCounts>, StoreError>>;

    /// Robots that made a selection or reported an outcome, by id in byte
    /// order, after `page.after_robot_id`, at most `page.limit`. Requests
    /// without a robot id are not attributed to anyone.
    fn robot_activity(
        &self,
        page: RobotPage,
    ) -> BoxFuture<'_, Result<Vec<RobotActivity>, StoreError>>;

    /// Stored selections per action (every mode and decision), by action.
    fn selections_per_action(&self) -> BoxFuture<'_, Result<Vec<(String, i64)>, StoreError>>;

    /// The pair counts and P_t of each group, in the order given, all from
    /// one snapshot of the database: a concurrent selection or outcome is
    /// either wholly in the answer or not at all.
    fn group_snapshots(
        &self,
        groups: Vec<GroupKey>,
    ) -> BoxFuture<'_, Result<Vec<GroupSnapshot>, StoreError>>;

    /// Outcome counts of every model class tried on the object, by model
    /// IRI and lineage.
    fn counts_for_object(
        &self,
        key: ObjectKey,
    ) -> BoxFuture<'_, Result<HashMap<String, ByLineage>, StoreError>>;

    /// Object classes with outcomes or suitability state for (action, mode),
    /// by IRI, ordered by IRI.
    fn objects_with_experience(
        &self,
        group: GroupKey,
    ) -> BoxFuture<'_, Result<Vec<String>, StoreError>>;

    /// Up to `limit` outcomes with an id greater than `after_id` and at most
    /// `filter.up_to_id`, by id.
    fn export_page(
        &self,
        filter: ExportFilter,
        after_id: i64,
        limit: i64,
    ) -> BoxFuture<'_, Result<Vec<ExportRow>, StoreError>>;

    /// Pair counts matching the filter, by key in byte order (then by
    /// lineage), at most `filter.limit`.
    fn pair_counts_page(
        &self,
        filter: PairFilter,
    ) -> BoxFuture<'_, Result<Vec<PairCounts>, StoreError>>;

    /// Stored P_t rows per object class IRI (over every action and mode),
    /// by IRI in byte order.
    fn states_per_object(&self) -> BoxFuture<'_, Result<Vec<(String, i64)>, StoreError>>;

    /// The id of the newest outcome (0 when there is none).
    fn last_outcome_id(&self) -> BoxFuture<'_, Result<i64, StoreError>>;
}
