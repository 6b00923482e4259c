//! Every change to what the catalog holds (ontology, models, actions) runs
//! through [`change`]: take the change lock, take the write connection,
//! write, build the next catalog, commit, swap, release.
//!
//! The write connection is held until after the swap, and the group-commit
//! writer takes the same connection for each batch, so a selection can never
//! run between a change's commit and its swap on the catalog from before it.
//! The lock makes the next change start from the catalog the database now
//! describes and keeps swaps in commit order.

use std::sync::Arc;

use sqlx::SqliteConnection;

use crate::catalog::{Catalog, Knowledge};
use crate::store::{SqliteStore, StoreError};

/// Runs one catalog change. `write` gets the open transaction and the
/// current catalog, and returns its result with the catalog to swap in; an
/// error from it rolls everything back and keeps the current catalog.
pub async fn change<T, E>(
    store: &SqliteStore,
    knowledge: &Knowledge,
    write: impl AsyncFnOnce(&mut SqliteConnection, Arc<Catalog>) -> Result<(T, Catalog), E>,
) -> Result<T, E>
where
    E: From<StoreError>,
{
    let _changing = knowledge.lock_changes().await;
    let mut conn = store.write_connection().await?;
    let mut tx = sqlx::Connection::begin_with(&mut *conn, "BEGIN IMMEDIATE")
        .await
        .map_err(StoreError::from)?;
    let current = knowledge.snapshot();
    let (value, next) = write(&mut tx, current).await?;
    tx.commit().await.map_err(StoreError::from)?;
    knowledge.replace(next);
    drop(conn);
    Ok(value)
}
