//! Carrying experience across a change of class IRIs on upload (issue 9):
//! an explicit JSON map and the document's owl:equivalentClass axioms.

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{HH, TestApp, enc, json, problem, shared_ontology, spawn};

const KITCHEN: &str = include_str!("../data/kitchen-equivalent.ttl");
const K: &str = "http://example.org/kitchen#";
const AP: &str = "http://apartment.owl#";

fn hh(name: &str) -> String {
    format!("{HH}{name}")
}

fn k(name: &str) -> String {
    format!("{K}{name}")
}

async fn upload_json(app: &TestApp, query: &str, body: &Value) -> reqwest::Response {
    app.post_json(&format!("/v1/ontologies{query}"), body).await
}

async fn ontology_count(app: &TestApp) -> usize {
    let list = json(app.get("/v1/ontologies").await, StatusCode::OK).await;
    list["items"].as_array().unwrap().len()
}

/// What must not change when an upload is refused: the versions, every
/// model, the pair counts and P_t (the posterior export holds both).
async fn stored(app: &TestApp) -> (Value, Value, String, String) {
    let list = json(app.get("/v1/ontologies").await, StatusCode::OK).await;
    let models = json(app.get("/v1/models?limit=1000").await, StatusCode::OK).await;
    let posteriors = app
        .get("/v1/export/posteriors?format=jsonl")
        .await
        .text()
        .await
        .unwrap();
    let outcomes = app
        .get("/v1/export?format=jsonl")
        .await
        .text()
        .await
        .unwrap();
    (list, models, posteriors, outcomes)
}

