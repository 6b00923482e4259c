//! `GET /v1/session`: what the presented token may do, so that a dashboard
//! shows only the controls its token can use.

use axum::extract::State;
use axum::http::HeaderMap;
use serde::Serialize;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::auth::{Role, bearer_secret};
use super::{ApiError, ApiJson, SharedState};

pub fn router() -> OpenApiRouter<SharedState> {
    OpenApiRouter::new().routes(routes!(session))
}

#[derive(Debug, Serialize, ToSchema)]
pub struct SessionDto {
    /// Tokens are configured; without them every request is allowed.
    pub tokens_required: bool,
    /// `read`, `robot` or `admin` (`admin` when no tokens are configured).
    pub role: Role,
}

/// The role of the presented token.
#[utoipa::path(
    get,
    path = "/v1/session",
    tag = "operations",
    responses(
        (status = 200, body = SessionDto),
        (status = 401, body = super::Problem),
    )
)]
#[tracing::instrument(skip_all)]
async fn session(
    State(state): State<SharedState>,
    headers: HeaderMap,
) -> Result<ApiJson<SessionDto>, ApiError> {
    if !state.auth.is_enabled() {
        return Ok(ApiJson(SessionDto {
            tokens_required: false,
            role: Role::Admin,
        }));
    }
    // The token check already let this request through, so the token is valid.
    let role = headers
        .get(axum::http::header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(bearer_secret)
        .and_then(|s| state.auth.role_of(s))
        .ok_or_else(|| ApiError::Unauthorized("send 'Authorization: Bearer <token>'".into()))?;
    Ok(ApiJson(SessionDto {
        tokens_required: true,
        role,
    }))
}
