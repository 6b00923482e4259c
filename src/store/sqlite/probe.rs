//! The disk's durable commit rate: how many one-row transactions per second
//! one thread commits with the service's durability settings (WAL,
//! `synchronous = FULL`). Group commit is judged against this number, since
//! without batching every acknowledged write costs at least one such commit.

use std::path::Path;
use std::time::{Duration, Instant};

use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqliteSynchronous};
use sqlx::{ConnectOptions, Connection};

use super::super::StoreError;

/// Commits counted over a measured time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommitRate {
    pub commits: u64,
    pub elapsed: Duration,
}

impl CommitRate {
    pub fn per_second(&self) -> f64 {
        self.commits as f64 / self.elapsed.as_secs_f64().max(1e-9)
    }
}

/// Commits one row per transaction on a fresh database in a temporary folder
/// inside `dir` (so on the disk being judged) for `duration`, then removes it.
pub async fn durable_commit_rate(dir: &Path, duration: Duration) -> Result<CommitRate, StoreError> {
    std::fs::create_dir_all(dir).map_err(|source| StoreError::Folder {
        path: dir.display().to_string(),
        source,
    })?;
    let folder = tempfile::Builder::new()
        .prefix(".suitgraph-probe-")
        .tempdir_in(dir)
        .map_err(|source| StoreError::Folder {
            path: dir.display().to_string(),
            source,
        })?;
    let mut conn = SqliteConnectOptions::new()
        .filename(folder.path().join("probe.db"))
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(SqliteSynchronous::Full)
        .connect()
        .await?;
    sqlx::query("CREATE TABLE probe (id INTEGER PRIMARY KEY, n INTEGER NOT NULL)")
        .execute(&mut conn)
        .await?;
    let started = Instant::now();
    let mut commits: u64 = 0;
    // Autocommit: each INSERT is its own transaction and its own fsync.
    loop {
        sqlx::query("INSERT INTO probe (n) VALUES (?)")
            .bind(commits as i64)
            .execute(&mut conn)
            .await?;
        commits += 1;
        if started.elapsed() >= duration {
            break;
        }
    }
    let elapsed = started.elapsed();
    let stored: i64 = sqlx::query_scalar("SELECT count(*) FROM probe")
        .fetch_one(&mut conn)
        .await?;
    conn.close().await?;
    if stored != commits as i64 {
        return Err(StoreError::Corrupt(format!(
            "the commit probe stored {stored} rows for {commits} commits"
        )));
    }
    Ok(CommitRate { commits, elapsed })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn counts_real_commits_and_cleans_up() {
        let dir = tempfile::tempdir().expect("temp dir");
        let rate = durable_commit_rate(dir.path(), Duration::from_millis(100))
            .await
            .expect("probe runs");
        assert!(rate.commits >= 1);
        assert!(rate.elapsed >= Duration::from_millis(100));
        assert!(rate.per_second() > 0.0);
        let left: Vec<_> = std::fs::read_dir(dir.path()).expect("readable").collect();
        assert!(left.is_empty(), "probe left {left:?}");
    }
}
