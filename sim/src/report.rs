//! `report.md` and `tradeoff.svg` of a sweep: the paper's tables in its layout, with the
//! paper's numbers (GPT-4o) beside ours, the performance figures and the targets.
//!
//! Tables: I/II (TL NE OSR SR SPL | V-Tok L-Tok U-Tok | V-Time L-Time T-Time, plus
//! planner calls per episode), III (threshold sweep: SR OSR SPL U-Tok T-Time) and IV
//! (chain / object-skill ablation: SR U-Tok T-Time). The paper's token counts are
//! GPT-4o's and its times include real LLM and detector latency, so only ratios between
//! our rows compare with the paper's ratios, not the absolute figures.

use crate::sfco::RunFigures;
use crate::sweep::{Setting, SettingResult, SweepInfo};
use anyhow::{anyhow, Context, Result};
use sfco_shared::bridge::BoundKind;
use sfco_shared::msg::TaskKind;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// One row of the paper's Table I or II.
struct PaperRow {
    method: &'static str,
    /// TL NE OSR SR SPL V-Tok L-Tok U-Tok V-Time L-Time T-Time.
    v: [f64; 11],
}

const PAPER_R2R: [PaperRow; 2] = [
    PaperRow {
        method: "SF-Nav (GPT-4o)",
        v: [
            10.89, 5.70, 53.8, 41.3, 36.35, 900.0, 13_100.0, 16_100.0, 3.36, 36.0, 39.36,
        ],
    },
    PaperRow {
        method: "SFCo-Nav (GPT-4o)",
        v: [
            10.80, 6.04, 50.5, 38.2, 32.54, 900.0, 9_940.0, 13_540.0, 3.36, 22.8, 26.16,
        ],
    },
];

const PAPER_REVERIE: [PaperRow; 2] = [
    PaperRow {
        method: "SF-Nav (GPT-4o)",
        v: [
            10.05, 7.87, 46.63, 35.87, 30.62, 900.0, 14_040.0, 17_640.0, 3.36, 31.4, 34.76,
        ],
    },
    PaperRow {
        method: "SFCo-Nav (GPT-4o)",
        v: [
            10.32, 7.16, 42.36, 31.33, 27.01, 900.0, 9_440.0, 13_040.0, 3.36, 21.6, 24.96,
        ],
    },
];

/// Table III: tau, SR, OSR, SPL, U-Tok, T-Time (R2R subset of 300, GPT-4o).
const PAPER_SWEEP: [[f64; 6]; 5] = [
    [1.0, 39.67, 49.0, 37.08, 12_580.0, 28.08],
    [0.95, 36.67, 50.33, 34.10, 10_550.0, 22.5],
    [0.85, 36.67, 50.33, 34.03, 10_420.0, 22.2],
    [0.6, 33.33, 48.33, 31.22, 9_770.0, 20.34],
    [0.4, 29.67, 45.0, 27.39, 9_510.0, 19.64],
];

/// Table IV (GPT-4o): chain, object-skill, SR, U-Tok, T-Time.
const PAPER_ABLATION: [(bool, bool, f64, f64, f64); 4] = [
    (false, false, 32.0, 13_290.0, 32.90),
    (true, false, 31.33, 10_130.0, 28.73),
    (false, true, 45.67, 13_060.0, 31.05),
    (true, true, 37.0, 9_900.0, 27.47),
];

/// Targets of issue 8.
pub const TARGET_UTOK_RATIO: f64 = 0.5;
pub const TARGET_SR_POINTS: f64 = 3.0;
pub const TARGET_EDGE_STEP_P99_US: f64 = 100.0;
pub const TARGET_TRIGGER_RTT_P99_MS: f64 = 5.0;
pub const TARGET_SPLIT_WALL_S: f64 = 30.0;

fn tok(x: f64) -> String {
    if x >= 1000.0 {
        format!("{:.2}k", x / 1000.0)
    } else {
        format!("{x:.0}")
    }
}

fn secs(x: f64) -> String {
    if x >= 10.0 {
        format!("{x:.2}")
    } else {
        format!("{x:.4}")
    }
}

/// The method name of a setting in the paper's terms.
fn method(r: &SettingResult) -> String {
    let name = match r.setting {
        Setting::Tau(t) if t >= 1.0 => format!("SF-Nav = SFCo-Nav-1.0 (`{}`)", r.setting.name()),
        Setting::Tau(t) => format!("SFCo-Nav-{t:?} (`{}`)", r.setting.name()),
        _ => format!("SFCo-Nav ablation `{}`", r.setting.name()),
    };
    name + &oracle_mark(r)
}

/// ` **[oracle: ...]**` after the name of a setting run in an oracle mode, else nothing:
/// such a row is an analysis, not the agent's score.
fn oracle_mark(r: &SettingResult) -> String {
    match r.provenance.oracle.mark() {
        Some(m) => format!(" **[{m}]**"),
        None => String::new(),
    }
}

