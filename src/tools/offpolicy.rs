//! `suitgraph evaluate --from-log`: off-policy evaluation of a selection
//! policy from a fleet's logged selections and outcomes alone (issue 20).
//!
//! Each logged selection that generalised and got an outcome is one round:
//! the candidates it chose from (their Betas, similarities, P_t), its
//! choice, the propensity of that choice under the logging policy, and the
//! outcome. The estimand, the estimators and their intervals are defined in
//! docs/off-policy.md: the target's expected success rate had it made the
//! logged decisions, from what the fleet knew at each of them.

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::api::export::{LoggedCandidate, logged_candidates};
use crate::store::ExportRow;
use crate::suitability::{
    BetaParams, Candidate, Hyperparameters, Policy, PolicyKind, SuitabilityError, SuitabilityState,
    of_policy,
};

#[derive(Debug, Error)]
pub enum OffPolicyError {
    #[error("{0}")]
    Suitability(#[from] SuitabilityError),
    #[error("export line {line}: {detail}")]
    Line { line: usize, detail: String },
    #[error("{0}")]
    Source(String),
    #[error(
        "no round to evaluate: the log has no generalised selection with an outcome and a recorded propensity{0}"
    )]
    Empty(String),
}

/// The 97.5% quantile of the standard normal: 95% two-sided intervals.
const Z95: f64 = 1.959_963_984_540_054;

/// A logging propensity below this counts as no support: the logging
/// policy takes that choice less than once in a thousand decisions, so the
/// log holds (next to) no outcome of it.
pub const SUPPORT_FLOOR: f64 = 1e-3;

/// Mean unsupported target mass above which the report warns.
const UNSUPPORTED_WARNING: f64 = 0.01;

/// One logged decision with its outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct Round {
    pub outcome_id: i64,
    pub selection_id: i64,
    pub action: String,
    pub mode: String,
    pub object_class: String,
    /// The logging policy, in its text form.
    pub policy: String,
    pub propensity: f64,
    pub propensity_method: String,
    pub candidates: Vec<LoggedCandidate>,
    /// Index into `candidates` of the logged choice.
    pub chosen: usize,
    pub success: bool,
}

/// Logged outcomes that are not rounds, by reason.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Skipped {
    /// Reported without a selection.
    pub without_selection: u64,
    /// The object's own model, or no model: no policy chose.
    pub not_generalised: u64,
    /// Selections stored before propensities were recorded.
    pub without_propensity: u64,
    /// A logged propensity of 0: a choice the log says cannot happen.
    pub zero_propensity: u64,
    /// The selection's candidates could not be read, or none is chosen.
    pub without_candidates: u64,
    /// Another action or mode than asked for.
    pub filtered_out: u64,
}

/// Which rounds to keep.
#[derive(Debug, Clone, Default)]
pub struct Filter {
    /// Only these actions; every action when empty.
    pub actions: Vec<String>,
    /// Only this mode.
    pub mode: Option<String>,
}

/// A log's rounds.
#[derive(Debug, Clone, Default)]
pub struct Log {
    pub rounds: Vec<Round>,
    pub skipped: Skipped,
}

/// The fields of one export line that a round uses.
#[derive(Debug, Deserialize)]
struct Line {
    outcome_id: i64,
    action: String,
    mode: String,
    object_class: String,
    success: bool,
    selection_id: Option<i64>,
    decision: Option<String>,
    policy: Option<String>,
    propensity: Option<f64>,
    propensity_method: Option<String>,
    candidates: Option<Vec<LoggedCandidate>>,
}

impl Log {
    /// From the JSON lines of `GET /v1/export?format=jsonl`.
    pub fn from_jsonl(text: &str, filter: &Filter) -> Result<Log, OffPolicyError> {
        let mut log = Log::default();
        for (i, l) in text.lines().enumerate() {
            if l.trim().is_empty() {
                continue;
            }
            let line: Line = serde_json::from_str(l).map_err(|e| OffPolicyError::Line {
                line: i + 1,
                detail: e.to_string(),
            })?;
            log.push(line, filter);
        }
        Ok(log)
    }

