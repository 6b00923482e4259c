//! Group commit: one thread plans queued selections and outcomes in
//! batches, another commits them, one transaction and one fsync per batch.
//!
//! Inside a batch the operations run in arrival order against state the
//! writer keeps in memory (P_t and pair counts per object, loaded on a miss;
//! the next ids), so two selections of one object see each other's P_t and
//! an operation that fails is refused before it writes anything: it does
//! not undo the others. The rows of the whole batch are then written in one
//! transaction, and each request is answered once the commit is durable.
//!
//! The two stages overlap. While the committer writes and fsyncs batch N,
//! the planner keeps batch N + 1 open and plans each operation as it
//! arrives; the moment N is done, N + 1 goes to the committer whole. (A
//! batch that was closed when its predecessor began, as an earlier version
//! did, caught only what had arrived by then: the rest waited a whole
//! period more, and the committer sat idle while they arrived.) Its lookups
//! (selections being reported, idempotency keys, objects not cached) go to
//! a read connection of its own, which cannot see batch N yet; what batch N
//! claimed (a selection's outcome, a key) stays in an overlay until N is
//! durable. A batch that fails to commit fails the batch planned on it (a
//! generation); the planner then forgets its memory and reloads. The memory
//! is only a cache of committed rows plus the batches in flight. A commit
//! by another process (seen in `data_version`) fails the batch planned on
//! stale state, which is then retried by its caller.
//!
//! Both stages drive their SQLite connections directly on their own
//! threads (sql.rs), not through sqlx's worker threads.
//!
//! Catalog changes and batches exclude each other through a gate: a batch
//! holds it shared from when it opens, before its plans take their catalog
//! snapshot, until its commit; a change holds it exclusively from before
//! its write until its catalog swap. A plan therefore sees every committed
//! change, and no change commits between a batch's plans and its commit. A
//! waiting change is let in before the next batch opens (the gate is fair),
//! so load does not starve it.

use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use std::path::PathBuf;

use rusqlite::Connection;
use sqlx::SqlitePool;
use tokio::sync::{OwnedRwLockReadGuard, OwnedSemaphorePermit, RwLock, Semaphore, mpsc, oneshot};

use super::super::ticket::AbandonOnDrop;
use super::super::{
    ByLineage, IdempotencyClaim, IdempotencyRecord, KeyUse, ObjectKey, OutcomeOp, OutcomeRow,
    Reported, SelectionOp, SelectionRef, SelectionRow, SelectionStored, StoreError, WriteStats,
    WriteTicket, guarded, now,
};
use crate::suitability::SuitabilityState;

mod sql;

/// Batch settings.
#[derive(Debug, Clone, Copy)]
pub struct WriterConfig {
    /// Most operations per batch (1: no batching).
    pub batch_max: usize,
    /// Longest wait for more operations once one is queued.
    pub batch_wait: Duration,
    /// Operations that may wait; past this a write is refused as busy.
    pub queue: usize,
}

impl Default for WriterConfig {
    fn default() -> Self {
        WriterConfig {
            batch_max: 256,
            batch_wait: Duration::ZERO,
            queue: 4096,
        }
    }
}

/// Upper bounds of the batch-size histogram.
const BATCH_BUCKETS: [u64; 10] = [1, 2, 4, 8, 16, 32, 64, 128, 256, 1024];

/// Objects whose P_t and counts stay cached; past this the cache is dropped
/// after a commit, so memory stays bounded by the settings, not the data.
const MAX_CACHED_OBJECTS: usize = 100_000;

#[derive(Debug, Default)]
pub(super) struct Stats {
    buckets: [AtomicU64; BATCH_BUCKETS.len() + 1],
    batches: AtomicU64,
    operations: AtomicU64,
}

impl Stats {
    fn observe(&self, size: usize) {
        let size = size as u64;
        let i = BATCH_BUCKETS
            .iter()
            .position(|b| size <= *b)
            .unwrap_or(BATCH_BUCKETS.len());
        self.buckets[i].fetch_add(1, Ordering::Relaxed);
        self.batches.fetch_add(1, Ordering::Relaxed);
        self.operations.fetch_add(size, Ordering::Relaxed);
    }

    pub(super) fn snapshot(&self) -> WriteStats {
        let mut cumulative = 0;
        let batch_sizes = BATCH_BUCKETS
            .iter()
            .enumerate()
            .map(|(i, le)| {
                cumulative += self.buckets[i].load(Ordering::Relaxed);
                (*le, cumulative)
            })
            .collect();
        WriteStats {
            batch_sizes,
            batches: self.batches.load(Ordering::Relaxed),
            operations: self.operations.load(Ordering::Relaxed),
        }
    }
}

pub(super) enum Op {
    Select {
        op: SelectionOp,
        reply: oneshot::Sender<Result<SelectionStored, StoreError>>,
    },
    Report {
        op: OutcomeOp,
        reply: oneshot::Sender<Result<Reported, StoreError>>,
    },
}

impl Op {
    /// Whether the caller stopped waiting for the answer.
    fn abandoned(&self) -> bool {
        match self {
            Op::Select { reply, .. } => reply.is_closed(),
            Op::Report { reply, .. } => reply.is_closed(),
        }
    }

    fn claim(&self) -> Option<&IdempotencyClaim> {
        match self {
            Op::Select { op, .. } => op.claim.as_ref(),
            Op::Report { op, .. } => op.claim.as_ref(),
        }
    }
}

