//! Command-line and environment configuration (`SUITGRAPH_*`).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// suitgraph: an ontology-assisted knowledge service that tells robots which
/// learned execution model to reuse for a new object class.
#[derive(Debug, Parser)]
#[command(name = "suitgraph", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the HTTP service.
    Serve(ServeConfig),
    /// Print the object cluster C_o of a class, with Wu-Palmer similarities.
    Cluster(ClusterArgs),
    /// Replay the paper's experiment (Table II) against a service over HTTP.
    Simulate(SimulateArgs),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    Text,
    Json,
}

/// Settings of `suitgraph serve`; each is a flag and an environment variable.
#[derive(Debug, Clone, Args)]
pub struct ServeConfig {
    /// Address to listen on (host:port). Without tokens only loopback is allowed.
    #[arg(long, env = "SUITGRAPH_LISTEN", default_value = "127.0.0.1:8080")]
    pub listen: SocketAddr,
    /// Database: a file path or an `sqlite:` URL (SQLite, created if missing), or a
    /// `postgres://` URL (PostgreSQL; the HTTP API does not run on it yet).
    #[arg(long, env = "SUITGRAPH_DATABASE", default_value = "data/suitgraph.db")]
    pub database: String,
    /// Ontology (RDF/XML or Turtle) loaded when the database has none yet.
    /// Defaults to the bundled household ontology.
    #[arg(long, env = "SUITGRAPH_ONTOLOGY")]
    pub ontology: Option<PathBuf>,
    /// Log output format.
    #[arg(long, env = "SUITGRAPH_LOG_FORMAT", value_enum, default_value = "text")]
    pub log_format: LogFormat,
    /// Access tokens: comma-separated `role:secret` pairs (roles: read, robot,
    /// admin), or `@FILE` with one pair per line. Sent as `Authorization: Bearer secret`.
    #[arg(long, env = "SUITGRAPH_TOKENS", hide_env_values = true)]
    pub tokens: Option<String>,
    /// Largest JSON request body, in bytes.
    #[arg(long, env = "SUITGRAPH_MAX_BODY", default_value_t = 1024 * 1024)]
    pub max_body: usize,
    /// Largest ontology upload, in bytes.
    #[arg(long, env = "SUITGRAPH_MAX_ONTOLOGY", default_value_t = 64 * 1024 * 1024)]
    pub max_ontology: usize,
    /// Most write operations (selections, outcomes, catalog changes) committed
    /// together in one SQLite transaction and fsync. 1 turns batching off.
    #[arg(long, env = "SUITGRAPH_WRITE_BATCH_MAX", default_value_t = 256,
          value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub write_batch_max: u32,
    /// Longest time, in microseconds, the writer waits for more operations
    /// before committing a batch. 0: commit what is queued at once, so a lone
    /// request never waits for company.
    #[arg(long, env = "SUITGRAPH_WRITE_BATCH_WAIT_US", default_value_t = 0,
          value_parser = clap::value_parser!(u64).range(0..=1_000_000))]
    pub write_batch_wait_us: u64,
    /// Write operations that may wait for the writer; past this a write is
    /// answered 503 with Retry-After instead of queueing without bound.
    #[arg(long, env = "SUITGRAPH_WRITE_QUEUE", default_value_t = 4096,
          value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    pub write_queue: u32,
    /// Longest time, in seconds, a request may take to produce its response;
    /// past it the client gets 503 problem+json.
    #[arg(long, env = "SUITGRAPH_REQUEST_TIMEOUT", default_value = "30", value_parser = seconds)]
    pub request_timeout: Duration,
    /// Longest time, in seconds, graceful shutdown waits for open requests
    /// before closing their connections anyway.
    #[arg(long, env = "SUITGRAPH_SHUTDOWN_TIMEOUT", default_value = "10", value_parser = seconds)]
    pub shutdown_timeout: Duration,
    /// Longest time, in seconds, a client may take to send a request's line
    /// and headers (also the wait for the next request on a kept-alive
    /// connection); then the connection is closed.
    #[arg(long, env = "SUITGRAPH_HEADER_READ_TIMEOUT", default_value = "10", value_parser = seconds)]
    pub header_read_timeout: Duration,
    /// Seconds a connection may pass with no request running and no byte
    /// read or written before it is closed.
    #[arg(long, env = "SUITGRAPH_IDLE_TIMEOUT", default_value = "60", value_parser = seconds)]
    pub idle_timeout: Duration,
}

