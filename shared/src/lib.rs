//! SFCo-Nav shared core.
//!
//! Everything the edge, the cloud and the simulator must agree on lives here and nowhere
//! else: the messages of every link ([`msg`]), the only codec ([`wire`]), every Zenoh key
//! expression ([`keys`]), label normalisation ([`labels`]), the perceived graph
//! ([`graph`]), the slow-fast bridge ([`align`]) and the readers of the benchmark data
//! files ([`data`]).
//!
//! The crate is pure and synchronous: no zenoh, tokio or reqwest inside.

pub mod align;
pub mod data;
pub mod graph;
pub mod keys;
pub mod labels;
pub mod msg;
#[cfg(feature = "net")]
pub mod net;
pub mod wire;

pub use align::{BoundKind, Bridge, BridgeReport};
pub use msg::PROTOCOL_VERSION;
