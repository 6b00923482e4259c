//! [`CatalogStore`] on PostgreSQL.
//!
//! A change starts by locking the `catalog_version` row (`SELECT ... FOR
//! UPDATE`), so changes from every replica serialise on it and each sees
//! the rows the previous one committed; the commit bumps the row in the
//! same transaction. Another replica compares the version with the one its
//! catalog was built from to tell that it is stale.

use std::collections::HashMap;

use futures_util::future::BoxFuture;
use sqlx::{PgConnection, Postgres, Transaction};

use super::{PgStore, classify, remap};
use crate::store::catalog::{
    ActionRecord, CatalogSource, CatalogStore, CatalogTx, Inserted, IriMapping, ModelFilter,
    ModelLineage, ModelRecord, NewModel, NewOntology, OntologyRecord, PairsMoved, Publish,
    StoredOntology,
};
use crate::store::rows::{ActionRow, ModelRow, OntologyRow, keyset_bound};
use crate::store::{ByLineage, ObjectKey, PairCounts, PairFilter, StoreError, by_lineage, now};
use crate::suitability::{Counts, Hyperparameters, Policy, SuitabilityState};

const MODEL_COLUMNS: &str = "id, action, mode, object_class, name, parameters, uri, \
     training_executions, training_successes, promoted_from, lineage, created_at, retired_at";

const ONTOLOGY_COLUMNS: &str = "id, sha256, format, classes, subclass_edges, max_depth, \
     multi_parent_classes, warnings, active, created_at";

fn models(rows: Vec<ModelRow>) -> Result<Vec<ModelRecord>, StoreError> {
    rows.into_iter().map(ModelRecord::try_from).collect()
}

async fn get_model(conn: &mut PgConnection, id: i64) -> Result<Option<ModelRecord>, StoreError> {
    sqlx::query_as::<_, ModelRow>(sqlx::AssertSqlSafe(format!(
        "SELECT {MODEL_COLUMNS} FROM models WHERE id = $1"
    )))
    .bind(id)
    .fetch_optional(&mut *conn)
    .await
    .map_err(classify)?
    .map(ModelRecord::try_from)
    .transpose()
}

async fn list_models(
    conn: &mut PgConnection,
    f: &ModelFilter<'_>,
) -> Result<Vec<ModelRecord>, StoreError> {
    let after = keyset_bound(f.after_id, f.newest_first);
    let order = if f.newest_first {
        "id < $5 ORDER BY id DESC"
    } else {
        "id > $5 ORDER BY id"
    };
    let rows: Vec<ModelRow> = sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT {MODEL_COLUMNS} FROM models \
         WHERE ($1::text IS NULL OR action = $1) AND ($2::text IS NULL OR mode = $2) \
         AND ($3::text IS NULL OR object_class = $3) AND ($4 OR retired_at IS NULL) \
         AND {order} LIMIT $6"
    )))
    .bind(f.action)
    .bind(f.mode)
    .bind(f.object_class)
    .bind(f.include_retired)
    .bind(after)
    .bind(f.limit)
    .fetch_all(&mut *conn)
    .await
    .map_err(classify)?;
    models(rows)
}

async fn active_in_slot(
    conn: &mut PgConnection,
    action: &str,
    mode: &str,
    object_class: &str,
) -> Result<Option<ModelRecord>, StoreError> {
    let found = list_models(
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

async fn active_models(conn: &mut PgConnection) -> Result<Vec<ModelRecord>, StoreError> {
    let rows: Vec<ModelRow> = sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT {MODEL_COLUMNS} FROM models WHERE retired_at IS NULL ORDER BY id"
    )))
    .fetch_all(&mut *conn)
    .await
    .map_err(classify)?;
    models(rows)
}

async fn model_lineages(conn: &mut PgConnection) -> Result<Vec<ModelLineage>, StoreError> {
    let rows: Vec<(i64, String, String, i64)> =
        sqlx::query_as("SELECT id, action, mode, lineage FROM models ORDER BY id")
            .fetch_all(&mut *conn)
            .await
            .map_err(classify)?;
    Ok(rows
        .into_iter()
        .map(|(id, action, mode, lineage)| ModelLineage {
            id,
            action,
            mode,
            lineage,
        })
        .collect())
}

async fn list_actions(conn: &mut PgConnection) -> Result<Vec<ActionRecord>, StoreError> {
    let rows: Vec<ActionRow> = sqlx::query_as(
        "SELECT action, alpha0, beta0, tau, samples, posterior, policy, similarity_weight, \
         updated_at FROM actions ORDER BY action",
    )
    .fetch_all(&mut *conn)
    .await
    .map_err(classify)?;
    rows.into_iter().map(ActionRecord::try_from).collect()
}

