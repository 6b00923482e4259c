//! Command-line and environment configuration (`SUITGRAPH_*`).

use std::net::SocketAddr;
use std::path::PathBuf;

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
    /// SQLite database: a file path or an `sqlite:` URL. Created if missing.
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
    /// Most entries the ontology's ancestor lists may hold in total (8 bytes
    /// each; every class keeps all its ancestors, so this grows with classes
    /// x depth). An ontology needing more is refused: 422 on upload, an
    /// error at start-up for a file or stored version.
    #[arg(long, env = "SUITGRAPH_MAX_ANCESTOR_ENTRIES",
          default_value_t = crate::ontology::DEFAULT_MAX_ANCESTOR_ENTRIES as u64,
          value_parser = clap::value_parser!(u64).range(1..=u64::from(u32::MAX)))]
    pub max_ancestor_entries: u64,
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
            max_ancestor_entries: crate::ontology::DEFAULT_MAX_ANCESTOR_ENTRIES as u64,
            write_batch_max: 256,
            write_batch_wait_us: 0,
            write_queue: 4096,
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
