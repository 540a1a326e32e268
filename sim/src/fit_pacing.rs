//! `sfco-sim fit-pacing`: fits the route's move budget ([`sfco_edge::pacing`]) on R2R
//! training episodes, by outcome.
//!
//! Every fitting episode is planned as in `sfco-sim eval` (the edge's episode core sends
//! the initial plan request from the first observation, the embedded cloud's planner
//! answers) and grouped by the number of subgoals before the stop in that plan. It is
//! then run through the whole stack once per candidate budget (`pace_moves = B`), and
//! each group gets the budget under which most of its episodes succeed (the smaller one
//! on a tie), if that beats the pooled budget (the best over all of them) by `--min-z`
//! standard errors of the paired difference over the group's episodes (a sign test on
//! the episodes that succeed under one budget only); else the pooled budget. Per-group
//! bests that do not pass it are noise: they lose SR on the held-out slices. A group
//! with fewer than `--min-group` episodes gets the pooled budget, and plans longer than
//! the last group that has enough go into it. The fit leaves out the episodes the project measures on, as `fit-first-move`
//! does.

use crate::config::SimConfig;
use crate::episodes::Episode;
use crate::fit::{first_plan, successes, write_json, FitData, TrainEpisodes};
use anyhow::{anyhow, Result};
use clap::Args;
use serde::Serialize;
use sfco_edge::pacing::{subgoals_before_stop, PacingGroup, PacingPrior};
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct FitPacingArgs {
    /// Output file (the build embeds config/pacing.json)
    #[arg(long, value_name = "FILE", default_value = "config/pacing.json")]
    pub out: PathBuf,
    #[command(flatten)]
    pub train: TrainEpisodes,
    /// The budgets tried, in moves
    #[arg(
        long,
        value_name = "MOVES",
        value_delimiter = ',',
        default_value = "4,5,6,7,8,9,10,11,12"
    )]
    pub budgets: Vec<u32>,
    /// A group needs this many episodes for a budget of its own
    #[arg(long, value_name = "N", default_value_t = 200)]
    pub min_group: usize,
    /// A group's own best budget replaces the pooled one only when it wins by this many
    /// standard errors (paired, over the group's episodes); 0 takes every group's best
    #[arg(long, value_name = "Z", default_value_t = 2.0)]
    pub min_z: f64,
    /// Print the summary as JSON instead of a table
    #[arg(long)]
    pub json: bool,
}

/// The budget with the most successes (the smaller on a tie), and that count.
fn best(budgets: &[u32], successes: impl Fn(usize) -> usize) -> (u32, usize) {
    let mut out = (budgets[0], successes(0));
    for (k, &b) in budgets.iter().enumerate().skip(1) {
        let n = successes(k);
        if n > out.1 || (n == out.1 && b < out.0) {
            out = (b, n);
        }
    }
    out
}

/// One group of the fit, for the summary.
#[derive(Debug, Serialize)]
struct GroupFit {
    subgoals: u32,
    /// Also every longer plan.
    or_more: bool,
    episodes: usize,
    moves: u32,
    /// The group's own best budget, and by how many standard errors it beats the pooled
    /// budget over the group's episodes (0 when it is the pooled budget).
    best_moves: u32,
    z: f64,
    /// SR [%] of the group's episodes per budget tried.
    sr: Vec<f64>,
}

/// By how many standard errors `a` beats `b` over the picked episodes: (wins - losses) /
/// sqrt(wins + losses), counting the episodes that succeed under one of them only.
fn paired_z(a: &[bool], b: &[bool], pick: impl Fn(usize) -> bool) -> f64 {
    let (mut wins, mut losses) = (0usize, 0usize);
    for i in (0..a.len()).filter(|&i| pick(i)) {
        match (a[i], b[i]) {
            (true, false) => wins += 1,
            (false, true) => losses += 1,
            _ => {}
        }
    }
    if wins + losses == 0 {
        return 0.0;
    }
    (wins as f64 - losses as f64) / ((wins + losses) as f64).sqrt()
}

