//! An outcome answered 201 survives a kill -9 of the server, right after
//! it and in the middle of a load run.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

#[path = "support/binary.rs"]
mod binary;

use binary::{BIN, Server, serve};

/// The real binary on `db`; returns it with its base URL.
fn start(db: &str) -> (Server, String) {
    let server = Server::start(serve(db));
    let base = server.base.clone();
    (server, base)
}

#[tokio::test]
async fn acknowledged_outcomes_survive_kill_9() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("suitgraph.db").display().to_string();
    let (mut child, base) = start(&db);
    let http = reqwest::Client::new();
    let post = |path: &str, body: Value| {
        let req = http.post(format!("{base}{path}")).json(&body);
        async move { req.send().await.unwrap() }
    };
    let r = post(
        "/v1/models",
        json!({"action": "grasp", "object_class": "Apple", "name": "grasp-apple"}),
    )
    .await;
    assert_eq!(r.status(), 201);
    let mut acknowledged = Vec::new();
    for i in 0..20 {
        let r = post(
            "/v1/outcomes",
            json!({"action": "grasp", "object_class": "Orange", "model_class": "Apple",
                   "success": i % 3 != 0, "robot_id": "hsr-1"}),
        )
        .await;
        assert_eq!(r.status(), 201);
        let body: Value = r.json().await.unwrap();
        acknowledged.push(body["outcome_id"].as_i64().unwrap());
    }
    // SIGKILL right after the last acknowledgement: no graceful shutdown.
    child.kill();

    let (mut child, base) = start(&db);
    let list: Value = http
        .get(format!("{base}/v1/outcomes?limit=1000"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let ids: Vec<i64> = list["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["outcome_id"].as_i64().unwrap())
        .collect();
    assert_eq!(ids, acknowledged);
    let s: Value = http
        .get(format!(
            "{base}/v1/suitability?action=grasp&object_class=Orange"
        ))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let c = &s["objects"][0]["candidates"][0];
    assert_eq!(
        (c["successes"].as_u64(), c["failures"].as_u64()),
        (Some(13), Some(7))
    );
    child.kill();
}

/// Waits up to 30 s for the server to exit after SIGTERM.
fn wait_for_exit(server: &mut Server) -> std::process::ExitStatus {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if let Some(exit) = server.child.try_wait().unwrap() {
            return exit;
        }
        assert!(Instant::now() < deadline, "server did not stop on SIGTERM");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[tokio::test]
async fn sigterm_shuts_down_gracefully() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("suitgraph.db").display().to_string();
    let (mut child, base) = start(&db);
    let ok = reqwest::get(format!("{base}/healthz")).await.unwrap();
    assert_eq!(ok.status(), 200);
    child.terminate();
    let exit = wait_for_exit(&mut child);
    assert!(exit.success(), "exit status {exit}");
    // The database closed cleanly: it opens again with everything in place.
    let (mut child, base) = start(&db);
    let ready = reqwest::get(format!("{base}/readyz")).await.unwrap();
    assert_eq!(ready.status(), 200);
    child.kill();
}

/// After a graceful stop the database file alone holds every write: the
/// WAL was copied into it and emptied, so a copy of the file is a backup.
#[tokio::test]
async fn after_sigterm_the_database_file_alone_holds_everything() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("suitgraph.db").display().to_string();
    let (mut child, base) = start(&db);
    let http = reqwest::Client::new();
    let created = http
        .post(format!("{base}/v1/models"))
        .json(&json!({"action": "grasp", "object_class": "Apple", "name": "grasp-apple"}))
        .send()
        .await
        .unwrap();
    assert_eq!(created.status(), 201);
    let selection: Value = http
        .post(format!("{base}/v1/selections"))
        .json(&json!({"action": "grasp", "object_class": "Orange"}))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let id = selection["selection_id"].as_i64().unwrap();
    let reported = http
        .post(format!("{base}/v1/outcomes"))
        .json(&json!({"selection_id": id, "success": true}))
        .send()
        .await
        .unwrap();
    assert_eq!(reported.status(), 201);
    child.terminate();
    wait_for_exit(&mut child);
    let wal = std::fs::metadata(format!("{db}-wal")).map_or(0, |m| m.len());
    assert_eq!(wal, 0, "the WAL was emptied into the database file");

    // Only the file, without its WAL, in another folder.
    let copy_dir = tempfile::tempdir().unwrap();
    let copy = copy_dir.path().join("copy.db");
    std::fs::copy(&db, &copy).unwrap();
    let (mut child, base) = start(&copy.display().to_string());
    let got = reqwest::get(format!("{base}/v1/selections/{id}"))
        .await
        .unwrap();
    assert_eq!(got.status(), 200, "the selection is in the copy");
    let outcomes: Value = reqwest::get(format!("{base}/v1/outcomes"))
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(outcomes["items"].as_array().unwrap().len(), 1, "{outcomes}");
    child.kill();
}

/// Issue 7: SIGTERM with a request that never finishes used to wait for
/// ever; now the process exits once the shutdown deadline has passed.
#[cfg(unix)]
#[tokio::test]
async fn sigterm_exits_at_the_shutdown_deadline_with_a_request_open() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};

    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("suitgraph.db").display().to_string();
    let mut command = serve(&db);
    command.args(["--shutdown-timeout", "0.5", "--request-timeout", "600"]);
    let mut child = Server::start(command);
    let base = child.base.clone();
    let addr = base.trim_start_matches("http://");
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    // An upload that promises more body than it sends: its handler waits.
    s.write_all(
        b"POST /v1/ontologies HTTP/1.1\r\nHost: t\r\ncontent-type: text/turtle\r\n\
          content-length: 1000\r\nexpect: 100-continue\r\n\r\n",
    )
    .await
    .unwrap();
    let mut buf = [0u8; 256];
    let n = tokio::time::timeout(Duration::from_secs(20), s.read(&mut buf))
        .await
        .expect("the handler starts reading the body")
        .unwrap();
    assert!(String::from_utf8_lossy(&buf[..n]).contains("100 Continue"));

    child.terminate();
    let deadline = Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(status) = child.child.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > deadline {
            panic!("the server ignored its shutdown deadline");
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(status.success(), "{status}");
}

