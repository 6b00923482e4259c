//! The contract of the storage interface ([`suitgraph::store::Store`]),
//! driven directly with hand-written plans, so that every engine is held to
//! the same behaviour: each case is a function over `&dyn Store`, and
//! `engine!` runs all of them on one engine. A new engine adds one
//! constructor and one `engine!` line.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use suitgraph::store::{
    ByLineage, IdempotencyClaim, KeyUse, ObjectKey, OutcomeOp, OutcomePlan, OutcomeRow, PgConfig,
    PgStore, Rejection, Reported, SelectionDecided, SelectionOp, SelectionPlan, SelectionRef,
    SelectionRow, SelectionStored, SelectionTarget, SqliteStore, Store, StoreError, WriterConfig,
};
use suitgraph::suitability::{
    Counts, Decision, Policy, Propensity, PropensityMethod, SuitabilityState,
};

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
    counts: HashMap<String, ByLineage>,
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
        counts: &HashMap<String, ByLineage>,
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
                decision: Decision::None,
                robot_id: Some("robot-1".into()),
                model_id: None,
                model_class: Some("urn:test#Model".into()),
                t: next.t,
                policy: Policy::Paper,
                propensity: Propensity::CERTAIN,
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
    /// The model and lineage the outcome names (none: lineage 0).
    model: Option<(i64, i64)>,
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
        model: None,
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
            model_id: self.model.map(|(id, _)| id),
            lineage: self.model.map_or(0, |(_, lineage)| lineage),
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
    let row = recorded(store.select(SelectionOp::new(plan)).await.unwrap());
    let seen = seen.lock().unwrap().clone().unwrap();
    (row, seen)
}

