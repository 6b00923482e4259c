//! The fleet simulator in embedded mode: the paper's |C_o| row, and over
//! 50 seeds the cells whose outcome is clear-cut agree with Table II. Against
//! a live `--url` it refuses a service with data unless told otherwise, and it
//! writes a CSV only when asked.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use suitgraph::tools::simulate::{self, Api, Embedded, Options, Scenario};

fn scenario() -> Scenario {
    Scenario::parse(simulate::PAPER_SCENARIO).unwrap()
}

fn cluster_row(run: &simulate::RunResult) -> Vec<usize> {
    run.actions
        .values()
        .next()
        .unwrap()
        .iter()
        .map(|c| c.cluster_size)
        .collect()
}

fn paper_row(s: &Scenario) -> Vec<usize> {
    s.test_objects
        .iter()
        .map(|o| s.paper_cluster_sizes[o])
        .collect()
}

async fn simulate_on(ontology: Option<PathBuf>, opts: &Options) -> Vec<simulate::RunResult> {
    let server = Embedded::start(ontology).await.unwrap();
    let api = Api::new(&server.base, None).unwrap();
    let runs = simulate::run_all(&api, &scenario(), opts, "test")
        .await
        .unwrap();
    server.stop().await;
    runs
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fifty_seeds_agree_with_the_paper_on_clear_cut_cells() {
    let s = scenario();
    let opts = Options {
        robots: 4,
        trials: 10,
        seed: 100,
        runs: 50,
        progress: false,
    };
    let runs = simulate_on(None, &opts).await;
    assert_eq!(runs.len(), 50);
    for run in &runs {
        assert_eq!(cluster_row(run), paper_row(&s), "seed {}", run.seed);
        for cells in run.actions.values() {
            assert!(cells.iter().all(|c| c.n_plus <= 10 && c.trials == 10));
        }
    }
    let agreement = simulate::agreement(&s, &runs);
    let mut checked = 0;
    for (action, a) in &s.actions {
        for (i, object) in s.test_objects.iter().enumerate() {
            let probs: Vec<f64> = a.probabilities[object].values().copied().collect();
            let clear = probs.iter().all(|&p| p >= 0.9) || probs.iter().all(|&p| p <= 0.2);
            if !clear {
                continue;
            }
            checked += 1;
            let (_, same_kind) = agreement[action][i];
            assert!(
                same_kind >= 0.9,
                "{action}/{object}: generalises-or-not agrees in only {:.0}% of runs",
                same_kind * 100.0
            );
        }
    }
    assert!(checked >= 8, "only {checked} clear-cut cells were checked");
}

#[tokio::test]
async fn a_seed_reproduces_its_run_whatever_the_robot_count() {
    let one = simulate_on(
        None,
        &Options {
            robots: 1,
            trials: 5,
            seed: 9,
            runs: 1,
            progress: false,
        },
    )
    .await;
    let many = simulate_on(
        None,
        &Options {
            robots: 6,
            trials: 5,
            seed: 9,
            runs: 1,
            progress: false,
        },
    )
    .await;
    assert_eq!(one[0].actions, many[0].actions);
    let table = simulate::render_table(&scenario(), &one[0]);
    assert!(table.contains("|C_o|") && table.contains("Stow"), "{table}");
}

#[tokio::test]
async fn the_apartment_ontology_gives_the_papers_cluster_sizes() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/ontologies/apartment-2021-02.owl");
    if !path.exists() {
        eprintln!("skipping: ../shared/ontologies/apartment-2021-02.owl not found");
        return;
    }
    let runs = simulate_on(
        Some(path),
        &Options {
            robots: 2,
            trials: 2,
            seed: 1,
            runs: 1,
            progress: false,
        },
    )
    .await;
    assert_eq!(cluster_row(&runs[0]), paper_row(&scenario()));
}

#[tokio::test]
async fn a_service_with_data_is_refused_unless_writes_are_allowed() {
    let server = Embedded::start(None).await.unwrap();
    let api = Api::new(&server.base, None).unwrap();
    simulate::check_target(&api, false)
        .await
        .expect("an empty service is fine");
    api.post(
        "/v1/models",
        &serde_json::json!({"action": "grasp", "object_class": "Apple", "name": "real"}),
    )
    .await
    .unwrap();
    let e = simulate::check_target(&api, false).await.unwrap_err();
    assert!(e.to_string().contains("--allow-writes"), "{e}");
    simulate::check_target(&api, true).await.unwrap();

    // The binary refuses before writing anything.
    let base = server.base.clone();
    let out = tokio::task::spawn_blocking(move || {
        std::process::Command::new(env!("CARGO_BIN_EXE_suitgraph"))
            .args(["simulate", "--quiet", "--trials", "1", "--url", &base])
            .env_remove("SUITGRAPH_TOKEN")
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--allow-writes"), "{stderr}");
    let models = api.get("/v1/models?include_retired=true").await.unwrap();
    assert_eq!(models["items"].as_array().unwrap().len(), 1, "{models}");
    server.stop().await;
}

fn run_binary(dir: &std::path::Path, extra: &[&str]) -> String {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_suitgraph"))
        .args(["simulate", "--embedded", "--quiet", "--trials", "1"])
        .args(extra)
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn the_csv_is_written_only_when_asked() {
    let dir = tempfile::tempdir().unwrap();
    let table = run_binary(dir.path(), &[]);
    assert!(
        table.contains("simulated (the paper's Table II)"),
        "{table}"
    );
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    let path = dir.path().join("out.csv");
    let text = run_binary(dir.path(), &["--csv", path.to_str().unwrap()]);
    assert!(text.contains("wrote"), "{text}");
    let csv = std::fs::read_to_string(&path).unwrap();
    assert!(csv.starts_with("run_seed,action,object"), "{csv}");
    assert_eq!(csv.lines().count(), 21);
}
