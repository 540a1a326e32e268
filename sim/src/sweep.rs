//! Several SFCo-Nav settings in one `sfco-sim eval`: the paper's threshold sweep
//! (Table III) and ablations (Table IV), plus our `bound-psi` candidate.
//!
//! `--sweep 1.0,0.95,0.85,0.6,0.4` makes one setting per threshold (`tau-1.0` is the
//! paper's SF-Nav: the planner is called every step). `--ablate` takes a list of
//! `chain` (setting `no-chain`: the planner returns only the immediate subgoal),
//! `object-skill` (`no-object-skill`: every subgoal's skill is `approach`),
//! `chain+object-skill` (`no-chain-no-object-skill`: both) and `bound-psi` (`bound-psi`:
//! the bridge's bound `exp(2 ln n - 2 m psi_a - n psi_u)` instead of the paper's
//! `2 n p11` term), and two of the navigator: `memory` (`no-memory`: no topological
//! memory, local exploration only), `object-goal` (`no-object-goal`: REVERIE tasks run
//! the route navigator, without the object-goal preset), `pacing`
//! (`no-pacing`: neither `pace_moves`, `pace_prior` nor `pace_from_plan`, each subgoal keeps its
//! `max_moves_per_subgoal`), `pacing-prior` (`fixed-pacing`: every route gets the
//! learned prior's pooled budget instead of its plan's, `pace_moves = pooled_moves`) and
//! `clutter` (`no-clutter`: the first exploring move ignores clutter,
//! `first_move_clutter = 0`), `free` (`no-free`: the first exploring move ignores free
//! space, `free_weight = 0`), `first-move` (`no-first-move`: the first move is the
//! first subgoal's policy's, without the learned model, `first_move_model = false`),
//! and `world` (`no-world`: plan requests carry no map of the
//! robot's episode, the planner's input before issue 18), and one of the trigger:
//! `learned-trigger` (`no-learned-trigger`: the bridge's confidence capped by the
//! progress term, `[core.bridge] trigger = "progress"`, the trigger before the learned
//! one) and `progress` (`no-progress`: the bridge's confidence alone, `trigger =
//! "progress"` with `progress_scale = 0`). Ablations keep the base threshold (`--tau`, else the edge config's),
//! and their reference, the full system at that threshold (`tau-<base>`), is added when
//! the sweep does not hold it already.
//!
//! Every setting is derived from the same base [`RunConfig`] and runs over the same
//! episodes, one after the other; each writes `DIR/<setting>/{summary.json,
//! results.json, episodes.jsonl}` and is returned as a typed [`SettingResult`]; the
//! caller (`sfco-sim eval`) hands the results to the report module, which writes
//! `DIR/report.md` and `DIR/tradeoff.svg`.

use crate::config::LineOfSight;
use crate::episodes::Episode;
use crate::eval::{self, RunContext, Summary};
use crate::progress::episode_bar;
use crate::provenance::Provenance;
use crate::sfco::{self, Driven, RunConfig, RunFigures};
use crate::world::World;
use anyhow::{anyhow, bail, Context, Result};
use serde::Serialize;
use sfco_edge::episode::{CoreConfig, TriggerKind};
use sfco_shared::bridge::BoundKind;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// One run of the sweep.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Setting {
    /// The full system at this threshold.
    Tau(f64),
    NoChain,
    NoObjectSkill,
    /// `no-chain` and `no-object-skill` together.
    NoChainNoObjectSkill,
    BoundPsi,
    /// The navigator without its topological memory (local exploration only).
    NoMemory,
    /// Object-goal tasks run the route navigator (no object-goal preset).
    NoObjectGoal,
    /// No pacing of the chain (`pace_moves = 0`, `pace_prior` and `pace_from_plan` off).
    NoPacing,
    /// One budget for every route instead of the learned prior's by plan: the prior's
    /// pooled budget (`pace_moves = pooled_moves`, `pace_prior = false`).
    FixedPacing,
    /// The first exploring move ignores clutter (`first_move_clutter = 0`).
    NoClutter,
    /// The first exploring move ignores free space (`free_weight = 0`).
    NoFree,
    /// The first move without the learned model (`first_move_model = false`).
    NoFirstMove,
    /// Plan requests carry no world (the robot's map and progress).
    NoWorld,
    /// The trigger's confidence is the bridge's capped by the progress term
    /// (`[core.bridge] trigger = "progress"`), not the learned model's.
    NoLearnedTrigger,
    /// The trigger's confidence is the bridge's alone (`trigger = "progress"`,
    /// `progress_scale = 0`).
    NoProgress,
    /// No scene text anywhere: the simulated robot runs no describer (`[detector]
    /// captions = false`), the behaviour before captions.
    NoCaptions,
    /// No DETR boxes: the simulated robot's detector is the REVERIE boxes alone
    /// (`[detector] source = "reverie"`), to weigh `both` against.
    NoDetr,
    /// The simulated robot's detector reports other viewpoints' objects as this says
    /// (`[detector] line_of_sight`): `no-line-of-sight` (its own viewpoint's boxes only),
    /// `line-of-sight-seen`, `line-of-sight-all`.
    LineOfSight(LineOfSight),
    /// The edge's closed loop off (`[core.motion] closed_loop = "off"`): steps pair by
    /// step number and the pose is dead reckoning, whatever the robot sends; with
    /// `--robot realistic`, what the loop buys.
    OpenLoop,
}

