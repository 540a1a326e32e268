//! Running the workspace's binaries as processes, for the tests and benches of sfco-sim
//! (a bench takes it with `#[path = "../tests/common/mod.rs"]`). Failures panic with
//! what went wrong.

#![allow(dead_code)] // each test file uses some of these

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// `sfco-sim` as cargo built it for this test or bench.
pub fn sim() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_sfco-sim"))
}

/// A binary of the workspace next to `sfco-sim` (`cargo test --workspace` builds it;
/// before a bench, `cargo build --release --workspace --bins`).
pub fn sibling(name: &str) -> PathBuf {
    let path = sim().with_file_name(name);
    assert!(
        path.exists(),
        "{} is missing: build the workspace's binaries first (cargo test --workspace, or \
         cargo build --release --workspace --bins before a bench)",
        path.display()
    );
    path
}

/// Kills the process when dropped, whatever happens.
pub struct Guard(pub Option<Child>);

impl Guard {
    pub fn new(child: Child) -> Self {
        Guard(Some(child))
    }

    /// The running process (panics once it was taken).
    pub fn child(&mut self) -> &mut Child {
        self.0.as_mut().expect("the process was already taken")
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The process's exit status; panics if it runs longer than `timeout`.
pub fn wait_with_timeout(child: &mut Child, timeout: Duration) -> std::process::ExitStatus {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        assert!(
            Instant::now() < deadline,
            "process did not exit in {timeout:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// SIGTERM, then the JSON line the process prints on a graceful exit.
pub fn terminate(guard: &mut Guard) -> serde_json::Value {
    let mut child = guard.0.take().expect("the process was already taken");
    let ok = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
    let status = wait_with_timeout(&mut child, Duration::from_secs(20));
    let mut out = String::new();
    child
        .stdout
        .take()
        .expect("stdout piped")
        .read_to_string(&mut out)
        .unwrap();
    assert!(status.success(), "exit {status:?}, stdout {out}");
    let line = out.lines().last().unwrap_or_default();
    serde_json::from_str(line).unwrap_or_else(|e| panic!("not a JSON line {line:?}: {e}"))
}

/// A JSON file.
pub fn read_json(path: &Path) -> serde_json::Value {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_slice(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The planner statistics of the benchmark data as the file `sfco-sim stats` writes,
/// written once per test process (its tests run in parallel and share it).
pub fn stats_file() -> &'static Path {
    static PATH: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    PATH.get_or_init(|| {
        let data = sfco_sim::data::resolve_data_dir(None).unwrap();
        let path =
            std::env::temp_dir().join(format!("sfco-test-stats-{}.json", std::process::id()));
        sfco_sim::stats::train_stats(&data)
            .unwrap()
            .save(&path)
            .unwrap();
        path
    })
}

/// `sfco-sim stats --out DIR/planner-stats.json`: the statistics the cloud and the robot
/// load.
pub fn make_stats(dir: &Path) -> PathBuf {
    let path = dir.join("planner-stats.json");
    let out = Command::new(sim())
        .args(["stats", "--out"])
        .arg(&path)
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    assert!(out.status.success(), "sfco-sim stats: {out:?}");
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["format"], "sfco-planner-stats", "{summary}");
    assert!(summary["labels"].as_u64().unwrap() > 300, "{summary}");
    path
}
