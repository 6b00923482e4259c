//! `suitgraph evaluate`: compares selection policies by simulation, in
//! process and with no service: each case is one object's cluster C_o,
//! replayed for T trials under each policy the way a fleet would run it
//! (select, execute with the chosen candidate's true success probability,
//! record the outcome in that pair's counts).
//!
//! Each (run, action, object) draws from its own RNG seeded from the run
//! seed, the same for every policy, so a seed reproduces the whole report
//! and the policies face the same true probabilities in each run.

use std::fmt::Write as _;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::Distribution;
use serde::Serialize;
use thiserror::Error;

use crate::ontology::{ClassSet, LookupError, Taxonomy};
use crate::suitability::{
    BetaParams, Candidate, Counts, Hyperparameters, Policy, PolicySelection, SuitabilityError,
    SuitabilityState, best_generalising,
};
use crate::tools::simulate::{Api, Scenario, SimError, encode, pair_seed};

#[derive(Debug, Error)]
pub enum EvaluateError {
    #[error("{0}")]
    Suitability(#[from] SuitabilityError),
    #[error("scenario class: {0}")]
    Lookup(#[from] LookupError),
    #[error("{0}")]
    Input(String),
    #[error("{0}")]
    Service(#[from] SimError),
    #[error("database {path}: {detail}")]
    Database { path: String, detail: String },
}

/// The true success probability of a candidate on the case's object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Truth {
    /// Known, as a scenario file gives it.
    Fixed(f64),
    /// Unknown but learned: each run draws it from this posterior.
    Posterior(BetaParams),
}

/// One member of C_o.
#[derive(Debug, Clone, PartialEq)]
pub struct Arm {
    pub class: String,
    /// s(o, õ), in (0, 1].
    pub similarity: f64,
    pub truth: Truth,
}

/// One object's cluster under one action.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    pub action: String,
    pub object: String,
    pub arms: Vec<Arm>,
    pub hyper: Hyperparameters,
    /// The paper's Table II o* for this cell (`Some(None)` is its '/'), if
    /// the scenario records one.
    pub paper_o_star: Option<Option<String>>,
}

/// The cases of a scenario file: its explicit clusters when it has them,
/// else each test object's C_o in `taxonomy` over the training classes.
pub fn cases_from_scenario(
    scenario: &Scenario,
    taxonomy: Option<&Taxonomy>,
    hyper: Hyperparameters,
) -> Result<Vec<Case>, EvaluateError> {
    let mut out = Vec::new();
    for (action, a) in &scenario.actions {
        for object in &scenario.test_objects {
            let members: Vec<(String, f64)> = if scenario.clusters.is_empty() {
                let t = taxonomy.ok_or_else(|| {
                    EvaluateError::Input(
                        "the scenario has no explicit clusters and no ontology was given".into(),
                    )
                })?;
                let models = scenario
                    .training
                    .iter()
                    .map(|c| t.lookup(c))
                    .collect::<Result<Vec<_>, _>>()?;
                t.cluster(t.lookup(object)?, &ClassSet::new(models))
                    .into_iter()
                    .map(|m| (t.name(m.class).to_string(), m.similarity))
                    .collect()
            } else {
                scenario
                    .clusters
                    .get(object)
                    .map(|row| row.iter().map(|(k, &s)| (k.clone(), s)).collect())
                    .unwrap_or_default()
            };
            let arms = members
                .into_iter()
                .map(|(class, similarity)| Arm {
                    truth: Truth::Fixed(scenario.probability(action, object, &class)),
                    class,
                    similarity,
                })
                .collect();
            out.push(Case {
                action: action.clone(),
                object: object.clone(),
                arms,
                hyper,
                paper_o_star: a.paper.get(object).map(|p| p.o_star.clone()),
            });
        }
    }
    Ok(out)
}

fn unexpected(path: &str, detail: impl Into<String>) -> EvaluateError {
    EvaluateError::Service(SimError::Response {
        path: path.to_string(),
        detail: detail.into(),
    })
}

fn number(v: &serde_json::Value, path: &str, key: &str) -> Result<f64, EvaluateError> {
    v[key]
        .as_f64()
        .ok_or_else(|| unexpected(path, format!("no number '{key}' in {v}")))
}

/// The action's hyperparameters, from `GET /v1/actions/{action}`.
async fn service_hyper(api: &Api, action: &str) -> Result<Hyperparameters, EvaluateError> {
    let path = format!("/v1/actions/{}", encode(action));
    let a = api.get(&path).await?;
    let samples = a["samples"]
        .as_u64()
        .ok_or_else(|| unexpected(&path, "no 'samples'"))?;
    let posterior = a["posterior"]
        .as_str()
        .ok_or_else(|| unexpected(&path, "no 'posterior'"))?
        .parse()?;
    Ok(Hyperparameters::new(
        number(&a, &path, "alpha0")?,
        number(&a, &path, "beta0")?,
        number(&a, &path, "tau")?,
        samples,
        posterior,
    )?)
}

/// The most pages of `GET /v1/models` read: a million models.
const MAX_MODEL_PAGES: usize = 1000;

/// The actions with an active model under `mode`, from `GET /v1/models`
/// (`GET /v1/actions` lists only actions with stored hyperparameters).
async fn service_actions(api: &Api, mode: &str) -> Result<Vec<String>, EvaluateError> {
    let mut actions = std::collections::BTreeSet::new();
    let mut cursor: Option<String> = None;
    for _ in 0..MAX_MODEL_PAGES {
        let mut path = format!("/v1/models?mode={}&limit=1000", encode(mode));
        if let Some(c) = &cursor {
            let _ = write!(path, "&cursor={}", encode(c));
        }
        let page = api.get(&path).await?;
        let items = page["items"]
            .as_array()
            .ok_or_else(|| unexpected(&path, "no 'items'"))?;
        actions.extend(
            items
                .iter()
                .filter_map(|m| m["action"].as_str().map(str::to_string)),
        );
        match page["next_cursor"].as_str() {
            Some(c) => cursor = Some(c.to_string()),
            None => return Ok(actions.into_iter().collect()),
        }
    }
    Err(unexpected(
        "/v1/models",
        format!("more than {MAX_MODEL_PAGES} pages of models"),
    ))
}

/// The fleet's own cases, read through a service's read-only endpoints:
/// every object class with experience under `mode` (`GET /v1/suitability`)
/// that has no model of its own and a non-empty C_o, with the similarities
/// the service computes and, as each candidate's truth, its learned Beta
/// posterior. `actions` empty means every action with a model under `mode`.
pub async fn cases_from_service(
    api: &Api,
    actions: &[String],
    mode: &str,
) -> Result<Vec<Case>, EvaluateError> {
    let actions = if actions.is_empty() {
        service_actions(api, mode).await?
    } else {
        actions.to_vec()
    };
    let mut out = Vec::new();
    for action in &actions {
        let hyper = service_hyper(api, action).await?;
        let path = format!(
            "/v1/suitability?action={}&mode={}",
            encode(action),
            encode(mode)
        );
        let suit = api.get(&path).await?;
        let objects = suit["objects"]
            .as_array()
            .ok_or_else(|| unexpected(&path, "no 'objects'"))?;
        for o in objects {
            let candidates = o["candidates"].as_array().map_or(&[][..], Vec::as_slice);
            if !o["own_model"].is_null() || candidates.is_empty() {
                // A class with its own model never consults a policy.
                continue;
            }
            let name = |c: &serde_json::Value| -> Option<String> {
                c["object_class"]["name"].as_str().map(str::to_string)
            };
            let mut arms = Vec::with_capacity(candidates.len());
            for c in candidates {
                let class = name(c).ok_or_else(|| unexpected(&path, "a candidate has no name"))?;
                let beta = BetaParams::new(number(c, &path, "alpha")?, number(c, &path, "beta")?)?;
                arms.push(Arm {
                    class,
                    similarity: number(c, &path, "similarity")?,
                    truth: Truth::Posterior(beta),
                });
            }
            // Local names key the candidates; two equal ones fall back to IRIs.
            let mut names: Vec<&str> = arms.iter().map(|a| a.class.as_str()).collect();
            names.sort_unstable();
            if names.windows(2).any(|w| w[0] == w[1]) {
                for (arm, c) in arms.iter_mut().zip(candidates) {
                    if let Some(iri) = c["object_class"]["iri"].as_str() {
                        arm.class = iri.to_string();
                    }
                }
            }
            out.push(Case {
                action: action.clone(),
                object: name(o).unwrap_or_default(),
                arms,
                hyper,
                paper_o_star: None,
            });
        }
    }
    Ok(out)
}

/// The fleet's own cases from an SQLite database file, read through the
/// store's interface and the service's read-only suitability view: the same
/// cases as [`cases_from_service`] on a service serving that file (every
/// object class with experience under `mode`, without a model of its own,
/// with a non-empty C_o; each candidate's truth its learned posterior).
///
/// The file must exist (a new empty database would only say "no cases").
/// It is opened as `serve` opens it, so a database from an older version
/// gets its pending migrations; nothing else is written, and without a
/// stored ontology nothing is installed: that is an error.
pub async fn cases_from_database(
    path: &std::path::Path,
    actions: &[String],
    mode: &str,
) -> Result<Vec<Case>, EvaluateError> {
    use std::sync::Arc;

    use crate::catalog::{ActiveOntology, Catalog, Knowledge};
    use crate::service::Service;
    use crate::service::ontology::stored_format;
    use crate::store::{CatalogStore, SqliteStore, Store, WriterConfig};

    let shown = path.display().to_string();
    let fail = |detail: String| EvaluateError::Database {
        path: shown.clone(),
        detail,
    };
    if !path.is_file() {
        return Err(fail("no such file".into()));
    }
    let store = SqliteStore::connect(&shown, WriterConfig::default())
        .await
        .map_err(|e| fail(e.to_string()))?;
    let source = store
        .catalog_source()
        .await
        .map_err(|e| fail(e.to_string()))?;
    let Some(stored) = source.ontology else {
        store.close().await;
        return Err(fail(
            "it holds no ontology, so no cluster can be formed".into(),
        ));
    };
    let format = stored_format(&stored.record.format);
    let loaded = crate::ontology::load(&stored.source, format, &crate::ontology::Limits::default())
        .map_err(|e| fail(format!("its active ontology does not load: {e}")))?;
    let catalog = Catalog::new(
        Arc::new(ActiveOntology {
            record: stored.record,
            taxonomy: loaded.taxonomy,
            // The evaluation reports no outcome.
            carried: Default::default(),
        }),
        source.models,
        source.actions,
        source.lineages,
    );
    let actions: Vec<String> = if actions.is_empty() {
        let every: std::collections::BTreeSet<&str> = catalog
            .groups()
            .filter(|(_, m, _)| *m == mode)
            .map(|(a, _, _)| a)
            .collect();
        every.into_iter().map(str::to_string).collect()
    } else {
        actions.to_vec()
    };
    let store: Arc<dyn Store> = Arc::new(store);
    let service = Service::new(Arc::clone(&store), Arc::new(Knowledge::new(catalog)));
    let mut out = Vec::new();
    let mut result = Ok(());
    for action in &actions {
        let view = match service
            .suitability(action.clone(), mode.to_string(), None, false)
            .await
        {
            Ok(v) => v,
            Err(e) => {
                result = Err(fail(e.to_string()));
                break;
            }
        };
        let t = view.catalog.taxonomy();
        let hyper = view.catalog.hyper(action);
        for standing in &view.objects {
            if standing.own_model.is_some() || standing.candidates.is_empty() {
                // A class with its own model never consults a policy.
                continue;
            }
            let mut arms: Vec<Arm> = standing
                .candidates
                .iter()
                .map(|c| Arm {
                    class: t.name(c.assessed.member.class).to_string(),
                    similarity: c.assessed.member.similarity,
                    truth: Truth::Posterior(c.assessed.beta),
                })
                .collect();
            // Local names key the candidates; two equal ones fall back to
            // IRIs, as in `cases_from_service`.
            let mut names: Vec<&str> = arms.iter().map(|a| a.class.as_str()).collect();
            names.sort_unstable();
            if names.windows(2).any(|w| w[0] == w[1]) {
                for (arm, c) in arms.iter_mut().zip(&standing.candidates) {
                    arm.class = t.iri(c.assessed.member.class).to_string();
                }
            }
            out.push(Case {
                action: action.clone(),
                object: t.name(standing.object).to_string(),
                arms,
                hyper,
                paper_o_star: None,
            });
        }
    }
    store.close().await;
    result.map(|()| out)
}

/// What an evaluation needs besides its cases.
#[derive(Debug, Clone)]
pub struct Options {
    pub policies: Vec<Policy>,
    pub trials: u32,
    pub runs: u32,
    pub seed: u64,
    /// Show progress on stderr.
    pub progress: bool,
}

/// The trials at the end over which "best chosen lately" is measured.
pub const LAST: u32 = 10;

/// The share of runs an interval holds.
pub const INTERVAL: f64 = 0.9;

/// One case run once under one policy.
#[derive(Debug, Clone, PartialEq)]
struct CaseRun {
    failures: u32,
    /// Sum over trials of p_best - p_chosen: the expected failures beyond
    /// the oracle's, free of the outcome noise.
    regret: f64,
    /// Expected failures of always choosing the best: T (1 - p_best).
    oracle_failures: f64,
    best_last: u32,
    best_all: u32,
    /// Trials that had a candidate to choose.
    chosen_trials: u32,
    o_star: Option<String>,
}

fn run_case(
    case: &Case,
    policy: &Policy,
    trials: u32,
    seed: u64,
    cumulative: &mut [f64],
) -> Result<CaseRun, SuitabilityError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let p: Vec<f64> =
        case.arms
            .iter()
            .map(|a| match a.truth {
                Truth::Fixed(p) => p,
                Truth::Posterior(b) => rand_distr::Beta::new(b.alpha(), b.beta())
                    .map_or(b.mean(), |d| d.sample(&mut rng)),
            })
            .collect();
    let mut run = CaseRun {
        failures: 0,
        regret: 0.0,
        oracle_failures: 0.0,
        best_last: 0,
        best_all: 0,
        chosen_trials: 0,
        o_star: None,
    };
    if case.arms.is_empty() {
        return Ok(run);
    }
    let best = p.iter().copied().fold(0.0, f64::max);
    let mut counts = vec![Counts::default(); case.arms.len()];
    let mut state = SuitabilityState::default();
    let mut candidates: Vec<Candidate<'_>> = Vec::with_capacity(case.arms.len());
    for t in 0..trials {
        candidates.clear();
        candidates.extend(case.arms.iter().zip(&counts).map(|(a, &c)| Candidate {
            key: &a.class,
            similarity: a.similarity,
            beta: case.hyper.posterior(c),
            eligible: true,
        }));
        let i = match policy.select(&state, &candidates, &case.hyper, &mut rng)? {
            PolicySelection::Paper(s) => {
                state = s.next;
                s.chosen
            }
            PolicySelection::Thompson(s) => s.chosen,
        };
        if rng.random::<f64>() < p[i] {
            counts[i].successes += 1;
        } else {
            counts[i].failures += 1;
            run.failures += 1;
        }
        run.regret += best - p[i];
        run.chosen_trials += 1;
        if p[i] >= best {
            run.best_all += 1;
            if t + LAST.min(trials) >= trials {
                run.best_last += 1;
            }
        }
        if let Some(c) = cumulative.get_mut(t as usize) {
            *c += run.regret;
        }
    }
    run.oracle_failures = f64::from(trials) * (1.0 - best);
    let betas: Vec<BetaParams> = counts.iter().map(|&c| case.hyper.posterior(c)).collect();
    run.o_star = best_generalising(&betas, case.hyper.tau()).map(|i| case.arms[i].class.clone());
    Ok(run)
}

