use axum::extract::State;
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::extract::{IdListParams, Page};
use super::{ApiError, ApiJson, ApiPath, ApiQuery, ClassDto, Name, SharedState};
use crate::ontology::Taxonomy;
use crate::service::models::Registration;
use crate::service::views::ModelQuery;
use crate::store::ModelRecord;

pub fn router() -> OpenApiRouter<SharedState> {
    OpenApiRouter::new()
        .routes(routes!(list_models, create_model))
        .routes(routes!(get_model, delete_model))
}

/// Training data of a model: how often it was executed while being learned
/// and how often that succeeded.
#[derive(Debug, Clone, Copy, Default, Deserialize, Serialize, ToSchema, PartialEq, Eq)]
#[serde(deny_unknown_fields)]
pub struct Training {
    #[schema(maximum = 9223372036854775807_u64)]
    #[serde(default, deserialize_with = "super::extract::whole::u64")]
    pub executions: u64,
    /// At most `executions`.
    #[schema(maximum = 9223372036854775807_u64)]
    #[serde(default, deserialize_with = "super::extract::whole::u64")]
    pub successes: u64,
}

/// A stored execution model.
#[derive(Debug, Clone, Serialize, ToSchema, PartialEq)]
pub struct ModelDto {
    pub id: i64,
    pub action: String,
    pub mode: String,
    /// The class the model was learned for.
    pub object_class: ClassDto,
    pub name: String,
    /// Whatever the robot needs to run the model.
    pub parameters: serde_json::Value,
    pub uri: Option<String>,
    pub training: Training,
    /// The model this one was promoted from (generalisation heuristic).
    pub promoted_from: Option<i64>,
    /// The id of the first model of this model's lineage, whose evidence
    /// (pair counts) is this model's record: its own id, unless it replaced
    /// a model with `carry_evidence`.
    pub lineage: i64,
    /// False once retired; retired models are kept, never selected.
    pub active: bool,
    pub created_at: String,
    pub retired_at: Option<String>,
}

impl ModelDto {
    pub fn new(t: &Taxonomy, m: &ModelRecord) -> Self {
        ModelDto {
            id: m.id,
            action: m.action.clone(),
            mode: m.mode.clone(),
            object_class: ClassDto::from_iri(t, &m.object_class),
            name: m.name.clone(),
            parameters: m.parameters.clone(),
            uri: m.uri.clone(),
            training: Training {
                executions: u64::try_from(m.training_executions).unwrap_or(0),
                successes: u64::try_from(m.training_successes).unwrap_or(0),
            },
            promoted_from: m.promoted_from,
            lineage: m.lineage,
            active: m.retired_at.is_none(),
            created_at: m.created_at.clone(),
            retired_at: m.retired_at.clone(),
        }
    }
}

/// A model to register.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateModel {
    #[schema(value_type = super::contract::NameSchema)]
    pub action: String,
    /// Qualitative mode (default `default`).
    #[schema(value_type = Option<super::contract::NameSchema>)]
    pub mode: Option<String>,
    /// The class the model was learned for (IRI or unique local name).
    #[schema(value_type = super::contract::ClassRefSchema)]
    pub object_class: String,
    #[schema(value_type = super::contract::NameSchema)]
    pub name: String,
    /// Any JSON (default null).
    #[serde(default)]
    pub parameters: serde_json::Value,
    #[schema(min_length = 1, max_length = 2048)]
    pub uri: Option<String>,
    #[serde(default)]
    pub training: Training,
    /// Retire the class's current model instead of answering 409.
    #[serde(default)]
    pub replace: bool,
    /// Only with `"replace": true`: the new model keeps the retired model's
    /// evidence (its pair counts and its place in other objects' P_t), as
    /// the same policy refined. By default a replacement is a new policy
    /// and starts from the prior. 409 when the class has no active model.
    #[serde(default)]
    pub carry_evidence: bool,
}

/// The registered model, and the one it replaced.
#[derive(Debug, Serialize, ToSchema)]
pub struct CreatedModel {
    #[serde(flatten)]
    pub model: ModelDto,
    /// Id of the model retired by `"replace": true`, if there was one.
    pub retired_model_id: Option<i64>,
    /// P_t rows of other objects (same action and mode) that the replaced
    /// model's class was dropped from, so that their next selection takes
    /// the new model in as any model joining C_o; 0 with `carry_evidence`.
    pub states_reset: u64,
}

const MAX_URI_LEN: usize = 2048;