    /// From export rows read from a store.
    pub fn push_rows(&mut self, rows: &[ExportRow], filter: &Filter) {
        for r in rows {
            let line = Line {
                outcome_id: r.outcome_id,
                action: r.action.clone(),
                mode: r.mode.clone(),
                object_class: r.object_class.clone(),
                success: r.success,
                selection_id: r.selection_id,
                decision: r.decision.map(|d| d.as_str().to_string()),
                policy: r.policy.clone(),
                propensity: r.propensity,
                propensity_method: r.propensity_method.clone(),
                candidates: r.selection_response.as_deref().and_then(logged_candidates),
            };
            self.push(line, filter);
        }
    }

    fn push(&mut self, line: Line, filter: &Filter) {
        let s = &mut self.skipped;
        if !filter.actions.is_empty() && !filter.actions.contains(&line.action)
            || filter.mode.as_ref().is_some_and(|m| *m != line.mode)
        {
            s.filtered_out += 1;
            return;
        }
        let Some(selection_id) = line.selection_id else {
            s.without_selection += 1;
            return;
        };
        if line.decision.as_deref() != Some("generalised") {
            s.not_generalised += 1;
            return;
        }
        let (Some(propensity), Some(method)) = (line.propensity, line.propensity_method) else {
            s.without_propensity += 1;
            return;
        };
        let candidates = line.candidates.unwrap_or_default();
        let Some(chosen) = candidates.iter().position(|c| c.chosen) else {
            s.without_candidates += 1;
            return;
        };
        if propensity <= 0.0 {
            s.zero_propensity += 1;
            return;
        }
        self.rounds.push(Round {
            outcome_id: line.outcome_id,
            selection_id,
            action: line.action,
            mode: line.mode,
            object_class: line.object_class,
            policy: line.policy.unwrap_or_else(|| "paper".into()),
            propensity,
            propensity_method: method,
            candidates,
            chosen,
            success: line.success,
        });
    }
}

/// An estimate with its 95% interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    pub estimate: f64,
    /// Standard error; the interval is estimate ± 1.96 of it.
    pub se: f64,
    pub low: f64,
    pub high: f64,
}

impl Estimate {
    fn normal(estimate: f64, se: f64) -> Estimate {
        Estimate {
            estimate,
            se,
            low: estimate - Z95 * se,
            high: estimate + Z95 * se,
        }
    }

    /// The mean of per-round terms, with the interval from their spread.
    fn mean_of(terms: &[f64]) -> Estimate {
        let n = terms.len() as f64;
        let mean = terms.iter().sum::<f64>() / n;
        Estimate::normal(mean, sd(terms, mean) / n.sqrt())
    }

    pub fn covers(&self, value: f64) -> bool {
        self.low <= value && value <= self.high
    }
}

fn sd(terms: &[f64], mean: f64) -> f64 {
    let n = terms.len() as f64;
    if n < 2.0 {
        return f64::INFINITY;
    }
    (terms.iter().map(|t| (t - mean) * (t - mean)).sum::<f64>() / (n - 1.0)).sqrt()
}

/// One target policy's estimated score on the logged decisions.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TargetReport {
    pub policy: String,
    /// Inverse propensity weighting: mean of w · success.
    pub ipw: Estimate,
    /// Self-normalised: Σ w · success / Σ w.
    pub snipw: Estimate,
    /// Doubly robust, with the direct model below.
    pub dr: Estimate,
    /// The direct model alone: the logged posterior means under the
    /// target's choice probabilities (no interval: a model, not a sample).
    pub dm: f64,
    /// (Σ w)² / Σ w²: how many rounds the weighted estimate is worth.
    pub effective_sample_size: f64,
    pub max_weight: f64,
    /// Mean over rounds of the target's probability on choices the logging
    /// policy makes with propensity below [`SUPPORT_FLOOR`] (over the
    /// rounds whose logging policy could be recomputed).
    pub unsupported_mass: f64,
    /// Rounds whose logging policy could not be recomputed for the support
    /// check (a policy this version does not know).
    pub support_unknown: usize,
    pub warnings: Vec<String>,
}

