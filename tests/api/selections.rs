use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{HH, TestApp, json, problem, spawn};

fn candidate<'a>(s: &'a Value, name: &str) -> &'a Value {
    s["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["object_class"]["name"] == name)
        .unwrap_or_else(|| panic!("{name} is a candidate in {s}"))
}

/// Models for Apple, SugarBox and ChipsCan (action grasp).
async fn three_models(app: &TestApp) -> [i64; 3] {
    [
        app.add_model("grasp", "Apple").await,
        app.add_model("grasp", "SugarBox").await,
        app.add_model("grasp", "ChipsCan").await,
    ]
}

#[tokio::test]
async fn own_model_is_returned_directly() {
    let app = spawn().await;
    let [apple, ..] = three_models(&app).await;
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Apple", "robot_id": "r1"}))
        .await;
    assert_eq!(s["decision"], "own_model");
    assert_eq!(s["model"]["id"], apple);
    assert_eq!(s["object_class"]["iri"], format!("{HH}Apple"));
    assert_eq!(s["mode"], "default");
    assert_eq!(s["robot_id"], "r1");
    assert_eq!(s["candidates"], json!([]));
    assert_eq!(s["t"], 0);
    assert_eq!(s["new_model_needed"], false);
    assert!(s["new_model_reason"].is_null());
    assert!(s["selection_id"].as_i64().unwrap() > 0);
    assert!(s["created_at"].is_string());
    // No state change: a second one is the same but for its id and time.
    let again = app
        .select(&json!({"action": "grasp", "object_class": "Apple"}))
        .await;
    assert_eq!(again["t"], 0);
    assert_eq!(again["model"], s["model"]);
}

#[tokio::test]
async fn a_single_candidate_has_posterior_one() {
    let app = spawn().await;
    let [apple, ..] = three_models(&app).await;
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Orange", "seed": 1}))
        .await;
    assert_eq!(s["decision"], "generalised");
    assert_eq!(s["model"]["id"], apple);
    assert_eq!(s["t"], 1);
    assert_eq!(s["seed"], 1);
    let c = s["candidates"].as_array().unwrap();
    assert_eq!(c.len(), 1);
    let a = &c[0];
    assert_eq!(a["object_class"]["name"], "Apple");
    assert_eq!(a["relation"], "sibling");
    assert_eq!(a["similarity"], 0.8);
    assert_eq!(a["model_id"], apple);
    assert_eq!(
        (a["successes"].as_u64(), a["failures"].as_u64()),
        (Some(0), Some(0))
    );
    assert_eq!(
        (a["alpha"].as_f64(), a["beta"].as_f64()),
        (Some(2.0), Some(2.0))
    );
    assert_eq!(a["mean"], 0.5);
    let [lo, hi] = [
        a["interval"][0].as_f64().unwrap(),
        a["interval"][1].as_f64().unwrap(),
    ];
    assert!(
        (lo - 0.135_35).abs() < 1e-4 && (hi - 0.864_65).abs() < 1e-4,
        "{lo} {hi}"
    );
    let p = a["p_success"].as_f64().unwrap();
    assert!(p > 0.0 && p < 1.0 && p != 0.5, "sampled estimate {p}");
    assert!((a["prior"].as_f64().unwrap() - 1.0).abs() < 1e-12);
    assert!((a["posterior"].as_f64().unwrap() - 1.0).abs() < 1e-12);
    assert_eq!(a["chosen"], true);
    assert_eq!(a["excluded"], false);
    assert_eq!(s["new_model_needed"], false);
}