impl Setting {
    /// The setting's folder name: `tau-0.85`, `no-chain`, ...
    pub fn name(&self) -> String {
        match self {
            // `{:?}` is the shortest round-trip form and keeps `.0`: 1.0, 0.95, 0.6.
            Setting::Tau(t) => format!("tau-{t:?}"),
            Setting::NoChain => "no-chain".into(),
            Setting::NoObjectSkill => "no-object-skill".into(),
            Setting::NoChainNoObjectSkill => "no-chain-no-object-skill".into(),
            Setting::BoundPsi => "bound-psi".into(),
            Setting::NoMemory => "no-memory".into(),
            Setting::NoObjectGoal => "no-object-goal".into(),
            Setting::NoPacing => "no-pacing".into(),
            Setting::FixedPacing => "fixed-pacing".into(),
            Setting::NoClutter => "no-clutter".into(),
            Setting::NoFree => "no-free".into(),
            Setting::NoFirstMove => "no-first-move".into(),
            Setting::NoWorld => "no-world".into(),
            Setting::NoLearnedTrigger => "no-learned-trigger".into(),
            Setting::NoProgress => "no-progress".into(),
            Setting::NoCaptions => "no-captions".into(),
            Setting::NoDetr => "no-detr".into(),
            Setting::LineOfSight(LineOfSight::Off) => "no-line-of-sight".into(),
            Setting::LineOfSight(l) => format!("line-of-sight-{}", l.name()),
            Setting::OpenLoop => "open-loop".into(),
        }
    }

    pub fn is_sweep(&self) -> bool {
        matches!(self, Setting::Tau(_))
    }

    /// The run settings of this setting, from the base ones.
    pub fn apply(&self, base: &RunConfig) -> RunConfig {
        let mut cfg = base.clone();
        self.apply_core(&mut cfg.core);
        match self {
            Setting::NoCaptions => cfg.detector.captions = false,
            Setting::NoDetr => cfg.detector.source = crate::config::DetectorSource::Reverie,
            Setting::LineOfSight(l) => cfg.detector.line_of_sight = *l,
            _ => {}
        }
        cfg
    }

    /// Sets this setting's knob of the edge core (and nothing else; `no-captions` and
    /// `no-detr` are the simulated robot's, [`Self::apply`]).
    pub fn apply_core(&self, core: &mut CoreConfig) {
        match *self {
            Setting::Tau(t) => core.tau = t,
            Setting::NoChain => core.options.no_chain = true,
            Setting::NoObjectSkill => core.options.no_object_skill = true,
            Setting::NoChainNoObjectSkill => {
                core.options.no_chain = true;
                core.options.no_object_skill = true;
            }
            Setting::BoundPsi => core.bound = BoundKind::Psi,
            Setting::NoMemory => {
                core.navigator.memory = false;
                core.object_goal.memory = false;
            }
            Setting::NoObjectGoal => {
                core.object_goal = core.navigator.clone();
            }
            Setting::NoPacing => {
                core.navigator.pace_moves = 0;
                core.navigator.pace_prior = false;
                core.navigator.pace_from_plan = false;
                core.object_goal.pace_moves = 0;
                core.object_goal.pace_prior = false;
                core.object_goal.pace_from_plan = false;
            }
            Setting::FixedPacing => {
                let pooled = core.learned.pacing.pooled_moves;
                for (moves, prior) in [
                    (
                        &mut core.navigator.pace_moves,
                        &mut core.navigator.pace_prior,
                    ),
                    (
                        &mut core.object_goal.pace_moves,
                        &mut core.object_goal.pace_prior,
                    ),
                ] {
                    if *prior {
                        *moves = pooled;
                        *prior = false;
                    }
                }
            }
            Setting::NoClutter => {
                core.navigator.first_move_clutter = 0.0;
                core.object_goal.first_move_clutter = 0.0;
            }
            Setting::NoFree => {
                core.navigator.free_weight = 0.0;
                core.object_goal.free_weight = 0.0;
            }
            Setting::NoFirstMove => {
                core.navigator.first_move_model = false;
                core.object_goal.first_move_model = false;
            }
            Setting::NoWorld => core.options.no_world = true,
            Setting::NoLearnedTrigger => core.bridge.trigger = TriggerKind::Progress,
            Setting::NoProgress => {
                core.bridge.trigger = TriggerKind::Progress;
                core.bridge.progress_scale = 0.0;
            }
            Setting::OpenLoop => core.motion.closed_loop = sfco_edge::motion::ClosedLoop::Off,
            Setting::NoCaptions | Setting::NoDetr | Setting::LineOfSight(_) => {}
        }
    }
}

