//! The one error type of the HTTP layer, answered as RFC 9457
//! `application/problem+json`.

use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use serde_json::{Map, Value};
use utoipa::ToSchema;

use crate::ontology::{LookupError, OntologyError};
use crate::service::ServiceError;
use crate::store::StoreError;
use crate::suitability::SuitabilityError;

/// An RFC 9457 problem document.
#[derive(Debug, Serialize, ToSchema)]
pub struct Problem {
    /// A URI naming the kind of problem.
    #[serde(rename = "type")]
    pub kind: String,
    pub title: String,
    pub status: u16,
    /// What went wrong with this request, in words.
    pub detail: String,
    /// Extra members (for example `suggestions` or `iris`).
    #[serde(flatten)]
    #[schema(value_type = Object)]
    pub extra: Map<String, Value>,
}

/// Why a request failed. Each variant documents its status.
#[derive(Debug)]
pub enum ApiError {
    /// 400: the request is malformed (syntax, missing or mistyped field, bad query).
    BadRequest(String),
    /// 401: no token, or an unknown one.
    Unauthorized(String),
    /// 403: the token's role may not do this.
    Forbidden(String),
    /// 404: the named thing does not exist; `extra` may carry suggestions.
    NotFound(String, Map<String, Value>),
    /// 405: the route exists but not with this method.
    MethodNotAllowed,
    /// 409: the request conflicts with the current state.
    Conflict(String),
    /// 409 with extra members (for example `orphans`).
    ConflictWith(String, Map<String, Value>),
    /// 413: the body is larger than allowed.
    PayloadTooLarge(String),
    /// 415: a body of a media type we do not read.
    UnsupportedMediaType(String),
    /// 422: well-formed but semantically invalid; `extra` may carry details.
    Unprocessable(String, Map<String, Value>),
    /// 503: not ready (for example no ontology loaded).
    Unavailable(String),
    /// 503 with `Retry-After`: too many writes are waiting.
    Overloaded(String),
    /// 504 with `Retry-After`: a write began to commit and its outcome is
    /// not known in time (the deadline and its grace passed mid-commit, or
    /// the database connection broke during COMMIT). Retrying with the same
    /// `Idempotency-Key` is safe: it answers the write's first response if
    /// it committed, and makes it if it did not.
    OutcomeUnknown(String),
    /// Any other error status the framework answers (408, 431, ...).
    Status(StatusCode, String),
    /// 500: a bug or an infrastructure failure. The cause is logged; the
    /// client sees a generic message.
    Internal(String),
}

impl ApiError {
    pub fn not_found(detail: impl Into<String>) -> Self {
        ApiError::NotFound(detail.into(), Map::new())
    }

    pub fn unprocessable(detail: impl Into<String>) -> Self {
        ApiError::Unprocessable(detail.into(), Map::new())
    }

    pub fn bad_request(detail: impl Into<String>) -> Self {
        ApiError::BadRequest(detail.into())
    }

    /// The error for a status the framework answered, with its text as the
    /// detail (a 500 keeps the text for the log only).
    pub fn for_status(status: StatusCode, text: String) -> Self {
        match status {
            StatusCode::BAD_REQUEST => ApiError::BadRequest(text),
            StatusCode::UNAUTHORIZED => ApiError::Unauthorized(text),
            StatusCode::FORBIDDEN => ApiError::Forbidden(text),
            StatusCode::NOT_FOUND => ApiError::not_found(text),
            StatusCode::METHOD_NOT_ALLOWED => ApiError::MethodNotAllowed,
            StatusCode::CONFLICT => ApiError::Conflict(text),
            StatusCode::PAYLOAD_TOO_LARGE => {
                ApiError::PayloadTooLarge(format!("request body too large: {text}"))
            }
            StatusCode::UNSUPPORTED_MEDIA_TYPE => ApiError::UnsupportedMediaType(text),
            StatusCode::UNPROCESSABLE_ENTITY => ApiError::unprocessable(text),
            StatusCode::SERVICE_UNAVAILABLE => ApiError::Unavailable(text),
            StatusCode::INTERNAL_SERVER_ERROR => ApiError::Internal(text),
            other => ApiError::Status(other, text),
        }
    }