async fn active_ontology(conn: &mut PgConnection) -> Result<Option<StoredOntology>, StoreError> {
    let row: Option<OntologyRow> = sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT {ONTOLOGY_COLUMNS} FROM ontologies WHERE active"
    )))
    .fetch_optional(&mut *conn)
    .await
    .map_err(classify)?;
    let Some(row) = row else {
        return Ok(None);
    };
    let record = OntologyRecord::try_from(row)?;
    let source: Vec<u8> = sqlx::query_scalar("SELECT source FROM ontologies WHERE id = $1")
        .bind(record.id)
        .fetch_one(&mut *conn)
        .await
        .map_err(classify)?;
    Ok(Some(StoredOntology { record, source }))
}

async fn list_ontologies(conn: &mut PgConnection) -> Result<Vec<OntologyRecord>, StoreError> {
    let rows: Vec<OntologyRow> = sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT {ONTOLOGY_COLUMNS} FROM ontologies ORDER BY id DESC"
    )))
    .fetch_all(&mut *conn)
    .await
    .map_err(classify)?;
    rows.into_iter().map(OntologyRecord::try_from).collect()
}

/// Pair counts with one side fixed: `by_object` keys the counts of model
/// class `fixed` by object class; otherwise those on object `fixed` by
/// model class.
async fn counts(
    conn: &mut PgConnection,
    action: &str,
    mode: &str,
    fixed: &str,
    by_object: bool,
) -> Result<HashMap<String, ByLineage>, StoreError> {
    let sql = if by_object {
        "SELECT object_class, lineage, successes, failures FROM pair_counts \
         WHERE action = $1 AND mode = $2 AND model_class = $3"
    } else {
        "SELECT model_class, lineage, successes, failures FROM pair_counts \
         WHERE action = $1 AND mode = $2 AND object_class = $3"
    };
    let rows: Vec<(String, i64, i64, i64)> = sqlx::query_as(sql)
        .bind(action)
        .bind(mode)
        .bind(fixed)
        .fetch_all(&mut *conn)
        .await
        .map_err(classify)?;
    Ok(by_lineage(rows.into_iter().map(|(k, l, s, f)| {
        (k, l, Counts::new(s.max(0) as u64, f.max(0) as u64))
    })))
}

fn version(v: i64) -> u64 {
    u64::try_from(v).unwrap_or(0)
}

/// A change in a transaction that holds the `catalog_version` row lock.
struct Change {
    tx: Transaction<'static, Postgres>,
    /// The version the change started from.
    version: i64,
    dirty: bool,
}

