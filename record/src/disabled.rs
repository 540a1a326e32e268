//! The recorder when this crate is built without its `rerun` feature (the robot's default
//! build: no Rerun SDK, and with it no gRPC or HTTP stack, is linked).
//!
//! A run without recording flags behaves exactly as with the feature; a run that asks for
//! a recording (`--rrd`, `--rrd-dir`, `--rerun`) fails at start-up with the build command
//! that enables it. [`Recorder`] cannot be constructed, so every call site's
//! `Option<Recorder>` is always `None`.

use crate::settings::{RecordArgs, RecorderConfig};
use sfco_shared::graph::PerceivedGraph;
use sfco_shared::msg::{Plan, PlanRequest, Subgoal, Task, Telemetry};
use sfco_shared::trace::{DecisionTrace, PlanSource};
use std::convert::Infallible;

/// No recorder: an edge without the `rerun` feature records nothing.
#[derive(Clone)]
pub struct Recorder {
    never: Infallible,
}

impl Recorder {
    /// `Ok(None)` when no recording is asked for; an error naming the build that records
    /// otherwise.
    pub fn open(args: &RecordArgs, cfg: &RecorderConfig) -> anyhow::Result<Option<Recorder>> {
        cfg.validate()?;
        if args.is_on() {
            anyhow::bail!(
                "this sfco-edge was built without Rerun recording; build it with \
                 `cargo build --release -p sfco-edge --features rerun`"
            );
        }
        Ok(None)
    }

    pub fn records(&self, _episode: &str) -> bool {
        match self.never {}
    }

    pub fn finish_run(&self) {
        match self.never {}
    }

    pub fn log_task(&self, _task: &Task) {
        match self.never {}
    }

    pub fn log_request(&self, _req: &PlanRequest) {
        match self.never {}
    }

    pub fn log_step(
        &self,
        _tel: &Telemetry,
        _tau: f64,
        _graph: &PerceivedGraph,
        _imagined: Option<&Subgoal>,
        _trace: Option<&DecisionTrace>,
    ) {
        match self.never {}
    }

    pub fn log_plan(
        &self,
        _episode: &str,
        _step: u32,
        _plan: &Plan,
        _source: PlanSource,
        _rtt_ms: f64,
    ) {
        match self.never {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_flags_no_recorder_and_a_recording_is_a_clear_error() {
        let cfg = RecorderConfig::default();
        assert!(Recorder::open(&RecordArgs::default(), &cfg)
            .unwrap()
            .is_none());
        let args = RecordArgs {
            rrd: Some("x.rrd".into()),
            ..RecordArgs::default()
        };
        let e = Recorder::open(&args, &cfg)
            .err()
            .expect("an error")
            .to_string();
        assert!(e.contains("--features rerun"), "{e}");
    }
}
