use std::io::Write;

use anyhow::Context;
use clap::Parser;
use suitgraph::app;
use suitgraph::config::{
    Cli, ClusterArgs, Command, EvaluateArgs, LoadArgs, LogFormat, SimulateArgs,
};
use suitgraph::ontology::{self, ClassSet, Format};

/// Requests allocate and free many small buffers on many threads (bodies,
/// JSON, statement arguments); glibc's allocator spent a tenth of the
/// service's CPU under load in them, mimalloc's thread-local heaps far less.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Serve(config) => {
            init_tracing(config.log_format);
            let app = app::build(config).await?;
            let shutdown = app::shutdown_signal();
            tracing::info!("suitgraph listening on http://{}", app.local_addr());
            app.run(shutdown).await?;
            tracing::info!("suitgraph stopped");
            Ok(())
        }
        Command::Cluster(args) => cluster(args),
        Command::Simulate(args) => simulate(args).await,
        Command::Evaluate(args) => evaluate(args).await,
        Command::Load(args) => load(args).await,
    }
}

async fn load(args: LoadArgs) -> anyhow::Result<()> {
    use suitgraph::tools::load;
    // Dropping the run on Ctrl-C removes its temporary databases on the way out.
    let report = tokio::select! {
        report = load::run(&args) => report?,
        _ = tokio::signal::ctrl_c() => anyhow::bail!("interrupted"),
    };
    let mut out = std::io::stdout().lock();
    if args.json {
        serde_json::to_writer_pretty(&mut out, &report)?;
        writeln!(out)?;
    } else {
        write!(out, "{}", load::render(&report))?;
    }
    Ok(())
}

async fn evaluate(args: EvaluateArgs) -> anyhow::Result<()> {
    if args.from_log {
        return evaluate_from_log(&args).await;
    }
    use suitgraph::suitability::Hyperparameters;
    use suitgraph::tools::evaluate::{self as eval, Options};
    use suitgraph::tools::simulate::{self, Api, Scenario};
    let (mut cases, objects) = if let Some(url) = &args.url {
        let api = Api::new(url, args.token.clone())?;
        let cases = eval::cases_from_service(&api, &args.actions, &args.mode).await?;
        if cases.is_empty() {
            anyhow::bail!(
                "{url} has no object class with experience under mode '{}' that reuses other classes' models",
                args.mode
            );
        }
        let objects: Vec<String> = cases.iter().map(|c| c.object.clone()).collect();
        (cases, objects)
    } else if let Some(path) = &args.database {
        let cases = eval::cases_from_database(path, &args.actions, &args.mode).await?;
        if cases.is_empty() {
            anyhow::bail!(
                "{} has no object class with experience under mode '{}' that reuses other classes' models",
                path.display(),
                args.mode
            );
        }
        let objects: Vec<String> = cases.iter().map(|c| c.object.clone()).collect();
        (cases, objects)
    } else {
        let text = match &args.scenario {
            Some(p) => std::fs::read_to_string(p)
                .with_context(|| format!("cannot read {}", p.display()))?,
            None => simulate::PAPER_SCENARIO.to_string(),
        };
        let scenario = Scenario::parse(&text)?;
        let loaded = if scenario.clusters.is_empty() {
            let (bytes, format) = read_ontology(args.ontology.as_ref())?;
            Some(ontology::load(
                &bytes,
                format,
                &ontology::Limits::default(),
            )?)
        } else {
            None
        };
        let cases = eval::cases_from_scenario(
            &scenario,
            loaded.as_ref().map(|l| &l.taxonomy),
            Hyperparameters::default(),
        )?;
        (cases, scenario.test_objects)
    };
    if !args.objects.is_empty() {
        for o in &args.objects {
            if !objects.contains(o) {
                anyhow::bail!("--objects: {o} is not one of the objects to evaluate");
            }
        }
        cases.retain(|c| args.objects.contains(&c.object));
    }
    let opts = Options {
        policies: args.policies.clone(),
        trials: args.trials,
        runs: args.runs,
        seed: args.seed,
        progress: !args.quiet,
    };
    if !args.quiet {
        eprintln!(
            "evaluating {} polic(ies) x {} run(s) x {} case(s) x {} trials",
            opts.policies.len(),
            opts.runs,
            cases.len(),
            opts.trials
        );
    }
    let report = eval::evaluate(&cases, &opts)?;
    let mut out = std::io::stdout().lock();
    if args.json {
        serde_json::to_writer_pretty(&mut out, &report)?;
        writeln!(out)?;
    } else {
        write!(out, "{}", eval::render_text(&report))?;
    }
    if let Some(path) = &args.svg {
        std::fs::write(path, eval::render_svg(&report))
            .with_context(|| format!("cannot write {}", path.display()))?;
        if !args.quiet {
            eprintln!("wrote {}", path.display());
        }
    }
    Ok(())
}

/// `evaluate --from-log`: off-policy estimates from a fleet's log.
async fn evaluate_from_log(args: &EvaluateArgs) -> anyhow::Result<()> {
    use suitgraph::tools::offpolicy::{self, Filter, Options};
    let filter = Filter {
        actions: args.actions.clone(),
        mode: Some(args.mode.clone()),
    };
    let (log, settings) = match (&args.url, &args.database) {
        (Some(url), _) => offpolicy::from_service(url, args.token.as_deref(), &filter).await?,
        (None, Some(db)) => offpolicy::from_database(&db.to_string_lossy(), &filter).await?,
        (None, None) => anyhow::bail!("--from-log needs --database or --url"),
    };
    let opts = Options {
        targets: args.policies.clone(),
        seed: args.seed,
        details: args.rounds,
    };
    if !args.quiet {
        eprintln!(
            "evaluating {} polic(ies) on {} logged decision(s)",
            opts.targets.len(),
            log.rounds.len()
        );
    }
    let report = offpolicy::evaluate(&log, &settings, &opts)?;
    let mut out = std::io::stdout().lock();
    if args.json {
        serde_json::to_writer_pretty(&mut out, &report)?;
        writeln!(out)?;
    } else {
        write!(out, "{}", offpolicy::render_text(&report))?;
    }
    Ok(())
}