    pub fn status(&self) -> StatusCode {
        match self {
            ApiError::BadRequest(_) => StatusCode::BAD_REQUEST,
            ApiError::Unauthorized(_) => StatusCode::UNAUTHORIZED,
            ApiError::Forbidden(_) => StatusCode::FORBIDDEN,
            ApiError::NotFound(..) => StatusCode::NOT_FOUND,
            ApiError::MethodNotAllowed => StatusCode::METHOD_NOT_ALLOWED,
            ApiError::Conflict(_) | ApiError::ConflictWith(..) => StatusCode::CONFLICT,
            ApiError::PayloadTooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::Unprocessable(..) => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::Unavailable(_) | ApiError::Overloaded(_) => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::OutcomeUnknown(_) => StatusCode::GATEWAY_TIMEOUT,
            ApiError::Status(s, _) => *s,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    fn slug(&self) -> &'static str {
        match self {
            ApiError::BadRequest(_) => "bad-request",
            ApiError::Unauthorized(_) => "unauthorized",
            ApiError::Forbidden(_) => "forbidden",
            ApiError::NotFound(..) => "not-found",
            ApiError::MethodNotAllowed => "method-not-allowed",
            ApiError::Conflict(_) | ApiError::ConflictWith(..) => "conflict",
            ApiError::PayloadTooLarge(_) => "payload-too-large",
            ApiError::UnsupportedMediaType(_) => "unsupported-media-type",
            ApiError::Unprocessable(..) => "unprocessable",
            ApiError::Unavailable(_) => "unavailable",
            ApiError::Overloaded(_) => "overloaded",
            ApiError::OutcomeUnknown(_) => "outcome-unknown",
            ApiError::Status(..) => "http-error",
            ApiError::Internal(_) => "internal",
        }
    }

    /// The problem document this error answers with.
    pub fn problem(&self) -> Problem {
        let status = self.status();
        let (detail, extra) = match self {
            ApiError::NotFound(d, x)
            | ApiError::Unprocessable(d, x)
            | ApiError::ConflictWith(d, x) => (d.clone(), x.clone()),
            ApiError::MethodNotAllowed => (
                "this route does not accept this method".to_string(),
                Map::new(),
            ),
            ApiError::Internal(_) => (
                "the server failed to handle this request; it has been logged".to_string(),
                Map::new(),
            ),
            ApiError::BadRequest(d)
            | ApiError::Unauthorized(d)
            | ApiError::Forbidden(d)
            | ApiError::Conflict(d)
            | ApiError::PayloadTooLarge(d)
            | ApiError::UnsupportedMediaType(d)
            | ApiError::Unavailable(d)
            | ApiError::Overloaded(d)
            | ApiError::OutcomeUnknown(d)
            | ApiError::Status(_, d) => (d.clone(), Map::new()),
        };
        Problem {
            kind: format!("https://suitgraph.dev/problems/{}", self.slug()),
            title: status.canonical_reason().unwrap_or("Error").to_string(),
            status: status.as_u16(),
            detail,
            extra,
        }
    }
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ApiError::Internal(cause) => write!(f, "internal error: {cause}"),
            other => write!(f, "{}", other.problem().detail),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        if let ApiError::Internal(cause) = &self {
            tracing::error!(%cause, "internal error");
        }
        let status = self.status();
        let mut response = (status, axum::Json(self.problem())).into_response();
        response.headers_mut().insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/problem+json"),
        );
        if let ApiError::Overloaded(_) | ApiError::Unavailable(_) | ApiError::OutcomeUnknown(_) =
            &self
        {
            // The writer drains a full queue in a few batches, and a write
            // refused as planned on stale state runs on reloaded state when
            // retried; a write whose commit was still under way has usually
            // settled by then: a second later is a good time.
            response
                .headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
        }
        if status == StatusCode::UNAUTHORIZED {
            response
                .headers_mut()
                .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        response
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::Conflict(m) => ApiError::Conflict(m),
            StoreError::Busy(m) => ApiError::Overloaded(m),
            StoreError::Unavailable(m) => ApiError::Unavailable(m),
            StoreError::Unknown(m) => ApiError::OutcomeUnknown(format!(
                "{m}; the write may or may not have been stored: retry it with the same \
                 Idempotency-Key, which answers its first response if it was"
            )),
            e @ StoreError::CatalogMoved => ApiError::Overloaded(e.to_string()),
            StoreError::Rejected(r) => ServiceError::from(StoreError::Rejected(r)).into(),
            other => ApiError::Internal(other.to_string()),
        }
    }
}

