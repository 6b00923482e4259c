//! The paper's two heuristics (Section IV-B) on exact posterior means, and
//! promotion of a model to its class's parent when the generalisation
//! heuristic holds.

use std::collections::HashMap;
use std::sync::Arc;

use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::classes::resolve;
use super::dto::{GeneralisationReasonDto, NewModelReason, PairStats, RelationDto};
use super::models::ModelDto;
use super::{ApiError, ApiJson, ApiPath, ApiQuery, ClassDto, Name, SharedState};
use crate::catalog::{Catalog, ModelGroup};
use crate::ontology::{ClassId, ClusterMember};
use crate::service::catalog;
use crate::store::{self, ModelFilter, NewModel, StoreError};
use crate::suitability::{
    BetaParams, Counts, GeneralisationReason, Hyperparameters, generalisation, specification,
};

pub fn router() -> OpenApiRouter<SharedState> {
    OpenApiRouter::new()
        .routes(routes!(generalisation_check))
        .routes(routes!(specification_check))
        .routes(routes!(promote))
}

/// One member of C_o with its model and the counts of that model on o.
#[derive(Debug, Clone, Copy)]
pub(super) struct Assessed {
    pub member: ClusterMember,
    pub model_id: i64,
    pub counts: Counts,
    pub beta: BetaParams,
}

/// C_o of `o` in `group`, each member with the Beta of its model used on o.
/// `counts` maps a model class IRI to its counts on o.
pub(super) fn assess_cluster(
    catalog: &Catalog,
    group: &ModelGroup,
    hyper: &Hyperparameters,
    o: ClassId,
    mut counts: impl FnMut(&str) -> Counts,
) -> Vec<Assessed> {
    let t = catalog.taxonomy();
    t.cluster(o, &group.classes)
        .into_iter()
        .filter_map(|member| {
            let model = group.model(member.class)?;
            let c = counts(t.iri(member.class));
            Some(Assessed {
                member,
                model_id: model.id,
                counts: c,
                beta: hyper.posterior(c),
            })
        })
        .collect()
}

/// The specification heuristic with the own-model case in front of it.
pub(super) fn specify(
    own_model: bool,
    candidates: &[Assessed],
    tau: f64,
) -> (bool, Option<NewModelReason>) {
    if own_model {
        return (false, Some(NewModelReason::OwnModel));
    }
    let betas: Vec<BetaParams> = candidates.iter().map(|a| a.beta).collect();
    let s = specification(&betas, tau);
    (s.new_model_needed, s.reason.map(NewModelReason::from))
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
}

/// M_o used on one sibling õ of o.
#[derive(Debug, Serialize, ToSchema)]
pub struct SiblingDto {
    pub object_class: ClassDto,
    #[serde(flatten)]
    pub stats: PairStats,
    /// Exact posterior mean of P(S=1 | M_o used on õ).
    pub p_success: f64,
    /// Whether p_success >= tau.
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
    /// Every sibling meets tau (and there is at least one).
    pub general: bool,
    pub reason: GeneralisationReasonDto,
    /// Every sibling of o in the taxonomy, tried or not, by IRI.
    pub siblings: Vec<SiblingDto>,
}

