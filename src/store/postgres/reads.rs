//! [`ReadStore`] on PostgreSQL: the SQLite queries translated.
//!
//! Text is compared and ordered with `COLLATE "C"` (byte order, as SQLite
//! does) so that lists, buckets and `since` give the same answer whatever
//! the database's default collation: a locale collation would order
//! `Robot-b` before `robot-a` and could reorder punctuation in timestamps.
//! Booleans are `BOOLEAN` here, so sums count `CASE WHEN success`.

use std::collections::HashMap;

use futures_util::future::BoxFuture;
use sqlx::FromRow;

use super::{PgStore, classify};
use crate::store::rows::{ExportDbRow, OutcomeDbRow, SelectionDbRow, json_column, keyset_bound};
use crate::store::{
    BucketCounts, ByLineage, ExportFilter, ExportRow, GroupKey, GroupSnapshot, HistogramQuery,
    ObjectKey, OutcomeFilter, OutcomeRecord, PairCounts, PairFilter, PairKey, ReadStore,
    RobotActivity, RobotPage, SelectionFilter, SelectionRecord, StoreError, by_lineage,
};
use crate::suitability::{Counts, SuitabilityState};

fn counts(successes: i64, failures: i64) -> Counts {
    // CHECK constraints keep both >= 0.
    Counts::new(successes.max(0) as u64, failures.max(0) as u64)
}

/// The selection columns with the outcome id, followed by `$tail`.
macro_rules! select_sql {
    ($tail:literal $(,)?) => {
        concat!(
            "SELECT s.id, s.action, s.mode, s.object_class, s.robot_id, s.decision, s.model_id, \
             s.model_class, s.t, s.policy, s.propensity, s.propensity_method, s.response, \
             s.created_at, o.id AS outcome_id \
             FROM selections s LEFT JOIN outcomes o ON o.selection_id = s.id ",
            $tail
        )
    };
}

#[derive(FromRow)]
struct RobotRow {
    robot_id: String,
    selections: i64,
    outcomes: i64,
    successes: i64,
    last_seen: Option<String>,
}

