//! `suitgraph evaluate --from-log` (issue 20) on a log the real service
//! wrote: the same report from the database (SQLite file or PostgreSQL URL)
//! as from the service's export, every kind of left-out outcome counted,
//! and bad arguments refused with a message.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};
use suitgraph::config::ServeConfig;

#[path = "support/embedded.rs"]
mod embedded;
#[path = "support/pg.rs"]
mod pg;

use embedded::Running;

fn suitgraph(args: &[String]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_suitgraph"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap()
}

async fn run(args: Vec<String>) -> std::process::Output {
    tokio::task::spawn_blocking(move || suitgraph(&args))
        .await
        .unwrap()
}

/// A fleet's log on the household ontology: Orange chooses between Fruit's
/// model (true p = 0.5) and Food's (p = 0.8) under thompson:w=0.5, with
/// outcomes drawn from those; plus an own-model selection, a selection left
/// pending and a direct report, which are not rounds.
async fn write_log(base: &str, rounds: u32) {
    let http = reqwest::Client::new();
    let post = |path: &str, body: Value| {
        let http = http.clone();
        let url = format!("{base}{path}");
        async move {
            let r = http.post(url).json(&body).send().await.unwrap();
            assert!(r.status().is_success(), "{}", r.text().await.unwrap());
            r.json::<Value>().await.unwrap()
        }
    };
    for class in ["Fruit", "Food", "Apple"] {
        post(
            "/v1/models",
            json!({"action": "grasp", "object_class": class, "name": class}),
        )
        .await;
    }
    let put = http
        .put(format!("{base}/v1/actions/grasp"))
        .json(&json!({"policy": "thompson", "similarity_weight": 0.5}))
        .send()
        .await
        .unwrap();
    assert!(put.status().is_success());
    let mut rng = ChaCha8Rng::seed_from_u64(20);
    for k in 0..rounds {
        let s = post(
            "/v1/selections",
            json!({"action": "grasp", "object_class": "Orange", "seed": k}),
        )
        .await;
        let p = if s["model"]["object_class"]["name"] == "Food" {
            0.8
        } else {
            0.5
        };
        let success = rng.random::<f64>() < p;
        post(
            "/v1/outcomes",
            json!({"selection_id": s["selection_id"], "success": success}),
        )
        .await;
    }
    let own = post(
        "/v1/selections",
        json!({"action": "grasp", "object_class": "Apple"}),
    )
    .await;
    post(
        "/v1/outcomes",
        json!({"selection_id": own["selection_id"], "success": true}),
    )
    .await;
    post(
        "/v1/selections",
        json!({"action": "grasp", "object_class": "Orange", "seed": 999}),
    )
    .await;
    post(
        "/v1/outcomes",
        json!({"action": "grasp", "object_class": "Pear", "model_class": "Apple", "success": false}),
    )
    .await;
}

fn from_log(source: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = ["evaluate", "--from-log"].map(String::from).to_vec();
    args.extend(source.iter().map(|s| s.to_string()));
    args.extend(
        [
            "--policies",
            "thompson:w=0,thompson:w=2,paper",
            "--seed",
            "3",
            "--json",
            "--quiet",
        ]
        .map(String::from),
    );
    args
}

fn report(out: &std::process::Output) -> Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn check(report: &Value, rounds: u32) {
    assert_eq!(report["rounds"], rounds);
    assert_eq!(
        report["skipped"],
        json!({"without_selection": 1, "not_generalised": 1, "without_propensity": 0,
            "zero_propensity": 0, "without_candidates": 0, "filtered_out": 0})
    );
    assert_eq!(
        report["logging"]["policies"],
        json!({"thompson:w=0.5": rounds})
    );
    assert_eq!(report["logging"]["methods"], json!({"exact": rounds}));
    let targets = report["targets"].as_array().unwrap();
    assert_eq!(targets.len(), 3);
    for t in targets {
        for k in ["ipw", "snipw", "dr"] {
            let e = &t[k];
            let (lo, est, hi) = (
                e["low"].as_f64().unwrap(),
                e["estimate"].as_f64().unwrap(),
                e["high"].as_f64().unwrap(),
            );
            assert!(lo <= est && est <= hi, "{k} of {t}");
            assert!((0.0..=1.0).contains(&est), "{k} of {t}");
        }
        assert!(t["effective_sample_size"].as_f64().unwrap() > 1.0, "{t}");
    }
}

#[tokio::test]
async fn the_database_and_the_export_give_the_same_report() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("fleet.db").display().to_string();
    let server = Running::on(&db).await;
    let base = server.base.clone();
    write_log(&base, 80).await;
    let over_http = report(&run(from_log(&["--url", &base])).await);
    check(&over_http, 80);
    let text = run(["evaluate", "--from-log", "--url", &base, "--quiet"]
        .map(String::from)
        .to_vec())
    .await;
    let text = String::from_utf8_lossy(&text.stdout).to_string();
    assert!(text.contains("80 logged decisions"), "{text}");
    assert!(text.contains("| thompson:w=0.5 |"), "{text}");
    server.stop().await;
    let from_file = report(&run(from_log(&["--database", &db])).await);
    // Bit for bit: serde_json parses floats exactly (float_roundtrip), so
    // the export's extra round trip of the stored response changes nothing.
    assert_eq!(
        from_file, over_http,
        "--database reports what --url reports"
    );

    let only_stow = run(from_log(&["--database", &db])
        .into_iter()
        .chain(["--actions".into(), "stow".into()])
        .collect())
    .await;
    assert!(!only_stow.status.success());
    let e = String::from_utf8_lossy(&only_stow.stderr);
    assert!(e.contains("no round to evaluate"), "{e}");

    let missing = dir.path().join("none.db").display().to_string();
    let out = run(from_log(&["--database", &missing])).await;
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("no such file"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = run(["evaluate", "--from-log"].map(String::from).to_vec()).await;
    assert!(!out.status.success(), "--from-log without a log");
    let out = run(
        ["evaluate", "--from-log", "--database", &db, "--trials", "5"]
            .map(String::from)
            .to_vec(),
    )
    .await;
    assert!(!out.status.success(), "--trials means nothing here");
}

#[tokio::test]
async fn a_postgresql_log_reads_like_its_export() {
    let Some(db) = pg::TestDb::create().await else {
        return;
    };
    let server = Running::start(ServeConfig::for_database(db.url.clone())).await;
    let base = server.base.clone();
    write_log(&base, 30).await;
    let over_http = report(&run(from_log(&["--url", &base])).await);
    check(&over_http, 30);
    server.stop().await;
    let from_db = report(&run(from_log(&["--database", &db.url])).await);
    assert_eq!(from_db, over_http);
}
