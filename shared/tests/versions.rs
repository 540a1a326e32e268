//! Frames of robot protocol version 1, written the way the release of 368e24f wrote them
//! (its message structs, copied here, and its codec: a varint `u16` version then the
//! bincode 2 standard body), read by today's decoder; and today's replies to such a
//! robot, read with the old structs.

use serde::{Deserialize, Serialize};
use sfco_shared::msg::{self, StopReason};
use sfco_shared::wire;

/// `Candidate` and `Candidates` as 368e24f's `shared/src/msg.rs` had them.
#[derive(Serialize, Deserialize)]
struct OldCandidate {
    id: String,
    position_m: [f32; 3],
    dist_m: f32,
    bearing_rad: f32,
    elevation_rad: f32,
    view_labels: Vec<String>,
}

#[derive(Serialize, Deserialize)]
struct OldCandidates {
    robot: String,
    step: u32,
    stamp_ns: u64,
    at: String,
    candidates: Vec<OldCandidate>,
}

/// `EpisodeReport` as 368e24f had it.
#[derive(Debug, PartialEq, Serialize, Deserialize)]
struct OldReport {
    robot: String,
    episode: String,
    steps: u32,
    stop: Option<StopReason>,
    planner_calls: u32,
    fallbacks: u32,
    l_tok: u64,
    v_tok: u64,
    l_time_s: f64,
    v_time_s: f64,
    step_us: Vec<u32>,
    trigger_rtt_ms: Vec<f32>,
    rejected_detections: u32,
}

fn old_frame<T: Serialize>(version: u16, body: &T) -> Vec<u8> {
    let cfg = bincode::config::standard();
    let mut out = bincode::serde::encode_to_vec(version, cfg).unwrap();
    out.extend(bincode::serde::encode_to_vec(body, cfg).unwrap());
    out
}

#[test]
fn a_version_1_candidates_frame_reads_with_free_space_unknown() {
    let old = OldCandidates {
        robot: "spot1".into(),
        step: 3,
        stamp_ns: 1_765_650_000_000_000_000,
        at: "wp-17".into(),
        candidates: vec![
            OldCandidate {
                id: "wp-18".into(),
                position_m: [1.8, -0.2, 0.0],
                dist_m: 1.81,
                bearing_rad: -0.11,
                elevation_rad: 0.0,
                view_labels: vec![],
            },
            OldCandidate {
                id: "wp-22".into(),
                position_m: [0.1, 2.4, 0.9],
                dist_m: 2.56,
                bearing_rad: 1.53,
                elevation_rad: 0.36,
                view_labels: vec!["stairs".into()],
            },
        ],
    };
    let frame = old_frame(1, &old);
    let (c, version) = wire::decode_versioned::<msg::Candidates>(&frame).unwrap();
    assert_eq!(version, 1);
    assert_eq!(
        (c.robot.as_str(), c.step, c.at.as_str()),
        ("spot1", 3, "wp-17")
    );
    assert_eq!(c.candidates.len(), 2);
    assert_eq!(c.candidates[1].id, "wp-22");
    assert_eq!(c.candidates[1].view_labels, ["stairs"]);
    assert_eq!(c.candidates[1].elevation_rad, 0.36);
    assert!(c.candidates.iter().all(|c| c.free_m == 0.0));
    // The same bytes under today's version do not read: the layouts differ.
    let mut today = frame.clone();
    today[0] = sfco_shared::ROBOT_PROTOCOL_VERSION as u8;
    assert!(wire::decode::<msg::Candidates>(&today).is_err());
}

#[test]
fn a_report_to_a_version_1_robot_reads_with_the_old_struct() {
    let report = msg::EpisodeReport {
        robot: "spot1".into(),
        episode: "demo-1".into(),
        steps: 4,
        stop: Some(StopReason::GoalReached),
        step_us: vec![10, 20],
        input_wait_us: vec![1, 2],
        rejected_candidates: 5,
        trace: vec![msg::StepMark::default()],
        ..Default::default()
    };
    let frame = wire::encode_version(&report, 1).unwrap();
    let cfg = bincode::config::standard();
    let (version, used): (u16, usize) = bincode::serde::decode_from_slice(&frame, cfg).unwrap();
    assert_eq!(version, 1);
    let (old, read): (OldReport, usize) =
        bincode::serde::decode_from_slice(&frame[used..], cfg).unwrap();
    assert_eq!(
        read,
        frame.len() - used,
        "no bytes the old reader does not know"
    );
    assert_eq!((old.episode.as_str(), old.steps), ("demo-1", 4));
    assert_eq!(old.stop, Some(StopReason::GoalReached));
    assert_eq!(old.step_us, [10, 20]);
    // An action has one layout in every version: only the version number differs.
    let action = msg::Action {
        robot: "spot1".into(),
        episode: "demo-1".into(),
        step: 3,
        kind: msg::ActionKind::Stop,
    };
    let v1 = wire::encode_version(&action, 1).unwrap();
    let now = wire::encode(&action).unwrap();
    assert_eq!((v1[0], &v1[1..]), (1, &now[1..]));
}
