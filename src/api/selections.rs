use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::{CandidateCore, NewModelReason};
use super::extract::{IdListParams, Page};
use super::models::ModelDto;
use super::outcomes::idempotency_key;
use super::{ApiError, ApiJson, ApiPath, ApiQuery, ClassDto, Name, SharedState};
use crate::ontology::Taxonomy;
use crate::service::ServiceError;
pub use crate::service::select::{Decision, NextStep};
use crate::service::select::{SelectRequest, Selected, SelectionAnswer};
use crate::service::views::SelectionQuery;
use crate::store::SelectionRecord;
use crate::suitability::PolicyKind;

pub fn router() -> OpenApiRouter<SharedState> {
    OpenApiRouter::new()
        .routes(routes!(list_selections, create_selection))
        .routes(routes!(get_selection))
}

/// A JSON document already serialised, answered as is, so a stored
/// response is returned byte for byte.
pub(super) fn raw_json(status: StatusCode, text: String) -> Response {
    let mut response = (status, text).into_response();
    response.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    response
}

/// A model selection request.
#[derive(Debug, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateSelection {
    #[schema(value_type = super::contract::NameSchema)]
    pub action: String,
    /// Qualitative mode (default `default`).
    #[schema(value_type = Option<super::contract::NameSchema>)]
    pub mode: Option<String>,
    /// The object class to act on (IRI or unique local name).
    #[schema(value_type = super::contract::ClassRefSchema)]
    pub object_class: String,
    #[schema(value_type = Option<super::contract::NameSchema>)]
    pub robot_id: Option<String>,
    /// Seeds the sampling; the same seed on the same state gives the same
    /// answer. Without it a seed is drawn from OS entropy (and reported).
    #[serde(default, deserialize_with = "super::extract::whole::option_u64")]
    pub seed: Option<u64>,
    /// Model classes not to use this time (IRIs or unique local names).
    /// Excluding the object class itself skips its own model.
    #[serde(default)]
    #[schema(value_type = Vec<super::contract::ClassRefSchema>, max_items = 1000)]
    pub exclude: Vec<String>,
}

/// One member õ of C_o as this selection scored it.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SelectionCandidate {
    #[serde(flatten)]
    pub core: CandidateCore,
    /// The |B|-draw estimate of P(S=1 | õ, o) used in this update (the exact
    /// mean for an excluded candidate, which is not updated, and under the
    /// `thompson` policy, which draws `theta` instead). `mean` is the exact
    /// posterior mean.
    pub sampled_mean: f64,
    /// Deprecated (0.x only): the old name of `sampled_mean`, which other
    /// endpoints used for the exact mean.
    #[schema(deprecated)]
    pub p_success: f64,
    /// The exact posterior `mean` is ≥ τ.
    pub meets_tau: bool,
    /// P_t(õ | o).
    pub prior: f64,
    /// P_{t+1}(õ | o); equal to `prior` under `thompson`, which leaves P_t
    /// as stored.
    pub posterior: f64,
    /// `thompson` only: the θ drawn from this candidate's Beta posterior.
    /// Absent under `paper` and for an excluded candidate.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub theta: Option<f64>,
    /// `thompson` only: θ · s(o, õ)^w, the value the argmax compared.
    /// Absent under `paper` and for an excluded candidate.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub score: Option<f64>,
    pub chosen: bool,
    /// Listed in the request's `exclude`.
    pub excluded: bool,
}

