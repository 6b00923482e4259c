//! Replays Table II of the paper for the test objects with |C_o| = 1: after
//! each object's reported successes out of 10 with its only candidate,
//! `/v1/suitability` names the table's o* (or null for its '/').

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{TestApp, json, shared_ontology, spawn};

/// Models learned in the experiments (Table I), for both actions.
const TRAINING: [&str; 5] = ["Apple", "ChipsCan", "SugarBox", "Mug", "TennisBall"];

/// (object, N+ out of 10, o* or None for '/'), per action.
const GRASP: [(&str, u32, Option<&str>); 6] = [
    ("Banana", 4, None),
    ("Orange", 7, Some("Apple")),
    ("Strawberry", 9, Some("Apple")),
    ("WineGlass", 8, Some("Mug")),
    ("Baseball", 8, Some("TennisBall")),
    ("Racquetball", 7, Some("TennisBall")),
];
const STOW: [(&str, u32, Option<&str>); 6] = [
    ("Banana", 9, Some("Apple")),
    ("Orange", 10, Some("Apple")),
    ("Strawberry", 7, Some("Apple")),
    ("WineGlass", 1, None),
    ("Baseball", 10, Some("TennisBall")),
    ("Racquetball", 9, Some("TennisBall")),
];

/// The only candidate of each test object (the sibling with a model).
fn only_candidate(object: &str) -> &'static str {
    match object {
        "Banana" | "Orange" | "Strawberry" => "Apple",
        "WineGlass" => "Mug",
        _ => "TennisBall",
    }
}

async fn replay(app: &TestApp, action: &str, table: &[(&str, u32, Option<&str>)]) {
    for &(object, successes, _) in table {
        let cluster = json(
            app.get(&format!("/v1/clusters/{object}?action={action}"))
                .await,
            StatusCode::OK,
        )
        .await;
        let names: Vec<&str> = cluster["candidates"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["object_class"]["name"].as_str().unwrap())
            .collect();
        assert_eq!(names, [only_candidate(object)], "|C_o| = 1 for {object}");

        for trial in 0..10u32 {
            let sel = app.select(&json!({"action": action, "object_class": object, "robot_id": "lucy", "seed": trial}),).await;
            assert_eq!(sel["decision"], "generalised");
            assert_eq!(sel["model"]["object_class"]["name"], only_candidate(object));
            // Paper: with |C_o| = 1 the posterior of the only candidate is always 1.
            assert_eq!(sel["candidates"][0]["posterior"], 1.0);
            // Successes and failures interleaved, as a robot would see them.
            let success = (trial * successes) / 10 != ((trial + 1) * successes) / 10;
            app.report(&json!({"selection_id": sel["selection_id"], "success": success, "robot_id": "lucy"}),).await;
        }
    }
}

async fn check(app: &TestApp, action: &str, table: &[(&str, u32, Option<&str>)]) {
    let all = json(
        app.get(&format!("/v1/suitability?action={action}")).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(all["tau"], 0.6);
    assert_eq!(all["objects"].as_array().unwrap().len(), table.len());
    for &(object, successes, best) in table {
        let one = json(
            app.get(&format!(
                "/v1/suitability?action={action}&object_class={object}"
            ))
            .await,
            StatusCode::OK,
        )
        .await;
        let o = &one["objects"][0];
        let listed = all["objects"]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x["object_class"]["name"] == object)
            .unwrap_or_else(|| panic!("{object} in the full view"));
        assert_eq!(o, listed);
        let c = &o["candidates"][0];
        assert_eq!(c["successes"], successes, "{action} {object}");
        assert_eq!(c["failures"], 10 - successes);
        assert_eq!(o["t"], 10);
        let expected = best.map_or(Value::Null, Value::from);
        assert_eq!(
            o["best"]["name"], expected,
            "{action} {object}: o* of Table II; {o}"
        );
        assert_eq!(o["generalises"], best.is_some());
        // Fewer than 7 of 10 do not generalise, but a new model is only asked
        // for once the mean failure (2 + N-) / 14 reaches 0.6, at 7 failures:
        // of Table II's objects, only the wine glass in stowing.
        let needs = successes <= 3;
        assert_eq!(o["new_model_needed"], needs, "{action} {object}");
    }
}

async fn table_ii(app: &TestApp) {
    for action in ["grasp", "stow"] {
        for class in TRAINING {
            app.register(action, class).await;
        }
    }
    replay(app, "grasp", &GRASP).await;
    replay(app, "stow", &STOW).await;
    check(app, "grasp", &GRASP).await;
    check(app, "stow", &STOW).await;
}

#[tokio::test]
async fn table_ii_on_the_apartment_ontology() {
    let Some(path) = shared_ontology("apartment-2021-02.owl") else {
        return;
    };
    let app = spawn().await;
    let up = json(
        app.post_raw(
            "/v1/ontologies",
            "application/rdf+xml",
            std::fs::read(path).unwrap(),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    let apple = json(app.get("/v1/classes/Apple").await, StatusCode::OK).await;
    assert_eq!(apple["iri"], "http://apartment.owl#Apple");
    assert!(up["classes"].as_u64().unwrap() > 10);
    table_ii(&app).await;
}

#[tokio::test]
async fn table_ii_on_the_household_ontology() {
    let app = spawn().await;
    table_ii(&app).await;
}
