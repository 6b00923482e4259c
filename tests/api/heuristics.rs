//! The generalisation and specification heuristics, and promotion.

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{TestApp, json, problem, spawn};

/// A small taxonomy: Apple, Pear and Plum under Fruit; Lonely alone under
/// Solo; Fruit, Solo and Tool under Object, which sits right under owl:Thing.
pub const SMALL: &str = "@prefix : <http://example.org/t#> .
@prefix owl: <http://www.w3.org/2002/07/owl#> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
:Object a owl:Class .
:Fruit a owl:Class ; rdfs:subClassOf :Object .
:Apple a owl:Class ; rdfs:subClassOf :Fruit .
:Pear a owl:Class ; rdfs:subClassOf :Fruit .
:Plum a owl:Class ; rdfs:subClassOf :Fruit .
:Solo a owl:Class ; rdfs:subClassOf :Object .
:Lonely a owl:Class ; rdfs:subClassOf :Solo .
:Tool a owl:Class ; rdfs:subClassOf :Object .
:Vehicle a owl:Class .
";

pub const T: &str = "http://example.org/t#";

/// Spawns the app with [`SMALL`] as the active ontology.
pub async fn spawn_small() -> TestApp {
    let app = spawn().await;
    upload_turtle(&app, SMALL).await;
    app
}

pub async fn upload_turtle(app: &TestApp, ttl: &str) {
    json(
        app.post_raw("/v1/ontologies", "text/turtle", ttl.as_bytes().to_vec())
            .await,
        StatusCode::CREATED,
    )
    .await;
}

fn names(list: &Value) -> Vec<String> {
    list.as_array()
        .expect("array")
        .iter()
        .map(|x| {
            x["object_class"]["name"]
                .as_str()
                .expect("name")
                .to_string()
        })
        .collect()
}

