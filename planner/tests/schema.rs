//! `planner/plan.schema.json` agrees with the Rust side.

use serde_json::Value;
use sfco_planner::reply::{
    parse_reply, MAX_CHAIN, MAX_IMAGINED, MAX_LABEL_CHARS, MAX_REASONING_CHARS, REQUIRED_FIELDS,
    REQUIRED_SUBGOAL_FIELDS,
};
use sfco_shared::msg::{PlanOptions, Skill};

fn schema() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/plan.schema.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn strings(v: &Value) -> Vec<&str> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap())
        .collect()
}

#[test]
fn schema_matches_the_validator() {
    let s = schema();
    assert_eq!(s["type"], "object");
    assert_eq!(strings(&s["required"]), REQUIRED_FIELDS);
    let p = &s["properties"];
    assert_eq!(p["goal"]["maxLength"], MAX_LABEL_CHARS);
    assert_eq!(p["goal"]["minLength"], 1);
    assert_eq!(p["reasoning"]["maxLength"], MAX_REASONING_CHARS);
    assert_eq!(p["reasoning"]["minLength"], 1);
    let chain = &p["chain"];
    assert_eq!(chain["minItems"], 1);
    assert_eq!(chain["maxItems"], MAX_CHAIN);
    let item = &chain["items"];
    assert_eq!(strings(&item["required"]), REQUIRED_SUBGOAL_FIELDS);
    assert_eq!(item["properties"]["object"]["maxLength"], MAX_LABEL_CHARS);
    let skills = strings(&item["properties"]["skill"]["enum"]);
    assert_eq!(skills, Skill::ALL.map(Skill::as_str));
    for s in &skills {
        assert!(s.parse::<Skill>().is_ok());
    }
    let imagined = &item["properties"]["imagined"];
    assert_eq!(imagined["maxItems"], MAX_IMAGINED);
    assert_eq!(imagined["items"]["maxLength"], MAX_LABEL_CHARS);
    assert_eq!(
        serde_json::to_value(Skill::TurnLeft).unwrap(),
        Value::from("turn_left")
    );
}

#[test]
fn limits_of_the_schema_are_enforced_by_the_parser() {
    let ok = |goal: &str, reasoning: &str, n: usize, imagined: usize| {
        let sg = format!(
            r#"{{"object": "sofa", "skill": "stop", "imagined": [{}]}}"#,
            vec!["\"tv\""; imagined].join(",")
        );
        let raw = format!(
            r#"{{"goal": "{goal}", "reasoning": "{reasoning}", "chain": [{}]}}"#,
            vec![sg; n].join(",")
        );
        parse_reply(&raw, PlanOptions::default()).is_ok()
    };
    let g64 = "g".repeat(MAX_LABEL_CHARS);
    let g65 = "g".repeat(MAX_LABEL_CHARS + 1);
    let r_max = "r".repeat(MAX_REASONING_CHARS);
    let r_over = "r".repeat(MAX_REASONING_CHARS + 1);
    assert!(ok(&g64, &r_max, MAX_CHAIN, MAX_IMAGINED));
    assert!(!ok(&g65, "r", 1, 0));
    assert!(!ok("g", &r_over, 1, 0));
    assert!(!ok("g", "", 1, 0));
    assert!(!ok("g", "r", 0, 0));
    assert!(!ok("g", "r", MAX_CHAIN + 1, 0));
    assert!(!ok("g", "r", 1, MAX_IMAGINED + 1));
    // every required field is required
    for f in REQUIRED_FIELDS {
        let mut v: Value = serde_json::from_str(
            r#"{"goal": "g", "reasoning": "r", "chain": [{"object": "a", "skill": "stop", "imagined": []}]}"#,
        )
        .unwrap();
        v.as_object_mut().unwrap().remove(f);
        assert!(
            parse_reply(&v.to_string(), PlanOptions::default()).is_err(),
            "{f}"
        );
    }
    for f in REQUIRED_SUBGOAL_FIELDS {
        let mut v: Value = serde_json::from_str(
            r#"{"goal": "g", "reasoning": "r", "chain": [{"object": "a", "skill": "stop", "imagined": []}]}"#,
        )
        .unwrap();
        v["chain"][0].as_object_mut().unwrap().remove(f);
        assert!(
            parse_reply(&v.to_string(), PlanOptions::default()).is_err(),
            "{f}"
        );
    }
}
