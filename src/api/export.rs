//! The outcome history with its selection context, streamed page by page so
//! an export of any size uses constant memory and holds no connection or
//! read transaction between pages.

use axum::body::{Body, Bytes};
use axum::extract::State;
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::{ApiError, ApiQuery, Name, SharedState};
use crate::service::ServiceError;
use crate::service::views::{ExportCursor, PairPosterior, PosteriorCursor};
use crate::store::{ExportRow, StoreError};
use crate::suitability::Decision;

pub fn router() -> OpenApiRouter<SharedState> {
    OpenApiRouter::new()
        .routes(routes!(export))
        .routes(routes!(export_posteriors))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum ExportFormat {
    /// Comma-separated values with a header row (RFC 4180).
    #[default]
    Csv,
    /// One JSON object per line.
    Jsonl,
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ExportQuery {
    /// `csv` (default) or `jsonl`.
    pub format: Option<ExportFormat>,
    /// Only this action (default: every action).
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub action: Option<String>,
    /// Only this mode (default: every mode, unlike the per-(action, mode)
    /// endpoints: an export is a filter over the whole log).
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub mode: Option<String>,
}

/// One member of C_o as an exported selection chose from it: what
/// off-policy evaluation needs to ask what another policy would have done.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoggedCandidate {
    /// The candidate's class IRI (its model's object class).
    pub model_class: String,
    /// s(o, õ).
    pub similarity: f64,
    /// The pair's counts and Beta posterior when the selection was made.
    pub successes: u64,
    pub failures: u64,
    pub alpha: f64,
    pub beta: f64,
    /// P_t(õ | o) the selection started from.
    pub prior: f64,
    /// Listed in the request's `exclude`: not a choice.
    pub excluded: bool,
    pub chosen: bool,
}

/// What the export reads of a stored selection response.
#[derive(Deserialize)]
struct StoredSelection {
    #[serde(default)]
    candidates: Option<Vec<StoredCandidate>>,
}

#[derive(Deserialize)]
struct StoredCandidate {
    object_class: StoredClass,
    similarity: f64,
    successes: u64,
    failures: u64,
    alpha: f64,
    beta: f64,
    prior: f64,
    excluded: bool,
    chosen: bool,
}

#[derive(Deserialize)]
struct StoredClass {
    iri: String,
}

/// The candidates of a stored selection response; `None` for a document
/// without them (a selection of another version's format, or none).
pub fn logged_candidates(response: &str) -> Option<Vec<LoggedCandidate>> {
    let stored: StoredSelection = serde_json::from_str(response).ok()?;
    Some(
        stored
            .candidates?
            .into_iter()
            .map(|c| LoggedCandidate {
                model_class: c.object_class.iri,
                similarity: c.similarity,
                successes: c.successes,
                failures: c.failures,
                alpha: c.alpha,
                beta: c.beta,
                prior: c.prior,
                excluded: c.excluded,
                chosen: c.chosen,
            })
            .collect(),
    )
}

/// One exported line.
#[derive(Debug, Serialize)]
struct ExportLine<'a> {
    outcome_id: i64,
    created_at: &'a str,
    robot_id: Option<&'a str>,
    action: &'a str,
    mode: &'a str,
    object_class: &'a str,
    model_class: &'a str,
    model_id: Option<i64>,
    success: bool,
    selection_id: Option<i64>,
    decision: Option<Decision>,
    selection_t: Option<i64>,
    policy: Option<&'a str>,
    propensity: Option<f64>,
    propensity_method: Option<&'a str>,
    candidates: Option<Vec<LoggedCandidate>>,
    details: &'a serde_json::Value,
}

impl<'a> From<&'a ExportRow> for ExportLine<'a> {
    fn from(r: &'a ExportRow) -> Self {
        ExportLine {
            outcome_id: r.outcome_id,
            created_at: &r.created_at,
            robot_id: r.robot_id.as_deref(),
            action: &r.action,
            mode: &r.mode,
            object_class: &r.object_class,
            model_class: &r.model_class,
            model_id: r.model_id,
            success: r.success,
            selection_id: r.selection_id,
            decision: r.decision,
            selection_t: r.selection_t,
            policy: r.policy.as_deref(),
            propensity: r.propensity,
            propensity_method: r.propensity_method.as_deref(),
            candidates: r.selection_response.as_deref().and_then(logged_candidates),
            details: &r.details,
        }
    }
}

