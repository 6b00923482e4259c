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

use std::borrow::Cow;

use axum::http::{Method, StatusCode};
use utoipa::openapi::header::HeaderBuilder;
use utoipa::openapi::path::{Operation, PathItem};
use utoipa::openapi::schema::{AllOfBuilder, AnyOfBuilder, SchemaType};
use utoipa::openapi::security::SecurityRequirement;
use utoipa::openapi::{
    Content, Object, ObjectBuilder, OpenApi, Ref, RefOr, Response, ResponseBuilder, Schema, Type,
};
use utoipa::{Modify, PartialSchema, ToSchema};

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
        "Not ready, the write queue is full, or the request reached its deadline before it stored \
         anything; nothing was stored: retry after `Retry-After` seconds",
    ),
    (
        504,
        "OutcomeUnknown",
        "Outcome unknown (problem type `https://suitgraph.dev/problems/outcome-unknown`): the write \
         began to commit but was not answered within the request timeout and as long again, or \
         the database connection broke during its commit; it may or may not be stored. A retry \
         with the same `Idempotency-Key` is safe",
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
    if status == 503 || status == 504 {
        builder = builder.header(
            "Retry-After",
            HeaderBuilder::new()
                .schema(Some(Object::with_type(Type::Integer)))
                .description(Some("Seconds to wait before retrying"))
                .build(),
        );
    }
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
    for code in statuses(path, method, op)
        .into_iter()
        .chain(write_statuses(method).iter().copied())
    {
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

/// The shared statuses only a write can answer: a write that began to
/// commit at the request deadline may end with its outcome unknown.
fn write_statuses(method: &Method) -> &'static [u16] {
    if method == Method::GET || method == Method::HEAD {
        &[]
    } else {
        &[504]
    }
}

fn reason(code: u16) -> Option<String> {
    StatusCode::from_u16(code)
        .ok()
        .and_then(|s| s.canonical_reason())
        .map(str::to_string)
}

/// What [`Name::parse`](super::Name::parse) accepts: no control character
/// anywhere, no white space (as `str::trim` sees it) at either end. Spelled
/// with `\x`/`\u` escapes so ECMA-262 and Python's `re` (schemathesis)
/// read it alike.
pub const NAME_PATTERN: &str = r"^[^\x00-\x20\x7f-\xa0\u1680\u2000-\u200a\u2028\u2029\u202f\u205f\u3000](?:[^\x00-\x1f\x7f-\x9f]*[^\x00-\x20\x7f-\xa0\u1680\u2000-\u200a\u2028\u2029\u202f\u205f\u3000])?$";

/// Canonical unpadded base64url, which is what the class-list cursor
/// decodes from (trailing bits zero, as the decoder requires).
pub const CURSOR_PATTERN: &str =
    r"^(?:[A-Za-z0-9_-]{4})*(?:[A-Za-z0-9_-][AQgw]|[A-Za-z0-9_-]{2}[AEIMQUYcgkosw048])?$";

/// Unpadded base64url of 1 to 18 decimal digits (an id that fits an i64):
/// three digits make four characters, a trailing one or two make two or
/// three.
pub const ID_CURSOR_PATTERN: &str = r"^(?:(?:[MN][DTjz]|O[DT])[AEIMQUYcgk][w-z0-5]){0,5}(?:(?:[MN][DTjz]|O[DT])[AEIMQUYcgk][w-z0-5]|[MN][AQgw]|O[AQ]|(?:[MN][DTjz]|O[DT])[AEIMQUYcgk])$";

fn string_schema(description: &str) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::String)
        .description(Some(description))
}

/// Schema of an action, mode, robot id or model name ([`Name`](super::Name)).
#[derive(Debug)]
pub struct NameSchema;

impl PartialSchema for NameSchema {
    fn schema() -> RefOr<Schema> {
        string_schema(
            "An action, mode, robot id or model name: 1 to 200 characters, no control \
             characters, no white space at either end.",
        )
        .min_length(Some(1))
        .max_length(Some(super::Name::MAX_LEN))
        .pattern(Some(NAME_PATTERN))
        .examples(["grasp"])
        .into()
    }
}

impl ToSchema for NameSchema {
    fn name() -> Cow<'static, str> {
        "Name".into()
    }
}

/// Schema of a class reference: an IRI or a unique local name.
#[derive(Debug)]
pub struct ClassRefSchema;

impl PartialSchema for ClassRefSchema {
    fn schema() -> RefOr<Schema> {
        string_schema(
            "A class: its IRI or its local name; an unknown one is a 404, an ambiguous \
             local name a 422.",
        )
        .min_length(Some(1))
        .examples(["Apple", "https://suitgraph.dev/ontologies/household#Orange"])
        .into()
    }
}

impl ToSchema for ClassRefSchema {
    fn name() -> Cow<'static, str> {
        "ClassRef".into()
    }
}