/// Computes the generalisation heuristic for the model of `o` from the
/// counts of that model class on each object (keyed by object IRI).
fn assess_generalisation(
    catalog: &Catalog,
    action: &Name,
    mode: &Name,
    o: ClassId,
    model_id: i64,
    counts: &HashMap<String, Counts>,
) -> GeneralisationDto {
    let t = catalog.taxonomy();
    let hyper = catalog.hyper(action.as_str());
    let tau = hyper.tau();
    let mut siblings = t.siblings(o);
    siblings.sort_unstable_by(|&a, &b| t.iri(a).cmp(t.iri(b)));
    let per_sibling: Vec<(ClassId, Counts, BetaParams)> = siblings
        .iter()
        .map(|&s| {
            let c = counts.get(t.iri(s)).copied().unwrap_or_default();
            (s, c, hyper.posterior(c))
        })
        .collect();
    let betas: Vec<BetaParams> = per_sibling.iter().map(|x| x.2).collect();
    let g = generalisation(&betas, tau);
    GeneralisationDto {
        action: action.as_str().to_string(),
        mode: mode.as_str().to_string(),
        model_class: ClassDto::new(t, o),
        model_id,
        parents: t.parents(o).iter().map(|&p| ClassDto::new(t, p)).collect(),
        tau,
        general: g.general,
        reason: g.reason.into(),
        siblings: per_sibling
            .iter()
            .zip(&g.meets)
            .map(|(&(s, c, b), &meets)| SiblingDto {
                object_class: ClassDto::new(t, s),
                stats: PairStats::from_beta(c, b),
                p_success: b.mean(),
                meets,
            })
            .collect(),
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
        (status = 404, description = "Unknown class, or the class has no active model for the action and mode", body = super::Problem),
        (status = 422, body = super::Problem),
    )
)]
#[tracing::instrument(skip(state))]
async fn generalisation_check(
    State(state): State<SharedState>,
    ApiQuery(q): ApiQuery<GeneralisationQuery>,
) -> Result<ApiJson<GeneralisationDto>, ApiError> {
    let action = Name::parse("action", &q.action)?;
    let mode = Name::mode(q.mode.as_deref())?;
    let catalog = state.knowledge.snapshot();
    let o = resolve(&catalog, "model_class", &q.model_class)?;
    let model = catalog
        .group(action.as_str(), mode.as_str())
        .model(o)
        .ok_or_else(|| no_model(&catalog, o, &action, &mode))?;
    let mut conn = state.store.read().await?;
    let counts = store::counts_for_model_class(
        &mut conn,
        action.as_str(),
        mode.as_str(),
        model.object_class.as_str(),
    )
    .await?;
    Ok(ApiJson(assess_generalisation(
        &catalog, &action, &mode, o, model.id, &counts,
    )))
}