/// Parses `--sweep 1.0,0.95,...` (thresholds in `[0, 1]`, no duplicates).
pub fn parse_sweep(s: &str) -> Result<Vec<Setting>> {
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim) {
        if part.is_empty() {
            bail!("--sweep {s:?}: empty threshold in the list");
        }
        let t: f64 = part
            .parse()
            .map_err(|_| anyhow!("--sweep {s:?}: {part:?} is not a number"))?;
        if !(0.0..=1.0).contains(&t) {
            bail!("--sweep {s:?}: threshold {t} is outside [0, 1]");
        }
        if out.contains(&Setting::Tau(t)) {
            bail!("--sweep {s:?}: threshold {t} is given twice");
        }
        out.push(Setting::Tau(t));
    }
    Ok(out)
}

/// Parses `--ablate chain,object-skill,bound-psi` (the `no-` forms are accepted too).
pub fn parse_ablate(s: &str) -> Result<Vec<Setting>> {
    let mut out = Vec::new();
    for part in s.split(',').map(str::trim) {
        let setting = match part {
            "chain" | "no-chain" => Setting::NoChain,
            "object-skill" | "no-object-skill" => Setting::NoObjectSkill,
            "chain+object-skill" | "no-chain-no-object-skill" => Setting::NoChainNoObjectSkill,
            "bound-psi" | "psi" => Setting::BoundPsi,
            "memory" | "no-memory" => Setting::NoMemory,
            "object-goal" | "no-object-goal" => Setting::NoObjectGoal,
            "pacing" | "no-pacing" => Setting::NoPacing,
            "pacing-prior" | "no-pacing-prior" | "fixed-pacing" => Setting::FixedPacing,
            "clutter" | "no-clutter" => Setting::NoClutter,
            "free" | "no-free" => Setting::NoFree,
            "first-move" | "no-first-move" => Setting::NoFirstMove,
            "world" | "no-world" => Setting::NoWorld,
            "learned-trigger" | "no-learned-trigger" => Setting::NoLearnedTrigger,
            "progress" | "no-progress" => Setting::NoProgress,
            "captions" | "no-captions" => Setting::NoCaptions,
            "detr" | "no-detr" => Setting::NoDetr,
            "line-of-sight" | "no-line-of-sight" => Setting::LineOfSight(LineOfSight::Off),
            "line-of-sight-seen" => Setting::LineOfSight(LineOfSight::Seen),
            "line-of-sight-all" => Setting::LineOfSight(LineOfSight::All),
            "closed-loop" | "open-loop" => Setting::OpenLoop,
            _ => bail!(
                "--ablate {s:?}: unknown ablation {part:?}; expected chain, object-skill, \
                 chain+object-skill, bound-psi, memory, object-goal, pacing, pacing-prior, \
                 clutter, free, first-move, world, learned-trigger, progress, captions, detr, \
                 line-of-sight, line-of-sight-seen, line-of-sight-all or closed-loop"
            ),
        };
        if out.contains(&setting) {
            bail!("--ablate {s:?}: {part:?} is given twice");
        }
        out.push(setting);
    }
    Ok(out)
}