/// `v` without its `label` fields: a list shows the labels of the active
/// version, which lacks the old IRIs once they are mapped.
fn without_labels(mut v: Value) -> Value {
    fn strip(v: &mut Value) {
        match v {
            Value::Object(o) => {
                o.remove("label");
                o.values_mut().for_each(strip);
            }
            Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    strip(&mut v);
    v
}

/// The candidate of a selection whose model is `model_id`.
fn candidate(selection: &Value, model_id: i64) -> Value {
    selection["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["model_id"] == model_id)
        .unwrap_or_else(|| panic!("no candidate with model {model_id}: {selection}"))
        .clone()
}

fn counts(c: &Value) -> (u64, u64) {
    (
        c["successes"].as_u64().unwrap(),
        c["failures"].as_u64().unwrap(),
    )
}

#[tokio::test]
async fn apartment_upload_with_a_json_map_carries_models_counts_and_t() {
    let Some(path) = shared_ontology("apartment-2021-02.owl") else {
        return;
    };
    let document = std::fs::read_to_string(path).unwrap();
    let app = spawn().await;
    let apple = app.add_model("grasp", "Apple").await;
    let lemon = app.add_model("grasp", "Lemon").await;
    app.report_many("grasp", "Banana", "Apple", 3, 1).await;
    app.report_many("grasp", "Banana", "Lemon", 0, 2).await;
    let s1 = app
        .select(&json!({"action": "grasp", "object_class": "Banana", "seed": 1}))
        .await;
    assert_eq!(s1["t"], 1);
    let before_selections = json(app.get("/v1/selections?limit=1000").await, StatusCode::OK).await;
    let before_outcomes = json(app.get("/v1/outcomes?limit=1000").await, StatusCode::OK).await;
    let before_apple = counts(&candidate(&s1, apple));

    let map = json!({
        hh("Apple"): format!("{AP}Apple"),
        hh("Banana"): format!("{AP}Banana"),
        hh("Lemon"): format!("{AP}Lemon"),
        hh("Fruit"): format!("{AP}Fruit"),
    });
    let up = json(
        upload_json(
            &app,
            "",
            &json!({"format": "rdfxml", "document": document, "iri_map": map}),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    let applied = &up["iri_map_applied"];
    assert_eq!(up["iri_mappings"], 4);
    assert_eq!(applied["entries"], 4);
    assert_eq!(applied["from_equivalent_classes"], 0);
    assert_eq!(applied["models_remapped"], json!([apple, lemon]));
    assert_eq!(applied["pairs_carried"], 2);
    assert_eq!(applied["outcomes_carried"], 6);
    assert_eq!(applied["pairs_merged"], 0);
    assert_eq!(applied["states_carried"], 1);
    assert_eq!(applied["states_dropped"], 0);
    assert!(
        up["warnings"]
            .as_array()
            .unwrap()
            .iter()
            .all(|w| !w.as_str().unwrap().contains(&format!("model {apple} ")))
    );

    // The models are selectable under the new IRIs.
    let m = json(
        app.get(&format!("/v1/models/{apple}")).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(m["object_class"]["iri"], format!("{AP}Apple"), "{m}");
    // History keeps the IRIs it was recorded with.
    assert_eq!(
        without_labels(json(app.get("/v1/selections?limit=1000").await, StatusCode::OK).await),
        without_labels(before_selections)
    );
    assert_eq!(
        without_labels(json(app.get("/v1/outcomes?limit=1000").await, StatusCode::OK).await),
        without_labels(before_outcomes)
    );
    // A selection afterwards sees the same counts and the carried t.
    let s2 = app
        .select(&json!({"action": "grasp", "object_class": format!("{AP}Banana"), "seed": 2}))
        .await;
    assert_eq!(s2["t"], 2, "P_t carried over: {s2}");
    assert_eq!(counts(&candidate(&s2, apple)), before_apple);
    assert_eq!(before_apple, (3, 1));
    // The own model answers for the new IRI.
    let own = app
        .select(&json!({"action": "grasp", "object_class": format!("{AP}Apple")}))
        .await;
    assert_eq!(own["decision"], "own_model");
    assert_eq!(own["model"]["id"], apple);
    // The mapping is recorded with the version.
    let id = up["id"].as_i64().unwrap();
    let recorded = json(
        app.get(&format!("/v1/ontologies/{id}/iri-map")).await,
        StatusCode::OK,
    )
    .await;
    let items = recorded["items"].as_array().unwrap();
    assert_eq!(items.len(), 4);
    assert_eq!(items[0]["old_iri"], hh("Apple"));
    assert_eq!(items[0]["new_iri"], format!("{AP}Apple"));
    assert_eq!(items[0]["origin"], "map");
    let list = json(app.get("/v1/ontologies").await, StatusCode::OK).await;
    assert_eq!(list["items"][0]["iri_mappings"], 4);
    assert_eq!(list["items"][1]["iri_mappings"], 0);
    let first = list["items"][1]["id"].as_i64().unwrap();
    let none = json(
        app.get(&format!("/v1/ontologies/{first}/iri-map")).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(none["items"], json!([]));
    problem(
        app.get("/v1/ontologies/999/iri-map").await,
        StatusCode::NOT_FOUND,
        "999",
    )
    .await;
}

#[tokio::test]
async fn equivalent_classes_carry_experience_and_merge_what_meets() {
    let app = spawn().await;
    let chips = app.add_model("grasp", "ChipsCan").await;
    let apple = app.add_model("grasp", "Apple").await;
    app.report_many("grasp", "CrackerBox", "ChipsCan", 2, 1)
        .await;
    app.report_many("grasp", "SugarBox", "ChipsCan", 1, 2).await;
    app.report_many("grasp", "Banana", "Apple", 1, 0).await;
    let mut pending = Value::Null;
    for object in ["CrackerBox", "SugarBox", "Banana"] {
        let s = app
            .select(&json!({"action": "grasp", "object_class": object, "seed": 3}))
            .await;
        assert_eq!(s["t"], 1, "{s}");
        pending = s;
    }
    assert_eq!(pending["model"]["id"], apple, "{pending}");
    let up = json(
        app.post_raw(
            "/v1/ontologies?equivalent_classes=true",
            "text/turtle",
            KITCHEN.as_bytes().to_vec(),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    let applied = &up["iri_map_applied"];
    // Object, Food, Fruit, Apple, Orange, Lemon, Banana, CrackerBox,
    // SugarBox, ChipsCan.
    assert_eq!(applied["entries"], 10, "{up}");
    assert_eq!(applied["from_equivalent_classes"], 10);
    assert_eq!(applied["models_remapped"], json!([chips, apple]));
    assert_eq!(applied["pairs_carried"], 3);
    assert_eq!(applied["outcomes_carried"], 7);
    assert_eq!(applied["pairs_merged"], 1);
    // CrackerBox and SugarBox meet on Box: their P_t rows are dropped.
    assert_eq!(applied["states_dropped"], 2);
    assert_eq!(applied["states_carried"], 1);

    // Two old IRIs, one new: the counts are summed.
    let b = app
        .select(&json!({"action": "grasp", "object_class": k("Box"), "seed": 4}))
        .await;
    assert_eq!(counts(&candidate(&b, chips)), (3, 3), "{b}");
    assert_eq!(b["t"], 1, "the merged object restarts from the prior");
    let banana = app
        .select(&json!({"action": "grasp", "object_class": k("Banana"), "seed": 4}))
        .await;
    assert_eq!(banana["t"], 2, "{banana}");
    assert_eq!(counts(&candidate(&banana, apple)), (1, 0));
    // The outcome of a selection made before the upload counts under the
    // carried IRIs; the selection keeps its own.
    let late = app
        .report(&json!({"selection_id": pending["selection_id"], "success": true}))
        .await;
    assert_eq!(late["pair"]["object_class"]["iri"], k("Banana"), "{late}");
    assert_eq!(late["pair"]["model_class"]["iri"], k("Apple"));
    assert_eq!(
        (
            late["pair"]["successes"].as_u64(),
            late["pair"]["failures"].as_u64()
        ),
        (Some(2), Some(0))
    );
    let kept = json(
        app.get(&format!("/v1/selections/{}", pending["selection_id"]))
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(kept["object_class"]["iri"], hh("Banana"), "{kept}");
    let again = app
        .select(&json!({"action": "grasp", "object_class": k("Banana"), "seed": 5}))
        .await;
    assert_eq!(counts(&candidate(&again, apple)), (2, 0));
    let id = up["id"].as_i64().unwrap();
    let recorded = json(
        app.get(&format!("/v1/ontologies/{id}/iri-map?limit=5"))
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(recorded["items"].as_array().unwrap().len(), 5);
    assert!(
        recorded["items"]
            .as_array()
            .unwrap()
            .iter()
            .all(|m| m["origin"] == "equivalent_class")
    );
    let cursor = recorded["next_cursor"].as_str().unwrap();
    let rest = json(
        app.get(&format!(
            "/v1/ontologies/{id}/iri-map?limit=5&cursor={cursor}"
        ))
        .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(rest["items"].as_array().unwrap().len(), 5);
    assert_eq!(rest["items"][4]["old_iri"], hh("SugarBox"));
    assert_eq!(rest["items"][4]["new_iri"], k("Box"));
}

#[tokio::test]
async fn an_explicit_entry_wins_over_equivalent_class() {
    let app = spawn().await;
    let banana = app.add_model("grasp", "Banana").await;
    let up = json(
        upload_json(
            &app,
            "",
            &json!({
                "format": "turtle",
                "document": KITCHEN,
                "iri_map": {hh("Banana"): k("Citrus")},
                "equivalent_classes": true,
            }),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    assert_eq!(up["iri_map_applied"]["entries"], 10);
    assert_eq!(up["iri_map_applied"]["from_equivalent_classes"], 9);
    let m = json(
        app.get(&format!("/v1/models/{banana}")).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(m["object_class"]["iri"], k("Citrus"));
    let id = up["id"].as_i64().unwrap();
    let recorded = json(
        app.get(&format!("/v1/ontologies/{id}/iri-map")).await,
        StatusCode::OK,
    )
    .await;
    let entry = recorded["items"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["old_iri"] == hh("Banana"))
        .unwrap()
        .clone();
    assert_eq!(entry["new_iri"], k("Citrus"));
    assert_eq!(entry["origin"], "map");
}

#[tokio::test]
async fn invalid_mappings_are_422s_that_store_nothing() {
    let app = spawn().await;
    let apple = app.add_model("grasp", "Apple").await;
    app.report_many("grasp", "Orange", "Apple", 1, 1).await;
    app.select(&json!({"action": "grasp", "object_class": "Orange", "seed": 1}))
        .await;
    let before = stored(&app).await;
    let too_many: serde_json::Map<String, Value> = (0..100_001)
        .map(|i| (format!("http://old.example/c{i}"), json!(k("Apple"))))
        .collect();
    let ambiguous = format!(
        "{KITCHEN}\n:Pome a owl:Class ; rdfs:subClassOf :Fruit ; owl:equivalentClass hh:Apple .\n"
    );
    let cases: Vec<(Value, &str, StatusCode, String)> = vec![
        (
            json!({"format": "turtle", "document": KITCHEN, "iri_map": {hh("Apple"): k("Nope")}}),
            "",
            StatusCode::UNPROCESSABLE_ENTITY,
            k("Nope"),
        ),
        (
            json!({"format": "turtle", "document": KITCHEN, "iri_map": {k("Apple"): k("Fruit")}}),
            "",
            StatusCode::UNPROCESSABLE_ENTITY,
            format!("{}, which is still a class", k("Apple")),
        ),
        (
            json!({"format": "turtle", "document": KITCHEN, "iri_map": {"http://nowhere.example/X": k("Apple")}}),
            "",
            StatusCode::UNPROCESSABLE_ENTITY,
            "http://nowhere.example/X, which is neither".into(),
        ),
        (
            json!({"format": "turtle", "document": KITCHEN, "iri_map": too_many}),
            "",
            StatusCode::UNPROCESSABLE_ENTITY,
            "at most 100000".into(),
        ),
        (
            json!({"format": "turtle", "document": ambiguous, "equivalent_classes": true}),
            "",
            StatusCode::UNPROCESSABLE_ENTITY,
            hh("Apple"),
        ),
        (
            json!({"format": "n3", "document": KITCHEN}),
            "",
            StatusCode::UNPROCESSABLE_ENTITY,
            "n3".into(),
        ),
        (
            json!({"format": "turtle", "document": KITCHEN, "iri_map": {}, "extra": 1}),
            "",
            StatusCode::UNPROCESSABLE_ENTITY,
            "extra".into(),
        ),
        (
            json!({"format": "turtle", "document": KITCHEN, "equivalent_classes": false}),
            "?equivalent_classes=true",
            StatusCode::UNPROCESSABLE_ENTITY,
            "false in the body and true in the query".into(),
        ),
        // Dry runs refuse the same mappings.
        (
            json!({"format": "turtle", "document": KITCHEN, "iri_map": {hh("Apple"): k("Nope")}}),
            "?dry_run=true",
            StatusCode::UNPROCESSABLE_ENTITY,
            k("Nope"),
        ),
    ];
    for (body, query, status, needle) in cases {
        problem(upload_json(&app, query, &body).await, status, &needle).await;
        assert_eq!(stored(&app).await, before, "{needle}: nothing stored");
    }
    let twice = format!(
        "{{\"format\": \"turtle\", \"document\": {}, \"iri_map\": {{\"{a}\": \"{ka}\", \"{a}\": \"{kf}\"}}}}",
        serde_json::to_string(KITCHEN).unwrap(),
        a = hh("Apple"),
        ka = k("Apple"),
        kf = k("Fruit"),
    );
    problem(
        app.post_raw("/v1/ontologies", "application/json", twice.into_bytes())
            .await,
        StatusCode::UNPROCESSABLE_ENTITY,
        &format!("iri_map names {} twice", hh("Apple")),
    )
    .await;
    assert_eq!(stored(&app).await, before);
    problem(
        app.post_raw(
            "/v1/ontologies",
            "application/json",
            b"{\"format\": ".to_vec(),
        )
        .await,
        StatusCode::BAD_REQUEST,
        "malformed JSON",
    )
    .await;
    assert_eq!(stored(&app).await, before);
    let m = json(
        app.get(&format!("/v1/models/{apple}")).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(m["object_class"]["iri"], hh("Apple"));
}

#[tokio::test]
async fn two_models_meeting_on_one_class_are_a_409_that_stores_nothing() {
    let app = spawn().await;
    let cracker = app.add_model("grasp", "CrackerBox").await;
    let sugar = app.add_model("grasp", "SugarBox").await;
    // Another action's model does not collide with either.
    app.add_model("push", "SugarBox").await;
    app.report_many("grasp", "Apple", "SugarBox", 1, 0).await;
    let before = stored(&app).await;
    let p = problem(
        app.post_raw(
            "/v1/ontologies?equivalent_classes=true",
            "text/turtle",
            KITCHEN.as_bytes().to_vec(),
        )
        .await,
        StatusCode::CONFLICT,
        &format!("models {cracker} and {sugar}"),
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains(&k("Box")), "{p}");
    assert_eq!(stored(&app).await, before);
    assert_eq!(ontology_count(&app).await, 1);
    // The dry run reports the same conflict.
    problem(
        app.post_raw(
            "/v1/ontologies?equivalent_classes=true&dry_run=true",
            "text/turtle",
            KITCHEN.as_bytes().to_vec(),
        )
        .await,
        StatusCode::CONFLICT,
        &format!("models {cracker} and {sugar}"),
    )
    .await;
    assert_eq!(stored(&app).await, before);
}

#[tokio::test]
async fn a_dry_run_with_a_mapping_reports_carry_over_and_stores_nothing() {
    let app = spawn().await;
    let apple = app.add_model("grasp", "Apple").await;
    let mug = app.add_model("grasp", "Mug").await;
    app.report_many("grasp", "CrackerBox", "Apple", 2, 1).await;
    app.report_many("grasp", "SugarBox", "Apple", 1, 2).await;
    app.report_many("grasp", "Plate", "Mug", 1, 0).await;
    app.select(&json!({"action": "grasp", "object_class": "Banana", "seed": 1}))
        .await;
    let before = stored(&app).await;
    let plain = json(
        app.post_raw(
            "/v1/ontologies?dry_run=true",
            "text/turtle",
            KITCHEN.as_bytes().to_vec(),
        )
        .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(plain["orphaned_models"], json!([apple, mug]));
    assert_eq!(plain["orphaned_pairs"], 3);
    assert!(plain.get("iri_map").is_none());
    let preview = json(
        app.post_raw(
            "/v1/ontologies?dry_run=true&equivalent_classes=true",
            "text/turtle",
            KITCHEN.as_bytes().to_vec(),
        )
        .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(preview["dry_run"], true);
    // A JSON body may take the switch from the query as well.
    let same = json(
        upload_json(
            &app,
            "?dry_run=true&equivalent_classes=true",
            &json!({"format": "turtle", "document": KITCHEN}),
        )
        .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(same["iri_map"], preview["iri_map"]);
    // Mapped classes are still classes the new version removes.
    assert_eq!(preview["classes_removed"], plain["classes_removed"]);
    assert_eq!(
        preview["classes_removed_sample"],
        plain["classes_removed_sample"]
    );
    assert!(
        preview["classes_removed_sample"]
            .as_array()
            .unwrap()
            .contains(&json!(hh("Apple")))
    );
    let carried = &preview["iri_map"];
    assert_eq!(carried["entries"], 10, "{preview}");
    assert_eq!(carried["models_remapped"], json!([apple]));
    assert_eq!(carried["pairs_carried"], 2);
    assert_eq!(carried["outcomes_carried"], 6);
    assert_eq!(carried["pairs_merged"], 1);
    assert_eq!(carried["states_carried"], 1);
    // What the mapping leaves orphaned: Mug's model and Plate's pair.
    assert_eq!(preview["orphaned_models"], json!([mug]));
    assert_eq!(preview["orphaned_pairs"], 1);
    assert_eq!(preview["orphaned_outcomes"], 1);
    assert_eq!(preview["orphaned_states"], 0);
    assert_eq!(
        preview["needs_confirmation"], true,
        "the mapping leaves orphans"
    );
    assert_eq!(
        preview["orphans"]["class_examples"],
        json!([hh("Mug"), hh("Plate")])
    );
    assert_eq!(stored(&app).await, before, "a dry run stores nothing");
    // The mapping does not cover everything, so the upload needs the
    // confirmation; the rolled-back rehearsal and the refusal left the
    // database usable for the real one.
    let p = problem(
        app.post_raw(
            "/v1/ontologies?equivalent_classes=true",
            "text/turtle",
            KITCHEN.as_bytes().to_vec(),
        )
        .await,
        StatusCode::CONFLICT,
        "would orphan",
    )
    .await;
    assert_eq!(p["orphans"], preview["orphans"]);
    assert_eq!(
        stored(&app).await,
        before,
        "a refused upload stores nothing"
    );
    let up = json(
        app.post_raw(
            "/v1/ontologies?equivalent_classes=true&orphan=allow",
            "text/turtle",
            KITCHEN.as_bytes().to_vec(),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    assert_eq!(up["iri_map_applied"]["pairs_carried"], 2);
}

#[tokio::test]
async fn a_source_known_only_from_stored_experience_may_be_mapped() {
    let app = spawn().await;
    // Pear has no kitchen class: its experience is orphaned by the first
    // upload (confirmed) and carried by the second, whose active version
    // lacks it; a mapping that carries everything needs no confirmation.
    app.add_model("grasp", "Apple").await;
    app.report_many("grasp", "Pear", "Apple", 2, 0).await;
    json(
        app.post_raw(
            "/v1/ontologies?equivalent_classes=true&orphan=allow",
            "text/turtle",
            KITCHEN.as_bytes().to_vec(),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    let with_pear = format!("{KITCHEN}\n:Pear a owl:Class ; rdfs:subClassOf :Fruit .\n");
    let up = json(
        upload_json(
            &app,
            "",
            &json!({"format": "turtle", "document": with_pear, "iri_map": {hh("Pear"): k("Pear")}}),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    assert_eq!(up["iri_map_applied"]["pairs_carried"], 1, "{up}");
    let c = json(
        app.get(&format!("/v1/clusters/{}?action=grasp", enc(&k("Pear"))))
            .await,
        StatusCode::OK,
    )
    .await;
    assert!(c.to_string().contains("\"successes\":2"), "{c}");
}

#[tokio::test]
async fn a_late_outcome_counts_under_the_carried_iri_after_a_restart() {
    let app = spawn().await;
    let apple = app.add_model("grasp", "Apple").await;
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Banana", "seed": 1}))
        .await;
    assert_eq!(s["model"]["id"], apple);
    json(
        app.post_raw(
            "/v1/ontologies?equivalent_classes=true",
            "text/turtle",
            KITCHEN.as_bytes().to_vec(),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    // The catalog a restarted process loads has the active version's map.
    let app = app.restart().await;
    let late = app
        .report(&json!({"selection_id": s["selection_id"], "success": false}))
        .await;
    assert_eq!(late["pair"]["object_class"]["iri"], k("Banana"), "{late}");
    assert_eq!(late["pair"]["failures"], 1);
    let again = app
        .select(&json!({"action": "grasp", "object_class": k("Banana"), "seed": 2}))
        .await;
    assert_eq!(counts(&candidate(&again, apple)), (0, 1));
    assert_eq!(again["t"], 2);
}
