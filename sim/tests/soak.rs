//! Soak: 100,000 plan requests against one `sfco-cloud` process, whose resident memory
//! must not grow by 5 MB or more between the end of a warm-up and the end of the run.
//! Long, so ignored by default:
//!
//! ```sh
//! cargo test --release --workspace --test soak -- --ignored --nocapture
//! ```
//!
//! `SFCO_SOAK_REQUESTS` changes the count.

use sfco_net as net;
use sfco_shared::msg::{PlanOptions, PlanReply, PlanRequest, SeenObject, Trigger};
use sfco_shared::{keys, wire};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::Duration;

fn rss_kb(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("/proc status");
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .expect("VmRSS")
}

fn request(i: u64, instructions: &[String]) -> PlanRequest {
    PlanRequest {
        robot: format!("soak{}", i % 32),
        episode: format!("e{}", i % 997),
        request_id: i,
        step: (i % 9) as u32,
        trigger: Trigger::Initial,
        instruction: instructions[(i as usize) % instructions.len()].clone(),
        history: vec![],
        perceived: (0..(i % 12))
            .map(|k| SeenObject {
                label: format!("object{k}"),
                dist_m: k as f32,
                bearing_rad: 0.1 * k as f32,
            })
            .collect(),
        options: PlanOptions::default(),
        world: None,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
#[ignore = "a soak: run it with --ignored (see the module docs)"]
async fn a_cloud_serving_100k_requests_keeps_its_memory() {
    let total: u64 = std::env::var("SFCO_SOAK_REQUESTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100_000);
    let data = sfco_sim::data::resolve_data_dir(None).unwrap();
    let stats = std::env::temp_dir().join(format!("sfco-soak-stats-{}.json", std::process::id()));
    sfco_sim::stats::train_stats(&data)
        .unwrap()
        .save(&stats)
        .unwrap();
    let instructions: Vec<String> = sfco_sim::data::load_r2r(&data.join("r2r/R2R_val_seen.json"))
        .unwrap()
        .into_iter()
        .flat_map(|p| p.instructions)
        .collect();
    let instructions = Arc::new(instructions);

    let port = net::free_port().unwrap();
    let bin = Path::new(env!("CARGO_BIN_EXE_sfco-sim")).with_file_name("sfco-cloud");
    let mut cloud = Command::new(bin)
        .args(["--replica", "soak", "--no-multicast", "--listen"])
        .arg(format!("tcp/127.0.0.1:{port}"))
        .arg("--stats")
        .arg(&stats)
        .env("RUST_LOG", "error")
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let session = zenoh::open(net::loopback(None, &[port]).unwrap())
        .await
        .unwrap();
    assert!(net::wait_for_token(
        &session,
        &keys::planner_alive("soak").unwrap(),
        Duration::from_secs(30)
    )
    .await
    .unwrap());
    let key = keys::planner("soak").unwrap();

    let run = |from: u64, to: u64| {
        let session = session.clone();
        let key = key.clone();
        let instructions = instructions.clone();
        async move {
            const WORKERS: u64 = 16;
            let mut tasks = Vec::new();
            for w in 0..WORKERS {
                let (session, key, instructions) =
                    (session.clone(), key.clone(), instructions.clone());
                tasks.push(tokio::spawn(async move {
                    let mut ok = 0u64;
                    let mut i = from + w;
                    while i < to {
                        let payload = wire::encode(&request(i, &instructions)).unwrap();
                        let replies = session
                            .get(&key)
                            .payload(payload)
                            .timeout(Duration::from_secs(10))
                            .await
                            .unwrap();
                        if let Ok(Ok(reply)) =
                            tokio::time::timeout(Duration::from_secs(10), replies.recv_async())
                                .await
                        {
                            if let Ok(sample) = reply.result() {
                                let r: PlanReply =
                                    wire::decode(&sample.payload().to_bytes()).unwrap();
                                if r.result.is_ok() {
                                    ok += 1;
                                }
                            }
                        }
                        i += WORKERS;
                    }
                    ok
                }));
            }
            let mut ok = 0;
            for t in tasks {
                ok += t.await.unwrap();
            }
            ok
        }
    };
    let warm = (total / 10).max(1);
    let t0 = std::time::Instant::now();
    assert_eq!(
        run(0, warm).await,
        warm,
        "every warm-up request is answered"
    );
    let before = rss_kb(cloud.id());
    assert_eq!(
        run(warm, total).await,
        total - warm,
        "every request is answered"
    );
    let after = rss_kb(cloud.id());
    let wall = t0.elapsed();
    let _ = cloud.kill();
    let _ = cloud.wait();
    session.close().await.unwrap();
    let growth_kb = after.saturating_sub(before);
    eprintln!(
        "{total} requests in {wall:.1?} ({:.0}/s): RSS {before} kB after {warm} -> {after} kB, \
         growth {growth_kb} kB",
        total as f64 / wall.as_secs_f64()
    );
    assert!(growth_kb < 5 * 1024, "RSS grew by {growth_kb} kB");
}
