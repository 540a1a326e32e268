//! Record then replay reproduces plans and usage exactly.

use sfco_benchdata::{load_r2r, resolve_data_dir};
use sfco_cloud::record::{RecordLine, Recording, ReplayPlanner};
use sfco_cloud::{Backend, PlanError};
use sfco_planner::prompt::{build_messages, request_hash};
use sfco_planner::RulesConfig;
use sfco_shared::msg::{PlanOptions, PlanRequest, Trigger};
use std::path::PathBuf;
use std::time::Duration;

fn req(instruction: &str, history: &[&str], options: PlanOptions) -> PlanRequest {
    PlanRequest {
        robot: "r1".into(),
        episode: "e1".into(),
        request_id: 1,
        step: 0,
        trigger: Trigger::Initial,
        instruction: instruction.into(),
        history: history.iter().map(|s| (*s).to_owned()).collect(),
        perceived: vec![],
        options,
        world: None,
    }
}

fn temp(name: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("sfco-{name}-{}.jsonl", std::process::id()));
    std::fs::remove_file(&p).ok();
    p
}

async fn bounded<T>(f: impl std::future::Future<Output = T>) -> T {
    tokio::time::timeout(Duration::from_secs(60), f)
        .await
        .expect("test step timed out")
}

#[tokio::test]
async fn replay_reproduces_a_recorded_rules_run() {
    let data = resolve_data_dir(None).unwrap();
    let rules = sfco_cloud::rules_backend(
        sfco_benchdata::stats::train_stats(&data).unwrap(),
        RulesConfig::default(),
    )
    .unwrap();
    let path = temp("record-rules");
    let rec = Recording::new(rules, &path).unwrap();
    let r2r = load_r2r(&data.join("r2r/R2R_val_seen.json")).unwrap();
    let mut requests = Vec::new();
    for (k, p) in r2r.iter().take(40).enumerate() {
        let options = PlanOptions {
            no_chain: k % 5 == 1,
            no_object_skill: k % 7 == 2,
            no_world: false,
            places: false,
        };
        requests.push(req(&p.instructions[0], &[], options));
        requests.push(req(
            &p.instructions[1],
            &["doorway"],
            PlanOptions::default(),
        ));
    }
    let mut recorded = Vec::new();
    for r in &requests {
        recorded.push(bounded(rec.plan(r)).await.unwrap());
    }
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(text.lines().count(), requests.len());
    let first: RecordLine = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    assert_eq!(first.planner, "rules");
    assert_eq!(
        first.request_hash,
        request_hash(&build_messages(&requests[0]))
    );
    assert_eq!(first.usage, recorded[0].usage);

    let replay = ReplayPlanner::load(&path).unwrap();
    assert_eq!(replay.name(), "replay");
    for (k, (r, want)) in requests.iter().zip(&recorded).enumerate() {
        // other robot and request ids: same hash
        let mut r = r.clone();
        r.robot = format!("robot-{k}");
        r.request_id = 1000 + k as u64;
        r.episode = "elsewhere".into();
        let got = bounded(replay.plan(&r)).await.unwrap();
        assert_eq!(&got, want, "request {k}");
    }
    std::fs::remove_file(&path).ok();
}

#[tokio::test]
async fn unknown_request_is_a_clear_non_retryable_error() {
    let data = resolve_data_dir(None).unwrap();
    let rules = sfco_cloud::rules_backend(
        sfco_benchdata::stats::train_stats(&data).unwrap(),
        RulesConfig::default(),
    )
    .unwrap();
    let path = temp("record-unknown");
    let rec = Recording::new(rules, &path).unwrap();
    let known = req("Stop at the fridge.", &[], PlanOptions::default());
    bounded(rec.plan(&known)).await.unwrap();
    let replay = ReplayPlanner::load(&path).unwrap();
    assert_eq!(replay.len(), 1);
    let unknown = req("Stop at the sofa.", &[], PlanOptions::default());
    let e = bounded(replay.plan(&unknown)).await.unwrap_err();
    assert!(matches!(e, PlanError::NoReplayEntry { .. }), "{e}");
    assert!(!e.retryable());
    let s = e.to_string();
    assert!(s.contains(&request_hash(&build_messages(&unknown))), "{s}");
    assert!(s.contains(&path.display().to_string()), "{s}");
    // the same instruction with other options is another request
    let other = req(
        "Stop at the fridge.",
        &[],
        PlanOptions {
            no_chain: true,
            no_object_skill: false,
            no_world: false,
            places: false,
        },
    );
    assert!(bounded(replay.plan(&other)).await.is_err());
    std::fs::remove_file(&path).ok();
}

#[tokio::test]
async fn repeated_prompts_are_answered_in_recorded_order() {
    let path = temp("record-order");
    let r = req("Stop at the fridge.", &[], PlanOptions::default());
    let prompt = build_messages(&r);
    let line = |goal: &str, tokens: u32| RecordLine {
        request_hash: request_hash(&prompt),
        prompt: prompt.clone(),
        reply: format!(
            r#"{{"goal": "{goal}", "reasoning": "r", "chain": [{{"object": "{goal}", "skill": "stop", "imagined": []}}]}}"#
        ),
        usage: sfco_shared::msg::Usage {
            prompt_tokens: tokens,
            completion_tokens: 1,
            latency_ms: 1.5,
            calls: 1,
        },
        latency_ms: 1.5,
        planner: "openai:m".into(),
        provider_usage: None,
        replies: Vec::new(),
        error: None,
    };
    let text = [line("sofa", 1), line("bed", 2)]
        .iter()
        .map(|l| serde_json::to_string(l).unwrap())
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&path, text).unwrap();
    let replay = ReplayPlanner::load(&path).unwrap();
    let mut goals = Vec::new();
    for _ in 0..3 {
        goals.push(bounded(replay.plan(&r)).await.unwrap().goal);
    }
    assert_eq!(goals, ["sofa", "bed", "bed"]);
    std::fs::remove_file(&path).ok();
}

#[test]
fn corrupt_or_tampered_files_are_rejected_with_the_line() {
    let path = temp("record-corrupt");
    std::fs::write(&path, "{\"request_hash\": 3}\n").unwrap();
    let e = ReplayPlanner::load(&path).unwrap_err();
    assert!(e.to_string().contains("line 1"), "{e}");
    let r = req("Stop at the fridge.", &[], PlanOptions::default());
    let l = RecordLine {
        request_hash: "0".repeat(64),
        prompt: build_messages(&r),
        reply: "{}".into(),
        usage: Default::default(),
        latency_ms: 0.0,
        planner: "x".into(),
        provider_usage: None,
        replies: Vec::new(),
        error: None,
    };
    std::fs::write(&path, format!("\n{}\n", serde_json::to_string(&l).unwrap())).unwrap();
    let e = ReplayPlanner::load(&path).unwrap_err();
    assert!(
        e.to_string().contains("line 2") && e.to_string().contains("does not match"),
        "{e}"
    );
    let missing = ReplayPlanner::load(temp("record-missing")).unwrap_err();
    assert!(matches!(missing, PlanError::ReplayFile { .. }));
    std::fs::remove_file(&path).ok();
}