/// A mean over the runs with the interval holding the middle 90% of them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stat {
    pub mean: f64,
    /// The 5% quantile of the per-run values.
    pub lo: f64,
    /// The 95% quantile of the per-run values.
    pub hi: f64,
}

impl Stat {
    fn of(mut values: Vec<f64>) -> Stat {
        if values.is_empty() {
            return Stat {
                mean: 0.0,
                lo: 0.0,
                hi: 0.0,
            };
        }
        values.sort_by(f64::total_cmp);
        let mean = values.iter().sum::<f64>() / values.len() as f64;
        let tail = (1.0 - INTERVAL) / 2.0;
        Stat {
            mean,
            lo: quantile(&values, tail),
            hi: quantile(&values, 1.0 - tail),
        }
    }
}

/// Linear interpolation between order statistics of sorted `v`.
fn quantile(v: &[f64], q: f64) -> f64 {
    let pos = q * (v.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    let frac = pos - pos.floor();
    v[lo] + (v[hi.min(v.len() - 1)] - v[lo]) * frac
}

/// The figures of one case, or of all cases together, under one policy.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    pub failures: Stat,
    /// Expected failures beyond the oracle's (see [`Metrics::oracle_failures`]).
    pub regret: Stat,
    /// Expected failures of always choosing the truly best candidate.
    pub oracle_failures: Stat,
    /// Share of the last [`LAST`] trials that chose a truly best candidate.
    pub best_share_last: Stat,
    /// Share of all trials that chose a truly best candidate.
    pub best_share: Stat,
}

