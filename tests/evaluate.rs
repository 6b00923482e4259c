//! `suitgraph evaluate`: Thompson sampling escapes the paper's lock-in, both
//! policies still reproduce Table II's clear-cut cells, and the command's
//! outputs.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

use suitgraph::ontology::{self, Format, Limits};
use suitgraph::suitability::{Hyperparameters, Policy};
use suitgraph::tools::evaluate::{Options, Report, cases_from_scenario, evaluate};
use suitgraph::tools::simulate::{PAPER_SCENARIO, Scenario};

#[path = "support/embedded.rs"]
mod embedded;

use embedded::Running;

const LOCK_IN: &str = include_str!("../examples/lock-in-scenario.json");

fn options(policies: &[Policy], trials: u32, runs: u32, seed: u64) -> Options {
    Options {
        policies: policies.to_vec(),
        trials,
        runs,
        seed,
        progress: false,
    }
}

fn lock_in_report(trials: u32, runs: u32) -> Report {
    let scenario = Scenario::parse(LOCK_IN).unwrap();
    let mut cases = cases_from_scenario(&scenario, None, Hyperparameters::default()).unwrap();
    cases.retain(|c| c.object == "LockIn");
    assert_eq!(cases.len(), 1);
    assert_eq!(cases[0].arms.len(), 2);
    let thompson = Policy::thompson(Policy::DEFAULT_SIMILARITY_WEIGHT).unwrap();
    evaluate(
        &cases,
        &options(&[Policy::Paper, thompson], trials, runs, 12),
    )
    .unwrap()
}

#[test]
fn thompson_has_at_most_a_third_of_the_papers_regret_on_the_lock_in_case() {
    // Issue 12, row 2: true p 0.8/0.5, similarity 0.7/0.9, T = 200.
    let report = lock_in_report(200, 100);
    let regret = |p: &str| report.policy(p).unwrap().cases[0].metrics.regret.mean;
    let thompson = Policy::thompson(Policy::DEFAULT_SIMILARITY_WEIGHT)
        .unwrap()
        .to_string();
    let (paper, ts) = (regret("paper"), regret(&thompson));
    assert!(
        ts <= paper / 3.0,
        "Thompson's mean regret {ts:.1} is more than a third of the paper's {paper:.1}"
    );
    // The paper's rule really does lock in: most of its runs end on the
    // worse model, while Thompson's end on the better one.
    let last = |p: &str| report.policy(p).unwrap().total.best_share_last.mean;
    assert!(last("paper") < 0.5, "{}", last("paper"));
    assert!(last(&thompson) > 0.8, "{}", last(&thompson));
    // The oracle always takes p = 0.8: 40 expected failures in 200.
    let oracle = report.policies[0].cases[0].metrics.oracle_failures;
    assert!((oracle.mean - 40.0).abs() < 1e-9 && oracle.lo == oracle.hi);
}

#[test]
fn both_policies_agree_with_the_paper_on_its_clear_cut_cells() {
    // The criterion of tests/simulate.rs: over 50 seeds of 10 trials, every
    // cell whose candidates are all >= 0.9 or all <= 0.2 agrees with Table II
    // on whether some model generalises in at least 90% of the runs.
    let scenario = Scenario::parse(PAPER_SCENARIO).unwrap();
    let loaded = ontology::load(
        suitgraph::app::BUNDLED_ONTOLOGY,
        Format::RdfXml,
        &Limits::default(),
    )
    .unwrap();
    let cases = cases_from_scenario(
        &scenario,
        Some(&loaded.taxonomy),
        Hyperparameters::default(),
    )
    .unwrap();
    let sizes: Vec<usize> = cases
        .iter()
        .filter(|c| c.action == "grasp")
        .map(|c| c.arms.len())
        .collect();
    let paper: Vec<usize> = scenario
        .test_objects
        .iter()
        .map(|o| scenario.paper_cluster_sizes[o])
        .collect();
    assert_eq!(sizes, paper, "the clusters are the paper's");
    let policies = [
        Policy::Paper,
        Policy::thompson(Policy::DEFAULT_SIMILARITY_WEIGHT).unwrap(),
        Policy::thompson(0.0).unwrap(),
    ];
    let report = evaluate(&cases, &options(&policies, 10, 50, 100)).unwrap();
    for p in &report.policies {
        let mut checked = 0;
        for (action, a) in &scenario.actions {
            for object in &scenario.test_objects {
                let probs: Vec<f64> = a.probabilities[object].values().copied().collect();
                let clear = probs.iter().all(|&p| p >= 0.9) || probs.iter().all(|&p| p <= 0.2);
                if !clear {
                    continue;
                }
                checked += 1;
                let cell = p.case(action, object).unwrap();
                let same = cell.same_generalises.unwrap();
                assert!(
                    same >= 0.9,
                    "{}: {action}/{object}: generalises-or-not agrees in only {:.0}% of runs",
                    p.policy,
                    same * 100.0
                );
            }
        }
        assert!(checked >= 8, "only {checked} clear-cut cells were checked");
    }
}

