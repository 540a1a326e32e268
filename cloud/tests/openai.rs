//! The openai planner against a real local HTTP server speaking the chat-completions
//! protocol (axum on 127.0.0.1, a free port). Every await is under a timeout.

use axum::extract::State;
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::post;
use axum::{Json, Router};
use serde_json::{json, Value};
use sfco_cloud::openai::{OpenAiConfig, OpenAiPlanner};
use sfco_cloud::record::{Recording, ReplayPlanner};
use sfco_cloud::O200k;
use sfco_cloud::ProviderUsage;
use sfco_cloud::{Backend, PlanError};
use sfco_planner::prompt::{build_messages, ChatMessage};
use sfco_planner::TokenCounter;

fn count_messages(m: &[ChatMessage]) -> u32 {
    O200k.count_messages(m)
}

fn count_text(t: &str) -> u32 {
    O200k.count_text(t)
}
use sfco_shared::msg::{PlanOptions, PlanRequest, Skill, Trigger};
use std::collections::VecDeque;
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const GOOD: &str = r#"{"goal": "fridge", "reasoning": "Walk past the couch, then stop at the fridge.", "chain": [{"object": "couch", "skill": "forward", "imagined": ["tv", "pillow"]}, {"object": "fridge", "skill": "stop", "imagined": ["stove"]}]}"#;

#[derive(Clone)]
enum Script {
    Reply(String),
    Status(u16, Option<&'static str>),
    /// Answers the Authorization header back in a 401 body.
    EchoAuth,
    Hang(Duration),
    /// A 200 whose body is this many bytes of JSON padding.
    Huge(usize),
}

#[derive(Default)]
struct Seen {
    auth: Vec<Option<String>>,
    bodies: Vec<Value>,
}

#[derive(Clone)]
struct Mock {
    script: Arc<Mutex<VecDeque<Script>>>,
    last: Arc<Mutex<Script>>,
    seen: Arc<Mutex<Seen>>,
}

fn completion(content: &str) -> Value {
    json!({
        "id": "chatcmpl-1", "object": "chat.completion", "model": "test-model",
        "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": "stop"}],
        "usage": {"prompt_tokens": 11, "completion_tokens": 7, "total_tokens": 18}
    })
}

async fn handler(State(m): State<Mock>, headers: HeaderMap, Json(body): Json<Value>) -> Response {
    let auth = headers
        .get("authorization")
        .and_then(|v| v.to_str().ok())
        .map(str::to_owned);
    {
        let mut seen = m.seen.lock().unwrap();
        seen.auth.push(auth.clone());
        seen.bodies.push(body);
    }
    let step = {
        let mut q = m.script.lock().unwrap();
        match q.pop_front() {
            Some(s) => {
                *m.last.lock().unwrap() = s.clone();
                s
            }
            None => m.last.lock().unwrap().clone(),
        }
    };
    match step {
        Script::Reply(c) => Json(completion(&c)).into_response(),
        Script::Status(code, retry_after) => {
            let mut r = (
                StatusCode::from_u16(code).unwrap(),
                json!({"error": {"message": "scripted failure"}}).to_string(),
            )
                .into_response();
            if let Some(ra) = retry_after {
                r.headers_mut().insert("retry-after", ra.parse().unwrap());
            }
            r
        }
        Script::EchoAuth => (
            StatusCode::UNAUTHORIZED,
            format!("bad key: {}", auth.unwrap_or_default()),
        )
            .into_response(),
        Script::Hang(d) => {
            tokio::time::sleep(d).await;
            Json(completion(GOOD)).into_response()
        }
        Script::Huge(n) => {
            let mut v = completion(GOOD);
            v["padding"] = Value::String("x".repeat(n));
            Json(v).into_response()
        }
    }
}

/// Starts a mock server; returns its base URL and state.
async fn serve(script: Vec<Script>) -> (String, Mock) {
    let mock = Mock {
        script: Arc::new(Mutex::new(script.into())),
        last: Arc::new(Mutex::new(Script::Reply(GOOD.into()))),
        seen: Arc::new(Mutex::new(Seen::default())),
    };
    let app = Router::new()
        .route("/v1/chat/completions", post(handler))
        .with_state(mock.clone());
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(async move {
        axum::serve(listener, app).await.ok();
    });
    (format!("http://{addr}/v1"), mock)
}

fn config(base_url: &str, key_env: &str) -> OpenAiConfig {
    OpenAiConfig {
        base_url: base_url.into(),
        model: "test-model".into(),
        api_key_env: key_env.into(),
        timeout_ms: 2_000,
        max_retries: 2,
        backoff_ms: 10,
        backoff_max_ms: 50,
        max_tokens: 256,
        temperature: 0.0,
        max_response_bytes: 64 * 1024,
    }
}

