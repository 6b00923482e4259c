//! [`CatalogStore`] on SQLite, over the model, ontology and action queries
//! of this engine.
//!
//! A change holds the one write connection from `BEGIN IMMEDIATE` until its
//! swap has run. The group-commit writer takes that same connection for each
//! batch, so no selection runs between a change's commit and its swap on the
//! catalog from before it.
//!
//! The catalog version is `PRAGMA user_version`: an integer in the database
//! header, written inside the change's transaction (so it is as durable as
//! the change and survives restarts) and read without touching a table.
//! Nothing else in suitgraph uses it; sqlx's migrator keeps its own table.

use std::collections::HashMap;

use futures_util::future::BoxFuture;
use sqlx::pool::PoolConnection;
use sqlx::{Sqlite, SqliteConnection};

use super::remap;
use super::{SqliteStore, StoreError};
use crate::store::catalog::{
    ActionRecord, CatalogSource, CatalogStore, CatalogTx, Inserted, IriMapping, ModelFilter,
    ModelLineage, ModelRecord, NewModel, NewOntology, OntologyRecord, PairsMoved, Publish,
    StoredOntology,
};
use crate::store::{ByLineage, ObjectKey, PairCounts, PairFilter};
use crate::suitability::{Hyperparameters, Policy, SuitabilityState};

/// The active model of a slot, if any.
async fn active_in_slot(
    conn: &mut SqliteConnection,
    action: &str,
    mode: &str,
    object_class: &str,
) -> Result<Option<ModelRecord>, StoreError> {
    let found = super::list_models(
        conn,
        &ModelFilter {
            action: Some(action),
            mode: Some(mode),
            object_class: Some(object_class),
            limit: 1,
            ..ModelFilter::default()
        },
    )
    .await?;
    Ok(found.into_iter().next())
}

async fn user_version(conn: &mut SqliteConnection) -> Result<u64, StoreError> {
    let v: i64 = sqlx::query_scalar("PRAGMA user_version")
        .fetch_one(&mut *conn)
        .await?;
    Ok(u64::try_from(v).unwrap_or(0))
}

/// A change on the write connection, in a `BEGIN IMMEDIATE` transaction.
struct Change {
    /// `None` once committed.
    conn: Option<PoolConnection<Sqlite>>,
    /// Keeps the writer's batches out from before the write until after
    /// the swap; held longest, so dropped last.
    gate: (
        std::sync::Arc<super::writer::Gate>,
        tokio::sync::OwnedRwLockWriteGuard<()>,
    ),
    /// Something was written: the commit bumps the version.
    dirty: bool,
    /// P_t or pair counts were rewritten (an upload's IRI mapping): the
    /// writer remembers both, and `data_version` does not move for a commit
    /// on its own connection, so the commit tells it through the gate.
    rewrote: bool,
}

impl Change {
    fn touch_experience(&mut self) {
        self.rewrote = true;
    }
}

impl Change {
    fn conn(&mut self) -> Result<&mut SqliteConnection, StoreError> {
        self.conn
            .as_deref_mut()
            .ok_or_else(|| StoreError::Database("the catalog change is finished".into()))
    }
}

impl Drop for Change {
    fn drop(&mut self) {
        let Some(mut conn) = self.conn.take() else {
            return;
        };
        // The transaction must be rolled back before anyone else gets the
        // connection: the rollback task owns it meanwhile, so the writer
        // waits for it. Without a runtime the connection is closed instead,
        // which rolls back too.
        match tokio::runtime::Handle::try_current() {
            Ok(runtime) => {
                runtime.spawn(async move {
                    if let Err(e) = sqlx::query("ROLLBACK").execute(&mut *conn).await {
                        tracing::warn!(error = %e, "rolling back a catalog change failed; the connection is closed");
                        conn.close_on_drop();
                    }
                });
            }
            Err(_) => conn.close_on_drop(),
        }
    }
}

