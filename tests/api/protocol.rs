//! Connection-level limits: request, header-read, idle and shutdown
//! deadlines, over raw TCP so the test controls every byte.

use std::time::{Duration, Instant};

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use crate::helpers::{TestApp, spawn_with};

/// Every wait in these tests ends here at the latest, so a missing
/// deadline fails the test instead of hanging it.
const GUARD: Duration = Duration::from_secs(20);

async fn connect(app: &TestApp) -> TcpStream {
    let addr = app.base.trim_start_matches("http://");
    TcpStream::connect(addr).await.expect("connects")
}

/// Reads until the server closes the connection; returns what it sent.
async fn read_to_close(stream: &mut TcpStream) -> String {
    let mut out = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        match tokio::time::timeout(GUARD, stream.read(&mut buf)).await {
            Err(_) => panic!("the server kept the connection open past {GUARD:?}"),
            Ok(Ok(0)) | Ok(Err(_)) => break,
            Ok(Ok(n)) => out.extend_from_slice(&buf[..n]),
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// Reads until `needle` has arrived.
async fn read_until(stream: &mut TcpStream, needle: &str) -> String {
    let mut out = Vec::new();
    let mut buf = [0u8; 4096];
    while !String::from_utf8_lossy(&out).contains(needle) {
        let n = tokio::time::timeout(GUARD, stream.read(&mut buf))
            .await
            .expect("the server answers in time")
            .expect("reads");
        assert!(
            n > 0,
            "closed before {needle:?}: {}",
            String::from_utf8_lossy(&out)
        );
        out.extend_from_slice(&buf[..n]);
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// The start of an ontology upload that promises more body than it sends,
/// so its handler waits for the rest.
const SLOW_UPLOAD: &[u8] = b"POST /v1/ontologies HTTP/1.1\r\nHost: t\r\n\
content-type: text/turtle\r\ncontent-length: 1000\r\nexpect: 100-continue\r\n\r\n";

#[tokio::test]
async fn a_request_past_its_deadline_is_answered_503_problem() {
    let app = spawn_with(|c| c.request_timeout = Duration::from_millis(300)).await;
    let mut s = connect(&app).await;
    let started = Instant::now();
    s.write_all(SLOW_UPLOAD).await.unwrap();
    read_until(&mut s, "100 Continue").await;
    s.write_all(b"@prefix : <urn:x#> .\n").await.unwrap();
    let answer = read_until(&mut s, "request timeout").await;
    assert!(started.elapsed() >= Duration::from_millis(300));
    let (head, _) = answer.split_once("\r\n\r\n").expect("a head and a body");
    let head = head.trim_start_matches("HTTP/1.1 100 Continue\r\n\r\n");
    assert!(head.contains("HTTP/1.1 503"), "{answer}");
    assert!(
        head.to_ascii_lowercase()
            .contains("content-type: application/problem+json"),
        "{answer}"
    );
    // Nothing was stored.
    let list = crate::helpers::json(app.get("/v1/ontologies").await, reqwest::StatusCode::OK).await;
    assert_eq!(list["items"].as_array().unwrap().len(), 1);
}

#[tokio::test]
async fn half_a_request_line_is_cut_off_after_the_header_read_timeout() {
    let app = spawn_with(|c| c.header_read_timeout = Duration::from_millis(300)).await;
    let mut s = connect(&app).await;
    let started = Instant::now();
    s.write_all(b"GET /healt").await.unwrap();
    read_to_close(&mut s).await;
    assert!(
        started.elapsed() >= Duration::from_millis(300),
        "closed after {:?}",
        started.elapsed()
    );
    // The server still serves everyone else.
    let r = app.get("/healthz").await;
    assert_eq!(r.status(), reqwest::StatusCode::OK);

    // The wait for the next request head on a kept-alive connection is a
    // header read too (hyper starts the timer when it waits for a head).
    let mut kept = connect(&app).await;
    kept.write_all(b"GET /healthz HTTP/1.1\r\nHost: t\r\n\r\n")
        .await
        .unwrap();
    read_until(&mut kept, "\r\n\r\n").await;
    let answered = Instant::now();
    read_to_close(&mut kept).await;
    let quiet = answered.elapsed();
    assert!(
        quiet >= Duration::from_millis(250),
        "closed after {quiet:?}"
    );
    // Well before the idle timeout (60 s by default).
    assert!(quiet < Duration::from_secs(15), "closed after {quiet:?}");
}

#[tokio::test]
async fn an_idle_connection_is_closed_after_the_idle_timeout() {
    let app = spawn_with(|c| c.idle_timeout = Duration::from_millis(300)).await;
    let mut s = connect(&app).await;
    s.write_all(b"GET /healthz HTTP/1.1\r\nHost: t\r\n\r\n")
        .await
        .unwrap();
    read_until(&mut s, "\r\n\r\n").await;
    let answered = Instant::now();
    // Kept alive, then closed once quiet for the idle timeout (the
    // header-read timeout, 10 s by default, is far off).
    read_to_close(&mut s).await;
    let quiet = answered.elapsed();
    assert!(
        quiet >= Duration::from_millis(250),
        "closed after {quiet:?}"
    );
    assert!(quiet < Duration::from_secs(10), "closed after {quiet:?}");

    // A connection that never sends a byte is idle too.
    let mut silent = connect(&app).await;
    assert_eq!(read_to_close(&mut silent).await, "");
}

#[tokio::test]
async fn shutdown_ends_at_its_deadline_with_a_request_still_open() {
    let mut app = spawn_with(|c| {
        c.shutdown_timeout = Duration::from_millis(300);
        c.request_timeout = Duration::from_secs(600);
    })
    .await;
    let mut s = connect(&app).await;
    s.write_all(SLOW_UPLOAD).await.unwrap();
    // The handler is reading the body: the request is in flight.
    read_until(&mut s, "100 Continue").await;
    let started = Instant::now();
    tokio::time::timeout(GUARD, app.stop_gracefully())
        .await
        .expect("shutdown ends at its deadline, not when the request does");
    assert!(
        started.elapsed() >= Duration::from_millis(300),
        "stopped after {:?}: it should wait for the open request first",
        started.elapsed()
    );
    read_to_close(&mut s).await;
}

#[tokio::test]
async fn a_running_request_is_not_idle() {
    let app = spawn_with(|c| c.idle_timeout = Duration::from_millis(200)).await;
    let mut s = connect(&app).await;
    s.write_all(SLOW_UPLOAD).await.unwrap();
    read_until(&mut s, "100 Continue").await;
    // No byte either way for several idle timeouts, but the handler runs.
    tokio::time::sleep(Duration::from_millis(800)).await;
    let mut body = vec![b' '; 1000];
    body[0] = b'#';
    s.write_all(&body).await.unwrap();
    let answer = read_until(&mut s, "\r\n\r\n").await;
    let answer = answer.trim_start_matches("HTTP/1.1 100 Continue\r\n\r\n");
    assert!(answer.starts_with("HTTP/1.1 422"), "{answer}");
}
