//! What the fit commands (`fit-first-move`, `fit-pacing`) share: the r2r_train episodes
//! they fit on and hold out, the edge and cloud settings of `sfco-sim eval`, an episode's
//! start as the edge plans it, and whole-stack runs scored by success.

use crate::config::SimConfig;
use crate::env::EpisodeSim;
use crate::episodes::{self, Episode, SplitSpec};
use crate::sfco::{RunConfig, SfcoArgs};
use crate::world::World;
use anyhow::{anyhow, Context, Result};
use clap::Args;
use sfco_cloud::backend::Backend;
use sfco_edge::episode::{CoreConfig, EpisodeCore, PlanSource};
use sfco_shared::msg::{Action, Candidates, Detections, Plan, Task};
use std::collections::HashMap;
use std::ops::Range;
use std::sync::Arc;

/// The r2r_train episodes a fit uses.
#[derive(Debug, Clone, Args)]
pub struct TrainEpisodes {
    /// Episodes of r2r_train (in file order) left out of the fit, as START..END ranges
    #[arg(
        long,
        value_name = "RANGE",
        value_delimiter = ',',
        default_value = "0..3000,5000..9000"
    )]
    pub hold_out: Vec<String>,
    /// Only the first N episodes of r2r_train (held-out ranges count among them)
    #[arg(long, value_name = "N")]
    pub limit: Option<usize>,
}

/// The data a fit works on: the world, r2r_train (cut to `--limit`) with each episode's
/// place in the file, the held-out ranges, and the run settings of `sfco-sim eval`.
pub struct FitData {
    pub world: Arc<World>,
    /// `(index in r2r_train, episode)`, in file order.
    pub episodes: Vec<(usize, Episode)>,
    pub hold_out: Vec<Range<usize>>,
    /// The edge and cloud settings of `sfco-sim eval` (config/*.toml when present), with
    /// the embedded cloud's planner.
    pub run_cfg: RunConfig,
}

impl FitData {
    /// Parses the ranges (before any work), opens the world and loads the episodes.
    pub fn open(cfg: &SimConfig, args: &TrainEpisodes) -> Result<FitData> {
        let hold_out: Vec<Range<usize>> = (args.hold_out.iter())
            .filter(|s| !s.trim().is_empty())
            .map(|s| parse_range(s))
            .collect::<Result<_>>()?;
        let world = Arc::new(World::open(cfg.data.as_deref(), cfg.world.clone())?);
        let data = world.data_dir().to_path_buf();
        let mut all = episodes::load_split(&data, &SplitSpec::Named("r2r_train".into()))?;
        if let Some(n) = args.limit {
            all.truncate(n);
        }
        let run_cfg = SfcoArgs {
            robots: 4,
            ..SfcoArgs::default()
        }
        .run_config(cfg, &data)?;
        Ok(FitData {
            world,
            episodes: all.into_iter().enumerate().collect(),
            hold_out,
            run_cfg,
        })
    }

    /// Whether the episode at `index` of r2r_train is held out.
    pub fn is_held_out(&self, index: usize) -> bool {
        self.hold_out.iter().any(|r| r.contains(&index))
    }

    /// The held-out ranges as `START..END`.
    pub fn ranges(&self) -> Vec<String> {
        (self.hold_out.iter())
            .map(|r| format!("{}..{}", r.start, r.end))
            .collect()
    }

    /// The embedded cloud's planner, which answers the initial plans.
    pub fn planner(&self, command: &str) -> Result<Arc<dyn Backend>> {
        (self.run_cfg.planner.clone())
            .ok_or_else(|| anyhow!("{command} needs the embedded cloud's planner"))
    }
}

