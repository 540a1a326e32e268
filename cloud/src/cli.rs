//! Command line of `sfco-cloud`.

use crate::config::{CloudConfig, PlannerKind};
use crate::metrics::{LlmMetrics, Metrics};
use crate::service;
use anyhow::{anyhow, Context};
use clap::Parser;
use sfco_net::NetArgs;
use std::path::PathBuf;
use std::sync::Arc;

/// The slow planner of SFCo-Nav as a Zenoh service: answers plan requests from any number
/// of robots with the offline rules planner (default) or an OpenAI-compatible LLM.
/// Prints one JSON line of totals when stopped (SIGINT/SIGTERM). `sfco-cloud status`
/// lists the live replicas and robots of a fleet instead.
#[derive(Debug, Parser)]
#[command(name = "sfco-cloud", version, args_conflicts_with_subcommands = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    /// TOML config file (see config/cloud.toml).
    #[arg(long, value_name = "FILE", env = "SFCO_CLOUD_CONFIG")]
    pub config: Option<PathBuf>,
    /// Replica id (several replicas need distinct ids).
    #[arg(long, env = "SFCO_REPLICA")]
    pub replica: Option<String>,
    /// Planner: rules (offline) or openai.
    #[arg(long, env = "SFCO_PLANNER")]
    pub planner: Option<PlannerKind>,
    /// OpenAI-compatible base URL, e.g. https://api.openai.com/v1 or http://localhost:11434/v1.
    #[arg(long)]
    pub base_url: Option<String>,
    /// Model name for the openai planner.
    #[arg(long)]
    pub model: Option<String>,
    /// Name of the environment variable holding the API key.
    #[arg(long, value_name = "VAR")]
    pub api_key_env: Option<String>,
    /// Append every exchange (prompt, reply, usage, latency) to this JSON-lines file.
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Answer from a recorded JSON-lines file instead of a planner.
    #[arg(long, value_name = "FILE")]
    pub replay: Option<PathBuf>,
    /// Requests planned at once.
    #[arg(long)]
    pub max_concurrency: Option<usize>,
    /// Serve GET /metrics (Prometheus text 0.0.4) on this address, e.g. 127.0.0.1:9464
    /// [default: off].
    #[arg(long, value_name = "ADDR", env = "SFCO_METRICS")]
    pub metrics: Option<std::net::SocketAddr>,
    /// A statistics file for the rules planner instead of the embedded one (make it with
    /// `sfco-sim stats --out FILE`).
    #[arg(long, value_name = "FILE", env = "SFCO_STATS")]
    pub stats: Option<PathBuf>,
    /// Stream this replica's side (requests, latency, tokens) to a Rerun viewer: host:port
    /// or rerun+http://host:port/proxy.
    #[arg(long, value_name = "ADDR")]
    pub rerun: Option<String>,
    /// Save this replica's Rerun log to an .rrd file.
    #[arg(long, value_name = "FILE")]
    pub rrd: Option<PathBuf>,
    /// Rerun recording id: the edge's, to land in the same recording [default: random].
    #[arg(long, value_name = "ID", env = "SFCO_RECORDING_ID")]
    pub recording_id: Option<String>,
    #[command(flatten)]
    pub net: NetArgs,
}

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// List the live planner replicas (served, errors, p50, p99) and robots (episode,
    /// step, last C_t, last action, fallbacks, degraded) of a fleet, from their
    /// liveliness tokens and stats queryables; one that does not answer within the
    /// timeout is listed as unresponsive.
    Status(StatusArgs),
}

#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    /// Print JSON (one object per look) instead of tables.
    #[arg(long)]
    pub json: bool,
    /// Look again every SECS seconds, until interrupted.
    #[arg(long, value_name = "SECS")]
    pub watch: Option<f64>,
    /// How long each replica and robot gets to answer, milliseconds.
    #[arg(long, value_name = "MS", default_value_t = 1000)]
    pub timeout: u64,
    #[command(flatten)]
    pub net: NetArgs,
}

/// Looks at the fleet once, or every `--watch` seconds until SIGINT/SIGTERM.
pub async fn status(args: StatusArgs) -> anyhow::Result<()> {
    let timeout = std::time::Duration::from_millis(args.timeout.max(1));
    let every = match args.watch {
        Some(s) if !(s.is_finite() && s > 0.0) => {
            anyhow::bail!("--watch {s}: must be a positive number of seconds")
        }
        Some(s) => Some(std::time::Duration::from_secs_f64(s)),
        None => None,
    };
    let session = tokio::time::timeout(timeout * 10, sfco_net::open(&args.net))
        .await
        .context("opening the zenoh session timed out")?
        .map_err(|e| anyhow!(e))?;
    let shutdown = sfco_net::shutdown_signal();
    tokio::pin!(shutdown);
    loop {
        let fleet = crate::status::gather(&session, timeout).await?;
        if args.json {
            println!("{}", serde_json::to_string(&fleet)?);
        } else {
            if every.is_some() {
                print!("\x1b[2J\x1b[H");
            }
            print!("{}", crate::status::render_table(&fleet));
        }
        let Some(every) = every else { break };
        tokio::select! {
            () = &mut shutdown => break,
            () = tokio::time::sleep(every) => {}
        }
    }
    tokio::time::timeout(timeout * 10, session.close())
        .await
        .context("closing the zenoh session timed out")?
        .map_err(|e| anyhow!(e))?;
    Ok(())
}

