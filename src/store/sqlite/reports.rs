//! Read-only queries behind the dashboards, the heuristics and the export.
//! Nothing here writes. Only [`crate::store::ReadStore`] calls them, so that
//! every engine answers the same reads.

use std::collections::HashMap;

use sqlx::{FromRow, Sqlite, SqliteConnection, Transaction};

use super::{StoreError, json_column};
use crate::store::rows::ExportDbRow;
use crate::store::{
    ByLineage, ExportFilter, ExportRow, PairCounts, PairFilter, PairKey, RobotActivity, RobotPage,
};
use crate::suitability::{Counts, SuitabilityState};

/// Starts a read transaction, so that several queries answer from one
/// snapshot of the database (WAL readers never block the writer).
pub(super) async fn begin_read(
    conn: &mut SqliteConnection,
) -> Result<Transaction<'_, Sqlite>, StoreError> {
    Ok(sqlx::Connection::begin(conn).await?)
}

/// Outcome counts of every (object class, model class) pair of (action, mode),
/// keyed by (object IRI, model IRI), per lineage.
#[tracing::instrument(skip(conn))]
pub(super) async fn pair_counts_for_group(
    conn: &mut SqliteConnection,
    action: &str,
    mode: &str,
) -> Result<HashMap<(String, String), ByLineage>, StoreError> {
    let rows: Vec<(String, String, i64, i64, i64)> = sqlx::query_as(
        "SELECT object_class, model_class, lineage, successes, failures FROM pair_counts \
         WHERE action = ? AND mode = ?",
    )
    .bind(action)
    .bind(mode)
    .fetch_all(&mut *conn)
    .await?;
    let mut out: HashMap<(String, String), ByLineage> = HashMap::new();
    for (o, m, l, s, f) in rows {
        // CHECK constraints keep both >= 0.
        let c = Counts::new(s.max(0) as u64, f.max(0) as u64);
        out.entry((o, m)).or_default().set(l, c);
    }
    Ok(out)
}

/// The stored P_t of every object of (action, mode), keyed by object IRI.
#[tracing::instrument(skip(conn))]
pub(super) async fn states_for_group(
    conn: &mut SqliteConnection,
    action: &str,
    mode: &str,
) -> Result<HashMap<String, SuitabilityState>, StoreError> {
    let rows: Vec<(String, i64, String)> = sqlx::query_as(
        "SELECT object_class, t, log_p FROM suitability_state WHERE action = ? AND mode = ?",
    )
    .bind(action)
    .bind(mode)
    .fetch_all(&mut *conn)
    .await?;
    rows.into_iter()
        .map(|(o, t, log_p)| {
            let state = SuitabilityState {
                t: t.max(0) as u64,
                log_p: json_column("suitability_state.log_p", &log_p)?,
            };
            Ok((o, state))
        })
        .collect()
}

#[derive(FromRow)]
struct RobotRow {
    robot_id: String,
    selections: i64,
    outcomes: i64,
    successes: i64,
    last_seen: Option<String>,
}

/// Every robot that made a selection or reported an outcome, by id.
/// Requests without a robot id are not attributed to anyone.
#[tracing::instrument(skip_all)]
pub(super) async fn robot_activity(
    conn: &mut SqliteConnection,
    page: &RobotPage,
) -> Result<Vec<RobotActivity>, StoreError> {
    // The cursor bounds both aggregates, so a later page does not count
    // the robots of the earlier ones again. SQLite compares text bytewise.
    let rows: Vec<RobotRow> = sqlx::query_as(
        "WITH s AS (SELECT robot_id, COUNT(*) AS n, MAX(created_at) AS last FROM selections \
                    WHERE robot_id IS NOT NULL AND (?1 IS NULL OR robot_id > ?1) \
                    GROUP BY robot_id), \
              o AS (SELECT robot_id, COUNT(*) AS n, SUM(success) AS ok, MAX(created_at) AS last \
                    FROM outcomes WHERE robot_id IS NOT NULL AND (?1 IS NULL OR robot_id > ?1) \
                    GROUP BY robot_id), \
              r AS (SELECT robot_id FROM s UNION SELECT robot_id FROM o) \
         SELECT r.robot_id AS robot_id, COALESCE(s.n, 0) AS selections, \
                COALESCE(o.n, 0) AS outcomes, COALESCE(o.ok, 0) AS successes, \
                NULLIF(MAX(COALESCE(s.last, ''), COALESCE(o.last, '')), '') AS last_seen \
         FROM r LEFT JOIN s ON s.robot_id = r.robot_id LEFT JOIN o ON o.robot_id = r.robot_id \
         ORDER BY r.robot_id LIMIT ?2",
    )
    .bind(page.after_robot_id.as_deref())
    .bind(page.limit)
    .fetch_all(&mut *conn)
    .await?;
    Ok(rows
        .into_iter()
        .map(|r| RobotActivity {
            failures: r.outcomes - r.successes,
            robot_id: r.robot_id,
            selections: r.selections,
            outcomes: r.outcomes,
            successes: r.successes,
            last_seen: r.last_seen,
        })
        .collect())
}

