use reqwest::StatusCode;

use crate::helpers::{json, problem, spawn, spawn_with};

#[tokio::test]
async fn health_ready_and_metrics() {
    let app = spawn().await;
    let h = json(app.get("/healthz").await, StatusCode::OK).await;
    assert_eq!(h["status"], "ok");
    let r = json(app.get("/readyz").await, StatusCode::OK).await;
    assert_eq!(r["status"], "ready");
    assert!(r["classes"].as_u64().unwrap() > 100);
    let m = app.get("/metrics").await;
    assert_eq!(m.status(), StatusCode::OK);
    let text = m.text().await.unwrap();
    assert!(text.contains("route=\"/readyz\",status=\"200\""), "{text}");
}

#[tokio::test]
async fn unknown_routes_and_methods_are_problems() {
    let app = spawn().await;
    problem(
        app.get("/v1/nothing").await,
        StatusCode::NOT_FOUND,
        "no such route",
    )
    .await;
    problem(
        app.delete("/healthz").await,
        StatusCode::METHOD_NOT_ALLOWED,
        "method",
    )
    .await;
}

#[tokio::test]
async fn openapi_is_served_and_matches_the_committed_file() {
    // The full contract is the one of a server with tokens; one without
    // serves it less the security and the 401/403 answers.
    let mut app = spawn_with(|c| c.tokens = Some("read:r1".into())).await;
    app.token = Some("r1".into());
    let served = json(app.get("/openapi.json").await, StatusCode::OK).await;
    let generated = serde_json::to_value(suitgraph::api::openapi()).unwrap();
    assert_eq!(served, generated);
    let open = spawn().await;
    let unsecured = json(open.get("/openapi.json").await, StatusCode::OK).await;
    assert!(
        unsecured.get("security").is_none(),
        "{}",
        unsecured["security"]
    );
    let text = unsecured.to_string();
    assert!(!text.contains("\"401\"") && !text.contains("bearer"));
    assert!(text.contains("\"503\""));
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/openapi/openapi.json");
    let committed: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(path).expect("openapi/openapi.json is committed"),
    )
    .unwrap();
    if committed != generated {
        if std::env::var_os("UPDATE_OPENAPI").is_some() {
            let text = serde_json::to_string_pretty(&generated).unwrap() + "\n";
            std::fs::write(path, text).unwrap();
        } else {
            panic!(
                "openapi/openapi.json differs from the router's spec; regenerate it with \
                 `UPDATE_OPENAPI=1 cargo test --test api openapi`"
            );
        }
    }
}

/// Finding 13: `/readyz` on a PostgreSQL replica reports the ontology the
/// database has active, not the one the replica last had a `/v1` request
/// for: an upload on another replica shows at once.
#[tokio::test]
async fn postgres_readyz_reports_another_replicas_upload() {
    if !crate::helpers::on_postgres() {
        eprintln!("skipped on SQLite: it needs two replicas on one database");
        return;
    }
    let a = spawn().await;
    let b = a.replica().await;
    let before = json(a.get("/readyz").await, StatusCode::OK).await;
    let uploaded = json(
        b.post_raw(
            "/v1/ontologies",
            "text/turtle",
            crate::heuristics::SMALL.as_bytes().to_vec(),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    assert_ne!(uploaded["id"], before["ontology_id"]);
    let after = json(a.get("/readyz").await, StatusCode::OK).await;
    assert_eq!(after["ontology_id"], uploaded["id"], "{after}");
    assert_eq!(after["classes"], uploaded["classes"], "{after}");
}
