//! The selection audit log (append-only).

use sqlx::SqliteConnection;

use super::StoreError;
use crate::store::rows::{SelectionDbRow, keyset_bound};
use crate::store::{SelectionFilter, SelectionRecord};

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
    /// The policy's text form (`paper`, `thompson:w=W`).
    pub policy: &'a str,
    /// The propensity and its method's name.
    pub propensity: f64,
    pub propensity_method: &'a str,
    /// The response document, JSON text.
    pub response: &'a str,
    pub created_at: &'a str,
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
         model_class, t, policy, propensity, propensity_method, response, created_at) \
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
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
    .bind(new.policy)
    .bind(new.propensity)
    .bind(new.propensity_method)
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
             s.model_class, s.t, s.policy, s.propensity, s.propensity_method, s.response, \
             s.created_at, o.id AS outcome_id \
             FROM selections s LEFT JOIN outcomes o ON o.selection_id = s.id ",
            $tail
        )
    };
}

#[tracing::instrument(skip(conn))]
pub(super) async fn get_selection(
    conn: &mut SqliteConnection,
    id: i64,
) -> Result<Option<SelectionRecord>, StoreError> {
    const SQL: &str = select_sql!("WHERE s.id = ?");
    sqlx::query_as::<_, SelectionDbRow>(SQL)
        .bind(id)
        .fetch_optional(&mut *conn)
        .await?
        .map(SelectionRecord::try_from)
        .transpose()
}

/// Selections matching the filter, by id.
#[tracing::instrument(skip(conn))]
pub(super) async fn list_selections(
    conn: &mut SqliteConnection,
    f: &SelectionFilter,
) -> Result<Vec<SelectionRecord>, StoreError> {
    // Two statements rather than a CASE, so that each is a plain range
    // scan of the primary key in its direction.
    const ASC: &str = select_sql!(
        "WHERE (?1 IS NULL OR s.action = ?1) AND (?2 IS NULL OR s.mode = ?2) \
         AND (?3 IS NULL OR s.object_class = ?3) AND (?4 IS NULL OR s.robot_id = ?4) \
         AND (?5 IS NULL OR ?5 = (s.model_id IS NOT NULL AND o.id IS NULL)) AND s.id > ?6 \
         ORDER BY s.id LIMIT ?7",
    );
    const DESC: &str = select_sql!(
        "WHERE (?1 IS NULL OR s.action = ?1) AND (?2 IS NULL OR s.mode = ?2) \
         AND (?3 IS NULL OR s.object_class = ?3) AND (?4 IS NULL OR s.robot_id = ?4) \
         AND (?5 IS NULL OR ?5 = (s.model_id IS NOT NULL AND o.id IS NULL)) AND s.id < ?6 \
         ORDER BY s.id DESC LIMIT ?7",
    );
    let after = keyset_bound(f.after_id, f.newest_first);
    let sql = if f.newest_first { DESC } else { ASC };
    let rows = sqlx::query_as::<_, SelectionDbRow>(sql)
        .bind(f.action.as_deref())
        .bind(f.mode.as_deref())
        .bind(f.object_class.as_deref())
        .bind(f.robot_id.as_deref())
        .bind(f.pending)
        .bind(after)
        .bind(f.limit)
        .fetch_all(&mut *conn)
        .await?;
    rows.into_iter().map(SelectionRecord::try_from).collect()
}