impl ReadStore for PgStore {
    fn list_selections(
        &self,
        f: SelectionFilter,
    ) -> BoxFuture<'_, Result<Vec<SelectionRecord>, StoreError>> {
        Box::pin(async move {
            const ASC: &str = select_sql!(
                "WHERE ($1::text IS NULL OR s.action = $1) AND ($2::text IS NULL OR s.mode = $2) \
                 AND ($3::text IS NULL OR s.object_class = $3) \
                 AND ($4::text IS NULL OR s.robot_id = $4) \
                 AND ($5::boolean IS NULL OR $5 = (s.model_id IS NOT NULL AND o.id IS NULL)) \
                 AND s.id > $6 ORDER BY s.id LIMIT $7",
            );
            const DESC: &str = select_sql!(
                "WHERE ($1::text IS NULL OR s.action = $1) AND ($2::text IS NULL OR s.mode = $2) \
                 AND ($3::text IS NULL OR s.object_class = $3) \
                 AND ($4::text IS NULL OR s.robot_id = $4) \
                 AND ($5::boolean IS NULL OR $5 = (s.model_id IS NOT NULL AND o.id IS NULL)) \
                 AND s.id < $6 ORDER BY s.id DESC LIMIT $7",
            );
            let after = keyset_bound(f.after_id, f.newest_first);
            let sql = if f.newest_first { DESC } else { ASC };
            let rows = sqlx::query_as::<_, SelectionDbRow>(sql)
                .bind(f.action)
                .bind(f.mode)
                .bind(f.object_class)
                .bind(f.robot_id)
                .bind(f.pending)
                .bind(after)
                .bind(f.limit)
                .fetch_all(&self.pool)
                .await
                .map_err(classify)?;
            rows.into_iter().map(SelectionRecord::try_from).collect()
        })
    }

    fn get_selection(&self, id: i64) -> BoxFuture<'_, Result<Option<SelectionRecord>, StoreError>> {
        Box::pin(async move {
            const SQL: &str = select_sql!("WHERE s.id = $1");
            sqlx::query_as::<_, SelectionDbRow>(SQL)
                .bind(id)
                .fetch_optional(&self.pool)
                .await
                .map_err(classify)?
                .map(SelectionRecord::try_from)
                .transpose()
        })
    }

    fn list_outcomes(
        &self,
        f: OutcomeFilter,
    ) -> BoxFuture<'_, Result<Vec<OutcomeRecord>, StoreError>> {
        Box::pin(async move {
            macro_rules! sql {
                ($order:literal) => {
                    concat!(
                        "SELECT o.id, o.selection_id, o.action, o.mode, o.object_class, \
                         o.model_class, o.model_id, COALESCE(m.lineage, m.id, 0) AS lineage, \
                         o.success, o.robot_id, o.details, o.created_at FROM outcomes o \
                         LEFT JOIN models m ON m.id = o.model_id \
                         WHERE ($1::text IS NULL OR o.action = $1) \
                         AND ($2::text IS NULL OR o.mode = $2) \
                         AND ($3::text IS NULL OR o.object_class = $3) \
                         AND ($4::text IS NULL OR o.model_class = $4) \
                         AND ($5::text IS NULL OR o.robot_id = $5) \
                         AND ($6::text IS NULL OR o.created_at COLLATE \"C\" >= $6) ",
                        $order
                    )
                };
            }
            let after = keyset_bound(f.after_id, f.newest_first);
            let query = if f.newest_first {
                sql!("AND o.id < $7 ORDER BY o.id DESC LIMIT $8")
            } else {
                sql!("AND o.id > $7 ORDER BY o.id LIMIT $8")
            };
            let rows: Vec<OutcomeDbRow> = sqlx::query_as(query)
                .bind(f.action)
                .bind(f.mode)
                .bind(f.object_class)
                .bind(f.model_class)
                .bind(f.robot_id)
                .bind(f.since)
                .bind(after)
                .bind(f.limit)
                .fetch_all(&self.pool)
                .await
                .map_err(classify)?;
            rows.into_iter().map(OutcomeRecord::try_from).collect()
        })
    }

    fn outcome_histogram(
        &self,
        q: HistogramQuery,
    ) -> BoxFuture<'_, Result<Vec<BucketCounts>, StoreError>> {
        Box::pin(async move {
            // substr counts characters from 1 as SQLite's does; the stored
            // timestamps are ASCII, so both cut the same prefix.
            let rows: Vec<(String, i64, i64)> = sqlx::query_as(
                "SELECT b, s, f FROM ( \
                   SELECT substr(created_at, 1, $1::integer) COLLATE \"C\" AS b, \
                          SUM(CASE WHEN success THEN 1 ELSE 0 END)::bigint AS s, \
                          SUM(CASE WHEN success THEN 0 ELSE 1 END)::bigint AS f \
                   FROM outcomes \
                   WHERE ($2::text IS NULL OR action = $2) AND ($3::text IS NULL OR mode = $3) \
                   GROUP BY b ORDER BY b DESC LIMIT $4 \
                 ) AS latest ORDER BY b",
            )
            .bind(q.bucket.prefix_len())
            .bind(q.action)
            .bind(q.mode)
            .bind(q.max_buckets)
            .fetch_all(&self.pool)
            .await
            .map_err(classify)?;
            Ok(rows
                .into_iter()
                .map(|(bucket, successes, failures)| BucketCounts {
                    bucket,
                    successes,
                    failures,
                })
                .collect())
        })
    }

    fn selections_per_action(&self) -> BoxFuture<'_, Result<Vec<(String, i64)>, StoreError>> {
        Box::pin(async move {
            // Byte order, as SQLite sorts.
            sqlx::query_as(
                "SELECT action, COUNT(*)::bigint FROM selections GROUP BY action \
                 ORDER BY action COLLATE \"C\"",
            )
            .fetch_all(&self.pool)
            .await
            .map_err(classify)
        })
    }

    fn robot_activity(
        &self,
        page: RobotPage,
    ) -> BoxFuture<'_, Result<Vec<RobotActivity>, StoreError>> {
        Box::pin(async move {
            // Byte order for the cursor too, as SQLite compares.
            let rows: Vec<RobotRow> = sqlx::query_as(
                "WITH s AS (SELECT robot_id, COUNT(*) AS n, MAX(created_at COLLATE \"C\") AS last \
                            FROM selections WHERE robot_id IS NOT NULL \
                              AND ($1::text IS NULL OR robot_id COLLATE \"C\" > $1) \
                            GROUP BY robot_id), \
                      o AS (SELECT robot_id, COUNT(*) AS n, \
                                   SUM(CASE WHEN success THEN 1 ELSE 0 END) AS ok, \
                                   MAX(created_at COLLATE \"C\") AS last \
                            FROM outcomes WHERE robot_id IS NOT NULL \
                              AND ($1::text IS NULL OR robot_id COLLATE \"C\" > $1) \
                            GROUP BY robot_id), \
                      r AS (SELECT robot_id FROM s UNION SELECT robot_id FROM o) \
                 SELECT r.robot_id AS robot_id, COALESCE(s.n, 0)::bigint AS selections, \
                        COALESCE(o.n, 0)::bigint AS outcomes, \
                        COALESCE(o.ok, 0)::bigint AS successes, \
                        NULLIF(GREATEST(COALESCE(s.last, ''), COALESCE(o.last, '')), '') \
                          AS last_seen \
                 FROM r LEFT JOIN s ON s.robot_id = r.robot_id \
                 LEFT JOIN o ON o.robot_id = r.robot_id \
                 ORDER BY r.robot_id COLLATE \"C\" LIMIT $2",
            )
            .bind(page.after_robot_id.as_deref())
            .bind(page.limit)
            .fetch_all(&self.pool)
            .await
            .map_err(classify)?;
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
        })
    }

    fn group_snapshots(
        &self,
        groups: Vec<GroupKey>,
    ) -> BoxFuture<'_, Result<Vec<GroupSnapshot>, StoreError>> {
        Box::pin(async move {
            let mut tx = self.pool.begin().await.map_err(classify)?;
            // READ COMMITTED takes a snapshot per statement; one snapshot
            // for the whole read needs REPEATABLE READ (read-only, so it
            // never fails with a serialization error).
            sqlx::query("SET TRANSACTION ISOLATION LEVEL REPEATABLE READ, READ ONLY")
                .execute(&mut *tx)
                .await
                .map_err(classify)?;
            let mut out = Vec::with_capacity(groups.len());
            for g in &groups {
                let rows: Vec<(String, String, i64, i64, i64)> = sqlx::query_as(
                    "SELECT object_class, model_class, lineage, successes, failures \
                     FROM pair_counts WHERE action = $1 AND mode = $2",
                )
                .bind(&g.action)
                .bind(&g.mode)
                .fetch_all(&mut *tx)
                .await
                .map_err(classify)?;
                let mut pair_counts: HashMap<(String, String), ByLineage> = HashMap::new();
                for (o, m, l, s, f) in rows {
                    pair_counts.entry((o, m)).or_default().set(l, counts(s, f));
                }
                let rows: Vec<(String, i64, String)> = sqlx::query_as(
                    "SELECT object_class, t, log_p FROM suitability_state \
                     WHERE action = $1 AND mode = $2",
                )
                .bind(&g.action)
                .bind(&g.mode)
                .fetch_all(&mut *tx)
                .await
                .map_err(classify)?;
                let states = rows
                    .into_iter()
                    .map(|(o, t, log_p)| {
                        let state = SuitabilityState {
                            t: t.max(0) as u64,
                            log_p: json_column("suitability_state.log_p", &log_p)?,
                        };
                        Ok((o, state))
                    })
                    .collect::<Result<HashMap<_, _>, StoreError>>()?;
                out.push(GroupSnapshot {
                    counts: pair_counts,
                    states,
                });
            }
            tx.commit().await.map_err(classify)?;
            Ok(out)
        })
    }

    fn counts_for_object(
        &self,
        key: ObjectKey,
    ) -> BoxFuture<'_, Result<HashMap<String, ByLineage>, StoreError>> {
        Box::pin(async move {
            let rows: Vec<(String, i64, i64, i64)> = sqlx::query_as(
                "SELECT model_class, lineage, successes, failures FROM pair_counts \
                 WHERE action = $1 AND mode = $2 AND object_class = $3",
            )
            .bind(&key.action)
            .bind(&key.mode)
            .bind(&key.object_class)
            .fetch_all(&self.pool)
            .await
            .map_err(classify)?;
            Ok(by_lineage(
                rows.into_iter().map(|(m, l, s, f)| (m, l, counts(s, f))),
            ))
        })
    }

    fn objects_with_experience(
        &self,
        group: GroupKey,
    ) -> BoxFuture<'_, Result<Vec<String>, StoreError>> {
        Box::pin(async move {
            sqlx::query_scalar(
                "SELECT object_class FROM ( \
                   SELECT object_class FROM pair_counts WHERE action = $1 AND mode = $2 \
                   UNION SELECT object_class FROM suitability_state \
                   WHERE action = $1 AND mode = $2 \
                 ) AS experienced ORDER BY object_class COLLATE \"C\"",
            )
            .bind(&group.action)
            .bind(&group.mode)
            .fetch_all(&self.pool)
            .await
            .map_err(classify)
        })
    }

    fn pair_counts_page(
        &self,
        filter: PairFilter,
    ) -> BoxFuture<'_, Result<Vec<PairCounts>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.pool.acquire().await.map_err(classify)?;
            pair_counts_page(&mut conn, &filter).await
        })
    }

    fn states_per_object(&self) -> BoxFuture<'_, Result<Vec<(String, i64)>, StoreError>> {
        Box::pin(async move {
            sqlx::query_as(
                "SELECT object_class, COUNT(*)::bigint FROM suitability_state \
                 GROUP BY object_class ORDER BY object_class COLLATE \"C\"",
            )
            .fetch_all(&self.pool)
            .await
            .map_err(classify)
        })
    }

    fn export_page(
        &self,
        filter: ExportFilter,
        after_id: i64,
        limit: i64,
    ) -> BoxFuture<'_, Result<Vec<ExportRow>, StoreError>> {
        Box::pin(async move {
            let rows: Vec<ExportDbRow> = sqlx::query_as(
                "SELECT o.id AS outcome_id, o.created_at, o.robot_id, o.action, o.mode, \
                        o.object_class, o.model_class, o.model_id, o.success, o.selection_id, \
                        s.decision, s.t AS selection_t, s.policy, s.propensity, \
                        s.propensity_method, s.response AS selection_response, o.details \
                 FROM outcomes o LEFT JOIN selections s ON s.id = o.selection_id \
                 WHERE ($1::text IS NULL OR o.action = $1) AND ($2::text IS NULL OR o.mode = $2) \
                   AND o.id > $3 AND o.id <= $4 \
                 ORDER BY o.id LIMIT $5",
            )
            .bind(filter.action)
            .bind(filter.mode)
            .bind(after_id)
            .bind(filter.up_to_id)
            .bind(limit)
            .fetch_all(&self.pool)
            .await
            .map_err(classify)?;
            rows.into_iter().map(ExportRow::try_from).collect()
        })
    }

    fn last_outcome_id(&self) -> BoxFuture<'_, Result<i64, StoreError>> {
        Box::pin(async move {
            sqlx::query_scalar("SELECT COALESCE(MAX(id), 0)::bigint FROM outcomes")
                .fetch_one(&self.pool)
                .await
                .map_err(classify)
        })
    }
}

