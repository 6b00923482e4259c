//! Builds the service from its configuration: opens the database, makes sure
//! an ontology is active, loads the catalog, binds the listener. The caller
//! supplies the shutdown future, so tests and the embedded simulator run the
//! same server as `suitgraph serve`.

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use thiserror::Error;
use tokio::net::TcpListener;

use crate::api::{self, AppState, BodyLimits, auth::Auth};
use crate::catalog::Knowledge;
use crate::config::ServeConfig;
use crate::ontology::{self, Format};
use crate::server::{self, ServerLimits};
use crate::service::Service;
use crate::service::catalog::{self, BadOntology, InitialOntology};
use crate::store::{self, PgConfig, PgStore, SqliteStore, Store, StoreError, WriterConfig};

/// The project's own household ontology, used when none is stored or given.
pub const BUNDLED_ONTOLOGY: &[u8] = include_bytes!("../ontologies/household.owl");

#[derive(Debug, Error)]
pub enum AppError {
    #[error(
        "refusing to listen on {0} without access tokens: set --tokens / SUITGRAPH_TOKENS, or listen on 127.0.0.1"
    )]
    PublicWithoutTokens(SocketAddr),
    #[error("invalid --tokens: {0}")]
    Tokens(#[from] api::auth::TokenSpecError),
    #[error("cannot read the token file {path}: {source}")]
    TokenFile {
        path: String,
        source: std::io::Error,
    },
    #[error("cannot read the ontology file {path}: {source}")]
    OntologyFile {
        path: String,
        source: std::io::Error,
    },
    #[error("ontology {origin}: {source}")]
    Ontology {
        origin: String,
        source: ontology::OntologyError,
    },
    #[error("database: {0}")]
    Store(#[from] StoreError),
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        addr: SocketAddr,
        source: std::io::Error,
    },
}

/// A bound, ready-to-run server.
#[derive(Debug)]
pub struct App {
    listener: TcpListener,
    state: api::SharedState,
    limits: ServerLimits,
}

/// Time the database gets to close once the shutdown deadline has passed.
const CLOSE_GRACE: Duration = Duration::from_secs(1);

fn tokens(config: &ServeConfig) -> Result<Auth, AppError> {
    let Some(spec) = config.tokens.as_deref() else {
        return Ok(Auth::disabled());
    };
    let text = match spec.strip_prefix('@') {
        Some(path) => std::fs::read_to_string(path).map_err(|source| AppError::TokenFile {
            path: path.to_string(),
            source,
        })?,
        None => spec.to_string(),
    };
    Ok(Auth::parse(&text)?)
}

/// The configured ontology file, or the bundled one: what a database
/// without an ontology starts with.
fn initial_ontology(config: &ServeConfig) -> Result<InitialOntology, AppError> {
    Ok(match &config.ontology {
        Some(path) => {
            let bytes = std::fs::read(path).map_err(|source| AppError::OntologyFile {
                path: path.display().to_string(),
                source,
            })?;
            let format = Format::from_path(path).map_err(|source| AppError::Ontology {
                origin: path.display().to_string(),
                source,
            })?;
            InitialOntology {
                bytes,
                format,
                origin: path.display().to_string(),
            }
        }
        None => InitialOntology {
            bytes: BUNDLED_ONTOLOGY.to_vec(),
            format: Format::RdfXml,
            origin: "ontologies/household.owl (bundled)".to_string(),
        },
    })
}

impl From<BadOntology> for AppError {
    fn from(e: BadOntology) -> Self {
        AppError::Ontology {
            origin: e.origin,
            source: e.source,
        }
    }
}

/// A database URL without its password, for messages and logs.
fn redact(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(start), Some(at)) if at > start => {
            let userinfo = &url[start + 3..at];
            match userinfo.split_once(':') {
                Some((user, _)) => format!("{}{user}:***{}", &url[..start + 3], &url[at..]),
                None => url.to_string(),
            }
        }
        _ => url.to_string(),
    }
}

/// Opens the database, prepares the catalog and binds the listener.
pub async fn build(config: ServeConfig) -> Result<App, AppError> {
    let auth = tokens(&config)?;
    if !auth.is_enabled() && !config.listen.ip().is_loopback() {
        return Err(AppError::PublicWithoutTokens(config.listen));
    }
    let writes = WriterConfig {
        batch_max: config.write_batch_max as usize,
        batch_wait: std::time::Duration::from_micros(config.write_batch_wait_us),
        queue: config.write_queue as usize,
    };
    let store: Arc<dyn Store> = match store::Engine::parse(&config.database)? {
        store::Engine::Sqlite(location) => Arc::new(SqliteStore::connect(&location, writes).await?),
        store::Engine::Postgres(url) => {
            tracing::info!(database = %redact(&url), "using PostgreSQL");
            Arc::new(PgStore::connect(&url, PgConfig::default()).await?)
        }
    };
    // The ancestor budget protects memory, so it applies to every source.
    let file_limits = ontology::Limits {
        max_ancestor_entries: usize::try_from(config.max_ancestor_entries).unwrap_or(usize::MAX),
        ..ontology::Limits::default()
    };
    let ontology_limits = ontology::Limits {
        max_bytes: config.max_ontology,
        ..file_limits.clone()
    };
    // The upload limit is for the network; a file the operator names, or one
    // already stored, is read with the parser's own bounds.
    let loaded = catalog::load(&*store, &file_limits, || initial_ontology(&config)).await?;
    if !loaded.installed
        && let Some(path) = &config.ontology
    {
        // Replacing the ontology re-keys what the fleet has learned, so it
        // is an explicit upload, never a side effect of a restart flag.
        tracing::warn!(
            ontology = %path.display(),
            active_version = loaded.catalog.ontology.record.id,
            "--ontology is ignored: the database already has an active ontology; \
             upload the file with POST /v1/ontologies to replace it"
        );
    }
    let (catalog, version) = (loaded.catalog, loaded.version);
    let listener = TcpListener::bind(config.listen)
        .await
        .map_err(|source| AppError::Bind {
            addr: config.listen,
            source,
        })?;
    let knowledge = Arc::new(Knowledge::at(catalog, version));
    let state = Arc::new(AppState {
        service: Service::new(store, Arc::clone(&knowledge)).with_ontology_limits(file_limits),
        knowledge,
        auth,
        metrics: api::metrics::Metrics::default(),
        limits: BodyLimits {
            json: config.max_body,
            ontology: config.max_ontology,
        },
        ontology_limits,
        request_timeout: config.request_timeout,
    });
    let limits = ServerLimits {
        header_read_timeout: config.header_read_timeout,
        idle_timeout: config.idle_timeout,
        shutdown_timeout: config.shutdown_timeout,
    };
    Ok(App {
        listener,
        state,
        limits,
    })
}

