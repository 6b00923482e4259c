//! The paper's two heuristics (Section IV-B) on exact posterior means, and
//! promotion of a model to its class's parent when the generalisation
//! heuristic holds.

use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::{CandidateCore, GeneralisationReasonDto, NewModelReason, PairStats};
use super::models::ModelDto;
use super::{ApiError, ApiJson, ApiPath, ApiQuery, ClassDto, Name, SharedState};
use crate::service::heuristics::GeneralisationCheck;
use crate::service::promote;

pub fn router() -> OpenApiRouter<SharedState> {
    OpenApiRouter::new()
        .routes(routes!(generalisation_check))
        .routes(routes!(specification_check))
        .routes(routes!(promote))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct GeneralisationQuery {
    #[param(value_type = super::contract::NameSchema)]
    pub action: String,
    /// Qualitative mode (default `default`).
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub mode: Option<String>,
    /// The class o whose model M_o is checked (IRI or unique local name).
    #[param(value_type = super::contract::ClassRefSchema)]
    pub model_class: String,
    /// A model of `model_class` in this action and mode, active or retired,
    /// to check on its own record (default: the class's active model). A
    /// model replaced without `carry_evidence` keeps its record, and its
    /// successor starts from the prior.
    #[param(minimum = 1)]
    pub model_id: Option<i64>,
}

/// M_o used on one sibling õ of o.
#[derive(Debug, Serialize, ToSchema)]
pub struct SiblingDto {
    pub object_class: ClassDto,
    #[serde(flatten)]
    pub stats: PairStats,
    /// Deprecated (0.x only): the exact posterior `mean` under its old name.
    #[schema(deprecated)]
    pub p_success: f64,
    /// The exact posterior `mean` of P(S=1 | M_o used on õ) is ≥ τ.
    pub meets_tau: bool,
    /// Deprecated (0.x only): the old name of `meets_tau`.
    #[schema(deprecated)]
    pub meets: bool,
}

/// The generalisation heuristic for one model.
#[derive(Debug, Serialize, ToSchema)]
pub struct GeneralisationDto {
    pub action: String,
    pub mode: String,
    pub model_class: ClassDto,
    pub model_id: i64,
    /// The classes M_o would be transferred to.
    pub parents: Vec<ClassDto>,
    pub tau: f64,
    /// The heuristic holds: every sibling meets τ (and there is at least one).
    pub meets_tau: bool,
    /// Deprecated (0.x only): the old name of `meets_tau`.
    #[schema(deprecated)]
    pub general: bool,
    pub reason: GeneralisationReasonDto,
    /// Every sibling of o in the taxonomy, tried or not, by IRI.
    pub siblings: Vec<SiblingDto>,
    /// One sentence for a person: the verdict and the sibling with the
    /// lowest mean, which decides it (do not parse it).
    pub explanation: String,
}

impl From<&GeneralisationCheck> for GeneralisationDto {
    fn from(c: &GeneralisationCheck) -> Self {
        let t = c.catalog.taxonomy();
        GeneralisationDto {
            action: c.action.clone(),
            mode: c.mode.clone(),
            model_class: ClassDto::new(t, c.o),
            model_id: c.model_id,
            parents: c.parents.iter().map(|&p| ClassDto::new(t, p)).collect(),
            tau: c.tau,
            meets_tau: c.verdict.general,
            general: c.verdict.general,
            reason: c.verdict.reason.into(),
            explanation: c.explanation.clone(),
            siblings: c
                .siblings
                .iter()
                .map(|s| SiblingDto {
                    object_class: ClassDto::new(t, s.class),
                    stats: PairStats::from_beta(s.counts, s.beta),
                    p_success: s.beta.mean(),
                    meets_tau: s.meets,
                    meets: s.meets,
                })
                .collect(),
        }
    }
}

/// Generalisation heuristic: can M_o be transferred to o's parent?
///
/// It holds when every sibling õ of o (every one in the taxonomy, tried or
/// not: an untried sibling has the prior mean) has an exact posterior mean
/// P(S=1 | M_o used on õ) >= tau. A class without siblings never
/// generalises (`no_siblings`): nothing shows the model carries over.
#[utoipa::path(
    get,
    path = "/v1/heuristics/generalisation",
    tag = "heuristics",
    params(GeneralisationQuery),
    responses(
        (status = 200, body = GeneralisationDto),
        (status = 400, body = super::Problem),
        (status = 404, description = "Unknown class, the class has no active model for the action and mode, no model `model_id`, unknown action (not in use: no stored hyperparameters, no active model) or unknown mode (no model of the action was ever registered in it; `default` always is known); `suggestions` lists close names", body = super::Problem),
        (status = 422, description = "`model_id` is a model of another action, mode or class, or an ambiguous class name", body = super::Problem),
    )
)]
#[tracing::instrument(skip(state))]
async fn generalisation_check(
    State(state): State<SharedState>,
    ApiQuery(q): ApiQuery<GeneralisationQuery>,
) -> Result<ApiJson<GeneralisationDto>, ApiError> {
    let action = Name::parse("action", &q.action)?;
    let mode = Name::mode(q.mode.as_deref())?;
    let check = state
        .service
        .generalisation_check(action.as_str(), mode.as_str(), &q.model_class, q.model_id)
        .await?;
    Ok(ApiJson(GeneralisationDto::from(&check)))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct SpecificationQuery {
    #[param(value_type = super::contract::NameSchema)]
    pub action: String,
    /// Qualitative mode (default `default`).
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub mode: Option<String>,
    /// The object class o (IRI or unique local name).
    #[param(value_type = super::contract::ClassRefSchema)]
    pub object_class: String,
}

/// One member õ of C_o, as the specification heuristic sees it.
#[derive(Debug, Serialize, ToSchema)]
pub struct SpecificationCandidate {
    #[serde(flatten)]
    pub core: CandidateCore,
    /// Exact posterior mean of P(S=0 | M_õ used on o).
    pub p_failure: f64,
    /// Whether p_failure >= tau.
    pub unsuitable: bool,
}

/// The specification heuristic for one object class.
#[derive(Debug, Serialize, ToSchema)]
pub struct SpecificationDto {
    pub action: String,
    pub mode: String,
    pub object_class: ClassDto,
    /// The id of o's own active model, if it has one.
    pub own_model: Option<i64>,
    pub tau: f64,
    pub new_model_needed: bool,
    /// `empty_cluster` (C_o is empty), `all_unsuitable` (every candidate has
    /// p_failure >= tau), `own_model` (o has its own model, so none is
    /// needed) or null (some candidate may still work).
    pub reason: Option<NewModelReason>,
    /// The members of C_o, as in `/v1/clusters`.
    pub candidates: Vec<SpecificationCandidate>,
    /// One sentence for a person: the verdict and the candidate least
    /// likely to fail, which decides it (do not parse it).
    pub explanation: String,
}

/// Specification heuristic: does o need a model of its own?
///
/// A new model is needed when C_o is empty, or when every candidate õ has an
/// exact posterior mean P(S=0 | M_õ used on o) >= tau. When o already has
/// its own model, `new_model_needed` is false with reason `own_model`.
#[utoipa::path(
    get,
    path = "/v1/heuristics/specification",
    tag = "heuristics",
    params(SpecificationQuery),
    responses(
        (status = 200, body = SpecificationDto),
        (status = 400, body = super::Problem),
        (status = 404, description = "Unknown class, or unknown action (not in use: no stored hyperparameters, no active model; `suggestions` lists close names)", body = super::Problem),
        (status = 422, body = super::Problem),
    )
)]
#[tracing::instrument(skip(state))]
async fn specification_check(
    State(state): State<SharedState>,
    ApiQuery(q): ApiQuery<SpecificationQuery>,
) -> Result<ApiJson<SpecificationDto>, ApiError> {
    let action = Name::parse("action", &q.action)?;
    let mode = Name::mode(q.mode.as_deref())?;
    let check = state
        .service
        .specification_check(action.as_str(), mode.as_str(), &q.object_class)
        .await?;
    let t = check.catalog.taxonomy();
    let (new_model_needed, reason) = match check.own_model {
        Some(_) => (false, Some(NewModelReason::OwnModel)),
        None => (
            check.verdict.new_model_needed,
            check.verdict.reason.map(NewModelReason::from),
        ),
    };
    let tau = check.tau;
    Ok(ApiJson(SpecificationDto {
        action: action.as_str().to_string(),
        mode: mode.as_str().to_string(),
        object_class: ClassDto::new(t, check.o),
        own_model: check.own_model,
        tau,
        new_model_needed,
        reason,
        explanation: check.explanation.clone(),
        candidates: check
            .candidates
            .iter()
            .map(|a| SpecificationCandidate {
                core: CandidateCore::new(t, a),
                p_failure: a.beta.mean_failure(),
                unsuitable: a.beta.mean_failure() >= tau,
            })
            .collect(),
    }))
}

