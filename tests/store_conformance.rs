//! The contract of the storage interface ([`suitgraph::store::Store`]),
//! driven directly with hand-written plans, so that every engine is held to
//! the same behaviour: each case is a function over `&dyn Store`, and
//! `engine!` runs all of them on one engine. A new engine adds one
//! constructor and one `engine!` line.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use suitgraph::store::{
    IdempotencyClaim, ObjectKey, OutcomeOp, OutcomePlan, OutcomeRow, PgConfig, PgStore, Rejection,
    Reported, SelectionDecided, SelectionPlan, SelectionRef, SelectionRow, SelectionTarget,
    SqliteStore, Store, StoreError, WriterConfig,
};
use suitgraph::suitability::{Counts, SuitabilityState};

/// An engine under test, with whatever must live as long as it.
struct Engine {
    store: Arc<dyn Store>,
    _dir: Option<tempfile::TempDir>,
    _db: Option<pg::TestDb>,
}

async fn sqlite() -> Option<Engine> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("conformance.db").display().to_string();
    let store = SqliteStore::connect(&path, WriterConfig::default())
        .await
        .unwrap();
    Some(Engine {
        store: Arc::new(store),
        _dir: Some(dir),
        _db: None,
    })
}

/// PostgreSQL on a fresh database of the server `SUITGRAPH_TEST_POSTGRES`
/// names; `None` (skipped) without one, a failure under `CI=true`.
async fn postgres() -> Option<Engine> {
    let db = pg::TestDb::create().await?;
    let store = PgStore::connect(&db.url, PgConfig::default())
        .await
        .unwrap();
    Some(Engine {
        store: Arc::new(store),
        _dir: None,
        _db: Some(db),
    })
}

#[path = "support/pg.rs"]
mod pg;

fn key(object: &str) -> ObjectKey {
    ObjectKey {
        action: "grasp".into(),
        mode: "default".into(),
        object_class: format!("urn:test#{object}"),
    }
}

/// What a selection plan was given.
#[derive(Debug, Clone, Default)]
struct Seen {
    id: i64,
    state: SuitabilityState,
    counts: HashMap<String, Counts>,
}

/// A selection plan that advances P_t by one and records what it saw.
struct Select {
    key: ObjectKey,
    refuse: bool,
    seen: Arc<Mutex<Option<Seen>>>,
}

impl Select {
    fn new(object: &str) -> (Box<Select>, Arc<Mutex<Option<Seen>>>) {
        let seen = Arc::new(Mutex::new(None));
        let plan = Select {
            key: key(object),
            refuse: false,
            seen: Arc::clone(&seen),
        };
        (Box::new(plan), seen)
    }
}

impl SelectionPlan for Select {
    fn target(&mut self) -> Result<SelectionTarget, Rejection> {
        Ok(SelectionTarget {
            key: self.key.clone(),
            needs_counts: true,
        })
    }

    fn decide(
        self: Box<Self>,
        id: i64,
        state: &SuitabilityState,
        counts: &HashMap<String, Counts>,
    ) -> Result<SelectionDecided, Rejection> {
        *self.seen.lock().unwrap() = Some(Seen {
            id,
            state: state.clone(),
            counts: counts.clone(),
        });
        if self.refuse {
            return Err(Rejection(Box::new(std::io::Error::other("refused"))));
        }
        let next = SuitabilityState {
            t: state.t + 1,
            log_p: vec![("urn:test#Model".into(), 0.0)],
        };
        Ok(SelectionDecided {
            row: SelectionRow {
                decision: "none",
                robot_id: Some("robot-1".into()),
                model_id: None,
                model_class: Some("urn:test#Model".into()),
                t: next.t,
                response: format!("{{\"selection_id\":{id},\"t\":{}}}", next.t),
                created_at: suitgraph::store::now(),
            },
            next: Some(next),
        })
    }
}

/// What an outcome plan was given.
#[derive(Debug, Clone, Default)]
struct Given {
    selection: Option<SelectionRef>,
    resolved: bool,
    counts: Option<Counts>,
}

/// An outcome plan for (object, urn:test#Model), optionally for a selection.
struct Report {
    object: String,
    selection_id: Option<i64>,
    success: bool,
    /// Refuse a selection that already has an outcome (as the service does).
    check: bool,
    given: Arc<Mutex<Given>>,
}

