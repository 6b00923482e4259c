//! The PostgreSQL engine: any number of replicas on one database.
//!
//! No state is kept in the process between requests; every guarantee comes
//! from the database, with constructs that PostgreSQL-compatible
//! distributed engines also support:
//! - a selection locks its object's P_t row (`SELECT ... FOR UPDATE`, the
//!   row created first by `INSERT ... ON CONFLICT DO NOTHING`), so t
//!   advances by exactly one per selection whichever replica answers, and
//!   selections of other objects do not wait;
//! - pair counts are incremented in SQL (`ON CONFLICT DO UPDATE SET
//!   successes = pair_counts.successes + excluded.successes`);
//! - an `Idempotency-Key` (a selection's or an outcome's: one namespace) is
//!   a primary key. It is looked up when the transaction starts and again
//!   once it holds the row lock a copy of the same request holds until it
//!   commits (the object's P_t row, the reported selection), so an
//!   overlapping copy waits for the first and answers its response; a copy
//!   that shares no lock with it (another body) finds the key taken when it
//!   inserts it, rolls back and answers the first response;
//! - the selection an outcome names is locked before its outcome is looked
//!   up, so two reports for it cannot both see "no outcome yet";
//! - after its last row lock, a write reads `catalog_version`: when another
//!   replica changed the catalog since the plan resolved its names, nothing
//!   is stored and the service plans again on the new catalog
//!   ([`StoreError::CatalogMoved`]);
//! - COMMIT is sent only once the request's [`WriteTicket`] is taken, so a
//!   request that gave up at its deadline stores nothing; a connection that
//!   breaks during COMMIT leaves the outcome unknown ([`StoreError::Unknown`]).
//!
//! Every transaction takes its locks in one order (selection, P_t or pair
//! counts, key), so replicas cannot deadlock one another; a deadlock or
//! serialization failure the server reports anyway, and a dropped
//! connection, is retried a bounded number of times while the plan has not
//! run yet (a plan is consumed by running it).

mod catalog;
mod reads;
mod remap;

use std::collections::HashMap;
use std::time::Duration;

use futures_util::future::BoxFuture;
use sqlx::postgres::{PgConnectOptions, PgPool, PgPoolOptions};
use sqlx::{PgConnection, Postgres, Transaction};

use super::rows::{IDEMPOTENCY_COLUMNS, IdempotencyRow, SELECTION_REF_COLUMNS, SelectionRefRow};
use super::{
    ByLineage, IdempotencyClaim, IdempotencyRecord, ObjectKey, OutcomeOp, Reported, SelectionOp,
    SelectionPlan, SelectionRef, SelectionRow, SelectionStored, SelectionTarget, Store, StoreError,
    WriteStats, WriteTicket, guarded, now,
};
use crate::suitability::{Counts, SuitabilityState};

/// Attempts of a transaction that failed for a transient reason.
const ATTEMPTS: u32 = 3;

/// Connection settings.
#[derive(Debug, Clone, Copy)]
pub struct PgConfig {
    pub max_connections: u32,
    /// How long a request waits for a connection: short, so that while the
    /// server is down requests answer 503 at once instead of piling up.
    pub acquire_timeout: Duration,
}

impl Default for PgConfig {
    fn default() -> Self {
        PgConfig {
            max_connections: 16,
            acquire_timeout: Duration::from_secs(2),
        }
    }
}

/// Handle to the shared database; cheap to clone.
#[derive(Debug, Clone)]
pub struct PgStore {
    pool: PgPool,
}

impl PgStore {
    /// Connects to `url` (`postgres://` or `postgresql://`) and applies
    /// pending migrations. sqlx's migrator holds a database-wide lock while
    /// it runs, so replicas starting together apply each migration once.
    #[tracing::instrument(skip_all)]
    pub async fn connect(url: &str, config: PgConfig) -> Result<PgStore, StoreError> {
        let options: PgConnectOptions = url.parse()?;
        let pool = PgPoolOptions::new()
            .max_connections(config.max_connections.max(1))
            .acquire_timeout(config.acquire_timeout)
            .connect_with(options)
            .await
            .map_err(classify)?;
        sqlx::migrate!("./migrations/postgres").run(&pool).await?;
        Ok(PgStore { pool })
    }

