//! SFCo-Nav shared core.
//!
//! Everything the edge, the cloud and the simulator must agree on lives here and nowhere
//! else: the messages of every link ([`msg`]), the only codec ([`wire`]), every Zenoh key
//! expression ([`keys`]), label normalisation ([`labels`]), the perceived graph
//! ([`graph`]), the cleaning of candidates ([`candidates`]) and the slow-fast bridge ([`align`]).
//!
//! The crate is pure and synchronous: no zenoh, tokio or reqwest inside, and no reader
//! of the benchmark (that is the simulator's).

pub mod align;
pub mod candidates;
pub mod graph;
pub mod keys;
pub mod labels;
pub mod msg;
pub mod wire;

pub use align::{BoundKind, Bridge, BridgeReport};
pub use msg::PROTOCOL_VERSION;
