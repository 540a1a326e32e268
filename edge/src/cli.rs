//! Command line of `sfco-edge`.

pub mod confidence;

use crate::app;
use crate::client::PlanClient;
use crate::config::EdgeConfig;
use crate::episode::PendingPolicy;
use anyhow::{anyhow, Context};
use clap::{Parser, Subcommand};
use sfco_net::NetArgs;
use sfco_shared::bridge::BoundKind;
use std::path::PathBuf;
use std::sync::Arc;
use thiserror::Error;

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
    /// A statistics file for the fallback planner instead of the embedded one (make it
    /// with `sfco-sim stats --out FILE`; the robot needs no benchmark data).
    #[arg(long, value_name = "FILE", env = "SFCO_STATS")]
    pub stats: Option<PathBuf>,
    /// A first-move model file instead of the embedded one (make it with `sfco-sim
    /// fit-first-move --out FILE`)
    #[arg(long, value_name = "FILE")]
    pub first_move: Option<PathBuf>,
    /// A pacing prior file instead of the embedded one (make it with `sfco-sim fit-pacing
    /// --out FILE`)
    #[arg(long, value_name = "FILE")]
    pub pacing: Option<PathBuf>,
    /// A trigger model file instead of the embedded one (make it with `sfco-sim
    /// fit-trigger --out FILE`)
    #[arg(long, value_name = "FILE")]
    pub trigger: Option<PathBuf>,
    /// Plan request timeout per attempt, milliseconds.
    #[arg(long)]
    pub plan_timeout_ms: Option<u64>,
    /// No local fallback planner: an episode ends when the cloud cannot answer.
    #[arg(long)]
    pub no_fallback: bool,
    /// Publish actions, telemetry and reports as JSON (application/json).
    #[arg(long)]
    pub json_outputs: bool,
    /// Also speak ROS 2 over rmw_zenoh: Detection3DArray, PoseArray and String in,
    /// PoseStamped goals and String status out (config [ros2]).
    #[arg(long)]
    pub ros2: bool,
    /// ROS 2 distro of the robot, for the keys' type hashes: jazzy or humble.
    #[arg(long, value_name = "DISTRO", value_parser = parse_distro)]
    pub ros2_distro: Option<sfco_ros2::Distro>,
    /// ROS 2 domain id (ROS_DOMAIN_ID).
    #[arg(long, value_name = "ID", env = "ROS_DOMAIN_ID")]
    pub ros2_domain_id: Option<u32>,
    /// ROS 2 namespace of the node and its relative topics, e.g. /robot1.
    #[arg(long, value_name = "NS")]
    pub ros2_namespace: Option<String>,
    /// Rerun recording: --rrd FILE, --rerun ADDR, --recording-id ID (off by default).
    #[command(flatten)]
    pub record: sfco_record::RecordArgs,
    #[command(flatten)]
    pub net: NetArgs,
}

/// A command-line value that is not one of the choices.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum FlagError {
    #[error("unknown bound {0:?}: expected paper or psi")]
    UnknownBound(String),
    #[error("unknown pending policy {0:?}: expected wait or continue")]
    UnknownPending(String),
}

/// `--bound paper|psi`.
pub fn parse_bound(s: &str) -> Result<BoundKind, FlagError> {
    match s {
        "paper" => Ok(BoundKind::Paper),
        "psi" => Ok(BoundKind::Psi),
        _ => Err(FlagError::UnknownBound(s.to_owned())),
    }
}

/// `--ros2-distro jazzy|humble`.
fn parse_distro(s: &str) -> Result<sfco_ros2::Distro, sfco_ros2::Ros2Error> {
    s.parse()
}

/// `--pending wait|continue`.
fn parse_pending(s: &str) -> Result<PendingPolicy, FlagError> {
    match s {
        "wait" => Ok(PendingPolicy::Wait),
        "continue" => Ok(PendingPolicy::Continue),
        _ => Err(FlagError::UnknownPending(s.to_owned())),
    }
}

impl RunArgs {
    /// The effective config: defaults < file < env < flags.
    pub fn config(&self) -> anyhow::Result<EdgeConfig> {
        let mut cfg = match &self.config {
            Some(path) => EdgeConfig::load(path)?,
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
        if let Some(s) = &self.stats {
            cfg.stats = Some(s.clone());
        }
        if let Some(p) = &self.first_move {
            cfg.first_move = Some(p.clone());
        }
        if let Some(p) = &self.pacing {
            cfg.pacing = Some(p.clone());
        }
        if let Some(p) = &self.trigger {
            cfg.trigger = Some(p.clone());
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
        if self.ros2 {
            cfg.ros2.enabled = true;
        }
        if let Some(d) = self.ros2_distro {
            cfg.ros2.distro = d;
        }
        if let Some(d) = self.ros2_domain_id {
            cfg.ros2.domain_id = d;
        }
        if let Some(ns) = &self.ros2_namespace {
            cfg.ros2.namespace = ns.clone();
        }
        cfg.validate()?;
        Ok(cfg)
    }
}

/// Runs the edge until SIGINT/SIGTERM; prints one JSON line of totals.
pub async fn run(args: RunArgs) -> anyhow::Result<()> {
    let mut cfg = args.config()?;
    cfg.load_learned()?;
    let session = sfco_net::open(&args.net).await.map_err(|e| anyhow!(e))?;
    let fallback = if cfg.client.fallback {
        let planner = crate::fallback_planner(cfg.stats.as_deref(), &cfg.fallback_rules);
        Some(planner.context("fallback planner")?)
    } else {
        None
    };
    let client = Arc::new(PlanClient::new(session.clone(), cfg.client.clone(), fallback).await?);
    let recorder = sfco_record::Recorder::open(&args.record, &cfg.recorder)?;
    let ros2 = if cfg.ros2.enabled {
        Some(
            crate::ros2::EdgeNode::declare(&session, &cfg.robot, &cfg.ros2)
                .await
                .context("ros2 node")?,
        )
    } else {
        None
    };
    let parts = app::RunParts {
        robot: cfg.robot.clone(),
        cfg: cfg.core.clone(),
        json_outputs: cfg.json_outputs,
        session: session.clone(),
        client,
        recorder: recorder.clone(),
        ros2,
    };
    let stats = app::run_with(parts, sfco_net::shutdown_signal()).await?;
    if let Some(r) = recorder {
        r.finish_run();
    }
    println!("{}", serde_json::to_string(&stats)?);
    session.close().await.map_err(|e| anyhow!(e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flag_values_parse_or_name_the_choices() {
        assert_eq!(parse_bound("psi"), Ok(BoundKind::Psi));
        assert_eq!(parse_pending("continue"), Ok(PendingPolicy::Continue));
        let e = parse_bound("tight").unwrap_err();
        assert_eq!(e, FlagError::UnknownBound("tight".into()));
        assert_eq!(
            e.to_string(),
            "unknown bound \"tight\": expected paper or psi"
        );
        let e = parse_pending("stall").unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown pending policy \"stall\": expected wait or continue"
        );
        let cli = Cli::try_parse_from(["sfco-edge", "--bound", "tight"]).unwrap_err();
        assert!(cli.to_string().contains("expected paper or psi"), "{cli}");
    }
}
