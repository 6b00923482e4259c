//! The writer's own connections, driven directly on its threads.
//!
//! Through sqlx every statement is a round trip to the connection's worker
//! thread. A batch took about a dozen (BEGIN, `data_version`, one INSERT
//! per table, COMMIT, and the planner's lookups), and under load each
//! wake-up waited for a core: BEGIN alone measured 200 µs a batch. Here the
//! planner and the committer run their statements on their own threads,
//! each statement prepared once and kept in the connection's cache, so a
//! batch costs SQLite's own work and its fsync.
//!
//! The connections have the settings of the pools (src/store/sqlite/mod.rs):
//! FULL synchronous commits, foreign keys, the busy timeout and the
//! automatic checkpoint's bound.

use std::collections::HashMap;
use std::path::Path;
use std::time::Duration;

use rusqlite::{Connection, OpenFlags, OptionalExtension, TransactionBehavior, params};

use super::super::super::{ByLineage, IdempotencyRecord, ObjectKey, SelectionRef, StoreError, now};
use super::Rows;
use crate::store::rows::{IDEMPOTENCY_COLUMNS, IdempotencyRow, decision_column, json_column};
use crate::suitability::SuitabilityState;

/// Statements each connection keeps prepared; a batch uses under a dozen.
const STATEMENT_CACHE: usize = 32;

impl From<rusqlite::Error> for StoreError {
    fn from(e: rusqlite::Error) -> Self {
        if let rusqlite::Error::SqliteFailure(code, message) = &e
            && code.code == rusqlite::ErrorCode::ConstraintViolation
        {
            let text = message.clone().unwrap_or_else(|| e.to_string());
            return match code.extended_code {
                rusqlite::ffi::SQLITE_CONSTRAINT_UNIQUE
                | rusqlite::ffi::SQLITE_CONSTRAINT_PRIMARYKEY => StoreError::Conflict(text),
                _ => StoreError::Constraint(text),
            };
        }
        StoreError::Database(e.to_string())
    }
}

/// Opens the database file for the committer (`read_only` false) or the
/// planner's lookups (true). The file exists: the pools created it and ran
/// the migrations, which also set WAL mode, a property of the file.
pub(super) fn open(path: &Path, read_only: bool) -> Result<Connection, StoreError> {
    let access = if read_only {
        OpenFlags::SQLITE_OPEN_READ_ONLY
    } else {
        OpenFlags::SQLITE_OPEN_READ_WRITE
    };
    let conn = Connection::open_with_flags(path, access | OpenFlags::SQLITE_OPEN_NO_MUTEX)?;
    conn.busy_timeout(Duration::from_secs(10))?;
    conn.set_prepared_statement_cache_capacity(STATEMENT_CACHE);
    conn.execute_batch(
        "PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON; PRAGMA temp_store = memory; \
         PRAGMA wal_autocheckpoint = 4000;",
    )?;
    Ok(conn)
}

/// Keeps the WAL's frame count after each commit of `conn` in `frames`.
///
/// This replaces SQLite's automatic checkpoint on the connection (both are
/// the same hook): that one runs inside the commit that crosses the bound,
/// copying frames and fsyncing the database file while every request of
/// the batch waits for its answer. The committer runs it itself once the
/// batch is answered (see `Committer::run`).
pub(super) fn count_wal_frames(
    conn: &mut Connection,
    frames: std::sync::Arc<std::sync::atomic::AtomicI64>,
) -> Result<(), StoreError> {
    conn.wal_hook(Some(move |_: &mut rusqlite::hooks::Wal, pages: i32| {
        frames.store(i64::from(pages), std::sync::atomic::Ordering::Relaxed);
        Ok(())
    }))?;
    Ok(())
}

/// The connection's `data_version`: it moves only when another connection
/// commits.
pub(super) fn data_version(conn: &Connection) -> Result<i64, StoreError> {
    Ok(conn
        .prepare_cached("PRAGMA data_version")?
        .query_row([], |r| r.get(0))?)
}

/// Commits the rows of one batch in one transaction. `before_write` runs
/// once the write lock is held, and may refuse the batch.
pub(super) fn commit(
    conn: &mut Connection,
    rows: &Rows,
    before_write: impl FnOnce(&Connection) -> Result<(), StoreError>,
) -> Result<(), StoreError> {
    // Dropped without a commit, the transaction rolls back.
    let tx = conn.transaction_with_behavior(TransactionBehavior::Immediate)?;
    before_write(&tx)?;
    write(&tx, rows)?;
    tx.commit()?;
    Ok(())
}