#[test]
fn explicit_clusters_are_validated() {
    let bad_similarity = LOCK_IN.replace("\"Worse\": 0.9}", "\"Worse\": 1.5}");
    let e = Scenario::parse(&bad_similarity).unwrap_err().to_string();
    assert!(e.contains("1.5") && e.contains("Worse"), "{e}");
    let zero = LOCK_IN.replace("\"Worse\": 0.9}", "\"Worse\": 0}");
    assert!(Scenario::parse(&zero).is_err());
    let unknown = LOCK_IN.replace("\"LockIn\": {\"Better\": 0.7", "\"Nope\": {\"Better\": 0.7");
    let e = Scenario::parse(&unknown).unwrap_err().to_string();
    assert!(e.contains("Nope"), "{e}");
    let untrained = LOCK_IN.replace("{\"Better\": 0.7, \"Worse\"", "{\"Better\": 0.7, \"Other\"");
    let e = Scenario::parse(&untrained).unwrap_err().to_string();
    assert!(e.contains("Other"), "{e}");
}

fn suitgraph(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_suitgraph"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap()
}

#[test]
fn the_command_writes_json_and_svg_and_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("regret.svg");
    let args = [
        "evaluate",
        "--scenario",
        "examples/lock-in-scenario.json",
        "--policies",
        "paper,thompson:w=0.5",
        "--trials",
        "30",
        "--runs",
        "8",
        "--seed",
        "5",
        "--json",
        "--svg",
        svg.to_str().unwrap(),
    ];
    let out = suitgraph(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["trials"], 30);
    assert_eq!(report["policies"][1]["policy"], "thompson:w=0.5");
    assert_eq!(report["policies"][0]["cases"].as_array().unwrap().len(), 4);
    let total = &report["policies"][0]["total"];
    for key in ["failures", "regret", "best_share_last", "best_share"] {
        assert!(total[key]["lo"].as_f64().unwrap() <= total[key]["hi"].as_f64().unwrap());
    }
    assert!(String::from_utf8_lossy(&out.stderr).contains("8/8 runs"));
    let plot = std::fs::read_to_string(&svg).unwrap();
    assert_eq!(plot.matches("<polyline").count(), 2);
    let again = suitgraph(&args);
    assert_eq!(out.stdout, again.stdout);

    let text = suitgraph(&[
        "evaluate",
        "--trials",
        "10",
        "--runs",
        "3",
        "--objects",
        "Orange,Pitcher",
        "--quiet",
    ]);
    assert!(
        text.status.success(),
        "{}",
        String::from_utf8_lossy(&text.stderr)
    );
    let text = String::from_utf8(text.stdout).unwrap();
    assert!(
        text.contains("grasp/Pitcher") && text.contains("stow/Orange"),
        "{text}"
    );
    assert!(text.contains("agrees with the paper's Table II"), "{text}");
    assert!(!text.contains("Banana"), "{text}");
}