/// The result of a promotion.
#[derive(Debug, Serialize, ToSchema)]
pub struct PromotionDto {
    /// The id of the model that was promoted.
    pub promoted_from: i64,
    /// The new models, one per parent of its class.
    pub models: Vec<ModelDto>,
    /// The heuristic as it held when the models were registered.
    pub generalisation: GeneralisationDto,
}

/// Why a promotion is refused, as a problem with a machine-readable `reason`.
#[derive(Debug)]
enum PromoteError {
    Api(ApiError),
    Refused {
        reason: &'static str,
        detail: String,
    },
}

impl From<promote::PromoteError> for PromoteError {
    fn from(e: promote::PromoteError) -> Self {
        match e {
            promote::PromoteError::Refused { reason, detail } => {
                PromoteError::Refused { reason, detail }
            }
            promote::PromoteError::Service(e) => PromoteError::Api(e.into()),
        }
    }
}

impl IntoResponse for PromoteError {
    fn into_response(self) -> Response {
        match self {
            PromoteError::Api(e) => e.into_response(),
            PromoteError::Refused { reason, detail } => {
                let mut problem = ApiError::Conflict(detail).problem();
                problem.extra.insert("reason".into(), reason.into());
                let mut response = (StatusCode::CONFLICT, axum::Json(problem)).into_response();
                response.headers_mut().insert(
                    header::CONTENT_TYPE,
                    HeaderValue::from_static("application/problem+json"),
                );
                response
            }
        }
    }
}

