use reqwest::StatusCode;

use crate::helpers::{HH, enc, json, problem, spawn};

#[tokio::test]
async fn class_by_local_name_and_by_encoded_iri() {
    let app = spawn().await;
    let a = json(app.get("/v1/classes/Apple").await, StatusCode::OK).await;
    assert_eq!(a["iri"], format!("{HH}Apple"));
    assert_eq!(a["depth"], 5);
    assert_eq!(a["parents"][0]["name"], "Fruit");
    let names: Vec<&str> = a["ancestors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["Fruit", "Food", "Object", "Thing"]);
    let b = json(
        app.get(&format!("/v1/classes/{}", enc(&format!("{HH}Apple"))))
            .await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(a, b);
}

#[tokio::test]
async fn unknown_class_is_404_with_suggestions() {
    let app = spawn().await;
    let p = problem(
        app.get("/v1/classes/Aple").await,
        StatusCode::NOT_FOUND,
        "unknown class 'Aple'",
    )
    .await;
    assert_eq!(p["suggestions"][0], "Apple");
}

#[tokio::test]
async fn a_huge_unknown_name_is_a_404_that_does_not_echo_it_whole() {
    let app = spawn().await;
    // 60 KB of name: no suggestions are searched, the detail shows 200
    // characters and an ellipsis, and nothing is registered.
    let huge = format!("Apple{}", "x".repeat(60_000));
    let body = serde_json::json!({"action": "grasp", "object_class": huge, "name": "m"});
    let p = problem(
        app.post_json("/v1/models", &body).await,
        StatusCode::NOT_FOUND,
        "unknown class 'Applexxx",
    )
    .await;
    let detail = p["detail"].as_str().unwrap();
    assert!(detail.len() < 400, "{} bytes", detail.len());
    assert!(
        detail.contains(&format!("{}…'", "x".repeat(195))),
        "{detail}"
    );
    assert_eq!(p["suggestions"], serde_json::json!([]));
    let models = json(app.get("/v1/models").await, StatusCode::OK).await;
    assert_eq!(models["items"], serde_json::json!([]));
    // Just over the suggestion cap, a near miss still gets none; a short
    // one still does.
    let p = problem(
        app.get(&format!("/v1/classes/{}", "Aple".repeat(300)))
            .await,
        StatusCode::NOT_FOUND,
        "unknown class",
    )
    .await;
    assert_eq!(p["suggestions"], serde_json::json!([]));
    let p = problem(
        app.get("/v1/classes/apple").await,
        StatusCode::NOT_FOUND,
        "apple",
    )
    .await;
    assert_eq!(p["suggestions"][0], "Apple");
}

#[tokio::test]
async fn similarity_is_wu_palmer() {
    let app = spawn().await;
    let s = json(
        app.get("/v1/similarity?a=Apple&b=Orange").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(s["similarity"], 0.8);
    assert_eq!(s["lcs"]["name"], "Fruit");
    assert_eq!(
        (s["depth_a"].as_u64(), s["depth_lcs"].as_u64()),
        (Some(5), Some(4))
    );
    problem(
        app.get("/v1/similarity?a=Apple").await,
        StatusCode::BAD_REQUEST,
        "b",
    )
    .await;
    problem(
        app.get("/v1/similarity?a=Apple&b=Nope").await,
        StatusCode::NOT_FOUND,
        "Nope",
    )
    .await;
}

#[tokio::test]
async fn class_list_is_searchable_and_paginated() {
    let app = spawn().await;
    let page = json(
        app.get("/v1/classes?search=ball&limit=2").await,
        StatusCode::OK,
    )
    .await;
    assert_eq!(page["items"].as_array().unwrap().len(), 2);
    let cursor = page["next_cursor"]
        .as_str()
        .expect("more pages")
        .to_string();
    let mut seen: Vec<String> = page["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["name"].as_str().unwrap().to_string())
        .collect();
    let mut next = Some(cursor);
    while let Some(c) = next {
        let p = json(
            app.get(&format!("/v1/classes?search=ball&limit=2&cursor={c}"))
                .await,
            StatusCode::OK,
        )
        .await;
        seen.extend(
            p["items"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x["name"].as_str().unwrap().to_string()),
        );
        next = p["next_cursor"].as_str().map(str::to_string);
    }
    for b in ["TennisBall", "Baseball", "Racquetball", "Ball"] {
        assert!(seen.iter().any(|s| s == b), "{b} in {seen:?}");
    }
    let mut dedup = seen.clone();
    dedup.sort();
    dedup.dedup();
    assert_eq!(dedup.len(), seen.len(), "pages do not overlap");
    problem(
        app.get("/v1/classes?limit=0").await,
        StatusCode::BAD_REQUEST,
        "limit",
    )
    .await;
    problem(
        app.get("/v1/classes?cursor=!!").await,
        StatusCode::BAD_REQUEST,
        "cursor",
    )
    .await;
}
