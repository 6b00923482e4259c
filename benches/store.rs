//! The storage engines under concurrency: one robot cycle (a selection that
//! advances P_t, then the outcome of that selection) through the `Store`
//! interface, with 16 concurrent clients over ten objects, on SQLite (group
//! commit) and on PostgreSQL (one and three stores on one database, as
//! replicas would be). Reported time is wall time per cycle, so its inverse
//! is cycles/s. PostgreSQL runs only with `SUITGRAPH_TEST_POSTGRES` set, on
//! a database created for the run and dropped at the end.
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "../tests/support/pg.rs"]
mod pg;

use std::collections::HashMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use suitgraph::store::{
    ByLineage, ObjectKey, OutcomeOp, OutcomePlan, OutcomeRow, PgConfig, PgStore, Rejection,
    Reported, SelectionDecided, SelectionOp, SelectionPlan, SelectionRef, SelectionRow,
    SelectionStored, SelectionTarget, SqliteStore, Store, WriterConfig,
};
use suitgraph::suitability::{Counts, Decision, SuitabilityState};

const CLIENTS: u64 = 16;

fn key(object: u64) -> ObjectKey {
    ObjectKey {
        action: "grasp".into(),
        mode: "default".into(),
        object_class: format!("urn:bench#Object{object}"),
    }
}

struct Select(u64);

impl SelectionPlan for Select {
    fn target(&mut self) -> Result<SelectionTarget, Rejection> {
        Ok(SelectionTarget {
            key: key(self.0),
            needs_counts: true,
        })
    }

    fn decide(
        self: Box<Self>,
        id: i64,
        state: &SuitabilityState,
        _: &HashMap<String, ByLineage>,
    ) -> Result<SelectionDecided, Rejection> {
        let next = SuitabilityState {
            t: state.t + 1,
            log_p: vec![("urn:bench#Model".into(), -0.1)],
        };
        Ok(SelectionDecided {
            row: SelectionRow {
                decision: Decision::None,
                robot_id: None,
                model_id: None,
                model_class: Some("urn:bench#Model".into()),
                t: next.t,
                policy: suitgraph::suitability::Policy::Paper,
                propensity: suitgraph::suitability::Propensity::CERTAIN,
                response: format!("{{\"selection_id\":{id}}}"),
                created_at: suitgraph::store::now(),
            },
            next: Some(next),
        })
    }
}

struct Report(u64, i64);

impl OutcomePlan for Report {
    fn selection_id(&self) -> Option<i64> {
        Some(self.1)
    }

    fn resolve(&mut self, _: Option<&SelectionRef>) -> Result<OutcomeRow, Rejection> {
        let k = key(self.0);
        Ok(OutcomeRow {
            selection_id: Some(self.1),
            action: k.action,
            mode: k.mode,
            object_class: k.object_class,
            model_class: "urn:bench#Model".into(),
            model_id: None,
            lineage: 0,
            success: self.1 % 3 != 0,
            robot_id: None,
            details: serde_json::Value::Null,
        })
    }

    fn render(
        self: Box<Self>,
        id: i64,
        _: &str,
        _: &OutcomeRow,
        _: Counts,
    ) -> Result<String, Rejection> {
        Ok(format!("{{\"outcome_id\":{id}}}"))
    }
}

/// Runs `iters` cycles over `CLIENTS` tasks, client `c` on store `c % n`.
async fn cycles(stores: &[Arc<dyn Store>], iters: u64) -> Duration {
    let started = Instant::now();
    let tasks: Vec<_> = (0..CLIENTS)
        .map(|c| {
            let store = Arc::clone(&stores[(c as usize) % stores.len()]);
            let n = iters / CLIENTS + u64::from(c < iters % CLIENTS);
            tokio::spawn(async move {
                for i in 0..n {
                    let object = (c + i) % 10;
                    let stored = store
                        .select(SelectionOp::new(Box::new(Select(object))))
                        .await
                        .unwrap();
                    let SelectionStored::Recorded(row) = stored else {
                        panic!("no key, so recorded");
                    };
                    let id: i64 = row.response["{\"selection_id\":".len()..row.response.len() - 1]
                        .parse()
                        .unwrap();
                    let op = OutcomeOp {
                        claim: None,
                        plan: Box::new(Report(object, id)),
                    };
                    assert!(matches!(
                        store.report(op).await.unwrap(),
                        Reported::Recorded(_)
                    ));
                }
            })
        })
        .collect();
    for t in tasks {
        t.await.unwrap();
    }
    started.elapsed()
}

fn store_cycle(c: &mut Criterion) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let mut group = c.benchmark_group("store_cycle");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(5));

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bench.db").display().to_string();
    let sqlite: Vec<Arc<dyn Store>> = vec![Arc::new(
        rt.block_on(SqliteStore::connect(&path, WriterConfig::default()))
            .unwrap(),
    )];
    group.bench_function("sqlite", |b| {
        b.iter_custom(|iters| rt.block_on(cycles(&sqlite, iters)))
    });

    if let Some(db) = rt.block_on(pg::TestDb::create()) {
        let open = |n: usize| -> Vec<Arc<dyn Store>> {
            (0..n)
                .map(|_| {
                    Arc::new(
                        rt.block_on(PgStore::connect(&db.url, PgConfig::default()))
                            .unwrap(),
                    ) as Arc<dyn Store>
                })
                .collect()
        };
        let one = open(1);
        group.bench_function("postgres_1_store", |b| {
            b.iter_custom(|iters| rt.block_on(cycles(&one, iters)))
        });
        let three = open(3);
        group.bench_function("postgres_3_stores", |b| {
            b.iter_custom(|iters| rt.block_on(cycles(&three, iters)))
        });
    }
    group.finish();
}

criterion_group!(benches, store_cycle);
criterion_main!(benches);