/// Promote a model to its class's parent(s) (generalisation heuristic).
///
/// When the generalisation heuristic holds for M_o, registers a copy of it
/// (same action, mode, parameters, uri and training figures; the name gets a
/// ` (promoted to Parent)` suffix; `promoted_from` = this model) for every
/// parent of o, in one transaction. Refused with 409 and a `reason`:
/// `siblings_below_tau` or `no_siblings` when the heuristic does not hold,
/// `parent_is_root` when o's parent is owl:Thing (a model for everything
/// would be in every cluster as an ancestor, which is not what the
/// heuristic's evidence shows), `parent_has_model` when a parent already has
/// an active model for the action and mode (also the answer to a repeated
/// promotion), `class_not_in_ontology` when o is not in the active ontology.
#[utoipa::path(
    post,
    path = "/v1/models/{id}/promote",
    tag = "heuristics",
    params(("id" = i64, Path, description = "The model M_o")),
    responses(
        (status = 201, description = "Registered for every parent", body = PromotionDto),
        (status = 400, body = super::Problem),
        (status = 404, description = "Unknown or retired model", body = super::Problem),
        (status = 409, description = "Refused; `reason` says why", body = super::Problem),
    )
)]
#[tracing::instrument(skip(state))]
async fn promote(
    State(state): State<SharedState>,
    ApiPath(id): ApiPath<i64>,
) -> Result<(StatusCode, ApiJson<PromotionDto>), PromoteError> {
    let promotion = state.service.promote(id).await?;
    let t = promotion.check.catalog.taxonomy();
    Ok((
        StatusCode::CREATED,
        ApiJson(PromotionDto {
            promoted_from: promotion.promoted_from,
            models: promotion
                .models
                .iter()
                .map(|m| ModelDto::new(t, m))
                .collect(),
            generalisation: GeneralisationDto::from(&promotion.check),
        }),
    ))
}
