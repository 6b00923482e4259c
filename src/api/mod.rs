//! The HTTP API (axum). Each resource module exposes its own `router()`;
//! handlers are thin: parse the request into domain values, call the
//! service (or, for the reads not moved there yet, the catalog and the
//! store), shape the response. All errors are
//! [`ApiError`], answered as `application/problem+json`.

/// Bearer tokens with roles (read, robot, admin).
pub mod auth;
/// Response pieces shared by several resources (pair statistics).
pub mod dto;
/// The problem+json error type.
pub mod error;
/// Extractors with problem rejections; shared request and response types.
pub mod extract;
/// Prometheus metrics and the request-recording middleware.
pub mod metrics;

/// `GET/PUT /v1/actions`: per-action hyperparameters.
mod actions;
/// `GET /v1/classes`, `/v1/similarity`, `/v1/clusters`: taxonomy queries.
mod classes;
/// `GET /v1/suitability`, `/v1/robots`: read-only dashboards.
mod dashboards;
/// `GET /v1/export`: the outcome history as CSV or JSON lines.
mod export;
/// `GET /v1/heuristics/*`, `POST /v1/models/{id}/promote`.
mod heuristics;
/// `/v1/models`: execution models.
mod models;
/// `/v1/ontologies`: upload and list ontology versions.
pub(crate) mod ontologies;
/// `/healthz`, `/readyz`, `/metrics`, `/openapi.json`.
mod ops;
/// `/v1/outcomes`: reported execution outcomes.
mod outcomes;
/// `/v1/selections`: model selection (paper Algorithm 1).
mod selections;

use std::sync::Arc;

use axum::Router;
use axum::extract::DefaultBodyLimit;
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;

pub use error::{ApiError, Problem};
pub use extract::{ApiJson, ApiPath, ApiQuery, ClassDto, Name};

use crate::catalog::Knowledge;
use crate::ontology::Limits as OntologyLimits;
use crate::service::Service;
use crate::store::SqliteStore;
use auth::SecurityAddon;

/// Request size limits.
#[derive(Debug, Clone)]
pub struct BodyLimits {
    /// JSON request bodies.
    pub json: usize,
    /// Ontology uploads.
    pub ontology: usize,
}

impl Default for BodyLimits {
    fn default() -> Self {
        Self {
            json: 1024 * 1024,
            ontology: 64 * 1024 * 1024,
        }
    }
}

/// Shared state of every handler.
#[derive(Debug)]
pub struct AppState {
    /// The use cases; selections and outcomes go only through it.
    pub service: Service,
    /// The SQLite engine, for the handlers not yet moved to the service.
    pub store: SqliteStore,
    pub knowledge: Arc<Knowledge>,
    pub auth: auth::Auth,
    pub metrics: metrics::Metrics,
    pub limits: BodyLimits,
    pub ontology_limits: OntologyLimits,
}

pub type SharedState = Arc<AppState>;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "suitgraph",
        description = "Ontology-assisted generalisation of robot action execution models: \
            select an execution model for an object class, report outcomes, check the \
            generalisation and specification heuristics.",
        license(name = "MIT OR Apache-2.0")
    ),
    modifiers(&SecurityAddon),
    components(schemas(Problem))
)]
struct ApiDoc;

/// Every documented route, with its OpenAPI description.
pub fn api_router(limits: &BodyLimits) -> OpenApiRouter<SharedState> {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .merge(ontologies::router(limits.ontology))
        .merge(classes::router())
        .merge(actions::router())
        .merge(models::router())
        .merge(selections::router())
        .merge(outcomes::router())
        .merge(dashboards::router())
        .merge(heuristics::router())
        .merge(export::router())
        .merge(ops::router())
}

/// The OpenAPI document the router serves at `/openapi.json`.
pub fn openapi() -> utoipa::openapi::OpenApi {
    api_router(&BodyLimits::default()).split_for_parts().1
}

/// The complete application router.
pub fn router(state: SharedState) -> Router {
    let (routes, spec) = api_router(&state.limits).split_for_parts();
    let spec = Arc::new(spec);
    routes
        .route(
            "/openapi.json",
            axum::routing::get(move || {
                let spec = Arc::clone(&spec);
                async move { axum::Json(spec.as_ref().clone()) }
            }),
        )
        .fallback(|| async { ApiError::not_found("no such route") })
        .method_not_allowed_fallback(|| async { ApiError::MethodNotAllowed })
        .layer(axum::middleware::from_fn_with_state(
            Arc::clone(&state),
            auth::require_role,
        ))
        .layer(DefaultBodyLimit::max(state.limits.json))
        .layer(axum::middleware::from_fn_with_state(
            Arc::clone(&state),
            metrics::record,
        ))
        .layer(
            tower_http::trace::TraceLayer::new_for_http()
                .make_span_with(request_span)
                .on_response(
                    tower_http::trace::DefaultOnResponse::new().level(tracing::Level::INFO),
                ),
        )
        .with_state(state)
}

/// The span of one request: method and matched route template (never the
/// raw URL, which would carry class IRIs and ids into every log line).
fn request_span(req: &axum::http::Request<axum::body::Body>) -> tracing::Span {
    let route = req
        .extensions()
        .get::<axum::extract::MatchedPath>()
        .map_or("unmatched", |p| p.as_str());
    tracing::info_span!("request", method = %req.method(), route)
}