/// The sending side; cheap to clone.
#[derive(Debug, Clone)]
pub(super) struct Handle {
    tx: mpsc::Sender<Queued>,
    /// Places in the queue: operations waiting, in the channel or planned
    /// into the open batch.
    admit: Arc<Semaphore>,
    pub(super) stats: Arc<Stats>,
}

impl Handle {
    /// Starts the planner and the committer, each on a thread of its own.
    ///
    /// On the request runtime each stage would wait behind the request
    /// tasks queued on the same workers, which made batches take several
    /// times their own work under load. On threads of their own both run
    /// as soon as there is work, and the planner's CPU work overlaps the
    /// committer's fsync. A third thread runs the background checkpoints.
    /// The threads end when the last [`Handle`] is dropped.
    pub(super) fn spawn(
        pool: SqlitePool,
        gate: Arc<Gate>,
        config: WriterConfig,
    ) -> Result<Handle, StoreError> {
        let (tx, rx) = mpsc::channel(config.queue.max(1));
        let admit = Arc::new(Semaphore::new(config.queue.max(1)));
        let stats = Arc::new(Stats::default());
        // The writer's connections are its own (sql.rs); the pool is only
        // where the file's name comes from, and it stays with the catalog.
        let path = pool.connect_options().get_filename().to_path_buf();
        // The planner hands a batch over only once the one before it is
        // done, so one message at a time is enough.
        let (to_commit, commits) = mpsc::channel(1);
        let (done, results) = mpsc::unbounded_channel();
        let writer = Writer {
            path: path.clone(),
            lookups: None,
            config,
            stats: Arc::clone(&stats),
            cache: Cache::default(),
            next: None,
            overlay: Overlay::default(),
            generation: 0,
            seq: 0,
            in_flight: 0,
            changes_seen: gate.changes(),
            gate,
            to_commit,
            results,
        };
        let mut conn = sql::open(&path, false)?;
        let wal_frames = Arc::new(std::sync::atomic::AtomicI64::new(0));
        sql::count_wal_frames(&mut conn, Arc::clone(&wal_frames))?;
        let committer = Committer {
            conn,
            wal_frames,
            done,
            poisoned: None,
            data_version: None,
        };
        let unavailable = |e: std::io::Error| {
            StoreError::Unavailable(format!("cannot start the writer threads: {e}"))
        };
        let runtime = || {
            tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .map_err(unavailable)
        };
        let planner_rt = runtime()?;
        // A wake-up for the checkpointer; one pending is enough.
        let (checkpoints, wake) = std::sync::mpsc::sync_channel(1);
        let checkpoint_conn = sql::open(&path, false)?;
        std::thread::Builder::new()
            .name("suitgraph-checkpoint".into())
            .spawn(move || checkpointer(&checkpoint_conn, &wake))
            .map_err(unavailable)?;
        std::thread::Builder::new()
            .name("suitgraph-commit".into())
            .spawn(move || committer.run(commits, &checkpoints))
            .map_err(unavailable)?;
        std::thread::Builder::new()
            .name("suitgraph-writer".into())
            .spawn(move || planner_rt.block_on(writer.run(rx)))
            .map_err(unavailable)?;
        Ok(Handle { tx, admit, stats })
    }

    /// Queues an operation under the caller's [`WriteTicket`] and waits for
    /// its answer. The planner claims the ticket before it plans the
    /// operation; a caller that gives it up first (its deadline) or goes
    /// away (dropping this future gives it up) finds it skipped.
    pub(super) async fn submit<T>(
        &self,
        make: impl FnOnce(oneshot::Sender<Result<T, StoreError>>) -> Op,
    ) -> Result<T, StoreError> {
        let admitted = Arc::clone(&self.admit)
            .try_acquire_owned()
            .map_err(|_| StoreError::Busy("the write queue is full".into()))?;
        let (reply, answer) = oneshot::channel();
        let ticket = WriteTicket::current();
        let _gone = AbandonOnDrop(ticket.clone());
        let queued = Queued {
            op: make(reply),
            ticket,
            admitted,
        };
        self.tx.try_send(queued).map_err(|e| match e {
            mpsc::error::TrySendError::Full(_) => {
                StoreError::Busy("the write queue is full".into())
            }
            mpsc::error::TrySendError::Closed(_) => {
                StoreError::Unavailable("the writer has stopped".into())
            }
        })?;
        answer
            .await
            .map_err(|_| StoreError::Unavailable("the writer stopped before answering".into()))?
    }
}

/// What a catalog change and the writer's batches exclude each other with.
#[derive(Debug, Default)]
pub(super) struct Gate {
    lock: Arc<RwLock<()>>,
    /// Catalog changes committed: a change may rewrite stored experience
    /// (an ontology upload's IRI mapping), so the writer forgets its memory
    /// when this moves.
    changes: AtomicU64,
}

impl Gate {
    /// Held by a catalog change from before its write until after its swap.
    pub(super) async fn exclusive(&self) -> tokio::sync::OwnedRwLockWriteGuard<()> {
        Arc::clone(&self.lock).write_owned().await
    }

    async fn shared(&self) -> OwnedRwLockReadGuard<()> {
        Arc::clone(&self.lock).read_owned().await
    }

    /// Called by a change after its commit, while it holds the gate.
    pub(super) fn committed(&self) {
        self.changes.fetch_add(1, Ordering::AcqRel);
    }

    fn changes(&self) -> u64 {
        self.changes.load(Ordering::Acquire)
    }
}