impl Metrics {
    fn of(runs: &[CaseRun], trials: u32) -> Metrics {
        let last = f64::from(LAST.min(trials));
        let share = |k: u32, n: f64| if n > 0.0 { f64::from(k) / n } else { 0.0 };
        let stat = |f: &dyn Fn(&CaseRun) -> f64| Stat::of(runs.iter().map(f).collect());
        Metrics {
            failures: stat(&|r| f64::from(r.failures)),
            regret: stat(&|r| r.regret),
            oracle_failures: stat(&|r| r.oracle_failures),
            best_share_last: stat(&|r| {
                let n = if r.chosen_trials == 0 { 0.0 } else { last };
                share(r.best_last, n)
            }),
            best_share: stat(&|r| share(r.best_all, f64::from(r.chosen_trials))),
        }
    }
}

/// One case under one policy.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseReport {
    pub action: String,
    pub object: String,
    /// |C_o|.
    pub candidates: usize,
    #[serde(flatten)]
    pub metrics: Metrics,
    /// The paper's o* ('/' is null), when the scenario records it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub paper_o_star: Option<Option<String>>,
    /// Share of runs whose o* after the last trial equals the paper's.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub same_o_star: Option<f64>,
    /// Share of runs that agree with the paper on whether some model
    /// generalises (o* versus '/').
    #[serde(skip_serializing_if = "Option::is_none")]
    pub same_generalises: Option<f64>,
}