fn req() -> PlanRequest {
    PlanRequest {
        robot: "r1".into(),
        episode: "e1".into(),
        request_id: 42,
        step: 0,
        trigger: Trigger::Initial,
        instruction: "Walk past the couch and stop at the fridge.".into(),
        history: vec![],
        perceived: vec![],
        options: PlanOptions::default(),
        world: None,
    }
}

async fn bounded<T>(f: impl Future<Output = T>) -> T {
    tokio::time::timeout(Duration::from_secs(20), f)
        .await
        .expect("test step timed out")
}

/// A planner with a key taken from a test-specific environment variable.
fn planner(base_url: &str, var: &str, key: &str) -> OpenAiPlanner {
    std::env::set_var(var, key);
    OpenAiPlanner::new(config(base_url, var)).unwrap()
}

#[tokio::test]
async fn success_with_usage_accounting_and_the_key_header() {
    let (url, mock) = bounded(serve(vec![Script::Reply(GOOD.into())])).await;
    let key = "sk-test-success-0123456789";
    let p = planner(&url, "SFCO_TEST_KEY_SUCCESS", key);
    assert_eq!(p.name(), "openai:test-model");
    let r = req();
    let ex = bounded(p.plan_exchange(&r)).await.unwrap();
    let plan = &ex.plan;
    assert_eq!(plan.goal, "refrigerator");
    assert_eq!(plan.planner, "openai:test-model");
    assert_eq!(plan.chain.len(), 2);
    assert_eq!(plan.chain[0].object, "sofa");
    assert_eq!(plan.chain[0].skill, Skill::Forward);
    assert_eq!(plan.chain[0].imagined.nodes, ["sofa", "tv", "pillow"]);
    assert_eq!(plan.usage.calls, 1);
    assert_eq!(
        plan.usage.prompt_tokens,
        count_messages(&build_messages(&r))
    );
    assert_eq!(plan.usage.completion_tokens, count_text(GOOD));
    assert!(plan.usage.latency_ms > 0.0);
    assert_eq!(
        ex.provider_usage,
        Some(ProviderUsage {
            prompt_tokens: 11,
            completion_tokens: 7,
            total_tokens: 18
        })
    );
    assert_eq!(ex.reply, GOOD);
    let seen = mock.seen.lock().unwrap();
    assert_eq!(seen.auth, [Some(format!("Bearer {key}"))]);
    let body = &seen.bodies[0];
    assert_eq!(body["model"], "test-model");
    assert_eq!(body["response_format"], json!({"type": "json_object"}));
    assert_eq!(body["temperature"], 0.0);
    assert_eq!(body["max_tokens"], 256);
    let sent: Vec<ChatMessage> = serde_json::from_value(body["messages"].clone()).unwrap();
    assert_eq!(sent, build_messages(&r));
    assert!(!format!("{p:?}").contains(key));
}

#[tokio::test]
async fn rate_limited_then_success() {
    let (url, mock) = bounded(serve(vec![
        Script::Status(429, Some("0")),
        Script::Reply(GOOD.into()),
    ]))
    .await;
    let p = planner(&url, "SFCO_TEST_KEY_429", "k-429");
    let r = req();
    let plan = bounded(p.plan(&r)).await.unwrap();
    assert_eq!(plan.usage.calls, 2);
    // the rate-limited call was sent too
    assert_eq!(
        plan.usage.prompt_tokens,
        2 * count_messages(&build_messages(&r))
    );
    assert_eq!(plan.usage.completion_tokens, count_text(GOOD));
    assert_eq!(mock.seen.lock().unwrap().bodies.len(), 2);
}

#[tokio::test]
async fn server_errors_until_retries_run_out() {
    let (url, mock) = bounded(serve(vec![Script::Status(500, None)])).await;
    let p = planner(&url, "SFCO_TEST_KEY_500", "k-500");
    let e = bounded(p.plan(&req())).await.unwrap_err();
    assert!(e.retryable(), "{e}");
    match &e {
        PlanError::RetriesExhausted { attempts, last } => {
            assert_eq!(*attempts, 3);
            assert!(
                matches!(**last, PlanError::Http { status: 500, .. }),
                "{last}"
            );
        }
        other => panic!("unexpected {other}"),
    }
    assert!(e.to_string().contains("HTTP 500"), "{e}");
    assert_eq!(mock.seen.lock().unwrap().bodies.len(), 3);
}

