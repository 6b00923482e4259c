//! Carrying experience across a change of class IRIs (an upload's IRI
//! mapping): the mapping is stored first, and the rewrites join on it.

use std::collections::HashMap;

use sqlx::SqliteConnection;

use super::{StoreError, json_column};
use crate::store::ObjectKey;
use crate::store::catalog::{IriMapping, MappingOrigin, PairsMoved};
use crate::suitability::SuitabilityState;

/// Rows per INSERT: four bound values each, well under SQLite's limit of
/// 32,766 variables per statement.
const MAPPING_BATCH: usize = 500;

pub(super) async fn record_iri_map(
    conn: &mut SqliteConnection,
    ontology_id: i64,
    entries: &[IriMapping],
) -> Result<(), StoreError> {
    for chunk in entries.chunks(MAPPING_BATCH) {
        let mut q = sqlx::QueryBuilder::<sqlx::Sqlite>::new(
            "INSERT INTO iri_mappings (ontology_id, old_iri, new_iri, origin) ",
        );
        q.push_values(chunk, |mut row, m| {
            row.push_bind(ontology_id)
                .push_bind(&m.old_iri)
                .push_bind(&m.new_iri)
                .push_bind(m.origin.as_str());
        });
        q.build().execute(&mut *conn).await?;
    }
    Ok(())
}

pub(super) async fn remap_models(
    conn: &mut SqliteConnection,
    ontology_id: i64,
) -> Result<Vec<i64>, StoreError> {
    let mut ids: Vec<i64> = sqlx::query_scalar(
        "UPDATE models SET object_class = m.new_iri FROM iri_mappings m \
         WHERE m.ontology_id = ? AND m.old_iri = models.object_class \
         AND models.retired_at IS NULL RETURNING models.id",
    )
    .bind(ontology_id)
    .fetch_all(&mut *conn)
    .await?;
    ids.sort_unstable();
    Ok(ids)
}

/// The pair-count rows a mapping moves, with their keys mapped.
const MOVED: &str = "moved AS (\
    SELECT p.action AS action, p.mode AS mode, \
           COALESCE(mo.new_iri, p.object_class) AS object_class, \
           COALESCE(mm.new_iri, p.model_class) AS model_class, \
           p.lineage AS lineage, p.successes AS successes, p.failures AS failures \
    FROM pair_counts p \
    LEFT JOIN iri_mappings mo ON mo.ontology_id = ?1 AND mo.old_iri = p.object_class \
    LEFT JOIN iri_mappings mm ON mm.ontology_id = ?1 AND mm.old_iri = p.model_class \
    WHERE mo.old_iri IS NOT NULL OR mm.old_iri IS NOT NULL)";

pub(super) async fn remap_pairs(
    conn: &mut SqliteConnection,
    ontology_id: i64,
) -> Result<PairsMoved, StoreError> {
    // Counted before the move: afterwards the old rows are gone and the
    // new ones cannot tell a merge from a plain move.
    let (rows, outcomes): (i64, i64) = sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "WITH {MOVED} SELECT COUNT(*), COALESCE(SUM(successes + failures), 0) FROM moved"
    )))
    .bind(ontology_id)
    .fetch_one(&mut *conn)
    .await?;
    if rows == 0 {
        return Ok(PairsMoved::default());
    }
    // A mapped key never holds an old IRI (the service refuses a source
    // that the new version keeps, and every target is a class of it), so
    // the rows already at a mapped key are not among the moved ones.
    let merged: i64 = sqlx::query_scalar(sqlx::AssertSqlSafe(format!(
        "WITH {MOVED} SELECT COUNT(*) FROM (\
           SELECT action, mode, object_class, model_class, lineage, COUNT(*) AS n \
           FROM moved GROUP BY action, mode, object_class, model_class, lineage) g \
         WHERE g.n > 1 OR EXISTS (SELECT 1 FROM pair_counts e WHERE e.action = g.action \
           AND e.mode = g.mode AND e.object_class = g.object_class \
           AND e.model_class = g.model_class AND e.lineage = g.lineage)"
    )))
    .bind(ontology_id)
    .fetch_one(&mut *conn)
    .await?;
    // `WHERE true` keeps SQLite from reading ON CONFLICT as a join clause.
    sqlx::query(sqlx::AssertSqlSafe(format!(
        "WITH {MOVED} INSERT INTO pair_counts \
           (action, mode, object_class, model_class, lineage, successes, failures) \
         SELECT action, mode, object_class, model_class, lineage, s, f FROM (\
           SELECT action, mode, object_class, model_class, lineage, SUM(successes) AS s, \
                  SUM(failures) AS f FROM moved \
           GROUP BY action, mode, object_class, model_class, lineage) WHERE true \
         ON CONFLICT (action, mode, object_class, model_class, lineage) DO UPDATE SET \
           successes = successes + excluded.successes, failures = failures + excluded.failures"
    )))
    .bind(ontology_id)
    .execute(&mut *conn)
    .await?;
    sqlx::query(
        "DELETE FROM pair_counts \
         WHERE object_class IN (SELECT old_iri FROM iri_mappings WHERE ontology_id = ?1) \
            OR model_class IN (SELECT old_iri FROM iri_mappings WHERE ontology_id = ?1)",
    )
    .bind(ontology_id)
    .execute(&mut *conn)
    .await?;
    Ok(PairsMoved {
        rows: rows.max(0) as u64,
        outcomes: outcomes.max(0) as u64,
        merged: merged.max(0) as u64,
    })
}

