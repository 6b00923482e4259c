//! Execution models: registered, listed, retired (never deleted).

use sqlx::SqliteConnection;

use super::{StoreError, now};
use crate::store::catalog::{ModelFilter, ModelRecord, NewModel};
use crate::store::rows::{ModelRow, keyset_bound};

/// Inserts a model. A second active model for the same (action, mode,
/// object class) is a [`StoreError::Conflict`] unless `replace` is set, in
/// which case the current one is retired first (and, with
/// `carry_evidence`, its lineage continued).
#[tracing::instrument(skip_all, fields(action = %new.action, mode = %new.mode, object_class = %new.object_class))]
pub async fn insert_model(
    conn: &mut SqliteConnection,
    new: &NewModel,
    replace: bool,
) -> Result<(ModelRecord, Option<i64>), StoreError> {
    let at = now();
    let mut retired: Option<(i64, Option<i64>)> = None;
    if replace {
        retired = sqlx::query_as(
            "UPDATE models SET retired_at = ? WHERE action = ? AND mode = ? AND object_class = ? \
             AND retired_at IS NULL RETURNING id, lineage",
        )
        .bind(&at)
        .bind(&new.action)
        .bind(&new.mode)
        .bind(&new.object_class)
        .fetch_optional(&mut *conn)
        .await?;
    }
    // The predecessor's lineage when its evidence is carried, else NULL,
    // which the statement turns into the new model's own id.
    let carried = retired
        .filter(|_| new.carry_evidence)
        .map(|(id, lineage)| lineage.unwrap_or(id));
    let parameters = serde_json::to_string(&new.parameters)
        .map_err(|e| StoreError::Corrupt(format!("parameters: {e}")))?;
    // The id is taken here rather than by the INSERT so that the row can
    // name it as its own lineage; a catalog change is the only writer of
    // models, one at a time, so MAX(id) + 1 is free.
    let row: ModelRow = sqlx::query_as(
        "INSERT INTO models (id, action, mode, object_class, name, parameters, uri, \
         training_executions, training_successes, promoted_from, lineage, created_at) \
         SELECT n.id, ?, ?, ?, ?, ?, ?, ?, ?, ?, COALESCE(?, n.id), ? \
         FROM (SELECT COALESCE(MAX(id), 0) + 1 AS id FROM models) n \
         RETURNING id, action, mode, object_class, name, parameters, uri, training_executions, \
         training_successes, promoted_from, lineage, created_at, retired_at",
    )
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
    .fetch_one(&mut *conn)
    .await?;
    Ok((row.try_into()?, retired.map(|(id, _)| id)))
}

/// Retires a model; returns it, or `None` if there is no such model, and
/// whether this call retired it. Retiring a retired model keeps its first
/// retirement time.
#[tracing::instrument(skip(conn))]
pub async fn retire_model(
    conn: &mut SqliteConnection,
    id: i64,
) -> Result<(Option<ModelRecord>, bool), StoreError> {
    let changed =
        sqlx::query("UPDATE models SET retired_at = ? WHERE id = ? AND retired_at IS NULL")
            .bind(now())
            .bind(id)
            .execute(&mut *conn)
            .await?;
    Ok((get_model(conn, id).await?, changed.rows_affected() > 0))
}

#[tracing::instrument(skip(conn))]
pub async fn get_model(
    conn: &mut SqliteConnection,
    id: i64,
) -> Result<Option<ModelRecord>, StoreError> {
    sqlx::query_as::<_, ModelRow>(
        "SELECT id, action, mode, object_class, name, parameters, uri, training_executions, \
         training_successes, promoted_from, lineage, created_at, retired_at FROM models WHERE id = ?",
    )
    .bind(id)
    .fetch_optional(&mut *conn)
    .await?
    .map(ModelRecord::try_from)
    .transpose()
}

/// Every model ever registered with its lineage, for the in-memory catalog.
#[tracing::instrument(skip_all)]
pub async fn model_lineages(
    conn: &mut SqliteConnection,
) -> Result<Vec<crate::store::ModelLineage>, StoreError> {
    let rows: Vec<(i64, String, String, Option<i64>)> =
        sqlx::query_as("SELECT id, action, mode, lineage FROM models ORDER BY id")
            .fetch_all(&mut *conn)
            .await?;
    Ok(rows
        .into_iter()
        .map(|(id, action, mode, lineage)| crate::store::ModelLineage {
            id,
            action,
            mode,
            lineage: lineage.unwrap_or(id),
        })
        .collect())
}

/// Every active model, for the in-memory catalog.
#[tracing::instrument(skip_all)]
pub async fn active_models(conn: &mut SqliteConnection) -> Result<Vec<ModelRecord>, StoreError> {
    let rows: Vec<ModelRow> = sqlx::query_as(
        "SELECT id, action, mode, object_class, name, parameters, uri, training_executions, \
         training_successes, promoted_from, lineage, created_at, retired_at FROM models \
         WHERE retired_at IS NULL ORDER BY id",
    )
    .fetch_all(&mut *conn)
    .await?;
    rows.into_iter().map(ModelRecord::try_from).collect()
}

/// Models matching the filter, by id.
#[tracing::instrument(skip(conn))]
pub async fn list_models(
    conn: &mut SqliteConnection,
    f: &ModelFilter<'_>,
) -> Result<Vec<ModelRecord>, StoreError> {
    macro_rules! list_sql {
        ($tail:literal) => {
            concat!(
                "SELECT id, action, mode, object_class, name, parameters, uri, training_executions, \
                 training_successes, promoted_from, lineage, created_at, retired_at FROM models \
                 WHERE (?1 IS NULL OR action = ?1) AND (?2 IS NULL OR mode = ?2) \
                 AND (?3 IS NULL OR object_class = ?3) AND (?4 OR retired_at IS NULL) ",
                $tail
            )
        };
    }
    let after = keyset_bound(f.after_id, f.newest_first);
    let sql = if f.newest_first {
        list_sql!("AND id < ?5 ORDER BY id DESC LIMIT ?6")
    } else {
        list_sql!("AND id > ?5 ORDER BY id LIMIT ?6")
    };
    let rows: Vec<ModelRow> = sqlx::query_as(sql)
        .bind(f.action)
        .bind(f.mode)
        .bind(f.object_class)
        .bind(f.include_retired)
        .bind(after)
        .bind(f.limit)
        .fetch_all(&mut *conn)
        .await?;
    rows.into_iter().map(ModelRecord::try_from).collect()
}