fn report(
    object: &str,
    selection_id: Option<i64>,
    success: bool,
) -> (Box<Report>, Arc<Mutex<Given>>) {
    let given = Arc::new(Mutex::new(Given::default()));
    let plan = Report {
        object: object.into(),
        selection_id,
        success,
        check: true,
        given: Arc::clone(&given),
    };
    (Box::new(plan), given)
}

impl OutcomePlan for Report {
    fn selection_id(&self) -> Option<i64> {
        self.selection_id
    }

    fn resolve(&mut self, selection: Option<&SelectionRef>) -> Result<OutcomeRow, Rejection> {
        let mut g = self.given.lock().unwrap();
        g.selection = selection.cloned();
        g.resolved = true;
        if self.selection_id.is_some() && selection.is_none() {
            return Err(Rejection(Box::new(std::io::Error::other("no selection"))));
        }
        if self.check && selection.is_some_and(|s| s.outcome_id.is_some()) {
            return Err(Rejection(Box::new(std::io::Error::other("reported"))));
        }
        let k = key(&self.object);
        Ok(OutcomeRow {
            selection_id: self.selection_id,
            action: k.action,
            mode: k.mode,
            object_class: k.object_class,
            model_class: "urn:test#Model".into(),
            model_id: None,
            success: self.success,
            robot_id: None,
            details: serde_json::json!({"note": "conformance"}),
        })
    }

    fn render(
        self: Box<Self>,
        outcome_id: i64,
        _created_at: &str,
        _row: &OutcomeRow,
        counts: Counts,
    ) -> Result<String, Rejection> {
        self.given.lock().unwrap().counts = Some(counts);
        Ok(format!(
            "{{\"outcome_id\":{outcome_id},\"successes\":{},\"failures\":{}}}",
            counts.successes, counts.failures
        ))
    }
}

fn claim(k: &str, hash: &str) -> Option<IdempotencyClaim> {
    Some(IdempotencyClaim {
        key: k.into(),
        request_hash: hash.into(),
    })
}

async fn select(store: &dyn Store, object: &str) -> (SelectionRow, Seen) {
    let (plan, seen) = Select::new(object);
    let row = store.select(plan).await.unwrap();
    let seen = seen.lock().unwrap().clone().unwrap();
    (row, seen)
}

mod cases {
    use super::*;

    pub async fn a_selection_stores_its_row_and_p_t(store: &dyn Store) {
        let (row, seen) = select(store, "Cup").await;
        assert_eq!(seen.state.t, 0, "no state yet");
        assert!(seen.counts.is_empty());
        assert_eq!(row.t, 1);
        assert_eq!(
            store.selection_response(seen.id).await.unwrap(),
            Some(row.response.clone()),
            "the response is stored as rendered, id included"
        );
        let (_, again) = select(store, "Cup").await;
        assert_eq!(again.state.t, 1, "the next selection sees P_t+1");
        assert_eq!(again.state.log_p, vec![("urn:test#Model".to_string(), 0.0)]);
        assert!(again.id > seen.id, "ids increase");
        let (_, other) = select(store, "Plate").await;
        assert_eq!(other.state.t, 0, "P_t is per object");
        assert_eq!(
            store.selection_response(other.id + 1000).await.unwrap(),
            None
        );
    }

    pub async fn a_refused_selection_stores_nothing(store: &dyn Store) {
        let (mut plan, seen) = Select::new("Cup");
        plan.refuse = true;
        let err = store.select(plan).await.unwrap_err();
        assert!(matches!(err, StoreError::Rejected(_)), "{err:?}");
        let refused_id = seen.lock().unwrap().clone().unwrap().id;
        assert_eq!(store.selection_response(refused_id).await.unwrap(), None);
        let (_, next) = select(store, "Cup").await;
        assert_eq!(next.state.t, 0, "P_t did not move");
    }

    pub async fn outcomes_add_to_their_pair_counts(store: &dyn Store) {
        for (success, expected) in [(true, (1, 0)), (false, (1, 1)), (true, (2, 1))] {
            let (plan, given) = report("Cup", None, success);
            let op = OutcomeOp { claim: None, plan };
            let Reported::Recorded(text) = store.report(op).await.unwrap() else {
                panic!("recorded");
            };
            let counts = given.lock().unwrap().counts.unwrap();
            assert_eq!((counts.successes, counts.failures), expected);
            assert!(text.contains(&format!("\"successes\":{}", expected.0)));
        }
        let (_, seen) = select(store, "Cup").await;
        let c = seen.counts["urn:test#Model"];
        assert_eq!(
            (c.successes, c.failures),
            (2, 1),
            "selections read the counts"
        );
    }