/// How the settings' runs were made, beyond what the tables name: the robot, the
/// detector, the config files and the learned files (from the first setting; a setting
/// that changed one of them says so in its own `summary.json`).
fn made_with(results: &[SettingResult]) -> String {
    let Some(p) = results.first().map(|r| &r.provenance) else {
        return String::new();
    };
    let d = &p.detector;
    let mut md = format!(
        "Made with: robot `{}`; detector `{}` (line of sight {}, {} within {} m), field of \
         view {} deg, dropout {}, position noise {} m, captions {}; at most {} moves, reach {} m.",
        p.robot,
        d.source.name(),
        d.line_of_sight.name(),
        if d.line_of_sight.borrows() {
            "other viewpoints' objects"
        } else {
            "no other viewpoint's objects"
        },
        d.range_m,
        d.fov_deg,
        d.dropout,
        d.position_noise_m,
        if d.captions { "on" } else { "off" },
        p.max_steps,
        p.reach_m,
    );
    if let Some(s) = &p.sfco {
        let file = |name: &str, m: &crate::provenance::ModelFile| {
            format!(
                "{name} v{} `{}`{}",
                m.version,
                m.sha256,
                if m.embedded {
                    ""
                } else {
                    " (not the embedded one)"
                }
            )
        };
        md.push_str(&format!(
            " Learned files: {}, {}, {}; edge core `{}`.",
            file("first move", &s.first_move),
            file("pacing", &s.pacing),
            file("trigger", &s.trigger),
            s.core_sha256
        ));
    }
    for f in &p.config_files {
        md.push_str(&format!(
            " {} config `{}` (sha256 `{}`).",
            f.role,
            f.path.display(),
            &f.sha256[..f.sha256.len().min(16)]
        ));
    }
    if let Some(m) = p.oracle.mark() {
        md.push_str(&format!(
            " **Analysis run, {m}: not the agent's own scores.**"
        ));
    }
    md.push_str("\n\n");
    md
}

fn find(results: &[SettingResult], s: Setting) -> Option<&SettingResult> {
    results.iter().find(|r| r.setting == s)
}

/// The chain / object-skill flags and bound of a result.
fn flags(r: &SettingResult) -> (bool, bool, bool) {
    let f = &r.facts;
    (!f.no_chain, !f.no_object_skill, f.bound == BoundKind::Psi)
}

fn mark(on: bool) -> &'static str {
    if on {
        "✓"
    } else {
        "×"
    }
}

fn verdict(met: bool) -> &'static str {
    if met {
        "**met**"
    } else {
        "**missed**"
    }
}