#[tokio::test]
async fn generalisation_holds_once_every_sibling_meets_tau() {
    let app = spawn_small().await;
    app.register("grasp", "Apple").await;
    let path = "/v1/heuristics/generalisation?action=grasp&model_class=Apple";
    let g = json(app.get(path).await, StatusCode::OK).await;
    assert_eq!(g["general"], false);
    assert_eq!(g["reason"], "siblings_below_tau");
    assert_eq!(g["tau"], 0.6);
    assert_eq!(names(&g["siblings"]), ["Pear", "Plum"]);
    assert_eq!(g["parents"][0]["iri"], format!("{T}Fruit"));
    // Untried siblings have the prior mean, 0.5.
    for s in g["siblings"].as_array().unwrap() {
        assert_eq!(s["p_success"], 0.5);
        assert_eq!(s["mean"], 0.5);
        assert_eq!(s["meets"], false);
        assert_eq!(
            (s["successes"].as_u64(), s["failures"].as_u64()),
            (Some(0), Some(0))
        );
    }

    // 7 of 10 is the fewest that meets tau = 0.6 with alpha0 = beta0 = 3.
    app.report_many("grasp", "Pear", "Apple", 7, 3).await;
    let g = json(app.get(path).await, StatusCode::OK).await;
    assert_eq!(g["general"], false, "Plum is still untried");
    assert_eq!(g["reason"], "siblings_below_tau");
    let meets: Vec<bool> = g["siblings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["meets"].as_bool().unwrap())
        .collect();
    assert_eq!(meets, [true, false]);
    assert_eq!(g["siblings"][0]["successes"], 7);
    assert_eq!(g["siblings"][0]["failures"], 3);
    assert_eq!(g["siblings"][0]["alpha"], 9.0);
    assert_eq!(g["siblings"][0]["beta"], 5.0);

    app.report_many("grasp", "Plum", "Apple", 6, 4).await;
    let g = json(app.get(path).await, StatusCode::OK).await;
    assert_eq!(g["general"], false, "6 of 10 is below tau");
    app.report_many("grasp", "Plum", "Apple", 2, 0).await;
    let g = json(app.get(path).await, StatusCode::OK).await;
    assert_eq!(g["general"], true, "{g}");
    assert_eq!(g["reason"], "all_siblings_meet_tau");
    let interval = g["siblings"][1]["interval"].as_array().unwrap();
    let (lo, hi) = (interval[0].as_f64().unwrap(), interval[1].as_f64().unwrap());
    let mean = g["siblings"][1]["mean"].as_f64().unwrap();
    assert!(lo < mean && mean < hi, "{lo} < {mean} < {hi}");

    // Outcomes of another action or mode do not count: a mode that no
    // model names is unknown, and in a mode with models Apple has none.
    let path = "/v1/heuristics/generalisation?action=grasp&mode=gentle&model_class=Apple";
    problem(
        app.get(path).await,
        StatusCode::NOT_FOUND,
        "unknown mode 'gentle'",
    )
    .await;
    let gentle = json!({"action": "grasp", "mode": "gentle", "object_class": "Plum", "name": "p"});
    json(
        app.post_json("/v1/models", &gentle).await,
        StatusCode::CREATED,
    )
    .await;
    problem(
        app.get(path).await,
        StatusCode::NOT_FOUND,
        "no active model",
    )
    .await;
}

#[tokio::test]
async fn a_class_without_siblings_does_not_generalise() {
    let app = spawn_small().await;
    let id = app.register("grasp", "Lonely").await;
    let g = json(
        app.get("/v1/heuristics/generalisation?action=grasp&model_class=Lonely")
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(g["general"], false);
    assert_eq!(g["reason"], "no_siblings");
    assert_eq!(g["siblings"], json!([]));
    assert_eq!(g["model_id"], id);
    let p = problem(
        app.post_json(&format!("/v1/models/{id}/promote"), &json!(null))
            .await,
        StatusCode::CONFLICT,
        "no siblings",
    )
    .await;
    assert_eq!(p["reason"], "no_siblings");
}

#[tokio::test]
async fn generalisation_input_errors() {
    let app = spawn_small().await;
    app.register("grasp", "Apple").await;
    problem(
        app.get("/v1/heuristics/generalisation?action=grasp&model_class=Pear")
            .await,
        StatusCode::NOT_FOUND,
        "no active model",
    )
    .await;
    problem(
        app.get("/v1/heuristics/generalisation?action=grasp&model_class=Aple")
            .await,
        StatusCode::NOT_FOUND,
        "Aple",
    )
    .await;
    problem(
        app.get("/v1/heuristics/generalisation?action=grasp").await,
        StatusCode::BAD_REQUEST,
        "model_class",
    )
    .await;
    problem(
        app.get("/v1/heuristics/generalisation?action=&model_class=Apple")
            .await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "action",
    )
    .await;
}

#[tokio::test]
async fn specification_reasons() {
    let app = spawn_small().await;
    let spec = |o: &str| format!("/v1/heuristics/specification?action=grasp&object_class={o}");
    // An action with hyperparameters and no model yet is in use.
    json(
        app.put_json("/v1/actions/grasp", &json!({})).await,
        StatusCode::OK,
    )
    .await;

    // No model anywhere near Pear: C_o is empty.
    let s = json(app.get(&spec("Pear")).await, StatusCode::OK).await;
    assert_eq!(s["new_model_needed"], true);
    assert_eq!(s["reason"], "empty_cluster");
    assert_eq!(s["candidates"], json!([]));
    assert_eq!(s["own_model"], Value::Null);

    app.register("grasp", "Apple").await;
    app.register("grasp", "Fruit").await;
    let s = json(app.get(&spec("Pear")).await, StatusCode::OK).await;
    assert_eq!(s["new_model_needed"], false);
    assert_eq!(
        s["reason"],
        Value::Null,
        "untried candidates are not yet unsuitable"
    );
    let rel: Vec<&str> = s["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["relation"].as_str().unwrap())
        .collect();
    assert_eq!(rel, ["ancestor", "sibling"]);
    assert_eq!(s["candidates"][0]["p_failure"], 0.5);

    // Fruit's model fails: one candidate unsuitable, the other untried.
    app.report_many("grasp", "Pear", "Fruit", 1, 9).await;
    let s = json(app.get(&spec("Pear")).await, StatusCode::OK).await;
    assert_eq!(s["new_model_needed"], false);
    assert_eq!(s["candidates"][0]["unsuitable"], true);
    assert_eq!(s["candidates"][1]["unsuitable"], false);

    app.report_many("grasp", "Pear", "Apple", 2, 8).await;
    let s = json(app.get(&spec("Pear")).await, StatusCode::OK).await;
    assert_eq!(s["new_model_needed"], true);
    assert_eq!(s["reason"], "all_unsuitable");
    let pf = s["candidates"][1]["p_failure"].as_f64().unwrap();
    assert!((pf - 10.0 / 14.0).abs() < 1e-12, "{pf}");

    // An object with its own model needs no new one.
    let s = json(app.get(&spec("Apple")).await, StatusCode::OK).await;
    assert_eq!(s["new_model_needed"], false);
    assert_eq!(s["reason"], "own_model");
    assert!(s["own_model"].is_i64());

    problem(
        app.get("/v1/heuristics/specification?action=grasp").await,
        StatusCode::BAD_REQUEST,
        "object_class",
    )
    .await;
    problem(app.get(&spec("Nope")).await, StatusCode::NOT_FOUND, "Nope").await;
}

#[tokio::test]
async fn promotion_registers_the_model_for_the_parent_once() {
    let app = spawn_small().await;
    let id = app.register("grasp", "Apple").await;
    let promote = format!("/v1/models/{id}/promote");

    let p = problem(
        app.post_json(&promote, &json!(null)).await,
        StatusCode::CONFLICT,
        "Pear, Plum",
    )
    .await;
    assert_eq!(p["reason"], "siblings_below_tau");
    let before = json(app.get("/v1/models?action=grasp").await, StatusCode::OK).await;

    app.report_many("grasp", "Pear", "Apple", 8, 2).await;
    app.report_many("grasp", "Plum", "Apple", 9, 1).await;
    let done = json(
        app.post_json(&promote, &json!(null)).await,
        StatusCode::CREATED,
    )
    .await;
    assert_eq!(done["promoted_from"], id);
    assert_eq!(done["generalisation"]["general"], true);
    let models = done["models"].as_array().unwrap();
    assert_eq!(models.len(), 1);
    let m = &models[0];
    assert_eq!(m["object_class"]["iri"], format!("{T}Fruit"));
    assert_eq!(m["promoted_from"], id);
    assert_eq!(m["action"], "grasp");
    assert_eq!(m["mode"], "default");
    assert_eq!(m["parameters"], json!({"k": 1}));
    assert_eq!(m["uri"], "https://models.example/Apple/grasp");
    assert_eq!(m["name"], "Apple-grasp (promoted to Fruit)");

    // The parent now has an active model, visible everywhere at once.
    let new_id = m["id"].as_i64().unwrap();
    let got = json(
        app.get(&format!("/v1/models/{new_id}")).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(got["promoted_from"], id);
    let cluster = json(
        app.get("/v1/clusters/Pear?action=grasp").await,
        StatusCode::OK,
    )
    .await;
    let ids: Vec<i64> = cluster["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["model_id"].as_i64().unwrap())
        .collect();
    assert!(ids.contains(&new_id), "{cluster}");
    let after = json(app.get("/v1/models?action=grasp").await, StatusCode::OK).await;
    assert_eq!(
        after["items"].as_array().unwrap().len(),
        before["items"].as_array().unwrap().len() + 1
    );

    // A second promotion finds the parent taken.
    let p = problem(
        app.post_json(&promote, &json!(null)).await,
        StatusCode::CONFLICT,
        "already has an active model",
    )
    .await;
    assert_eq!(p["reason"], "parent_has_model");
}

#[tokio::test]
async fn promotion_refusals() {
    let app = spawn_small().await;
    problem(
        app.post_json("/v1/models/999/promote", &json!(null)).await,
        StatusCode::NOT_FOUND,
        "999",
    )
    .await;
    problem(
        app.post_json("/v1/models/x/promote", &json!(null)).await,
        StatusCode::BAD_REQUEST,
        "path",
    )
    .await;

    // Object's parent is owl:Thing: a model for everything is refused.
    let top = app.register("grasp", "Object").await;
    let p = problem(
        app.post_json(&format!("/v1/models/{top}/promote"), &json!(null))
            .await,
        StatusCode::CONFLICT,
        "owl:Thing",
    )
    .await;
    assert_eq!(p["reason"], "parent_is_root");

    // A retired model is gone for promotion.
    let apple = app.register("grasp", "Apple").await;
    json(
        app.delete(&format!("/v1/models/{apple}")).await,
        StatusCode::OK,
    )
    .await;
    problem(
        app.post_json(&format!("/v1/models/{apple}/promote"), &json!(null))
            .await,
        StatusCode::NOT_FOUND,
        "retired",
    )
    .await;
}

#[tokio::test]
async fn a_class_with_two_parents_is_promoted_to_both() {
    let app = spawn().await;
    upload_turtle(
        &app,
        "@prefix : <http://example.org/m#> .
@prefix owl: <http://www.w3.org/2002/07/owl#> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
:Object a owl:Class .
:Toy a owl:Class ; rdfs:subClassOf :Object .
:Ball a owl:Class ; rdfs:subClassOf :Object .
:ToyBall a owl:Class ; rdfs:subClassOf :Toy, :Ball .
:Doll a owl:Class ; rdfs:subClassOf :Toy .
:Football a owl:Class ; rdfs:subClassOf :Ball .
",
    )
    .await;
    let id = app.register("grasp", "ToyBall").await;
    let g = json(
        app.get("/v1/heuristics/generalisation?action=grasp&model_class=ToyBall")
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(
        names(&g["siblings"]),
        ["Doll", "Football"],
        "children of either parent"
    );
    app.report_many("grasp", "Doll", "ToyBall", 7, 0).await;
    app.report_many("grasp", "Football", "ToyBall", 7, 0).await;
    let done = json(
        app.post_json(&format!("/v1/models/{id}/promote"), &json!(null))
            .await,
        StatusCode::CREATED,
    )
    .await;
    let mut parents: Vec<&str> = done["models"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["object_class"]["name"].as_str().unwrap())
        .collect();
    parents.sort_unstable();
    assert_eq!(parents, ["Ball", "Toy"]);
}

/// Both heuristics answer one sentence naming the verdict and the numbers
/// of the class that decides it.
#[tokio::test]
async fn heuristics_explain_their_verdict() {
    let app = spawn_small().await;
    app.register("grasp", "Apple").await;
    let general = "/v1/heuristics/generalisation?action=grasp&model_class=Apple";
    let explanation = |v: &Value| v["explanation"].as_str().unwrap().to_string();

    app.report_many("grasp", "Pear", "Apple", 7, 3).await;
    app.report_many("grasp", "Plum", "Apple", 1, 2).await;
    let g = json(app.get(general).await, StatusCode::OK).await;
    assert_eq!(g["general"], false);
    assert_eq!(
        explanation(&g),
        "Apple's model does not generalise to Fruit: 1 of 2 siblings are below τ 0.6; the lowest is Plum: 1 of 3 successes, mean 0.43 < τ 0.6"
    );
    app.report_many("grasp", "Plum", "Apple", 5, 0).await;
    let g = json(app.get(general).await, StatusCode::OK).await;
    assert_eq!(g["general"], true);
    assert_eq!(
        explanation(&g),
        "Apple's model generalises to Fruit: all 2 siblings meet τ 0.6; the lowest is Pear: 7 of 10 successes, mean 0.64 ≥ τ 0.6"
    );

    let spec = |o: &str| format!("/v1/heuristics/specification?action=grasp&object_class={o}");
    let s = json(app.get(&spec("Pear")).await, StatusCode::OK).await;
    let similarity = s["candidates"][0]["similarity"].as_f64().unwrap();
    assert_eq!(
        explanation(&s),
        format!(
            "Apple's model: sibling of Pear under Fruit, Wu-Palmer {similarity:.2}, 7 of 10 successes, failure mean 0.36 < τ 0.6: it may still work, so no new model is needed yet"
        )
    );
    let s = json(app.get(&spec("Lonely")).await, StatusCode::OK).await;
    assert_eq!(s["reason"], "empty_cluster");
    assert!(explanation(&s).ends_with("learn a model for Lonely"), "{s}");
    let s = json(app.get(&spec("Apple")).await, StatusCode::OK).await;
    assert_eq!(
        explanation(&s),
        "Apple has its own model: no new model is needed"
    );
}
