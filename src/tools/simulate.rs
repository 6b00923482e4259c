//! The fleet simulator: replays the paper's experiment (Section V) against a
//! suitgraph service over HTTP, with simulated executions whose success
//! probabilities come from a scenario file.
//!
//! Every run uses its own qualitative mode (`<prefix>-<seed>`), so runs never
//! share experience even on one long-lived server. Each (action, object)
//! pair draws from its own RNG seeded from the run seed, so a run's result
//! does not depend on how the robots' tasks interleave.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fmt::Write as _;
use std::io::{IsTerminal, Write as _};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use serde_json::{Value, json};
use thiserror::Error;
use tokio::sync::Mutex;

use crate::app;
use crate::config::ServeConfig;

/// A scenario: which models exist and how well each works on each object.
#[derive(Debug, Clone, Deserialize)]
pub struct Scenario {
    #[serde(default)]
    pub description: String,
    /// Classes with a learned model for every action.
    pub training: Vec<String>,
    /// Successes out of 25 in each model's training data, per action.
    #[serde(default)]
    pub training_successes: BTreeMap<String, BTreeMap<String, u32>>,
    pub test_objects: Vec<String>,
    /// The paper's |C_o| per test object.
    #[serde(default)]
    pub paper_cluster_sizes: BTreeMap<String, usize>,
    /// Explicit clusters instead of an ontology: test object -> training
    /// class -> s(o, õ) in (0, 1]. Only `suitgraph evaluate` reads them; a
    /// service derives C_o from its ontology, so `simulate` refuses them.
    #[serde(default)]
    pub clusters: BTreeMap<String, BTreeMap<String, f64>>,
    pub actions: BTreeMap<String, ActionScenario>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct ActionScenario {
    /// Success probability of a pair the table does not list.
    #[serde(default = "half")]
    pub default_probability: f64,
    /// object -> model class -> success probability.
    #[serde(default)]
    pub probabilities: BTreeMap<String, BTreeMap<String, f64>>,
    /// Free-form notes on where the values come from.
    #[serde(default)]
    pub notes: BTreeMap<String, String>,
    /// The paper's Table II cells, for comparison.
    #[serde(default)]
    pub paper: BTreeMap<String, PaperCell>,
}

fn half() -> f64 {
    0.5
}

#[derive(Debug, Clone, Deserialize, PartialEq)]
pub struct PaperCell {
    pub models: usize,
    pub o_star: Option<String>,
    pub n_plus: u32,
}

impl Scenario {
    pub fn parse(text: &str) -> Result<Scenario, SimError> {
        let s: Scenario =
            serde_json::from_str(text).map_err(|e| SimError::Scenario(e.to_string()))?;
        for (action, a) in &s.actions {
            for (object, row) in &a.probabilities {
                for (model, p) in row {
                    if !(0.0..=1.0).contains(p) {
                        return Err(SimError::Scenario(format!(
                            "{action}: probability of {model} on {object} is {p}, not in [0, 1]"
                        )));
                    }
                }
            }
            if !(0.0..=1.0).contains(&a.default_probability) {
                return Err(SimError::Scenario(format!(
                    "{action}: default_probability {} is not in [0, 1]",
                    a.default_probability
                )));
            }
        }
        for (object, row) in &s.clusters {
            if !s.test_objects.contains(object) {
                return Err(SimError::Scenario(format!(
                    "clusters: {object} is not one of the test objects"
                )));
            }
            for (model, sim) in row {
                if !s.training.contains(model) {
                    return Err(SimError::Scenario(format!(
                        "clusters: {model} (in the cluster of {object}) is not a training class"
                    )));
                }
                if !(*sim > 0.0 && *sim <= 1.0) {
                    return Err(SimError::Scenario(format!(
                        "clusters: similarity of {model} to {object} is {sim}, not in (0, 1]"
                    )));
                }
            }
        }
        if s.test_objects.is_empty() || s.training.is_empty() || s.actions.is_empty() {
            return Err(SimError::Scenario(
                "a scenario needs training classes, test objects and at least one action".into(),
            ));
        }
        Ok(s)
    }

