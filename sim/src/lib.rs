//! `sfco-sim`: the Matterport3D nav-graph simulator and benchmark harness of SFCo-Nav.
//!
//! - [`world::World`]: the data folder and a thread-safe cache of [`scan::Scan`]s (nav
//!   graph, all-pairs shortest-path distances, object boxes, triangulated objects).
//! - [`detector`]: the detector model built on the REVERIE boxes.
//! - [`data`]: readers of the benchmark files (connectivity, boxes, R2R, REVERIE), from
//!   `sfco-benchdata`.
//! - [`episodes`]: R2R and REVERIE loaders and named splits.
//! - [`stats`]: the rules planner's object statistics from the training scans, and the
//!   file `sfco-sim stats` writes for the cloud and the robot (from `sfco-benchdata`).
//! - [`env::EpisodeSim`]: one episode: `observe` (shared `Detections`/`Candidates`, agent
//!   frame) and `apply` (shared `ActionKind`), trajectory and V-Time.
//! - [`eval`]: official-semantics metrics and the result files.
//! - [`agents`]: baseline agents (`shortest`, `stop`, `random`) and their runner.
//! - [`sfco`]: the SFCo-Nav agent: simulated robots driven over Zenoh for `sfco-edge`
//!   and `sfco-cloud` (embedded in this process, or external).
//! - [`serve`]: `sfco-sim serve`, one simulated robot for an external edge.
//! - [`route`]: where a trajectory leaves the reference path (marked in recordings).
//! - [`record_world`]: the simulator's side of a Rerun recording (the world, the route,
//!   the outcome).
//! - [`serve_ros2`]: `sfco-sim serve --ros2`, that robot as a ROS 2 node on rmw_zenoh.
//! - [`sweep`], [`report`]: `eval --sweep/--ablate`, several settings over the same
//!   episodes, and their `report.md` (the paper's tables) and `tradeoff.svg`.
//! - [`fit_first_move`], [`fit_pacing`]: `sfco-sim fit-first-move` and `fit-pacing`,
//!   the edge's learned first move and route budget, fitted on R2R training episodes by
//!   outcome through the whole stack; [`fit_trigger`]: `sfco-sim fit-trigger`, the edge's
//!   learned trigger, fitted on the steps of R2R training episodes labelled by whether
//!   the robot was off the route; [`fit`]: what they share.
//! - [`progress`]: the progress bars of the eval commands.
//! - [`provenance`]: how a run was made (robot, detector, oracle modes, config files,
//!   learned files), for every `summary.json` and `report.md`.
//! - [`cli`]: the `sfco-sim` command line.
//!
//! The core is synchronous and pure apart from reading data files; angles follow the
//! conventions of [`geom`].

pub mod agents;
pub mod cli;
pub mod config;
pub mod data;
pub mod detector;
pub mod drive;
pub mod env;
pub mod episodes;
pub mod error;
pub mod eval;
pub mod fit;
pub mod fit_first_move;
pub mod fit_pacing;
pub mod fit_trigger;
pub mod geom;
pub mod par;
pub mod progress;
pub mod provenance;
pub mod record_world;
pub mod report;
pub mod robot;
pub mod route;
pub mod scan;
pub mod serve;
pub mod serve_ros2;
pub mod sfco;
pub mod stats;
pub mod sweep;
pub mod world;

pub use config::{DetectorConfig, SimConfig, WorldConfig};
pub use env::EpisodeSim;
pub use episodes::{load_split, load_split_with, Episode, SplitSpec};
pub use error::SimError;
pub use eval::{EpisodeRecord, EpisodeScore, Summary};
pub use scan::Scan;
pub use world::World;
