//! The OpenAPI document's own consistency, and that what the server answers
//! is what it documents. The full OpenAPI 3.1 validation (openapi-spec-validator)
//! and schemathesis run from `.ci/run`; these checks catch the same
//! regressions without Python.

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{spawn, spawn_with};

fn spec() -> Value {
    serde_json::to_value(suitgraph::api::openapi()).unwrap()
}

/// Every operation as (path, method, operation).
fn operations(spec: &Value) -> Vec<(String, String, Value)> {
    let mut out = Vec::new();
    for (path, item) in spec["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            if ["get", "put", "post", "delete", "patch", "head"].contains(&method.as_str()) {
                out.push((path.clone(), method.clone(), op.clone()));
            }
        }
    }
    out
}

/// Follows a local `$ref` (`#/a/b/c`), or fails naming it.
fn resolve<'a>(spec: &'a Value, reference: &str) -> &'a Value {
    let pointer = reference
        .strip_prefix('#')
        .unwrap_or_else(|| panic!("non-local $ref {reference}"));
    spec.pointer(pointer)
        .unwrap_or_else(|| panic!("$ref {reference} points to nothing"))
}

fn collect_refs(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(map) => {
            if let Some(Value::String(r)) = map.get("$ref") {
                out.push(r.clone());
            }
            map.values().for_each(|x| collect_refs(x, out));
        }
        Value::Array(items) => items.iter().for_each(|x| collect_refs(x, out)),
        _ => {}
    }
}

/// A response, with a `$ref` to `components/responses` followed.
fn response<'a>(spec: &'a Value, r: &'a Value) -> &'a Value {
    match r.get("$ref").and_then(Value::as_str) {
        Some(reference) => resolve(spec, reference),
        None => r,
    }
}

#[test]
fn every_ref_resolves() {
    let spec = spec();
    let mut refs = Vec::new();
    collect_refs(&spec, &mut refs);
    assert!(refs.len() > 50, "expected many $refs, found {}", refs.len());
    for r in &refs {
        resolve(&spec, r);
    }
}

#[test]
fn every_response_has_a_description_and_errors_are_problems() {
    let spec = spec();
    let ops = operations(&spec);
    assert!(ops.len() >= 28, "only {} operations", ops.len());
    for (path, method, op) in &ops {
        for (status, r) in op["responses"].as_object().unwrap() {
            let r = response(&spec, r);
            let description = r["description"].as_str().unwrap_or_default();
            assert!(
                !description.is_empty(),
                "{method} {path} {status}: no description"
            );
            if status.as_str() >= "400" {
                let content = r["content"].as_object().unwrap();
                let types: Vec<&String> = content.keys().collect();
                assert_eq!(
                    types,
                    ["application/problem+json"],
                    "{method} {path} {status}"
                );
                assert_eq!(
                    content["application/problem+json"]["schema"]["$ref"],
                    "#/components/schemas/Problem",
                    "{method} {path} {status}"
                );
            }
        }
    }
}

#[test]
fn every_operation_documents_the_statuses_the_layers_answer() {
    let spec = spec();
    for (path, method, op) in operations(&spec) {
        let responses = op["responses"].as_object().unwrap();
        let has = |s: &str| responses.contains_key(s);
        let public = op["security"] == json!([{}]);
        let has_body = op.get("requestBody").is_some();
        let has_params = op.get("parameters").is_some() || path.contains('{');
        assert!(has("500") && has("503"), "{method} {path}: 500/503");
        assert_eq!(has("401"), !public, "{method} {path}: 401");
        if method != "get" && !public {
            assert!(has("403"), "{method} {path}: 403");
        }
        if has_body {
            for s in ["400", "413", "415", "422"] {
                assert!(has(s), "{method} {path}: {s}");
            }
        }
        if has_params {
            assert!(has("400"), "{method} {path}: 400");
        }
    }
}

/// `null` must be allowed wherever a response field can be `null`: a
/// `serde_json::Value` field is any JSON.
#[test]
fn any_json_fields_allow_null() {
    let spec = spec();
    let schemas = &spec["components"]["schemas"];
    for (schema, field) in [
        ("OutcomeDto", "details"),
        ("ModelDto", "parameters"),
        ("CreateOutcome", "details"),
        ("CreateModel", "parameters"),
    ] {
        // A schema with rules between fields is allOf [derived, rules].
        let derived = match schemas[schema].get("allOf") {
            Some(all) => &all[0],
            None => &schemas[schema],
        };
        let s = &derived["properties"][field];
        assert!(s.is_object(), "{schema}.{field} missing");
        assert!(
            s.get("type").is_none(),
            "{schema}.{field} is restricted to {}",
            s["type"]
        );
    }
}

/// What the layers answer has the documented media type and shape.
#[tokio::test]
async fn served_errors_are_problem_json() {
    let app = spawn_with(|c| c.tokens = Some("read:r1,admin:a1".into())).await;
    let check = |r: reqwest::Response, status: StatusCode| async move {
        assert_eq!(r.status(), status);
        assert_eq!(
            r.headers()["content-type"].to_str().unwrap(),
            "application/problem+json"
        );
        let body: Value = r.json().await.unwrap();
        for key in ["type", "title", "status", "detail"] {
            assert!(body.get(key).is_some(), "{key} missing in {body}");
        }
        assert_eq!(body["status"], status.as_u16());
    };
    let url = app.url("/v1/models");
    check(
        app.client.get(&url).send().await.unwrap(),
        StatusCode::UNAUTHORIZED,
    )
    .await;
    check(
        app.client
            .post(&url)
            .bearer_auth("r1")
            .json(&json!({}))
            .send()
            .await
            .unwrap(),
        StatusCode::FORBIDDEN,
    )
    .await;
    check(
        app.client
            .post(&url)
            .bearer_auth("a1")
            .header("content-type", "text/plain")
            .body("{}")
            .send()
            .await
            .unwrap(),
        StatusCode::UNSUPPORTED_MEDIA_TYPE,
    )
    .await;
    check(
        app.client
            .post(&url)
            .bearer_auth("a1")
            .header("content-type", "application/json")
            .body(vec![b' '; 2 * 1024 * 1024])
            .send()
            .await
            .unwrap(),
        StatusCode::PAYLOAD_TOO_LARGE,
    )
    .await;
}

/// An outcome reported without `details` lists with `"details": null`,
/// which the schema must accept.
#[tokio::test]
async fn outcome_details_null_is_documented() {
    let app = spawn().await;
    // A direct outcome needs a model of its model class.
    app.add_model("grasp", "Apple").await;
    let r = app
        .client
        .post(app.url("/v1/outcomes"))
        .json(&json!({
            "action": "grasp",
            "object_class": "Orange",
            "model_class": "Apple",
            "success": true
        }))
        .send()
        .await
        .unwrap();
    assert_eq!(
        r.status(),
        StatusCode::CREATED,
        "{}",
        r.text().await.unwrap()
    );
    let page: Value = app
        .client
        .get(app.url("/v1/outcomes"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(page["items"][0]["details"], Value::Null, "{page}");
    let details = &spec()["components"]["schemas"]["OutcomeDto"]["properties"]["details"];
    assert!(details.get("type").is_none(), "{details}");
}