    /// Closes the pool, waiting for in-flight queries.
    pub async fn close(&self) {
        self.pool.close().await;
    }

    /// Starts a transaction. Failing to get a connection or to begin means
    /// the database cannot be used now (down, restarting, refusing
    /// connections to this database): unavailable, whatever the cause.
    async fn begin(&self) -> Result<Transaction<'static, Postgres>, StoreError> {
        self.pool.begin().await.map_err(|e| match classify(e) {
            StoreError::Database(m) | StoreError::Constraint(m) | StoreError::Conflict(m) => {
                StoreError::Unavailable(m)
            }
            other => other,
        })
    }

    async fn select_once(
        &self,
        target: &SelectionTarget,
        planned_on: Option<u64>,
        claim: Option<&IdempotencyClaim>,
        ticket: &WriteTicket,
        plan: &mut Option<Box<dyn SelectionPlan>>,
    ) -> Result<SelectionStored, Attempt> {
        let key = &target.key;
        let mut tx = self.begin().await.map_err(Attempt::Before)?;
        if let Some(c) = claim
            && let Some(first) = idempotency_record(&mut tx, &c.key)
                .await
                .map_err(Attempt::Before)?
        {
            return Ok(SelectionStored::KeyUsed(first));
        }
        let (state, counts, id) = lock_object(&mut tx, key, target.needs_counts)
            .await
            .map_err(Attempt::Before)?;
        // The object's lock is the one a copy of this request (same key,
        // same body) held until it committed: looked up again now, in a new
        // statement, its key is visible, and nothing is planned twice.
        if let Some(c) = claim
            && let Some(first) = idempotency_record(&mut tx, &c.key)
                .await
                .map_err(Attempt::Before)?
        {
            return Ok(SelectionStored::KeyUsed(first));
        }
        // After the object's lock: a catalog change that rewrote this
        // object's row (an upload's IRI mapping) has committed by now, so
        // its version is visible here.
        if catalog_moved(&mut tx, planned_on)
            .await
            .map_err(Attempt::Before)?
        {
            return Err(Attempt::Before(StoreError::CatalogMoved));
        }
        let Some(plan) = plan.take() else {
            return Err(Attempt::After(StoreError::Database(
                "the selection plan ran already".into(),
            )));
        };
        let decided = guarded(move || plan.decide(id, &state, &counts)).map_err(Attempt::After)?;
        let row = decided.row;
        insert_selection(&mut tx, id, key, &row)
            .await
            .map_err(Attempt::After)?;
        if let Some(next) = &decided.next {
            put_state(&mut tx, key, next)
                .await
                .map_err(Attempt::After)?;
        }
        if let Some(c) = claim {
            let stored = sqlx::query(
                "INSERT INTO idempotency_keys (key, request_hash, selection_id, created_at) \
                 VALUES ($1, $2, $3, $4) ON CONFLICT (key) DO NOTHING",
            )
            .bind(&c.key)
            .bind(&c.request_hash)
            .bind(id)
            .bind(now())
            .execute(&mut *tx)
            .await
            .map_err(|e| Attempt::After(classify(e)))?;
            if stored.rows_affected() == 0 {
                // The key was used for another request (another body, or an
                // outcome) that committed meanwhile.
                return self
                    .key_used_after_conflict(tx, &c.key)
                    .await
                    .map(SelectionStored::KeyUsed);
            }
        }
        commit(tx, ticket).await.map_err(Attempt::After)?;
        Ok(SelectionStored::Recorded(row))
    }

    async fn report_once(
        &self,
        op: &mut Option<OutcomeOp>,
        claim: Option<&IdempotencyClaim>,
        selection_id: Option<i64>,
        ticket: &WriteTicket,
    ) -> Result<Reported, Attempt> {
        let mut tx = self.begin().await.map_err(Attempt::Before)?;
        if let Some(c) = claim
            && let Some(previous) = idempotency_record(&mut tx, &c.key)
                .await
                .map_err(Attempt::Before)?
        {
            return Ok(Reported::KeyUsed(previous));
        }
        let selection = match selection_id {
            Some(id) => {
                let selection = selection_ref(&mut tx, id).await.map_err(Attempt::Before)?;
                // The selection's lock is the one a copy of this report held
                // until it committed: its key is visible now, so the copy is
                // answered with the first response instead of "already has
                // an outcome".
                if let Some(c) = claim
                    && let Some(previous) = idempotency_record(&mut tx, &c.key)
                        .await
                        .map_err(Attempt::Before)?
                {
                    return Ok(Reported::KeyUsed(previous));
                }
                selection
            }
            None => None,
        };
        let Some(OutcomeOp { mut plan, .. }) = op.take() else {
            return Err(Attempt::After(StoreError::Database(
                "the outcome plan ran already".into(),
            )));
        };
        let row = match guarded(|| plan.resolve(selection.as_ref())) {
            Ok(row) => row,
            // A refusal on a catalog another replica changed since may be
            // wrong (a model registered there meanwhile): plan again.
            Err(e) => {
                let moved = catalog_moved(&mut tx, plan.catalog_version())
                    .await
                    .map_err(Attempt::After)?;
                return Err(Attempt::After(if moved {
                    StoreError::CatalogMoved
                } else {
                    e
                }));
            }
        };
        let planned_on = plan.catalog_version();
        let created_at = now();
        let details = serde_json::to_string(&row.details)
            .map_err(|e| Attempt::After(StoreError::Corrupt(format!("details: {e}"))))?;
        let outcome_id: i64 = sqlx::query_scalar(
            "INSERT INTO outcomes (selection_id, action, mode, object_class, model_class, \
             model_id, success, robot_id, details, created_at) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10) RETURNING id",
        )
        .bind(row.selection_id)
        .bind(&row.action)
        .bind(&row.mode)
        .bind(&row.object_class)
        .bind(&row.model_class)
        .bind(row.model_id)
        .bind(row.success)
        .bind(&row.robot_id)
        .bind(details)
        .bind(&created_at)
        .fetch_one(&mut *tx)
        .await
        .map_err(|e| Attempt::After(classify(e)))?;
        let (s, f) = if row.success { (1i64, 0i64) } else { (0, 1) };
        let (successes, failures): (i64, i64) = sqlx::query_as(
            "INSERT INTO pair_counts (action, mode, object_class, model_class, lineage, \
             successes, failures) VALUES ($1, $2, $3, $4, $7, $5, $6) \
             ON CONFLICT (action, mode, object_class, model_class, lineage) DO UPDATE SET \
             successes = pair_counts.successes + excluded.successes, \
             failures = pair_counts.failures + excluded.failures \
             RETURNING successes, failures",
        )
        .bind(&row.action)
        .bind(&row.mode)
        .bind(&row.object_class)
        .bind(&row.model_class)
        .bind(s)
        .bind(f)
        .bind(row.lineage)
        .fetch_one(&mut *tx)
        .await
        .map_err(|e| Attempt::After(classify(e)))?;
        // After the pair's lock, for the reason given in `select_once`.
        if catalog_moved(&mut tx, planned_on)
            .await
            .map_err(Attempt::After)?
        {
            return Err(Attempt::After(StoreError::CatalogMoved));
        }
        let counts = Counts::new(successes.max(0) as u64, failures.max(0) as u64);
        let response = guarded(move || plan.render(outcome_id, &created_at, &row, counts))
            .map_err(Attempt::After)?;
        if let Some(c) = claim {
            let stored = sqlx::query(
                "INSERT INTO idempotency_keys (key, request_hash, outcome_id, response, \
                 created_at) VALUES ($1, $2, $3, $4, $5) ON CONFLICT (key) DO NOTHING",
            )
            .bind(&c.key)
            .bind(&c.request_hash)
            .bind(outcome_id)
            .bind(&response)
            .bind(now())
            .execute(&mut *tx)
            .await
            .map_err(|e| Attempt::After(classify(e)))?;
            if stored.rows_affected() == 0 {
                // Another replica stored the key (and its outcome) first:
                // undo this outcome and answer with the first one.
                return self
                    .key_used_after_conflict(tx, &c.key)
                    .await
                    .map(Reported::KeyUsed);
            }
        }
        commit(tx, ticket).await.map_err(Attempt::After)?;
        Ok(Reported::Recorded(response))
    }

    /// Rolls back a transaction whose key insert found the key taken, and
    /// reads what the key was used for (committed: the insert waited for it).
    async fn key_used_after_conflict(
        &self,
        tx: Transaction<'static, Postgres>,
        key: &str,
    ) -> Result<IdempotencyRecord, Attempt> {
        tx.rollback()
            .await
            .map_err(|e| Attempt::After(classify(e)))?;
        let mut conn = self
            .pool
            .acquire()
            .await
            .map_err(|e| Attempt::After(classify(e)))?;
        match idempotency_record(&mut conn, key)
            .await
            .map_err(Attempt::After)?
        {
            Some(first) => Ok(first),
            None => Err(Attempt::After(StoreError::Database(
                "an idempotency key vanished after a conflict".into(),
            ))),
        }
    }
}

