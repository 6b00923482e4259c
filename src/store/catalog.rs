//! What the in-memory catalog is built from (the active ontology, the
//! active models, the actions' hyperparameters) and the one way to change
//! it: [`CatalogStore::begin_change`] opens a transaction that excludes
//! every other catalog change and every selection of this process, the
//! service reads and writes through [`CatalogTx`], builds its next catalog
//! and hands [`CatalogTx::commit`] the swap to run once the commit is
//! durable, before anything else may write.
//!
//! Domain types only: an engine maps its rows to these and its errors to
//! [`StoreError`].

use std::collections::HashMap;

use futures_util::future::BoxFuture;

use super::{ByLineage, ObjectKey, PairCounts, PairFilter, StoreError};
use crate::suitability::{Hyperparameters, Policy, SuitabilityState};

/// A stored execution model.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelRecord {
    pub id: i64,
    pub action: String,
    pub mode: String,
    /// IRI of the class the model was learned for.
    pub object_class: String,
    pub name: String,
    pub parameters: serde_json::Value,
    pub uri: Option<String>,
    pub training_executions: i64,
    pub training_successes: i64,
    /// The model this one was promoted from (generalisation heuristic).
    pub promoted_from: Option<i64>,
    /// The lineage whose evidence is this model's record: its own id, or,
    /// when it replaced a model with `carry_evidence`, that model's lineage.
    pub lineage: i64,
    pub created_at: String,
    pub retired_at: Option<String>,
}

/// What the catalog keeps of every model ever registered, active or
/// retired: the modes it makes known and the lineage an outcome that names
/// it counts for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelLineage {
    pub id: i64,
    pub action: String,
    pub mode: String,
    pub lineage: i64,
}

impl From<&ModelRecord> for ModelLineage {
    fn from(m: &ModelRecord) -> Self {
        ModelLineage {
            id: m.id,
            action: m.action.clone(),
            mode: m.mode.clone(),
            lineage: m.lineage,
        }
    }
}

/// What to store for a new model.
#[derive(Debug, Clone, PartialEq)]
pub struct NewModel {
    pub action: String,
    pub mode: String,
    pub object_class: String,
    pub name: String,
    pub parameters: serde_json::Value,
    pub uri: Option<String>,
    pub training_executions: i64,
    pub training_successes: i64,
    pub promoted_from: Option<i64>,
    /// With `replace`: the new model continues the lineage of the model it
    /// retires, so that model's evidence is its record too. Otherwise (and
    /// when nothing is retired) it starts a lineage of its own.
    pub carry_evidence: bool,
}

/// What [`CatalogTx::insert_model`] did.
#[derive(Debug, Clone, PartialEq)]
pub enum Inserted {
    /// Stored, with the id of the model it replaced (if `replace` retired one).
    Model {
        model: ModelRecord,
        retired: Option<i64>,
    },
    /// Nothing stored: the slot (action, mode, class) has this active model
    /// and `replace` was not set.
    Occupied(ModelRecord),
}

/// Filters for listing models; `None` matches anything.
#[derive(Debug, Clone, Default)]
pub struct ModelFilter<'a> {
    pub action: Option<&'a str>,
    pub mode: Option<&'a str>,
    pub object_class: Option<&'a str>,
    pub include_retired: bool,
    /// Only ids greater than this (keyset pagination); with
    /// `newest_first`, only ids below it (0: from the newest).
    pub after_id: i64,
    /// By id descending.
    pub newest_first: bool,
    pub limit: i64,
}

/// An ontology version as listed (the source bytes are loaded separately).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OntologyRecord {
    pub id: i64,
    pub sha256: String,
    /// `rdfxml` or `turtle`.
    pub format: String,
    pub classes: i64,
    pub subclass_edges: i64,
    pub max_depth: i64,
    pub multi_parent_classes: i64,
    pub warnings: Vec<String>,
    pub active: bool,
    pub created_at: String,
}

