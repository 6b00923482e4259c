//! The error half of the OpenAPI contract, added once for every operation
//! instead of being repeated in each `#[utoipa::path]`.
//!
//! Some statuses come from layers no handler sees (authentication, the body
//! limit, the JSON extractor, the request deadline, a full write queue, the
//! panic catcher), so they are derived from each operation's shape here:
//! its security, its parameters and its request body. Every error is an
//! `application/problem+json` [`Problem`](super::Problem); responses a
//! handler documents itself keep their own description but get that media
//! type too.

use axum::http::{Method, StatusCode};
use utoipa::Modify;
use utoipa::openapi::header::HeaderBuilder;
use utoipa::openapi::path::{Operation, PathItem};
use utoipa::openapi::security::SecurityRequirement;
use utoipa::openapi::{Content, Object, OpenApi, Ref, RefOr, Response, ResponseBuilder, Type};

use super::auth::{Role, required_role};

/// The media type of every error answer.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// The shared error responses, by status: the component name and what it
/// means for any operation.
const COMMON: &[(u16, &str, &str)] = &[
    (
        400,
        "BadRequest",
        "Malformed request: JSON syntax, a path or query parameter of the wrong type, a bad cursor",
    ),
    (
        401,
        "Unauthorized",
        "Tokens are configured and the request has no valid bearer token",
    ),
    (
        403,
        "Forbidden",
        "The token's role may not do this (robot for selections and outcomes, admin for other writes)",
    ),
    (
        413,
        "PayloadTooLarge",
        "The request body is larger than the configured limit",
    ),
    (
        415,
        "UnsupportedMediaType",
        "The request body has a media type this operation does not read",
    ),
    (
        422,
        "Unprocessable",
        "Well-formed but invalid: a field out of range, an invalid name, an ambiguous class",
    ),
    (
        500,
        "Internal",
        "The server failed to handle the request; the cause is logged",
    ),
    (
        503,
        "Unavailable",
        "Not ready, the write queue is full, or the request ran past its deadline; retry later",
    ),
];

/// Adds the shared error responses (see the module comment).
#[derive(Debug)]
pub struct ErrorResponses;

impl Modify for ErrorResponses {
    fn modify(&self, openapi: &mut OpenApi) {
        let components = openapi.components.get_or_insert_with(Default::default);
        for &(status, name, description) in COMMON {
            components.responses.insert(
                name.to_string(),
                RefOr::T(common_response(status, description)),
            );
        }
        for (path, item) in openapi.paths.paths.iter_mut() {
            for (method, op) in operations(item) {
                complete(path, &method, op);
            }
        }
    }
}

fn problem_content() -> Content {
    Content::new(Some(Ref::from_schema_name("Problem")))
}

fn common_response(status: u16, description: &str) -> Response {
    let mut builder = ResponseBuilder::new()
        .description(description)
        .content(PROBLEM_JSON, problem_content());
    if status == 401 {
        builder = builder.header(
            "WWW-Authenticate",
            HeaderBuilder::new()
                .schema(Some(Object::with_type(Type::String)))
                .description(Some("`Bearer`"))
                .build(),
        );
    }
    builder.build()
}

fn operations(item: &mut PathItem) -> Vec<(Method, &mut Operation)> {
    [
        (Method::GET, item.get.as_mut()),
        (Method::PUT, item.put.as_mut()),
        (Method::POST, item.post.as_mut()),
        (Method::DELETE, item.delete.as_mut()),
        (Method::PATCH, item.patch.as_mut()),
        (Method::HEAD, item.head.as_mut()),
    ]
    .into_iter()
    .filter_map(|(m, op)| op.map(|op| (m, op)))
    .collect()
}

/// Which of the shared statuses an operation can answer.
fn statuses(path: &str, method: &Method, op: &Operation) -> Vec<u16> {
    let public = op
        .security
        .as_ref()
        .is_some_and(|s| s.iter().all(|r| *r == SecurityRequirement::default()));
    let role = if public {
        None
    } else {
        required_role(method, path)
    };
    let has_body = op.request_body.is_some();
    let has_params = op.parameters.as_ref().is_some_and(|p| !p.is_empty()) || path.contains('{');
    let mut out = Vec::new();
    if has_body || has_params {
        out.extend([400, 422]);
    }
    if role.is_some() {
        out.push(401);
    }
    // The lowest role passes every check it is asked for.
    if role.is_some_and(|r| r > Role::Read) {
        out.push(403);
    }
    if has_body {
        out.extend([413, 415]);
    }
    out.extend([500, 503]);
    out
}

fn complete(path: &str, method: &Method, op: &mut Operation) {
    let summary = op.summary.clone();
    for (status, response) in op.responses.responses.iter_mut() {
        let RefOr::T(response) = response else {
            continue;
        };
        let code = status.parse::<u16>().unwrap_or(0);
        if code >= 400 {
            // Errors are always problem documents, whatever the annotation
            // said; a handler's own description of the case is kept.
            response.content.clear();
            response
                .content
                .insert(PROBLEM_JSON.to_string(), RefOr::T(problem_content()));
            if response.description.is_empty() {
                response.description = COMMON
                    .iter()
                    .find(|(s, ..)| *s == code)
                    .map(|(_, _, d)| (*d).to_string())
                    .or_else(|| reason(code))
                    .unwrap_or_else(|| "Error".to_string());
            }
        } else if response.description.is_empty() {
            // The operation's summary says what a success carries.
            response.description = summary.clone().or_else(|| reason(code)).unwrap_or_default();
        }
    }
    for code in statuses(path, method, op) {
        let key = code.to_string();
        if op.responses.responses.contains_key(&key) {
            continue;
        }
        if let Some((_, name, _)) = COMMON.iter().find(|(s, ..)| *s == code) {
            op.responses
                .responses
                .insert(key, RefOr::Ref(Ref::from_response_name(*name)));
        }
    }
}

fn reason(code: u16) -> Option<String> {
    StatusCode::from_u16(code)
        .ok()
        .and_then(|s| s.canonical_reason())
        .map(str::to_string)
}