/// Whether the catalog version is past the one a plan resolved on.
async fn catalog_moved(
    conn: &mut PgConnection,
    planned_on: Option<u64>,
) -> Result<bool, StoreError> {
    let Some(planned_on) = planned_on else {
        return Ok(false);
    };
    let version: i64 = sqlx::query_scalar("SELECT version FROM catalog_version WHERE id")
        .fetch_one(&mut *conn)
        .await
        .map_err(classify)?;
    Ok(u64::try_from(version).unwrap_or(0) > planned_on)
}

/// Commits a write, unless its request gave up first (then nothing is
/// stored, as the request's answer says). A failure of COMMIT itself
/// that is not the server's refusal (the connection broke while it was
/// under way) leaves the outcome unknown.
pub(crate) async fn commit(
    tx: Transaction<'static, Postgres>,
    ticket: &WriteTicket,
) -> Result<(), StoreError> {
    if !ticket.start() {
        // Dropping the transaction rolls it back.
        drop(tx);
        return Err(StoreError::Unavailable(
            "the request gave up before its write committed; nothing was stored".into(),
        ));
    }
    tx.commit().await.map_err(commit_failed)
}

/// The error of a failed COMMIT: the server's answer (a serialization
/// failure, a deferred constraint) means it rolled back; no answer means
/// it may have committed.
pub(crate) fn commit_failed(e: sqlx::Error) -> StoreError {
    match &e {
        sqlx::Error::Database(_) => classify(e),
        _ => StoreError::Unknown(format!("the connection failed during COMMIT: {e}")),
    }
}