/// The settings of `--sweep` and `--ablate`, in run order (sweep first, then the
/// ablations' reference `tau-<base_tau>` when missing, then the ablations); empty when
/// neither flag is given.
pub fn settings(sweep: Option<&str>, ablate: Option<&str>, base_tau: f64) -> Result<Vec<Setting>> {
    let mut out = match sweep {
        Some(s) => parse_sweep(s)?,
        None => Vec::new(),
    };
    if let Some(a) = ablate {
        let ablations = parse_ablate(a)?;
        if !out.contains(&Setting::Tau(base_tau)) {
            out.push(Setting::Tau(base_tau));
        }
        out.extend(ablations);
    }
    Ok(out)
}

/// The knobs a setting ran with, as `summary.json` fields.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SettingFacts {
    pub tau: f64,
    pub bound: BoundKind,
    pub no_chain: bool,
    pub no_object_skill: bool,
    /// The navigator keeps its topological memory.
    pub memory: bool,
    /// Object-goal tasks run with their own navigator settings (`[core.object_goal]`).
    pub object_goal: bool,
    /// The chain is paced (`pace_moves > 0`, `pace_prior` or `pace_from_plan`).
    pub pacing: bool,
    /// By the learned prior's budget (`pace_prior` without `pace_moves`).
    pub pacing_prior: bool,
    /// The first exploring move weighs clutter (`first_move_clutter > 0`).
    pub clutter: bool,
    /// The first exploring move weighs free space (`free_weight > 0`).
    pub free: bool,
    /// The first move is the learned model's (`first_move_model`).
    pub first_move: bool,
    /// Plan requests carry the robot's world.
    pub world: bool,
    /// What the trigger's confidence is: `learned` (the learned model's), `progress` (the
    /// bridge's capped by the progress term) or `bridge` (the bridge's alone).
    pub trigger: String,
    /// The simulated robot describes what it sees (scene texts).
    pub captions: bool,
    /// The simulated robot's detector: reverie, detr or both.
    pub detector: String,
    /// Which other viewpoints' objects it reports: off, seen or all.
    pub line_of_sight: String,
    pub robots: usize,
    /// The planner by name (see [`planner_name`]).
    pub planner: String,
}

impl SettingFacts {
    /// The knobs of the run settings `cfg`.
    pub fn of(cfg: &RunConfig) -> SettingFacts {
        SettingFacts {
            captions: cfg.detector.captions,
            detector: cfg.detector.source.name().to_owned(),
            line_of_sight: cfg.detector.line_of_sight.name().to_owned(),
            ..SettingFacts::from_core(&cfg.core, cfg.robots, planner_name(cfg))
        }
    }

    /// The knobs of an edge core run by `robots` robots with the named planner, by the
    /// default detector without captions.
    pub fn from_core(core: &CoreConfig, robots: usize, planner: String) -> SettingFacts {
        let nav = &core.navigator;
        SettingFacts {
            tau: core.tau,
            bound: core.bound,
            no_chain: core.options.no_chain,
            no_object_skill: core.options.no_object_skill,
            memory: nav.memory,
            object_goal: core.object_goal != *nav,
            pacing: nav.pace_moves > 0 || nav.pace_prior || nav.pace_from_plan,
            pacing_prior: nav.pace_moves == 0 && nav.pace_prior,
            clutter: nav.first_move_clutter > 0.0,
            free: nav.free_weight > 0.0,
            first_move: nav.first_move_model,
            world: !core.options.no_world,
            trigger: trigger_name(core).into(),
            captions: false,
            detector: "reverie".into(),
            line_of_sight: LineOfSight::default().name().into(),
            robots,
            planner,
        }
    }
}

/// The trigger of an edge core by name ([`SettingFacts::trigger`]).
pub fn trigger_name(core: &CoreConfig) -> &'static str {
    match core.bridge.trigger {
        TriggerKind::Learned => "learned",
        TriggerKind::Progress if core.bridge.progress_scale > 0.0 => "progress",
        TriggerKind::Progress => "bridge",
    }
}

/// What a setting's run measured, as `summary.json` fields.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Performance {
    #[serde(flatten)]
    pub run: RunFigures,
    /// Steps with an edge step latency (steps that waited for a plan have none; at tau
    /// 1.0 under the `wait` policy: none).
    pub edge_step_samples: usize,
    /// Plan requests with a round trip.
    pub trigger_rtt_samples: usize,
    pub planner_calls_per_episode: f64,
    /// Wall time of the setting (run and scoring), seconds.
    pub wall_s: f64,
    /// `debug` or `release` (see [`build_profile`]).
    pub build: &'static str,
}

