//! `suitgraph load`: concurrent clients each loop select (`POST
//! /v1/selections`) → report (`POST /v1/outcomes` with an `Idempotency-Key`),
//! and the result is printed beside the disk's one-thread durable commit rate
//! measured in the same run, so throughput reads as a ratio to what the disk
//! can do without batching.
//!
//! It writes to the service it loads: use it on 127.0.0.1 or on services you
//! run yourself. Every loop stops at the deadline, and every request has a
//! timeout, so a run is bounded in time.

use std::collections::{BTreeMap, HashSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use axum::body::Bytes;
use http_body_util::{BodyExt, Full};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use reqwest::header::{AUTHORIZATION, CONTENT_TYPE, HOST, HeaderValue};
use reqwest::{Client, Url};
use serde::{Deserialize, Serialize};
use thiserror::Error;
use tokio::sync::oneshot;
use tokio::task::JoinSet;

use super::histogram::Histogram;
use crate::app;
use crate::config::{LoadArgs, ServeConfig};
use crate::ontology::{self, Format};
use crate::store::{self, StoreError};

/// The paper's test objects (Table II), drawn uniformly by the clients.
pub const TEST_OBJECTS: [&str; 10] = [
    "Banana",
    "Orange",
    "Strawberry",
    "CrackerBox",
    "TomatoCan",
    "MustardContainer",
    "Pitcher",
    "WineGlass",
    "Baseball",
    "Racquetball",
];

/// The paper's training classes, given a model each when they have none.
pub const MODEL_CLASSES: [&str; 5] = ["Apple", "SugarBox", "ChipsCan", "TennisBall", "Mug"];

/// A single request may take this long before it counts as an error; it
/// also bounds how far a run can overrun its deadline.
const REQUEST_TIMEOUT: Duration = Duration::from_secs(10);
/// Pause after a failed request, so a dead server is not hammered in a spin.
const ERROR_PAUSE: Duration = Duration::from_millis(10);

#[derive(Debug, Error)]
pub enum LoadError {
    #[error("{0}")]
    Options(String),
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source}")]
    Write {
        path: String,
        source: std::io::Error,
    },
    #[error("ontology {origin}: {source}")]
    Ontology {
        origin: String,
        source: ontology::OntologyError,
    },
    #[error("embedded service: {0}")]
    Embedded(String),
    #[error("HTTP client: {0}")]
    Http(#[from] reqwest::Error),
    #[error("setup against {url}: {detail}")]
    Setup { url: String, detail: String },
    #[error("durable commit probe: {0}")]
    Probe(#[from] StoreError),
    #[error("a client task failed: {0}")]
    Client(String),
}

/// Latency summary of one request kind, in milliseconds.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Latency {
    pub count: u64,
    pub p50_ms: f64,
    pub p95_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
}

impl Latency {
    fn of(h: &Histogram) -> Latency {
        let ms = |us: u64| us as f64 / 1000.0;
        Latency {
            count: h.count(),
            p50_ms: ms(h.quantile(0.50)),
            p95_ms: ms(h.quantile(0.95)),
            p99_ms: ms(h.quantile(0.99)),
            max_ms: ms(h.max()),
        }
    }
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Latencies {
    pub select: Latency,
    pub outcome: Latency,
    pub all: Latency,
}

/// What the stored outcomes say about the acknowledged ones.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Verification {
    /// Outcomes stored for the load's action and mode (earlier runs included).
    pub stored: u64,
    /// Acknowledged outcome ids not found among them (should be 0).
    pub missing: u64,
}

/// One measured load run.
#[derive(Debug, Clone, Serialize)]
pub struct RunReport {
    pub label: String,
    /// The embedded service's setting; None with --url.
    pub write_batch_max: Option<u32>,
    /// Measured time: from the end of the warmup to the last completion.
    pub elapsed_s: f64,
    /// Select + report cycles acknowledged in the measured time.
    pub cycles: u64,
    pub cycles_per_s: f64,
    /// Successful requests of both kinds in the measured time.
    pub requests: u64,
    pub requests_per_s: f64,
    /// Selections in the measured time whose decision was `none` (not reported).
    pub none_selections: u64,
    /// The disk's one-thread durable commit rate, measured just before this run.
    pub durable_commits: Option<ProbeReport>,
    /// cycles/s ÷ the disk's durable commits/s.
    pub commit_ratio: Option<f64>,
    pub latency: Latencies,
    /// Failed requests over the whole run (warmup included), by HTTP status
    /// or transport failure.
    pub errors: BTreeMap<String, u64>,
    pub error_total: u64,
    /// Outcomes answered 201 over the whole run (warmup included).
    pub acknowledged_outcomes: u64,
    pub verification: Option<Verification>,
    #[serde(skip)]
    pub acknowledged_ids: Vec<i64>,
}

impl RunReport {
    fn set_durable_commits(&mut self, probe: Option<ProbeReport>) {
        self.commit_ratio = probe
            .as_ref()
            .map(|p| self.cycles_per_s / p.commits_per_s.max(1e-9));
        self.durable_commits = probe;
    }
}

/// The disk's one-thread durable commit rate.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ProbeReport {
    pub folder: String,
    pub commits: u64,
    pub elapsed_s: f64,
    pub commits_per_s: f64,
}

