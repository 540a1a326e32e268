//! `sfco-edge`: the robot side of SFCo-Nav.
//!
//! - [`navigator`]: the fast reactive navigator (pure);
//! - [`first_move`]: the learned first move of a route (pure);
//! - [`pacing`]: the learned move budget of a route (pure);
//! - [`learned`]: what those two learned files share (embedded, checked, replaceable);
//! - [`core`]: one episode's bridge + navigator + trigger rule (pure state machine);
//! - [`client`]: plan requests to cloud replicas over Zenoh, with retries and fallback;
//! - [`app`]: the async event loop of one robot;
//! - [`config`]: the edge's configuration;
//! - [`recorder`]: Rerun recordings (`--rrd`, `--rrd-dir`, `--rerun`), off by default; the
//!   Rerun SDK is linked only with the `rerun` feature (the robot build leaves it out);
//! - [`recording`]: the recording flags and `[recorder]` config;
//! - [`ros2`]: `--ros2`, the edge as an rmw_zenoh ROS 2 node (over the `sfco-ros2` crate);
//! - [`confidence`]: `sfco-edge confidence`, the bridge math checked from outside.

pub mod app;
pub mod cli;
pub mod client;
pub mod confidence;
pub mod config;
pub mod core;
pub mod first_move;
pub mod learned;
pub mod navigator;
pub mod pacing;
#[cfg(feature = "rerun")]
pub mod recorder;
#[cfg(not(feature = "rerun"))]
#[path = "recorder_off.rs"]
pub mod recorder;
pub mod recording;
pub mod ros2;
pub mod topo;

use sfco_planner::{ObjectStats, Planner, RulesConfig, RulesPlanner};
use std::path::Path;
use std::sync::Arc;

/// The in-process `rules` planner the edge falls back to when the cloud cannot answer,
/// on the statistics file made by `sfco-sim stats` (the robot carries no benchmark) and
/// the edge config's `[fallback_rules]`.
pub fn fallback_planner(
    stats: &Path,
    cfg: &RulesConfig,
) -> Result<Arc<dyn Planner>, sfco_planner::PlanError> {
    let stats = ObjectStats::load(stats)?;
    Ok(Arc::new(RulesPlanner::new(Arc::new(stats), cfg.clone())?))
}
