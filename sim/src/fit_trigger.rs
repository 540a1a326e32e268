//! `sfco-sim fit-trigger`: fits the edge's learned trigger ([`sfco_edge::trigger`]) on
//! R2R training episodes.
//!
//! Each fitting episode is played by the edge's own episode core, in process, against
//! the simulator and the embedded cloud's planner with the settings of `sfco-sim eval`,
//! with the progress trigger (so the model is not fitted on its own calls) and the
//! hand-set first move (so this file does not depend on the first-move model, which is
//! fitted with it: the fits form a chain, see `sim/tests/embedded_models.rs`); once with
//! the robot's describer on and once with it off, so that the model knows a robot
//! without a captioner as well. Every step after the start is a sample: the features the
//! core made for it ([`EpisodeCore::trigger_features`]), labelled off the route when the
//! robot is more than 3 m from every viewpoint of the reference path. The fit leaves out the episodes the project measures on (by default the
//! first 3,000 of r2r_train and `[5000, 9000)`), runs those the same way and reports the
//! AUROC of the model there beside the progress trigger's.

use crate::config::SimConfig;
use crate::env::EpisodeSim;
use crate::episodes::Episode;
use crate::fit::{start_core, write_json, FitData, TrainEpisodes};
use crate::route::{off_route_m, reference_positions, OFF_ROUTE_M};
use anyhow::{anyhow, Result};
use clap::{Args, ValueEnum};
use sfco_cloud::backend::Backend;
use sfco_edge::episode::{CoreConfig, PlanSource, TriggerKind};
use sfco_edge::trigger::{self, FitConfig, Sample, TriggerModel};
use sfco_shared::msg::ActionKind;
use std::path::PathBuf;

/// Which describer settings the fitting episodes run with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CaptionRuns {
    /// Once with captions and once without.
    Both,
    /// With the describer on only.
    On,
    /// With it off only.
    Off,
}

#[derive(Debug, Args)]
pub struct FitTriggerArgs {
    /// Output file (the build embeds config/trigger.json)
    #[arg(long, value_name = "FILE", default_value = "config/trigger.json")]
    pub out: PathBuf,
    #[command(flatten)]
    pub train: TrainEpisodes,
    /// The describer settings the episodes run with
    #[arg(long, value_enum, default_value_t = CaptionRuns::Both)]
    pub captions: CaptionRuns,
    /// L2 penalty on the standardised weights
    #[arg(long, default_value_t = 1e-3)]
    pub l2: f64,
    /// Full-batch gradient steps
    #[arg(long, default_value_t = 800)]
    pub iterations: u32,
    /// Print the summary as JSON instead of a table
    #[arg(long)]
    pub json: bool,
}

/// Plans a core asks for before it acts, at most, in one step (each reply lets it act
/// on one held step; more would be a loop).
const MAX_PLANS_PER_STEP: usize = 8;

/// Plays `ep` with the edge's episode core in process (the simulator's observations in,
/// `planner`'s plans for every request, each action applied) and returns a sample for
/// every step after the start, with the step's `C_t`.
fn play(
    sim: EpisodeSim,
    ep: &Episode,
    core_cfg: &CoreConfig,
    planner: &dyn Backend,
    max_steps: u32,
    rt: &tokio::runtime::Handle,
) -> Result<Vec<(Sample, f64)>> {
    let mut sim = sim;
    let reference = reference_positions(sim.scan(), ep);
    let mut core = start_core(core_cfg, ep);
    let mut out = Vec::new();
    let mut step = 0u32;
    while !sim.is_done() && step < max_steps {
        let (det, cands) = sim.observe("fit", step);
        let route_m = off_route_m(sim.scan().positions_m[sim.at()], &reference);
        let mut fx = core.on_observation(&det, cands);
        let mut action = fx.action.take();
        let mut request = fx.request.take();
        for _ in 0..MAX_PLANS_PER_STEP {
            let Some(req) = request.take() else { break };
            let plan = rt
                .block_on(planner.plan(&req))
                .map_err(|e| anyhow!("{}: {e}", ep.instr_id))?;
            let mut fx = core.on_plan(req.request_id, &plan, PlanSource::Cloud, 0.0);
            action = action.or(fx.action.take());
            request = fx.request.take();
        }
        if let Some((at, features)) = core.trigger_features().filter(|(s, _)| *s == step) {
            if at > 0 {
                let c = core.live_stats().confidence.map_or(1.0, f64::from);
                let off_route = route_m > OFF_ROUTE_M;
                out.push((
                    Sample {
                        features,
                        off_route,
                    },
                    c,
                ));
            }
        }
        let Some(action) = action else { break };
        let stop = matches!(action.kind, ActionKind::Stop);
        if sim.apply(&action.kind).unwrap_or(true) || stop {
            break;
        }
        step += 1;
    }
    Ok(out)
}

