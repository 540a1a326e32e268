//! `sfco-sim fit-first-move`: fits the navigator's first-move model
//! ([`sfco_edge::first_move`]) on R2R training starts.
//!
//! For each training episode the start is observed as in `sfco-sim eval` (the same
//! detector, seed and candidates), the edge's episode core sends its initial plan
//! request and acts on the embedded cloud's plan, and every way on gets the model's
//! features; the right answer
//! is the ways on from which the episode succeeds: each start is run once per way on,
//! led there on its first move, through the whole stack (`--by-path`: the ways on that
//! lie on the reference path, which puts more first moves on the path but fewer
//! episodes at the goal; see the README). The fit leaves out the episodes the
//! project measures on (by default the first 3,000 of `r2r_train`, and `[5000, 9000)`:
//! the quality floors' slice and `[6000, 9000)`), and reports the model's hit rate there
//! beside the navigator's hand-set first move.

use crate::config::SimConfig;
use crate::episodes::Episode;
use crate::fit::{first_plan, successes, write_json, FirstPlan, FitData, TrainEpisodes};
use crate::sfco::RunConfig;
use crate::world::World;
use anyhow::{anyhow, Result};
use clap::Args;
use sfco_cloud::backend::Backend;
use sfco_edge::episode::CoreConfig;
use sfco_edge::first_move::{self, FirstMoveModel, FitConfig, Sample};
use sfco_shared::candidates;
use sfco_shared::graph::PerceivedGraph;
use sfco_shared::msg::ActionKind;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Debug, Args)]
pub struct FitFirstMoveArgs {
    /// Output file (the build embeds config/first-move.json)
    #[arg(long, value_name = "FILE", default_value = "config/first-move.json")]
    pub out: PathBuf,
    #[command(flatten)]
    pub train: TrainEpisodes,
    /// L2 penalty on the standardised weights
    #[arg(long, default_value_t = 1e-3)]
    pub l2: f64,
    /// Full-batch gradient steps
    #[arg(long, default_value_t = 600)]
    pub iterations: u32,
    /// Label the ways on by the reference path (the way on it is right) instead of by
    /// outcome (every fitting start is run once per way on, led there on its first
    /// move, and the ways whose episode succeeded are right; starts where all or none
    /// did are left out)
    #[arg(long)]
    pub by_path: bool,
    /// Print the summary as JSON instead of a table
    #[arg(long)]
    pub json: bool,
}

/// One start: the model's features and the hand-set navigator's choice.
struct Start {
    sample: Sample,
    /// The way on the navigator with the model off chooses (None: it stops).
    hand_set: Option<usize>,
    /// The ways on's ids.
    ids: Vec<String>,
}

/// Observes, plans and featurises the start of `ep` ([`first_plan`], with the first move
/// left to the policy): the core's first action is the hand-set navigator's choice.
fn start_of(
    world: &World,
    cfg: &SimConfig,
    core_cfg: &CoreConfig,
    planner: &dyn Backend,
    ep: &Episode,
) -> Result<Start> {
    let FirstPlan {
        det,
        cands,
        plan,
        action,
    } = first_plan(world, cfg, core_cfg, planner, ep)?;
    let (graph, _) = PerceivedGraph::from_detections(&det);
    let (valid, _) = candidates::sanitize(cands.candidates);
    let hand_set = match action.map(|a| a.kind) {
        Some(ActionKind::MoveTo { candidate, .. }) => valid.iter().position(|c| c.id == candidate),
        _ => None,
    };
    let view = core_cfg.navigator.view_geometry();
    let ways = first_move::features(&valid, &graph, &plan.chain, hand_set, view);
    let on_path = (valid.iter())
        .map(|c| ep.reference_path.iter().skip(1).any(|v| *v == c.id))
        .collect();
    Ok(Start {
        sample: Sample { ways, on_path },
        hand_set,
        ids: valid.iter().map(|c| c.id.clone()).collect(),
    })
}

