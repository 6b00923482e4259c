use std::cell::RefCell;
use std::collections::HashMap;

use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::classes::resolve;
use super::dto::PairStats;
use super::extract::{Page, decode_id_cursor, page_limit};
use super::models::{ModelDto, filter_class, page};
use super::{ApiError, ApiJson, ApiPath, ApiQuery, ClassDto, Name, SharedState};
use crate::catalog::ModelGroup;
use crate::ontology::{ClassId, ClusterMember, Taxonomy};
use crate::store::{self, NewSelection, SelectionFilter, SelectionRecord, StoreError};
use crate::suitability::{
    self, BetaParams, Candidate, Counts, Hyperparameters, SpecificationReason, SuitabilityState,
};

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

pub(super) fn to_json_text<T: Serialize>(value: &T) -> Result<String, ApiError> {
    serde_json::to_string(value).map_err(|e| ApiError::Internal(format!("serialising: {e}")))
}

/// How a selection was answered (paper Algorithm 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Decision {
    /// The object class has its own model, returned directly.
    OwnModel,
    /// The argmax of the recursive posterior over C_o.
    Generalised,
    /// No candidate: C_o is empty or every candidate was excluded.
    None,
}

impl Decision {
    pub fn as_str(self) -> &'static str {
        match self {
            Decision::OwnModel => "own_model",
            Decision::Generalised => "generalised",
            Decision::None => "none",
        }
    }
}

/// A model selection request.
#[derive(Debug, Deserialize, ToSchema)]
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

/// Upper bound on `exclude`, so a request cannot make the server resolve
/// an arbitrary number of names while it holds the writer.
const MAX_EXCLUDE: usize = 1000;

/// One member õ of C_o as this selection scored it.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct SelectionCandidate {
    pub object_class: ClassDto,
    /// `ancestor`, `sibling` or `child`.
    pub relation: String,
    /// s(o, õ).
    pub similarity: f64,
    pub model_id: i64,
    #[serde(flatten)]
    pub stats: PairStats,
    /// The |B|-draw estimate of P(S=1 | õ, o) used in this update (the exact
    /// mean for an excluded candidate, which is not updated).
    pub p_success: f64,
    /// P_t(õ | o).
    pub prior: f64,
    /// P_{t+1}(õ | o).
    pub posterior: f64,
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
    /// The model to execute; null when `decision` is `none`.
    pub model: Option<ModelDto>,
    /// Updates applied to the object's P_t, this one included.
    pub t: u64,
    /// C_o with each member's scores; empty for `own_model`.
    pub candidates: Vec<SelectionCandidate>,
    /// The specification heuristic: a new model should be learned for o.
    pub new_model_needed: bool,
    /// `empty_cluster`, `all_unsuitable` or null.
    pub new_model_reason: Option<String>,
    /// The seed of this selection's draws; pass it again to reproduce them.
    pub seed: u64,
    pub created_at: String,
}

thread_local! {
    /// C_o is rebuilt for every selection; reusing the buffer keeps the hot
    /// path from allocating it each time.
    static CLUSTER: RefCell<Vec<ClusterMember>> = const { RefCell::new(Vec::new()) };
}

/// The in-memory inputs of one selection.
struct Inputs<'a> {
    taxonomy: &'a Taxonomy,
    group: &'a ModelGroup,
    hyper: Hyperparameters,
    object: ClassId,
    excluded: &'a [ClassId],
    seed: u64,
}

/// The decision for an object without a usable own model, and the state to
/// store when it updated P_t.
struct Answer {
    decision: Decision,
    model: Option<ModelDto>,
    model_class: Option<String>,
    t: u64,
    candidates: Vec<SelectionCandidate>,
    reason: Option<SpecificationReason>,
    next: Option<SuitabilityState>,
}