/// What the target would have chosen, and the model's value, in one round.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RoundDetail {
    pub selection_id: i64,
    pub outcome_id: i64,
    pub chosen: usize,
    pub success: bool,
    pub logged_propensity: f64,
    /// Per candidate: the target's probability of choosing it.
    pub target: Vec<f64>,
    /// Per candidate: the direct model's success probability (the logged
    /// posterior mean).
    pub model: Vec<f64>,
}

/// The logging side of the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoggingSummary {
    /// Rounds per logging policy.
    pub policies: BTreeMap<String, usize>,
    /// Rounds per propensity method.
    pub methods: BTreeMap<String, usize>,
    /// The success rate the logged decisions achieved.
    pub success_rate: Estimate,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub rounds: usize,
    pub skipped: Skipped,
    pub logging: LoggingSummary,
    pub targets: Vec<TargetReport>,
    /// Per target (in the order of `targets`), per round; only when asked.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub details: Option<Vec<Vec<RoundDetail>>>,
}

/// How to evaluate.
#[derive(Debug, Clone)]
pub struct Options {
    pub targets: Vec<Policy>,
    /// Seeds the Monte Carlo of propensities that need it.
    pub seed: u64,
    /// Keep every round's target probabilities and model values.
    pub details: bool,
}

/// Hyperparameters per action (`paper`'s |B| as a target); the defaults
/// for an action not listed.
pub type Settings = HashMap<String, Hyperparameters>;

/// The candidates of a round as a policy sees them, with P_t.
fn decision_inputs(
    round: &Round,
) -> Result<(Vec<Candidate<'_>>, SuitabilityState), OffPolicyError> {
    let mut cands = Vec::with_capacity(round.candidates.len());
    for c in &round.candidates {
        cands.push(Candidate {
            key: &c.model_class,
            similarity: c.similarity,
            beta: BetaParams::new(c.alpha, c.beta)?,
            eligible: !c.excluded,
        });
    }
    let state = SuitabilityState {
        t: 0,
        log_p: round
            .candidates
            .iter()
            .map(|c| (c.model_class.clone(), c.prior.ln()))
            .collect(),
    };
    Ok((cands, state))
}

