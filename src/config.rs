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
    /// Compare selection policies (the paper's rule, Thompson sampling) by
    /// simulation, in process, on a scenario file or a fleet's learned data.
    Evaluate(EvaluateArgs),
    /// Measure throughput and latency of the select + report loop under
    /// concurrent clients, beside the disk's durable commit rate. For
    /// 127.0.0.1 or services you run yourself: it writes to them.
    Load(LoadArgs),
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
    /// `postgres://` URL (PostgreSQL, shared by any number of replicas).
    #[arg(long, env = "SUITGRAPH_DATABASE", default_value = "data/suitgraph.db")]
    pub database: String,
    /// Ontology (RDF/XML or Turtle) loaded when the database has none yet;
    /// ignored, with a warning, when it has one.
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
    /// Longest time, in seconds, a request may take to produce its response;
    /// past it the client gets 503 problem+json (nothing was stored). A
    /// write that began to commit gets as long again to be answered with
    /// what happened; past that, 504 `outcome-unknown` (retry with the same
    /// Idempotency-Key).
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
            max_ancestor_entries: crate::ontology::DEFAULT_MAX_ANCESTOR_ENTRIES as u64,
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
    /// Base URL of the service to run against. It writes models, selections
    /// and outcomes there (robots `sim-robot-N`, modes `sim-<time>-<seed>`), so
    /// a service that already holds data needs --allow-writes.
    #[arg(long, env = "SUITGRAPH_URL", default_value = "http://127.0.0.1:8080")]
    pub url: String,
    /// Start an in-process service on a temporary database instead of using --url.
    #[arg(long)]
    pub embedded: bool,
    /// Run against a --url service that already holds models or robots. Its
    /// views stay clean when filtered by mode; the simulated models can be
    /// retired with `DELETE /v1/models/{id}` (listed by `GET /v1/models?mode=...`).
    #[arg(long, conflicts_with = "embedded")]
    pub allow_writes: bool,
    /// With --url and --ontology: go ahead even if the upload orphans models
    /// or experience the service holds (classes the file lacks); without it
    /// such an upload fails and says what it would orphan.
    #[arg(long, requires = "ontology", conflicts_with = "embedded")]
    pub allow_orphans: bool,
    /// Bearer token for the service: the robot role suffices (models are
    /// registered only for classes that have none); uploading --ontology needs admin.
    #[arg(long, env = "SUITGRAPH_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Ontology to run on (RDF/XML or Turtle). With --embedded it is loaded
    /// into the temporary service (default: the bundled household ontology).
    /// With --url it is uploaded and becomes the service's active ontology;
    /// without it the service's active ontology is used as it is.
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
    /// Also write the results of every run as CSV to this file (replacing it).
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// No progress bar on stderr.
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Debug, Clone, Args)]
#[command(group(clap::ArgGroup::new("fleet").args(["url", "database"])))]
pub struct EvaluateArgs {
    /// Scenario JSON (the `simulate` format, optionally with explicit
    /// clusters); default: examples/paper-scenario.json (bundled).
    #[arg(long, conflicts_with = "url")]
    pub scenario: Option<PathBuf>,
    /// Ontology giving the clusters of a scenario without explicit ones
    /// (RDF/XML or Turtle). Default: the bundled household ontology.
    #[arg(long, conflicts_with = "url")]
    pub ontology: Option<PathBuf>,
    /// Evaluate on a fleet's own data instead of a scenario: read the
    /// clusters and learned posteriors from this service (read-only GETs;
    /// each run draws every pair's true success probability from its posterior).
    #[arg(long, conflicts_with = "database")]
    pub url: Option<String>,
    /// Like --url, from a fleet's SQLite database file instead of a running
    /// service (pending migrations are applied, nothing else is written);
    /// with --from-log also a postgres:// URL.
    #[arg(long, conflicts_with_all = ["scenario", "ontology"])]
    pub database: Option<PathBuf>,
    /// Bearer token for --url (the read role suffices).
    #[arg(long, env = "SUITGRAPH_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// With --url or --database: only these actions (comma-separated);
    /// default every action.
    #[arg(long, value_delimiter = ',', requires = "fleet")]
    pub actions: Vec<String>,
    /// With --url or --database: the qualitative mode whose experience to use.
    #[arg(long, default_value = "default", requires = "fleet")]
    pub mode: String,
    /// Policies to compare, comma-separated: `paper`, `thompson` or
    /// `thompson:w=W` (similarity weight W in [0, 10]).
    #[arg(long, value_delimiter = ',', default_value = "paper,thompson")]
    pub policies: Vec<crate::suitability::Policy>,
    /// Trials per object and run.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub trials: u32,
    /// Runs per policy; the intervals hold the middle 90% of them.
    #[arg(long, default_value_t = 400, value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub runs: u32,
    /// Seed of the first run; run r uses seed + r.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Only these test objects (comma-separated names).
    #[arg(long, value_delimiter = ',')]
    pub objects: Vec<String>,
    /// Print the report as JSON instead of tables.
    #[arg(long)]
    pub json: bool,
    /// Also write an SVG plot of mean cumulative regret against trials here.
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// No progress on stderr.
    #[arg(long)]
    pub quiet: bool,
    /// Off-policy evaluation instead of simulation: estimate, from the
    /// logged selections and outcomes of --database (an SQLite file or a
    /// postgres:// URL) or --url (its export), what each of --policies
    /// would have scored on the logged decisions: IPW, SNIPW and doubly
    /// robust estimates with 95% intervals (docs/off-policy.md).
    #[arg(long, requires = "fleet", conflicts_with_all = ["trials", "runs", "objects", "svg"])]
    pub from_log: bool,
    /// With --from-log --json: also every round's target probabilities and
    /// direct-model values.
    #[arg(long, requires = "from_log")]
    pub rounds: bool,
}