/// The row of a selection made without a key (so never a replay).
fn recorded(stored: SelectionStored) -> SelectionRow {
    match stored {
        SelectionStored::Recorded(row) => row,
        SelectionStored::KeyUsed(used) => panic!("no key was sent, yet {used:?}"),
    }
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
        let err = store.select(SelectionOp::new(plan)).await.unwrap_err();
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
        let c = &seen.counts["urn:test#Model"];
        assert_eq!(
            (c.of(0).successes, c.of(0).failures),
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
        assert_eq!(seen.counts["urn:test#Model"].of(0).successes, 1);
    }

    pub async fn a_used_selection_key_returns_the_first_selection(store: &dyn Store) {
        let (plan, first_seen) = Select::new("Cup");
        let op = SelectionOp {
            claim: claim("s1", "h1"),
            plan,
        };
        let first = recorded(store.select(op).await.unwrap());
        let first_id = first_seen.lock().unwrap().clone().unwrap().id;
        let (plan, seen) = Select::new("Cup");
        let op = SelectionOp {
            claim: claim("s1", "h1"),
            plan,
        };
        let SelectionStored::KeyUsed(used) = store.select(op).await.unwrap() else {
            panic!("the key was used");
        };
        assert_eq!(used.used_for, KeyUse::Selection(first_id));
        assert_eq!(used.request_hash, "h1");
        assert_eq!(
            used.response, first.response,
            "the first response, read from the selection's row"
        );
        assert!(seen.lock().unwrap().is_none(), "nothing planned");

        // One namespace: an outcome with that key finds the selection, and
        // a selection with an outcome's key finds the outcome.
        let (plan, given) = report("Cup", None, true);
        let op = OutcomeOp {
            claim: claim("s1", "h2"),
            plan,
        };
        let Reported::KeyUsed(used) = store.report(op).await.unwrap() else {
            panic!("the key was used");
        };
        assert_eq!(used.used_for, KeyUse::Selection(first_id));
        assert!(!given.lock().unwrap().resolved);
        let (plan, _) = report("Cup", None, true);
        let op = OutcomeOp {
            claim: claim("o1", "h3"),
            plan,
        };
        let Reported::Recorded(outcome) = store.report(op).await.unwrap() else {
            panic!("recorded");
        };
        let (plan, seen) = Select::new("Cup");
        let op = SelectionOp {
            claim: claim("o1", "h3"),
            plan,
        };
        let SelectionStored::KeyUsed(used) = store.select(op).await.unwrap() else {
            panic!("the key was used");
        };
        assert!(matches!(used.used_for, KeyUse::Outcome(_)), "{used:?}");
        assert_eq!(used.response, outcome);
        assert!(seen.lock().unwrap().is_none());

        let (_, next) = select(store, "Cup").await;
        assert_eq!(next.state.t, 1, "only the first keyed selection moved t");
    }

    pub async fn concurrent_copies_of_a_keyed_selection_store_one(store: Arc<dyn Store>) {
        let tasks: Vec<_> = (0..48)
            .map(|i| {
                let store = Arc::clone(&store);
                tokio::spawn(async move {
                    let (plan, _) = Select::new("Cup");
                    // Every third is a selection of its own (no key).
                    let claim = (i % 3 != 0).then(|| IdempotencyClaim {
                        key: "copies".into(),
                        request_hash: "h".into(),
                    });
                    store.select(SelectionOp { claim, plan }).await.unwrap()
                })
            })
            .collect();
        let mut recorded_keyed = Vec::new();
        let mut replayed = Vec::new();
        let mut t = Vec::new();
        for (i, task) in tasks.into_iter().enumerate() {
            match task.await.unwrap() {
                SelectionStored::Recorded(row) => {
                    t.push(row.t);
                    if i % 3 != 0 {
                        recorded_keyed.push(row.response);
                    }
                }
                SelectionStored::KeyUsed(used) => replayed.push(used.response),
            }
        }
        assert_eq!(recorded_keyed.len(), 1, "one key, one selection");
        assert_eq!(replayed.len(), 31);
        assert!(replayed.iter().all(|r| *r == recorded_keyed[0]));
        t.sort_unstable();
        assert_eq!(
            t,
            (1..=17).collect::<Vec<u64>>(),
            "t moved once per selection"
        );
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
        let c = &seen.counts["urn:test#Model"];
        assert_eq!(c.of(0).successes + c.of(0).failures, 1);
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
            async fn a_used_selection_key_returns_the_first_selection() {
                let Some(e) = super::$engine().await else {
                    return;
                };
                cases::a_used_selection_key_returns_the_first_selection(&*e.store).await;
            }

            #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
            async fn concurrent_copies_of_a_keyed_selection_store_one() {
                let Some(e) = super::$engine().await else {
                    return;
                };
                cases::concurrent_copies_of_a_keyed_selection_store_one(Arc::clone(&e.store)).await;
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
    let c = &cup.counts["urn:test#Model"];
    assert_eq!(c.of(0).successes + c.of(0).failures, 1);
    let (_, plate) = select(&*b, "Plate").await;
    assert_eq!(
        plate.counts["urn:test#Model"].of(0).successes,
        40,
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
    let err = e
        .store
        .select(SelectionOp::new(Box::new(Panics)))
        .await
        .unwrap_err();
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
    let err = store.select(SelectionOp::new(plan)).await.unwrap_err();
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
        _counts: &HashMap<String, ByLineage>,
    ) -> Result<SelectionDecided, Rejection> {
        panic!("a bug in a plan");
    }
}

/// SQLite runs plans on its writer task: a panicking plan must fail its own
/// operation only, not every later write.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sqlite_writer_survives_a_panicking_plan() {
    let e = sqlite().await.unwrap();
    let err = e
        .store
        .select(SelectionOp::new(Box::new(Panics)))
        .await
        .unwrap_err();
    assert!(matches!(err, StoreError::Database(_)), "{err:?}");
    let (row, seen) = select(&*e.store, "Cup").await;
    assert_eq!(
        (seen.state.t, row.t),
        (0, 1),
        "nothing of the panicked plan was stored"
    );
}

/// The read side ([`suitgraph::store::ReadStore`]): every query on the same
/// writes gives the same answer on every engine. Selections and outcomes go
/// through the store's own write path; outcomes that need a fixed time
/// (buckets, `since`) and the model a selection names are written with
/// plain SQL, the same text on both engines.
mod reads {
    use super::*;
    use sqlx::Connection;
    use suitgraph::store::{
        Bucket, BucketCounts, ExportFilter, GroupKey, HistogramQuery, OutcomeFilter, PairCounts,
        PairFilter, PairKey, RobotActivity, RobotPage, SelectionFilter,
    };

    /// Where the test writes its own rows.
    enum Raw {
        Sqlite(String),
        Pg(String),
    }

    struct ReadEngine {
        store: Arc<dyn Store>,
        raw: Raw,
        _dir: Option<tempfile::TempDir>,
        _db: Option<pg::TestDb>,
    }

    async fn sqlite() -> Option<ReadEngine> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("reads.db").display().to_string();
        let store = SqliteStore::connect(&path, WriterConfig::default())
            .await
            .unwrap();
        Some(ReadEngine {
            store: Arc::new(store),
            raw: Raw::Sqlite(path),
            _dir: Some(dir),
            _db: None,
        })
    }

    async fn postgres() -> Option<ReadEngine> {
        let db = pg::TestDb::create().await?;
        let store = PgStore::connect(&db.url, PgConfig::default())
            .await
            .unwrap();
        Some(ReadEngine {
            store: Arc::new(store),
            raw: Raw::Pg(db.url.clone()),
            _dir: None,
            _db: Some(db),
        })
    }

    /// Runs one statement of literal SQL; the engine's error if it fails.
    async fn try_exec(raw: &Raw, sql: &str) -> Result<(), sqlx::Error> {
        match raw {
            Raw::Sqlite(path) => {
                let options = sqlx::sqlite::SqliteConnectOptions::new()
                    .filename(path)
                    .busy_timeout(std::time::Duration::from_secs(10));
                let mut c = sqlx::SqliteConnection::connect_with(&options).await?;
                let result = sqlx::query(sqlx::AssertSqlSafe(sql.to_string()))
                    .execute(&mut c)
                    .await;
                c.close().await?;
                result.map(|_| ())
            }
            Raw::Pg(url) => {
                let mut c = sqlx::PgConnection::connect(url).await?;
                let result = sqlx::query(sqlx::AssertSqlSafe(sql.to_string()))
                    .execute(&mut c)
                    .await;
                c.close().await?;
                result.map(|_| ())
            }
        }
    }

    /// Runs one statement of literal SQL.
    async fn exec(raw: &Raw, sql: &str) {
        match raw {
            Raw::Sqlite(path) => {
                let options = sqlx::sqlite::SqliteConnectOptions::new()
                    .filename(path)
                    .busy_timeout(std::time::Duration::from_secs(10));
                let mut c = sqlx::SqliteConnection::connect_with(&options)
                    .await
                    .unwrap();
                sqlx::query(sqlx::AssertSqlSafe(sql.to_string()))
                    .execute(&mut c)
                    .await
                    .unwrap();
                c.close().await.unwrap();
            }
            Raw::Pg(url) => {
                let mut c = sqlx::PgConnection::connect(url).await.unwrap();
                sqlx::query(sqlx::AssertSqlSafe(sql.to_string()))
                    .execute(&mut c)
                    .await
                    .unwrap();
                c.close().await.unwrap();
            }
        }
    }

    /// A model of urn:test#Model for (grasp, default); its id is 1 on a
    /// fresh database.
    async fn add_model(raw: &Raw) -> i64 {
        exec(
            raw,
            "INSERT INTO models (id, action, mode, object_class, name, lineage, created_at) \
             VALUES (1, 'grasp', 'default', 'urn:test#Model', 'm', 1, \
             '2026-01-01T00:00:00.000Z')",
        )
        .await;
        1
    }

    /// An outcome at a fixed time, without a selection.
    async fn outcome_at(raw: &Raw, at: &str, action: &str, robot: &str, success: bool) {
        exec(
            raw,
            &format!(
                "INSERT INTO outcomes (action, mode, object_class, model_class, success, \
                 robot_id, details, created_at) VALUES ('{action}', 'default', \
                 'urn:test#Cup', 'urn:test#Model', {}, '{robot}', '{{\"at\":\"{at}\"}}', '{at}')",
                if success { "TRUE" } else { "FALSE" }
            ),
        )
        .await;
    }

    /// A selection plan with every stored field chosen by the test.
    struct Pick {
        key: ObjectKey,
        robot: Option<String>,
        model_id: Option<i64>,
        created_at: String,
        policy: Policy,
        propensity: Propensity,
    }

    impl SelectionPlan for Pick {
        fn target(&mut self) -> Result<SelectionTarget, Rejection> {
            Ok(SelectionTarget {
                key: self.key.clone(),
                needs_counts: false,
            })
        }

        fn decide(
            self: Box<Self>,
            id: i64,
            state: &SuitabilityState,
            _counts: &HashMap<String, ByLineage>,
        ) -> Result<SelectionDecided, Rejection> {
            let next = SuitabilityState {
                t: state.t + 1,
                log_p: vec![("urn:test#Model".into(), -(state.t as f64) - 0.5)],
            };
            Ok(SelectionDecided {
                row: SelectionRow {
                    decision: if self.model_id.is_some() {
                        Decision::Generalised
                    } else {
                        Decision::None
                    },
                    robot_id: self.robot,
                    model_id: self.model_id,
                    model_class: self.model_id.map(|_| "urn:test#Model".to_string()),
                    t: next.t,
                    policy: self.policy,
                    propensity: self.propensity,
                    response: format!("{{\"selection_id\":{id}}}"),
                    created_at: self.created_at,
                },
                next: Some(next),
            })
        }
    }

    async fn pick(
        store: &dyn Store,
        mode: &str,
        object: &str,
        robot: Option<&str>,
        model_id: Option<i64>,
        created_at: &str,
    ) -> i64 {
        pick_with(
            store,
            mode,
            object,
            robot,
            model_id,
            created_at,
            Policy::Paper,
        )
        .await
    }

    async fn pick_with(
        store: &dyn Store,
        mode: &str,
        object: &str,
        robot: Option<&str>,
        model_id: Option<i64>,
        created_at: &str,
        policy: Policy,
    ) -> i64 {
        pick_propensity(
            store,
            (mode, object),
            robot,
            model_id,
            created_at,
            policy,
            Propensity::CERTAIN,
        )
        .await
    }

    async fn pick_propensity(
        store: &dyn Store,
        (mode, object): (&str, &str),
        robot: Option<&str>,
        model_id: Option<i64>,
        created_at: &str,
        policy: Policy,
        propensity: Propensity,
    ) -> i64 {
        let mut key = key(object);
        key.mode = mode.into();
        let row = recorded(
            store
                .select(SelectionOp::new(Box::new(Pick {
                    key,
                    robot: robot.map(str::to_string),
                    model_id,
                    created_at: created_at.into(),
                    policy,
                    propensity,
                })))
                .await
                .unwrap(),
        );
        let doc: serde_json::Value = serde_json::from_str(&row.response).unwrap();
        doc["selection_id"].as_i64().unwrap()
    }

    /// An outcome through the store, optionally for a selection.
    struct Tell {
        selection: Option<i64>,
        mode: String,
        object: String,
        model_class: String,
        success: bool,
        robot: Option<String>,
    }

    impl OutcomePlan for Tell {
        fn selection_id(&self) -> Option<i64> {
            self.selection
        }

        fn resolve(&mut self, selection: Option<&SelectionRef>) -> Result<OutcomeRow, Rejection> {
            Ok(OutcomeRow {
                selection_id: self.selection,
                action: "grasp".into(),
                mode: selection.map_or(self.mode.clone(), |s| s.mode.clone()),
                object_class: selection.map_or(format!("urn:test#{}", self.object), |s| {
                    s.object_class.clone()
                }),
                model_class: self.model_class.clone(),
                model_id: selection.and_then(|s| s.model_id),
                // The models of these cases each start their own lineage.
                lineage: selection.and_then(|s| s.model_id).unwrap_or(0),
                success: self.success,
                robot_id: self.robot.clone(),
                details: serde_json::json!({"object": self.object}),
            })
        }

        fn render(
            self: Box<Self>,
            outcome_id: i64,
            _created_at: &str,
            _row: &OutcomeRow,
            _counts: Counts,
        ) -> Result<String, Rejection> {
            Ok(format!("{{\"outcome_id\":{outcome_id}}}"))
        }
    }

    async fn tell(
        store: &dyn Store,
        selection: Option<i64>,
        object: &str,
        model: &str,
        success: bool,
        robot: Option<&str>,
    ) -> i64 {
        let plan = Tell {
            selection,
            mode: "default".into(),
            object: object.into(),
            model_class: format!("urn:test#{model}"),
            success,
            robot: robot.map(str::to_string),
        };
        let op = OutcomeOp {
            claim: None,
            plan: Box::new(plan),
        };
        let Reported::Recorded(text) = store.report(op).await.unwrap() else {
            panic!("recorded");
        };
        let doc: serde_json::Value = serde_json::from_str(&text).unwrap();
        doc["outcome_id"].as_i64().unwrap()
    }

    fn selections(limit: i64) -> SelectionFilter {
        SelectionFilter {
            limit,
            ..SelectionFilter::default()
        }
    }

    fn outcomes(limit: i64) -> OutcomeFilter {
        OutcomeFilter {
            limit,
            ..OutcomeFilter::default()
        }
    }

    fn ids<T>(rows: &[T], id: impl Fn(&T) -> i64) -> Vec<i64> {
        rows.iter().map(id).collect()
    }

    fn group(action: &str, mode: &str) -> GroupKey {
        GroupKey {
            action: action.into(),
            mode: mode.into(),
        }
    }

    const T0: &str = "2026-12-14T17:51:43.123Z";

    async fn lists_page_newest_first_in_both_directions(e: &ReadEngine) {
        let store = &*e.store;
        let mut sel = Vec::new();
        let mut out = Vec::new();
        for object in ["Cup", "Plate", "Cup", "Cup", "Cup"] {
            sel.push(pick(store, "default", object, None, None, T0).await);
            out.push(tell(store, None, object, "Model", true, None).await);
        }
        let cups = |newest_first, after_id, limit| SelectionFilter {
            object_class: Some("urn:test#Cup".into()),
            newest_first,
            after_id,
            limit,
            ..SelectionFilter::default()
        };
        let page = |f| async move { ids(&store.list_selections(f).await.unwrap(), |r| r.id) };
        assert_eq!(page(cups(true, 0, 2)).await, vec![sel[4], sel[3]]);
        assert_eq!(page(cups(true, sel[3], 2)).await, vec![sel[2], sel[0]]);
        assert!(page(cups(true, sel[0], 2)).await.is_empty());
        assert_eq!(page(cups(false, sel[2], 10)).await, vec![sel[3], sel[4]]);
        let outs = |newest_first, after_id, limit| OutcomeFilter {
            newest_first,
            after_id,
            limit,
            ..OutcomeFilter::default()
        };
        let opage = |f| async move { ids(&store.list_outcomes(f).await.unwrap(), |r| r.id) };
        let mut all_desc = Vec::new();
        let mut after = 0;
        loop {
            let p = opage(outs(true, after, 2)).await;
            if p.is_empty() {
                break;
            }
            after = *p.last().unwrap();
            all_desc.extend(p);
        }
        let mut expected = out.clone();
        expected.reverse();
        assert_eq!(all_desc, expected);
        assert_eq!(opage(outs(false, 0, 10)).await, out);
    }

    async fn selection_lists_filter_and_page_by_id(e: &ReadEngine) {
        let store = &*e.store;
        let model = add_model(&e.raw).await;
        let s1 = pick(store, "default", "Cup", Some("r1"), Some(model), T0).await;
        let s2 = pick(store, "default", "Plate", Some("r2"), None, T0).await;
        let s3 = pick(store, "default", "Cup", Some("r1"), Some(model), T0).await;
        let s4 = pick(store, "other", "Cup", None, None, T0).await;
        let o1 = tell(store, Some(s1), "Cup", "Model", true, Some("r1")).await;

        let all = store.list_selections(selections(10)).await.unwrap();
        assert_eq!(ids(&all, |r| r.id), vec![s1, s2, s3, s4], "by id");
        let first = &all[0];
        assert_eq!(
            (
                first.action.as_str(),
                first.mode.as_str(),
                first.object_class.as_str(),
                first.robot_id.as_deref(),
                first.decision.as_str(),
                first.model_id,
                first.model_class.as_deref(),
                first.t,
                first.created_at.as_str(),
                first.outcome_id,
            ),
            (
                "grasp",
                "default",
                "urn:test#Cup",
                Some("r1"),
                "generalised",
                Some(model),
                Some("urn:test#Model"),
                1,
                T0,
                Some(o1),
            )
        );
        assert_eq!(first.response, format!("{{\"selection_id\":{s1}}}"));
        assert_eq!(all[2].t, 2, "t as stored with the selection");
        assert_eq!(all[3].t, 1, "P_t is per (action, mode, object)");

        let with = |f: SelectionFilter| async move {
            let rows = store.list_selections(f).await.unwrap();
            ids(&rows, |r| r.id)
        };
        let base = selections(10);
        let pending = SelectionFilter {
            pending: Some(true),
            ..base.clone()
        };
        assert_eq!(with(pending).await, vec![s3], "a model and no outcome");
        let settled = SelectionFilter {
            pending: Some(false),
            ..base.clone()
        };
        assert_eq!(with(settled).await, vec![s1, s2, s4]);
        let cup = SelectionFilter {
            object_class: Some("urn:test#Cup".into()),
            ..base.clone()
        };
        assert_eq!(with(cup).await, vec![s1, s3, s4]);
        let r2 = SelectionFilter {
            robot_id: Some("r2".into()),
            ..base.clone()
        };
        assert_eq!(with(r2).await, vec![s2]);
        let other = SelectionFilter {
            mode: Some("other".into()),
            ..base.clone()
        };
        assert_eq!(with(other).await, vec![s4]);
        let push = SelectionFilter {
            action: Some("push".into()),
            ..base.clone()
        };
        assert!(with(push).await.is_empty());
        let page = SelectionFilter {
            after_id: s1,
            limit: 2,
            ..base.clone()
        };
        assert_eq!(with(page).await, vec![s2, s3], "keyset page");
        let last = SelectionFilter {
            after_id: s4,
            ..base
        };
        assert!(with(last).await.is_empty());

        let got = store.get_selection(s1).await.unwrap();
        assert_eq!(got.as_ref(), Some(first), "get equals the listed record");
        assert_eq!(store.get_selection(s4 + 100).await.unwrap(), None);
    }

    async fn a_selection_keeps_the_policy_that_made_it(e: &ReadEngine) {
        let store = &*e.store;
        let model = add_model(&e.raw).await;
        let thompson = Policy::thompson(0.25).unwrap();
        let s1 = pick(store, "default", "Cup", None, Some(model), T0).await;
        let s2 = pick_with(store, "default", "Cup", None, Some(model), T0, thompson).await;
        let s3 = pick_with(store, "default", "Plate", None, None, T0, Policy::Paper).await;
        let all = store.list_selections(selections(10)).await.unwrap();
        let policies: Vec<(i64, &str)> = all.iter().map(|r| (r.id, r.policy.as_str())).collect();
        assert_eq!(
            policies,
            vec![(s1, "paper"), (s2, "thompson:w=0.25"), (s3, "paper")]
        );
        let got = store.get_selection(s2).await.unwrap().unwrap();
        assert_eq!(got.policy, "thompson:w=0.25");
        assert_eq!(got.policy.parse::<Policy>().unwrap(), thompson);
    }

    /// Issue 20: the propensity and its method are stored with the
    /// selection, listed, exported beside the policy and the response, and
    /// read as absent for rows stored before they were recorded; the
    /// schema refuses a propensity outside [0, 1] or one without a method.
    async fn a_selection_keeps_its_propensity(e: &ReadEngine) {
        let store = &*e.store;
        let model = add_model(&e.raw).await;
        let thompson = Policy::thompson(0.5).unwrap();
        let estimated = Propensity {
            value: 0.375,
            method: PropensityMethod::Normal,
            error: None,
        };
        let s1 = pick_propensity(
            store,
            ("default", "Cup"),
            None,
            Some(model),
            T0,
            thompson,
            estimated,
        )
        .await;
        exec(
            &e.raw,
            "INSERT INTO selections (id, action, mode, object_class, decision, model_id, \
             model_class, t, response, created_at) VALUES (100, 'grasp', 'default', \
             'urn:test#Cup', 'generalised', 1, 'urn:test#Model', 0, '{\"old\":true}', \
             '2020-01-01T00:00:00.000Z')",
        )
        .await;
        let all = store.list_selections(selections(10)).await.unwrap();
        let got: Vec<(i64, Option<f64>, Option<&str>)> = all
            .iter()
            .map(|r| (r.id, r.propensity, r.propensity_method.as_deref()))
            .collect();
        assert_eq!(
            got,
            vec![
                (s1, Some(0.375), Some("estimated:normal")),
                (100, None, None)
            ]
        );
        let one = store.get_selection(s1).await.unwrap().unwrap();
        assert_eq!(
            (one.propensity, one.propensity_method.as_deref()),
            (Some(0.375), Some("estimated:normal"))
        );
        tell(store, Some(s1), "Cup", "Model", true, None).await;
        tell(store, Some(100), "Cup", "Model", false, None).await;
        let filter = ExportFilter {
            action: None,
            mode: None,
            up_to_id: i64::MAX,
        };
        let rows = store.export_page(filter, 0, 10).await.unwrap();
        let exported: Vec<_> = rows
            .iter()
            .map(|r| {
                (
                    r.policy.as_deref(),
                    r.propensity,
                    r.propensity_method.as_deref(),
                    r.selection_response.as_deref(),
                )
            })
            .collect();
        assert_eq!(
            exported,
            vec![
                (
                    Some("thompson:w=0.5"),
                    Some(0.375),
                    Some("estimated:normal"),
                    Some(format!("{{\"selection_id\":{s1}}}").as_str())
                ),
                (Some("paper"), None, None, Some("{\"old\":true}")),
            ]
        );
        for bad in [
            "1.5, 'exact'",
            "-0.1, 'exact'",
            "0.5, NULL",
            "NULL, 'exact'",
            "0.5, 'guessed'",
        ] {
            let sql = format!(
                "INSERT INTO selections (id, action, mode, object_class, decision, t, response, \
                 created_at, propensity, propensity_method) VALUES (200, 'grasp', 'default', \
                 'urn:test#Cup', 'none', 0, '{{}}', '2020-01-01T00:00:00.000Z', {bad})"
            );
            assert!(try_exec(&e.raw, &sql).await.is_err(), "{bad} was accepted");
        }
    }

    async fn outcome_lists_filter_by_every_field_and_since(e: &ReadEngine) {
        let store = &*e.store;
        let s1 = pick(store, "default", "Cup", Some("r1"), None, T0).await;
        let o1 = tell(store, Some(s1), "Cup", "Bowl", true, Some("r1")).await;
        let o2 = tell(store, None, "Plate", "Model", false, Some("r2")).await;
        let o3 = tell(store, None, "Cup", "Model", false, None).await;
        outcome_at(&e.raw, "2020-01-01T00:00:00.000Z", "grasp", "r3", true).await;
        outcome_at(&e.raw, "2020-01-02T00:00:00.000Z", "push", "r3", false).await;
        let (o4, o5) = (o3 + 1, o3 + 2);

        let all = store.list_outcomes(outcomes(10)).await.unwrap();
        assert_eq!(ids(&all, |r| r.id), vec![o1, o2, o3, o4, o5]);
        let first = &all[0];
        assert_eq!(
            (
                first.row.selection_id,
                first.row.action.as_str(),
                first.row.mode.as_str(),
                first.row.object_class.as_str(),
                first.row.model_class.as_str(),
                first.row.success,
                first.row.robot_id.as_deref(),
            ),
            (
                Some(s1),
                "grasp",
                "default",
                "urn:test#Cup",
                "urn:test#Bowl",
                true,
                Some("r1")
            )
        );
        assert_eq!(first.row.details, serde_json::json!({"object": "Cup"}));
        assert!(!all[1].row.success && all[3].row.success && !all[4].row.success);
        assert_eq!(all[3].created_at, "2020-01-01T00:00:00.000Z");

        let with = |f: OutcomeFilter| async move {
            let rows = store.list_outcomes(f).await.unwrap();
            ids(&rows, |r| r.id)
        };
        let base = outcomes(10);
        for (f, expected) in [
            (
                OutcomeFilter {
                    object_class: Some("urn:test#Cup".into()),
                    ..base.clone()
                },
                vec![o1, o3, o4, o5],
            ),
            (
                OutcomeFilter {
                    model_class: Some("urn:test#Model".into()),
                    ..base.clone()
                },
                vec![o2, o3, o4, o5],
            ),
            (
                OutcomeFilter {
                    robot_id: Some("r3".into()),
                    ..base.clone()
                },
                vec![o4, o5],
            ),
            (
                OutcomeFilter {
                    action: Some("push".into()),
                    ..base.clone()
                },
                vec![o5],
            ),
            (
                OutcomeFilter {
                    mode: Some("other".into()),
                    ..base.clone()
                },
                vec![],
            ),
            (
                // At or after: the second fixed outcome is exactly at it.
                OutcomeFilter {
                    since: Some("2020-01-02T00:00:00.000Z".into()),
                    ..base.clone()
                },
                vec![o1, o2, o3, o5],
            ),
            (
                OutcomeFilter {
                    since: Some("2020-01-02T00:00:00.001Z".into()),
                    ..base.clone()
                },
                vec![o1, o2, o3],
            ),
            (
                OutcomeFilter {
                    after_id: o1,
                    limit: 3,
                    ..base.clone()
                },
                vec![o2, o3, o4],
            ),
        ] {
            assert_eq!(with(f.clone()).await, expected, "{f:?}");
        }
    }

    async fn histogram_buckets_are_timestamp_prefixes(e: &ReadEngine) {
        let store = &*e.store;
        let hist = |bucket, action: Option<&str>, max_buckets| {
            let q = HistogramQuery {
                bucket,
                action: action.map(str::to_string),
                mode: None,
                max_buckets,
            };
            async move { store.outcome_histogram(q).await.unwrap() }
        };
        assert!(hist(Bucket::Hour, None, 10).await.is_empty());
        for (at, success) in [
            ("2026-12-14T17:51:43.123Z", true),
            ("2026-12-14T17:51:59.999Z", false),
            ("2026-12-14T17:52:00.000Z", true),
            ("2026-12-14T18:00:00.000Z", false),
            ("2026-12-15T00:00:00.000Z", true),
        ] {
            outcome_at(&e.raw, at, "grasp", "r1", success).await;
        }
        outcome_at(&e.raw, "2026-12-15T00:00:30.000Z", "push", "r1", false).await;
        let b = |bucket: &str, successes, failures| BucketCounts {
            bucket: bucket.into(),
            successes,
            failures,
        };
        assert_eq!(
            hist(Bucket::Minute, Some("grasp"), 10).await,
            vec![
                b("2026-12-14T17:51", 1, 1),
                b("2026-12-14T17:52", 1, 0),
                b("2026-12-14T18:00", 0, 1),
                b("2026-12-15T00:00", 1, 0),
            ]
        );
        assert_eq!(
            hist(Bucket::Hour, None, 10).await,
            vec![
                b("2026-12-14T17", 2, 1),
                b("2026-12-14T18", 0, 1),
                b("2026-12-15T00", 1, 1),
            ]
        );
        assert_eq!(
            hist(Bucket::Day, None, 10).await,
            vec![b("2026-12-14", 2, 2), b("2026-12-15", 1, 1)]
        );
        assert_eq!(
            hist(Bucket::Minute, None, 2).await,
            vec![b("2026-12-14T18:00", 0, 1), b("2026-12-15T00:00", 1, 1)],
            "the latest buckets, oldest first"
        );
        assert_eq!(
            hist(Bucket::Day, Some("push"), 10).await,
            vec![b("2026-12-15", 0, 1)]
        );
        let other_mode = HistogramQuery {
            bucket: Bucket::Day,
            action: None,
            mode: Some("other".into()),
            max_buckets: 10,
        };
        assert!(
            store
                .outcome_histogram(other_mode)
                .await
                .unwrap()
                .is_empty()
        );
    }

    async fn selections_are_counted_per_action_over_every_mode(e: &ReadEngine) {
        let store = &*e.store;
        assert!(store.selections_per_action().await.unwrap().is_empty());
        for (mode, object) in [("default", "Cup"), ("side", "Cup"), ("default", "Bowl")] {
            pick(store, mode, object, None, None, "2026-12-14T10:00:00.000Z").await;
        }
        assert_eq!(
            store.selections_per_action().await.unwrap(),
            vec![("grasp".to_string(), 3)]
        );
    }

    async fn robots_are_ordered_by_byte_order_with_their_counts(e: &ReadEngine) {
        let store = &*e.store;
        let all = || RobotPage {
            after_robot_id: None,
            limit: 100,
        };
        assert!(store.robot_activity(all()).await.unwrap().is_empty());
        // Byte order: 'R' < 'r', '-' < '_'; a locale collation would differ.
        pick(
            store,
            "default",
            "Cup",
            Some("robot-a"),
            None,
            "2026-12-14T10:00:00.000Z",
        )
        .await;
        pick(
            store,
            "default",
            "Cup",
            Some("robot-a"),
            None,
            "2026-12-14T12:00:00.000Z",
        )
        .await;
        pick(
            store,
            "default",
            "Cup",
            Some("Robot-b"),
            None,
            "2026-12-14T09:00:00.000Z",
        )
        .await;
        pick(
            store,
            "default",
            "Cup",
            None,
            None,
            "2026-12-14T23:00:00.000Z",
        )
        .await;
        outcome_at(&e.raw, "2026-12-14T11:00:00.000Z", "grasp", "robot-a", true).await;
        outcome_at(
            &e.raw,
            "2026-12-14T13:00:00.000Z",
            "grasp",
            "Robot-b",
            false,
        )
        .await;
        outcome_at(&e.raw, "2026-12-14T14:00:00.000Z", "grasp", "robot_c", true).await;
        outcome_at(
            &e.raw,
            "2026-12-14T15:00:00.000Z",
            "grasp",
            "robot_c",
            false,
        )
        .await;
        let r = |id: &str, selections, outcomes, successes, last: &str| RobotActivity {
            robot_id: id.into(),
            selections,
            outcomes,
            successes,
            failures: outcomes - successes,
            last_seen: Some(last.into()),
        };
        assert_eq!(
            store.robot_activity(all()).await.unwrap(),
            vec![
                r("Robot-b", 1, 1, 0, "2026-12-14T13:00:00.000Z"),
                r("robot-a", 2, 1, 1, "2026-12-14T12:00:00.000Z"),
                r("robot_c", 0, 2, 1, "2026-12-14T15:00:00.000Z"),
            ]
        );
        // A page starts after its cursor in byte order and counts whole
        // robots: robot-a's selections and outcome are all on its page.
        let page = |after: Option<&str>, limit| RobotPage {
            after_robot_id: after.map(str::to_string),
            limit,
        };
        assert_eq!(
            store.robot_activity(page(None, 1)).await.unwrap(),
            vec![r("Robot-b", 1, 1, 0, "2026-12-14T13:00:00.000Z")]
        );
        assert_eq!(
            store
                .robot_activity(page(Some("Robot-b"), 1))
                .await
                .unwrap(),
            vec![r("robot-a", 2, 1, 1, "2026-12-14T12:00:00.000Z")]
        );
        assert_eq!(
            store
                .robot_activity(page(Some("robot-a"), 5))
                .await
                .unwrap(),
            vec![r("robot_c", 0, 2, 1, "2026-12-14T15:00:00.000Z")]
        );
        assert!(
            store
                .robot_activity(page(Some("robot_c"), 5))
                .await
                .unwrap()
                .is_empty()
        );
    }

    async fn group_snapshots_hold_counts_and_p_t_in_the_order_asked(e: &ReadEngine) {
        let store = &*e.store;
        pick(store, "default", "Cup", None, None, T0).await;
        pick(store, "default", "Cup", None, None, T0).await;
        pick(store, "other", "Plate", None, None, T0).await;
        tell(store, None, "Cup", "Model", true, None).await;
        tell(store, None, "Cup", "Model", false, None).await;
        tell(store, None, "Cup", "Bowl", true, None).await;
        tell(store, None, "Saucer", "Model", false, None).await;
        let groups = vec![
            group("grasp", "other"),
            group("push", "default"),
            group("grasp", "default"),
        ];
        let snaps = store.group_snapshots(groups).await.unwrap();
        assert_eq!(snaps.len(), 3);
        let (other, push, grasp) = (&snaps[0], &snaps[1], &snaps[2]);
        assert!(other.counts.is_empty());
        assert_eq!(other.states["urn:test#Plate"].t, 1);
        assert!(push.counts.is_empty() && push.states.is_empty());
        let c = |o: &str, m: &str| {
            let k = (format!("urn:test#{o}"), format!("urn:test#{m}"));
            grasp
                .counts
                .get(&k)
                .map(|c| (c.of(0).successes, c.of(0).failures))
        };
        assert_eq!(grasp.counts.len(), 3);
        assert_eq!(c("Cup", "Model"), Some((1, 1)));
        assert_eq!(c("Cup", "Bowl"), Some((1, 0)));
        assert_eq!(c("Saucer", "Model"), Some((0, 1)));
        assert_eq!(grasp.states.len(), 1);
        let cup = &grasp.states["urn:test#Cup"];
        assert_eq!(cup.t, 2);
        assert_eq!(cup.log_p, vec![("urn:test#Model".to_string(), -1.5)]);
        assert!(store.group_snapshots(Vec::new()).await.unwrap().is_empty());
    }

    /// Each cycle stores a selection (P_t) and then its outcome (counts):
    /// in one snapshot t is the number of outcomes or one more, whatever
    /// ran between the two queries.
    async fn a_group_snapshot_is_one_snapshot(e: &ReadEngine) {
        let store = Arc::clone(&e.store);
        let writer = {
            let store = Arc::clone(&store);
            tokio::spawn(async move {
                for _ in 0..60 {
                    pick(&*store, "default", "Cup", None, None, T0).await;
                    tell(&*store, None, "Cup", "Model", true, None).await;
                }
            })
        };
        let mut reads = 0;
        while !writer.is_finished() || reads == 0 {
            let snap = store
                .group_snapshots(vec![group("grasp", "default")])
                .await
                .unwrap()
                .pop()
                .unwrap();
            let t = snap.states.get("urn:test#Cup").map_or(0, |s| s.t);
            let n = snap
                .counts
                .get(&("urn:test#Cup".to_string(), "urn:test#Model".to_string()))
                .map_or(0, |c| c.of(0).successes);
            assert!(
                t == n || t == n + 1,
                "t = {t} with {n} outcomes: two snapshots"
            );
            reads += 1;
        }
        writer.await.unwrap();
    }

    async fn counts_and_objects_with_experience(e: &ReadEngine) {
        let store = &*e.store;
        tell(store, None, "apple", "Model", true, None).await;
        tell(store, None, "apple", "Bowl", false, None).await;
        tell(store, None, "apple", "Bowl", false, None).await;
        pick(store, "default", "Banana", None, None, T0).await;
        pick(store, "other", "Zucchini", None, None, T0).await;
        let counts = store.counts_for_object(key("apple")).await.unwrap();
        let pairs: HashMap<&str, (u64, u64)> = counts
            .iter()
            .map(|(m, c)| (m.as_str(), (c.of(0).successes, c.of(0).failures)))
            .collect();
        assert_eq!(
            pairs,
            HashMap::from([("urn:test#Model", (1, 0)), ("urn:test#Bowl", (0, 2))])
        );
        assert!(
            store
                .counts_for_object(key("Banana"))
                .await
                .unwrap()
                .is_empty()
        );
        assert_eq!(
            store
                .objects_with_experience(group("grasp", "default"))
                .await
                .unwrap(),
            vec!["urn:test#Banana".to_string(), "urn:test#apple".to_string()],
            "counts or P_t, once each, in byte order"
        );
        assert_eq!(
            store
                .objects_with_experience(group("grasp", "other"))
                .await
                .unwrap(),
            vec!["urn:test#Zucchini".to_string()]
        );
    }

    async fn tell_in(store: &dyn Store, mode: &str, object: &str, model: &str, success: bool) {
        let plan = Tell {
            selection: None,
            mode: mode.into(),
            object: object.into(),
            model_class: format!("urn:test#{model}"),
            success,
            robot: None,
        };
        let op = OutcomeOp {
            claim: None,
            plan: Box::new(plan),
        };
        assert!(matches!(
            store.report(op).await.unwrap(),
            Reported::Recorded(_)
        ));
    }

    async fn pair_counts_page_by_key_in_byte_order(e: &ReadEngine) {
        let store = &*e.store;
        let page = |mode: Option<&str>, after: Option<PairKey>, limit| PairFilter {
            action: Some("grasp".into()),
            mode: mode.map(str::to_string),
            after,
            limit,
        };
        assert!(
            store
                .pair_counts_page(page(None, None, 10))
                .await
                .unwrap()
                .is_empty()
        );
        // Byte order: 'C' < 'c', '-' < '_', "default" < "side".
        for (mode, object, model, success) in [
            ("side", "Cup", "Model", true),
            ("default", "cup", "Model", false),
            ("default", "Cup_b", "Model", true),
            ("default", "Cup-b", "Model", true),
            ("default", "Cup", "Bowl", false),
            ("default", "Cup", "Model", true),
            ("default", "Cup", "Model", true),
        ] {
            tell_in(store, mode, object, model, success).await;
        }
        let k = |mode: &str, object: &str, model: &str| PairKey {
            action: "grasp".into(),
            mode: mode.into(),
            object_class: format!("urn:test#{object}"),
            model_class: format!("urn:test#{model}"),
            lineage: 0,
        };
        let expected = vec![
            (k("default", "Cup", "Bowl"), Counts::new(0, 1)),
            (k("default", "Cup", "Model"), Counts::new(2, 0)),
            (k("default", "Cup-b", "Model"), Counts::new(1, 0)),
            (k("default", "Cup_b", "Model"), Counts::new(1, 0)),
            (k("default", "cup", "Model"), Counts::new(0, 1)),
            (k("side", "Cup", "Model"), Counts::new(1, 0)),
        ];
        let got = |rows: Vec<PairCounts>| -> Vec<(PairKey, Counts)> {
            rows.into_iter().map(|r| (r.key, r.counts)).collect()
        };
        assert_eq!(
            got(store.pair_counts_page(page(None, None, 10)).await.unwrap()),
            expected
        );
        // Pages of two, each after the last key of the one before.
        let mut paged = Vec::new();
        let mut after = None;
        loop {
            let rows = got(store
                .pair_counts_page(page(None, after.clone(), 2))
                .await
                .unwrap());
            if rows.is_empty() {
                break;
            }
            assert!(rows.len() <= 2);
            after = rows.last().map(|r| r.0.clone());
            paged.extend(rows);
        }
        assert_eq!(paged, expected);
        assert_eq!(
            got(store
                .pair_counts_page(page(Some("side"), None, 10))
                .await
                .unwrap()),
            expected[5..].to_vec()
        );
        let other = PairFilter {
            action: Some("push".into()),
            ..page(None, None, 10)
        };
        assert!(store.pair_counts_page(other).await.unwrap().is_empty());
    }

    async fn p_t_rows_are_counted_per_object(e: &ReadEngine) {
        let store = &*e.store;
        assert!(store.states_per_object().await.unwrap().is_empty());
        for (mode, object) in [
            ("default", "cup"),
            ("side", "Cup"),
            ("default", "Cup"),
            ("default", "Cup"),
        ] {
            pick(store, mode, object, None, None, T0).await;
        }
        // One row per (action, mode, object), however many selections.
        assert_eq!(
            store.states_per_object().await.unwrap(),
            vec![
                ("urn:test#Cup".to_string(), 2),
                ("urn:test#cup".to_string(), 1)
            ]
        );
    }

    async fn export_pages_join_the_selection_up_to_a_fixed_id(e: &ReadEngine) {
        let store = &*e.store;
        assert_eq!(store.last_outcome_id().await.unwrap(), 0);
        let model = add_model(&e.raw).await;
        let s1 = pick(store, "default", "Cup", Some("r1"), Some(model), T0).await;
        pick(store, "default", "Cup", Some("r1"), Some(model), T0).await;
        let s3 = pick(store, "default", "Cup", Some("r1"), Some(model), T0).await;
        let o1 = tell(store, Some(s3), "Cup", "Model", true, Some("r1")).await;
        let o2 = tell(store, None, "Plate", "Bowl", false, None).await;
        outcome_at(&e.raw, "2020-01-01T00:00:00.000Z", "push", "r9", true).await;
        let o3 = o2 + 1;
        let last = store.last_outcome_id().await.unwrap();
        assert_eq!(last, o3);
        let o4 = tell(store, Some(s1), "Cup", "Model", false, None).await;

        let filter = ExportFilter {
            action: None,
            mode: None,
            up_to_id: last,
        };
        let rows = store.export_page(filter.clone(), 0, 10).await.unwrap();
        assert_eq!(
            ids(&rows, |r| r.outcome_id),
            vec![o1, o2, o3],
            "up to the id fixed at the start: {o4} is left out"
        );
        let r = &rows[0];
        assert_eq!(
            (
                r.selection_id,
                r.decision.map(Decision::as_str),
                r.selection_t,
                r.model_id,
                r.success,
                r.robot_id.as_deref(),
                r.object_class.as_str(),
                r.model_class.as_str(),
            ),
            (
                Some(s3),
                Some("generalised"),
                Some(3),
                Some(model),
                true,
                Some("r1"),
                "urn:test#Cup",
                "urn:test#Model",
            )
        );
        assert_eq!(r.details, serde_json::json!({"object": "Cup"}));
        let direct = &rows[1];
        assert_eq!(
            (
                direct.selection_id,
                direct.decision.map(Decision::as_str),
                direct.selection_t
            ),
            (None, None, None)
        );
        assert!(!direct.success);
        assert_eq!(rows[2].created_at, "2020-01-01T00:00:00.000Z");
        assert_eq!(
            rows[2].details,
            serde_json::json!({"at": "2020-01-01T00:00:00.000Z"})
        );

        let page = |after, limit| store.export_page(filter.clone(), after, limit);
        assert_eq!(
            ids(&page(0, 2).await.unwrap(), |r| r.outcome_id),
            vec![o1, o2]
        );
        assert_eq!(ids(&page(o2, 2).await.unwrap(), |r| r.outcome_id), vec![o3]);
        assert!(page(o3, 2).await.unwrap().is_empty());
        let push = ExportFilter {
            action: Some("push".into()),
            ..filter.clone()
        };
        let pushed = store.export_page(push, 0, 10).await.unwrap();
        assert_eq!(ids(&pushed, |r| r.outcome_id), vec![o3]);
        let everything = ExportFilter {
            up_to_id: i64::MAX,
            mode: Some("default".into()),
            ..filter
        };
        let rows = store.export_page(everything, 0, 10).await.unwrap();
        assert_eq!(ids(&rows, |r| r.outcome_id), vec![o1, o2, o3, o4]);
        assert_eq!(rows[3].selection_t, Some(1));
    }

    /// The views of the service over each engine: the same requests give
    /// the same answers (timestamps aside), so PostgreSQL can serve the
    /// read API unchanged.
    mod views {
        use super::*;
        use suitgraph::catalog::{ActiveOntology, Catalog, Knowledge};
        use suitgraph::ontology::{Format, Limits, Taxonomy, load};
        use suitgraph::service::report::{Recorded, ReportRequest};
        use suitgraph::service::select::{SelectRequest, Selected, SelectionAnswer};
        use suitgraph::service::views::{OutcomeQuery, Paging, SelectionQuery};
        use suitgraph::service::{Service, ServiceError};
        use suitgraph::store::{ModelRecord, OntologyRecord};

        const NS: &str = "https://suitgraph.dev/ontologies/household#";
        const MODELS: [&str; 3] = ["Apple", "SugarBox", "ChipsCan"];

        fn render_selection(_: &Taxonomy, s: &Selected<'_>) -> Result<String, ServiceError> {
            Ok(format!("{{\"selection_id\":{},\"t\":{}}}", s.id, s.t))
        }

        fn render_outcome(_: &Catalog, r: &Recorded<'_>) -> Result<String, ServiceError> {
            Ok(format!("{{\"outcome_id\":{}}}", r.outcome_id))
        }

        /// A service on the bundled household ontology with three grasp
        /// models, stored in the engine and in the catalog alike.
        async fn service(e: &ReadEngine) -> Service {
            let bytes = include_bytes!("../ontologies/household.owl");
            let taxonomy = load(bytes, Format::RdfXml, &Limits::default())
                .unwrap()
                .taxonomy;
            let ontology = Arc::new(ActiveOntology {
                carried: Default::default(),
                record: OntologyRecord {
                    id: 1,
                    sha256: String::new(),
                    format: "rdfxml".into(),
                    classes: 0,
                    subclass_edges: 0,
                    max_depth: 0,
                    multi_parent_classes: 0,
                    warnings: Vec::new(),
                    active: true,
                    created_at: String::new(),
                },
                taxonomy,
            });
            let mut models = Vec::new();
            for (i, class) in MODELS.iter().enumerate() {
                let id = i as i64 + 1;
                exec(
                    &e.raw,
                    &format!(
                        "INSERT INTO models (id, action, mode, object_class, name, lineage, \
                         created_at) VALUES ({id}, 'grasp', 'default', '{NS}{class}', 'm{id}', \
                         {id}, '2026-01-01T00:00:00.000Z')"
                    ),
                )
                .await;
                models.push(ModelRecord {
                    id,
                    action: "grasp".into(),
                    mode: "default".into(),
                    object_class: format!("{NS}{class}"),
                    name: format!("m{id}"),
                    parameters: serde_json::Value::Null,
                    uri: None,
                    training_executions: 0,
                    training_successes: 0,
                    promoted_from: None,
                    lineage: id,
                    created_at: "2026-01-01T00:00:00.000Z".into(),
                    retired_at: None,
                });
            }
            let catalog = Catalog::new(ontology, models, Vec::new(), Vec::new());
            Service::new(Arc::clone(&e.store), Arc::new(Knowledge::new(catalog)))
        }

        /// Seeded selections for three objects, each answered by an outcome
        /// but the last, so that every view has something to show.
        async fn script(svc: &Service) {
            for (i, object) in [
                "Orange",
                "CrackerBox",
                "Orange",
                "Banana",
                "Orange",
                "CrackerBox",
            ]
            .iter()
            .enumerate()
            {
                let answer = svc
                    .select(
                        SelectRequest {
                            action: "grasp".into(),
                            mode: "default".into(),
                            object_class: (*object).into(),
                            robot_id: Some(format!("robot-{}", i % 2)),
                            seed: 7 + i as u64,
                            exclude: Vec::new(),
                        },
                        None,
                        render_selection,
                    )
                    .await
                    .unwrap();
                let SelectionAnswer::Created { response, decision } = answer else {
                    panic!("no key, so created");
                };
                let doc: serde_json::Value = serde_json::from_str(&response).unwrap();
                let id = doc["selection_id"].as_i64().unwrap();
                if i < 5 && decision != Decision::None {
                    svc.report(
                        ReportRequest {
                            target: suitgraph::service::report::OutcomeTarget::Selection(id),
                            success: i % 3 != 1,
                            robot_id: Some(format!("robot-{}", i % 2)),
                            details: serde_json::json!({"i": i}),
                        },
                        None,
                        render_outcome,
                    )
                    .await
                    .unwrap();
                }
            }
        }

        /// Every view as text, without the times the engines stamped.
        async fn answers(svc: &Service) -> Vec<String> {
            let mut out = Vec::new();
            let v = svc
                .suitability("grasp".into(), "default".into(), None, false)
                .await
                .unwrap();
            out.push(format!(
                "suitability {} {} {:?} {:?}",
                v.action, v.tau, v.objects, v.unresolved
            ));
            let v = svc
                .suitability("grasp".into(), "default".into(), Some("Orange"), false)
                .await
                .unwrap();
            out.push(format!("suitability Orange {:?}", v.objects));
            let v = svc.suitability_for_every_action("Orange").await.unwrap();
            out.push(format!("every action {:?}", v.entries));
            let group = GroupKey {
                action: "grasp".into(),
                mode: "default".into(),
            };
            let v = svc.taxonomy(None, 1000, Some(group)).await.unwrap();
            let statuses: Vec<_> = v.entries.iter().map(|e| (e.class, &e.status)).collect();
            out.push(format!("taxonomy {:?} {statuses:?}", v.group));
            let v = svc
                .cluster("Orange", "grasp".into(), "default".into())
                .await
                .unwrap();
            out.push(format!("cluster {:?}", v.candidates));
            let page = Paging::new(Some(2), 0).unwrap();
            let mut after = page;
            loop {
                let l = svc
                    .list_selections(SelectionQuery::default(), after)
                    .await
                    .unwrap();
                let rows: Vec<_> = l
                    .page
                    .items
                    .iter()
                    .map(|r| {
                        (
                            r.id,
                            &r.object_class,
                            &r.decision,
                            r.model_id,
                            r.t,
                            r.outcome_id,
                        )
                    })
                    .collect();
                out.push(format!("selections {rows:?} {:?}", l.page.next_after));
                match l.page.next_after {
                    Some(id) => after = Paging::new(Some(2), id).unwrap(),
                    None => break,
                }
            }
            let pending = SelectionQuery {
                pending: Some(true),
                ..SelectionQuery::default()
            };
            let l = svc.list_selections(pending, page).await.unwrap();
            out.push(format!("pending {:?}", ids(&l.page.items, |r| r.id)));
            let orange = OutcomeQuery {
                object_class: Some("Orange".into()),
                ..OutcomeQuery::default()
            };
            let l = svc
                .list_outcomes(orange, Paging::new(None, 0).unwrap())
                .await
                .unwrap();
            let rows: Vec<_> = l
                .page
                .items
                .iter()
                .map(|r| {
                    (
                        r.id,
                        r.row.selection_id,
                        &r.row.model_class,
                        r.row.success,
                        &r.row.details,
                    )
                })
                .collect();
            out.push(format!("outcomes {rows:?}"));
            let robots: Vec<_> = svc
                .robots(None, None)
                .await
                .unwrap()
                .0
                .into_iter()
                .map(|r| {
                    (
                        r.robot_id,
                        r.selections,
                        r.outcomes,
                        r.successes,
                        r.failures,
                    )
                })
                .collect();
            out.push(format!("robots {robots:?}"));
            let h = svc.histogram(Bucket::Day, None, None, None).await.unwrap();
            let total: (i64, i64) = h
                .iter()
                .fold((0, 0), |(s, f), b| (s + b.successes, f + b.failures));
            out.push(format!("histogram {total:?}"));
            let mut export = svc.export(None, None).await.unwrap();
            while let Some(rows) = export.next_page().await.unwrap() {
                let rows: Vec<_> = rows
                    .iter()
                    .map(|r| {
                        (
                            r.outcome_id,
                            r.selection_id,
                            &r.decision,
                            r.selection_t,
                            r.success,
                        )
                    })
                    .collect();
                out.push(format!("export {rows:?}"));
            }
            out
        }

        #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
        async fn every_view_answers_the_same_on_both_engines() {
            let lite = super::sqlite().await.unwrap();
            let svc = service(&lite).await;
            script(&svc).await;
            let on_sqlite = answers(&svc).await;
            // The script gives every view something to show.
            let text = on_sqlite.join("\n");
            assert!(text.contains("Generalised"), "{text}");
            assert!(
                text.contains("robot-0") && text.contains("robot-1"),
                "{text}"
            );
            assert!(
                on_sqlite
                    .iter()
                    .filter(|l| l.starts_with("selections"))
                    .count()
                    == 3
            );
            let Some(pg) = super::postgres().await else {
                return;
            };
            let svc = service(&pg).await;
            script(&svc).await;
            let on_postgres = answers(&svc).await;
            for (a, b) in on_sqlite.iter().zip(&on_postgres) {
                assert_eq!(a, b, "SQLite and PostgreSQL differ");
            }
            assert_eq!(on_sqlite.len(), on_postgres.len());
        }
    }

    macro_rules! read_engine {
        ($engine:ident: $($case:ident),* $(,)?) => {
            mod $engine {
                $(
                    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                    async fn $case() {
                        let Some(e) = super::$engine().await else {
                            return;
                        };
                        super::$case(&e).await;
                    }
                )*
            }
        };
    }

    macro_rules! read_cases {
        ($($engine:ident),*) => {
            $(
                read_engine!($engine:
                    selection_lists_filter_and_page_by_id,
                    a_selection_keeps_the_policy_that_made_it,
                    a_selection_keeps_its_propensity,
                    outcome_lists_filter_by_every_field_and_since,
                    histogram_buckets_are_timestamp_prefixes,
                    robots_are_ordered_by_byte_order_with_their_counts,
                    selections_are_counted_per_action_over_every_mode,
                    group_snapshots_hold_counts_and_p_t_in_the_order_asked,
                    a_group_snapshot_is_one_snapshot,
                    counts_and_objects_with_experience,
                    export_pages_join_the_selection_up_to_a_fixed_id,
                    pair_counts_page_by_key_in_byte_order,
                    p_t_rows_are_counted_per_object,
                    lists_page_newest_first_in_both_directions,
                );
            )*
        };
    }

    read_cases!(sqlite, postgres);
}