/// P_t and pair counts of one object, as committed plus the batches in flight.
#[derive(Debug, Default)]
struct ObjectState {
    state: SuitabilityState,
    /// By model class IRI, per lineage.
    counts: HashMap<String, ByLineage>,
}

/// Committed state the writer remembers between batches.
#[derive(Debug, Default)]
struct Cache {
    objects: HashMap<ObjectKey, ObjectState>,
}

/// What batches not yet durable claimed, which the lookup connection
/// cannot see yet; each entry carries its batch's number.
#[derive(Debug, Default)]
struct Overlay {
    /// Selection id -> the outcome reported for it.
    outcomes: HashMap<i64, (i64, u64)>,
    keys: HashMap<String, (IdempotencyRecord, u64)>,
}

impl Overlay {
    /// Batch `seq` is durable: its rows are visible to lookups now.
    fn durable(&mut self, seq: u64) {
        self.outcomes.retain(|_, (_, s)| *s > seq);
        self.keys.retain(|_, (_, s)| *s > seq);
    }
}

/// The planning stage: runs on the writer thread.
struct Writer {
    /// The database file.
    path: PathBuf,
    /// Reads of committed rows, beside the committer's connection.
    lookups: Option<Connection>,
    config: WriterConfig,
    stats: Arc<Stats>,
    cache: Cache,
    /// The ids the next selection and outcome get; `None` until read from
    /// the database with nothing in flight.
    next: Option<(i64, i64)>,
    overlay: Overlay,
    /// Bumped when a batch fails to commit: batches of an older generation
    /// were planned on state that never became durable.
    generation: u64,
    /// Number of the next batch.
    seq: u64,
    /// Batches sent to the committer and not yet reported back.
    in_flight: usize,
    gate: Arc<Gate>,
    changes_seen: u64,
    to_commit: mpsc::Sender<ToCommitter>,
    results: mpsc::UnboundedReceiver<Committed>,
}

enum ToCommitter {
    Commit(Box<Commit>),
    /// Whether another process committed since the committer last looked.
    Check(oneshot::Sender<Result<bool, StoreError>>),
}

/// A planned batch on its way to be committed.
struct Commit {
    generation: u64,
    seq: u64,
    rows: Rows,
    pending: Vec<Pending>,
    /// Keeps catalog changes out until this batch is durable.
    gate: OwnedRwLockReadGuard<()>,
}

/// The batch being planned while the one before it commits.
struct Open {
    generation: u64,
    seq: u64,
    /// When it goes to the committer at the latest: `batch_wait` after it
    /// opened, or sooner when an operation's caller gives up sooner (the
    /// wait for company must not make a request miss its deadline).
    due: tokio::time::Instant,
    /// Operations taken in, refused ones included.
    ops: usize,
    rows: Rows,
    pending: Vec<Pending>,
    /// Taken when the batch opens, before its plans read the catalog.
    gate: OwnedRwLockReadGuard<()>,
    /// The queue places of its operations, given back when it is handed over.
    admitted: Vec<OwnedSemaphorePermit>,
}

/// An operation in the queue, with its place in the queue's bound.
pub(super) struct Queued {
    pub(super) op: Op,
    /// Its caller's claim on the point of no return.
    pub(super) ticket: WriteTicket,
    /// Held until the operation's batch goes to the committer: operations
    /// planned into the open batch still count as waiting.
    pub(super) admitted: OwnedSemaphorePermit,
}

/// What became of a [`Commit`].
struct Committed {
    generation: u64,
    seq: u64,
    durable: bool,
}

/// An answer held back until the batch is durable; indexes point into
/// [`Rows`].
enum Pending {
    Select(oneshot::Sender<Result<SelectionStored, StoreError>>, usize),
    SelectKeyUsed(
        oneshot::Sender<Result<SelectionStored, StoreError>>,
        IdempotencyRecord,
    ),
    Recorded(oneshot::Sender<Result<Reported, StoreError>>, usize),
    KeyUsed(
        oneshot::Sender<Result<Reported, StoreError>>,
        IdempotencyRecord,
    ),
}

/// A stored outcome of this batch: id, created_at, row, response.
type NewOutcome = (i64, String, OutcomeRow, String);

/// The rows of one batch, written after every operation ran.
#[derive(Default)]
struct Rows {
    selections: Vec<(i64, ObjectKey, SelectionRow)>,
    dirty_states: Vec<ObjectKey>,
    /// The dirty states, serialised: (key, log_p JSON, t).
    states: Vec<(ObjectKey, String, i64)>,
    outcomes: Vec<NewOutcome>,
    /// (key, model class, lineage) -> (successes, failures) added by this
    /// batch.
    count_deltas: HashMap<(ObjectKey, String, i64), (i64, i64)>,
    /// Claimed keys with the index of their outcome.
    keys: Vec<(IdempotencyClaim, usize)>,
    /// Claimed keys with the index of their selection.
    selection_keys: Vec<(IdempotencyClaim, usize)>,
}

impl Rows {
    fn is_empty(&self) -> bool {
        self.selections.is_empty() && self.outcomes.is_empty() && self.states.is_empty()
    }

    /// About how many bytes the rows add to the database: the documents,
    /// which are most of it, with an outcome's counted for its row and the
    /// key's copy.
    fn bytes(&self) -> usize {
        let selections: usize = self
            .selections
            .iter()
            .map(|(_, _, r)| r.response.len())
            .sum();
        let outcomes: usize = self.outcomes.iter().map(|(_, _, _, r)| 2 * r.len()).sum();
        selections + outcomes
    }

