use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::IntoResponse;
use serde::Serialize;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::{ApiError, ApiJson, SharedState};

pub fn router() -> OpenApiRouter<SharedState> {
    OpenApiRouter::new()
        .routes(routes!(healthz))
        .routes(routes!(readyz))
        .routes(routes!(metrics))
}

#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    pub status: String,
}

/// Liveness: the process answers.
#[utoipa::path(get, path = "/healthz", tag = "operations", security(()), responses((status = 200, body = Health)))]
async fn healthz() -> ApiJson<Health> {
    ApiJson(Health {
        status: "ok".into(),
    })
}

#[derive(Debug, Serialize, ToSchema)]
pub struct Ready {
    pub status: String,
    pub database: bool,
    /// Id of the active ontology version.
    pub ontology_id: i64,
    pub classes: usize,
}

/// Readiness: the database answers and an ontology is loaded.
///
/// The ontology is the one the database has active: on a fleet, an upload
/// made on another replica shows here at once (this replica's next `/v1`
/// request rebuilds its catalog to it before it answers). The probe itself
/// never waits for that rebuild.
#[utoipa::path(
    get,
    path = "/readyz",
    tag = "operations",
    security(()),
    responses((status = 200, body = Ready), (status = 503, body = super::Problem))
)]
async fn readyz(State(state): State<SharedState>) -> Result<ApiJson<Ready>, ApiError> {
    let store = state.service.store();
    if !store.ping().await {
        return Err(ApiError::Unavailable("the database does not answer".into()));
    }
    let catalog = state.knowledge.snapshot();
    let mut ready = Ready {
        status: "ready".into(),
        database: true,
        ontology_id: catalog.ontology.record.id,
        classes: catalog.taxonomy().len(),
    };
    if store.shared() {
        // Other replicas change the catalog: what is active is in the
        // database, which this replica's catalog may not have caught up
        // with yet (nothing has asked it to).
        let versions = state
            .service
            .ontologies()
            .await
            .map_err(|e| ApiError::Unavailable(format!("the database does not answer: {e}")))?;
        if let Some(active) = versions.into_iter().find(|v| v.active)
            && active.id != ready.ontology_id
        {
            ready.ontology_id = active.id;
            ready.classes = usize::try_from(active.classes).unwrap_or(0);
        }
    }
    Ok(ApiJson(ready))
}

/// Prometheus metrics (text exposition format).
#[utoipa::path(
    get,
    path = "/metrics",
    tag = "operations",
    responses((status = 200, content_type = "text/plain", body = String))
)]
async fn metrics(State(state): State<SharedState>) -> impl IntoResponse {
    (
        StatusCode::OK,
        [(header::CONTENT_TYPE, "text/plain; version=0.0.4")],
        state.metrics.render(&state.service.store().write_stats()),
    )
}
