//! SFCo-Nav shared core.
//!
//! Everything the edge, the cloud and the simulator must agree on lives here and nowhere
//! else: the messages of every link ([`msg`]), the only codec ([`wire`]), every Zenoh key
//! expression ([`keys`]), what a robot reports on its stats queryable ([`stats`]), the robot protocol's older layouts ([`versions`]), label normalisation ([`labels`]), the perceived graph
//! ([`graph`]), the cleaning of candidates ([`candidates`]), the slow-fast bridge ([`bridge`])
//! and what the edge decided, as the recorder draws it ([`trace`]).
//!
//! The crate is pure and synchronous: no zenoh, tokio or reqwest inside, and no reader
//! of the benchmark (that is the simulator's).

pub mod bridge;
pub mod candidates;
pub mod graph;
pub mod keys;
pub mod labels;
pub mod msg;
pub mod stats;
pub mod trace;
pub mod versions;
pub mod wire;

pub use bridge::{BoundKind, Bridge, BridgeReport};
pub use msg::{CLOUD_PROTOCOL_VERSION, ROBOT_PROTOCOL_VERSION};

/// Nearest-rank percentile `p` (0-100) of unsorted samples; 0 when empty.
pub fn percentile(samples: &[f64], p: f64) -> f64 {
    if samples.is_empty() {
        return 0.0;
    }
    let mut v = samples.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = ((p / 100.0) * v.len() as f64).ceil() as usize;
    v[rank.clamp(1, v.len()) - 1]
}
