//! `GET /v1/export`: the outcome history as CSV or JSON lines.

use reqwest::StatusCode;
use serde_json::{Value, json};

use crate::helpers::{HH, TestApp, json, problem, spawn};

/// Splits one CSV record into fields (RFC 4180 quoting), enough for the test.
fn parse_csv(text: &str) -> Vec<Vec<String>> {
    let mut records = Vec::new();
    let mut record = Vec::new();
    let mut field = String::new();
    let mut quoted = false;
    let mut chars = text.chars().peekable();
    while let Some(ch) = chars.next() {
        match (quoted, ch) {
            (true, '"') if chars.peek() == Some(&'"') => {
                chars.next();
                field.push('"');
            }
            (true, '"') => quoted = false,
            (true, c) => field.push(c),
            (false, '"') => quoted = true,
            (false, ',') => record.push(std::mem::take(&mut field)),
            (false, '\r') => {}
            (false, '\n') => {
                record.push(std::mem::take(&mut field));
                records.push(std::mem::take(&mut record));
            }
            (false, c) => field.push(c),
        }
    }
    assert!(
        field.is_empty() && record.is_empty(),
        "ends with a line break"
    );
    records
}

async fn seed(app: &TestApp) -> Value {
    app.register("grasp", "Apple").await;
    app.register("stow", "Apple").await;
    let sel = app
        .select(&json!({"action": "grasp", "object_class": "Banana", "robot_id": "r1", "seed": 5}))
        .await;
    let tricky = json!({"note": "slipped, \"badly\"\nretry", "n": 2});
    app.report(&json!({"selection_id": sel["selection_id"], "success": false, "robot_id": "r1", "details": tricky})).await;
    app.report_many("grasp", "Orange", "Apple", 2, 1).await;
    app.report_many("stow", "Orange", "Apple", 1, 0).await;
    sel
}

#[tokio::test]
async fn csv_has_a_header_and_one_quoted_row_per_outcome() {
    let app = spawn().await;
    let sel = seed(&app).await;
    let r = app.get("/v1/export").await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()["content-type"], "text/csv");
    let text = r.text().await.unwrap();
    let rows = parse_csv(&text);
    assert_eq!(
        rows[0],
        [
            "outcome_id",
            "created_at",
            "robot_id",
            "action",
            "mode",
            "object_class",
            "model_class",
            "model_id",
            "success",
            "selection_id",
            "decision",
            "selection_t",
            "policy",
            "propensity",
            "propensity_method",
            "candidates",
            "details"
        ]
    );
    assert_eq!(rows.len(), 1 + 5);
    let first = &rows[1];
    assert_eq!(first[2], "r1");
    assert_eq!(first[3], "grasp");
    assert_eq!(first[4], "default");
    assert_eq!(first[5], format!("{HH}Banana"));
    assert_eq!(first[6], format!("{HH}Apple"));
    assert_eq!(first[7], sel["model"]["id"].to_string());
    assert_eq!(first[8], "false");
    assert_eq!(first[9], sel["selection_id"].to_string());
    assert_eq!(first[10], "generalised");
    assert_eq!(first[11], sel["t"].to_string());
    // Issue 20: the policy, the propensity and what the selection chose
    // from, so that the log alone can evaluate another policy.
    assert_eq!(first[12], "paper");
    assert_eq!(
        first[13].parse::<f64>().ok(),
        sel["propensity"].as_f64(),
        "{first:?}"
    );
    assert_eq!(first[14], "exact");
    let candidates: Value = serde_json::from_str(&first[15]).unwrap();
    assert_eq!(
        candidates,
        json!([{
            "model_class": format!("{HH}Apple"),
            "similarity": sel["candidates"][0]["similarity"],
            "successes": 0, "failures": 0, "alpha": 2.0, "beta": 2.0,
            "prior": 1.0, "excluded": false, "chosen": true
        }])
    );
    let details: Value = serde_json::from_str(&first[16]).unwrap();
    assert_eq!(details["note"], "slipped, \"badly\"\nretry");
    // Direct reports have no selection context.
    assert!(rows[2][9..16].iter().all(String::is_empty), "{:?}", rows[2]);
    let ids: Vec<i64> = rows[1..].iter().map(|r| r[0].parse().unwrap()).collect();
    assert!(ids.windows(2).all(|w| w[0] < w[1]), "oldest first: {ids:?}");

    // Filters.
    let stow = parse_csv(
        &app.get("/v1/export?format=csv&action=stow")
            .await
            .text()
            .await
            .unwrap(),
    );
    assert_eq!(stow.len(), 2);
    assert_eq!(stow[1][3], "stow");
    let none = parse_csv(
        &app.get("/v1/export?action=grasp&mode=gentle")
            .await
            .text()
            .await
            .unwrap(),
    );
    assert_eq!(none.len(), 1, "just the header");
}

