//! The slow planner is a real LLM: llama.cpp's `llama-server` with SmolLM2-135M-Instruct
//! (`scripts/llm-server`, which `.ci/run` installs into `~/.cache/sfco-llm`), behind the
//! embedded cloud's `openai` planner, with R2R episodes through simulator, edge, cloud
//! and model.
//!
//! - Every plan request ends in a plan the edge can act on: the model's, the model's after
//!   its repair, or the rules planner's when the reply is not a plan even then
//!   (`on_invalid = "rules"`); no episode stalls; the model's own token counts and real
//!   wall time are in the summary.
//! - The server killed in the middle of a run: the edge plans locally and the run ends.
//!
//! A machine without the server installed builds it on first use (`scripts/llm-server
//! install`: about 15 minutes of CPU); `.ci/run` installs it first. The test took 181 s
//! here (debug build, 2 cores).

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[path = "common/procs.rs"]
#[allow(dead_code)]
mod procs;
use procs::bin;

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A model server on `port`, stopped when dropped.
struct Server {
    port: u16,
    url: String,
    log: PathBuf,
}

impl Server {
    fn start(port: u16) -> Server {
        let out = Command::new(repo().join("scripts/llm-server"))
            .args(["start", "--port", &port.to_string()])
            .output()
            .expect("scripts/llm-server runs");
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "scripts/llm-server start failed:\n{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let url = stdout.lines().last().unwrap_or_default().trim().to_owned();
        assert!(
            url.starts_with("http://127.0.0.1:"),
            "no base URL: {stdout}"
        );
        let log = (stdout.lines())
            .find_map(|l| l.strip_prefix("log:"))
            .map(|l| PathBuf::from(l.trim()))
            .expect("the log's path");
        Server { port, url, log }
    }

    fn stop(&self) {
        let _ = Command::new(repo().join("scripts/llm-server"))
            .args(["stop", "--port", &self.port.to_string()])
            .output();
    }

    /// Generations the server has ended so far (its log's slot releases).
    fn completions(&self) -> usize {
        std::fs::read_to_string(&self.log)
            .unwrap_or_default()
            .lines()
            .filter(|l| l.contains("stop processing"))
            .count()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The cloud's and the edge's config files for this server.
fn configs(dir: &Path, url: &str) -> (PathBuf, PathBuf) {
    std::fs::create_dir_all(dir).unwrap();
    let cloud = dir.join("cloud.toml");
    std::fs::write(
        &cloud,
        format!(
            "planner = \"openai\"\n\
             [openai]\n\
             base_url = \"{url}\"\n\
             model = \"SmolLM2-135M-Instruct-Q4_1\"\n\
             api_key_env = \"\"\n\
             context_tokens = 2048\n\
             max_tokens = 256\n\
             timeout_ms = 30000\n\
             max_retries = 0\n\
             on_invalid = \"rules\"\n"
        ),
    )
    .unwrap();
    // One attempt a request, longer than the cloud's call: a request ends in a plan or in
    // the local planner's within 40 s, under the simulator's 60 s wait for an action.
    let edge = dir.join("edge.toml");
    std::fs::write(
        &edge,
        "[client]\ntimeout_ms = 40000\nretries = 0\nfallback = true\n",
    )
    .unwrap();
    (cloud, edge)
}

fn eval(dir: &Path, cloud: &Path, edge: &Path, skip: usize) -> std::process::Child {
    Command::new(bin("sfco-sim"))
        .current_dir(repo())
        .args([
            "eval",
            "--split",
            "r2r_val_seen",
            "--agent",
            "sfco",
            "--robots",
            "1",
        ])
        .args(["--skip", &skip.to_string(), "--limit", "3", "--no-progress"])
        .arg("--cloud-config")
        .arg(cloud)
        .arg("--edge-config")
        .arg(edge)
        .arg("--out")
        .arg(dir)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("sfco-sim runs")
}

/// Waits for `child` at most `limit`; its stderr on failure.
fn finish(mut child: std::process::Child, limit: Duration) -> String {
    let t0 = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            if let Some(mut e) = child.stderr.take() {
                let _ = e.read_to_string(&mut err);
            }
            assert!(status.success(), "sfco-sim eval failed: {err}");
            return err;
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            panic!("sfco-sim eval did not finish in {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).unwrap()
}

fn u(v: &serde_json::Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not a count: {v}"))
}

#[test]
fn a_real_model_plans_every_request_and_its_loss_sends_the_edge_to_its_local_planner() {
    let server = Server::start(free_port());
    let dir = std::env::temp_dir().join(format!("sfco-llm-{}", std::process::id()));
    let (cloud, edge) = configs(&dir, &server.url);

    // Three episodes, the model answering.
    let run = dir.join("model");
    finish(eval(&run, &cloud, &edge, 0), Duration::from_secs(900));
    let s = summary(&run);
    assert_eq!(s["episodes"], 3);
    assert_eq!(s["timed_out"], 0, "{s}");
    let c = &s["cloud"];
    let exchanges = u(&c["llm_valid"]) + u(&c["llm_repaired"]) + u(&c["llm_invalid"]);
    assert!(exchanges >= 3, "one exchange an episode at least: {c}");
    // Every request: a plan from the model, its repair, or the rules planner on invalid.
    assert_eq!(u(&c["errors"]), 0, "{c}");
    assert_eq!(u(&c["llm_invalid"]), u(&c["llm_fallback"]), "{c}");
    assert_eq!(u(&c["served"]), exchanges, "{c}");
    assert!(u(&c["provider_prompt_tokens"]) > 0 && u(&c["llm_prompt_tokens"]) > 0);
    assert!(c["response_format"].is_string(), "{c}");
    // Real calls take real time: more than 0.1 s each on this machine.
    let l_time = s["L_Time"].as_f64().unwrap();
    let calls = s["planner_calls"].as_f64().unwrap();
    assert!(
        calls > 0.0 && l_time / calls > 0.1,
        "L-Time {l_time} s over {calls} calls"
    );

    // Three more, the server killed once it has answered a request of this run.
    let before = server.completions();
    let run = dir.join("killed");
    let child = eval(&run, &cloud, &edge, 3);
    let t0 = Instant::now();
    while server.completions() == before && t0.elapsed() < Duration::from_secs(300) {
        std::thread::sleep(Duration::from_millis(100));
    }
    server.stop();
    finish(child, Duration::from_secs(900));
    let s = summary(&run);
    assert_eq!(s["episodes"], 3);
    assert_eq!(s["timed_out"], 0, "{s}");
    assert!(
        s["fallbacks"].as_f64().unwrap() > 0.0,
        "the edge planned locally after the kill: {s}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