#[derive(Debug, Clone, Args)]
#[command(group(clap::ArgGroup::new("target").required(true).args(["url", "embedded"])))]
pub struct LoadArgs {
    /// Base URL(s) of the service, comma-separated; clients are spread over
    /// them round-robin. Only for 127.0.0.1 or services you run yourself.
    #[arg(long, value_delimiter = ',')]
    pub url: Vec<String>,
    /// Start an in-process service on a temporary database in the folder of
    /// --database (so on the same disk), removed afterwards.
    #[arg(long, conflicts_with = "url")]
    pub embedded: bool,
    /// Whose disk to use: --embedded puts its temporary database in this
    /// file's folder; the durable commit probe runs there in both modes.
    #[arg(long, env = "SUITGRAPH_DATABASE", default_value = "data/suitgraph.db")]
    pub database: String,
    /// Concurrent clients, each a select + report loop.
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(1..=4096))]
    pub clients: u32,
    /// How long to measure, e.g. `10s`, `500ms`, `2m` or seconds.
    #[arg(long, default_value = "10s", value_parser = parse_duration)]
    pub duration: Duration,
    /// Load before measuring starts (not counted in the rates).
    #[arg(long, default_value = "1s", value_parser = parse_duration)]
    pub warmup: Duration,
    /// How long to measure the disk's one-thread durable commit rate; `0s` skips it.
    #[arg(long, default_value = "2s", value_parser = parse_duration)]
    pub probe: Duration,
    /// Ontology: with --embedded the service's; with --url only used to choose
    /// the objects, unless --upload-ontology. Default: the bundled household ontology.
    #[arg(long)]
    pub ontology: Option<PathBuf>,
    /// With --url: upload --ontology as the active ontology of every URL first.
    #[arg(long, requires = "ontology", conflicts_with = "embedded")]
    pub upload_ontology: bool,
    /// With --upload-ontology: go ahead even if the upload orphans models or
    /// experience the service holds (classes the file lacks); without it
    /// such an upload fails and says what it would orphan.
    #[arg(long, requires = "upload_ontology")]
    pub allow_orphans: bool,
    /// Bearer token (needs the admin role: setup registers models).
    #[arg(long, env = "SUITGRAPH_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Probability that a reported execution succeeded.
    #[arg(long, default_value_t = 0.7, value_parser = parse_probability)]
    pub success_probability: f64,
    /// Seed of the clients' random draws (client c uses seed + c).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Action of every selection.
    #[arg(long, default_value = "grasp")]
    pub action: String,
    /// Qualitative mode of every selection, marking the load's data.
    #[arg(long, default_value = "load-test")]
    pub mode: String,
    /// --embedded: run the load twice, with write_batch_max = 1 and then with
    /// --write-batch-max, and print both rows and their ratio.
    #[arg(long, conflicts_with = "url")]
    pub compare_batching: bool,
    /// --embedded: the service's write_batch_max.
    #[arg(long, default_value_t = 256, conflicts_with = "url",
          value_parser = clap::value_parser!(u32).range(1..=10_000))]
    pub write_batch_max: u32,
    /// --embedded: the service's write_batch_wait_us.
    #[arg(long, default_value_t = 0, conflicts_with = "url",
          value_parser = clap::value_parser!(u64).range(0..=1_000_000))]
    pub write_batch_wait_us: u64,
    /// After the run, check that every acknowledged outcome is stored (always
    /// done with --embedded; with --url it reads the first URL).
    #[arg(long)]
    pub verify: bool,
    /// Write the acknowledged outcome ids there, one per line, after the run.
    #[arg(long)]
    pub acked_file: Option<PathBuf>,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// No progress lines on stderr.
    #[arg(long)]
    pub quiet: bool,
}