/// What to store for a new ontology version.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NewOntology {
    pub sha256: String,
    /// `rdfxml` or `turtle`.
    pub format: String,
    pub source: Vec<u8>,
    pub classes: i64,
    pub subclass_edges: i64,
    pub max_depth: i64,
    pub multi_parent_classes: i64,
    pub warnings: Vec<String>,
}

/// Stored settings of one action: its hyperparameters and the policy its
/// selections use.
#[derive(Debug, Clone, PartialEq)]
pub struct ActionRecord {
    pub action: String,
    pub hyper: Hyperparameters,
    pub policy: Policy,
    pub updated_at: String,
}

/// The active ontology version with its source document.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoredOntology {
    pub record: OntologyRecord,
    pub source: Vec<u8>,
}

/// Everything a catalog is built from, read in one transaction.
#[derive(Debug, Clone, PartialEq)]
pub struct CatalogSource {
    /// `None` while no version was ever uploaded.
    pub ontology: Option<StoredOntology>,
    /// Active models, by id.
    pub models: Vec<ModelRecord>,
    /// Every model ever registered, active or retired, by id.
    pub lineages: Vec<ModelLineage>,
    /// Stored hyperparameters, by action.
    pub actions: Vec<ActionRecord>,
    /// The [`CatalogStore::catalog_version`] these rows are at.
    pub version: u64,
}

/// Where an applied IRI mapping came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MappingOrigin {
    /// The upload's explicit JSON map.
    Map,
    /// An `owl:equivalentClass` axiom of the uploaded document.
    EquivalentClass,
}

impl MappingOrigin {
    /// How it is stored in `iri_mappings.origin` and shown.
    pub fn as_str(self) -> &'static str {
        match self {
            MappingOrigin::Map => "map",
            MappingOrigin::EquivalentClass => "equivalent_class",
        }
    }

    /// The origin stored as `slug`.
    pub fn from_slug(slug: &str) -> Result<Self, StoreError> {
        match slug {
            "map" => Ok(MappingOrigin::Map),
            "equivalent_class" => Ok(MappingOrigin::EquivalentClass),
            other => Err(StoreError::Corrupt(format!(
                "iri_mappings.origin '{other}'"
            ))),
        }
    }
}

/// One old class IRI carried to a new one by an upload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IriMapping {
    pub old_iri: String,
    pub new_iri: String,
    pub origin: MappingOrigin,
}

/// What [`CatalogTx::remap_pairs`] moved.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PairsMoved {
    /// Pair-count rows with a mapped object or model class (now deleted).
    pub rows: u64,
    /// The outcomes those rows counted (successes plus failures).
    pub outcomes: u64,
    /// Rows under the new IRIs that received more than one old row, or an
    /// old row and the counts already stored there: summed.
    pub merged: u64,
}

/// Runs once a change is durable, before the engine lets a selection or
/// another change in: the swap of the in-memory catalog. Gets the new
/// catalog version.
pub type Publish = Box<dyn FnOnce(u64) + Send>;

/// An open catalog change. Dropping it without [`CatalogTx::commit`] rolls
/// everything back.
pub trait CatalogTx: Send {
    /// The catalog version the change started from: every change committed
    /// before it, and none after, is in what it reads.
    fn version(&mut self) -> BoxFuture<'_, Result<u64, StoreError>>;

    /// The active ontology version and its source, if any.
    fn active_ontology(&mut self) -> BoxFuture<'_, Result<Option<StoredOntology>, StoreError>>;

    /// A model, active or retired.
    fn model(&mut self, id: i64) -> BoxFuture<'_, Result<Option<ModelRecord>, StoreError>>;