impl From<ServiceError> for ApiError {
    fn from(e: ServiceError) -> Self {
        match e {
            ServiceError::Malformed(m) => ApiError::BadRequest(m),
            ServiceError::Invalid(m) => ApiError::unprocessable(m),
            ServiceError::Lookup(e) => e.into(),
            ServiceError::NotFound(m) => ApiError::not_found(m),
            ServiceError::UnknownAction {
                action,
                suggestions,
            } => {
                let detail = crate::service::unknown_action(&action, &suggestions);
                let mut extra = Map::new();
                extra.insert("suggestions".into(), suggestions.into());
                ApiError::NotFound(detail, extra)
            }
            ServiceError::UnknownMode {
                action,
                mode,
                suggestions,
            } => {
                let detail = crate::service::unknown_mode(&action, &mode, &suggestions);
                let mut extra = Map::new();
                extra.insert("suggestions".into(), suggestions.into());
                ApiError::NotFound(detail, extra)
            }
            ServiceError::NoModel {
                detail,
                suggestions,
            } => {
                let mut extra = Map::new();
                extra.insert("suggestions".into(), suggestions.into());
                ApiError::NotFound(detail, extra)
            }
            ServiceError::Conflict(m) => ApiError::Conflict(m),
            ServiceError::Orphans(o) => {
                let detail = ServiceError::Orphans(o.clone()).to_string();
                let mut extra = Map::new();
                let report = super::ontologies::OrphansDto::from(&*o);
                extra.insert(
                    "orphans".into(),
                    serde_json::to_value(report).unwrap_or(Value::Null),
                );
                extra.insert("confirm".into(), "orphan=allow".into());
                ApiError::ConflictWith(detail, extra)
            }
            ServiceError::Suitability(e) => e.into(),
            ServiceError::Ontology(e) => e.into(),
            ServiceError::Busy(m) => ApiError::Overloaded(m),
            ServiceError::Store(e) => e.into(),
            ServiceError::Internal(m) => ApiError::Internal(m),
        }
    }
}

impl From<LookupError> for ApiError {
    fn from(e: LookupError) -> Self {
        let detail = e.to_string();
        match e {
            LookupError::Unknown { suggestions, .. } => {
                let mut extra = Map::new();
                extra.insert("suggestions".into(), suggestions.into());
                ApiError::NotFound(detail, extra)
            }
            LookupError::Ambiguous { iris, .. } => {
                let mut extra = Map::new();
                extra.insert("iris".into(), iris.into());
                ApiError::Unprocessable(detail, extra)
            }
        }
    }
}

impl From<OntologyError> for ApiError {
    fn from(e: OntologyError) -> Self {
        let detail = e.to_string();
        match e {
            OntologyError::TooLarge { .. } => ApiError::PayloadTooLarge(detail),
            OntologyError::UnsupportedFormat(_) => ApiError::UnsupportedMediaType(detail),
            OntologyError::Syntax { line, column, .. } => {
                let mut extra = Map::new();
                if let Some(l) = line {
                    extra.insert("line".into(), l.into());
                }
                if let Some(c) = column {
                    extra.insert("column".into(), c.into());
                }
                ApiError::Unprocessable(detail, extra)
            }
            _ => ApiError::unprocessable(detail),
        }
    }
}

impl From<SuitabilityError> for ApiError {
    fn from(e: SuitabilityError) -> Self {
        ApiError::unprocessable(e.to_string())
    }
}
