//! Baseline agents and the runner that plays them over a split.
//!
//! Running is separate from scoring: a runner returns [`EpisodeRecord`]s, which
//! [`crate::eval::score`] scores, whichever agent (sync or async) produced them.

use crate::config::{DetectorConfig, EvalConfig};
use crate::env::{episode_seed, EpisodeSim};
use crate::episodes::Episode;
use crate::error::SimError;
use crate::eval::EpisodeRecord;
use crate::geom::wrap_rad;
use crate::world::World;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use sfco_shared::msg::ActionKind;

/// The agents `sfco-sim eval` can run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum AgentKind {
    /// Follows the reference path, then stops (an upper bound: SR = SPL = 100).
    Shortest,
    /// Stops at the start.
    Stop,
    /// The R2R paper's random agent: a random heading, then up to 5 steps forward.
    Random,
}

impl AgentKind {
    pub fn name(self) -> &'static str {
        match self {
            AgentKind::Shortest => "shortest",
            AgentKind::Stop => "stop",
            AgentKind::Random => "random",
        }
    }
}

/// Half the horizontal field of view within which the simulator lists navigable
/// locations: MatterSim takes `cos(vfov * width / height / 2)`, i.e. 40 degrees for a
/// 60-degree vertical field of view at 640x480.
pub fn half_hfov_rad() -> f64 {
    use crate::scan::{IMAGE_H, IMAGE_W, VFOV_DEG};
    VFOV_DEG.to_radians() * IMAGE_W / IMAGE_H / 2.0
}

/// Plays one baseline episode.
pub fn run_episode(
    world: &World,
    episode: &Episode,
    kind: AgentKind,
    detector: &DetectorConfig,
    cfg: &EvalConfig,
) -> Result<EpisodeRecord, SimError> {
    let seed = episode_seed(cfg.seed, &episode.instr_id);
    let mut sim = EpisodeSim::from_world(world, episode, detector, seed)?;
    let mut note = None;
    match kind {
        AgentKind::Stop => {}
        AgentKind::Shortest => {
            for vp in episode.reference_path.iter().skip(1) {
                if sim.steps() >= cfg.max_steps {
                    note = Some("step cap".to_owned());
                    break;
                }
                let to = sim.scan().require(vp)?;
                sim.move_to(to)?;
            }
        }
        AgentKind::Random => note = random_walk(&mut sim, seed, cfg.max_steps)?,
    }
    sim.apply(&ActionKind::Stop)?;
    Ok(EpisodeRecord {
        instr_id: episode.instr_id.clone(),
        trajectory: sim.trajectory().to_vec(),
        v_time_s: sim.v_time_s(),
        steps: sim.steps(),
        note,
        ..EpisodeRecord::default()
    })
}

/// The R2R random agent (Anderson et al. 2018, `RandomAgent` of `tasks/R2R/agent.py`):
/// turn right a random 0..11 times by 30 degrees, then step "forward" 5 times, forward
/// being the navigable location in view (within [`half_hfov_rad`] of the heading) nearest
/// the centre of the view (angular distance from heading and level elevation); with none
/// in view, turn right 30 degrees. Every turn and every step is one of at most 30 time
/// steps (and moves stop at `max_steps`). The agent keeps its heading while it moves, as
/// in the simulator; the trajectory records the direction of each move.
fn random_walk(
    sim: &mut EpisodeSim,
    seed: u64,
    max_steps: u32,
) -> Result<Option<String>, SimError> {
    const TIME_STEPS: u32 = 30;
    const FORWARD_STEPS: u32 = 5;
    let turn = 30f64.to_radians();
    let half_fov = half_hfov_rad();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut heading = sim.heading_rad();
    let mut turns_left = rng.gen_range(0u32..12);
    let mut forward = 0;
    for _ in 0..TIME_STEPS {
        if forward >= FORWARD_STEPS {
            return Ok(None);
        }
        if turns_left > 0 {
            heading += turn;
            turns_left -= 1;
            continue;
        }
        if sim.steps() >= max_steps {
            return Ok(Some("step cap".to_owned()));
        }
        let best = sim
            .nav_candidates()
            .into_iter()
            .filter_map(|c| {
                let rel = wrap_rad(c.heading_rad - heading);
                (rel.abs() <= half_fov).then(|| (rel.hypot(c.elevation_rad), c.vp))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        match best {
            Some((_, vp)) => {
                sim.move_to(vp)?;
                forward += 1;
            }
            None => heading += turn,
        }
    }
    Ok(None)
}

/// Plays `kind` on every episode, on all cores, and returns the records in episode order.
/// `on_done` is called once per finished episode (progress bars).
pub fn run_baseline(
    world: &World,
    episodes: &[Episode],
    kind: AgentKind,
    detector: &DetectorConfig,
    cfg: &EvalConfig,
    on_done: &(dyn Fn(&EpisodeRecord) + Sync),
) -> Result<Vec<EpisodeRecord>, SimError> {
    let scans = crate::episodes::scans_of(episodes);
    world.preload(&scans)?;
    let results = crate::par::map_ordered(episodes, |e| {
        let r = run_episode(world, e, kind, detector, cfg);
        if let Ok(rec) = &r {
            on_done(rec);
        }
        r
    })
    .ok_or(SimError::WorkerPanicked)?;
    results.into_iter().collect()
}