    /// The success probability of `model` on `object` for `action`.
    pub fn probability(&self, action: &str, object: &str, model: &str) -> f64 {
        self.actions.get(action).map_or(0.5, |a| {
            a.probabilities
                .get(object)
                .and_then(|row| row.get(model))
                .copied()
                .unwrap_or(a.default_probability)
        })
    }
}

#[derive(Debug, Error)]
pub enum SimError {
    #[error("invalid scenario: {0}")]
    Scenario(String),
    #[error("cannot reach the service: {0}")]
    Http(#[from] reqwest::Error),
    #[error("{method} {path} answered {status}: {detail}")]
    Api {
        method: &'static str,
        path: String,
        status: u16,
        detail: String,
    },
    #[error("unexpected response from {path}: {detail}")]
    Response { path: String, detail: String },
    #[error(
        "{0} already holds models or robots, and a simulation writes permanent models, selections and outcomes into it; run with --embedded, against an empty service, or pass --allow-writes"
    )]
    Refused(String),
    #[error("embedded service: {0}")]
    Embedded(String),
    #[error("cannot read {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
}

/// What a simulation needs besides the scenario.
#[derive(Debug, Clone)]
pub struct Options {
    pub robots: usize,
    pub trials: u32,
    pub seed: u64,
    pub runs: u32,
    /// Show a progress line on stderr.
    pub progress: bool,
}

/// The result of one (action, object) cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    pub object: String,
    pub cluster_size: usize,
    /// Distinct models used over the trials.
    pub models: usize,
    /// The paper's o*: the best candidate whose exact posterior mean >= tau.
    pub o_star: Option<String>,
    pub n_plus: u32,
    pub trials: u32,
}

/// One run of the whole experiment.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub seed: u64,
    /// action -> cells in the scenario's test-object order.
    pub actions: BTreeMap<String, Vec<Cell>>,
}

/// A thin HTTP client for the calls the simulator makes.
#[derive(Debug, Clone)]
pub struct Api {
    base: String,
    http: reqwest::Client,
    token: Option<String>,
}

impl Api {
    pub fn new(base: &str, token: Option<String>) -> Result<Api, SimError> {
        let http = reqwest::Client::builder()
            .timeout(std::time::Duration::from_secs(60))
            .build()?;
        Ok(Api {
            base: base.trim_end_matches('/').to_string(),
            http,
            token,
        })
    }

    async fn call(
        &self,
        method: &'static str,
        path: &str,
        body: Option<&Value>,
        raw: Option<(&str, Vec<u8>)>,
    ) -> Result<Value, SimError> {
        let url = format!("{}{}", self.base, path);
        let mut rb = match method {
            "POST" => self.http.post(&url),
            _ => self.http.get(&url),
        };
        if let Some(t) = &self.token {
            rb = rb.bearer_auth(t);
        }
        if let Some(b) = body {
            rb = rb.json(b);
        }
        if let Some((ct, bytes)) = raw {
            rb = rb.header("content-type", ct).body(bytes);
        }
        let response = rb.send().await?;
        let status = response.status();
        let value: Value = response.json().await.unwrap_or(Value::Null);
        if status.is_success() {
            Ok(value)
        } else {
            Err(SimError::Api {
                method,
                path: path.to_string(),
                status: status.as_u16(),
                detail: value["detail"].as_str().unwrap_or("no detail").to_string(),
            })
        }
    }

    pub async fn get(&self, path: &str) -> Result<Value, SimError> {
        self.call("GET", path, None, None).await
    }

    pub async fn post(&self, path: &str, body: &Value) -> Result<Value, SimError> {
        self.call("POST", path, Some(body), None).await
    }

    /// Uploads an ontology; `allow_orphans` confirms one that orphans the
    /// service's models or experience (otherwise refused with 409).
    pub async fn upload_ontology(
        &self,
        bytes: Vec<u8>,
        turtle: bool,
        allow_orphans: bool,
    ) -> Result<Value, SimError> {
        let ct = if turtle {
            "text/turtle"
        } else {
            "application/rdf+xml"
        };
        let path = if allow_orphans {
            "/v1/ontologies?orphan=allow"
        } else {
            "/v1/ontologies"
        };
        self.call("POST", path, None, Some((ct, bytes))).await
    }
}