/// The catalog part of the interface ([`suitgraph::store::CatalogStore`]):
/// changes through [`suitgraph::store::CatalogTx`], reads, and the catalog
/// version, on every engine.
mod catalog {
    use std::collections::HashMap;
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::time::Duration;

    use super::{Select, SelectionOp};
    use suitgraph::suitability::Counts;

    use suitgraph::ontology::{Format, Limits};
    use suitgraph::service::catalog::{InitialOntology, load};
    use suitgraph::store::{
        CatalogTx, Inserted, IriMapping, MappingOrigin, ModelFilter, ModelRecord, NewModel,
        NewOntology, OutcomeOp, PairsMoved, Store,
    };
    use suitgraph::suitability::{Hyperparameters, Policy, PosteriorForm, SuitabilityState};

    use super::{key, report, select};

    const CUP: &str = "urn:test#Cup";
    const MUG: &str = "urn:test#Mug";

    fn new_model(class: &str, name: &str) -> NewModel {
        NewModel {
            action: "grasp".into(),
            mode: "default".into(),
            object_class: class.into(),
            name: name.into(),
            parameters: serde_json::json!({"gripper": "parallel", "width": 0.08}),
            uri: Some("https://models.example/grasp".into()),
            training_executions: 10,
            training_successes: 7,
            promoted_from: None,
            carry_evidence: false,
        }
    }

