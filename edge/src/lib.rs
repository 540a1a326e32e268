//! `sfco-edge`: the robot side of SFCo-Nav.
//!
//! - [`navigator`]: the fast reactive navigator (pure);
//! - [`first_move`]: the learned first move of a route (pure);
//! - [`pacing`]: the learned move budget of a route (pure);
//! - [`learned`]: what those two learned files share (embedded, checked, replaceable;
//!   [`navigator::Learned`] carries them into the navigator);
//! - [`episode`]: one episode's bridge + navigator + trigger rule (pure state machine);
//! - [`client`]: plan requests to cloud replicas over Zenoh, with retries and fallback;
//! - [`app`]: the async event loop of one robot;
//! - [`config`]: the edge's configuration;
//! - Rerun recordings (`--rrd`, `--rrd-dir`, `--rerun`) are `sfco-record`'s, off by
//!   default; the Rerun SDK is linked only with the `rerun` feature (the robot build
//!   leaves it out);
//! - [`ros2`]: `--ros2`, the edge as an rmw_zenoh ROS 2 node (over the `sfco-ros2` crate);
//! - [`cli`]: the command line; [`cli::confidence`] is `sfco-edge confidence`, the
//!   bridge math checked from outside.

pub mod app;
pub mod cli;
pub mod client;
pub mod config;
pub mod episode;
pub mod first_move;
#[cfg(test)]
mod fixtures;
pub mod learned;
pub mod motion;
pub mod navigator;
pub mod pacing;
pub mod places;
pub mod ros2;
pub mod scene;
pub mod topo;
pub mod trigger;

use sfco_planner::{ObjectStats, Planner, RulesConfig, RulesPlanner};
use std::path::Path;
use std::sync::Arc;

/// The in-process `rules` planner the edge falls back to when the cloud cannot answer,
/// with the edge config's `[fallback_rules]`, on the statistics the build embeds or, given
/// `stats`, on that file (made by `sfco-sim stats`; the robot carries no benchmark).
pub fn fallback_planner(
    stats: Option<&Path>,
    cfg: &RulesConfig,
) -> Result<Arc<dyn Planner>, sfco_planner::PlanError> {
    let stats = match stats {
        Some(path) => Arc::new(ObjectStats::load(path)?),
        None => ObjectStats::embedded()?,
    };
    Ok(Arc::new(RulesPlanner::new(stats, cfg.clone())?))
}
