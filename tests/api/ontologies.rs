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
    assert_eq!(list.as_array().unwrap().len(), 2);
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
        ("application/json", b"{}".to_vec(), StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported"),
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
    assert_eq!(list.as_array().unwrap().len(), 1);
}

#[tokio::test]
async fn oversized_upload_is_413() {
    let app = crate::helpers::spawn_with(|c| c.max_ontology = 1000).await;
    let body = vec![b' '; 5000];
    let r = app.post_raw("/v1/ontologies", "text/turtle", body).await;
    assert_eq!(r.status(), StatusCode::PAYLOAD_TOO_LARGE);
}