    fn new_ontology(source: &str, warnings: &[&str]) -> NewOntology {
        NewOntology {
            sha256: format!("{:0>64}", source.len()),
            format: "turtle".into(),
            source: source.as_bytes().to_vec(),
            classes: 3,
            subclass_edges: 2,
            max_depth: 2,
            multi_parent_classes: 0,
            warnings: warnings.iter().map(|w| w.to_string()).collect(),
        }
    }

    async fn commit(tx: Box<dyn CatalogTx>) -> u64 {
        tx.commit(Box::new(|_| {})).await.unwrap()
    }

    /// Registers a model in its own change; the model and the new version.
    async fn register(store: &dyn Store, class: &str, name: &str) -> (ModelRecord, u64) {
        let mut tx = store.begin_change().await.unwrap();
        let Inserted::Model { model, retired } = tx
            .insert_model(&new_model(class, name), false)
            .await
            .unwrap()
        else {
            panic!("{class} is vacant");
        };
        assert_eq!(retired, None);
        (model, commit(tx).await)
    }

    async fn active(store: &dyn Store) -> Vec<ModelRecord> {
        store
            .list_models(&ModelFilter {
                limit: 100,
                ..ModelFilter::default()
            })
            .await
            .unwrap()
    }

    pub async fn a_model_is_stored_read_and_listed(store: &dyn Store) {
        let (cup, _) = register(store, CUP, "cup grasp").await;
        assert!(cup.id > 0);
        assert_eq!(cup.object_class, CUP);
        assert_eq!(cup.parameters["width"], 0.08);
        assert_eq!(cup.uri.as_deref(), Some("https://models.example/grasp"));
        assert_eq!((cup.training_executions, cup.training_successes), (10, 7));
        assert_eq!(cup.retired_at, None);
        assert!(!cup.created_at.is_empty());
        assert_eq!(store.get_model(cup.id).await.unwrap(), Some(cup.clone()));
        assert_eq!(store.get_model(cup.id + 1000).await.unwrap(), None);

        let (mug, _) = register(store, MUG, "mug grasp").await;
        assert!(mug.id > cup.id);
        assert_eq!(active(store).await, vec![cup.clone(), mug.clone()]);
        let only_mug = store
            .list_models(&ModelFilter {
                object_class: Some(MUG),
                limit: 10,
                ..ModelFilter::default()
            })
            .await
            .unwrap();
        assert_eq!(only_mug, vec![mug.clone()]);
        let after_cup = store
            .list_models(&ModelFilter {
                after_id: cup.id,
                limit: 10,
                ..ModelFilter::default()
            })
            .await
            .unwrap();
        assert_eq!(after_cup, vec![mug.clone()], "keyset paging");
        let other_action = store
            .list_models(&ModelFilter {
                action: Some("pour"),
                limit: 10,
                ..ModelFilter::default()
            })
            .await
            .unwrap();
        assert!(other_action.is_empty());

        // The change sees its own writes, and the active set.
        let mut tx = store.begin_change().await.unwrap();
        assert_eq!(tx.model(cup.id).await.unwrap(), Some(cup.clone()));
        assert_eq!(
            tx.active_model("grasp", "default", CUP).await.unwrap(),
            Some(cup.clone())
        );
        assert_eq!(tx.active_model("grasp", "side", CUP).await.unwrap(), None);
        assert_eq!(tx.active_models().await.unwrap(), vec![cup, mug]);
        commit(tx).await;
    }