/// The answer to a selection, as stored and as `GET /v1/selections/{id}` returns it.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SelectionDto {
    pub selection_id: i64,
    pub action: String,
    pub mode: String,
    pub object_class: ClassDto,
    pub robot_id: Option<String>,
    pub decision: Decision,
    /// The action's policy when this selection was made, which chose the
    /// model when `decision` is `generalised`.
    #[schema(value_type = super::contract::PolicySchema)]
    pub policy: PolicyKind,
    /// w in θ · s^w; only with the `thompson` policy.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 10.0)]
    pub similarity_weight: Option<f64>,
    /// The probability that `policy` chooses this `model` given what it
    /// chose from (1 for `own_model`, a single eligible candidate or
    /// `none`); what off-policy evaluation weighs this selection by.
    /// Absent from selections stored before propensities were recorded
    /// (their stored document is answered as it was).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub propensity: Option<f64>,
    /// How `propensity` was obtained: `exact` (closed form, or the
    /// quadrature within 1e-8), `estimated:normal` (`paper` with
    /// `samples` > 1: each |B|-draw mean by its normal approximation),
    /// `estimated:conditional-mc` or `estimated:redraws` (Monte Carlo,
    /// beyond 32 candidates or where the quadrature cannot be had); absent
    /// with `propensity`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<super::contract::PropensityMethodSchema>)]
    pub propensity_method: Option<String>,
    /// What to do now, from the paper's rules: `execute` the model (a model
    /// was selected and `new_model_needed` is false), `execute_and_learn`
    /// (a model was selected but every candidate's failure mean is ≥ τ:
    /// execute it, it is still the best there is, and also learn a model for
    /// the object class), or `learn` (no model: C_o is empty or every member
    /// was excluded; learn one and register it).
    pub next_step: NextStep,
    /// One sentence for a person, built from the numbers of this answer
    /// (relation, LCS, Wu-Palmer similarity, successes of trials, mean
    /// against τ, P_t); its wording may change between releases, so do not
    /// parse it.
    pub explanation: String,
    /// The model to execute; null when `decision` is `none`.
    pub model: Option<ModelDto>,
    /// Updates applied to the object's P_t, this one included (`thompson`
    /// applies none).
    pub t: u64,
    /// C_o with each member's scores; empty for `own_model`.
    pub candidates: Vec<SelectionCandidate>,
    /// The specification heuristic: a new model should be learned for o.
    pub new_model_needed: bool,
    /// `empty_cluster`, `all_unsuitable` or null.
    pub new_model_reason: Option<NewModelReason>,
    /// The seed of this selection's draws; pass it again to reproduce them.
    pub seed: u64,
    pub created_at: String,
}

/// The stored response document of a selection.
fn render_selection(t: &Taxonomy, s: &Selected<'_>) -> Result<String, ServiceError> {
    let tau = s.tau;
    let candidates = s
        .candidates
        .iter()
        .map(|c| SelectionCandidate {
            core: CandidateCore::new(t, &c.assessed),
            sampled_mean: c.p_success,
            p_success: c.p_success,
            meets_tau: c.assessed.beta.mean() >= tau,
            prior: c.prior,
            posterior: c.posterior,
            theta: c.theta,
            score: c.score,
            chosen: c.chosen,
            excluded: c.excluded,
        })
        .collect();
    let dto = SelectionDto {
        selection_id: s.id,
        action: s.action.to_string(),
        mode: s.mode.to_string(),
        object_class: ClassDto::new(t, s.object),
        robot_id: s.robot_id.map(str::to_string),
        decision: s.decision,
        policy: s.policy.kind(),
        similarity_weight: s.policy.similarity_weight(),
        propensity: Some(s.propensity.value),
        propensity_method: Some(s.propensity.method.as_str().to_string()),
        next_step: s.next_step(),
        explanation: s.explanation.clone(),
        model: s.model.map(|m| ModelDto::new(t, m)),
        t: s.t,
        candidates,
        new_model_needed: s.reason.is_some(),
        new_model_reason: s.reason.map(NewModelReason::from),
        seed: s.seed,
        created_at: s.created_at.to_string(),
    };
    serde_json::to_string(&dto).map_err(|e| ServiceError::Internal(format!("serialising: {e}")))
}