#[tokio::test]
async fn client_errors_are_not_retried() {
    let (url, mock) = bounded(serve(vec![Script::Status(400, None)])).await;
    let p = planner(&url, "SFCO_TEST_KEY_400", "k-400");
    let e = bounded(p.plan(&req())).await.unwrap_err();
    assert!(matches!(e, PlanError::Http { status: 400, .. }), "{e}");
    assert!(!e.retryable());
    assert_eq!(mock.seen.lock().unwrap().bodies.len(), 1);
}

#[tokio::test]
async fn an_oversized_response_body_is_refused() {
    // Just under the cap: served.
    let (url, _) = bounded(serve(vec![Script::Huge(60 * 1024)])).await;
    let p = planner(&url, "SFCO_TEST_KEY_BIG_OK", "k");
    assert!(bounded(p.plan(&req())).await.is_ok());
    // Over it: a clear, non-retryable error, whatever the model said.
    let (url, mock) = bounded(serve(vec![Script::Huge(2 << 20)])).await;
    let p = planner(&url, "SFCO_TEST_KEY_BIG", "k");
    let e = bounded(p.plan(&req())).await.unwrap_err();
    assert!(matches!(e, PlanError::BadResponse { .. }), "{e}");
    assert!(e.to_string().contains("over 65536 bytes"), "{e}");
    assert!(!e.retryable());
    assert_eq!(mock.seen.lock().unwrap().bodies.len(), 1);
}

#[tokio::test]
async fn hang_past_the_timeout_is_a_bounded_timeout_error() {
    let (url, mock) = bounded(serve(vec![Script::Hang(Duration::from_secs(10))])).await;
    std::env::set_var("SFCO_TEST_KEY_HANG", "k-hang");
    let cfg = OpenAiConfig {
        timeout_ms: 200,
        max_retries: 1,
        ..config(&url, "SFCO_TEST_KEY_HANG")
    };
    let p = OpenAiPlanner::new(cfg).unwrap();
    let t0 = Instant::now();
    let e = bounded(p.plan(&req())).await.unwrap_err();
    let dt = t0.elapsed();
    assert!(dt < Duration::from_secs(3), "took {dt:?}");
    assert!(e.retryable());
    match &e {
        PlanError::RetriesExhausted { attempts: 2, last } => {
            assert!(
                matches!(
                    **last,
                    PlanError::Timeout {
                        timeout_ms: 200,
                        ..
                    }
                ),
                "{last}"
            )
        }
        other => panic!("unexpected {other}"),
    }
    assert!(e.to_string().contains("timed out after 200 ms"), "{e}");
    assert_eq!(mock.seen.lock().unwrap().bodies.len(), 2);
}

#[tokio::test]
async fn connection_refused_is_a_retryable_transport_error() {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    drop(listener);
    let p = OpenAiPlanner::with_api_key(
        OpenAiConfig {
            max_retries: 1,
            ..config(&format!("http://{addr}/v1"), "")
        },
        None,
    )
    .unwrap();
    let e = bounded(p.plan(&req())).await.unwrap_err();
    assert!(e.retryable(), "{e}");
    assert!(e.to_string().contains(&addr.to_string()), "{e}");
}

#[tokio::test]
async fn not_json_is_repaired_by_one_re_ask() {
    let bad = "Sure! First walk past the couch.";
    let (url, mock) = bounded(serve(vec![
        Script::Reply(bad.into()),
        Script::Reply(format!("```json\n{GOOD}\n```")),
    ]))
    .await;
    let p = planner(&url, "SFCO_TEST_KEY_REPAIR", "k-repair");
    let r = req();
    let plan = bounded(p.plan(&r)).await.unwrap();
    assert_eq!(plan.goal, "refrigerator");
    assert_eq!(plan.usage.calls, 2);
    let seen = mock.seen.lock().unwrap();
    assert_eq!(seen.bodies.len(), 2);
    let repair: Vec<ChatMessage> =
        serde_json::from_value(seen.bodies[1]["messages"].clone()).unwrap();
    assert_eq!(repair.len(), 4);
    assert_eq!(repair[..2], build_messages(&r)[..]);
    assert_eq!(repair[2], ChatMessage::assistant(bad));
    assert!(
        repair[3].content.contains("not JSON"),
        "{}",
        repair[3].content
    );
    assert_eq!(
        plan.usage.prompt_tokens,
        count_messages(&build_messages(&r)) + count_messages(&repair)
    );
    assert_eq!(
        plan.usage.completion_tokens,
        count_text(bad) + count_text(&format!("```json\n{GOOD}\n```"))
    );
}

