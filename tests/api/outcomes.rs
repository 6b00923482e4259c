use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{HH, TestApp, json, problem, spawn};

async fn post_with_key(app: &TestApp, key: &str, body: &str) -> reqwest::Response {
    app.client
        .post(app.url("/v1/outcomes"))
        .header("content-type", "application/json")
        .header("idempotency-key", key)
        .body(body.to_string())
        .send()
        .await
        .unwrap()
}

async fn outcome_count(app: &TestApp) -> usize {
    let page = json(app.get("/v1/outcomes?limit=1000").await, StatusCode::OK).await;
    page["items"].as_array().unwrap().len()
}

/// The counts of (Orange, Apple) as a selection for Orange sees them.
async fn orange_counts(app: &TestApp) -> (u64, u64) {
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Orange"}))
        .await;
    let c = &s["candidates"][0];
    assert_eq!(c["object_class"]["name"], "Apple");
    (
        c["successes"].as_u64().unwrap(),
        c["failures"].as_u64().unwrap(),
    )
}

#[tokio::test]
async fn select_then_report_updates_the_pair() {
    let app = spawn().await;
    app.add_model("grasp", "SugarBox").await;
    app.add_model("grasp", "ChipsCan").await;
    let s = app
        .select(
            &json!({"action": "grasp", "object_class": "CrackerBox", "robot_id": "r1", "seed": 5}),
        )
        .await;
    let chosen = s["model"]["object_class"]["name"]
        .as_str()
        .unwrap()
        .to_string();
    let o = app
        .report(
            &json!({"selection_id": s["selection_id"], "success": true, "details": {"grip": 0.4}}),
        )
        .await;
    assert!(o["outcome_id"].as_i64().unwrap() > 0);
    assert_eq!(o["selection_id"], s["selection_id"]);
    assert_eq!(o["robot_id"], "r1", "taken from the selection");
    assert_eq!(o["model_id"], s["model"]["id"]);
    let pair = &o["pair"];
    assert_eq!(pair["object_class"]["iri"], format!("{HH}CrackerBox"));
    assert_eq!(pair["model_class"]["name"], chosen.as_str());
    assert_eq!(
        (pair["successes"].as_u64(), pair["failures"].as_u64()),
        (Some(1), Some(0))
    );
    // Paper Eq. 3 with alpha0 = beta0 = 3: Beta(3, 2).
    assert_eq!(
        (pair["alpha"].as_f64(), pair["beta"].as_f64()),
        (Some(3.0), Some(2.0))
    );
    assert_eq!(pair["p_success"], 0.6);
    assert_eq!(pair["mean"], 0.6);
    assert!(
        pair["interval"][0].as_f64().unwrap() < 0.6 && pair["interval"][1].as_f64().unwrap() > 0.6
    );
    assert!(o["created_at"].is_string());

    let next = app
        .select(&json!({"action": "grasp", "object_class": "CrackerBox"}))
        .await;
    let c = next["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["object_class"]["name"] == chosen.as_str())
        .unwrap();
    assert_eq!(
        (c["successes"].as_u64(), c["alpha"].as_f64()),
        (Some(1), Some(3.0))
    );

    let pending = json(app.get("/v1/selections?pending=true").await, StatusCode::OK).await;
    let ids: Vec<&Value> = pending["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| &x["selection_id"])
        .collect();
    assert_eq!(
        ids,
        [&next["selection_id"]],
        "the answered selection is no longer pending"
    );
    let answered = json(
        app.get("/v1/selections?pending=false").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(answered["items"][0]["outcome_id"], o["outcome_id"]);

    let history = json(app.get("/v1/outcomes").await, StatusCode::OK).await;
    let h = &history["items"][0];
    assert_eq!(h["outcome_id"], o["outcome_id"]);
    assert_eq!(h["success"], true);
    assert_eq!(h["details"], json!({"grip": 0.4}));
    assert_eq!(h["object_class"]["name"], "CrackerBox");
}

#[tokio::test]
async fn own_model_outcomes_count_for_the_class_itself() {
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Apple"}))
        .await;
    let o = app
        .report(&json!({"selection_id": s["selection_id"], "success": false}))
        .await;
    assert_eq!(o["pair"]["object_class"], o["pair"]["model_class"]);
    assert_eq!(o["pair"]["failures"], 1);
}

#[tokio::test]
async fn direct_outcomes_need_no_selection() {
    let app = spawn().await;
    let apple = app.add_model("grasp", "Apple").await;
    let o = app.report(&json!({"action": "grasp", "object_class": "Orange", "model_class": format!("{HH}Apple"), "success": false, "robot_id": "r9"}),
    )
    .await;
    assert!(o["selection_id"].is_null());
    assert_eq!(o["model_id"], apple);
    assert_eq!(o["mode"], "default");
    assert_eq!(o["robot_id"], "r9");
    assert_eq!(
        (
            o["pair"]["successes"].as_u64(),
            o["pair"]["failures"].as_u64()
        ),
        (Some(0), Some(1))
    );
    assert_eq!(
        (o["pair"]["alpha"].as_f64(), o["pair"]["beta"].as_f64()),
        (Some(2.0), Some(3.0))
    );
    assert_eq!(o["pair"]["p_success"], 0.4);
    let o2 = app.report(&json!({"action": "grasp", "object_class": "Orange", "model_class": "Apple", "success": true})).await;
    assert_eq!(
        (
            o2["pair"]["successes"].as_u64(),
            o2["pair"]["failures"].as_u64()
        ),
        (Some(1), Some(1))
    );
    assert_eq!(orange_counts(&app).await, (1, 1));
    // Another mode is another pair, of that mode's model.
    let side_model =
        json!({"action": "grasp", "mode": "side", "object_class": "Apple", "name": "s"});
    let side_model = json(
        app.post_json("/v1/models", &side_model).await,
        StatusCode::CREATED,
    )
    .await;
    let side = app.report(&json!({"action": "grasp", "mode": "side", "object_class": "Orange", "model_class": "Apple", "success": true}),
    )
    .await;
    assert_eq!(side["pair"]["successes"], 1);
    assert_eq!(side["model_id"], side_model["id"]);
}

/// Issue 18, finding 5: a direct outcome is evidence for the active model
/// of its `model_class`; naming a class without one (never had a model, or
/// only a retired one) is a 404 that says so, and nothing is stored. A
/// retired model's pending selection still takes its outcome.
#[tokio::test]
async fn a_direct_outcome_for_a_class_without_a_model_is_refused() {
    let app = spawn().await;
    app.add_model("grasp", "Peach").await;
    let banana = app.add_model("grasp", "Banana").await;
    let pending = app
        .select(&json!({"action": "grasp", "object_class": "Orange", "exclude": ["Peach"]}))
        .await;
    assert_eq!(pending["model"]["id"], banana);
    let direct = |model_class: &str| json!({"action": "grasp", "object_class": "Orange", "model_class": model_class, "success": true});
    // The finding: "Hammer" (no model) was stored with model_id null.
    let p = problem(
        app.post_json("/v1/outcomes", &direct("Pear")).await,
        StatusCode::NOT_FOUND,
        "has no active model for action 'grasp', mode 'default'",
    )
    .await;
    assert!(
        p["detail"].as_str().unwrap().contains(&format!("{HH}Pear")),
        "{p}"
    );
    assert_eq!(p["suggestions"], json!(["Peach"]), "{p}");
    // A retired model's class is refused the same way.
    assert_eq!(
        app.delete(&format!("/v1/models/{banana}")).await.status(),
        StatusCode::OK
    );
    problem(
        app.post_json("/v1/outcomes", &direct("Banana")).await,
        StatusCode::NOT_FOUND,
        "Banana has no active model",
    )
    .await;
    let page = json(app.get("/v1/outcomes").await, StatusCode::OK).await;
    assert_eq!(page["items"], json!([]), "nothing was stored");
    let pairs = json(
        app.get("/v1/suitability?action=grasp").await,
        StatusCode::OK,
    )
    .await;
    assert!(!pairs.to_string().contains("\"successes\":1"), "{pairs}");

    // The selection made before the retirement is still answered, for the
    // retired model.
    let o = app
        .report(&json!({"selection_id": pending["selection_id"], "success": true}))
        .await;
    assert_eq!(o["model_id"], banana);
    assert_eq!(o["pair"]["successes"], 1);
    // And a class with a model takes direct outcomes as before.
    let o = app.report(&direct("Peach")).await;
    assert_eq!(o["pair"]["successes"], 1);
}

#[tokio::test]
async fn a_selection_accepts_one_outcome() {
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Orange"}))
        .await;
    let first = app
        .report(&json!({"selection_id": s["selection_id"], "success": true}))
        .await;
    problem(
        app.post_json(
            "/v1/outcomes",
            &json!({"selection_id": s["selection_id"], "success": false}),
        )
        .await,
        StatusCode::CONFLICT,
        &format!("already has an outcome ({})", first["outcome_id"]),
    )
    .await;
    let none = app
        .select(&json!({"action": "grasp", "object_class": "WineGlass"}))
        .await;
    problem(
        app.post_json(
            "/v1/outcomes",
            &json!({"selection_id": none["selection_id"], "success": true}),
        )
        .await,
        StatusCode::CONFLICT,
        "found no model",
    )
    .await;
    problem(
        app.post_json(
            "/v1/outcomes",
            &json!({"selection_id": 999, "success": true}),
        )
        .await,
        StatusCode::NOT_FOUND,
        "no selection with id 999",
    )
    .await;
    assert_eq!(outcome_count(&app).await, 1);
    assert_eq!(orange_counts(&app).await, (1, 0));
}

#[tokio::test]
async fn idempotent_retries_count_once() {
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    let body = r#"{"action": "grasp", "object_class": "Orange", "model_class": "Apple", "success": true, "details": {"a": 1, "b": [1, 2]}}"#;
    let r = post_with_key(&app, "retry-1", body).await;
    assert_eq!(r.status(), StatusCode::CREATED);
    let first = r.text().await.unwrap();
    // The same request, keys reordered and spaced differently.
    let same = r#"{"details":{"b":[1,2],"a":1},"success":true,"model_class":"Apple","object_class":"Orange","action":"grasp"}"#;
    for _ in 0..3 {
        let r = post_with_key(&app, "retry-1", same).await;
        assert_eq!(r.status(), StatusCode::OK);
        assert_eq!(r.text().await.unwrap(), first);
    }
    assert_eq!(outcome_count(&app).await, 1);
    problem(
        post_with_key(&app, "retry-1", &body.replace("true", "false")).await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "different request body",
    )
    .await;
    // Another key is another report.
    let r = post_with_key(&app, "retry-2", body).await;
    assert_eq!(r.status(), StatusCode::CREATED);
    let second: Value = r.json().await.unwrap();
    assert_eq!(second["pair"]["successes"], 2);

    // With a selection: the retry answers 200, not 409.
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Orange"}))
        .await;
    let sel_body = json!({"selection_id": s["selection_id"], "success": false}).to_string();
    let a = post_with_key(&app, "retry-3", &sel_body).await;
    assert_eq!(a.status(), StatusCode::CREATED);
    let a = a.text().await.unwrap();
    let b = post_with_key(&app, "retry-3", &sel_body).await;
    assert_eq!(b.status(), StatusCode::OK);
    assert_eq!(b.text().await.unwrap(), a);
    assert_eq!(outcome_count(&app).await, 3);
    assert_eq!(orange_counts(&app).await, (2, 1));

    problem(
        post_with_key(&app, &"k".repeat(256), body).await,
        StatusCode::BAD_REQUEST,
        "Idempotency-Key",
    )
    .await;
    problem(
        post_with_key(&app, "", body).await,
        StatusCode::BAD_REQUEST,
        "Idempotency-Key",
    )
    .await;
    assert_eq!(outcome_count(&app).await, 3);

    // Keys and their answers survive a restart.
    let app = app.restart().await;
    let r = post_with_key(&app, "retry-1", same).await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.text().await.unwrap(), first);
    assert_eq!(outcome_count(&app).await, 3);
}

#[tokio::test]
async fn history_is_listed_with_filters_and_since() {
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    app.add_model("grasp", "SugarBox").await;
    let start = chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Millis, true);
    let pairs = [
        ("Orange", "Apple", true, "r1"),
        ("Banana", "Apple", false, "r1"),
        ("Orange", "Apple", true, "r2"),
        ("CrackerBox", "SugarBox", true, "r2"),
    ];
    for (o, m, success, robot) in pairs {
        app.report(&json!({"action": "grasp", "object_class": o, "model_class": m, "success": success, "robot_id": robot})).await;
    }
    // A direct outcome counts for the model of its model class.
    app.add_model("stow", "Apple").await;
    app.report(&json!({"action": "stow", "object_class": "Orange", "model_class": "Apple", "success": true})).await;
    let count = |q: String| {
        let app = &app;
        async move {
            let page = json(app.get(&format!("/v1/outcomes?{q}")).await, StatusCode::OK).await;
            page["items"].as_array().unwrap().len()
        }
    };
    assert_eq!(count(String::new()).await, 5);
    assert_eq!(count("action=grasp".into()).await, 4);
    assert_eq!(count("action=grasp&mode=default".into()).await, 4);
    assert_eq!(count("mode=side".into()).await, 0);
    assert_eq!(count("object_class=Orange".into()).await, 3);
    assert_eq!(count("object_class=Orange&action=grasp".into()).await, 2);
    assert_eq!(count("model_class=Apple".into()).await, 4);
    assert_eq!(
        count(format!(
            "model_class={}",
            crate::helpers::enc(&format!("{HH}SugarBox"))
        ))
        .await,
        1
    );
    assert_eq!(count("robot_id=r2".into()).await, 2);
    assert_eq!(count(format!("since={start}")).await, 5);
    assert_eq!(count("since=2000-01-01T00:00:00Z".into()).await, 5);
    assert_eq!(count("since=2999-01-01T00:00:00%2B02:00".into()).await, 0);
    // An unencoded "+" arrives as a space and still parses.
    assert_eq!(
        count(format!("since={}", start.replace("Z", "+00:00"))).await,
        5
    );
    assert_eq!(count("since=2999-01-01T00:00:00+02:00".into()).await, 0);
    // History outlives ontologies: an IRI the active one does not know still filters.
    assert_eq!(
        count("object_class=http%3A%2F%2Fexample.org%2Fgone%23X".into()).await,
        0
    );

    let mut seen = Vec::new();
    let mut path = "/v1/outcomes?limit=2".to_string();
    for _ in 0..10 {
        let page = json(app.get(&path).await, StatusCode::OK).await;
        seen.extend(
            page["items"]
                .as_array()
                .unwrap()
                .iter()
                .map(|o| o["outcome_id"].as_i64().unwrap()),
        );
        match page["next_cursor"].as_str() {
            Some(c) => path = format!("/v1/outcomes?limit=2&cursor={c}"),
            None => break,
        }
    }
    assert_eq!(seen.len(), 5);
    assert!(seen.windows(2).all(|w| w[0] < w[1]), "id order: {seen:?}");

    problem(
        app.get("/v1/outcomes?since=yesterday").await,
        StatusCode::BAD_REQUEST,
        "RFC 3339",
    )
    .await;
    problem(
        app.get("/v1/outcomes?object_class=Nope").await,
        StatusCode::NOT_FOUND,
        "Nope",
    )
    .await;
    problem(
        app.get("/v1/outcomes?model_class=").await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "model_class",
    )
    .await;
    problem(
        app.get("/v1/outcomes?limit=5000").await,
        StatusCode::BAD_REQUEST,
        "limit",
    )
    .await;
}

#[tokio::test]
async fn rejected_reports_change_nothing() {
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    app.report(&json!({"action": "grasp", "object_class": "Orange", "model_class": "Apple", "success": true})).await;
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Orange"}))
        .await;
    let ok = json!({"action": "grasp", "object_class": "Orange", "model_class": "Apple", "success": true});
    let with = |k: &str, v: Value| {
        let mut b = ok.clone();
        b[k] = v;
        b
    };
    let without = |k: &str| {
        let mut b = ok.clone();
        b.as_object_mut().unwrap().remove(k);
        b
    };
    let cases = [
        (
            with("object_class", json!("Ornge")),
            StatusCode::NOT_FOUND,
            "unknown class 'Ornge'",
        ),
        (
            with("model_class", json!("Appel")),
            StatusCode::NOT_FOUND,
            "unknown class 'Appel'",
        ),
        (
            with("model_class", json!("")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "'model_class' must name a class",
        ),
        (
            with("success", json!("yes")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
        (
            with("success", json!(1)),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
        (
            with("success", json!(null)),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
        (
            without("success"),
            StatusCode::UNPROCESSABLE_ENTITY,
            "missing field `success`",
        ),
        (
            without("model_class"),
            StatusCode::UNPROCESSABLE_ENTITY,
            "missing field 'model_class'",
        ),
        (
            without("action"),
            StatusCode::UNPROCESSABLE_ENTITY,
            "missing field 'action'",
        ),
        (
            with("action", json!("")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "'action' must not be empty",
        ),
        (
            with("robot_id", json!("")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "'robot_id' must not be empty",
        ),
        (
            with("selection_id", s["selection_id"].clone()),
            StatusCode::UNPROCESSABLE_ENTITY,
            "taken from the selection",
        ),
        (
            with("selection_id", json!("1")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
        (
            with("outcome", json!(true)),
            StatusCode::UNPROCESSABLE_ENTITY,
            "unknown field `outcome`",
        ),
        (
            json!({"selection_id": s["selection_id"], "success": true, "mode": "x"}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "'mode'",
        ),
        (
            json!({"success": true}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "missing field 'action'",
        ),
        (
            json!("success"),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
    ];
    for (body, status, needle) in cases {
        problem(app.post_json("/v1/outcomes", &body).await, status, needle).await;
    }
    problem(
        app.post_raw(
            "/v1/outcomes",
            "application/json",
            b"{\"success\": tru".to_vec(),
        )
        .await,
        StatusCode::BAD_REQUEST,
        "malformed JSON",
    )
    .await;
    problem(
        app.post_raw("/v1/outcomes", "application/json", Vec::new())
            .await,
        StatusCode::BAD_REQUEST,
        "malformed JSON",
    )
    .await;
    assert_eq!(outcome_count(&app).await, 1);
    assert_eq!(orange_counts(&app).await, (1, 0));
    // The selection is still open for its one outcome.
    app.report(&json!({"selection_id": s["selection_id"], "success": true}))
        .await;
}

#[tokio::test]
async fn outcomes_and_state_survive_a_restart() {
    let app = spawn().await;
    app.add_model("grasp", "SugarBox").await;
    app.add_model("grasp", "ChipsCan").await;
    let s = app
        .select(&json!({"action": "grasp", "object_class": "CrackerBox"}))
        .await;
    app.report(&json!({"selection_id": s["selection_id"], "success": true}))
        .await;
    app.add_model("grasp", "Apple").await;
    app.report(&json!({"action": "grasp", "object_class": "Orange", "model_class": "Apple", "success": false})).await;
    let before = json(app.get("/v1/outcomes").await, StatusCode::OK).await;
    let selection = app
        .get(&format!("/v1/selections/{}", s["selection_id"]))
        .await
        .text()
        .await
        .unwrap();
    let app = app.restart().await;
    let after = json(app.get("/v1/outcomes").await, StatusCode::OK).await;
    assert_eq!(before, after);
    let again = app
        .get(&format!("/v1/selections/{}", s["selection_id"]))
        .await
        .text()
        .await
        .unwrap();
    assert_eq!(selection, again);
    let next = app
        .select(&json!({"action": "grasp", "object_class": "CrackerBox"}))
        .await;
    assert_eq!(next["t"], 2, "P_t survived");
    let total: u64 = next["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["successes"].as_u64().unwrap())
        .sum();
    assert_eq!(total, 1);
    problem(
        app.post_json(
            "/v1/outcomes",
            &json!({"selection_id": s["selection_id"], "success": true}),
        )
        .await,
        StatusCode::CONFLICT,
        "already has an outcome",
    )
    .await;
}

#[tokio::test]
async fn an_outcome_for_another_robots_selection_is_refused() {
    let app = spawn().await;
    app.post_json(
        "/v1/models",
        &json!({"action": "grasp", "object_class": "Apple", "name": "apple"}),
    )
    .await;
    let s = app
        .select(
            &json!({"action": "grasp", "object_class": "Orange", "robot_id": "hsr-1", "seed": 1}),
        )
        .await;
    let id = s["selection_id"].clone();
    problem(
        app.post_json(
            "/v1/outcomes",
            &json!({"selection_id": id, "success": true, "robot_id": "hsr-9"}),
        )
        .await,
        StatusCode::CONFLICT,
        "made for robot 'hsr-1', not 'hsr-9'",
    )
    .await;
    let robots = json(app.get("/v1/robots").await, StatusCode::OK).await;
    assert!(!robots.to_string().contains("hsr-9"), "{robots}");
    // The same robot, or no robot_id at all, is recorded as the selection's.
    let o = app
        .report(&json!({"selection_id": id, "success": true, "robot_id": "hsr-1"}))
        .await;
    assert_eq!(o["robot_id"], "hsr-1");
}

#[tokio::test]
async fn lists_go_newest_first_with_order_desc_and_page_on_down() {
    let app = crate::helpers::spawn().await;
    app.register("grasp", "Apple").await;
    app.report_many("grasp", "Orange", "Apple", 3, 2).await;
    for seed in 0..5u64 {
        app.select(&serde_json::json!({"action": "grasp", "object_class": "Banana", "seed": seed}))
            .await;
    }
    for (path, key) in [
        ("/v1/outcomes", "outcome_id"),
        ("/v1/selections", "selection_id"),
    ] {
        let asc = json(app.get(&format!("{path}?limit=1000")).await, StatusCode::OK).await;
        let mut expected: Vec<i64> = asc["items"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x[key].as_i64().unwrap())
            .collect();
        expected.reverse();
        assert_eq!(expected.len(), 5);
        let mut got = Vec::new();
        let mut cursor: Option<String> = None;
        loop {
            let url = match &cursor {
                None => format!("{path}?order=desc&limit=2"),
                Some(c) => format!("{path}?order=desc&limit=2&cursor={c}"),
            };
            let page = json(app.get(&url).await, StatusCode::OK).await;
            got.extend(
                page["items"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x[key].as_i64().unwrap()),
            );
            match page["next_cursor"].as_str() {
                Some(c) => cursor = Some(c.to_string()),
                None => break,
            }
        }
        assert_eq!(got, expected, "{path}");
        let default = json(
            app.get(&format!("{path}?order=asc&limit=1000")).await,
            StatusCode::OK,
        )
        .await;
        assert_eq!(default, asc);
        problem(
            app.get(&format!("{path}?order=sideways")).await,
            StatusCode::BAD_REQUEST,
            "order",
        )
        .await;
    }
}