    /// Answers every held-back request once the batch is durable.
    fn answer(self, pending: Vec<Pending>) {
        let mut selections: Vec<Option<SelectionRow>> = self
            .selections
            .into_iter()
            .map(|(_, _, row)| Some(row))
            .collect();
        let mut outcomes: Vec<Option<String>> = self
            .outcomes
            .into_iter()
            .map(|(_, _, _, response)| Some(response))
            .collect();
        for p in pending {
            match p {
                Pending::Select(reply, i) => {
                    let answer = selections
                        .get_mut(i)
                        .and_then(Option::take)
                        .map(SelectionStored::Recorded)
                        .ok_or_else(lost);
                    let _ = reply.send(answer);
                }
                Pending::SelectKeyUsed(reply, record) => {
                    let _ = reply.send(Ok(SelectionStored::KeyUsed(record)));
                }
                Pending::Recorded(reply, i) => {
                    let answer = outcomes
                        .get_mut(i)
                        .and_then(Option::take)
                        .map(Reported::Recorded)
                        .ok_or_else(lost);
                    let _ = reply.send(answer);
                }
                Pending::KeyUsed(reply, record) => {
                    let _ = reply.send(Ok(Reported::KeyUsed(record)));
                }
            }
        }
    }
}

fn planned_on_failure() -> StoreError {
    StoreError::Unavailable("an earlier write this one was planned on failed to commit".into())
}

/// Sleeps until `at`; never, without one.
async fn sleep_until(at: Option<tokio::time::Instant>) {
    match at {
        Some(at) => tokio::time::sleep_until(at).await,
        None => std::future::pending().await,
    }
}

fn lost() -> StoreError {
    StoreError::Database("the writer lost an answer of its batch".into())
}

impl Writer {
    async fn run(mut self, mut rx: mpsc::Receiver<Queued>) {
        let max = self.config.batch_max.max(1);
        let mut incoming = Vec::with_capacity(max);
        let mut open: Option<Open> = None;
        let mut closed = false;
        loop {
            // The committer is free: the open batch goes now, unless it may
            // still wait for company.
            if self.in_flight == 0
                && let Some(o) = open.take()
            {
                let due = o.ops >= max || closed || tokio::time::Instant::now() >= o.due;
                if due {
                    self.hand_over(o).await;
                    continue;
                }
                open = Some(o);
            }
            if closed && open.is_none() {
                break;
            }
            let room = open.as_ref().map_or(max, |o| max.saturating_sub(o.ops));
            let wait_until = open.as_ref().filter(|_| self.in_flight == 0).map(|o| o.due);
            tokio::select! {
                biased;
                r = self.results.recv(), if self.in_flight > 0 => {
                    self.settle(r);
                    if open.as_ref().is_some_and(|o| o.generation != self.generation) {
                        // Planned on state that will never be durable.
                        if let Some(o) = open.take() {
                            fail_pending(o.pending, &planned_on_failure());
                        }
                    }
                }
                () = sleep_until(wait_until), if wait_until.is_some() => {}
                op = rx.recv(), if room > 0 && !closed => {
                    let Some(first) = op else {
                        closed = true;
                        continue;
                    };
                    incoming.push(first);
                    while incoming.len() < room {
                        match rx.try_recv() {
                            Ok(op) => incoming.push(op),
                            Err(_) => break,
                        }
                    }
                    if open.is_none() {
                        match self.open().await {
                            Ok(o) => open = Some(o),
                            Err(e) => {
                                fail_all(incoming.drain(..).map(|q| q.op), &e);
                                continue;
                            }
                        }
                    }
                    if let Some(o) = open.as_mut() {
                        o.ops += incoming.len();
                        if let Err(e) = self.plan(o, &mut incoming) {
                            // Part of the batch may have changed the memory,
                            // and the lookup connection may be what failed:
                            // both start afresh.
                            self.forget();
                            fail_all(incoming.drain(..).map(|q| q.op), &e);
                            if let Some(o) = open.take() {
                                fail_pending(o.pending, &e);
                            }
                        }
                    }
                    incoming.clear();
                }
            }
        }
    }

    /// Takes in one report of the committer.
    fn settle(&mut self, result: Option<Committed>) {
        let Some(r) = result else {
            // The committer is gone; sending to it fails from now on.
            self.in_flight = 0;
            return;
        };
        self.in_flight = self.in_flight.saturating_sub(1);
        if r.durable {
            self.overlay.durable(r.seq);
        } else if r.generation == self.generation {
            self.forget();
        }
    }

    /// Drops everything planned on state that may not be durable.
    fn forget(&mut self) {
        self.generation += 1;
        self.cache = Cache::default();
        self.next = None;
        self.overlay = Overlay::default();
    }

    /// Waits until every batch sent is durable or failed.
    async fn drain(&mut self) {
        while self.in_flight > 0 {
            let r = self.results.recv().await;
            self.settle(r);
        }
    }