    pub async fn an_outcome_sees_its_selection_and_the_selection_its_outcome(store: &dyn Store) {
        let (_, seen) = select(store, "Cup").await;
        let (plan, given) = report("Cup", Some(seen.id), true);
        store.report(OutcomeOp { claim: None, plan }).await.unwrap();
        let s = given.lock().unwrap().selection.clone().unwrap();
        assert_eq!(s.id, seen.id);
        assert_eq!(s.object_class, "urn:test#Cup");
        assert_eq!(s.robot_id.as_deref(), Some("robot-1"));
        assert_eq!(s.model_class.as_deref(), Some("urn:test#Model"));
        assert_eq!(s.outcome_id, None);

        let (plan, given) = report("Cup", Some(seen.id), true);
        let err = store.report(OutcomeOp { claim: None, plan }).await;
        assert!(matches!(err, Err(StoreError::Rejected(_))), "{err:?}");
        let again = given.lock().unwrap().selection.clone().unwrap();
        assert!(again.outcome_id.is_some(), "the first outcome is visible");
        // Should a plan not check, the store itself refuses a second outcome.
        let (mut plan, _) = report("Cup", Some(seen.id), true);
        plan.check = false;
        let err = store.report(OutcomeOp { claim: None, plan }).await;
        assert!(matches!(err, Err(StoreError::Conflict(_))), "{err:?}");

        let (plan, given) = report("Cup", Some(seen.id + 1000), true);
        let err = store.report(OutcomeOp { claim: None, plan }).await;
        assert!(matches!(err, Err(StoreError::Rejected(_))));
        assert!(given.lock().unwrap().selection.is_none());
    }

    pub async fn a_used_key_returns_its_record_and_stores_nothing(store: &dyn Store) {
        let (plan, _) = report("Cup", None, true);
        let first = store
            .report(OutcomeOp {
                claim: claim("k1", "h1"),
                plan,
            })
            .await
            .unwrap();
        let Reported::Recorded(text) = first else {
            panic!("recorded");
        };
        let (plan, given) = report("Cup", None, true);
        let again = store
            .report(OutcomeOp {
                claim: claim("k1", "other"),
                plan,
            })
            .await
            .unwrap();
        let Reported::KeyUsed(used) = again else {
            panic!("the key was used");
        };
        assert_eq!(
            (used.key.as_str(), used.request_hash.as_str()),
            ("k1", "h1")
        );
        assert_eq!(used.response, text);
        assert!(
            !given.lock().unwrap().resolved,
            "nothing resolved, nothing stored"
        );
        let (_, seen) = select(store, "Cup").await;
        assert_eq!(seen.counts["urn:test#Model"].successes, 1);
    }

    pub async fn concurrent_writes_are_serialised(store: Arc<dyn Store>) {
        let selects: Vec<_> = (0..32)
            .map(|_| {
                let store = Arc::clone(&store);
                tokio::spawn(async move { select(&*store, "Cup").await })
            })
            .collect();
        let reports: Vec<_> = (0..32)
            .map(|i| {
                let store = Arc::clone(&store);
                tokio::spawn(async move {
                    let (plan, _) = report("Cup", None, i % 2 == 0);
                    store
                        .report(OutcomeOp {
                            claim: claim("same", "h"),
                            plan,
                        })
                        .await
                        .unwrap()
                })
            })
            .collect();
        let mut seen_t = Vec::new();
        let mut ids = Vec::new();
        for t in selects {
            let (row, seen) = t.await.unwrap();
            seen_t.push(seen.state.t);
            ids.push(seen.id);
            assert_eq!(row.t, seen.state.t + 1);
        }
        seen_t.sort_unstable();
        assert_eq!(
            seen_t,
            (0..32).collect::<Vec<u64>>(),
            "no lost update of P_t"
        );
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), 32, "distinct ids");
        let mut recorded = 0;
        for t in reports {
            if let Reported::Recorded(_) = t.await.unwrap() {
                recorded += 1;
            }
        }
        assert_eq!(recorded, 1, "one key, one outcome");
        let (_, seen) = select(&*store, "Cup").await;
        let c = seen.counts["urn:test#Model"];
        assert_eq!(c.successes + c.failures, 1);
    }
}

