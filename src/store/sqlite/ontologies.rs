//! Stored ontology versions.

use sqlx::SqliteConnection;

use super::{StoreError, now};
use crate::store::catalog::{NewOntology, OntologyRecord, StoredOntology};
use crate::store::rows::OntologyRow;

/// Stores a version and makes it the active one.
#[tracing::instrument(skip_all, fields(sha256 = %new.sha256))]
pub async fn insert_active_ontology(
    conn: &mut SqliteConnection,
    new: &NewOntology,
) -> Result<OntologyRecord, StoreError> {
    sqlx::query("UPDATE ontologies SET active = 0 WHERE active = 1")
        .execute(&mut *conn)
        .await?;
    let warnings = serde_json::to_string(&new.warnings)
        .map_err(|e| StoreError::Corrupt(format!("warnings: {e}")))?;
    let row: OntologyRow = sqlx::query_as(
        "INSERT INTO ontologies (sha256, format, source, classes, subclass_edges, max_depth, \
         multi_parent_classes, warnings, active, created_at) \
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, 1, ?) \
         RETURNING id, sha256, format, classes, subclass_edges, max_depth, multi_parent_classes, warnings, active, created_at",
    )
    .bind(&new.sha256)
    .bind(&new.format)
    .bind(&new.source)
    .bind(new.classes)
    .bind(new.subclass_edges)
    .bind(new.max_depth)
    .bind(new.multi_parent_classes)
    .bind(warnings)
    .bind(now())
    .fetch_one(&mut *conn)
    .await?;
    row.try_into()
}

/// Makes version `id` the only active one; `None` when there is none.
#[tracing::instrument(skip(conn))]
pub async fn activate_ontology(
    conn: &mut SqliteConnection,
    id: i64,
) -> Result<Option<StoredOntology>, StoreError> {
    let exists: Option<i64> = sqlx::query_scalar("SELECT id FROM ontologies WHERE id = ?")
        .bind(id)
        .fetch_optional(&mut *conn)
        .await?;
    if exists.is_none() {
        return Ok(None);
    }
    // Off first: the partial unique index allows one active row at a time.
    sqlx::query("UPDATE ontologies SET active = 0 WHERE active = 1")
        .execute(&mut *conn)
        .await?;
    sqlx::query("UPDATE ontologies SET active = 1 WHERE id = ?")
        .bind(id)
        .execute(&mut *conn)
        .await?;
    active_ontology(conn).await
}

/// The active version with its source bytes, if any version is stored.
#[tracing::instrument(skip_all)]
pub async fn active_ontology(
    conn: &mut SqliteConnection,
) -> Result<Option<StoredOntology>, StoreError> {
    let record = match sqlx::query_as::<_, OntologyRow>(
        "SELECT id, sha256, format, classes, subclass_edges, max_depth, multi_parent_classes, warnings, active, created_at \
         FROM ontologies WHERE active = 1",
    )
    .fetch_optional(&mut *conn)
    .await?
    {
        Some(row) => OntologyRecord::try_from(row)?,
        None => return Ok(None),
    };
    let source: Vec<u8> = sqlx::query_scalar("SELECT source FROM ontologies WHERE id = ?")
        .bind(record.id)
        .fetch_one(&mut *conn)
        .await?;
    Ok(Some(StoredOntology { record, source }))
}

/// Every stored version, newest first.
#[tracing::instrument(skip_all)]
pub async fn list_ontologies(
    conn: &mut SqliteConnection,
) -> Result<Vec<OntologyRecord>, StoreError> {
    let rows: Vec<OntologyRow> = sqlx::query_as(
        "SELECT id, sha256, format, classes, subclass_edges, max_depth, multi_parent_classes, warnings, active, created_at \
         FROM ontologies ORDER BY id DESC",
    )
    .fetch_all(&mut *conn)
    .await?;
    rows.into_iter().map(OntologyRecord::try_from).collect()
}