pub fn parse_range(s: &str) -> Result<Range<usize>> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| anyhow!("--hold-out {s:?}: give START..END, e.g. 0..3000"))?;
    let (a, b): (usize, usize) = (
        a.trim()
            .parse()
            .with_context(|| format!("--hold-out {s:?}: start"))?,
        b.trim()
            .parse()
            .with_context(|| format!("--hold-out {s:?}: end"))?,
    );
    anyhow::ensure!(a <= b, "--hold-out {s:?}: the start is after the end");
    Ok(a..b)
}

/// An episode's start as `sfco-sim eval` sees it, and the edge's answer to it.
pub struct FirstPlan {
    pub det: Detections,
    pub cands: Candidates,
    /// The plan the initial plan request got.
    pub plan: Plan,
    /// The core's first action on that plan.
    pub action: Option<Action>,
}

/// Observes and plans the start of `ep`: the edge's own episode core makes the initial
/// plan request from the first observation, `planner` answers it, and the core acts on
/// the plan.
pub fn first_plan(
    world: &World,
    cfg: &SimConfig,
    core_cfg: &CoreConfig,
    planner: &dyn Backend,
    ep: &Episode,
) -> Result<FirstPlan> {
    let mut sim = EpisodeSim::from_world(world, ep, &cfg.detector, cfg.eval.seed)?;
    let (det, cands) = sim.observe("fit", 0);
    let mut core = start_core(core_cfg, ep);
    let req = (core.on_observation(&det, cands.clone()).request)
        .ok_or_else(|| anyhow!("{}: the edge sent no initial plan request", ep.instr_id))?;
    let plan = tokio::runtime::Handle::current()
        .block_on(planner.plan(&req))
        .map_err(|e| anyhow!("{}: {e}", ep.instr_id))?;
    let action = core
        .on_plan(req.request_id, &plan, PlanSource::Cloud, 0.0)
        .action;
    Ok(FirstPlan {
        det,
        cands,
        plan,
        action,
    })
}

/// The edge's episode core for `ep`, as a fit plays it in process (robot `fit`).
pub fn start_core(core_cfg: &CoreConfig, ep: &Episode) -> EpisodeCore {
    let task = Task {
        robot: "fit".into(),
        episode: ep.instr_id.clone(),
        instruction: ep.instruction.clone(),
        kind: ep.kind,
    };
    EpisodeCore::start(core_cfg.clone(), task, 0)
}

/// Runs `episodes` through the whole stack with `run_cfg` (a progress bar showing
/// `message`) and scores them: whether each succeeded, by instruction id.
pub fn successes(
    cfg: &SimConfig,
    run_cfg: RunConfig,
    world: &Arc<World>,
    episodes: &[Episode],
    message: String,
) -> Result<HashMap<String, bool>> {
    let bar = crate::progress::episode_bar(episodes.len(), cfg.eval.progress);
    bar.set_message(message);
    let tick = bar.clone();
    let out = tokio::runtime::Handle::current().block_on(crate::sfco::run(
        world.clone(),
        episodes.to_vec(),
        run_cfg,
        move |_, _| tick.inc(1),
    ))?;
    bar.finish_and_clear();
    let records: Vec<_> = out.driven.iter().map(|(e, d)| d.record(e)).collect();
    let (scores, _) = crate::eval::score(world, episodes, &records)?;
    Ok(scores
        .into_iter()
        .map(|s| (s.instr_id, s.success))
        .collect())
}

/// Writes `value` as pretty JSON to `path`, creating its folder.
pub fn write_json(path: &std::path::Path, value: &impl serde::Serialize) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(value)? + "\n";
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hold_out_ranges_parse_or_say_why_not() {
        assert_eq!(parse_range("0..3000").unwrap(), 0..3000);
        assert_eq!(parse_range(" 6000 .. 9000").unwrap(), 6000..9000);
        assert!(parse_range("3000")
            .unwrap_err()
            .to_string()
            .contains("START..END"));
        assert!(parse_range("9..3")
            .unwrap_err()
            .to_string()
            .contains("after"));
        assert!(parse_range("a..3").is_err());
    }
}