/// How one attempt of a transaction failed: before its plan ran (it may
/// be tried again) or after (the plan is spent).
enum Attempt {
    Before(StoreError),
    After(StoreError),
}

/// Whether a failure is worth another attempt of the same transaction.
fn transient(e: &StoreError) -> bool {
    matches!(e, StoreError::Unavailable(_) | StoreError::Busy(_))
}

/// Sorts sqlx errors: transient ones (the server or network is gone, the
/// pool has no connection in time, a serialization failure or deadlock)
/// become [`StoreError::Unavailable`] or [`StoreError::Busy`], which the API
/// answers with 503; constraint errors as in SQLite.
pub(crate) fn classify(e: sqlx::Error) -> StoreError {
    match &e {
        sqlx::Error::Io(_)
        | sqlx::Error::Tls(_)
        | sqlx::Error::Protocol(_)
        | sqlx::Error::PoolTimedOut
        | sqlx::Error::PoolClosed
        | sqlx::Error::WorkerCrashed => StoreError::Unavailable(format!("the database: {e}")),
        sqlx::Error::Database(db) => match db.code().as_deref() {
            // serialization_failure, deadlock_detected
            Some("40001") | Some("40P01") => StoreError::Busy(db.message().to_string()),
            // admin_shutdown, crash_shutdown, cannot_connect_now
            Some("57P01") | Some("57P02") | Some("57P03") => {
                StoreError::Unavailable(db.message().to_string())
            }
            _ => StoreError::from(e),
        },
        _ => StoreError::from(e),
    }
}