const CSV_HEADER: &str = "outcome_id,created_at,robot_id,action,mode,object_class,model_class,\
model_id,success,selection_id,decision,selection_t,policy,propensity,propensity_method,\
candidates,details\r\n";

/// Characters that make a spreadsheet read a cell as a formula (OWASP CSV
/// injection).
const FORMULA_TRIGGERS: [char; 6] = ['=', '+', '-', '@', '\t', '\r'];

/// Appends one CSV field, quoted when it holds a separator, a quote or a
/// line break (RFC 4180).
fn csv_field(out: &mut String, value: &str) {
    csv_cell(out, "", value);
}

/// Appends one text cell: a leading formula trigger gets a single quote in
/// front, so a spreadsheet shows the text instead of evaluating it. Only
/// text goes through here; numeric columns hold numbers the server wrote,
/// and a quote would turn a negative number into text.
fn csv_text(out: &mut String, value: &str) {
    let guard = if value.starts_with(FORMULA_TRIGGERS) {
        "'"
    } else {
        ""
    };
    csv_cell(out, guard, value);
}

fn csv_cell(out: &mut String, prefix: &str, value: &str) {
    if value.contains([',', '"', '\n', '\r']) {
        out.push('"');
        out.push_str(prefix);
        for ch in value.chars() {
            if ch == '"' {
                out.push('"');
            }
            out.push(ch);
        }
        out.push('"');
    } else {
        out.push_str(prefix);
        out.push_str(value);
    }
}

/// One cell of a row: a number the server produced, or text.
enum Cell<'a> {
    Number(String),
    Text(&'a str),
}

fn csv_row(out: &mut String, r: &ExportRow) {
    let opt_i = |v: Option<i64>| Cell::Number(v.map(|x| x.to_string()).unwrap_or_default());
    // A missing `details` is an empty cell, like every other absent value,
    // not the text `null` a spreadsheet would show.
    let details = if r.details.is_null() {
        String::new()
    } else {
        r.details.to_string()
    };
    let propensity = Cell::Number(r.propensity.map(|p| p.to_string()).unwrap_or_default());
    let candidates = r
        .selection_response
        .as_deref()
        .and_then(logged_candidates)
        .and_then(|c| serde_json::to_string(&c).ok())
        .unwrap_or_default();
    let cells: [Cell<'_>; 17] = [
        Cell::Number(r.outcome_id.to_string()),
        Cell::Text(&r.created_at),
        Cell::Text(r.robot_id.as_deref().unwrap_or("")),
        Cell::Text(&r.action),
        Cell::Text(&r.mode),
        Cell::Text(&r.object_class),
        Cell::Text(&r.model_class),
        opt_i(r.model_id),
        Cell::Text(if r.success { "true" } else { "false" }),
        opt_i(r.selection_id),
        Cell::Text(r.decision.map_or("", Decision::as_str)),
        opt_i(r.selection_t),
        Cell::Text(r.policy.as_deref().unwrap_or("")),
        propensity,
        Cell::Text(r.propensity_method.as_deref().unwrap_or("")),
        Cell::Text(&candidates),
        Cell::Text(&details),
    ];
    for (i, cell) in cells.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        match cell {
            Cell::Number(n) => csv_field(out, n),
            Cell::Text(t) => csv_text(out, t),
        }
    }
    out.push_str("\r\n");
}

fn jsonl_row(out: &mut String, r: &ExportRow) -> Result<(), StoreError> {
    let line = serde_json::to_string(&ExportLine::from(r))
        .map_err(|e| StoreError::Corrupt(format!("outcome {}: {e}", r.outcome_id)))?;
    out.push_str(&line);
    out.push('\n');
    Ok(())
}

/// Renders one page; the first also carries the CSV header.
fn render_page(rows: &[ExportRow], format: ExportFormat, first: bool) -> Result<Bytes, StoreError> {
    let mut out = String::new();
    if first && format == ExportFormat::Csv {
        out.push_str(CSV_HEADER);
    }
    for r in rows {
        match format {
            ExportFormat::Csv => csv_row(&mut out, r),
            ExportFormat::Jsonl => jsonl_row(&mut out, r)?,
        }
    }
    Ok(Bytes::from(out))
}

/// The stream's state: the service's cursor and whether a page was sent.
struct Stream {
    cursor: ExportCursor,
    format: ExportFormat,
    started: bool,
    failed: bool,
}