    /// Starts a batch: takes the gate, and makes sure the memory it is
    /// planned on is not behind the file.
    async fn open(&mut self) -> Result<Open, StoreError> {
        let gate = self.gate.shared().await;
        while let Ok(r) = self.results.try_recv() {
            self.settle(Some(r));
        }
        let changes = self.gate.changes();
        if changes != self.changes_seen {
            // A catalog change may have rewritten stored experience; the
            // gate is held, so none commits while this batch reloads.
            self.drain().await;
            self.forget();
            self.changes_seen = changes;
        }
        if self.cache.objects.len() > MAX_CACHED_OBJECTS {
            // Batches in flight keep their objects' state only here.
            self.drain().await;
            self.cache.objects.clear();
        }
        if self.next.is_none() {
            // The ids come from committed rows: only with nothing in flight.
            self.drain().await;
        }
        if self.in_flight == 0 {
            // Nothing of ours is uncommitted, so a commit the write
            // connection has not seen is another process's: what is
            // remembered may be behind the file. Under load, a batch in
            // flight, the committer finds it at its next transaction.
            let (reply, answer) = oneshot::channel();
            let stopped = || StoreError::Unavailable("the committer has stopped".into());
            let changed = match self.to_commit.send(ToCommitter::Check(reply)).await {
                Ok(()) => answer.await.unwrap_or_else(|_| Err(stopped())),
                Err(_) => Err(stopped()),
            }?;
            if changed {
                self.forget();
            }
        }
        if self.lookups.is_none() {
            self.lookups = Some(sql::open(&self.path, true)?);
        }
        if self.next.is_none()
            && let Some(conn) = self.lookups.as_ref()
        {
            self.next = Some(sql::next_ids(conn)?);
        }
        let seq = self.seq;
        self.seq += 1;
        Ok(Open {
            generation: self.generation,
            seq,
            due: tokio::time::Instant::now() + self.config.batch_wait,
            ops: 0,
            rows: Rows::default(),
            pending: Vec::new(),
            gate,
            admitted: Vec::new(),
        })
    }

    /// Plans operations into the open batch as they arrive.
    fn plan(&mut self, open: &mut Open, incoming: &mut Vec<Queued>) -> Result<(), StoreError> {
        // The connection is put back only after a plan without error: one
        // that failed may be what failed.
        let conn = self
            .lookups
            .take()
            .ok_or_else(|| StoreError::Database("the writer lost its lookup connection".into()))?;
        let mut ops = Vec::with_capacity(incoming.len());
        for q in incoming.drain(..) {
            if let Some(deadline) = q.ticket.deadline() {
                open.due = open.due.min(tokio::time::Instant::from_std(deadline));
            }
            open.admitted.push(q.admitted);
            ops.push((q.op, q.ticket));
        }
        self.apply(&conn, open.seq, &mut ops, &mut open.rows, &mut open.pending)?;
        self.lookups = Some(conn);
        Ok(())
    }

    /// Hands the open batch to the committer, which is free.
    async fn hand_over(&mut self, mut open: Open) {
        self.stats.observe(open.ops);
        if let Err(e) = self.serialise_states(&mut open.rows) {
            self.forget();
            fail_pending(open.pending, &e);
            return;
        }
        let commit = Commit {
            generation: open.generation,
            seq: open.seq,
            rows: open.rows,
            pending: open.pending,
            gate: open.gate,
        };
        match self
            .to_commit
            .send(ToCommitter::Commit(Box::new(commit)))
            .await
        {
            Ok(()) => self.in_flight += 1,
            Err(mpsc::error::SendError(ToCommitter::Commit(c))) => {
                fail_pending(
                    c.pending,
                    &StoreError::Unavailable("the committer has stopped".into()),
                );
                self.forget();
            }
            Err(mpsc::error::SendError(ToCommitter::Check(_))) => self.forget(),
        }
    }