/// The report's markdown.
pub fn markdown(info: &SweepInfo, results: &[SettingResult]) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# SFCo-Nav on {}\n", info.split);
    let _ = writeln!(
        md,
        "{} episodes, planner `{}`, seed {}, {} simulated robots, {} build, {} settings in {:.1} s.\n",
        info.episodes,
        info.planner,
        info.seed,
        info.robots,
        info.build,
        results.len(),
        info.wall_s
    );
    let _ = writeln!(md, "Reproduce with:\n\n```\n{}\n```\n", info.command);
    md.push_str(&made_with(results));
    let _ = writeln!(
        md,
        "Per setting: `<setting>/summary.json` (all figures), `results.json` (official \
         format), `episodes.jsonl`. Tokens and times are per episode. The paper's rows use \
         GPT-4o and a real detector, so compare ratios between rows, not absolute tokens \
         or seconds.\n"
    );

    // Tables I / II.
    let (table, paper) = match info.task {
        TaskKind::R2r => ("Table I (R2R)", &PAPER_R2R),
        TaskKind::Reverie => ("Table II (REVERIE)", &PAPER_REVERIE),
    };
    let _ = writeln!(md, "## Results, layout of the paper's {table}\n");
    md.push_str(
        "| Method | TL | NE | OSR | SR | SPL | V-Tok | L-Tok | U-Tok | V-Time | L-Time | T-Time | Calls/ep |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in results {
        let s = &r.summary;
        let _ = writeln!(
            md,
            "| {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {} | {} | {} | {} | {} | {} | {:.2} |",
            method(r),
            s.tl,
            s.ne,
            s.osr,
            s.sr,
            s.spl,
            tok(s.v_tok),
            tok(s.l_tok),
            tok(s.u_tok),
            secs(s.v_time),
            secs(s.l_time),
            secs(s.t_time),
            s.planner_calls
        );
    }
    for p in paper.iter() {
        let v = &p.v;
        let _ = writeln!(
            md,
            "| *paper: {}* | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {} | {} | {} | {:.2} | {:.2} | {:.2} | |",
            p.method,
            v[0],
            v[1],
            v[2],
            v[3],
            v[4],
            tok(v[5]),
            tok(v[6]),
            tok(v[7]),
            v[8],
            v[9],
            v[10]
        );
    }
    md.push('\n');

    // Table III.
    let sweep: Vec<&SettingResult> = results.iter().filter(|r| r.setting.is_sweep()).collect();
    let full = find(results, Setting::Tau(1.0));
    if !sweep.is_empty() {
        md.push_str("## Threshold sweep, layout of the paper's Table III\n\n");
        md.push_str(
            "| Threshold | SR | OSR | SPL | U-Tok | T-Time[s] | Calls/ep | U-Tok / U-Tok(1.0) | SR - SR(1.0) | paper SR | paper U-Tok | paper U-Tok / U-Tok(1.0) |\n\
             |---|---|---|---|---|---|---|---|---|---|---|---|\n",
        );
        for r in &sweep {
            let s = &r.summary;
            let Setting::Tau(t) = r.setting else { continue };
            let (ratio, dsr) = match full {
                Some(f) if f.summary.u_tok > 0.0 => (
                    format!("{:.3}", s.u_tok / f.summary.u_tok),
                    format!("{:+.2}", s.sr - f.summary.sr),
                ),
                Some(f) => ("-".into(), format!("{:+.2}", s.sr - f.summary.sr)),
                None => ("-".into(), "-".into()),
            };
            let paper = PAPER_SWEEP.iter().find(|p| (p[0] - t).abs() < 1e-9);
            let (psr, ptok, pratio) = match paper {
                Some(p) => (
                    format!("{:.2}", p[1]),
                    tok(p[4]),
                    format!("{:.3}", p[4] / PAPER_SWEEP[0][4]),
                ),
                None => ("-".into(), "-".into(), "-".into()),
            };
            let _ = writeln!(
                md,
                "| SFCo-Nav-{t:?}{} | {:.2} | {:.2} | {:.2} | {} | {} | {:.2} | {ratio} | {dsr} | {psr} | {ptok} | {pratio} |",
                oracle_mark(r),
                s.sr,
                s.osr,
                s.spl,
                tok(s.u_tok),
                secs(s.t_time),
                s.planner_calls
            );
        }
        md.push_str("\nPlot: `tradeoff.svg` (SR and SPL against U-Tok).\n\n");
    }

    // Table IV.
    let ablations: Vec<&SettingResult> = results.iter().filter(|r| !r.setting.is_sweep()).collect();
    let reference = find(results, Setting::Tau(info.base_tau));
    if !ablations.is_empty() {
        let _ = writeln!(
            md,
            "## Ablation, layout of the paper's Table IV (tau = {:?})\n",
            info.base_tau
        );
        md.push_str(
            "| Setting | Chain Decision | Object-Skill Pair | Bound | Memory | Object-goal preset | Pacing | First-move clutter | Free space | Learned first move | World | Trigger | Captions | Detector | SR | SPL | U-Tok | T-Time[s] | Calls/ep | paper SR | paper U-Tok |\n\
             |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        );
        let mut rows: Vec<&SettingResult> = ablations.clone();
        if let Some(r) = reference {
            rows.push(r);
        }
        // The paper's order: (x x), (v x), (x v), (v v), then bound-psi.
        rows.sort_by_key(|r| {
            let (c, o, psi) = flags(r);
            (psi, o, c)
        });
        for r in rows {
            let s = &r.summary;
            let (c, o, psi) = flags(r);
            let f = &r.facts;
            let (memory, object_goal) = (f.memory, f.object_goal);
            let (pacing, clutter, free, world) = (f.pacing, f.clutter, f.free, f.world);
            let paper = PAPER_ABLATION.iter().find(|p| {
                let ours = memory
                    && object_goal
                    && pacing
                    && f.pacing_prior
                    && clutter
                    && free
                    && f.first_move
                    && world
                    && f.trigger == "learned"
                    && !f.captions
                    && f.detector == "reverie";
                p.0 == c && p.1 == o && !psi && ours
            });
            let (psr, ptok) = match paper {
                Some(p) => (format!("{:.2}", p.2), tok(p.3)),
                None => ("-".into(), "-".into()),
            };
            let _ = writeln!(
                md,
                "| `{}`{} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} (line of sight: {}) | {:.2} | {:.2} | {} | {} | {:.2} | {psr} | {ptok} |",
                r.setting.name(),
                oracle_mark(r),
                mark(c),
                mark(o),
                if psi { "psi" } else { "paper" },
                mark(memory),
                mark(object_goal),
                match (pacing, f.pacing_prior) {
                    (false, _) => mark(false),
                    (true, true) => "learned",
                    (true, false) => "fixed",
                },
                mark(clutter),
                mark(free),
                mark(f.first_move),
                mark(world),
                f.trigger,
                mark(f.captions),
                f.detector,
                f.line_of_sight,
                s.sr,
                s.spl,
                tok(s.u_tok),
                secs(s.t_time),
                s.planner_calls
            );
        }
        md.push('\n');
    }

    // The trigger.
    md.push_str("## Does the trigger see trouble?\n\n");
    md.push_str(
        "AUROC of `1 - C_t` as a predictor of \"the robot is off the route now\" (more \
         than 3 m from every viewpoint of the reference path; the simulator knows the \
         path, the edge never does), over every step after step 0. 0.5 is chance. `C_t` \
         is the trigger's: `1 - P(off the route)` of the learned model (`learned`), the \
         bridge's confidence capped by the progress term (`progress`, \
         `no-learned-trigger`), or the bridge's alone (`bridge`, `no-progress`). Each \
         `episodes.jsonl` record carries per step the viewpoint, `C_t`, whether a request \
         went out and the distance from the route, so the figure can be recomputed.\n\n",
    );
    md.push_str(
        "| Setting | Bound | Trigger | AUROC | off-route steps [%] | steps | Calls/ep |\n\
         |---|---|---|---|---|---|---|\n",
    );
    for r in results {
        let auroc = r
            .summary
            .auroc_off_route
            .map_or_else(|| "-".to_owned(), |a| format!("{a:.3}"));
        let _ = writeln!(
            md,
            "| `{}`{} | {} | {} | {auroc} | {:.1} | {} | {:.2} |",
            r.setting.name(),
            oracle_mark(r),
            if r.facts.bound == BoundKind::Psi {
                "psi"
            } else {
                "paper"
            },
            r.facts.trigger,
            r.summary.off_route_steps,
            r.summary.trace_steps,
            r.summary.planner_calls
        );
    }
    md.push('\n');

    // Performance.
    md.push_str("## Performance, measured in the same run\n\n");
    md.push_str(
        "Edge step: the step's last input (detections or candidates) in -> action out \
         (bridge and navigator included); input wait: the step's first input in -> its last \
         in (the simulator sends candidates after detections). Both over \
         the steps that did not wait for a plan (`-`: every step waited, as at tau 1.0 under \
         the `wait` policy). Trigger round trip: plan request edge -> \
         cloud -> edge. Episodes/s: the whole stack over the setting's episodes.\n\n",
    );
    md.push_str(
        "| Setting | edge step p50 [us] | edge step p99 [us] | input wait p50 [us] | input wait p99 [us] | trigger RTT p50 [ms] | trigger RTT p99 [ms] | episodes/s | run wall [s] | timed out | fallbacks/ep |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in results {
        // No samples (every step waited for a plan, as at tau 1.0): no figure.
        let (p, run) = (&r.perf, &r.perf.run);
        let fig = |x: f64, samples: usize, digits: usize| {
            if samples != 0 {
                format!("{x:.digits$}")
            } else {
                "-".to_owned()
            }
        };
        let _ = writeln!(
            md,
            "| `{}`{} | {} | {} | {} | {} | {} | {} | {:.1} | {:.2} | {:.0} | {:.3} |",
            r.setting.name(),
            oracle_mark(r),
            fig(run.edge_step_us_p50, p.edge_step_samples, 0),
            fig(run.edge_step_us_p99, p.edge_step_samples, 0),
            fig(run.edge_input_wait_us_p50, p.edge_step_samples, 0),
            fig(run.edge_input_wait_us_p99, p.edge_step_samples, 0),
            fig(run.trigger_rtt_ms_p50, p.trigger_rtt_samples, 3),
            fig(run.trigger_rtt_ms_p99, p.trigger_rtt_samples, 3),
            run.episodes_per_s,
            run.run_wall_s,
            run.timed_out as f64,
            r.summary.fallbacks
        );
    }
    md.push('\n');

    // Targets.
    md.push_str("## Targets\n\n");
    let tau085 = find(results, Setting::Tau(0.85));
    match (full, tau085) {
        (Some(f), Some(t)) => {
            let ratio = if f.summary.u_tok > 0.0 {
                t.summary.u_tok / f.summary.u_tok
            } else {
                f64::INFINITY
            };
            let dsr = t.summary.sr - f.summary.sr;
            let _ = writeln!(
                md,
                "- U-Tok at tau 0.85 <= {TARGET_UTOK_RATIO} x U-Tok at tau 1.0: {} / {} = {ratio:.3} -> {}",
                tok(t.summary.u_tok),
                tok(f.summary.u_tok),
                verdict(ratio <= TARGET_UTOK_RATIO)
            );
            let _ = writeln!(
                md,
                "- SR at tau 0.85 within {TARGET_SR_POINTS} points of tau 1.0: {:.2} vs {:.2} ({dsr:+.2}) -> {}",
                t.summary.sr,
                f.summary.sr,
                verdict(dsr >= -TARGET_SR_POINTS)
            );
        }
        _ => md.push_str(
            "- U-Tok / SR at tau 0.85 vs 1.0: not measured (the sweep needs both 1.0 and 0.85)\n",
        ),
    }
    let worst = |k: fn(&RunFigures) -> f64| {
        results
            .iter()
            .map(|r| k(&r.perf.run))
            .fold(0.0_f64, f64::max)
    };
    let step = worst(|f| f.edge_step_us_p99);
    let _ = writeln!(
        md,
        "- edge step p99 <= {TARGET_EDGE_STEP_P99_US} us (worst setting): {step:.0} us -> {}",
        verdict(step <= TARGET_EDGE_STEP_P99_US)
    );
    let rtt = worst(|f| f.trigger_rtt_ms_p99);
    let _ = writeln!(
        md,
        "- trigger round trip p99 <= {TARGET_TRIGGER_RTT_P99_MS} ms (worst setting): {rtt:.3} ms -> {}",
        verdict(rtt <= TARGET_TRIGGER_RTT_P99_MS)
    );
    let slowest = worst(|f| f.run_wall_s);
    let eps = info.episodes.max(1) as f64;
    let _ = writeln!(
        md,
        "- whole split through the full stack <= {TARGET_SPLIT_WALL_S} s: slowest setting {slowest:.2} s for {} episodes ({:.1} episodes/s; {:.1} s per 1,021 episodes) -> {}",
        info.episodes,
        eps / slowest.max(1e-9),
        1021.0 * slowest / eps,
        verdict(1021.0 * slowest / eps <= TARGET_SPLIT_WALL_S)
    );
    let _ = writeln!(
        md,
        "\nBuild: {} (debug figures are not representative of latency).",
        info.build
    );
    md
}

