//! Bearer tokens and roles, and the refusal to listen publicly without them.

use reqwest::StatusCode;
use serde_json::json;
use suitgraph::app::{self, AppError};
use suitgraph::config::ServeConfig;

use crate::helpers::{TestApp, db_path, json, problem, spawn_with};

const TOKENS: &str = "read:r,robot:b,admin:a";

async fn spawn_secured() -> TestApp {
    spawn_with(|c| c.tokens = Some(TOKENS.into())).await
}

fn as_role(app: &mut TestApp, token: Option<&str>) {
    app.token = token.map(str::to_string);
}

async fn unauthorized(app: &TestApp, needle: &str) {
    let r = app.get("/v1/classes/Apple").await;
    assert_eq!(r.headers()["www-authenticate"], "Bearer");
    problem(r, StatusCode::UNAUTHORIZED, needle).await;
}

#[tokio::test]
async fn missing_or_wrong_tokens_are_401() {
    let mut app = spawn_secured().await;
    unauthorized(&app, "Authorization: Bearer").await;
    as_role(&mut app, Some("nope"));
    unauthorized(&app, "unknown token").await;
    // A token must be sent as a bearer token, not in another scheme.
    let r = app
        .client
        .get(app.url("/v1/classes/Apple"))
        .basic_auth("admin", Some("a"))
        .send()
        .await
        .unwrap();
    problem(r, StatusCode::UNAUTHORIZED, "Bearer").await;
    // The probes answer without a token.
    as_role(&mut app, None);
    json(app.get("/healthz").await, StatusCode::OK).await;
    json(app.get("/readyz").await, StatusCode::OK).await;
    // Failed attempts change nothing.
    let r = app
        .post_json(
            "/v1/models",
            &json!({"action": "grasp", "object_class": "Apple", "name": "x"}),
        )
        .await;
    problem(r, StatusCode::UNAUTHORIZED, "Bearer").await;
    as_role(&mut app, Some("r"));
    let models = json(app.get("/v1/models").await, StatusCode::OK).await;
    assert_eq!(models["items"], json!([]));
}

#[tokio::test]
async fn each_role_may_do_what_it_should_and_no_more() {
    let mut app = spawn_secured().await;
    let model = json!({"action": "grasp", "object_class": "Apple", "name": "apple grasp"});
    let selection =
        json!({"action": "grasp", "object_class": "Banana", "robot_id": "r1", "seed": 1});
    let outcome = json!({"action": "grasp", "object_class": "Banana", "model_class": "Apple", "success": true});

    // An action is in use once it has hyperparameters or a model; views of
    // any other action are a 404.
    as_role(&mut app, Some("a"));
    json(
        app.put_json("/v1/actions/grasp", &json!({})).await,
        StatusCode::OK,
    )
    .await;

    // read: every GET, nothing else.
    as_role(&mut app, Some("r"));
    for path in [
        "/v1/classes/Apple",
        "/v1/models",
        "/v1/suitability?action=grasp",
        "/v1/robots",
        "/v1/outcomes",
        "/v1/selections",
        "/metrics",
    ] {
        let r = app.get(path).await;
        assert_eq!(r.status(), StatusCode::OK, "{path}");
    }
    assert_eq!(app.get("/v1/export").await.status(), StatusCode::OK);
    problem(
        app.post_json("/v1/selections", &selection).await,
        StatusCode::FORBIDDEN,
        "'robot' role",
    )
    .await;
    problem(
        app.post_json("/v1/outcomes", &outcome).await,
        StatusCode::FORBIDDEN,
        "'robot' role",
    )
    .await;
    problem(
        app.post_json("/v1/models", &model).await,
        StatusCode::FORBIDDEN,
        "'robot' role",
    )
    .await;

    // robot: selections, outcomes and a model for a class that has none;
    // not replacing, retiring or promoting models, nor actions or ontologies.
    as_role(&mut app, Some("b"));
    let replacing =
        json!({"action": "grasp", "object_class": "Apple", "name": "v2", "replace": true});
    problem(
        app.post_json("/v1/models", &replacing).await,
        StatusCode::FORBIDDEN,
        "'admin' role",
    )
    .await;
    let learned = json(
        app.post_json("/v1/models", &model).await,
        StatusCode::CREATED,
    )
    .await;
    problem(
        app.post_json("/v1/models", &model).await,
        StatusCode::CONFLICT,
        "already active",
    )
    .await;
    problem(
        app.delete(&format!("/v1/models/{}", learned["id"])).await,
        StatusCode::FORBIDDEN,
        "admin",
    )
    .await;
    problem(
        app.put_json(
            "/v1/actions/grasp",
            &json!({"alpha0": 3.0, "beta0": 3.0, "tau": 0.6, "samples": 100, "posterior": "paper"}),
        )
        .await,
        StatusCode::FORBIDDEN,
        "admin",
    )
    .await;
    problem(
        app.post_raw("/v1/ontologies", "text/turtle", b"".to_vec())
            .await,
        StatusCode::FORBIDDEN,
        "admin",
    )
    .await;
    problem(
        app.post_json("/v1/models/1/promote", &json!(null)).await,
        StatusCode::FORBIDDEN,
        "admin",
    )
    .await;

    // admin: everything.
    as_role(&mut app, Some("a"));
    let m = json(
        app.post_json("/v1/models", &replacing).await,
        StatusCode::CREATED,
    )
    .await;
    assert_eq!(m["retired_model_id"], learned["id"]);

    as_role(&mut app, Some("b"));
    let s = app.select(&selection).await;
    assert_eq!(s["model"]["id"], m["id"]);
    app.report(&json!({"selection_id": s["selection_id"], "success": true}))
        .await;
    app.report(&outcome).await;
    json(
        app.get("/v1/suitability?action=grasp").await,
        StatusCode::OK,
    )
    .await;

    as_role(&mut app, Some("a"));
    app.select(&selection).await;
    app.report(&outcome).await;
    problem(
        app.post_json(&format!("/v1/models/{}/promote", m["id"]), &json!(null))
            .await,
        StatusCode::CONFLICT,
        "siblings",
    )
    .await;
    json(
        app.delete(&format!("/v1/models/{}", m["id"])).await,
        StatusCode::OK,
    )
    .await;
}