impl App {
    pub fn local_addr(&self) -> SocketAddr {
        self.listener
            .local_addr()
            .unwrap_or_else(|_| SocketAddr::from(([127, 0, 0, 1], 0)))
    }

    pub fn port(&self) -> u16 {
        self.local_addr().port()
    }

    /// The router `run` serves, for driving requests in-process (the fuzz
    /// targets do, without the listener).
    pub fn router(&self) -> axum::Router {
        api::router(Arc::clone(&self.state))
    }

    /// Serves until `shutdown` completes, then lets in-flight requests
    /// finish for up to the shutdown timeout, drops the connections still
    /// open, and closes the database (given at least [`CLOSE_GRACE`]).
    pub async fn run(
        self,
        shutdown: impl Future<Output = ()> + Send + 'static,
    ) -> std::io::Result<()> {
        let router = api::router(Arc::clone(&self.state));
        let started = server::serve(self.listener, router, self.limits, shutdown).await;
        let left = self
            .limits
            .shutdown_timeout
            .saturating_sub(started.elapsed())
            .max(CLOSE_GRACE);
        if tokio::time::timeout(left, self.state.service.store().close())
            .await
            .is_err()
        {
            tracing::warn!("the database did not close in time; exiting anyway");
        }
        Ok(())
    }
}

/// Completes on SIGINT (Ctrl-C) or SIGTERM.
pub fn shutdown_signal() -> impl Future<Output = ()> + Send + 'static {
    // The handlers are installed now, before the caller announces that it
    // listens (tokio's `ctrl_c()` would only install its handler when first
    // polled): a signal sent right after that line must shut down
    // gracefully, not kill the process with the default action.
    #[cfg(unix)]
    let handlers = {
        use tokio::signal::unix::{SignalKind, signal};
        (
            signal(SignalKind::interrupt()).ok(),
            signal(SignalKind::terminate()).ok(),
        )
    };
    async move {
        #[cfg(unix)]
        {
            async fn recv(s: Option<tokio::signal::unix::Signal>) {
                match s {
                    Some(mut s) => {
                        s.recv().await;
                    }
                    None => std::future::pending::<()>().await,
                }
            }
            let (int, term) = handlers;
            tokio::select! {
                () = recv(int) => tracing::info!("SIGINT received, shutting down"),
                () = recv(term) => tracing::info!("SIGTERM received, shutting down"),
            }
        }
        #[cfg(not(unix))]
        {
            if tokio::signal::ctrl_c().await.is_ok() {
                tracing::info!("Ctrl-C received, shutting down");
            } else {
                std::future::pending::<()>().await;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;

    async fn start_error(database: &str) -> AppError {
        let mut config = ServeConfig::for_database(database);
        config.listen = SocketAddr::from(([127, 0, 0, 1], 0));
        match build(config).await {
            Ok(_) => panic!("{database}: started"),
            Err(e) => e,
        }
    }

    #[tokio::test]
    async fn an_unknown_scheme_is_a_start_up_error_not_a_folder() {
        let e = start_error("mysql://root@127.0.0.1/suitgraph").await;
        assert!(
            matches!(e, AppError::Store(StoreError::UnsupportedEngine(ref s)) if s == "mysql"),
            "{e:?}"
        );
        assert!(e.to_string().contains("'mysql://'"), "{e}");
        assert!(!Path::new("mysql:").exists(), "no folder");
    }

    #[tokio::test]
    async fn an_in_memory_sqlite_database_is_refused_with_the_reason() {
        for database in ["sqlite::memory:", "sqlite://x.db?mode=memory"] {
            let e = start_error(database).await;
            assert!(
                matches!(e, AppError::Store(StoreError::InMemory(ref s)) if s == database),
                "{e:?}"
            );
            assert!(e.to_string().contains("give a file path"), "{e}");
        }
    }

    #[tokio::test]
    async fn a_postgres_url_is_not_taken_for_a_path() {
        // Port 1 refuses at once: the engine was PostgreSQL's, not a folder.
        let e = start_error("postgres://postgres:secret@127.0.0.1:1/x").await;
        assert!(
            matches!(
                e,
                AppError::Store(StoreError::Unavailable(_) | StoreError::Database(_))
            ),
            "{e:?}"
        );
        assert!(!e.to_string().contains("secret"), "password redacted: {e}");
        assert!(!Path::new("postgres:").exists(), "no folder");
    }
}