/// SR and SPL against U-Tok, one point per threshold (ablations as crosses).
pub fn tradeoff_svg(info: &SweepInfo, results: &[SettingResult]) -> Result<String> {
    use plotters::prelude::*;
    let mut sweep: Vec<(f64, &SettingResult)> = results
        .iter()
        .filter_map(|r| match r.setting {
            Setting::Tau(t) => Some((t, r)),
            _ => None,
        })
        .collect();
    sweep.sort_by(|a, b| a.1.summary.u_tok.total_cmp(&b.1.summary.u_tok));
    let others: Vec<&SettingResult> = results.iter().filter(|r| !r.setting.is_sweep()).collect();
    let toks: Vec<f64> = results.iter().map(|r| r.summary.u_tok).collect();
    let (mut x0, mut x1) = toks
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    if !x0.is_finite() {
        (x0, x1) = (0.0, 1.0);
    }
    let pad = ((x1 - x0) * 0.1).max(x1.abs() * 0.05).max(1.0);
    let (x0, x1) = ((x0 - pad).max(0.0), x1 + pad);
    let y1 = results
        .iter()
        .map(|r| r.summary.sr.max(r.summary.spl))
        .fold(0.0_f64, f64::max);
    let y1 = (y1 + 10.0).clamp(10.0, 100.0);

    let mut svg = String::new();
    {
        let e = |e: DrawingAreaErrorKind<_>| anyhow!("tradeoff plot: {e}");
        let root = SVGBackend::with_string(&mut svg, (900, 560)).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "{}: SR and SPL against U-Tok ({} episodes, planner {})",
                    info.split, info.episodes, info.planner
                ),
                ("sans-serif", 20),
            )
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(55)
            .build_cartesian_2d(x0..x1, 0.0..y1)
            .map_err(|e| anyhow!("tradeoff plot: {e}"))?;
        chart
            .configure_mesh()
            .x_desc("U-Tok per episode")
            .y_desc("percent")
            .draw()
            .map_err(|e| anyhow!("tradeoff plot: {e}"))?;
        let series = [("SR", BLUE, true), ("SPL", RED, false)];
        // Labels are placed after every marker is drawn, all together, so that none
        // lands on another label or on a marker (see `place_labels`).
        let mut pending: Vec<((f64, f64), String)> = Vec::new();
        for (label, color, is_sr) in series {
            let pts: Vec<(f64, f64)> = sweep
                .iter()
                .map(|(_, r)| {
                    let y = if is_sr { r.summary.sr } else { r.summary.spl };
                    (r.summary.u_tok, y)
                })
                .collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                .map_err(|e| anyhow!("tradeoff plot: {e}"))?
                .label(format!("{label} (threshold sweep)"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))
                .map_err(|e| anyhow!("tradeoff plot: {e}"))?;
            pending.extend(
                sweep
                    .iter()
                    .zip(&pts)
                    .map(|((t, _), &p)| (p, format!("tau {t:?}"))),
            );
            let abl: Vec<((f64, f64), String)> = others
                .iter()
                .map(|r| {
                    let y = if is_sr { r.summary.sr } else { r.summary.spl };
                    ((r.summary.u_tok, y), r.setting.name())
                })
                .collect();
            if !abl.is_empty() {
                chart
                    .draw_series(
                        abl.iter()
                            .map(|(p, _)| Cross::new(*p, 5, color.stroke_width(2))),
                    )
                    .map_err(|e| anyhow!("tradeoff plot: {e}"))?
                    .label(format!("{label} (ablations)"))
                    .legend(move |(x, y)| Cross::new((x + 10, y), 5, color.stroke_width(2)));
                pending.extend(abl);
            }
        }
        let anchors: Vec<(f64, f64)> = pending
            .iter()
            .map(|(p, _)| {
                let (x, y) = chart.backend_coord(p);
                (f64::from(x), f64::from(y))
            })
            .collect();
        let (xr, yr) = chart.plotting_area().get_pixel_range();
        let area = LabelBox {
            x: f64::from(xr.start),
            y: f64::from(yr.start),
            w: f64::from(xr.end - xr.start),
            h: f64::from(yr.end - yr.start),
        };
        let texts: Vec<&str> = pending.iter().map(|(_, s)| s.as_str()).collect();
        let boxes = place_labels(&anchors, &texts, area);
        for ((&(ax, ay), text), b) in anchors.iter().zip(&texts).zip(&boxes) {
            // A leader line when the label had to move away from its marker.
            let (cx, cy) = (b.x + b.w / 2.0, b.y + b.h / 2.0);
            if (cx - ax).hypot(cy - ay) > b.w / 2.0 + LABEL_GAP_PX * 3.0 {
                // The point of the box nearest to the marker.
                let near = (ax.clamp(b.x, b.x + b.w), ay.clamp(b.y, b.y + b.h));
                root.draw(&PathElement::new(
                    vec![(ax as i32, ay as i32), (near.0 as i32, near.1 as i32)],
                    BLACK.mix(0.4),
                ))
                .map_err(e)?;
            }
            root.draw(&Text::new(
                text.to_string(),
                (b.x.round() as i32, b.y.round() as i32),
                ("sans-serif", LABEL_FONT_PX).into_font(),
            ))
            .map_err(e)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| anyhow!("tradeoff plot: {e}"))?;
        root.present().map_err(e)?;
    }
    Ok(svg)
}