/// Everything about one policy.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PolicyReport {
    pub policy: String,
    pub cases: Vec<CaseReport>,
    /// All cases of a run together: failures and regret summed, shares pooled.
    pub total: Metrics,
    /// Per trial t (from 1), the mean over runs of the regret summed over
    /// the cases up to t.
    pub mean_cumulative_regret: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub trials: u32,
    pub runs: u32,
    pub seed: u64,
    /// The share of runs each interval holds.
    pub interval: f64,
    pub policies: Vec<PolicyReport>,
}

impl Report {
    pub fn policy(&self, name: &str) -> Option<&PolicyReport> {
        self.policies.iter().find(|p| p.policy == name)
    }
}

impl PolicyReport {
    pub fn case(&self, action: &str, object: &str) -> Option<&CaseReport> {
        self.cases
            .iter()
            .find(|c| c.action == action && c.object == object)
    }
}

/// Runs every case `opts.runs` times under every policy.
pub fn evaluate(cases: &[Case], opts: &Options) -> Result<Report, EvaluateError> {
    if cases.is_empty() {
        return Err(EvaluateError::Input("there is nothing to evaluate".into()));
    }
    if opts.policies.is_empty() {
        return Err(EvaluateError::Input("no policy to evaluate".into()));
    }
    let (trials, runs) = (opts.trials.max(1), opts.runs.max(1));
    let mut policies = Vec::with_capacity(opts.policies.len());
    for policy in &opts.policies {
        let mut per_case: Vec<Vec<CaseRun>> = vec![Vec::with_capacity(runs as usize); cases.len()];
        let mut cumulative = vec![0.0; trials as usize];
        let mut totals = Vec::with_capacity(runs as usize);
        let step = (runs / 10).max(1);
        for r in 0..runs {
            let seed = opts.seed.wrapping_add(u64::from(r));
            let mut total = CaseRun {
                failures: 0,
                regret: 0.0,
                oracle_failures: 0.0,
                best_last: 0,
                best_all: 0,
                chosen_trials: 0,
                o_star: None,
            };
            let mut last_trials = 0;
            for (case, out) in cases.iter().zip(&mut per_case) {
                let run = run_case(
                    case,
                    policy,
                    trials,
                    pair_seed(seed, &case.action, &case.object),
                    &mut cumulative,
                )?;
                total.failures += run.failures;
                total.regret += run.regret;
                total.oracle_failures += run.oracle_failures;
                total.best_last += run.best_last;
                total.best_all += run.best_all;
                total.chosen_trials += run.chosen_trials;
                if run.chosen_trials > 0 {
                    last_trials += LAST.min(trials);
                }
                out.push(run);
            }
            totals.push((total, last_trials));
            if opts.progress && ((r + 1) % step == 0 || r + 1 == runs) {
                eprintln!("{policy}: {}/{runs} runs", r + 1);
            }
        }
        let cases_out = cases
            .iter()
            .zip(&per_case)
            .map(|(case, rs)| {
                let agree = |f: &dyn Fn(&Option<String>, &Option<String>) -> bool| {
                    case.paper_o_star.as_ref().map(|paper| {
                        rs.iter().filter(|r| f(&r.o_star, paper)).count() as f64 / rs.len() as f64
                    })
                };
                CaseReport {
                    action: case.action.clone(),
                    object: case.object.clone(),
                    candidates: case.arms.len(),
                    metrics: Metrics::of(rs, trials),
                    paper_o_star: case.paper_o_star.clone(),
                    same_o_star: agree(&|ours, paper| ours == paper),
                    same_generalises: agree(&|ours, paper| ours.is_some() == paper.is_some()),
                }
            })
            .collect();
        let total = total_metrics(&totals);
        for c in &mut cumulative {
            *c /= f64::from(runs);
        }
        policies.push(PolicyReport {
            policy: policy.to_string(),
            cases: cases_out,
            total,
            mean_cumulative_regret: cumulative,
        });
    }
    Ok(Report {
        trials,
        runs,
        seed: opts.seed,
        interval: INTERVAL,
        policies,
    })
}

