//! `sfco-cloud` as a process: it starts with no statistics flag (the rules planner plans
//! with the statistics the build embeds) and answers a plan request over a real zenoh
//! session on loopback (multicast scouting off, every wait bounded).

use sfco_shared::keys;
use sfco_shared::msg::{PlanOptions, PlanReply, PlanRequest, Trigger};
use sfco_shared::wire;
use std::future::IntoFuture;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Kills the process when dropped, whatever happens.
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

async fn bounded<T>(what: &str, f: impl IntoFuture<Output = T>) -> T {
    tokio::time::timeout(Duration::from_secs(20), f.into_future())
        .await
        .unwrap_or_else(|_| panic!("{what} timed out"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sfco_cloud_starts_with_no_statistics_flag_and_plans() {
    let port = sfco_net::free_port().unwrap();
    let replica = format!("nostats{}", std::process::id());
    // An empty folder, no SFCO_STATS and no benchmark: only what the build embeds.
    let dir = std::env::temp_dir().join(format!("sfco-cloud-nostats-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut cloud = Guard(
        Command::new(env!("CARGO_BIN_EXE_sfco-cloud"))
            .args(["--replica", &replica, "--no-multicast", "--listen"])
            .arg(format!("tcp/127.0.0.1:{port}"))
            .current_dir(&dir)
            .env_remove("SFCO_STATS")
            .env("SFCO_DATA", "/nonexistent")
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );

    let session = bounded(
        "open",
        zenoh::open(sfco_net::loopback(None, &[port]).unwrap()),
    )
    .await
    .unwrap();
    let alive = keys::planner_alive(&replica).unwrap();
    let up = bounded(
        "token",
        sfco_net::wait_for_token(&session, &alive, Duration::from_secs(15)),
    )
    .await
    .unwrap();
    assert!(up, "sfco-cloud did not come up: {:?}", cloud.0.try_wait());

    let req = PlanRequest {
        robot: "r1".into(),
        episode: "e1".into(),
        request_id: 1,
        step: 0,
        trigger: Trigger::Initial,
        instruction: "Walk past the sofa and stop at the bed.".into(),
        history: vec![],
        perceived: vec![],
        options: PlanOptions::default(),
        world: None,
    };
    let replies = bounded(
        "get",
        session
            .get(keys::planner(&replica).unwrap())
            .payload(wire::encode(&req).unwrap())
            .timeout(Duration::from_secs(10)),
    )
    .await
    .unwrap();
    let reply = bounded("reply", replies.recv_async()).await.unwrap();
    let sample = reply.result().expect("a plan reply, not an error");
    let reply: PlanReply = wire::decode(&sample.payload().to_bytes()).unwrap();
    let plan = reply.result.expect("the rules planner planned");
    assert_eq!(plan.planner, "rules");
    assert_eq!(plan.goal, "bed");
    assert!(
        plan.route_m.is_some(),
        "the embedded statistics carry the route prior"
    );
    bounded("close", session.close()).await.unwrap();

    // A graceful stop: SIGTERM, exit 0.
    let killed = Command::new("kill")
        .args(["-TERM", &cloud.0.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let deadline = Instant::now() + Duration::from_secs(20);
    let status = loop {
        if let Some(s) = cloud.0.try_wait().unwrap() {
            break s;
        }
        assert!(Instant::now() < deadline, "sfco-cloud did not stop");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert!(status.success(), "sfco-cloud exited with {status:?}");
    std::fs::remove_dir_all(&dir).ok();
}
