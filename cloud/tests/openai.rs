//! The openai planner against a SCRIPTED chat-completions server: axum on 127.0.0.1 (a
//! free port) answering each call with the next scripted step (a reply, an HTTP error,
//! a hang). It is not a model server and says nothing about how a real model answers;
//! it makes the faults a real server cannot be made to produce on demand (rate limits,
//! refused response formats, cut-off or invalid replies in a given order, slow calls
//! to queue behind). `tests/llm_server.rs` runs against a real one. Every await is
//! under a timeout.

use axum::extract::State;
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::post;
use axum::{Json, Router};
use serde_json::{json, Value};
use sfco_cloud::openai::{OpenAiConfig, OpenAiPlanner, ResponseFormat};
use sfco_cloud::record::{Recording, ReplayPlanner};
use sfco_cloud::O200k;
use sfco_cloud::ProviderUsage;
use sfco_cloud::{Backend, PlanError, RulesOnInvalid};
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
    /// A reply with this `finish_reason`.
    Finished(String, &'static str),
    /// An HTTP error with this body.
    Refuse(u16, &'static str),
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
    finished(content, "stop")
}

fn finished(content: &str, reason: &str) -> Value {
    json!({
        "id": "chatcmpl-1", "object": "chat.completion", "model": "test-model",
        "choices": [{"index": 0, "message": {"role": "assistant", "content": content}, "finish_reason": reason}],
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
        Script::Finished(c, reason) => Json(finished(&c, reason)).into_response(),
        Script::Refuse(code, body) => {
            (StatusCode::from_u16(code).unwrap(), body.to_owned()).into_response()
        }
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
        ..OpenAiConfig::default()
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
    // The plan schema, as the server should hold the reply to it.
    assert_eq!(body["response_format"]["type"], "json_schema");
    let schema = &body["response_format"]["json_schema"]["schema"];
    assert_eq!(schema["required"], json!(["goal", "reasoning", "chain"]));
    assert_eq!(body["response_format"]["json_schema"]["name"], "plan");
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
async fn hang_past_the_timeout_is_a_bounded_timeout_error_not_resent() {
    let (url, mock) = bounded(serve(vec![Script::Hang(Duration::from_secs(10))])).await;
    std::env::set_var("SFCO_TEST_KEY_HANG", "k-hang");
    let cfg = OpenAiConfig {
        timeout_ms: 200,
        max_retries: 1,
        ..config(&url, "SFCO_TEST_KEY_HANG")
    };
    // By default a timed-out call is not resent: it may still run on the server.
    let p = OpenAiPlanner::new(cfg.clone()).unwrap();
    let t0 = Instant::now();
    let e = bounded(p.plan(&req())).await.unwrap_err();
    assert!(
        t0.elapsed() < Duration::from_secs(2),
        "took {:?}",
        t0.elapsed()
    );
    assert!(
        matches!(
            e,
            PlanError::Timeout {
                timeout_ms: 200,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.retryable());
    assert!(e.to_string().contains("timed out after 200 ms"), "{e}");
    assert_eq!(mock.seen.lock().unwrap().bodies.len(), 1);
    // With retry_timeouts it is, within max_retries.
    let p = OpenAiPlanner::new(OpenAiConfig {
        retry_timeouts: true,
        ..cfg
    })
    .unwrap();
    let t0 = Instant::now();
    let e = bounded(p.plan(&req())).await.unwrap_err();
    assert!(
        t0.elapsed() < Duration::from_secs(3),
        "took {:?}",
        t0.elapsed()
    );
    match &e {
        PlanError::RetriesExhausted { attempts: 2, last } => assert!(
            matches!(
                **last,
                PlanError::Timeout {
                    timeout_ms: 200,
                    ..
                }
            ),
            "{last}"
        ),
        other => panic!("unexpected {other}"),
    }
    assert_eq!(mock.seen.lock().unwrap().bodies.len(), 3);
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

/// The LLM counters of a planner, as the service's stats show them.
fn stats(p: &dyn Backend) -> sfco_cloud::service::ServeStats {
    let llm = p.llm_metrics().expect("an LLM planner has LLM counters");
    sfco_cloud::metrics::Metrics::with_llm("c", &p.name(), llm).snapshot()
}

#[tokio::test]
async fn a_refused_response_format_falls_back_once_and_is_remembered() {
    // llama-cpp-python's answer to a json_schema response_format.
    let refusal = r#"{"detail": [{"loc": ["body", "response_format", "type"], "msg": "Input should be 'text' or 'json_object'"}]}"#;
    let (url, mock) = bounded(serve(vec![
        Script::Refuse(500, refusal),
        Script::Reply(GOOD.into()),
        Script::Reply(GOOD.into()),
    ]))
    .await;
    let p = planner(&url, "SFCO_TEST_KEY_FORMAT", "k");
    assert_eq!(p.response_format_mode(), "json_schema");
    let plan = bounded(p.plan(&req())).await.unwrap();
    assert_eq!(plan.usage.calls, 2);
    assert_eq!(p.response_format_mode(), "json_object_schema");
    // The next plan goes straight to the accepted mode.
    bounded(p.plan(&req())).await.unwrap();
    let seen = mock.seen.lock().unwrap();
    let formats: Vec<&Value> = seen.bodies.iter().map(|b| &b["response_format"]).collect();
    assert_eq!(formats.len(), 3);
    assert_eq!(formats[0]["type"], "json_schema");
    for f in &formats[1..] {
        assert_eq!(f["type"], "json_object");
        assert_eq!(
            f["schema"]["required"],
            json!(["goal", "reasoning", "chain"])
        );
    }
    let s = stats(&p);
    assert_eq!(s.response_format.as_deref(), Some("json_object_schema"));
    // A refusal is neither a retry nor an error of the plan.
    assert_eq!((s.llm_calls, s.llm_retries, s.llm_valid), (3, 0, 2));
}

#[tokio::test]
async fn a_server_refusing_every_format_is_asked_for_text_and_the_json_is_found() {
    let (url, mock) = bounded(serve(vec![
        Script::Refuse(400, r#"{"error": "json_schema is not supported"}"#),
        Script::Refuse(422, r#"{"error": "unknown field schema"}"#),
        Script::Refuse(
            400,
            r#"{"error": {"message": "response_format is not supported"}}"#,
        ),
        Script::Reply(format!(
            "Here is the plan you asked for:\n{GOOD}\nGood luck!"
        )),
    ]))
    .await;
    let p = planner(&url, "SFCO_TEST_KEY_TEXT", "k");
    let plan = bounded(p.plan(&req())).await.unwrap();
    assert_eq!(plan.goal, "refrigerator");
    assert_eq!(p.response_format_mode(), "text");
    let seen = mock.seen.lock().unwrap();
    assert_eq!(seen.bodies.len(), 4);
    assert_eq!(
        seen.bodies[2]["response_format"],
        json!({"type": "json_object"})
    );
    assert!(
        seen.bodies[3].get("response_format").is_none(),
        "{}",
        seen.bodies[3]
    );
}

#[tokio::test]
async fn a_configured_response_format_is_not_given_up() {
    let (url, mock) = bounded(serve(vec![Script::Refuse(
        400,
        r#"{"error": "response_format json_schema unsupported"}"#,
    )]))
    .await;
    std::env::set_var("SFCO_TEST_KEY_FIXED", "k");
    let p = OpenAiPlanner::new(OpenAiConfig {
        response_format: ResponseFormat::JsonSchema,
        ..config(&url, "SFCO_TEST_KEY_FIXED")
    })
    .unwrap();
    let e = bounded(p.plan(&req())).await.unwrap_err();
    assert!(matches!(e, PlanError::Http { status: 400, .. }), "{e}");
    assert_eq!(mock.seen.lock().unwrap().bodies.len(), 1);
    assert_eq!(p.response_format_mode(), "json_schema");
}

#[tokio::test]
async fn mistakes_are_counted_by_kind_and_their_tokens_too() {
    let unknown_skill = r#"{"goal": "fridge", "reasoning": "r", "chain": [{"object": "room", "skill": "to_walk_through_the_room", "imagined": []}]}"#;
    let ungrounded = r#"{"goal": "fridge", "reasoning": "r", "chain": [{"object": "bathtub", "skill": "approach", "imagined": []}]}"#;
    let (url, mock) = bounded(serve(vec![
        Script::Reply(unknown_skill.into()),
        Script::Reply(ungrounded.into()),
    ]))
    .await;
    let p = planner(&url, "SFCO_TEST_KEY_KINDS", "k");
    let r = req();
    let e = bounded(p.plan(&r)).await.unwrap_err();
    assert!(!e.retryable());
    let msg = e.to_string();
    assert!(
        msg.contains("unknown skill") && msg.contains("bathtub"),
        "{msg}"
    );
    // The repair re-ask carried the first error.
    let repair: Vec<ChatMessage> =
        serde_json::from_value(mock.seen.lock().unwrap().bodies[1]["messages"].clone()).unwrap();
    assert!(repair[3].content.contains("to_walk_through_the_room"));
    let s = stats(&p);
    assert_eq!(s.invalid_replies["unknown_skill"], 1);
    assert_eq!(s.invalid_replies["unknown_object"], 1);
    assert_eq!(s.invalid_replies["not_json"], 0);
    assert_eq!((s.llm_valid, s.llm_repaired, s.llm_invalid), (0, 0, 1));
    // The model spent tokens on both failed calls: counted (o200k and its own usage).
    assert_eq!(
        s.llm_prompt_tokens,
        u64::from(count_messages(&build_messages(&r)) + count_messages(&repair))
    );
    assert_eq!(
        s.llm_completion_tokens,
        u64::from(count_text(unknown_skill) + count_text(ungrounded))
    );
    assert_eq!(
        (s.provider_prompt_tokens, s.provider_completion_tokens),
        (22, 14)
    );
}

#[tokio::test]
async fn a_reply_cut_at_max_tokens_is_named_so_and_repaired() {
    let (url, mock) = bounded(serve(vec![
        Script::Finished(GOOD[..60].into(), "length"),
        Script::Reply(GOOD.into()),
    ]))
    .await;
    let p = planner(&url, "SFCO_TEST_KEY_CUT", "k");
    let plan = bounded(p.plan(&req())).await.unwrap();
    assert_eq!(plan.usage.calls, 2);
    let repair: Vec<ChatMessage> =
        serde_json::from_value(mock.seen.lock().unwrap().bodies[1]["messages"].clone()).unwrap();
    assert!(
        repair[3].content.contains("cut off at max_tokens = 256"),
        "{}",
        repair[3].content
    );
    let s = stats(&p);
    assert_eq!(s.invalid_replies["truncated"], 1);
    assert_eq!((s.llm_valid, s.llm_repaired, s.llm_invalid), (0, 1, 0));
}

#[tokio::test]
async fn on_invalid_rules_plans_with_the_rules_planner_and_says_so() {
    let (url, _mock) = bounded(serve(vec![Script::Reply("no plan today".into())])).await;
    let p = planner(&url, "SFCO_TEST_KEY_ONINVALID", "k");
    let rules = sfco_cloud::rules_backend(
        sfco_planner::ObjectStats::embedded().unwrap(),
        sfco_planner::RulesConfig::default(),
    )
    .unwrap();
    let b = RulesOnInvalid::new(p, Arc::new(rules));
    let plan = bounded(b.plan(&req())).await.unwrap();
    assert_eq!(plan.planner, "rules (on invalid openai:test-model)");
    assert!(!plan.chain.is_empty());
    // The tokens the model spent on the two calls, not the rules planner's.
    assert_eq!(plan.usage.calls, 2);
    assert_eq!(
        plan.usage.completion_tokens,
        2 * count_text("no plan today")
    );
    let s = stats(&b);
    assert_eq!((s.llm_invalid, s.llm_fallback), (1, 1));
    // Other errors are not planned around.
    let (url, _mock) = bounded(serve(vec![Script::Status(401, None)])).await;
    let p = planner(&url, "SFCO_TEST_KEY_ONINVALID2", "k");
    let rules = sfco_cloud::rules_backend(
        sfco_planner::ObjectStats::embedded().unwrap(),
        sfco_planner::RulesConfig::default(),
    )
    .unwrap();
    let b = RulesOnInvalid::new(p, Arc::new(rules));
    let e = bounded(b.plan(&req())).await.unwrap_err();
    assert!(matches!(e, PlanError::Http { status: 401, .. }), "{e}");
}

#[tokio::test]
async fn failed_exchanges_are_recorded_and_replay_as_the_same_error() {
    let (url, _mock) = bounded(serve(vec![
        Script::Reply("no".into()),
        Script::Reply("still no".into()),
        Script::Reply(GOOD.into()),
    ]))
    .await;
    let p = planner(&url, "SFCO_TEST_KEY_RECFAIL", "k");
    let path =
        std::env::temp_dir().join(format!("sfco-openai-recfail-{}.jsonl", std::process::id()));
    std::fs::remove_file(&path).ok();
    let rec = Recording::new(p, &path).unwrap();
    let r = req();
    let failed = bounded(rec.plan(&r)).await.unwrap_err();
    let recorded = bounded(rec.plan(&r)).await.unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0]["error"]["kind"], "invalid_after_repair");
    assert_eq!(lines[0]["error"]["retryable"], false);
    assert_eq!(lines[0]["replies"], json!(["no", "still no"]));
    assert_eq!(lines[0]["reply"], "still no");
    assert_eq!(lines[0]["usage"]["calls"], 2);
    assert_eq!(lines[0]["provider_usage"]["completion_tokens"], 14);
    assert!(lines[1].get("error").is_none());
    // Replayed in order: the same error, then the plan.
    let replay = ReplayPlanner::load(&path).unwrap();
    let e = bounded(replay.plan(&r)).await.unwrap_err();
    assert_eq!(e.to_string(), failed.to_string());
    assert_eq!(e.retryable(), failed.retryable());
    assert!(e.is_invalid_reply());
    assert_eq!(bounded(replay.plan(&r)).await.unwrap(), recorded);
    std::fs::remove_file(&path).ok();
}

#[tokio::test]
async fn a_prompt_over_the_context_window_is_cut_and_max_tokens_capped() {
    let (url, mock) = bounded(serve(vec![Script::Reply(GOOD.into())])).await;
    std::env::set_var("SFCO_TEST_KEY_CTX", "k");
    let cfg = OpenAiConfig {
        context_tokens: 2048,
        max_tokens: 1500,
        ..config(&url, "SFCO_TEST_KEY_CTX")
    };
    let p = OpenAiPlanner::new(cfg.clone()).unwrap();
    let mut r = req();
    let wp = |id: String, step: Option<u32>| sfco_shared::msg::Waypoint {
        id,
        position_m: [1.0, 2.0, 0.0],
        step,
        labels: vec!["refrigerator".into(); 12],
        edges: vec![],
        scene: Some("a kitchen with a stove and a window over the sink".into()),
    };
    r.world = Some(sfco_shared::msg::WorldView {
        visited: (0..64).map(|i| wp(format!("v{i}"), Some(i))).collect(),
        frontier: (0..64).map(|i| wp(format!("f{i}"), None)).collect(),
        at: Some("v63".into()),
        reached: vec![],
    });
    let full = count_messages(&build_messages(&r));
    bounded(p.plan(&r)).await.unwrap();
    let body = mock.seen.lock().unwrap().bodies[0].clone();
    let sent: Vec<ChatMessage> = serde_json::from_value(body["messages"].clone()).unwrap();
    let tokens = count_messages(&sent);
    assert!(tokens < full, "{tokens} of {full}");
    let max_tokens = body["max_tokens"].as_u64().unwrap() as u32;
    // The prompt (as the server may count it) leaves the reply at least half the
    // window; the reply gets what the prompt leaves, at most max_tokens.
    let server = (f64::from(tokens) * sfco_cloud::openai::PROVIDER_TOKENS_PER_O200K).ceil() as u32;
    assert!(server <= 1024, "{server}");
    assert!(max_tokens < 1500, "{max_tokens}");
    assert!(server + max_tokens <= 2048, "{server} + {max_tokens}");
    assert!(
        sent[1].content.contains("(step 63,"),
        "the latest visit is kept"
    );
    assert_eq!(stats(&p).prompt_cuts, 1);
    // A window the fixed prompt alone fills: refused before any call.
    let p = OpenAiPlanner::new(OpenAiConfig {
        context_tokens: 600,
        max_tokens: 100,
        ..cfg
    })
    .unwrap();
    let e = bounded(p.plan(&r)).await.unwrap_err();
    assert!(matches!(e, PlanError::ContextTooSmall { .. }), "{e}");
    assert!(!e.retryable());
    assert_eq!(mock.seen.lock().unwrap().bodies.len(), 1);
}

/// Waits until the scripted server has seen `n` calls.
async fn calls_seen(mock: &Mock, n: usize) {
    bounded(async {
        while mock.seen.lock().unwrap().bodies.len() < n {
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    })
    .await;
}

#[tokio::test]
async fn one_slot_a_bounded_queue_and_busy_at_once_over_it() {
    let (url, mock) = bounded(serve(vec![Script::Hang(Duration::from_millis(600))])).await;
    std::env::set_var("SFCO_TEST_KEY_BUSY", "k");
    let p = OpenAiPlanner::new(OpenAiConfig {
        max_in_flight: 1,
        max_queued: 1,
        ..config(&url, "SFCO_TEST_KEY_BUSY")
    })
    .unwrap();
    let robot = |name: &str| PlanRequest {
        robot: name.into(),
        ..req()
    };
    let (p1, p2) = (p.clone(), p.clone());
    let first = tokio::spawn(async move { p1.plan(&robot("r1")).await });
    calls_seen(&mock, 1).await;
    let second = tokio::spawn(async move { p2.plan(&robot("r2")).await });
    tokio::time::sleep(Duration::from_millis(100)).await;
    // Slot and queue taken: refused at once, not after the calls ahead.
    let t0 = Instant::now();
    let e = bounded(p.plan(&robot("r3"))).await.unwrap_err();
    assert!(
        t0.elapsed() < Duration::from_millis(200),
        "{:?}",
        t0.elapsed()
    );
    assert!(matches!(e, PlanError::Busy { .. }), "{e}");
    assert!(!e.retryable());
    assert!(e.to_string().contains("busy"), "{e}");
    // The two others are served, one after the other.
    bounded(first).await.unwrap().unwrap();
    bounded(second).await.unwrap().unwrap();
    assert_eq!(mock.seen.lock().unwrap().bodies.len(), 2);
    let s = stats(&p);
    assert_eq!((s.llm_busy, s.llm_valid), (1, 2));
    // The second waited for the first's slot.
    assert!(s.queue_wait_ms_p99 >= 300.0, "{}", s.queue_wait_ms_p99);
}

#[tokio::test]
async fn a_newer_request_of_the_robot_drops_the_older_call() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    // A scripted server on a bare socket: the first connection is never answered and
    // reports when the client closes it; later ones are answered with a plan.
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (closed_tx, closed_rx) = tokio::sync::oneshot::channel::<()>();
    let (first_tx, first_rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(async move {
        let (mut first, _) = listener.accept().await.unwrap();
        let mut buf = vec![0u8; 1 << 16];
        let n = first.read(&mut buf).await.unwrap();
        assert!(n > 0);
        first_tx.send(()).ok();
        tokio::spawn(async move {
            // Drain until EOF: the client dropped the call.
            while first.read(&mut buf).await.is_ok_and(|n| n > 0) {}
            closed_tx.send(()).ok();
        });
        loop {
            let (mut conn, _) = listener.accept().await.unwrap();
            tokio::spawn(async move {
                let mut buf = vec![0u8; 1 << 16];
                let mut got = Vec::new();
                // Read the head and the body (Content-Length).
                loop {
                    let n = conn.read(&mut buf).await.unwrap_or(0);
                    if n == 0 {
                        return;
                    }
                    got.extend_from_slice(&buf[..n]);
                    let text = String::from_utf8_lossy(&got).to_string();
                    if let Some(head_end) = text.find("\r\n\r\n") {
                        let len = text[..head_end]
                            .lines()
                            .find_map(|l| {
                                let l = l.to_ascii_lowercase();
                                l.strip_prefix("content-length:")
                                    .map(|v| v.trim().parse::<usize>().unwrap())
                            })
                            .unwrap_or(0);
                        if got.len() >= head_end + 4 + len {
                            break;
                        }
                    }
                }
                let body = completion(GOOD).to_string();
                let resp = format!(
                    "HTTP/1.1 200 OK\r\ncontent-type: application/json\r\ncontent-length: {}\r\n\r\n{body}",
                    body.len()
                );
                conn.write_all(resp.as_bytes()).await.ok();
            });
        }
    });
    let p = OpenAiPlanner::with_api_key(
        OpenAiConfig {
            max_in_flight: 1,
            timeout_ms: 10_000,
            ..config(&format!("http://{addr}/v1"), "")
        },
        None,
    )
    .unwrap();
    let p1 = p.clone();
    let older = tokio::spawn(async move {
        let r = PlanRequest {
            request_id: 1,
            ..req()
        };
        p1.plan(&r).await
    });
    bounded(first_rx).await.unwrap();
    let newer = PlanRequest {
        request_id: 2,
        ..req()
    };
    let t0 = Instant::now();
    let plan = bounded(p.plan(&newer)).await.unwrap();
    // The newer one got the only slot at once, not after the older one's timeout.
    assert!(t0.elapsed() < Duration::from_secs(2), "{:?}", t0.elapsed());
    assert_eq!(plan.goal, "refrigerator");
    let e = bounded(older).await.unwrap().unwrap_err();
    assert!(matches!(e, PlanError::Superseded { .. }), "{e}");
    assert!(e.to_string().contains("superseded"), "{e}");
    assert!(!e.retryable());
    // ... and its HTTP connection was closed.
    bounded(closed_rx).await.unwrap();
    assert_eq!(stats(&p).llm_superseded, 1);
}
