//! Read-only dashboards: suitability and robots.

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{HH, TestApp, json, problem, spawn};
use crate::heuristics::SMALL;

/// A seeded `grasp` selection of `object` by `robot`.
async fn select_by(app: &TestApp, object: &str, robot: &str, seed: u64) -> Value {
    let body = json!({"action": "grasp", "object_class": object, "robot_id": robot, "seed": seed});
    app.select(&body).await
}

async fn outcome(app: &TestApp, selection: &Value, success: bool, robot: &str) -> Value {
    let body =
        json!({"selection_id": selection["selection_id"], "success": success, "robot_id": robot});
    app.report(&body).await
}

fn object<'a>(s: &'a Value, name: &str) -> &'a Value {
    s["objects"]
        .as_array()
        .expect("objects")
        .iter()
        .find(|o| o["object_class"]["name"] == name)
        .unwrap_or_else(|| panic!("{name} in {s}"))
}

/// Everything a read could conceivably change, as the API shows it.
async fn dump(app: &TestApp) -> Vec<Value> {
    let mut out = Vec::new();
    for path in [
        "/v1/outcomes?limit=1000",
        "/v1/selections?limit=1000",
        "/v1/selections?pending=true&limit=1000",
        "/v1/suitability?action=grasp",
        "/v1/suitability?action=grasp&object_class=CrackerBox",
        "/v1/robots",
        "/v1/models?limit=1000",
        "/v1/heuristics/generalisation?action=grasp&model_class=SugarBox",
        "/v1/heuristics/specification?action=grasp&object_class=CrackerBox",
    ] {
        out.push(json(app.get(path).await, StatusCode::OK).await);
    }
    let export = app.get("/v1/export?format=jsonl").await;
    assert_eq!(export.status(), StatusCode::OK);
    out.push(Value::String(export.text().await.unwrap()));
    out
}