/// Algorithm 1 after `getModel(o)` found nothing. Runs with no I/O: the
/// caller has read P_t and the pair counts inside its write transaction.
fn generalise(
    inputs: &Inputs<'_>,
    state: &SuitabilityState,
    counts: &HashMap<String, Counts>,
) -> Result<Answer, ApiError> {
    let t = inputs.taxonomy;
    CLUSTER.with_borrow_mut(|members| {
        t.cluster_into(inputs.object, &inputs.group.classes, members);
        // C_o only holds classes with a model, so every member is kept; the
        // model id and counts ride along in a parallel vector because
        // `select` takes the candidates as a plain slice.
        let mut cands: Vec<Candidate<'_>> = Vec::with_capacity(members.len());
        let mut extra: Vec<(&ClusterMember, i64, Counts)> = Vec::with_capacity(members.len());
        for m in members.iter() {
            let Some(model) = inputs.group.model(m.class) else {
                continue;
            };
            let key = t.iri(m.class);
            let c = counts.get(key).copied().unwrap_or_default();
            cands.push(Candidate {
                key,
                similarity: m.similarity,
                beta: inputs.hyper.posterior(c),
                eligible: inputs.excluded.binary_search(&m.class).is_err(),
            });
            extra.push((m, model.id, c));
        }
        let dto = |i: usize, p_success: f64, prior: f64, posterior: f64, chosen: bool| {
            let (cand, (m, model_id, c)) = (&cands[i], &extra[i]);
            SelectionCandidate {
                object_class: ClassDto::new(t, m.class),
                relation: m.relation.as_str().to_string(),
                similarity: m.similarity,
                model_id: *model_id,
                stats: PairStats::from_beta(*c, cand.beta),
                p_success,
                prior,
                posterior,
                chosen,
                excluded: !cand.eligible,
            }
        };

        if !cands.iter().any(|c| c.eligible) {
            // Nothing to choose from: P_t stays as it is, and o needs a model
            // of its own (an excluded cluster is as good as an empty one here).
            let keys: Vec<&str> = cands.iter().map(|c| c.key).collect();
            let candidates = state
                .carried_over(&keys)
                .into_iter()
                .enumerate()
                .map(|(i, p)| dto(i, cands[i].beta.mean(), p, p, false))
                .collect();
            return Ok(Answer {
                decision: Decision::None,
                model: None,
                model_class: None,
                t: state.t,
                candidates,
                reason: Some(SpecificationReason::EmptyCluster),
                next: None,
            });
        }

        let mut rng = ChaCha8Rng::seed_from_u64(inputs.seed);
        let selection = suitability::select(state, &cands, &inputs.hyper, &mut rng)?;
        let betas: Vec<BetaParams> = cands.iter().map(|c| c.beta).collect();
        let spec = suitability::specification(&betas, inputs.hyper.tau());
        let chosen = selection.chosen;
        let model = inputs
            .group
            .model(extra[chosen].0.class)
            .map(|m| ModelDto::new(t, m))
            .ok_or_else(|| ApiError::Internal("chosen candidate has no model".into()))?;
        let candidates = selection
            .scored
            .iter()
            .enumerate()
            .map(|(i, s)| dto(i, s.p_success, s.prior, s.posterior, i == chosen))
            .collect();
        Ok(Answer {
            decision: Decision::Generalised,
            model: Some(model),
            model_class: Some(cands[chosen].key.to_string()),
            t: selection.next.t,
            candidates,
            reason: spec.reason,
            next: Some(selection.next),
        })
    })
}