fn field<'a>(v: &'a Value, path: &str, key: &str) -> Result<&'a Value, SimError> {
    v.get(key).ok_or_else(|| SimError::Response {
        path: path.to_string(),
        detail: format!("no '{key}' in {v}"),
    })
}

/// Percent-encodes a query or path value (every byte but the unreserved
/// ones), for the tools that build request URLs.
pub(crate) fn encode(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for b in s.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
            out.push(b as char);
        } else {
            let _ = write!(out, "%{b:02X}");
        }
    }
    out
}

/// A seed for one (run, action, object) pair, stable across platforms.
pub fn pair_seed(seed: u64, action: &str, object: &str) -> u64 {
    // FNV-1a over the names, mixed with the run seed.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ seed.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    for b in action.bytes().chain([0]).chain(object.bytes()) {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// Counts finished trials and redraws a progress line.
#[derive(Debug)]
struct Progress {
    total: u64,
    done: AtomicU64,
    enabled: bool,
    tty: bool,
    started: Instant,
}

impl Progress {
    fn new(total: u64, enabled: bool) -> Progress {
        Progress {
            total,
            done: AtomicU64::new(0),
            enabled,
            tty: std::io::stderr().is_terminal(),
            started: Instant::now(),
        }
    }

    fn tick(&self) {
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        if !self.enabled || self.total == 0 {
            return;
        }
        let step = (self.total / 20).max(1);
        if !self.tty && !done.is_multiple_of(step) && done != self.total {
            return;
        }
        let width = 30u64;
        let filled = done * width / self.total;
        let bar: String = (0..width)
            .map(|i| if i < filled { '=' } else { ' ' })
            .collect();
        let rate = done as f64 / self.started.elapsed().as_secs_f64().max(1e-9);
        let end = if self.tty { '\r' } else { '\n' };
        let mut err = std::io::stderr().lock();
        let _ = write!(
            err,
            "[{bar}] {done}/{} trials ({rate:.0}/s){end}",
            self.total
        );
        if done == self.total && self.tty {
            let _ = writeln!(err);
        }
    }
}

/// Registers the training models for one run's mode.
async fn register_models(api: &Api, scenario: &Scenario, mode: &str) -> Result<(), SimError> {
    for action in scenario.actions.keys() {
        for class in &scenario.training {
            let successes = scenario
                .training_successes
                .get(action)
                .and_then(|m| m.get(class))
                .copied()
                .unwrap_or(0)
                .min(25);
            api.post(
                "/v1/models",
                &json!({
                    "action": action,
                    "mode": mode,
                    "object_class": class,
                    "name": format!("{action}-{class}"),
                    "parameters": {"simulated": true},
                    "uri": format!("sim://{action}/{class}"),
                    "training": {"executions": 25, "successes": successes},
                }),
            )
            .await?;
        }
    }
    Ok(())
}

/// What one robot needs to run cells of one run.
struct Robot<'a> {
    api: &'a Api,
    scenario: &'a Scenario,
    mode: &'a str,
    seed: u64,
    trials: u32,
    name: &'a str,
    progress: &'a Progress,
}

