use reqwest::StatusCode;
use serde_json::json;

use crate::helpers::{TestApp, json, problem, spawn};

async fn put_raw(app: &TestApp, path: &str, body: &'static str) -> reqwest::Response {
    app.client
        .put(app.url(path))
        .header("content-type", "application/json")
        .body(body)
        .send()
        .await
        .unwrap()
}

#[tokio::test]
async fn unknown_actions_have_the_paper_defaults() {
    let app = spawn().await;
    let a = json(app.get("/v1/actions/grasp").await, StatusCode::OK).await;
    assert_eq!(a["action"], "grasp");
    assert_eq!(a["alpha0"], 3.0);
    assert_eq!(a["beta0"], 3.0);
    assert_eq!(a["tau"], 0.6);
    assert_eq!(a["samples"], 100);
    assert_eq!(a["posterior"], "paper");
    assert_eq!(a["stored"], false);
    assert!(a["updated_at"].is_null());
    let list = json(app.get("/v1/actions").await, StatusCode::OK).await;
    assert_eq!(list, json!({"items": [], "next_cursor": null}));
}

#[tokio::test]
async fn put_then_get_round_trips_and_missing_fields_take_defaults() {
    let app = spawn().await;
    let body =
        json!({"alpha0": 1.5, "beta0": 4.0, "tau": 0.7, "samples": 50, "posterior": "conjugate"});
    let put = json(
        app.put_json("/v1/actions/grasp", &body).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(put["stored"], true);
    assert_eq!(put["alpha0"], 1.5);
    assert_eq!(put["beta0"], 4.0);
    assert_eq!(put["tau"], 0.7);
    assert_eq!(put["samples"], 50);
    assert_eq!(put["posterior"], "conjugate");
    assert!(put["updated_at"].is_string());
    let got = json(app.get("/v1/actions/grasp").await, StatusCode::OK).await;
    assert_eq!(got, put);

    let partial = json(
        app.put_json("/v1/actions/stow", &json!({"tau": 0.8})).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(partial["alpha0"], 3.0);
    assert_eq!(partial["samples"], 100);
    assert_eq!(partial["posterior"], "paper");
    assert_eq!(partial["tau"], 0.8);

    // A second PUT replaces everything, defaults included.
    let reset = json(
        app.put_json("/v1/actions/grasp", &json!({})).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(reset["alpha0"], 3.0);
    assert_eq!(reset["posterior"], "paper");

    let list = json(app.get("/v1/actions").await, StatusCode::OK).await["items"].clone();
    let names: Vec<&str> = list
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["action"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["grasp", "stow"]);
    assert!(list.as_array().unwrap().iter().all(|a| a["stored"] == true));
}

#[tokio::test]
async fn stored_hyperparameters_drive_the_posteriors() {
    let app = spawn().await;
    json(
        app.put_json(
            "/v1/actions/grasp",
            &json!({"alpha0": 1, "beta0": 1, "posterior": "conjugate"}),
        )
        .await,
        StatusCode::OK,
    )
    .await;
    app.add_model("grasp", "Apple").await;
    let o = app.report(&json!({"action": "grasp", "object_class": "Orange", "model_class": "Apple", "success": true}),).await;
    assert_eq!(o["pair"]["alpha"], 2.0);
    assert_eq!(o["pair"]["beta"], 1.0);
}

#[tokio::test]
async fn invalid_hyperparameters_are_rejected_and_nothing_changes() {
    let app = spawn().await;
    let before = json(
        app.put_json("/v1/actions/grasp", &json!({"tau": 0.7}))
            .await,
        StatusCode::OK,
    )
    .await;
    let cases = [
        (
            json!({"alpha0": 1.0}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "alpha0 > 1",
        ),
        (
            json!({"beta0": 0.5}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "beta0 > 1",
        ),
        (
            json!({"alpha0": 0, "posterior": "conjugate"}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "alpha0",
        ),
        (
            json!({"beta0": -2, "posterior": "conjugate"}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "beta0",
        ),
        (json!({"tau": 1.5}), StatusCode::UNPROCESSABLE_ENTITY, "tau"),
        (
            json!({"tau": -0.1}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "tau",
        ),
        (
            json!({"samples": 0}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "samples",
        ),
        (
            json!({"samples": 1_000_000}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "samples",
        ),
        (
            json!({"samples": -1}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
        (
            json!({"samples": 2.5}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
        (
            json!({"alpha0": "three"}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
        (
            json!({"posterior": "bayes"}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "unknown posterior form 'bayes'",
        ),
        (
            json!({"alpha": 3}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "unknown field `alpha`",
        ),
        (
            json!([1, 2]),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
    ];
    for (body, status, needle) in cases {
        problem(
            app.put_json("/v1/actions/grasp", &body).await,
            status,
            needle,
        )
        .await;
    }
    problem(
        put_raw(&app, "/v1/actions/grasp", "{\"tau\": ").await,
        StatusCode::BAD_REQUEST,
        "malformed JSON",
    )
    .await;
    problem(
        put_raw(&app, "/v1/actions/%20grasp", "{}").await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "whitespace",
    )
    .await;
    let long = format!("/v1/actions/{}", "a".repeat(201));
    problem(
        app.put_json(&long, &json!({})).await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "longer than",
    )
    .await;
    let r = app
        .client
        .put(app.url("/v1/actions/grasp"))
        .header("content-type", "text/plain")
        .body("{}")
        .send()
        .await
        .unwrap();
    problem(r, StatusCode::UNSUPPORTED_MEDIA_TYPE, "application/json").await;

    let after = json(app.get("/v1/actions/grasp").await, StatusCode::OK).await;
    assert_eq!(after, before);
    let list = json(app.get("/v1/actions").await, StatusCode::OK).await["items"].clone();
    assert_eq!(list.as_array().unwrap().len(), 1);
}

/// Issue 7: Beta(1e7, 2) hung the credible interval, and subnormal priors
/// panicked inside statrs. Both are refused with the accepted range, and
/// every read of the action keeps working on the stored values.
#[tokio::test]
async fn extreme_priors_are_refused_with_the_accepted_range() {
    let app = spawn().await;
    app.register("grasp", "Apple").await;
    let stored = json(
        app.put_json("/v1/actions/grasp", &json!({"alpha0": 2.5}))
            .await,
        StatusCode::OK,
    )
    .await;
    for body in [
        json!({"alpha0": 1e7}),
        json!({"beta0": 1e7, "posterior": "conjugate"}),
        json!({"alpha0": 5e-324, "beta0": 5e-324, "posterior": "conjugate"}),
        json!({"alpha0": 0.001, "posterior": "conjugate"}),
    ] {
        problem(
            app.put_json("/v1/actions/grasp", &body).await,
            StatusCode::UNPROCESSABLE_ENTITY,
            "must be a number between 0.01 and 1000000",
        )
        .await;
    }
    problem(
        app.put_json("/v1/actions/grasp", &json!({"alpha0": 1.001}))
            .await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "at least 1.01",
    )
    .await;
    let now = json(app.get("/v1/actions/grasp").await, StatusCode::OK).await;
    assert_eq!(now, stored);
    let cluster = json(
        app.get("/v1/clusters/Orange?action=grasp").await,
        StatusCode::OK,
    )
    .await;
    assert!(cluster.to_string().contains("\"alpha\":1.5"), "{cluster}");
    // The edges of the range are accepted and served.
    json(
        app.put_json(
            "/v1/actions/grasp",
            &json!({"alpha0": 1e6, "beta0": 0.01, "posterior": "conjugate"}),
        )
        .await,
        StatusCode::OK,
    )
    .await;
    app.select(&json!({"action": "grasp", "object_class": "Orange", "seed": 1}))
        .await;
}

#[tokio::test]
async fn actions_in_use_are_listed_with_their_model_counts() {
    let app = spawn().await;
    app.register("grasp", "Apple").await;
    app.register("grasp", "Mug").await;
    json(
        app.put_json("/v1/actions/stow", &json!({"tau": 0.7})).await,
        StatusCode::OK,
    )
    .await;
    let list = json(app.get("/v1/actions").await, StatusCode::OK).await["items"].clone();
    let rows: Vec<(&str, bool, u64)> = list
        .as_array()
        .unwrap()
        .iter()
        .map(|a| {
            (
                a["action"].as_str().unwrap(),
                a["stored"].as_bool().unwrap(),
                a["models"].as_u64().unwrap(),
            )
        })
        .collect();
    // grasp is in use through its models, with the default hyperparameters.
    assert_eq!(rows, [("grasp", false, 2), ("stow", true, 0)], "{list}");
    assert_eq!(list[0]["tau"], 0.6);
    let one = json(app.get("/v1/actions/grasp").await, StatusCode::OK).await;
    assert_eq!(one["models"], 2);
}