#[tokio::test]
async fn two_candidates_update_p_t_recursively() {
    let app = spawn().await;
    three_models(&app).await;
    let s1 = app
        .select(&json!({"action": "grasp", "object_class": "CrackerBox", "seed": 7}))
        .await;
    assert_eq!(s1["decision"], "generalised");
    assert_eq!(s1["t"], 1);
    let c1 = s1["candidates"].as_array().unwrap();
    assert_eq!(c1.len(), 2);
    let total: f64 = c1.iter().map(|c| c["posterior"].as_f64().unwrap()).sum();
    assert!((total - 1.0).abs() < 1e-9, "{total}");
    for c in c1 {
        assert_eq!(c["prior"], 0.5);
    }
    let chosen: Vec<&Value> = c1.iter().filter(|c| c["chosen"] == true).collect();
    assert_eq!(chosen.len(), 1);
    let best = c1
        .iter()
        .map(|c| c["posterior"].as_f64().unwrap())
        .fold(0.0, f64::max);
    assert_eq!(chosen[0]["posterior"].as_f64().unwrap(), best);
    assert_eq!(s1["model"]["id"], chosen[0]["model_id"]);
    assert_eq!(s1["model"]["object_class"], chosen[0]["object_class"]);
    // Eq. 1 by hand: posterior ∝ s · p_success · prior.
    let w: Vec<f64> = c1
        .iter()
        .map(|c| c["similarity"].as_f64().unwrap() * c["p_success"].as_f64().unwrap() * 0.5)
        .collect();
    for (c, wi) in c1.iter().zip(&w) {
        let expected = wi / w.iter().sum::<f64>();
        assert!((c["posterior"].as_f64().unwrap() - expected).abs() < 1e-9);
    }

    let s2 = app
        .select(&json!({"action": "grasp", "object_class": "CrackerBox"}))
        .await;
    assert_eq!(s2["t"], 2);
    for name in ["SugarBox", "ChipsCan"] {
        let (a, b) = (candidate(&s1, name), candidate(&s2, name));
        assert!((a["posterior"].as_f64().unwrap() - b["prior"].as_f64().unwrap()).abs() < 1e-12);
    }
    // Other modes and actions have their own state (side is known once a
    // model is registered in it, here for an unrelated class).
    let side = json!({"action": "grasp", "mode": "side", "object_class": "WineGlass", "name": "w"});
    assert_eq!(
        app.post_json("/v1/models", &side).await.status(),
        StatusCode::CREATED
    );
    let other = app
        .select(&json!({"action": "grasp", "mode": "side", "object_class": "CrackerBox"}))
        .await;
    assert_eq!(other["decision"], "none");
    assert_eq!(other["t"], 0);
}

#[tokio::test]
async fn an_empty_cluster_means_a_new_model_is_needed() {
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    let s = app
        .select(&json!({"action": "grasp", "object_class": "WineGlass"}))
        .await;
    assert_eq!(s["decision"], "none");
    assert!(s["model"].is_null());
    assert_eq!(s["candidates"], json!([]));
    assert_eq!(s["new_model_needed"], true);
    assert_eq!(s["new_model_reason"], "empty_cluster");
    assert_eq!(s["t"], 0);
    // An action without any model but with stored hyperparameters is in
    // use (one with neither is a 404, see `unknown_actions_are_404_...`).
    json(
        app.put_json("/v1/actions/pour", &json!({})).await,
        StatusCode::OK,
    )
    .await;
    let s = app
        .select(&json!({"action": "pour", "object_class": "Apple"}))
        .await;
    assert_eq!(s["decision"], "none");
}

#[tokio::test]
async fn a_stored_selection_reads_back_exactly() {
    let app = spawn().await;
    three_models(&app).await;
    let r = app
        .post_json(
            "/v1/selections",
            &json!({"action": "grasp", "object_class": "CrackerBox"}),
        )
        .await;
    assert_eq!(r.status(), StatusCode::CREATED);
    let posted = r.text().await.unwrap();
    let id = serde_json::from_str::<Value>(&posted).unwrap()["selection_id"]
        .as_i64()
        .unwrap();
    let r = app.get(&format!("/v1/selections/{id}")).await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()["content-type"], "application/json");
    assert_eq!(r.text().await.unwrap(), posted);
    problem(
        app.get("/v1/selections/999").await,
        StatusCode::NOT_FOUND,
        "no selection with id 999",
    )
    .await;
    problem(
        app.get("/v1/selections/x").await,
        StatusCode::BAD_REQUEST,
        "path",
    )
    .await;
}

