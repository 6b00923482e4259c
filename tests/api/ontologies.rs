use reqwest::StatusCode;

use crate::helpers::{json, problem, spawn};

const TINY: &str = r#"@prefix owl: <http://www.w3.org/2002/07/owl#> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
@prefix : <http://example.org/tiny#> .
:Fruit a owl:Class .
:Apple a owl:Class ; rdfs:subClassOf :Fruit .
"#;

#[tokio::test]
async fn upload_makes_a_new_active_version() {
    let app = spawn().await;
    let first = json(app.get("/v1/ontologies/active").await, StatusCode::OK).await;
    let up = json(
        app.post_raw("/v1/ontologies", "text/turtle", TINY.as_bytes().to_vec())
            .await,
        StatusCode::CREATED,
    )
    .await;
    assert_eq!(up["classes"], 3);
    assert_eq!(up["subclass_edges"], 1);
    assert_eq!(up["max_depth"], 3);
    assert_eq!(up["sha256"].as_str().unwrap().len(), 64);
    let active = json(app.get("/v1/ontologies/active").await, StatusCode::OK).await;
    assert_eq!(active["id"], up["id"]);
    assert_ne!(active["id"], first["id"]);
    let list = json(app.get("/v1/ontologies").await, StatusCode::OK).await;
    assert_eq!(list["items"].as_array().unwrap().len(), 2);
    json(app.get("/v1/classes/Apple").await, StatusCode::OK).await;
    problem(
        app.get("/v1/classes/Mug").await,
        StatusCode::NOT_FOUND,
        "Mug",
    )
    .await;
}

