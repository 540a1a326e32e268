//! The edge closes the loop with a robot's motion stack (robot protocol 7), over a real
//! Zenoh session on loopback (multicast scouting off, every await under a timeout). The
//! robot here is a Nav2 robot as `docs/robot.md` describes it: it streams detections and
//! candidates with fresh waypoint ids, publishes odometry and the outcome of each move.
//!
//! Checked: nothing is acted on while a move runs (a streaming detector never makes a
//! step by itself); an aborted move is sent again, then re-chosen without its goal once
//! it fails twice; inputs stamped before the move ended are not a step; a new task
//! cancels the move under way; the report counts every move's outcome.

mod common;
use common::{bounded, peer};
use sfco_edge::client::{ClientConfig, PlanClient};
use sfco_edge::episode::CoreConfig;
use sfco_net as net;
use sfco_shared::msg::Message;
use sfco_shared::msg::{
    Action, ActionKind, Cancel, Candidate, Candidates, Detections, EpisodeReport, MoveOutcome,
    MoveStatus, Odometry, Task,
};
use sfco_shared::{keys, wire};
use std::sync::Arc;
use std::time::Duration;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
use zenoh::Session;

const ROBOT: &str = "tb4";

struct Robot {
    session: Session,
    actions: Subscriber<FifoChannelHandler<Sample>>,
    cancels: Subscriber<FifoChannelHandler<Sample>>,
    reports: Subscriber<FifoChannelHandler<Sample>>,
}

impl Robot {
    async fn put<M: Message>(&self, key: String, msg: &M) {
        let put = self.session.put(key, wire::encode(msg).unwrap());
        bounded("put", put).await.unwrap();
    }

    async fn task(&self, episode: &str) {
        let task = Task {
            robot: ROBOT.into(),
            episode: episode.into(),
            instruction: "Walk past the sofa and stop at the fridge.".into(),
            kind: Default::default(),
        };
        self.put(keys::task(ROBOT).unwrap(), &task).await;
    }

    async fn odom(&self, stamp_ns: u64) {
        let odom = Odometry {
            robot: ROBOT.into(),
            stamp_ns,
            position_m: [0.0; 3],
            yaw_rad: 0.0,
        };
        self.put(keys::odom(ROBOT).unwrap(), &odom).await;
    }

    /// One frame of the stream, from the same spot: three waypoints, named `tag1..3`,
    /// and a sofa ahead. The step numbers are the robot's own frame counter.
    async fn frame(&self, stamp_ns: u64, tag: &str) {
        let det = Detections {
            robot: ROBOT.into(),
            step: (stamp_ns % 1000) as u32,
            stamp_ns,
            objects: vec![sfco_shared::msg::Detection {
                label: "sofa".into(),
                score: 0.9,
                position_m: [2.0, 0.5, 0.0],
                dist_m: 2.06,
                bearing_rad: 0.24,
                elevation_rad: 0.0,
                track_id: None,
            }],
            ..Default::default()
        };
        let places = [[2.0, 0.0], [0.0, 2.0], [-2.0, 0.0]];
        let cands = Candidates {
            robot: ROBOT.into(),
            step: (stamp_ns % 1000) as u32,
            stamp_ns,
            at: format!("{tag}0"),
            candidates: (places.iter().enumerate())
                .map(|(k, p)| Candidate {
                    id: format!("{tag}{}", k + 1),
                    position_m: [p[0], p[1], 0.0],
                    dist_m: 2.0,
                    bearing_rad: p[1].atan2(p[0]),
                    ..Default::default()
                })
                .collect(),
        };
        self.put(keys::detections(ROBOT).unwrap(), &det).await;
        self.put(keys::candidates(ROBOT).unwrap(), &cands).await;
    }

    async fn outcome(&self, episode: &str, step: u32, status: MoveStatus, stamp_ns: u64) {
        let o = MoveOutcome {
            robot: ROBOT.into(),
            episode: episode.into(),
            step,
            status,
            stamp_ns,
        };
        self.put(keys::outcome(ROBOT).unwrap(), &o).await;
    }

    async fn action(&self) -> Action {
        let s = bounded("action", self.actions.recv_async()).await.unwrap();
        wire::decode(&s.payload().to_bytes()).unwrap()
    }

    /// No action within `ms`.
    async fn no_action(&self, ms: u64, why: &str) {
        let got = tokio::time::timeout(Duration::from_millis(ms), self.actions.recv_async()).await;
        assert!(got.is_err(), "an action came {why}");
    }
}

/// An edge on its own Zenoh session, a robot session connected to it, and the edge's
/// liveliness token seen by the robot.
struct Edge {
    robot_s: Session,
    edge_s: Session,
    stop_tx: tokio::sync::watch::Sender<bool>,
    edge: tokio::task::JoinHandle<anyhow::Result<sfco_edge::app::EdgeStats>>,
    client: Arc<PlanClient>,
}

