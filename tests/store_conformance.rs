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

/// The catalog part of the interface ([`suitgraph::store::CatalogStore`]):
/// changes through [`suitgraph::store::CatalogTx`], reads, and the catalog
/// version, on every engine.
mod catalog {
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::time::Duration;

    use suitgraph::ontology::{Format, Limits};
    use suitgraph::service::catalog::{InitialOntology, load};
    use suitgraph::store::{
        CatalogTx, Inserted, ModelFilter, ModelRecord, NewModel, NewOntology, OutcomeOp, Store,
    };
    use suitgraph::suitability::{Hyperparameters, PosteriorForm};

    use super::report;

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
        tx.put_action("grasp", &Hyperparameters::default())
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

    pub async fn putting_an_action_replaces_its_hyperparameters(store: &dyn Store) {
        let first = Hyperparameters::new(2.0, 4.0, 0.7, 50, PosteriorForm::Paper).unwrap();
        let second = Hyperparameters::new(0.5, 0.5, 0.3, 10, PosteriorForm::Conjugate).unwrap();
        let mut tx = store.begin_change().await.unwrap();
        let a = tx.put_action("grasp", &first).await.unwrap();
        tx.put_action("pour", &Hyperparameters::default())
            .await
            .unwrap();
        commit(tx).await;
        assert_eq!((a.action.as_str(), a.hyper), ("grasp", first));

        let mut tx = store.begin_change().await.unwrap();
        let b = tx.put_action("grasp", &second).await.unwrap();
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
        tx.put_action("grasp", &Hyperparameters::default())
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

    pub async fn pair_counts_are_read_from_both_sides(store: &dyn Store) {
        for (object, success) in [("Cup", true), ("Cup", false), ("Mug", true)] {
            let (plan, _) = report(object, None, success);
            store.report(OutcomeOp { claim: None, plan }).await.unwrap();
        }
        let on_cup = store.object_counts("grasp", "default", CUP).await.unwrap();
        let c = on_cup["urn:test#Model"];
        assert_eq!((c.successes, c.failures), (1, 1));
        assert_eq!(on_cup.len(), 1);
        let of_model = store
            .model_class_counts("grasp", "default", "urn:test#Model")
            .await
            .unwrap();
        assert_eq!(of_model.len(), 2);
        assert_eq!(of_model[MUG].successes, 1);
        assert_eq!(of_model[CUP].failures, 1);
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
                async fn putting_an_action_replaces_its_hyperparameters() {
                    let Some(e) = engine().await else { return };
                    super::putting_an_action_replaces_its_hyperparameters(&*e.store).await;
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
