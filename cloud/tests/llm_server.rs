//! The openai planner against a REAL model server (llama.cpp's llama-server with
//! SmolLM2-135M-Instruct, `scripts/llm-server start`). Ignored by default, since it needs
//! the server; run it with
//!
//! ```sh
//! SFCO_LLM_URL=$(scripts/llm-server start | tail -1) \
//!     cargo test -p sfco-cloud --test llm_server -- --ignored --nocapture
//! ```
//!
//! It prints every reply and how it was classified. What it asserts holds whatever the
//! model answers: the server accepts the plan schema as `json_schema`, every call is
//! answered (no timeouts, no HTTP errors), its tokens are counted both ways, and each
//! exchange ends in a plan or in a reply error of a known kind, recorded either way.

use sfco_cloud::openai::{OpenAiConfig, OpenAiPlanner};
use sfco_cloud::record::Recording;
use sfco_cloud::{Backend, PlanError};
use sfco_planner::reply::ReplyError;
use sfco_shared::msg::{PlanOptions, PlanRequest, SeenObject, Trigger, Waypoint, WorldView};
use std::time::Duration;

fn request(i: u64, instruction: &str, world: Option<WorldView>) -> PlanRequest {
    PlanRequest {
        robot: format!("r{i}"),
        episode: format!("e{i}"),
        request_id: i,
        step: 0,
        trigger: Trigger::Initial,
        instruction: instruction.into(),
        history: vec![],
        perceived: vec![SeenObject {
            label: "sofa".into(),
            dist_m: 2.0,
            bearing_rad: 0.3,
        }],
        options: PlanOptions::default(),
        world,
    }
}

fn world() -> WorldView {
    let wp = |id: &str, step: Option<u32>, labels: &[&str], scene: &str| Waypoint {
        id: id.into(),
        position_m: [1.0, 0.5, 0.0],
        step,
        labels: labels.iter().map(|l| (*l).to_owned()).collect(),
        edges: vec![],
        scene: Some(scene.into()),
    };
    WorldView {
        visited: (0..20)
            .map(|i| {
                wp(
                    &format!("v{i}"),
                    Some(i),
                    &["chair", "table", "lamp"],
                    "a living room with a sofa",
                )
            })
            .collect(),
        frontier: (0..20)
            .map(|i| wp(&format!("f{i}"), None, &["door", "stairs"], "a hallway"))
            .collect(),
        at: Some("v19".into()),
        reached: vec![],
    }
}

#[tokio::test]
#[ignore = "needs a real model server: SFCO_LLM_URL=$(scripts/llm-server start | tail -1)"]
async fn a_real_llama_server() {
    let url = std::env::var("SFCO_LLM_URL").expect("SFCO_LLM_URL: the server's base URL");
    let cfg = OpenAiConfig {
        base_url: url,
        model: "SmolLM2-135M-Instruct-Q4_1".into(),
        api_key_env: String::new(),
        context_tokens: 2048,
        max_tokens: 512,
        timeout_ms: 120_000,
        ..OpenAiConfig::default()
    };
    let planner = OpenAiPlanner::new(cfg).unwrap();
    let path = std::env::temp_dir().join(format!("sfco-llm-server-{}.jsonl", std::process::id()));
    std::fs::remove_file(&path).ok();
    let rec = Recording::new(planner.clone(), &path).unwrap();
    let requests = [
        request(
            1,
            "Walk past the sofa and stop at the fridge in the kitchen.",
            None,
        ),
        request(
            2,
            "Go through the doorway, up the stairs and wait next to the lamp in the bedroom.",
            None,
        ),
        request(
            3,
            "Walk through the living room, turn left at the table and stop at the door.",
            Some(world()),
        ),
    ];
    for r in &requests {
        let t0 = std::time::Instant::now();
        let result = tokio::time::timeout(Duration::from_secs(600), rec.plan_traced(r))
            .await
            .expect("the exchange took over 600 s");
        let ms = t0.elapsed().as_millis();
        match &result {
            Ok(ex) => {
                println!(
                    "request {}: PLAN in {ms} ms, {} call(s), o200k {}+{}, provider {:?}\n  reply: {}",
                    r.request_id,
                    ex.plan.usage.calls,
                    ex.plan.usage.prompt_tokens,
                    ex.plan.usage.completion_tokens,
                    ex.provider_usage,
                    ex.reply
                );
                assert!(ex.provider_usage.is_some_and(|u| u.prompt_tokens > 0));
            }
            Err(f) => {
                println!("request {}: FAILED in {ms} ms: {}", r.request_id, f.error);
                let trace = f
                    .trace
                    .as_ref()
                    .expect("a failure after the model answered");
                for (i, reply) in trace.replies.iter().enumerate() {
                    println!("  reply {i}: {reply}");
                }
                match &f.error {
                    PlanError::InvalidAfterRepair { first, second } => {
                        println!("  kinds: {} then {}", first.kind(), second.kind());
                        assert!(ReplyError::KINDS.contains(&first.kind()));
                        assert!(ReplyError::KINDS.contains(&second.kind()));
                    }
                    other => panic!("not a reply error: {other}"),
                }
                assert!(trace.provider_usage.is_some_and(|u| u.prompt_tokens > 0));
            }
        }
    }
    assert_eq!(planner.response_format_mode(), "json_schema");
    let lines = std::fs::read_to_string(&path).unwrap().lines().count();
    assert_eq!(lines, requests.len(), "every exchange is recorded");
    let llm = planner.llm_metrics().unwrap();
    let s = sfco_cloud::metrics::Metrics::with_llm("c", &planner.name(), llm).snapshot();
    println!("{}", serde_json::to_string_pretty(&s).unwrap());
    assert!(s.provider_prompt_tokens > 0 && s.llm_prompt_tokens > 0);
    std::fs::remove_file(&path).ok();
}