/// Runs all trials of one (action, object) cell.
async fn run_cell(robot: &Robot<'_>, action: &str, object: &str) -> Result<Cell, SimError> {
    let Robot {
        api,
        scenario,
        mode,
        seed,
        trials,
        name: robot,
        progress,
    } = *robot;
    let mut rng = ChaCha8Rng::seed_from_u64(pair_seed(seed, action, object));
    let mut used: BTreeSet<String> = BTreeSet::new();
    let mut n_plus = 0;
    let mut cluster_size = 0;
    for _ in 0..trials {
        let selection_seed: u64 = rng.random();
        let sel = api
            .post(
                "/v1/selections",
                &json!({
                    "action": action,
                    "mode": mode,
                    "object_class": object,
                    "robot_id": robot,
                    "seed": selection_seed,
                }),
            )
            .await?;
        let path = "/v1/selections";
        cluster_size = field(&sel, path, "candidates")?
            .as_array()
            .map_or(0, Vec::len);
        let model = field(&sel, path, "model")?;
        if model.is_null() {
            progress.tick();
            continue;
        }
        let model_class = model["object_class"]["name"]
            .as_str()
            .unwrap_or_default()
            .to_string();
        let p = scenario.probability(action, object, &model_class);
        let success = rng.random::<f64>() < p;
        if success {
            n_plus += 1;
        }
        used.insert(model_class);
        api.post(
            "/v1/outcomes",
            &json!({
                "selection_id": field(&sel, path, "selection_id")?,
                "success": success,
                "robot_id": robot,
                "details": {"simulated": true, "probability": p},
            }),
        )
        .await?;
        progress.tick();
    }
    let suit = api
        .get(&format!(
            "/v1/suitability?action={}&mode={}&object_class={}",
            encode(action),
            encode(mode),
            encode(object)
        ))
        .await?;
    let o_star = suit["objects"]
        .as_array()
        .and_then(|objs| objs.first())
        .and_then(|o| o["best"]["name"].as_str())
        .map(str::to_string);
    Ok(Cell {
        object: object.to_string(),
        cluster_size,
        models: used.len(),
        o_star,
        n_plus,
        trials,
    })
}

/// Runs the experiment once, with `opts.robots` robots sharing the work.
pub async fn run_once(
    api: &Api,
    scenario: &Scenario,
    mode: &str,
    seed: u64,
    opts: &Options,
    progress: Arc<ProgressHandle>,
) -> Result<RunResult, SimError> {
    register_models(api, scenario, mode).await?;
    let jobs: Vec<(String, String)> = scenario
        .actions
        .keys()
        .flat_map(|a| {
            scenario
                .test_objects
                .iter()
                .map(move |o| (a.clone(), o.clone()))
        })
        .collect();
    let queue = Arc::new(Mutex::new(jobs.into_iter()));
    let results: Arc<Mutex<HashMap<(String, String), Cell>>> = Arc::default();
    let mut tasks = tokio::task::JoinSet::new();
    for r in 0..opts.robots.max(1) {
        let (api, scenario, mode) = (api.clone(), scenario.clone(), mode.to_string());
        let (queue, results, progress) = (
            Arc::clone(&queue),
            Arc::clone(&results),
            Arc::clone(&progress),
        );
        let trials = opts.trials;
        tasks.spawn(async move {
            let robot = format!("sim-robot-{}", r + 1);
            loop {
                let next = queue.lock().await.next();
                let Some((action, object)) = next else {
                    return Ok::<(), SimError>(());
                };
                let r = Robot {
                    api: &api,
                    scenario: &scenario,
                    mode: &mode,
                    seed,
                    trials,
                    name: &robot,
                    progress: &progress.0,
                };
                let cell = run_cell(&r, &action, &object).await?;
                results.lock().await.insert((action, object), cell);
            }
        });
    }
    while let Some(joined) = tasks.join_next().await {
        joined.map_err(|e| SimError::Embedded(format!("robot task failed: {e}")))??;
    }
    let mut results = std::mem::take(&mut *results.lock().await);
    let mut actions = BTreeMap::new();
    for action in scenario.actions.keys() {
        let cells = scenario
            .test_objects
            .iter()
            .filter_map(|o| results.remove(&(action.clone(), o.clone())))
            .collect();
        actions.insert(action.clone(), cells);
    }
    Ok(RunResult { seed, actions })
}

/// Shared progress counter (opaque).
#[derive(Debug)]
pub struct ProgressHandle(Progress);

/// Runs `opts.runs` repetitions with seeds `seed, seed + 1, ...`.
pub async fn run_all(
    api: &Api,
    scenario: &Scenario,
    opts: &Options,
    mode_prefix: &str,
) -> Result<Vec<RunResult>, SimError> {
    let per_run =
        scenario.actions.len() as u64 * scenario.test_objects.len() as u64 * u64::from(opts.trials);
    let progress = Arc::new(ProgressHandle(Progress::new(
        per_run * u64::from(opts.runs.max(1)),
        opts.progress,
    )));
    let mut out = Vec::new();
    for r in 0..opts.runs.max(1) {
        let seed = opts.seed.wrapping_add(u64::from(r));
        let mode = format!("{mode_prefix}-{seed}");
        out.push(run_once(api, scenario, &mode, seed, opts, Arc::clone(&progress)).await?);
    }
    Ok(out)
}