    /// The active model of (action, mode, class), if there is one.
    fn active_model<'a>(
        &'a mut self,
        action: &'a str,
        mode: &'a str,
        object_class: &'a str,
    ) -> BoxFuture<'a, Result<Option<ModelRecord>, StoreError>>;

    /// Every active model, by id.
    fn active_models(&mut self) -> BoxFuture<'_, Result<Vec<ModelRecord>, StoreError>>;

    /// Every model ever registered, active or retired, by id.
    fn model_lineages(&mut self) -> BoxFuture<'_, Result<Vec<ModelLineage>, StoreError>>;

    /// Every action with stored hyperparameters, by name.
    fn actions(&mut self) -> BoxFuture<'_, Result<Vec<ActionRecord>, StoreError>>;

    /// Outcome counts of the models of `model_class` on every object they
    /// were used for, by object IRI and lineage.
    fn counts_for_model_class<'a>(
        &'a mut self,
        action: &'a str,
        mode: &'a str,
        model_class: &'a str,
    ) -> BoxFuture<'a, Result<HashMap<String, ByLineage>, StoreError>>;

    /// Stores a model. Its slot (action, mode, class) must be vacant, which
    /// is checked here, inside the transaction; with `replace` its active
    /// model is retired instead.
    fn insert_model<'a>(
        &'a mut self,
        new: &'a NewModel,
        replace: bool,
    ) -> BoxFuture<'a, Result<Inserted, StoreError>>;

    /// Retires a model and returns it, or `None` when there is no such
    /// model. Retiring a retired model keeps its first retirement time.
    fn retire_model(&mut self, id: i64) -> BoxFuture<'_, Result<Option<ModelRecord>, StoreError>>;

    /// Stores an ontology version as the only active one.
    fn insert_active_ontology<'a>(
        &'a mut self,
        new: &'a NewOntology,
    ) -> BoxFuture<'a, Result<OntologyRecord, StoreError>>;

    /// Makes the stored version `id` the only active one and returns it with
    /// its source, or `None` (nothing changed) when there is no such version.
    fn activate_ontology(
        &mut self,
        id: i64,
    ) -> BoxFuture<'_, Result<Option<StoredOntology>, StoreError>>;

    /// Stores the IRI mapping an upload applies for version `ontology_id`
    /// (which this change inserted); the remap calls below read it.
    fn record_iri_map<'a>(
        &'a mut self,
        ontology_id: i64,
        entries: &'a [IriMapping],
    ) -> BoxFuture<'a, Result<(), StoreError>>;

    /// Every entry of the mapping the upload of version `ontology_id`
    /// applied (at most an upload's bound), by old IRI.
    fn iri_map_of(
        &mut self,
        ontology_id: i64,
    ) -> BoxFuture<'_, Result<Vec<IriMapping>, StoreError>>;

    /// Those of `iris` that occur nowhere in the experience a mapping moves:
    /// no active model's class, no pair count's object or model class, no
    /// P_t row's object class. In the order given.
    fn without_experience<'a>(
        &'a mut self,
        iris: &'a [String],
    ) -> BoxFuture<'a, Result<Vec<String>, StoreError>>;

    /// Rewrites the object class of every active model per the mapping
    /// recorded for `ontology_id`; the ids rewritten, ascending. Retired
    /// models keep their IRI, as history does. The caller checks first that
    /// no two active models end up in one slot (the unique index would
    /// refuse it with [`StoreError::Conflict`]).
    fn remap_models(&mut self, ontology_id: i64) -> BoxFuture<'_, Result<Vec<i64>, StoreError>>;

    /// Moves every pair-count row with a mapped object or model class to its
    /// mapped key per the mapping recorded for `ontology_id`, adding the
    /// counts of rows that meet there (and of a row already stored there).
    fn remap_pairs(&mut self, ontology_id: i64) -> BoxFuture<'_, Result<PairsMoved, StoreError>>;

    /// Pair counts matching the filter, by key in byte order (then by
    /// lineage), at most `filter.limit`: [`super::ReadStore::pair_counts_page`]
    /// inside the change.
    fn pair_counts_page<'a>(
        &'a mut self,
        filter: &'a PairFilter,
    ) -> BoxFuture<'a, Result<Vec<PairCounts>, StoreError>>;

    /// Stored P_t rows after `after` in byte order of (action, mode, object
    /// class), at most `limit`.
    fn states_page<'a>(
        &'a mut self,
        after: Option<&'a ObjectKey>,
        limit: i64,
    ) -> BoxFuture<'a, Result<Vec<(ObjectKey, SuitabilityState)>, StoreError>>;

    /// Creates or replaces the P_t row of `key`.
    fn put_state<'a>(
        &'a mut self,
        key: &'a ObjectKey,
        state: &'a SuitabilityState,
    ) -> BoxFuture<'a, Result<(), StoreError>>;

    /// Deletes the P_t row of `key` (the object restarts from the prior).
    fn delete_state<'a>(&'a mut self, key: &'a ObjectKey) -> BoxFuture<'a, Result<(), StoreError>>;

    /// Creates or replaces an action's hyperparameters and policy.
    fn put_action<'a>(
        &'a mut self,
        action: &'a str,
        hyper: &'a Hyperparameters,
        policy: Policy,
    ) -> BoxFuture<'a, Result<ActionRecord, StoreError>>;

    /// Commits (bumping the catalog version if anything was written), runs
    /// `publish` with the version while still excluding selections and other
    /// changes, then lets them in. Returns the version.
    fn commit(self: Box<Self>, publish: Publish) -> BoxFuture<'static, Result<u64, StoreError>>;
}

