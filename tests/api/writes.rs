//! The group-commit write path: batching, failure isolation inside a batch,
//! idempotency inside a batch, and back-pressure.
//!
//! The writer is stalled the way production can stall it: another
//! connection holds the database's write lock. Everything queued meanwhile
//! lands in the next batch, which the batch-size metrics confirm.

use std::time::Duration;

use reqwest::StatusCode;
use serde_json::{Value, json};
use sqlx::{Connection, SqliteConnection};

use crate::helpers::{TestApp, db_path, json, spawn, spawn_with, sqlite_only};

/// Long enough for spawned requests to reach the writer's queue.
const SETTLE: Duration = Duration::from_millis(300);

/// Holds the SQLite write lock from outside the app.
pub struct Stall(SqliteConnection);

impl Stall {
    pub async fn hold(app: &TestApp) -> Stall {
        let mut conn = SqliteConnection::connect(&format!("sqlite:{}", db_path(&app.dir)))
            .await
            .expect("second connection");
        sqlx::query("BEGIN IMMEDIATE")
            .execute(&mut conn)
            .await
            .expect("write lock");
        Stall(conn)
    }

    pub async fn release(mut self) {
        sqlx::query("ROLLBACK")
            .execute(&mut self.0)
            .await
            .expect("release");
        self.0.close().await.expect("close");
    }
}

/// One request from its own client: status, Retry-After, body text.
async fn send(
    base: String,
    path: &'static str,
    key: Option<&'static str>,
    body: Value,
) -> (StatusCode, Option<String>, String) {
    let mut rb = reqwest::Client::new()
        .post(format!("{base}{path}"))
        .json(&body);
    if let Some(k) = key {
        rb = rb.header("Idempotency-Key", k);
    }
    let r = rb.send().await.unwrap();
    let retry = r
        .headers()
        .get("retry-after")
        .map(|v| v.to_str().unwrap().to_string());
    (r.status(), retry, r.text().await.unwrap())
}

fn spawn_send(
    app: &TestApp,
    path: &'static str,
    key: Option<&'static str>,
    body: Value,
) -> tokio::task::JoinHandle<(StatusCode, Option<String>, String)> {
    tokio::spawn(send(app.base.clone(), path, key, body))
}

/// (batches, operations) committed so far, from /metrics.
async fn batches(app: &TestApp) -> (u64, u64) {
    let text = app.get("/metrics").await.text().await.unwrap();
    let value = |name: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().parse::<u64>().ok())
            .unwrap_or_else(|| panic!("{name} missing from /metrics:\n{text}"))
    };
    (
        value("suitgraph_write_batch_size_count "),
        value("suitgraph_write_batch_size_sum "),
    )
}

