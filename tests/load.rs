//! `suitgraph load` runs end to end and its numbers agree with each other
//! and with what the service stored.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use clap::Parser;
use suitgraph::config::{Cli, Command, LoadArgs, ServeConfig};
use suitgraph::tools::load::{self, LoadReport, RunReport};

#[path = "support/embedded.rs"]
mod embedded;

use embedded::Running;

fn args(extra: &[&str]) -> LoadArgs {
    let argv = ["suitgraph", "load", "--quiet"].iter().chain(extra);
    match Cli::try_parse_from(argv).unwrap().command {
        Command::Load(a) => a,
        other => panic!("parsed as {other:?}"),
    }
}

/// Internal consistency of one run on a fresh database.
fn check_run(run: &RunReport) {
    assert!(run.cycles > 0, "{run:?}");
    assert_eq!(run.error_total, 0, "{:?}", run.errors);
    assert_eq!(run.latency.outcome.count, run.cycles);
    assert_eq!(
        run.latency.select.count,
        run.cycles + run.none_selections,
        "every measured selection is either reported or 'none'"
    );
    assert_eq!(
        run.latency.all.count,
        run.latency.select.count + run.latency.outcome.count
    );
    assert_eq!(run.requests, run.latency.all.count);
    assert!(run.cycles_per_s > 0.0 && run.requests_per_s >= run.cycles_per_s);
    let l = &run.latency.all;
    assert!(l.p50_ms <= l.p95_ms && l.p95_ms <= l.p99_ms && l.p99_ms <= l.max_ms);
    assert!(
        run.acknowledged_outcomes >= run.cycles,
        "warmup acks count too"
    );
    assert_eq!(run.acknowledged_outcomes, run.acknowledged_ids.len() as u64);
    let v = run.verification.as_ref().expect("verified");
    assert_eq!(v.missing, 0);
    assert_eq!(v.stored, run.acknowledged_outcomes, "fresh database");
}

