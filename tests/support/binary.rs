//! The real `suitgraph serve` process as the test binaries start it (they
//! include this file with `#[path]`): spawned on a free port, waited for,
//! and killed when the test ends, pass or fail.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::io::{BufRead, BufReader, Lines};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

/// The binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_suitgraph");

/// How long a server may take to say it listens (migrations included).
pub const START_TIMEOUT: Duration = Duration::from_secs(60);

/// The arguments of `serve` on a port the kernel picks, for `db`.
pub fn serve_args(db: &str) -> [&str; 5] {
    ["serve", "--listen", "127.0.0.1:0", "--database", db]
}

/// `suitgraph serve` for `db`; add flags before [`Server::start`].
pub fn serve(db: &str) -> Command {
    let mut command = Command::new(BIN);
    command.args(serve_args(db));
    command
}

/// A running server process; dropping it kills it.
pub struct Server {
    pub child: Child,
    /// `http://127.0.0.1:PORT`.
    pub base: String,
}

impl Server {
    /// Spawns `command` (a `serve`, possibly behind a wrapper such as
    /// `prlimit`) and waits for its "listening on" log line, which names the
    /// port it bound.
    pub fn start(command: Command) -> Server {
        let (mut child, mut lines) = spawn_logged(command);
        let deadline = Instant::now() + START_TIMEOUT;
        while Instant::now() < deadline {
            let Some(Ok(line)) = lines.next() else { break };
            if let Some(base) = listening_url(&line) {
                // Keep draining the log so the server never blocks on the pipe.
                std::thread::spawn(move || for _ in lines {});
                return Server { child, base };
            }
        }
        let _ = child.kill();
        let _ = child.wait();
        panic!("server did not report its address");
    }

    /// Spawns `command` listening on the known `base` without waiting: a
    /// fleet starts all its replicas at once so that their start-ups race;
    /// [`Server::wait_ready`] then waits for each.
    pub fn spawn_at(mut command: Command, base: String) -> Server {
        let child = command.spawn().expect("the suitgraph binary starts");
        Server { child, base }
    }

    /// Polls `/readyz` until it answers 200, failing the test at `deadline`.
    pub async fn wait_ready(&self, http: &reqwest::Client, deadline: Instant) {
        loop {
            let ready = http.get(format!("{}/readyz", self.base)).send().await;
            if ready.is_ok_and(|r| r.status() == reqwest::StatusCode::OK) {
                return;
            }
            assert!(
                Instant::now() < deadline,
                "{} never became ready",
                self.base
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    /// SIGKILL: no graceful shutdown; returns once the process is gone.
    pub fn kill(&mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }

    /// Sends SIGTERM, the signal an orchestrator stops a service with.
    pub fn terminate(&self) {
        let status = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()
            .expect("kill runs");
        assert!(status.success());
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts `command`, returns its log lines up to the listening line, then
/// kills it: for what a server says while it starts.
pub fn start_up_log(command: Command) -> Vec<String> {
    let (mut child, lines) = spawn_logged(command);
    let deadline = Instant::now() + START_TIMEOUT;
    let mut log = Vec::new();
    for line in lines {
        let Ok(line) = line else { break };
        let done = listening_url(&line).is_some();
        log.push(line);
        if done || Instant::now() > deadline {
            break;
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    assert!(
        log.iter().any(|l| listening_url(l).is_some()),
        "server did not start: {log:?}"
    );
    log
}

/// Spawns with the log on stdout, plain and at `info`, where the listening
/// line is.
fn spawn_logged(mut command: Command) -> (Child, Lines<BufReader<ChildStdout>>) {
    let mut child = command
        .env("NO_COLOR", "1")
        .env("RUST_LOG", "info")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("binary starts");
    let stdout = child.stdout.take().expect("piped stdout");
    (child, BufReader::new(stdout).lines())
}

fn listening_url(line: &str) -> Option<String> {
    let i = line.find("listening on http://")?;
    Some(line[i + "listening on ".len()..].trim().to_string())
}
