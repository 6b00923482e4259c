//! `GET /v1/suitability/actions`: the standing of one object class for every
//! action and mode with models, in one request.

use axum::extract::State;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::classes::resolve;
use super::dashboards::{ObjectSuitability, object_suitability};
use super::{ApiError, ApiJson, ApiQuery, SharedState};
use crate::store;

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
    let catalog = state.knowledge.snapshot();
    let o = resolve(&catalog, "object_class", &q.object_class)?;
    let iri = catalog.taxonomy().iri(o);
    let mut groups: Vec<(&str, &str)> = catalog
        .groups()
        .filter(|(_, _, g)| !g.classes.is_empty())
        .map(|(a, m, _)| (a, m))
        .collect();
    groups.sort_unstable();
    let mut conn = state.store.read().await?;
    // Every group from one snapshot, as in /v1/suitability.
    let mut tx = store::begin_read(&mut conn).await?;
    let mut out = Vec::with_capacity(groups.len());
    for (a, m) in groups {
        let counts = store::pair_counts_for_group(&mut tx, a, m).await?;
        let states = store::states_for_group(&mut tx, a, m).await?;
        out.push(ActionSuitability {
            action: a.to_string(),
            mode: m.to_string(),
            tau: catalog.hyper(a).tau(),
            suitability: object_suitability(&catalog, a, m, o, &counts, states.get(iri)),
        });
    }
    drop(tx);
    Ok(ApiJson(out))
}
