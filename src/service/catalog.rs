//! Every change to what the catalog holds (ontology, models, actions) runs
//! through [`Service::change`]: take the change lock, open the store's
//! catalog change, write, build the next catalog, commit, swap, release.
//!
//! The store runs the swap after its commit and before it lets a selection
//! of this process in (SQLite: the change holds the write connection, which
//! the group-commit writer takes for every batch), so a selection can never
//! run between a change's commit and its swap on the catalog from before
//! it. The lock makes the next change start from the catalog the database
//! now describes and keeps swaps in commit order.
//!
//! On a database shared by replicas, a change commits a new catalog
//! version; every request first compares it with its own
//! ([`Service::refresh_catalog`]) and rebuilds from the rows when it is
//! behind, and a change that starts behind rebuilds before it writes.
//!
//! The start-up load ([`load`]) reads the same rows in a change, so that of
//! several processes starting on an empty database one installs the initial
//! ontology and the others load it.

use std::collections::HashMap;
use std::sync::Arc;

use thiserror::Error;

use super::ontology::{new_ontology, stored_format};
use super::{Service, ServiceError};
use crate::catalog::{ActiveOntology, Catalog, Knowledge};
use crate::ontology::{self, Format, OntologyError};
use crate::store::{CatalogSource, CatalogStore, CatalogTx, IriMapping, StoreError, WriteTicket};

/// The open change a catalog write works in: the store's [`CatalogTx`].
///
/// A named type rather than `&mut dyn CatalogTx` in the closure's
/// signature: with the trait object's own lifetime in it, the compiler
/// cannot show that the handlers' futures are `Send`.
pub struct ChangeTx(Box<dyn CatalogTx>);

impl std::fmt::Debug for ChangeTx {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ChangeTx")
    }
}

impl std::ops::Deref for ChangeTx {
    type Target = dyn CatalogTx;
    fn deref(&self) -> &Self::Target {
        &*self.0
    }
}

impl std::ops::DerefMut for ChangeTx {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut *self.0
    }
}

impl Service {
    /// The current catalog; holding it never blocks a change.
    pub fn catalog(&self) -> Arc<Catalog> {
        self.knowledge.snapshot()
    }

    /// Runs one catalog change. `write` gets the open change and the
    /// current catalog, and returns its result with the catalog to swap in;
    /// an error from it rolls everything back and keeps the current catalog.
    pub async fn change<T, E>(
        &self,
        write: impl AsyncFnOnce(&mut ChangeTx, Arc<Catalog>) -> Result<(T, Catalog), E>,
    ) -> Result<T, E>
    where
        E: From<StoreError>,
    {
        change(&*self.store, &self.knowledge, &self.ontology_limits, write).await
    }
}

/// [`Service::change`] on any catalog store.
pub async fn change<T, E>(
    store: &dyn CatalogStore,
    knowledge: &Arc<Knowledge>,
    limits: &ontology::Limits,
    write: impl AsyncFnOnce(&mut ChangeTx, Arc<Catalog>) -> Result<(T, Catalog), E>,
) -> Result<T, E>
where
    E: From<StoreError>,
{
    let _changing = knowledge.lock_changes().await;
    let mut tx = begin(store, knowledge, limits).await?;
    let current = knowledge.snapshot();
    let (value, next) = write(&mut tx, current).await?;
    // The point of no return: a request that gave up at its deadline
    // before this was told that nothing was stored, so nothing is.
    if !WriteTicket::current().start() {
        drop(tx);
        return Err(StoreError::Unavailable(
            "the request gave up before its change committed; nothing was stored".into(),
        )
        .into());
    }
    let swap = Arc::clone(knowledge);
    // A task of its own, so that a request dropped while the commit runs
    // (the client went away, its deadline passed) cannot leave a committed
    // change without its swap.
    tokio::spawn(tx.0.commit(Box::new(move |version| {
        swap.publish(next, version);
    })))
    .await
    .map_err(|e| StoreError::Database(format!("the catalog commit task failed: {e}")))??;
    Ok(value)
}