/// The probabilities `policy` gives each candidate of `round`.
fn distribution(
    policy: Policy,
    round: &Round,
    settings: &Settings,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<f64>, OffPolicyError> {
    let (cands, state) = decision_inputs(round)?;
    let hyper = settings.get(&round.action).copied().unwrap_or_default();
    Ok(of_policy(policy, &state, &cands, &hyper, rng)?
        .into_iter()
        .map(|p| p.value)
        .collect())
}

/// Evaluates every target on the log's rounds.
pub fn evaluate(log: &Log, settings: &Settings, opts: &Options) -> Result<Report, OffPolicyError> {
    let rounds = &log.rounds;
    if rounds.is_empty() {
        return Err(OffPolicyError::Empty(String::new()));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let rewards: Vec<f64> = rounds
        .iter()
        .map(|r| f64::from(u8::from(r.success)))
        .collect();
    let models: Vec<Vec<f64>> = rounds
        .iter()
        .map(|r| {
            r.candidates
                .iter()
                .map(|c| c.alpha / (c.alpha + c.beta))
                .collect()
        })
        .collect();
    // The logging policy's whole distribution, for the support check.
    let mut logging: Vec<Option<Vec<f64>>> = Vec::with_capacity(rounds.len());
    for r in rounds {
        logging.push(match r.policy.parse::<Policy>() {
            Ok(p) => Some(distribution(p, r, settings, &mut rng)?),
            Err(_) => None,
        });
    }
    let mut targets = Vec::new();
    let mut details = Vec::new();
    for &target in &opts.targets {
        let mut ipw = Vec::with_capacity(rounds.len());
        let mut weights = Vec::with_capacity(rounds.len());
        let mut dr = Vec::with_capacity(rounds.len());
        let mut dm = Vec::with_capacity(rounds.len());
        let mut unsupported = Vec::new();
        let mut detail = Vec::new();
        for (k, r) in rounds.iter().enumerate() {
            let pi = distribution(target, r, settings, &mut rng)?;
            let w = pi[r.chosen] / r.propensity;
            let q = &models[k];
            let direct: f64 = pi.iter().zip(q).map(|(p, q)| p * q).sum();
            weights.push(w);
            ipw.push(w * rewards[k]);
            dm.push(direct);
            dr.push(direct + w * (rewards[k] - q[r.chosen]));
            if let Some(logged) = &logging[k] {
                unsupported.push(
                    pi.iter()
                        .zip(logged)
                        .filter(|(_, l)| **l < SUPPORT_FLOOR)
                        .map(|(p, _)| p)
                        .sum::<f64>()
                        + 0.0,
                );
            }
            if opts.details {
                detail.push(RoundDetail {
                    selection_id: r.selection_id,
                    outcome_id: r.outcome_id,
                    chosen: r.chosen,
                    success: r.success,
                    logged_propensity: r.propensity,
                    target: pi,
                    model: q.clone(),
                });
            }
        }
        let n = rounds.len() as f64;
        let sum_w: f64 = weights.iter().sum();
        let sum_w2: f64 = weights.iter().map(|w| w * w).sum();
        let snipw = if sum_w > 0.0 {
            let v = ipw.iter().sum::<f64>() / sum_w;
            let mean_w = sum_w / n;
            let phi: Vec<f64> = weights
                .iter()
                .zip(&rewards)
                .map(|(w, y)| w * (y - v) / mean_w)
                .collect();
            // Σ w (y − v) is 0 by construction: φ's mean is 0 up to rounding.
            let mean_phi = phi.iter().sum::<f64>() / n;
            Estimate::normal(v, sd(&phi, mean_phi) / n.sqrt())
        } else {
            Estimate::normal(f64::NAN, f64::INFINITY)
        };
        let ess = if sum_w2 > 0.0 {
            sum_w * sum_w / sum_w2
        } else {
            0.0
        };
        let unsupported_mass = if unsupported.is_empty() {
            0.0
        } else {
            unsupported.iter().sum::<f64>() / unsupported.len() as f64
        };
        let mut warnings = Vec::new();
        if unsupported_mass > UNSUPPORTED_WARNING {
            warnings.push(format!(
                "no support: {:.1}% of the target's choices are ones the logging policy makes with probability below {SUPPORT_FLOOR} (paper's propensities are often near 0 or 1); the log holds next to no outcome of them, so IPW and SNIPW cannot see them and their intervals do not cover that; DR leans on its direct model there",
                100.0 * unsupported_mass
            ));
        }
        if ess < 0.1 * n || ess < 30.0 {
            warnings.push(format!(
                "few effective rounds: the weights make the {} rounds worth {ess:.1}; the intervals are unreliable",
                rounds.len()
            ));
        }
        if target.kind() == PolicyKind::Paper && rounds.iter().any(|r| r.policy != "paper") {
            warnings.push(
                "paper as the target is evaluated on each round's logged P_t; under a logging policy that leaves P_t as stored (thompson), that P_t is not the one paper would have reached".into(),
            );
        }
        targets.push(TargetReport {
            policy: target.to_string(),
            ipw: Estimate::mean_of(&ipw),
            snipw,
            dr: Estimate::mean_of(&dr),
            dm: dm.iter().sum::<f64>() / n,
            effective_sample_size: ess,
            max_weight: weights.iter().copied().fold(0.0, f64::max),
            unsupported_mass,
            support_unknown: logging.iter().filter(|l| l.is_none()).count(),
            warnings,
        });
        details.push(detail);
    }
    let mut policies = BTreeMap::new();
    let mut methods = BTreeMap::new();
    for r in rounds {
        *policies.entry(r.policy.clone()).or_insert(0) += 1;
        *methods.entry(r.propensity_method.clone()).or_insert(0) += 1;
    }
    Ok(Report {
        rounds: rounds.len(),
        skipped: log.skipped.clone(),
        logging: LoggingSummary {
            policies,
            methods,
            success_rate: Estimate::mean_of(&rewards),
        },
        targets,
        details: opts.details.then_some(details),
    })
}

/// The report as text.
pub fn render_text(report: &Report) -> String {
    let mut out = String::new();
    let l = &report.logging;
    let policies: Vec<String> = l
        .policies
        .iter()
        .map(|(p, n)| format!("{p} ({n})"))
        .collect();
    let methods: Vec<String> = l
        .methods
        .iter()
        .map(|(m, n)| format!("{m} ({n})"))
        .collect();
    let _ = writeln!(
        out,
        "{} logged decisions (generalised, with an outcome and a propensity) by {}; propensities {}",
        report.rounds,
        policies.join(", "),
        methods.join(", ")
    );
    let s = &report.skipped;
    let _ = writeln!(
        out,
        "left out: {} without a selection, {} own model or none, {} without a propensity (stored before it was recorded), {} with propensity 0, {} without readable candidates, {} of other actions or modes",
        s.without_selection,
        s.not_generalised,
        s.without_propensity,
        s.zero_propensity,
        s.without_candidates,
        s.filtered_out
    );
    let r = &l.success_rate;
    let _ = writeln!(
        out,
        "logged success rate: {:.4} [{:.4}, {:.4}]",
        r.estimate, r.low, r.high
    );
    let _ = writeln!(
        out,
        "\nestimated success rate of each target on the logged decisions (95% intervals):"
    );
    let _ = writeln!(
        out,
        "| target | IPW | SNIPW | DR | DM | ESS | max weight | unsupported |"
    );
    let _ = writeln!(out, "| --- | --- | --- | --- | --- | --- | --- | --- |");
    let cell = |e: &Estimate| format!("{:.4} [{:.4}, {:.4}]", e.estimate, e.low, e.high);
    for t in &report.targets {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {:.4} | {:.1} | {:.2} | {:.1}% |",
            t.policy,
            cell(&t.ipw),
            cell(&t.snipw),
            cell(&t.dr),
            t.dm,
            t.effective_sample_size,
            t.max_weight,
            100.0 * t.unsupported_mass
        );
    }
    for t in &report.targets {
        for w in &t.warnings {
            let _ = writeln!(out, "warning ({}): {w}", t.policy);
        }
    }
    out
}

/// The log of a database (SQLite file or `postgres://` URL), through the
/// store's export pages, with the actions' stored hyperparameters. Nothing
/// is written beyond the migrations `serve` would apply.
pub async fn from_database(
    database: &str,
    filter: &Filter,
) -> Result<(Log, Settings), OffPolicyError> {
    use crate::store::{Engine, ExportFilter, PgConfig, PgStore, SqliteStore, Store, WriterConfig};
    let fail = |e: crate::store::StoreError| OffPolicyError::Source(format!("{database}: {e}"));
    let store: Box<dyn Store> = match Engine::parse(database).map_err(fail)? {
        Engine::Sqlite(path) => {
            if !std::path::Path::new(&path).is_file() {
                return Err(OffPolicyError::Source(format!("{database}: no such file")));
            }
            Box::new(
                SqliteStore::connect(&path, WriterConfig::default())
                    .await
                    .map_err(fail)?,
            )
        }
        Engine::Postgres(url) => Box::new(
            PgStore::connect(&url, PgConfig::default())
                .await
                .map_err(fail)?,
        ),
    };
    let result = async {
        let settings: Settings = store
            .catalog_source()
            .await
            .map_err(fail)?
            .actions
            .into_iter()
            .map(|a| (a.action, a.hyper))
            .collect();
        let up_to_id = store.last_outcome_id().await.map_err(fail)?;
        let export = ExportFilter {
            action: None,
            mode: filter.mode.clone(),
            up_to_id,
        };
        let mut log = Log::default();
        let mut after = 0;
        loop {
            let rows = store
                .export_page(export.clone(), after, 500)
                .await
                .map_err(fail)?;
            log.push_rows(&rows, filter);
            match rows.last() {
                Some(last) if rows.len() == 500 => after = last.outcome_id,
                _ => break,
            }
        }
        Ok((log, settings))
    }
    .await;
    store.close().await;
    result
}

/// The log of a running service, from `GET /v1/export?format=jsonl` and
/// each logged action's `GET /v1/actions/{action}` (read role suffices).
pub async fn from_service(
    base: &str,
    token: Option<&str>,
    filter: &Filter,
) -> Result<(Log, Settings), OffPolicyError> {
    let base = base.trim_end_matches('/');
    let http = reqwest::Client::builder()
        .timeout(std::time::Duration::from_secs(600))
        .build()
        .map_err(|e| OffPolicyError::Source(e.to_string()))?;
    let get = |path: String| {
        let mut rb = http.get(format!("{base}{path}"));
        if let Some(t) = token {
            rb = rb.bearer_auth(t);
        }
        async move {
            let response = rb
                .send()
                .await
                .map_err(|e| OffPolicyError::Source(format!("{base}{path}: {e}")))?;
            let status = response.status();
            let text = response
                .text()
                .await
                .map_err(|e| OffPolicyError::Source(format!("{base}{path}: {e}")))?;
            if status.is_success() {
                Ok(text)
            } else {
                Err(OffPolicyError::Source(format!(
                    "GET {base}{path} answered {status}: {text}"
                )))
            }
        }
    };
    let mode = filter
        .mode
        .as_ref()
        .map(|m| format!("&mode={}", encode(m)))
        .unwrap_or_default();
    let text = get(format!("/v1/export?format=jsonl{mode}")).await?;
    let log = Log::from_jsonl(&text, filter)?;
    let mut settings = Settings::new();
    let actions: std::collections::BTreeSet<&str> =
        log.rounds.iter().map(|r| r.action.as_str()).collect();
    for action in actions {
        let doc: serde_json::Value =
            serde_json::from_str(&get(format!("/v1/actions/{}", encode(action))).await?)
                .map_err(|e| OffPolicyError::Source(e.to_string()))?;
        let num = |k: &str| doc[k].as_f64();
        let form = doc["posterior"]
            .as_str()
            .unwrap_or("paper")
            .parse()
            .map_err(OffPolicyError::Suitability)?;
        let (Some(a), Some(b), Some(tau), Some(samples)) = (
            num("alpha0"),
            num("beta0"),
            num("tau"),
            doc["samples"].as_u64(),
        ) else {
            return Err(OffPolicyError::Source(format!(
                "GET /v1/actions/{action}: no hyperparameters in {doc}"
            )));
        };
        settings.insert(
            action.to_string(),
            Hyperparameters::new(a, b, tau, samples, form)?,
        );
    }
    Ok((log, settings))
}

fn encode(s: &str) -> String {
    crate::tools::simulate::encode(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::suitability::{Counts, PropensityMethod, of_choice};
    use rand::RngExt;

    /// One object's cluster: each arm's similarity and true success
    /// probability.
    struct Scenario {
        arms: Vec<(f64, f64)>,
    }

    fn logged(
        cands: &[Candidate<'_>],
        state: &SuitabilityState,
        chosen: usize,
        counts: &[Counts],
    ) -> Vec<LoggedCandidate> {
        let carried = state.carried_over(&cands.iter().map(|c| c.key).collect::<Vec<_>>());
        cands
            .iter()
            .zip(counts)
            .zip(carried)
            .enumerate()
            .map(|(i, ((c, n), prior))| LoggedCandidate {
                model_class: c.key.to_string(),
                similarity: c.similarity,
                successes: n.successes,
                failures: n.failures,
                alpha: c.beta.alpha(),
                beta: c.beta.beta(),
                prior,
                excluded: !c.eligible,
                chosen: i == chosen,
            })
            .collect()
    }

    /// A fleet's log of `trials` decisions on one object under `logging`,
    /// as the service records them (the same selection and propensity
    /// code), and the truth of the estimand for each target: at every
    /// logged state, the target's own selections (Monte Carlo, `draws`
    /// each) scored by the true probabilities.
    fn simulate(
        scenario: &Scenario,
        logging: Policy,
        targets: &[Policy],
        trials: usize,
        seed: u64,
    ) -> (Log, Vec<f64>) {
        let keys: Vec<String> = (0..scenario.arms.len())
            .map(|i| format!("urn:arm#{i}"))
            .collect();
        let hyper = Hyperparameters::default();
        let mut counts = vec![Counts::default(); scenario.arms.len()];
        let mut state = SuitabilityState::default();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut log = Log::default();
        let mut truth = vec![0.0; targets.len()];
        let draws = 40;
        for t in 0..trials {
            let cands: Vec<Candidate<'_>> = keys
                .iter()
                .zip(&scenario.arms)
                .zip(&counts)
                .map(|((k, (s, _)), n)| Candidate {
                    key: k,
                    similarity: *s,
                    beta: hyper.posterior(*n),
                    eligible: true,
                })
                .collect();
            let sel = logging
                .select(&state, &cands, &hyper, &mut rng)
                .expect("selects");
            let chosen = sel.chosen();
            let p = of_choice(logging, &state, &cands, &hyper, chosen, &mut rng).expect("valid");
            for (k, target) in targets.iter().enumerate() {
                let mut sum = 0.0;
                for _ in 0..draws {
                    let c = target
                        .select(&state, &cands, &hyper, &mut rng)
                        .expect("selects");
                    sum += scenario.arms[c.chosen()].1;
                }
                truth[k] += sum / f64::from(draws);
            }
            let success = rng.random::<f64>() < scenario.arms[chosen].1;
            log.rounds.push(Round {
                outcome_id: t as i64 + 1,
                selection_id: t as i64 + 1,
                action: "grasp".into(),
                mode: "default".into(),
                object_class: "urn:o".into(),
                policy: logging.to_string(),
                propensity: p.value,
                propensity_method: p.method.as_str().into(),
                candidates: logged(&cands, &state, chosen, &counts),
                chosen,
                success,
            });
            if let Some(next) = sel.next_state() {
                state = next.clone();
            }
            let n = &mut counts[chosen];
            if success {
                n.successes += 1;
            } else {
                n.failures += 1;
            }
        }
        for v in &mut truth {
            *v /= trials as f64;
        }
        (log, truth)
    }

    /// The target: off-policy estimates from logs of one policy
    /// cover the on-policy truth of another within their 95% intervals in
    /// at least 90% of seeded repetitions. Measured (60 repetitions of 150
    /// decisions; docs/off-policy.md has 400 too): for thompson:w=0, IPW 97%,
    /// SNIPW 95%, DR 98%; for thompson:w=2, SNIPW 92% and DR 100%, while
    /// IPW's normal interval covers 85% only: far from the logging policy its
    /// weights are heavy-tailed and the interval too narrow on the samples
    /// that miss the rare large ones. That is held to 80%, the rest to 90%.
    #[test]
    fn estimates_cover_the_targets_on_policy_value() {
        let scenario = Scenario {
            arms: vec![(0.7, 0.8), (0.9, 0.5), (0.6, 0.65)],
        };
        let logging = Policy::thompson(0.5).expect("valid");
        let targets = [
            Policy::thompson(0.0).expect("valid"),
            Policy::thompson(2.0).expect("valid"),
        ];
        let (reps, trials) = (60u64, 150);
        let mut covered = vec![[0u32; 3]; targets.len()];
        for rep in 0..reps {
            let (log, truth) = simulate(&scenario, logging, &targets, trials, 1000 + rep);
            let report = evaluate(
                &log,
                &Settings::new(),
                &Options {
                    targets: targets.to_vec(),
                    seed: rep,
                    details: false,
                },
            )
            .expect("evaluates");
            for (k, t) in report.targets.iter().enumerate() {
                for (j, e) in [t.ipw, t.snipw, t.dr].iter().enumerate() {
                    covered[k][j] += u32::from(e.covers(truth[k]));
                }
            }
        }
        for (k, c) in covered.iter().enumerate() {
            for (j, name) in ["IPW", "SNIPW", "DR"].iter().enumerate() {
                let share = f64::from(c[j]) / f64::from(reps as u32);
                let floor = if k == 1 && j == 0 { 0.8 } else { 0.9 };
                assert!(
                    share >= floor,
                    "{name} for {}: covered in {share} of {reps}",
                    targets[k]
                );
            }
        }
    }

    #[test]
    fn jsonl_lines_become_rounds_and_the_rest_is_counted() {
        let cand = |chosen: bool| {
            serde_json::json!({"model_class": "urn:a", "similarity": 0.8, "successes": 1,
                "failures": 0, "alpha": 3.0, "beta": 2.0, "prior": 1.0, "excluded": false,
                "chosen": chosen})
        };
        let base = serde_json::json!({"outcome_id": 1, "action": "grasp", "mode": "default",
            "object_class": "urn:o", "success": true, "selection_id": 4,
            "decision": "generalised", "policy": "thompson:w=0.5", "propensity": 0.25,
            "propensity_method": "exact", "candidates": [cand(true), cand(false)]});
        let with = |k: &str, v: serde_json::Value| {
            let mut x = base.clone();
            x[k] = v;
            x.to_string()
        };
        let text = [
            base.to_string(),
            with("selection_id", serde_json::Value::Null),
            with("decision", "own_model".into()),
            with("propensity", serde_json::Value::Null),
            with("propensity", 0.0.into()),
            with("candidates", serde_json::json!([cand(false)])),
            with("action", "stow".into()),
            String::new(),
        ]
        .join("\n");
        let filter = Filter {
            actions: vec!["grasp".into()],
            mode: Some("default".into()),
        };
        let log = Log::from_jsonl(&text, &filter).expect("parses");
        assert_eq!(log.rounds.len(), 1);
        assert_eq!(
            (
                log.rounds[0].chosen,
                log.rounds[0].propensity,
                log.rounds[0].success
            ),
            (0, 0.25, true)
        );
        assert_eq!(
            log.skipped,
            Skipped {
                without_selection: 1,
                not_generalised: 1,
                without_propensity: 1,
                zero_propensity: 1,
                without_candidates: 1,
                filtered_out: 1,
            }
        );
        let e = Log::from_jsonl("{\"outcome_id\": 1}\n", &Filter::default()).expect_err("bad");
        assert!(e.to_string().contains("line 1"), "{e}");
    }

    #[test]
    fn a_target_the_logger_never_supports_is_warned_about() {
        // paper logs: its propensities are close to 0 or 1, and a uniform-ish
        // thompson target puts mass where paper almost never goes.
        let scenario = Scenario {
            arms: vec![(0.9, 0.5), (0.5, 0.8)],
        };
        let (log, _) = simulate(&scenario, Policy::Paper, &[], 200, 7);
        assert!(
            log.rounds
                .iter()
                .all(|r| r.propensity_method == PropensityMethod::Normal.as_str())
        );
        let report = evaluate(
            &log,
            &Settings::new(),
            &Options {
                targets: vec![Policy::thompson(0.0).expect("valid")],
                seed: 1,
                details: true,
            },
        )
        .expect("evaluates");
        let t = &report.targets[0];
        assert!(t.unsupported_mass > UNSUPPORTED_WARNING, "{t:?}");
        assert!(
            t.warnings.iter().any(|w| w.starts_with("no support")),
            "{t:?}"
        );
        let details = report.details.expect("asked for");
        assert_eq!(details[0].len(), 200);
        let text = render_text(&Report {
            details: None,
            ..evaluate(
                &log,
                &Settings::new(),
                &Options {
                    targets: vec![Policy::thompson(0.0).expect("valid")],
                    seed: 1,
                    details: false,
                },
            )
            .expect("evaluates")
        });
        assert!(
            text.contains("warning (thompson:w=0): no support"),
            "{text}"
        );
    }
}
