//! Outcome counts per time bucket, for the dashboards' success-rate plots.

use sqlx::SqliteConnection;

use super::StoreError;
use crate::store::{BucketCounts, HistogramQuery};

/// Outcome counts per bucket, oldest first, optionally of one action and
/// mode; only the latest `max_buckets` buckets.
#[tracing::instrument(skip(conn))]
pub(super) async fn outcome_histogram(
    conn: &mut SqliteConnection,
    q: &HistogramQuery,
) -> Result<Vec<BucketCounts>, StoreError> {
    let rows: Vec<(String, i64, i64)> = sqlx::query_as(
        "SELECT b, s, f FROM ( \
           SELECT substr(created_at, 1, ?1) AS b, SUM(success) AS s, \
                  COUNT(*) - SUM(success) AS f \
           FROM outcomes \
           WHERE (?2 IS NULL OR action = ?2) AND (?3 IS NULL OR mode = ?3) \
           GROUP BY b ORDER BY b DESC LIMIT ?4 \
         ) ORDER BY b",
    )
    .bind(q.bucket.prefix_len())
    .bind(q.action.as_deref())
    .bind(q.mode.as_deref())
    .bind(q.max_buckets)
    .fetch_all(&mut *conn)
    .await?;
    Ok(rows
        .into_iter()
        .map(|(bucket, successes, failures)| BucketCounts {
            bucket,
            successes,
            failures,
        })
        .collect())
}
