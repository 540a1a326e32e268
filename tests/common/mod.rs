//! What the end-to-end tests over Zenoh share: a bound on every await, and a loopback
//! peer session (127.0.0.1, multicast scouting off).

use std::future::IntoFuture;
use std::time::Duration;
use zenoh::Session;

/// Awaits `f` for at most 60 s, else fails the test naming `what`.
pub async fn bounded<F: IntoFuture>(what: &str, f: F) -> F::Output {
    tokio::time::timeout(Duration::from_secs(60), f)
        .await
        .unwrap_or_else(|_| panic!("{what} timed out"))
}

/// A peer session on loopback, listening on `listen` and connecting to `connect`.
pub async fn peer(listen: Option<u16>, connect: &[u16]) -> Session {
    let cfg = sfco_net::loopback(listen, connect).unwrap();
    bounded("open", zenoh::open(cfg)).await.unwrap()
}