pub(super) async fn states_page(
    conn: &mut SqliteConnection,
    after: Option<&ObjectKey>,
    limit: i64,
) -> Result<Vec<(ObjectKey, SuitabilityState)>, StoreError> {
    // SQLite compares TEXT bytewise (BINARY), so the row-value keyset and
    // the ORDER BY agree.
    let rows: Vec<(String, String, String, i64, String)> = sqlx::query_as(
        "SELECT action, mode, object_class, t, log_p FROM suitability_state \
         WHERE ?1 IS NULL OR (action, mode, object_class) > (?1, ?2, ?3) \
         ORDER BY action, mode, object_class LIMIT ?4",
    )
    .bind(after.map(|k| k.action.as_str()))
    .bind(after.map(|k| k.mode.as_str()))
    .bind(after.map(|k| k.object_class.as_str()))
    .bind(limit)
    .fetch_all(&mut *conn)
    .await?;
    rows.into_iter()
        .map(|(action, mode, object_class, t, log_p)| {
            Ok((
                ObjectKey {
                    action,
                    mode,
                    object_class,
                },
                SuitabilityState {
                    t: t.max(0) as u64,
                    log_p: json_column("suitability_state.log_p", &log_p)?,
                },
            ))
        })
        .collect()
}

pub(super) async fn delete_state(
    conn: &mut SqliteConnection,
    key: &ObjectKey,
) -> Result<(), StoreError> {
    sqlx::query("DELETE FROM suitability_state WHERE action = ? AND mode = ? AND object_class = ?")
        .bind(&key.action)
        .bind(&key.mode)
        .bind(&key.object_class)
        .execute(&mut *conn)
        .await?;
    Ok(())
}

pub(super) async fn iri_mappings(
    conn: &mut SqliteConnection,
    ontology_id: i64,
    after: Option<&str>,
    limit: i64,
) -> Result<Vec<IriMapping>, StoreError> {
    let rows: Vec<(String, String, String)> = sqlx::query_as(
        "SELECT old_iri, new_iri, origin FROM iri_mappings \
         WHERE ontology_id = ?1 AND (?2 IS NULL OR old_iri > ?2) ORDER BY old_iri LIMIT ?3",
    )
    .bind(ontology_id)
    .bind(after)
    .bind(limit)
    .fetch_all(&mut *conn)
    .await?;
    rows.into_iter()
        .map(|(old_iri, new_iri, origin)| {
            Ok(IriMapping {
                old_iri,
                new_iri,
                origin: MappingOrigin::from_slug(&origin)?,
            })
        })
        .collect()
}

pub(super) async fn iri_mapping_counts(
    conn: &mut SqliteConnection,
) -> Result<HashMap<i64, u64>, StoreError> {
    let rows: Vec<(i64, i64)> =
        sqlx::query_as("SELECT ontology_id, COUNT(*) FROM iri_mappings GROUP BY ontology_id")
            .fetch_all(&mut *conn)
            .await?;
    Ok(rows
        .into_iter()
        .map(|(id, n)| (id, n.max(0) as u64))
        .collect())
}

pub(super) async fn without_experience(
    conn: &mut SqliteConnection,
    iris: &[String],
) -> Result<Vec<String>, StoreError> {
    let mut missing = Vec::new();
    for chunk in iris.chunks(MAPPING_BATCH) {
        let mut q = sqlx::QueryBuilder::<sqlx::Sqlite>::new("WITH c(n, iri) AS (");
        let mut first = true;
        for (n, iri) in chunk.iter().enumerate() {
            q.push(if first { "VALUES (" } else { ", (" });
            first = false;
            q.push_bind(n as i64).push(", ").push_bind(iri).push(")");
        }
        q.push(
            ") SELECT iri FROM c \
             WHERE NOT EXISTS (SELECT 1 FROM models m \
                 WHERE m.object_class = c.iri AND m.retired_at IS NULL) \
               AND NOT EXISTS (SELECT 1 FROM pair_counts p \
                 WHERE p.object_class = c.iri OR p.model_class = c.iri) \
               AND NOT EXISTS (SELECT 1 FROM suitability_state s WHERE s.object_class = c.iri) \
             ORDER BY n",
        );
        let found: Vec<String> = q.build_query_scalar().fetch_all(&mut *conn).await?;
        missing.extend(found);
    }
    Ok(missing)
}
