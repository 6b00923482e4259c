//! Every write a robot sends can be retried safely (issue 18): a selection
//! takes an `Idempotency-Key` like an outcome report, copies of one keyed
//! request store one write however they overlap (one batch, batches in
//! flight, replicas of a fleet), and one namespace holds both kinds of key.

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{TestApp, json, on_postgres, problem, spawn};

/// The number of selections stored.
async fn selection_count(app: &TestApp) -> usize {
    let page = json(app.get("/v1/selections?limit=1000").await, StatusCode::OK).await;
    page["items"].as_array().unwrap().len()
}

/// The t a new selection of Orange starts from (P_t's t before it).
async fn orange_t(app: &TestApp) -> u64 {
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Orange"}))
        .await;
    s["t"].as_u64().unwrap() - 1
}

#[tokio::test]
async fn a_retried_selection_is_the_first_answer_and_t_moves_once() {
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    app.add_model("grasp", "Banana").await;
    // Unseeded: the seed is drawn once, by the request that stored the key.
    let body = json!({"action": "grasp", "object_class": "Orange", "robot_id": "r1"});
    let first = app.post_keyed("/v1/selections", "sel-1", &body).await;
    assert_eq!(first.status(), StatusCode::CREATED);
    let first = first.text().await.unwrap();
    let doc: Value = serde_json::from_str(&first).unwrap();
    assert_eq!(doc["t"], 1);

    // The same body in another key order and spacing is the same request.
    let reordered = r#"{ "robot_id": "r1", "object_class": "Orange", "action": "grasp" }"#;
    for _ in 0..2 {
        let again = app
            .client
            .post(app.url("/v1/selections"))
            .header("content-type", "application/json")
            .header("Idempotency-Key", "sel-1")
            .body(reordered)
            .send()
            .await
            .unwrap();
        assert_eq!(again.status(), StatusCode::OK);
        assert_eq!(again.text().await.unwrap(), first, "byte for byte");
    }
    assert_eq!(selection_count(&app).await, 1);
    assert_eq!(orange_t(&app).await, 1, "t advanced once");

    // Another body with the key: 422, nothing stored.
    let other = json!({"action": "grasp", "object_class": "Orange", "robot_id": "r2"});
    problem(
        app.post_keyed("/v1/selections", "sel-1", &other).await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "different request body",
    )
    .await;
    // A seed where the first had none is another request too.
    let seeded = json!({"action": "grasp", "object_class": "Orange", "robot_id": "r1", "seed": 1});
    problem(
        app.post_keyed("/v1/selections", "sel-1", &seeded).await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "different request body",
    )
    .await;
    problem(
        app.post_keyed("/v1/selections", &"k".repeat(256), &body)
            .await,
        StatusCode::BAD_REQUEST,
        "Idempotency-Key",
    )
    .await;
    // Selections made so far: sel-1 and orange_t's.
    assert_eq!(selection_count(&app).await, 2);

    // The key and its answer survive a restart.
    let app = app.restart().await;
    let again = app.post_keyed("/v1/selections", "sel-1", &body).await;
    assert_eq!(again.status(), StatusCode::OK);
    assert_eq!(again.text().await.unwrap(), first);
    // GET answers the same document.
    let id = doc["selection_id"].as_i64().unwrap();
    let got = app.get(&format!("/v1/selections/{id}")).await;
    assert_eq!(got.text().await.unwrap(), first);
    assert_eq!(selection_count(&app).await, 2);
}

#[tokio::test]
async fn selection_and_outcome_keys_share_one_namespace() {
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    let select = json!({"action": "grasp", "object_class": "Orange"});
    let s = json(
        app.post_keyed("/v1/selections", "shared", &select).await,
        StatusCode::CREATED,
    )
    .await;
    // The selection's key sent with a report of that very selection.
    let report = json!({"selection_id": s["selection_id"], "success": true});
    problem(
        app.post_keyed("/v1/outcomes", "shared", &report).await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "already used for a selection (POST /v1/selections)",
    )
    .await;
    let o = json(
        app.post_keyed("/v1/outcomes", "reported", &report).await,
        StatusCode::CREATED,
    )
    .await;
    // And an outcome's key sent to selections.
    problem(
        app.post_keyed("/v1/selections", "reported", &select).await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "already used for an outcome report (POST /v1/outcomes)",
    )
    .await;
    assert_eq!(
        selection_count(&app).await,
        1,
        "the refused one stored nothing"
    );
    // Each key still replays its own answer.
    let again = json(
        app.post_keyed("/v1/outcomes", "reported", &report).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(again, o);
    let again = json(
        app.post_keyed("/v1/selections", "shared", &select).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(again, s);
}

/// Sends `copies` of one keyed request at once, spread over `apps`:
/// (status, body) of each.
async fn copies(
    apps: &[&TestApp],
    copies: usize,
    path: &str,
    key: &str,
    body: &Value,
) -> Vec<(StatusCode, String)> {
    let tasks: Vec<_> = (0..copies)
        .map(|i| {
            let app = apps[i % apps.len()];
            let request = app
                .client
                .post(app.url(path))
                .header("Idempotency-Key", key)
                .json(body);
            tokio::spawn(async move {
                let r = request.send().await.unwrap();
                (r.status(), r.text().await.unwrap())
            })
        })
        .collect();
    let mut out = Vec::new();
    for t in tasks {
        out.push(t.await.unwrap());
    }
    out
}

/// One 201 and the rest 200, every body the same.
fn one_created_rest_replayed(answers: &[(StatusCode, String)]) -> String {
    let created: Vec<_> = answers
        .iter()
        .filter(|(s, _)| *s == StatusCode::CREATED)
        .collect();
    assert_eq!(created.len(), 1, "{answers:?}");
    for (status, text) in answers {
        assert!(
            *status == StatusCode::CREATED || *status == StatusCode::OK,
            "{status}: {text}"
        );
        assert_eq!(text, &created[0].1, "every copy answers the first response");
    }
    created[0].1.clone()
}

/// Finding 1 (concurrent copies) and finding 3 (overlapping report
/// retries, which PostgreSQL answered 409): twenty copies of one keyed
/// selection, then of one keyed report of it, sent at once: over two
/// replicas on PostgreSQL, to one process on SQLite (where they meet in
/// one batch and in batches in flight).
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn concurrent_copies_of_a_keyed_write_store_one() {
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    let replica = if on_postgres() {
        Some(app.replica().await)
    } else {
        None
    };
    let apps: Vec<&TestApp> = std::iter::once(&app).chain(replica.as_ref()).collect();
    for round in 0..3 {
        let select = json!({"action": "grasp", "object_class": "Orange", "robot_id": "r1"});
        let answers = copies(&apps, 20, "/v1/selections", &format!("s-{round}"), &select).await;
        let first: Value = serde_json::from_str(&one_created_rest_replayed(&answers)).unwrap();
        assert_eq!(first["t"], round + 1, "t advanced once per keyed selection");

        let report = json!({"selection_id": first["selection_id"], "success": true});
        let answers = copies(&apps, 20, "/v1/outcomes", &format!("o-{round}"), &report).await;
        let outcome: Value = serde_json::from_str(&one_created_rest_replayed(&answers)).unwrap();
        assert_eq!(outcome["pair"]["successes"], round + 1, "counted once");
    }
    assert_eq!(selection_count(&app).await, 3);
    let page = json(app.get("/v1/outcomes?limit=1000").await, StatusCode::OK).await;
    assert_eq!(page["items"].as_array().unwrap().len(), 3);
}