#[tokio::test]
async fn the_same_seed_on_the_same_state_gives_the_same_answer() {
    let mut answers = Vec::new();
    for _ in 0..2 {
        let app = spawn().await;
        three_models(&app).await;
        let mut run = Vec::new();
        for seed in [11u64, 12, 13] {
            run.push(
                app.select(&json!({"action": "grasp", "object_class": "CrackerBox", "seed": seed}))
                    .await,
            );
        }
        answers.push(run);
    }
    for (a, b) in answers[0].iter().zip(&answers[1]) {
        assert_eq!(a["model"]["object_class"], b["model"]["object_class"]);
        assert_eq!(a["t"], b["t"]);
        for (x, y) in a["candidates"]
            .as_array()
            .unwrap()
            .iter()
            .zip(b["candidates"].as_array().unwrap())
        {
            assert_eq!(x["p_success"], y["p_success"]);
            assert_eq!(x["posterior"], y["posterior"]);
            assert_eq!(x["chosen"], y["chosen"]);
        }
    }
    // A reported seed replays an unseeded selection.
    let app = spawn().await;
    three_models(&app).await;
    let unseeded = app
        .select(&json!({"action": "grasp", "object_class": "Orange"}))
        .await;
    let app2 = spawn().await;
    three_models(&app2).await;
    let replay = app2
        .select(&json!({"action": "grasp", "object_class": "Orange", "seed": unseeded["seed"]}))
        .await;
    assert_eq!(
        unseeded["candidates"][0]["p_success"],
        replay["candidates"][0]["p_success"]
    );
}

#[tokio::test]
async fn excluded_models_are_not_used() {
    let app = spawn().await;
    let [_, sugar, chips] = three_models(&app).await;
    let s = app.select(&json!({"action": "grasp", "object_class": "CrackerBox", "exclude": ["SugarBox"], "seed": 3}),
    )
    .await;
    assert_eq!(s["decision"], "generalised");
    assert_eq!(s["model"]["id"], chips);
    let sb = candidate(&s, "SugarBox");
    assert_eq!(sb["excluded"], true);
    assert_eq!(sb["chosen"], false);
    assert_eq!(sb["model_id"], sugar);
    assert_eq!(sb["prior"], sb["posterior"]);
    assert_eq!(sb["p_success"], sb["mean"]);
    assert_eq!(s["t"], 1);

    let s = app.select(&json!({"action": "grasp", "object_class": "CrackerBox", "exclude": ["SugarBox", format!("{HH}ChipsCan")]}),
    )
    .await;
    assert_eq!(s["decision"], "none");
    assert!(s["model"].is_null());
    assert_eq!(s["new_model_needed"], true);
    assert_eq!(s["new_model_reason"], "empty_cluster");
    assert_eq!(s["t"], 1, "nothing was updated");
    assert_eq!(s["candidates"].as_array().unwrap().len(), 2);
    assert!(
        s["candidates"]
            .as_array()
            .unwrap()
            .iter()
            .all(|c| c["excluded"] == true && c["chosen"] == false)
    );

    // Excluding the object's own class skips its own model.
    app.add_model("grasp", "Orange").await;
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Orange", "exclude": ["Orange"]}))
        .await;
    assert_eq!(s["decision"], "generalised");
    assert_eq!(s["model"]["object_class"]["name"], "Apple");
    // Excluding a class outside C_o changes nothing.
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Orange", "exclude": ["Mug"]}))
        .await;
    assert_eq!(s["decision"], "own_model");
}