impl CatalogTx for Change {
    fn version(&mut self) -> BoxFuture<'_, Result<u64, StoreError>> {
        let v = version(self.version);
        Box::pin(async move { Ok(v) })
    }

    fn active_ontology(&mut self) -> BoxFuture<'_, Result<Option<StoredOntology>, StoreError>> {
        Box::pin(async move { active_ontology(&mut self.tx).await })
    }

    fn model(&mut self, id: i64) -> BoxFuture<'_, Result<Option<ModelRecord>, StoreError>> {
        Box::pin(async move { get_model(&mut self.tx, id).await })
    }

    fn active_model<'a>(
        &'a mut self,
        action: &'a str,
        mode: &'a str,
        object_class: &'a str,
    ) -> BoxFuture<'a, Result<Option<ModelRecord>, StoreError>> {
        Box::pin(async move { active_in_slot(&mut self.tx, action, mode, object_class).await })
    }

    fn active_models(&mut self) -> BoxFuture<'_, Result<Vec<ModelRecord>, StoreError>> {
        Box::pin(async move { active_models(&mut self.tx).await })
    }

    fn model_lineages(&mut self) -> BoxFuture<'_, Result<Vec<ModelLineage>, StoreError>> {
        Box::pin(async move { model_lineages(&mut self.tx).await })
    }

    fn actions(&mut self) -> BoxFuture<'_, Result<Vec<ActionRecord>, StoreError>> {
        Box::pin(async move { list_actions(&mut self.tx).await })
    }

    fn counts_for_model_class<'a>(
        &'a mut self,
        action: &'a str,
        mode: &'a str,
        model_class: &'a str,
    ) -> BoxFuture<'a, Result<HashMap<String, ByLineage>, StoreError>> {
        Box::pin(async move { counts(&mut self.tx, action, mode, model_class, true).await })
    }

    fn insert_model<'a>(
        &'a mut self,
        new: &'a NewModel,
        replace: bool,
    ) -> BoxFuture<'a, Result<Inserted, StoreError>> {
        Box::pin(async move {
            let at = now();
            let mut retired: Option<(i64, i64)> = None;
            if replace {
                retired = sqlx::query_as(
                    "UPDATE models SET retired_at = $1 WHERE action = $2 AND mode = $3 \
                     AND object_class = $4 AND retired_at IS NULL RETURNING id, lineage",
                )
                .bind(&at)
                .bind(&new.action)
                .bind(&new.mode)
                .bind(&new.object_class)
                .fetch_optional(&mut *self.tx)
                .await
                .map_err(classify)?;
            } else if let Some(current) =
                active_in_slot(&mut self.tx, &new.action, &new.mode, &new.object_class).await?
            {
                return Ok(Inserted::Occupied(current));
            }
            // The predecessor's lineage when its evidence is carried; else
            // the new model's own id, taken from the sequence first so that
            // the row can name it.
            let carried = retired
                .filter(|_| new.carry_evidence)
                .map(|(_, lineage)| lineage);
            let parameters = serde_json::to_string(&new.parameters)
                .map_err(|e| StoreError::Corrupt(format!("parameters: {e}")))?;
            let row: ModelRow = sqlx::query_as(sqlx::AssertSqlSafe(format!(
                "WITH n AS (SELECT nextval(pg_get_serial_sequence('models', 'id')) AS id) \
                 INSERT INTO models (id, action, mode, object_class, name, parameters, uri, \
                 training_executions, training_successes, promoted_from, lineage, created_at) \
                 SELECT n.id, $1, $2, $3, $4, $5, $6, $7, $8, $9, COALESCE($10, n.id), $11 \
                 FROM n RETURNING {MODEL_COLUMNS}"
            )))
            .bind(&new.action)
            .bind(&new.mode)
            .bind(&new.object_class)
            .bind(&new.name)
            .bind(parameters)
            .bind(&new.uri)
            .bind(new.training_executions)
            .bind(new.training_successes)
            .bind(new.promoted_from)
            .bind(carried)
            .bind(&at)
            .fetch_one(&mut *self.tx)
            .await
            .map_err(classify)?;
            self.dirty = true;
            Ok(Inserted::Model {
                model: row.try_into()?,
                retired: retired.map(|(id, _)| id),
            })
        })
    }

    fn retire_model(&mut self, id: i64) -> BoxFuture<'_, Result<Option<ModelRecord>, StoreError>> {
        Box::pin(async move {
            let changed = sqlx::query(
                "UPDATE models SET retired_at = $1 WHERE id = $2 AND retired_at IS NULL",
            )
            .bind(now())
            .bind(id)
            .execute(&mut *self.tx)
            .await
            .map_err(classify)?;
            self.dirty |= changed.rows_affected() > 0;
            get_model(&mut self.tx, id).await
        })
    }

    fn insert_active_ontology<'a>(
        &'a mut self,
        new: &'a NewOntology,
    ) -> BoxFuture<'a, Result<OntologyRecord, StoreError>> {
        Box::pin(async move {
            sqlx::query("UPDATE ontologies SET active = FALSE WHERE active")
                .execute(&mut *self.tx)
                .await
                .map_err(classify)?;
            let warnings = serde_json::to_string(&new.warnings)
                .map_err(|e| StoreError::Corrupt(format!("warnings: {e}")))?;
            let row: OntologyRow = sqlx::query_as(sqlx::AssertSqlSafe(format!(
                "INSERT INTO ontologies (sha256, format, source, classes, subclass_edges, \
                 max_depth, multi_parent_classes, warnings, active, created_at) \
                 VALUES ($1, $2, $3, $4, $5, $6, $7, $8, TRUE, $9) RETURNING {ONTOLOGY_COLUMNS}"
            )))
            .bind(&new.sha256)
            .bind(&new.format)
            .bind(&new.source)
            .bind(new.classes)
            .bind(new.subclass_edges)
            .bind(new.max_depth)
            .bind(new.multi_parent_classes)
            .bind(warnings)
            .bind(now())
            .fetch_one(&mut *self.tx)
            .await
            .map_err(classify)?;
            self.dirty = true;
            row.try_into()
        })
    }

    fn activate_ontology(
        &mut self,
        id: i64,
    ) -> BoxFuture<'_, Result<Option<StoredOntology>, StoreError>> {
        Box::pin(async move {
            let exists: Option<i64> = sqlx::query_scalar("SELECT id FROM ontologies WHERE id = $1")
                .bind(id)
                .fetch_optional(&mut *self.tx)
                .await
                .map_err(classify)?;
            if exists.is_none() {
                return Ok(None);
            }
            // Off first: the partial unique index allows one active row.
            sqlx::query("UPDATE ontologies SET active = FALSE WHERE active")
                .execute(&mut *self.tx)
                .await
                .map_err(classify)?;
            sqlx::query("UPDATE ontologies SET active = TRUE WHERE id = $1")
                .bind(id)
                .execute(&mut *self.tx)
                .await
                .map_err(classify)?;
            self.dirty = true;
            active_ontology(&mut self.tx).await
        })
    }

    fn record_iri_map<'a>(
        &'a mut self,
        ontology_id: i64,
        entries: &'a [IriMapping],
    ) -> BoxFuture<'a, Result<(), StoreError>> {
        Box::pin(async move {
            remap::record_iri_map(&mut self.tx, ontology_id, entries).await?;
            self.dirty |= !entries.is_empty();
            Ok(())
        })
    }

    fn iri_map_of(
        &mut self,
        ontology_id: i64,
    ) -> BoxFuture<'_, Result<Vec<IriMapping>, StoreError>> {
        Box::pin(
            async move { remap::iri_mappings(&mut self.tx, ontology_id, None, i64::MAX).await },
        )
    }

    fn without_experience<'a>(
        &'a mut self,
        iris: &'a [String],
    ) -> BoxFuture<'a, Result<Vec<String>, StoreError>> {
        Box::pin(async move { remap::without_experience(&mut self.tx, iris).await })
    }

    fn remap_models(&mut self, ontology_id: i64) -> BoxFuture<'_, Result<Vec<i64>, StoreError>> {
        Box::pin(async move {
            let ids = remap::remap_models(&mut self.tx, ontology_id).await?;
            self.dirty |= !ids.is_empty();
            Ok(ids)
        })
    }

    fn remap_pairs(&mut self, ontology_id: i64) -> BoxFuture<'_, Result<PairsMoved, StoreError>> {
        Box::pin(async move { remap::remap_pairs(&mut self.tx, ontology_id).await })
    }

    fn pair_counts_page<'a>(
        &'a mut self,
        filter: &'a PairFilter,
    ) -> BoxFuture<'a, Result<Vec<PairCounts>, StoreError>> {
        Box::pin(async move { super::reads::pair_counts_page(&mut self.tx, filter).await })
    }

    fn states_page<'a>(
        &'a mut self,
        after: Option<&'a ObjectKey>,
        limit: i64,
    ) -> BoxFuture<'a, Result<Vec<(ObjectKey, SuitabilityState)>, StoreError>> {
        Box::pin(async move { remap::states_page(&mut self.tx, after, limit).await })
    }

    fn put_state<'a>(
        &'a mut self,
        key: &'a ObjectKey,
        state: &'a SuitabilityState,
    ) -> BoxFuture<'a, Result<(), StoreError>> {
        Box::pin(async move { remap::put_state(&mut self.tx, key, state).await })
    }

    fn delete_state<'a>(&'a mut self, key: &'a ObjectKey) -> BoxFuture<'a, Result<(), StoreError>> {
        Box::pin(async move { remap::delete_state(&mut self.tx, key).await })
    }

    fn put_action<'a>(
        &'a mut self,
        action: &'a str,
        hyper: &'a Hyperparameters,
        policy: Policy,
    ) -> BoxFuture<'a, Result<ActionRecord, StoreError>> {
        Box::pin(async move {
            let row: ActionRow = sqlx::query_as(
                "INSERT INTO actions (action, alpha0, beta0, tau, samples, posterior, policy, \
                 similarity_weight, updated_at) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9) \
                 ON CONFLICT (action) DO UPDATE SET alpha0 = excluded.alpha0, \
                 beta0 = excluded.beta0, tau = excluded.tau, samples = excluded.samples, \
                 posterior = excluded.posterior, policy = excluded.policy, \
                 similarity_weight = excluded.similarity_weight, updated_at = excluded.updated_at \
                 RETURNING action, alpha0, beta0, tau, samples, posterior, policy, \
                 similarity_weight, updated_at",
            )
            .bind(action)
            .bind(hyper.alpha0())
            .bind(hyper.beta0())
            .bind(hyper.tau())
            .bind(i64::from(hyper.samples()))
            .bind(hyper.posterior_form().as_str())
            .bind(policy.kind().as_str())
            .bind(policy.similarity_weight())
            .bind(now())
            .fetch_one(&mut *self.tx)
            .await
            .map_err(classify)?;
            self.dirty = true;
            row.try_into()
        })
    }

    fn commit(self: Box<Self>, publish: Publish) -> BoxFuture<'static, Result<u64, StoreError>> {
        Box::pin(async move {
            let Change {
                mut tx,
                version: mut v,
                dirty,
            } = *self;
            if dirty {
                v = sqlx::query_scalar(
                    "UPDATE catalog_version SET version = version + 1 WHERE id RETURNING version",
                )
                .fetch_one(&mut *tx)
                .await
                .map_err(classify)?;
            }
            // A broken connection during COMMIT leaves the change unknown.
            tx.commit().await.map_err(super::commit_failed)?;
            // No process-wide exclusion of selections here: every replica
            // learns of the change through the version, not through memory.
            publish(version(v));
            Ok(version(v))
        })
    }
}