fn check_probe(report: &LoadReport) {
    for run in &report.runs {
        let p = run.durable_commits.as_ref().expect("probe ran");
        assert!(p.commits > 0 && p.commits_per_s > 0.0);
        let ratio = run.commit_ratio.expect("ratio");
        assert!((ratio - run.cycles_per_s / p.commits_per_s).abs() < 1e-9);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn embedded_load_reports_consistent_numbers_and_cleans_up() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("data").join("suitgraph.db");
    let acked = dir.path().join("acked.txt");
    let report = load::run(&args(&[
        "--embedded",
        "--database",
        db.to_str().unwrap(),
        "--clients",
        "4",
        "--duration",
        "1s",
        "--warmup",
        "200ms",
        "--probe",
        "200ms",
        "--acked-file",
        acked.to_str().unwrap(),
    ]))
    .await
    .unwrap();
    assert_eq!(report.target, "embedded");
    assert_eq!(report.runs.len(), 1);
    assert_eq!(report.runs[0].write_batch_max, Some(256));
    assert!(report.batching_ratio.is_none());
    check_run(&report.runs[0]);
    check_probe(&report);
    let ids: Vec<i64> = std::fs::read_to_string(&acked)
        .unwrap()
        .lines()
        .map(|l| l.parse().unwrap())
        .collect();
    assert_eq!(ids.len() as u64, report.runs[0].acknowledged_outcomes);
    // The temporary databases are gone, and so is the folder made for them.
    assert!(!db.parent().unwrap().exists());
    let text = load::render(&report);
    for needle in [
        "embedded",
        "durable commit rate",
        "cycles/s",
        "p99",
        "errors none",
        "every acknowledged one among them",
    ] {
        assert!(text.contains(needle), "{needle} missing from\n{text}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn compare_batching_runs_twice_on_fresh_databases() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("suitgraph.db");
    let report = load::run(&args(&[
        "--embedded",
        "--compare-batching",
        "--write-batch-max",
        "8",
        "--database",
        db.to_str().unwrap(),
        "--clients",
        "2",
        "--duration",
        "500ms",
        "--warmup",
        "0s",
        "--probe",
        "100ms",
    ]))
    .await
    .unwrap();
    let labels: Vec<_> = report.runs.iter().map(|r| r.label.as_str()).collect();
    assert_eq!(labels, ["write_batch_max=1", "write_batch_max=8"]);
    for run in &report.runs {
        check_run(run);
    }
    check_probe(&report);
    let ratio = report.batching_ratio.unwrap();
    assert!((ratio - report.runs[1].cycles_per_s / report.runs[0].cycles_per_s).abs() < 1e-9);
    let by_commits = report.batching_commit_ratio.unwrap();
    let (a, b) = (
        report.runs[0].commit_ratio.unwrap(),
        report.runs[1].commit_ratio.unwrap(),
    );
    assert!((by_commits - b / a).abs() < 1e-9);
    assert!(load::render(&report).contains("x the cycles/s of write_batch_max=1"));
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn url_load_verifies_and_runs_again_on_the_same_service() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("served.db").display().to_string();
    let server = Running::on(&db).await;
    let base = server.base.clone();
    let urls = format!("{base},{base}/");
    let probe_db = dir.path().join("probe").join("x.db");
    let run = |mode: &'static str| {
        let a = args(&[
            "--url",
            &urls,
            "--verify",
            "--mode",
            mode,
            "--clients",
            "3",
            "--duration",
            "500ms",
            "--warmup",
            "0s",
            "--probe",
            "0s",
            "--database",
            probe_db.to_str().unwrap(),
        ]);
        async move { load::run(&a).await.unwrap() }
    };
    let first = run("load-a").await;
    assert_eq!(first.target, "url");
    assert_eq!(first.urls.len(), 2);
    assert!(first.runs[0].durable_commits.is_none() && first.runs[0].commit_ratio.is_none());
    check_run(&first.runs[0]);
    // A second run in the same mode finds its models registered (409 is
    // fine) and counts earlier outcomes as stored.
    let second = run("load-a").await;
    let r = &second.runs[0];
    assert_eq!(r.error_total, 0);
    let v = r.verification.as_ref().unwrap();
    assert_eq!(v.missing, 0);
    assert_eq!(
        v.stored,
        first.runs[0].acknowledged_outcomes + r.acknowledged_outcomes
    );
    assert!(!probe_db.parent().unwrap().exists(), "no probe, no folder");
    server.stop().await;
}

/// Counts the stored outcomes of a mode on one server.
async fn stored(base: &str, mode: &str) -> u64 {
    let mut n = 0;
    let mut cursor = String::new();
    loop {
        let page: serde_json::Value =
            reqwest::get(format!("{base}/v1/outcomes?mode={mode}&limit=1000{cursor}"))
                .await
                .unwrap()
                .json()
                .await
                .unwrap();
        n += page["items"].as_array().unwrap().len() as u64;
        match page["next_cursor"].as_str() {
            Some(c) => cursor = format!("&cursor={c}"),
            None => return n,
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clients_are_spread_over_the_urls() {
    let dir = tempfile::tempdir().unwrap();
    let mut bases = Vec::new();
    let mut servers = Vec::new();
    for name in ["a.db", "b.db"] {
        let db = dir.path().join(name).display().to_string();
        let server = Running::on(&db).await;
        bases.push(server.base.clone());
        servers.push(server);
    }
    let report = load::run(&args(&[
        "--url",
        &bases.join(","),
        "--clients",
        "4",
        "--duration",
        "500ms",
        "--warmup",
        "0s",
        "--probe",
        "0s",
    ]))
    .await
    .unwrap();
    let run = &report.runs[0];
    assert_eq!(run.error_total, 0, "{:?}", run.errors);
    assert!(run.verification.is_none(), "not asked to verify");
    let (a, b) = (
        stored(&bases[0], "load-test").await,
        stored(&bases[1], "load-test").await,
    );
    assert!(a > 0 && b > 0, "both servers loaded: {a}, {b}");
    assert_eq!(a + b, run.acknowledged_outcomes);
    for server in servers {
        server.stop().await;
    }
}

#[tokio::test]
async fn setup_against_a_dead_url_fails_naming_it() {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    drop(listener);
    let e = load::run(&args(&["--url", &url, "--probe", "0s", "--duration", "1s"]))
        .await
        .expect_err("nothing listens");
    assert!(e.to_string().contains(&url), "{e}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_token_is_sent_with_every_request() {
    let dir = tempfile::tempdir().unwrap();
    let mut config = ServeConfig::for_database(dir.path().join("t.db").display().to_string());
    config.tokens = Some("admin:a1,read:r1".to_string());
    let server = Running::start(config).await;
    let base = server.base.clone();
    let common = ["--url", &base, "--clients", "2", "--duration", "300ms"];
    let common = common.iter().chain(&["--warmup", "0s", "--probe", "0s"]);
    let with = |extra: &[&'static str]| -> Vec<&str> {
        common
            .clone()
            .copied()
            .chain(extra.iter().copied())
            .collect()
    };
    let e = load::run(&args(&with(&[]))).await.expect_err("no token");
    assert!(e.to_string().contains("401"), "{e}");
    let e = load::run(&args(&with(&["--token", "r1"])))
        .await
        .expect_err("read token cannot register models");
    assert!(e.to_string().contains("403"), "{e}");
    let report = load::run(&args(&with(&["--token", "a1", "--verify"])))
        .await
        .unwrap();
    let run = &report.runs[0];
    assert_eq!(run.error_total, 0, "{:?}", run.errors);
    assert!(run.cycles > 0);
    assert_eq!(run.verification.as_ref().unwrap().missing, 0);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn none_decisions_are_counted_and_not_reported() {
    let dir = tempfile::tempdir().unwrap();
    let ontology = tiny_ontology(&dir);
    let db = dir.path().join("db").join("x.db");
    let report = load::run(&args(&[
        "--embedded",
        "--ontology",
        ontology.to_str().unwrap(),
        "--database",
        db.to_str().unwrap(),
        "--clients",
        "2",
        "--duration",
        "500ms",
        "--warmup",
        "0s",
        "--probe",
        "0s",
    ]))
    .await
    .unwrap();
    let run = &report.runs[0];
    assert!(run.none_selections > 0, "{run:?}");
    check_run(run);
    assert!(
        !db.parent().unwrap().exists(),
        "the folder made for it is gone"
    );
}

/// Banana is Apple's sibling; Racquetball shares no branch with a model, so
/// its cluster is empty and its selections decide 'none'.
fn tiny_ontology(dir: &tempfile::TempDir) -> std::path::PathBuf {
    let path = dir.path().join("tiny.ttl");
    std::fs::write(
        &path,
        "@prefix owl: <http://www.w3.org/2002/07/owl#> .\n\
         @prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .\n\
         @prefix : <http://example.org/tiny#> .\n\
         :Fruit a owl:Class .\n:Toy a owl:Class .\n\
         :Apple a owl:Class ; rdfs:subClassOf :Fruit .\n\
         :Banana a owl:Class ; rdfs:subClassOf :Fruit .\n\
         :Ball a owl:Class ; rdfs:subClassOf :Toy .\n\
         :Racquetball a owl:Class ; rdfs:subClassOf :Ball .\n",
    )
    .unwrap();
    path
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn with_url_the_ontology_is_uploaded_only_when_asked() {
    let dir = tempfile::tempdir().unwrap();
    let ontology = tiny_ontology(&dir);
    let db = dir.path().join("served.db").display().to_string();
    let server = Running::on(&db).await;
    let base = server.base.clone();
    let active = || async {
        let v: serde_json::Value = reqwest::get(format!("{base}/v1/ontologies/active"))
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        v["id"].as_i64().unwrap()
    };
    let bundled = active().await;
    let common = ["--url", &base, "--ontology", ontology.to_str().unwrap()];
    let common = common.iter().chain(&[
        "--clients",
        "2",
        "--duration",
        "300ms",
        "--warmup",
        "0s",
        "--probe",
        "0s",
    ]);
    // Without --upload-ontology the file only picks the objects (Banana and
    // Racquetball, both in the bundled ontology too); the service keeps its own.
    let a: Vec<&str> = common.clone().copied().chain(["--mode", "m1"]).collect();
    let report = load::run(&args(&a)).await.unwrap();
    assert_eq!(report.runs[0].error_total, 0, "{:?}", report.runs[0].errors);
    assert_eq!(active().await, bundled);
    let refused: Vec<&str> = common
        .clone()
        .copied()
        .chain(["--mode", "m2", "--upload-ontology"])
        .collect();
    let e = load::run(&args(&refused)).await.unwrap_err().to_string();
    assert!(e.contains("409") && e.contains("orphan=allow"), "{e}");
    assert_eq!(active().await, bundled, "refused: nothing changed");
    let a: Vec<&str> = common
        .copied()
        // The first run's models are for classes the file lacks: the upload
        // orphans them, which has to be confirmed.
        .chain([
            "--mode",
            "m2",
            "--upload-ontology",
            "--allow-orphans",
            "--verify",
        ])
        .collect();
    let report = load::run(&args(&a)).await.unwrap();
    assert_ne!(active().await, bundled, "uploaded");
    let run = &report.runs[0];
    assert!(run.cycles > 0 && run.none_selections > 0, "{run:?}");
    assert_eq!(run.error_total, 0, "{:?}", run.errors);
    assert_eq!(run.verification.as_ref().unwrap().missing, 0);
    server.stop().await;
}
