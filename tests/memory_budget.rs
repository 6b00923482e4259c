//! A hostile ontology upload against the real binary under an address-space
//! limit: it is refused (or loaded) cleanly and the process keeps serving.
//! Before the ancestor budget, the 30,000-class chain below made the
//! taxonomy build allocate about 4 GB and the process abort.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::{Command, Stdio};
use std::time::Duration;

use serde_json::{Value, json};
use suitgraph::ontology::generate;

#[path = "support/binary.rs"]
mod binary;

use binary::{BIN, Server, serve_args};

/// Address space the server may map: room for the runtime and SQLite, far
/// less than the 3.6 GB the chain's ancestor lists would take.
const ADDRESS_SPACE: u64 = 1024 * 1024 * 1024;

fn prlimit_available() -> bool {
    Command::new("prlimit")
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// The real binary through `prlimit --as`, on a free port.
fn start(db: &str, max_ancestor_entries: u64) -> Server {
    let mut command = Command::new("prlimit");
    command
        .arg(format!("--as={ADDRESS_SPACE}"))
        .arg("--")
        .arg(BIN)
        .args(serve_args(db))
        .arg("--max-ancestor-entries")
        .arg(max_ancestor_entries.to_string())
        // glibc reserves 64 MiB of address space per malloc arena and
        // thread; two arenas keep the limit about the heap, not threads.
        .env("MALLOC_ARENA_MAX", "2");
    Server::start(command)
}

#[tokio::test]
async fn a_hostile_chain_is_refused_under_a_memory_limit_and_the_server_keeps_serving() {
    if !prlimit_available() {
        eprintln!("skipping: prlimit (util-linux) is not installed");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("suitgraph.db").display().to_string();
    // A budget of 2 million entries (16 MB) keeps the debug build quick;
    // the default, 32 million, is exercised the same way in release.
    let mut server = start(&db, 2_000_000);
    let base = server.base.clone();
    let http = reqwest::Client::builder()
        .timeout(Duration::from_secs(120))
        .build()
        .unwrap();

    let r = http
        .post(format!("{base}/v1/models"))
        .json(&json!({"action": "grasp", "object_class": "Apple", "name": "grasp-apple"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);

    // 30,000 classes in one chain, 1 MB of Turtle.
    let chain = generate::tree_turtle(30_000, 1);
    let r = http
        .post(format!("{base}/v1/ontologies"))
        .header("content-type", "text/turtle")
        .body(chain)
        .send()
        .await
        .expect("the server answers instead of dying");
    assert_eq!(r.status(), 422);
    let p: Value = r.json().await.unwrap();
    let detail = p["detail"].as_str().unwrap();
    assert!(detail.contains("--max-ancestor-entries"), "{detail}");
    assert!(detail.contains("of 30001 classes"), "{detail}");

    assert!(
        server.child.try_wait().unwrap().is_none(),
        "the server exited"
    );
    let ok = http.get(format!("{base}/healthz")).send().await.unwrap();
    assert_eq!(ok.status(), 200);
    let r = http
        .post(format!("{base}/v1/selections"))
        .json(&json!({"action": "grasp", "object_class": "Orange", "robot_id": "r1", "seed": 1}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let s: Value = r.json().await.unwrap();
    assert_eq!(s["model"]["name"], "grasp-apple", "{s}");

    // A chain that fits the budget (1,500 classes, 1.1 million entries)
    // loads under the same limit, and the server still answers. It lacks
    // Apple, whose model it orphans: confirmed.
    let r = http
        .post(format!("{base}/v1/ontologies?orphan=allow"))
        .header("content-type", "text/turtle")
        .body(generate::tree_turtle(1_500, 1))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let r = http
        .get(format!("{base}/v1/similarity?a=C1499&b=C0"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let ok = http.get(format!("{base}/healthz")).send().await.unwrap();
    assert_eq!(ok.status(), 200);
    assert!(server.child.try_wait().unwrap().is_none());
}