/// Font size of the point labels of `tradeoff.svg`, pixels.
const LABEL_FONT_PX: u32 = 12;
/// Gap between a marker and its label, pixels.
const LABEL_GAP_PX: f64 = 6.0;
/// Half size of the box a marker takes, pixels.
const MARKER_HALF_PX: f64 = 5.0;

/// A box in pixels: top-left corner and size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelBox {
    pub x: f64,
    pub y: f64,
    pub w: f64,
    pub h: f64,
}

impl LabelBox {
    pub fn overlap(&self, o: &LabelBox) -> f64 {
        let w = (self.x + self.w).min(o.x + o.w) - self.x.max(o.x);
        let h = (self.y + self.h).min(o.y + o.h) - self.y.max(o.y);
        if w > 0.0 && h > 0.0 {
            w * h
        } else {
            0.0
        }
    }

    fn outside(&self, area: &LabelBox) -> f64 {
        let inside = self.x >= area.x
            && self.y >= area.y
            && self.x + self.w <= area.x + area.w
            && self.y + self.h <= area.y + area.h;
        if inside {
            0.0
        } else {
            (self.w * self.h - self.overlap(area)).max(f64::MIN_POSITIVE)
        }
    }
}

/// The box a label of `text` takes at the font size of the plot (an estimate: sans-serif
/// characters average about 0.6 em).
pub fn label_size(text: &str) -> (f64, f64) {
    let em = f64::from(LABEL_FONT_PX);
    (0.6 * em * text.chars().count() as f64, em + 2.0)
}

