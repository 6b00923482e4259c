//! Many robots at once: no lost update, no 'database is locked'.

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{json, spawn};

/// POSTs `body` to `path` from its own client; returns status and body text.
async fn post(base: String, path: &'static str, body: Value) -> (StatusCode, String) {
    let client = reqwest::Client::new();
    let r = client
        .post(format!("{base}{path}"))
        .json(&body)
        .send()
        .await
        .unwrap();
    (r.status(), r.text().await.unwrap())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn concurrent_outcomes_for_one_pair_all_count() {
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    let tasks: Vec<_> = (0..64)
        .map(|i| {
            let body = json!({
                "action": "grasp", "object_class": "Orange", "model_class": "Apple",
                "success": i < 40, "robot_id": format!("robot-{i}")
            });
            tokio::spawn(post(app.base.clone(), "/v1/outcomes", body))
        })
        .collect();
    for t in tasks {
        let (status, text) = t.await.unwrap();
        assert_eq!(status, StatusCode::CREATED, "{text}");
        assert!(!text.contains("locked"), "{text}");
    }
    let page = json(app.get("/v1/outcomes?limit=1000").await, StatusCode::OK).await;
    assert_eq!(page["items"].as_array().unwrap().len(), 64);
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Orange"}))
        .await;
    let c = &s["candidates"][0];
    assert_eq!(
        (c["successes"].as_u64(), c["failures"].as_u64()),
        (Some(40), Some(24))
    );
    assert_eq!(
        (c["alpha"].as_f64(), c["beta"].as_f64()),
        (Some(42.0), Some(26.0))
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn concurrent_selections_each_apply_their_update() {
    let app = spawn().await;
    app.add_model("grasp", "SugarBox").await;
    app.add_model("grasp", "ChipsCan").await;
    let tasks: Vec<_> = (0..32)
        .map(|i| {
            let body = json!({"action": "grasp", "object_class": "CrackerBox", "robot_id": format!("robot-{i}")});
            tokio::spawn(post(app.base.clone(), "/v1/selections", body))
        })
        .collect();
    let mut ts = Vec::new();
    for t in tasks {
        let (status, text) = t.await.unwrap();
        assert_eq!(status, StatusCode::CREATED, "{text}");
        let s: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(s["decision"], "generalised");
        ts.push(s["t"].as_u64().unwrap());
    }
    ts.sort_unstable();
    assert_eq!(
        ts,
        (1..=32).collect::<Vec<u64>>(),
        "each selection saw the one before"
    );
    let next = app
        .select(&json!({"action": "grasp", "object_class": "CrackerBox"}))
        .await;
    assert_eq!(next["t"], 33);
    let list = json(app.get("/v1/selections?limit=1000").await, StatusCode::OK).await;
    assert_eq!(list["items"].as_array().unwrap().len(), 33);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn mixed_traffic_keeps_state_consistent() {
    let app = spawn().await;
    app.add_model("grasp", "SugarBox").await;
    app.add_model("grasp", "ChipsCan").await;
    app.add_model("grasp", "Apple").await;
    let mut tasks = Vec::new();
    for i in 0..24 {
        let (path, body) = match i % 3 {
            0 => (
                "/v1/selections",
                json!({"action": "grasp", "object_class": "CrackerBox"}),
            ),
            1 => (
                "/v1/selections",
                json!({"action": "grasp", "object_class": "Orange"}),
            ),
            _ => (
                "/v1/outcomes",
                json!({"action": "grasp", "object_class": "Orange", "model_class": "Apple", "success": true}),
            ),
        };
        tasks.push(tokio::spawn(post(app.base.clone(), path, body)));
    }
    for t in tasks {
        let (status, text) = t.await.unwrap();
        assert_eq!(status, StatusCode::CREATED, "{text}");
    }
    let cracker = app
        .select(&json!({"action": "grasp", "object_class": "CrackerBox"}))
        .await;
    assert_eq!(cracker["t"], 9);
    let orange = app
        .select(&json!({"action": "grasp", "object_class": "Orange"}))
        .await;
    assert_eq!(orange["t"], 9);
    assert_eq!(orange["candidates"][0]["successes"], 8);
}

/// POSTs an outcome, with an `Idempotency-Key` when given one.
async fn post_keyed(base: String, key: Option<String>, body: Value) -> (StatusCode, String) {
    let mut rb = reqwest::Client::new()
        .post(format!("{base}/v1/outcomes"))
        .json(&body);
    if let Some(k) = key {
        rb = rb.header("Idempotency-Key", k);
    }
    let r = rb.send().await.unwrap();
    (r.status(), r.text().await.unwrap())
}

/// Retries and second reports race each other across batches that are
/// still committing while the next is planned: what a batch in flight
/// claimed (a selection's outcome, a key) must be seen by the next one.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn retries_and_second_reports_count_once_across_batches_in_flight() {
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    for round in 0..4 {
        let mut ids = Vec::new();
        for _ in 0..32 {
            let s = app
                .select(&json!({"action": "grasp", "object_class": "Orange"}))
                .await;
            ids.push(s["selection_id"].as_i64().unwrap());
        }
        let mut tasks = Vec::new();
        for id in &ids {
            let body = json!({"selection_id": id, "success": true});
            let key = format!("round-{round}-selection-{id}");
            for k in [Some(key.clone()), Some(key), None] {
                tasks.push((
                    *id,
                    k.is_some(),
                    tokio::spawn(post_keyed(app.base.clone(), k, body.clone())),
                ));
            }
        }
        let mut created = std::collections::HashMap::new();
        let mut keyed_bodies: std::collections::HashMap<i64, Vec<String>> = Default::default();
        for (id, keyed, t) in tasks {
            let (status, text) = t.await.unwrap();
            match status {
                StatusCode::CREATED => *created.entry(id).or_insert(0) += 1,
                StatusCode::OK => assert!(keyed, "only a keyed retry replays: {text}"),
                StatusCode::CONFLICT => {}
                other => panic!("selection {id}: {other} {text}"),
            }
            if keyed && status != StatusCode::CONFLICT {
                keyed_bodies.entry(id).or_default().push(text);
            }
        }
        for id in &ids {
            assert_eq!(created.get(id), Some(&1), "selection {id}: one outcome");
            if let Some(bodies) = keyed_bodies.get(id) {
                assert!(
                    bodies.windows(2).all(|w| w[0] == w[1]),
                    "a replay answers the first response: {bodies:?}"
                );
            }
        }
    }
    let page = json(app.get("/v1/outcomes?limit=1000").await, StatusCode::OK).await;
    assert_eq!(page["items"].as_array().unwrap().len(), 128);
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Orange"}))
        .await;
    assert_eq!(s["candidates"][0]["successes"], 128);
}