/// What one setting produced, for the report.
#[derive(Debug, Clone)]
pub struct SettingResult {
    pub setting: Setting,
    pub summary: Summary,
    pub facts: SettingFacts,
    pub perf: Performance,
    /// How the setting's run was made.
    pub provenance: Provenance,
}

/// The fields of a setting's `summary.json` besides its [`Summary`].
#[derive(Serialize)]
struct SettingFields<'a> {
    #[serde(serialize_with = "setting_name")]
    setting: Setting,
    #[serde(flatten)]
    context: &'a RunContext,
    #[serde(flatten)]
    facts: &'a SettingFacts,
    #[serde(flatten)]
    perf: &'a Performance,
    provenance: &'a Provenance,
}

fn setting_name<S: serde::Serializer>(setting: &Setting, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&setting.name())
}

/// What the whole sweep ran on, for the report's header.
#[derive(Debug, Clone, Default)]
pub struct SweepInfo {
    pub split: String,
    pub task: sfco_shared::msg::TaskKind,
    pub episodes: usize,
    pub planner: String,
    pub seed: u64,
    pub robots: usize,
    /// Base threshold (of the ablations).
    pub base_tau: f64,
    /// The command line that produced it.
    pub command: String,
    pub wall_s: f64,
    /// `debug` or `release`.
    pub build: &'static str,
}

/// `debug` or `release`: the profile this binary was built with.
pub fn build_profile() -> &'static str {
    if cfg!(debug_assertions) {
        "debug"
    } else {
        "release"
    }
}

/// The planner a run uses, by name.
pub fn planner_name(cfg: &RunConfig) -> String {
    match &cfg.planner {
        Some(p) if cfg.connect.is_empty() => p.name(),
        _ => format!("external ({})", cfg.connect.join(", ")),
    }
}