/// Places one label per anchor (marker centre, pixels) so that no label covers another
/// label or any marker and each stays inside `area`: the first free spot among those
/// around its marker (right, left, above, below, the diagonals, then the same further
/// out), earlier labels first. When no spot is free the least covered one is taken.
pub fn place_labels(anchors: &[(f64, f64)], texts: &[&str], area: LabelBox) -> Vec<LabelBox> {
    let markers: Vec<LabelBox> = anchors
        .iter()
        .map(|&(x, y)| LabelBox {
            x: x - MARKER_HALF_PX,
            y: y - MARKER_HALF_PX,
            w: 2.0 * MARKER_HALF_PX,
            h: 2.0 * MARKER_HALF_PX,
        })
        .collect();
    let mut placed: Vec<LabelBox> = Vec::with_capacity(anchors.len());
    for (&(ax, ay), text) in anchors.iter().zip(texts) {
        let (w, h) = label_size(text);
        let g = LABEL_GAP_PX + MARKER_HALF_PX;
        let mut spots = Vec::new();
        for ring in 0..8 {
            let d = f64::from(ring) * (h + 2.0);
            spots.extend([
                (ax + g + d, ay - h / 2.0),
                (ax - g - d - w, ay - h / 2.0),
                (ax - w / 2.0, ay - g - d - h),
                (ax - w / 2.0, ay + g + d),
                (ax + g + d, ay - g - d - h),
                (ax + g + d, ay + g + d),
                (ax - g - d - w, ay - g - d - h),
                (ax - g - d - w, ay + g + d),
            ]);
        }
        let cost = |b: &LabelBox| {
            let on_labels: f64 = placed.iter().map(|p| p.overlap(b)).sum();
            let on_markers: f64 = markers.iter().map(|m| m.overlap(b)).sum();
            on_labels + on_markers + b.outside(&area)
        };
        let boxes = spots.into_iter().map(|(x, y)| LabelBox { x, y, w, h });
        let mut best: Option<(f64, LabelBox)> = None;
        for b in boxes {
            let c = cost(&b);
            if c == 0.0 {
                best = Some((c, b));
                break;
            }
            if best.is_none_or(|(bc, _)| c < bc) {
                best = Some((c, b));
            }
        }
        if let Some((_, b)) = best {
            placed.push(b);
        }
    }
    placed
}