/// Refuses a `--url` service that already holds models or robots unless
/// `allow_writes`: the simulator's models, selections and outcomes are
/// permanent there.
pub async fn check_target(api: &Api, allow_writes: bool) -> Result<(), SimError> {
    if allow_writes {
        return Ok(());
    }
    let models = api.get("/v1/models?include_retired=true&limit=1").await?;
    let has_models = models["items"].as_array().is_some_and(|m| !m.is_empty());
    let robots = api.get("/v1/robots").await?;
    let robot_list = robots.get("items").unwrap_or(&robots);
    let has_robots = robot_list.as_array().is_some_and(|r| !r.is_empty());
    if has_models || has_robots {
        return Err(SimError::Refused(api.base.clone()));
    }
    Ok(())
}

/// A running in-process service on a temporary database.
#[derive(Debug)]
pub struct Embedded {
    pub base: String,
    _dir: tempfile::TempDir,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    task: Option<tokio::task::JoinHandle<std::io::Result<()>>>,
}

impl Embedded {
    /// Starts the service on a fresh temporary database (on a RAM-backed
    /// folder when the system has one, since durability is moot here).
    pub async fn start(ontology: Option<PathBuf>) -> Result<Embedded, SimError> {
        let shm = std::path::Path::new("/dev/shm");
        let dir = if shm.is_dir() {
            tempfile::tempdir_in(shm)
        } else {
            tempfile::tempdir()
        }
        .map_err(|e| SimError::Embedded(format!("no temporary folder: {e}")))?;
        let mut config =
            ServeConfig::for_database(dir.path().join("simulate.db").display().to_string());
        config.ontology = ontology;
        let app = app::build(config)
            .await
            .map_err(|e| SimError::Embedded(e.to_string()))?;
        let base = format!("http://{}", app.local_addr());
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let task = tokio::spawn(app.run(async {
            let _ = rx.await;
        }));
        Ok(Embedded {
            base,
            _dir: dir,
            stop: Some(tx),
            task: Some(task),
        })
    }

    pub async fn stop(mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        if let Some(task) = self.task.take() {
            let _ = task.await;
        }
    }
}

fn dash(o: &Option<String>) -> String {
    o.clone().unwrap_or_else(|| "/".to_string())
}

/// The results in the layout of the paper's Table II, each cell as
/// `simulated (paper)`, followed by a legend.
pub fn render_table(scenario: &Scenario, run: &RunResult) -> String {
    let objects = &scenario.test_objects;
    let mut out = String::new();
    let paper_of = |action: &str, object: &str| {
        scenario
            .actions
            .get(action)
            .and_then(|a| a.paper.get(object))
    };
    let beside = |sim: String, paper: Option<String>| match paper {
        Some(p) => format!("{sim} ({p})"),
        None => sim,
    };
    let mut rows: Vec<(String, &str, Vec<String>)> = Vec::new();
    rows.push(("Action".into(), "Object", objects.clone()));
    let first = run.actions.values().next();
    rows.push((
        String::new(),
        "|C_o|",
        objects
            .iter()
            .enumerate()
            .map(|(i, o)| {
                let sim = first
                    .and_then(|c| c.get(i))
                    .map_or("-".into(), |c| c.cluster_size.to_string());
                beside(
                    sim,
                    scenario.paper_cluster_sizes.get(o).map(ToString::to_string),
                )
            })
            .collect(),
    ));
    for (action, cells) in &run.actions {
        let paper = |c: &Cell| paper_of(action, &c.object);
        rows.push((
            capitalise(action),
            "#models",
            cells
                .iter()
                .map(|c| beside(c.models.to_string(), paper(c).map(|p| p.models.to_string())))
                .collect(),
        ));
        rows.push((
            String::new(),
            "o*",
            cells
                .iter()
                .map(|c| beside(dash(&c.o_star), paper(c).map(|p| dash(&p.o_star))))
                .collect(),
        ));
        rows.push((
            String::new(),
            "N+",
            cells
                .iter()
                .map(|c| beside(c.n_plus.to_string(), paper(c).map(|p| p.n_plus.to_string())))
                .collect(),
        ));
    }
    let mut widths = vec![0; objects.len()];
    for (_, _, cells) in &rows {
        for (w, c) in widths.iter_mut().zip(cells) {
            *w = (*w).max(c.chars().count());
        }
    }
    for (action, label, cells) in rows {
        let _ = write!(out, "{action:<7}| {label:<8}");
        for (c, width) in cells.iter().zip(&widths) {
            let _ = write!(out, "| {c:<width$} ");
        }
        out.push('\n');
    }
    let trials = first.and_then(|c| c.first()).map_or(0, |c| c.trials);
    let _ = writeln!(
        out,
        "Each cell: simulated (the paper's Table II). |C_o|: models in the object's cluster; \
         #models: distinct models executed; o*: the model whose posterior mean met tau at the end; \
         '/': none did, so a new model is needed; N+: successes out of {trials} trials (the paper's out of 10)."
    );
    out
}