/// Plays `episodes` with `captions` on all cores (the progress trigger) and returns
/// their samples.
fn run(
    cfg: &SimConfig,
    fit: &FitData,
    planner: &dyn Backend,
    episodes: &[Episode],
    captions: bool,
    message: &str,
) -> Result<Vec<(Sample, f64)>> {
    let mut core_cfg = fit.run_cfg.core.clone();
    core_cfg.bridge.trigger = TriggerKind::Progress;
    // The hand-set first move: this fit reads the pacing prior only, and the first-move
    // fit, which reads this file, does not feed back into it.
    core_cfg.navigator.first_move_model = false;
    let mut detector = fit.run_cfg.detector.clone();
    detector.captions = captions;
    let max_steps = fit.run_cfg.drive.max_steps;
    let bar = crate::progress::episode_bar(episodes.len(), cfg.eval.progress);
    bar.set_message(message.to_owned());
    let rt = tokio::runtime::Handle::current();
    let played = crate::par::map_ordered(episodes, |ep| {
        let sim = EpisodeSim::from_world(&fit.world, ep, &detector, cfg.eval.seed)
            .map_err(|e| anyhow!("{}: {e}", ep.instr_id));
        let out = sim.and_then(|sim| play(sim, ep, &core_cfg, planner, max_steps, &rt));
        bar.inc(1);
        out
    })
    .ok_or_else(|| anyhow!("a worker playing the fitting episodes panicked"))?;
    bar.finish_and_clear();
    let mut samples = Vec::new();
    for p in played {
        samples.extend(p?);
    }
    Ok(samples)
}

/// `sfco-sim fit-trigger`.
pub fn fit_trigger_command(cfg: &SimConfig, args: &FitTriggerArgs) -> Result<()> {
    let fit = FitData::open(cfg, &args.train)?;
    let (held, fitting): (Vec<_>, Vec<_>) =
        (fit.episodes.iter()).partition(|(i, _)| fit.is_held_out(*i));
    let fitting: Vec<_> = fitting.into_iter().map(|(_, e)| e.clone()).collect();
    let held: Vec<_> = held.into_iter().map(|(_, e)| e.clone()).collect();
    anyhow::ensure!(
        !fitting.is_empty(),
        "no episode left to fit on: every episode is held out (--hold-out); nothing written"
    );
    let planner = fit.planner("fit-trigger")?;
    let settings: &[bool] = match args.captions {
        CaptionRuns::Both => &[true, false],
        CaptionRuns::On => &[true],
        CaptionRuns::Off => &[false],
    };
    let mut fit_samples = Vec::new();
    let mut held_runs = Vec::new();
    for &captions in settings {
        let tag = if captions { "captions" } else { "no captions" };
        let p = planner.as_ref();
        let samples = run(cfg, &fit, p, &fitting, captions, &format!("fitting, {tag}"))?;
        fit_samples.extend(samples.into_iter().map(|(s, _)| s));
        let samples = run(cfg, &fit, p, &held, captions, &format!("held out, {tag}"))?;
        held_runs.push((tag, samples));
    }
    let ranges = fit.ranges();
    let model = TriggerModel::fit(
        &fit_samples,
        FitConfig {
            l2: args.l2,
            iterations: args.iterations,
            ..FitConfig::default()
        },
        format!(
            "r2r_train steps without episodes {}, describer {} (sfco-sim fit-trigger)",
            ranges.join(", "),
            match args.captions {
                CaptionRuns::Both => "on and off",
                CaptionRuns::On => "on",
                CaptionRuns::Off => "off",
            }
        ),
    );
    model.validate().map_err(|e| anyhow!(e))?;
    anyhow::ensure!(model.samples > 0, "no step to fit on; nothing written");
    write_json(&args.out, &model)?;

    let rows: Vec<serde_json::Value> = held_runs
        .iter()
        .map(|(tag, s)| {
            let learned: Vec<(f64, bool)> = (s.iter())
                .map(|(x, _)| (model.p_off(&x.features), x.off_route))
                .collect();
            let progress: Vec<(f64, bool)> =
                (s.iter()).map(|(x, c)| (1.0 - c, x.off_route)).collect();
            serde_json::json!({
                "describer": tag,
                "steps": s.len(),
                "auroc_learned": trigger::auroc(&learned),
                "auroc_progress": trigger::auroc(&progress),
            })
        })
        .collect();
    let summary = serde_json::json!({
        "out": args.out,
        "fit_steps": model.samples,
        "hold_out": ranges,
        "held_out": rows,
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    println!(
        "trigger model written to {} ({} steps)",
        args.out.display(),
        model.samples
    );
    println!(
        "| held out ({}) | steps | AUROC, learned | AUROC, progress |",
        ranges.join(", ")
    );
    println!("|---|---|---|---|");
    let f = |v: &serde_json::Value| v.as_f64().map_or("-".into(), |a| format!("{a:.3}"));
    for r in &rows {
        println!(
            "| describer {} | {} | {} | {} |",
            r["describer"].as_str().unwrap_or(""),
            r["steps"],
            f(&r["auroc_learned"]),
            f(&r["auroc_progress"])
        );
    }
    Ok(())
}
