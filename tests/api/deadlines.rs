//! A write is answered with what happened to it (issue 18, finding 2): at
//! the request deadline, a write that had not reached its point of no
//! return is stopped and answered 503 (and really stores nothing); one that
//! began to commit is answered 2xx when it commits within the grace period
//! (as long as the timeout), otherwise 504 `outcome-unknown`, and a retry
//! with its key then answers what it stored.

use std::time::Duration;

use reqwest::{Response, StatusCode};
use serde_json::{Value, json};
use sqlx::{Connection, PgConnection};

use crate::helpers::{HH, TestApp, json, on_postgres, problem, spawn_with, sqlite_only};
use crate::writes::Stall;

const ORANGE: fn() -> Value = || json!({"action": "grasp", "object_class": "Orange"});

async fn selection_count(app: &TestApp) -> usize {
    let page = json(app.get("/v1/selections?limit=1000").await, StatusCode::OK).await;
    page["items"].as_array().unwrap().len()
}

async fn outcome_count(app: &TestApp) -> usize {
    let page = json(app.get("/v1/outcomes?limit=1000").await, StatusCode::OK).await;
    page["items"].as_array().unwrap().len()
}

/// Asserts a 503 that says nothing was stored, with Retry-After.
async fn nothing_stored(r: Response) {
    assert!(r.headers().contains_key("retry-after"), "{:?}", r.headers());
    problem(r, StatusCode::SERVICE_UNAVAILABLE, "nothing was stored").await;
}

/// Asserts a 504 `outcome-unknown` with Retry-After.
async fn unknown(r: Response) {
    assert!(r.headers().contains_key("retry-after"), "{:?}", r.headers());
    let body = problem(r, StatusCode::GATEWAY_TIMEOUT, "same Idempotency-Key").await;
    assert_eq!(
        body["type"],
        "https://suitgraph.dev/problems/outcome-unknown"
    );
}

/// The case: `--request-timeout 0.5 --write-batch-wait-us 1000000`
/// answered 503 "was stopped" while the selection (and the outcome) was
/// stored. The batch now goes to the committer by its operations'
/// deadline, and the answer is the 201 of what was stored.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn sqlite_a_write_that_commits_just_after_its_deadline_is_answered_2xx() {
    if sqlite_only("the group-commit writer's batch wait") {
        return;
    }
    let app = spawn_with(|c| {
        c.request_timeout = Duration::from_millis(500);
        c.write_batch_wait_us = 1_000_000;
    })
    .await;
    app.add_model("grasp", "Apple").await;
    let s = app.select(&ORANGE()).await;
    assert_eq!(s["t"], 1);
    let o = app
        .report(&json!({"selection_id": s["selection_id"], "success": true}))
        .await;
    assert_eq!(o["pair"]["successes"], 1);
    assert_eq!(selection_count(&app).await, 1);
    assert_eq!(outcome_count(&app).await, 1);
}

/// The writer stalled by another connection's write lock, one operation
/// per batch: the first selection is in the committer, the second planned
/// into the next batch (both past their point of no return), the third
/// still queued. At the deadline the third is stopped (503) and skipped
/// when the writer reaches it; the first two are not known to have
/// committed within the grace period (504), commit once the lock is free,
/// and their retries answer them.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn sqlite_a_queued_write_stops_and_a_committing_one_is_unknown() {
    if sqlite_only("it holds the SQLite write lock to stall the writer") {
        return;
    }
    let app = spawn_with(|c| {
        c.request_timeout = Duration::from_millis(500);
        c.write_batch_max = 1;
    })
    .await;
    app.add_model("grasp", "Apple").await;
    let stall = Stall::hold(&app).await;
    let send = |key: &'static str| {
        let request = app
            .client
            .post(app.url("/v1/selections"))
            .header("Idempotency-Key", key)
            .json(&ORANGE());
        tokio::spawn(async move { request.send().await.unwrap() })
    };
    let committing = send("committing");
    tokio::time::sleep(Duration::from_millis(100)).await;
    let planned = send("planned");
    tokio::time::sleep(Duration::from_millis(100)).await;
    let queued = send("queued");
    nothing_stored(queued.await.unwrap()).await;
    unknown(committing.await.unwrap()).await;
    unknown(planned.await.unwrap()).await;
    stall.release().await;

    // The two that began to commit did; the stopped one did not.
    let first = json(
        app.post_keyed("/v1/selections", "committing", &ORANGE())
            .await,
        StatusCode::OK,
    )
    .await;
    let second = json(
        app.post_keyed("/v1/selections", "planned", &ORANGE()).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(
        (first["t"].as_u64(), second["t"].as_u64()),
        (Some(1), Some(2))
    );
    let third = json(
        app.post_keyed("/v1/selections", "queued", &ORANGE()).await,
        StatusCode::CREATED,
    )
    .await;
    assert_eq!(third["t"], 3, "the stopped selection never moved t");
    assert_eq!(selection_count(&app).await, 3);
}