    /// Runs every operation of the batch in order and collects its rows.
    /// Operations refused on their own are answered at once; the others
    /// come back to be answered after the commit.
    fn apply(
        &mut self,
        conn: &Connection,
        seq: u64,
        batch: &mut Vec<(Op, WriteTicket)>,
        rows: &mut Rows,
        pending: &mut Vec<Pending>,
    ) -> Result<(), StoreError> {
        let (mut next_selection, mut next_outcome) = self
            .next
            .ok_or_else(|| StoreError::Database("the writer lost its next ids".into()))?;

        // Everything the reports of this batch look up, in two queries.
        let wanted: Vec<i64> = batch
            .iter()
            .filter_map(|(op, _)| match op {
                Op::Report { op, .. } => op.plan.selection_id(),
                Op::Select { .. } => None,
            })
            .collect();
        let mut selections = sql::selection_refs(conn, &wanted)?;
        let claimed: Vec<&str> = batch
            .iter()
            .filter_map(|(op, _)| op.claim().map(|c| c.key.as_str()))
            .collect();
        let mut keys = sql::idempotency_records(conn, &claimed)?;
        // What the batches in flight claimed, not yet visible to `conn`.
        for (id, s) in selections.iter_mut() {
            if let Some((outcome, _)) = self.overlay.outcomes.get(id) {
                s.outcome_id = Some(*outcome);
            }
        }
        for key in claimed {
            if !keys.contains_key(key)
                && let Some((record, _)) = self.overlay.keys.get(key)
            {
                keys.insert(key.to_string(), record.clone());
            }
        }

        for (op, ticket) in batch.drain(..) {
            // A caller that has gone (its request timed out or was dropped
            // while queued) gets no answer, so nothing of it is stored: it
            // would otherwise commit a write no one was told about. The
            // ticket makes it race-free: from here on the caller cannot
            // give up and be told that nothing was stored.
            if op.abandoned() || !ticket.start() {
                tracing::debug!("a queued write was skipped: its caller had gone");
                continue;
            }
            match op {
                Op::Select { op, reply } => {
                    let SelectionOp { claim, mut plan } = op;
                    if let Some(c) = &claim
                        && let Some(previous) = keys.get(&c.key)
                    {
                        pending.push(Pending::SelectKeyUsed(reply, previous.clone()));
                        continue;
                    }
                    let target = match guarded(|| plan.target()) {
                        Ok(t) => t,
                        Err(e) => {
                            let _ = reply.send(Err(e));
                            continue;
                        }
                    };
                    let object = match self.object(conn, &target.key) {
                        Ok(o) => o,
                        Err(e) => {
                            let _ = reply.send(Err(e));
                            continue;
                        }
                    };
                    let empty = HashMap::new();
                    let counts = if target.needs_counts {
                        &object.counts
                    } else {
                        &empty
                    };
                    match guarded(|| plan.decide(next_selection, &object.state, counts)) {
                        Ok(decided) => {
                            if let Some(next) = decided.next {
                                object.state = next;
                                rows.dirty_states.push(target.key.clone());
                            }
                            let row = decided.row;
                            let id = next_selection;
                            next_selection += 1;
                            // Only a report naming this id (not yet answered
                            // to anyone) can look it up within the batch.
                            if wanted.contains(&id) {
                                selections.insert(
                                    id,
                                    SelectionRef {
                                        id,
                                        action: target.key.action.clone(),
                                        mode: target.key.mode.clone(),
                                        object_class: target.key.object_class.clone(),
                                        robot_id: row.robot_id.clone(),
                                        decision: row.decision,
                                        model_id: row.model_id,
                                        model_class: row.model_class.clone(),
                                        outcome_id: None,
                                    },
                                );
                            }
                            if let Some(c) = claim {
                                let record = IdempotencyRecord {
                                    key: c.key.clone(),
                                    request_hash: c.request_hash.clone(),
                                    used_for: KeyUse::Selection(id),
                                    response: row.response.clone(),
                                    created_at: row.created_at.clone(),
                                };
                                self.overlay
                                    .keys
                                    .insert(c.key.clone(), (record.clone(), seq));
                                keys.insert(c.key.clone(), record);
                                rows.selection_keys.push((c, rows.selections.len()));
                            }
                            pending.push(Pending::Select(reply, rows.selections.len()));
                            rows.selections.push((id, target.key, row));
                        }
                        Err(e) => {
                            let _ = reply.send(Err(e));
                        }
                    }
                }
                Op::Report { op, reply } => {
                    let OutcomeOp { claim, mut plan } = op;
                    if let Some(c) = &claim
                        && let Some(previous) = keys.get(&c.key)
                    {
                        pending.push(Pending::KeyUsed(reply, previous.clone()));
                        continue;
                    }
                    let selection = plan.selection_id().and_then(|id| selections.get(&id));
                    let row = match guarded(|| plan.resolve(selection)) {
                        Ok(row) => row,
                        Err(e) => {
                            let _ = reply.send(Err(e));
                            continue;
                        }
                    };
                    let key = ObjectKey {
                        action: row.action.clone(),
                        mode: row.mode.clone(),
                        object_class: row.object_class.clone(),
                    };
                    let object = match self.object(conn, &key) {
                        Ok(o) => o,
                        Err(e) => {
                            let _ = reply.send(Err(e));
                            continue;
                        }
                    };
                    let mut pair = object
                        .counts
                        .get(&row.model_class)
                        .cloned()
                        .unwrap_or_default();
                    let counts = pair.record(row.lineage, row.success);
                    let id = next_outcome;
                    let created_at = now();
                    let response = match guarded(|| plan.render(id, &created_at, &row, counts)) {
                        Ok(text) => text,
                        Err(e) => {
                            let _ = reply.send(Err(e));
                            continue;
                        }
                    };
                    // Committed to the batch from here on.
                    next_outcome += 1;
                    object.counts.insert(row.model_class.clone(), pair);
                    let delta = rows
                        .count_deltas
                        .entry((key, row.model_class.clone(), row.lineage))
                        .or_default();
                    if row.success {
                        delta.0 += 1;
                    } else {
                        delta.1 += 1;
                    }
                    if let Some(selection) = row.selection_id {
                        if let Some(s) = selections.get_mut(&selection) {
                            s.outcome_id = Some(id);
                        }
                        self.overlay.outcomes.insert(selection, (id, seq));
                    }
                    if let Some(c) = claim {
                        let record = IdempotencyRecord {
                            key: c.key.clone(),
                            request_hash: c.request_hash.clone(),
                            used_for: KeyUse::Outcome(id),
                            response: response.clone(),
                            created_at: created_at.clone(),
                        };
                        self.overlay
                            .keys
                            .insert(c.key.clone(), (record.clone(), seq));
                        keys.insert(c.key.clone(), record);
                        rows.keys.push((c, rows.outcomes.len()));
                    }
                    pending.push(Pending::Recorded(reply, rows.outcomes.len()));
                    rows.outcomes.push((id, created_at, row, response));
                }
            }
        }
        self.next = Some((next_selection, next_outcome));
        Ok(())
    }

    /// The P_t rows of the batch, from the memory as the batch left it: the
    /// batch is complete, and the next one starts after it.
    fn serialise_states(&self, rows: &mut Rows) -> Result<(), StoreError> {
        let mut seen = std::collections::HashSet::new();
        for key in &rows.dirty_states {
            if !seen.insert(key) {
                continue;
            }
            let Some(object) = self.cache.objects.get(key) else {
                return Err(StoreError::Database(
                    "the writer cache lost an entry".into(),
                ));
            };
            let log_p = serde_json::to_string(&object.state.log_p)
                .map_err(|e| StoreError::Corrupt(format!("log_p: {e}")))?;
            rows.states.push((
                key.clone(),
                log_p,
                i64::try_from(object.state.t).unwrap_or(i64::MAX),
            ));
        }
        Ok(())
    }

