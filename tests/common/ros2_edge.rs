//! An edge as a ROS 2 node (`sfco-edge --ros2` with the default `[ros2]` and core
//! settings), as the ROS 2 end-to-end tests run it.

use sfco_edge::app::{EdgeStats, RunParts};
use sfco_edge::client::PlanClient;
use sfco_edge::ros2::EdgeNode;
use sfco_ros2::Ros2Config;
use std::future::Future;
use std::sync::Arc;
use tokio::task::JoinHandle;
use zenoh::Session;

/// The `[ros2]` settings of the tests: the defaults, turned on.
pub fn config() -> Ros2Config {
    Ros2Config {
        enabled: true,
        ..Ros2Config::default()
    }
}

/// Declares `robot`'s ROS 2 node on `session` and runs its edge until `shutdown`.
pub async fn spawn(
    session: &Session,
    robot: &str,
    client: Arc<PlanClient>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> JoinHandle<anyhow::Result<EdgeStats>> {
    let node = EdgeNode::declare(session, robot, &config()).await.unwrap();
    let parts = RunParts {
        robot: robot.into(),
        cfg: Default::default(),
        json_outputs: false,
        session: session.clone(),
        client,
        recorder: None,
        ros2: Some(node),
    };
    tokio::spawn(sfco_edge::app::run_with(parts, shutdown))
}

/// A rules cloud and `robot`'s ROS 2 edge, each on a Zenoh session of its own on
/// loopback (the edge's session listens on `port`, the one a robot connects to).
#[allow(dead_code)] // Not every test binary that includes this module uses it.
pub struct Rig {
    pub port: u16,
    edge_s: Session,
    cloud_s: Session,
    stop: tokio::sync::watch::Sender<bool>,
    edge: JoinHandle<anyhow::Result<EdgeStats>>,
    cloud: JoinHandle<anyhow::Result<sfco_cloud::service::ServeStats>>,
}

#[allow(dead_code)]
impl Rig {
    /// Starts the cloud (the rules planner on the training statistics, replica
    /// `replica`) and the edge (no local fallback), once the edge sees the replica.
    pub async fn start(robot: &str, replica: &str) -> Rig {
        use std::time::Duration;
        let data = sfco_sim::data::resolve_data_dir(None).expect("benchmark data");
        let rules = Arc::new(
            sfco_cloud::rules_backend(
                sfco_sim::stats::train_stats(&data).expect("statistics"),
                Default::default(),
            )
            .expect("rules"),
        );
        let port = sfco_net::free_port().unwrap();
        let edge_s = zenoh::open(sfco_net::loopback(Some(port), &[]).unwrap())
            .await
            .unwrap();
        let cloud_s = zenoh::open(sfco_net::loopback(None, &[port]).unwrap())
            .await
            .unwrap();
        let (stop, stop_rx) = tokio::sync::watch::channel(false);
        let stopped = |mut rx: tokio::sync::watch::Receiver<bool>| async move {
            let _ = rx.wait_for(|s| *s).await;
        };
        let cloud = tokio::spawn(sfco_cloud::service::serve(
            cloud_s.clone(),
            sfco_cloud::service::ServiceConfig {
                replica: replica.into(),
                ..Default::default()
            },
            rules,
            stopped(stop_rx.clone()),
        ));
        let client = Arc::new(
            PlanClient::new(
                edge_s.clone(),
                sfco_edge::client::ClientConfig {
                    fallback: false,
                    ..Default::default()
                },
                None,
            )
            .await
            .unwrap(),
        );
        assert!(client.wait_for_replicas(1, Duration::from_secs(10)).await);
        let edge = spawn(&edge_s, robot, client, stopped(stop_rx)).await;
        Rig {
            port,
            edge_s,
            cloud_s,
            stop,
            edge,
            cloud,
        }
    }

    /// The endpoint a robot connects to.
    pub fn endpoint(&self) -> String {
        format!("tcp/127.0.0.1:{}", self.port)
    }

    /// Stops the edge and the cloud, closes both sessions, and returns the edge's totals.
    pub async fn stop(self) -> EdgeStats {
        use std::time::Duration;
        let _ = self.stop.send(true);
        let stats = tokio::time::timeout(Duration::from_secs(10), self.edge)
            .await
            .expect("edge stopped")
            .unwrap()
            .unwrap();
        tokio::time::timeout(Duration::from_secs(10), self.cloud)
            .await
            .expect("cloud stopped")
            .unwrap()
            .unwrap();
        for s in [self.edge_s, self.cloud_s] {
            tokio::time::timeout(Duration::from_secs(10), s.close())
                .await
                .unwrap()
                .unwrap();
        }
        stats
    }
}
