//! Every JSON request body, through the real router: the extractor
//! (deserialisation), the handler's validation and, for what passes, the
//! database. The first byte picks the operation, the rest is the body.
//!
//! Bad input must be a 4xx problem document: never a panic (a crash here),
//! never a 500, never a hang (libFuzzer's -timeout).
#![no_main]

use std::sync::OnceLock;

use axum::body::Body;
use axum::http::{Method, Request, StatusCode, header};
use libfuzzer_sys::fuzz_target;
use suitgraph::app;
use suitgraph::config::ServeConfig;
use tower::ServiceExt;

struct Harness {
    runtime: tokio::runtime::Runtime,
    router: axum::Router,
    // Keeps the database directory for the whole run.
    _dir: tempfile::TempDir,
}

fn harness() -> &'static Harness {
    static HARNESS: OnceLock<Harness> = OnceLock::new();
    HARNESS.get_or_init(|| {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("runtime");
        let dir = tempfile::tempdir().expect("temp dir");
        let db = dir.path().join("fuzz.db").display().to_string();
        let router = runtime.block_on(async {
            let app = app::build(ServeConfig::for_database(db))
                .await
                .expect("app builds");
            app.router()
        });
        Harness {
            runtime,
            router,
            _dir: dir,
        }
    })
}

/// The operations that read a JSON body.
const OPERATIONS: &[(Method, &str)] = &[
    (Method::PUT, "/v1/actions/grasp"),
    (Method::POST, "/v1/models"),
    (Method::POST, "/v1/selections"),
    (Method::POST, "/v1/outcomes"),
];

fuzz_target!(|data: &[u8]| {
    let Some((&selector, body)) = data.split_first() else {
        return;
    };
    let (method, path) = &OPERATIONS[usize::from(selector) % OPERATIONS.len()];
    let h = harness();
    let request = Request::builder()
        .method(method.clone())
        .uri(*path)
        .header(header::CONTENT_TYPE, "application/json")
        .body(Body::from(body.to_vec()))
        .expect("request");
    let response = h
        .runtime
        .block_on(h.router.clone().oneshot(request))
        .expect("the router is infallible");
    let status = response.status();
    assert_ne!(
        status,
        StatusCode::INTERNAL_SERVER_ERROR,
        "{method} {path} answered 500 for {:?}",
        String::from_utf8_lossy(body)
    );
    if status.is_client_error() {
        assert_eq!(
            response.headers()[header::CONTENT_TYPE],
            "application/problem+json",
            "{method} {path} {status}"
        );
    }
});
