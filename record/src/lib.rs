//! `sfco-record`: Rerun recordings of what a robot perceived, imagined and decided.
//!
//! Off by default: the shells hold an `Option<Recorder>` and only call in when it is
//! `Some`, so a run without `--rrd`/`--rrd-dir`/`--rerun` pays one branch per step and
//! nothing else (the navigator keeps no scores either).
//!
//! Where it goes: one recording for the run (`--rrd FILE`, `--rerun ADDR`), or one file
//! per episode (`--rrd-dir DIR` writes `DIR/<instr_id>.rrd`, complete once the episode is
//! over). `--rrd-episodes ID,..` records those episodes only. Either way every entity sits
//! under the episode's id (application id [`APP_ID`]), and every recording carries a
//! layout (`blueprint`) of the episode (one tab per episode when there are several):
//!
//! | entity | archetype | logged by |
//! |---|---|---|
//! | `{episode}/task` | `TextDocument` (static) | edge |
//! | `{episode}/outcome` | `TextDocument` (static, at the end) | simulator |
//! | `{episode}/events` | `TextLog`: start, left the route, end | simulator |
//! | `{episode}/world` | `ViewCoordinates` (z up, static) | simulator |
//! | `{episode}/world/nav_graph` (+ `/edges`) | `Points3D` + `LineStrips3D` (static): the episode's floor | simulator |
//! | `{episode}/world/other_floors` (+ `/edges`) | the same, the rest of the building (hidden in the layout) | simulator |
//! | `{episode}/world/start`, `world/goal`, `world/reference` | `Points3D`, `LineStrips3D` (static) | simulator |
//! | `{episode}/world/trajectory` (+ `/current`) | `LineStrips3D`, `Points3D` | simulator |
//! | `{episode}/world/agent` | `Transform3D`: the agent's pose (agent frame: x forward, y left, z up) | simulator |
//! | `{episode}/world/agent/heading` | `Arrows3D`: the heading, labelled in degrees | simulator |
//! | `{episode}/world/agent/candidates` (+ `/rays`) | `Points3D` labelled with the navigator's scores, chosen one marked | edge |
//! | `{episode}/world/left_route` | `Points3D`: where the path first left the reference by more than 3 m | simulator |
//! | `{episode}/world/objects` | `Points3D` with labels | simulator |
//! | `{episode}/route/{off_path_m,limit_m,left_at}` | `Scalars`: distance from the reference, the limit, the step it was crossed | simulator |
//! | `{episode}/graph/perceived`, `graph/imagined` | `GraphNodes` + `GraphEdges` | edge |
//! | `{episode}/bridge/{confidence,psi_a,psi_u,threshold}` | `Scalars`: the trigger's `C_t` and the bridge's terms | edge |
//! | `{episode}/bridge/alignment` | `Scalars`: the bridge's own confidence `1 - bound`, before the progress term caps it | edge |
//! | `{episode}/bridge/requests` | `Scalars`: a point at each plan request | edge |
//! | `{episode}/bridge/detail/{n,m,exponent}` | `Scalars` | edge |
//! | `{episode}/bridge/trigger` | `TextLog` | edge |
//! | `{episode}/decision` | `TextDocument`: candidates, scores, choice | edge |
//! | `{episode}/plan/{chain,reasoning}` | `TextDocument` (the chain marks the active subgoal) | edge |
//! | `{episode}/planner/{latency_ms,rtt_ms,tokens}` | `Scalars` | edge |
//! | `{episode}/cloud/{requests,latency_ms,tokens}` | `TextLog`, `Scalars` | cloud |
//!
//! Time: the `step` sequence timeline (the control step of the observation), plus the
//! SDK's automatic wall-clock `log_time`. Timeline state is per thread in rerun, so every
//! method sets `step` right before its own logs, with no `.await` in between.//!
//! The edge logs through [`Recorder`]'s `log_*` methods; the simulator logs the world
//! (`world/*`, `route/*`, `events`, `outcome`) itself over the small API here: the stream
//! of an episode ([`Recorder::stream_for`]), its 3D frame ([`Recorder::show_world`],
//! [`Recorder::frame`]), the entity paths and step timeline ([`stream`]) and the colours
//! ([`palette`]).
//!
//! Modules: [`settings`] (the flags and `[recorder]` config, always built); with the
//! `rerun` feature, the recorder (`recorder`: sinks, episodes, layouts), the edge's logs
//! (`edge_logs`), [`stream`], [`palette`], the plan table, the layout (`blueprint`) and
//! [`graphs`] (node layouts of the graph views). Without it a stub [`Recorder`] that cannot
//! be made, and asking for a recording is a clear error.

pub mod graphs;
pub mod settings;

#[cfg(feature = "rerun")]
mod blueprint;
#[cfg(feature = "rerun")]
mod edge_logs;
#[cfg(feature = "rerun")]
pub mod palette;
#[cfg(feature = "rerun")]
mod plan_table;
#[cfg(feature = "rerun")]
mod recorder;
#[cfg(feature = "rerun")]
pub mod stream;

#[cfg(not(feature = "rerun"))]
mod disabled;

#[cfg(not(feature = "rerun"))]
pub use disabled::Recorder;
#[cfg(feature = "rerun")]
pub use recorder::Recorder;
pub use settings::{RecordArgs, RecorderConfig, RecorderConfigError};
#[cfg(feature = "rerun")]
pub use stream::{entity, episode_file, open_stream, APP_ID, STEP};
