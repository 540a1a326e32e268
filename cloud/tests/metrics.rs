//! `sfco-cloud --metrics` as a process: N plan requests over a real zenoh session on
//! loopback (some valid, some the planner refuses, some over the limits, some not plan
//! requests at all), then `GET /metrics` read and parsed by an independent parser
//! (`scripts/prom_metrics.py`: urllib and Python `prometheus_client`'s text parser). The
//! request counters must equal what was sent, by outcome, the plan latency histogram
//! must hold N observations, and the stats queryable must tell the same numbers.
//! Multicast scouting off, free ports, every wait bounded.

use serde_json::Value;
use sfco_shared::keys;
use sfco_shared::msg::{PlanOptions, PlanReply, PlanRequest, Trigger};
use sfco_shared::wire;
use std::collections::BTreeMap;
use std::future::IntoFuture;
use std::path::Path;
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

fn request(id: u64, instruction: &str) -> PlanRequest {
    PlanRequest {
        robot: "r1".into(),
        episode: format!("e{id}"),
        request_id: id,
        step: 0,
        trigger: Trigger::Initial,
        instruction: instruction.into(),
        history: vec![],
        perceived: vec![],
        options: PlanOptions::default(),
        world: None,
    }
}

/// Sends one payload and says how the replica answered: `ok`, `error` (a planner
/// failure), `over_limits` (a non-retryable refusal naming the limit) or `refused` (a
/// zenoh error reply).
async fn send(session: &zenoh::Session, key: &str, payload: Vec<u8>) -> &'static str {
    let replies = bounded(
        "get",
        session
            .get(key)
            .payload(payload)
            .timeout(Duration::from_secs(10)),
    )
    .await
    .unwrap();
    let reply = bounded("reply", replies.recv_async()).await.unwrap();
    let Ok(sample) = reply.result() else {
        return "refused";
    };
    let reply: PlanReply = wire::decode(&sample.payload().to_bytes()).unwrap();
    match reply.result {
        Ok(_) => "ok",
        Err(f) if f.message.contains("accepted") => "over_limits",
        Err(_) => "error",
    }
}

/// `scripts/prom_metrics.py URL`: the parsed families, or a failure naming the install.
fn parse_metrics(url: &str) -> Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/prom_metrics.py");
    let probe = Command::new("python3")
        .args(["-c", "import prometheus_client"])
        .status();
    assert!(
        matches!(probe, Ok(s) if s.success()),
        "this test needs Python's prometheus_client: \
         python3 -m pip install prometheus_client (.ci/run installs it)"
    );
    let out = Command::new("python3")
        .arg(&script)
        .arg(url)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{} failed: {}",
        script.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Every sample of the parsed families, as (sample name, labels, value).
