//! What the edge puts on `/diagnostics` once a second in `--ros2` mode: one
//! `diagnostic_msgs/DiagnosticStatus` for the robot, whose level and message an operator
//! can act on, with the same key-value pairs as the stats queryable
//! (`sfco/robot/{robot}/stats`). Pure: the caller passes the period's figures in.
//!
//! | level | message | when |
//! |---|---|---|
//! | ERROR | `no detections for N s` | none arrived for `no_detections_s` while an episode runs |
//! | WARN | `degraded: no planner replica alive, using the local planner` | [`RobotStats::degraded`] |
//! | WARN | `N inputs rejected in the last period` | inputs dropped since the last status |
//! | OK | `planning in the cloud` | otherwise |
//!
//! The worst condition names the level; every condition that holds is in the message.

use crate::msgs::{DiagnosticStatus, Level};
use sfco_shared::stats::RobotStats;

/// The period's figures besides the stats.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Period {
    /// Inputs rejected (undecodable, invalid, wrong frame, stale) since the last status.
    pub rejected: u64,
    /// Seconds since the last detections arrived, while an episode runs (None: no
    /// episode, or none expected yet).
    pub since_detections_s: Option<f64>,
    /// ERROR after this many seconds without detections.
    pub no_detections_s: f64,
}

/// The status of `stats` over `period`; `name` is the status name (e.g.
/// `sfco_edge: robot1`).
pub fn status(name: &str, stats: &RobotStats, period: Period) -> DiagnosticStatus {
    let mut level = Level::Ok;
    let mut messages = Vec::new();
    if let Some(s) = period.since_detections_s {
        if s >= period.no_detections_s {
            level = level.max(Level::Error);
            messages.push(format!("no detections for {s:.0} s"));
        }
    }
    if stats.degraded {
        level = level.max(Level::Warn);
        messages.push("degraded: no planner replica alive, using the local planner".into());
    }
    if period.rejected > 0 {
        level = level.max(Level::Warn);
        messages.push(format!(
            "{} inputs rejected in the last period",
            period.rejected
        ));
    }
    if messages.is_empty() {
        messages.push("planning in the cloud".into());
    }
    DiagnosticStatus {
        level: level as u8,
        name: name.to_owned(),
        message: messages.join("; "),
        hardware_id: stats.robot.clone(),
        values: key_values(stats),
    }
}

/// The stats as `diagnostic_msgs/KeyValue` pairs, in the order of [`RobotStats`].
pub fn key_values(stats: &RobotStats) -> Vec<(String, String)> {
    let opt = |v: Option<String>| v.unwrap_or_default();
    [
        ("robot", stats.robot.clone()),
        ("episode", stats.episode.clone()),
        ("step", stats.step.to_string()),
        (
            "last_confidence",
            opt(stats.last_confidence.map(|c| format!("{c:.3}"))),
        ),
        ("last_action", opt(stats.last_action.clone())),
        ("degraded", stats.degraded.to_string()),
        ("planner_calls", stats.planner_calls.to_string()),
        ("fallbacks", stats.fallbacks.to_string()),
        ("episodes", stats.episodes.to_string()),
        ("steps", stats.steps.to_string()),
        ("bad_messages", stats.bad_messages.to_string()),
        ("stale_replies", stats.stale_replies.to_string()),
        ("step_ms_p50", format!("{:.3}", stats.step_ms_p50)),
        ("step_ms_p99", format!("{:.3}", stats.step_ms_p99)),
        ("plan_rtt_ms_p50", format!("{:.3}", stats.plan_rtt_ms_p50)),
        ("plan_rtt_ms_p99", format!("{:.3}", stats.plan_rtt_ms_p99)),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v))
    .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn period(rejected: u64, since: Option<f64>) -> Period {
        Period {
            rejected,
            since_detections_s: since,
            no_detections_s: 5.0,
        }
    }

    #[test]
    fn levels_follow_the_worst_condition() {
        let mut stats = RobotStats {
            robot: "robot1".into(),
            step: 3,
            ..RobotStats::default()
        };
        let ok = status("sfco_edge: robot1", &stats, period(0, Some(1.0)));
        assert_eq!(
            (ok.level, ok.message.as_str()),
            (0, "planning in the cloud")
        );
        assert_eq!(ok.hardware_id, "robot1");
        assert!(ok.values.contains(&("step".into(), "3".into())));

        stats.degraded = true;
        let warn = status("n", &stats, period(0, None));
        assert_eq!(warn.level, Level::Warn as u8);
        assert!(warn.message.starts_with("degraded"), "{}", warn.message);

        stats.degraded = false;
        let rejected = status("n", &stats, period(4, None));
        assert_eq!(rejected.level, 1);
        assert_eq!(rejected.message, "4 inputs rejected in the last period");

        stats.degraded = true;
        let error = status("n", &stats, period(2, Some(7.4)));
        assert_eq!(error.level, Level::Error as u8);
        assert_eq!(
            error.message,
            "no detections for 7 s; degraded: no planner replica alive, using the local \
             planner; 2 inputs rejected in the last period"
        );
    }

    #[test]
    fn no_detections_is_an_error_from_the_threshold_on_and_only_while_an_episode_runs() {
        let stats = RobotStats::default();
        let at = |since: Option<f64>| status("n", &stats, period(0, since));
        let below = at(Some(4.99));
        assert_eq!(
            (below.level, below.message.as_str()),
            (Level::Ok as u8, "planning in the cloud")
        );
        let error = at(Some(5.0));
        assert_eq!(error.level, Level::Error as u8);
        assert_eq!(error.message, "no detections for 5 s");
        assert_eq!(at(Some(3600.0)).message, "no detections for 3600 s");
        // No episode running (or none expected yet): never an error, however long.
        assert_eq!(at(None).level, Level::Ok as u8);
        // The threshold is the caller's.
        let longer = Period {
            no_detections_s: 30.0,
            ..period(0, Some(29.0))
        };
        assert_eq!(status("n", &stats, longer).level, Level::Ok as u8);
    }

    #[test]
    fn the_pairs_are_the_stats_queryables_fields() {
        let pairs = key_values(&RobotStats::default());
        let keys: Vec<&str> = pairs.iter().map(|(k, _)| k.as_str()).collect();
        let json = serde_json::to_value(RobotStats::default()).unwrap();
        let fields: Vec<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        let mut sorted = keys.clone();
        sorted.sort_unstable();
        let mut want = fields.clone();
        want.sort_unstable();
        assert_eq!(sorted, want, "every stats field, once");
    }
}