    pub async fn an_occupied_slot_is_refused_unless_replaced(store: &dyn Store) {
        let (first, _) = register(store, CUP, "first").await;
        let before = store.catalog_version().await.unwrap();

        let mut tx = store.begin_change().await.unwrap();
        let refused = tx
            .insert_model(&new_model(CUP, "second"), false)
            .await
            .unwrap();
        assert_eq!(refused, Inserted::Occupied(first.clone()));
        assert_eq!(commit(tx).await, before, "nothing written, no new version");
        assert_eq!(active(store).await, vec![first.clone()]);

        // Another mode is another slot.
        let mut side = new_model(CUP, "side");
        side.mode = "side".into();
        let mut tx = store.begin_change().await.unwrap();
        assert!(matches!(
            tx.insert_model(&side, false).await.unwrap(),
            Inserted::Model { .. }
        ));
        commit(tx).await;

        let mut tx = store.begin_change().await.unwrap();
        let Inserted::Model { model, retired } = tx
            .insert_model(&new_model(CUP, "second"), true)
            .await
            .unwrap()
        else {
            panic!("replace stores");
        };
        assert_eq!(retired, Some(first.id));
        commit(tx).await;
        let old = store.get_model(first.id).await.unwrap().unwrap();
        assert!(old.retired_at.is_some(), "the replaced model is retired");
        let in_default: Vec<i64> = active(store)
            .await
            .into_iter()
            .filter(|m| m.mode == "default")
            .map(|m| m.id)
            .collect();
        assert_eq!(in_default, vec![model.id]);
        let with_retired = store
            .list_models(&ModelFilter {
                include_retired: true,
                limit: 10,
                ..ModelFilter::default()
            })
            .await
            .unwrap();
        assert_eq!(with_retired.len(), 3);

        // Replacing in a vacant slot retires nothing.
        let mut tx = store.begin_change().await.unwrap();
        let Inserted::Model { retired, .. } =
            tx.insert_model(&new_model(MUG, "mug"), true).await.unwrap()
        else {
            panic!("stored");
        };
        assert_eq!(retired, None);
        commit(tx).await;
    }

    pub async fn retiring_twice_keeps_the_first_retirement(store: &dyn Store) {
        let (cup, _) = register(store, CUP, "cup").await;
        let mut tx = store.begin_change().await.unwrap();
        let retired = tx.retire_model(cup.id).await.unwrap().unwrap();
        commit(tx).await;
        let at = retired.retired_at.clone().expect("retired");
        assert!(active(store).await.is_empty());

        tokio::time::sleep(Duration::from_millis(5)).await;
        let version = store.catalog_version().await.unwrap();
        let mut tx = store.begin_change().await.unwrap();
        let again = tx.retire_model(cup.id).await.unwrap().unwrap();
        assert_eq!(commit(tx).await, version, "nothing changed, no new version");
        assert_eq!(again.retired_at.as_deref(), Some(at.as_str()));
        assert_eq!(store.get_model(cup.id).await.unwrap(), Some(again));

        let mut tx = store.begin_change().await.unwrap();
        assert_eq!(tx.retire_model(cup.id + 1000).await.unwrap(), None);
        commit(tx).await;

        // The slot is vacant again.
        let (next, _) = register(store, CUP, "cup again").await;
        assert!(next.id > cup.id);
    }

    pub async fn a_dropped_change_stores_nothing(store: &dyn Store) {
        let before = store.catalog_version().await.unwrap();
        let mut tx = store.begin_change().await.unwrap();
        tx.insert_model(&new_model(CUP, "dropped"), false)
            .await
            .unwrap();
        tx.put_action("grasp", &Hyperparameters::default(), Policy::default())
            .await
            .unwrap();
        drop(tx);
        // The next change waits for the rollback, then starts clean.
        let (cup, _) = register(store, CUP, "kept").await;
        assert_eq!(active(store).await, vec![cup]);
        let source = store.catalog_source().await.unwrap();
        assert!(source.actions.is_empty());
        assert_eq!(store.catalog_version().await.unwrap(), before + 1);
    }

    pub async fn the_last_ontology_is_the_active_one(store: &dyn Store) {
        let empty = store.catalog_source().await.unwrap();
        assert_eq!(empty.ontology, None);
        assert!(store.list_ontologies().await.unwrap().is_empty());

        let mut tx = store.begin_change().await.unwrap();
        assert_eq!(tx.active_ontology().await.unwrap(), None);
        let first = tx
            .insert_active_ontology(&new_ontology("@prefix : <urn:a#> .", &[]))
            .await
            .unwrap();
        commit(tx).await;
        assert!(first.active);
        assert_eq!(first.format, "turtle");
        assert_eq!(first.classes, 3);

        let mut tx = store.begin_change().await.unwrap();
        let second = tx
            .insert_active_ontology(&new_ontology("@prefix : <urn:b#> . # v2", &["a warning"]))
            .await
            .unwrap();
        let stored = tx.active_ontology().await.unwrap().unwrap();
        assert_eq!(stored.record, second, "the change sees its own version");
        commit(tx).await;
        assert!(second.id > first.id);
        assert_eq!(second.warnings, vec!["a warning".to_string()]);

        let list = store.list_ontologies().await.unwrap();
        let ids: Vec<(i64, bool)> = list.iter().map(|o| (o.id, o.active)).collect();
        assert_eq!(
            ids,
            vec![(second.id, true), (first.id, false)],
            "newest first, one active"
        );
        let source = store.catalog_source().await.unwrap();
        let active = source.ontology.unwrap();
        assert_eq!(active.record, second);
        assert_eq!(active.source, b"@prefix : <urn:b#> . # v2".to_vec());
    }