/// The fitting starts labelled by outcome: each start with a choice is run once per way
/// on, led there on its first move; a way on is right when that episode succeeded.
fn by_outcome(
    cfg: &SimConfig,
    run_cfg: &RunConfig,
    world: &Arc<World>,
    starts: &[(Start, &Episode)],
) -> Result<Vec<Sample>> {
    let mut copies = Vec::new();
    let mut lead = std::collections::HashMap::new();
    for (i, (s, ep)) in starts.iter().enumerate() {
        if s.ids.len() < 2 {
            continue;
        }
        for (k, id) in s.ids.iter().enumerate() {
            let copy = Episode {
                instr_id: format!("{i}~{k}"),
                ..(*ep).clone()
            };
            lead.insert(copy.instr_id.clone(), id.clone());
            copies.push(copy);
        }
    }
    let mut run_cfg = run_cfg.clone();
    run_cfg.first_moves = Some(Arc::new(lead));
    let success = successes(cfg, run_cfg, world, &copies, "led first moves".into())?;
    Ok(starts
        .iter()
        .enumerate()
        .map(|(i, (s, _))| {
            let on_path: Vec<bool> = (0..s.ids.len())
                .map(|k| {
                    success
                        .get(format!("{i}~{k}").as_str())
                        .copied()
                        .unwrap_or(false)
                })
                .collect();
            let mixed = on_path.contains(&true) && on_path.contains(&false);
            Sample {
                ways: s.sample.ways.clone(),
                on_path: if mixed { on_path } else { Vec::new() },
            }
        })
        .collect())
}

/// `sfco-sim fit-first-move`.
pub fn fit_first_move_command(cfg: &SimConfig, args: &FitFirstMoveArgs) -> Result<()> {
    // The settings of `sfco-sim eval`, for the initial plans and the led runs alike.
    let fit = FitData::open(cfg, &args.train)?;
    let (world, run_cfg) = (&fit.world, &fit.run_cfg);
    let planner = fit.planner("fit-first-move")?;
    let mut core_cfg = run_cfg.core.clone();
    core_cfg.navigator.first_move_model = false;
    let bar = crate::progress::episode_bar(fit.episodes.len(), cfg.eval.progress);
    bar.set_message("first moves");
    let mut fit_set: Vec<(Start, &Episode)> = Vec::new();
    let mut held = Vec::new();
    for (i, ep) in &fit.episodes {
        let start = start_of(world, cfg, &core_cfg, planner.as_ref(), ep)?;
        if fit.is_held_out(*i) {
            held.push(start);
        } else {
            fit_set.push((start, ep));
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let samples: Vec<Sample> = if args.by_path {
        fit_set.iter().map(|(s, _)| s.sample.clone()).collect()
    } else {
        by_outcome(cfg, run_cfg, world, &fit_set)?
    };
    let fit_set: Vec<Start> = fit_set.into_iter().map(|(s, _)| s).collect();
    let ranges = fit.ranges();
    let model = FirstMoveModel::fit(
        &samples,
        FitConfig {
            l2: args.l2,
            iterations: args.iterations,
            ..FitConfig::default()
        },
        format!(
            "r2r_train starts without episodes {}, labelled by {} (sfco-sim fit-first-move)",
            ranges.join(", "),
            if args.by_path { "the path" } else { "outcome" }
        ),
    );
    model.validate().map_err(|e| anyhow!(e))?;
    anyhow::ensure!(
        model.samples > 0,
        "no start left to fit on: every episode is held out (--hold-out), or none has a \
         choice of ways on with a right one among them; nothing written"
    );
    write_json(&args.out, &model)?;

    let held_samples: Vec<Sample> = held.iter().map(|s| s.sample.clone()).collect();
    let (fit_hit, fit_n) = model.hit_rate(&samples);
    let (held_hit, held_n) = model.hit_rate(&held_samples);
    // The hand-set navigator's hit rate over the same starts and labels as the model's.
    let hand = |set: &[Start], labels: &[Sample]| {
        let used: Vec<(&Start, &Sample)> = (set.iter().zip(labels))
            .filter(|(_, l)| l.has_choice())
            .collect();
        let hits = (used.iter())
            .filter(|(s, l)| s.hand_set.is_some_and(|i| l.on_path[i]))
            .count();
        hits as f64 / used.len().max(1) as f64
    };
    let summary = serde_json::json!({
        "out": args.out,
        "fit_starts": fit_n,
        "held_out_starts": held_n,
        "hold_out": ranges,
        "model_hit_fit": fit_hit,
        "model_hit_held_out": held_hit,
        "labels": if args.by_path { "path" } else { "outcome" },
        "hand_set_hit_fit": hand(&fit_set, &samples),
        "hand_set_hit_held_out": hand(&held, &held_samples),
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        println!("first-move model written to {}", args.out.display());
        println!("| starts (with a choice) | n | learned model | hand-set navigator |");
        println!("|---|---|---|---|");
        println!(
            "| fitted on (a way on is right {}) | {fit_n} | {:.1} % | {:.1} % |",
            if args.by_path {
                "on the path"
            } else {
                "when its episode succeeds"
            },
            100.0 * fit_hit,
            100.0 * hand(&fit_set, &samples)
        );
        println!(
            "| held out ({}; on the path) | {held_n} | {:.1} % | {:.1} % |",
            ranges.join(", "),
            100.0 * held_hit,
            100.0 * hand(&held, &held_samples)
        );
    }
    Ok(())
}