fn read_ontology(path: Option<&std::path::PathBuf>) -> anyhow::Result<(Vec<u8>, Format)> {
    Ok(match path {
        Some(path) => (
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?,
            Format::from_path(path)?,
        ),
        None => (app::BUNDLED_ONTOLOGY.to_vec(), Format::RdfXml),
    })
}

async fn simulate(args: SimulateArgs) -> anyhow::Result<()> {
    use suitgraph::tools::simulate::{self, Api, Embedded, Options, Scenario};
    let text = match &args.scenario {
        Some(p) => {
            std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?
        }
        None => simulate::PAPER_SCENARIO.to_string(),
    };
    let scenario = Scenario::parse(&text)?;
    if !scenario.clusters.is_empty() {
        anyhow::bail!(
            "this scenario gives its clusters explicitly, which a service cannot use (it derives C_o from its ontology); run it with `suitgraph evaluate --scenario`"
        );
    }
    let opts = Options {
        robots: usize::from(args.robots),
        trials: args.trials,
        seed: args.seed,
        runs: args.runs,
        progress: !args.quiet,
    };
    let embedded = if args.embedded {
        Some(Embedded::start(args.ontology.clone()).await?)
    } else {
        None
    };
    let base = embedded
        .as_ref()
        .map_or(args.url.clone(), |e| e.base.clone());
    let api = Api::new(&base, args.token.clone())?;
    let prefix = if embedded.is_some() {
        "sim".to_string()
    } else {
        simulate::check_target(&api, args.allow_writes).await?;
        if let Some(path) = &args.ontology {
            let bytes =
                std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
            let turtle = Format::from_path(path)? == Format::Turtle;
            api.upload_ontology(bytes, turtle, args.allow_orphans)
                .await?;
            eprintln!(
                "uploaded {} as the active ontology of {base}",
                path.display()
            );
        }
        // A fresh mode per invocation keeps runs apart on a long-lived service.
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        format!("sim-{now}")
    };
    eprintln!(
        "simulating {} run(s) x {} action(s) x {} objects x {} trials with {} robot(s) against {base}",
        opts.runs,
        scenario.actions.len(),
        scenario.test_objects.len(),
        opts.trials,
        opts.robots
    );
    let runs = simulate::run_all(&api, &scenario, &opts, &prefix).await;
    let embedded_run = embedded.is_some();
    if let Some(e) = embedded {
        e.stop().await;
    }
    let runs = runs?;
    let mut out = std::io::stdout().lock();
    if let Some(first) = runs.first() {
        writeln!(
            out,
            "Results of run seed {} ({} trials per object):",
            first.seed, opts.trials
        )?;
        write!(out, "{}", simulate::render_table(&scenario, first))?;
        let sizes: Vec<usize> = first.actions.values().next().map_or(Vec::new(), |cells| {
            cells.iter().map(|c| c.cluster_size).collect()
        });
        let paper: Vec<usize> = scenario
            .test_objects
            .iter()
            .filter_map(|o| scenario.paper_cluster_sizes.get(o).copied())
            .collect();
        if paper.len() == sizes.len() {
            let verdict = if paper == sizes {
                "matches"
            } else {
                "DIFFERS FROM"
            };
            writeln!(out, "|C_o| row {verdict} the paper's {paper:?}")?;
        }
    }
    if runs.len() > 1 {
        writeln!(out)?;
        write!(out, "{}", simulate::render_agreement(&scenario, &runs))?;
    }
    if embedded_run {
        writeln!(out, "(the temporary service and its data are gone)")?;
    } else {
        let modes: Vec<String> = runs
            .iter()
            .map(|r| format!("{prefix}-{}", r.seed))
            .collect();
        writeln!(
            out,
            "wrote under robot ids sim-robot-* and mode(s) {}; list the models with GET /v1/models?mode=MODE and retire each with DELETE /v1/models/{{id}}",
            modes.join(", ")
        )?;
    }
    if let Some(path) = &args.csv {
        std::fs::write(path, simulate::to_csv(&scenario, &runs))
            .with_context(|| format!("cannot write {}", path.display()))?;
        writeln!(out, "wrote {}", path.display())?;
    }
    Ok(())
}

fn init_tracing(format: LogFormat) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,sqlx=warn"));
    let builder = tracing_subscriber::fmt().with_env_filter(filter);
    match format {
        LogFormat::Text => builder.init(),
        LogFormat::Json => builder.json().init(),
    }
}

fn cluster(args: ClusterArgs) -> anyhow::Result<()> {
    let (bytes, format) = read_ontology(args.ontology.as_ref())?;
    let loaded = ontology::load(&bytes, format, &ontology::Limits::default())?;
    let t = &loaded.taxonomy;
    let o = t.lookup(&args.class)?;
    let mut models = Vec::new();
    for m in &args.models {
        models.push(t.lookup(m.trim())?);
    }
    let members = t.cluster(o, &ClassSet::new(models));
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "C_o for {} (depth {}): {} member(s)",
        t.iri(o),
        t.depth(o),
        members.len()
    )?;
    for m in members {
        writeln!(
            out,
            "  {:<9} {:<30} s = {:.4}",
            m.relation.as_str(),
            t.name(m.class),
            m.similarity
        )?;
    }
    Ok(())
}