    pub async fn an_earlier_ontology_can_be_activated_again(store: &dyn Store) {
        let mut tx = store.begin_change().await.unwrap();
        let first = tx
            .insert_active_ontology(&new_ontology("@prefix : <urn:a#> .", &[]))
            .await
            .unwrap();
        let second = tx
            .insert_active_ontology(&new_ontology("@prefix : <urn:b#> . # v2", &[]))
            .await
            .unwrap();
        commit(tx).await;
        let v0 = store.catalog_version().await.unwrap();

        // An unknown id changes nothing, not even the version.
        let mut tx = store.begin_change().await.unwrap();
        assert_eq!(tx.activate_ontology(second.id + 100).await.unwrap(), None);
        commit(tx).await;
        assert_eq!(store.catalog_version().await.unwrap(), v0);

        let mut tx = store.begin_change().await.unwrap();
        let back = tx.activate_ontology(first.id).await.unwrap().unwrap();
        assert_eq!(back.record.id, first.id);
        assert!(back.record.active);
        assert_eq!(back.source, b"@prefix : <urn:a#> .".to_vec());
        assert_eq!(tx.active_ontology().await.unwrap().unwrap(), back);
        commit(tx).await;
        assert_eq!(store.catalog_version().await.unwrap(), v0 + 1);
        let flags: Vec<(i64, bool)> = store
            .list_ontologies()
            .await
            .unwrap()
            .iter()
            .map(|o| (o.id, o.active))
            .collect();
        assert_eq!(flags, vec![(second.id, false), (first.id, true)]);
        assert_eq!(
            store
                .catalog_source()
                .await
                .unwrap()
                .ontology
                .unwrap()
                .record
                .id,
            first.id
        );

        // A dropped change leaves the active version as it was.
        let mut tx = store.begin_change().await.unwrap();
        tx.activate_ontology(second.id).await.unwrap().unwrap();
        drop(tx);
        assert_eq!(
            store
                .catalog_source()
                .await
                .unwrap()
                .ontology
                .unwrap()
                .record
                .id,
            first.id
        );
    }

    pub async fn putting_an_action_stores_its_policy(store: &dyn Store) {
        let hyper = Hyperparameters::default();
        let thompson = Policy::thompson(2.5).unwrap();
        let mut tx = store.begin_change().await.unwrap();
        let a = tx.put_action("grasp", &hyper, thompson).await.unwrap();
        assert_eq!(a.policy, thompson);
        tx.put_action("pour", &hyper, Policy::thompson(0.0).unwrap())
            .await
            .unwrap();
        let read: Vec<(String, Policy)> = tx
            .actions()
            .await
            .unwrap()
            .into_iter()
            .map(|r| (r.action, r.policy))
            .collect();
        assert_eq!(
            read,
            vec![
                ("grasp".to_string(), thompson),
                ("pour".to_string(), Policy::thompson(0.0).unwrap())
            ],
            "inside the change"
        );
        commit(tx).await;
        let source = store.catalog_source().await.unwrap();
        assert_eq!(source.actions[0].policy, thompson, "after the commit");

        // Back to the paper's rule: the weight goes with it.
        let mut tx = store.begin_change().await.unwrap();
        let b = tx.put_action("grasp", &hyper, Policy::Paper).await.unwrap();
        assert_eq!((b.policy, b.hyper), (Policy::Paper, hyper));
        commit(tx).await;
        let source = store.catalog_source().await.unwrap();
        let policies: Vec<Policy> = source.actions.iter().map(|a| a.policy).collect();
        assert_eq!(
            policies,
            vec![Policy::Paper, Policy::thompson(0.0).unwrap()]
        );
    }

    pub async fn putting_an_action_replaces_its_hyperparameters(store: &dyn Store) {
        let first = Hyperparameters::new(2.0, 4.0, 0.7, 50, PosteriorForm::Paper).unwrap();
        let second = Hyperparameters::new(0.5, 0.5, 0.3, 10, PosteriorForm::Conjugate).unwrap();
        let mut tx = store.begin_change().await.unwrap();
        let a = tx
            .put_action("grasp", &first, Policy::default())
            .await
            .unwrap();
        tx.put_action("pour", &Hyperparameters::default(), Policy::default())
            .await
            .unwrap();
        commit(tx).await;
        assert_eq!((a.action.as_str(), a.hyper), ("grasp", first));

        let mut tx = store.begin_change().await.unwrap();
        let b = tx
            .put_action("grasp", &second, Policy::default())
            .await
            .unwrap();
        assert_eq!(b.hyper, second);
        let names: Vec<String> = tx
            .actions()
            .await
            .unwrap()
            .into_iter()
            .map(|r| r.action)
            .collect();
        assert_eq!(names, vec!["grasp".to_string(), "pour".to_string()]);
        commit(tx).await;
        let source = store.catalog_source().await.unwrap();
        assert_eq!(source.actions.len(), 2, "an upsert, not a second row");
        assert_eq!(source.actions[0], b);
    }

    pub async fn every_written_change_bumps_the_version(store: &dyn Store) {
        let v0 = store.catalog_version().await.unwrap();
        let (cup, v1) = register(store, CUP, "cup").await;
        assert_eq!(v1, v0 + 1);
        assert_eq!(store.catalog_version().await.unwrap(), v1);

        // A change that only reads keeps the version.
        let mut tx = store.begin_change().await.unwrap();
        tx.active_models().await.unwrap();
        assert_eq!(commit(tx).await, v1);

        // The swap hook gets the committed version.
        let published = std::sync::Arc::new(AtomicU64::new(0));
        let seen = std::sync::Arc::clone(&published);
        let mut tx = store.begin_change().await.unwrap();
        tx.retire_model(cup.id).await.unwrap();
        let v2 = tx
            .commit(Box::new(move |v| seen.store(v, Ordering::SeqCst)))
            .await
            .unwrap();
        assert_eq!(v2, v1 + 1);
        assert_eq!(published.load(Ordering::SeqCst), v2);

        let mut tx = store.begin_change().await.unwrap();
        tx.put_action("grasp", &Hyperparameters::default(), Policy::default())
            .await
            .unwrap();
        tx.insert_active_ontology(&new_ontology("@prefix : <urn:c#> .", &[]))
            .await
            .unwrap();
        let v3 = commit(tx).await;
        assert_eq!(v3, v2 + 1, "one change, one version");
        assert_eq!(store.catalog_source().await.unwrap().version, v3);
    }

    pub async fn changes_serialise(store: std::sync::Arc<dyn Store>) {
        let mut first = store.begin_change().await.unwrap();
        first
            .insert_model(&new_model(CUP, "first"), false)
            .await
            .unwrap();
        let other = std::sync::Arc::clone(&store);
        let second = tokio::spawn(async move {
            // Waits for the first change, then sees its model.
            let mut tx = other.begin_change().await.unwrap();
            let answer = tx
                .insert_model(&new_model(CUP, "second"), false)
                .await
                .unwrap();
            commit(tx).await;
            answer
        });
        tokio::time::sleep(Duration::from_millis(100)).await;
        assert!(!second.is_finished(), "the second change waits");
        commit(first).await;
        let answer = second.await.unwrap();
        assert!(
            matches!(&answer, Inserted::Occupied(m) if m.name == "first"),
            "{answer:?}"
        );
    }

    /// Issue 18, finding 6: a replacement starts a lineage of its own
    /// unless it carries its predecessor's evidence; outcomes count for the
    /// lineage of the model they name, and the counts of every lineage
    /// equal its outcomes.
    pub async fn a_replacement_starts_a_lineage_unless_it_carries_evidence(store: &dyn Store) {
        let (first, _) = register(store, "urn:test#Model", "first").await;
        assert_eq!(
            first.lineage, first.id,
            "a new model starts its own lineage"
        );
        let replace = |name: &str, carry: bool| {
            let mut m = new_model("urn:test#Model", name);
            m.carry_evidence = carry;
            m
        };
        let mut tx = store.begin_change().await.unwrap();
        let Inserted::Model { model: second, .. } = tx
            .insert_model(&replace("second", false), true)
            .await
            .unwrap()
        else {
            panic!("replace stores");
        };
        let Inserted::Model {
            model: third,
            retired,
        } = tx
            .insert_model(&replace("third", true), true)
            .await
            .unwrap()
        else {
            panic!("replace stores");
        };
        assert_eq!(retired, Some(second.id));
        assert_eq!(second.lineage, second.id, "not carried: its own lineage");
        assert_eq!(
            third.lineage, second.id,
            "carried: the predecessor's lineage"
        );
        let lineages: Vec<(i64, i64)> = tx
            .model_lineages()
            .await
            .unwrap()
            .into_iter()
            .map(|m| (m.id, m.lineage))
            .collect();
        assert_eq!(
            lineages,
            [
                (first.id, first.id),
                (second.id, second.id),
                (third.id, second.id)
            ]
        );
        commit(tx).await;
        assert_eq!(
            store.get_model(third.id).await.unwrap(),
            Some(third.clone())
        );
        let source = store.catalog_source().await.unwrap();
        assert_eq!(source.lineages.len(), 3);
        assert_eq!(source.models, vec![third.clone()]);

        // One outcome of the first model (a late report), two of the third.
        let mut rendered = Vec::new();
        for (model, success) in [(&first, true), (&third, false), (&third, false)] {
            let (mut plan, given) = report("Cup", None, success);
            plan.model = Some((model.id, model.lineage));
            store.report(OutcomeOp { claim: None, plan }).await.unwrap();
            rendered.push(given.lock().unwrap().counts.unwrap());
        }
        assert_eq!(
            rendered,
            [Counts::new(1, 0), Counts::new(0, 1), Counts::new(0, 2)],
            "each outcome is answered with its own lineage's counts"
        );
        let on_cup = store.object_counts("grasp", "default", CUP).await.unwrap();
        let pair = &on_cup["urn:test#Model"];
        assert_eq!(pair.of(first.lineage), Counts::new(1, 0));
        assert_eq!(pair.of(third.lineage), Counts::new(0, 2));
        assert_eq!(pair.of(9999), Counts::default());
        let (plan, seen) = Select::new("Cup");
        store.select(SelectionOp::new(plan)).await.unwrap();
        let seen = seen.lock().unwrap().clone().unwrap();
        assert_eq!(
            &seen.counts["urn:test#Model"], pair,
            "the selection reads the same"
        );

        // The invariant: per lineage, the counts are its outcomes.
        let outcomes = store
            .list_outcomes(suitgraph::store::OutcomeFilter {
                limit: 100,
                ..Default::default()
            })
            .await
            .unwrap();
        let mut from_outcomes: HashMap<i64, (u64, u64)> = HashMap::new();
        for o in &outcomes {
            let e = from_outcomes.entry(o.row.lineage).or_default();
            if o.row.success {
                e.0 += 1;
            } else {
                e.1 += 1;
            }
        }
        let pairs = store
            .pair_counts_page(suitgraph::store::PairFilter {
                limit: 100,
                ..Default::default()
            })
            .await
            .unwrap();
        let mut from_counts: HashMap<i64, (u64, u64)> = HashMap::new();
        for p in &pairs {
            let e = from_counts.entry(p.key.lineage).or_default();
            e.0 += p.counts.successes;
            e.1 += p.counts.failures;
        }
        assert_eq!(from_counts, from_outcomes);
        assert_eq!(
            pairs.iter().map(|p| p.key.lineage).collect::<Vec<_>>(),
            [first.lineage, second.id],
            "one row per lineage, by lineage"
        );
    }

    pub async fn pair_counts_are_read_from_both_sides(store: &dyn Store) {
        for (object, success) in [("Cup", true), ("Cup", false), ("Mug", true)] {
            let (plan, _) = report(object, None, success);
            store.report(OutcomeOp { claim: None, plan }).await.unwrap();
        }
        let on_cup = store.object_counts("grasp", "default", CUP).await.unwrap();
        let c = &on_cup["urn:test#Model"];
        assert_eq!((c.of(0).successes, c.of(0).failures), (1, 1));
        assert_eq!(on_cup.len(), 1);
        let of_model = store
            .model_class_counts("grasp", "default", "urn:test#Model")
            .await
            .unwrap();
        assert_eq!(of_model.len(), 2);
        assert_eq!(of_model[MUG].of(0).successes, 1);
        assert_eq!(of_model[CUP].of(0).failures, 1);
        assert!(
            store
                .object_counts("grasp", "side", CUP)
                .await
                .unwrap()
                .is_empty()
        );
        let mut tx = store.begin_change().await.unwrap();
        let in_tx = tx
            .counts_for_model_class("grasp", "default", "urn:test#Model")
            .await
            .unwrap();
        assert_eq!(in_tx, of_model);
        commit(tx).await;
    }

    fn mapping(old: &str, new: &str, origin: MappingOrigin) -> IriMapping {
        IriMapping {
            old_iri: format!("urn:test#{old}"),
            new_iri: format!("urn:test#{new}"),
            origin,
        }
    }

