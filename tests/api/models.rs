use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{HH, enc, json, problem, spawn};

/// Registers a model for `class` (action `action`, default mode); returns its id.
fn names(page: &Value) -> Vec<String> {
    page["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["object_class"]["name"].as_str().unwrap().to_string())
        .collect()
}

#[tokio::test]
async fn create_returns_the_model_with_its_class() {
    let app = spawn().await;
    let body = json!({
        "action": "grasp",
        "object_class": "Apple",
        "name": "apple grasp",
        "parameters": {"approach": "top", "width": 0.07},
        "uri": "file:///models/apple.onnx",
        "training": {"executions": 10, "successes": 8}
    });
    let m = json(
        app.post_json("/v1/models", &body).await,
        StatusCode::CREATED,
    )
    .await;
    assert!(m["id"].as_i64().unwrap() > 0);
    assert_eq!(m["action"], "grasp");
    assert_eq!(m["mode"], "default");
    assert_eq!(m["object_class"]["iri"], format!("{HH}Apple"));
    assert_eq!(m["object_class"]["name"], "Apple");
    assert_eq!(m["name"], "apple grasp");
    assert_eq!(m["parameters"], body["parameters"]);
    assert_eq!(m["uri"], "file:///models/apple.onnx");
    assert_eq!(m["training"], json!({"executions": 10, "successes": 8}));
    assert_eq!(m["active"], true);
    assert!(m["retired_at"].is_null());
    assert!(m["retired_model_id"].is_null());
    let got = json(
        app.get(&format!("/v1/models/{}", m["id"])).await,
        StatusCode::OK,
    )
    .await;
    for k in ["id", "object_class", "parameters", "training", "created_at"] {
        assert_eq!(got[k], m[k], "{k}");
    }
    // Minimal body: parameters null, no uri, no training.
    let full_iri =
        json!({"action": "grasp", "mode": "top", "object_class": format!("{HH}Mug"), "name": "m"});
    let m2 = json(
        app.post_json("/v1/models", &full_iri).await,
        StatusCode::CREATED,
    )
    .await;
    assert_eq!(m2["mode"], "top");
    assert!(m2["parameters"].is_null());
    assert_eq!(m2["training"], json!({"executions": 0, "successes": 0}));
    // The catalog sees new models at once.
    let c = json(
        app.get("/v1/clusters/Orange?action=grasp").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(c["candidates"][0]["model_id"], m["id"]);
}

#[tokio::test]
async fn one_active_model_per_class_unless_replaced() {
    let app = spawn().await;
    let first = app.add_model("grasp", "Apple").await;
    let dup = json!({"action": "grasp", "object_class": "Apple", "name": "again"});
    problem(
        app.post_json("/v1/models", &dup).await,
        StatusCode::CONFLICT,
        &format!("model {first} ('Apple model') is already active"),
    )
    .await;
    // Other actions and modes are separate.
    app.add_model("stow", "Apple").await;
    json(
        app.post_json(
            "/v1/models",
            &json!({"action": "grasp", "mode": "side", "object_class": "Apple", "name": "s"}),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;

    let mut replace = dup.clone();
    replace["replace"] = json!(true);
    let second = json(
        app.post_json("/v1/models", &replace).await,
        StatusCode::CREATED,
    )
    .await;
    assert_eq!(second["retired_model_id"], first);
    assert_eq!(second["name"], "again");
    let old = json(
        app.get(&format!("/v1/models/{first}")).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(old["active"], false);
    assert!(old["retired_at"].is_string());
    // Replacing without a current model retires nothing.
    let fresh = json(
        app.post_json(
            "/v1/models",
            &json!({"action": "grasp", "object_class": "Pear", "name": "p", "replace": true}),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    assert!(fresh["retired_model_id"].is_null());

    let active = json(
        app.get("/v1/models?action=grasp&mode=default&object_class=Apple")
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(active["items"].as_array().unwrap().len(), 1);
    assert_eq!(active["items"][0]["id"], second["id"]);
    let all = json(
        app.get("/v1/models?action=grasp&mode=default&object_class=Apple&include_retired=true")
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(all["items"].as_array().unwrap().len(), 2);
    let c = json(
        app.get("/v1/clusters/Orange?action=grasp").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(c["candidates"][0]["model_id"], second["id"]);
}

/// `order=desc` pages from the newest model down, with the same filters
/// and `limit` as the default order, and refuses an unknown order.
#[tokio::test]
async fn list_goes_newest_first_with_order_desc_and_pages_on_down() {
    let app = spawn().await;
    for class in ["Apple", "Banana", "Orange", "Strawberry", "Mug"] {
        app.add_model("grasp", class).await;
    }
    app.add_model("stow", "Apple").await;

    let mut seen = Vec::new();
    let mut path = "/v1/models?action=grasp&order=desc&limit=2".to_string();
    for _ in 0..10 {
        let page = json(app.get(&path).await, StatusCode::OK).await;
        assert!(page["items"].as_array().unwrap().len() <= 2);
        seen.extend(names(&page));
        match page["next_cursor"].as_str() {
            Some(c) => path = format!("/v1/models?action=grasp&order=desc&limit=2&cursor={c}"),
            None => break,
        }
    }
    assert_eq!(seen, ["Mug", "Strawberry", "Orange", "Banana", "Apple"]);

    let asc = json(app.get("/v1/models").await, StatusCode::OK).await;
    let desc = json(app.get("/v1/models?order=desc").await, StatusCode::OK).await;
    let ids = |page: &Value| -> Vec<i64> {
        page["items"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["id"].as_i64().unwrap())
            .collect()
    };
    let mut reversed = ids(&asc);
    reversed.reverse();
    assert_eq!(ids(&desc), reversed);
    assert_eq!(reversed.len(), 6);
    assert_eq!(
        json(app.get("/v1/models?order=asc").await, StatusCode::OK).await,
        asc
    );
    problem(
        app.get("/v1/models?order=sideways").await,
        StatusCode::BAD_REQUEST,
        "order",
    )
    .await;
}

#[tokio::test]
async fn list_filters_and_paginates() {
    let app = spawn().await;
    for class in ["Apple", "Banana", "Orange", "Strawberry", "Mug"] {
        app.add_model("grasp", class).await;
    }
    app.add_model("stow", "Apple").await;
    let all = json(app.get("/v1/models").await, StatusCode::OK).await;
    assert_eq!(all["items"].as_array().unwrap().len(), 6);
    assert!(all["next_cursor"].is_null());

    let mut seen = Vec::new();
    let mut path = "/v1/models?action=grasp&limit=2".to_string();
    for _ in 0..10 {
        let page = json(app.get(&path).await, StatusCode::OK).await;
        assert!(page["items"].as_array().unwrap().len() <= 2);
        seen.extend(names(&page));
        match page["next_cursor"].as_str() {
            Some(c) => path = format!("/v1/models?action=grasp&limit=2&cursor={c}"),
            None => break,
        }
    }
    assert_eq!(seen, ["Apple", "Banana", "Orange", "Strawberry", "Mug"]);

    let apple = json(
        app.get("/v1/models?object_class=Apple").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(apple["items"].as_array().unwrap().len(), 2);
    let by_iri = json(
        app.get(&format!(
            "/v1/models?object_class={}",
            enc(&format!("{HH}Apple"))
        ))
        .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(by_iri, apple);
    let stow = json(app.get("/v1/models?action=stow").await, StatusCode::OK).await;
    assert_eq!(names(&stow), ["Apple"]);
    let none = json(app.get("/v1/models?mode=side").await, StatusCode::OK).await;
    assert_eq!(none["items"], json!([]));

    problem(
        app.get("/v1/models?object_class=Aple").await,
        StatusCode::NOT_FOUND,
        "unknown class 'Aple'",
    )
    .await;
    problem(
        app.get("/v1/models?limit=0").await,
        StatusCode::BAD_REQUEST,
        "limit",
    )
    .await;
    problem(
        app.get("/v1/models?cursor=!!").await,
        StatusCode::BAD_REQUEST,
        "cursor",
    )
    .await;
    problem(
        app.get("/v1/models?include_retired=maybe").await,
        StatusCode::BAD_REQUEST,
        "include_retired",
    )
    .await;
}

#[tokio::test]
async fn get_and_delete() {
    let app = spawn().await;
    let id = app.add_model("grasp", "Apple").await;
    problem(
        app.get("/v1/models/999").await,
        StatusCode::NOT_FOUND,
        "no model with id 999",
    )
    .await;
    problem(
        app.get("/v1/models/abc").await,
        StatusCode::BAD_REQUEST,
        "path",
    )
    .await;
    let retired = json(
        app.delete(&format!("/v1/models/{id}")).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(retired["id"], id);
    assert_eq!(retired["active"], false);
    let at = retired["retired_at"].as_str().unwrap().to_string();
    let again = json(
        app.delete(&format!("/v1/models/{id}")).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(
        again["retired_at"],
        at.as_str(),
        "retiring twice keeps the first time"
    );
    problem(
        app.delete("/v1/models/999").await,
        StatusCode::NOT_FOUND,
        "999",
    )
    .await;
    let got = json(app.get(&format!("/v1/models/{id}")).await, StatusCode::OK).await;
    assert_eq!(got["active"], false);
    let list = json(app.get("/v1/models").await, StatusCode::OK).await;
    assert_eq!(list["items"], json!([]));
    // Its only model retired, with no stored hyperparameters, the action is
    // no longer in use.
    problem(
        app.get("/v1/clusters/Orange?action=grasp").await,
        StatusCode::NOT_FOUND,
        "unknown action 'grasp'",
    )
    .await;
    // The class is free again.
    app.add_model("grasp", "Apple").await;
}

#[tokio::test]
async fn invalid_models_are_rejected_and_nothing_is_stored() {
    let app = spawn().await;
    let ok = json!({"action": "grasp", "object_class": "Apple", "name": "m"});
    let with = |k: &str, v: Value| {
        let mut b = ok.clone();
        b[k] = v;
        b
    };
    let without = |k: &str| {
        let mut b = ok.clone();
        b.as_object_mut().unwrap().remove(k);
        b
    };
    let cases = [
        (
            with("object_class", json!("Aple")),
            StatusCode::NOT_FOUND,
            "unknown class 'Aple' (did you mean Apple",
        ),
        (
            with("object_class", json!("http://example.org/x#Nothing")),
            StatusCode::NOT_FOUND,
            "Nothing",
        ),
        (
            with("object_class", json!("")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "'object_class' must name a class",
        ),
        (
            with("action", json!("")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "'action' must not be empty",
        ),
        (
            with("mode", json!(" top")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "'mode'",
        ),
        (
            with("name", json!("")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "'name' must not be empty",
        ),
        (
            with("uri", json!("")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "'uri'",
        ),
        (
            with("training", json!({"executions": 3, "successes": 4})),
            StatusCode::UNPROCESSABLE_ENTITY,
            "'training.successes' (4) must not exceed",
        ),
        (
            with("training", json!({"executions": -1})),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
        (
            with("training", json!({"runs": 1})),
            StatusCode::UNPROCESSABLE_ENTITY,
            "unknown field `runs`",
        ),
        (
            with("replace", json!("yes")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
        (
            with("action", json!(7)),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
        (
            with("colour", json!("red")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "unknown field `colour`",
        ),
        (
            without("name"),
            StatusCode::UNPROCESSABLE_ENTITY,
            "missing field `name`",
        ),
        (
            without("object_class"),
            StatusCode::UNPROCESSABLE_ENTITY,
            "missing field `object_class`",
        ),
    ];
    for (body, status, needle) in cases {
        problem(app.post_json("/v1/models", &body).await, status, needle).await;
    }
    problem(
        app.post_raw(
            "/v1/models",
            "application/json",
            b"{\"action\": \"grasp\",".to_vec(),
        )
        .await,
        StatusCode::BAD_REQUEST,
        "malformed JSON",
    )
    .await;
    let list = json(
        app.get("/v1/models?include_retired=true").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(list["items"], json!([]));
}

const TWO_CUPS: &str = r#"@prefix owl: <http://www.w3.org/2002/07/owl#> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
@prefix a: <http://example.org/a#> .
@prefix b: <http://example.org/b#> .
a:Drinkware a owl:Class .
a:Cup a owl:Class ; rdfs:subClassOf a:Drinkware .
b:Cup a owl:Class ; rdfs:subClassOf a:Drinkware .
"#;

#[tokio::test]
async fn ambiguous_class_names_list_the_iris() {
    let app = spawn().await;
    json(
        app.post_raw(
            "/v1/ontologies",
            "text/turtle",
            TWO_CUPS.as_bytes().to_vec(),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    let p = problem(
        app.post_json(
            "/v1/models",
            &json!({"action": "grasp", "object_class": "Cup", "name": "m"}),
        )
        .await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "ambiguous",
    )
    .await;
    assert_eq!(
        p["iris"],
        json!(["http://example.org/a#Cup", "http://example.org/b#Cup"])
    );
    let m = json(
        app.post_json(
            "/v1/models",
            &json!({"action": "grasp", "object_class": "http://example.org/b#Cup", "name": "m"}),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    assert_eq!(m["object_class"]["iri"], "http://example.org/b#Cup");
    problem(
        app.get("/v1/models?object_class=Cup").await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "ambiguous",
    )
    .await;
}

#[tokio::test]
async fn models_survive_a_restart() {
    let app = spawn().await;
    let id = app.add_model("grasp", "Apple").await;
    let retired = app.add_model("grasp", "Banana").await;
    json(
        app.delete(&format!("/v1/models/{retired}")).await,
        StatusCode::OK,
    )
    .await;
    let before = json(
        app.get("/v1/models?include_retired=true").await,
        StatusCode::OK,
    )
    .await;
    let app = app.restart().await;
    let after = json(
        app.get("/v1/models?include_retired=true").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(before, after);
    let c = json(
        app.get("/v1/clusters/Orange?action=grasp").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(c["candidates"].as_array().unwrap().len(), 1);
    assert_eq!(c["candidates"][0]["model_id"], id);
}

/// A candidate of Orange's standing for grasp, by class name.
async fn on_orange(app: &crate::helpers::TestApp, model: &str) -> Value {
    let s = json(
        app.get("/v1/suitability?action=grasp&object_class=Orange")
            .await,
        StatusCode::OK,
    )
    .await;
    s["objects"][0]["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["object_class"]["name"] == model)
        .unwrap_or_else(|| panic!("{model} in {s}"))
        .clone()
}

fn counts(v: &Value) -> (u64, u64) {
    (
        v["successes"].as_u64().unwrap(),
        v["failures"].as_u64().unwrap(),
    )
}

/// Per lineage, the successes and failures of the exported pair counts and
/// of the stored outcomes (each outcome counted for its model's lineage):
/// the invariant "counts equal the stored outcomes".
async fn counts_and_outcomes_per_lineage(
    app: &crate::helpers::TestApp,
) -> (
    std::collections::BTreeMap<i64, (u64, u64)>,
    std::collections::BTreeMap<i64, (u64, u64)>,
) {
    let mut from_counts = std::collections::BTreeMap::new();
    let text = app
        .get("/v1/export/posteriors?format=jsonl")
        .await
        .text()
        .await
        .unwrap();
    for line in text.lines() {
        let p: Value = serde_json::from_str(line).unwrap();
        let e: &mut (u64, u64) = from_counts
            .entry(p["lineage"].as_i64().unwrap())
            .or_default();
        e.0 += p["successes"].as_u64().unwrap();
        e.1 += p["failures"].as_u64().unwrap();
    }
    let models = json(
        app.get("/v1/models?include_retired=true&limit=1000").await,
        StatusCode::OK,
    )
    .await;
    let lineage_of = |id: &Value| {
        models["items"]
            .as_array()
            .unwrap()
            .iter()
            .find(|m| m["id"] == *id)
            .map(|m| m["lineage"].as_i64().unwrap())
            .unwrap()
    };
    let mut from_outcomes = std::collections::BTreeMap::new();
    let outcomes = json(app.get("/v1/outcomes?limit=1000").await, StatusCode::OK).await;
    for o in outcomes["items"].as_array().unwrap() {
        let e: &mut (u64, u64) = from_outcomes.entry(lineage_of(&o["model_id"])).or_default();
        if o["success"] == true {
            e.0 += 1;
        } else {
            e.1 += 1;
        }
    }
    (from_counts, from_outcomes)
}

/// Issue 18, finding 6: a replaced model is a different policy. By default
/// the replacement starts from the prior (its own lineage) and its class is
/// dropped from other objects' P_t, while the old model keeps its record
/// and its late outcomes; `carry_evidence` keeps the predecessor's record.
/// Every reader agrees, and per lineage the counts equal the outcomes.
#[tokio::test]
async fn a_replacement_starts_from_the_prior_unless_it_carries_the_evidence() {
    let app = spawn().await;
    let old = app.add_model("grasp", "Apple").await;
    app.add_model("grasp", "Banana").await;
    // Apple's model fails on Orange six times; a selection then weighs
    // that into Orange's P_t, and one more, of Apple's model, is pending.
    app.report_many("grasp", "Orange", "Apple", 0, 6).await;
    app.select(&json!({"action": "grasp", "object_class": "Orange"}))
        .await;
    let apple_only = json!({"action": "grasp", "object_class": "Orange", "exclude": ["Banana"]});
    let pending = app.select(&apple_only).await;
    assert_eq!(pending["model"]["id"], old);
    let before = on_orange(&app, "Apple").await;
    assert_eq!(counts(&before), (0, 6));
    assert!(before["prior"].as_f64().unwrap() < 0.5, "{before}");

    let replaced = json(
        app.post_json(
            "/v1/models",
            &json!({"action": "grasp", "object_class": "Apple", "name": "v2", "replace": true}),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    let new = replaced["id"].as_i64().unwrap();
    assert_eq!(replaced["retired_model_id"], old);
    assert_eq!(replaced["lineage"], new, "its own lineage");
    assert_eq!(replaced["states_reset"], 1, "Orange's P_t");

    // Every reader shows the new model from the prior.
    let apple = on_orange(&app, "Apple").await;
    assert_eq!(
        (apple["model_id"].as_i64(), counts(&apple)),
        (Some(new), (0, 0))
    );
    // Dropped from Orange's P_t, it comes back as any model joining C_o:
    // 1/|C_o| against Banana's renormalised 1, so 1/3 and 2/3.
    assert!(
        (apple["prior"].as_f64().unwrap() - 1.0 / 3.0).abs() < 1e-12,
        "{apple}"
    );
    let banana = on_orange(&app, "Banana").await;
    assert!(
        (banana["prior"].as_f64().unwrap() - 2.0 / 3.0).abs() < 1e-12,
        "{banana}"
    );
    let cluster = json(
        app.get("/v1/clusters/Orange?action=grasp").await,
        StatusCode::OK,
    )
    .await;
    let in_cluster = cluster["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["object_class"]["name"] == "Apple")
        .unwrap()
        .clone();
    assert_eq!(counts(&in_cluster), (0, 0));
    let spec = json(
        app.get("/v1/heuristics/specification?action=grasp&object_class=Orange")
            .await,
        StatusCode::OK,
    )
    .await;
    assert!(spec.to_string().contains("\"failures\":0"), "{spec}");
    assert!(!spec.to_string().contains("\"failures\":6"), "{spec}");
    let sibling = |g: &Value| {
        g["siblings"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["object_class"]["name"] == "Orange")
            .map(counts)
            .unwrap()
    };
    let g = json(
        app.get("/v1/heuristics/generalisation?action=grasp&model_class=Apple")
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!((g["model_id"].as_i64(), sibling(&g)), (Some(new), (0, 0)));
    // The old model keeps its own record (the dashboard's model view).
    let g = json(
        app.get(&format!(
            "/v1/heuristics/generalisation?action=grasp&model_class=Apple&model_id={old}"
        ))
        .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!((g["model_id"].as_i64(), sibling(&g)), (Some(old), (0, 6)));
    problem(
        app.get(&format!(
            "/v1/heuristics/generalisation?action=grasp&model_class=Banana&model_id={old}"
        ))
        .await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "is for action 'grasp'",
    )
    .await;
    let s = app.select(&apple_only).await;
    assert_eq!(s["model"]["id"], new);
    let chosen = s["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["object_class"]["name"] == "Apple")
        .unwrap()
        .clone();
    assert_eq!(counts(&chosen), (0, 0));
    app.report(&json!({"selection_id": s["selection_id"], "success": true}))
        .await;

    // The selection made before the replacement is the old model's
    // evidence: stored under its id, counted for its lineage only.
    let late = app
        .report(&json!({"selection_id": pending["selection_id"], "success": false}))
        .await;
    assert_eq!(late["model_id"], old);
    assert_eq!(counts(&late["pair"]), (0, 7));
    let m = json(app.get(&format!("/v1/models/{old}")).await, StatusCode::OK).await;
    assert_eq!(
        (m["active"].as_bool(), m["lineage"].as_i64()),
        (Some(false), Some(old))
    );
    let (from_counts, from_outcomes) = counts_and_outcomes_per_lineage(&app).await;
    assert_eq!(from_counts, from_outcomes);
    assert_eq!(from_counts.get(&old), Some(&(0, 7)));

    // carry_evidence: the same policy refined keeps the record and P_t.
    let prior = on_orange(&app, "Apple").await["prior"].clone();
    let carried = json(
        app.post_json(
            "/v1/models",
            &json!({"action": "grasp", "object_class": "Apple", "name": "v3", "replace": true,
                    "carry_evidence": true}),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    assert_eq!(carried["lineage"], new);
    assert_eq!(carried["states_reset"], 0);
    let apple = on_orange(&app, "Apple").await;
    assert_eq!(apple["model_id"], carried["id"]);
    assert_eq!(counts(&apple), (1, 0), "the record of lineage {new}");
    assert_eq!(apple["prior"], prior, "P_t kept");
    let (from_counts, from_outcomes) = counts_and_outcomes_per_lineage(&app).await;
    assert_eq!(from_counts, from_outcomes);

    // carry_evidence needs a model to carry from.
    problem(
        app.post_json(
            "/v1/models",
            &json!({"action": "grasp", "object_class": "Apple", "name": "v4",
                    "carry_evidence": true}),
        )
        .await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "needs \"replace\": true",
    )
    .await;
    problem(
        app.post_json(
            "/v1/models",
            &json!({"action": "grasp", "object_class": "Plum", "name": "p", "replace": true,
                    "carry_evidence": true}),
        )
        .await,
        StatusCode::CONFLICT,
        "has no active model",
    )
    .await;
    let plums = json(
        app.get("/v1/models?object_class=Plum").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(plums["items"], json!([]), "nothing stored");
}