/// Runs every setting over `episodes` and writes each one's outputs into
/// `out/<setting>/`; the caller writes the report from the results. Call from a
/// blocking thread inside a tokio runtime.
pub fn run_settings(
    world: Arc<World>,
    episodes: &[Episode],
    base: &RunConfig,
    settings: &[Setting],
    context: &RunContext,
    sim: &crate::config::SimConfig,
    out: &Path,
) -> Result<Vec<SettingResult>> {
    let mut results = Vec::with_capacity(settings.len());
    for (k, &setting) in settings.iter().enumerate() {
        let cfg = setting.apply(base);
        let name = setting.name();
        tracing::info!(setting = name, k = k + 1, of = settings.len(), "setting");
        let bar = episode_bar(episodes.len(), sim.eval.progress);
        bar.set_message(format!("{name} ({}/{})", k + 1, settings.len()));
        let tick = bar.clone();
        let run_started = Instant::now();
        let run = tokio::runtime::Handle::current()
            .block_on(sfco::run(
                world.clone(),
                episodes.to_vec(),
                cfg.clone(),
                move |_, _| tick.inc(1),
            ))
            .with_context(|| format!("setting {name}"))?;
        bar.finish_and_clear();
        let records: Vec<eval::EpisodeRecord> =
            run.driven.iter().map(|(e, d)| d.record(e)).collect();
        let (scores, summary) = eval::score(&world, episodes, &records)?;
        let count =
            |f: &dyn Fn(&Driven) -> usize| run.driven.iter().map(|(_, d)| f(d)).sum::<usize>();
        let perf = Performance {
            run: sfco::describe(&run),
            edge_step_samples: count(&|d| d.report.step_us.len()),
            trigger_rtt_samples: count(&|d| d.report.trigger_rtt_ms.len()),
            planner_calls_per_episode: summary.planner_calls,
            wall_s: run_started.elapsed().as_secs_f64(),
            build: build_profile(),
        };
        let facts = SettingFacts::of(&cfg);
        let provenance = Provenance::of(sim, Some(&cfg));
        let extra = eval::summary_fields(&SettingFields {
            setting,
            context,
            facts: &facts,
            perf: &perf,
            provenance: &provenance,
        })?;
        let dir = out.join(&name);
        eval::write_outputs(&dir, &records, &scores, &summary, &extra)?;
        let title = match provenance.oracle.mark() {
            Some(m) => format!("{} / {name} [{m}]", context.split),
            None => format!("{} / {name}", context.split),
        };
        println!("{}", eval::summary_table(&title, &summary));
        results.push(SettingResult {
            setting,
            summary,
            facts,
            perf,
            provenance,
        });
    }
    Ok(results)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fields a setting's `summary.json` had when they were a JSON map of string
    /// keys (besides the [`Summary`]'s); report and scripts read them by these names.
    const SETTING_FIELDS: [&str; 52] = [
        "agent",
        "bound",
        "build",
        "captions",
        "cloud",
        "clutter",
        "detector",
        "edge_decide_us_p50",
        "edge_decide_us_p99",
        "edge_input_wait_us_p50",
        "edge_input_wait_us_p99",
        "edge_step_samples",
        "edge_step_us_p50",
        "edge_step_us_p99",
        "edge_step_us_p99_idle",
        "edge_step_us_p99_in_flight",
        "edge_steps_in_flight",
        "episodes_per_s",
        "first_move",
        "free",
        "instructions",
        "invalid_actions",
        "line_of_sight",
        "memory",
        "moves",
        "no_chain",
        "no_object_skill",
        "object_goal",
        "pacing",
        "pacing_prior",
        "planner",
        "planner_calls_per_episode",
        "provenance",
        "rejected_candidates",
        "rejected_detections_per_episode",
        "robots",
        "run_wall_s",
        "seed",
        "setting",
        "sim_action_rtt_us_p50",
        "sim_action_rtt_us_p99",
        "split",
        "stale_replies",
        "task",
        "tau",
        "timed_out",
        "trigger",
        "trigger_rtt_ms_p50",
        "trigger_rtt_ms_p99",
        "trigger_rtt_samples",
        "wall_s",
        "world",
    ];

    #[test]
    fn typed_setting_fields_keep_the_summary_keys_and_values() {
        let mut core = CoreConfig::default();
        Setting::BoundPsi.apply_core(&mut core);
        let facts = SettingFacts::from_core(&core, 4, "rules".into());
        let perf = Performance {
            run: RunFigures {
                timed_out: 2,
                edge_step_us_p99: 42.5,
                cloud: Some(sfco_cloud::service::ServeStats::default()),
                ..RunFigures::default()
            },
            edge_step_samples: 7,
            build: "debug",
            ..Performance::default()
        };
        let context = RunContext {
            split: "r2r_val_seen".into(),
            task: sfco_shared::msg::TaskKind::R2r,
            agent: "sfco",
            seed: 1,
            instructions: "instructions",
        };
        let provenance = Provenance::of(&crate::config::SimConfig::default(), None);
        let map = eval::summary_fields(&SettingFields {
            setting: Setting::BoundPsi,
            context: &context,
            facts: &facts,
            perf: &perf,
            provenance: &provenance,
        })
        .unwrap();
        let keys: Vec<&str> = map.keys().map(String::as_str).collect();
        assert_eq!(keys, SETTING_FIELDS);
        assert_eq!(map["setting"], "bound-psi");
        assert_eq!(map["bound"], "psi");
        assert_eq!(map["task"], "r2r");
        assert_eq!(map["tau"], core.tau);
        assert_eq!(map["no_chain"], false);
        assert_eq!(map["memory"], true);
        assert_eq!(map["timed_out"], 2);
        assert!(map["timed_out"].is_u64() && map["edge_step_samples"].is_u64());
        assert_eq!(map["edge_step_us_p99"], 42.5);
        assert!(map["cloud"].is_object());
        // Without an embedded cloud there is no `cloud` field, as before.
        let perf = Performance {
            run: RunFigures::default(),
            ..perf
        };
        let provenance = Provenance::of(&crate::config::SimConfig::default(), None);
        let map = eval::summary_fields(&SettingFields {
            setting: Setting::BoundPsi,
            context: &context,
            facts: &facts,
            perf: &perf,
            provenance: &provenance,
        })
        .unwrap();
        assert!(!map.contains_key("cloud") && map.len() == SETTING_FIELDS.len() - 1);
    }

    #[test]
    fn sweep_lists_parse_into_named_settings() {
        let s = parse_sweep("1.0,0.95, 0.85,0.6,0.4").unwrap();
        let names: Vec<String> = s.iter().map(Setting::name).collect();
        assert_eq!(
            names,
            ["tau-1.0", "tau-0.95", "tau-0.85", "tau-0.6", "tau-0.4"]
        );
        assert_eq!(parse_sweep("1").unwrap(), vec![Setting::Tau(1.0)]);
        assert_eq!(Setting::Tau(0.0).name(), "tau-0.0");
        for bad in ["", "1.0,", "x", "1.5", "-0.1", "0.85,0.85", "NaN"] {
            assert!(parse_sweep(bad).is_err(), "{bad:?} should be rejected");
        }
    }

    #[test]
    fn ablation_lists_parse_and_bring_their_reference() {
        assert_eq!(
            parse_ablate("chain,object-skill").unwrap(),
            vec![Setting::NoChain, Setting::NoObjectSkill]
        );
        assert_eq!(
            parse_ablate("bound-psi,no-chain,chain+object-skill").unwrap(),
            vec![
                Setting::BoundPsi,
                Setting::NoChain,
                Setting::NoChainNoObjectSkill
            ]
        );
        assert!(parse_ablate("chain,chain").is_err());
        assert!(parse_ablate("chian").is_err());
        assert!(parse_ablate("").is_err());

        // The reference tau-<base> is added once, only when the sweep lacks it.
        let s = settings(Some("1.0,0.4"), Some("chain"), 0.85).unwrap();
        assert_eq!(
            s,
            vec![
                Setting::Tau(1.0),
                Setting::Tau(0.4),
                Setting::Tau(0.85),
                Setting::NoChain
            ]
        );
        let s = settings(Some("1.0,0.85"), Some("bound-psi"), 0.85).unwrap();
        assert_eq!(
            s,
            vec![Setting::Tau(1.0), Setting::Tau(0.85), Setting::BoundPsi]
        );
        assert!(settings(None, None, 0.85).unwrap().is_empty());
        assert_eq!(
            settings(Some("0.6"), None, 0.85).unwrap(),
            vec![Setting::Tau(0.6)]
        );
    }

    #[test]
    fn settings_change_only_their_own_knob() {
        let base = CoreConfig::default();
        let apply = |s: Setting| {
            let mut c = base.clone();
            s.apply_core(&mut c);
            c
        };
        let t = apply(Setting::Tau(1.0));
        assert_eq!(t.tau, 1.0);
        assert_eq!(t.bound, base.bound);
        assert_eq!(t.options, base.options);
        let c = apply(Setting::NoChain);
        assert!(c.options.no_chain && !c.options.no_object_skill);
        assert_eq!(c.tau, base.tau);
        let o = apply(Setting::NoObjectSkill);
        assert!(!o.options.no_chain && o.options.no_object_skill);
        let b = apply(Setting::NoChainNoObjectSkill);
        assert!(b.options.no_chain && b.options.no_object_skill);
        let p = apply(Setting::BoundPsi);
        assert_eq!(p.bound, BoundKind::Psi);
        assert_eq!(base.bound, BoundKind::Paper);
        assert_eq!(p.options, base.options);
        let m = apply(Setting::NoMemory);
        assert!(base.navigator.memory && !m.navigator.memory && !m.object_goal.memory);
        assert_eq!(m.tau, base.tau);
        let g = apply(Setting::NoObjectGoal);
        assert_eq!(g.object_goal, g.navigator);
        assert_ne!(base.object_goal, base.navigator);
        assert_eq!(
            parse_ablate("memory,no-object-goal").unwrap(),
            vec![Setting::NoMemory, Setting::NoObjectGoal]
        );
        let pc = apply(Setting::NoPacing);
        assert!(base.navigator.pace_prior && !pc.navigator.pace_prior);
        assert_eq!(pc.navigator.pace_moves, 0);
        let fx = apply(Setting::FixedPacing);
        assert!(!fx.navigator.pace_prior);
        assert_eq!(fx.navigator.pace_moves, base.learned.pacing.pooled_moves);
        // The pooled budget is the core's own prior's, not the embedded one's.
        let mut refit = base.clone();
        let mut prior = (*refit.learned.pacing).clone();
        prior.pooled_moves += 5;
        refit.learned.pacing = Arc::new(prior);
        let mut fx = refit.clone();
        Setting::FixedPacing.apply_core(&mut fx);
        assert_eq!(
            fx.navigator.pace_moves,
            base.learned.pacing.pooled_moves + 5
        );
        assert_eq!(fx.object_goal, base.object_goal);
        assert_eq!(
            parse_ablate("pacing-prior").unwrap(),
            vec![Setting::FixedPacing]
        );
        assert_eq!(
            pc.navigator.first_move_clutter,
            base.navigator.first_move_clutter
        );
        let cl = apply(Setting::NoClutter);
        assert!(base.navigator.first_move_clutter > 0.0);
        assert_eq!(cl.navigator.first_move_clutter, 0.0);
        assert_eq!(cl.navigator.pace_moves, base.navigator.pace_moves);
        assert_eq!(
            parse_ablate("pacing,no-clutter").unwrap(),
            vec![Setting::NoPacing, Setting::NoClutter]
        );
        let fr = apply(Setting::NoFree);
        assert!(base.navigator.free_weight > 0.0);
        assert_eq!(fr.navigator.free_weight, 0.0);
        assert_eq!(
            fr.navigator.first_move_clutter,
            base.navigator.first_move_clutter
        );
        assert_eq!(parse_ablate("free").unwrap(), vec![Setting::NoFree]);
        let fm = apply(Setting::NoFirstMove);
        assert!(base.navigator.first_move_model && !fm.navigator.first_move_model);
        assert_eq!(fm.navigator.free_weight, base.navigator.free_weight);
        assert_eq!(
            parse_ablate("no-first-move").unwrap(),
            vec![Setting::NoFirstMove]
        );
        let w = apply(Setting::NoWorld);
        assert!(!base.options.no_world && w.options.no_world);
        assert_eq!(parse_ablate("world").unwrap(), vec![Setting::NoWorld]);
        let lt = apply(Setting::NoLearnedTrigger);
        assert_eq!(base.bridge.trigger, TriggerKind::Learned);
        assert_eq!(lt.bridge.trigger, TriggerKind::Progress);
        assert_eq!(lt.bridge.progress_scale, base.bridge.progress_scale);
        assert_eq!(
            parse_ablate("learned-trigger").unwrap(),
            vec![Setting::NoLearnedTrigger]
        );
        let pr = apply(Setting::NoProgress);
        assert!(base.bridge.progress_scale > 0.0);
        assert_eq!(pr.bridge.progress_scale, 0.0);
        assert_eq!(pr.bridge.trigger, TriggerKind::Progress);
        assert_eq!(pr.tau, base.tau);
        assert_eq!(
            parse_ablate("no-progress").unwrap(),
            vec![Setting::NoProgress]
        );
    }
}

