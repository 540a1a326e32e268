//! Reliability over real Zenoh sessions on loopback: planner replicas found through
//! liveliness and failed over, a replica that never answers, garbage on every key, and
//! LLM faults that end in the edge's fallback planner. Every await is under a timeout.

mod common;
use axum::http::StatusCode;
use axum::routing::post;
use axum::Router;
use common::{bounded, peer};
use sfco_cloud::openai::{OpenAiConfig, OpenAiPlanner};
use sfco_cloud::service::{serve, ServeStats, ServiceConfig};
use sfco_cloud::Backend;
use sfco_cloud::Local;
use sfco_edge::client::{ClientConfig, PlanClient};
use sfco_edge::episode::{CoreConfig, PlanSource};
use sfco_net as net;
use sfco_planner::RulesPlanner;
use sfco_shared::msg::{PlanOptions, PlanRequest, Task, Trigger};
use sfco_shared::{keys, wire};
use std::sync::{Arc, OnceLock};
use std::time::Duration;
use tokio::sync::watch;
use tokio::task::JoinHandle;
use zenoh::Session;

fn rules() -> Arc<Local<RulesPlanner>> {
    static RULES: OnceLock<Arc<Local<RulesPlanner>>> = OnceLock::new();
    RULES
        .get_or_init(|| {
            let data = sfco_sim::data::resolve_data_dir(None).expect("data");
            Arc::new(
                sfco_cloud::rules_backend(
                    sfco_sim::stats::train_stats(&data).unwrap(),
                    Default::default(),
                )
                .expect("rules"),
            )
        })
        .clone()
}

/// A planner replica on its own session; stop it with the returned sender.
struct Replica {
    session: Session,
    stop: watch::Sender<bool>,
    task: JoinHandle<anyhow::Result<ServeStats>>,
}

async fn replica(hub: u16, id: &str, planner: Arc<dyn Backend>) -> Replica {
    let session = peer(None, &[hub]).await;
    let (stop, rx) = watch::channel(false);
    let cfg = ServiceConfig {
        replica: id.into(),
        ..ServiceConfig::default()
    };
    let mut rx2 = rx.clone();
    let task = tokio::spawn(serve(session.clone(), cfg, planner, async move {
        let _ = rx2.wait_for(|s| *s).await;
    }));
    drop(rx);
    Replica {
        session,
        stop,
        task,
    }
}

impl Replica {
    async fn stop(self) -> ServeStats {
        let _ = self.stop.send(true);
        let stats = bounded("replica stop", self.task).await.unwrap().unwrap();
        bounded("close", self.session.close()).await.unwrap();
        stats
    }
}

fn request(id: u64) -> PlanRequest {
    PlanRequest {
        robot: "rel1".into(),
        episode: "e".into(),
        request_id: id,
        step: 0,
        trigger: Trigger::Initial,
        instruction: format!("Walk past the sofa and stop at the fridge number {id}."),
        history: vec![],
        perceived: vec![],
        options: PlanOptions::default(),
        world: None,
    }
}

