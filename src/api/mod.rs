//! The HTTP API (axum). Each resource module exposes its own `router()`;
//! handlers are thin: parse the request into domain values, call the
//! service (or, for the reads not moved there yet, the catalog and the
//! store), shape the response. All errors are
//! [`ApiError`], answered as `application/problem+json`.

/// Bearer tokens with roles (read, robot, admin).
pub mod auth;
/// The shared error responses of the OpenAPI document.
pub mod contract;
/// Response pieces shared by several resources (pair statistics).
pub mod dto;
/// The problem+json error type.
pub mod error;
/// ETags and 304 answers for the `/v1` reads.
pub mod etag;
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
pub mod export;
/// `GET /v1/heuristics/*`, `POST /v1/models/{id}/promote`.
mod heuristics;
/// `GET /v1/outcomes/histogram`: outcomes per time bucket.
mod histogram;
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
/// `GET /v1/session`: what the presented token may do.
mod session;
/// `GET /v1/suitability/actions`: one object for every action at once.
mod suitability_all;
/// `GET /v1/taxonomy`: the class hierarchy as one document.
mod taxonomy;
/// `/`: the dashboard page and its assets.
pub mod web;

use std::any::Any;
use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::header;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use tower_http::catch_panic::CatchPanicLayer;
use utoipa::{Modify, OpenApi};
use utoipa_axum::router::OpenApiRouter;

pub use error::{ApiError, Problem};
pub use extract::{ApiJson, ApiPath, ApiQuery, ClassDto, Name};

use crate::catalog::Knowledge;
use crate::ontology::Limits as OntologyLimits;
use crate::service::Service;
use crate::store::WriteTicket;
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
    /// The use cases: every handler goes through it, never to the store.
    pub service: Service,
    pub knowledge: Arc<Knowledge>,
    pub auth: auth::Auth,
    pub metrics: metrics::Metrics,
    pub limits: BodyLimits,
    pub ontology_limits: OntologyLimits,
    /// Longest time a request may take to produce its response.
    pub request_timeout: Duration,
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
    components(schemas(
        Problem,
        export::ExportFormat,
        extract::ListOrder,
        contract::NameSchema,
        contract::ClassRefSchema,
        contract::CursorSchema,
        contract::IdCursorSchema,
        contract::PosteriorSchema,
        contract::PolicySchema,
        contract::PropensityMethodSchema
    ))
)]
struct ApiDoc;

/// Every documented route, with its OpenAPI description.
pub fn api_router(limits: &BodyLimits) -> OpenApiRouter<SharedState> {
    let mut router = OpenApiRouter::with_openapi(ApiDoc::openapi())
        .merge(ontologies::router(limits.ontology))
        .merge(classes::router())
        .merge(taxonomy::router())
        .merge(histogram::router())
        .merge(session::router())
        .merge(suitability_all::router())
        .merge(actions::router())
        .merge(models::router())
        .merge(selections::router())
        .merge(outcomes::router())
        .merge(dashboards::router())
        .merge(heuristics::router())
        .merge(export::router())
        .merge(ops::router());
    // After the merge, so it sees every operation.
    contract::ErrorResponses.modify(router.get_openapi_mut());
    contract::BodyRules.modify(router.get_openapi_mut());
    etag::Documented.modify(router.get_openapi_mut());
    router
}

/// The OpenAPI document the router serves at `/openapi.json`.
pub fn openapi() -> utoipa::openapi::OpenApi {
    api_router(&BodyLimits::default()).split_for_parts().1
}

/// Paths that never read the catalog: probes, metrics, the contract and
/// the dashboard's static files. The probes in particular must answer
/// without waiting for a rebuild.
fn uses_catalog(path: &str) -> bool {
    path.starts_with("/v1/")
}

/// Catalog coherence across replicas: before the handler runs, the catalog
/// is made at least as new as the database's (see
/// [`Service::refresh_catalog`]), so a change another replica answered
/// before this request began is used by it.
async fn fresh_catalog(State(state): State<SharedState>, req: Request, next: Next) -> Response {
    if uses_catalog(req.uri().path())
        && let Err(e) = state.service.refresh_catalog().await
    {
        return ApiError::from(e).into_response();
    }
    next.run(req).await
}

/// The complete application router.
pub fn router(state: SharedState) -> Router {
    let (routes, mut spec) = api_router(&state.limits).split_for_parts();
    // Without tokens nothing is secured, and the served contract says so.
    if !state.auth.is_enabled() {
        contract::without_auth(&mut spec);
    }
    let spec = Arc::new(spec);
    let routes = routes
        .route(
            "/openapi.json",
            axum::routing::get(move || {
                let spec = Arc::clone(&spec);
                async move { axum::Json(spec.as_ref().clone()) }
            }),
        )
        .merge(web::router())
        .fallback(|| async { ApiError::not_found("no such route") })
        .method_not_allowed_fallback(|| async { ApiError::MethodNotAllowed })
        .layer(axum::middleware::from_fn_with_state(
            Arc::clone(&state),
            fresh_catalog,
        ))
        .layer(axum::middleware::from_fn(etag::conditional_get))
        .layer(axum::middleware::from_fn_with_state(
            Arc::clone(&state),
            auth::require_role,
        ))
        .layer(DefaultBodyLimit::max(state.limits.json));
    // Inside the metrics and the trace, so that panics, timeouts and
    // rejections are counted and logged like any other answer.
    guard(routes, state.request_timeout)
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
        // The guard's own catcher sits inside the metrics so they count the
        // 500; this one catches a panic in the metrics or the trace too.
        .layer(CatchPanicLayer::custom(answer_panic))
        .with_state(state)
}

