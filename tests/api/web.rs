//! The dashboard's page and the /v1 additions it reads: the taxonomy as one
//! document, outcome histograms and the session's role.

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{HH, TestApp, json, problem, spawn, spawn_with};

async fn model(app: &TestApp, class: &str) -> i64 {
    let m = json(
        app.post_json(
            "/v1/models",
            &json!({"action": "grasp", "object_class": class, "name": format!("grasp-{class}")}),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    m["id"].as_i64().unwrap()
}

/// Selects a model for `object` and reports `success`.
async fn experience(app: &TestApp, object: &str, success: bool) {
    let s = app
        .select(&json!({"action": "grasp", "object_class": object, "robot_id": "r1", "seed": 1}))
        .await;
    app.report(&json!({"selection_id": s["selection_id"], "success": success}))
        .await;
}

fn node<'a>(tree: &'a Value, name: &str) -> &'a Value {
    tree["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["name"] == name)
        .unwrap_or_else(|| panic!("{name} is not in the tree"))
}

fn child_names(tree: &Value, name: &str) -> Vec<String> {
    let nodes = tree["nodes"].as_array().unwrap();
    let mut names: Vec<String> = node(tree, name)["children"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| {
            nodes[i.as_u64().unwrap() as usize]["name"]
                .as_str()
                .unwrap()
                .to_string()
        })
        .collect();
    names.sort();
    names
}

#[tokio::test]
async fn the_page_and_its_assets_are_served_with_their_types() {
    let app = spawn().await;
    for (path, ct, needle) in [
        ("/", "text/html; charset=utf-8", "/ui/app.js"),
        (
            "/ui/app.js",
            "text/javascript; charset=utf-8",
            "/v1/taxonomy",
        ),
        ("/ui/app.css", "text/css; charset=utf-8", "treeitem"),
    ] {
        let r = app.get(path).await;
        assert_eq!(r.status(), StatusCode::OK, "{path}");
        assert_eq!(r.headers()["content-type"], ct, "{path}");
        assert_eq!(r.headers()["cache-control"], "no-cache", "{path}");
        assert!(r.text().await.unwrap().contains(needle), "{path}");
    }
    let r = reqwest::Client::builder()
        .redirect(reqwest::redirect::Policy::none())
        .build()
        .unwrap()
        .get(app.url("/ui"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::PERMANENT_REDIRECT);
    assert_eq!(r.headers()["location"], "/");
    // Only the page's own files are public; an unknown one is a 404 problem.
    problem(
        app.get("/ui/secrets.json").await,
        StatusCode::NOT_FOUND,
        "no such route",
    )
    .await;
}

#[tokio::test]
async fn with_tokens_the_page_is_public_and_the_api_is_not() {
    let mut app = spawn_with(|c| c.tokens = Some("read:r,admin:a".into())).await;
    assert_eq!(app.get("/").await.status(), StatusCode::OK);
    assert_eq!(app.get("/ui/app.js").await.status(), StatusCode::OK);
    problem(
        app.get("/v1/taxonomy").await,
        StatusCode::UNAUTHORIZED,
        "Bearer",
    )
    .await;
    problem(
        app.get("/v1/session").await,
        StatusCode::UNAUTHORIZED,
        "Bearer",
    )
    .await;
    app.token = Some("r".into());
    let s = json(app.get("/v1/session").await, StatusCode::OK).await;
    assert_eq!(s, json!({"tokens_required": true, "role": "read"}));
    app.token = Some("a".into());
    let s = json(app.get("/v1/session").await, StatusCode::OK).await;
    assert_eq!(s["role"], "admin");
}

#[tokio::test]
async fn without_tokens_the_session_may_do_everything() {
    let app = spawn().await;
    let s = json(app.get("/v1/session").await, StatusCode::OK).await;
    assert_eq!(s, json!({"tokens_required": false, "role": "admin"}));
}

#[tokio::test]
async fn the_taxonomy_is_one_document_with_a_root_and_a_depth() {
    let app = spawn().await;
    let all = json(app.get("/v1/taxonomy").await, StatusCode::OK).await;
    let classes = all["nodes"].as_array().unwrap();
    assert_eq!(all["root"], 0);
    assert_eq!(classes[0]["name"], "Thing");
    assert!(
        classes
            .iter()
            .all(|n| n["status"].is_null() && n["truncated"] == false)
    );
    // Every class once.
    let mut iris: Vec<&str> = classes.iter().map(|n| n["iri"].as_str().unwrap()).collect();
    let count = iris.len();
    iris.sort_unstable();
    iris.dedup();
    assert_eq!(iris.len(), count);
    assert_eq!(child_names(&all, "Fruit").len(), 9);
    assert!(child_names(&all, "Fruit").contains(&"Orange".to_string()));

    let fruit = json(app.get("/v1/taxonomy?root=Fruit").await, StatusCode::OK).await;
    assert_eq!(fruit["nodes"][0]["name"], "Fruit");
    assert_eq!(fruit["nodes"].as_array().unwrap().len(), 10);

    let top = json(app.get("/v1/taxonomy?depth=1").await, StatusCode::OK).await;
    let top_nodes = top["nodes"].as_array().unwrap();
    assert_eq!(
        top_nodes.len(),
        1 + top_nodes[0]["children"].as_array().unwrap().len()
    );
    assert!(top_nodes[1..].iter().any(|n| n["truncated"] == true));
    let only_root = json(app.get("/v1/taxonomy?depth=0").await, StatusCode::OK).await;
    assert_eq!(only_root["nodes"].as_array().unwrap().len(), 1);
    assert_eq!(only_root["nodes"][0]["truncated"], true);

    let by_iri = format!("/v1/taxonomy?root={}", urlencode(&format!("{HH}Fruit")));
    assert_eq!(json(app.get(&by_iri).await, StatusCode::OK).await, fruit);
}

fn urlencode(s: &str) -> String {
    s.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' => (b as char).to_string(),
            _ => format!("%{b:02X}"),
        })
        .collect()
}

