use std::io::Write;

use anyhow::Context;
use clap::Parser;
use suitgraph::app;
use suitgraph::config::{Cli, ClusterArgs, Command, LogFormat};
use suitgraph::ontology::{self, ClassSet, Format};

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Serve(config) => {
            init_tracing(config.log_format);
            let app = app::build(config).await?;
            tracing::info!("suitgraph listening on http://{}", app.local_addr());
            app.run(app::shutdown_signal()).await?;
            tracing::info!("suitgraph stopped");
            Ok(())
        }
        Command::Cluster(args) => cluster(args),
    }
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
    let (bytes, format) = match &args.ontology {
        Some(path) => (
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?,
            Format::from_path(path)?,
        ),
        None => (app::BUNDLED_ONTOLOGY.to_vec(), Format::RdfXml),
    };
    let loaded = ontology::load(&bytes, format, &ontology::Limits::default())?;
    let t = &loaded.taxonomy;
    let o = t.lookup(&args.class)?;
    let mut models = Vec::new();
    for m in &args.models {
        models.push(t.lookup(m.trim())?);
    }
    let members = t.cluster(o, &ClassSet::new(models));
    let mut out = std::io::stdout().lock();
    writeln!(out, "C_o for {} (depth {}): {} member(s)", t.iri(o), t.depth(o), members.len())?;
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