/// The outcome history with its selection context, oldest first.
///
/// Streams every outcome reported up to the moment of the request (later
/// ones are left for the next export), each with the decision, t, policy
/// and propensity (with its method) of the selection it answers, and the
/// candidates that selection chose from (model class IRI, similarity,
/// counts, Beta, P_t, excluded, chosen): what `suitgraph evaluate
/// --from-log` needs to estimate another policy's score. All are empty
/// without a selection; the propensity is empty for selections stored
/// before it was recorded. CSV has a header row; `details` and
/// `candidates` are JSON, as text in CSV.
///
/// CSV guards against formula injection (OWASP): every text cell (all
/// columns but the numeric `outcome_id`, `model_id`, `selection_id` and
/// `selection_t`) that starts with `=`, `+`, `-`, `@`, a tab or a carriage
/// return gets a single quote (`'`) in front, so a spreadsheet shows it as
/// text. JSON lines carry every value verbatim.
#[utoipa::path(
    get,
    path = "/v1/export",
    tag = "audit",
    params(ExportQuery),
    responses(
        (status = 200, description = "The history, streamed", content((String = "text/csv"), (String = "application/x-ndjson"))),
        (status = 400, description = "Unknown format or bad filter", body = super::Problem),
        (status = 422, body = super::Problem),
    )
)]
#[tracing::instrument(skip(state))]
async fn export(
    State(state): State<SharedState>,
    ApiQuery(q): ApiQuery<ExportQuery>,
) -> Result<Response, ApiError> {
    let action = Name::optional("action", q.action.as_deref())?;
    let mode = Name::optional("mode", q.mode.as_deref())?;
    let format = q.format.unwrap_or_default();
    let cursor = state
        .service
        .export(
            action.map(|a| a.as_str().to_string()),
            mode.map(|m| m.as_str().to_string()),
        )
        .await?;
    let stream = Stream {
        cursor,
        format,
        started: false,
        failed: false,
    };
    let stream = futures_util::stream::unfold(stream, |mut s| async move {
        if s.failed {
            return None;
        }
        let chunk = match s.cursor.next_page().await {
            Ok(None) => return None,
            Ok(Some(rows)) => render_page(&rows, s.format, !s.started).map_err(ServiceError::from),
            Err(e) => Err(e),
        };
        s.started = true;
        if let Err(e) = &chunk {
            // Headers are gone already: all that is left is to cut the body short.
            s.failed = true;
            tracing::error!(error = %e, after_id = s.cursor.after_id(), "export failed mid-stream");
        }
        Some((chunk, s))
    });
    Ok(attachment(Body::from_stream(stream), format, "outcomes"))
}

/// A streamed export as a download named `{stem}.csv` or `{stem}.jsonl`.
fn attachment(body: Body, format: ExportFormat, stem: &'static str) -> Response {
    let (content_type, extension) = match format {
        ExportFormat::Csv => ("text/csv", "csv"),
        ExportFormat::Jsonl => ("application/x-ndjson", "jsonl"),
    };
    let mut response = body.into_response();
    let headers = response.headers_mut();
    headers.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"{stem}.{extension}\"")) {
        headers.insert(header::CONTENT_DISPOSITION, v);
    }
    response
}

/// Probability mass of the exported posterior intervals (equal-tailed).
const POSTERIOR_LEVEL: f64 = 0.90;

/// `lineage` is last (it is part of the key) so that the columns a reader
/// of an earlier export took by position stay where they were.
const POSTERIOR_CSV_HEADER: &str = "action,mode,object_class,model_class,successes,failures,\
alpha,beta,mean,interval_90_low,interval_90_high,lineage\r\n";

/// One exported pair posterior; the JSON line has the CSV's columns.
#[derive(Debug, Serialize)]
struct PosteriorLine<'a> {
    action: &'a str,
    mode: &'a str,
    object_class: &'a str,
    model_class: &'a str,
    successes: u64,
    failures: u64,
    alpha: f64,
    beta: f64,
    mean: f64,
    interval_90_low: f64,
    interval_90_high: f64,
    lineage: i64,
}