/// The Rerun stream `--rerun`/`--rrd` ask for (app id `sfco_nav`); None when both are off.
pub fn recording(cli: &Cli) -> anyhow::Result<Option<rerun::RecordingStream>> {
    if cli.rerun.is_none() && cli.rrd.is_none() {
        return Ok(None);
    }
    let mut builder = rerun::RecordingStreamBuilder::new("sfco_nav");
    if let Some(id) = &cli.recording_id {
        builder = builder.recording_id(id.clone());
    }
    let mut sinks: Vec<Box<dyn rerun::sink::LogSink>> = Vec::new();
    if let Some(path) = &cli.rrd {
        let sink = rerun::sink::FileSink::new(path)
            .map_err(|e| anyhow!("--rrd {}: {e}", path.display()))?;
        sinks.push(Box::new(sink));
    }
    if let Some(addr) = &cli.rerun {
        let url = if addr.contains("://") {
            addr.clone()
        } else {
            format!("rerun+http://{addr}/proxy")
        };
        let uri: rerun::external::re_uri::ProxyUri = url
            .parse()
            .map_err(|e| anyhow!("--rerun {addr:?}: not a rerun proxy address ({e})"))?;
        sinks.push(Box::new(rerun::sink::GrpcSink::new(uri)));
    }
    let rec = builder
        .set_sinks(sinks)
        .map_err(|e| anyhow!("rerun recording: {e}"))?;
    Ok(Some(rec))
}

impl Cli {
    /// The effective config: defaults < file < env < flags.
    pub fn config(&self) -> anyhow::Result<CloudConfig> {
        let mut cfg = match &self.config {
            Some(p) => CloudConfig::load(p)?,
            None => CloudConfig::default(),
        };
        if let Some(r) = &self.replica {
            cfg.service.replica = r.clone();
        }
        if let Some(p) = self.planner {
            cfg.planner = p;
        }
        if let Some(u) = &self.base_url {
            cfg.openai.base_url = u.clone();
        }
        if let Some(m) = &self.model {
            cfg.openai.model = m.clone();
        }
        if let Some(k) = &self.api_key_env {
            cfg.openai.api_key_env = k.clone();
        }
        if let Some(r) = &self.record {
            cfg.record = Some(r.clone());
        }
        if let Some(r) = &self.replay {
            cfg.replay = Some(r.clone());
        }
        if let Some(n) = self.max_concurrency {
            cfg.service.max_concurrency = n;
        }
        if let Some(s) = &self.stats {
            cfg.stats = Some(s.clone());
        }
        if let Some(a) = self.metrics {
            cfg.service.metrics = Some(a);
        }
        cfg.validate().map_err(|e| anyhow!(e))?;
        Ok(cfg)
    }
}

/// Serves until SIGINT/SIGTERM and prints the totals as one JSON line (or runs the
/// subcommand).
pub async fn run(cli: Cli) -> anyhow::Result<()> {
    if let Some(Command::Status(args)) = cli.command {
        return status(args).await;
    }
    let cfg = cli.config()?;
    let llm = LlmMetrics::default();
    let planner = cfg.planner_metered(None, Some(llm.clone()))?;
    let metrics = Arc::new(Metrics::with_llm(
        &cfg.service.replica,
        &planner.name(),
        llm,
    ));
    // Bind first, so a taken address stops the replica before it serves.
    let http = match cfg.service.metrics {
        Some(addr) => {
            let listener = crate::metrics::bind(addr)
                .await
                .with_context(|| format!("--metrics {addr}: cannot listen"))?;
            tracing::info!(%addr, "metrics on http://{addr}/metrics");
            Some(tokio::spawn(crate::metrics::serve_http(
                listener,
                metrics.clone(),
                std::future::pending(),
            )))
        }
        None => None,
    };
    let session = sfco_net::open(&cli.net).await.map_err(|e| anyhow!(e))?;
    let rec = recording(&cli)?;
    let route = rec.clone().map(|r| -> service::RecordingFor {
        Arc::new(move |episode: &str| Some((r.clone(), episode.to_owned())))
    });
    let stats = service::serve_metered(
        session.clone(),
        cfg.service.clone(),
        planner,
        route,
        metrics,
        sfco_net::shutdown_signal(),
    )
    .await?;
    if let Some(http) = http {
        http.abort();
    }
    if let Some(rec) = rec {
        if let Err(e) = rec.flush_blocking() {
            tracing::warn!(%e, "rerun flush failed");
        }
    }
    println!("{}", serde_json::to_string(&stats)?);
    session.close().await.map_err(|e| anyhow!(e))?;
    Ok(())
}
