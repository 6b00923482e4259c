//! The dashboard in a real browser: headless Chromium driven over WebDriver
//! (chromedriver), against an in-process server holding the paper's models
//! and some outcomes. The WebDriver client is the few HTTP calls below, so no
//! extra dependency is needed. Skips with a message when Chromium or
//! chromedriver is missing, except under CI=true, where that is a failure.
//! Screenshots go to target/dashboard-screenshots/.

// clippy's allow-expect-in-tests covers #[test] functions only, not the
// helpers they call.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use base64::Engine;
use reqwest::Client;
use serde_json::{Value, json};
use suitgraph::app;
use suitgraph::config::ServeConfig;
use tempfile::TempDir;
use tokio::process::{Child, Command};
use tokio::sync::oneshot;

const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
const WAIT: Duration = Duration::from_secs(15);

fn browser_available() -> bool {
    let present = Path::new(CHROMIUM).exists() && Path::new(CHROMEDRIVER).exists();
    if !present {
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "CI=true but {CHROMIUM} or {CHROMEDRIVER} is missing"
        );
        eprintln!("skipping the dashboard browser tests: {CHROMIUM} or {CHROMEDRIVER} is missing");
    }
    present
}

fn screenshot_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/dashboard-screenshots");
    std::fs::create_dir_all(&dir).expect("screenshot dir");
    dir
}

struct Server {
    base: String,
    _dir: TempDir,
    stop: Option<oneshot::Sender<()>>,
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
    }
}

async fn serve(tokens: Option<&str>) -> Server {
    serve_with(tokens, None).await
}

async fn serve_with(tokens: Option<&str>, ontology: Option<PathBuf>) -> Server {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut config = ServeConfig::for_database(dir.path().join("db.sqlite").display().to_string());
    config.tokens = tokens.map(str::to_string);
    config.ontology = ontology;
    let app = app::build(config).await.expect("app builds");
    let base = format!("http://{}", app.local_addr());
    let (tx, rx) = oneshot::channel::<()>();
    tokio::spawn(app.run(async {
        let _ = rx.await;
    }));
    Server {
        base,
        _dir: dir,
        stop: Some(tx),
    }
}

/// A chromedriver process and one browser session in it.
struct Browser {
    http: Client,
    session: String,
    driver: Child,
    _profile: TempDir,
}