impl Store for PgStore {
    fn select(&self, op: SelectionOp) -> BoxFuture<'_, Result<SelectionStored, StoreError>> {
        Box::pin(async move {
            let ticket = WriteTicket::current();
            let SelectionOp { claim, mut plan } = op;
            let target = match guarded(|| plan.target()) {
                Ok(target) => target,
                // As for a report: a refusal on a stale catalog is planned again.
                Err(e) => {
                    let mut conn = self.pool.acquire().await.map_err(classify)?;
                    if catalog_moved(&mut conn, plan.catalog_version()).await? {
                        return Err(StoreError::CatalogMoved);
                    }
                    return Err(e);
                }
            };
            let planned_on = plan.catalog_version();
            let mut plan = Some(plan);
            let mut attempt = 1;
            loop {
                match self
                    .select_once(&target, planned_on, claim.as_ref(), &ticket, &mut plan)
                    .await
                {
                    Ok(stored) => return Ok(stored),
                    Err(Attempt::Before(e)) if transient(&e) && attempt < ATTEMPTS => {
                        tracing::warn!(error = %e, attempt, "selection retried");
                        attempt += 1;
                    }
                    Err(Attempt::Before(e) | Attempt::After(e)) => return Err(e),
                }
            }
        })
    }

    fn report(&self, op: OutcomeOp) -> BoxFuture<'_, Result<Reported, StoreError>> {
        Box::pin(async move {
            let ticket = WriteTicket::current();
            let selection_id = op.plan.selection_id();
            let claim = op.claim.clone();
            let mut op = Some(op);
            let mut attempt = 1;
            loop {
                match self
                    .report_once(&mut op, claim.as_ref(), selection_id, &ticket)
                    .await
                {
                    Ok(r) => return Ok(r),
                    Err(Attempt::Before(e)) if transient(&e) && attempt < ATTEMPTS => {
                        tracing::warn!(error = %e, attempt, "outcome report retried");
                        attempt += 1;
                    }
                    Err(Attempt::Before(e) | Attempt::After(e)) => return Err(e),
                }
            }
        })
    }

    fn selection_response(&self, id: i64) -> BoxFuture<'_, Result<Option<String>, StoreError>> {
        Box::pin(async move {
            sqlx::query_scalar("SELECT response FROM selections WHERE id = $1")
                .bind(id)
                .fetch_optional(&self.pool)
                .await
                .map_err(classify)
        })
    }

    fn close(&self) -> BoxFuture<'_, ()> {
        Box::pin(PgStore::close(self))
    }

    fn ping(&self) -> BoxFuture<'_, bool> {
        Box::pin(async move {
            sqlx::query_scalar::<_, i32>("SELECT 1")
                .fetch_one(&self.pool)
                .await
                .is_ok()
        })
    }

    fn write_stats(&self) -> WriteStats {
        // No group commit here: every write is its own transaction.
        WriteStats::default()
    }
}

/// Locks the object's P_t row (creating it at t = 0 if missing) and reads
/// it, the counts if wanted, and the id of the selection.
async fn lock_object(
    conn: &mut PgConnection,
    key: &ObjectKey,
    needs_counts: bool,
) -> Result<(SuitabilityState, HashMap<String, ByLineage>, i64), StoreError> {
    // The row must exist for FOR UPDATE to lock anything; two replicas
    // creating it at once both succeed (DO NOTHING), then queue on the lock.
    sqlx::query(
        "INSERT INTO suitability_state (action, mode, object_class, t, log_p, updated_at) \
         VALUES ($1, $2, $3, 0, '[]', $4) ON CONFLICT (action, mode, object_class) DO NOTHING",
    )
    .bind(&key.action)
    .bind(&key.mode)
    .bind(&key.object_class)
    .bind(now())
    .execute(&mut *conn)
    .await
    .map_err(classify)?;
    let (t, log_p, id): (i64, String, i64) = sqlx::query_as(
        "SELECT t, log_p, nextval('selections_id_seq') FROM suitability_state \
         WHERE action = $1 AND mode = $2 AND object_class = $3 FOR UPDATE",
    )
    .bind(&key.action)
    .bind(&key.mode)
    .bind(&key.object_class)
    .fetch_one(&mut *conn)
    .await
    .map_err(classify)?;
    let state = SuitabilityState {
        t: t.max(0) as u64,
        log_p: serde_json::from_str(&log_p)
            .map_err(|e| StoreError::Corrupt(format!("suitability_state.log_p: {e}")))?,
    };
    let mut counts = HashMap::new();
    if needs_counts {
        let rows: Vec<(String, i64, i64, i64)> = sqlx::query_as(
            "SELECT model_class, lineage, successes, failures FROM pair_counts \
             WHERE action = $1 AND mode = $2 AND object_class = $3",
        )
        .bind(&key.action)
        .bind(&key.mode)
        .bind(&key.object_class)
        .fetch_all(&mut *conn)
        .await
        .map_err(classify)?;
        counts = super::by_lineage(
            rows.into_iter()
                .map(|(m, l, s, f)| (m, l, Counts::new(s.max(0) as u64, f.max(0) as u64))),
        );
    }
    Ok((state, counts, id))
}