/// Writes `report.md` and `tradeoff.svg` into `out`; returns their paths.
pub fn write_all(out: &Path, info: &SweepInfo, results: &[SettingResult]) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).with_context(|| format!("create {}", out.display()))?;
    let report = out.join("report.md");
    std::fs::write(&report, markdown(info, results))
        .with_context(|| format!("write {}", report.display()))?;
    let plot = out.join("tradeoff.svg");
    std::fs::write(&plot, tradeoff_svg(info, results)?)
        .with_context(|| format!("write {}", plot.display()))?;
    Ok(vec![report, plot])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::Summary;

    fn result(setting: Setting, sr: f64, u_tok: f64, step_p99: f64) -> SettingResult {
        let mut core = sfco_edge::episode::CoreConfig::default();
        setting.apply_core(&mut core);
        let perf = crate::sweep::Performance {
            run: RunFigures {
                edge_step_us_p99: step_p99,
                trigger_rtt_ms_p99: 1.5,
                run_wall_s: 2.0,
                ..RunFigures::default()
            },
            edge_step_samples: 100,
            trigger_rtt_samples: 10,
            ..Default::default()
        };
        SettingResult {
            setting,
            summary: Summary {
                episodes: 10,
                sr,
                spl: sr * 0.8,
                u_tok,
                l_tok: u_tok,
                planner_calls: u_tok / 700.0,
                ..Summary::default()
            },
            facts: crate::sweep::SettingFacts::from_core(&core, 4, "rules".into()),
            perf,
            provenance: crate::provenance::Provenance::of(
                &crate::config::SimConfig::default(),
                None,
            ),
        }
    }

    fn info() -> SweepInfo {
        SweepInfo {
            split: "r2r_val_seen".into(),
            episodes: 10,
            planner: "rules".into(),
            base_tau: 0.85,
            command: "sfco-sim eval --split r2r_val_seen --sweep 1.0,0.85".into(),
            build: "debug",
            ..SweepInfo::default()
        }
    }

    #[test]
    fn an_oracle_run_is_marked_in_every_table_and_the_header_says_how_it_was_made() {
        let mut results = vec![
            result(Setting::Tau(1.0), 40.0, 10_000.0, 80.0),
            result(Setting::Tau(0.85), 38.0, 4_000.0, 90.0),
            result(Setting::NoChain, 30.0, 6_000.0, 70.0),
        ];
        let md = markdown(&info(), &results);
        assert!(!md.contains("oracle"), "{md}");
        assert!(md.contains("Made with: robot `ideal`; detector `reverie` (line of sight seen"));
        for r in &mut results {
            r.provenance.oracle.moves = 2;
        }
        let md = markdown(&info(), &results);
        assert!(
            md.contains("**Analysis run, oracle: first 2 moves led"),
            "{md}"
        );
        // Every row of every table that names a setting carries the mark.
        let rows: Vec<&str> = md
            .lines()
            .filter(|l| l.starts_with("| SF") || l.starts_with("| `"))
            .collect();
        assert!(rows.len() >= 3 + 2 + 2, "{md}");
        for row in rows {
            assert!(
                row.contains("[oracle: first 2 moves led]"),
                "unmarked: {row}"
            );
        }
    }

    #[test]
    fn the_report_has_every_setting_and_judges_the_targets() {
        let results = vec![
            result(Setting::Tau(1.0), 40.0, 10_000.0, 80.0),
            result(Setting::Tau(0.85), 38.0, 4_000.0, 90.0),
            result(Setting::NoChain, 30.0, 6_000.0, 70.0),
            result(Setting::BoundPsi, 39.0, 3_000.0, 150.0),
        ];
        let md = markdown(&info(), &results);
        for needle in [
            "`tau-1.0`",
            "`tau-0.85`",
            "`no-chain`",
            "`bound-psi`",
            "| SFCo-Nav-0.85 | 38.00 |",
            "| 0.400 | -2.00 |",
            "paper: SF-Nav (GPT-4o)",
            "Table III",
            "Table IV",
            // 4000 / 10000 = 0.4 <= 0.5, SR -2 within 3 points, worst step p99 150 > 100.
            "= 0.400 -> **met**",
            "(-2.00) -> **met**",
            "150 us -> **missed**",
        ] {
            assert!(md.contains(needle), "{needle:?} missing from\n{md}");
        }
        // The ablation table lists (v x)... in the paper's order: no-chain (x v) before
        // the full system (v v), bound-psi last.
        let table4 = &md[md.find("Table IV").unwrap()..];
        let nc = table4.find("`no-chain`").unwrap();
        let full = table4.find("`tau-0.85`").unwrap();
        let psi = table4.find("`bound-psi`").unwrap();
        assert!(nc < full && full < psi);

        // Tokens above 0.5 x fail the target.
        let results = vec![
            result(Setting::Tau(1.0), 40.0, 10_000.0, 80.0),
            result(Setting::Tau(0.85), 30.0, 6_000.0, 90.0),
        ];
        let md = markdown(&info(), &results);
        assert!(md.contains("= 0.600 -> **missed**"), "{md}");
        assert!(md.contains("(-10.00) -> **missed**"), "{md}");
        assert!(!md.contains("Table IV"));
    }

    #[test]
    fn the_plot_is_an_svg_with_a_point_per_threshold() {
        let results = vec![
            result(Setting::Tau(1.0), 40.0, 10_000.0, 80.0),
            result(Setting::Tau(0.6), 35.0, 5_000.0, 80.0),
            result(Setting::Tau(0.4), 30.0, 4_000.0, 80.0),
            result(Setting::NoObjectSkill, 33.0, 7_000.0, 80.0),
        ];
        let svg = tradeoff_svg(&info(), &results).unwrap();
        assert!(svg.starts_with("<svg") || svg.contains("<svg"), "{svg}");
        assert!(svg.trim_end().ends_with("</svg>"));
        // Two series (SR and SPL) x three thresholds.
        assert_eq!(svg.matches("<circle").count(), 6, "{svg}");
        for label in [
            "tau 1.0",
            "tau 0.6",
            "tau 0.4",
            "no-object-skill",
            "U-Tok per episode",
        ] {
            assert!(svg.contains(label), "{label} missing");
        }
        // An empty sweep still gives a valid (empty) chart, not an error.
        let svg = tradeoff_svg(&info(), &[]).unwrap();
        assert!(svg.contains("</svg>"));
    }

    fn no_overlaps(boxes: &[LabelBox]) {
        for (i, a) in boxes.iter().enumerate() {
            for b in &boxes[i + 1..] {
                assert_eq!(a.overlap(b), 0.0, "{a:?} overlaps {b:?}");
            }
        }
    }

    #[test]
    fn labels_of_coinciding_points_are_placed_apart_off_the_markers() {
        let area = LabelBox {
            x: 0.0,
            y: 0.0,
            w: 800.0,
            h: 500.0,
        };
        // Four markers on almost one spot (tau 1.0 and bound-psi, SR and SPL close), one
        // near the right edge.
        let anchors = [
            (400.0, 200.0),
            (401.0, 201.0),
            (400.0, 212.0),
            (402.0, 213.0),
            (795.0, 100.0),
        ];
        let texts = ["tau 1.0", "bound-psi", "tau 1.0", "bound-psi", "tau 0.4"];
        let boxes = place_labels(&anchors, &texts, area);
        assert_eq!(boxes.len(), anchors.len());
        no_overlaps(&boxes);
        for b in &boxes {
            assert_eq!(b.outside(&area), 0.0, "{b:?} leaves the plot");
            for &(x, y) in &anchors {
                let m = LabelBox {
                    x: x - MARKER_HALF_PX,
                    y: y - MARKER_HALF_PX,
                    w: 2.0 * MARKER_HALF_PX,
                    h: 2.0 * MARKER_HALF_PX,
                };
                assert_eq!(b.overlap(&m), 0.0, "{b:?} covers the marker at {x},{y}");
            }
        }
        // A label with room stays right next to its marker.
        assert!(boxes[0].x > 400.0 && boxes[0].x < 420.0, "{:?}", boxes[0]);
        // The one at the right edge goes to the left of its marker.
        assert!(boxes[4].x + boxes[4].w < 795.0, "{:?}", boxes[4]);
    }

    /// The `(x, y, text)` of every `<text>` element of an SVG.
    fn svg_texts(svg: &str) -> Vec<(f64, f64, String)> {
        let attr = |tag: &str, name: &str| -> Option<f64> {
            let at = tag.find(&format!(" {name}=\""))? + name.len() + 3;
            tag[at..].split('"').next()?.parse().ok()
        };
        svg.split("<text")
            .skip(1)
            .filter_map(|t| {
                let (tag, rest) = t.split_once('>')?;
                let text = rest.split("</text>").next()?.trim().to_owned();
                Some((attr(tag, "x")?, attr(tag, "y")?, text))
            })
            .collect()
    }

    #[test]
    fn the_plot_draws_coinciding_labels_apart() {
        // The case of the issue: tau 1.0 and bound-psi at the same U-Tok and SR.
        let results = vec![
            result(Setting::Tau(1.0), 40.0, 10_000.0, 80.0),
            result(Setting::Tau(0.85), 38.0, 4_000.0, 80.0),
            result(Setting::BoundPsi, 40.0, 10_000.0, 80.0),
        ];
        let svg = tradeoff_svg(&info(), &results).unwrap();
        let labels: Vec<(f64, f64, String)> = svg_texts(&svg)
            .into_iter()
            .filter(|(_, _, t)| t.starts_with("tau ") || t == "bound-psi")
            .collect();
        assert_eq!(labels.len(), 6, "{labels:?}");
        let boxes: Vec<LabelBox> = labels
            .iter()
            .map(|(x, y, t)| {
                let (w, h) = label_size(t);
                LabelBox { x: *x, y: *y, w, h }
            })
            .collect();
        no_overlaps(&boxes);
    }
}