impl CatalogTx for Change {
    fn version(&mut self) -> BoxFuture<'_, Result<u64, StoreError>> {
        Box::pin(async move { user_version(self.conn()?).await })
    }

    fn active_ontology(&mut self) -> BoxFuture<'_, Result<Option<StoredOntology>, StoreError>> {
        Box::pin(async move { super::active_ontology(self.conn()?).await })
    }

    fn model(&mut self, id: i64) -> BoxFuture<'_, Result<Option<ModelRecord>, StoreError>> {
        Box::pin(async move { super::get_model(self.conn()?, id).await })
    }

    fn active_model<'a>(
        &'a mut self,
        action: &'a str,
        mode: &'a str,
        object_class: &'a str,
    ) -> BoxFuture<'a, Result<Option<ModelRecord>, StoreError>> {
        Box::pin(async move { active_in_slot(self.conn()?, action, mode, object_class).await })
    }

    fn active_models(&mut self) -> BoxFuture<'_, Result<Vec<ModelRecord>, StoreError>> {
        Box::pin(async move { super::active_models(self.conn()?).await })
    }

    fn model_lineages(&mut self) -> BoxFuture<'_, Result<Vec<ModelLineage>, StoreError>> {
        Box::pin(async move { super::model_lineages(self.conn()?).await })
    }

    fn actions(&mut self) -> BoxFuture<'_, Result<Vec<ActionRecord>, StoreError>> {
        Box::pin(async move { super::list_actions(self.conn()?).await })
    }

    fn counts_for_model_class<'a>(
        &'a mut self,
        action: &'a str,
        mode: &'a str,
        model_class: &'a str,
    ) -> BoxFuture<'a, Result<HashMap<String, ByLineage>, StoreError>> {
        Box::pin(async move {
            super::counts_for_model_class(self.conn()?, action, mode, model_class).await
        })
    }

    fn insert_model<'a>(
        &'a mut self,
        new: &'a NewModel,
        replace: bool,
    ) -> BoxFuture<'a, Result<Inserted, StoreError>> {
        Box::pin(async move {
            let conn = self.conn()?;
            if !replace
                && let Some(current) =
                    active_in_slot(conn, &new.action, &new.mode, &new.object_class).await?
            {
                return Ok(Inserted::Occupied(current));
            }
            let (model, retired) = super::insert_model(conn, new, replace).await?;
            self.dirty = true;
            Ok(Inserted::Model { model, retired })
        })
    }

    fn retire_model(&mut self, id: i64) -> BoxFuture<'_, Result<Option<ModelRecord>, StoreError>> {
        Box::pin(async move {
            let (model, changed) = super::retire_model(self.conn()?, id).await?;
            // Only a retirement that changes a row makes a new version.
            self.dirty |= changed;
            Ok(model)
        })
    }

    fn insert_active_ontology<'a>(
        &'a mut self,
        new: &'a NewOntology,
    ) -> BoxFuture<'a, Result<OntologyRecord, StoreError>> {
        Box::pin(async move {
            let record = super::insert_active_ontology(self.conn()?, new).await?;
            self.dirty = true;
            Ok(record)
        })
    }

    fn activate_ontology(
        &mut self,
        id: i64,
    ) -> BoxFuture<'_, Result<Option<StoredOntology>, StoreError>> {
        Box::pin(async move {
            let stored = super::activate_ontology(self.conn()?, id).await?;
            if stored.is_some() {
                self.dirty = true;
            }
            Ok(stored)
        })
    }

    fn record_iri_map<'a>(
        &'a mut self,
        ontology_id: i64,
        entries: &'a [IriMapping],
    ) -> BoxFuture<'a, Result<(), StoreError>> {
        Box::pin(async move {
            remap::record_iri_map(self.conn()?, ontology_id, entries).await?;
            self.dirty |= !entries.is_empty();
            Ok(())
        })
    }

    fn iri_map_of(
        &mut self,
        ontology_id: i64,
    ) -> BoxFuture<'_, Result<Vec<IriMapping>, StoreError>> {
        Box::pin(
            async move { remap::iri_mappings(self.conn()?, ontology_id, None, i64::MAX).await },
        )
    }

    fn without_experience<'a>(
        &'a mut self,
        iris: &'a [String],
    ) -> BoxFuture<'a, Result<Vec<String>, StoreError>> {
        Box::pin(async move { remap::without_experience(self.conn()?, iris).await })
    }

    fn remap_models(&mut self, ontology_id: i64) -> BoxFuture<'_, Result<Vec<i64>, StoreError>> {
        Box::pin(async move {
            let ids = remap::remap_models(self.conn()?, ontology_id).await?;
            self.dirty |= !ids.is_empty();
            Ok(ids)
        })
    }

    fn remap_pairs(&mut self, ontology_id: i64) -> BoxFuture<'_, Result<PairsMoved, StoreError>> {
        Box::pin(async move {
            self.touch_experience();
            remap::remap_pairs(self.conn()?, ontology_id).await
        })
    }

    fn pair_counts_page<'a>(
        &'a mut self,
        filter: &'a PairFilter,
    ) -> BoxFuture<'a, Result<Vec<PairCounts>, StoreError>> {
        Box::pin(async move { super::reports::pair_counts_page(self.conn()?, filter).await })
    }

    fn states_page<'a>(
        &'a mut self,
        after: Option<&'a ObjectKey>,
        limit: i64,
    ) -> BoxFuture<'a, Result<Vec<(ObjectKey, SuitabilityState)>, StoreError>> {
        Box::pin(async move { remap::states_page(self.conn()?, after, limit).await })
    }

    fn put_state<'a>(
        &'a mut self,
        key: &'a ObjectKey,
        state: &'a SuitabilityState,
    ) -> BoxFuture<'a, Result<(), StoreError>> {
        Box::pin(async move {
            super::put_state(
                self.conn()?,
                &key.action,
                &key.mode,
                &key.object_class,
                state,
            )
            .await
        })
    }

    fn delete_state<'a>(&'a mut self, key: &'a ObjectKey) -> BoxFuture<'a, Result<(), StoreError>> {
        Box::pin(async move {
            self.touch_experience();
            remap::delete_state(self.conn()?, key).await
        })
    }

    fn put_action<'a>(
        &'a mut self,
        action: &'a str,
        hyper: &'a Hyperparameters,
        policy: Policy,
    ) -> BoxFuture<'a, Result<ActionRecord, StoreError>> {
        Box::pin(async move {
            let record = super::put_action(self.conn()?, action, hyper, policy).await?;
            self.dirty = true;
            Ok(record)
        })
    }

    fn commit(
        mut self: Box<Self>,
        publish: Publish,
    ) -> BoxFuture<'static, Result<u64, StoreError>> {
        Box::pin(async move {
            let dirty = self.dirty;
            let conn = self.conn()?;
            let mut version = user_version(conn).await?;
            if dirty {
                version += 1;
                // A PRAGMA takes no bound parameters; the value is a number.
                sqlx::query(sqlx::AssertSqlSafe(format!(
                    "PRAGMA user_version = {}",
                    i64::try_from(version).unwrap_or(i64::MAX)
                )))
                .execute(&mut *conn)
                .await?;
            }
            // On failure the change is dropped, which rolls back.
            sqlx::query("COMMIT").execute(&mut *conn).await?;
            if dirty || self.rewrote {
                self.gate.0.committed();
            }
            let held = self.conn.take();
            publish(version);
            drop(held);
            Ok(version)
        })
    }
}