/// Selects an execution model for an object class (paper Algorithm 1).
///
/// If the class has its own active model it is returned directly. Otherwise
/// the action's `policy` chooses among its cluster C_o. Under `paper` the
/// recursive posterior P_{t+1} is computed from the stored P_t, the
/// similarities and a |B|-sample estimate of each candidate's success
/// probability; the argmax is returned and P_{t+1} is stored with the
/// selection, atomically. Under `thompson` one θ is drawn from each
/// candidate's Beta posterior, the argmax of θ · s^w is returned, and each
/// candidate shows its `theta` and `score`; P_t is left as stored. With no
/// candidate the decision is `none`. The answer, with the policy that made
/// it, is stored and can be read again by id.
///
/// With an `Idempotency-Key`, a retry of the same request (the same body,
/// whitespace and key order aside) answers 200 with the first answer byte
/// for byte and stores nothing: t advances once, however many copies
/// arrive, at once or on different replicas. An unseeded request's seed is
/// drawn once, by the request the key first stored. The same key with
/// another body, or a key already used for an outcome report (selection and
/// outcome keys share one namespace), is a 422.
#[utoipa::path(
    post,
    path = "/v1/selections",
    tag = "selections",
    request_body = CreateSelection,
    params(("Idempotency-Key" = Option<String>, Header, nullable = false, min_length = 1, max_length = 255, pattern = r"^[!-~](?:[ -~]*[!-~])?$", description = "1 to 255 characters; a retry with the same key and body is answered with the first selection and stores nothing")),
    responses(
        (status = 201, description = "Selected (the decision may be `none`)", body = SelectionDto),
        (status = 200, description = "A retry: the first answer, byte for byte", body = SelectionDto),
        (status = 400, description = "Malformed JSON or Idempotency-Key", body = super::Problem),
        (status = 404, description = "Unknown class, or unknown action (not in use: no stored hyperparameters, no active model; `suggestions` lists close names)", body = super::Problem),
        (status = 422, description = "Invalid field or ambiguous class name, or the key was used with another body or for an outcome report", body = super::Problem),
        (status = 503, description = "Too many writes are waiting, the write was planned on state another process changed, or the request reached its deadline before it stored anything; nothing was stored: retry after `Retry-After` seconds (with the same key)", body = super::Problem,
            headers(("Retry-After" = u32, description = "Seconds to wait before retrying"))),
        (status = 504, description = "Outcome unknown (problem type `https://suitgraph.dev/problems/outcome-unknown`): the selection began to commit but was not answered in time, or the database connection broke during its commit; it may or may not be stored. Retrying with the same `Idempotency-Key` is safe (200 with the first answer if it was stored)", body = super::Problem,
            headers(("Retry-After" = u32, description = "Seconds to wait before retrying"))),
    )
)]
#[tracing::instrument(skip_all)]
async fn create_selection(
    State(state): State<SharedState>,
    headers: HeaderMap,
    ApiJson(body): ApiJson<CreateSelection>,
) -> Result<Response, ApiError> {
    let key = idempotency_key(&headers)?;
    // The request as sent is what a retry must repeat: an unseeded one is
    // the same request every time, whatever seed its first copy drew.
    let canonical = match &key {
        Some(_) => serde_json::to_value(&body)
            .map_err(|e| ApiError::Internal(format!("serialising the request: {e}")))?,
        None => serde_json::Value::Null,
    };
    let action = Name::parse("action", &body.action)?;
    let mode = Name::mode(body.mode.as_deref())?;
    let robot_id = Name::optional("robot_id", body.robot_id.as_deref())?;
    // An unseeded selection still gets a seed, from OS entropy, and reports
    // it, so that any answer can be replayed.
    let seed = body.seed.unwrap_or_else(rand::random::<u64>);
    let request = SelectRequest {
        action: action.as_str().to_string(),
        mode: mode.as_str().to_string(),
        object_class: body.object_class,
        robot_id: robot_id.map(|r| r.as_str().to_string()),
        seed,
        exclude: body.exclude,
    };
    let key = key.map(|k| (k, &canonical));
    match state.service.select(request, key, render_selection).await? {
        SelectionAnswer::Created { response, decision } => {
            state.metrics.observe_selection(decision.as_str());
            Ok(raw_json(StatusCode::CREATED, response))
        }
        SelectionAnswer::Replayed(response) => Ok(raw_json(StatusCode::OK, response)),
    }
}