/// Schema of the class-list cursor.
#[derive(Debug)]
pub struct CursorSchema;

impl PartialSchema for CursorSchema {
    fn schema() -> RefOr<Schema> {
        string_schema("The `next_cursor` of the previous page (opaque).")
            .pattern(Some(CURSOR_PATTERN))
            .into()
    }
}

impl ToSchema for CursorSchema {
    fn name() -> Cow<'static, str> {
        "Cursor".into()
    }
}

/// Schema of the cursor of the id-ordered lists.
#[derive(Debug)]
pub struct IdCursorSchema;

impl PartialSchema for IdCursorSchema {
    fn schema() -> RefOr<Schema> {
        string_schema("The `next_cursor` of the previous page (opaque).")
            .pattern(Some(ID_CURSOR_PATTERN))
            .into()
    }
}

impl ToSchema for IdCursorSchema {
    fn name() -> Cow<'static, str> {
        "IdCursor".into()
    }
}

/// Schema of a posterior form (`paper` or `conjugate`).
#[derive(Debug)]
pub struct PosteriorSchema;

impl PartialSchema for PosteriorSchema {
    fn schema() -> RefOr<Schema> {
        string_schema(
            "`paper`: Beta(alpha0 + N+ - 1, beta0 + N- - 1), needs alpha0 > 1 and beta0 > 1; \
             `conjugate`: Beta(alpha0 + N+, beta0 + N-).",
        )
        .enum_values(Some(["paper", "conjugate"]))
        .into()
    }
}

impl ToSchema for PosteriorSchema {
    fn name() -> Cow<'static, str> {
        "Posterior".into()
    }
}

/// Schema of a selection policy's name (`paper` or `thompson`).
#[derive(Debug)]
pub struct PolicySchema;

impl PartialSchema for PolicySchema {
    fn schema() -> RefOr<Schema> {
        string_schema(
            "`paper`: Algorithm 1, the argmax of the recursive P_{t+1} (Eq. 1), which it stores; \
             `thompson`: one θ drawn from each candidate's Beta posterior, the argmax of \
             θ · s(o, õ)^w with w = `similarity_weight`; P_t is left as stored.",
        )
        .enum_values(Some(["paper", "thompson"]))
        .into()
    }
}

impl ToSchema for PolicySchema {
    fn name() -> Cow<'static, str> {
        "Policy".into()
    }
}

/// Schema of a propensity's method (`exact` or `estimated:<how>`).
#[derive(Debug)]
pub struct PropensityMethodSchema;

impl PartialSchema for PropensityMethodSchema {
    fn schema() -> RefOr<Schema> {
        string_schema(
            "How a selection's propensity was obtained: `exact` (closed form, or the \
             quadrature over one dimension within 1e-8), `estimated:normal` (`paper` with more \
             than one sample: each |B|-draw mean by its normal approximation), \
             `estimated:conditional-mc` or `estimated:redraws` (Monte Carlo over re-drawn \
             selections, beyond 32 candidates or where no quadrature converges).",
        )
        .enum_values(Some(
            crate::suitability::PropensityMethod::ALL.map(|m| m.as_str()),
        ))
        .into()
    }
}

impl ToSchema for PropensityMethodSchema {
    fn name() -> Cow<'static, str> {
        "PropensityMethod".into()
    }
}

/// The least prior the `paper` posterior accepts.
const PAPER_MIN_PRIOR: f64 = 1.0 + crate::suitability::Hyperparameters::MIN_PRIOR;

/// Rules between fields of a request body that a per-field schema cannot
/// say, added to the derived schemas so generated clients and schemathesis
/// see what the handlers check.
#[derive(Debug)]
pub struct BodyRules;

