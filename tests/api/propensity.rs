//! Issue 20: every selection records its propensity, the probability that
//! its policy makes the choice it made, with the method that obtained it;
//! the answer, the stored document and the listing show both.

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{TestApp, json, spawn};

fn named<'a>(s: &'a Value, name: &str) -> &'a Value {
    s["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["object_class"]["name"] == name)
        .unwrap_or_else(|| panic!("{name} is a candidate in {s}"))
}

/// Orange's cluster on the household ontology: Fruit (s = 0.889) and Food
/// (s = 0.75), both with a model, and some evidence so that they differ.
async fn orange_with_evidence(app: &TestApp) {
    app.add_model("grasp", "Fruit").await;
    app.add_model("grasp", "Food").await;
    for (model, success) in [("Fruit", false), ("Food", true), ("Food", true)] {
        app.report(&json!({"action": "grasp", "object_class": "Orange",
            "model_class": model, "success": success}))
            .await;
    }
}

/// Under `thompson` nothing a selection does changes the next one's inputs
/// (no P_t update, no outcome here), so 400 seeded selections are 400 draws
/// of one choice: the frequency of Food matches the propensity every one of
/// them reports for it, and each reports exactly 1 − that for Fruit.
#[tokio::test]
async fn thompson_propensities_are_exact_and_match_the_choices_made() {
    let app = spawn().await;
    orange_with_evidence(&app).await;
    json(
        app.put_json(
            "/v1/actions/grasp",
            &json!({"policy": "thompson", "similarity_weight": 1}),
        )
        .await,
        StatusCode::OK,
    )
    .await;
    let n = 400;
    let mut food = 0;
    let mut p_food: Option<f64> = None;
    for seed in 0..n {
        let s = app
            .select(&json!({"action": "grasp", "object_class": "Orange", "seed": seed}))
            .await;
        assert_eq!(s["propensity_method"], "exact", "{s}");
        let p = s["propensity"].as_f64().unwrap();
        assert!(p > 0.0 && p < 1.0, "{s}");
        let chose_food = named(&s, "Food")["chosen"] == true;
        let as_food = if chose_food { p } else { 1.0 - p };
        match p_food {
            None => p_food = Some(as_food),
            Some(q) => assert!((q - as_food).abs() < 1e-9, "{q} vs {as_food}"),
        }
        food += u32::from(chose_food);
        if seed < 3 {
            let id = s["selection_id"].as_i64().unwrap();
            let again = json(
                app.get(&format!("/v1/selections/{id}")).await,
                StatusCode::OK,
            )
            .await;
            assert_eq!(again, s, "stored as answered");
        }
    }
    let p = p_food.unwrap();
    let f = f64::from(food) / f64::from(n);
    // Beta(4, 2) · 0.75 against Beta(2, 3) · 0.889: about 0.78.
    assert!(
        (f - p).abs() <= 4.5 * (p * (1.0 - p) / f64::from(n)).sqrt(),
        "frequency {f} against propensity {p}"
    );
    let list = json(
        app.get("/v1/selections?object_class=Orange&limit=5").await,
        StatusCode::OK,
    )
    .await;
    for item in list["items"].as_array().unwrap() {
        assert_eq!(item["propensity_method"], "exact", "{item}");
        let q = item["propensity"].as_f64().unwrap();
        assert!(
            (q - p).abs() < 1e-9 || (q - (1.0 - p)).abs() < 1e-9,
            "{item}"
        );
    }
}

#[tokio::test]
async fn paper_propensities_are_estimated_with_several_samples_and_exact_with_one() {
    let app = spawn().await;
    orange_with_evidence(&app).await;
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Orange", "seed": 4}))
        .await;
    assert_eq!(s["policy"], "paper");
    assert_eq!(s["propensity_method"], "estimated:normal", "{s}");
    let p = s["propensity"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&p), "{s}");

    json(
        app.put_json("/v1/actions/grasp", &json!({"samples": 1}))
            .await,
        StatusCode::OK,
    )
    .await;
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Orange", "seed": 4}))
        .await;
    assert_eq!(s["propensity_method"], "exact", "{s}");
}

#[tokio::test]
async fn a_choice_without_alternatives_is_certain() {
    let app = spawn().await;
    app.add_model("grasp", "Orange").await;
    app.add_model("grasp", "Apple").await;
    let own = app
        .select(&json!({"action": "grasp", "object_class": "Orange"}))
        .await;
    assert_eq!(own["decision"], "own_model");
    assert_eq!(
        (&own["propensity"], &own["propensity_method"]),
        (&json!(1.0), &json!("exact"))
    );
    // Pear's cluster holds Apple alone (Orange has a model but is excluded).
    let single = app
        .select(&json!({"action": "grasp", "object_class": "Pear", "exclude": ["Orange"]}))
        .await;
    assert_eq!(single["decision"], "generalised", "{single}");
    assert_eq!(single["propensity"], 1.0, "{single}");
    let none = app
        .select(&json!({"action": "grasp", "object_class": "WineGlass"}))
        .await;
    assert_eq!(none["decision"], "none");
    assert_eq!(
        (&none["propensity"], &none["propensity_method"]),
        (&json!(1.0), &json!("exact"))
    );
    let list = json(app.get("/v1/selections").await, StatusCode::OK).await;
    for item in list["items"].as_array().unwrap() {
        assert_eq!(
            (&item["propensity"], &item["propensity_method"]),
            (&json!(1.0), &json!("exact")),
            "{item}"
        );
    }
}