    /// The object's cached state, loaded from the database on a miss.
    fn object(
        &mut self,
        conn: &Connection,
        key: &ObjectKey,
    ) -> Result<&mut ObjectState, StoreError> {
        if !self.cache.objects.contains_key(key) {
            let (state, counts) = sql::object(conn, key)?;
            self.cache
                .objects
                .insert(key.clone(), ObjectState { state, counts });
        }
        self.cache
            .objects
            .get_mut(key)
            .ok_or_else(|| StoreError::Database("the writer cache lost an entry".into()))
    }
}

/// The commit stage: runs on the committer thread, batches in order.
struct Committer {
    conn: Connection,
    /// Frames in the WAL after the last commit (sql::count_wal_frames).
    wal_frames: Arc<std::sync::atomic::AtomicI64>,
    done: mpsc::UnboundedSender<Committed>,
    /// A generation whose batch failed: its later batches fail unrun.
    poisoned: Option<u64>,
    /// The write connection's `data_version` at its last batch: it changes
    /// only when another connection (a catalog change, another process)
    /// commits.
    data_version: Option<i64>,
}

impl Committer {
    fn run(
        mut self,
        mut rx: mpsc::Receiver<ToCommitter>,
        checkpoints: &std::sync::mpsc::SyncSender<()>,
    ) {
        // Bytes committed since the last background checkpoint was asked.
        let mut written = 0;
        while let Some(message) = rx.blocking_recv() {
            let c = match message {
                ToCommitter::Commit(c) => c,
                ToCommitter::Check(reply) => {
                    let _ = reply.send(data_version_moved(&self.conn, &mut self.data_version));
                    continue;
                }
            };
            let Commit {
                generation,
                seq,
                rows,
                pending,
                gate,
            } = *c;
            let durable = if self.poisoned == Some(generation) {
                fail_pending(pending, &planned_on_failure());
                false
            } else if rows.is_empty() {
                // Only refusals and repeated keys: nothing to write, and
                // batches before it are durable, so it can be answered.
                rows.answer(pending);
                true
            } else {
                match self.commit(&rows) {
                    Ok(()) => {
                        written += rows.bytes();
                        rows.answer(pending);
                        true
                    }
                    Err(e) => {
                        self.poisoned = Some(generation);
                        fail_pending(pending, &e);
                        false
                    }
                }
            };
            drop(gate);
            let _ = self.done.send(Committed {
                generation,
                seq,
                durable,
            });
            if written >= CHECKPOINT_BYTES {
                written = 0;
                let _ = checkpoints.try_send(());
            }
            if self.wal_frames.load(Ordering::Relaxed) > WAL_BOUND_FRAMES {
                // The bound on the WAL's size, once the batch is answered:
                // under steady load the background checkpoints never catch
                // up completely, so the WAL only starts over after this.
                self.wal_frames.store(0, Ordering::Relaxed);
                if let Err(e) = sql::checkpoint(&self.conn) {
                    tracing::warn!(error = %e, "a checkpoint of the WAL failed");
                }
            }
        }
    }

    fn commit(&mut self, rows: &Rows) -> Result<(), StoreError> {
        let last = &mut self.data_version;
        sql::commit(&mut self.conn, rows, |tx| {
            if data_version_moved(tx, last)? {
                return Err(StoreError::Unavailable(
                    "another process wrote to the database file while this write was planned \
                     (one suitgraph process per SQLite file); retry it"
                        .into(),
                ));
            }
            Ok(())
        })
    }
}

/// Reads `conn`'s `data_version` into `last`; whether it moved since.
fn data_version_moved(conn: &Connection, last: &mut Option<i64>) -> Result<bool, StoreError> {
    let version = sql::data_version(conn)?;
    Ok(last.replace(version).is_some_and(|v| v != version))
}

/// WAL frames (4 KiB pages, 16 MiB) past which the committer checkpoints
/// between two batches: SQLite's automatic checkpoint had the same bound.
const WAL_BOUND_FRAMES: i64 = 4000;

/// Shortest pause between two background checkpoints.
const CHECKPOINT_PAUSE: Duration = Duration::from_millis(5);

/// Committed bytes (about 64 pages of documents) after which the writer
/// asks for a background checkpoint. Each one writes the pages copied and
/// fsyncs the database file, and a commit's fsync of the WAL waits behind
/// that on the disk: with 1 MiB between them, the fewer, larger flushes
/// held commits up to 30-140 ms and p99 of 64 clients at 9-38 ms; with
/// 256 KiB and 5 ms between them, p99 stayed at 7.2-7.5 ms over three runs,
/// at the same throughput, and one client's p50 did not move (README,
/// "Load"). Not every batch: a lone client's commits would wait behind
/// every flush.
const CHECKPOINT_BYTES: usize = 256 << 10;

/// Copies committed WAL frames into the database file from a connection of
/// its own, so that the writer's commits rarely do it themselves.
///
/// A checkpoint copies frames and fsyncs the database file. A PASSIVE one
/// here runs on this connection's own thread, beside the writer, and takes
/// no lock a writer or reader waits for. The committer's own checkpoint
/// past [`WAL_BOUND_FRAMES`] stays as the bound on the WAL's size (a
/// passive checkpoint under steady load never lets the WAL restart); it
/// then finds little left to copy. The
/// thread ends with the committer, which holds the sending side.
fn checkpointer(conn: &Connection, wake: &std::sync::mpsc::Receiver<()>) {
    while wake.recv().is_ok() {
        if let Err(e) = sql::checkpoint(conn) {
            tracing::warn!(error = %e, "a background checkpoint failed");
        }
        std::thread::sleep(CHECKPOINT_PAUSE);
    }
}