/// Chooses the groups' budgets: `groups[i]` is the number of subgoals of episode `i`,
/// `success[k][i]` whether it succeeded with `budgets[k]`.
fn choose(
    budgets: &[u32],
    groups: &[u32],
    success: &[Vec<bool>],
    min_group: usize,
    min_z: f64,
) -> (u32, Vec<GroupFit>) {
    // Episodes of the picked groups that succeed with budget `k`.
    let count = |pick: &dyn Fn(u32) -> bool, k: usize| {
        (0..groups.len())
            .filter(|&e| pick(groups[e]) && success[k][e])
            .count()
    };
    let (pooled, _) = best(budgets, |k| count(&|_| true, k));
    // The last group: the most subgoals that, with every longer plan, still has enough.
    let max = groups.iter().copied().max().unwrap_or(1);
    let last = (1..=max)
        .rev()
        .find(|&g| groups.iter().filter(|&&x| x >= g).count() >= min_group)
        .unwrap_or(1);
    let fits = (1..=last)
        .map(|g| {
            let pick = move |x: u32| if g == last { x >= g } else { x == g };
            let size = groups.iter().filter(|&&x| pick(x)).count();
            let (own, _) = best(budgets, |k| count(&pick, k));
            let at = |b: u32| budgets.iter().position(|&x| x == b).unwrap_or(0);
            let z = paired_z(&success[at(own)], &success[at(pooled)], |e| pick(groups[e]));
            let moves = if size >= min_group && own != pooled && z >= min_z {
                own
            } else {
                pooled
            };
            let sr = (0..budgets.len())
                .map(|k| 100.0 * count(&pick, k) as f64 / size.max(1) as f64)
                .collect();
            GroupFit {
                subgoals: g,
                or_more: g == last,
                episodes: size,
                moves,
                best_moves: own,
                z,
                sr,
            }
        })
        .collect();
    (pooled, fits)
}

/// The pacing fit reads none of the other learned files: its runs take the progress
/// trigger and the hand-set first move, so that the fits form a chain (pacing, then the
/// trigger, then the first move) that one pass in that order settles.
fn reads_no_learned_file(core: &mut sfco_edge::episode::CoreConfig) {
    core.bridge.trigger = sfco_edge::episode::TriggerKind::Progress;
    core.navigator.first_move_model = false;
}

