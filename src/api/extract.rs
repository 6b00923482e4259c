//! Extractors whose rejections are problem documents, and the small
//! validated types shared by every resource.

use axum::extract::rejection::{JsonRejection, PathRejection, QueryRejection};
use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::request::Parts;
use base64::Engine;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use super::ApiError;
use crate::ontology::{ClassId, Taxonomy};
use crate::service::views::{Paged, Paging};

/// `Json<T>` whose rejection is a 400/415/422 problem naming the field.
#[derive(Debug, Clone, Copy, Default)]
pub struct ApiJson<T>(pub T);

impl<S, T> FromRequest<S> for ApiJson<T>
where
    T: DeserializeOwned,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        match axum::Json::<T>::from_request(req, state).await {
            Ok(axum::Json(v)) => Ok(ApiJson(v)),
            Err(rejection) => Err(json_rejection(rejection)),
        }
    }
}

impl<T: Serialize> axum::response::IntoResponse for ApiJson<T> {
    fn into_response(self) -> axum::response::Response {
        axum::Json(self.0).into_response()
    }
}

fn json_rejection(r: JsonRejection) -> ApiError {
    match r {
        JsonRejection::MissingJsonContentType(_) => ApiError::UnsupportedMediaType(
            "expected a JSON body with 'Content-Type: application/json'".into(),
        ),
        JsonRejection::JsonDataError(e) => ApiError::unprocessable(format!(
            "invalid request body: {}",
            std::error::Error::source(&e).map_or_else(|| e.body_text(), |s| s.to_string())
        )),
        JsonRejection::JsonSyntaxError(e) => ApiError::bad_request(format!(
            "malformed JSON: {}",
            std::error::Error::source(&e).map_or_else(|| e.body_text(), |s| s.to_string())
        )),
        JsonRejection::BytesRejection(e) => {
            if e.status() == axum::http::StatusCode::PAYLOAD_TOO_LARGE {
                ApiError::PayloadTooLarge(format!("request body too large: {}", e.body_text()))
            } else {
                ApiError::bad_request(format!("cannot read the body: {}", e.body_text()))
            }
        }
        other => ApiError::bad_request(other.body_text()),
    }
}

/// `Query<T>` whose rejection is a 400 problem naming the parameter.
#[derive(Debug, Clone, Copy, Default)]
pub struct ApiQuery<T>(pub T);

impl<S, T> FromRequestParts<S> for ApiQuery<T>
where
    T: DeserializeOwned,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        match axum::extract::Query::<T>::from_request_parts(parts, state).await {
            Ok(axum::extract::Query(v)) => Ok(ApiQuery(v)),
            Err(QueryRejection::FailedToDeserializeQueryString(e)) => Err(ApiError::bad_request(
                format!("invalid query string: {}", e.body_text()),
            )),
            Err(e) => Err(ApiError::bad_request(e.body_text())),
        }
    }
}

/// `Path<T>` whose rejection is a 400 problem.
#[derive(Debug, Clone, Copy, Default)]
pub struct ApiPath<T>(pub T);

impl<S, T> FromRequestParts<S> for ApiPath<T>
where
    T: DeserializeOwned + Send,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        match axum::extract::Path::<T>::from_request_parts(parts, state).await {
            Ok(axum::extract::Path(v)) => Ok(ApiPath(v)),
            Err(e @ PathRejection::FailedToDeserializePathParams(_)) => Err(ApiError::bad_request(
                format!("invalid path parameter: {}", e.body_text()),
            )),
            Err(e) => Err(ApiError::bad_request(e.body_text())),
        }
    }
}

/// A validated name: an action, a mode or a robot id. 1 to 200 characters,
/// no control characters, no surrounding whitespace.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Name(String);

impl Name {
    pub const MAX_LEN: usize = 200;

    pub fn parse(field: &str, value: &str) -> Result<Name, ApiError> {
        if value.is_empty() {
            return Err(ApiError::unprocessable(format!(
                "'{field}' must not be empty"
            )));
        }
        if value.chars().count() > Self::MAX_LEN {
            return Err(ApiError::unprocessable(format!(
                "'{field}' is longer than {} characters",
                Self::MAX_LEN
            )));
        }
        if value.trim() != value || value.chars().any(char::is_control) {
            return Err(ApiError::unprocessable(format!(
                "'{field}' must not contain control characters or surrounding whitespace"
            )));
        }
        Ok(Name(value.to_string()))
    }

    /// An optional name (a list filter, an optional body field).
    pub fn optional(field: &str, value: Option<&str>) -> Result<Option<Name>, ApiError> {
        value.map(|v| Name::parse(field, v)).transpose()
    }