/// Every outcome id stored in the database behind `base`.
async fn stored_ids(base: &str) -> std::collections::HashSet<i64> {
    let mut ids = std::collections::HashSet::new();
    let mut cursor = String::new();
    loop {
        let page: Value = reqwest::get(format!("{base}/v1/outcomes?limit=1000{cursor}"))
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        ids.extend(
            page["items"]
                .as_array()
                .unwrap()
                .iter()
                .map(|o| o["outcome_id"].as_i64().unwrap()),
        );
        match page["next_cursor"].as_str() {
            Some(c) => cursor = format!("&cursor={c}"),
            None => return ids,
        }
    }
}

#[tokio::test]
async fn kill_9_under_load_loses_no_acknowledged_outcome() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("suitgraph.db").display().to_string();
    let acked_file = dir.path().join("acked.txt");
    let (mut server, base) = start(&db);
    // The load generator is a second process, so the kill cannot touch it.
    let load = Command::new(BIN)
        .args(["load", "--url", &base, "--clients", "8", "--duration", "4s"])
        .args(["--warmup", "0s", "--probe", "0s", "--json", "--quiet"])
        .arg("--acked-file")
        .arg(&acked_file)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("load generator starts");
    // Kill once outcomes are flowing, well before the load's deadline.
    let started = Instant::now();
    while started.elapsed() < Duration::from_secs(3) {
        tokio::time::sleep(Duration::from_millis(100)).await;
        let page: Value = reqwest::get(format!("{base}/v1/outcomes?limit=50"))
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        if page["items"].as_array().map_or(0, Vec::len) >= 50 {
            break;
        }
    }
    server.kill();

    let output = load.wait_with_output().unwrap();
    assert!(
        output.status.success(),
        "load failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let report: Value = serde_json::from_slice(&output.stdout).unwrap();
    let run = &report["runs"][0];
    let acknowledged: Vec<i64> = std::fs::read_to_string(&acked_file)
        .unwrap()
        .lines()
        .map(|l| l.parse().unwrap())
        .collect();
    assert_eq!(
        run["acknowledged_outcomes"].as_u64(),
        Some(acknowledged.len() as u64)
    );
    assert!(!acknowledged.is_empty(), "no outcome acknowledged: {run}");
    // The server died while clients were still sending.
    assert!(run["error_total"].as_u64().unwrap() > 0, "{run}");

    let (mut server, base) = start(&db);
    let stored = stored_ids(&base).await;
    let missing: Vec<_> = acknowledged
        .iter()
        .filter(|id| !stored.contains(id))
        .collect();
    assert!(missing.is_empty(), "acknowledged but lost: {missing:?}");
    assert!(stored.len() >= acknowledged.len());
    server.kill();
}