impl Service {
    /// Runs `write` like a catalog change and rolls it back: a dry run that
    /// goes through the very statements of the change it previews, so the
    /// two cannot disagree. It excludes other changes (and, on SQLite,
    /// selections) while it runs, as a change does.
    pub async fn rehearse<T, E>(
        &self,
        write: impl AsyncFnOnce(&mut ChangeTx, Arc<Catalog>) -> Result<T, E>,
    ) -> Result<T, E>
    where
        E: From<StoreError>,
    {
        let _changing = self.knowledge.lock_changes().await;
        let mut tx = begin(&*self.store, &self.knowledge, &self.ontology_limits).await?;
        let current = self.knowledge.snapshot();
        let value = write(&mut tx, current).await;
        // Dropping the change without committing rolls it back.
        drop(tx);
        value
    }
}

/// Opens a catalog change, first catching the catalog up with every change
/// another replica committed before it began. The caller holds the lock.
async fn begin(
    store: &dyn CatalogStore,
    knowledge: &Arc<Knowledge>,
    limits: &ontology::Limits,
) -> Result<ChangeTx, StoreError> {
    let mut tx = ChangeTx(store.begin_change().await?);
    if store.shared() {
        // The next catalog is this one plus the change, so this one must
        // hold every change another replica committed before ours began.
        let started = tx.version().await?;
        if knowledge.version() < started {
            let source = CatalogSource {
                ontology: tx.active_ontology().await?,
                models: tx.active_models().await?,
                lineages: tx.model_lineages().await?,
                actions: tx.actions().await?,
                version: started,
            };
            let current = knowledge.snapshot();
            let carried = match new_version(&source, &current) {
                Some(id) => carried_map(tx.iri_map_of(id).await?),
                None => HashMap::new(),
            };
            let rebuilt = rebuild(source, current, limits.clone(), carried).await?;
            knowledge.publish(rebuilt, started);
        }
    }
    Ok(tx)
}

impl Service {
    /// Makes the catalog of this process at least as new as the one in the
    /// database when the call starts, so that a request which calls it first
    /// uses every catalog change another replica answered before it began.
    ///
    /// A no-op on a database only this process uses. Otherwise one
    /// single-row read; only when that version is newer, the rows are read
    /// and the catalog rebuilt, one rebuild at a time: callers that find it
    /// stale meanwhile wait for it and then use the new catalog.
    pub async fn refresh_catalog(&self) -> Result<(), ServiceError> {
        if !self.store.shared() {
            return Ok(());
        }
        let stored = self.store.catalog_version().await?;
        if self.knowledge.version() >= stored {
            return Ok(());
        }
        let _one = self.knowledge.lock_reloads().await;
        // Another caller may have rebuilt it while this one waited.
        if self.knowledge.version() >= stored {
            return Ok(());
        }
        let source = self.store.catalog_source().await?;
        let version = source.version;
        let current = self.knowledge.snapshot();
        // A version's mapping never changes once its upload committed, so
        // reading it outside the snapshot of the rows is still consistent.
        let carried = match new_version(&source, &current) {
            Some(id) => carried_map(self.store.iri_mappings(id, None, i64::MAX).await?),
            None => HashMap::new(),
        };
        let rebuilt = rebuild(source, current, self.ontology_limits.clone(), carried).await?;
        if self.knowledge.publish(rebuilt, version) {
            tracing::info!(version, "catalog reloaded: changed by another replica");
        }
        Ok(())
    }
}

/// The catalog `source` describes, built on a blocking thread: parsing a
/// large ontology and resolving every model take CPU time the async workers
/// must not spend.
async fn rebuild(
    source: CatalogSource,
    current: Arc<Catalog>,
    limits: ontology::Limits,
    carried: HashMap<String, String>,
) -> Result<Catalog, StoreError> {
    tokio::task::spawn_blocking(move || build(source, &current, &limits, carried))
        .await
        .map_err(|e| StoreError::Database(format!("the catalog rebuild failed: {e}")))?
}