/// Parses `10s`, `500ms`, `2m`, `1.5s`, `250us` or a number of seconds.
pub fn parse_duration(text: &str) -> Result<Duration, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let value: f64 = number
        .parse()
        .map_err(|_| format!("'{text}' is not a duration such as 10s, 500ms or 2m"))?;
    let seconds = match unit.trim() {
        "" | "s" => value,
        "ms" => value / 1e3,
        "us" | "µs" => value / 1e6,
        "m" | "min" => value * 60.0,
        "h" => value * 3600.0,
        other => {
            return Err(format!(
                "unknown unit '{other}' in '{text}': use h, m, s, ms or us"
            ));
        }
    };
    if !(0.0..=86_400.0).contains(&seconds) {
        return Err(format!("'{text}' is outside 0 to 24 hours"));
    }
    Ok(Duration::from_secs_f64(seconds))
}

fn parse_probability(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(p) if (0.0..=1.0).contains(&p) => Ok(p),
        _ => Err(format!("'{text}' is not a probability between 0 and 1")),
    }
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

    #[test]
    fn durations_in_human_units() {
        let ok = |s: &str| parse_duration(s).map(|d| d.as_micros());
        assert_eq!(ok("10s"), Ok(10_000_000));
        assert_eq!(ok("500ms"), Ok(500_000));
        assert_eq!(ok("1.5"), Ok(1_500_000));
        assert_eq!(ok("2m"), Ok(120_000_000));
        assert_eq!(ok("250us"), Ok(250));
        assert_eq!(ok("0s"), Ok(0));
        for bad in ["", "s", "ten", "5 parsecs", "-1s", "25h", "1.2.3s"] {
            assert!(parse_duration(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn load_needs_exactly_one_target_and_batching_needs_embedded() {
        let parse = |args: &[&str]| {
            Cli::try_parse_from(["suitgraph", "load"].iter().chain(args)).map(|c| c.command)
        };
        assert!(parse(&[]).is_err());
        assert!(parse(&["--embedded", "--url", "http://127.0.0.1:1"]).is_err());
        assert!(parse(&["--url", "http://127.0.0.1:1", "--compare-batching"]).is_err());
        assert!(
            parse(&[
                "--url",
                "http://127.0.0.1:1",
                "--success-probability",
                "1.5"
            ])
            .is_err()
        );
        assert!(parse(&["--url", "http://127.0.0.1:1", "--upload-ontology"]).is_err());
        assert!(parse(&["--url", "http://127.0.0.1:1", "--write-batch-max", "4"]).is_err());
        assert!(parse(&["--embedded", "--compare-batching", "--write-batch-max", "4"]).is_ok());
        let Ok(Command::Load(args)) = parse(&["--url", "http://127.0.0.1:1,http://127.0.0.1:2"])
        else {
            panic!("valid arguments");
        };
        assert_eq!(args.url.len(), 2);
        assert_eq!((args.clients, args.duration), (64, Duration::from_secs(10)));
    }
}
