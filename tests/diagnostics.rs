//! `/diagnostics` of `sfco-edge --ros2`, decoded by an independent implementation
//! (Python `rosbags`, through `scripts/ros2_oracle.py decode`): OK while a planner
//! replica is alive, WARN "degraded" soon after the last one is gone.

#[path = "common/ros2_edge.rs"]
mod ros2_edge;

use sfco_edge::ros2::DIAGNOSTICS;
use sfco_net as net;
use sfco_ros2::msgs::{DiagnosticArray, RosMessage};
use std::path::PathBuf;
use std::process::Command;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// One `/diagnostics` message as rosbags reads it.
fn decode(cdr: &[u8]) -> serde_json::Value {
    let hex: String = cdr.iter().map(|b| format!("{b:02x}")).collect();
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/ros2_oracle.py");
    let out = Command::new("python3")
        .arg(script)
        .args(["decode", DiagnosticArray::TYPE, &hex])
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "ros2_oracle.py decode failed (pip install rosbags; .ci/run installs it): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON from the oracle")
}

/// The next status on `/diagnostics` whose message contains `what`, within `wait`: its
/// level, message and key-value pairs as rosbags decoded them.
async fn next_status(
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    what: &str,
    wait: Duration,
) -> Option<serde_json::Value> {
    let deadline = tokio::time::Instant::now() + wait;
    loop {
        let sample = tokio::time::timeout_at(deadline, sub.recv_async())
            .await
            .ok()?
            .ok()?;
        let v = decode(&sample.payload().to_bytes());
        let status = v["status"][0].clone();
        if status["message"].as_str().is_some_and(|m| m.contains(what)) {
            return Some(status);
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn diagnostics_say_ok_with_a_cloud_and_degraded_once_it_is_gone() {
    let port = net::free_port().unwrap();
    let edge_s = zenoh::open(net::loopback(Some(port), &[]).unwrap())
        .await
        .unwrap();
    let cloud_s = zenoh::open(net::loopback(None, &[port]).unwrap())
        .await
        .unwrap();
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let stopped = |mut rx: tokio::sync::watch::Receiver<bool>| async move {
        let _ = rx.wait_for(|s| *s).await;
    };
    let (cloud_stop_tx, cloud_stop_rx) = tokio::sync::watch::channel(false);
    let rules = sfco_cloud::rules_backend(
        sfco_planner::ObjectStats::embedded().unwrap(),
        Default::default(),
    )
    .unwrap();
    let cloud = tokio::spawn(sfco_cloud::service::serve(
        cloud_s.clone(),
        sfco_cloud::service::ServiceConfig {
            replica: "diag-test".into(),
            ..Default::default()
        },
        Arc::new(rules),
        stopped(cloud_stop_rx),
    ));
    let client = Arc::new(
        sfco_edge::client::PlanClient::new(edge_s.clone(), Default::default(), None)
            .await
            .unwrap(),
    );
    assert!(client.wait_for_replicas(1, Duration::from_secs(10)).await);
    let cfg = ros2_edge::config();
    let key = sfco_ros2::keys::topic(
        cfg.domain_id,
        DIAGNOSTICS,
        DiagnosticArray::TYPE,
        cfg.distro,
    )
    .unwrap();
    let sub = edge_s.declare_subscriber(key).await.unwrap();
    let edge = ros2_edge::spawn(&edge_s, "diag1", client.clone(), stopped(stop_rx.clone())).await;

    // A replica alive: OK, with the stats' key-value pairs.
    let ok = next_status(&sub, "planning in the cloud", Duration::from_secs(5))
        .await
        .expect("an OK status within 5 s");
    assert_eq!(ok["level"], 0, "{ok}");
    assert_eq!(ok["name"], "sfco_edge: diag1");
    assert_eq!(ok["hardware_id"], "diag1");
    let values = ok["values"].as_array().unwrap();
    let value = |k: &str| {
        values
            .iter()
            .find(|v| v["key"] == k)
            .map(|v| v["value"].clone())
    };
    assert_eq!(value("robot").unwrap(), "diag1", "{ok}");
    assert_eq!(value("degraded").unwrap(), "false", "{ok}");

    // The cloud is gone: WARN, degraded, within 2 s.
    let _ = cloud_stop_tx.send(true);
    tokio::time::timeout(Duration::from_secs(10), cloud)
        .await
        .expect("the cloud stops")
        .unwrap()
        .unwrap();
    cloud_s.close().await.unwrap();
    let killed = Instant::now();
    let warn = next_status(&sub, "degraded", Duration::from_secs(5))
        .await
        .expect("a degraded status");
    let took = killed.elapsed();
    assert_eq!(warn["level"], 1, "{warn}");
    assert!(took < Duration::from_secs(2), "degraded after {took:?}");

    let _ = stop_tx.send(true);
    tokio::time::timeout(Duration::from_secs(10), edge)
        .await
        .expect("the edge stops")
        .unwrap()
        .unwrap();
    edge_s.close().await.unwrap();
}
