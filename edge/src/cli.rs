//! Command line of `sfco-edge`.

use crate::app;
use crate::client::PlanClient;
use crate::config::EdgeConfig;
use crate::core::PendingPolicy;
use anyhow::{anyhow, Context};
use clap::{Parser, Subcommand};
use sfco_shared::align::BoundKind;
use sfco_shared::net::NetArgs;
use std::path::PathBuf;
use std::sync::Arc;

/// The robot side of SFCo-Nav: ingests detections and navigable candidates, runs the
/// confidence bridge and the fast navigator, asks the cloud planner for a plan only when
/// confidence drops, and publishes actions.
#[derive(Debug, Parser)]
#[command(name = "sfco-edge", version)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub run: RunArgs,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print the bridge's confidence for a history of perceived and imagined labels.
    Confidence {
        /// JSON file: {"perceived": [[label, ...], ...], "imagined": [[label, ...], ...]}.
        #[arg(long, value_name = "FILE")]
        input: PathBuf,
        /// Error bound: paper (2 n p11 term) or psi (n psi_u term).
        #[arg(long, default_value = "paper", value_parser = parse_bound)]
        bound: BoundKind,
    },
}

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// TOML config file (see config/edge.toml).
    #[arg(long, value_name = "FILE", env = "SFCO_EDGE_CONFIG")]
    pub config: Option<PathBuf>,
    /// Robot id.
    #[arg(long, env = "SFCO_ROBOT")]
    pub robot: Option<String>,
    /// Confidence threshold tau: plan when C_t <= tau (1.0 plans every step).
    #[arg(long, env = "SFCO_TAU")]
    pub tau: Option<f64>,
    /// Error bound: paper or psi.
    #[arg(long, value_parser = parse_bound)]
    pub bound: Option<BoundKind>,
    /// While a plan request is pending: wait (Algorithm 2) or continue the current plan.
    #[arg(long, value_parser = parse_pending)]
    pub pending: Option<PendingPolicy>,
    /// Data folder for the fallback planner (default: $SFCO_DATA, else ../shared/data).
    #[arg(long, value_name = "DIR")]
    pub data: Option<PathBuf>,
    /// Plan request timeout per attempt, milliseconds.
    #[arg(long)]
    pub plan_timeout_ms: Option<u64>,
    /// No local fallback planner: an episode ends when the cloud cannot answer.
    #[arg(long)]
    pub no_fallback: bool,
    /// Publish actions, telemetry and reports as JSON (application/json).
    #[arg(long)]
    pub json_outputs: bool,
    /// Rerun recording: --rrd FILE, --rerun ADDR, --recording-id ID (off by default).
    #[command(flatten)]
    pub record: crate::recorder::RecordArgs,
    #[command(flatten)]
    pub net: NetArgs,
}

pub fn parse_bound(s: &str) -> Result<BoundKind, String> {
    match s {
        "paper" => Ok(BoundKind::Paper),
        "psi" => Ok(BoundKind::Psi),
        _ => Err(format!("unknown bound {s:?}: expected paper or psi")),
    }
}

fn parse_pending(s: &str) -> Result<PendingPolicy, String> {
    match s {
        "wait" => Ok(PendingPolicy::Wait),
        "continue" => Ok(PendingPolicy::Continue),
        _ => Err(format!(
            "unknown pending policy {s:?}: expected wait or continue"
        )),
    }
}

impl RunArgs {
    /// The effective config: defaults < file < env < flags.
    pub fn config(&self) -> anyhow::Result<EdgeConfig> {
        let mut cfg = match &self.config {
            Some(path) => EdgeConfig::load(path).map_err(|e| anyhow!(e))?,
            None => EdgeConfig::default(),
        };
        if let Some(r) = &self.robot {
            cfg.robot = r.clone();
        }
        if let Some(t) = self.tau {
            cfg.core.tau = t;
        }
        if let Some(b) = self.bound {
            cfg.core.bound = b;
        }
        if let Some(p) = self.pending {
            cfg.core.pending = p;
        }
        if let Some(d) = &self.data {
            cfg.data = Some(d.clone());
        }
        if let Some(t) = self.plan_timeout_ms {
            cfg.client.timeout_ms = t;
        }
        if self.json_outputs {
            cfg.json_outputs = true;
        }
        if self.no_fallback {
            cfg.client.fallback = false;
        }
        cfg.validate().map_err(|e| anyhow!(e))?;
        Ok(cfg)
    }
}

/// Runs the edge until SIGINT/SIGTERM; prints one JSON line of totals.
pub async fn run(args: RunArgs) -> anyhow::Result<()> {
    let cfg = args.config()?;
    let session = sfco_shared::net::open(&args.net)
        .await
        .map_err(|e| anyhow!(e))?;
    let fallback = if cfg.client.fallback {
        Some(crate::fallback_planner(cfg.data.as_deref()).context("fallback planner")?)
    } else {
        None
    };
    let client = Arc::new(PlanClient::new(session.clone(), cfg.client.clone(), fallback).await?);
    let recorder = crate::recorder::Recorder::open(&args.record, &cfg.recorder)?;
    let stats = app::run_recorded(
        cfg.robot.clone(),
        cfg.core.clone(),
        cfg.json_outputs,
        session.clone(),
        client,
        recorder.clone(),
        sfco_shared::net::shutdown_signal(),
    )
    .await?;
    if let Some(r) = recorder {
        r.finish_run();
    }
    println!("{}", serde_json::to_string(&stats)?);
    session.close().await.map_err(|e| anyhow!(e))?;
    Ok(())
}