impl<'a> From<&'a PairPosterior> for PosteriorLine<'a> {
    fn from(p: &'a PairPosterior) -> Self {
        let [low, high] = p.beta.interval(POSTERIOR_LEVEL);
        PosteriorLine {
            action: &p.key.action,
            mode: &p.key.mode,
            object_class: &p.key.object_class,
            model_class: &p.key.model_class,
            lineage: p.key.lineage,
            successes: p.counts.successes,
            failures: p.counts.failures,
            alpha: p.beta.alpha(),
            beta: p.beta.beta(),
            mean: p.beta.mean(),
            interval_90_low: low,
            interval_90_high: high,
        }
    }
}

fn posterior_csv_row(out: &mut String, p: &PairPosterior) {
    let l = PosteriorLine::from(p);
    // The same guard as the outcome export: text cells only.
    for (i, text) in [l.action, l.mode, l.object_class, l.model_class]
        .into_iter()
        .enumerate()
    {
        if i > 0 {
            out.push(',');
        }
        csv_text(out, text);
    }
    for n in [l.successes.to_string(), l.failures.to_string()] {
        out.push(',');
        csv_field(out, &n);
    }
    for x in [
        l.alpha,
        l.beta,
        l.mean,
        l.interval_90_low,
        l.interval_90_high,
    ] {
        out.push(',');
        csv_field(out, &x.to_string());
    }
    out.push(',');
    csv_field(out, &l.lineage.to_string());
    out.push_str("\r\n");
}

fn render_posteriors(
    rows: &[PairPosterior],
    format: ExportFormat,
    first: bool,
) -> Result<Bytes, StoreError> {
    let mut out = String::new();
    if first && format == ExportFormat::Csv {
        out.push_str(POSTERIOR_CSV_HEADER);
    }
    for p in rows {
        match format {
            ExportFormat::Csv => posterior_csv_row(&mut out, p),
            ExportFormat::Jsonl => {
                let line = serde_json::to_string(&PosteriorLine::from(p))
                    .map_err(|e| StoreError::Corrupt(format!("pair {:?}: {e}", p.key)))?;
                out.push_str(&line);
                out.push('\n');
            }
        }
    }
    Ok(Bytes::from(out))
}