impl CatalogStore for PgStore {
    fn shared(&self) -> bool {
        true
    }

    fn begin_change(&self) -> BoxFuture<'_, Result<Box<dyn CatalogTx>, StoreError>> {
        Box::pin(async move {
            let mut tx = self.begin().await?;
            let version: i64 =
                sqlx::query_scalar("SELECT version FROM catalog_version WHERE id FOR UPDATE")
                    .fetch_one(&mut *tx)
                    .await
                    .map_err(classify)?;
            Ok(Box::new(Change {
                tx,
                version,
                dirty: false,
            }) as Box<dyn CatalogTx>)
        })
    }

    fn catalog_source(&self) -> BoxFuture<'_, Result<CatalogSource, StoreError>> {
        Box::pin(async move {
            let mut tx = self.begin().await?;
            // One snapshot for every read of the transaction.
            sqlx::query("SET TRANSACTION ISOLATION LEVEL REPEATABLE READ, READ ONLY")
                .execute(&mut *tx)
                .await
                .map_err(classify)?;
            let v: i64 = sqlx::query_scalar("SELECT version FROM catalog_version WHERE id")
                .fetch_one(&mut *tx)
                .await
                .map_err(classify)?;
            let ontology = active_ontology(&mut tx).await?;
            let models = active_models(&mut tx).await?;
            let lineages = model_lineages(&mut tx).await?;
            let actions = list_actions(&mut tx).await?;
            tx.commit().await.map_err(classify)?;
            Ok(CatalogSource {
                ontology,
                models,
                lineages,
                actions,
                version: version(v),
            })
        })
    }

    fn catalog_version(&self) -> BoxFuture<'_, Result<u64, StoreError>> {
        Box::pin(async move {
            let v: i64 = sqlx::query_scalar("SELECT version FROM catalog_version WHERE id")
                .fetch_one(&self.pool)
                .await
                .map_err(classify)?;
            Ok(version(v))
        })
    }

    fn get_model(&self, id: i64) -> BoxFuture<'_, Result<Option<ModelRecord>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.pool.acquire().await.map_err(classify)?;
            get_model(&mut conn, id).await
        })
    }

    fn list_models<'a>(
        &'a self,
        filter: &'a ModelFilter<'a>,
    ) -> BoxFuture<'a, Result<Vec<ModelRecord>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.pool.acquire().await.map_err(classify)?;
            list_models(&mut conn, filter).await
        })
    }

    fn list_ontologies(&self) -> BoxFuture<'_, Result<Vec<OntologyRecord>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.pool.acquire().await.map_err(classify)?;
            list_ontologies(&mut conn).await
        })
    }

    fn iri_mappings<'a>(
        &'a self,
        ontology_id: i64,
        after: Option<&'a str>,
        limit: i64,
    ) -> BoxFuture<'a, Result<Vec<IriMapping>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.pool.acquire().await.map_err(classify)?;
            remap::iri_mappings(&mut conn, ontology_id, after, limit).await
        })
    }

    fn iri_mapping_counts(&self) -> BoxFuture<'_, Result<HashMap<i64, u64>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.pool.acquire().await.map_err(classify)?;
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
            let mut conn = self.pool.acquire().await.map_err(classify)?;
            counts(&mut conn, action, mode, model_class, true).await
        })
    }

    fn object_counts<'a>(
        &'a self,
        action: &'a str,
        mode: &'a str,
        object_class: &'a str,
    ) -> BoxFuture<'a, Result<HashMap<String, ByLineage>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.pool.acquire().await.map_err(classify)?;
            counts(&mut conn, action, mode, object_class, false).await
        })
    }
}