/// One selection in a list.
#[derive(Debug, Serialize, ToSchema)]
pub struct SelectionSummary {
    pub selection_id: i64,
    pub action: String,
    pub mode: String,
    pub object_class: ClassDto,
    pub robot_id: Option<String>,
    pub decision: Decision,
    pub model_id: Option<i64>,
    /// The class whose model was selected.
    pub model_class: Option<ClassDto>,
    pub t: i64,
    /// The policy that made it: `paper` or `thompson:w=W`.
    pub policy: String,
    /// The probability that the policy made this choice (see the
    /// selection's `propensity`); null for selections stored before
    /// propensities were recorded.
    #[schema(minimum = 0.0, maximum = 1.0)]
    pub propensity: Option<f64>,
    /// How `propensity` was obtained (`exact`, `estimated:…`); null with it.
    #[schema(value_type = Option<super::contract::PropensityMethodSchema>)]
    pub propensity_method: Option<String>,
    pub created_at: String,
    /// The outcome reported for it, if any.
    pub outcome_id: Option<i64>,
    /// A model was selected and no outcome has been reported yet.
    pub pending: bool,
}

impl SelectionSummary {
    fn new(t: &Taxonomy, r: SelectionRecord) -> Self {
        SelectionSummary {
            selection_id: r.id,
            object_class: ClassDto::from_iri(t, &r.object_class),
            model_class: r.model_class.as_deref().map(|m| ClassDto::from_iri(t, m)),
            pending: r.model_id.is_some() && r.outcome_id.is_none(),
            action: r.action,
            mode: r.mode,
            robot_id: r.robot_id,
            decision: r.decision,
            model_id: r.model_id,
            t: r.t,
            policy: r.policy,
            propensity: r.propensity,
            propensity_method: r.propensity_method,
            created_at: r.created_at,
            outcome_id: r.outcome_id,
        }
    }
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListSelectionsQuery {
    /// `true`: only selections with a model still waiting for their outcome
    /// (a late outcome is still accepted); `false`: only the others.
    pub pending: Option<bool>,
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub action: Option<String>,
    /// Only this mode (any mode when absent).
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub mode: Option<String>,
    /// IRI or unique local name.
    #[param(value_type = Option<super::contract::ClassRefSchema>)]
    pub object_class: Option<String>,
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub robot_id: Option<String>,
}

/// Answered selections, oldest first (`order=desc`: newest first).
#[utoipa::path(
    get,
    path = "/v1/selections",
    tag = "selections",
    params(ListSelectionsQuery, IdListParams),
    responses(
        (status = 200, body = Page<SelectionSummary>),
        (status = 400, body = super::Problem),
        (status = 404, description = "Unknown class", body = super::Problem),
    )
)]
#[tracing::instrument(skip_all)]
async fn list_selections(
    State(state): State<SharedState>,
    ApiQuery(q): ApiQuery<ListSelectionsQuery>,
    ApiQuery(list): ApiQuery<IdListParams>,
) -> Result<ApiJson<Page<SelectionSummary>>, ApiError> {
    let paging = list.paging()?;
    let action = Name::optional("action", q.action.as_deref())?;
    let mode = Name::optional("mode", q.mode.as_deref())?;
    let robot_id = Name::optional("robot_id", q.robot_id.as_deref())?;
    let query = SelectionQuery {
        action: action.map(|a| a.as_str().to_string()),
        mode: mode.map(|m| m.as_str().to_string()),
        object_class: q.object_class,
        robot_id: robot_id.map(|r| r.as_str().to_string()),
        pending: q.pending,
    };
    let listed = state.service.list_selections(query, paging).await?;
    let t = listed.catalog.taxonomy();
    Ok(ApiJson(Page::of_ids(listed.page, |r| {
        SelectionSummary::new(t, r)
    })))
}

/// One selection, exactly as it was answered.
#[utoipa::path(
    get,
    path = "/v1/selections/{id}",
    tag = "selections",
    params(("id" = i64, Path, description = "Selection id")),
    responses((status = 200, body = SelectionDto), (status = 404, body = super::Problem))
)]
#[tracing::instrument(skip(state))]
async fn get_selection(
    State(state): State<SharedState>,
    ApiPath(id): ApiPath<i64>,
) -> Result<Response, ApiError> {
    let response = state.service.selection(id).await?;
    Ok(raw_json(StatusCode::OK, response))
}
