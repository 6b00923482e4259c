//! A fleet: three `suitgraph serve` processes (the binary cargo built) on
//! one fresh PostgreSQL database, reached over HTTP on 127.0.0.1. Any
//! replica answers any request with the guarantees of one process: exact
//! counts, t advancing by one per selection, one outcome per idempotency key,
//! catalog changes seen at once by the others; and a replica killed with
//! SIGKILL under load loses no acknowledged outcome while the others go on.
//!
//! Skipped without `SUITGRAPH_TEST_POSTGRES` (a failure under CI=true).
#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "support/binary.rs"]
mod binary;
#[path = "support/pg.rs"]
mod pg;

use std::collections::HashSet;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use reqwest::{Client, StatusCode};
use serde_json::{Value, json};

use binary::{BIN, Server};

/// Every phase of a test ends within this; a hang fails instead of blocking CI.
const BOUND: Duration = Duration::from_secs(120);

/// A port nothing listens on now (the process binds it right after).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Starts `n` replicas at once (so their migrations and initial ontology
/// race) and waits until each says it is ready.
async fn fleet(database: &str, n: usize) -> Vec<Server> {
    let replicas: Vec<Server> = (0..n)
        .map(|_| {
            let port = free_port();
            let mut command = Command::new(BIN);
            command
                .args(["serve", "--database", database, "--listen"])
                .arg(format!("127.0.0.1:{port}"))
                .env_remove("SUITGRAPH_TOKENS")
                .env("RUST_LOG", "warn")
                .stdout(Stdio::null())
                .stderr(Stdio::inherit());
            Server::spawn_at(command, format!("http://127.0.0.1:{port}"))
        })
        .collect();
    let http = client();
    let deadline = Instant::now() + Duration::from_secs(60);
    for r in &replicas {
        r.wait_ready(&http, deadline).await;
    }
    replicas
}

fn client() -> Client {
    Client::builder()
        .timeout(Duration::from_secs(20))
        .build()
        .unwrap()
}

async fn post(
    http: &Client,
    base: &str,
    path: &str,
    key: Option<&str>,
    body: &Value,
) -> (StatusCode, String) {
    let mut rb = http.post(format!("{base}{path}")).json(body);
    if let Some(k) = key {
        rb = rb.header("Idempotency-Key", k);
    }
    let r = rb.send().await.unwrap();
    (r.status(), r.text().await.unwrap())
}

async fn created(http: &Client, base: &str, path: &str, body: &Value) -> Value {
    let (status, text) = post(http, base, path, None, body).await;
    assert_eq!(status, StatusCode::CREATED, "{base}{path}: {text}");
    serde_json::from_str(&text).unwrap()
}

async fn add_model(http: &Client, base: &str, class: &str) -> Value {
    created(
        http,
        base,
        "/v1/models",
        &json!({"action": "grasp", "object_class": class, "name": format!("grasp-{class}")}),
    )
    .await
}