macro_rules! engine {
    ($engine:ident) => {
        mod $engine {
            use super::*;

            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn a_selection_stores_its_row_and_p_t() {
                let Some(e) = super::$engine().await else {
                    return;
                };
                cases::a_selection_stores_its_row_and_p_t(&*e.store).await;
            }

            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn a_refused_selection_stores_nothing() {
                let Some(e) = super::$engine().await else {
                    return;
                };
                cases::a_refused_selection_stores_nothing(&*e.store).await;
            }

            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn outcomes_add_to_their_pair_counts() {
                let Some(e) = super::$engine().await else {
                    return;
                };
                cases::outcomes_add_to_their_pair_counts(&*e.store).await;
            }

            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn an_outcome_sees_its_selection_and_the_selection_its_outcome() {
                let Some(e) = super::$engine().await else {
                    return;
                };
                cases::an_outcome_sees_its_selection_and_the_selection_its_outcome(&*e.store).await;
            }

            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn a_used_key_returns_its_record_and_stores_nothing() {
                let Some(e) = super::$engine().await else {
                    return;
                };
                cases::a_used_key_returns_its_record_and_stores_nothing(&*e.store).await;
            }

            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn concurrent_writes_are_serialised() {
                let Some(e) = super::$engine().await else {
                    return;
                };
                cases::concurrent_writes_are_serialised(Arc::clone(&e.store)).await;
            }
        }
    };
}

engine!(sqlite);
engine!(postgres);

/// Two replicas on one database: selections of one object serialise on its
/// P_t row and one idempotency key records one outcome, whichever replica
/// each request reaches.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_replicas_share_p_t_counts_and_keys() {
    let Some(db) = pg::TestDb::create().await else {
        return;
    };
    let a: Arc<dyn Store> = Arc::new(
        PgStore::connect(&db.url, PgConfig::default())
            .await
            .unwrap(),
    );
    let b: Arc<dyn Store> = Arc::new(
        PgStore::connect(&db.url, PgConfig::default())
            .await
            .unwrap(),
    );
    let tasks: Vec<_> = (0..40)
        .map(|i| {
            let store = Arc::clone(if i % 2 == 0 { &a } else { &b });
            tokio::spawn(async move {
                let (_, seen) = select(&*store, "Cup").await;
                let (plan, _) = report("Cup", None, i % 3 == 0);
                let keyed = store
                    .report(OutcomeOp {
                        claim: claim("shared", "h"),
                        plan,
                    })
                    .await
                    .unwrap();
                let (plan, _) = report("Plate", None, true);
                store.report(OutcomeOp { claim: None, plan }).await.unwrap();
                (seen.state.t, keyed)
            })
        })
        .collect();
    let mut seen_t = Vec::new();
    let mut responses = Vec::new();
    let mut recorded = 0;
    for t in tasks {
        let (t, keyed) = t.await.unwrap();
        seen_t.push(t);
        match keyed {
            Reported::Recorded(text) => {
                recorded += 1;
                responses.push(text);
            }
            Reported::KeyUsed(first) => responses.push(first.response),
        }
    }
    seen_t.sort_unstable();
    assert_eq!(
        seen_t,
        (0..40).collect::<Vec<u64>>(),
        "t advanced by one per selection"
    );
    assert_eq!(recorded, 1, "one key, one outcome across replicas");
    responses.dedup();
    assert_eq!(responses.len(), 1, "every retry got the first response");
    let (_, cup) = select(&*a, "Cup").await;
    let c = cup.counts["urn:test#Model"];
    assert_eq!(c.successes + c.failures, 1);
    let (_, plate) = select(&*b, "Plate").await;
    assert_eq!(
        plate.counts["urn:test#Model"].successes, 40,
        "no lost increment"
    );
}