#[tokio::test]
async fn suitability_shows_exact_means_and_the_stored_prior() {
    let app = spawn().await;
    app.register("grasp", "SugarBox").await;
    app.register("grasp", "ChipsCan").await;
    app.register("grasp", "Apple").await;

    let empty = json(
        app.get("/v1/suitability?action=grasp").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(empty["objects"], json!([]));
    assert_eq!(empty["tau"], 0.6);
    assert_eq!(empty["mode"], "default");

    let mut last = Value::Null;
    for seed in 1..=4 {
        last = select_by(&app, "CrackerBox", "robot-a", seed).await;
        assert_eq!(last["decision"], "generalised");
        outcome(&app, &last, seed % 2 == 0, "robot-a").await;
    }
    // Outcomes of Apple's own model put Apple on the dashboard too.
    app.report_many("grasp", "Apple", "Apple", 3, 1).await;

    let s = json(
        app.get("/v1/suitability?action=grasp").await,
        StatusCode::OK,
    )
    .await;
    let names: Vec<&str> = s["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["object_class"]["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["Apple", "CrackerBox"], "by IRI");
    assert_eq!(s["unresolved"], json!([]));

    let cb = object(&s, "CrackerBox");
    assert_eq!(cb["t"], 4);
    assert_eq!(cb["own_model"], Value::Null);
    let cands = cb["candidates"].as_array().unwrap();
    assert_eq!(cands.len(), 2);
    let mut prior_sum = 0.0;
    for c in cands {
        let (n_s, n_f) = (
            c["successes"].as_f64().unwrap(),
            c["failures"].as_f64().unwrap(),
        );
        // Paper Eq. 3: Beta(alpha0 + N+ - 1, beta0 + N- - 1).
        let mean = (2.0 + n_s) / (4.0 + n_s + n_f);
        assert!(
            (c["p_success"].as_f64().unwrap() - mean).abs() < 1e-12,
            "{c}"
        );
        assert_eq!(c["p_success"], c["mean"]);
        assert_eq!(c["relation"], "sibling");
        // P_t here is the P_{t+1} the last selection stored.
        let sel = last["candidates"]
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x["object_class"] == c["object_class"])
            .unwrap();
        assert!((c["prior"].as_f64().unwrap() - sel["posterior"].as_f64().unwrap()).abs() < 1e-12);
        prior_sum += c["prior"].as_f64().unwrap();
    }
    assert!((prior_sum - 1.0).abs() < 1e-12);
    let total: u64 = cands
        .iter()
        .map(|c| c["successes"].as_u64().unwrap() + c["failures"].as_u64().unwrap())
        .sum();
    assert_eq!(total, 4);

    let apple = object(&s, "Apple");
    assert!(apple["own_model"].is_i64());
    assert_eq!(apple["new_model_needed"], false);
    assert_eq!(apple["new_model_reason"], "own_model");

    // One object, by IRI; an object without experience is shown at t = 0
    // with the uniform P_0.
    let one = json(
        app.get(&format!(
            "/v1/suitability?action=grasp&object_class={}",
            crate::helpers::enc(&format!("{HH}CrackerBox"))
        ))
        .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(one["objects"].as_array().unwrap().len(), 1);
    assert_eq!(&one["objects"][0], cb);
    let fresh = json(
        app.get("/v1/suitability?action=grasp&object_class=TomatoCan")
            .await,
        StatusCode::OK,
    )
    .await;
    let tc = &fresh["objects"][0];
    assert_eq!(tc["t"], 0);
    assert_eq!(tc["generalises"], false);
    assert_eq!(tc["best"], Value::Null);
    assert_eq!(tc["new_model_needed"], false);
    assert_eq!(tc["new_model_reason"], Value::Null);
    for c in tc["candidates"].as_array().unwrap() {
        assert_eq!(c["prior"], 0.5);
    }
    let none = json(
        app.get("/v1/suitability?action=grasp&object_class=ToyCar")
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(none["objects"][0]["new_model_reason"], "empty_cluster");
    assert_eq!(none["objects"][0]["new_model_needed"], true);
}

#[tokio::test]
async fn best_is_the_highest_mean_at_or_above_tau() {
    let app = spawn().await;
    app.register("grasp", "SugarBox").await;
    app.register("grasp", "ChipsCan").await;
    let path = "/v1/suitability?action=grasp&object_class=Pitcher";
    app.report_many("grasp", "Pitcher", "SugarBox", 7, 3).await;
    let s = json(app.get(path).await, StatusCode::OK).await;
    let p = &s["objects"][0];
    assert_eq!(p["generalises"], true);
    assert_eq!(p["best"]["name"], "SugarBox");
    app.report_many("grasp", "Pitcher", "ChipsCan", 9, 1).await;
    let s = json(app.get(path).await, StatusCode::OK).await;
    assert_eq!(s["objects"][0]["best"]["name"], "ChipsCan");
    // Both fail from now on: first ChipsCan drops below tau, then both.
    app.report_many("grasp", "Pitcher", "ChipsCan", 0, 6).await;
    let s = json(app.get(path).await, StatusCode::OK).await;
    assert_eq!(s["objects"][0]["best"]["name"], "SugarBox");
    // 7 of 11 is exactly tau (9/15 = 0.6) and still counts; 7 of 12 does not.
    app.report_many("grasp", "Pitcher", "SugarBox", 0, 1).await;
    let s = json(app.get(path).await, StatusCode::OK).await;
    assert_eq!(s["objects"][0]["best"]["name"], "SugarBox");
    app.report_many("grasp", "Pitcher", "SugarBox", 0, 1).await;
    let s = json(app.get(path).await, StatusCode::OK).await;
    assert_eq!(s["objects"][0]["best"], Value::Null);
    assert_eq!(s["objects"][0]["generalises"], false);

    // Without an action: every group (brief E point 2; this was a 400).
    let every = json(app.get("/v1/suitability").await, StatusCode::OK).await;
    assert_eq!(every["items"][0]["objects"], s["objects"]);
    problem(
        app.get("/v1/suitability?action=grasp&object_class=Aple")
            .await,
        StatusCode::NOT_FOUND,
        "Aple",
    )
    .await;
    problem(
        app.get("/v1/suitability?action=grasp&mode=%20x").await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "mode",
    )
    .await;
}

#[tokio::test]
async fn read_endpoints_never_change_state() {
    let app = spawn().await;
    app.register("grasp", "SugarBox").await;
    app.register("grasp", "ChipsCan").await;
    for seed in 0..3 {
        let s = select_by(&app, "CrackerBox", "robot-a", seed).await;
        if seed < 2 {
            outcome(&app, &s, seed == 0, "robot-a").await;
        }
    }
    app.report_many("grasp", "CrackerBox", "SugarBox", 2, 1)
        .await;

    let before = dump(&app).await;
    for _ in 0..3 {
        let again = dump(&app).await;
        assert_eq!(before, again);
    }
    let after = dump(&app).await;
    assert_eq!(before, after);
    assert_eq!(object(&before[3], "CrackerBox")["t"], 3);

    // The next selection continues from the P_t the reads left alone.
    let stored = &object(&after[3], "CrackerBox")["candidates"];
    let next = select_by(&app, "CrackerBox", "robot-a", 99).await;
    assert_eq!(next["t"], 4);
    for c in next["candidates"].as_array().unwrap() {
        let shown = stored
            .as_array()
            .unwrap()
            .iter()
            .find(|x| x["object_class"] == c["object_class"])
            .unwrap();
        assert!((shown["prior"].as_f64().unwrap() - c["prior"].as_f64().unwrap()).abs() < 1e-12);
    }
}

#[tokio::test]
async fn experience_for_classes_outside_the_ontology_is_listed_as_unresolved() {
    let app = spawn().await;
    app.register("grasp", "Apple").await;
    app.report_many("grasp", "Banana", "Apple", 1, 0).await;
    // Orphaning Apple's model and Banana's experience is the point here.
    json(
        app.post_raw(
            "/v1/ontologies?orphan=allow",
            "text/turtle",
            SMALL.as_bytes().to_vec(),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    let s = json(
        app.get("/v1/suitability?action=grasp").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(s["objects"], json!([]));
    assert_eq!(s["unresolved"], json!([format!("{HH}Banana")]));
}

#[tokio::test]
async fn robots_are_counted_from_the_audit_log() {
    let app = spawn().await;
    assert_eq!(
        json(app.get("/v1/robots").await, StatusCode::OK).await,
        json!({"items": [], "next_cursor": null})
    );
    app.register("grasp", "Apple").await;
    let a1 = select_by(&app, "Banana", "robot-a", 1).await;
    let a2 = select_by(&app, "Banana", "robot-a", 2).await;
    let c1 = select_by(&app, "Banana", "robot-c", 3).await;
    outcome(&app, &a1, true, "robot-a").await;
    // An outcome for another robot's selection is refused; robot-b then
    // reports one of its own, for a pair named directly.
    problem(
        app.post_json(
            "/v1/outcomes",
            &json!({"selection_id": a2["selection_id"], "success": false, "robot_id": "robot-b"}),
        )
        .await,
        StatusCode::CONFLICT,
        "made for robot 'robot-a'",
    )
    .await;
    let direct = json!({"action": "grasp", "object_class": "Banana", "model_class": "Apple", "success": false, "robot_id": "robot-b"});
    app.report(&direct).await;
    app.report_many("grasp", "Orange", "Apple", 2, 1).await; // robot-0, robot-1, robot-0
    let anonymous = json!({"action": "grasp", "object_class": "Orange", "model_class": "Apple", "success": true});
    app.report(&anonymous).await;

    let r = json(app.get("/v1/robots").await, StatusCode::OK).await["items"].clone();
    let ids: Vec<&str> = r
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["robot_id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, ["robot-0", "robot-1", "robot-a", "robot-b", "robot-c"]);
    let get = |id: &str| {
        r.as_array()
            .unwrap()
            .iter()
            .find(|x| x["robot_id"] == id)
            .unwrap()
            .clone()
    };
    let a = get("robot-a");
    assert_eq!(
        (a["selections"].as_i64(), a["outcomes"].as_i64()),
        (Some(2), Some(1))
    );
    assert_eq!(
        (a["successes"].as_i64(), a["failures"].as_i64()),
        (Some(1), Some(0))
    );
    let b = get("robot-b");
    assert_eq!(
        (
            b["selections"].as_i64(),
            b["outcomes"].as_i64(),
            b["failures"].as_i64()
        ),
        (Some(0), Some(1), Some(1))
    );
    let c = get("robot-c");
    assert_eq!(
        (c["selections"].as_i64(), c["outcomes"].as_i64()),
        (Some(1), Some(0))
    );
    assert_eq!(c["last_seen"], c1["created_at"]);
    let zero = get("robot-0");
    assert_eq!(
        (
            zero["outcomes"].as_i64(),
            zero["successes"].as_i64(),
            zero["failures"].as_i64()
        ),
        (Some(2), Some(1), Some(1))
    );
    for x in r.as_array().unwrap() {
        let seen = x["last_seen"].as_str().unwrap();
        assert!(seen.ends_with('Z') && seen.contains('T'), "{seen}");
    }
    // robot-b's last activity is its outcome, after robot-a's selections.
    assert!(b["last_seen"].as_str().unwrap() >= a2["created_at"].as_str().unwrap());
}

#[tokio::test]
async fn robots_are_paged_by_cursor_without_counting_a_robot_twice() {
    let app = spawn().await;
    app.register("grasp", "Apple").await;
    for (i, robot) in ["r-e", "r-a", "r-d", "r-b", "r-c", "r-a"]
        .iter()
        .enumerate()
    {
        select_by(&app, "Banana", robot, i as u64).await;
    }
    let mut seen = Vec::new();
    let mut cursor: Option<String> = None;
    let mut pages = 0;
    loop {
        let url = match &cursor {
            None => "/v1/robots?limit=2".to_string(),
            Some(c) => format!("/v1/robots?limit=2&cursor={c}"),
        };
        let page = json(app.get(&url).await, StatusCode::OK).await;
        pages += 1;
        let items = page["items"].as_array().unwrap();
        assert!(items.len() <= 2, "{page}");
        for x in items {
            seen.push((
                x["robot_id"].as_str().unwrap().to_string(),
                x["selections"].as_i64().unwrap(),
            ));
        }
        match page["next_cursor"].as_str() {
            Some(c) => cursor = Some(c.to_string()),
            None => break,
        }
    }
    assert_eq!(pages, 3);
    assert_eq!(
        seen,
        [("r-a", 2), ("r-b", 1), ("r-c", 1), ("r-d", 1), ("r-e", 1)]
            .map(|(r, n)| (r.to_string(), n))
    );
    problem(
        app.get("/v1/robots?limit=0").await,
        StatusCode::BAD_REQUEST,
        "limit",
    )
    .await;
}

fn names(s: &Value) -> Vec<String> {
    s["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["object_class"]["name"].as_str().unwrap().to_string())
        .collect()
}

#[tokio::test]
async fn suitability_without_an_action_covers_every_action_and_mode_with_models() {
    let app = spawn().await;
    app.register("grasp", "Apple").await;
    app.register("stow", "Banana").await;
    let careful = json!({"action": "grasp", "mode": "careful", "object_class": "Apple",
                         "name": "careful-apple", "parameters": {}});
    json(
        app.post_json("/v1/models", &careful).await,
        StatusCode::CREATED,
    )
    .await;
    let r = app.put_json("/v1/actions/stow", &json!({"tau": 0.7})).await;
    assert_eq!(r.status(), StatusCode::OK);
    app.report_many("grasp", "Orange", "Apple", 2, 1).await;

    let all = json(app.get("/v1/suitability").await, StatusCode::OK).await;
    assert!(all["next_cursor"].is_null(), "{all}");
    let items = all["items"].as_array().unwrap();
    let groups: Vec<(&str, &str, f64)> = items
        .iter()
        .map(|g| {
            (
                g["action"].as_str().unwrap(),
                g["mode"].as_str().unwrap(),
                g["tau"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        groups,
        [
            ("grasp", "careful", 0.6),
            ("grasp", "default", 0.6),
            ("stow", "default", 0.7)
        ]
    );
    // Each group is what the one-action view answers.
    let one = json(
        app.get("/v1/suitability?action=grasp").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(items[1], one);
    assert_eq!(names(&items[1]), ["Orange"]);
    assert!(names(&items[0]).is_empty() && names(&items[2]).is_empty());

    // One mode, and one object over every group.
    let default = json(
        app.get("/v1/suitability?mode=default").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(default["items"].as_array().unwrap().len(), 2);
    let orange = json(
        app.get("/v1/suitability?object_class=orange").await,
        StatusCode::OK,
    )
    .await;
    for g in orange["items"].as_array().unwrap() {
        assert_eq!(names(g), ["Orange"], "{g}");
    }
    assert_eq!(
        object(&orange["items"][1], "Orange")["candidates"][0]["successes"],
        2
    );
    problem(
        app.get("/v1/suitability?mode=%20x").await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "mode",
    )
    .await;
    problem(
        app.get("/v1/suitability?object_class=Nothing").await,
        StatusCode::NOT_FOUND,
        "Nothing",
    )
    .await;
}

#[tokio::test]
async fn untried_classes_with_their_own_model_are_listed_on_request() {
    let app = spawn().await;
    app.register("grasp", "Apple").await;
    app.register("grasp", "SugarBox").await;
    app.report_many("grasp", "Orange", "Apple", 1, 0).await;
    // Banana has a P_t (a selection) and no outcome: listed either way.
    select_by(&app, "Banana", "robot-a", 1).await;

    let plain = json(
        app.get("/v1/suitability?action=grasp").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(names(&plain), ["Banana", "Orange"]);
    let all = json(
        app.get("/v1/suitability?action=grasp&include_untried=true")
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(names(&all), ["Apple", "Banana", "Orange", "SugarBox"]);
    let sugar = object(&all, "SugarBox");
    assert!(sugar["own_model"].as_i64().is_some(), "{sugar}");
    assert_eq!(sugar["t"], 0);
    assert_eq!(sugar["new_model_reason"], "own_model");
    assert_eq!(object(&all, "Orange"), object(&plain, "Orange"));
    let every = json(
        app.get("/v1/suitability?include_untried=true").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(every["items"][0], all);
    let off = json(
        app.get("/v1/suitability?action=grasp&include_untried=false")
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(off, plain);
    problem(
        app.get("/v1/suitability?action=grasp&include_untried=maybe")
            .await,
        StatusCode::BAD_REQUEST,
        "include_untried",
    )
    .await;
}
