//! Pair outcome counts and the recursive suitability state P_t.

use std::collections::HashMap;

use sqlx::SqliteConnection;

use super::{StoreError, json_column, now};
use crate::store::{ByLineage, by_lineage};
use crate::suitability::{Counts, SuitabilityState};

pub(super) fn counts(successes: i64, failures: i64) -> Counts {
    // CHECK constraints keep both >= 0.
    Counts::new(successes.max(0) as u64, failures.max(0) as u64)
}

/// Outcome counts of every model class tried on `object_class`, by model
/// class and lineage.
#[tracing::instrument(skip(conn))]
pub async fn counts_for_object(
    conn: &mut SqliteConnection,
    action: &str,
    mode: &str,
    object_class: &str,
) -> Result<HashMap<String, ByLineage>, StoreError> {
    let rows: Vec<(String, i64, i64, i64)> = sqlx::query_as(
        "SELECT model_class, lineage, successes, failures FROM pair_counts \
         WHERE action = ? AND mode = ? AND object_class = ?",
    )
    .bind(action)
    .bind(mode)
    .bind(object_class)
    .fetch_all(&mut *conn)
    .await?;
    Ok(by_lineage(
        rows.into_iter().map(|(m, l, s, f)| (m, l, counts(s, f))),
    ))
}

/// Outcome counts of the models of `model_class` on every object they were
/// used for, by object class and lineage.
#[tracing::instrument(skip(conn))]
pub async fn counts_for_model_class(
    conn: &mut SqliteConnection,
    action: &str,
    mode: &str,
    model_class: &str,
) -> Result<HashMap<String, ByLineage>, StoreError> {
    let rows: Vec<(String, i64, i64, i64)> = sqlx::query_as(
        "SELECT object_class, lineage, successes, failures FROM pair_counts \
         WHERE action = ? AND mode = ? AND model_class = ?",
    )
    .bind(action)
    .bind(mode)
    .bind(model_class)
    .fetch_all(&mut *conn)
    .await?;
    Ok(by_lineage(
        rows.into_iter().map(|(o, l, s, f)| (o, l, counts(s, f))),
    ))
}

/// Object classes with outcomes or suitability state for (action, mode), by IRI.
#[tracing::instrument(skip(conn))]
pub(super) async fn objects_with_experience(
    conn: &mut SqliteConnection,
    action: &str,
    mode: &str,
) -> Result<Vec<String>, StoreError> {
    Ok(sqlx::query_scalar(
        "SELECT object_class FROM pair_counts WHERE action = ?1 AND mode = ?2 \
         UNION SELECT object_class FROM suitability_state WHERE action = ?1 AND mode = ?2 \
         ORDER BY 1",
    )
    .bind(action)
    .bind(mode)
    .fetch_all(&mut *conn)
    .await?)
}

/// The stored P_t of an object, or the empty state (t = 0) when there is none.
#[tracing::instrument(skip(conn))]
pub async fn get_state(
    conn: &mut SqliteConnection,
    action: &str,
    mode: &str,
    object_class: &str,
) -> Result<SuitabilityState, StoreError> {
    let row: Option<(i64, String)> = sqlx::query_as(
        "SELECT t, log_p FROM suitability_state WHERE action = ? AND mode = ? AND object_class = ?",
    )
    .bind(action)
    .bind(mode)
    .bind(object_class)
    .fetch_optional(&mut *conn)
    .await?;
    match row {
        None => Ok(SuitabilityState::default()),
        Some((t, log_p)) => Ok(SuitabilityState {
            t: t.max(0) as u64,
            log_p: json_column("suitability_state.log_p", &log_p)?,
        }),
    }
}

/// Stores an object's P_t.
#[tracing::instrument(skip(conn, state))]
pub async fn put_state(
    conn: &mut SqliteConnection,
    action: &str,
    mode: &str,
    object_class: &str,
    state: &SuitabilityState,
) -> Result<(), StoreError> {
    let log_p = serde_json::to_string(&state.log_p)
        .map_err(|e| StoreError::Corrupt(format!("log_p: {e}")))?;
    sqlx::query(
        "INSERT INTO suitability_state (action, mode, object_class, t, log_p, updated_at) \
         VALUES (?, ?, ?, ?, ?, ?) \
         ON CONFLICT (action, mode, object_class) DO UPDATE SET t = excluded.t, \
         log_p = excluded.log_p, updated_at = excluded.updated_at",
    )
    .bind(action)
    .bind(mode)
    .bind(object_class)
    .bind(i64::try_from(state.t).unwrap_or(i64::MAX))
    .bind(log_p)
    .bind(now())
    .execute(&mut *conn)
    .await?;
    Ok(())
}