/// Replicas starting together on an empty database: the migrator's lock
/// lets one apply the schema and the others find it applied.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_concurrent_starts_apply_migrations_once() {
    let Some(db) = pg::TestDb::create().await else {
        return;
    };
    let starts: Vec<_> = (0..4)
        .map(|_| {
            let url = db.url.clone();
            tokio::spawn(async move { PgStore::connect(&url, PgConfig::default()).await })
        })
        .collect();
    let mut stores = Vec::new();
    for s in starts {
        stores.push(s.await.unwrap().expect("every replica starts"));
    }
    let (_, seen) = select(&stores[3], "Cup").await;
    assert_eq!(seen.state.t, 0);
    let mut conn = <sqlx::PgConnection as sqlx::Connection>::connect(&db.url)
        .await
        .unwrap();
    let applied: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM _sqlx_migrations")
        .fetch_one(&mut conn)
        .await
        .unwrap();
    let files = std::fs::read_dir("migrations/postgres").unwrap().count();
    assert_eq!(applied as usize, files, "each migration applied once");
}

/// The PostgreSQL engine runs plans in the request's task: a panicking
/// plan fails its request and leaves nothing behind.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_survives_a_panicking_plan() {
    let Some(e) = postgres().await else { return };
    let err = e.store.select(Box::new(Panics)).await.unwrap_err();
    assert!(matches!(err, StoreError::Database(_)), "{err:?}");
    let (row, seen) = select(&*e.store, "Cup").await;
    assert_eq!((seen.state.t, row.t), (0, 1));
}

/// While the server cannot be reached, writes fail fast as unavailable
/// (503 at the API) instead of hanging.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_unreachable_server_fails_fast_as_unavailable() {
    let Some(db) = pg::TestDb::create().await else {
        return;
    };
    let store = PgStore::connect(
        &db.url,
        PgConfig {
            max_connections: 2,
            acquire_timeout: std::time::Duration::from_millis(500),
        },
    )
    .await
    .unwrap();
    let (_, _) = select(&store, "Cup").await;
    // Take the database away under the pool: every connection is killed
    // and new ones are refused until it exists again.
    let mut admin = <sqlx::PgConnection as sqlx::Connection>::connect(&pg::server().unwrap())
        .await
        .unwrap();
    sqlx::query(sqlx::AssertSqlSafe(format!(
        "ALTER DATABASE {} WITH ALLOW_CONNECTIONS false",
        db.name()
    )))
    .execute(&mut admin)
    .await
    .unwrap();
    sqlx::query(sqlx::AssertSqlSafe(format!(
        "SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE datname = '{}'",
        db.name()
    )))
    .execute(&mut admin)
    .await
    .unwrap();
    let started = std::time::Instant::now();
    let (plan, _) = Select::new("Cup");
    let err = store.select(plan).await.unwrap_err();
    assert!(matches!(err, StoreError::Unavailable(_)), "{err:?}");
    assert!(!Store::ping(&store).await, "not ready while it is gone");
    assert!(
        started.elapsed() < std::time::Duration::from_secs(20),
        "bounded by the acquire timeout and the attempts, not hanging"
    );
    sqlx::query(sqlx::AssertSqlSafe(format!(
        "ALTER DATABASE {} WITH ALLOW_CONNECTIONS true",
        db.name()
    )))
    .execute(&mut admin)
    .await
    .unwrap();
    let (row, seen) = select(&store, "Cup").await;
    assert_eq!((seen.state.t, row.t), (1, 2), "recovered without a restart");
    assert!(Store::ping(&store).await);
}

/// A plan that panics in `decide`.
struct Panics;

impl SelectionPlan for Panics {
    fn target(&mut self) -> Result<SelectionTarget, Rejection> {
        Ok(SelectionTarget {
            key: key("Cup"),
            needs_counts: false,
        })
    }

    fn decide(
        self: Box<Self>,
        _id: i64,
        _state: &SuitabilityState,
        _counts: &HashMap<String, Counts>,
    ) -> Result<SelectionDecided, Rejection> {
        panic!("a bug in a plan");
    }
}

/// SQLite runs plans on its writer task: a panicking plan must fail its own
/// operation only, not every later write.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sqlite_writer_survives_a_panicking_plan() {
    let e = sqlite().await.unwrap();
    let err = e.store.select(Box::new(Panics)).await.unwrap_err();
    assert!(matches!(err, StoreError::Database(_)), "{err:?}");
    let (row, seen) = select(&*e.store, "Cup").await;
    assert_eq!(
        (seen.state.t, row.t),
        (0, 1),
        "nothing of the panicked plan was stored"
    );
}