#[tokio::test]
async fn jsonl_is_one_object_per_line() {
    let app = spawn().await;
    let sel = seed(&app).await;
    let r = app.get("/v1/export?format=jsonl&action=grasp").await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()["content-type"], "application/x-ndjson");
    let text = r.text().await.unwrap();
    let lines: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 4);
    assert_eq!(lines[0]["selection_id"], sel["selection_id"]);
    assert_eq!(lines[0]["decision"], "generalised");
    assert_eq!(lines[0]["success"], false);
    assert_eq!(lines[0]["details"]["n"], 2);
    assert_eq!(lines[0]["policy"], "paper");
    assert_eq!(lines[0]["propensity"], sel["propensity"]);
    assert_eq!(lines[0]["propensity_method"], "exact");
    assert_eq!(lines[0]["candidates"][0]["chosen"], true);
    assert_eq!(lines[0]["candidates"][0]["alpha"], 2.0);
    assert_eq!(lines[1]["selection_id"], Value::Null);
    assert_eq!(lines[1]["propensity"], Value::Null);
    assert_eq!(lines[1]["candidates"], Value::Null);
    assert_eq!(lines[1]["success"], true);
    assert_eq!(lines[1]["robot_id"], "robot-0");
    // The export agrees with the outcome listing.
    let listed = json(app.get("/v1/outcomes?action=grasp").await, StatusCode::OK).await;
    let listed_ids: Vec<&Value> = listed["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| &o["outcome_id"])
        .collect();
    let exported_ids: Vec<&Value> = lines.iter().map(|l| &l["outcome_id"]).collect();
    assert_eq!(listed_ids, exported_ids);

    let empty = spawn().await;
    let r = empty.get("/v1/export?format=jsonl").await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.text().await.unwrap(), "");
}

#[tokio::test]
async fn long_histories_stream_across_pages() {
    let app = spawn().await;
    app.register("grasp", "Apple").await;
    // More than one page (500 rows).
    let n = 1203;
    let mut handles = Vec::new();
    let app = std::sync::Arc::new(app);
    for w in 0..8 {
        let app = std::sync::Arc::clone(&app);
        handles.push(tokio::spawn(async move {
            for i in (w..n).step_by(8) {
                let body = json!({"action": "grasp", "object_class": "Orange", "model_class": "Apple", "success": i % 3 == 0});
                let r = app.post_json("/v1/outcomes", &body).await;
                assert_eq!(r.status(), StatusCode::CREATED);
            }
        }));
    }
    for h in handles {
        h.await.unwrap();
    }
    let text = app
        .get("/v1/export?format=jsonl")
        .await
        .text()
        .await
        .unwrap();
    let ids: Vec<i64> = text
        .lines()
        .map(|l| {
            serde_json::from_str::<Value>(l).unwrap()["outcome_id"]
                .as_i64()
                .unwrap()
        })
        .collect();
    assert_eq!(ids.len(), n);
    assert_eq!(ids, (1..=n as i64).collect::<Vec<_>>());
    let csv = parse_csv(&app.get("/v1/export").await.text().await.unwrap());
    assert_eq!(csv.len(), n + 1);
}