#[tokio::test]
async fn not_json_twice_is_a_clear_error() {
    let (url, mock) = bounded(serve(vec![Script::Reply("no".into())])).await;
    let p = planner(&url, "SFCO_TEST_KEY_TWICE", "k-twice");
    let e = bounded(p.plan(&req())).await.unwrap_err();
    assert!(matches!(e, PlanError::InvalidAfterRepair { .. }), "{e}");
    assert!(!e.retryable());
    let s = e.to_string();
    assert!(
        s.contains("even after one repair re-ask") && s.contains("not JSON"),
        "{s}"
    );
    // exactly one re-ask
    assert_eq!(mock.seen.lock().unwrap().bodies.len(), 2);
}

#[tokio::test]
async fn json_that_is_not_a_plan_is_a_clear_error() {
    let huge = "x".repeat(5000);
    let cases: Vec<(String, &str)> = vec![
        (
            r#"{"goal": "sofa", "reasoning": "r", "chain": [{"object": "sofa", "skill": "fly", "imagined": []}]}"#.into(),
            "unknown skill \"fly\"",
        ),
        (r#"{"goal": "sofa", "reasoning": "r", "chain": []}"#.into(), "`chain` is empty"),
        (
            format!(r#"{{"goal": "sofa", "reasoning": "{huge}", "chain": [{{"object": "sofa", "skill": "stop", "imagined": []}}]}}"#),
            "`reasoning` is 5000 characters long",
        ),
        (
            format!(r#"{{"goal": "sofa", "reasoning": "r", "chain": [{{"object": "{huge}", "skill": "stop", "imagined": []}}]}}"#),
            "`chain[0].object` is 5000 characters long",
        ),
        (r#"{"goal": "sofa", "chain": []}"#.into(), "`reasoning` is missing"),
    ];
    for (i, (reply, expected)) in cases.into_iter().enumerate() {
        let (url, mock) = bounded(serve(vec![Script::Reply(reply)])).await;
        let p = planner(&url, &format!("SFCO_TEST_KEY_INVALID_{i}"), "k-invalid");
        let e = bounded(p.plan(&req())).await.unwrap_err();
        let s = e.to_string();
        assert!(matches!(e, PlanError::InvalidAfterRepair { .. }), "{s}");
        assert!(s.contains(expected), "{expected:?} not in {s}");
        assert_eq!(mock.seen.lock().unwrap().bodies.len(), 2);
    }
}

#[tokio::test]
async fn the_key_never_appears_in_errors() {
    let key = "sk-very-secret-key-abcdef";
    let (url, mock) = bounded(serve(vec![Script::EchoAuth])).await;
    let p = planner(&url, "SFCO_TEST_KEY_ECHO", key);
    let e = bounded(p.plan(&req())).await.unwrap_err();
    // The server did receive the key...
    assert_eq!(
        mock.seen.lock().unwrap().auth,
        [Some(format!("Bearer {key}"))]
    );
    // ...and echoed it, but neither the message nor Debug shows it.
    assert!(matches!(e, PlanError::Http { status: 401, .. }), "{e}");
    let (msg, dbg) = (e.to_string(), format!("{e:?}"));
    assert!(!msg.contains(key) && !dbg.contains(key), "{msg} / {dbg}");
    assert!(msg.contains("[redacted]"), "{msg}");
    assert!(!format!("{p:?}").contains(key));
    assert!(!format!("{:?}", p.config()).contains(key));
    // A timeout error from the same planner does not hold it either.
    let failure = e.to_failure();
    assert!(!failure.message.contains(key));
}

#[tokio::test]
async fn record_then_replay_reproduces_openai_plans() {
    let (url, _mock) = bounded(serve(vec![
        Script::Reply("oops".into()),
        Script::Reply(GOOD.into()),
    ]))
    .await;
    let p = planner(&url, "SFCO_TEST_KEY_RECORD", "k-record");
    let path =
        std::env::temp_dir().join(format!("sfco-openai-record-{}.jsonl", std::process::id()));
    std::fs::remove_file(&path).ok();
    let rec = Recording::new(p, &path).unwrap();
    let r = req();
    let recorded = bounded(rec.plan(&r)).await.unwrap();
    assert_eq!(recorded.usage.calls, 2);
    let line: Value = serde_json::from_str(std::fs::read_to_string(&path).unwrap().trim()).unwrap();
    assert_eq!(line["reply"], GOOD);
    assert_eq!(line["provider_usage"]["total_tokens"], 36);
    let replay = ReplayPlanner::load(&path).unwrap();
    let mut other = req();
    other.robot = "another-robot".into();
    other.request_id = 7;
    let replayed = bounded(replay.plan(&other)).await.unwrap();
    assert_eq!(replayed, recorded);
    std::fs::remove_file(&path).ok();
}
