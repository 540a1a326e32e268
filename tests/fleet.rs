//! The fleet as processes around the real router: `zenohd` (see `common/zenohd.rs`),
//! two `sfco-cloud` replicas and three `sfco-edge` robots, each a client of the router,
//! and `sfco-cloud status` looking at them. Loopback only, free ports, multicast
//! scouting off, every wait bounded. The binaries are the workspace's own (built by
//! `cargo test --workspace`, next to this test's executable).

#[path = "common/procs.rs"]
mod procs;
#[path = "common/zenohd.rs"]
mod zenohd;

use procs::{bin, client_args, status, Guard};

use serde_json::Value;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn replica(id: &str, port: u16) -> Guard {
    Guard::spawn(
        Command::new(bin("sfco-cloud"))
            .args(["--replica", id])
            .args(client_args(port))
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null()),
    )
}

fn robot(id: &str, port: u16) -> Guard {
    Guard::spawn(
        Command::new(bin("sfco-edge"))
            .args(["--robot", id])
            .args(client_args(port))
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null()),
    )
}

/// The (id, state) rows of one list of a status.
fn rows(status: &Value, list: &str) -> Vec<(String, String)> {
    status[list]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["id"].as_str().unwrap().to_owned(),
                r["state"].as_str().unwrap().to_owned(),
            )
        })
        .collect()
}

/// Asks for the status until `done` holds (at most 30 s); the last status.
fn status_until(port: u16, what: &str, done: impl Fn(&Value) -> bool) -> Value {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let (s, _) = status(port, 1000);
        if done(&s) {
            return s;
        }
        assert!(Instant::now() < deadline, "{what}: last status {s}");
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[test]
fn status_lists_two_replicas_and_three_robots_and_drops_a_killed_robot() {
    let port = sfco_net::free_port().unwrap();
    let _router = zenohd::Zenohd::start(None, &format!("tcp/127.0.0.1:{port}"), port, &[]);
    let _replicas = [replica("cloud1", port), replica("cloud2", port)];
    let mut robots: Vec<Guard> = ["robot1", "robot2", "robot3"]
        .iter()
        .map(|id| robot(id, port))
        .collect();

    // All five, the replicas with their stats.
    let s = status_until(port, "two replicas and three robots", |s| {
        rows(s, "replicas").len() == 2 && rows(s, "robots").len() == 3
    });
    assert_eq!(
        rows(&s, "replicas"),
        [("cloud1", "ok"), ("cloud2", "ok")].map(|(a, b)| (a.to_owned(), b.to_owned()))
    );
    for r in s["replicas"].as_array().unwrap() {
        assert_eq!(r["stats"]["planner"], "rules", "{r}");
        assert_eq!(r["stats"]["served"], 0, "{r}");
    }
    let ids: Vec<String> = rows(&s, "robots").into_iter().map(|r| r.0).collect();
    assert_eq!(ids, ["robot1", "robot2", "robot3"]);
    // Each edge answers its stats queryable: idle, planning in the cloud.
    let s = status_until(port, "three robots answering", |s| {
        rows(s, "robots").iter().all(|(_, state)| state == "ok")
    });
    for r in s["robots"].as_array().unwrap() {
        assert_eq!(r["stats"]["robot"], r["id"], "{r}");
        assert_eq!(r["stats"]["degraded"], false, "{r}");
        assert_eq!(r["stats"]["episodes"], 0, "{r}");
        assert_eq!(r["stats"]["episode"], "", "{r}");
    }

    // robot3 is killed: within the timeout it is gone or unresponsive, and the command
    // does not hang on it.
    robots.pop();
    let s = status_until(port, "robot3 gone or unresponsive", |s| {
        rows(s, "robots")
            .iter()
            .all(|(id, state)| id != "robot3" || state == "unresponsive")
    });
    let (_, took) = status(port, 500);
    assert!(
        took < Duration::from_secs(10),
        "status took {took:?} with a 500 ms timeout"
    );
    assert_eq!(rows(&s, "replicas").len(), 2);
    let ids: Vec<String> = rows(&s, "robots").into_iter().map(|r| r.0).collect();
    assert!(ids.starts_with(&["robot1".into(), "robot2".into()]), "{s}");

    // The table, for people.
    let out = Command::new(bin("sfco-cloud"))
        .arg("status")
        .args(client_args(port))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.starts_with("REPLICA"), "{text}");
    assert!(text.lines().any(|l| l.starts_with("cloud1   ok")), "{text}");
    assert!(text.lines().any(|l| l.starts_with("ROBOT")), "{text}");
}