#[tokio::test]
async fn bad_export_requests_are_problems() {
    let app = spawn().await;
    problem(
        app.get("/v1/export?format=xml").await,
        StatusCode::BAD_REQUEST,
        "format",
    )
    .await;
    problem(
        app.get("/v1/export?format=").await,
        StatusCode::BAD_REQUEST,
        "format",
    )
    .await;
    problem(
        app.get("/v1/export?action=").await,
        StatusCode::UNPROCESSABLE_ENTITY,
        "action",
    )
    .await;
}

#[tokio::test]
async fn csv_neutralises_formulas_and_jsonl_keeps_them() {
    let app = spawn().await;
    app.register("grasp", "Apple").await;
    let robots = [
        "=HYPERLINK(\"http://evil\")",
        "+SUM(1,2)",
        "-2+3",
        "@SUM(1)",
    ];
    for robot in robots {
        let body = json!({"action": "grasp", "object_class": "Orange", "model_class": "Apple",
            "success": true, "robot_id": robot, "details": "=1+1"});
        app.report(&body).await;
    }
    let csv = parse_csv(&app.get("/v1/export").await.text().await.unwrap());
    let cells: Vec<&str> = csv[1..].iter().map(|r| r[2].as_str()).collect();
    let guarded: Vec<String> = robots.iter().map(|r| format!("'{r}")).collect();
    assert_eq!(cells, guarded);
    // details is JSON text: a JSON string starts with a quote, no trigger.
    assert_eq!(csv[1][16], "\"=1+1\"");
    // Numeric columns are untouched.
    assert!(csv[1][0].parse::<i64>().is_ok(), "{:?}", csv[1]);

    let text = app
        .get("/v1/export?format=jsonl")
        .await
        .text()
        .await
        .unwrap();
    let lines: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let verbatim: Vec<&str> = lines
        .iter()
        .map(|l| l["robot_id"].as_str().unwrap())
        .collect();
    assert_eq!(verbatim, robots);
    assert_eq!(lines[0]["details"], "=1+1");
}

