//! Spawning the app and calling it.

use std::path::PathBuf;
use std::sync::Arc;

use reqwest::{Client, Response, StatusCode};
use serde_json::{Value, json};
use suitgraph::app;
use suitgraph::config::ServeConfig;
use tempfile::TempDir;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

use crate::pg::TestDb;

/// Whether this run is on PostgreSQL (`SUITGRAPH_TEST_ENGINE=postgres`).
pub fn on_postgres() -> bool {
    std::env::var("SUITGRAPH_TEST_ENGINE").as_deref() == Ok("postgres")
}

/// Returns true, with a message, when a test that only makes sense on
/// SQLite runs on PostgreSQL (the caller returns).
pub fn sqlite_only(reason: &str) -> bool {
    if on_postgres() {
        eprintln!("skipped on PostgreSQL: {reason}");
    }
    on_postgres()
}

/// A running server on a temporary database: an SQLite file, or with
/// `SUITGRAPH_TEST_ENGINE=postgres` a fresh database on the server
/// `SUITGRAPH_TEST_POSTGRES` names (dropped with the app).
pub struct TestApp {
    pub base: String,
    pub client: Client,
    /// Bearer token sent with every request, if set.
    pub token: Option<String>,
    pub dir: TempDir,
    pub config: ServeConfig,
    /// The PostgreSQL database, kept across [`TestApp::restart`].
    pg: Option<Arc<TestDb>>,
    stop: Option<oneshot::Sender<()>>,
    task: Option<JoinHandle<std::io::Result<()>>>,
}

pub fn db_path(dir: &TempDir) -> String {
    dir.path().join("suitgraph.db").display().to_string()
}

/// Spawns the app with default settings.
pub async fn spawn() -> TestApp {
    spawn_with(|_| {}).await
}

/// Spawns the app after `configure` adjusts the settings.
pub async fn spawn_with(configure: impl FnOnce(&mut ServeConfig)) -> TestApp {
    let dir = tempfile::tempdir().expect("temp dir");
    let pg = if on_postgres() {
        let db = TestDb::create()
            .await
            .expect("SUITGRAPH_TEST_ENGINE=postgres needs SUITGRAPH_TEST_POSTGRES");
        Some(Arc::new(db))
    } else {
        None
    };
    let database = match &pg {
        Some(db) => db.url.clone(),
        None => db_path(&dir),
    };
    let mut config = ServeConfig::for_database(database);
    configure(&mut config);
    start(dir, config, pg).await
}

async fn start(dir: TempDir, config: ServeConfig, pg: Option<Arc<TestDb>>) -> TestApp {
    let app = app::build(config.clone()).await.expect("app builds");
    let base = format!("http://{}", app.local_addr());
    let (tx, rx) = oneshot::channel::<()>();
    let task = tokio::spawn(app.run(async {
        let _ = rx.await;
    }));
    TestApp {
        base,
        client: Client::new(),
        token: None,
        dir,
        config,
        pg,
        stop: Some(tx),
        task: Some(task),
    }
}

impl TestApp {
    /// Stops the server gracefully and starts it again on the same database.
    pub async fn restart(mut self) -> TestApp {
        self.stop_gracefully().await;
        let dir = tempfile::tempdir().expect("temp dir");
        // Keep the original folder alive: move it into the new app.
        let original = std::mem::replace(&mut self.dir, dir);
        let config = self.config.clone();
        start(original, config, self.pg.clone()).await
    }

    /// A second server on this app's database: on PostgreSQL another
    /// replica of the fleet (SQLite allows one process per file, so callers
    /// use the app itself there).
    pub async fn replica(&self) -> TestApp {
        assert!(on_postgres(), "replicas share a PostgreSQL database");
        let dir = tempfile::tempdir().expect("temp dir");
        start(dir, self.config.clone(), self.pg.clone()).await
    }

