//! Read-only views for dashboards. They compute exact posterior means and
//! never sample or write, so looking never changes what a robot gets next.

use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::{CandidateCore, NewModelReason};
use super::extract::{KeyListParams, Page};
use super::{ApiError, ApiJson, ApiQuery, ClassDto, Name, SharedState};
use crate::catalog::Catalog;
use crate::service::views::{Standing, SuitabilityView};
use crate::store::RobotActivity;

pub fn router() -> OpenApiRouter<SharedState> {
    OpenApiRouter::new()
        .routes(routes!(suitability))
        .routes(routes!(robots))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct SuitabilityQuery {
    /// One action; without it, every (action, mode) with active models, as
    /// a list (`items`, one page).
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub action: Option<String>,
    /// Qualitative mode (default `default` with an action; without an
    /// action, every mode unless one is given).
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub mode: Option<String>,
    /// One object class (IRI or unique local name); without it, every class
    /// with outcomes or suitability state for the action and mode.
    #[param(value_type = Option<super::contract::ClassRefSchema>)]
    pub object_class: Option<String>,
    /// Without `object_class`: also list every class that has its own
    /// active model of the group but no outcome or P_t yet (default false).
    pub include_untried: Option<bool>,
}

/// `/v1/suitability` with an action: its standing; without: the standing
/// of every (action, mode) with models.
#[derive(Debug, Serialize, ToSchema)]
#[serde(untagged)]
pub enum SuitabilityAnswer {
    One(SuitabilityDto),
    Every(Page<SuitabilityDto>),
}

/// One member õ of C_o with its current standing.
#[derive(Debug, Serialize, ToSchema)]
pub struct SuitabilityCandidate {
    #[serde(flatten)]
    pub core: CandidateCore,
    /// Deprecated (0.x only): the exact posterior `mean` under its old name
    /// (never sampled here).
    #[schema(deprecated)]
    pub p_success: f64,
    /// The exact posterior `mean` is ≥ τ.
    pub meets_tau: bool,
    /// The stored P_t(õ | o) carried over to the current C_o, as the next
    /// selection will start from it.
    pub prior: f64,
}

/// The standing of one object class.
#[derive(Debug, Serialize, ToSchema)]
pub struct ObjectSuitability {
    pub object_class: ClassDto,
    /// The id of o's own active model, if it has one (selections then use it directly).
    pub own_model: Option<i64>,
    /// Selections applied to o's P_t so far.
    pub t: u64,
    /// The paper's o*: the candidate with the highest exact mean among those
    /// with mean ≥ τ, or null (the paper's '/').
    pub best: Option<ClassDto>,
    /// Some candidate's exact mean is ≥ τ (so `best` is not null).
    pub meets_tau: bool,
    /// Deprecated (0.x only): the old name of `meets_tau`.
    #[schema(deprecated)]
    pub generalises: bool,
    /// The specification heuristic (false when o has its own model).
    pub new_model_needed: bool,
    /// `empty_cluster`, `all_unsuitable`, `own_model` or null.
    pub new_model_reason: Option<NewModelReason>,
    /// One sentence for a person: the model a selection would rely on (the
    /// best that meets τ), or why there is none yet (do not parse it).
    pub explanation: String,
    pub candidates: Vec<SuitabilityCandidate>,
}

/// Suitability of models for objects, per (action, mode).
#[derive(Debug, Serialize, ToSchema)]
pub struct SuitabilityDto {
    pub action: String,
    pub mode: String,
    pub tau: f64,
    /// By object class IRI.
    pub objects: Vec<ObjectSuitability>,
    /// IRIs of classes with experience that the active ontology does not
    /// contain (their experience is kept for a later ontology version).
    pub unresolved: Vec<String>,
}

impl ObjectSuitability {
    pub(super) fn new(catalog: &Catalog, s: &Standing) -> Self {
        let t = catalog.taxonomy();
        let tau = s.tau;
        ObjectSuitability {
            explanation: s.explanation.clone(),
            object_class: ClassDto::new(t, s.object),
            own_model: s.own_model,
            t: s.t,
            best: s.best.map(|c| ClassDto::new(t, c)),
            meets_tau: s.best.is_some(),
            generalises: s.best.is_some(),
            new_model_needed: s.new_model_needed,
            new_model_reason: match s.own_model {
                Some(_) => Some(NewModelReason::OwnModel),
                None => s.reason.map(NewModelReason::from),
            },
            candidates: s
                .candidates
                .iter()
                .map(|c| {
                    let a = &c.assessed;
                    SuitabilityCandidate {
                        core: CandidateCore::new(t, a),
                        p_success: a.beta.mean(),
                        meets_tau: a.beta.mean() >= tau,
                        prior: c.prior,
                    }
                })
                .collect(),
        }
    }
}

/// How suitable each candidate model is for an object class, without
/// changing anything.
///
/// For one object class, or for every class with outcomes or suitability
/// state (with `include_untried=true` also the classes that have their own
/// model but no experience yet). With `action`, one (action, mode); without
/// it, `{items, next_cursor}` with one such document per (action, mode)
/// with active models, by action and mode, all read from one snapshot
/// (`next_cursor` is always null). `p_success` is the exact posterior mean
/// (selections sample it, this view does not) and `prior` the stored P_t;
/// no state is written.
#[utoipa::path(
    get,
    path = "/v1/suitability",
    tag = "dashboards",
    params(SuitabilityQuery),
    responses(
        (status = 200, body = SuitabilityAnswer),
        (status = 400, body = super::Problem),
        (status = 404, body = super::Problem),
        (status = 422, body = super::Problem),
    )
)]
#[tracing::instrument(skip(state))]
async fn suitability(
    State(state): State<SharedState>,
    ApiQuery(q): ApiQuery<SuitabilityQuery>,
) -> Result<ApiJson<SuitabilityAnswer>, ApiError> {
    let untried = q.include_untried.unwrap_or(false);
    let Some(action) = q.action.as_deref() else {
        let mode = q.mode.as_deref().map(|m| Name::mode(Some(m))).transpose()?;
        let views = state
            .service
            .suitability_of_every_group(
                mode.map(|m| m.as_str().to_string()),
                q.object_class.as_deref(),
                untried,
            )
            .await?;
        return Ok(ApiJson(SuitabilityAnswer::Every(Page::whole(
            views.into_iter().map(SuitabilityDto::from).collect(),
        ))));
    };
    let action = Name::parse("action", action)?;
    let mode = Name::mode(q.mode.as_deref())?;
    let view = state
        .service
        .suitability(
            action.as_str().to_string(),
            mode.as_str().to_string(),
            q.object_class.as_deref(),
            untried,
        )
        .await?;
    Ok(ApiJson(SuitabilityAnswer::One(SuitabilityDto::from(view))))
}