#[tokio::test]
async fn bad_ontologies_are_rejected_without_a_change() {
    let app = spawn().await;
    let before = json(app.get("/v1/ontologies/active").await, StatusCode::OK).await;
    let laughs = {
        let mut d =
            String::from("<?xml version=\"1.0\"?>\n<!DOCTYPE rdf:RDF [\n<!ENTITY l0 \"lol\">\n");
        for i in 1..10 {
            let prev = format!("&l{};", i - 1).repeat(10);
            d.push_str(&format!("<!ENTITY l{i} \"{prev}\">\n"));
        }
        d.push_str("]>\n<rdf:RDF xmlns:rdf=\"http://www.w3.org/1999/02/22-rdf-syntax-ns#\" xmlns:rdfs=\"http://www.w3.org/2000/01/rdf-schema#\"><rdf:Description rdf:about=\"http://x#A\"><rdfs:label>&l9;</rdfs:label></rdf:Description></rdf:RDF>");
        d
    };
    let cases: Vec<(&str, Vec<u8>, StatusCode, &str)> = vec![
        ("application/rdf+xml", b"<rdf:RDF".to_vec(), StatusCode::UNPROCESSABLE_ENTITY, "syntax"),
        ("text/turtle", b"@prefix : <x> . :a :b".to_vec(), StatusCode::UNPROCESSABLE_ENTITY, "syntax"),
        ("text/turtle", b"@prefix : <http://x#> . :a :b :c .".to_vec(), StatusCode::UNPROCESSABLE_ENTITY, "no classes"),
        (
            "text/turtle",
            b"@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> . <http://x#A> rdfs:subClassOf <http://x#B> . <http://x#B> rdfs:subClassOf <http://x#A> .".to_vec(),
            StatusCode::UNPROCESSABLE_ENTITY,
            "cycle",
        ),
        ("application/rdf+xml", laughs.into_bytes(), StatusCode::UNPROCESSABLE_ENTITY, "DTD"),
        ("application/owl+xml", b"<x/>".to_vec(), StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported"),
        ("application/json", b"{}".to_vec(), StatusCode::UNPROCESSABLE_ENTITY, "format"),
    ];
    for (ct, body, status, needle) in cases {
        problem(
            app.post_raw("/v1/ontologies", ct, body).await,
            status,
            needle,
        )
        .await;
    }
    let after = json(app.get("/v1/ontologies/active").await, StatusCode::OK).await;
    assert_eq!(before, after);
    let list = json(app.get("/v1/ontologies").await, StatusCode::OK).await;
    assert_eq!(list["items"].as_array().unwrap().len(), 1);
}

#[tokio::test]
async fn oversized_upload_is_413() {
    let app = crate::helpers::spawn_with(|c| c.max_ontology = 1000).await;
    let body = vec![b' '; 5000];
    let r = app.post_raw("/v1/ontologies", "text/turtle", body).await;
    // The body limit is the framework's rejection: still a problem document.
    crate::helpers::problem(r, StatusCode::PAYLOAD_TOO_LARGE, "request body too large").await;
    let list = json(app.get("/v1/ontologies").await, StatusCode::OK).await;
    assert_eq!(list["items"].as_array().unwrap().len(), 1);
}

/// The household classes under another hierarchy: Apple and Orange directly
/// under Food, no Mug at all.
const REARRANGED: &str = r#"@prefix owl: <http://www.w3.org/2002/07/owl#> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
@prefix : <https://suitgraph.dev/ontologies/household#> .
:Food a owl:Class .
:Apple a owl:Class ; rdfs:subClassOf :Food .
:Orange a owl:Class ; rdfs:subClassOf :Food .
"#;

#[tokio::test]
async fn replacing_the_ontology_keeps_every_outcome() {
    use crate::helpers::{HH, spawn};
    use serde_json::json;
    let app = spawn().await;
    for class in ["Apple", "Mug"] {
        let body =
            json!({"action": "grasp", "object_class": class, "name": format!("grasp-{class}")});
        json(
            app.post_json("/v1/models", &body).await,
            StatusCode::CREATED,
        )
        .await;
    }
    for success in [true, true, false] {
        let body = json!({"action": "grasp", "object_class": "Orange", "model_class": "Apple", "success": success});
        app.report(&body).await;
    }
    let before = json(
        app.get("/v1/clusters/Orange?action=grasp").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(before["candidates"][0]["similarity"], 0.8);
    assert_eq!(before["candidates"][0]["successes"], 2);

    // It lacks Mug, which has a model: that needs a confirmation (issue 18,
    // finding 7), which is given here.
    let refused = problem(
        app.post_raw(
            "/v1/ontologies",
            "text/turtle",
            REARRANGED.as_bytes().to_vec(),
        )
        .await,
        StatusCode::CONFLICT,
        "would orphan 1 active model(s)",
    )
    .await;
    assert_eq!(refused["orphans"]["models"], 1, "{refused}");
    let up = json(
        app.post_raw(
            "/v1/ontologies?orphan=allow",
            "text/turtle",
            REARRANGED.as_bytes().to_vec(),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    let warnings = up["warnings"].as_array().unwrap();
    assert!(
        warnings
            .iter()
            .any(|w| w.as_str().unwrap().contains(&format!("{HH}Mug"))),
        "{warnings:?}"
    );
    // Same experience, new similarity: Food (depth 2) is the LCS of two depth-3 classes.
    let after = json(
        app.get("/v1/clusters/Orange?action=grasp").await,
        StatusCode::OK,
    )
    .await;
    let c = &after["candidates"][0];
    assert_eq!(
        (c["successes"].as_u64(), c["failures"].as_u64()),
        (Some(2), Some(1))
    );
    assert!((c["similarity"].as_f64().unwrap() - 2.0 / 3.0).abs() < 1e-12);
    assert_eq!(c["mean"], 4.0 / 7.0);
    let outcomes = json(app.get("/v1/outcomes").await, StatusCode::OK).await;
    assert_eq!(outcomes["items"].as_array().unwrap().len(), 3);

    // Back to the household ontology: the Mug model is usable again.
    let household = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/ontologies/household.owl"
    ))
    .unwrap();
    json(
        app.post_raw("/v1/ontologies", "application/rdf+xml", household)
            .await,
        StatusCode::CREATED,
    )
    .await;
    let mug = json(
        app.get("/v1/clusters/WineGlass?action=grasp").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(mug["candidates"][0]["object_class"]["name"], "Mug");
    let again = json(
        app.get("/v1/clusters/Orange?action=grasp").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(again["candidates"][0]["successes"], 2);
}

/// A `layers` x `width` ladder in Turtle: every class below the first layer
/// has every class of the layer above as a parent.
fn ladder_turtle(width: usize, layers: usize) -> String {
    let mut t = String::from(
        "@prefix owl: <http://www.w3.org/2002/07/owl#> .\n\
         @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n\
         @prefix : <http://example.org/ladder#> .\n",
    );
    for l in 0..layers {
        for k in 0..width {
            t.push_str(&format!(":L{l}_{k} a owl:Class"));
            if l > 0 {
                for j in 0..width {
                    t.push_str(&format!(" ; rdfs:subClassOf :L{}_{j}", l - 1));
                }
            }
            t.push_str(" .\n");
        }
    }
    t
}

#[tokio::test]
async fn an_ontology_over_the_ancestor_budget_is_a_422_without_a_change() {
    let app = crate::helpers::spawn_with(|c| c.max_ancestor_entries = 1_000_000).await;
    let before = json(app.get("/v1/ontologies/active").await, StatusCode::OK).await;
    // 30,000 classes in one chain: 450 million entries, 1 MB of Turtle.
    let chain = suitgraph::ontology::generate::tree_turtle(30_000, 1);
    let p = problem(
        app.post_raw("/v1/ontologies", "text/turtle", chain.into_bytes())
            .await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "--max-ancestor-entries",
    )
    .await;
    let detail = p["detail"].as_str().unwrap();
    for part in [
        "SUITGRAPH_MAX_ANCESTOR_ENTRIES",
        "more than 1000000 ancestor entries",
        "of 30001 classes",
    ] {
        assert!(detail.contains(part), "{part}: {detail}");
    }
    let after = json(app.get("/v1/ontologies/active").await, StatusCode::OK).await;
    assert_eq!(before, after);
    json(app.get("/v1/classes/Apple").await, StatusCode::OK).await;

    // A width-3 ladder with 3^199 paths needs only 180,301 entries: it loads.
    let ladder = ladder_turtle(3, 200);
    let up = json(
        app.post_raw("/v1/ontologies", "text/turtle", ladder.into_bytes())
            .await,
        StatusCode::CREATED,
    )
    .await;
    assert_eq!(up["classes"], 601);
    assert_eq!(up["max_depth"], 201);
    let s = json(
        app.get("/v1/similarity?a=L199_0&b=L199_2").await,
        StatusCode::OK,
    )
    .await;
    assert!(s["similarity"].as_f64().unwrap() > 0.99, "{s}");
}

#[tokio::test]
async fn an_ontology_file_over_the_ancestor_budget_is_a_start_up_error() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("chain.ttl");
    std::fs::write(&file, suitgraph::ontology::generate::tree_turtle(3_000, 1)).unwrap();
    let mut config = suitgraph::config::ServeConfig::for_database(crate::helpers::db_path(&dir));
    config.ontology = Some(file.clone());
    config.max_ancestor_entries = 100_000;
    let message = match suitgraph::app::build(config.clone()).await {
        Ok(_) => panic!("a chain over the budget must not start"),
        Err(e) => e.to_string(),
    };
    assert!(message.contains("chain.ttl"), "{message}");
    assert!(message.contains("--max-ancestor-entries"), "{message}");
    // With room for the 4.5 million entries it starts.
    config.max_ancestor_entries = 4_600_000;
    suitgraph::app::build(config)
        .await
        .expect("starts within the budget");
}

/// Everything an upload could change, as the API shows it.
async fn catalog_dump(app: &crate::helpers::TestApp) -> Vec<serde_json::Value> {
    let mut out = Vec::new();
    for path in [
        "/v1/ontologies",
        "/v1/ontologies/active",
        "/v1/models",
        "/v1/actions",
        "/v1/classes?limit=1000",
        "/v1/suitability?include_untried=true",
    ] {
        out.push(json(app.get(path).await, StatusCode::OK).await);
    }
    let posteriors = app.get("/v1/export/posteriors?format=jsonl").await;
    out.push(serde_json::Value::String(posteriors.text().await.unwrap()));
    out
}

#[tokio::test]
async fn a_dry_run_says_what_an_upload_would_change_and_stores_nothing() {
    use crate::helpers::HH;
    let app = spawn().await;
    let apple = app.register("grasp", "Apple").await;
    app.report_many("grasp", "Orange", "Apple", 2, 1).await;
    app.select(&serde_json::json!({"action": "grasp", "object_class": "Banana", "seed": 1}))
        .await;
    let before = catalog_dump(&app).await;
    let household = before[1]["classes"].as_i64().unwrap();

    let d = json(
        app.post_raw(
            "/v1/ontologies?dry_run=true",
            "text/turtle",
            TINY.as_bytes().to_vec(),
        )
        .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(d["dry_run"], true);
    assert_eq!(d["classes"], 3);
    assert_eq!(d["sha256"].as_str().unwrap().len(), 64);
    // owl:Thing is in both; every other class differs.
    assert_eq!(d["classes_added"], 2);
    assert_eq!(
        d["classes_added_sample"],
        serde_json::json!([
            "http://example.org/tiny#Apple",
            "http://example.org/tiny#Fruit"
        ])
    );
    assert_eq!(d["classes_removed"].as_i64().unwrap(), household - 1);
    let removed = d["classes_removed_sample"].as_array().unwrap();
    assert_eq!(removed.len(), 20);
    assert!(removed.windows(2).all(|w| w[0].as_str() < w[1].as_str()));
    assert!(removed.iter().all(|r| r.as_str().unwrap().starts_with(HH)));
    assert_eq!(d["orphaned_models"], serde_json::json!([apple]));
    assert_eq!(d["orphaned_pairs"], 1);
    assert_eq!(d["orphaned_outcomes"], 3);
    assert_eq!(d["orphaned_states"], 1, "Banana's P_t");
    // Issue 18, finding 7: the same report, with examples, as the 409 an
    // unconfirmed upload gets.
    assert_eq!(d["needs_confirmation"], true);
    let orphans = serde_json::json!({
        "models": 1,
        "model_examples": [{"id": apple, "action": "grasp", "mode": "default",
                            "object_class": format!("{HH}Apple")}],
        "pairs": 1, "outcomes": 3, "states": 1,
        "class_examples": [format!("{HH}Apple"), format!("{HH}Banana"), format!("{HH}Orange")],
    });
    assert_eq!(d["orphans"], orphans);
    assert_eq!(catalog_dump(&app).await, before, "a dry run stores nothing");

    // The active version itself changes nothing and orphans nothing.
    let source = std::fs::read(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("ontologies/household.owl"),
    )
    .unwrap();
    let same = json(
        app.post_raw("/v1/ontologies?dry_run=true", "application/rdf+xml", source)
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(same["sha256"], before[1]["sha256"]);
    assert_eq!(
        (
            same["classes_added"].as_i64(),
            same["classes_removed"].as_i64(),
            same["orphaned_pairs"].as_i64(),
            same["orphaned_states"].as_i64()
        ),
        (Some(0), Some(0), Some(0), Some(0))
    );
    assert_eq!(same["orphaned_models"], serde_json::json!([]));
    assert_eq!(same["needs_confirmation"], false);

    // A bad document is refused like an upload; dry_run=false uploads.
    problem(
        app.post_raw(
            "/v1/ontologies?dry_run=true",
            "text/turtle",
            b"@prefix".to_vec(),
        )
        .await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "",
    )
    .await;
    problem(
        app.post_raw(
            "/v1/ontologies?dry_run=perhaps",
            "text/turtle",
            TINY.as_bytes().to_vec(),
        )
        .await,
        StatusCode::BAD_REQUEST,
        "dry_run",
    )
    .await;
    assert_eq!(catalog_dump(&app).await, before);
    // The upload itself is refused with what the dry run reported, and
    // stores nothing, until it is confirmed.
    for query in ["dry_run=false", "orphan=refuse"] {
        let p = problem(
            app.post_raw(
                &format!("/v1/ontologies?{query}"),
                "text/turtle",
                TINY.as_bytes().to_vec(),
            )
            .await,
            StatusCode::CONFLICT,
            "would orphan 1 active model(s), 1 pair-count row(s) holding 3 outcome(s), 1 P_t row(s)",
        )
        .await;
        assert_eq!(p["orphans"], orphans, "{query}");
        assert_eq!(p["confirm"], "orphan=allow");
        assert!(
            p["detail"].as_str().unwrap().contains("?orphan=allow"),
            "{p}"
        );
        assert_eq!(catalog_dump(&app).await, before, "{query}: nothing stored");
    }
    problem(
        app.post_raw(
            "/v1/ontologies?orphan=yes",
            "text/turtle",
            TINY.as_bytes().to_vec(),
        )
        .await,
        StatusCode::BAD_REQUEST,
        "orphan",
    )
    .await;
    let up = json(
        app.post_raw(
            "/v1/ontologies?dry_run=false&orphan=allow",
            "text/turtle",
            TINY.as_bytes().to_vec(),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    assert_eq!(up["active"], true);
    assert!(up.get("dry_run").is_none());
}

#[tokio::test]
async fn an_earlier_version_can_be_made_active_again() {
    let app = spawn().await;
    app.register("grasp", "Apple").await;
    app.report_many("grasp", "Orange", "Apple", 2, 0).await;
    let household = json(app.get("/v1/ontologies/active").await, StatusCode::OK).await;
    let suit = "/v1/suitability?action=grasp&object_class=Orange";
    let standing = json(app.get(suit).await, StatusCode::OK).await;
    let tiny = json(
        app.post_raw(
            "/v1/ontologies?orphan=allow",
            "text/turtle",
            TINY.as_bytes().to_vec(),
        )
        .await,
        StatusCode::CREATED,
    )
    .await;
    problem(app.get(suit).await, StatusCode::NOT_FOUND, "Orange").await;

    let back = json(
        app.post_json(
            &format!("/v1/ontologies/{}/activate", household["id"]),
            &serde_json::json!({}),
        )
        .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(back["id"], household["id"]);
    assert_eq!(back["active"], true);
    assert_eq!(back["sha256"], household["sha256"]);
    let active = json(app.get("/v1/ontologies/active").await, StatusCode::OK).await;
    assert_eq!(active["id"], household["id"]);
    // Experience is keyed by IRI: Orange stands as before the switch.
    assert_eq!(json(app.get(suit).await, StatusCode::OK).await, standing);
    problem(
        app.get("/v1/classes/http%3A%2F%2Fexample.org%2Ftiny%23Fruit")
            .await,
        StatusCode::NOT_FOUND,
        "",
    )
    .await;
    let list = json(app.get("/v1/ontologies").await, StatusCode::OK).await;
    let flags: Vec<(i64, bool)> = list["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| (o["id"].as_i64().unwrap(), o["active"].as_bool().unwrap()))
        .collect();
    assert_eq!(
        flags,
        [
            (tiny["id"].as_i64().unwrap(), false),
            (household["id"].as_i64().unwrap(), true)
        ]
    );

    problem(
        app.post_json("/v1/ontologies/999/activate", &serde_json::json!({}))
            .await,
        StatusCode::NOT_FOUND,
        "999",
    )
    .await;
    let still = json(app.get("/v1/ontologies/active").await, StatusCode::OK).await;
    assert_eq!(still["id"], household["id"]);
    // And forward again, which orphans Apple's model and its experience
    // again: refused until confirmed, like an upload.
    let forward = format!("/v1/ontologies/{}/activate", tiny["id"]);
    let p = problem(
        app.post_json(&forward, &serde_json::json!({})).await,
        StatusCode::CONFLICT,
        "would orphan 1 active model(s)",
    )
    .await;
    assert_eq!(p["orphans"]["pairs"], 1, "{p}");
    let still = json(app.get("/v1/ontologies/active").await, StatusCode::OK).await;
    assert_eq!(still["id"], household["id"]);
    let again = json(
        app.post_json(&format!("{forward}?orphan=allow"), &serde_json::json!({}))
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(again["id"], tiny["id"]);
    json(app.get("/v1/classes/Fruit").await, StatusCode::OK).await;
}