#[test]
fn bad_arguments_fail_with_a_message() {
    for (args, needle) in [
        (vec!["evaluate", "--policies", "greedy"], "unknown policy"),
        (
            vec!["evaluate", "--policies", "thompson:w=20"],
            "similarity_weight",
        ),
        (vec!["evaluate", "--objects", "Unicorn"], "Unicorn"),
        (vec!["evaluate", "--trials", "0"], "trials"),
        (
            vec![
                "simulate",
                "--embedded",
                "--scenario",
                "examples/lock-in-scenario.json",
            ],
            "suitgraph evaluate",
        ),
    ] {
        let out = suitgraph(&args);
        assert!(!out.status.success(), "{args:?} succeeded");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_fleets_own_data_is_read_over_http_and_replayed() {
    use serde_json::json;
    use suitgraph::tools::evaluate::{Truth, cases_from_service};
    use suitgraph::tools::simulate::{Api, Embedded};

    let server = Embedded::start(None).await.unwrap();
    let api = Api::new(&server.base, None).unwrap();
    for class in ["SugarBox", "ChipsCan", "Orange"] {
        api.post(
            "/v1/models",
            &json!({
                "action": "grasp",
                "object_class": class,
                "name": format!("grasp-{class}"),
                "parameters": {},
                "uri": format!("sim://grasp/{class}"),
            }),
        )
        .await
        .unwrap();
    }
    // CrackerBox has learned that the sugar box model works and the chips
    // can one does not; Orange has a model of its own and is left out.
    for (object, model, successes, failures) in [
        ("CrackerBox", "SugarBox", 18, 2),
        ("CrackerBox", "ChipsCan", 2, 18),
        ("Orange", "Orange", 3, 0),
    ] {
        for k in 0..successes + failures {
            api.post(
                "/v1/outcomes",
                &json!({
                    "action": "grasp",
                    "object_class": object,
                    "model_class": model,
                    "success": k < successes,
                }),
            )
            .await
            .unwrap();
        }
    }
    let cases = cases_from_service(&api, &[], "default").await.unwrap();
    let base = server.base.clone();
    let (json, empty) = tokio::task::spawn_blocking(move || {
        let run = |extra: &[&str]| {
            let mut args = vec!["evaluate", "--url", &base, "--trials", "20", "--runs", "4"];
            args.extend_from_slice(extra);
            suitgraph(&args)
        };
        (run(&["--json", "--quiet"]), run(&["--mode", "elsewhere"]))
    })
    .await
    .unwrap();
    server.stop().await;
    assert!(
        json.status.success(),
        "{}",
        String::from_utf8_lossy(&json.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    assert_eq!(report["policies"][0]["cases"][0]["object"], "CrackerBox");
    assert!(!empty.status.success());
    let err = String::from_utf8_lossy(&empty.stderr);
    assert!(
        err.contains("no object class with experience under mode 'elsewhere'"),
        "{err}"
    );
    assert_eq!(cases.len(), 1, "{cases:?}");
    let case = &cases[0];
    assert_eq!(
        (case.action.as_str(), case.object.as_str()),
        ("grasp", "CrackerBox")
    );
    let sugar = case.arms.iter().find(|a| a.class == "SugarBox").unwrap();
    // The paper's posterior: Beta(3 + 18 - 1, 3 + 2 - 1).
    let Truth::Posterior(b) = sugar.truth else {
        panic!("{:?}", sugar.truth)
    };
    assert_eq!((b.alpha(), b.beta()), (20.0, 4.0));
    assert!(sugar.similarity > 0.0 && sugar.similarity <= 1.0);

    let policies = [Policy::Paper, Policy::thompson(0.5).unwrap()];
    let report = evaluate(&cases, &options(&policies, 50, 20, 3)).unwrap();
    for p in &report.policies {
        let m = &p.cases[0].metrics;
        // The true p are drawn near 0.83 and 0.17: the oracle fails about
        // 8.5 times in 50, and it is the floor.
        assert!((4.0..=14.0).contains(&m.oracle_failures.mean), "{m:?}");
        assert!(m.regret.lo >= 0.0);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_database_file_gives_the_same_cases_and_report_as_its_service() {
    use serde_json::json;
    use suitgraph::tools::evaluate::{cases_from_database, cases_from_service};
    use suitgraph::tools::simulate::Api;

    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("fleet.db");
    let server = Running::on(&db.display().to_string()).await;
    let base = server.base.clone();
    let api = Api::new(&base, None).unwrap();
    // Stored hyperparameters, so that they have to be read too.
    let put = reqwest::Client::new()
        .put(format!("{base}/v1/actions/grasp"))
        .json(&json!({"alpha0": 2, "beta0": 2, "tau": 0.7}))
        .send()
        .await
        .unwrap();
    assert!(put.status().is_success());
    for (action, class) in [
        ("grasp", "SugarBox"),
        ("grasp", "ChipsCan"),
        ("grasp", "Apple"),
        ("stow", "Apple"),
    ] {
        api.post(
            "/v1/models",
            &json!({"action": action, "object_class": class, "name": format!("{action}-{class}")}),
        )
        .await
        .unwrap();
    }
    for (action, object, model, successes, failures) in [
        ("grasp", "CrackerBox", "SugarBox", 9, 3),
        ("grasp", "CrackerBox", "ChipsCan", 2, 7),
        ("grasp", "Orange", "Apple", 4, 1),
        ("stow", "Pear", "Apple", 1, 5),
        ("grasp", "Apple", "Apple", 3, 0),
    ] {
        for k in 0..successes + failures {
            api.post(
                "/v1/outcomes",
                &json!({"action": action, "object_class": object, "model_class": model, "success": k < successes}),
            )
            .await
            .unwrap();
        }
    }
    let over_http = cases_from_service(&api, &[], "default").await.unwrap();
    let run = |target: Vec<String>| async move {
        tokio::task::spawn_blocking(move || {
            let mut args: Vec<&str> = target.iter().map(String::as_str).collect();
            args.extend([
                "--trials", "30", "--runs", "5", "--seed", "9", "--json", "--quiet",
            ]);
            suitgraph(&args)
        })
        .await
        .unwrap()
    };
    let url_out = run(vec!["evaluate".into(), "--url".into(), base.clone()]).await;
    server.stop().await;

    // With the service stopped, from the file alone.
    let from_file = cases_from_database(&db, &[], "default").await.unwrap();
    assert_eq!(from_file, over_http);
    let objects: Vec<(&str, &str, usize)> = from_file
        .iter()
        .map(|c| (c.action.as_str(), c.object.as_str(), c.arms.len()))
        .collect();
    assert_eq!(
        objects,
        [
            ("grasp", "CrackerBox", 2),
            ("grasp", "Orange", 1),
            ("stow", "Pear", 1)
        ],
        "Apple has a model of its own and is left out"
    );
    assert_eq!(from_file[0].hyper.tau(), 0.7);
    let only_stow = cases_from_database(&db, &["stow".into()], "default")
        .await
        .unwrap();
    assert_eq!(only_stow.len(), 1);
    assert!(
        cases_from_database(&db, &[], "elsewhere")
            .await
            .unwrap()
            .is_empty()
    );

    let file_out = run(vec![
        "evaluate".into(),
        "--database".into(),
        db.display().to_string(),
    ])
    .await;
    for out in [&url_out, &file_out] {
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert_eq!(
        String::from_utf8_lossy(&file_out.stdout),
        String::from_utf8_lossy(&url_out.stdout),
        "--database reports what --url reports"
    );

    // A missing file is refused (not created), and so is one with no ontology.
    let missing = dir.path().join("missing.db");
    let out = suitgraph(&["evaluate", "--database", &missing.display().to_string()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no such file"));
    assert!(!missing.exists());
    let bare = dir.path().join("bare.db");
    suitgraph::store::SqliteStore::connect(
        &bare.display().to_string(),
        suitgraph::store::WriterConfig::default(),
    )
    .await
    .unwrap()
    .close()
    .await;
    let err = cases_from_database(&bare, &[], "default")
        .await
        .expect_err("no ontology");
    assert!(err.to_string().contains("holds no ontology"), "{err}");
    let out = suitgraph(&[
        "evaluate",
        "--database",
        &db.display().to_string(),
        "--url",
        &base,
    ]);
    assert!(!out.status.success(), "--url and --database together");
}