/// The guards every answer passes through, outermost first: a panic in a
/// handler becomes a logged 500 problem instead of a dropped connection;
/// an error the framework answers in plain text (a body over its limit,
/// for example) becomes a problem document with the same status; a request
/// still running after `request_timeout` is stopped and answered 503 when
/// nothing of it was stored, or given one more `request_timeout` to finish
/// a write that began to commit (see [`deadline`]).
///
/// Public so that a test can wrap handlers of its own with exactly the
/// production guards.
pub fn guard<S>(routes: Router<S>, request_timeout: Duration) -> Router<S>
where
    S: Clone + Send + Sync + 'static,
{
    routes
        .layer(axum::middleware::from_fn_with_state(
            request_timeout,
            deadline,
        ))
        .layer(axum::middleware::map_response(problem_for_rejection))
        .layer(CatchPanicLayer::custom(answer_panic))
}

/// Answers a request at its deadline with what happened to it. The
/// deadline bounds the time to the response head; a streamed body (the
/// export) is bounded by its own pages.
///
/// The request runs with a [`WriteTicket`]: every write it makes claims it
/// at its point of no return (the SQLite writer before it plans the
/// operation, PostgreSQL before COMMIT, a catalog change before its
/// commit). At the deadline this layer tries to give the ticket up. If it
/// can, no write started and none will: the request is stopped and
/// answered 503 "nothing was stored, retry". If a write started, the
/// request gets a grace period as long as the timeout to be answered with
/// what happened (a 2xx just after the deadline, typically); if even that
/// passes, the answer is 504 `outcome-unknown`, which says that a retry
/// with the same `Idempotency-Key` is safe.
async fn deadline(State(limit): State<Duration>, req: Request, next: Next) -> Response {
    let ticket = WriteTicket::new(Some(std::time::Instant::now() + limit));
    let run = ticket.clone().scope(next.run(req));
    tokio::pin!(run);
    tokio::select! {
        biased;
        response = &mut run => return response,
        () = tokio::time::sleep(limit) => {}
    }
    if ticket.abandon() {
        tracing::warn!(timeout = ?limit, "request stopped at its deadline; nothing was stored");
        return ApiError::Unavailable(format!(
            "the request did not finish within the request timeout ({limit:?}) and was stopped \
             before it stored anything: nothing was stored, retry it"
        ))
        .into_response();
    }
    match tokio::time::timeout(limit, run).await {
        Ok(response) => response,
        Err(_) => {
            tracing::warn!(timeout = ?limit, "a write still committing after its deadline and grace");
            ApiError::OutcomeUnknown(format!(
                "the write began to commit but did not finish within the request timeout \
                 ({limit:?}) and as long again; it may or may not have been stored: retry it \
                 with the same Idempotency-Key, which answers its first response if it was"
            ))
            .into_response()
        }
    }
}

/// Longest plain-text error body read into the problem's detail.
const REJECTION_TEXT_LIMIT: usize = 4096;

/// Turns an error answered by the framework rather than by a handler (its
/// rejections are plain text) into a problem document with the same status.
async fn problem_for_rejection(response: Response) -> Response {
    let status = response.status();
    let is_problem = response
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(b"application/problem+json"));
    if is_problem || !(status.is_client_error() || status.is_server_error()) {
        return response;
    }
    let (parts, body) = response.into_parts();
    let text = axum::body::to_bytes(body, REJECTION_TEXT_LIMIT)
        .await
        .ok()
        .and_then(|b| String::from_utf8(b.to_vec()).ok())
        .map(|t| t.trim().to_string())
        .filter(|t| !t.is_empty())
        .unwrap_or_else(|| status.canonical_reason().unwrap_or("error").to_string());
    let mut answer = ApiError::for_status(status, text).into_response();
    for name in [header::ALLOW, header::RETRY_AFTER] {
        if let Some(v) = parts.headers.get(&name) {
            answer.headers_mut().insert(name, v.clone());
        }
    }
    answer
}

