//! `GET /v1/suitability/actions`: the standing of one object class for every
//! action and mode with models, in one request.

use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dashboards::ObjectSuitability;
use super::{ApiError, ApiJson, ApiQuery, SharedState};

pub fn router() -> OpenApiRouter<SharedState> {
    OpenApiRouter::new().routes(routes!(suitability_for_every_action))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct EveryActionQuery {
    /// The object class (IRI or unique local name).
    #[param(value_type = super::contract::ClassRefSchema)]
    pub object_class: String,
}

/// The standing of the object class for one (action, mode).
#[derive(Debug, Serialize, ToSchema)]
pub struct ActionSuitability {
    pub action: String,
    pub mode: String,
    pub tau: f64,
    #[serde(flatten)]
    pub suitability: ObjectSuitability,
}

/// How suitable each candidate model is for an object class, for every
/// action and mode that has active models, without changing anything.
/// Each entry is what `/v1/suitability` answers for that action and mode.
#[utoipa::path(
    get,
    path = "/v1/suitability/actions",
    tag = "dashboards",
    params(EveryActionQuery),
    responses(
        (status = 200, body = Vec<ActionSuitability>),
        (status = 400, body = super::Problem),
        (status = 404, body = super::Problem),
        (status = 422, body = super::Problem),
    )
)]
#[tracing::instrument(skip(state))]
async fn suitability_for_every_action(
    State(state): State<SharedState>,
    ApiQuery(q): ApiQuery<EveryActionQuery>,
) -> Result<ApiJson<Vec<ActionSuitability>>, ApiError> {
    let view = state
        .service
        .suitability_for_every_action(&q.object_class)
        .await?;
    let out = view
        .entries
        .into_iter()
        .map(|e| ActionSuitability {
            suitability: ObjectSuitability::new(&view.catalog, &e.standing),
            action: e.action,
            mode: e.mode,
            tau: e.tau,
        })
        .collect();
    Ok(ApiJson(out))
}
