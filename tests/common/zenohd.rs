//! The real fleet router in tests: a `zenohd` process (the binary named by
//! `SFCO_ZENOHD`, else the first `zenohd` on `PATH`), at the version of zenoh in
//! `Cargo.lock`. Without it the test fails naming the install command (`.ci/run`
//! installs it).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// How to get the router when it is missing.
pub const INSTALL: &str = "cargo install zenohd --version 1.10.2 --locked";

/// The `zenohd` binary: `$SFCO_ZENOHD`, else `zenohd` on `PATH`; panics naming the
/// install command when there is none, or when its version is not Cargo.lock's zenoh.
pub fn binary() -> PathBuf {
    let found = match std::env::var_os("SFCO_ZENOHD") {
        Some(p) => Some(PathBuf::from(p)),
        None => std::env::var_os("PATH").and_then(|paths| {
            std::env::split_paths(&paths)
                .map(|d| d.join("zenohd"))
                .find(|p| p.is_file())
        }),
    };
    let Some(bin) = found.filter(|p| p.is_file()) else {
        panic!(
            "zenohd not found (SFCO_ZENOHD unset and no zenohd on PATH): these tests run the \
             real fleet router; install it with `{INSTALL}` and put its bin on PATH (.ci/run \
             does), or set SFCO_ZENOHD=/path/to/zenohd"
        );
    };
    let out = Command::new(&bin)
        .arg("--version")
        .output()
        .unwrap_or_else(|e| panic!("{}: cannot run it: {e}", bin.display()));
    let version = String::from_utf8_lossy(&out.stdout).into_owned();
    let want = locked_zenoh_version();
    assert!(
        version.contains(&want),
        "{} is {version:?}, not zenoh {want} as in Cargo.lock: reinstall with `{INSTALL}`",
        bin.display()
    );
    bin
}

/// The version of the `zenoh` package in the workspace's Cargo.lock.
fn locked_zenoh_version() -> String {
    let lock = Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.lock");
    let text = std::fs::read_to_string(&lock).unwrap();
    let mut lines = text.lines();
    while let Some(line) = lines.next() {
        if line == "name = \"zenoh\"" {
            if let Some(v) = lines.next().and_then(|l| l.strip_prefix("version = \"")) {
                return v.trim_end_matches('"').to_owned();
            }
        }
    }
    panic!("no zenoh package in {}", lock.display());
}

/// A running `zenohd`, killed when dropped.
pub struct Zenohd {
    child: Option<Child>,
    args: Vec<String>,
    port: u16,
}

impl Zenohd {
    /// Starts `zenohd [-c config] --no-multicast-scouting -l endpoint` with
    /// `--cfg KEY:VALUE` overrides, and waits until `127.0.0.1:port` accepts TCP
    /// connections.
    pub fn start(config: Option<&Path>, endpoint: &str, port: u16, overrides: &[String]) -> Self {
        let mut args = Vec::new();
        if let Some(c) = config {
            args.extend(["-c".to_owned(), c.display().to_string()]);
        }
        args.extend([
            "--no-multicast-scouting".to_owned(),
            "-l".to_owned(),
            endpoint.to_owned(),
        ]);
        for o in overrides {
            args.push(format!("--cfg={o}"));
        }
        let mut router = Zenohd {
            child: None,
            args,
            port,
        };
        router.restart();
        router
    }

    /// Starts the process again (after [`Zenohd::kill`]) with the same arguments and
    /// port, and waits until it listens.
    pub fn restart(&mut self) {
        let child = Command::new(binary())
            .args(&self.args)
            .env(
                "RUST_LOG",
                std::env::var("SFCO_ZENOHD_LOG").unwrap_or("warn".into()),
            )
            .stdout(Stdio::null())
            .spawn()
            .expect("spawn zenohd");
        self.child = Some(child);
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            if std::net::TcpStream::connect(("127.0.0.1", self.port)).is_ok() {
                return;
            }
            if let Some(Some(status)) = self.child.as_mut().map(|c| c.try_wait().ok().flatten()) {
                panic!("zenohd {:?} exited with {status}", self.args);
            }
            assert!(
                Instant::now() < deadline,
                "zenohd {:?} did not listen on port {} within 20 s",
                self.args,
                self.port
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// SIGKILLs the router and waits for it to be gone.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

impl Drop for Zenohd {
    fn drop(&mut self) {
        self.kill();
    }
}
