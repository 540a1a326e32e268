//! `shared/schemas/*.schema.json` agree with the messages: every field a message writes is
//! in its schema and nothing else, the version range and the scene limit are the code's.

use serde_json::Value;
use sfco_shared::msg::*;
use sfco_shared::wire;
use std::collections::BTreeSet;

fn schema(name: &str) -> Value {
    let path = format!("{}/schemas/{name}.schema.json", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn keys(v: &Value) -> BTreeSet<String> {
    v.as_object().unwrap().keys().cloned().collect()
}

fn check_top(s: &Value, json: &Value) {
    assert_eq!(keys(&s["properties"]), keys(json));
    let version = &s["properties"]["version"];
    assert_eq!(version["minimum"], OLDEST_ROBOT_PROTOCOL_VERSION);
    assert_eq!(version["maximum"], ROBOT_PROTOCOL_VERSION);
    for r in s["required"].as_array().unwrap() {
        assert!(json.get(r.as_str().unwrap()).is_some(), "{r}");
    }
}

#[test]
fn the_detections_schema_matches_the_message() {
    let det = Detections {
        objects: vec![Detection {
            label: "sofa".into(),
            score: 0.5,
            position_m: [1.0, 0.0, 0.0],
            dist_m: 1.0,
            bearing_rad: 0.0,
            elevation_rad: 0.0,
            track_id: None,
        }],
        ..Default::default()
    };
    let json: Value = serde_json::from_slice(&wire::encode_json(&det).unwrap()).unwrap();
    let s = schema("detections");
    check_top(&s, &json);
    let item = &s["properties"]["objects"]["items"]["properties"];
    assert_eq!(keys(item), keys(&json["objects"][0]));
    assert_eq!(s["properties"]["scene"]["maxLength"], MAX_SCENE_BYTES);
}

#[test]
fn the_candidates_schema_matches_the_message() {
    let c = Candidates {
        candidates: vec![Candidate::default()],
        ..Default::default()
    };
    let json: Value = serde_json::from_slice(&wire::encode_json(&c).unwrap()).unwrap();
    let s = schema("candidates");
    check_top(&s, &json);
    let item = &s["properties"]["candidates"]["items"]["properties"];
    assert_eq!(keys(item), keys(&json["candidates"][0]));
    assert_eq!(item["scene"]["maxLength"], MAX_SCENE_BYTES);
    assert_eq!(
        item["id"]["maxLength"],
        sfco_shared::candidates::MAX_ID_CHARS
    );
}