/// The outcome counts of the only candidate (Apple's model) for Orange.
async fn orange_counts(http: &Client, base: &str) -> (u64, u64, u64) {
    let s = created(
        http,
        base,
        "/v1/selections",
        &json!({"action": "grasp", "object_class": "Orange"}),
    )
    .await;
    let c = &s["candidates"][0];
    assert_eq!(c["object_class"]["name"], "Apple");
    (
        c["successes"].as_u64().unwrap(),
        c["failures"].as_u64().unwrap(),
        s["t"].as_u64().unwrap(),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_replicas_answer_as_one_service() {
    let Some(db) = pg::TestDb::create().await else {
        return;
    };
    let replicas = fleet(&db.url, 3).await;
    let bases: Vec<String> = replicas.iter().map(|r| r.base.clone()).collect();
    let http = client();
    tokio::time::timeout(BOUND, async {
        // A model registered on one replica is used at once on another.
        add_model(&http, &bases[0], "Apple").await;
        let s = created(
            &http,
            &bases[1],
            "/v1/selections",
            &json!({"action": "grasp", "object_class": "Orange"}),
        )
        .await;
        assert_eq!(s["model"]["object_class"]["name"], "Apple", "{s}");
        assert_eq!(s["t"], 1);
        let sugar = add_model(&http, &bases[2], "SugarBox").await;
        let s = created(
            &http,
            &bases[0],
            "/v1/selections",
            &json!({"action": "grasp", "object_class": "CrackerBox"}),
        )
        .await;
        assert_eq!(s["model"]["object_class"]["name"], "SugarBox", "{s}");
        // And its retirement on a third one.
        let id = sugar["id"].as_i64().unwrap();
        let r = http
            .delete(format!("{}/v1/models/{id}", bases[1]))
            .send()
            .await
            .unwrap();
        assert!(r.status().is_success(), "{}", r.status());
        let s = created(
            &http,
            &bases[2],
            "/v1/selections",
            &json!({"action": "grasp", "object_class": "CrackerBox"}),
        )
        .await;
        assert_eq!(s["decision"], "none", "the retired model is not used: {s}");

        // 64 clients, spread over the replicas, 4 cycles each on one object.
        const CLIENTS: usize = 64;
        const CYCLES: usize = 4;
        let tasks: Vec<_> = (0..CLIENTS)
            .map(|i| {
                let base = bases[i % bases.len()].clone();
                let http = http.clone();
                tokio::spawn(async move {
                    let mut seen = Vec::new();
                    let mut successes = 0;
                    for j in 0..CYCLES {
                        let s = created(
                            &http,
                            &base,
                            "/v1/selections",
                            &json!({"action": "grasp", "object_class": "Orange",
                                    "robot_id": format!("robot-{i}")}),
                        )
                        .await;
                        seen.push(s["t"].as_u64().unwrap());
                        let success = (i + j) % 3 == 0;
                        successes += u64::from(success);
                        let (status, text) = post(
                            &http,
                            &base,
                            "/v1/outcomes",
                            Some(&format!("fleet-{i}-{j}")),
                            &json!({"selection_id": s["selection_id"], "success": success}),
                        )
                        .await;
                        assert_eq!(status, StatusCode::CREATED, "{text}");
                    }
                    (seen, successes)
                })
            })
            .collect();
        let mut seen = Vec::new();
        let mut successes = 0;
        for t in tasks {
            let (s, n) = t.await.unwrap();
            seen.extend(s);
            successes += n;
        }
        let cycles = (CLIENTS * CYCLES) as u64;
        seen.sort_unstable();
        assert_eq!(
            seen,
            (2..=cycles + 1).collect::<Vec<u64>>(),
            "t ran 1..N for Orange, one step per selection, across replicas"
        );
        let (s, f, t) = orange_counts(&http, &bases[1]).await;
        assert_eq!((s, f), (successes, cycles - successes), "exact counts");
        assert_eq!(t, cycles + 2);

        // One key retried on every replica at once counts once.
        let body = json!({"action": "grasp", "object_class": "Orange", "model_class": "Apple",
                          "success": true});
        let retries: Vec<_> = (0..9)
            .map(|i| {
                let base = bases[i % bases.len()].clone();
                let (http, body) = (http.clone(), body.clone());
                tokio::spawn(async move {
                    post(&http, &base, "/v1/outcomes", Some("across-replicas"), &body).await
                })
            })
            .collect();
        let mut answers = HashSet::new();
        let mut first = 0;
        for r in retries {
            let (status, text) = r.await.unwrap();
            match status {
                StatusCode::CREATED => first += 1,
                StatusCode::OK => {}
                other => panic!("a retry answered {other}: {text}"),
            }
            answers.insert(text);
        }
        assert_eq!(first, 1, "one replica recorded it, the others replayed it");
        assert_eq!(answers.len(), 1, "every retry got the first response");
        let (s, f, _) = orange_counts(&http, &bases[2]).await;
        assert_eq!((s, f), (successes + 1, cycles - successes));
    })
    .await
    .expect("the fleet test finished in time");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replica_killed_under_load_loses_no_acknowledged_outcome() {
    let Some(db) = pg::TestDb::create().await else {
        return;
    };
    let mut replicas = fleet(&db.url, 3).await;
    let bases: Vec<String> = replicas.iter().map(|r| r.base.clone()).collect();
    let http = client();
    add_model(&http, &bases[0], "Apple").await;
    let stop = Arc::new(AtomicBool::new(false));
    let killed = Arc::new(AtomicBool::new(false));
    // 24 clients, 8 per replica, cycling until told to stop; a client of
    // the killed replica keeps trying it (and failing) until then.
    let tasks: Vec<_> = (0..24)
        .map(|i| {
            let replica = i % bases.len();
            let base = bases[replica].clone();
            let (http, stop, killed) = (http.clone(), Arc::clone(&stop), Arc::clone(&killed));
            tokio::spawn(async move {
                let mut acked = Vec::new();
                let mut after_kill = 0;
                let mut failed = Vec::new();
                let mut j = 0;
                while !stop.load(Ordering::SeqCst) {
                    j += 1;
                    let cycle = async {
                        let r = http
                            .post(format!("{base}/v1/selections"))
                            .json(&json!({"action": "grasp", "object_class": "Orange"}))
                            .send()
                            .await
                            .map_err(|e| e.to_string())?;
                        if r.status() != StatusCode::CREATED {
                            return Err(format!("selection: {}", r.status()));
                        }
                        let s: Value = r.json().await.map_err(|e| e.to_string())?;
                        let r = http
                            .post(format!("{base}/v1/outcomes"))
                            .header("Idempotency-Key", format!("kill-{i}-{j}"))
                            .json(
                                &json!({"selection_id": s["selection_id"], "success": j % 2 == 0}),
                            )
                            .send()
                            .await
                            .map_err(|e| e.to_string())?;
                        if r.status() != StatusCode::CREATED {
                            return Err(format!("outcome: {}", r.status()));
                        }
                        let o: Value = r.json().await.map_err(|e| e.to_string())?;
                        Ok::<i64, String>(o["outcome_id"].as_i64().unwrap_or(-1))
                    };
                    let was_killed = killed.load(Ordering::SeqCst);
                    match cycle.await {
                        Ok(id) => {
                            acked.push(id);
                            after_kill += u64::from(was_killed);
                        }
                        Err(e) => {
                            failed.push(e);
                            tokio::time::sleep(Duration::from_millis(20)).await;
                        }
                    }
                }
                (replica, acked, after_kill, failed)
            })
        })
        .collect();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    // SIGKILL: no graceful shutdown, requests cut in the middle.
    replicas[2].kill();
    killed.store(true, Ordering::SeqCst);
    tokio::time::sleep(Duration::from_millis(1500)).await;
    stop.store(true, Ordering::SeqCst);

    let mut acked = Vec::new();
    let mut served_after_kill = [0u64; 3];
    for t in tasks {
        let (replica, ids, after, failed) = tokio::time::timeout(BOUND, t)
            .await
            .expect("a client stopped in time")
            .unwrap();
        if replica != 2 {
            assert!(
                failed.is_empty(),
                "replica {replica} failed requests: {failed:?}"
            );
        }
        served_after_kill[replica] += after;
        acked.extend(ids);
    }
    assert!(
        served_after_kill[0] > 0 && served_after_kill[1] > 0,
        "the other replicas kept serving: {served_after_kill:?}"
    );
    assert!(acked.iter().all(|&id| id > 0));

    let mut conn = <sqlx::PgConnection as sqlx::Connection>::connect(&db.url)
        .await
        .unwrap();
    let stored: Vec<i64> = sqlx::query_scalar("SELECT id FROM outcomes")
        .fetch_all(&mut conn)
        .await
        .unwrap();
    let stored: HashSet<i64> = stored.into_iter().collect();
    let lost: Vec<&i64> = acked.iter().filter(|id| !stored.contains(id)).collect();
    assert!(lost.is_empty(), "acknowledged outcomes missing: {lost:?}");
    // Counts and rows agree: no outcome half-written by the killed replica.
    let counted: i64 = sqlx::query_scalar(
        "SELECT COALESCE(SUM(successes + failures), 0)::BIGINT FROM pair_counts",
    )
    .fetch_one(&mut conn)
    .await
    .unwrap();
    assert_eq!(counted, i64::try_from(stored.len()).unwrap());
    // And the survivors still answer, with the counts the database holds.
    let (s, f, _) = orange_counts(&http, &bases[1]).await;
    assert_eq!(s + f, stored.len() as u64);
}