/// The answer to a panicking handler: logged, then a generic 500 problem.
fn answer_panic(panic: Box<dyn Any + Send + 'static>) -> Response {
    let message = panic
        .downcast_ref::<&str>()
        .map(|s| (*s).to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a non-string panic payload".to_string());
    // Internal logs its cause; the client sees only the generic detail.
    ApiError::Internal(format!("handler panicked: {message}")).into_response()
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

#[cfg(test)]
mod tests {
    use super::*;
    use axum::body::Body;
    use axum::http::StatusCode;
    use axum::routing::get;
    use tower::ServiceExt;

    async fn panicking() -> &'static str {
        panic!("the handler broke")
    }

    /// Handlers that misbehave, behind the production guards.
    fn guarded(request_timeout: Duration) -> Router {
        let routes = Router::new()
            .route("/panic", get(panicking))
            .route(
                "/slow",
                get(|| async {
                    tokio::time::sleep(Duration::from_secs(600)).await;
                    "too late"
                }),
            )
            .route(
                "/plain",
                get(|| async { (StatusCode::PAYLOAD_TOO_LARGE, "length limit exceeded") }),
            )
            // A write whose commit began before the deadline and ends
            // after it (within the grace period).
            .route(
                "/committing",
                get(|| async {
                    assert!(WriteTicket::current().start());
                    tokio::time::sleep(Duration::from_millis(150)).await;
                    "committed"
                }),
            )
            // A write whose commit began and never ends.
            .route(
                "/stuck",
                get(|| async {
                    assert!(WriteTicket::current().start());
                    tokio::time::sleep(Duration::from_secs(600)).await;
                    "too late"
                }),
            )
            .route("/fine", get(|| async { "fine" }));
        guard(routes, request_timeout)
    }

    async fn call(router: Router, path: &str) -> (StatusCode, String, serde_json::Value) {
        let req = Request::builder()
            .uri(path)
            .body(Body::empty())
            .expect("request");
        let response = router.oneshot(req).await.expect("infallible");
        let status = response.status();
        let ct = response
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .to_string();
        let bytes = axum::body::to_bytes(response.into_body(), 1 << 20)
            .await
            .expect("body");
        let json = serde_json::from_slice(&bytes).unwrap_or(serde_json::Value::Null);
        (status, ct, json)
    }

    #[tokio::test]
    async fn a_panicking_handler_answers_500_problem() {
        let (status, ct, body) = call(guarded(Duration::from_secs(5)), "/panic").await;
        assert_eq!(status, StatusCode::INTERNAL_SERVER_ERROR);
        assert_eq!(ct, "application/problem+json");
        assert_eq!(body["status"], 500);
        // The panic message is for the log, not for the client.
        assert!(!body.to_string().contains("broke"), "{body}");
    }

    #[tokio::test]
    async fn a_request_past_its_deadline_answers_503_problem() {
        let (status, ct, body) = call(guarded(Duration::from_millis(50)), "/slow").await;
        assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE);
        assert_eq!(ct, "application/problem+json");
        let detail = body["detail"].as_str().unwrap_or_default();
        assert!(detail.contains("request timeout (50ms)"), "{body}");
        // It never reached a point of no return, so it says so.
        assert!(detail.contains("nothing was stored"), "{body}");
    }

    #[tokio::test]
    async fn a_write_is_answered_with_what_happened_to_it() {
        // Its commit began before the deadline (100 ms) and ended within the
        // grace period: the answer is its own, a little late.
        let (status, _, _) = call(guarded(Duration::from_millis(100)), "/committing").await;
        assert_eq!(status, StatusCode::OK);

        // Its commit began and did not end in time: the outcome is unknown.
        let router = guarded(Duration::from_millis(50));
        let req = Request::builder()
            .uri("/stuck")
            .body(Body::empty())
            .expect("request");
        let response = router.oneshot(req).await.expect("infallible");
        assert_eq!(response.status(), StatusCode::GATEWAY_TIMEOUT);
        assert_eq!(
            response
                .headers()
                .get(header::RETRY_AFTER)
                .and_then(|v| v.to_str().ok()),
            Some("1")
        );
        let bytes = axum::body::to_bytes(response.into_body(), 1 << 20)
            .await
            .expect("body");
        let body: serde_json::Value = serde_json::from_slice(&bytes).expect("json");
        assert_eq!(
            body["type"],
            "https://suitgraph.dev/problems/outcome-unknown"
        );
        assert!(
            body["detail"]
                .as_str()
                .unwrap_or_default()
                .contains("same Idempotency-Key"),
            "{body}"
        );
    }

    #[tokio::test]
    async fn plain_text_errors_become_problems_and_successes_pass() {
        let (status, ct, body) = call(guarded(Duration::from_secs(5)), "/plain").await;
        assert_eq!(status, StatusCode::PAYLOAD_TOO_LARGE);
        assert_eq!(ct, "application/problem+json");
        assert_eq!(
            body["detail"],
            "request body too large: length limit exceeded"
        );
        let (status, ct, _) = call(guarded(Duration::from_secs(5)), "/fine").await;
        assert_eq!(
            (status, ct.as_str()),
            (StatusCode::OK, "text/plain; charset=utf-8")
        );
        let (status, ct, body) = call(guarded(Duration::from_secs(5)), "/nowhere").await;
        assert_eq!(status, StatusCode::NOT_FOUND);
        assert_eq!(ct, "application/problem+json");
        assert_eq!(body["status"], 404);
    }
}