impl Browser {
    async fn start() -> Browser {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("free port")
            .port();
        let driver = Command::new(CHROMEDRIVER)
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .kill_on_drop(true)
            .spawn()
            .expect("chromedriver starts");
        let http = Client::new();
        let endpoint = format!("http://127.0.0.1:{port}");
        let deadline = Instant::now() + WAIT;
        loop {
            let ready = http.get(format!("{endpoint}/status")).send().await;
            if ready.is_ok_and(|r| r.status().is_success()) {
                break;
            }
            assert!(Instant::now() < deadline, "chromedriver did not start");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        let profile = tempfile::tempdir().expect("profile dir");
        let caps = json!({"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:loggingPrefs": {"browser": "ALL"},
            "goog:chromeOptions": {
                "binary": CHROMIUM,
                "args": ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                    "--disable-background-networking", "--disable-component-update",
                    "--disable-sync", "--disable-dev-shm-usage",
                    format!("--user-data-dir={}", profile.path().display())]
            }
        }}});
        let r: Value = http
            .post(format!("{endpoint}/session"))
            .json(&caps)
            .send()
            .await
            .expect("new session")
            .json()
            .await
            .expect("session json");
        let id = r["value"]["sessionId"]
            .as_str()
            .unwrap_or_else(|| panic!("no session: {r}"));
        let b = Browser {
            http,
            session: format!("{endpoint}/session/{id}"),
            driver,
            _profile: profile,
        };
        b.size(1280, 800).await;
        b
    }

    async fn cmd(&self, method: reqwest::Method, path: &str, body: Value) -> Value {
        let mut rb = self.http.request(method, format!("{}{path}", self.session));
        if !body.is_null() {
            rb = rb.json(&body);
        }
        let r: Value = rb
            .send()
            .await
            .expect("webdriver call")
            .json()
            .await
            .expect("webdriver json");
        if r["value"].get("error").is_some() {
            panic!("webdriver {path}: {r}");
        }
        r["value"].clone()
    }

    async fn size(&self, width: u32, height: u32) {
        self.cmd(
            reqwest::Method::POST,
            "/window/rect",
            json!({"width": width, "height": height}),
        )
        .await;
    }

    async fn goto(&self, url: &str) {
        self.cmd(reqwest::Method::POST, "/url", json!({ "url": url }))
            .await;
    }

    async fn js(&self, script: &str) -> Value {
        self.cmd(
            reqwest::Method::POST,
            "/execute/sync",
            json!({"script": script, "args": []}),
        )
        .await
    }

    /// The text of the first element matching `selector` ("" when none).
    async fn text(&self, selector: &str) -> String {
        let script = format!(
            "const e = document.querySelector({}); return e ? e.innerText : '';",
            json!(selector)
        );
        self.js(&script)
            .await
            .as_str()
            .unwrap_or_default()
            .to_string()
    }

    /// Waits until the text of `selector` contains every needle.
    async fn wait_text(&self, selector: &str, needles: &[&str]) -> String {
        let deadline = Instant::now() + WAIT;
        loop {
            let t = self.text(selector).await;
            if needles.iter().all(|n| t.contains(n)) {
                return t;
            }
            assert!(
                Instant::now() < deadline,
                "'{selector}' never showed {needles:?}; it shows: {t}"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    async fn screenshot(&self, name: &str) {
        let png = self
            .cmd(reqwest::Method::GET, "/screenshot", Value::Null)
            .await;
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(png.as_str().unwrap_or_default())
            .expect("base64 png");
        std::fs::write(screenshot_dir().join(format!("{name}.png")), bytes).expect("write png");
    }

    /// Console messages at level SEVERE (errors) since the last call.
    async fn console_errors(&self) -> Vec<String> {
        let logs = self
            .cmd(reqwest::Method::POST, "/se/log", json!({"type": "browser"}))
            .await;
        logs.as_array()
            .into_iter()
            .flatten()
            .filter(|e| e["level"] == "SEVERE")
            .map(|e| e["message"].as_str().unwrap_or_default().to_string())
            .collect()
    }

    async fn quit(mut self) {
        let _ = self.http.delete(&self.session).send().await;
        let _ = self.driver.kill().await;
    }
}

async fn post(http: &Client, base: &str, path: &str, body: Value) -> Value {
    let r = http
        .post(format!("{base}{path}"))
        .json(&body)
        .send()
        .await
        .expect("request");
    assert!(r.status().is_success(), "{path}: {}", r.status());
    r.json().await.expect("json")
}

/// The paper's grasp models (Table I) and some experience with them.
async fn seed(base: &str) -> Vec<i64> {
    let http = Client::new();
    let mut ids = Vec::new();
    for class in ["Apple", "SugarBox", "ChipsCan", "TennisBall", "Mug"] {
        let m = post(
            &http,
            base,
            "/v1/models",
            json!({"action": "grasp", "object_class": class, "name": format!("grasp-{class}")}),
        )
        .await;
        ids.push(m["id"].as_i64().expect("model id"));
    }
    for (i, (object, success)) in [
        ("Orange", true),
        ("Orange", true),
        ("Orange", false),
        ("Orange", true),
        ("CrackerBox", true),
        ("Banana", false),
    ]
    .into_iter()
    .enumerate()
    {
        let s = post(
            &http,
            base,
            "/v1/selections",
            json!({"action": "grasp", "object_class": object, "robot_id": "hsr-1", "seed": i}),
        )
        .await;
        post(
            &http,
            base,
            "/v1/outcomes",
            json!({"selection_id": s["selection_id"], "success": success, "robot_id": "hsr-1"}),
        )
        .await;
    }
    ids
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_view_renders_and_updates_live() {
    if !browser_available() {
        return;
    }
    let server = serve(None).await;
    let models = seed(&server.base).await;
    let b = Browser::start().await;
    let base = &server.base;

    // The page itself and its assets need nothing but the binary.
    b.goto(&format!("{base}/#/ontology")).await;
    b.wait_text("#tree", &["Thing"]).await;
    // Open the path to the fruit with the keyboard: Right opens, Down moves.
    b.js("document.querySelector('#tree [role=treeitem]').focus();")
        .await;
    b.js("const s = document.querySelector('#search'); s.value = 'Orange'; s.dispatchEvent(new Event('input'));").await;
    b.js("document.querySelector('[data-reveal]').click();")
        .await;
    let tree = b
        .wait_text("#tree", &["Orange", "Apple", "own model"])
        .await;
    assert!(
        tree.contains("generalised") || tree.contains("undecided"),
        "{tree}"
    );
    b.screenshot("ontology").await;

    // Keyboard: ArrowDown moves focus, ArrowRight opens a closed row.
    b.js(
        "const t = document.querySelector('#tree [role=treeitem]'); t.focus(); \
          t.dispatchEvent(new KeyboardEvent('keydown', {key: 'ArrowDown', bubbles: true}));",
    )
    .await;
    let focused = b
        .js("return document.activeElement.getAttribute('role');")
        .await;
    assert_eq!(focused, "treeitem");

    b.goto(&format!("{base}/#/object/Orange")).await;
    let cands = b.wait_text("#candidates", &["Apple", "sibling"]).await;
    // Apple on Orange: 3 successes, 1 failure in the seeded outcomes at most;
    // its mean and interval are shown with three decimals.
    assert!(cands.contains('[') && cands.contains("0."), "{cands}");
    let why = b.text("#why").await;
    assert!(why.contains("Orange") || why.contains("Apple"), "{why}");
    assert!(b.text("#object-view").await.contains("grasp"));
    b.wait_text("#every-action", &["grasp", "generalised: Apple"])
        .await;
    let curves = b
        .js("return document.querySelectorAll('svg[aria-label^=Beta] path').length;")
        .await;
    let rows = b
        .js("return document.querySelectorAll('#candidates tbody tr').length;")
        .await;
    assert_eq!(curves, rows, "one density per candidate");
    b.screenshot("object").await;

    // The object's lists show its latest 100, newest first, not its first.
    let http = Client::new();
    let mut newest = 0;
    for i in 0..120 {
        let o = post(
            &http,
            base,
            "/v1/outcomes",
            json!({"action": "grasp", "object_class": "Orange", "model_class": "Apple",
                   "success": i % 4 != 0, "robot_id": "bulk-bot"}),
        )
        .await;
        newest = o["outcome_id"].as_i64().expect("outcome id");
    }
    b.goto(&format!("{base}/#/object/Apple")).await;
    b.wait_text("#object-view", &["Apple"]).await;
    b.goto(&format!("{base}/#/object/Orange")).await;
    let outcomes = b
        .wait_text("#object-outcomes", &[&newest.to_string(), "bulk-bot"])
        .await;
    let first_row = b
        .text("#object-outcomes tbody tr:first-child td:first-child")
        .await;
    assert_eq!(first_row, newest.to_string(), "newest first: {outcomes}");
    let rows = b
        .js("return document.querySelectorAll('#object-outcomes tbody tr').length;")
        .await;
    assert_eq!(rows, 100);
    assert!(b.text("#view").await.contains("Outcomes (latest 100)"));

    b.goto(&format!("{base}/#/model/{}", models[0])).await;
    b.wait_text("#siblings", &["Orange"]).await;
    assert!(b.text("#model-view").await.contains("Promote"));
    b.screenshot("model").await;

    b.goto(&format!("{base}/#/overview")).await;
    b.wait_text("#actions-view", &["grasp"]).await;
    b.wait_text("#robots", &["hsr-1"]).await;
    // Per action: models, selections (the six seeded ones) and outcomes
    // (six seeded, 120 bulk).
    let row = b
        .js("return [...document.querySelectorAll('#actions-view tbody tr:first-child td')].map(t => t.innerText);")
        .await;
    assert_eq!(row[0], "grasp", "{row}");
    assert_eq!(row[1], "5", "models: {row}");
    assert_eq!(row[2], "6", "selections: {row}");
    assert_eq!(row[3], "126", "outcomes: {row}");
    // Polls that found nothing new were answered 304 (ETags).
    let deadline = Instant::now() + WAIT;
    while b.js("return S.notModified;").await.as_i64().unwrap_or(0) < 2 {
        assert!(Instant::now() < deadline, "no poll was answered 304");
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    // An outcome reported through the API appears without a reload.
    let s = post(
        &http,
        base,
        "/v1/selections",
        json!({"action": "grasp", "object_class": "Orange", "robot_id": "live-bot", "seed": 99}),
    )
    .await;
    let o = post(
        &http,
        base,
        "/v1/outcomes",
        json!({"selection_id": s["selection_id"], "success": true, "robot_id": "live-bot"}),
    )
    .await;
    let needle = format!("outcome {}", o["outcome_id"]);
    b.wait_text("#feed", &[&needle, "live-bot"]).await;
    b.wait_text("#robots", &["live-bot"]).await;
    b.screenshot("overview").await;

    // Tablet width: the same view, one column.
    b.size(820, 1180).await;
    b.screenshot("overview-tablet").await;

    let errors = b.console_errors().await;
    assert!(errors.is_empty(), "console errors: {errors:?}");
    b.quit().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_server_with_tokens_asks_for_one() {
    if !browser_available() {
        return;
    }
    let server = serve(Some("read:r-secret,admin:a-secret")).await;
    // The page is served without a token; the API still needs one.
    let http = Client::new();
    let page = http.get(&server.base).send().await.expect("page");
    assert_eq!(page.status(), 200);
    let api = http
        .get(format!("{}/v1/models", server.base))
        .send()
        .await
        .expect("api");
    assert_eq!(api.status(), 401);

    let b = Browser::start().await;
    b.goto(&format!("{}/", server.base)).await;
    b.wait_text("#login", &["needs a token"]).await;
    b.screenshot("login").await;
    b.js("document.querySelector('#token').value = 'wrong'; document.querySelector('#login button').click();").await;
    b.wait_text("#login-error", &["not accepted"]).await;
    b.js("document.querySelector('#token').value = 'r-secret'; document.querySelector('#login button').click();").await;
    b.wait_text("#role", &["read"]).await;
    b.wait_text("#actions-view", &["Actions in use"]).await;
    // The token stays in the tab, never in the URL.
    let url = b.js("return location.href;").await;
    assert!(!url.to_string().contains("secret"), "{url}");
    let stored = b
        .js("return sessionStorage.getItem('suitgraph.token');")
        .await;
    assert_eq!(stored, "r-secret");
    // A read token sees no promote button.
    let m: Value = http
        .post(format!("{}/v1/models", server.base))
        .bearer_auth("a-secret")
        .json(&json!({"action": "grasp", "object_class": "Apple", "name": "grasp-apple"}))
        .send()
        .await
        .expect("model")
        .json()
        .await
        .expect("model json");
    b.goto(&format!("{}/#/model/{}", server.base, m["id"]))
        .await;
    let view = b.wait_text("#model-view", &["grasp-apple"]).await;
    assert!(view.contains("Promotion needs an admin token"), "{view}");
    assert_eq!(
        b.js("return document.querySelector('#promote');").await,
        Value::Null
    );
    // The failed sign-in answered 401, which the browser logs as a failed
    // resource load; anything else would be a page error.
    let errors: Vec<String> = b
        .console_errors()
        .await
        .into_iter()
        .filter(|e| !e.contains("401"))
        .collect();
    assert!(errors.is_empty(), "console errors: {errors:?}");
    b.quit().await;
}

/// KnowRob (951 classes) from ../shared, or None with a message.
fn knowrob() -> Option<PathBuf> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/ontologies/knowrob.owl");
    if path.exists() {
        Some(path)
    } else {
        eprintln!(
            "skipping the KnowRob render measurement: {} is missing",
            path.display()
        );
        None
    }
}

/// The page's own `suitgraph:first-render` mark after loading `url` in a
/// fresh document: milliseconds from navigation start, and the view.
async fn first_render(b: &Browser, url: &str) -> (f64, String) {
    b.goto("about:blank").await;
    b.goto(url).await;
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let mark = b
            .js(
                "const m = performance.getEntriesByName('suitgraph:first-render')[0]; \
                 return m ? [m.startTime, m.detail] : null;",
            )
            .await;
        if let Some(m) = mark.as_array() {
            return (
                m[0].as_f64().expect("startTime"),
                m[1].as_str().unwrap_or_default().to_string(),
            );
        }
        assert!(
            Instant::now() < deadline,
            "{url} never marked its first render"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// The target: the first meaningful render under 1 s on KnowRob with
/// 10,000 outcomes stored. Measured here and printed, not asserted: on a
/// shared 2-core machine (and in a debug build) a wall-clock bound would be
/// flaky; the figure goes into the README with its date and build. Run it
/// in release with
/// `cargo test --release --test dashboard knowrob -- --nocapture`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn first_render_on_knowrob_with_10000_outcomes_is_measured() {
    if !browser_available() {
        return;
    }
    let Some(ontology) = knowrob() else {
        return;
    };
    let setup = Instant::now();
    let server = serve_with(None, Some(ontology)).await;
    let base = server.base.clone();
    let http = Client::new();
    // Models on a few everyday classes; experience spread over a few hundred
    // classes across the whole hierarchy, most of it reported without a
    // selection (a pair outcome), some through selections.
    let tree: Value = http
        .get(format!("{base}/v1/taxonomy"))
        .send()
        .await
        .expect("taxonomy")
        .json()
        .await
        .expect("taxonomy json");
    let names: Vec<String> = tree["nodes"]
        .as_array()
        .expect("nodes")
        .iter()
        .filter_map(|n| n["name"].as_str().map(str::to_string))
        .collect();
    assert!(names.len() > 900, "KnowRob has {} classes", names.len());
    let model_classes = [
        "Apple",
        "Banana",
        "Bottle",
        "Bowl-Eating",
        "Cup",
        "Knife",
        "DinnerPlate",
        "Spoon",
    ];
    for class in model_classes {
        post(
            &http,
            &base,
            "/v1/models",
            json!({"action": "grasp", "object_class": class, "name": format!("grasp-{class}")}),
        )
        .await;
    }
    let objects: Vec<String> = names.iter().step_by(4).cloned().collect();
    const OUTCOMES: usize = 10_000;
    const THROUGH_SELECTIONS: usize = 500;
    let next = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let mut workers = Vec::new();
    for w in 0..8 {
        let (http, base, next, objects) = (
            http.clone(),
            base.clone(),
            std::sync::Arc::clone(&next),
            objects.clone(),
        );
        workers.push(tokio::spawn(async move {
            loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if i >= OUTCOMES {
                    break;
                }
                let object = &objects[i % objects.len()];
                let robot = format!("knowrob-bot-{w}");
                let success = i % 3 != 0;
                if i < THROUGH_SELECTIONS {
                    let s = post(
                        &http,
                        &base,
                        "/v1/selections",
                        json!({"action": "grasp", "object_class": object, "robot_id": robot, "seed": i}),
                    )
                    .await;
                    if !s["model"].is_null() {
                        post(
                            &http,
                            &base,
                            "/v1/outcomes",
                            json!({"selection_id": s["selection_id"], "success": success}),
                        )
                        .await;
                        continue;
                    }
                }
                post(
                    &http,
                    &base,
                    "/v1/outcomes",
                    json!({"action": "grasp", "object_class": object,
                           "model_class": model_classes[i % model_classes.len()],
                           "success": success, "robot_id": robot}),
                )
                .await;
            }
        }));
    }
    for w in workers {
        w.await.expect("worker");
    }
    let hist: Value = http
        .get(format!("{base}/v1/outcomes/histogram?bucket=day"))
        .send()
        .await
        .expect("histogram")
        .json()
        .await
        .expect("histogram json");
    let stored: i64 = hist["buckets"]
        .as_array()
        .expect("buckets")
        .iter()
        .map(|b| b["successes"].as_i64().unwrap_or(0) + b["failures"].as_i64().unwrap_or(0))
        .sum();
    assert_eq!(stored, OUTCOMES as i64);
    eprintln!(
        "KnowRob setup: {} classes, {stored} outcomes stored in {:.1} s",
        names.len(),
        setup.elapsed().as_secs_f64()
    );

    let b = Browser::start().await;
    // Once to warm the server's and the browser's caches as a returning
    // user would have them, then measured.
    first_render(&b, &format!("{base}/#/ontology")).await;
    let build = if cfg!(debug_assertions) {
        "debug"
    } else {
        "release"
    };
    for (view, check) in [("ontology", "#tree"), ("overview", "#actions-view")] {
        let mut times = Vec::new();
        for _ in 0..3 {
            let (ms, marked) = first_render(&b, &format!("{base}/#/{view}")).await;
            assert_eq!(marked, view);
            times.push(ms);
        }
        times.sort_by(f64::total_cmp);
        // The mark follows a view that shows the data.
        let shown = b.text(check).await;
        match view {
            "ontology" => assert!(shown.contains("Thing"), "{shown}"),
            _ => assert!(
                shown.contains("grasp") && shown.contains("10000"),
                "{shown}"
            ),
        }
        eprintln!(
            "KnowRob first render of #/{view} ({build} build): median {:.0} ms (runs {:?} ms)",
            times[1],
            times.iter().map(|t| t.round()).collect::<Vec<_>>()
        );
    }
    if let Some(s) = screenshot_dir().to_str() {
        eprintln!("screenshots in {s}");
    }
    b.screenshot("knowrob-overview").await;
    b.quit().await;
}
