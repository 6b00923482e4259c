//! A PostgreSQL server restart under load: writes answer "unavailable"
//! (503 at the API) while it is down, no acknowledged outcome is lost, and
//! the store serves again afterwards without being rebuilt.
//!
//! Restarting the machine's server disturbs anything else using it, so the
//! test runs only with `SUITGRAPH_TEST_PG_RESTART=1` (`.ci/run` sets it),
//! and in a test binary of its own so that no other PostgreSQL test runs
//! meanwhile. The server is started again when the test ends, pass or fail.
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "support/pg.rs"]
mod pg;

use std::collections::HashSet;
use std::process::Command;
use std::sync::Arc;
use std::time::{Duration, Instant};

use suitgraph::store::{
    OutcomeOp, OutcomePlan, OutcomeRow, PgConfig, PgStore, Rejection, Reported, SelectionRef,
    Store, StoreError,
};
use suitgraph::suitability::Counts;

/// An outcome without a selection, for one pair.
struct Outcome;

impl OutcomePlan for Outcome {
    fn selection_id(&self) -> Option<i64> {
        None
    }

    fn resolve(&mut self, _: Option<&SelectionRef>) -> Result<OutcomeRow, Rejection> {
        Ok(OutcomeRow {
            selection_id: None,
            action: "grasp".into(),
            mode: "default".into(),
            object_class: "urn:test#Cup".into(),
            model_class: "urn:test#Model".into(),
            model_id: None,
            lineage: 0,
            success: true,
            robot_id: None,
            details: serde_json::Value::Null,
        })
    }

    fn render(
        self: Box<Self>,
        outcome_id: i64,
        _: &str,
        _: &OutcomeRow,
        _: Counts,
    ) -> Result<String, Rejection> {
        Ok(outcome_id.to_string())
    }
}

/// The local cluster serving port 5432, as `pg_ctlcluster` names it.
fn cluster() -> (String, String) {
    let out = Command::new("pg_lsclusters")
        .arg("--no-header")
        .output()
        .expect("pg_lsclusters (SUITGRAPH_TEST_PG_RESTART needs the Debian cluster tools)");
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines()
        .map(|l| l.split_whitespace().collect::<Vec<_>>())
        .find(|f| f.get(2) == Some(&"5432"))
        .map(|f| (f[0].to_string(), f[1].to_string()))
        .expect("a cluster on port 5432")
}

fn pg_ctl(action: &str) -> bool {
    let (version, name) = cluster();
    Command::new("pg_ctlcluster")
        .args([version.as_str(), name.as_str(), action])
        .args(if action == "stop" {
            &["-m", "fast"][..]
        } else {
            &[][..]
        })
        .status()
        .is_ok_and(|s| s.success())
}

/// Starts the server again however the test ends.
struct Restart;

impl Drop for Restart {
    fn drop(&mut self) {
        // "start" on a running cluster fails harmlessly.
        let _ = pg_ctl("start");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_server_restart_under_load_loses_no_acknowledged_outcome() {
    if std::env::var("SUITGRAPH_TEST_PG_RESTART").as_deref() != Ok("1") {
        eprintln!("skipped: set SUITGRAPH_TEST_PG_RESTART=1 to let this test restart PostgreSQL");
        return;
    }
    let Some(db) = pg::TestDb::create().await else {
        return;
    };
    let config = PgConfig {
        max_connections: 8,
        acquire_timeout: Duration::from_millis(500),
    };
    let store: Arc<dyn Store> = Arc::new(PgStore::connect(&db.url, config).await.unwrap());
    let _restart = Restart;

    let stop_at = Instant::now() + Duration::from_secs(8);
    let clients: Vec<_> = (0..8)
        .map(|_| {
            let store = Arc::clone(&store);
            tokio::spawn(async move {
                let (mut acked, mut unavailable, mut other) = (Vec::new(), 0u32, Vec::new());
                for _ in 0..5_000 {
                    if Instant::now() >= stop_at {
                        break;
                    }
                    let op = OutcomeOp {
                        claim: None,
                        plan: Box::new(Outcome),
                    };
                    let started = Instant::now();
                    match store.report(op).await {
                        Ok(Reported::Recorded(id)) => acked.push(id.parse::<i64>().unwrap()),
                        Ok(Reported::KeyUsed(_)) => other.push("key used".to_string()),
                        Err(StoreError::Unavailable(_) | StoreError::Busy(_)) => {
                            unavailable += 1;
                            assert!(
                                started.elapsed() < Duration::from_secs(5),
                                "an unavailable answer comes quickly"
                            );
                            tokio::time::sleep(Duration::from_millis(50)).await;
                        }
                        Err(e) => other.push(e.to_string()),
                    }
                }
                (acked, unavailable, other)
            })
        })
        .collect();

    tokio::time::sleep(Duration::from_secs(1)).await;
    assert!(pg_ctl("stop"), "the server stops");
    tokio::time::sleep(Duration::from_secs(2)).await;
    assert!(pg_ctl("start"), "the server starts again");

    let mut acked = HashSet::new();
    let mut unavailable = 0;
    let mut other = Vec::new();
    for c in clients {
        let (a, u, o) = c.await.unwrap();
        acked.extend(a);
        unavailable += u;
        other.extend(o);
    }
    assert!(
        unavailable > 0,
        "writes were refused while the server was down"
    );
    assert!(
        other.is_empty(),
        "only 'unavailable' while it was down: {other:?}"
    );
    assert!(!acked.is_empty());

    let deadline = Instant::now() + Duration::from_secs(30);
    while !store.ping().await {
        assert!(Instant::now() < deadline, "the store reconnects by itself");
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let op = OutcomeOp {
        claim: None,
        plan: Box::new(Outcome),
    };
    let Reported::Recorded(last) = store.report(op).await.unwrap() else {
        panic!("recorded");
    };
    acked.insert(last.parse().unwrap());

    let mut conn = <sqlx::PgConnection as sqlx::Connection>::connect(&db.url)
        .await
        .unwrap();
    let stored: Vec<i64> = sqlx::query_scalar("SELECT id FROM outcomes")
        .fetch_all(&mut conn)
        .await
        .unwrap();
    let stored: HashSet<i64> = stored.into_iter().collect();
    let lost: Vec<_> = acked.difference(&stored).collect();
    assert!(lost.is_empty(), "acknowledged outcomes lost: {lost:?}");
    let counted: i64 = sqlx::query_scalar("SELECT successes FROM pair_counts")
        .fetch_one(&mut conn)
        .await
        .unwrap();
    assert_eq!(
        counted as usize,
        stored.len(),
        "the counts match the outcome log exactly"
    );
}
