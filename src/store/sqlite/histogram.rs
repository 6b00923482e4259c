//! Outcome counts per time bucket, for the dashboards' success-rate plots.

use sqlx::SqliteConnection;

use super::StoreError;

/// A bucket width. Timestamps are stored as RFC 3339 UTC
/// (`2026-12-14T17:51:43.123Z`), so a bucket is a prefix of the timestamp.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bucket {
    Minute,
    Hour,
    Day,
}

impl Bucket {
    fn prefix_len(self) -> i64 {
        match self {
            Bucket::Minute => 16,
            Bucket::Hour => 13,
            Bucket::Day => 10,
        }
    }
}

/// Outcomes reported in one bucket.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BucketCounts {
    /// The timestamp prefix: `2026-12-14T17:51`, `2026-12-14T17` or `2026-12-14`.
    pub bucket: String,
    pub successes: i64,
    pub failures: i64,
}

/// Outcome counts per bucket, oldest first, optionally of one action and
/// mode; only the latest `max_buckets` buckets.
#[tracing::instrument(skip(conn))]
pub async fn outcome_histogram(
    conn: &mut SqliteConnection,
    bucket: Bucket,
    action: Option<&str>,
    mode: Option<&str>,
    max_buckets: i64,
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
    .bind(bucket.prefix_len())
    .bind(action)
    .bind(mode)
    .bind(max_buckets)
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