fn pair_counts(selection: &Value) -> (u64, u64) {
    let c = &selection["candidates"][0];
    (
        c["successes"].as_u64().unwrap(),
        c["failures"].as_u64().unwrap(),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn one_batch_keeps_order_isolates_failures_and_counts_retries_once() {
    if sqlite_only("it holds the SQLite write lock to make the group-commit writer batch") {
        return;
    }
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    let sel = |object: &str| json!({"action": "grasp", "object_class": object, "seed": 1});
    let a = app.select(&sel("Orange")).await["selection_id"].clone();
    let b = app.select(&sel("Orange")).await["selection_id"].clone();
    let c = app.select(&sel("Orange")).await["selection_id"].clone();
    let d = app.select(&sel("Orange")).await["selection_id"].clone();
    let t_before = app.select(&sel("Orange")).await["t"].as_u64().unwrap();
    let (batches_before, ops_before) = batches(&app).await;

    let stall = Stall::hold(&app).await;
    // The plug: the writer takes it and waits for the lock; the rest queue.
    let plug = spawn_send(&app, "/v1/selections", None, sel("Banana"));
    tokio::time::sleep(SETTLE).await;
    let report = |id: &Value, success: bool| json!({"selection_id": id, "success": success});
    let queued = vec![
        spawn_send(&app, "/v1/outcomes", None, report(&a, true)),
        spawn_send(&app, "/v1/outcomes", None, report(&a, false)),
        spawn_send(&app, "/v1/outcomes", None, report(&b, true)),
        spawn_send(&app, "/v1/outcomes", Some("same"), report(&c, true)),
        spawn_send(&app, "/v1/outcomes", Some("same"), report(&c, true)),
        spawn_send(&app, "/v1/outcomes", Some("other"), report(&d, false)),
        spawn_send(&app, "/v1/outcomes", Some("other"), report(&d, true)),
        spawn_send(&app, "/v1/selections", None, sel("Orange")),
        spawn_send(&app, "/v1/selections", None, sel("Orange")),
    ];
    tokio::time::sleep(SETTLE).await;
    stall.release().await;

    assert_eq!(plug.await.unwrap().0, StatusCode::CREATED);
    let mut results = Vec::new();
    for t in queued {
        results.push(t.await.unwrap());
    }
    let status = |i: usize| results[i].0;
    // Everything queued behind the plug was committed as one batch.
    let (batches_after, ops_after) = batches(&app).await;
    assert_eq!(batches_after - batches_before, 2, "{results:?}");
    assert_eq!(ops_after - ops_before, 1 + results.len() as u64);

    // A second outcome for a selection is refused; the first one, and every
    // other operation of the batch, is committed.
    let mut a_statuses = [status(0), status(1)];
    a_statuses.sort();
    assert_eq!(a_statuses, [StatusCode::CREATED, StatusCode::CONFLICT]);
    assert_eq!(status(2), StatusCode::CREATED);
    // Two identical reports with one key: one stored, the other answered
    // with the first response.
    let mut same = [(status(3), &results[3].2), (status(4), &results[4].2)];
    same.sort_by_key(|s| s.0);
    assert_eq!(
        (same[0].0, same[1].0),
        (StatusCode::OK, StatusCode::CREATED)
    );
    assert_eq!(same[0].1, same[1].1, "the retry answers the first response");
    // The same key with another body is refused even within the batch.
    let mut other = [status(5), status(6)];
    other.sort();
    assert_eq!(
        other,
        [StatusCode::CREATED, StatusCode::UNPROCESSABLE_ENTITY]
    );
    // Two selections of one object in one batch see each other's P_t.
    let mut ts: Vec<u64> = results[7..]
        .iter()
        .map(|(s, _, text)| {
            assert_eq!(*s, StatusCode::CREATED, "{text}");
            serde_json::from_str::<Value>(text).unwrap()["t"]
                .as_u64()
                .unwrap()
        })
        .collect();
    ts.sort();
    assert_eq!(ts, [t_before + 1, t_before + 2]);

    // Exactly four outcomes were stored: a, b, c once, d once.
    let page = json(app.get("/v1/outcomes?limit=1000").await, StatusCode::OK).await;
    assert_eq!(page["items"].as_array().unwrap().len(), 4);
    let now = app.select(&sel("Orange")).await;
    let (s, f) = pair_counts(&now);
    assert_eq!(s + f, 4);
    assert_eq!(now["t"].as_u64(), Some(t_before + 3));
}

/// Keyed selections in one batch (queued behind a stalled commit) and in
/// the next one while that batch is in flight: one key, one selection.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn keyed_selection_copies_in_one_batch_and_in_flight_store_one() {
    if sqlite_only("it holds the SQLite write lock to make the group-commit writer batch") {
        return;
    }
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    let orange = json!({"action": "grasp", "object_class": "Orange"});
    let banana = json!({"action": "grasp", "object_class": "Banana"});
    let (batches_before, _) = batches(&app).await;

    let stall = Stall::hold(&app).await;
    // The plug (batch 1, in the committer); its copy queues into batch 2,
    // planned while batch 1 is in flight.
    let plug = spawn_send(&app, "/v1/selections", Some("plug"), orange.clone());
    tokio::time::sleep(SETTLE).await;
    let mut queued = vec![
        spawn_send(&app, "/v1/selections", Some("plug"), orange.clone()),
        spawn_send(&app, "/v1/selections", Some("k"), orange.clone()),
        spawn_send(&app, "/v1/selections", Some("k"), orange.clone()),
    ];
    tokio::time::sleep(SETTLE).await;
    // After the copies (so that one of them holds the key), in the same batch.
    queued.push(spawn_send(
        &app,
        "/v1/selections",
        Some("k"),
        banana.clone(),
    ));
    queued.push(spawn_send(
        &app,
        "/v1/selections",
        Some("k"),
        orange.clone(),
    ));
    tokio::time::sleep(SETTLE).await;
    stall.release().await;
    let (status, _, first) = plug.await.unwrap();
    assert_eq!(status, StatusCode::CREATED, "{first}");
    let mut results = Vec::new();
    for t in queued {
        results.push(t.await.unwrap());
    }
    let (batches_after, _) = batches(&app).await;
    assert_eq!(batches_after - batches_before, 2, "{results:?}");

    assert_eq!(
        results[0].0,
        StatusCode::OK,
        "the plug's copy, while it was in flight"
    );
    assert_eq!(results[0].2, first);
    let mut k: Vec<(StatusCode, String)> = [1, 2, 4]
        .iter()
        .map(|&i| (results[i].0, results[i].2.clone()))
        .collect();
    k.sort_by_key(|r| r.0);
    assert_eq!(
        k.iter().map(|r| r.0).collect::<Vec<_>>(),
        [StatusCode::OK, StatusCode::OK, StatusCode::CREATED]
    );
    assert!(k.iter().all(|r| r.1 == k[2].1), "one answer for every copy");
    assert_eq!(
        results[3].0,
        StatusCode::UNPROCESSABLE_ENTITY,
        "{}",
        results[3].2
    );
    let t = |text: &str| serde_json::from_str::<Value>(text).unwrap()["t"].as_u64();
    assert_eq!((t(&first), t(&k[2].1)), (Some(1), Some(2)));
    let page = json(app.get("/v1/selections?limit=1000").await, StatusCode::OK).await;
    assert_eq!(page["items"].as_array().unwrap().len(), 2);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_full_write_queue_answers_503_with_retry_after() {
    if sqlite_only("it fills the SQLite writer's queue behind its write lock") {
        return;
    }
    let app = spawn_with(|c| c.write_queue = 2).await;
    app.add_model("grasp", "Apple").await;
    let sel = json!({"action": "grasp", "object_class": "Orange"});

    let stall = Stall::hold(&app).await;
    let plug = spawn_send(&app, "/v1/selections", None, sel.clone());
    tokio::time::sleep(SETTLE).await;
    let queued: Vec<_> = (0..2)
        .map(|_| spawn_send(&app, "/v1/selections", None, sel.clone()))
        .collect();
    tokio::time::sleep(SETTLE).await;
    let (status, retry, text) = send(app.base.clone(), "/v1/selections", None, sel.clone()).await;
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE, "{text}");
    assert_eq!(retry.as_deref(), Some("1"));
    let problem: Value = serde_json::from_str(&text).unwrap();
    assert!(
        problem["detail"].as_str().unwrap().contains("write queue"),
        "{problem}"
    );
    // Reports are refused the same way, and nothing is stored for them.
    let (status, _, _) = send(
        app.base.clone(),
        "/v1/outcomes",
        None,
        json!({"action": "grasp", "object_class": "Orange", "model_class": "Apple", "success": true}),
    )
    .await;
    assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE);
    stall.release().await;

    assert_eq!(plug.await.unwrap().0, StatusCode::CREATED);
    for t in queued {
        assert_eq!(t.await.unwrap().0, StatusCode::CREATED);
    }
    // The queue drained: writes are accepted again.
    let s = app.select(&sel).await;
    assert_eq!(s["t"].as_u64(), Some(4));
    assert_eq!(pair_counts(&s), (0, 0));
    let page = json(app.get("/v1/outcomes").await, StatusCode::OK).await;
    assert!(page["items"].as_array().unwrap().is_empty());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn without_batching_every_write_is_its_own_transaction() {
    if sqlite_only("it counts the SQLite writer's batches") {
        return;
    }
    let app = spawn_with(|c| c.write_batch_max = 1).await;
    app.add_model("grasp", "Apple").await;
    let (before, _) = batches(&app).await;
    let tasks: Vec<_> = (0..8)
        .map(|_| {
            spawn_send(
                &app,
                "/v1/selections",
                None,
                json!({"action": "grasp", "object_class": "Orange"}),
            )
        })
        .collect();
    for t in tasks {
        assert_eq!(t.await.unwrap().0, StatusCode::CREATED);
    }
    let (after, ops) = batches(&app).await;
    assert_eq!(after - before, 8);
    assert_eq!(ops, after, "one operation per batch");
}

/// What another process adds: 5 successes and 2 failures of Apple's model
/// (its lineage) on Orange.
async fn add_counts_behind_the_writer(other: &mut SqliteConnection) {
    sqlx::query(
        "INSERT INTO pair_counts (action, mode, object_class, model_class, lineage, successes, \
         failures) SELECT 'grasp', 'default', ?1, ?2, lineage, 5, 2 FROM models \
         WHERE object_class = ?2 AND retired_at IS NULL",
    )
    .bind(format!("{}Orange", crate::helpers::HH))
    .bind(format!("{}Apple", crate::helpers::HH))
    .execute(other)
    .await
    .unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_commit_by_another_connection_is_seen_by_the_next_selection() {
    if sqlite_only(
        "it writes to the SQLite file from a second connection (tests/fleet.rs covers other replicas' writes on PostgreSQL)",
    ) {
        return;
    }
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    let sel = json!({"action": "grasp", "object_class": "Orange"});
    let first = app.select(&sel.clone()).await;
    assert_eq!(pair_counts(&first), (0, 0));
    // Another process adds counts and a selection behind the writer's back.
    let mut other = SqliteConnection::connect(&format!("sqlite:{}", db_path(&app.dir)))
        .await
        .unwrap();
    add_counts_behind_the_writer(&mut other).await;
    let next_id = first["selection_id"].as_i64().unwrap() + 1;
    sqlx::query(
        "INSERT INTO selections (id, action, mode, object_class, decision, t, response, created_at) \
         VALUES (?1, 'grasp', 'default', 'urn:x', 'none', 0, '{}', '2026-01-01T00:00:00.000Z')",
    )
    .bind(next_id)
    .execute(&mut other)
    .await
    .unwrap();
    other.close().await.unwrap();

    let second = app.select(&sel).await;
    assert_eq!(pair_counts(&second), (5, 2), "the cache was reloaded");
    assert_eq!(second["t"].as_u64(), Some(2));
    assert_eq!(
        second["selection_id"].as_i64(),
        Some(next_id + 1),
        "ids continue after the other connection's"
    );
}

/// Another process commits while a batch waits for the write lock and the
/// next one is planned on the same state: both are refused with 503 and
/// `Retry-After`, store nothing, and the retries run on the reloaded state.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn batches_planned_before_another_process_committed_are_refused_and_retried() {
    if sqlite_only(
        "it commits to the SQLite file from a second connection while the writer waits for its lock",
    ) {
        return;
    }
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    let sel = json!({"action": "grasp", "object_class": "Orange"});
    let first = app.select(&sel).await;
    assert_eq!(pair_counts(&first), (0, 0));

    // The other process takes the write lock; the plug's batch waits for it
    // in the committer, and the next batch is planned meanwhile.
    let mut other = SqliteConnection::connect(&format!("sqlite:{}", db_path(&app.dir)))
        .await
        .unwrap();
    sqlx::query("BEGIN IMMEDIATE")
        .execute(&mut other)
        .await
        .unwrap();
    let plug = spawn_send(&app, "/v1/selections", None, sel.clone());
    tokio::time::sleep(SETTLE).await;
    let queued: Vec<_> = (0..3)
        .map(|_| spawn_send(&app, "/v1/selections", None, sel.clone()))
        .collect();
    tokio::time::sleep(SETTLE).await;
    // ... and commits behind the writer's back.
    add_counts_behind_the_writer(&mut other).await;
    sqlx::query("COMMIT").execute(&mut other).await.unwrap();
    other.close().await.unwrap();

    let mut answers = vec![plug.await.unwrap()];
    for t in queued {
        answers.push(t.await.unwrap());
    }
    for (i, (status, retry, text)) in answers.iter().enumerate() {
        assert_eq!(*status, StatusCode::SERVICE_UNAVAILABLE, "{text}");
        assert_eq!(retry.as_deref(), Some("1"), "{text}");
        // The plug's batch finds the other commit; the next one was planned
        // on the plug's.
        let why = if i == 0 {
            "another process"
        } else {
            "planned on failed to commit"
        };
        assert!(text.contains(why), "{text}");
    }
    let page = json(app.get("/v1/selections?limit=100").await, StatusCode::OK).await;
    assert_eq!(
        page["items"].as_array().unwrap().len(),
        1,
        "the refused selections stored nothing: {page}"
    );

    // The retry runs on the reloaded state: the other process's counts, and
    // t continues from the one stored selection.
    let retried = app.select(&sel).await;
    assert_eq!(pair_counts(&retried), (5, 2), "{retried}");
    assert_eq!(retried["t"].as_u64(), Some(2));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_selection_queued_behind_a_catalog_change_sees_the_change() {
    if sqlite_only(
        "it queues behind the SQLite write lock (catalog coherence on PostgreSQL: tests/fleet.rs, store_conformance)",
    ) {
        return;
    }
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    let stall = Stall::hold(&app).await;
    // The change takes the write connection and waits for the lock; the
    // selection queues behind it.
    let change = spawn_send(
        &app,
        "/v1/models",
        None,
        json!({"action": "grasp", "object_class": "Orange", "name": "orange"}),
    );
    tokio::time::sleep(SETTLE).await;
    let selection = spawn_send(
        &app,
        "/v1/selections",
        None,
        json!({"action": "grasp", "object_class": "Orange"}),
    );
    tokio::time::sleep(SETTLE).await;
    stall.release().await;
    let (status, _, text) = change.await.unwrap();
    assert_eq!(status, StatusCode::CREATED, "{text}");
    let (status, _, text) = selection.await.unwrap();
    assert_eq!(status, StatusCode::CREATED, "{text}");
    let s: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(s["decision"], "own_model", "{s}");
    assert_eq!(s["model"]["name"], "orange");
}

/// A catalog change is let in between batches while the writer is kept
/// busy (the gate is fair): it does not wait for the load to stop, and the
/// selections after it see it.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_catalog_change_gets_in_under_load_and_later_selections_see_it() {
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    let busy: Vec<_> = (0..16)
        .map(|_| {
            let base = app.base.clone();
            tokio::spawn(async move {
                let client = reqwest::Client::new();
                let mut statuses = Vec::new();
                for _ in 0..60 {
                    let r = client
                        .post(format!("{base}/v1/selections"))
                        .json(&json!({"action": "grasp", "object_class": "Banana"}))
                        .send()
                        .await
                        .unwrap();
                    statuses.push(r.status());
                }
                statuses
            })
        })
        .collect();
    tokio::time::sleep(Duration::from_millis(50)).await;
    // Starvation would hang here; the bound only turns a hang into a failure.
    let change = tokio::time::timeout(
        Duration::from_secs(60),
        send(
            app.base.clone(),
            "/v1/models",
            None,
            json!({"action": "grasp", "object_class": "Orange", "name": "orange"}),
        ),
    )
    .await
    .expect("the change got in while selections kept coming");
    assert_eq!(change.0, StatusCode::CREATED, "{}", change.2);
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Orange"}))
        .await;
    assert_eq!(s["decision"], "own_model", "{s}");
    for t in busy {
        for status in t.await.unwrap() {
            assert_eq!(status, StatusCode::CREATED);
        }
    }
}