    /// The mode, defaulting to `default` when absent.
    pub fn mode(value: Option<&str>) -> Result<Name, ApiError> {
        Name::parse("mode", value.unwrap_or(DEFAULT_MODE))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl AsRef<str> for Name {
    fn as_ref(&self) -> &str {
        &self.0
    }
}

/// The qualitative mode used when a request gives none.
pub const DEFAULT_MODE: &str = "default";

/// A class as every response shows it.
#[derive(Debug, Clone, Serialize, ToSchema, PartialEq)]
pub struct ClassDto {
    pub iri: String,
    pub name: String,
    pub label: Option<String>,
}

impl ClassDto {
    pub fn new(t: &Taxonomy, c: ClassId) -> Self {
        ClassDto {
            iri: t.iri(c).to_string(),
            name: t.name(c).to_string(),
            label: t.label(c).map(str::to_string),
        }
    }

    /// A class known only by IRI (for example a model whose class is not in
    /// the active ontology).
    pub fn from_iri(t: &Taxonomy, iri: &str) -> Self {
        match t.find(iri) {
            Some(c) => ClassDto::new(t, c),
            None => ClassDto {
                iri: iri.to_string(),
                name: crate::ontology::local_name(iri).to_string(),
                label: None,
            },
        }
    }
}

/// Page size bounds for every list endpoint (kept in the service).
pub use crate::service::views::{DEFAULT_LIMIT, MAX_LIMIT};

/// Validates `limit`: 1..=1000, default 100.
fn page_limit(limit: Option<i64>) -> Result<i64, ApiError> {
    Ok(Paging::limit_of(limit)?)
}

/// The direction of an id-ordered list.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum ListOrder {
    /// Oldest first.
    #[default]
    Asc,
    /// Newest first.
    Desc,
}

/// The paging parameters of every id-ordered list. A handler extracts them
/// beside its own filters (a second `ApiQuery` of the same query string),
/// so each list validates and documents them the same way; they are not
/// `#[serde(flatten)]`ed into the filters because flattening makes
/// `serde_urlencoded` hand every value over as a string, which numbers
/// and enums then refuse.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct IdListParams {
    /// Page size, 1 to 1000 (default 100).
    #[param(minimum = 1, maximum = 1000)]
    pub limit: Option<i64>,
    /// The `next_cursor` of the previous page (of the same `order`).
    #[param(value_type = Option<super::contract::IdCursorSchema>)]
    pub cursor: Option<String>,
    /// `asc` (default): oldest first; `desc`: newest first, the cursor
    /// continuing to older ones.
    #[param(value_type = Option<ListOrder>)]
    pub order: Option<ListOrder>,
}

impl IdListParams {
    /// The page to read.
    pub fn paging(&self) -> Result<Paging, ApiError> {
        let limit = page_limit(self.limit)?;
        let after_id = decode_id_cursor(self.cursor.as_deref())?;
        Ok(Paging::new(Some(limit), after_id)?.newest_first(self.order == Some(ListOrder::Desc)))
    }
}

/// The paging parameters of a list ordered by a text key (classes by IRI,
/// robots by id), extracted beside the filters as [`IdListParams`] is.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct KeyListParams {
    /// Page size, 1 to 1000 (default 100).
    #[param(minimum = 1, maximum = 1000)]
    pub limit: Option<i64>,
    /// The `next_cursor` of the previous page.
    #[param(value_type = Option<super::contract::CursorSchema>)]
    pub cursor: Option<String>,
}

impl KeyListParams {
    /// The checked page size.
    pub fn limit(&self) -> Result<i64, ApiError> {
        page_limit(self.limit)
    }

    /// The key to continue after, if a cursor was given.
    pub fn after(&self) -> Result<Option<String>, ApiError> {
        decode_cursor(self.cursor.as_deref())
    }
}

impl<T: ToSchema> Page<T> {
    /// A page of an id-ordered list as answered, its cursor encoded.
    pub fn of_ids<R>(paged: Paged<R>, dto: impl FnMut(R) -> T) -> Page<T> {
        Page {
            items: paged.items.into_iter().map(dto).collect(),
            next_cursor: paged.next_after.map(|id| encode_cursor(&id.to_string())),
        }
    }

    /// A page of a key-ordered list from up to `limit + 1` rows: the extra
    /// row only says that another page follows.
    pub fn of_keys<R, K: AsRef<str>>(
        mut rows: Vec<R>,
        limit: usize,
        key: impl Fn(&R) -> K,
        dto: impl FnMut(&R) -> T,
    ) -> Page<T> {
        let more = rows.len() > limit;
        rows.truncate(limit);
        let next = if more { rows.last().map(key) } else { None };
        Page::keyed(
            rows.iter().map(dto).collect(),
            next.as_ref().map(AsRef::as_ref),
        )
    }

    /// A page of a key-ordered list whose next page starts after
    /// `next_key`.
    pub fn keyed(items: Vec<T>, next_key: Option<&str>) -> Page<T> {
        Page {
            items,
            next_cursor: next_key.map(encode_cursor),
        }
    }

    /// Every item at once: a list that is never paged.
    pub fn whole(items: Vec<T>) -> Page<T> {
        Page {
            items,
            next_cursor: None,
        }
    }
}