/// `sfco-sim fit-pacing`.
pub fn fit_pacing_command(cfg: &SimConfig, args: &FitPacingArgs) -> Result<()> {
    anyhow::ensure!(!args.budgets.is_empty(), "--budgets: give at least one");
    anyhow::ensure!(
        args.budgets.iter().all(|&b| b > 0),
        "--budgets {:?}: a budget is at least 1 move",
        args.budgets
    );
    let data = FitData::open(cfg, &args.train)?;
    let (world, run_cfg) = (&data.world, &data.run_cfg);
    let fit: Vec<Episode> = (data.episodes.iter())
        .filter(|(i, _)| !data.is_held_out(*i))
        .map(|(_, e)| e.clone())
        .collect();
    anyhow::ensure!(
        !fit.is_empty(),
        "no episode left to fit on: every episode is held out (--hold-out); nothing written"
    );
    let planner = data.planner("fit-pacing")?;

    let mut first_core = run_cfg.core.clone();
    reads_no_learned_file(&mut first_core);
    let bar = crate::progress::episode_bar(fit.len(), cfg.eval.progress);
    bar.set_message("first plans");
    let mut groups = Vec::with_capacity(fit.len());
    for ep in &fit {
        let first = first_plan(world, cfg, &first_core, planner.as_ref(), ep)?;
        groups.push(subgoals_before_stop(first.plan.chain.len()));
        bar.inc(1);
    }
    bar.finish_and_clear();

    let mut success = Vec::with_capacity(args.budgets.len());
    for &budget in &args.budgets {
        // Every route paced over `budget` moves.
        let mut paced = run_cfg.clone();
        paced.core.navigator.pace_moves = budget;
        paced.core.navigator.pace_prior = false;
        reads_no_learned_file(&mut paced.core);
        let by_id = successes(cfg, paced, world, &fit, format!("budget {budget} moves"))?;
        success.push(
            (fit.iter())
                .map(|e| by_id.get(&e.instr_id).copied().unwrap_or(false))
                .collect::<Vec<bool>>(),
        );
    }
    let (pooled, fits) = choose(&args.budgets, &groups, &success, args.min_group, args.min_z);
    let ranges = data.ranges();
    let prior = PacingPrior::new(
        format!(
            "{} r2r_train episodes without {}, by outcome over budgets {:?}, a group's own at z >= {} (sfco-sim fit-pacing)",
            fit.len(),
            if ranges.is_empty() {
                "none".to_string()
            } else {
                ranges.join(", ")
            },
            args.budgets,
            args.min_z
        ),
        pooled,
        (fits.iter())
            .map(|f| PacingGroup {
                subgoals: f.subgoals,
                moves: f.moves,
                episodes: if f.episodes >= args.min_group {
                    f.episodes as u32
                } else {
                    0
                },
            })
            .collect(),
    );
    prior.validate().map_err(|e| anyhow!(e))?;
    write_json(&args.out, &prior)?;

    let k_pooled = args.budgets.iter().position(|&b| b == pooled).unwrap_or(0);
    let sr_all: Vec<f64> = (0..args.budgets.len())
        .map(|k| 100.0 * success[k].iter().filter(|&&s| s).count() as f64 / fit.len() as f64)
        .collect();
    let by_prior = (0..fit.len())
        .filter(|&i| {
            let b = prior.budget(groups[i]);
            let k = args
                .budgets
                .iter()
                .position(|&x| x == b)
                .unwrap_or(k_pooled);
            success[k][i]
        })
        .count();
    let summary = serde_json::json!({
        "out": args.out,
        "episodes": fit.len(),
        "hold_out": ranges,
        "budgets": args.budgets,
        "sr_by_budget": sr_all,
        "pooled_moves": pooled,
        "sr_pooled": sr_all[k_pooled],
        "sr_prior": 100.0 * by_prior as f64 / fit.len() as f64,
        "groups": fits,
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    println!("pacing prior written to {}", args.out.display());
    println!(
        "{} fitting episodes; SR [%] of the episodes (fitted on, not held out) by budget:\n",
        fit.len()
    );
    let head: Vec<String> = args.budgets.iter().map(|b| format!("{b}")).collect();
    println!(
        "| subgoals before the stop | episodes | {} | own best (z) | budget |",
        head.join(" | ")
    );
    println!("|---|---|{}---|---|", "---|".repeat(args.budgets.len()));
    let row = |name: String, n: usize, sr: &[f64], best: String, moves: String| {
        let cells: Vec<String> = sr.iter().map(|v| format!("{v:.2}")).collect();
        println!(
            "| {name} | {n} | {} | {best} | {moves} |",
            cells.join(" | ")
        );
    };
    for f in &fits {
        let name = format!("{}{}", f.subgoals, if f.or_more { " or more" } else { "" });
        let moves = if f.moves == pooled {
            format!("{} (pooled)", f.moves)
        } else {
            format!("{}", f.moves)
        };
        let best = format!("{} ({:.2})", f.best_moves, f.z);
        row(name, f.episodes, &f.sr, best, moves);
    }
    row(
        "all".into(),
        fit.len(),
        &sr_all,
        format!("{pooled}"),
        format!("{pooled} (pooled)"),
    );
    println!(
        "\nSR on the fitting episodes: {:.2} with the prior, {:.2} with the pooled budget",
        summary["sr_prior"].as_f64().unwrap_or(0.0),
        sr_all[k_pooled]
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_group_gets_its_best_budget_and_small_groups_the_pooled_one() {
        let budgets = [5, 7, 9];
        // Six episodes of 1 subgoal, best at 9; four of 2, best at 5; one of 3 and one
        // of 4, which go into the last group with min_group 2.
        let groups = [1, 1, 1, 1, 1, 1, 2, 2, 2, 2, 3, 4];
        let s5 = [0, 0, 0, 0, 0, 0, 1, 1, 1, 0, 1, 0];
        let s7 = [1, 1, 1, 0, 0, 0, 1, 1, 0, 0, 1, 1];
        let s9 = [1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0];
        let success: Vec<Vec<bool>> = [s5, s7, s9]
            .iter()
            .map(|s| s.iter().map(|&x| x == 1).collect())
            .collect();
        let (pooled, fits) = choose(&budgets, &groups, &success, 2, 0.0);
        assert_eq!(pooled, 7);
        let got: Vec<(u32, bool, usize, u32)> = fits
            .iter()
            .map(|f| (f.subgoals, f.or_more, f.episodes, f.moves))
            .collect();
        assert_eq!(
            got,
            vec![(1, false, 6, 9), (2, false, 4, 5), (3, true, 2, 7)]
        );
        assert!((fits[0].sr[2] - 100.0 * 4.0 / 6.0).abs() < 1e-9);
        // A tie goes to the smaller budget; a group below min_group takes the pooled one.
        assert_eq!(best(&[8, 6], |_| 3), (6, 3));
        let (_, fits) = choose(&budgets, &groups, &success, 5, 0.0);
        let got: Vec<(u32, u32)> = fits.iter().map(|f| (f.subgoals, f.moves)).collect();
        assert_eq!(got, vec![(1, 9), (2, 5)]);
        // One episode of 1 subgoal, best at 5, but below min_group: the pooled 7.
        let groups = [1, 2, 2, 2, 2, 2];
        let success = vec![
            vec![true, true, true, true, false, false],
            vec![false, true, true, true, true, true],
        ];
        let (pooled, fits) = choose(&[5, 7], &groups, &success, 5, 0.0);
        assert_eq!(pooled, 7);
        let got: Vec<(u32, usize, u32)> = fits
            .iter()
            .map(|f| (f.subgoals, f.episodes, f.moves))
            .collect();
        assert_eq!(got, vec![(1, 1, 7), (2, 5, 7)]);
    }

    #[test]
    fn a_groups_own_budget_must_beat_the_pooled_one_by_min_z() {
        // 1 subgoal (7 episodes): 9 wins 4 over 7 and loses none, z = 2. 2 subgoals (8
        // episodes): 5 wins 3 over 7 and loses 1, z = 1. Pooled: 7 (8 successes, against
        // 7 for 5 and for 9).
        let groups = [1, 1, 1, 1, 1, 1, 1, 2, 2, 2, 2, 2, 2, 2, 2];
        let s5 = [0, 0, 0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 0];
        let s7 = [1, 1, 1, 0, 0, 0, 0, 1, 1, 1, 1, 0, 0, 0, 1];
        let s9 = [1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0];
        let success: Vec<Vec<bool>> = [s5, s7, s9]
            .iter()
            .map(|s| s.iter().map(|&x| x == 1).collect())
            .collect();
        let moves = |min_z: f64| -> Vec<(u32, u32)> {
            let (pooled, fits) = choose(&[5, 7, 9], &groups, &success, 1, min_z);
            assert_eq!(pooled, 7);
            assert!((fits[0].z - 2.0).abs() < 1e-9 && (fits[1].z - 1.0).abs() < 1e-9);
            fits.iter().map(|f| (f.moves, f.best_moves)).collect()
        };
        assert_eq!(moves(0.0), vec![(9, 9), (5, 5)]);
        assert_eq!(moves(2.0), vec![(9, 9), (7, 5)]);
        assert_eq!(moves(2.5), vec![(7, 9), (7, 5)]);
        assert_eq!(paired_z(&success[1], &success[1], |_| true), 0.0);
    }
}