/// The catalog part of the storage interface.
pub trait CatalogStore: Send + Sync {
    /// Whether other processes may change the catalog in this database
    /// (replicas on one server), so that each request must first check the
    /// version. An embedded engine owned by one process says no.
    fn shared(&self) -> bool;

    /// Opens a catalog change: one at a time per database (changes from
    /// several replicas serialise), and no selection of this process runs
    /// until it is committed and published or dropped.
    fn begin_change(&self) -> BoxFuture<'_, Result<Box<dyn CatalogTx>, StoreError>>;

    /// What the catalog is built from, as one consistent read.
    fn catalog_source(&self) -> BoxFuture<'_, Result<CatalogSource, StoreError>>;

    /// A number that grows with every committed catalog change; one cheap
    /// read, so that a replica can tell that its catalog is stale.
    fn catalog_version(&self) -> BoxFuture<'_, Result<u64, StoreError>>;

    /// A model, active or retired.
    fn get_model(&self, id: i64) -> BoxFuture<'_, Result<Option<ModelRecord>, StoreError>>;

    /// Models matching the filter, by id.
    fn list_models<'a>(
        &'a self,
        filter: &'a ModelFilter<'a>,
    ) -> BoxFuture<'a, Result<Vec<ModelRecord>, StoreError>>;

    /// Every stored ontology version, newest first.
    fn list_ontologies(&self) -> BoxFuture<'_, Result<Vec<OntologyRecord>, StoreError>>;

    /// The IRI mapping applied when version `ontology_id` was uploaded,
    /// by old IRI in byte order after `after`, at most `limit`.
    fn iri_mappings<'a>(
        &'a self,
        ontology_id: i64,
        after: Option<&'a str>,
        limit: i64,
    ) -> BoxFuture<'a, Result<Vec<IriMapping>, StoreError>>;

    /// How many mappings the upload of each version applied, by version id
    /// (versions without any are absent).
    fn iri_mapping_counts(&self) -> BoxFuture<'_, Result<HashMap<i64, u64>, StoreError>>;

    /// Outcome counts of the models of `model_class` on every object they
    /// were used for, by object IRI and lineage.
    fn model_class_counts<'a>(
        &'a self,
        action: &'a str,
        mode: &'a str,
        model_class: &'a str,
    ) -> BoxFuture<'a, Result<HashMap<String, ByLineage>, StoreError>>;

    /// Outcome counts of every model class tried on `object_class`, by
    /// model class IRI and lineage.
    fn object_counts<'a>(
        &'a self,
        action: &'a str,
        mode: &'a str,
        object_class: &'a str,
    ) -> BoxFuture<'a, Result<HashMap<String, ByLineage>, StoreError>>;
}