/// One page of the pair counts, by key in byte order, then lineage; for the
/// reads and for a catalog change (on its transaction).
pub(super) async fn pair_counts_page(
    conn: &mut sqlx::PgConnection,
    filter: &PairFilter,
) -> Result<Vec<PairCounts>, StoreError> {
    let after = filter.after.as_ref();
    // Byte order, as SQLite compares, for the order and the keyset.
    let rows: Vec<(String, String, String, String, i64, i64, i64)> = sqlx::query_as(
        "SELECT action, mode, object_class, model_class, lineage, successes, failures \
             FROM pair_counts \
             WHERE ($1::text IS NULL OR action = $1) AND ($2::text IS NULL OR mode = $2) \
               AND ($3::text IS NULL OR \
                    (action COLLATE \"C\", mode COLLATE \"C\", object_class COLLATE \"C\", \
                     model_class COLLATE \"C\", lineage) \
                    > ($3, $4::text, $5::text, $6::text, $7::bigint)) \
             ORDER BY action COLLATE \"C\", mode COLLATE \"C\", \
                      object_class COLLATE \"C\", model_class COLLATE \"C\", lineage \
             LIMIT $8",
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
    .await
    .map_err(classify)?;
    Ok(rows
        .into_iter()
        .map(
            |(action, mode, object_class, model_class, lineage, s, f)| PairCounts {
                key: PairKey {
                    action,
                    mode,
                    object_class,
                    model_class,
                    lineage,
                },
                counts: counts(s, f),
            },
        )
        .collect())
}