    /// An upload's IRI mapping: stored with its version, then active models
    /// and pair counts follow it by joins on it; rows meeting on one key are
    /// summed, retired models and history keep their IRIs, and a dropped
    /// change leaves everything as it was.
    pub async fn an_iri_mapping_moves_models_and_pair_counts(store: &dyn Store) {
        let (cup, _) = register(store, CUP, "cup").await;
        let (glass, _) = register(store, "urn:test#Glass", "glass").await;
        let (old_mug, _) = register(store, MUG, "old mug").await;
        let mut tx = store.begin_change().await.unwrap();
        tx.retire_model(old_mug.id).await.unwrap();
        commit(tx).await;
        for (object, success) in [
            ("Cup", true),
            ("Cup", true),
            ("Mug", false),
            ("Beaker", true),
        ] {
            let (plan, _) = report(object, None, success);
            store.report(OutcomeOp { claim: None, plan }).await.unwrap();
        }
        // The SQLite writer now caches Beaker's counts.
        let (_, seen) = select(store, "Beaker").await;
        assert_eq!(seen.counts["urn:test#Model"].of(0).successes, 1);
        let entries = vec![
            mapping("Cup", "Beaker", MappingOrigin::Map),
            mapping("Mug", "Beaker", MappingOrigin::EquivalentClass),
            mapping("Glass", "Jar", MappingOrigin::Map),
        ];

        // Rolled back: nothing moves.
        let mut tx = store.begin_change().await.unwrap();
        let v = tx
            .insert_active_ontology(&new_ontology("@prefix : <urn:m#> .", &[]))
            .await
            .unwrap();
        tx.record_iri_map(v.id, &entries).await.unwrap();
        assert_eq!(tx.remap_models(v.id).await.unwrap(), vec![cup.id, glass.id]);
        tx.remap_pairs(v.id).await.unwrap();
        drop(tx);
        let on_cup = store.object_counts("grasp", "default", CUP).await.unwrap();
        assert_eq!(
            on_cup["urn:test#Model"].of(0).successes,
            2,
            "a dropped change moves nothing"
        );
        assert_eq!(
            store.get_model(cup.id).await.unwrap().unwrap().object_class,
            CUP
        );

        let mut tx = store.begin_change().await.unwrap();
        let v = tx
            .insert_active_ontology(&new_ontology("@prefix : <urn:m#> .", &[]))
            .await
            .unwrap();
        let unknown = vec![
            "urn:test#Cup".to_string(),
            "urn:test#Nowhere".to_string(),
            "urn:test#Glass".to_string(),
            "urn:test#Elsewhere".to_string(),
        ];
        assert_eq!(
            tx.without_experience(&unknown).await.unwrap(),
            vec![
                "urn:test#Nowhere".to_string(),
                "urn:test#Elsewhere".to_string()
            ],
            "a pair count and an active model are experience"
        );
        tx.record_iri_map(v.id, &entries).await.unwrap();
        assert_eq!(tx.remap_models(v.id).await.unwrap(), vec![cup.id, glass.id]);
        let moved = tx.remap_pairs(v.id).await.unwrap();
        assert_eq!(
            moved,
            PairsMoved {
                rows: 2,
                outcomes: 3,
                merged: 1
            },
            "Cup and Mug meet on Beaker, which had a row"
        );
        let again = tx.remap_pairs(v.id).await.unwrap();
        assert_eq!(
            again,
            PairsMoved::default(),
            "nothing is left under an old IRI"
        );
        commit(tx).await;

        let on_beaker = store
            .object_counts("grasp", "default", "urn:test#Beaker")
            .await
            .unwrap();
        let c = &on_beaker["urn:test#Model"];
        assert_eq!((c.of(0).successes, c.of(0).failures), (3, 1), "summed");
        let (_, seen) = select(store, "Beaker").await;
        let c = &seen.counts["urn:test#Model"];
        assert_eq!(
            (c.of(0).successes, c.of(0).failures),
            (3, 1),
            "a selection sees the moved counts, not a cached copy"
        );
        assert!(
            store
                .object_counts("grasp", "default", CUP)
                .await
                .unwrap()
                .is_empty()
        );
        assert!(
            store
                .object_counts("grasp", "default", MUG)
                .await
                .unwrap()
                .is_empty()
        );
        let classes: Vec<String> = active(store)
            .await
            .into_iter()
            .map(|m| m.object_class)
            .collect();
        assert_eq!(
            classes,
            vec!["urn:test#Beaker".to_string(), "urn:test#Jar".to_string()]
        );
        let retired = store.get_model(old_mug.id).await.unwrap().unwrap();
        assert_eq!(retired.object_class, MUG, "a retired model keeps its IRI");
        assert_eq!(
            store.iri_mappings(v.id, None, 10).await.unwrap(),
            vec![entries[0].clone(), entries[2].clone(), entries[1].clone()],
            "by old IRI"
        );
        assert_eq!(
            store
                .iri_mappings(v.id, Some("urn:test#Cup"), 1)
                .await
                .unwrap(),
            vec![entries[2].clone()]
        );
        let counts = store.iri_mapping_counts().await.unwrap();
        assert_eq!(counts.get(&v.id), Some(&3));
        assert_eq!(counts.len(), 1);
    }

    /// P_t rows come in pages in byte order of their key; a change may
    /// write and delete them.
    pub async fn p_t_rows_are_paged_put_and_deleted(store: &dyn Store) {
        for object in ["Mug", "Cup", "Glass"] {
            select(store, object).await;
        }
        let mut tx = store.begin_change().await.unwrap();
        let first = tx.states_page(None, 2).await.unwrap();
        let names: Vec<&str> = first.iter().map(|(k, _)| k.object_class.as_str()).collect();
        assert_eq!(names, vec!["urn:test#Cup", "urn:test#Glass"]);
        assert_eq!(first[0].1.t, 1);
        assert_eq!(first[0].1.log_p, vec![("urn:test#Model".to_string(), 0.0)]);
        let rest = tx.states_page(Some(&first[1].0), 2).await.unwrap();
        assert_eq!(rest.len(), 1);
        assert_eq!(rest[0].0, key("Mug"));
        let carried = SuitabilityState {
            t: 5,
            log_p: vec![("urn:test#Tool".into(), 0.0)],
        };
        tx.put_state(&key("Jar"), &carried).await.unwrap();
        tx.put_state(&key("Mug"), &carried).await.unwrap();
        tx.delete_state(&key("Cup")).await.unwrap();
        commit(tx).await;
        let (_, jar) = select(store, "Jar").await;
        assert_eq!(jar.state, carried);
        let (_, mug) = select(store, "Mug").await;
        assert_eq!(mug.state.t, 5, "put replaces");
        let (_, cup) = select(store, "Cup").await;
        assert_eq!(cup.state.t, 0, "a deleted row restarts from the prior");
    }

    type AnyError = Box<dyn std::error::Error + Send + Sync>;

    fn bundled() -> Result<InitialOntology, AnyError> {
        Ok(InitialOntology {
            bytes: suitgraph::app::BUNDLED_ONTOLOGY.to_vec(),
            format: Format::RdfXml,
            origin: "bundled".into(),
        })
    }

    /// The start-up load of the service: of processes starting together on
    /// an empty database, one installs the initial ontology and the others
    /// load it; a later start only loads.
    pub async fn the_start_up_load_installs_the_ontology_once(store: std::sync::Arc<dyn Store>) {
        let limits = Limits::default();
        let starts: Vec<_> = (0..3)
            .map(|_| {
                let store = std::sync::Arc::clone(&store);
                let limits = limits.clone();
                tokio::spawn(async move { load(&*store, &limits, bundled).await.unwrap() })
            })
            .collect();
        let mut installed = 0;
        let mut ids = Vec::new();
        for s in starts {
            let loaded = s.await.unwrap();
            installed += usize::from(loaded.installed);
            ids.push(loaded.catalog.ontology.record.id);
        }
        assert_eq!(installed, 1, "one start installs");
        ids.dedup();
        assert_eq!(ids.len(), 1, "every start has the same version");
        assert_eq!(store.list_ontologies().await.unwrap().len(), 1);

        let (mug, _) = register(
            &*store,
            "https://suitgraph.dev/ontologies/household#Mug",
            "mug",
        )
        .await;
        let again = load(&*store, &limits, || -> Result<InitialOntology, AnyError> {
            panic!("an ontology is stored")
        })
        .await
        .unwrap();
        assert!(!again.installed);
        assert_eq!(again.catalog.ontology.record.id, ids[0]);
        let t = again.catalog.taxonomy();
        let class = t.lookup("Mug").unwrap();
        assert_eq!(
            again
                .catalog
                .group("grasp", "default")
                .model(class)
                .map(|m| m.id),
            Some(mug.id),
            "the models are loaded with it"
        );
    }

    macro_rules! catalog_engine {
        ($engine:ident) => {
            mod $engine {
                async fn engine() -> Option<super::super::Engine> {
                    super::super::$engine().await
                }

                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn a_model_is_stored_read_and_listed() {
                    let Some(e) = engine().await else { return };
                    super::a_model_is_stored_read_and_listed(&*e.store).await;
                }

                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn an_occupied_slot_is_refused_unless_replaced() {
                    let Some(e) = engine().await else { return };
                    super::an_occupied_slot_is_refused_unless_replaced(&*e.store).await;
                }

                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn a_replacement_starts_a_lineage_unless_it_carries_evidence() {
                    let Some(e) = engine().await else { return };
                    super::a_replacement_starts_a_lineage_unless_it_carries_evidence(&*e.store)
                        .await;
                }

                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn retiring_twice_keeps_the_first_retirement() {
                    let Some(e) = engine().await else { return };
                    super::retiring_twice_keeps_the_first_retirement(&*e.store).await;
                }

                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn a_dropped_change_stores_nothing() {
                    let Some(e) = engine().await else { return };
                    super::a_dropped_change_stores_nothing(&*e.store).await;
                }

                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn the_last_ontology_is_the_active_one() {
                    let Some(e) = engine().await else { return };
                    super::the_last_ontology_is_the_active_one(&*e.store).await;
                }

                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn an_earlier_ontology_can_be_activated_again() {
                    let Some(e) = engine().await else { return };
                    super::an_earlier_ontology_can_be_activated_again(&*e.store).await;
                }

                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn putting_an_action_replaces_its_hyperparameters() {
                    let Some(e) = engine().await else { return };
                    super::putting_an_action_replaces_its_hyperparameters(&*e.store).await;
                }

                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn putting_an_action_stores_its_policy() {
                    let Some(e) = engine().await else { return };
                    super::putting_an_action_stores_its_policy(&*e.store).await;
                }

                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn every_written_change_bumps_the_version() {
                    let Some(e) = engine().await else { return };
                    super::every_written_change_bumps_the_version(&*e.store).await;
                }

                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn changes_serialise() {
                    let Some(e) = engine().await else { return };
                    super::changes_serialise(std::sync::Arc::clone(&e.store)).await;
                }

                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn the_start_up_load_installs_the_ontology_once() {
                    let Some(e) = engine().await else { return };
                    super::the_start_up_load_installs_the_ontology_once(std::sync::Arc::clone(
                        &e.store,
                    ))
                    .await;
                }

                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn an_iri_mapping_moves_models_and_pair_counts() {
                    let Some(e) = engine().await else { return };
                    super::an_iri_mapping_moves_models_and_pair_counts(&*e.store).await;
                }

                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn p_t_rows_are_paged_put_and_deleted() {
                    let Some(e) = engine().await else { return };
                    super::p_t_rows_are_paged_put_and_deleted(&*e.store).await;
                }

                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn pair_counts_are_read_from_both_sides() {
                    let Some(e) = engine().await else { return };
                    super::pair_counts_are_read_from_both_sides(&*e.store).await;
                }
            }
        };
    }

    catalog_engine!(sqlite);
    catalog_engine!(postgres);
}