/// Opaque pagination cursors: the last key of the previous page, encoded so
/// clients do not build them by hand.
pub(crate) fn encode_cursor(key: &str) -> String {
    base64::engine::general_purpose::URL_SAFE_NO_PAD.encode(key.as_bytes())
}

pub(crate) fn decode_cursor(cursor: Option<&str>) -> Result<Option<String>, ApiError> {
    let Some(c) = cursor else { return Ok(None) };
    base64::engine::general_purpose::URL_SAFE_NO_PAD
        .decode(c)
        .ok()
        // Any canonical base64url is a position (the schema's pattern says
        // so); bytes that are not UTF-8 still order after some key.
        .map(|b| Some(String::from_utf8_lossy(&b).into_owned()))
        .ok_or_else(|| ApiError::bad_request(format!("invalid cursor '{c}'")))
}

/// A numeric-id cursor (for id-ordered lists).
pub(crate) fn decode_id_cursor(cursor: Option<&str>) -> Result<i64, ApiError> {
    match decode_cursor(cursor)? {
        None => Ok(0),
        Some(s) => s
            .parse::<i64>()
            .map_err(|_| ApiError::bad_request("invalid cursor".to_string())),
    }
}

/// A page of results with the cursor of the next page, if there is one.
#[derive(Debug, Serialize, ToSchema)]
pub struct Page<T: ToSchema> {
    pub items: Vec<T>,
    /// Pass as `cursor` to get the next page; absent on the last page.
    pub next_cursor: Option<String>,
}

/// Integer body fields that also accept a JSON number with no fractional
/// part (`196.0`): JSON Schema's `integer`, which the OpenAPI document
/// promises, includes those; serde's integer types do not.
pub mod whole {
    use serde::de::Error;
    use serde::{Deserialize, Deserializer};

    // 2^64 and 2^63: the first floats past u64::MAX and i64::MAX.
    const U64_END: f64 = 18_446_744_073_709_551_616.0;
    const I64_END: f64 = 9_223_372_036_854_775_808.0;

    fn number<'de, D: Deserializer<'de>>(d: D) -> Result<serde_json::Number, D::Error> {
        serde_json::Number::deserialize(d)
    }

    fn to_u64<E: Error>(n: &serde_json::Number) -> Result<u64, E> {
        if let Some(v) = n.as_u64() {
            return Ok(v);
        }
        match n.as_f64() {
            Some(f) if f.fract() == 0.0 && (0.0..U64_END).contains(&f) => Ok(f as u64),
            _ => Err(E::custom(format!(
                "invalid value: {n}, expected a non-negative integer"
            ))),
        }
    }

    fn to_i64<E: Error>(n: &serde_json::Number) -> Result<i64, E> {
        if let Some(v) = n.as_i64() {
            return Ok(v);
        }
        match n.as_f64() {
            Some(f) if f.fract() == 0.0 && (-I64_END..I64_END).contains(&f) => Ok(f as i64),
            _ => Err(E::custom(format!(
                "invalid value: {n}, expected a 64-bit integer"
            ))),
        }
    }

    pub fn u64<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
        to_u64(&number(d)?)
    }

    pub fn option_u64<'de, D: Deserializer<'de>>(d: D) -> Result<Option<u64>, D::Error> {
        Option::<serde_json::Number>::deserialize(d)?
            .map(|n| to_u64(&n))
            .transpose()
    }

    pub fn option_i64<'de, D: Deserializer<'de>>(d: D) -> Result<Option<i64>, D::Error> {
        Option::<serde_json::Number>::deserialize(d)?
            .map(|n| to_i64(&n))
            .transpose()
    }
}

#[cfg(test)]
mod tests {
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    struct Body {
        #[serde(default, deserialize_with = "super::whole::option_u64")]
        n: Option<u64>,
        #[serde(default, deserialize_with = "super::whole::option_i64")]
        i: Option<i64>,
    }

    fn parse(json: &str) -> Result<Body, serde_json::Error> {
        serde_json::from_str(json)
    }

    #[test]
    fn whole_numbers_accept_integral_floats_only() {
        assert_eq!(parse(r#"{"n": 196.0}"#).expect("integral").n, Some(196));
        assert_eq!(parse(r#"{"n": 7}"#).expect("integer").n, Some(7));
        assert_eq!(parse(r#"{"i": -3.0}"#).expect("integral").i, Some(-3));
        assert_eq!(parse(r#"{"n": null}"#).expect("null").n, None);
        assert_eq!(parse("{}").expect("absent").n, None);
        for bad in [
            r#"{"n": 1.5}"#,
            r#"{"n": -1}"#,
            r#"{"n": -1.0}"#,
            r#"{"n": 1.8446744073709552e19}"#,
            r#"{"i": 9.3e18}"#,
            r#"{"n": "1"}"#,
        ] {
            assert!(parse(bad).is_err(), "{bad}");
        }
    }
}