/// The learned pair posteriors: one line per (action, mode, object class,
/// model class, lineage) with outcomes, by those keys in byte order.
///
/// `lineage` is the model lineage whose evidence the counts are (the id of
/// its first model, as `lineage` in `/v1/models`; 0 for outcomes that were
/// stored without a model, which is refused now): a model replaced without
/// `carry_evidence` keeps its own line, and its successor starts another.
/// `alpha` and `beta` are the posterior Beta of the pair under its action's
/// hyperparameters (`/v1/actions`) when the export starts, `mean` its exact
/// mean, `interval_90_low`/`interval_90_high` its equal-tailed 90% interval.
/// Streamed by pages of pairs, so a pair that gets an outcome during the
/// export is exported as it stands when its page is read. CSV has a header
/// row and the outcome export's guard against formula injection on its text
/// cells (action, mode, classes); JSON lines carry the same fields verbatim.
#[utoipa::path(
    get,
    path = "/v1/export/posteriors",
    tag = "audit",
    params(ExportQuery),
    responses(
        (status = 200, description = "The pair posteriors, streamed", content((String = "text/csv"), (String = "application/x-ndjson"))),
        (status = 400, description = "Unknown format or bad filter", body = super::Problem),
        (status = 422, body = super::Problem),
    )
)]
#[tracing::instrument(skip(state))]
async fn export_posteriors(
    State(state): State<SharedState>,
    ApiQuery(q): ApiQuery<ExportQuery>,
) -> Result<Response, ApiError> {
    let action = Name::optional("action", q.action.as_deref())?;
    let mode = Name::optional("mode", q.mode.as_deref())?;
    let format = q.format.unwrap_or_default();
    let mut cursor: PosteriorCursor = state.service.export_posteriors(
        action.map(|a| a.as_str().to_string()),
        mode.map(|m| m.as_str().to_string()),
    );
    // The first page before the headers, so a database failure is a
    // problem answer rather than a cut body.
    let first = cursor.next_page().await?.unwrap_or_default();
    let head = render_posteriors(&first, format, true)?;
    let rest = futures_util::stream::unfold((cursor, false), move |(mut c, failed)| async move {
        if failed {
            return None;
        }
        let chunk = match c.next_page().await {
            Ok(None) => return None,
            Ok(Some(rows)) => render_posteriors(&rows, format, false).map_err(ServiceError::from),
            Err(e) => Err(e),
        };
        let failed = chunk.is_err();
        if let Err(e) = &chunk {
            tracing::error!(error = %e, "posterior export failed mid-stream");
        }
        Some((chunk, (c, failed)))
    });
    let stream = futures_util::StreamExt::chain(
        futures_util::stream::once(async move { Ok::<_, ServiceError>(head) }),
        rest,
    );
    Ok(attachment(Body::from_stream(stream), format, "posteriors"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row() -> ExportRow {
        ExportRow {
            outcome_id: 7,
            created_at: "2026-01-01T00:00:00.000Z".into(),
            robot_id: Some("r,1".into()),
            action: "grasp".into(),
            mode: "default".into(),
            object_class: "http://x#A".into(),
            model_class: "http://x#B".into(),
            model_id: Some(3),
            success: true,
            selection_id: None,
            decision: None,
            selection_t: None,
            policy: None,
            propensity: None,
            propensity_method: None,
            selection_response: None,
            details: serde_json::json!({"note": "say \"hi\"\nbye"}),
        }
    }

    #[test]
    fn csv_quotes_separators_quotes_and_newlines() {
        let mut out = String::new();
        csv_row(&mut out, &row());
        assert_eq!(
            out,
            "7,2026-01-01T00:00:00.000Z,\"r,1\",grasp,default,http://x#A,http://x#B,3,true,,,,,,,,\
             \"{\"\"note\"\":\"\"say \\\"\"hi\\\"\"\\nbye\"\"}\"\r\n"
        );
    }

    #[test]
    fn csv_leaves_missing_details_empty() {
        let mut r = row();
        r.details = serde_json::Value::Null;
        let mut out = String::new();
        csv_row(&mut out, &r);
        assert!(out.ends_with(",3,true,,,,,,,,\r\n"), "{out:?}");
        assert!(!out.contains("null"), "{out:?}");
    }

    #[test]
    fn csv_neutralises_every_formula_trigger_in_text_cells() {
        let cases = [
            (
                "=HYPERLINK(\"http://x\")",
                "\"'=HYPERLINK(\"\"http://x\"\")\"",
            ),
            ("+SUM(1,2)", "\"'+SUM(1,2)\""),
            ("-2+3", "'-2+3"),
            ("@SUM(1)", "'@SUM(1)"),
            ("\tx", "'\tx"),
            ("\rx", "\"'\rx\""),
            ("r1=ok", "r1=ok"),
        ];
        for (robot, cell) in cases {
            let mut r = row();
            r.robot_id = Some(robot.into());
            let mut out = String::new();
            csv_row(&mut out, &r);
            let expected = format!("7,2026-01-01T00:00:00.000Z,{cell},grasp,");
            assert!(out.starts_with(&expected), "{robot:?}: {out:?}");
        }
        let mut r = row();
        r.details = serde_json::json!(-2);
        r.model_id = Some(-3);
        r.mode = "=1".into();
        let mut out = String::new();
        csv_row(&mut out, &r);
        // Numbers the server wrote stay numbers; user text is guarded.
        assert!(out.contains(",grasp,'=1,"), "{out}");
        assert!(out.contains(",-3,true,"), "{out}");
        assert!(out.ends_with(",'-2\r\n"), "{out}");
    }

    #[test]
    fn jsonl_keeps_formula_triggers_verbatim() {
        let mut r = row();
        r.robot_id = Some("=HYPERLINK(1)".into());
        r.details = serde_json::json!("@SUM(1)");
        let mut out = String::new();
        jsonl_row(&mut out, &r).expect("serialises");
        let v: serde_json::Value = serde_json::from_str(out.trim_end()).expect("json");
        assert_eq!(v["robot_id"], "=HYPERLINK(1)");
        assert_eq!(v["details"], "@SUM(1)");
    }

    #[test]
    fn jsonl_is_one_object_per_line() {
        let mut out = String::new();
        jsonl_row(&mut out, &row()).expect("serialises");
        assert!(out.ends_with('\n') && out.matches('\n').count() == 1);
        let v: serde_json::Value = serde_json::from_str(out.trim_end()).expect("json");
        assert_eq!(v["robot_id"], "r,1");
        assert_eq!(v["details"]["note"], "say \"hi\"\nbye");
        assert_eq!(v["selection_id"], serde_json::Value::Null);
    }
}