/// Catalog coherence: two replicas (store, catalog, service each) on one
/// database. A change committed by one is used by the other once it has
/// checked the version, and a change made on a stale replica starts from
/// the rows in the database, not from its stale catalog.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_catalog_changes_reach_the_other_replica() {
    use suitgraph::catalog::Knowledge;
    use suitgraph::ontology::{Format, Limits};
    use suitgraph::service::catalog::{BadOntology, InitialOntology, load};
    use suitgraph::service::models::Registration;
    use suitgraph::service::{Service, ServiceError};

    #[derive(Debug)]
    struct LoadFailed;
    impl From<StoreError> for LoadFailed {
        fn from(_: StoreError) -> Self {
            LoadFailed
        }
    }
    impl From<BadOntology> for LoadFailed {
        fn from(_: BadOntology) -> Self {
            LoadFailed
        }
    }
    const HOUSEHOLD: &[u8] = include_bytes!("../ontologies/household.owl");
    const NS: &str = "https://suitgraph.dev/ontologies/household#";

    async fn replica(url: &str) -> Service {
        let store: Arc<dyn Store> =
            Arc::new(PgStore::connect(url, PgConfig::default()).await.unwrap());
        let loaded = load(&*store, &Limits::default(), || {
            Ok::<_, LoadFailed>(InitialOntology {
                bytes: HOUSEHOLD.to_vec(),
                format: Format::RdfXml,
                origin: "household".into(),
            })
        })
        .await
        .unwrap();
        Service::new(
            store,
            Arc::new(Knowledge::at(loaded.catalog, loaded.version)),
        )
    }
    fn model(class: &str) -> Registration {
        Registration {
            action: "grasp".into(),
            mode: "default".into(),
            object_class: class.into(),
            name: format!("grasp-{class}"),
            parameters: serde_json::Value::Null,
            uri: None,
            training_executions: 0,
            training_successes: 0,
            replace: false,
            carry_evidence: false,
        }
    }
    /// The classes among Apple, Banana, Orange that have a model.
    fn classes(svc: &Service) -> Vec<String> {
        let catalog = svc.catalog();
        let group = catalog.group("grasp", "default");
        ["Apple", "Banana", "Orange"]
            .iter()
            .filter_map(|c| {
                let id = catalog.taxonomy().lookup(c).ok()?;
                group.model(id).map(|m| m.object_class.clone())
            })
            .collect()
    }

    let Some(db) = pg::TestDb::create().await else {
        return;
    };
    let a = replica(&db.url).await;
    let b = replica(&db.url).await;
    assert_eq!(
        a.catalog().ontology.record.id,
        b.catalog().ontology.record.id
    );

    let apple = a.register_model(model("Apple")).await.unwrap().model;
    b.refresh_catalog().await.unwrap();
    assert_eq!(classes(&b), vec![format!("{NS}Apple")]);
    assert_eq!(b.knowledge().version(), a.knowledge().version());

    // b is stale when it registers: its change still sees Orange.
    a.register_model(model("Orange")).await.unwrap();
    b.register_model(model("Banana")).await.unwrap();
    let all: Vec<String> = ["Apple", "Banana", "Orange"]
        .iter()
        .map(|c| format!("{NS}{c}"))
        .collect();
    assert_eq!(classes(&b), all);
    // a's slot check runs on the rows: Banana is taken although a's
    // catalog has not seen it.
    assert!(matches!(
        a.register_model(model("Banana")).await,
        Err(ServiceError::Conflict(_))
    ));
    a.refresh_catalog().await.unwrap();
    assert_eq!(classes(&a), all);

    // A retirement, from replicas refreshing all at once.
    b.retire_model(apple.id).await.unwrap();
    let refreshes: Vec<_> = (0..16)
        .map(|_| {
            let a = a.clone();
            tokio::spawn(async move { a.refresh_catalog().await.map(|()| classes(&a)) })
        })
        .collect();
    for r in refreshes {
        assert_eq!(r.await.unwrap().unwrap(), all[1..].to_vec());
    }

    // An ontology upload: the other replica parses the new version.
    let text = String::from_utf8(HOUSEHOLD.to_vec()).unwrap();
    let extended = text.replace(
        "</rdf:RDF>",
        &format!(
            "<owl:Class rdf:about=\"{NS}Quince\"><rdfs:subClassOf rdf:resource=\"{NS}Fruit\"/>\
             </owl:Class>\n</rdf:RDF>"
        ),
    );
    assert!(b.catalog().taxonomy().lookup("Quince").is_err());
    a.upload_ontology(
        extended.into_bytes(),
        Format::RdfXml,
        &Default::default(),
        &Limits::default(),
        Default::default(),
    )
    .await
    .unwrap();
    b.refresh_catalog().await.unwrap();
    assert!(b.catalog().taxonomy().lookup("Quince").is_ok());
    assert_eq!(
        b.catalog().ontology.record.id,
        a.catalog().ontology.record.id
    );
    assert_eq!(classes(&b), all[1..].to_vec(), "models survive the rebuild");
}

/// Finding 16: a selection or report on a PostgreSQL replica uses the
/// catalog its own transaction sees. Replica a's catalog is current when
/// the request arrives (the `/v1` refresh ran); replica b then commits a
/// change before a's transaction begins. The write notices the newer
/// version inside its transaction, stores nothing, and is planned again on
/// the new catalog: the selection finds Orange's new model, the report
/// names Banana's.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn postgres_a_write_plans_on_the_catalog_its_transaction_sees() {
    use suitgraph::catalog::{Catalog, Knowledge};
    use suitgraph::ontology::{Format, Limits, Taxonomy};
    use suitgraph::service::Service;
    use suitgraph::service::ServiceError;
    use suitgraph::service::catalog::{BadOntology, InitialOntology, load};
    use suitgraph::service::models::Registration;
    use suitgraph::service::report::{OutcomeTarget, Recorded, ReportAnswer, ReportRequest};
    use suitgraph::service::select::{SelectRequest, Selected, SelectionAnswer};

    #[derive(Debug)]
    struct LoadFailed;
    impl From<StoreError> for LoadFailed {
        fn from(_: StoreError) -> Self {
            LoadFailed
        }
    }
    impl From<BadOntology> for LoadFailed {
        fn from(_: BadOntology) -> Self {
            LoadFailed
        }
    }
    async fn replica(url: &str) -> Service {
        let store: Arc<dyn Store> =
            Arc::new(PgStore::connect(url, PgConfig::default()).await.unwrap());
        let loaded = load(&*store, &Limits::default(), || {
            Ok::<_, LoadFailed>(InitialOntology {
                bytes: include_bytes!("../ontologies/household.owl").to_vec(),
                format: Format::RdfXml,
                origin: "household".into(),
            })
        })
        .await
        .unwrap();
        Service::new(
            store,
            Arc::new(Knowledge::at(loaded.catalog, loaded.version)),
        )
    }
    fn model(class: &str) -> Registration {
        Registration {
            action: "grasp".into(),
            mode: "default".into(),
            object_class: class.into(),
            name: format!("grasp-{class}"),
            parameters: serde_json::Value::Null,
            uri: None,
            training_executions: 0,
            training_successes: 0,
            replace: false,
            carry_evidence: false,
        }
    }
    fn render_selection(_: &Taxonomy, s: &Selected<'_>) -> Result<String, ServiceError> {
        Ok(format!(
            "{{\"decision\":\"{}\",\"model_id\":{}}}",
            s.decision.as_str(),
            s.model.map_or(-1, |m| m.id)
        ))
    }
    fn render_outcome(_: &Catalog, r: &Recorded<'_>) -> Result<String, ServiceError> {
        Ok(format!("{{\"model_id\":{}}}", r.row.model_id.unwrap_or(-1)))
    }

    let Some(db) = pg::TestDb::create().await else {
        return;
    };
    let a = replica(&db.url).await;
    let b = replica(&db.url).await;
    b.register_model(model("Apple")).await.unwrap();
    a.refresh_catalog().await.unwrap();

    // The request has reached a, and a's catalog is current; b commits.
    let orange = b.register_model(model("Orange")).await.unwrap().model;
    let before = a.knowledge().version();
    let answer = a
        .select(
            SelectRequest {
                action: "grasp".into(),
                mode: "default".into(),
                object_class: "Orange".into(),
                robot_id: None,
                seed: 1,
                exclude: Vec::new(),
            },
            None,
            render_selection,
        )
        .await
        .unwrap();
    let SelectionAnswer::Created { response, .. } = answer else {
        panic!("no key, so created");
    };
    assert_eq!(
        response,
        format!("{{\"decision\":\"own_model\",\"model_id\":{}}}", orange.id),
        "the selection used the model b registered before its transaction"
    );
    assert!(a.knowledge().version() > before, "a caught up on the way");

    // The same for a report naming a pair directly.
    let banana = b.register_model(model("Banana")).await.unwrap().model;
    let answer = a
        .report(
            ReportRequest {
                target: OutcomeTarget::Pair {
                    action: "grasp".into(),
                    mode: "default".into(),
                    object_class: "Orange".into(),
                    model_class: "Banana".into(),
                },
                success: true,
                robot_id: None,
                details: serde_json::Value::Null,
            },
            None,
            render_outcome,
        )
        .await
        .unwrap();
    assert_eq!(
        answer,
        ReportAnswer::Created(format!("{{\"model_id\":{}}}", banana.id)),
        "the outcome names the model b registered"
    );

    // A refusal on the stale catalog is planned again as well: b starts a
    // mode that a's catalog does not know yet (issue 18, finding 4).
    let side = b
        .register_model(Registration {
            mode: "side".into(),
            ..model("Mug")
        })
        .await
        .unwrap()
        .model;
    let answer = a
        .select(
            SelectRequest {
                action: "grasp".into(),
                mode: "side".into(),
                object_class: "Mug".into(),
                robot_id: None,
                seed: 1,
                exclude: Vec::new(),
            },
            None,
            render_selection,
        )
        .await
        .unwrap();
    let SelectionAnswer::Created { response, .. } = answer else {
        panic!("no key, so created");
    };
    assert_eq!(
        response,
        format!("{{\"decision\":\"own_model\",\"model_id\":{}}}", side.id),
        "not 'unknown mode': planned again on b's catalog"
    );
}

/// Issue 18, finding 6: the lineage migration (SQLite 0006, PostgreSQL
/// 0005) on a database written before it. The models of one slot shared
/// its counts then, so they become one lineage (the oldest model's) and the
/// counts stay where they were; a pair whose model class never had a model
/// goes to lineage 0.
mod lineage_migration {
    use super::*;
    use suitgraph::store::{PairFilter, PairKey};

    /// Copies the migrations before `first_new` of `engine` into a folder.
    fn migrations_before(engine: &str, first_new: &str) -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        for entry in std::fs::read_dir(format!("migrations/{engine}")).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_str().unwrap().to_string();
            if name.as_str() < first_new {
                std::fs::copy(&path, dir.path().join(&name)).unwrap();
            }
        }
        dir
    }

    const LEGACY: [&str; 9] = [
        "INSERT INTO models (id, action, mode, object_class, name, created_at, retired_at) \
         VALUES (1, 'grasp', 'default', 'urn:test#Apple', 'a1', 't', 't')",
        "INSERT INTO models (id, action, mode, object_class, name, created_at) \
         VALUES (2, 'grasp', 'default', 'urn:test#Apple', 'a2', 't')",
        "INSERT INTO models (id, action, mode, object_class, name, created_at) \
         VALUES (3, 'grasp', 'default', 'urn:test#Banana', 'b', 't')",
        "INSERT INTO models (id, action, mode, object_class, name, created_at, retired_at) \
         VALUES (4, 'grasp', 'default', 'urn:test#Pear', 'p', 't', 't')",
        "INSERT INTO pair_counts VALUES ('grasp', 'default', 'urn:test#Orange', \
         'urn:test#Apple', 3, 1)",
        "INSERT INTO pair_counts VALUES ('grasp', 'default', 'urn:test#Orange', \
         'urn:test#Banana', 1, 0)",
        "INSERT INTO pair_counts VALUES ('grasp', 'default', 'urn:test#Orange', \
         'urn:test#Pear', 0, 2)",
        "INSERT INTO pair_counts VALUES ('grasp', 'default', 'urn:test#Orange', \
         'urn:test#Hammer', 1, 1)",
        "INSERT INTO pair_counts VALUES ('grasp', 'side', 'urn:test#Orange', \
         'urn:test#Apple', 5, 0)",
    ];

    async fn check(store: &dyn Store) {
        let mut lineages = Vec::new();
        for id in 1..=4 {
            lineages.push(store.get_model(id).await.unwrap().unwrap().lineage);
        }
        assert_eq!(lineages, [1, 1, 3, 4], "a slot's models are one lineage");
        let pairs = store
            .pair_counts_page(PairFilter {
                limit: 100,
                ..PairFilter::default()
            })
            .await
            .unwrap();
        let got: Vec<(String, String, i64, u64, u64)> = pairs
            .into_iter()
            .map(|p| {
                let PairKey {
                    mode,
                    model_class,
                    lineage,
                    ..
                } = p.key;
                (
                    mode,
                    model_class,
                    lineage,
                    p.counts.successes,
                    p.counts.failures,
                )
            })
            .collect();
        let row = |mode: &str, class: &str, lineage, s, f| {
            (mode.to_string(), format!("urn:test#{class}"), lineage, s, f)
        };
        assert_eq!(
            got,
            [
                row("default", "Apple", 1, 3, 1),
                row("default", "Banana", 3, 1, 0),
                row("default", "Hammer", 0, 1, 1),
                row("default", "Pear", 4, 0, 2),
                // No model of side: its row counts for no model.
                row("side", "Apple", 0, 5, 0),
            ]
        );
        // The active Apple model sees its slot's legacy counts.
        let on_orange = store
            .object_counts("grasp", "default", "urn:test#Orange")
            .await
            .unwrap();
        assert_eq!(on_orange["urn:test#Apple"].of(1), Counts::new(3, 1));
    }

    #[tokio::test]
    async fn sqlite_legacy_counts_become_their_slots_lineage() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("legacy.db");
        let old = migrations_before("sqlite", "0006");
        {
            let options = sqlx::sqlite::SqliteConnectOptions::new()
                .filename(&path)
                .create_if_missing(true);
            let pool = sqlx::SqlitePool::connect_with(options).await.unwrap();
            sqlx::migrate::Migrator::new(old.path())
                .await
                .unwrap()
                .run(&pool)
                .await
                .unwrap();
            for sql in LEGACY {
                sqlx::query(sql).execute(&pool).await.unwrap();
            }
            pool.close().await;
        }
        let store = SqliteStore::connect(path.to_str().unwrap(), WriterConfig::default())
            .await
            .unwrap();
        check(&store).await;
        store.close().await;
    }

    #[tokio::test]
    async fn postgres_legacy_counts_become_their_slots_lineage() {
        let Some(db) = pg::TestDb::create().await else {
            return;
        };
        let old = migrations_before("postgres", "0005");
        {
            let pool = sqlx::PgPool::connect(&db.url).await.unwrap();
            sqlx::migrate::Migrator::new(old.path())
                .await
                .unwrap()
                .run(&pool)
                .await
                .unwrap();
            for sql in LEGACY {
                sqlx::query(sql).execute(&pool).await.unwrap();
            }
            // The ids were given explicitly: the sequence follows them.
            sqlx::query("SELECT setval('models_id_seq', 4)")
                .execute(&pool)
                .await
                .unwrap();
            pool.close().await;
        }
        let store = PgStore::connect(&db.url, PgConfig::default())
            .await
            .unwrap();
        check(&store).await;
        store.close().await;
    }
}
