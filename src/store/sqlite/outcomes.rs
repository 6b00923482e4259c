//! The outcome history (append-only).

use sqlx::SqliteConnection;

use super::StoreError;
use crate::store::rows::{OutcomeDbRow, keyset_bound};
use crate::store::{OutcomeFilter, OutcomeRecord};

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
                "SELECT o.id, o.selection_id, o.action, o.mode, o.object_class, o.model_class, \
                 o.model_id, COALESCE(m.lineage, m.id, 0) AS lineage, o.success, o.robot_id, \
                 o.details, o.created_at FROM outcomes o LEFT JOIN models m ON m.id = o.model_id \
                 WHERE (?1 IS NULL OR o.action = ?1) AND (?2 IS NULL OR o.mode = ?2) \
                 AND (?3 IS NULL OR o.object_class = ?3) AND (?4 IS NULL OR o.model_class = ?4) \
                 AND (?5 IS NULL OR o.robot_id = ?5) AND (?6 IS NULL OR o.created_at >= ?6) ",
                $order
            )
        };
    }
    // Two statements rather than a CASE, so that each is a plain range
    // scan of the primary key in its direction.
    let after = keyset_bound(f.after_id, f.newest_first);
    let query = if f.newest_first {
        sql!("AND o.id < ?7 ORDER BY o.id DESC LIMIT ?8")
    } else {
        sql!("AND o.id > ?7 ORDER BY o.id LIMIT ?8")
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
