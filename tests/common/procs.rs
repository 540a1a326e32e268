//! The workspace's binaries as processes in the fleet tests: where they are, and a
//! guard that kills one when dropped.

use std::path::PathBuf;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// The zenoh arguments of a client of the router on 127.0.0.1:`port` (multicast off).
pub fn client_args(port: u16) -> Vec<String> {
    [
        "--mode",
        "client",
        "--no-multicast",
        "--connect",
        &format!("tcp/127.0.0.1:{port}"),
    ]
    .map(String::from)
    .to_vec()
}

/// `sfco-cloud status --json --timeout MS` once, as a client of the router on `port`:
/// its JSON and how long it took.
pub fn status(port: u16, timeout_ms: u64) -> (serde_json::Value, Duration) {
    let t0 = Instant::now();
    let out = Command::new(bin("sfco-cloud"))
        .arg("status")
        .args(client_args(port))
        .args(["--json", "--timeout", &timeout_ms.to_string()])
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    let took = t0.elapsed();
    assert!(
        out.status.success(),
        "sfco-cloud status failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "status --json is not JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    });
    (json, took)
}

/// A workspace binary, next to the test executable's `deps/` folder.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let dir = exe.parent().and_then(|d| d.parent()).unwrap();
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} is missing: build the workspace first (cargo build --workspace)",
        path.display()
    );
    path
}

/// Kills the process when dropped, whatever happens.
pub struct Guard(pub Child);

impl Guard {
    pub fn spawn(cmd: &mut Command) -> Self {
        Guard(
            cmd.spawn()
                .unwrap_or_else(|e| panic!("spawn {:?}: {e}", cmd.get_program())),
        )
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Waits until 127.0.0.1:`port` accepts TCP connections, for at most `limit`.
#[allow(dead_code)]
pub fn wait_listening(port: u16, limit: Duration) {
    let deadline = Instant::now() + limit;
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(
            Instant::now() < deadline,
            "nothing listens on port {port} after {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}