fn capitalise(s: &str) -> String {
    let mut c = s.chars();
    match c.next() {
        Some(f) => f.to_uppercase().chain(c).collect(),
        None => String::new(),
    }
}

/// Per cell, the share of runs whose o* equals the paper's, and whose
/// "some model generalises" agrees with the paper's (o* versus '/').
pub fn agreement(scenario: &Scenario, runs: &[RunResult]) -> BTreeMap<String, Vec<(f64, f64)>> {
    let mut out = BTreeMap::new();
    for (action, a) in &scenario.actions {
        let mut cells = Vec::new();
        for (i, object) in scenario.test_objects.iter().enumerate() {
            let paper = a.paper.get(object);
            let (mut same, mut same_kind, mut n) = (0, 0, 0);
            for run in runs {
                if let (Some(cell), Some(p)) =
                    (run.actions.get(action).and_then(|c| c.get(i)), paper)
                {
                    n += 1;
                    if cell.o_star == p.o_star {
                        same += 1;
                    }
                    if cell.o_star.is_some() == p.o_star.is_some() {
                        same_kind += 1;
                    }
                }
            }
            let share = |k: i32| {
                if n == 0 {
                    0.0
                } else {
                    f64::from(k) / f64::from(n)
                }
            };
            cells.push((share(same), share(same_kind)));
        }
        out.insert(action.clone(), cells);
    }
    out
}

/// The agreement table printed after `--runs R`.
pub fn render_agreement(scenario: &Scenario, runs: &[RunResult]) -> String {
    let objects = &scenario.test_objects;
    let width = objects.iter().map(String::len).max().unwrap_or(6).max(10);
    let mut out = format!(
        "o* agreement with the paper over {} run(s) (same o* / same generalises-or-not):\n",
        runs.len()
    );
    let _ = write!(out, "{:<7}", "Action");
    for o in objects {
        let _ = write!(out, "| {o:<width$} ");
    }
    out.push('\n');
    for (action, cells) in agreement(scenario, runs) {
        let _ = write!(out, "{:<7}", capitalise(&action));
        for (same, kind) in cells {
            let text = format!("{:.0}%/{:.0}%", same * 100.0, kind * 100.0);
            let _ = write!(out, "| {text:<width$} ");
        }
        out.push('\n');
    }
    out
}

