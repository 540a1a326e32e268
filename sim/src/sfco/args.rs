//! `sfco-sim eval --agent sfco`'s flags and the run settings they make.

use super::RunConfig;
use crate::drive::DriveConfig;
use crate::provenance::ConfigFile;
use crate::stats::train_stats;
use anyhow::anyhow;
use sfco_record::Recorder;
use std::sync::Arc;

/// The `--agent sfco` flags of `sfco-sim eval`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SfcoArgs {
    /// [sfco] Simulated robots driven in parallel
    #[arg(long, default_value_t = 4)]
    pub robots: usize,
    /// [sfco] Edge config file (default: config/edge.toml when present)
    #[arg(long, value_name = "FILE")]
    pub edge_config: Option<std::path::PathBuf>,
    /// [sfco] Cloud config file for the embedded cloud (default: config/cloud.toml when present)
    #[arg(long, value_name = "FILE")]
    pub cloud_config: Option<std::path::PathBuf>,
    /// [sfco] Confidence threshold tau (1.0: plan every step)
    #[arg(long)]
    pub tau: Option<f64>,
    /// [sfco] Error bound: paper or psi
    #[arg(long, value_parser = sfco_edge::cli::parse_bound)]
    pub bound: Option<sfco_shared::bridge::BoundKind>,
    /// [sfco] Embedded cloud's planner: rules or openai
    #[arg(long)]
    pub planner: Option<sfco_cloud::config::PlannerKind>,
    /// [sfco] Record the embedded planner's exchanges to this JSON-lines file
    #[arg(long, value_name = "FILE")]
    pub record: Option<std::path::PathBuf>,
    /// [sfco] Answer plan requests from a recorded JSON-lines file
    #[arg(long, value_name = "FILE")]
    pub replay: Option<std::path::PathBuf>,
    /// [sfco] Use an external sfco-cloud (or router) at this endpoint instead of the
    /// embedded one (repeatable)
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// [sfco] No local fallback planner on the edge
    #[arg(long)]
    pub no_fallback: bool,
    /// [sfco] A first-move model file instead of the one the build embeds (from
    /// `sfco-sim fit-first-move --out FILE`)
    #[arg(long, value_name = "FILE")]
    pub first_move: Option<std::path::PathBuf>,
    /// [sfco] A pacing prior file instead of the one the build embeds (from `sfco-sim
    /// fit-pacing --out FILE`)
    #[arg(long, value_name = "FILE")]
    pub pacing: Option<std::path::PathBuf>,
    /// [sfco] A trigger model file instead of the one the build embeds (from `sfco-sim
    /// fit-trigger --out FILE`)
    #[arg(long, value_name = "FILE")]
    pub trigger: Option<std::path::PathBuf>,
    /// [sfco] Analysis: lead the robot along the first N moves of the reference path
    /// (its only candidate is the path's next viewpoint); it still decides when to stop
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub oracle_moves: usize,
    /// [sfco] Rerun recording of the run: --rrd FILE, --rrd-dir DIR, --rrd-episodes ID,..,
    /// --rerun ADDR, --recording-id ID
    #[command(flatten)]
    pub rerun_rec: sfco_record::RecordArgs,
}

fn default_file(name: &str) -> Option<std::path::PathBuf> {
    let p = std::path::Path::new("config").join(name);
    p.exists().then_some(p)
}

impl SfcoArgs {
    /// The run settings: config files, then these flags on top.
    pub fn run_config(
        &self,
        sim: &crate::config::SimConfig,
        data: &std::path::Path,
    ) -> anyhow::Result<RunConfig> {
        let edge_file = self
            .edge_config
            .clone()
            .or_else(|| default_file("edge.toml"));
        let mut edge = match &edge_file {
            Some(p) => sfco_edge::config::EdgeConfig::load(p)?,
            None => sfco_edge::config::EdgeConfig::default(),
        };
        if let Some(t) = self.tau {
            edge.core.tau = t;
        }
        if let Some(b) = self.bound {
            edge.core.bound = b;
        }
        edge.core.navigator.max_steps = edge.core.navigator.max_steps.min(sim.eval.max_steps);
        edge.core.navigator.reach_m = sim.eval.reach_m;
        edge.core.object_goal.reach_m = sim.eval.reach_m;
        if self.no_fallback {
            edge.client.fallback = false;
        }
        if let Some(p) = &self.first_move {
            edge.first_move = Some(p.clone());
        }
        if let Some(p) = &self.pacing {
            edge.pacing = Some(p.clone());
        }
        if let Some(p) = &self.trigger {
            edge.trigger = Some(p.clone());
        }
        edge.load_learned().map_err(|e| anyhow!(e))?;
        for (what, file) in [
            ("first-move model", &edge.first_move),
            ("pacing prior", &edge.pacing),
            ("trigger model", &edge.trigger),
        ] {
            if let Some(f) = file {
                eprintln!("{what} from {} instead of the embedded one", f.display());
            }
        }
        if self.oracle_moves > 0 {
            eprintln!(
                "analysis run: the robot is led along the first {} moves of the reference \
                 path (--oracle-moves); these are not the agent's scores",
                self.oracle_moves
            );
        }
        edge.validate().map_err(|e| anyhow!(e))?;

        let mut config_files: Vec<ConfigFile> = (edge_file.iter())
            .map(|p| ConfigFile::read("edge", p))
            .collect();
        let mut planner = None;
        if self.connect.is_empty() {
            let cloud_file = self
                .cloud_config
                .clone()
                .or_else(|| default_file("cloud.toml"));
            config_files.extend(cloud_file.iter().map(|p| ConfigFile::read("cloud", p)));
            let mut cloud = match &cloud_file {
                Some(p) => sfco_cloud::config::CloudConfig::load(p)?,
                None => sfco_cloud::config::CloudConfig::default(),
            };
            if let Some(p) = self.planner {
                cloud.planner = p;
            }
            cloud.record = self.record.clone().or(cloud.record);
            cloud.replay = self.replay.clone().or(cloud.replay);
            cloud.validate().map_err(|e| anyhow!(e))?;
            let stats = match (cloud.planner, &cloud.stats) {
                // A statistics file named in the cloud config wins; else the training scans.
                (sfco_cloud::config::PlannerKind::Rules, None) => Some(train_stats(data)?),
                _ => None,
            };
            planner = Some(cloud.planner_with(stats)?);
        }
        let fallback: Option<Arc<dyn sfco_planner::Planner>> = if edge.client.fallback {
            Some(Arc::new(sfco_planner::RulesPlanner::new(
                train_stats(data)?,
                edge.fallback_rules.clone(),
            )?))
        } else {
            None
        };
        Ok(RunConfig {
            robots: self.robots,
            core: edge.core,
            client: edge.client,
            drive: DriveConfig {
                max_steps: sim.eval.max_steps + 1,
                ..DriveConfig::default()
            },
            detector: sim.detector.clone(),
            robot: sim.robot.model(),
            seed: sim.eval.seed,
            oracle_moves: self.oracle_moves,
            first_moves: None,
            connect: self.connect.clone(),
            planner,
            fallback,
            recorder: Recorder::open(&self.rerun_rec, &edge.recorder)?,
            config_files,
        })
    }
}
