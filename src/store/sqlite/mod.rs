//! The SQLite engine: the only module that speaks SQL.
//!
//! Two pools share one database file in WAL mode: a reader pool for queries
//! and a single-connection writer pool. Selections and outcomes go through
//! the group-commit writer (`writer`), catalog changes through
//! [`super::CatalogStore::begin_change`] on the same connection, behind a
//! gate the writer's batches share, so in-process writers are serialised (no 'database is locked', no lost update) while readers
//! never wait for them. Commits are `synchronous = FULL`: an answered write
//! survives a crash or kill -9.

mod actions;
mod catalog;
mod histogram;
mod models;
mod ontologies;
mod outcomes;
mod probe;
mod reads;
mod remap;
mod reports;
mod selections;
mod state;
mod writer;

use crate::store::rows::json_column;
use std::path::Path;
use std::str::FromStr;
use std::time::Duration;

use futures_util::future::BoxFuture;
use sqlx::Sqlite;
use sqlx::pool::PoolConnection;
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePool, SqlitePoolOptions, SqliteSynchronous,
};

pub use writer::WriterConfig;

pub use actions::*;
use histogram::outcome_histogram;
pub use models::*;
pub use ontologies::*;
pub use outcomes::*;
pub use probe::{CommitRate, durable_commit_rate};
use reports::*;
pub use selections::*;
pub use state::*;

use super::StoreError;
pub use super::now;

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
        StoreError::Database(e.to_string())
    }
}

impl From<sqlx::migrate::MigrateError> for StoreError {
    fn from(e: sqlx::migrate::MigrateError) -> Self {
        StoreError::Migrate(e.to_string())
    }
}

/// Handle to the database; cheap to clone.
#[derive(Debug, Clone)]
pub struct SqliteStore {
    read: SqlitePool,
    write: SqlitePool,
    writer: writer::Handle,
    gate: std::sync::Arc<writer::Gate>,
}

impl SqliteStore {
    /// Opens (creating if needed) the database at `location`, a file path or
    /// an `sqlite:` URL, applies pending migrations and starts the writer.
    #[tracing::instrument(skip_all, fields(location))]
    pub async fn connect(location: &str, writes: WriterConfig) -> Result<SqliteStore, StoreError> {
        let lower = location.to_ascii_lowercase();
        if lower.contains(":memory:") || lower.contains("mode=memory") {
            return Err(StoreError::InMemory(location.to_string()));
        }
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
            .busy_timeout(Duration::from_secs(10))
            // A batch's multi-row INSERTs keep a statement journal; past
            // 64 KiB SQLite spills it to a temporary file, which cost the
            // writer a file write per page on every batch.
            .pragma("temp_store", "memory")
            // The writer's background checkpoints copy the WAL as it grows;
            // the automatic one, inside a commit, is the bound on its size,
            // and is rarer with a larger bound (16 MiB of 4 KiB pages).
            .pragma("wal_autocheckpoint", "4000");
        // The writer takes this connection for every batch; testing it
        // before each would be one more round trip per batch.
        let write = SqlitePoolOptions::new()
            .max_connections(1)
            .test_before_acquire(false)
            .acquire_timeout(Duration::from_secs(30))
            .connect_with(options.clone())
            .await?;
        sqlx::migrate!("./migrations/sqlite").run(&write).await?;
        let read = SqlitePoolOptions::new()
            .max_connections(8)
            .acquire_timeout(Duration::from_secs(30))
            .connect_with(options.read_only(true))
            .await?;
        let gate = std::sync::Arc::new(writer::Gate::default());
        let writer = writer::Handle::spawn(write.clone(), std::sync::Arc::clone(&gate), writes)?;
        Ok(SqliteStore {
            read,
            write,
            writer,
            gate,
        })
    }

    /// A connection for reads.
    pub async fn read(&self) -> Result<PoolConnection<Sqlite>, StoreError> {
        Ok(self.read.acquire().await?)
    }

    /// Whether the database answers a trivial query.
    pub async fn ping(&self) -> bool {
        sqlx::query_scalar::<_, i64>("SELECT 1")
            .fetch_one(&self.read)
            .await
            .is_ok()
    }

    /// Closes both pools, waiting for in-flight queries, after copying the
    /// whole WAL into the database file and emptying it (TRUNCATE). SQLite
    /// does that itself when the last connection closes, but the writer's
    /// own connections live until its threads end, so without this the
    /// file alone would lack the latest writes: a copy of it would not be
    /// a backup.
    pub async fn close(&self) {
        self.read.close().await;
        match self.write.acquire().await {
            Ok(mut conn) => {
                if let Err(e) = sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)")
                    .execute(&mut *conn)
                    .await
                {
                    tracing::warn!(error = %e, "the closing checkpoint failed; the WAL keeps the latest writes");
                }
            }
            Err(e) => {
                tracing::warn!(error = %e, "no connection for the closing checkpoint; the WAL keeps the latest writes");
            }
        }
        self.write.close().await;
    }
}

impl super::Store for SqliteStore {
    fn select(
        &self,
        op: super::SelectionOp,
    ) -> BoxFuture<'_, Result<super::SelectionStored, StoreError>> {
        Box::pin(
            self.writer
                .submit(move |reply| writer::Op::Select { op, reply }),
        )
    }

    fn report(&self, op: super::OutcomeOp) -> BoxFuture<'_, Result<super::Reported, StoreError>> {
        Box::pin(
            self.writer
                .submit(move |reply| writer::Op::Report { op, reply }),
        )
    }

    fn selection_response(&self, id: i64) -> BoxFuture<'_, Result<Option<String>, StoreError>> {
        Box::pin(async move {
            let mut conn = self.read.acquire().await?;
            Ok(get_selection(&mut conn, id).await?.map(|r| r.response))
        })
    }

    fn close(&self) -> BoxFuture<'_, ()> {
        Box::pin(SqliteStore::close(self))
    }

    fn ping(&self) -> BoxFuture<'_, bool> {
        Box::pin(SqliteStore::ping(self))
    }

    fn write_stats(&self) -> super::WriteStats {
        self.writer.stats.snapshot()
    }
}