#[cfg(test)]
mod captions_tests {
    use super::*;
    use crate::config::{DetectorConfig, DetectorSource};

    fn run_config(captions: bool) -> RunConfig {
        RunConfig {
            robots: 1,
            core: CoreConfig::default(),
            client: Default::default(),
            drive: Default::default(),
            detector: DetectorConfig {
                captions,
                source: DetectorSource::Both,
                ..DetectorConfig::default()
            },
            robot: crate::robot::RobotModel::preset(crate::robot::Preset::Ideal),
            seed: 0,
            oracle_moves: 0,
            first_moves: None,
            connect: Vec::new(),
            planner: None,
            fallback: None,
            recorder: None,
            config_files: Vec::new(),
        }
    }

    #[test]
    fn no_captions_turns_the_describer_off_and_says_so() {
        assert_eq!(parse_ablate("captions").unwrap(), [Setting::NoCaptions]);
        assert_eq!(parse_ablate("no-captions").unwrap(), [Setting::NoCaptions]);
        let base = run_config(true);
        let off = Setting::NoCaptions.apply(&base);
        assert!(!off.detector.captions);
        // Nothing else moves: the detector and the edge core are the base's.
        assert_eq!(off.detector.source, DetectorSource::Both);
        assert_eq!(off.core, base.core);
        let (on, off) = (SettingFacts::of(&base), SettingFacts::of(&off));
        assert!(on.captions && !off.captions);
        assert_eq!(
            (on.detector.as_str(), off.detector.as_str()),
            ("both", "both")
        );
        assert_eq!(Setting::NoCaptions.name(), "no-captions");
    }

    #[test]
    fn no_detr_leaves_the_reverie_boxes_alone_and_says_so() {
        assert_eq!(
            parse_ablate("detr,captions").unwrap(),
            [Setting::NoDetr, Setting::NoCaptions]
        );
        let base = run_config(true);
        let off = Setting::NoDetr.apply(&base);
        assert_eq!(off.detector.source, DetectorSource::Reverie);
        assert!(off.detector.captions, "the describer stays on");
        assert_eq!(off.core, base.core);
        assert_eq!(SettingFacts::of(&off).detector, "reverie");
        assert_eq!(Setting::NoDetr.name(), "no-detr");
        assert!(parse_ablate("detr,no-detr").is_err(), "given twice");
    }
}