async fn insert_selection(
    conn: &mut PgConnection,
    id: i64,
    key: &ObjectKey,
    row: &SelectionRow,
) -> Result<(), StoreError> {
    sqlx::query(
        "INSERT INTO selections (id, action, mode, object_class, robot_id, decision, model_id, \
         model_class, t, policy, propensity, propensity_method, response, created_at) \
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14)",
    )
    .bind(id)
    .bind(&key.action)
    .bind(&key.mode)
    .bind(&key.object_class)
    .bind(&row.robot_id)
    .bind(row.decision.as_str())
    .bind(row.model_id)
    .bind(&row.model_class)
    .bind(i64::try_from(row.t).unwrap_or(i64::MAX))
    .bind(row.policy.to_string())
    .bind(row.propensity.value)
    .bind(row.propensity.method.as_str())
    .bind(&row.response)
    .bind(&row.created_at)
    .execute(&mut *conn)
    .await
    .map_err(classify)?;
    Ok(())
}

async fn put_state(
    conn: &mut PgConnection,
    key: &ObjectKey,
    state: &SuitabilityState,
) -> Result<(), StoreError> {
    let log_p = serde_json::to_string(&state.log_p)
        .map_err(|e| StoreError::Corrupt(format!("log_p: {e}")))?;
    sqlx::query(
        "UPDATE suitability_state SET t = $4, log_p = $5, updated_at = $6 \
         WHERE action = $1 AND mode = $2 AND object_class = $3",
    )
    .bind(&key.action)
    .bind(&key.mode)
    .bind(&key.object_class)
    .bind(i64::try_from(state.t).unwrap_or(i64::MAX))
    .bind(log_p)
    .bind(now())
    .execute(&mut *conn)
    .await
    .map_err(classify)?;
    Ok(())
}

/// The selection an outcome names, locked so that a second report for it
/// waits for the first and then sees its outcome.
async fn selection_ref(
    conn: &mut PgConnection,
    id: i64,
) -> Result<Option<SelectionRef>, StoreError> {
    let locked: Option<i64> =
        sqlx::query_scalar("SELECT id FROM selections WHERE id = $1 FOR UPDATE")
            .bind(id)
            .fetch_optional(&mut *conn)
            .await
            .map_err(classify)?;
    if locked.is_none() {
        return Ok(None);
    }
    // A new statement, so in READ COMMITTED it sees an outcome committed
    // while this transaction waited for the lock.
    let row: Option<SelectionRefRow> = sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT {SELECTION_REF_COLUMNS} FROM selections s \
         LEFT JOIN outcomes o ON o.selection_id = s.id WHERE s.id = $1"
    )))
    .bind(id)
    .fetch_optional(&mut *conn)
    .await
    .map_err(classify)?;
    row.map(SelectionRef::try_from).transpose()
}

async fn idempotency_record(
    conn: &mut PgConnection,
    key: &str,
) -> Result<Option<IdempotencyRecord>, StoreError> {
    let row: Option<IdempotencyRow> = sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT {IDEMPOTENCY_COLUMNS} FROM idempotency_keys k \
         LEFT JOIN selections s ON s.id = k.selection_id WHERE k.key = $1"
    )))
    .bind(key)
    .fetch_optional(&mut *conn)
    .await
    .map_err(classify)?;
    row.map(IdempotencyRecord::try_from).transpose()
}
