//! The per-action selection policy (issue 12): set with the action, used and
//! recorded by every selection.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{TestApp, json, problem, spawn};

fn candidate<'a>(s: &'a Value, name: &str) -> &'a Value {
    s["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["object_class"]["name"] == name)
        .unwrap_or_else(|| panic!("{name} is a candidate in {s}"))
}

/// The lock-in case of issue 12 on the household ontology: for Orange the
/// cluster is its ancestors Fruit (s = 0.889) and Food (s = 0.75), with
/// models on both; Fruit's is the worse one.
async fn fruit_and_food(app: &TestApp) -> (i64, i64) {
    (
        app.add_model("grasp", "Fruit").await,
        app.add_model("grasp", "Food").await,
    )
}

#[tokio::test]
async fn the_policy_is_stored_with_the_action_and_defaults_to_paper() {
    let app = spawn().await;
    let unset = json(app.get("/v1/actions/grasp").await, StatusCode::OK).await;
    assert_eq!(unset["policy"], "paper");
    assert!(unset.get("similarity_weight").is_none(), "{unset}");

    let put = json(
        app.put_json(
            "/v1/actions/grasp",
            &json!({"tau": 0.7, "policy": "thompson", "similarity_weight": 1.5}),
        )
        .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(put["policy"], "thompson");
    assert_eq!(put["similarity_weight"], 1.5);
    assert_eq!(put["tau"], 0.7);
    let got = json(app.get("/v1/actions/grasp").await, StatusCode::OK).await;
    assert_eq!(got, put);

    // Without a weight, thompson takes the documented default.
    let default_w = json(
        app.put_json("/v1/actions/stow", &json!({"policy": "thompson"}))
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(default_w["similarity_weight"], 0.5);
    let zero = json(
        app.put_json(
            "/v1/actions/pour",
            &json!({"policy": "thompson", "similarity_weight": 0}),
        )
        .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(zero["similarity_weight"], 0.0);

    let list = json(app.get("/v1/actions").await, StatusCode::OK).await;
    let policies: Vec<(&str, &str, Option<f64>)> = list["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| {
            (
                a["action"].as_str().unwrap(),
                a["policy"].as_str().unwrap(),
                a["similarity_weight"].as_f64(),
            )
        })
        .collect();
    assert_eq!(
        policies,
        [
            ("grasp", "thompson", Some(1.5)),
            ("pour", "thompson", Some(0.0)),
            ("stow", "thompson", Some(0.5)),
        ]
    );

    // A PUT without a policy replaces it with the default, like every field.
    let reset = json(
        app.put_json("/v1/actions/grasp", &json!({})).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(reset["policy"], "paper");
    assert!(reset.get("similarity_weight").is_none(), "{reset}");

    // And it survives a restart (it is stored, not only in the catalog).
    let app = app.restart().await;
    let stow = json(app.get("/v1/actions/stow").await, StatusCode::OK).await;
    assert_eq!(stow, default_w);
}

#[tokio::test]
async fn an_invalid_policy_is_a_422_naming_the_field_and_nothing_changes() {
    let app = spawn().await;
    let before = json(
        app.put_json(
            "/v1/actions/grasp",
            &json!({"policy": "thompson", "similarity_weight": 2}),
        )
        .await,
        StatusCode::OK,
    )
    .await;
    for (body, needle) in [
        (
            json!({"policy": "thompson", "similarity_weight": 10.5}),
            "similarity_weight must be a number between 0 and 10, got 10.5",
        ),
        (
            json!({"policy": "thompson", "similarity_weight": -0.1}),
            "similarity_weight must be a number between 0 and 10",
        ),
        (
            json!({"policy": "paper", "similarity_weight": 1}),
            "similarity_weight applies only to the 'thompson' policy",
        ),
        (
            json!({"similarity_weight": 1}),
            "similarity_weight applies only to the 'thompson' policy",
        ),
        (json!({"policy": "ucb"}), "unknown policy 'ucb'"),
        (
            json!({"policy": "thompson:w=1"}),
            "use 'paper' or 'thompson'",
        ),
        (json!({"policy": "Thompson"}), "unknown policy 'Thompson'"),
    ] {
        problem(
            app.put_json("/v1/actions/grasp", &body).await,
            StatusCode::UNPROCESSABLE_ENTITY,
            needle,
        )
        .await;
    }
    // A weight of the wrong type is refused by the body's shape.
    let r = app
        .put_json(
            "/v1/actions/grasp",
            &json!({"policy": "thompson", "similarity_weight": "high"}),
        )
        .await;
    assert!(r.status().is_client_error(), "{}", r.status());
    let after = json(app.get("/v1/actions/grasp").await, StatusCode::OK).await;
    assert_eq!(after, before, "a refused PUT changes nothing");
}

#[tokio::test]
async fn a_thompson_selection_shows_its_draws_and_leaves_p_t_alone() {
    let app = spawn().await;
    let (fruit, food) = fruit_and_food(&app).await;
    // Some evidence first, so that the posteriors differ.
    for (model, success) in [("Fruit", false), ("Food", true), ("Food", true)] {
        app.report(&json!({"action": "grasp", "object_class": "Orange", "model_class": model, "success": success}),
        )
        .await;
    }
    // Two paper selections move P_t away from uniform.
    let mut last = Value::Null;
    for seed in [1, 2] {
        last = app
            .select(&json!({"action": "grasp", "object_class": "Orange", "seed": seed}))
            .await;
        assert_eq!(last["policy"], "paper");
        assert!(last.get("similarity_weight").is_none());
        for c in last["candidates"].as_array().unwrap() {
            assert!(c.get("theta").is_none() && c.get("score").is_none(), "{c}");
        }
    }
    assert_eq!(last["t"], 2);
    let p_t = |s: &Value, name: &str| candidate(s, name)["posterior"].as_f64().unwrap();
    let stored = (p_t(&last, "Fruit"), p_t(&last, "Food"));

    json(
        app.put_json(
            "/v1/actions/grasp",
            &json!({"policy": "thompson", "similarity_weight": 2}),
        )
        .await,
        StatusCode::OK,
    )
    .await;
    let mut chosen = Vec::new();
    for seed in 0..40 {
        let s = app
            .select(&json!({"action": "grasp", "object_class": "Orange", "seed": seed}))
            .await;
        assert_eq!(s["decision"], "generalised");
        assert_eq!(s["policy"], "thompson");
        assert_eq!(s["similarity_weight"], 2.0);
        assert_eq!(s["t"], 2, "thompson applies no update: {s}");
        let why = s["explanation"].as_str().unwrap();
        assert!(why.contains("Thompson draw θ"), "{why}");
        assert!(!why.contains("P_t"), "{why}");
        let mut best = (f64::NEG_INFINITY, -1);
        for (name, id) in [("Fruit", fruit), ("Food", food)] {
            let c = candidate(&s, name);
            let theta = c["theta"].as_f64().unwrap();
            let score = c["score"].as_f64().unwrap();
            let sim = c["similarity"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&theta), "{c}");
            assert!((score - theta * sim.powi(2)).abs() < 1e-12, "{c}");
            assert_eq!(c["prior"], c["posterior"], "P_t shown as stored: {c}");
            assert_eq!(c["p_success"], c["mean"], "no |B| estimate: {c}");
            if score > best.0 {
                best = (score, id);
            }
            assert_eq!(c["chosen"], json!(s["model"]["id"] == id));
        }
        assert_eq!(s["model"]["id"], best.1, "the argmax of the scores");
        assert_eq!((p_t(&s, "Fruit"), p_t(&s, "Food")), stored);
        chosen.push(best.1);

        // Stored as answered, and listed with its policy.
        let id = s["selection_id"].as_i64().unwrap();
        let again = json(
            app.get(&format!("/v1/selections/{id}")).await,
            StatusCode::OK,
        )
        .await;
        assert_eq!(again, s);
    }
    // Posteriors Beta(2, 3) and Beta(4, 2): both get chosen over 40 draws.
    assert!(
        chosen.contains(&fruit) && chosen.contains(&food),
        "{chosen:?}"
    );
    let list = json(
        app.get("/v1/selections?object_class=Orange&limit=1000")
            .await,
        StatusCode::OK,
    )
    .await;
    let policies: Vec<&str> = list["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["policy"].as_str().unwrap())
        .collect();
    assert_eq!(policies.len(), 42);
    assert_eq!(&policies[..2], ["paper", "paper"]);
    assert!(
        policies[2..].iter().all(|p| *p == "thompson:w=2"),
        "{policies:?}"
    );

    // Back to paper: Eq. 1 resumes from the P_t the paper selections left.
    json(
        app.put_json("/v1/actions/grasp", &json!({})).await,
        StatusCode::OK,
    )
    .await;
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Orange", "seed": 3}))
        .await;
    assert_eq!(s["policy"], "paper");
    assert_eq!(s["t"], 3);
    let prior = |name: &str| candidate(&s, name)["prior"].as_f64().unwrap();
    assert_eq!((prior("Fruit"), prior("Food")), stored);
}

#[tokio::test]
async fn an_own_model_selection_records_the_actions_policy() {
    let app = spawn().await;
    app.add_model("grasp", "Orange").await;
    json(
        app.put_json("/v1/actions/grasp", &json!({"policy": "thompson"}))
            .await,
        StatusCode::OK,
    )
    .await;
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Orange"}))
        .await;
    assert_eq!(s["decision"], "own_model");
    assert_eq!(s["policy"], "thompson");
    assert_eq!(s["similarity_weight"], 0.5);
}

/// Issue 12's lock-in case over HTTP: the better model (Food, p = 0.8) is
/// less similar to Orange than the worse one (Fruit, p = 0.5). A robot
/// reports outcomes drawn from those probabilities; under `thompson` (the
/// default weight 0.5) it ends up choosing Food in at least 90 of its last
/// 100 of 1000 trials.
///
/// Deterministic: the test's RNG is seeded, and so is every selection (its
/// seed is drawn from the test's RNG), so a run is one fixed trajectory and
/// cannot flake. The counts were chosen so that the criterion holds for
/// nearly every trajectory, not only this one. Simulating the same process
/// (the library's `thompson` on the same posteriors, weight and
/// similarities) with other seeds, 7 of 10,000 trajectories of 1000 trials
/// fell below 90 of the last 100 (0.07%); with 300 trials, 345 of 20,000
/// fell below 45 of the last 50 (1.7%), too many to call negligible: a
/// trajectory on which Food starts with bad luck needs hundreds of trials
/// to recover. README, "Policies", has the figures.
#[tokio::test]
async fn under_thompson_a_robot_ends_up_choosing_the_better_model() {
    let app = spawn().await;
    let (fruit, food) = fruit_and_food(&app).await;
    let put = json(
        app.put_json("/v1/actions/grasp", &json!({"policy": "thompson"}))
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(put["similarity_weight"], 0.5);
    let first = app
        .select(&json!({"action": "grasp", "object_class": "Orange", "seed": 0, "robot_id": "r1"}))
        .await;
    assert!(
        candidate(&first, "Fruit")["similarity"].as_f64().unwrap()
            > candidate(&first, "Food")["similarity"].as_f64().unwrap(),
        "the worse model is the more similar one: {first}"
    );

    let truth = |model: i64| if model == food { 0.8 } else { 0.5 };
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let (trials, last) = (1000, 100);
    let (mut better_late, mut failures) = (0, 0);
    for trial in 0..trials {
        let s = app
            .select(&json!({
                "action": "grasp",
                "object_class": "Orange",
                "robot_id": "r1",
                "seed": rng.random::<u64>(),
            }))
            .await;
        let model = s["model"]["id"].as_i64().unwrap();
        assert!(model == food || model == fruit, "{s}");
        let success = rng.random::<f64>() < truth(model);
        failures += u32::from(!success);
        app.report(&json!({"selection_id": s["selection_id"], "success": success}))
            .await;
        if trial >= trials - last {
            better_late += u32::from(model == food);
        }
    }
    assert!(
        better_late >= 90,
        "the better model in only {better_late} of the last {last} trials"
    );
    // The oracle fails 200 times in 1000 trials, always-Fruit 500.
    assert!(failures < 350, "{failures} failures");
}
