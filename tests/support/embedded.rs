//! The service in-process, as the test binaries that drive it over HTTP
//! start it (they include this file with `#[path]`): built from a config,
//! served on a port the kernel picks, stopped gracefully.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use suitgraph::app;
use suitgraph::config::ServeConfig;
use tokio::sync::oneshot;
use tokio::task::JoinHandle;

/// A running in-process server; dropping it asks it to stop.
pub struct Running {
    /// `http://127.0.0.1:PORT`.
    pub base: String,
    stop: Option<oneshot::Sender<()>>,
    task: Option<JoinHandle<std::io::Result<()>>>,
}

impl Running {
    pub async fn start(config: ServeConfig) -> Running {
        let server = app::build(config).await.expect("the service builds");
        let base = format!("http://{}", server.local_addr());
        let (stop, stopped) = oneshot::channel::<()>();
        let task = tokio::spawn(server.run(async {
            let _ = stopped.await;
        }));
        Running {
            base,
            stop: Some(stop),
            task: Some(task),
        }
    }

    /// The service on the SQLite database at `db`.
    pub async fn on(db: &str) -> Running {
        Running::start(ServeConfig::for_database(db.to_string())).await
    }

    /// Stops the server and waits until it has shut down cleanly.
    pub async fn stop(mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(task) = self.task.take() {
            task.await.unwrap().unwrap();
        }
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
    }
}