impl From<SuitabilityView> for SuitabilityDto {
    fn from(view: SuitabilityView) -> Self {
        SuitabilityDto {
            objects: view
                .objects
                .iter()
                .map(|o| ObjectSuitability::new(&view.catalog, o))
                .collect(),
            action: view.action,
            mode: view.mode,
            tau: view.tau,
            unresolved: view.unresolved,
        }
    }
}

/// What one robot has done.
#[derive(Debug, Serialize, ToSchema)]
pub struct RobotDto {
    pub robot_id: String,
    /// Selections it asked for.
    pub selections: i64,
    /// Outcomes it reported.
    pub outcomes: i64,
    pub successes: i64,
    pub failures: i64,
    /// Time of its latest selection or outcome (RFC 3339 UTC).
    pub last_seen: Option<String>,
}

impl From<RobotActivity> for RobotDto {
    fn from(r: RobotActivity) -> Self {
        RobotDto {
            robot_id: r.robot_id,
            selections: r.selections,
            outcomes: r.outcomes,
            successes: r.successes,
            failures: r.failures,
            last_seen: r.last_seen,
        }
    }
}

/// Every robot that asked for a selection or reported an outcome, by id
/// (byte order), with its counts, one page at a time. Requests sent without
/// a `robot_id` are not counted.
#[utoipa::path(
    get,
    path = "/v1/robots",
    tag = "dashboards",
    params(KeyListParams),
    responses((status = 200, body = Page<RobotDto>), (status = 400, body = super::Problem))
)]
#[tracing::instrument(skip_all)]
async fn robots(
    State(state): State<SharedState>,
    ApiQuery(list): ApiQuery<KeyListParams>,
) -> Result<ApiJson<Page<RobotDto>>, ApiError> {
    let (robots, next) = state.service.robots(list.after()?, list.limit).await?;
    Ok(ApiJson(Page::keyed(
        robots.into_iter().map(RobotDto::from).collect(),
        next.as_deref(),
    )))
}