fn fail_all(ops: impl Iterator<Item = Op>, e: &StoreError) {
    for op in ops {
        match op {
            Op::Select { reply, .. } => {
                let _ = reply.send(Err(copy_error(e)));
            }
            Op::Report { reply, .. } => {
                let _ = reply.send(Err(copy_error(e)));
            }
        }
    }
}

fn fail_pending(pending: Vec<Pending>, e: &StoreError) {
    tracing::error!(error = %e, operations = pending.len(), "a write batch failed");
    for p in pending {
        match p {
            Pending::Select(reply, _) | Pending::SelectKeyUsed(reply, _) => {
                let _ = reply.send(Err(copy_error(e)));
            }
            Pending::Recorded(reply, _) | Pending::KeyUsed(reply, _) => {
                let _ = reply.send(Err(copy_error(e)));
            }
        }
    }
}

/// The same failure for every operation of a failed batch.
fn copy_error(e: &StoreError) -> StoreError {
    match e {
        StoreError::Conflict(m) => StoreError::Conflict(m.clone()),
        StoreError::Constraint(m) => StoreError::Constraint(m.clone()),
        StoreError::Corrupt(m) => StoreError::Corrupt(m.clone()),
        StoreError::Busy(m) => StoreError::Busy(m.clone()),
        StoreError::Unavailable(m) => StoreError::Unavailable(m.clone()),
        other => StoreError::Database(other.to_string()),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;
    use crate::store::{SelectionDecided, SelectionPlan, SelectionTarget};

    struct Plan;

    impl SelectionPlan for Plan {
        fn target(&mut self) -> Result<SelectionTarget, crate::store::Rejection> {
            Ok(SelectionTarget {
                key: ObjectKey {
                    action: "grasp".into(),
                    mode: "default".into(),
                    object_class: "urn:test#Banana".into(),
                },
                needs_counts: true,
            })
        }

        fn decide(
            self: Box<Self>,
            id: i64,
            state: &SuitabilityState,
            _counts: &HashMap<String, ByLineage>,
        ) -> Result<SelectionDecided, crate::store::Rejection> {
            let t = state.t + 1;
            Ok(SelectionDecided {
                row: SelectionRow {
                    decision: crate::suitability::Decision::None,
                    robot_id: None,
                    model_id: None,
                    model_class: None,
                    t,
                    policy: crate::suitability::Policy::Paper,
                    propensity: crate::suitability::Propensity::CERTAIN,
                    response: format!("{{\"selection_id\":{id}}}"),
                    created_at: now(),
                },
                next: Some(SuitabilityState {
                    t,
                    log_p: vec![("urn:test#Apple".into(), 0.0)],
                }),
            })
        }
    }

    async fn stored(pool: &SqlitePool) -> (i64, Option<i64>) {
        sqlx::query_as(
            "SELECT (SELECT COUNT(*) FROM selections), \
             (SELECT t FROM suitability_state WHERE object_class = 'urn:test#Banana')",
        )
        .fetch_one(pool)
        .await
        .unwrap()
    }

    #[tokio::test]
    async fn an_operation_whose_caller_has_gone_is_not_stored() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("w.db");
        let store = super::super::SqliteStore::connect(
            path.to_str().unwrap(),
            WriterConfig {
                batch_max: 8,
                ..WriterConfig::default()
            },
        )
        .await
        .unwrap();
        let handle = &store.writer;

        // Queued, then abandoned before the writer reaches it: a request
        // that timed out while it waited.
        let (reply, answer) = oneshot::channel();
        drop(answer);
        handle
            .tx
            .try_send(Queued {
                op: Op::Select {
                    op: SelectionOp {
                        claim: None,
                        plan: Box::new(Plan),
                    },
                    reply,
                },
                ticket: WriteTicket::new(None),
                admitted: Arc::clone(&handle.admit).try_acquire_owned().unwrap(),
            })
            .unwrap();
        // Queued with a live answer channel, but its caller gave up first
        // (its deadline passed): it is skipped just the same.
        let (reply, _kept) = oneshot::channel();
        let given_up = WriteTicket::new(None);
        assert!(given_up.abandon());
        handle
            .tx
            .try_send(Queued {
                op: Op::Select {
                    op: SelectionOp {
                        claim: None,
                        plan: Box::new(Plan),
                    },
                    reply,
                },
                ticket: given_up,
                admitted: Arc::clone(&handle.admit).try_acquire_owned().unwrap(),
            })
            .unwrap();
        // A live caller after them: once it is answered, the writer has been
        // past the abandoned ones.
        let answered = handle
            .submit(|reply| Op::Select {
                op: SelectionOp {
                    claim: None,
                    plan: Box::new(Plan),
                },
                reply,
            })
            .await
            .unwrap();
        let SelectionStored::Recorded(row) = answered else {
            panic!("no key, so recorded");
        };

        assert_eq!(row.t, 1, "the abandoned selection did not advance t");
        assert_eq!(
            stored(&store.read).await,
            (1, Some(1)),
            "only the answered selection is stored"
        );
        assert!(
            row.response.contains("\"selection_id\":1"),
            "{}",
            row.response
        );
        store.close().await;
    }
}