fn total_metrics(totals: &[(CaseRun, u32)]) -> Metrics {
    let share = |k: u32, n: u32| {
        if n > 0 {
            f64::from(k) / f64::from(n)
        } else {
            0.0
        }
    };
    let stat = |f: &dyn Fn(&(CaseRun, u32)) -> f64| Stat::of(totals.iter().map(f).collect());
    Metrics {
        failures: stat(&|(r, _)| f64::from(r.failures)),
        regret: stat(&|(r, _)| r.regret),
        oracle_failures: stat(&|(r, _)| r.oracle_failures),
        best_share_last: stat(&|(r, n)| share(r.best_last, *n)),
        best_share: stat(&|(r, _)| share(r.best_all, r.chosen_trials)),
    }
}

fn count(s: &Stat) -> String {
    format!("{:.1} [{:.0}, {:.0}]", s.mean, s.lo, s.hi)
}

fn percent(s: &Stat) -> String {
    format!(
        "{:.0}% [{:.0}, {:.0}]",
        s.mean * 100.0,
        s.lo * 100.0,
        s.hi * 100.0
    )
}

/// The report as text tables, one per policy.
pub fn render_text(report: &Report) -> String {
    let mut out = format!(
        "{} run(s) x {} trial(s), seed {}; each figure is the mean over runs [the {:.0}% interval of the runs]\n",
        report.runs,
        report.trials,
        report.seed,
        report.interval * 100.0
    );
    let width = report
        .policies
        .iter()
        .flat_map(|p| &p.cases)
        .map(|c| c.action.len() + c.object.len() + 1)
        .max()
        .unwrap_or(5)
        .max(5);
    let last = LAST.min(report.trials);
    for p in &report.policies {
        let _ = writeln!(out, "\npolicy {}", p.policy);
        let _ = writeln!(
            out,
            "{:<width$} {:>3}  {:<18} {:<18} {:<18} {:<18} {:<18}",
            "case",
            "|C|",
            "failures",
            "regret",
            "oracle failures",
            format!("best, last {last}"),
            "best, overall"
        );
        let row = |out: &mut String, name: &str, n: String, m: &Metrics| {
            let _ = writeln!(
                out,
                "{name:<width$} {n:>3}  {:<18} {:<18} {:<18} {:<18} {:<18}",
                count(&m.failures),
                count(&m.regret),
                count(&m.oracle_failures),
                percent(&m.best_share_last),
                percent(&m.best_share),
            );
        };
        for c in &p.cases {
            let name = format!("{}/{}", c.action, c.object);
            row(&mut out, &name, c.candidates.to_string(), &c.metrics);
        }
        if p.cases.len() > 1 {
            row(&mut out, "total", String::new(), &p.total);
        }
        let paper: Vec<&CaseReport> = p
            .cases
            .iter()
            .filter(|c| c.paper_o_star.is_some())
            .collect();
        if !paper.is_empty() {
            let mean = |f: &dyn Fn(&CaseReport) -> Option<f64>| {
                paper.iter().filter_map(|c| f(c)).sum::<f64>() / paper.len() as f64
            };
            let _ = writeln!(
                out,
                "o* after the last trial agrees with the paper's Table II in {:.0}% of cells x runs (generalises or not: {:.0}%)",
                mean(&|c| c.same_o_star) * 100.0,
                mean(&|c| c.same_generalises) * 100.0
            );
        }
    }
    out
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A round number >= `max`, so the axis ends on a labelled tick.
fn nice_ceiling(max: f64) -> f64 {
    if !(max.is_finite() && max > 0.0) {
        return 1.0;
    }
    let magnitude = 10f64.powf(max.log10().floor());
    for m in [1.0, 2.0, 2.5, 5.0, 10.0] {
        if m * magnitude >= max {
            return m * magnitude;
        }
    }
    10.0 * magnitude
}

/// Mean cumulative regret against trials, a line per policy.
pub fn render_svg(report: &Report) -> String {
    const COLOURS: [&str; 6] = [
        "#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
    ];
    let (w, h) = (720.0, 440.0);
    let (left, right, top, bottom) = (70.0, 20.0, 30.0, 50.0);
    let (pw, ph) = (w - left - right, h - top - bottom);
    let trials = f64::from(report.trials.max(1));
    let ymax = nice_ceiling(
        report
            .policies
            .iter()
            .filter_map(|p| p.mean_cumulative_regret.last().copied())
            .fold(0.0, f64::max),
    );
    let x = |t: f64| left + pw * t / trials;
    let y = |v: f64| top + ph * (1.0 - v / ymax);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
    );
    let _ = writeln!(
        s,
        "<text x=\"{}\" y=\"18\" text-anchor=\"middle\" font-size=\"14\">Mean cumulative regret over {} run(s)</text>",
        left + pw / 2.0,
        report.runs
    );
    // Grid and ticks first, so the axes are drawn over the grid.
    for k in 0..=5 {
        let f = f64::from(k) / 5.0;
        // Rounded so the file has no 101.99999999999999.
        let (tx, ty) = (
            (x(trials * f) * 100.0).round() / 100.0,
            (y(ymax * f) * 100.0).round() / 100.0,
        );
        let _ = writeln!(
            s,
            "<line x1=\"{tx}\" y1=\"{}\" x2=\"{tx}\" y2=\"{}\" stroke=\"black\"/><text x=\"{tx}\" y=\"{}\" text-anchor=\"middle\">{}</text>",
            top + ph,
            top + ph + 5.0,
            top + ph + 18.0,
            (trials * f).round()
        );
        let _ = writeln!(
            s,
            "<line x1=\"{}\" y1=\"{ty}\" x2=\"{}\" y2=\"{ty}\" stroke=\"#ddd\"/><text x=\"{}\" y=\"{}\" text-anchor=\"end\">{}</text>",
            left,
            left + pw,
            left - 6.0,
            ty + 4.0,
            format_tick(ymax * f)
        );
    }
    let _ = writeln!(
        s,
        "<path d=\"M{left},{top} V{} H{}\" stroke=\"black\" fill=\"none\"/>",
        top + ph,
        left + pw
    );
    let _ = writeln!(
        s,
        "<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">trials</text>",
        left + pw / 2.0,
        h - 12.0
    );
    let _ = writeln!(
        s,
        "<text transform=\"translate(18,{}) rotate(-90)\" text-anchor=\"middle\">regret (expected failures beyond the oracle's)</text>",
        top + ph / 2.0
    );
    for (i, p) in report.policies.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let mut points = format!("{},{}", x(0.0), y(0.0));
        for (t, v) in p.mean_cumulative_regret.iter().enumerate() {
            let _ = write!(points, " {:.2},{:.2}", x(t as f64 + 1.0), y(*v));
        }
        let _ = writeln!(
            s,
            "<polyline points=\"{points}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"2\"/>"
        );
        let ly = top + 12.0 + 18.0 * i as f64;
        let _ = writeln!(
            s,
            "<line x1=\"{}\" y1=\"{ly}\" x2=\"{}\" y2=\"{ly}\" stroke=\"{colour}\" stroke-width=\"2\"/><text x=\"{}\" y=\"{}\">{}</text>",
            left + 12.0,
            left + 36.0,
            left + 42.0,
            ly + 4.0,
            xml_escape(&p.policy)
        );
    }
    s.push_str("</svg>\n");
    s
}