#[tokio::test]
async fn a_class_with_two_parents_is_a_child_of_both() {
    let app = spawn().await;
    let ttl = r#"@prefix owl: <http://www.w3.org/2002/07/owl#> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
@prefix : <http://example.org/two#> .
:Tool a owl:Class .
:Toy a owl:Class .
:Hammer a owl:Class ; rdfs:subClassOf :Tool .
:ToyHammer a owl:Class ; rdfs:subClassOf :Toy, :Hammer .
"#;
    json(
        app.post_raw("/v1/ontologies", "text/turtle", ttl.as_bytes().to_vec())
            .await,
        StatusCode::CREATED,
    )
    .await;
    let tree = json(app.get("/v1/taxonomy").await, StatusCode::OK).await;
    assert_eq!(child_names(&tree, "Toy"), ["ToyHammer"]);
    assert_eq!(child_names(&tree, "Hammer"), ["ToyHammer"]);
    let listed = tree["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|n| n["name"] == "ToyHammer")
        .count();
    assert_eq!(listed, 1);
}

#[tokio::test]
async fn each_class_carries_its_standing_for_an_action() {
    let app = spawn().await;
    let apple = model(&app, "Apple").await;
    model(&app, "SugarBox").await;
    // The fewest successes that generalise with the paper's values: 7 in 10.
    for i in 0..10 {
        experience(&app, "Orange", i < 7).await;
    }
    for _ in 0..3 {
        experience(&app, "Banana", false).await;
    }
    let tree = json(app.get("/v1/taxonomy?action=grasp").await, StatusCode::OK).await;
    assert_eq!(
        (&tree["action"], &tree["mode"], &tree["tau"]),
        (&json!("grasp"), &json!("default"), &json!(0.6))
    );
    assert_eq!(
        node(&tree, "Apple")["status"],
        json!({"kind": "own_model", "model_id": apple, "best": null, "mean": null})
    );
    let orange = &node(&tree, "Orange")["status"];
    assert_eq!(
        (&orange["kind"], &orange["best"], &orange["model_id"]),
        (&json!("generalised"), &json!("Apple"), &json!(apple))
    );
    // Beta(3 + 7 - 1, 3 + 3 - 1) = Beta(9, 5).
    assert!(
        (orange["mean"].as_f64().unwrap() - 9.0 / 14.0).abs() < 1e-12,
        "{orange}"
    );
    assert_eq!(node(&tree, "Banana")["status"]["kind"], "new_model_needed");
    assert_eq!(node(&tree, "Peach")["status"]["kind"], "no_experience");
    // WineGlass has no class with a model near it.
    assert_eq!(
        node(&tree, "WineGlass")["status"]["kind"],
        "new_model_needed"
    );
    // A mode no model was registered in is unknown; once one is, its
    // classes stand on that mode's models alone.
    problem(
        app.get("/v1/taxonomy?action=grasp&mode=top").await,
        StatusCode::NOT_FOUND,
        "unknown mode 'top'",
    )
    .await;
    let top = json!({"action": "grasp", "mode": "top", "object_class": "WineGlass", "name": "w"});
    json(app.post_json("/v1/models", &top).await, StatusCode::CREATED).await;
    let other = json(
        app.get("/v1/taxonomy?action=grasp&mode=top").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(node(&other, "Apple")["status"]["kind"], "new_model_needed");
}

#[tokio::test]
async fn bad_taxonomy_queries_are_problems() {
    let app = spawn().await;
    problem(
        app.get("/v1/taxonomy?depth=1001").await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "'depth' must be 0 to 1000",
    )
    .await;
    problem(
        app.get("/v1/taxonomy?depth=-1").await,
        StatusCode::BAD_REQUEST,
        "depth",
    )
    .await;
    problem(
        app.get("/v1/taxonomy?root=Unicorn").await,
        StatusCode::NOT_FOUND,
        "Unicorn",
    )
    .await;
    problem(
        app.get("/v1/taxonomy?mode=top").await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "'mode' needs 'action'",
    )
    .await;
    problem(
        app.get("/v1/taxonomy?action=").await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "action",
    )
    .await;
}

#[tokio::test]
async fn outcomes_are_counted_per_time_bucket() {
    let app = spawn().await;
    let empty = json(app.get("/v1/outcomes/histogram").await, StatusCode::OK).await;
    assert_eq!(
        empty,
        json!({"bucket": "hour", "action": null, "mode": null, "buckets": []})
    );
    model(&app, "Apple").await;
    for i in 0..5 {
        experience(&app, "Orange", i != 2).await;
    }
    for bucket in ["minute", "hour", "day"] {
        let h = json(
            app.get(&format!(
                "/v1/outcomes/histogram?bucket={bucket}&action=grasp"
            ))
            .await,
            StatusCode::OK,
        )
        .await;
        let buckets = h["buckets"].as_array().unwrap();
        let (s, f) = buckets.iter().fold((0, 0), |(s, f), b| {
            (
                s + b["successes"].as_i64().unwrap(),
                f + b["failures"].as_i64().unwrap(),
            )
        });
        assert_eq!((s, f), (4, 1), "{h}");
        let width = match bucket {
            "minute" => 16,
            "hour" => 13,
            _ => 10,
        };
        assert!(
            buckets
                .iter()
                .all(|b| b["bucket"].as_str().unwrap().len() == width),
            "{h}"
        );
        // Oldest first.
        let keys: Vec<&str> = buckets
            .iter()
            .map(|b| b["bucket"].as_str().unwrap())
            .collect();
        let mut sorted = keys.clone();
        sorted.sort_unstable();
        assert_eq!(keys, sorted);
    }
    let other = json(
        app.get("/v1/outcomes/histogram?action=push").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(other["buckets"], json!([]));
    let other_mode = json(
        app.get("/v1/outcomes/histogram?action=grasp&mode=top")
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(other_mode["buckets"], json!([]));
    let latest = json(
        app.get("/v1/outcomes/histogram?bucket=day&limit=1").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(latest["buckets"].as_array().unwrap().len(), 1);
}

#[tokio::test]
async fn bad_histogram_queries_are_problems() {
    let app = spawn().await;
    problem(
        app.get("/v1/outcomes/histogram?bucket=week").await,
        StatusCode::BAD_REQUEST,
        "expected one of `minute`, `hour`, `day`",
    )
    .await;
    problem(
        app.get("/v1/outcomes/histogram?limit=0").await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "'limit' must be 1 to 2000",
    )
    .await;
    problem(
        app.get("/v1/outcomes/histogram?limit=x").await,
        StatusCode::BAD_REQUEST,
        "limit",
    )
    .await;
    problem(
        app.get("/v1/outcomes/histogram?action=").await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "action",
    )
    .await;
}

#[tokio::test]
async fn suitability_for_every_action_at_once() {
    let app = spawn().await;
    model(&app, "Apple").await;
    for (action, class) in [("push", "Apple"), ("push", "Orange")] {
        json(
            app.post_json(
                "/v1/models",
                &json!({"action": action, "object_class": class, "name": format!("{action}-{class}")}),
            )
            .await,
            StatusCode::CREATED,
        )
        .await;
    }
    for i in 0..4 {
        experience(&app, "Orange", i < 3).await;
    }
    let all = json(
        app.get("/v1/suitability/actions?object_class=Orange").await,
        StatusCode::OK,
    )
    .await;
    let all = all.as_array().unwrap();
    let keys: Vec<(&str, &str)> = all
        .iter()
        .map(|e| (e["action"].as_str().unwrap(), e["mode"].as_str().unwrap()))
        .collect();
    assert_eq!(keys, [("grasp", "default"), ("push", "default")]);
    // Each entry is what /v1/suitability answers for its action.
    for e in all {
        let one = json(
            app.get(&format!(
                "/v1/suitability?action={}&object_class=Orange",
                e["action"].as_str().unwrap()
            ))
            .await,
            StatusCode::OK,
        )
        .await;
        let mut expected = one["objects"][0].clone();
        for k in ["action", "mode", "tau"] {
            expected[k] = one[k].clone();
        }
        assert_eq!(e, &expected);
    }
    assert_eq!(all[0]["candidates"][0]["successes"], 3);
    assert!(all[1]["own_model"].is_i64());
    problem(
        app.get("/v1/suitability/actions?object_class=Unicorn")
            .await,
        StatusCode::NOT_FOUND,
        "Unicorn",
    )
    .await;
    problem(
        app.get("/v1/suitability/actions").await,
        StatusCode::BAD_REQUEST,
        "object_class",
    )
    .await;
}

/// A GET with an optional `If-None-Match` (and the app's token).
async fn get_if(app: &TestApp, path: &str, tag: Option<&str>) -> reqwest::Response {
    let mut rb = app.client.get(app.url(path));
    if let Some(t) = &app.token {
        rb = rb.bearer_auth(t);
    }
    if let Some(tag) = tag {
        rb = rb.header("if-none-match", tag);
    }
    rb.send().await.unwrap()
}

fn etag(r: &reqwest::Response) -> String {
    r.headers()
        .get("etag")
        .unwrap_or_else(|| panic!("no ETag on {}", r.url()))
        .to_str()
        .unwrap()
        .to_string()
}

#[tokio::test]
async fn polled_reads_answer_304_while_unchanged_and_200_after_a_new_outcome() {
    let app = spawn().await;
    model(&app, "Apple").await;
    experience(&app, "Orange", true).await;
    for path in [
        "/v1/outcomes?limit=1000",
        "/v1/selections?pending=true",
        "/v1/outcomes/histogram?bucket=day",
        "/v1/robots",
        "/v1/taxonomy?action=grasp",
    ] {
        let first = get_if(&app, path, None).await;
        assert_eq!(first.status(), StatusCode::OK, "{path}");
        let tag = etag(&first);
        assert!(
            tag.starts_with('"') && !tag.starts_with("W/"),
            "{path}: {tag}"
        );
        assert_eq!(first.headers()["cache-control"], "no-cache", "{path}");
        assert!(
            first.headers()["vary"]
                .to_str()
                .unwrap()
                .to_ascii_lowercase()
                .contains("authorization"),
            "{path}"
        );
        let body = first.bytes().await.unwrap();
        assert!(!body.is_empty());

        // The same answer again: 304, no body, the same tag.
        let again = get_if(&app, path, Some(&tag)).await;
        assert_eq!(again.status(), StatusCode::NOT_MODIFIED, "{path}");
        assert_eq!(etag(&again), tag, "{path}");
        assert!(again.headers().get("content-type").is_none(), "{path}");
        assert!(again.bytes().await.unwrap().is_empty(), "{path}");
        // In a list, weak or not, and `*`.
        for inm in [
            format!("\"stale\", {tag}"),
            format!("W/{tag}"),
            "*".to_string(),
        ] {
            let r = get_if(&app, path, Some(&inm)).await;
            assert_eq!(r.status(), StatusCode::NOT_MODIFIED, "{path} {inm}");
        }
        // Another tag is not a match: the full answer, identical to the first.
        let other = get_if(&app, path, Some("\"0123\"")).await;
        assert_eq!(other.status(), StatusCode::OK, "{path}");
        assert_eq!(etag(&other), tag, "{path}");
        assert_eq!(other.bytes().await.unwrap(), body, "{path}");
    }

    // A new outcome changes what the polls see.
    let outcomes = get_if(&app, "/v1/outcomes?limit=1000", None).await;
    let tag = etag(&outcomes);
    let count = json(outcomes, StatusCode::OK).await["items"]
        .as_array()
        .unwrap()
        .len();
    experience(&app, "Orange", false).await;
    let changed = get_if(&app, "/v1/outcomes?limit=1000", Some(&tag)).await;
    assert_eq!(changed.status(), StatusCode::OK);
    assert_ne!(etag(&changed), tag);
    let items = json(changed, StatusCode::OK).await["items"].clone();
    assert_eq!(items.as_array().unwrap().len(), count + 1);
}

#[tokio::test]
async fn writes_errors_and_non_json_answers_get_no_etag() {
    let app = spawn().await;
    // A write is never tagged nor answered 304, whatever it sends.
    let r = app
        .client
        .post(app.url("/v1/models"))
        .header("if-none-match", "*")
        .json(&json!({"action": "grasp", "object_class": "Apple", "name": "m"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), StatusCode::CREATED);
    assert!(r.headers().get("etag").is_none());
    // Neither is an error, even for `*`.
    let r = get_if(&app, "/v1/classes/NoSuchThing", Some("*")).await;
    assert!(r.headers().get("etag").is_none());
    problem(r, StatusCode::NOT_FOUND, "NoSuchThing").await;
    let r = get_if(&app, "/v1/outcomes?limit=0", Some("*")).await;
    assert!(r.headers().get("etag").is_none());
    assert!(r.status().is_client_error(), "{}", r.status());
    // Nor the streamed export or the operations endpoints (the page's
    // assets have tags of their own, from the binary).
    for path in ["/v1/export?format=csv", "/healthz", "/openapi.json"] {
        let r = get_if(&app, path, Some("*")).await;
        assert_eq!(r.status(), StatusCode::OK, "{path}");
        assert!(r.headers().get("etag").is_none(), "{path}");
    }
}

#[tokio::test]
async fn a_304_is_decided_after_the_token_check_and_per_token_body() {
    let mut app = spawn_with(|c| c.tokens = Some("read:r,admin:a".into())).await;
    app.token = Some("r".into());
    let read = get_if(&app, "/v1/session", None).await;
    let read_tag = etag(&read);
    // Without a token the tag does not help: 401, not 304.
    app.token = None;
    let r = get_if(&app, "/v1/session", Some(&read_tag)).await;
    problem(r, StatusCode::UNAUTHORIZED, "Bearer").await;
    // Another token has another body (its role), so the read token's tag is
    // not a match for it.
    app.token = Some("a".into());
    let r = get_if(&app, "/v1/session", Some(&read_tag)).await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_ne!(etag(&r), read_tag);
    assert_eq!(json(r, StatusCode::OK).await["role"], "admin");
}

#[tokio::test]
async fn the_openapi_document_declares_the_etag_and_the_304() {
    let app = spawn().await;
    let doc = json(app.get("/openapi.json").await, StatusCode::OK).await;
    for path in ["/v1/outcomes", "/v1/selections", "/v1/taxonomy"] {
        let responses = &doc["paths"][path]["get"]["responses"];
        assert!(responses["304"].is_object(), "{path}");
        assert!(responses["200"]["headers"]["ETag"].is_object(), "{path}");
    }
    // Not on writes, nor on the CSV export.
    assert!(doc["paths"]["/v1/outcomes"]["post"]["responses"]["304"].is_null());
    assert!(doc["paths"]["/v1/export"]["get"]["responses"]["304"].is_null());
}

#[tokio::test]
async fn the_actions_list_counts_each_actions_selections() {
    let app = spawn().await;
    model(&app, "Apple").await;
    let list = json(app.get("/v1/actions").await, StatusCode::OK).await["items"].clone();
    assert_eq!(list[0]["selections"], 0);
    experience(&app, "Orange", true).await;
    experience(&app, "Orange", false).await;
    // A selection in another mode counts too; one answered `none` as well.
    let careful =
        json!({"action": "grasp", "mode": "careful", "object_class": "WineGlass", "name": "w"});
    json(
        app.post_json("/v1/models", &careful).await,
        StatusCode::CREATED,
    )
    .await;
    for (object, mode) in [("Banana", "careful"), ("Orange", "default")] {
        app.select(&json!({"action": "grasp", "mode": mode, "object_class": object}))
            .await;
    }
    let r = app.put_json("/v1/actions/stow", &json!({"tau": 0.7})).await;
    assert_eq!(r.status(), StatusCode::OK);
    let list = json(app.get("/v1/actions").await, StatusCode::OK).await["items"].clone();
    let counts: Vec<(String, i64)> = list
        .as_array()
        .unwrap()
        .iter()
        .map(|a| {
            (
                a["action"].as_str().unwrap().to_string(),
                a["selections"].as_i64().unwrap(),
            )
        })
        .collect();
    assert_eq!(counts, [("grasp".to_string(), 4), ("stow".to_string(), 0)]);
    // The single action's answer has no count.
    let one = json(app.get("/v1/actions/grasp").await, StatusCode::OK).await;
    assert!(one.get("selections").is_none(), "{one}");
}

#[tokio::test]
async fn the_page_and_its_assets_revalidate_with_their_etag() {
    let app = spawn().await;
    for path in ["/", "/ui/app.js", "/ui/app.css"] {
        let first = app.get(path).await;
        assert_eq!(first.status(), StatusCode::OK, "{path}");
        let tag = etag(&first);
        let body = first.text().await.unwrap();
        let again = get_if(&app, path, Some(&tag)).await;
        assert_eq!(again.status(), StatusCode::NOT_MODIFIED, "{path}");
        assert_eq!(etag(&again), tag);
        assert!(again.bytes().await.unwrap().is_empty());
        let other = get_if(&app, path, Some("\"x\"")).await;
        assert_eq!(other.status(), StatusCode::OK, "{path}");
        assert_eq!(other.text().await.unwrap(), body, "{path}");
    }
}