fn no_model(catalog: &Catalog, o: ClassId, action: &Name, mode: &Name) -> ApiError {
    ApiError::not_found(format!(
        "class {} has no active model for action '{}', mode '{}'",
        catalog.taxonomy().iri(o),
        action.as_str(),
        mode.as_str()
    ))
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
    pub object_class: ClassDto,
    /// `ancestor`, `sibling` or `child`.
    pub relation: RelationDto,
    pub similarity: f64,
    pub model_id: i64,
    #[serde(flatten)]
    pub stats: PairStats,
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
        (status = 404, body = super::Problem),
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
    let catalog = state.knowledge.snapshot();
    let t = catalog.taxonomy();
    let o = resolve(&catalog, "object_class", &q.object_class)?;
    let group = catalog.group(action.as_str(), mode.as_str());
    let hyper = catalog.hyper(action.as_str());
    let tau = hyper.tau();
    let mut conn = state.store.read().await?;
    let counts =
        store::counts_for_object(&mut conn, action.as_str(), mode.as_str(), t.iri(o)).await?;
    let assessed = assess_cluster(&catalog, group, &hyper, o, |m| {
        counts.get(m).copied().unwrap_or_default()
    });
    let own = group.model(o).map(|m| m.id);
    let (new_model_needed, reason) = specify(own.is_some(), &assessed, tau);
    Ok(ApiJson(SpecificationDto {
        action: action.as_str().to_string(),
        mode: mode.as_str().to_string(),
        object_class: ClassDto::new(t, o),
        own_model: own,
        tau,
        new_model_needed,
        reason,
        candidates: assessed
            .iter()
            .map(|a| SpecificationCandidate {
                object_class: ClassDto::new(t, a.member.class),
                relation: a.member.relation.into(),
                similarity: a.member.similarity,
                model_id: a.model_id,
                stats: PairStats::from_beta(a.counts, a.beta),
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

impl From<ApiError> for PromoteError {
    fn from(e: ApiError) -> Self {
        PromoteError::Api(e)
    }
}

impl From<StoreError> for PromoteError {
    fn from(e: StoreError) -> Self {
        PromoteError::Api(e.into())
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
    let (created, check, catalog) = catalog::change(
        &state.store,
        &state.knowledge,
        async |tx, catalog| -> Result<_, PromoteError> {
    let t = catalog.taxonomy();
    let source = match store::get_model(tx, id).await? {
        Some(m) if m.retired_at.is_none() => m,
        Some(_) => return Err(ApiError::not_found(format!("model {id} is retired")).into()),
        None => return Err(ApiError::not_found(format!("no model with id {id}")).into()),
    };
    let action = Name::parse("action", &source.action)?;
    let mode = Name::parse("mode", &source.mode)?;
    let o = match t.lookup(&source.object_class) {
        Ok(c) if t.iri(c) == source.object_class => c,
        _ => {
            return Err(PromoteError::Refused {
                reason: "class_not_in_ontology",
                detail: format!(
                    "model {id} is for class {}, which the active ontology does not contain",
                    source.object_class
                ),
            });
        }
    };
    let parents = t.parents(o).to_vec();
    if parents.contains(&t.root()) {
        return Err(PromoteError::Refused {
            reason: "parent_is_root",
            detail: format!(
                "the parent of {} is owl:Thing, the root; a model is not promoted to everything",
                t.iri(o)
            ),
        });
    }
    let counts = store::counts_for_model_class(
        tx,
        action.as_str(),
        mode.as_str(),
        &source.object_class,
    )
    .await?;
    let check = assess_generalisation(&catalog, &action, &mode, o, id, &counts);
    if !check.general {
        if check.siblings.is_empty() {
            return Err(PromoteError::Refused {
                reason: GeneralisationReason::NoSiblings.as_str(),
                detail: format!(
                    "{} has no siblings, so nothing shows the model generalises",
                    t.iri(o)
                ),
            });
        }
        let below: Vec<&str> = check
            .siblings
            .iter()
            .filter(|s| !s.meets)
            .map(|s| s.object_class.name.as_str())
            .collect();
        return Err(PromoteError::Refused {
            reason: GeneralisationReason::SiblingsBelowTau.as_str(),
            detail: format!(
                "the generalisation heuristic does not hold: siblings below tau = {}: {}",
                check.tau,
                below.join(", ")
            ),
        });
    }
    for &p in &parents {
        let existing = store::list_models(
            tx,
            &ModelFilter {
                action: Some(action.as_str()),
                mode: Some(mode.as_str()),
                object_class: Some(t.iri(p)),
                include_retired: false,
                after_id: 0,
                limit: 1,
            },
        )
        .await?;
        if let Some(m) = existing.first() {
            return Err(PromoteError::Refused {
                reason: "parent_has_model",
                detail: format!(
                    "parent {} already has an active model ({}) for action '{}', mode '{}'",
                    t.iri(p),
                    m.id,
                    action.as_str(),
                    mode.as_str()
                ),
            });
        }
    }
    let mut created = Vec::with_capacity(parents.len());
    for &p in &parents {
        let name = format!("{} (promoted to {})", source.name, t.name(p));
        let (model, _) = store::insert_model(
            tx,
            &NewModel {
                action: action.as_str(),
                mode: mode.as_str(),
                object_class: t.iri(p),
                name: &name,
                parameters: &source.parameters,
                uri: source.uri.as_deref(),
                training_executions: source.training_executions,
                training_successes: source.training_successes,
                promoted_from: Some(id),
            },
            false,
        )
        .await?;
        created.push(model);
    }
    let models = store::active_models(tx).await?;
    let actions = store::list_actions(tx).await?;
    let next = Catalog::new(Arc::clone(&catalog.ontology), models, actions);
    Ok(((created, check, catalog), next))
        },
    )
    .await?;
    let t = catalog.taxonomy();
    tracing::info!(
        from = id,
        to = ?created.iter().map(|m| m.id).collect::<Vec<_>>(),
        "model promoted"
    );
    Ok((
        StatusCode::CREATED,
        ApiJson(PromotionDto {
            promoted_from: id,
            models: created.iter().map(|m| ModelDto::new(t, m)).collect(),
            generalisation: check,
        }),
    ))
}