fn write(conn: &Connection, rows: &Rows) -> Result<(), StoreError> {
    let mut insert = conn.prepare_cached(
        "INSERT INTO selections (id, action, mode, object_class, robot_id, decision, model_id, \
         model_class, t, policy, propensity, propensity_method, response, created_at) \
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14)",
    )?;
    for (id, key, row) in &rows.selections {
        insert.execute(params![
            id,
            key.action,
            key.mode,
            key.object_class,
            row.robot_id,
            row.decision.as_str(),
            row.model_id,
            row.model_class,
            i64::try_from(row.t).unwrap_or(i64::MAX),
            row.policy.to_string(),
            row.propensity.value,
            row.propensity.method.as_str(),
            row.response,
            row.created_at,
        ])?;
    }

    let stamp = now();
    let mut upsert = conn.prepare_cached(
        "INSERT INTO suitability_state (action, mode, object_class, t, log_p, updated_at) \
         VALUES (?1, ?2, ?3, ?4, ?5, ?6) \
         ON CONFLICT (action, mode, object_class) DO UPDATE SET t = excluded.t, \
         log_p = excluded.log_p, updated_at = excluded.updated_at",
    )?;
    for (key, log_p, t) in &rows.states {
        upsert.execute(params![
            key.action,
            key.mode,
            key.object_class,
            t,
            log_p,
            stamp
        ])?;
    }

    let mut insert = conn.prepare_cached(
        "INSERT INTO outcomes (id, selection_id, action, mode, object_class, model_class, \
         model_id, success, robot_id, details, created_at) \
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)",
    )?;
    for (id, created_at, row, _) in &rows.outcomes {
        let details = serde_json::to_string(&row.details)
            .map_err(|e| StoreError::Corrupt(format!("details: {e}")))?;
        insert.execute(params![
            id,
            row.selection_id,
            row.action,
            row.mode,
            row.object_class,
            row.model_class,
            row.model_id,
            i64::from(row.success),
            row.robot_id,
            details,
            created_at,
        ])?;
    }

    // Increments, not absolute values: the statement stays right even
    // if the cache were ever behind the table.
    let mut add = conn.prepare_cached(
        "INSERT INTO pair_counts (action, mode, object_class, model_class, lineage, successes, \
         failures) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7) \
         ON CONFLICT (action, mode, object_class, model_class, lineage) DO UPDATE SET \
         successes = successes + excluded.successes, failures = failures + excluded.failures",
    )?;
    for ((key, model, lineage), (s, f)) in &rows.count_deltas {
        add.execute(params![
            key.action,
            key.mode,
            key.object_class,
            model,
            lineage,
            s,
            f
        ])?;
    }

    let mut claim = conn.prepare_cached(
        "INSERT INTO idempotency_keys (key, request_hash, outcome_id, response, created_at) \
         VALUES (?1, ?2, ?3, ?4, ?5)",
    )?;
    for (c, at) in &rows.keys {
        let Some((id, _, _, response)) = rows.outcomes.get(*at) else {
            return Err(super::lost());
        };
        claim.execute(params![c.key, c.request_hash, id, response, stamp])?;
    }

    // A reference to the selection, whose row holds the response.
    let mut claim = conn.prepare_cached(
        "INSERT INTO idempotency_keys (key, request_hash, selection_id, created_at) \
         VALUES (?1, ?2, ?3, ?4)",
    )?;
    for (c, at) in &rows.selection_keys {
        let Some((id, _, _)) = rows.selections.get(*at) else {
            return Err(super::lost());
        };
        claim.execute(params![c.key, c.request_hash, id, stamp])?;
    }
    Ok(())
}

/// The ids the next selection and outcome get. The ids are allocated here
/// rather than by INSERT because the stored response contains its own id;
/// MAX on a rowid is a b-tree edge, not a scan.
pub(super) fn next_ids(conn: &Connection) -> Result<(i64, i64), StoreError> {
    Ok(conn
        .prepare_cached(
            "SELECT (SELECT COALESCE(MAX(id), 0) + 1 FROM selections), \
             (SELECT COALESCE(MAX(id), 0) + 1 FROM outcomes)",
        )?
        .query_row([], |r| Ok((r.get(0)?, r.get(1)?)))?)
}

/// The selections the reports of a batch name, with their outcome if any:
/// one primary-key probe each.
pub(super) fn selection_refs(
    conn: &Connection,
    ids: &[i64],
) -> Result<HashMap<i64, SelectionRef>, StoreError> {
    let mut found = HashMap::with_capacity(ids.len());
    if ids.is_empty() {
        return Ok(found);
    }
    let mut q = conn.prepare_cached(
        "SELECT s.id, s.action, s.mode, s.object_class, s.robot_id, s.decision, s.model_id, \
         s.model_class, o.id FROM selections s LEFT JOIN outcomes o ON o.selection_id = s.id \
         WHERE s.id = ?1",
    )?;
    for id in ids {
        let row = q
            .query_row([id], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, String>(3)?,
                    r.get::<_, Option<String>>(4)?,
                    r.get::<_, String>(5)?,
                    r.get::<_, Option<i64>>(6)?,
                    r.get::<_, Option<String>>(7)?,
                    r.get::<_, Option<i64>>(8)?,
                ))
            })
            .optional()?;
        let Some((id, action, mode, object_class, robot_id, decision, model_id, model_class, o)) =
            row
        else {
            continue;
        };
        found.insert(
            id,
            SelectionRef {
                id,
                action,
                mode,
                object_class,
                robot_id,
                decision: decision_column(&decision)?,
                model_id,
                model_class,
                outcome_id: o,
            },
        );
    }
    Ok(found)
}