impl CatalogStore for SqliteStore {
    fn shared(&self) -> bool {
        // One suitgraph process serves an SQLite file (see the README).
        false
    }

    fn begin_change(&self) -> BoxFuture<'_, Result<Box<dyn CatalogTx>, StoreError>> {
        Box::pin(async move {
            // The gate first: a batch holds it while it waits for the
            // connection, so the other order could deadlock.
            let guard = self.gate.exclusive().await;
            let mut conn = self.write.acquire().await?;
            sqlx::query("BEGIN IMMEDIATE").execute(&mut *conn).await?;
            Ok(Box::new(Change {
                conn: Some(conn),
                gate: (std::sync::Arc::clone(&self.gate), guard),
                dirty: false,
                rewrote: false,
            }) as Box<dyn CatalogTx>)
        })
    }

    fn catalog_source(&self) -> BoxFuture<'_, Result<CatalogSource, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read.acquire().await?;
            // One read transaction, so the rows are of one version.
            let mut tx = sqlx::Connection::begin(&mut *conn).await?;
            let version = user_version(&mut tx).await?;
            let ontology = super::active_ontology(&mut tx).await?;
            let models = super::active_models(&mut tx).await?;
            let lineages = super::model_lineages(&mut tx).await?;
            let actions = super::list_actions(&mut tx).await?;
            tx.commit().await?;
            Ok(CatalogSource {
                ontology,
                models,
                lineages,
                actions,
                version,
            })
        })
    }

    fn catalog_version(&self) -> BoxFuture<'_, Result<u64, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read.acquire().await?;
            user_version(&mut conn).await
        })
    }

    fn get_model(&self, id: i64) -> BoxFuture<'_, Result<Option<ModelRecord>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read.acquire().await?;
            super::get_model(&mut conn, id).await
        })
    }

    fn list_models<'a>(
        &'a self,
        filter: &'a ModelFilter<'a>,
    ) -> BoxFuture<'a, Result<Vec<ModelRecord>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read.acquire().await?;
            super::list_models(&mut conn, filter).await
        })
    }

    fn list_ontologies(&self) -> BoxFuture<'_, Result<Vec<OntologyRecord>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read.acquire().await?;
            super::list_ontologies(&mut conn).await
        })
    }

    fn iri_mappings<'a>(
        &'a self,
        ontology_id: i64,
        after: Option<&'a str>,
        limit: i64,
    ) -> BoxFuture<'a, Result<Vec<IriMapping>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read.acquire().await?;
            remap::iri_mappings(&mut conn, ontology_id, after, limit).await
        })
    }

    fn iri_mapping_counts(&self) -> BoxFuture<'_, Result<HashMap<i64, u64>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read.acquire().await?;
            remap::iri_mapping_counts(&mut conn).await
        })
    }

    fn model_class_counts<'a>(
        &'a self,
        action: &'a str,
        mode: &'a str,
        model_class: &'a str,
    ) -> BoxFuture<'a, Result<HashMap<String, ByLineage>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read.acquire().await?;
            super::counts_for_model_class(&mut conn, action, mode, model_class).await
        })
    }

    fn object_counts<'a>(
        &'a self,
        action: &'a str,
        mode: &'a str,
        object_class: &'a str,
    ) -> BoxFuture<'a, Result<HashMap<String, ByLineage>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read.acquire().await?;
            super::counts_for_object(&mut conn, action, mode, object_class).await
        })
    }
}