impl Edge {
    /// With `fallback`, the edge plans with its local planner (there is no cloud).
    async fn start(fallback: bool) -> Edge {
        let port = net::free_port().unwrap();
        let robot_s = peer(Some(port), &[]).await;
        let edge_s = peer(None, &[port]).await;
        let planner =
            fallback.then(|| sfco_edge::fallback_planner(None, &Default::default()).unwrap());
        let cfg = ClientConfig {
            fallback,
            ..Default::default()
        };
        let client = PlanClient::new(edge_s.clone(), cfg, planner);
        let client = Arc::new(bounded("client", client).await.unwrap());
        let (stop_tx, mut stop_rx) = tokio::sync::watch::channel(false);
        let edge = tokio::spawn(sfco_edge::app::run(
            ROBOT.into(),
            CoreConfig::default(),
            false,
            edge_s.clone(),
            client.clone(),
            async move {
                let _ = stop_rx.wait_for(|s| *s).await;
            },
        ));
        let alive = keys::edge_alive(ROBOT).unwrap();
        let up = net::wait_for_token(&robot_s, &alive, Duration::from_secs(10));
        assert!(
            bounded("liveliness", up).await.unwrap(),
            "edge liveliness token"
        );
        Edge {
            robot_s,
            edge_s,
            stop_tx,
            edge,
            client,
        }
    }
}

fn target(a: &Action) -> &str {
    match &a.kind {
        ActionKind::MoveTo { candidate, .. } => candidate,
        ActionKind::Stop => panic!("a stop where a move was expected: {a:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_edge_waits_for_each_move_retries_an_abort_rechooses_and_cancels() {
    let Edge {
        robot_s,
        edge_s,
        stop_tx,
        edge,
        client,
    } = Edge::start(true).await;
    let sub = |k: String| robot_s.declare_subscriber(k);
    let robot = Robot {
        actions: bounded("sub", sub(keys::action(ROBOT).unwrap()))
            .await
            .unwrap(),
        cancels: bounded("sub", sub(keys::cancel(ROBOT).unwrap()))
            .await
            .unwrap(),
        reports: bounded("sub", sub(keys::report(ROBOT).unwrap()))
            .await
            .unwrap(),
        session: robot_s.clone(),
    };
    robot.task("e1").await;
    robot.odom(100).await;
    robot.frame(100, "a").await;
    let first = robot.action().await;
    assert_eq!(first.step, 0);
    let goal = target(&first).to_owned();
    assert!(["a1", "a2", "a3"].contains(&goal.as_str()), "{first:?}");

    // The detector streams on while the robot drives: no step of its own.
    robot.frame(200, "b").await;
    robot.no_action(400, "while the move ran").await;

    // Aborted once: the same move again.
    robot.outcome("e1", 0, MoveStatus::Aborted, 300).await;
    let again = robot.action().await;
    assert_eq!(again, first, "an aborted move is sent again as it was");

    // Aborted twice: the next step is made where the robot stopped, from inputs stamped
    // after the abort, without the failed goal.
    robot.outcome("e1", 0, MoveStatus::Aborted, 400).await;
    robot.frame(350, "c").await;
    robot
        .no_action(400, "for inputs stamped before the move ended")
        .await;
    robot.frame(450, "d").await;
    let next = robot.action().await;
    assert_eq!(next.step, 1, "{next:?}");
    let failed_place = goal.replace('a', "d");
    let chosen = target(&next);
    assert!(
        chosen.starts_with('d'),
        "named as the robot named it last: {next:?}"
    );
    assert_ne!(
        chosen, failed_place,
        "the goal that failed twice is left out: {next:?}"
    );

    // A new task while that move runs: the move is cancelled, the episode reported.
    robot.task("e2").await;
    let s = bounded("cancel", robot.cancels.recv_async()).await.unwrap();
    let cancel: Cancel = wire::decode(&s.payload().to_bytes()).unwrap();
    assert_eq!((cancel.episode.as_str(), cancel.step), ("e1", 1));
    let s = bounded("report", robot.reports.recv_async()).await.unwrap();
    let report: EpisodeReport = wire::decode(&s.payload().to_bytes()).unwrap();
    assert_eq!(report.episode, "e1");
    let m = report.moves;
    assert_eq!(
        (m.arrived, m.aborted, m.retried, m.rechosen),
        (0, 2, 1, 1),
        "{m:?}"
    );

    let _ = stop_tx.send(true);
    let stats = bounded("edge stop", edge).await.unwrap().unwrap();
    assert_eq!(stats.bad_messages, 0, "{stats:?}");
    assert_eq!(stats.failed_publishes, 0, "{stats:?}");
    drop(client);
    for s in [robot_s, edge_s] {
        bounded("close", s.close()).await.unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn odometry_with_a_nan_is_refused_and_counted() {
    let Edge {
        robot_s,
        edge_s,
        stop_tx,
        edge,
        client,
    } = Edge::start(false).await;
    let bad = Odometry {
        robot: ROBOT.into(),
        stamp_ns: 1,
        position_m: [f32::NAN, 0.0, 0.0],
        yaw_rad: 0.0,
    };
    let put = robot_s.put(keys::odom(ROBOT).unwrap(), wire::encode(&bad).unwrap());
    bounded("put", put).await.unwrap();
    let truncated = &wire::encode(&bad).unwrap()[..5];
    let put = robot_s.put(keys::outcome(ROBOT).unwrap(), truncated.to_vec());
    bounded("put", put).await.unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    let _ = stop_tx.send(true);
    let stats = bounded("edge stop", edge).await.unwrap().unwrap();
    assert_eq!(
        stats.bad_messages, 2,
        "the NaN odometry and the truncated outcome: {stats:?}"
    );
    drop(client);
    for s in [robot_s, edge_s] {
        bounded("close", s.close()).await.unwrap();
    }
}