fn format_tick(v: f64) -> String {
    if v.fract() == 0.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.2}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case(arms: &[(&str, f64, f64)]) -> Case {
        Case {
            action: "reuse".into(),
            object: "O".into(),
            arms: arms
                .iter()
                .map(|&(c, s, p)| Arm {
                    class: c.into(),
                    similarity: s,
                    truth: Truth::Fixed(p),
                })
                .collect(),
            hyper: Hyperparameters::default(),
            paper_o_star: None,
        }
    }

    fn opts(policies: &str, trials: u32, runs: u32) -> Options {
        Options {
            policies: policies
                .split(',')
                .map(|p| p.parse().expect("policy"))
                .collect(),
            trials,
            runs,
            seed: 7,
            progress: false,
        }
    }

    #[test]
    fn a_sure_thing_has_no_regret_and_every_choice_is_best() {
        let c = [case(&[("A", 0.5, 1.0)])];
        let r = evaluate(&c, &opts("paper,thompson", 20, 5)).expect("evaluates");
        for p in &r.policies {
            let m = &p.cases[0].metrics;
            assert_eq!(m.failures.mean, 0.0);
            assert_eq!(m.regret.hi, 0.0);
            assert_eq!(m.best_share.lo, 1.0);
            assert_eq!(m.best_share_last.mean, 1.0);
            assert_eq!(p.mean_cumulative_regret, vec![0.0; 20]);
        }
    }

    #[test]
    fn regret_counts_the_gap_of_every_worse_choice() {
        // One run, Thompson with w = 0: regret is 0.5 per worse choice.
        let c = [case(&[("A", 0.5, 1.0), ("B", 0.5, 0.5)])];
        let r = evaluate(&c, &opts("thompson:w=0", 30, 1)).expect("evaluates");
        let m = &r.policies[0].cases[0].metrics;
        let worse = 30.0 * (1.0 - m.best_share.mean);
        assert!((m.regret.mean - 0.5 * worse).abs() < 1e-9, "{m:?}");
        assert_eq!(m.oracle_failures.mean, 0.0);
        let curve = &r.policies[0].mean_cumulative_regret;
        assert!(curve.windows(2).all(|w| w[0] <= w[1]));
        assert!((curve[29] - m.regret.mean).abs() < 1e-9);
    }

    #[test]
    fn a_seed_reproduces_the_report_and_another_changes_it() {
        let c = [case(&[("A", 0.7, 0.8), ("B", 0.9, 0.5)])];
        let a = evaluate(&c, &opts("paper,thompson", 15, 4)).expect("evaluates");
        assert_eq!(
            a,
            evaluate(&c, &opts("paper,thompson", 15, 4)).expect("again")
        );
        let mut other = opts("paper,thompson", 15, 4);
        other.seed = 8;
        assert_ne!(a, evaluate(&c, &other).expect("evaluates"));
    }

    #[test]
    fn empty_clusters_are_reported_and_nothing_is_refused() {
        let c = [case(&[])];
        let r = evaluate(&c, &opts("paper", 5, 2)).expect("evaluates");
        assert_eq!(r.policies[0].cases[0].candidates, 0);
        assert_eq!(r.policies[0].total.failures.mean, 0.0);
        assert!(evaluate(&[], &opts("paper", 5, 2)).is_err());
        let mut none = opts("paper", 5, 2);
        none.policies.clear();
        assert!(evaluate(&c, &none).is_err());
    }

    #[test]
    fn stats_hold_the_middle_ninety_percent() {
        let s = Stat::of((0..=100).map(f64::from).collect());
        assert!((s.mean - 50.0).abs() < 1e-9, "{s:?}");
        assert!(
            (s.lo - 5.0).abs() < 1e-9 && (s.hi - 95.0).abs() < 1e-9,
            "{s:?}"
        );
        let one = Stat::of(vec![3.0]);
        assert_eq!((one.lo, one.hi), (3.0, 3.0));
    }

    #[test]
    fn text_and_svg_show_every_policy() {
        let c = [case(&[("A", 0.7, 0.8), ("B", 0.9, 0.5)])];
        let r = evaluate(&c, &opts("paper,thompson:w=0.5", 12, 3)).expect("evaluates");
        let text = render_text(&r);
        assert!(text.contains("policy paper") && text.contains("policy thompson:w=0.5"));
        assert!(text.contains("best, last 10"));
        let svg = render_svg(&r);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<polyline").count(), 2);
        assert!(svg.contains(">thompson:w=0.5<") && svg.contains(">trials<"));
        // A line of 12 trials has its origin and 12 points.
        let line = svg
            .lines()
            .find(|l| l.starts_with("<polyline"))
            .expect("a line");
        assert_eq!(line.matches(',').count(), 13);
        assert_eq!(nice_ceiling(37.0), 50.0);
        assert_eq!(nice_ceiling(0.0), 1.0);
    }
}
