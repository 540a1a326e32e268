//! Command line of `sfco-cloud`.

use crate::config::{CloudConfig, PlannerKind};
use crate::service;
use anyhow::anyhow;
use clap::Parser;
use sfco_net::NetArgs;
use std::path::PathBuf;

/// The slow planner of SFCo-Nav as a Zenoh service: answers plan requests from any number
/// of robots with the offline rules planner (default) or an OpenAI-compatible LLM.
/// Prints one JSON line of totals when stopped (SIGINT/SIGTERM).
#[derive(Debug, Parser)]
#[command(name = "sfco-cloud", version)]
pub struct Cli {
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
        cfg.validate().map_err(|e| anyhow!(e))?;
        Ok(cfg)
    }
}

/// Serves until SIGINT/SIGTERM and prints the totals as one JSON line.
pub async fn run(cli: Cli) -> anyhow::Result<()> {
    let cfg = cli.config()?;
    let planner = cfg.planner()?;
    let session = sfco_net::open(&cli.net).await.map_err(|e| anyhow!(e))?;
    let rec = recording(&cli)?;
    let stats = service::serve_recorded(
        session.clone(),
        cfg.service.clone(),
        planner,
        rec.clone(),
        sfco_net::shutdown_signal(),
    )
    .await?;
    if let Some(rec) = rec {
        if let Err(e) = rec.flush_blocking() {
            tracing::warn!(%e, "rerun flush failed");
        }
    }
    println!("{}", serde_json::to_string(&stats)?);
    session.close().await.map_err(|e| anyhow!(e))?;
    Ok(())
}
