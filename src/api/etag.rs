//! Conditional GETs for the `/v1` reads, so that a dashboard polling a view
//! learns "nothing changed" without receiving the document again.
//!
//! Every `GET /v1/*` answered 200 with a complete JSON body gets a strong
//! `ETag`: a hash of the body itself, so no handler has to know what its
//! answer depends on, and any change (a new outcome, a retired model, a
//! replaced ontology) changes the tag. A request whose `If-None-Match`
//! names that tag is answered 304 with no body. The handler still runs: the
//! saving is the transfer and the client's re-rendering, not the query.
//!
//! `Cache-Control: no-cache` lets a browser keep the answer but makes it
//! ask again every time, so a poll never shows a stale view.
//! `Vary: Authorization` keeps a cache from answering one token's request
//! with another token's stored copy (after "forget token", say). The 304
//! itself cannot leak across tokens: it is decided after authentication,
//! for this request's own body, and only confirms a hash the client sent.

use axum::body::{Body, HttpBody};
use axum::extract::Request;
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use sha2::{Digest, Sha256};
use utoipa::Modify;
use utoipa::openapi::header::HeaderBuilder;
use utoipa::openapi::{Object, OpenApi, RefOr, ResponseBuilder, Type};

/// The header value sent with every tagged answer.
const NO_CACHE: &str = "no-cache";

/// Whether a request's answer may be tagged.
fn applies(method: &Method, path: &str) -> bool {
    method == Method::GET && path.starts_with("/v1/")
}

fn is_json(headers: &HeaderMap) -> bool {
    headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|ct| {
            let essence = ct.split(';').next().unwrap_or_default().trim();
            essence.eq_ignore_ascii_case("application/json")
        })
}

/// A strong entity tag for `body`: 128 bits of its SHA-256, which is
/// plenty to tell two versions of one resource apart.
pub fn tag_of(body: &[u8]) -> String {
    let digest = Sha256::digest(body);
    format!("\"{}\"", hex::encode(&digest[..16]))
}

/// RFC 9110 §13.1.2: `*`, or a list of tags compared weakly (a `W/` prefix
/// is ignored).
fn none_match(headers: &HeaderMap, tag: &str) -> bool {
    headers
        .get_all(header::IF_NONE_MATCH)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .map(str::trim)
        .any(|candidate| candidate == "*" || candidate.trim_start_matches("W/") == tag)
}

/// The layer: see the module comment.
pub async fn conditional_get(req: Request, next: Next) -> Response {
    if !applies(req.method(), req.uri().path()) {
        return next.run(req).await;
    }
    let conditions = req.headers().clone();
    let response = next.run(req).await;
    // A streamed body (the export) has no exact size and is left alone, as
    // is every error and every other media type.
    if response.status() != StatusCode::OK
        || !is_json(response.headers())
        || response.headers().contains_key(header::ETAG)
        || HttpBody::size_hint(response.body()).exact().is_none()
    {
        return response;
    }
    let (mut parts, body) = response.into_parts();
    let bytes = match axum::body::to_bytes(body, usize::MAX).await {
        Ok(bytes) => bytes,
        Err(e) => {
            return super::ApiError::Internal(format!("reading a response body to tag it: {e}"))
                .into_response();
        }
    };
    let tag = tag_of(&bytes);
    let Ok(value) = HeaderValue::from_str(&tag) else {
        return Response::from_parts(parts, Body::from(bytes));
    };
    parts.headers.insert(header::ETAG, value);
    parts
        .headers
        .insert(header::CACHE_CONTROL, HeaderValue::from_static(NO_CACHE));
    parts
        .headers
        .append(header::VARY, HeaderValue::from_static("authorization"));
    if none_match(&conditions, &tag) {
        parts.status = StatusCode::NOT_MODIFIED;
        // RFC 9110 §15.4.5: a 304 carries the validators and caching
        // headers of the 200 it stands for, and no content.
        parts.headers.remove(header::CONTENT_TYPE);
        parts.headers.remove(header::CONTENT_LENGTH);
        return Response::from_parts(parts, Body::empty());
    }
    Response::from_parts(parts, Body::from(bytes))
}

/// Documents the layer on every operation it applies to: the `ETag` header
/// of the 200 answer and the 304 answer.
#[derive(Debug)]
pub struct Documented;

impl Modify for Documented {
    fn modify(&self, openapi: &mut OpenApi) {
        let note = " Every GET under /v1 answered 200 with JSON carries a strong `ETag` \
            (a hash of the body) and `Cache-Control: no-cache`; sent back as \
            `If-None-Match`, it is answered 304 with no body while the answer is unchanged, \
            so polling a view costs no transfer when nothing happened.";
        let description = openapi.info.description.get_or_insert_with(String::new);
        if !description.contains("If-None-Match") {
            description.push_str(note);
        }
        for (path, item) in openapi.paths.paths.iter_mut() {
            let Some(op) = item.get.as_mut() else {
                continue;
            };
            if !applies(&Method::GET, path) {
                continue;
            }
            let Some(RefOr::T(ok)) = op.responses.responses.get_mut("200") else {
                continue;
            };
            if !ok.content.contains_key("application/json") {
                continue;
            }
            ok.headers.insert(
                "ETag".to_string(),
                RefOr::T(
                    HeaderBuilder::new()
                        .schema(Some(Object::with_type(Type::String)))
                        .description(Some(
                            "A strong tag of this body; send it back as `If-None-Match` \
                         to be answered 304 while the answer is unchanged",
                        ))
                        .build(),
                ),
            );
            op.responses.responses.insert(
                "304".to_string(),
                RefOr::T(
                    ResponseBuilder::new()
                        .description(
                            "Not modified: the request's `If-None-Match` names the current \
                             answer's `ETag`; no body",
                        )
                        .header(
                            "ETag",
                            HeaderBuilder::new()
                                .schema(Some(Object::with_type(Type::String)))
                                .build(),
                        )
                        .build(),
                ),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_inm(values: &[&str]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for v in values {
            h.append(
                header::IF_NONE_MATCH,
                HeaderValue::from_str(v).expect("ascii"),
            );
        }
        h
    }

    #[test]
    fn if_none_match_lists_wildcards_and_weak_tags_match() {
        let tag = tag_of(b"{}");
        assert!(none_match(&with_inm(&[&tag]), &tag));
        assert!(none_match(&with_inm(&["\"other\", ", &tag]), &tag));
        assert!(none_match(&with_inm(&["\"other\"", &tag]), &tag));
        assert!(none_match(&with_inm(&[&format!("W/{tag}")]), &tag));
        assert!(none_match(&with_inm(&["*"]), &tag));
        assert!(!none_match(&with_inm(&["\"other\""]), &tag));
        assert!(!none_match(&HeaderMap::new(), &tag));
        // The quotes are part of the tag.
        assert!(!none_match(&with_inm(&[tag.trim_matches('"')]), &tag));
    }

    #[test]
    fn tags_are_strong_quoted_and_follow_the_body() {
        let a = tag_of(b"{\"items\":[]}");
        assert!(a.starts_with('"') && a.ends_with('"') && !a.starts_with("W/"));
        assert_eq!(a.len(), 34);
        assert_eq!(a, tag_of(b"{\"items\":[]}"));
        assert_ne!(a, tag_of(b"{\"items\":[1]}"));
    }
}