#[tokio::test]
async fn invalid_selections_are_rejected_without_a_state_change() {
    let app = spawn().await;
    three_models(&app).await;
    let ok = json!({"action": "grasp", "object_class": "CrackerBox"});
    let with = |k: &str, v: Value| {
        let mut b = ok.clone();
        b[k] = v;
        b
    };
    let cases = [
        (
            with("object_class", json!("Crakerbox")),
            StatusCode::NOT_FOUND,
            "unknown class 'Crakerbox'",
        ),
        (
            with("object_class", json!("")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "'object_class' must name a class",
        ),
        (
            with("object_class", json!(null)),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
        (
            with("exclude", json!(["Nope"])),
            StatusCode::NOT_FOUND,
            "unknown class 'Nope'",
        ),
        (
            with("exclude", json!("SugarBox")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
        (
            with("exclude", json!([1])),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
        (
            with("seed", json!("x")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
        (
            with("seed", json!(-1)),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
        (
            with("seed", json!(1.5)),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
        (
            with("action", json!("")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "'action' must not be empty",
        ),
        (
            with("action", json!("a".repeat(201))),
            StatusCode::UNPROCESSABLE_ENTITY,
            "longer than 200",
        ),
        (
            with("mode", json!("")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "'mode' must not be empty",
        ),
        (
            with("robot_id", json!("r\n1")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "'robot_id'",
        ),
        (
            with("robot", json!("r1")),
            StatusCode::UNPROCESSABLE_ENTITY,
            "unknown field `robot`",
        ),
        (
            json!({"object_class": "CrackerBox"}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "missing field `action`",
        ),
        (
            json!({"action": "grasp"}),
            StatusCode::UNPROCESSABLE_ENTITY,
            "missing field `object_class`",
        ),
        (
            json!([]),
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid request body",
        ),
    ];
    for (body, status, needle) in cases {
        problem(app.post_json("/v1/selections", &body).await, status, needle).await;
    }
    let too_many: Vec<String> = (0..1001).map(|_| "SugarBox".to_string()).collect();
    problem(
        app.post_json("/v1/selections", &with("exclude", json!(too_many)))
            .await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "exclude",
    )
    .await;
    problem(
        app.post_raw(
            "/v1/selections",
            "application/json",
            b"{\"action\":".to_vec(),
        )
        .await,
        StatusCode::BAD_REQUEST,
        "malformed JSON",
    )
    .await;
    problem(
        app.post_raw("/v1/selections", "text/plain", b"{}".to_vec())
            .await,
        StatusCode::UNSUPPORTED_MEDIA_TYPE,
        "application/json",
    )
    .await;
    let list = json(app.get("/v1/selections").await, StatusCode::OK).await;
    assert_eq!(list["items"], json!([]));
    let s = app.select(&ok).await;
    assert_eq!(s["t"], 1, "no rejected request touched P_t");
}

#[tokio::test]
async fn selections_are_listed_with_filters() {
    let app = spawn().await;
    three_models(&app).await;
    let a = app
        .select(&json!({"action": "grasp", "object_class": "Orange", "robot_id": "r1"}))
        .await;
    let b = app
        .select(&json!({"action": "grasp", "object_class": "CrackerBox", "robot_id": "r2"}))
        .await;
    let none = app
        .select(&json!({"action": "grasp", "object_class": "WineGlass", "robot_id": "r1"}))
        .await;
    let all = json(app.get("/v1/selections").await, StatusCode::OK).await;
    let ids: Vec<&Value> = all["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| &s["selection_id"])
        .collect();
    assert_eq!(
        ids,
        [
            &a["selection_id"],
            &b["selection_id"],
            &none["selection_id"]
        ]
    );
    let first = &all["items"][0];
    assert_eq!(first["decision"], "generalised");
    assert_eq!(first["model_class"]["name"], "Apple");
    assert_eq!(first["object_class"]["name"], "Orange");
    assert_eq!(first["pending"], true);
    assert!(first["outcome_id"].is_null());
    assert_eq!(
        all["items"][2]["pending"], false,
        "a selection without a model waits for nothing"
    );

    let pending = json(app.get("/v1/selections?pending=true").await, StatusCode::OK).await;
    assert_eq!(pending["items"].as_array().unwrap().len(), 2);
    let r1 = json(app.get("/v1/selections?robot_id=r1").await, StatusCode::OK).await;
    assert_eq!(r1["items"].as_array().unwrap().len(), 2);
    let orange = json(
        app.get("/v1/selections?object_class=Orange&action=grasp&mode=default")
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(orange["items"].as_array().unwrap().len(), 1);
    let page = json(app.get("/v1/selections?limit=2").await, StatusCode::OK).await;
    assert_eq!(page["items"].as_array().unwrap().len(), 2);
    let cursor = page["next_cursor"].as_str().unwrap();
    let rest = json(
        app.get(&format!("/v1/selections?limit=2&cursor={cursor}"))
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(rest["items"][0]["selection_id"], none["selection_id"]);
    assert!(rest["next_cursor"].is_null());
    problem(
        app.get("/v1/selections?pending=yes").await,
        StatusCode::BAD_REQUEST,
        "pending",
    )
    .await;
    problem(
        app.get("/v1/selections?object_class=Nope").await,
        StatusCode::NOT_FOUND,
        "Nope",
    )
    .await;
}

/// An action is in use once it has stored hyperparameters or an active
/// model. A selection, outcome or view naming any other action is a 404
/// with the names it may have meant, and stores nothing.
#[tokio::test]
async fn unknown_actions_are_404_with_suggestions_and_nothing_is_stored() {
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    json(
        app.put_json("/v1/actions/stow", &json!({})).await,
        StatusCode::OK,
    )
    .await;
    let suggested = |body: &Value| -> Vec<String> {
        body["suggestions"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s.as_str().unwrap().to_string())
            .collect()
    };

    let r = app
        .post_json(
            "/v1/selections",
            &json!({"action": "graps", "object_class": "Orange", "robot_id": "hsr-1"}),
        )
        .await;
    let p = problem(r, StatusCode::NOT_FOUND, "unknown action 'graps'").await;
    assert_eq!(suggested(&p), ["grasp"]);
    assert!(
        p["detail"]
            .as_str()
            .unwrap()
            .contains("did you mean 'grasp'?")
    );
    for (wrong, meant) in [("GRASP", "grasp"), ("sto", "stow"), ("stwo", "stow")] {
        let r = app
            .post_json(
                "/v1/selections",
                &json!({"action": wrong, "object_class": "Orange"}),
            )
            .await;
        let p = problem(r, StatusCode::NOT_FOUND, &format!("'{wrong}'")).await;
        assert_eq!(suggested(&p), [meant], "{wrong}");
    }
    let p = problem(
        app.post_json(
            "/v1/selections",
            &json!({"action": "launch", "object_class": "Orange"}),
        )
        .await,
        StatusCode::NOT_FOUND,
        "unknown action 'launch'",
    )
    .await;
    assert!(suggested(&p).is_empty());

    let r = app
        .post_json(
            "/v1/outcomes",
            &json!({"action": "graps", "object_class": "Orange", "model_class": "Apple", "success": true}),
        )
        .await;
    let p = problem(r, StatusCode::NOT_FOUND, "unknown action 'graps'").await;
    assert_eq!(suggested(&p), ["grasp"]);

    for view in [
        "/v1/suitability?action=graps",
        "/v1/suitability?action=graps&object_class=Orange",
        "/v1/heuristics/generalisation?action=graps&model_class=Apple",
        "/v1/heuristics/specification?action=graps&object_class=Orange",
        "/v1/clusters/Orange?action=graps",
        "/v1/taxonomy?action=graps",
    ] {
        let p = problem(app.get(view).await, StatusCode::NOT_FOUND, "'graps'").await;
        assert_eq!(suggested(&p), ["grasp"], "{view}");
    }

    // Nothing was stored, and the robot was never seen.
    for list in ["/v1/selections", "/v1/outcomes"] {
        let page = json(app.get(list).await, StatusCode::OK).await;
        assert_eq!(page["items"], json!([]), "{list}");
    }
    let robots = json(app.get("/v1/robots").await, StatusCode::OK).await;
    assert!(!robots.to_string().contains("hsr-1"), "{robots}");

    // Both actions in use are answered: stow has hyperparameters only.
    let s = app
        .select(&json!({"action": "stow", "object_class": "Orange"}))
        .await;
    assert_eq!(s["decision"], "none");
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Orange"}))
        .await;
    assert_eq!(s["decision"], "generalised");
}

/// Issue 18, finding 4: a mode is known once a model of the action was
/// registered in it (active or retired); `default` always is. Anything else
/// is a 404 with suggestions on every endpoint that keys the learning state
/// by (action, mode), and nothing is stored.
#[tokio::test]
async fn unknown_modes_are_404_with_suggestions_and_nothing_is_stored() {
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    let side = json!({"action": "grasp", "mode": "side", "object_class": "Mug", "name": "m"});
    let side = json(
        app.post_json("/v1/models", &side).await,
        StatusCode::CREATED,
    )
    .await;
    json(
        app.put_json("/v1/actions/stow", &json!({})).await,
        StatusCode::OK,
    )
    .await;
    let suggested = |body: &Value| -> Vec<String> {
        body["suggestions"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s.as_str().unwrap().to_string())
            .collect()
    };

    // The finding: a typo answered 201 `learn` and stored a selection.
    let r = app
        .post_json(
            "/v1/selections",
            &json!({"action": "grasp", "object_class": "Orange", "mode": "defualt", "robot_id": "hsr-1"}),
        )
        .await;
    let p = problem(r, StatusCode::NOT_FOUND, "unknown mode 'defualt'").await;
    assert_eq!(suggested(&p), ["default"]);
    assert!(
        p["detail"]
            .as_str()
            .unwrap()
            .contains("did you mean 'default'?"),
        "{p}"
    );
    let r = app
        .post_json(
            "/v1/selections",
            &json!({"action": "grasp", "object_class": "Orange", "mode": "sied"}),
        )
        .await;
    assert_eq!(
        suggested(&problem(r, StatusCode::NOT_FOUND, "'sied'").await),
        ["side"]
    );
    // A mode of one action is not a mode of another.
    let r = app
        .post_json(
            "/v1/selections",
            &json!({"action": "stow", "object_class": "Orange", "mode": "side"}),
        )
        .await;
    problem(
        r,
        StatusCode::NOT_FOUND,
        "unknown mode 'side' for action 'stow'",
    )
    .await;
    let r = app
        .post_json(
            "/v1/outcomes",
            &json!({"action": "grasp", "mode": "defualt", "object_class": "Orange", "model_class": "Apple", "success": true}),
        )
        .await;
    let p = problem(r, StatusCode::NOT_FOUND, "unknown mode 'defualt'").await;
    assert_eq!(suggested(&p), ["default"]);

    // The reads a typo would answer with "nothing".
    for view in [
        "/v1/suitability?action=grasp&mode=defualt",
        "/v1/suitability?action=grasp&mode=defualt&object_class=Orange",
        "/v1/suitability?mode=defualt",
        "/v1/heuristics/generalisation?action=grasp&mode=defualt&model_class=Apple",
        "/v1/heuristics/specification?action=grasp&mode=defualt&object_class=Orange",
        "/v1/clusters/Orange?action=grasp&mode=defualt",
        "/v1/taxonomy?action=grasp&mode=defualt",
    ] {
        let p = problem(app.get(view).await, StatusCode::NOT_FOUND, "'defualt'").await;
        assert_eq!(suggested(&p), ["default"], "{view}");
    }
    // History lists filter by whatever was stored, known or not.
    for list in ["/v1/selections", "/v1/outcomes"] {
        let page = json(
            app.get(&format!("{list}?mode=defualt")).await,
            StatusCode::OK,
        )
        .await;
        assert_eq!(page["items"], json!([]), "{list}");
        let page = json(app.get(list).await, StatusCode::OK).await;
        assert_eq!(page["items"], json!([]), "nothing was stored: {list}");
    }
    let robots = json(app.get("/v1/robots").await, StatusCode::OK).await;
    assert!(!robots.to_string().contains("hsr-1"), "{robots}");

    // `default` is known for an action in use without any model in it, and
    // a mode stays known after its last model is retired.
    let s = app
        .select(&json!({"action": "stow", "object_class": "Orange"}))
        .await;
    assert_eq!(s["next_step"], "learn");
    assert_eq!(
        app.delete(&format!("/v1/models/{}", side["id"]))
            .await
            .status(),
        StatusCode::OK
    );
    let s = app
        .select(&json!({"action": "grasp", "mode": "side", "object_class": "Orange"}))
        .await;
    assert_eq!(s["next_step"], "learn");
    assert_eq!(s["mode"], "side");
}

/// `next_step` follows the paper's rules (Algorithm 1 picks the model, the
/// specification heuristic says whether to learn one), and `explanation`
/// says why in one sentence built from the numbers.
#[tokio::test]
async fn next_step_and_explanation_follow_the_paper_rules() {
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    let consistent = |s: &Value| {
        let expected = match (
            s["model"].is_null(),
            s["new_model_needed"].as_bool().unwrap(),
        ) {
            (true, _) => "learn",
            (false, true) => "execute_and_learn",
            (false, false) => "execute",
        };
        assert_eq!(s["next_step"], expected, "{s}");
        let e = s["explanation"].as_str().unwrap();
        assert!(!e.contains("https://"), "class names, not IRIs: {e}");
        e.to_string()
    };

    let own = app
        .select(&json!({"action": "grasp", "object_class": "Apple"}))
        .await;
    assert_eq!(own["next_step"], "execute");
    assert_eq!(consistent(&own), "Apple has its own model: execute it");

    let first = app
        .select(
            &json!({"action": "grasp", "object_class": "Orange", "seed": 1, "robot_id": "hsr-1"}),
        )
        .await;
    assert_eq!(first["next_step"], "execute");
    let e = consistent(&first);
    let similarity = first["candidates"][0]["similarity"].as_f64().unwrap();
    assert!(
        e.starts_with(&format!(
            "Apple's model: sibling of orange under fruit, Wu-Palmer {similarity:.2}, 0 of 0 successes, mean 0.50 < τ 0.6; P_t"
        )),
        "{e}"
    );
    assert!(e.ends_with("the highest of 1 candidate: execute it"), "{e}");

    // One failure: Apple's model is still the best, but its failure mean
    // (3/5) reaches τ, so the robot also learns a model for Orange.
    let id = first["selection_id"].as_i64().unwrap();
    app.report(&json!({"selection_id": id, "success": false}))
        .await;
    let again = app
        .select(&json!({"action": "grasp", "object_class": "Orange", "seed": 2}))
        .await;
    assert_eq!(again["next_step"], "execute_and_learn");
    assert_eq!(again["new_model_reason"], "all_unsuitable");
    let e = consistent(&again);
    assert!(e.contains("0 of 1 successes, mean 0.40 < τ 0.6"), "{e}");
    assert!(
        e.ends_with("learn a model for orange: every candidate's failure mean is ≥ τ 0.6"),
        "{e}"
    );

    let none = app
        .select(&json!({"action": "grasp", "object_class": "WineGlass"}))
        .await;
    assert_eq!(none["next_step"], "learn");
    assert!(consistent(&none).ends_with("learn a model for wine glass"));

    // The stored answer carries both, byte for byte.
    let stored = json(
        app.get(&format!("/v1/selections/{id}")).await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(stored["next_step"], first["next_step"]);
    assert_eq!(stored["explanation"], first["explanation"]);
}

/// One word for "meets τ" everywhere (`meets_tau`), and sampled values
/// named apart from exact ones (`sampled_mean` vs `mean`); the old names are
/// deprecated aliases with the same values for 0.x.
#[tokio::test]
async fn meets_tau_and_sampled_mean_are_named_alike_everywhere() {
    let app = spawn().await;
    app.add_model("grasp", "Apple").await;
    let s = app
        .select(&json!({"action": "grasp", "object_class": "Orange", "seed": 5}))
        .await;
    let c = &s["candidates"][0];
    assert_eq!(c["sampled_mean"], c["p_success"]);
    assert_ne!(c["sampled_mean"], c["mean"], "sampled, not exact: {c}");
    assert_eq!(c["meets_tau"], false, "untried: mean 0.5 < 0.6");
    let id = s["selection_id"].as_i64().unwrap();
    app.report(&json!({"selection_id": id, "success": true}))
        .await;

    // One success: mean 3/5 = 0.6 meets τ.
    let v = json(
        app.get("/v1/suitability?action=grasp&object_class=Orange")
            .await,
        StatusCode::OK,
    )
    .await;
    let o = &v["objects"][0];
    assert_eq!(o["meets_tau"], true);
    assert_eq!(o["generalises"], o["meets_tau"]);
    assert_eq!(o["candidates"][0]["meets_tau"], true);
    assert_eq!(o["candidates"][0]["p_success"], o["candidates"][0]["mean"]);
    let e = o["explanation"].as_str().unwrap();
    assert!(
        e.starts_with("Apple's model: sibling of orange under fruit")
            && e.ends_with("1 of 1 successes, mean 0.60 ≥ τ 0.6: the best candidate that meets τ"),
        "{e}"
    );

    let g = json(
        app.get("/v1/heuristics/generalisation?action=grasp&model_class=Apple")
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(g["meets_tau"], false, "untried siblings");
    assert_eq!(g["general"], g["meets_tau"]);
    for sib in g["siblings"].as_array().unwrap() {
        assert_eq!(sib["meets"], sib["meets_tau"]);
        let mean = sib["mean"].as_f64().unwrap();
        assert_eq!(sib["meets_tau"], mean >= 0.6, "{sib}");
    }

    // The old names are marked deprecated in the contract.
    let spec = serde_json::to_value(suitgraph::api::openapi()).unwrap();
    let schemas = &spec["components"]["schemas"];
    for (schema, old) in [
        ("SelectionCandidate", "p_success"),
        ("ObjectSuitability", "generalises"),
        ("SuitabilityCandidate", "p_success"),
        ("GeneralisationDto", "general"),
        ("SiblingDto", "meets"),
        ("SiblingDto", "p_success"),
        ("PairDto", "p_success"),
    ] {
        // A schema with flattened fields lists them under `allOf`.
        let s = &schemas[schema];
        let property = std::iter::once(s)
            .chain(s["allOf"].as_array().into_iter().flatten())
            .find_map(|part| part["properties"].get(old))
            .unwrap_or_else(|| panic!("{schema}.{old} is documented"));
        assert_eq!(property["deprecated"], true, "{schema}.{old}");
    }
}