/// The stored records of the keys a batch claims, with the first response
/// (a selection's from its row).
pub(super) fn idempotency_records(
    conn: &Connection,
    keys: &[&str],
) -> Result<HashMap<String, IdempotencyRecord>, StoreError> {
    let mut found = HashMap::new();
    if keys.is_empty() {
        return Ok(found);
    }
    let mut q = conn.prepare_cached(&format!(
        "SELECT {IDEMPOTENCY_COLUMNS} FROM idempotency_keys k \
         LEFT JOIN selections s ON s.id = k.selection_id WHERE k.key = ?1"
    ))?;
    for key in keys {
        let row = q
            .query_row([key], |r| {
                Ok(IdempotencyRow {
                    key: r.get(0)?,
                    request_hash: r.get(1)?,
                    outcome_id: r.get(2)?,
                    selection_id: r.get(3)?,
                    response: r.get(4)?,
                    created_at: r.get(5)?,
                })
            })
            .optional()?;
        if let Some(r) = row {
            let record = IdempotencyRecord::try_from(r)?;
            found.insert(record.key.clone(), record);
        }
    }
    Ok(found)
}

/// An object's committed P_t (the prior when it has none) and pair counts.
pub(super) fn object(
    conn: &Connection,
    key: &ObjectKey,
) -> Result<(SuitabilityState, HashMap<String, ByLineage>), StoreError> {
    let stored: Option<(i64, String)> = conn
        .prepare_cached(
            "SELECT t, log_p FROM suitability_state \
             WHERE action = ?1 AND mode = ?2 AND object_class = ?3",
        )?
        .query_row(params![key.action, key.mode, key.object_class], |r| {
            Ok((r.get(0)?, r.get(1)?))
        })
        .optional()?;
    let state = match stored {
        None => SuitabilityState::default(),
        Some((t, log_p)) => SuitabilityState {
            t: u64::try_from(t.max(0)).unwrap_or(0),
            log_p: json_column("suitability_state.log_p", &log_p)?,
        },
    };
    let mut counts: HashMap<String, ByLineage> = HashMap::new();
    let mut q = conn.prepare_cached(
        "SELECT model_class, lineage, successes, failures FROM pair_counts \
         WHERE action = ?1 AND mode = ?2 AND object_class = ?3",
    )?;
    let rows = q.query_map(params![key.action, key.mode, key.object_class], |r| {
        Ok((
            r.get::<_, String>(0)?,
            r.get::<_, i64>(1)?,
            r.get::<_, i64>(2)?,
            r.get::<_, i64>(3)?,
        ))
    })?;
    for row in rows {
        let (model, lineage, s, f) = row?;
        counts
            .entry(model)
            .or_default()
            .set(lineage, super::super::state::counts(s, f));
    }
    Ok((state, counts))
}

/// Copies committed WAL frames into the database file (PASSIVE: it takes
/// no lock a writer or reader waits for).
pub(super) fn checkpoint(conn: &Connection) -> Result<(), StoreError> {
    conn.query_row("PRAGMA wal_checkpoint(PASSIVE)", [], |_| Ok(()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use std::sync::Arc;
    use std::sync::atomic::{AtomicI64, Ordering};

    use super::*;

    #[test]
    fn the_committer_bounds_the_wal_itself_and_it_starts_over_after() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("w.db");
        Connection::open(&path)
            .unwrap()
            .execute_batch("PRAGMA journal_mode = WAL; CREATE TABLE t (x BLOB);")
            .unwrap();
        let mut conn = open(&path, false).unwrap();
        // Were the automatic checkpoint still on, it would start the WAL
        // over every ten frames.
        conn.execute_batch("PRAGMA wal_autocheckpoint = 10")
            .unwrap();
        let frames = Arc::new(AtomicI64::new(0));
        count_wal_frames(&mut conn, Arc::clone(&frames)).unwrap();
        for _ in 0..50 {
            conn.execute("INSERT INTO t VALUES (zeroblob(3000))", [])
                .unwrap();
        }
        let grown = frames.load(Ordering::Relaxed);
        assert!(grown >= 50, "every commit adds its frames: {grown}");

        checkpoint(&conn).unwrap();
        conn.execute("INSERT INTO t VALUES (zeroblob(3000))", [])
            .unwrap();
        let after = frames.load(Ordering::Relaxed);
        assert!(after < 10, "the WAL started over: {after} frames");
    }
}
