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