/// The longest accepted timeout: a day.
const MAX_SECONDS: f64 = 86_400.0;

/// A timeout in seconds, fractions allowed: greater than 0, at most a day.
pub fn seconds(text: &str) -> Result<Duration, String> {
    let value: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("'{text}' is not a number of seconds"))?;
    if value > 0.0 && value <= MAX_SECONDS {
        Ok(Duration::from_secs_f64(value))
    } else {
        Err(format!(
            "{text} is out of range: give more than 0 and at most {MAX_SECONDS} seconds"
        ))
    }
}

impl ServeConfig {
    /// Defaults for an embedded or test server on a given database.
    pub fn for_database(database: impl Into<String>) -> ServeConfig {
        ServeConfig {
            listen: SocketAddr::from(([127, 0, 0, 1], 0)),
            database: database.into(),
            ontology: None,
            log_format: LogFormat::Text,
            tokens: None,
            max_body: 1024 * 1024,
            max_ontology: 64 * 1024 * 1024,
            write_batch_max: 256,
            write_batch_wait_us: 0,
            write_queue: 4096,
            request_timeout: Duration::from_secs(30),
            shutdown_timeout: Duration::from_secs(10),
            header_read_timeout: Duration::from_secs(10),
            idle_timeout: Duration::from_secs(60),
        }
    }
}

#[derive(Debug, Clone, Args)]
pub struct ClusterArgs {
    /// Ontology file (RDF/XML or Turtle); defaults to the bundled household ontology.
    #[arg(long)]
    pub ontology: Option<PathBuf>,
    /// Classes that have an execution model (IRIs or local names, comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub models: Vec<String>,
    /// The object class whose cluster to print.
    pub class: String,
}

#[derive(Debug, Clone, Args)]
pub struct SimulateArgs {
    /// Base URL of the service to run against.
    #[arg(long, env = "SUITGRAPH_URL", default_value = "http://127.0.0.1:8080")]
    pub url: String,
    /// Start an in-process service on a temporary database instead of using --url.
    #[arg(long)]
    pub embedded: bool,
    /// Bearer token for the service (needs the admin role: it registers models).
    #[arg(long, env = "SUITGRAPH_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Ontology to run on (RDF/XML or Turtle). With --url it is uploaded and
    /// becomes the service's active ontology. Default: the bundled household ontology.
    #[arg(long)]
    pub ontology: Option<PathBuf>,
    /// Scenario JSON with the success probabilities; default: examples/paper-scenario.json (bundled).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Simulated robots sharing the service concurrently.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=256))]
    pub robots: u16,
    /// Seed of the first run; run r uses seed + r.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Trials per action and test object.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub trials: u32,
    /// Repetitions over consecutive seeds; prints how often o* agrees with the paper.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub runs: u32,
    /// Where to write the results as CSV.
    #[arg(long, default_value = "simulation.csv")]
    pub csv: PathBuf,
    /// No progress bar on stderr.
    #[arg(long)]
    pub quiet: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timeouts_are_positive_seconds_up_to_a_day() {
        assert_eq!(seconds("30"), Ok(Duration::from_secs(30)));
        assert_eq!(seconds("0.25"), Ok(Duration::from_millis(250)));
        for bad in ["0", "-1", "NaN", "inf", "86401", "soon", ""] {
            assert!(seconds(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn serve_defaults_match_for_database() {
        let parsed = Cli::try_parse_from(["suitgraph", "serve"]).expect("parses");
        let Command::Serve(c) = parsed.command else {
            panic!("serve");
        };
        let d = ServeConfig::for_database("x");
        assert_eq!(
            (
                c.request_timeout,
                c.shutdown_timeout,
                c.header_read_timeout,
                c.idle_timeout
            ),
            (
                d.request_timeout,
                d.shutdown_timeout,
                d.header_read_timeout,
                d.idle_timeout
            )
        );
    }
}