/// Selects an execution model for an object class (paper Algorithm 1).
///
/// If the class has its own active model it is returned directly. Otherwise
/// the recursive posterior P_{t+1} over its cluster C_o is computed from the
/// stored P_t, the similarities and a |B|-sample estimate of each
/// candidate's success probability; the argmax is returned and P_{t+1} is
/// stored with the selection, atomically. With no candidate the decision is
/// `none`. The answer is stored and can be read again by id.
#[utoipa::path(
    post,
    path = "/v1/selections",
    tag = "selections",
    request_body = CreateSelection,
    responses(
        (status = 201, description = "Selected (the decision may be `none`)", body = SelectionDto),
        (status = 400, description = "Malformed JSON", body = super::Problem),
        (status = 404, description = "Unknown class", body = super::Problem),
        (status = 422, description = "Invalid field or ambiguous class name", body = super::Problem),
    )
)]
#[tracing::instrument(skip_all)]
async fn create_selection(
    State(state): State<SharedState>,
    ApiJson(body): ApiJson<CreateSelection>,
) -> Result<Response, ApiError> {
    let action = Name::parse("action", &body.action)?;
    let mode = Name::mode(body.mode.as_deref())?;
    let robot_id = Name::optional("robot_id", body.robot_id.as_deref())?;
    if body.exclude.len() > MAX_EXCLUDE {
        return Err(ApiError::unprocessable(format!(
            "'exclude' lists more than {MAX_EXCLUDE} classes"
        )));
    }
    // An unseeded selection still gets a seed, from OS entropy, and reports
    // it, so that any answer can be replayed.
    let seed = body.seed.unwrap_or_else(rand::random::<u64>);

    // Everything from here on sees one consistent state: the writer is
    // exclusive, so no other selection or outcome can interleave between
    // reading P_t and storing P_{t+1}.
    let mut tx = state.store.begin_write().await?;
    let catalog = state.knowledge.snapshot();
    let t = catalog.taxonomy();
    let object = resolve(&catalog, "object_class", &body.object_class)?;
    let mut excluded = body
        .exclude
        .iter()
        .map(|r| resolve(&catalog, "exclude", r))
        .collect::<Result<Vec<ClassId>, ApiError>>()?;
    excluded.sort_unstable();
    excluded.dedup();
    let (action, mode) = (action.as_str(), mode.as_str());
    let object_iri = t.iri(object);
    let group = catalog.group(action, mode);
    let id = store::next_selection_id(&mut tx).await?;
    let p_t = store::get_state(&mut tx, action, mode, object_iri).await?;

    let own = group
        .model(object)
        .filter(|_| excluded.binary_search(&object).is_err());
    let outcome = match own {
        Some(model) => Answer {
            decision: Decision::OwnModel,
            model: Some(ModelDto::new(t, model)),
            model_class: Some(object_iri.to_string()),
            t: p_t.t,
            candidates: Vec::new(),
            reason: None,
            next: None,
        },
        None => {
            let counts = store::counts_for_object(&mut tx, action, mode, object_iri).await?;
            let inputs = Inputs {
                taxonomy: t,
                group,
                hyper: catalog.hyper(action),
                object,
                excluded: &excluded,
                seed,
            };
            generalise(&inputs, &p_t, &counts)?
        }
    };
    if let Some(next) = &outcome.next {
        store::put_state(&mut tx, action, mode, object_iri, next).await?;
    }
    let dto = SelectionDto {
        selection_id: id,
        action: action.to_string(),
        mode: mode.to_string(),
        object_class: ClassDto::new(t, object),
        robot_id: robot_id.as_ref().map(|r| r.as_str().to_string()),
        decision: outcome.decision,
        model: outcome.model,
        t: outcome.t,
        candidates: outcome.candidates,
        new_model_needed: outcome.reason.is_some(),
        new_model_reason: outcome.reason.map(|r| r.as_str().to_string()),
        seed,
        created_at: store::now(),
    };
    let text = to_json_text(&dto)?;
    store::insert_selection(
        &mut tx,
        &NewSelection {
            id,
            action,
            mode,
            object_class: object_iri,
            robot_id: robot_id.as_ref().map(Name::as_str),
            decision: outcome.decision.as_str(),
            model_id: dto.model.as_ref().map(|m| m.id),
            model_class: outcome.model_class.as_deref(),
            t: i64::try_from(outcome.t).unwrap_or(i64::MAX),
            response: &text,
            created_at: &dto.created_at,
        },
    )
    .await?;
    tx.commit().await.map_err(StoreError::from)?;
    state.metrics.observe_selection(outcome.decision.as_str());
    Ok(raw_json(StatusCode::CREATED, text))
}

/// One selection in a list.
#[derive(Debug, Serialize, ToSchema)]
pub struct SelectionSummary {
    pub selection_id: i64,
    pub action: String,
    pub mode: String,
    pub object_class: ClassDto,
    pub robot_id: Option<String>,
    pub decision: String,
    pub model_id: Option<i64>,
    /// The class whose model was selected.
    pub model_class: Option<ClassDto>,
    pub t: i64,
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
    /// Page size, 1 to 1000 (default 100).
    #[param(minimum = 1, maximum = 1000)]
    pub limit: Option<i64>,
    /// The `next_cursor` of the previous page.
    #[param(value_type = Option<super::contract::IdCursorSchema>)]
    pub cursor: Option<String>,
}

/// Answered selections, oldest first.
#[utoipa::path(
    get,
    path = "/v1/selections",
    tag = "selections",
    params(ListSelectionsQuery),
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
) -> Result<ApiJson<Page<SelectionSummary>>, ApiError> {
    let limit = page_limit(q.limit)?;
    let after_id = decode_id_cursor(q.cursor.as_deref())?;
    let action = Name::optional("action", q.action.as_deref())?;
    let mode = Name::optional("mode", q.mode.as_deref())?;
    let robot_id = Name::optional("robot_id", q.robot_id.as_deref())?;
    let catalog = state.knowledge.snapshot();
    let object_class = filter_class(&catalog, "object_class", q.object_class.as_deref())?;
    let mut conn = state.store.read().await?;
    let mut rows = store::list_selections(
        &mut conn,
        &SelectionFilter {
            action: action.as_ref().map(Name::as_str),
            mode: mode.as_ref().map(Name::as_str),
            object_class: object_class.as_deref(),
            robot_id: robot_id.as_ref().map(Name::as_str),
            pending: q.pending,
            after_id,
            limit: limit + 1,
        },
    )
    .await?;
    Ok(ApiJson(page(
        rows.drain(..),
        limit,
        |r| r.id,
        |r| SelectionSummary::new(catalog.taxonomy(), r),
    )))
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
    let mut conn = state.store.read().await?;
    let record = store::get_selection(&mut conn, id)
        .await?
        .ok_or_else(|| ApiError::not_found(format!("no selection with id {id}")))?;
    Ok(raw_json(StatusCode::OK, record.response))
}
