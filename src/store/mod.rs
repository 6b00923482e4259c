//! SQLite persistence: the only module that speaks SQL.
//!
//! Two pools share one database file in WAL mode: a reader pool for queries
//! and a single-connection writer pool. Every write goes through
//! [`Store::begin_write`], so in-process writers are serialised (no 'database
//! is locked', no lost update) while readers never wait for them. Commits are
//! `synchronous = FULL`: an answered write survives a crash or kill -9.

mod actions;
mod histogram;
mod models;
mod ontologies;
mod outcomes;
mod probe;
mod reports;
mod selections;
mod state;

use std::path::Path;
use std::str::FromStr;
use std::time::Duration;

use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous,
};
use sqlx::{Sqlite, Transaction};
use thiserror::Error;

pub use actions::*;
pub use histogram::{Bucket, BucketCounts, outcome_histogram};
pub use models::*;
pub use ontologies::*;
pub use outcomes::*;
pub use probe::{CommitRate, durable_commit_rate};
pub use reports::*;
pub use selections::*;
pub use state::*;

/// A write transaction on the single writer connection.
pub type WriteTx = Transaction<'static, Sqlite>;

/// A storage failure, classified so the API can answer 409 for constraint
/// conflicts and 500 (logged, not shown) for everything else.
#[derive(Debug, Error)]
pub enum StoreError {
    /// A UNIQUE constraint rejected the write (something already exists).
    #[error("conflict: {0}")]
    Conflict(String),
    /// A CHECK, NOT NULL or foreign-key constraint rejected the write: a
    /// domain rule the API should have enforced first.
    #[error("constraint violated: {0}")]
    Constraint(String),
    /// Stored data that does not decode into a domain value.
    #[error("corrupt stored data: {0}")]
    Corrupt(String),
    #[error("database error: {0}")]
    Database(sqlx::Error),
    #[error("migration failed: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("cannot create the database folder {path}: {source}")]
    Folder {
        path: String,
        source: std::io::Error,
    },
}

impl From<sqlx::Error> for StoreError {
    fn from(e: sqlx::Error) -> Self {
        use sqlx::error::ErrorKind;
        if let sqlx::Error::Database(db) = &e {
            match db.kind() {
                ErrorKind::UniqueViolation => {
                    return StoreError::Conflict(db.message().to_string());
                }
                ErrorKind::CheckViolation
                | ErrorKind::NotNullViolation
                | ErrorKind::ForeignKeyViolation => {
                    return StoreError::Constraint(db.message().to_string());
                }
                _ => {}
            }
        }
        StoreError::Database(e)
    }
}

/// Handle to the database; cheap to clone.
#[derive(Debug, Clone)]
pub struct Store {
    read: SqlitePool,
    write: SqlitePool,
}

/// The current time as RFC 3339 UTC with milliseconds, the format of every
/// stored timestamp (so that text order is time order).
pub fn now() -> String {
    chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Millis, true)
}

impl Store {
    /// Opens (creating if needed) the database at `location`, a file path or
    /// an `sqlite:` URL, and applies pending migrations.
    #[tracing::instrument(skip_all, fields(location))]
    pub async fn connect(location: &str) -> Result<Store, StoreError> {
        let options = if location.starts_with("sqlite:") {
            SqliteConnectOptions::from_str(location)?
        } else {
            if let Some(dir) = Path::new(location).parent()
                && !dir.as_os_str().is_empty()
            {
                std::fs::create_dir_all(dir).map_err(|source| StoreError::Folder {
                    path: dir.display().to_string(),
                    source,
                })?;
            }
            SqliteConnectOptions::new().filename(location)
        };
        let options = options
            .create_if_missing(true)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Full)
            .foreign_keys(true)
            .busy_timeout(Duration::from_secs(10));
        let write = SqlitePoolOptions::new()
            .max_connections(1)
            .acquire_timeout(Duration::from_secs(30))
            .connect_with(options.clone())
            .await?;
        sqlx::migrate!("./migrations").run(&write).await?;
        let read = SqlitePoolOptions::new()
            .max_connections(8)
            .acquire_timeout(Duration::from_secs(30))
            .connect_with(options.read_only(true))
            .await?;
        Ok(Store { read, write })
    }

    /// Starts a write transaction; only one is open at a time in this process.
    pub async fn begin_write(&self) -> Result<WriteTx, StoreError> {
        Ok(self.write.begin().await?)
    }

    /// A connection for reads.
    pub async fn read(&self) -> Result<sqlx::pool::PoolConnection<Sqlite>, StoreError> {
        Ok(self.read.acquire().await?)
    }

    /// Whether the database answers a trivial query.
    pub async fn ping(&self) -> bool {
        sqlx::query_scalar::<_, i64>("SELECT 1")
            .fetch_one(&self.read)
            .await
            .is_ok()
    }

    /// Closes both pools, waiting for in-flight queries; the WAL is
    /// checkpointed when the last connection closes.
    pub async fn close(&self) {
        self.read.close().await;
        self.write.close().await;
    }
}

/// Decodes a JSON text column, naming the column when it is corrupt.
fn json_column<T: serde::de::DeserializeOwned>(column: &str, text: &str) -> Result<T, StoreError> {
    serde_json::from_str(text).map_err(|e| StoreError::Corrupt(format!("{column}: {e}")))
}
