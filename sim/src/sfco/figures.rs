//! The system figures of a run of the full stack (`summary.json`'s fields).

use super::RunOutput;
use crate::drive::Driven;
use sfco_cloud::service::ServeStats;
use sfco_shared::msg::EpisodeReport;

/// The system figures of one run of the full stack, as `summary.json` fields.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RunFigures {
    /// Wall time of the run, seconds.
    pub run_wall_s: f64,
    pub episodes_per_s: f64,
    /// Episodes where the edge stopped answering.
    pub timed_out: usize,
    /// Actions the simulator refused, over all episodes.
    pub invalid_actions: u32,
    /// Edge step latency (the step's last input in -> action out), microseconds; 0
    /// without samples.
    pub edge_step_us_p50: f64,
    pub edge_step_us_p99: f64,
    /// The edge's wait for a step's inputs (first of detections and candidates in -> the
    /// other in), microseconds; 0 without samples.
    pub edge_input_wait_us_p50: f64,
    pub edge_input_wait_us_p99: f64,
    /// The decision alone (bridge, trigger rule, navigator; no decoding or publishing)
    /// of the steps in `edge_step_us_*`, microseconds, as the in-process edges measured
    /// it (the slowest edge's percentile); 0 with an external edge.
    pub edge_decide_us_p50: f64,
    pub edge_decide_us_p99: f64,
    /// Steps the in-process edges acted on while a plan request was in flight, and the
    /// edge step's p99 over them and over the others (the slowest edge's), microseconds;
    /// 0 with an external edge.
    pub edge_steps_in_flight: u64,
    pub edge_step_us_p99_in_flight: f64,
    pub edge_step_us_p99_idle: f64,
    /// The simulator's view of the edge step (its last input published -> the action
    /// received; with the edge in its own process this crosses Zenoh twice),
    /// microseconds; 0 without samples.
    pub sim_action_rtt_us_p50: f64,
    pub sim_action_rtt_us_p99: f64,
    /// Plan request round trip edge -> cloud -> edge, milliseconds; 0 without samples.
    pub trigger_rtt_ms_p50: f64,
    pub trigger_rtt_ms_p99: f64,
    pub rejected_detections_per_episode: f64,
    /// Candidates the edge dropped as invalid, over all episodes.
    pub rejected_candidates: u64,
    /// Plan replies dropped because their request was no longer pending, over all
    /// episodes.
    pub stale_replies: u64,
    /// The moves by outcome over all episodes, as the edges' closed loop counted them
    /// (all 0 for the ideal robot, which speaks robot protocol 6).
    pub moves: sfco_shared::msg::MoveCounts,
    /// The embedded cloud's totals (absent with an external cloud).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cloud: Option<ServeStats>,
}

/// The run's system figures.
pub fn describe(out: &RunOutput) -> RunFigures {
    let n = out.driven.len().max(1) as f64;
    // Every per-step sample of one kind over the run's episodes, as f64.
    let samples = |f: fn(&Driven) -> &[u32]| -> Vec<f64> {
        (out.driven.iter())
            .flat_map(|(_, d)| f(d).iter().map(|&u| f64::from(u)))
            .collect()
    };
    let steps_us = samples(|d| &d.report.step_us);
    let waits_us = samples(|d| &d.report.input_wait_us);
    let action_rtt_us = samples(|d| &d.action_rtt_us);
    let rtt_ms: Vec<f64> = (out.driven.iter())
        .flat_map(|(_, d)| d.report.trigger_rtt_ms.iter().map(|&m| f64::from(m)))
        .collect();
    let rejected: u32 = out
        .driven
        .iter()
        .map(|(_, d)| d.report.rejected_detections)
        .sum();
    let total = |f: fn(&EpisodeReport) -> u32| -> u64 {
        out.driven
            .iter()
            .map(|(_, d)| u64::from(f(&d.report)))
            .sum()
    };
    use sfco_cloud::service::percentile;
    let worst_edge = |f: fn(&sfco_edge::app::EdgeStats) -> u32| -> f64 {
        out.edges
            .iter()
            .map(|e| f64::from(f(e)))
            .fold(0.0, f64::max)
    };
    RunFigures {
        run_wall_s: out.wall_s,
        episodes_per_s: out.driven.len() as f64 / out.wall_s.max(1e-9),
        timed_out: out.driven.iter().filter(|(_, d)| d.timed_out).count(),
        invalid_actions: out.driven.iter().map(|(_, d)| d.invalid_actions).sum(),
        edge_step_us_p50: percentile(&steps_us, 50.0),
        edge_step_us_p99: percentile(&steps_us, 99.0),
        edge_input_wait_us_p50: percentile(&waits_us, 50.0),
        edge_input_wait_us_p99: percentile(&waits_us, 99.0),
        edge_decide_us_p50: worst_edge(|e| e.decide_us_p50),
        edge_decide_us_p99: worst_edge(|e| e.decide_us_p99),
        edge_steps_in_flight: out.edges.iter().map(|e| u64::from(e.steps_in_flight)).sum(),
        edge_step_us_p99_in_flight: worst_edge(|e| e.step_us_p99_in_flight),
        edge_step_us_p99_idle: worst_edge(|e| e.step_us_p99_idle),
        sim_action_rtt_us_p50: percentile(&action_rtt_us, 50.0),
        sim_action_rtt_us_p99: percentile(&action_rtt_us, 99.0),
        trigger_rtt_ms_p50: percentile(&rtt_ms, 50.0),
        trigger_rtt_ms_p99: percentile(&rtt_ms, 99.0),
        rejected_detections_per_episode: f64::from(rejected) / n,
        rejected_candidates: total(|r| r.rejected_candidates),
        stale_replies: total(|r| r.stale_replies),
        moves: out.driven.iter().fold(Default::default(), |mut t, (_, d)| {
            let m = d.report.moves;
            t.arrived += m.arrived;
            t.aborted += m.aborted;
            t.timed_out += m.timed_out;
            t.retried += m.retried;
            t.rechosen += m.rechosen;
            t
        }),
        cloud: out.cloud.clone(),
    }
}