    pub async fn stop_gracefully(&mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        if let Some(task) = self.task.take() {
            task.await.expect("server task").expect("server ran");
        }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.base, path)
    }

    fn auth(&self, rb: reqwest::RequestBuilder) -> reqwest::RequestBuilder {
        match &self.token {
            Some(t) => rb.bearer_auth(t),
            None => rb,
        }
    }

    pub async fn get(&self, path: &str) -> Response {
        self.auth(self.client.get(self.url(path)))
            .send()
            .await
            .expect("request sent")
    }

    pub async fn post_json(&self, path: &str, body: &Value) -> Response {
        self.auth(self.client.post(self.url(path)).json(body))
            .send()
            .await
            .expect("request sent")
    }

    pub async fn put_json(&self, path: &str, body: &Value) -> Response {
        self.auth(self.client.put(self.url(path)).json(body))
            .send()
            .await
            .expect("request sent")
    }

    pub async fn delete(&self, path: &str) -> Response {
        self.auth(self.client.delete(self.url(path)))
            .send()
            .await
            .expect("request sent")
    }

    /// POSTs JSON with an `Idempotency-Key`.
    pub async fn post_keyed(&self, path: &str, key: &str, body: &Value) -> Response {
        self.auth(
            self.client
                .post(self.url(path))
                .header("Idempotency-Key", key)
                .json(body),
        )
        .send()
        .await
        .expect("request sent")
    }

    /// POSTs a raw body with a content type.
    pub async fn post_raw(&self, path: &str, content_type: &str, body: Vec<u8>) -> Response {
        self.auth(
            self.client
                .post(self.url(path))
                .header("content-type", content_type)
                .body(body),
        )
        .send()
        .await
        .expect("request sent")
    }
}

impl Drop for TestApp {
    fn drop(&mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
    }
}

/// Asserts the status and returns the JSON body.
pub async fn json(response: Response, status: StatusCode) -> Value {
    let got = response.status();
    let headers = response.headers().clone();
    let text = response.text().await.expect("body");
    assert_eq!(got, status, "unexpected status; body: {text}");
    if !status.is_success() {
        let ct = headers
            .get("content-type")
            .and_then(|v| v.to_str().ok())
            .unwrap_or("");
        assert_eq!(ct, "application/problem+json", "errors are problem+json");
    }
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("not JSON ({e}): {text}"))
}

/// Asserts a problem response with the status whose detail contains `needle`.
pub async fn problem(response: Response, status: StatusCode, needle: &str) -> Value {
    let body = json(response, status).await;
    let detail = body["detail"].as_str().unwrap_or_default();
    assert!(
        detail.contains(needle),
        "detail {detail:?} should contain {needle:?}"
    );
    assert_eq!(body["status"], status.as_u16());
    body
}

/// The third-party ontologies folder, if present (tests skip without it).
pub fn shared_ontology(name: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/ontologies")
        .join(name);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipping: ../shared/ontologies/{name} not found");
        None
    }
}

/// Percent-encodes a class IRI for a path segment.
pub fn enc(iri: &str) -> String {
    let mut out = String::new();
    for b in iri.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}

pub const HH: &str = "https://suitgraph.dev/ontologies/household#";

/// The domain helpers every test module uses, once, on the app.
impl TestApp {
    /// Registers a minimal model for `class`; returns its id.
    pub async fn add_model(&self, action: &str, class: &str) -> i64 {
        let body =
            json!({"action": action, "object_class": class, "name": format!("{class} model")});
        let m = json(
            self.post_json("/v1/models", &body).await,
            StatusCode::CREATED,
        )
        .await;
        m["id"].as_i64().unwrap()
    }

    /// Registers a model for `class` with parameters, uri and training
    /// figures; returns its id.
    pub async fn register(&self, action: &str, class: &str) -> i64 {
        let body = json!({
            "action": action,
            "object_class": class,
            "name": format!("{class}-{action}"),
            "parameters": {"k": 1},
            "uri": format!("https://models.example/{class}/{action}"),
            "training": {"executions": 25, "successes": 9},
        });
        let m = json(
            self.post_json("/v1/models", &body).await,
            StatusCode::CREATED,
        )
        .await;
        m["id"].as_i64().expect("model id")
    }

    /// Reports `successes` successes and `failures` failures of the model of
    /// `model` used on `object`, directly (without selections).
    pub async fn report_many(
        &self,
        action: &str,
        object: &str,
        model: &str,
        successes: u32,
        failures: u32,
    ) {
        let outcomes = (0..successes)
            .map(|_| true)
            .chain((0..failures).map(|_| false));
        for (i, success) in outcomes.enumerate() {
            self.report(&json!({
                "action": action,
                "object_class": object,
                "model_class": model,
                "success": success,
                "robot_id": format!("robot-{}", i % 2),
                "details": {"trial": i},
            }))
            .await;
        }
    }

    /// POSTs a selection, expects 201 and returns its body.
    pub async fn select(&self, body: &Value) -> Value {
        json(
            self.post_json("/v1/selections", body).await,
            StatusCode::CREATED,
        )
        .await
    }

    /// POSTs an outcome, expects 201 and returns its body.
    pub async fn report(&self, body: &Value) -> Value {
        json(
            self.post_json("/v1/outcomes", body).await,
            StatusCode::CREATED,
        )
        .await
    }
}