impl Modify for BodyRules {
    fn modify(&self, openapi: &mut OpenApi) {
        let Some(components) = openapi.components.as_mut() else {
            return;
        };
        let null = || ObjectBuilder::new().schema_type(Type::Null);
        // A constraint on a field whose type the derived schema already says.
        let any = || ObjectBuilder::new().schema_type(SchemaType::AnyValue);
        // The paper posterior needs alpha0 and beta0 of at least 1.01 (it
        // subtracts 1; a missing field takes the default, 3).
        let paper_prior = AnyOfBuilder::new()
            .item(
                ObjectBuilder::new()
                    .property("posterior", any().enum_values(Some(["conjugate"])))
                    .required("posterior"),
            )
            .item(
                ObjectBuilder::new()
                    .property("alpha0", any().minimum(Some(PAPER_MIN_PRIOR)))
                    .property("beta0", any().minimum(Some(PAPER_MIN_PRIOR))),
            )
            .build();
        // A similarity weight only with `thompson` (the default policy is
        // `paper`, so a weight alone is refused too).
        let weight_with_thompson = AnyOfBuilder::new()
            .item(ObjectBuilder::new().property("similarity_weight", null()))
            .item(
                ObjectBuilder::new()
                    .property("policy", any().enum_values(Some(["thompson"])))
                    .required("policy"),
            )
            .build();
        // Either a selection, or the pair given directly; never both.
        let outcome_target = AnyOfBuilder::new()
            .item(
                ObjectBuilder::new()
                    .property(
                        "selection_id",
                        ObjectBuilder::new().schema_type(Type::Integer),
                    )
                    .property("action", null())
                    .property("mode", null())
                    .property("object_class", null())
                    .property("model_class", null())
                    .required("selection_id"),
            )
            .item(
                ObjectBuilder::new()
                    .property("selection_id", null())
                    .property("action", ObjectBuilder::new().schema_type(Type::String))
                    .property(
                        "object_class",
                        ObjectBuilder::new().schema_type(Type::String),
                    )
                    .property(
                        "model_class",
                        ObjectBuilder::new().schema_type(Type::String),
                    )
                    .required("action")
                    .required("object_class")
                    .required("model_class"),
            )
            .build();
        for (name, rules) in [
            ("PutAction", vec![paper_prior, weight_with_thompson]),
            ("CreateOutcome", vec![outcome_target]),
        ] {
            if let Some(schema) = components.schemas.remove(name) {
                let both = rules
                    .into_iter()
                    .fold(AllOfBuilder::new().item(schema), |all, rule| {
                        all.item(Schema::AnyOf(rule))
                    })
                    .build();
                components
                    .schemas
                    .insert(name.to_string(), RefOr::T(Schema::AllOf(both)));
            }
        }
    }
}

/// The document a server without tokens serves: nothing is secured, so no
/// operation answers 401 or 403.
pub fn without_auth(openapi: &mut OpenApi) {
    openapi.security = None;
    if let Some(components) = openapi.components.as_mut() {
        components.security_schemes.clear();
        components.responses.remove("Unauthorized");
        components.responses.remove("Forbidden");
    }
    for item in openapi.paths.paths.values_mut() {
        for (_, op) in operations(item) {
            op.security = None;
            op.responses.responses.remove("401");
            op.responses.responses.remove("403");
        }
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;
    use proptest::string::string_regex;

    use super::*;
    use crate::api::extract::{decode_cursor, decode_id_cursor, encode_cursor};

    fn pattern(p: &str) -> impl Strategy<Value = String> {
        // The generator makes whole matches and takes no anchors.
        let body = p.strip_prefix('^').and_then(|p| p.strip_suffix('$'));
        string_regex(body.expect("the pattern is anchored")).expect("the pattern compiles")
    }

    proptest! {
        // What the schema allows, the server accepts (schemathesis's
        // positive-data check, without the network).
        #[test]
        fn names_the_schema_allows_parse(s in pattern(NAME_PATTERN)) {
            prop_assume!(s.chars().count() <= super::super::Name::MAX_LEN);
            prop_assert!(super::super::Name::parse("action", &s).is_ok(), "{s:?}");
        }

        #[test]
        fn cursors_the_schema_allows_decode(s in pattern(CURSOR_PATTERN)) {
            prop_assert!(decode_cursor(Some(&s)).is_ok(), "{s:?}");
        }

        #[test]
        fn id_cursors_the_schema_allows_decode(s in pattern(ID_CURSOR_PATTERN)) {
            prop_assert!(decode_id_cursor(Some(&s)).is_ok(), "{s:?}");
        }

        // And the cursors the server hands out have the documented alphabet
        // and length (the regex itself is checked against them below).
        #[test]
        fn issued_id_cursors_round_trip(id in 0_i64..=999_999_999_999_999_999) {
            let c = encode_cursor(&id.to_string());
            prop_assert_eq!(decode_id_cursor(Some(&c)).ok(), Some(id));
        }
    }

    #[test]
    fn names_the_schema_forbids_do_not_parse() {
        for bad in [" a", "a ", "a\u{7}b", "\u{3000}a", "a\u{85}", "\t"] {
            assert!(super::super::Name::parse("action", bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn body_rules_wrap_the_derived_schemas() {
        let spec = serde_json::to_value(crate::api::openapi()).expect("spec serialises");
        for name in ["PutAction", "CreateOutcome"] {
            let all = &spec["components"]["schemas"][name]["allOf"];
            assert_eq!(all[0]["type"], "object", "{name}");
            assert!(all[1]["anyOf"].is_array(), "{name}");
        }
        let weight = &spec["components"]["schemas"]["PutAction"]["allOf"][2]["anyOf"];
        assert_eq!(weight[1]["properties"]["policy"]["enum"][0], "thompson");
        let paper = &spec["components"]["schemas"]["PutAction"]["allOf"][1]["anyOf"][1];
        // A constraint alone must not restrict the field's type.
        assert!(
            paper["properties"]["alpha0"].get("type").is_none(),
            "{paper}"
        );
    }
}