/// The Beta posterior `/v1/suitability` shows for a pair, to compare the
/// export against.
async fn shown_pair(app: &TestApp, action: &str, object: &str, model: &str) -> Value {
    let s = json(
        app.get(&format!(
            "/v1/suitability?action={action}&object_class={object}"
        ))
        .await,
        StatusCode::OK,
    )
    .await;
    s["objects"][0]["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["object_class"]["name"] == model)
        .unwrap_or_else(|| panic!("{model} in {s}"))
        .clone()
}

#[tokio::test]
async fn posteriors_export_one_row_per_pair_in_csv_and_jsonl() {
    let app = spawn().await;
    let sel = seed(&app).await;
    // stow's hyperparameters change its posterior; the export follows them.
    let r = app
        .put_json(
            "/v1/actions/stow",
            &json!({"posterior": "conjugate", "alpha0": 2.0}),
        )
        .await;
    assert_eq!(r.status(), StatusCode::OK);
    let banana_model = sel["model"]["object_class"]["iri"]
        .as_str()
        .unwrap_or(&format!("{HH}Apple"))
        .to_string();

    let r = app.get("/v1/export/posteriors?format=csv").await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()["content-type"], "text/csv");
    let rows = parse_csv(&r.text().await.unwrap());
    assert_eq!(
        rows[0],
        [
            "action",
            "mode",
            "object_class",
            "model_class",
            "successes",
            "failures",
            "alpha",
            "beta",
            "mean",
            "interval_90_low",
            "interval_90_high",
            "lineage"
        ]
    );
    // Each pair's counts are its model's lineage: grasp's Apple model is
    // model 1, stow's model 2, each the first of its lineage.
    let lineages: Vec<&str> = rows[1..].iter().map(|r| r[11].as_str()).collect();
    assert_eq!(lineages, ["1", "1", "2"]);
    let keys: Vec<(&str, &str, &str)> = rows[1..]
        .iter()
        .map(|r| (r[0].as_str(), r[2].as_str(), r[3].as_str()))
        .collect();
    let banana = format!("{HH}Banana");
    let orange = format!("{HH}Orange");
    let apple = format!("{HH}Apple");
    assert_eq!(
        keys,
        [
            ("grasp", banana.as_str(), banana_model.as_str()),
            ("grasp", orange.as_str(), apple.as_str()),
            ("stow", orange.as_str(), apple.as_str()),
        ]
    );
    let num = |s: &str| s.parse::<f64>().unwrap();
    for (row, (action, object, successes, failures)) in rows[1..]
        .iter()
        .skip(1)
        .zip([("grasp", "Orange", 2, 1), ("stow", "Orange", 1, 0)])
    {
        assert_eq!(row[1], "default");
        assert_eq!(
            (row[4].as_str(), row[5].as_str()),
            (&*successes.to_string(), &*failures.to_string())
        );
        let shown = shown_pair(&app, action, object, "Apple").await;
        assert_eq!(num(&row[6]), shown["alpha"].as_f64().unwrap(), "{row:?}");
        assert_eq!(num(&row[7]), shown["beta"].as_f64().unwrap(), "{row:?}");
        assert_eq!(num(&row[8]), shown["mean"].as_f64().unwrap(), "{row:?}");
        // The views' `interval` is the same equal-tailed 90% interval.
        let (low, high) = (num(&row[9]), num(&row[10]));
        let close = |a: f64, b: &Value| (a - b.as_f64().unwrap()).abs() < 1e-12;
        assert!(close(low, &shown["interval"][0]), "{row:?} {shown}");
        assert!(close(high, &shown["interval"][1]), "{row:?} {shown}");
        assert!(low < num(&row[8]) && num(&row[8]) < high, "{row:?}");
    }
    // conjugate with alpha0 = 2, beta0 = 3 after 1 success: Beta(3, 3).
    assert_eq!((num(&rows[3][6]), num(&rows[3][7])), (3.0, 3.0));

    let r = app
        .get("/v1/export/posteriors?format=jsonl&action=grasp")
        .await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(r.headers()["content-type"], "application/x-ndjson");
    let text = r.text().await.unwrap();
    let lines: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2, "{text}");
    for (line, csv) in lines.iter().zip(&rows[1..]) {
        assert_eq!(line["action"], "grasp");
        assert_eq!(line["object_class"], csv[2].as_str());
        assert_eq!(line["model_class"], csv[3].as_str());
        assert_eq!(line["successes"].as_u64().unwrap().to_string(), csv[4]);
        assert_eq!(line["alpha"].as_f64().unwrap(), num(&csv[6]));
        assert_eq!(line["interval_90_high"].as_f64().unwrap(), num(&csv[10]));
        assert_eq!(line["lineage"].as_i64().unwrap().to_string(), csv[11]);
    }

    let empty = app.get("/v1/export/posteriors?action=push").await;
    assert_eq!(
        parse_csv(&empty.text().await.unwrap()).len(),
        1,
        "a header only"
    );
    problem(
        app.get("/v1/export/posteriors?format=xml").await,
        StatusCode::BAD_REQUEST,
        "format",
    )
    .await;
}

#[tokio::test]
async fn posterior_csv_guards_text_cells_against_formulas() {
    let app = spawn().await;
    // The mode is known once a model is registered in it.
    let model = json!({"action": "grasp", "mode": "=cmd|x", "object_class": "Apple", "name": "a"});
    assert_eq!(
        app.post_json("/v1/models", &model).await.status(),
        StatusCode::CREATED
    );
    let body = json!({"action": "grasp", "mode": "=cmd|x", "object_class": "Orange",
                      "model_class": "Apple", "success": true});
    app.report(&body).await;
    let csv = parse_csv(&app.get("/v1/export/posteriors").await.text().await.unwrap());
    assert_eq!(csv[1][1], "'=cmd|x");
    assert_eq!(csv[1][4], "1");
    let jsonl = app
        .get("/v1/export/posteriors?format=jsonl")
        .await
        .text()
        .await
        .unwrap();
    let line: Value = serde_json::from_str(jsonl.trim_end()).unwrap();
    assert_eq!(line["mode"], "=cmd|x");
}