/// Stored selections per action, over every mode and decision. The
/// `selections_by_object` index leads with the action, so this reads the
/// index, not the table.
#[tracing::instrument(skip_all)]
pub(super) async fn selections_per_action(
    conn: &mut SqliteConnection,
) -> Result<Vec<(String, i64)>, StoreError> {
    Ok(
        sqlx::query_as("SELECT action, COUNT(*) FROM selections GROUP BY action ORDER BY action")
            .fetch_all(&mut *conn)
            .await?,
    )
}

/// The id of the newest outcome (0 when there is none).
#[tracing::instrument(skip_all)]
pub(super) async fn last_outcome_id(conn: &mut SqliteConnection) -> Result<i64, StoreError> {
    Ok(
        sqlx::query_scalar("SELECT COALESCE(MAX(id), 0) FROM outcomes")
            .fetch_one(&mut *conn)
            .await?,
    )
}

/// Up to `limit` outcomes with an id greater than `after_id`, by id.
#[tracing::instrument(skip(conn))]
pub(super) async fn export_page(
    conn: &mut SqliteConnection,
    filter: &ExportFilter,
    after_id: i64,
    limit: i64,
) -> Result<Vec<ExportRow>, StoreError> {
    let rows: Vec<ExportDbRow> = sqlx::query_as(
        "SELECT o.id AS outcome_id, o.created_at, o.robot_id, o.action, o.mode, o.object_class, \
                o.model_class, o.model_id, o.success, o.selection_id, s.decision, \
                s.t AS selection_t, s.policy, s.propensity, s.propensity_method, \
                s.response AS selection_response, o.details \
         FROM outcomes o LEFT JOIN selections s ON s.id = o.selection_id \
         WHERE (?1 IS NULL OR o.action = ?1) AND (?2 IS NULL OR o.mode = ?2) \
           AND o.id > ?3 AND o.id <= ?4 \
         ORDER BY o.id LIMIT ?5",
    )
    .bind(filter.action.as_deref())
    .bind(filter.mode.as_deref())
    .bind(after_id)
    .bind(filter.up_to_id)
    .bind(limit)
    .fetch_all(&mut *conn)
    .await?;
    rows.into_iter().map(ExportRow::try_from).collect()
}

#[derive(FromRow)]
struct PairDbRow {
    action: String,
    mode: String,
    object_class: String,
    model_class: String,
    lineage: i64,
    successes: i64,
    failures: i64,
}

/// One page of the pair counts, by key; the primary key serves the order
/// and the keyset condition.
#[tracing::instrument(skip_all)]
pub(super) async fn pair_counts_page(
    conn: &mut SqliteConnection,
    filter: &PairFilter,
) -> Result<Vec<PairCounts>, StoreError> {
    let after = filter.after.as_ref();
    let rows: Vec<PairDbRow> = sqlx::query_as(
        "SELECT action, mode, object_class, model_class, lineage, successes, failures \
         FROM pair_counts \
         WHERE (?1 IS NULL OR action = ?1) AND (?2 IS NULL OR mode = ?2) \
           AND (?3 IS NULL OR (action, mode, object_class, model_class, lineage) \
                              > (?3, ?4, ?5, ?6, ?7)) \
         ORDER BY action, mode, object_class, model_class, lineage LIMIT ?8",
    )
    .bind(filter.action.as_deref())
    .bind(filter.mode.as_deref())
    .bind(after.map(|k| k.action.as_str()))
    .bind(after.map(|k| k.mode.as_str()))
    .bind(after.map(|k| k.object_class.as_str()))
    .bind(after.map(|k| k.model_class.as_str()))
    .bind(after.map(|k| k.lineage))
    .bind(filter.limit)
    .fetch_all(&mut *conn)
    .await?;
    Ok(rows
        .into_iter()
        .map(|r| PairCounts {
            // CHECK constraints keep both >= 0.
            counts: Counts::new(r.successes.max(0) as u64, r.failures.max(0) as u64),
            key: PairKey {
                action: r.action,
                mode: r.mode,
                object_class: r.object_class,
                model_class: r.model_class,
                lineage: r.lineage,
            },
        })
        .collect())
}
