//! The selection audit log (append-only).

use sqlx::{FromRow, SqliteConnection};

use super::StoreError;

/// What to store for one answered selection.
#[derive(Debug, Clone)]
pub struct NewSelection<'a> {
    /// From [`next_selection_id`] in the same transaction.
    pub id: i64,
    pub action: &'a str,
    pub mode: &'a str,
    pub object_class: &'a str,
    pub robot_id: Option<&'a str>,
    /// `own_model`, `generalised` or `none`.
    pub decision: &'a str,
    pub model_id: Option<i64>,
    pub model_class: Option<&'a str>,
    pub t: i64,
    /// The response document, JSON text.
    pub response: &'a str,
    pub created_at: &'a str,
}

/// A stored selection with the outcome reported for it, if any.
#[derive(Debug, Clone, PartialEq, FromRow)]
pub struct SelectionRecord {
    pub id: i64,
    pub action: String,
    pub mode: String,
    pub object_class: String,
    pub robot_id: Option<String>,
    pub decision: String,
    pub model_id: Option<i64>,
    pub model_class: Option<String>,
    pub t: i64,
    /// The response document as answered, JSON text.
    pub response: String,
    pub created_at: String,
    pub outcome_id: Option<i64>,
}

/// The id the next selection will get.
///
/// The response stored with a selection contains its own id, and the table
/// is append-only (no UPDATE after the insert), so the id is chosen first.
/// Only valid inside a write transaction, which serialises all writers.
pub async fn next_selection_id(conn: &mut SqliteConnection) -> Result<i64, StoreError> {
    Ok(
        sqlx::query_scalar("SELECT COALESCE(MAX(id), 0) + 1 FROM selections")
            .fetch_one(&mut *conn)
            .await?,
    )
}

#[tracing::instrument(skip_all, fields(id = new.id, decision = new.decision))]
pub async fn insert_selection(
    conn: &mut SqliteConnection,
    new: &NewSelection<'_>,
) -> Result<(), StoreError> {
    sqlx::query(
        "INSERT INTO selections (id, action, mode, object_class, robot_id, decision, model_id, \
         model_class, t, response, created_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
    )
    .bind(new.id)
    .bind(new.action)
    .bind(new.mode)
    .bind(new.object_class)
    .bind(new.robot_id)
    .bind(new.decision)
    .bind(new.model_id)
    .bind(new.model_class)
    .bind(new.t)
    .bind(new.response)
    .bind(new.created_at)
    .execute(&mut *conn)
    .await?;
    Ok(())
}

/// The selection columns with the outcome id, followed by `$tail`.
macro_rules! select_sql {
    ($tail:literal $(,)?) => {
        concat!(
            "SELECT s.id, s.action, s.mode, s.object_class, s.robot_id, s.decision, s.model_id, \
             s.model_class, s.t, s.response, s.created_at, o.id AS outcome_id \
             FROM selections s LEFT JOIN outcomes o ON o.selection_id = s.id ",
            $tail
        )
    };
}

#[tracing::instrument(skip(conn))]
pub async fn get_selection(
    conn: &mut SqliteConnection,
    id: i64,
) -> Result<Option<SelectionRecord>, StoreError> {
    const SQL: &str = select_sql!("WHERE s.id = ?");
    Ok(sqlx::query_as::<_, SelectionRecord>(SQL)
        .bind(id)
        .fetch_optional(&mut *conn)
        .await?)
}

/// Filters for [`list_selections`]; `None` matches anything.
#[derive(Debug, Clone, Default)]
pub struct SelectionFilter<'a> {
    pub action: Option<&'a str>,
    pub mode: Option<&'a str>,
    pub object_class: Option<&'a str>,
    pub robot_id: Option<&'a str>,
    /// `Some(true)`: selections with a model and no outcome yet;
    /// `Some(false)`: the others.
    pub pending: Option<bool>,
    /// Only ids greater than this (keyset pagination).
    pub after_id: i64,
    pub limit: i64,
}

/// Selections matching the filter, by id.
#[tracing::instrument(skip(conn))]
pub async fn list_selections(
    conn: &mut SqliteConnection,
    f: &SelectionFilter<'_>,
) -> Result<Vec<SelectionRecord>, StoreError> {
    const SQL: &str = select_sql!(
        "WHERE (?1 IS NULL OR s.action = ?1) AND (?2 IS NULL OR s.mode = ?2) \
         AND (?3 IS NULL OR s.object_class = ?3) AND (?4 IS NULL OR s.robot_id = ?4) \
         AND (?5 IS NULL OR ?5 = (s.model_id IS NOT NULL AND o.id IS NULL)) AND s.id > ?6 \
         ORDER BY s.id LIMIT ?7",
    );
    Ok(sqlx::query_as::<_, SelectionRecord>(SQL)
        .bind(f.action)
        .bind(f.mode)
        .bind(f.object_class)
        .bind(f.robot_id)
        .bind(f.pending)
        .bind(f.after_id)
        .bind(f.limit)
        .fetch_all(&mut *conn)
        .await?)
}