/// Everything `suitgraph load` prints.
#[derive(Debug, Clone, Serialize)]
pub struct LoadReport {
    /// `embedded` or `url`.
    pub target: &'static str,
    pub note: String,
    pub urls: Vec<String>,
    pub clients: u32,
    pub duration_s: f64,
    pub warmup_s: f64,
    pub action: String,
    pub mode: String,
    pub success_probability: f64,
    pub runs: Vec<RunReport>,
    /// With --compare-batching: the second run's cycles/s ÷ the first's.
    pub batching_ratio: Option<f64>,
    /// The same for their cycles/s ÷ commits/s ratios, which discounts a
    /// change of the disk's speed between the runs.
    pub batching_commit_ratio: Option<f64>,
}

/// Where the database of `--database` lives: the disk to load and probe.
fn database_folder(database: &str) -> PathBuf {
    let path = database
        .strip_prefix("sqlite://")
        .or_else(|| database.strip_prefix("sqlite:"))
        .unwrap_or(database);
    let path = path.split('?').next().unwrap_or(path);
    match Path::new(path).parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// The ontology the objects are chosen from, as (bytes, format, origin).
fn ontology_source(path: Option<&Path>) -> Result<(Vec<u8>, Format, String), LoadError> {
    match path {
        Some(p) => {
            let origin = p.display().to_string();
            let bytes = std::fs::read(p).map_err(|source| LoadError::Read {
                path: origin.clone(),
                source,
            })?;
            let format = Format::from_path(p).map_err(|source| LoadError::Ontology {
                origin: origin.clone(),
                source,
            })?;
            Ok((bytes, format, origin))
        }
        None => Ok((
            app::BUNDLED_ONTOLOGY.to_vec(),
            Format::RdfXml,
            "ontologies/household.owl (bundled)".to_string(),
        )),
    }
}

/// The test objects and model classes that the ontology has.
fn choose_classes(bytes: &[u8], format: Format, origin: &str) -> Result<Classes, LoadError> {
    let loaded = ontology::load(bytes, format, &ontology::Limits::default()).map_err(|source| {
        LoadError::Ontology {
            origin: origin.to_string(),
            source,
        }
    })?;
    let t = &loaded.taxonomy;
    let present = |names: &[&'static str]| -> Vec<&'static str> {
        names
            .iter()
            .copied()
            .filter(|n| t.lookup(n).is_ok())
            .collect()
    };
    let classes = Classes {
        objects: present(&TEST_OBJECTS),
        models: present(&MODEL_CLASSES),
    };
    if classes.objects.is_empty() || classes.models.is_empty() {
        return Err(LoadError::Options(format!(
            "ontology {origin} has none of the paper's {} ({})",
            if classes.objects.is_empty() {
                "test objects"
            } else {
                "training classes"
            },
            if classes.objects.is_empty() {
                TEST_OBJECTS.join(", ")
            } else {
                MODEL_CLASSES.join(", ")
            }
        )));
    }
    Ok(classes)
}

#[derive(Debug, Clone)]
struct Classes {
    objects: Vec<&'static str>,
    models: Vec<&'static str>,
}

/// A JSON string literal.
fn json_str(s: &str) -> String {
    serde_json::Value::from(s).to_string()
}

/// The service's endpoints at one base URL, parsed once.
#[derive(Debug, Clone)]
struct Endpoint {
    base: String,
    /// host:port to connect to, also sent as `Host`.
    authority: String,
    /// Request paths, under the URL's own path if it has one.
    selections: String,
    outcomes: String,
}

impl Endpoint {
    fn parse(base: &str) -> Result<Endpoint, LoadError> {
        let base = base.trim().trim_end_matches('/').to_string();
        let url = Url::parse(&base)
            .map_err(|e| LoadError::Options(format!("invalid --url '{base}': {e}")))?;
        if url.scheme() != "http" {
            return Err(LoadError::Options(format!(
                "--url '{base}' is not an http:// URL (the load clients speak plain HTTP/1.1, \
                 for a service on this machine or one you run yourself)"
            )));
        }
        let host = url
            .host_str()
            .ok_or_else(|| LoadError::Options(format!("--url '{base}' has no host")))?;
        let port = url.port_or_known_default().unwrap_or(80);
        let prefix = url.path().trim_end_matches('/');
        Ok(Endpoint {
            authority: format!("{host}:{port}"),
            selections: format!("{prefix}/v1/selections"),
            outcomes: format!("{prefix}/v1/outcomes"),
            base,
        })
    }
}

/// Why a request failed, as reported.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Failure {
    Status(u16),
    Connect,
    Timeout,
    Transport,
    BadBody,
}

impl Failure {
    fn label(self) -> String {
        match self {
            Failure::Status(s) => format!("HTTP {s}"),
            Failure::Connect => "connect".into(),
            Failure::Timeout => "timeout".into(),
            Failure::Transport => "transport".into(),
            Failure::BadBody => "unreadable response".into(),
        }
    }
}

#[derive(Deserialize)]
#[serde(rename_all = "snake_case")]
enum Decision {
    None,
    #[serde(other)]
    Model,
}

#[derive(Deserialize)]
struct Selected {
    selection_id: i64,
    decision: Decision,
}

#[derive(Deserialize)]
struct Acknowledged {
    outcome_id: i64,
}

/// What every client shares.
#[derive(Debug)]
struct Shared {
    auth: Option<HeaderValue>,
    endpoints: Vec<Endpoint>,
    objects: Vec<&'static str>,
    action_json: String,
    mode_json: String,
    success_probability: f64,
    seed: u64,
    /// Makes idempotency keys unique across runs against one service.
    run_tag: String,
    measure_from: Instant,
    until: Instant,
    cycles_done: AtomicU64,
}

/// One client's tallies, merged after the run.
#[derive(Debug, Default)]
struct Tally {
    select: Histogram,
    outcome: Histogram,
    cycles: u64,
    none: u64,
    errors: BTreeMap<Failure, u64>,
    acknowledged: Vec<i64>,
    last_done: Option<Instant>,
}

impl Tally {
    fn merge(&mut self, other: Tally) {
        self.select.merge(&other.select);
        self.outcome.merge(&other.outcome);
        self.cycles += other.cycles;
        self.none += other.none;
        for (k, v) in other.errors {
            *self.errors.entry(k).or_default() += v;
        }
        self.acknowledged.extend(other.acknowledged);
        self.last_done = self.last_done.max(other.last_done);
    }
}

fn micros(d: Duration) -> u64 {
    u64::try_from(d.as_micros()).unwrap_or(u64::MAX)
}

/// One client's keep-alive HTTP/1.1 connection, opened on first use and
/// again after a failure.
///
/// The clients share the CPU with the service they load (on one machine),
/// so they speak HTTP/1.1 on a bare hyper connection: a general client's
/// pool, URL and redirect handling cost each request several times the
/// bytes it writes, which the service's own figures would then lack.
struct Conn {
    authority: String,
    host: HeaderValue,
    sender: Option<hyper::client::conn::http1::SendRequest<Full<Bytes>>>,
}

impl Conn {
    fn new(endpoint: &Endpoint) -> Conn {
        let host = HeaderValue::from_str(&endpoint.authority)
            .unwrap_or_else(|_| HeaderValue::from_static("localhost"));
        Conn {
            authority: endpoint.authority.clone(),
            host,
            sender: None,
        }
    }

    async fn connect(
        &self,
    ) -> Result<hyper::client::conn::http1::SendRequest<Full<Bytes>>, Failure> {
        let stream = tokio::time::timeout(
            REQUEST_TIMEOUT,
            tokio::net::TcpStream::connect(&self.authority),
        )
        .await
        .map_err(|_| Failure::Timeout)?
        .map_err(|_| Failure::Connect)?;
        // A request is one small write; Nagle would hold it for the ack of
        // the one before.
        let _ = stream.set_nodelay(true);
        let (sender, connection) =
            hyper::client::conn::http1::handshake(hyper_util::rt::TokioIo::new(stream))
                .await
                .map_err(|_| Failure::Connect)?;
        tokio::spawn(async move {
            let _ = connection.await;
        });
        Ok(sender)
    }

    /// POSTs a JSON body; the response body on a 2xx.
    async fn post(
        &mut self,
        path: &str,
        body: String,
        auth: Option<&HeaderValue>,
        key: Option<HeaderValue>,
    ) -> Result<Bytes, Failure> {
        let answer = tokio::time::timeout(REQUEST_TIMEOUT, self.exchange(path, body, auth, key))
            .await
            .unwrap_or(Err(Failure::Timeout));
        if answer.is_err() {
            // Whatever state the connection is in, the next request starts
            // on a fresh one.
            self.sender = None;
        }
        answer
    }

    async fn exchange(
        &mut self,
        path: &str,
        body: String,
        auth: Option<&HeaderValue>,
        key: Option<HeaderValue>,
    ) -> Result<Bytes, Failure> {
        let sender = match &mut self.sender {
            Some(s) if !s.is_closed() => s,
            _ => self.sender.insert(self.connect().await?),
        };
        sender.ready().await.map_err(|_| Failure::Transport)?;
        let mut request = hyper::Request::post(path)
            .header(HOST, self.host.clone())
            .header(CONTENT_TYPE, HeaderValue::from_static("application/json"));
        if let Some(auth) = auth {
            request = request.header(AUTHORIZATION, auth.clone());
        }
        if let Some(key) = key {
            request = request.header("idempotency-key", key);
        }
        let request = request
            .body(Full::new(Bytes::from(body)))
            .map_err(|_| Failure::Transport)?;
        let response = sender
            .send_request(request)
            .await
            .map_err(|_| Failure::Transport)?;
        let status = response.status();
        let bytes = response
            .into_body()
            .collect()
            .await
            .map_err(|_| Failure::Transport)?
            .to_bytes();
        if status.is_success() {
            Ok(bytes)
        } else {
            Err(Failure::Status(status.as_u16()))
        }
    }
}

impl Shared {
    /// Pauses after a failure, but never past the deadline.
    async fn pause(&self) {
        let left = self.until.saturating_duration_since(Instant::now());
        tokio::time::sleep(ERROR_PAUSE.min(left)).await;
    }
}

/// One client: select → report until the deadline.
async fn client(shared: Arc<Shared>, index: u32) -> Tally {
    let mut rng = ChaCha8Rng::seed_from_u64(shared.seed.wrapping_add(u64::from(index)));
    let endpoint = &shared.endpoints[index as usize % shared.endpoints.len()];
    let mut conn = Conn::new(endpoint);
    let auth = shared.auth.as_ref();
    let robot = json_str(&format!("load-{index}"));
    // The selection bodies differ only in the seed: build the rest once.
    let prefixes: Vec<String> = shared
        .objects
        .iter()
        .map(|o| {
            format!(
                "{{\"action\":{},\"mode\":{},\"object_class\":{},\"robot_id\":{robot},\"seed\":",
                shared.action_json,
                shared.mode_json,
                json_str(o)
            )
        })
        .collect();
    let mut tally = Tally::default();
    let mut n: u64 = 0;
    loop {
        let start = Instant::now();
        if start >= shared.until {
            break;
        }
        let measured = start >= shared.measure_from;
        let prefix = &prefixes[rng.random_range(0..prefixes.len())];
        let seed: u64 = rng.random();
        let mut body = String::with_capacity(prefix.len() + 21);
        body.push_str(prefix);
        let _ = write!(body, "{seed}}}");
        let selected = match conn.post(&endpoint.selections, body, auth, None).await {
            Ok(bytes) => serde_json::from_slice::<Selected>(&bytes).map_err(|_| Failure::BadBody),
            Err(f) => Err(f),
        };
        let picked = Instant::now();
        let selected = match selected {
            Ok(s) => s,
            Err(f) => {
                *tally.errors.entry(f).or_default() += 1;
                shared.pause().await;
                continue;
            }
        };
        if measured {
            tally.select.record(micros(picked - start));
        }
        if matches!(selected.decision, Decision::None) {
            if measured {
                tally.none += 1;
                tally.last_done = Some(picked);
            }
            continue;
        }
        let success = rng.random::<f64>() < shared.success_probability;
        let body = format!(
            "{{\"selection_id\":{},\"success\":{success},\"robot_id\":{robot}}}",
            selected.selection_id
        );
        n += 1;
        let key = HeaderValue::from_str(&format!("{}-{index}-{n}", shared.run_tag)).ok();
        let reported = match conn.post(&endpoint.outcomes, body, auth, key).await {
            Ok(bytes) => {
                serde_json::from_slice::<Acknowledged>(&bytes).map_err(|_| Failure::BadBody)
            }
            Err(f) => Err(f),
        };
        let done = Instant::now();
        match reported {
            Ok(ack) => {
                tally.acknowledged.push(ack.outcome_id);
                shared.cycles_done.fetch_add(1, Ordering::Relaxed);
                if measured {
                    tally.outcome.record(micros(done - picked));
                    tally.cycles += 1;
                    tally.last_done = Some(done);
                }
            }
            Err(f) => {
                *tally.errors.entry(f).or_default() += 1;
                shared.pause().await;
            }
        }
    }
    tally
}

/// Prints elapsed time, cycles so far and the last second's rate, once a second.
async fn progress(shared: Arc<Shared>, started: Instant) {
    let mut tick = tokio::time::interval_at(
        tokio::time::Instant::now() + Duration::from_secs(1),
        Duration::from_secs(1),
    );
    let mut last = 0;
    loop {
        tick.tick().await;
        let now = Instant::now();
        if now >= shared.until {
            return;
        }
        let done = shared.cycles_done.load(Ordering::Relaxed);
        let phase = if now < shared.measure_from {
            "warmup"
        } else {
            "measuring"
        };
        eprintln!(
            "load: {:5.1} s {phase:<9} {done:>9} cycles {:>8} cycles/s",
            (now - started).as_secs_f64(),
            done - last
        );
        last = done;
    }
}

/// Starts `clients` clients against `endpoints` and waits for the deadline.
async fn drive(
    args: &LoadArgs,
    classes: &Classes,
    endpoints: Vec<Endpoint>,
    label: String,
    write_batch_max: Option<u32>,
) -> Result<RunReport, LoadError> {
    let auth = args
        .token
        .as_deref()
        .map(|t| {
            HeaderValue::from_str(&format!("Bearer {t}")).map(|mut v| {
                v.set_sensitive(true);
                v
            })
        })
        .transpose()
        .map_err(|_| LoadError::Options("--token must be visible ASCII".into()))?;
    let started = Instant::now();
    let measure_from = started + args.warmup;
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let shared = Arc::new(Shared {
        auth,
        endpoints,
        objects: classes.objects.clone(),
        action_json: json_str(&args.action),
        mode_json: json_str(&args.mode),
        success_probability: args.success_probability,
        seed: args.seed,
        run_tag: format!("load-{nanos:x}"),
        measure_from,
        until: measure_from + args.duration,
        cycles_done: AtomicU64::new(0),
    });
    let mut tasks = JoinSet::new();
    for c in 0..args.clients {
        tasks.spawn(client(Arc::clone(&shared), c));
    }
    let ticker = (!args.quiet).then(|| tokio::spawn(progress(Arc::clone(&shared), started)));
    let mut total = Tally::default();
    // Requests time out, so clients end soon after the deadline; this only
    // guards against a client that somehow does not.
    let guard = tokio::time::sleep_until((shared.until + 3 * REQUEST_TIMEOUT).into());
    tokio::pin!(guard);
    loop {
        tokio::select! {
            joined = tasks.join_next() => match joined {
                Some(Ok(t)) => total.merge(t),
                Some(Err(e)) => return Err(LoadError::Client(e.to_string())),
                None => break,
            },
            () = &mut guard => {
                tasks.abort_all();
                return Err(LoadError::Client("clients did not stop after the deadline".into()));
            }
        }
    }
    if let Some(t) = ticker {
        t.abort();
    }
    let end = total.last_done.unwrap_or(shared.until).max(shared.until);
    let elapsed = (end - measure_from).as_secs_f64().max(1e-9);
    let mut all = total.select.clone();
    all.merge(&total.outcome);
    let requests = all.count();
    Ok(RunReport {
        label,
        write_batch_max,
        elapsed_s: elapsed,
        cycles: total.cycles,
        cycles_per_s: total.cycles as f64 / elapsed,
        requests,
        requests_per_s: requests as f64 / elapsed,
        none_selections: total.none,
        durable_commits: None,
        commit_ratio: None,
        latency: Latencies {
            select: Latency::of(&total.select),
            outcome: Latency::of(&total.outcome),
            all: Latency::of(&all),
        },
        error_total: total.errors.values().sum(),
        errors: total
            .errors
            .into_iter()
            .map(|(k, v)| (k.label(), v))
            .collect(),
        acknowledged_outcomes: total.acknowledged.len() as u64,
        verification: None,
        acknowledged_ids: total.acknowledged,
    })
}

/// A small client for setup and verification (not on the measured path).
#[derive(Debug)]
struct Admin {
    http: Client,
    token: Option<String>,
}

impl Admin {
    fn new(token: Option<String>) -> Result<Admin, LoadError> {
        Ok(Admin {
            http: Client::builder().timeout(Duration::from_secs(60)).build()?,
            token,
        })
    }

    fn request(&self, rb: reqwest::RequestBuilder) -> reqwest::RequestBuilder {
        match &self.token {
            Some(t) => rb.bearer_auth(t),
            None => rb,
        }
    }

    /// Answers (status, body) or a setup error naming the URL.
    async fn send(
        &self,
        base: &str,
        rb: reqwest::RequestBuilder,
    ) -> Result<(u16, serde_json::Value), LoadError> {
        let setup = |detail: String| LoadError::Setup {
            url: base.to_string(),
            detail,
        };
        let response = self
            .request(rb)
            .send()
            .await
            .map_err(|e| setup(e.to_string()))?;
        let status = response.status().as_u16();
        let bytes = response.bytes().await.map_err(|e| setup(e.to_string()))?;
        let value = serde_json::from_slice(&bytes).unwrap_or(serde_json::Value::Null);
        Ok((status, value))
    }

    async fn upload_ontology(
        &self,
        base: &str,
        bytes: Vec<u8>,
        f: Format,
        allow_orphans: bool,
    ) -> Result<(), LoadError> {
        let query = if allow_orphans { "?orphan=allow" } else { "" };
        let ct = match f {
            Format::Turtle => "text/turtle",
            Format::RdfXml => "application/rdf+xml",
        };
        let rb = self
            .http
            .post(format!("{base}/v1/ontologies{query}"))
            .header(CONTENT_TYPE, ct)
            .body(bytes);
        match self.send(base, rb).await? {
            (200..=299, _) => Ok(()),
            (status, body) => Err(LoadError::Setup {
                url: base.to_string(),
                detail: format!("ontology upload answered {status}: {}", body["detail"]),
            }),
        }
    }

    /// Gives each model class a model for the action and mode unless it has one.
    async fn register_models(
        &self,
        base: &str,
        args: &LoadArgs,
        classes: &Classes,
    ) -> Result<(), LoadError> {
        for class in &classes.models {
            let rb = self
                .http
                .post(format!("{base}/v1/models"))
                .json(&serde_json::json!({
                    "action": args.action,
                    "mode": args.mode,
                    "object_class": class,
                    "name": format!("load-{}-{class}", args.action),
                    "parameters": {"load_test": true},
                    "training": {"executions": 25, "successes": 20},
                }));
            match self.send(base, rb).await? {
                // 409: the class already has an active model, which is what we need.
                (201 | 409, _) => {}
                (status, body) => {
                    return Err(LoadError::Setup {
                        url: base.to_string(),
                        detail: format!(
                            "registering a model for {class} answered {status}: {}",
                            body["detail"]
                        ),
                    });
                }
            }
        }
        Ok(())
    }

    /// Reads the stored outcome ids of the action and mode, and counts the
    /// acknowledged ones that are not among them.
    async fn verify(
        &self,
        base: &str,
        args: &LoadArgs,
        acknowledged: &[i64],
    ) -> Result<Verification, LoadError> {
        let mut stored = HashSet::new();
        let mut cursor: Option<String> = None;
        loop {
            let mut url = Url::parse(&format!("{base}/v1/outcomes"))
                .map_err(|e| LoadError::Options(format!("invalid --url '{base}': {e}")))?;
            {
                let mut q = url.query_pairs_mut();
                q.append_pair("action", &args.action)
                    .append_pair("mode", &args.mode)
                    .append_pair("limit", "1000");
                if let Some(c) = cursor.take() {
                    q.append_pair("cursor", &c);
                }
            }
            let rb = self.http.get(url);
            let (status, page) = self.send(base, rb).await?;
            if status != 200 {
                return Err(LoadError::Setup {
                    url: base.to_string(),
                    detail: format!("listing outcomes answered {status}: {}", page["detail"]),
                });
            }
            let items = page["items"].as_array().ok_or_else(|| LoadError::Setup {
                url: base.to_string(),
                detail: "outcome page without items".into(),
            })?;
            stored.extend(items.iter().filter_map(|o| o["outcome_id"].as_i64()));
            match page["next_cursor"].as_str() {
                Some(c) => cursor = Some(c.to_string()),
                None => break,
            }
        }
        Ok(Verification {
            stored: stored.len() as u64,
            missing: acknowledged
                .iter()
                .filter(|id| !stored.contains(id))
                .count() as u64,
        })
    }
}

/// An in-process service on a temporary database, removed on drop.
#[derive(Debug)]
struct Embedded {
    endpoint: Endpoint,
    _dir: tempfile::TempDir,
    stop: oneshot::Sender<()>,
    task: tokio::task::JoinHandle<std::io::Result<()>>,
}

impl Embedded {
    async fn start(
        args: &LoadArgs,
        folder: &Path,
        write_batch_max: u32,
    ) -> Result<Embedded, LoadError> {
        let dir = tempfile::Builder::new()
            .prefix(".suitgraph-load-")
            .tempdir_in(folder)
            .map_err(|source| LoadError::Write {
                path: folder.display().to_string(),
                source,
            })?;
        let mut config =
            ServeConfig::for_database(dir.path().join("load.db").display().to_string());
        config.ontology = args.ontology.clone();
        config.write_batch_max = write_batch_max;
        config.write_batch_wait_us = args.write_batch_wait_us;
        let app = app::build(config)
            .await
            .map_err(|e| LoadError::Embedded(e.to_string()))?;
        let endpoint = Endpoint::parse(&format!("http://{}", app.local_addr()))?;
        let (stop, rx) = oneshot::channel::<()>();
        let task = tokio::spawn(app.run(async {
            let _ = rx.await;
        }));
        Ok(Embedded {
            endpoint,
            _dir: dir,
            stop,
            task,
        })
    }

    async fn stop(self) -> Result<(), LoadError> {
        let _ = self.stop.send(());
        match self.task.await {
            Ok(Ok(())) => Ok(()),
            Ok(Err(e)) => Err(LoadError::Embedded(e.to_string())),
            Err(e) => Err(LoadError::Embedded(e.to_string())),
        }
    }
}

/// Runs `suitgraph load` and returns its report (printing only progress).
pub async fn run(args: &LoadArgs) -> Result<LoadReport, LoadError> {
    if args.embedded != args.url.is_empty() {
        return Err(LoadError::Options(
            "give exactly one of --url and --embedded".into(),
        ));
    }
    if args.compare_batching && !args.embedded {
        return Err(LoadError::Options(
            "--compare-batching needs --embedded".into(),
        ));
    }
    let endpoints = args
        .url
        .iter()
        .map(|u| Endpoint::parse(u))
        .collect::<Result<Vec<_>, _>>()?;
    let (bytes, format, origin) = ontology_source(args.ontology.as_deref())?;
    let classes = choose_classes(&bytes, format, &origin)?;
    let folder = database_folder(&args.database);
    let created = !folder.exists();
    if args.embedded {
        std::fs::create_dir_all(&folder).map_err(|source| LoadError::Write {
            path: folder.display().to_string(),
            source,
        })?;
    }
    let result = run_in(args, &classes, endpoints, (bytes, format), &folder).await;
    if created {
        // Only succeeds when empty: leaves nothing of ours, touches nothing else.
        let _ = std::fs::remove_dir(&folder);
    }
    let mut report = result?;
    if let Some(path) = &args.acked_file {
        let mut text = String::new();
        for id in report.runs.iter().flat_map(|r| &r.acknowledged_ids) {
            let _ = writeln!(text, "{id}");
        }
        std::fs::write(path, text).map_err(|source| LoadError::Write {
            path: path.display().to_string(),
            source,
        })?;
    }
    if let [first, .., last] = report.runs.as_slice() {
        report.batching_ratio = Some(last.cycles_per_s / first.cycles_per_s.max(1e-9));
        report.batching_commit_ratio = first
            .commit_ratio
            .zip(last.commit_ratio)
            .map(|(a, b)| b / a.max(1e-12));
    }
    Ok(report)
}

/// The disk's durable commit rate, measured right before a run (a shared
/// disk drifts, so each run gets its own denominator); None with `--probe 0s`.
async fn probe(args: &LoadArgs, folder: &Path) -> Result<Option<ProbeReport>, LoadError> {
    if args.probe.is_zero() {
        return Ok(None);
    }
    if !args.quiet {
        eprintln!(
            "load: measuring durable commits in {} for {:.1} s",
            folder.display(),
            args.probe.as_secs_f64()
        );
    }
    let rate = store::durable_commit_rate(folder, args.probe).await?;
    Ok(Some(ProbeReport {
        folder: folder.display().to_string(),
        commits: rate.commits,
        elapsed_s: rate.elapsed.as_secs_f64(),
        commits_per_s: rate.per_second(),
    }))
}

async fn run_in(
    args: &LoadArgs,
    classes: &Classes,
    endpoints: Vec<Endpoint>,
    ontology: (Vec<u8>, Format),
    folder: &Path,
) -> Result<LoadReport, LoadError> {
    let admin = Admin::new(args.token.clone())?;
    let mut runs = Vec::new();
    let urls;
    let note;
    if args.embedded {
        let batches = if args.compare_batching {
            vec![1, args.write_batch_max]
        } else {
            vec![args.write_batch_max]
        };
        for batch in batches {
            let durable_commits = probe(args, folder).await?;
            let server = Embedded::start(args, folder, batch).await?;
            let base = server.endpoint.base.clone();
            let result = async {
                admin.register_models(&base, args, classes).await?;
                let mut run = drive(
                    args,
                    classes,
                    vec![server.endpoint.clone()],
                    format!("write_batch_max={batch}"),
                    Some(batch),
                )
                .await?;
                run.verification = Some(admin.verify(&base, args, &run.acknowledged_ids).await?);
                run.set_durable_commits(durable_commits);
                Ok::<_, LoadError>(run)
            }
            .await;
            server.stop().await?;
            runs.push(result?);
        }
        urls = Vec::new();
        note = "embedded: the service runs in this process and shares its CPU with the clients"
            .to_string();
    } else {
        for e in &endpoints {
            if args.upload_ontology {
                admin
                    .upload_ontology(&e.base, ontology.0.clone(), ontology.1, args.allow_orphans)
                    .await?;
            }
            admin.register_models(&e.base, args, classes).await?;
        }
        urls = endpoints.iter().map(|e| e.base.clone()).collect::<Vec<_>>();
        let durable_commits = probe(args, folder).await?;
        let mut run = drive(args, classes, endpoints, "url".to_string(), None).await?;
        if args.verify
            && let Some(first) = urls.first()
        {
            run.verification = Some(admin.verify(first, args, &run.acknowledged_ids).await?);
        }
        run.set_durable_commits(durable_commits);
        runs.push(run);
        note = "url: the service runs elsewhere; on the same machine it shares the CPU with the clients"
            .to_string();
    }
    Ok(LoadReport {
        target: if args.embedded { "embedded" } else { "url" },
        note,
        urls,
        clients: args.clients,
        duration_s: args.duration.as_secs_f64(),
        warmup_s: args.warmup.as_secs_f64(),
        action: args.action.clone(),
        mode: args.mode.clone(),
        success_probability: args.success_probability,
        runs,
        batching_ratio: None,
        batching_commit_ratio: None,
    })
}

/// The report as text.
pub fn render(r: &LoadReport) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "suitgraph load: {} clients, {:.1} s measured after {:.1} s warmup, action '{}', mode '{}', p(success) {}",
        r.clients, r.duration_s, r.warmup_s, r.action, r.mode, r.success_probability
    );
    let _ = writeln!(out, "{}", r.note);
    if !r.urls.is_empty() {
        let _ = writeln!(out, "urls: {}", r.urls.join(", "));
    }
    if let Some(p) = r.runs.iter().find_map(|run| run.durable_commits.as_ref()) {
        let _ = writeln!(
            out,
            "commits/s: the disk's durable commit rate in {} (one thread, one row per commit, \
             WAL, synchronous=FULL), measured for {:.1} s before each run; ratio: cycles/s ÷ commits/s",
            p.folder, p.elapsed_s
        );
    } else {
        let _ = writeln!(out, "commits/s: not measured (--probe 0s)");
    }
    out.push('\n');
    let _ = writeln!(
        out,
        "{:<22} {:>9} {:>9} {:>9} {:>10} {:>6} {:>7} {:>8}",
        "run", "cycles/s", "req/s", "commits/s", "ratio", "none", "errors", "acked"
    );
    for run in &r.runs {
        let (commits, ratio) = match (&run.durable_commits, run.commit_ratio) {
            (Some(p), Some(x)) => (format!("{:.0}", p.commits_per_s), format!("{x:.3}")),
            _ => ("-".to_string(), "-".to_string()),
        };
        let _ = writeln!(
            out,
            "{:<22} {:>9.1} {:>9.1} {commits:>9} {ratio:>10} {:>6} {:>7} {:>8}",
            run.label,
            run.cycles_per_s,
            run.requests_per_s,
            run.none_selections,
            run.error_total,
            run.acknowledged_outcomes
        );
    }
    if let (Some(ratio), [first, .., last]) = (r.batching_ratio, r.runs.as_slice()) {
        let normalised = r.batching_commit_ratio.map_or(String::new(), |x| {
            format!(" ({x:.2}x by ratio to commits/s)")
        });
        let _ = writeln!(
            out,
            "{} runs {ratio:.2}x the cycles/s of {}{normalised}",
            last.label, first.label
        );
    }
    out.push('\n');
    let _ = writeln!(
        out,
        "{:<22} {:<8} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "latency (ms)", "request", "count", "p50", "p95", "p99", "max"
    );
    for run in &r.runs {
        for (kind, l) in [
            ("select", &run.latency.select),
            ("outcome", &run.latency.outcome),
            ("all", &run.latency.all),
        ] {
            let _ = writeln!(
                out,
                "{:<22} {kind:<8} {:>9} {:>9.2} {:>9.2} {:>9.2} {:>9.2}",
                run.label, l.count, l.p50_ms, l.p95_ms, l.p99_ms, l.max_ms
            );
        }
    }
    out.push('\n');
    for run in &r.runs {
        let errors = if run.errors.is_empty() {
            "none".to_string()
        } else {
            run.errors
                .iter()
                .map(|(k, v)| format!("{k}: {v}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let _ = writeln!(out, "{}: errors {errors}", run.label);
        let stored = match &run.verification {
            Some(v) if v.missing == 0 => format!(
                "{} stored for the action and mode, every acknowledged one among them",
                v.stored
            ),
            Some(v) => format!(
                "{} stored for the action and mode, {} ACKNOWLEDGED OUTCOMES MISSING",
                v.stored, v.missing
            ),
            None => "not verified (--verify reads them back)".to_string(),
        };
        let _ = writeln!(
            out,
            "{}: {} acknowledged outcomes; {stored}",
            run.label, run.acknowledged_outcomes
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn database_folder_of_paths_and_urls() {
        assert_eq!(database_folder("data/suitgraph.db"), PathBuf::from("data"));
        assert_eq!(database_folder("x.db"), PathBuf::from("."));
        assert_eq!(
            database_folder("sqlite:///tmp/a/b.db?mode=rwc"),
            PathBuf::from("/tmp/a")
        );
        assert_eq!(database_folder("sqlite:c/d.db"), PathBuf::from("c"));
    }

    #[test]
    fn bundled_ontology_has_every_paper_class() {
        let (bytes, format, origin) = ontology_source(None).expect("bundled");
        let c = choose_classes(&bytes, format, &origin).expect("classes");
        assert_eq!(c.objects, TEST_OBJECTS.to_vec());
        assert_eq!(c.models, MODEL_CLASSES.to_vec());
    }

    #[test]
    fn an_ontology_without_the_objects_is_refused() {
        let ttl = b"@prefix owl: <http://www.w3.org/2002/07/owl#> .\n\
                    @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n\
                    <http://x/Apple> a owl:Class .\n<http://x/Rock> a owl:Class .\n";
        let e = choose_classes(ttl, Format::Turtle, "t.ttl").expect_err("no test objects");
        assert!(e.to_string().contains("test objects"), "{e}");
    }

    #[test]
    fn urls_are_checked_and_joined() {
        let e = Endpoint::parse("http://127.0.0.1:8080/").expect("valid");
        assert_eq!(e.selections, "/v1/selections");
        assert_eq!(e.authority, "127.0.0.1:8080");
        assert_eq!(e.base, "http://127.0.0.1:8080");
        let e = Endpoint::parse("http://localhost/suitgraph/").expect("valid");
        assert_eq!(
            (e.authority.as_str(), e.outcomes.as_str()),
            ("localhost:80", "/suitgraph/v1/outcomes")
        );
        assert!(Endpoint::parse("https://127.0.0.1").is_err());
        assert!(Endpoint::parse("ftp://127.0.0.1").is_err());
        assert!(Endpoint::parse("not a url").is_err());
    }

    #[test]
    fn names_are_json_escaped() {
        assert_eq!(json_str("a\"b\\c"), r#""a\"b\\c""#);
        let body = format!("{{\"mode\":{}}}", json_str("x\"y"));
        let v: serde_json::Value = serde_json::from_str(&body).expect("valid JSON");
        assert_eq!(v["mode"], "x\"y");
    }

    #[test]
    fn decisions_parse_without_the_rest_of_the_body() {
        let s: Selected = serde_json::from_str(
            r#"{"selection_id": 7, "decision": "none", "model": null, "candidates": []}"#,
        )
        .expect("parses");
        assert!(matches!(s.decision, Decision::None) && s.selection_id == 7);
        let s: Selected = serde_json::from_str(r#"{"selection_id": 8, "decision": "generalised"}"#)
            .expect("parses");
        assert!(matches!(s.decision, Decision::Model));
    }
}
