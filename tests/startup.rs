//! Start-up of the real binary: `--ontology` on a database that already has
//! one says that it is ignored instead of passing in silence.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Starts `serve`, returns the log lines up to the listening line, then kills it.
fn start_up_log(db: &str, extra: &[&str]) -> Vec<String> {
    let mut child = Command::new(env!("CARGO_BIN_EXE_suitgraph"))
        .args(["serve", "--listen", "127.0.0.1:0", "--database", db])
        .args(extra)
        .env("NO_COLOR", "1")
        .env("RUST_LOG", "info")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("binary starts");
    let stdout = child.stdout.take().unwrap();
    let mut lines = BufReader::new(stdout).lines();
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut log = Vec::new();
    while Instant::now() < deadline {
        let Some(Ok(line)) = lines.next() else { break };
        let done = line.contains("listening on http://");
        log.push(line);
        if done {
            break;
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    assert!(
        log.iter().any(|l| l.contains("listening on")),
        "server did not start: {log:?}"
    );
    log
}

#[test]
fn ontology_flag_on_a_database_with_one_is_reported_as_ignored() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("suitgraph.db").display().to_string();
    let owl = concat!(env!("CARGO_MANIFEST_DIR"), "/ontologies/household.owl");
    let first = start_up_log(&db, &["--ontology", owl]);
    assert!(
        first
            .iter()
            .any(|l| l.contains("loaded the initial ontology")),
        "{first:?}"
    );
    assert!(!first.iter().any(|l| l.contains("is ignored")), "{first:?}");
    let second = start_up_log(&db, &["--ontology", owl]);
    let warning = second
        .iter()
        .find(|l| l.contains("--ontology is ignored"))
        .unwrap_or_else(|| panic!("no warning in {second:?}"));
    assert!(
        warning.contains("WARN") && warning.contains("household.owl"),
        "{warning}"
    );
    // Without the flag there is nothing to warn about.
    let third = start_up_log(&db, &[]);
    assert!(!third.iter().any(|l| l.contains("is ignored")), "{third:?}");
}