#[tokio::test]
async fn a_token_file_works() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("tokens");
    std::fs::write(
        &file,
        "# fleet tokens\nread:from-file-r\n\nadmin:from-file-a\n",
    )
    .unwrap();
    let spec = format!("@{}", file.display());
    let mut app = spawn_with(|c| c.tokens = Some(spec)).await;
    unauthorized(&app, "Bearer").await;
    as_role(&mut app, Some("from-file-r"));
    json(app.get("/v1/classes/Apple").await, StatusCode::OK).await;
    problem(
        app.post_json(
            "/v1/models",
            &json!({"action": "grasp", "object_class": "Apple", "name": "x"}),
        )
        .await,
        StatusCode::FORBIDDEN,
        "'robot' role",
    )
    .await;
    as_role(&mut app, Some("from-file-a"));
    json(
        app.post_json(
            "/v1/models",
            &json!({"action": "grasp", "object_class": "Apple", "name": "x"}),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;

    let missing = format!("@{}", dir.path().join("absent").display());
    let mut config = ServeConfig::for_database(db_path(&dir));
    config.tokens = Some(missing);
    assert!(matches!(
        app::build(config).await,
        Err(AppError::TokenFile { .. })
    ));
}

#[tokio::test]
async fn public_listening_needs_tokens() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = ServeConfig::for_database(db_path(&dir));
    config.listen = "0.0.0.0:0".parse().unwrap();
    let err = app::build(config.clone())
        .await
        .expect_err("refuses to bind");
    assert!(matches!(err, AppError::PublicWithoutTokens(_)), "{err}");
    assert!(
        err.to_string()
            .contains("refusing to listen on 0.0.0.0:0 without access tokens"),
        "{err}"
    );

    config.tokens = Some(TOKENS.into());
    let bound = app::build(config.clone()).await.expect("binds with tokens");
    assert!(bound.local_addr().ip().is_unspecified());
    assert_ne!(bound.port(), 0);
    drop(bound);

    config.tokens = Some("boss:x".into());
    assert!(matches!(app::build(config).await, Err(AppError::Tokens(_))));
}

#[tokio::test]
async fn the_bearer_scheme_is_case_insensitive() {
    let app = spawn_secured().await;
    for scheme in ["bearer", "BEARER", "Bearer"] {
        let r = app
            .client
            .get(app.url("/v1/models"))
            .header("authorization", format!("{scheme} r"))
            .send()
            .await
            .unwrap();
        json(r, StatusCode::OK).await;
    }
    // The secret itself is not case-insensitive.
    let r = app
        .client
        .get(app.url("/v1/models"))
        .header("authorization", "bearer R")
        .send()
        .await
        .unwrap();
    problem(r, StatusCode::UNAUTHORIZED, "unknown token").await;
}