/// The results as CSV: one row per run, action and object.
pub fn to_csv(scenario: &Scenario, runs: &[RunResult]) -> String {
    let mut out = String::from(
        "run_seed,action,object,cluster_size,models_attempted,o_star,n_plus,trials,paper_cluster_size,paper_models,paper_o_star,paper_n_plus\n",
    );
    for run in runs {
        for (action, cells) in &run.actions {
            let paper = scenario.actions.get(action).map(|a| &a.paper);
            for c in cells {
                let p = paper.and_then(|p| p.get(&c.object));
                let _ = writeln!(
                    out,
                    "{},{},{},{},{},{},{},{},{},{},{},{}",
                    run.seed,
                    action,
                    c.object,
                    c.cluster_size,
                    c.models,
                    dash(&c.o_star),
                    c.n_plus,
                    c.trials,
                    scenario
                        .paper_cluster_sizes
                        .get(&c.object)
                        .map_or(String::new(), ToString::to_string),
                    p.map_or(String::new(), |p| p.models.to_string()),
                    p.map_or(String::new(), |p| dash(&p.o_star)),
                    p.map_or(String::new(), |p| p.n_plus.to_string()),
                );
            }
        }
    }
    out
}

/// The scenario bundled with the project.
pub const PAPER_SCENARIO: &str = include_str!("../../examples/paper-scenario.json");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bundled_scenario_parses_and_covers_every_cell() {
        let s = Scenario::parse(PAPER_SCENARIO).expect("valid");
        assert_eq!(s.test_objects.len(), 10);
        for (action, a) in &s.actions {
            for o in &s.test_objects {
                assert!(a.paper.contains_key(o), "{action}/{o} has a paper cell");
                assert!(
                    a.probabilities.contains_key(o),
                    "{action}/{o} has probabilities"
                );
            }
        }
        assert_eq!(s.probability("grasp", "Orange", "Apple"), 0.7);
        assert_eq!(s.probability("grasp", "Orange", "Mug"), 0.5);
    }

    #[test]
    fn invalid_scenarios_are_rejected() {
        assert!(Scenario::parse("{").is_err());
        let bad = PAPER_SCENARIO.replace("\"Apple\": 0.4", "\"Apple\": 1.4");
        let e = Scenario::parse(&bad).expect_err("out of range");
        assert!(e.to_string().contains("1.4"), "{e}");
    }

    #[test]
    fn pair_seeds_differ_and_are_stable() {
        assert_eq!(
            pair_seed(1, "grasp", "Orange"),
            pair_seed(1, "grasp", "Orange")
        );
        assert_ne!(
            pair_seed(1, "grasp", "Orange"),
            pair_seed(2, "grasp", "Orange")
        );
        assert_ne!(
            pair_seed(1, "grasp", "Orange"),
            pair_seed(1, "stow", "Orange")
        );
    }

    #[test]
    fn table_and_csv_layout() {
        let s = Scenario::parse(PAPER_SCENARIO).expect("valid");
        let cells: Vec<Cell> = s
            .test_objects
            .iter()
            .map(|o| Cell {
                object: o.clone(),
                cluster_size: 1,
                models: 1,
                o_star: (o == "Orange").then(|| "Apple".to_string()),
                n_plus: 7,
                trials: 10,
            })
            .collect();
        let run = RunResult {
            seed: 3,
            actions: BTreeMap::from([("grasp".to_string(), cells)]),
        };
        let table = render_table(&s, &run);
        assert!(table.contains("|C_o|"));
        assert!(table.contains("Grasp"));
        assert!(
            table
                .lines()
                .any(|l| l.contains("o*") && l.contains("Apple") && l.contains('/'))
        );
        // The paper's value sits beside each simulated one: Orange is
        // Apple/7 in both, Banana '/' in the paper and here.
        assert!(table.contains("Apple (Apple)"), "{table}");
        assert!(
            table.contains("7 (7)") && table.contains("7 (4)"),
            "{table}"
        );
        assert!(table.contains("/ (/)"), "{table}");
        assert!(table.contains("'/': none did"), "{table}");
        let csv = to_csv(&s, std::slice::from_ref(&run));
        assert_eq!(csv.lines().count(), 11);
        assert!(csv.contains("3,grasp,Orange,1,1,Apple,7,10,1,1,Apple,7"));
        let agree = agreement(&s, &[run]);
        // Banana: paper '/', run '/': same; Orange: Apple/Apple: same.
        assert_eq!(agree["grasp"][0], (1.0, 1.0));
        assert_eq!(agree["grasp"][1], (1.0, 1.0));
        // Strawberry: paper Apple, run '/'.
        assert_eq!(agree["grasp"][2], (0.0, 0.0));
    }
}