/// The catalog `source` describes. The taxonomy of `current` is kept when
/// the active ontology version is the same one, so that a model change made
/// elsewhere costs a read of the rows, not a parse of the ontology.
fn build(
    source: CatalogSource,
    current: &Catalog,
    limits: &ontology::Limits,
    carried: HashMap<String, String>,
) -> Result<Catalog, StoreError> {
    let Some(stored) = source.ontology else {
        return Err(StoreError::Corrupt(
            "the database has no active ontology version".into(),
        ));
    };
    let active = if stored.record.id == current.ontology.record.id
        && stored.record.sha256 == current.ontology.record.sha256
    {
        Arc::clone(&current.ontology)
    } else {
        let format = stored_format(&stored.record.format);
        let loaded = ontology::load(&stored.source, format, limits).map_err(|e| {
            StoreError::Corrupt(format!(
                "ontology version {} stored in the database: {e}",
                stored.record.id
            ))
        })?;
        Arc::new(ActiveOntology {
            record: stored.record,
            taxonomy: loaded.taxonomy,
            carried,
        })
    };
    Ok(Catalog::new(
        active,
        source.models,
        source.actions,
        source.lineages,
    ))
}

/// The id of the active version `source` names when it is not the one
/// `current` was built on (whose mapping the rebuild must then read).
fn new_version(source: &CatalogSource, current: &Catalog) -> Option<i64> {
    let stored = source.ontology.as_ref()?;
    let same = stored.record.id == current.ontology.record.id
        && stored.record.sha256 == current.ontology.record.sha256;
    (!same).then_some(stored.record.id)
}

/// A version's applied mapping as [`ActiveOntology::carried`] holds it.
pub(crate) fn carried_map(entries: Vec<IriMapping>) -> HashMap<String, String> {
    entries
        .into_iter()
        .map(|m| (m.old_iri, m.new_iri))
        .collect()
}

/// The ontology to install when the database has none yet.
#[derive(Debug, Clone)]
pub struct InitialOntology {
    pub bytes: Vec<u8>,
    pub format: Format,
    /// Where it comes from, for messages.
    pub origin: String,
}

/// An ontology that does not load, and where it came from.
#[derive(Debug, Error)]
#[error("ontology {origin}: {source}")]
pub struct BadOntology {
    pub origin: String,
    pub source: OntologyError,
}

/// The catalog a process starts with.
#[derive(Debug)]
pub struct Loaded {
    pub catalog: Catalog,
    /// The initial ontology was installed now (the database had none).
    pub installed: bool,
    /// The catalog version it was built at (see [`Knowledge::at`]).
    pub version: u64,
}

/// Loads the catalog from the store, installing the ontology `initial`
/// gives when none is stored yet. `initial` is only called then.
pub async fn load<E>(
    store: &dyn CatalogStore,
    limits: &ontology::Limits,
    initial: impl FnOnce() -> Result<InitialOntology, E>,
) -> Result<Loaded, E>
where
    E: From<StoreError> + From<BadOntology>,
{
    let mut tx = store.begin_change().await?;
    let (active, installed) = match tx.active_ontology().await? {
        Some(stored) => {
            let format = stored_format(&stored.record.format);
            let loaded =
                ontology::load(&stored.source, format, limits).map_err(|source| BadOntology {
                    origin: format!("version {} stored in the database", stored.record.id),
                    source,
                })?;
            let carried = carried_map(tx.iri_map_of(stored.record.id).await?);
            let active = ActiveOntology {
                record: stored.record,
                taxonomy: loaded.taxonomy,
                carried,
            };
            (active, false)
        }
        None => {
            let InitialOntology {
                bytes,
                format,
                origin,
            } = initial()?;
            let loaded = ontology::load(&bytes, format, limits).map_err(|source| BadOntology {
                origin: origin.clone(),
                source,
            })?;
            let new = new_ontology(bytes, format, &loaded.taxonomy, loaded.warnings);
            let record = tx.insert_active_ontology(&new).await?;
            tracing::info!(%origin, classes = record.classes, "loaded the initial ontology");
            let active = ActiveOntology {
                record,
                taxonomy: loaded.taxonomy,
                carried: HashMap::new(),
            };
            (active, true)
        }
    };
    let models = tx.active_models().await?;
    let actions = tx.actions().await?;
    let registered = tx.model_lineages().await?;
    let version = tx.commit(Box::new(|_| {})).await?;
    Ok(Loaded {
        catalog: Catalog::new(Arc::new(active), models, actions, registered),
        installed,
        version,
    })
}