fn samples(parsed: &Value) -> Vec<(String, BTreeMap<String, String>, f64)> {
    let mut out = Vec::new();
    for fam in parsed["families"].as_array().unwrap() {
        for s in fam["samples"].as_array().unwrap() {
            let labels = s["labels"]
                .as_object()
                .unwrap()
                .iter()
                .map(|(k, v)| (k.clone(), v.as_str().unwrap().to_owned()))
                .collect();
            out.push((
                s["name"].as_str().unwrap().to_owned(),
                labels,
                s["value"].as_f64().unwrap(),
            ));
        }
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_count_every_request_by_outcome() {
    let port = sfco_net::free_port().unwrap();
    let http_port = sfco_net::free_port().unwrap();
    let replica = format!("metrics{}", std::process::id());
    let mut cloud = Guard(
        Command::new(env!("CARGO_BIN_EXE_sfco-cloud"))
            .args(["--replica", &replica, "--no-multicast", "--listen"])
            .arg(format!("tcp/127.0.0.1:{port}"))
            .arg("--metrics")
            .arg(format!("127.0.0.1:{http_port}"))
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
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

    // N = 13: 6 plans, 3 the planner refuses (an empty instruction), 2 over the
    // instruction limit, 2 payloads that are not plan requests.
    let key = keys::planner(&replica).unwrap();
    let long = "walk ".repeat(1000);
    let mut payloads: Vec<(&str, Vec<u8>)> = Vec::new();
    for i in 0..6 {
        let req = request(i, "Walk past the sofa and stop at the bed.");
        payloads.push(("ok", wire::encode(&req).unwrap()));
    }
    for i in 6..9 {
        payloads.push(("error", wire::encode(&request(i, "  ")).unwrap()));
    }
    for i in 9..11 {
        payloads.push(("over_limits", wire::encode(&request(i, &long)).unwrap()));
    }
    payloads.push(("refused", b"not a plan request".to_vec()));
    payloads.push(("refused", vec![0xff; 64]));
    let n = payloads.len();
    let mut sent: BTreeMap<&str, usize> = BTreeMap::new();
    for (want, payload) in payloads {
        let got = send(&session, &key, payload).await;
        assert_eq!(got, want, "the replica's answer");
        *sent.entry(want).or_default() += 1;
    }

    // /metrics, through the independent parser.
    let url = format!("http://127.0.0.1:{http_port}/metrics");
    let parsed = tokio::task::spawn_blocking(move || parse_metrics(&url))
        .await
        .unwrap();
    let all = samples(&parsed);
    let value = |name: &str, extra: &[(&str, &str)]| -> f64 {
        let found: Vec<f64> = all
            .iter()
            .filter(|(n, labels, _)| {
                n == name
                    && extra
                        .iter()
                        .all(|(k, v)| labels.get(*k).map(String::as_str) == Some(v))
            })
            .map(|(_, _, v)| *v)
            .collect();
        assert_eq!(found.len(), 1, "one sample {name} {extra:?} in {all:?}");
        found[0]
    };
    for (outcome, count) in &sent {
        assert_eq!(
            value("sfco_planner_requests_total", &[("outcome", *outcome)]),
            *count as f64,
            "requests with outcome {outcome}"
        );
    }
    assert_eq!(
        value("sfco_planner_plan_latency_seconds_count", &[]),
        n as f64
    );
    assert_eq!(
        value(
            "sfco_planner_plan_latency_seconds_bucket",
            &[("le", "+Inf")]
        ),
        n as f64
    );
    assert!(value("sfco_planner_plan_latency_seconds_sum", &[]) > 0.0);
    assert!(value("sfco_planner_prompt_tokens_total", &[]) > 0.0);
    assert_eq!(value("sfco_planner_in_flight", &[]), 0.0);
    assert_eq!(value("sfco_planner_llm_calls_total", &[]), 0.0);
    // The LLM counters show, at 0, with a rules backend too.
    assert_eq!(
        value(
            "sfco_planner_invalid_replies_total",
            &[("kind", "unknown_skill")]
        ),
        0.0
    );
    assert_eq!(
        value(
            "sfco_planner_llm_tokens_total",
            &[("dir", "prompt"), ("counter", "provider")]
        ),
        0.0
    );
    assert_eq!(
        value(
            "sfco_planner_build_info",
            &[("version", env!("CARGO_PKG_VERSION"))]
        ),
        1.0
    );
    // The labels: replica and backend on every sample, else only the fixed ones.
    for (name, labels, _) in &all {
        assert_eq!(labels.get("replica"), Some(&replica), "{name}");
        assert_eq!(labels.get("backend").map(String::as_str), Some("rules"));
        for k in labels.keys() {
            assert!(
                [
                    "replica", "backend", "outcome", "le", "version", "dir", "counter", "result",
                    "kind", "mode"
                ]
                .contains(&k.as_str()),
                "{name} has the label {k}"
            );
        }
    }

    // The stats queryable: the same numbers as JSON.
    let replies = bounded(
        "stats get",
        session
            .get(keys::planner_stats(&replica).unwrap())
            .timeout(Duration::from_secs(10)),
    )
    .await
    .unwrap();
    let reply = bounded("stats reply", replies.recv_async()).await.unwrap();
    let stats: sfco_cloud::service::ServeStats =
        serde_json::from_slice(&reply.result().unwrap().payload().to_bytes()).unwrap();
    assert_eq!(stats.served, 6);
    assert_eq!(stats.errors, 7);
    assert_eq!((stats.over_limits, stats.bad_requests), (2, 2));
    assert!(stats.latency_ms_p99 >= stats.latency_ms_p50);
    bounded("close", session.close()).await.unwrap();

    // A graceful stop prints the same totals.
    let killed = Command::new("kill")
        .args(["-TERM", &cloud.0.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let deadline = Instant::now() + Duration::from_secs(20);
    while cloud.0.try_wait().unwrap().is_none() {
        assert!(Instant::now() < deadline, "sfco-cloud did not stop");
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut out = String::new();
    std::io::Read::read_to_string(&mut cloud.0.stdout.take().unwrap(), &mut out).unwrap();
    let last: sfco_cloud::service::ServeStats =
        serde_json::from_str(out.lines().last().unwrap()).unwrap();
    assert_eq!((last.served, last.errors), (6, 7));
}