/// A connection of its own to the app's PostgreSQL database.
async fn pg(app: &TestApp) -> PgConnection {
    PgConnection::connect(&app.config.database)
        .await
        .expect("a second connection")
}

async fn exec(conn: &mut PgConnection, sql: &str) {
    sqlx::raw_sql(sqlx::AssertSqlSafe(sql.to_string()))
        .execute(&mut *conn)
        .await
        .unwrap_or_else(|e| panic!("{sql}: {e}"));
}

/// PostgreSQL: a selection and a report waiting for a row lock (held by
/// another transaction, as a slow request of another replica would) when
/// their deadline passes are stopped before COMMIT: 503, and nothing of
/// them is stored once the lock is free.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn postgres_a_write_waiting_at_its_deadline_stores_nothing() {
    if !on_postgres() {
        eprintln!("skipped on SQLite: it holds PostgreSQL row locks");
        return;
    }
    let app = spawn_with(|c| c.request_timeout = Duration::from_millis(500)).await;
    app.add_model("grasp", "Apple").await;
    let s = app.select(&ORANGE()).await;
    let mut lock = pg(&app).await;
    exec(&mut lock, "BEGIN").await;
    exec(
        &mut lock,
        &format!(
            "SELECT t FROM suitability_state WHERE object_class = '{HH}Orange' FOR UPDATE; \
             SELECT id FROM selections WHERE id = {} FOR UPDATE",
            s["selection_id"]
        ),
    )
    .await;
    let report = json!({"selection_id": s["selection_id"], "success": true});
    nothing_stored(app.post_keyed("/v1/selections", "blocked", &ORANGE()).await).await;
    nothing_stored(
        app.post_keyed("/v1/outcomes", "blocked-report", &report)
            .await,
    )
    .await;
    exec(&mut lock, "ROLLBACK").await;

    // Their retries are the first of each: nothing was stored before.
    let again = json(
        app.post_keyed("/v1/selections", "blocked", &ORANGE()).await,
        StatusCode::CREATED,
    )
    .await;
    assert_eq!(again["t"], 2, "the stopped selection never moved t");
    json(
        app.post_keyed("/v1/outcomes", "blocked-report", &report)
            .await,
        StatusCode::CREATED,
    )
    .await;
    assert_eq!(selection_count(&app).await, 2);
    assert_eq!(outcome_count(&app).await, 1);
}

/// PostgreSQL: COMMIT itself slowed down (a deferred constraint trigger,
/// added to this test's database only, sleeps at commit time). A commit
/// that ends within the grace period is answered 201; one that ends later
/// is answered 504 `outcome-unknown`, commits after all, and its retry with
/// the same key answers it (200).
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn postgres_a_commit_in_flight_at_the_deadline_is_answered_or_unknown() {
    if !on_postgres() {
        eprintln!("skipped on SQLite: it slows PostgreSQL commits down");
        return;
    }
    let app = spawn_with(|c| c.request_timeout = Duration::from_secs(1)).await;
    app.add_model("grasp", "Apple").await;
    let mut conn = pg(&app).await;
    exec(
        &mut conn,
        "CREATE TABLE commit_delay (seconds DOUBLE PRECISION NOT NULL); \
         INSERT INTO commit_delay VALUES (0); \
         CREATE FUNCTION slow_commit() RETURNS trigger LANGUAGE plpgsql AS \
         $$ BEGIN PERFORM pg_sleep((SELECT seconds FROM commit_delay)); RETURN NULL; END $$; \
         CREATE CONSTRAINT TRIGGER slow_commit AFTER INSERT ON selections \
         DEFERRABLE INITIALLY DEFERRED FOR EACH ROW EXECUTE FUNCTION slow_commit();",
    )
    .await;

    exec(&mut conn, "UPDATE commit_delay SET seconds = 1.4").await;
    let late = json(
        app.post_keyed("/v1/selections", "late", &ORANGE()).await,
        StatusCode::CREATED,
    )
    .await;
    assert_eq!(late["t"], 1);

    exec(&mut conn, "UPDATE commit_delay SET seconds = 4").await;
    unknown(app.post_keyed("/v1/selections", "unknown", &ORANGE()).await).await;
    exec(&mut conn, "UPDATE commit_delay SET seconds = 0").await;
    // The commit was still under way; it ends (a retry sent meanwhile
    // would wait for it, past its own deadline).
    let waited = std::time::Instant::now();
    loop {
        let n: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM selections")
            .fetch_one(&mut conn)
            .await
            .unwrap();
        if n == 2 {
            break;
        }
        assert!(
            waited.elapsed() < Duration::from_secs(30),
            "the commit never ended"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let again = json(
        app.post_keyed("/v1/selections", "unknown", &ORANGE()).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(again["t"], 2);
    let id = again["selection_id"].as_i64().unwrap();
    let stored = json(
        app.get(&format!("/v1/selections/{id}")).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(stored, again);
    assert_eq!(selection_count(&app).await, 2);
}