/// Registers an execution model for (action, mode, object class).
///
/// Each (action, mode, object class) has at most one active model: a second
/// one is a 409 naming the current one, unless `replace` retires it. A
/// replacement starts from the prior (its own record; the class's entries
/// in other objects' P_t are dropped) unless `carry_evidence` keeps the
/// retired model's evidence. Registering the first model of a mode is what
/// makes that mode known to selections, outcomes and the reads.
#[utoipa::path(
    post,
    path = "/v1/models",
    tag = "models",
    request_body = CreateModel,
    responses(
        (status = 201, description = "Registered", body = CreatedModel),
        (status = 400, description = "Malformed JSON", body = super::Problem),
        (status = 404, description = "Unknown class", body = super::Problem),
        (status = 403, description = "`replace` needs the admin role (a robot token may register a model for a class that has none)", body = super::Problem),
        (status = 409, description = "The class already has an active model, or `carry_evidence` names a class without one", body = super::Problem),
        (status = 422, description = "Invalid field, `carry_evidence` without `replace`, or ambiguous class name", body = super::Problem),
    )
)]
#[tracing::instrument(skip_all)]
async fn create_model(
    State(state): State<SharedState>,
    role: Option<axum::Extension<super::auth::Role>>,
    ApiJson(body): ApiJson<CreateModel>,
) -> Result<(StatusCode, ApiJson<CreatedModel>), ApiError> {
    // Without tokens there is no extension and everything is allowed.
    if body.replace
        && let Some(axum::Extension(role)) = role
        && role < super::auth::Role::Admin
    {
        return Err(ApiError::Forbidden(format!(
            "\"replace\": true retires the class's model, which needs the 'admin' role; the token has '{}'",
            role.as_str()
        )));
    }
    let action = Name::parse("action", &body.action)?;
    let mode = Name::mode(body.mode.as_deref())?;
    let name = Name::parse("name", &body.name)?;
    if let Some(uri) = &body.uri
        && (uri.is_empty() || uri.chars().count() > MAX_URI_LEN)
    {
        return Err(ApiError::unprocessable(format!(
            "'uri' must be 1 to {MAX_URI_LEN} characters long"
        )));
    }
    let Training {
        executions,
        successes,
    } = body.training;
    if successes > executions {
        return Err(ApiError::unprocessable(format!(
            "'training.successes' ({successes}) must not exceed 'training.executions' ({executions})"
        )));
    }
    let executions = i64::try_from(executions)
        .map_err(|_| ApiError::unprocessable("'training.executions' is too large"))?;
    let successes = i64::try_from(successes)
        .map_err(|_| ApiError::unprocessable("'training.successes' is too large"))?;

    let registered = state
        .service
        .register_model(Registration {
            action: action.as_str().to_string(),
            mode: mode.as_str().to_string(),
            object_class: body.object_class,
            name: name.as_str().to_string(),
            parameters: body.parameters,
            uri: body.uri,
            training_executions: executions,
            training_successes: successes,
            replace: body.replace,
            carry_evidence: body.carry_evidence,
        })
        .await?;
    Ok((
        StatusCode::CREATED,
        ApiJson(CreatedModel {
            model: ModelDto::new(registered.catalog.taxonomy(), &registered.model),
            retired_model_id: registered.retired,
            states_reset: registered.states_reset,
        }),
    ))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListModelsQuery {
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub action: Option<String>,
    /// Only this mode (any mode when absent).
    #[param(value_type = Option<super::contract::NameSchema>)]
    pub mode: Option<String>,
    /// IRI or unique local name.
    #[param(value_type = Option<super::contract::ClassRefSchema>)]
    pub object_class: Option<String>,
    /// Include retired models (default false).
    pub include_retired: Option<bool>,
}

/// Models, oldest first (`order=desc`: newest first); active ones only
/// unless `include_retired`.
#[utoipa::path(
    get,
    path = "/v1/models",
    tag = "models",
    params(ListModelsQuery, IdListParams),
    responses(
        (status = 200, body = Page<ModelDto>),
        (status = 400, body = super::Problem),
        (status = 404, description = "Unknown class", body = super::Problem),
    )
)]
#[tracing::instrument(skip_all)]
async fn list_models(
    State(state): State<SharedState>,
    ApiQuery(q): ApiQuery<ListModelsQuery>,
    ApiQuery(list): ApiQuery<IdListParams>,
) -> Result<ApiJson<Page<ModelDto>>, ApiError> {
    let paging = list.paging()?;
    let action = Name::optional("action", q.action.as_deref())?;
    let mode = Name::optional("mode", q.mode.as_deref())?;
    let query = ModelQuery {
        action: action.map(|a| a.as_str().to_string()),
        mode: mode.map(|m| m.as_str().to_string()),
        object_class: q.object_class,
        include_retired: q.include_retired.unwrap_or(false),
    };
    let listed = state.service.list_models(query, paging).await?;
    let t = listed.catalog.taxonomy();
    Ok(ApiJson(Page::of_ids(listed.page, |m| ModelDto::new(t, &m))))
}

/// One model, active or retired.
#[utoipa::path(
    get,
    path = "/v1/models/{id}",
    tag = "models",
    params(("id" = i64, Path, description = "Model id")),
    responses((status = 200, body = ModelDto), (status = 404, body = super::Problem))
)]
#[tracing::instrument(skip(state))]
async fn get_model(
    State(state): State<SharedState>,
    ApiPath(id): ApiPath<i64>,
) -> Result<ApiJson<ModelDto>, ApiError> {
    let model = state.service.model(id).await?;
    let catalog = state.service.catalog();
    Ok(ApiJson(ModelDto::new(catalog.taxonomy(), &model)))
}

/// Retires a model: it is never selected again, and it and its outcomes
/// are kept. Retiring a retired model changes nothing.
#[utoipa::path(
    delete,
    path = "/v1/models/{id}",
    tag = "models",
    params(("id" = i64, Path, description = "Model id")),
    responses(
        (status = 200, description = "The retired model", body = ModelDto),
        (status = 404, body = super::Problem),
    )
)]
#[tracing::instrument(skip(state))]
async fn delete_model(
    State(state): State<SharedState>,
    ApiPath(id): ApiPath<i64>,
) -> Result<ApiJson<ModelDto>, ApiError> {
    let (model, catalog) = state.service.retire_model(id).await?;
    Ok(ApiJson(ModelDto::new(catalog.taxonomy(), &model)))
}
