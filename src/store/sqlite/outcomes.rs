//! The outcome history (append-only).

use sqlx::SqliteConnection;

use super::{StoreError, now};
use crate::store::rows::{OutcomeDbRow, keyset_bound};
use crate::store::{OutcomeFilter, OutcomeRecord};

/// What to store for one reported outcome.
#[derive(Debug, Clone)]
pub struct NewOutcome<'a> {
    pub selection_id: Option<i64>,
    pub action: &'a str,
    pub mode: &'a str,
    pub object_class: &'a str,
    pub model_class: &'a str,
    pub model_id: Option<i64>,
    pub success: bool,
    pub robot_id: Option<&'a str>,
    pub details: &'a serde_json::Value,
}

/// Appends an outcome. Pair counts are a separate call
/// ([`super::increment_pair`]) in the same transaction.
#[tracing::instrument(skip_all, fields(selection_id = new.selection_id, success = new.success))]
pub async fn insert_outcome(
    conn: &mut SqliteConnection,
    new: &NewOutcome<'_>,
) -> Result<OutcomeRecord, StoreError> {
    let details = serde_json::to_string(new.details)
        .map_err(|e| StoreError::Corrupt(format!("details: {e}")))?;
    let row: OutcomeDbRow = sqlx::query_as(
        "INSERT INTO outcomes (selection_id, action, mode, object_class, model_class, model_id, \
         success, robot_id, details, created_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?) \
         RETURNING id, selection_id, action, mode, object_class, model_class, model_id, \
         success, robot_id, details, created_at",
    )
    .bind(new.selection_id)
    .bind(new.action)
    .bind(new.mode)
    .bind(new.object_class)
    .bind(new.model_class)
    .bind(new.model_id)
    .bind(i64::from(new.success))
    .bind(new.robot_id)
    .bind(details)
    .bind(now())
    .fetch_one(&mut *conn)
    .await?;
    row.try_into()
}

/// The id of the outcome reported for a selection, if there is one.
#[tracing::instrument(skip(conn))]
pub async fn outcome_for_selection(
    conn: &mut SqliteConnection,
    selection_id: i64,
) -> Result<Option<i64>, StoreError> {
    Ok(
        sqlx::query_scalar("SELECT id FROM outcomes WHERE selection_id = ?")
            .bind(selection_id)
            .fetch_optional(&mut *conn)
            .await?,
    )
}

/// Outcomes matching the filter, by id.
#[tracing::instrument(skip(conn))]
pub(super) async fn list_outcomes(
    conn: &mut SqliteConnection,
    f: &OutcomeFilter,
) -> Result<Vec<OutcomeRecord>, StoreError> {
    macro_rules! sql {
        ($order:literal) => {
            concat!(
                "SELECT id, selection_id, action, mode, object_class, model_class, model_id, \
                 success, robot_id, details, created_at FROM outcomes \
                 WHERE (?1 IS NULL OR action = ?1) AND (?2 IS NULL OR mode = ?2) \
                 AND (?3 IS NULL OR object_class = ?3) AND (?4 IS NULL OR model_class = ?4) \
                 AND (?5 IS NULL OR robot_id = ?5) AND (?6 IS NULL OR created_at >= ?6) ",
                $order
            )
        };
    }
    // Two statements rather than a CASE, so that each is a plain range
    // scan of the primary key in its direction.
    let after = keyset_bound(f.after_id, f.newest_first);
    let query = if f.newest_first {
        sql!("AND id < ?7 ORDER BY id DESC LIMIT ?8")
    } else {
        sql!("AND id > ?7 ORDER BY id LIMIT ?8")
    };
    let rows: Vec<OutcomeDbRow> = sqlx::query_as(query)
        .bind(f.action.as_deref())
        .bind(f.mode.as_deref())
        .bind(f.object_class.as_deref())
        .bind(f.model_class.as_deref())
        .bind(f.robot_id.as_deref())
        .bind(f.since.as_deref())
        .bind(after)
        .bind(f.limit)
        .fetch_all(&mut *conn)
        .await?;
    rows.into_iter().map(OutcomeRecord::try_from).collect()
}