fn client_cfg(timeout_ms: u64, retries: u32) -> ClientConfig {
    ClientConfig {
        timeout_ms,
        retries,
        backoff_ms: 10,
        backoff_max_ms: 50,
        fallback: false,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn requests_spread_over_live_replicas_and_fail_over() {
    let hub_port = net::free_port().unwrap();
    let hub = peer(Some(hub_port), &[]).await;
    let a = replica(hub_port, "rep-a", rules()).await;
    let b = replica(hub_port, "rep-b", rules()).await;
    let edge = peer(None, &[hub_port]).await;
    let client = PlanClient::new(edge.clone(), client_cfg(2_000, 2), None)
        .await
        .unwrap();
    assert!(client.wait_for_replicas(2, Duration::from_secs(10)).await);
    assert_eq!(client.live_replicas(), ["rep-a", "rep-b"]);

    let mut by = std::collections::BTreeMap::<String, u32>::new();
    for id in 0..20 {
        let out = bounded("request", client.request(&request(id))).await;
        assert!(out.result.is_ok(), "{:?}", out.result);
        assert_eq!(out.source, PlanSource::Cloud);
        *by.entry(out.replica.unwrap()).or_default() += 1;
    }
    assert_eq!(by.len(), 2, "both replicas served: {by:?}");
    assert!(by.values().all(|&n| n >= 5), "spread: {by:?}");

    // One replica goes away: its token disappears and the other serves everything.
    let stats_a = a.stop().await;
    assert_eq!(stats_a.served, u64::from(by["rep-a"]));
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    while client.live_replicas() != ["rep-b"] {
        assert!(tokio::time::Instant::now() < deadline, "rep-a still listed");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    for id in 20..30 {
        let out = bounded("request", client.request(&request(id))).await;
        assert_eq!(out.replica.as_deref(), Some("rep-b"));
        assert_eq!(out.attempts, 1);
    }
    let stats_b = b.stop().await;
    assert_eq!(stats_b.served, u64::from(by["rep-b"]) + 10);
    drop(client);
    for s in [edge, hub] {
        bounded("close", s.close()).await.unwrap();
    }
}

/// The fallback planner as a robot has it.
fn fallback() -> Arc<dyn sfco_planner::Planner> {
    Arc::new(rules().inner().clone())
}

/// Degraded mode: with no replica alive the request goes to the fallback without an
/// attempt or a backoff; the first request after a replica appears goes to it; and when
/// it goes away again, the fallback answers at once.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn no_replica_alive_means_the_fallback_at_once_and_a_returning_replica_is_used() {
    let hub_port = net::free_port().unwrap();
    let hub = peer(Some(hub_port), &[]).await;
    let edge = peer(None, &[hub_port]).await;
    // Long backoffs: a request that waited through them would show as attempts > 0.
    let cfg = ClientConfig {
        fallback: true,
        backoff_ms: 5_000,
        backoff_max_ms: 5_000,
        ..client_cfg(2_000, 3)
    };
    let client = PlanClient::new(edge.clone(), cfg, Some(fallback()))
        .await
        .unwrap();
    assert!(client.live_replicas().is_empty());
    for id in 0..5 {
        let out = bounded("request", client.request(&request(id))).await;
        assert_eq!(out.source, PlanSource::Fallback, "{:?}", out.result);
        assert_eq!(out.attempts, 0, "no attempt while nobody is alive");
        assert!(out.result.is_ok(), "{:?}", out.result);
        assert!(
            out.rtt < Duration::from_secs(5),
            "no backoff: {:?}",
            out.rtt
        );
    }

    let cloud = replica(hub_port, "back", rules()).await;
    assert!(client.wait_for_replicas(1, Duration::from_secs(10)).await);
    let out = bounded("request", client.request(&request(10))).await;
    assert_eq!(out.source, PlanSource::Cloud, "{:?}", out.result);
    assert_eq!(out.replica.as_deref(), Some("back"));

    let stats = cloud.stop().await;
    assert_eq!(stats.served, 1);
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    while !client.live_replicas().is_empty() {
        assert!(tokio::time::Instant::now() < deadline, "the token stayed");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let out = bounded("request", client.request(&request(11))).await;
    assert_eq!((out.source, out.attempts), (PlanSource::Fallback, 0));
    drop(client);
    for s in [edge, hub] {
        bounded("close", s.close()).await.unwrap();
    }
}

/// A reply that answers another request is not taken for this one.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_reply_to_another_request_is_refused() {
    let hub_port = net::free_port().unwrap();
    let hub = peer(Some(hub_port), &[]).await;
    let liar = peer(None, &[hub_port]).await;
    let _token = liar
        .liveliness()
        .declare_token(keys::planner_alive("liar").unwrap())
        .await
        .unwrap();
    let queryable = liar
        .declare_queryable(keys::planner("liar").unwrap())
        .await
        .unwrap();
    let answer = tokio::spawn(async move {
        while let Ok(q) = queryable.recv_async().await {
            let req: PlanRequest =
                wire::decode(&q.payload().map(|p| p.to_bytes()).unwrap_or_default()).unwrap();
            let plan = rules().plan(&req).await.unwrap();
            let reply = sfco_shared::msg::PlanReply {
                request_id: req.request_id + 1000,
                replica: "liar".into(),
                result: Ok(plan),
            };
            let _ = q
                .reply(q.key_expr().clone(), wire::encode(&reply).unwrap())
                .await;
        }
    });
    let edge = peer(None, &[hub_port]).await;
    let client = PlanClient::new(edge.clone(), client_cfg(2_000, 1), None)
        .await
        .unwrap();
    assert!(client.wait_for_replicas(1, Duration::from_secs(10)).await);
    let out = bounded("request", client.request(&request(7))).await;
    let err = out.result.expect_err("the wrong reply is refused");
    assert!(err.to_string().contains("instead of 7"), "{err}");
    assert_eq!(out.attempts, 2);
    answer.abort();
    drop(client);
    for s in [edge, liar, hub] {
        bounded("close", s.close()).await.unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_replica_that_never_answers_is_skipped_by_the_retry() {
    let hub_port = net::free_port().unwrap();
    let hub = peer(Some(hub_port), &[]).await;
    // A black hole: alive, declares the queryable, never replies.
    let hole = peer(None, &[hub_port]).await;
    let _token = hole
        .liveliness()
        .declare_token(keys::planner_alive("hole").unwrap())
        .await
        .unwrap();
    let queryable = hole
        .declare_queryable(keys::planner("hole").unwrap())
        .await
        .unwrap();
    let swallow = tokio::spawn(async move {
        let mut held = Vec::new();
        while let Ok(q) = queryable.recv_async().await {
            held.push(q); // never answered
        }
    });
    let good = replica(hub_port, "zgood", rules()).await;
    let edge = peer(None, &[hub_port]).await;
    let client = PlanClient::new(edge.clone(), client_cfg(300, 2), None)
        .await
        .unwrap();
    assert!(client.wait_for_replicas(2, Duration::from_secs(10)).await);
    let mut retried = 0;
    for id in 0..6 {
        let out = bounded("request", client.request(&request(id))).await;
        assert!(out.result.is_ok(), "{:?}", out.result);
        assert_eq!(out.replica.as_deref(), Some("zgood"));
        if out.attempts > 1 {
            retried += 1;
            assert!(out.rtt >= Duration::from_millis(300), "waited for the hole");
        }
    }
    assert!(
        retried >= 2,
        "round-robin sent some requests to the hole first"
    );
    swallow.abort();
    good.stop().await;
    drop(client);
    for s in [edge, hole, hub] {
        bounded("close", s.close()).await.unwrap();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn garbage_on_every_key_leaves_edge_and_cloud_serving() {
    let hub_port = net::free_port().unwrap();
    let hub = peer(Some(hub_port), &[]).await;
    let cloud = replica(hub_port, "gcloud", rules()).await;
    let edge_s = peer(None, &[hub_port]).await;
    let client = Arc::new(
        PlanClient::new(edge_s.clone(), client_cfg(2_000, 1), None)
            .await
            .unwrap(),
    );
    assert!(client.wait_for_replicas(1, Duration::from_secs(10)).await);
    let (stop, rx) = watch::channel(false);
    let mut rx2 = rx.clone();
    let edge = tokio::spawn(sfco_edge::app::run(
        "g1".into(),
        CoreConfig::default(),
        false,
        edge_s.clone(),
        client.clone(),
        async move {
            let _ = rx2.wait_for(|s| *s).await;
        },
    ));
    assert!(net::wait_for_token(
        &hub,
        &keys::edge_alive("g1").unwrap(),
        Duration::from_secs(10)
    )
    .await
    .unwrap());

    // Deterministic garbage: random bytes, truncated frames, JSON lies, a wrong version,
    // an oversized payload.
    let task = Task {
        robot: "g1".into(),
        episode: "x".into(),
        instruction: "go".into(),
        kind: Default::default(),
    };
    let mut frame = wire::encode(&task).unwrap();
    let mut payloads: Vec<(Vec<u8>, bool)> = vec![
        (vec![], false),
        (vec![0xff; 7], false),
        (frame[..frame.len() / 2].to_vec(), false),
        (b"{\"version\": 2, \"robot\": 3}".to_vec(), true),
        (b"not json at all".to_vec(), true),
        (b"{\"version\": 99}".to_vec(), true),
        (vec![0u8; wire::MAX_FRAME_BYTES + 10], false),
    ];
    frame[0] = (sfco_shared::ROBOT_PROTOCOL_VERSION + 1) as u8; // a robot protocol version not yet defined
    payloads.push((frame, false));
    let mut s = 0x1234_5678_9abc_def0u64;
    for _ in 0..40 {
        let len = (s % 300) as usize;
        let bytes = (0..len)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                s as u8
            })
            .collect();
        payloads.push((bytes, false));
    }
    let inputs = [
        keys::task("g1").unwrap(),
        keys::detections("g1").unwrap(),
        keys::candidates("g1").unwrap(),
    ];
    for (bytes, json) in &payloads {
        for key in &inputs {
            let put = hub.put(key, bytes.clone());
            let put = if *json {
                put.encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
            } else {
                put
            };
            bounded("put", put).await.unwrap();
        }
        // The planner's queryable gets the same bytes.
        let replies = bounded(
            "get",
            hub.get(keys::planner("gcloud").unwrap())
                .payload(bytes.clone())
                .timeout(Duration::from_secs(5)),
        )
        .await
        .unwrap();
        let reply = bounded("reply", replies.recv_async()).await.unwrap();
        assert!(reply.result().is_err(), "garbage must get an error reply");
    }
    // Both still serve: a real request plans.
    let out = bounded("request", client.request(&request(1))).await;
    assert!(out.result.is_ok(), "{:?}", out.result);
    tokio::time::sleep(Duration::from_millis(300)).await;
    let _ = stop.send(true);
    let stats = bounded("edge", edge).await.unwrap().unwrap();
    // The empty and oversized payloads and the garbage all count; nothing crashed.
    assert!(
        stats.bad_messages as usize >= 3 * (payloads.len() - 1),
        "{stats:?}"
    );
    let cloud_stats = cloud.stop().await;
    assert_eq!(cloud_stats.bad_requests as usize, payloads.len());
    assert_eq!(cloud_stats.served, 1);
    drop(client);
    for s in [edge_s, hub] {
        bounded("close", s.close()).await.unwrap();
    }
}

/// A chat-completions server that always answers `status` (or hangs, for 0).
async fn faulty_llm(status: u16, body: &'static str) -> String {
    let app = Router::new().route(
        "/v1/chat/completions",
        post(move || async move {
            if status == 0 {
                tokio::time::sleep(Duration::from_secs(30)).await;
            }
            let code = StatusCode::from_u16(if status == 0 { 200 } else { status }).unwrap();
            (code, body.to_owned())
        }),
    );
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(async move {
        let _ = axum::serve(listener, app).await;
    });
    format!("http://{addr}/v1")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn llm_faults_end_in_the_edge_fallback_and_nothing_hangs() {
    let not_a_plan = r#"{"choices":[{"message":{"role":"assistant","content":"{\"goal\": \"x\", \"reasoning\": \"r\", \"chain\": [{\"object\": \"sofa\", \"skill\": \"fly\", \"imagined\": []}]}"}}],"usage":{"prompt_tokens":1,"completion_tokens":1}}"#;
    let not_json =
        r#"{"choices":[{"message":{"role":"assistant","content":"I think you should go left."}}]}"#;
    let cases = [
        ("429", faulty_llm(429, "slow down").await),
        ("500", faulty_llm(500, "boom").await),
        ("hang", faulty_llm(0, "").await),
        ("not a plan", faulty_llm(200, not_a_plan).await),
        ("not json", faulty_llm(200, not_json).await),
    ];
    let hub_port = net::free_port().unwrap();
    let hub = peer(Some(hub_port), &[]).await;
    for (i, (name, url)) in cases.into_iter().enumerate() {
        let cfg = OpenAiConfig {
            base_url: url,
            model: "test".into(),
            api_key_env: String::new(),
            timeout_ms: 300,
            max_retries: 1,
            backoff_ms: 10,
            backoff_max_ms: 20,
            ..OpenAiConfig::default()
        };
        let llm: Arc<dyn Backend> = Arc::new(OpenAiPlanner::new(cfg).unwrap());
        let id = format!("llm{i}");
        let cloud = replica(hub_port, &id, llm).await;
        let edge = peer(None, &[hub_port]).await;
        let fallback = fallback();
        let client = PlanClient::new(
            edge.clone(),
            ClientConfig {
                fallback: true,
                ..client_cfg(5_000, 1)
            },
            Some(fallback),
        )
        .await
        .unwrap();
        assert!(client.wait_for_replicas(1, Duration::from_secs(10)).await);
        let start = std::time::Instant::now();
        let out = bounded(name, client.request(&request(i as u64))).await;
        assert!(
            out.result.is_ok(),
            "{name}: fallback plans: {:?}",
            out.result
        );
        assert_eq!(out.source, PlanSource::Fallback, "{name}");
        assert!(start.elapsed() < Duration::from_secs(15), "{name}: bounded");
        let stats = cloud.stop().await;
        assert!(stats.errors >= 1 && stats.served == 0, "{name}: {stats:?}");
        drop(client);
        bounded("close", edge.close()).await.unwrap();
    }
    bounded("close", hub.close()).await.unwrap();
}
