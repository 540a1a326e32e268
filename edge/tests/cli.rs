//! `sfco-edge` as a user runs it: `--help`, and `confidence` checked against the
//! reference implementation of Algorithm 1 on many inputs.

use sfco_shared::bridge::{compute, BoundKind};
use std::path::PathBuf;
use std::process::Command;

fn edge() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sfco-edge"))
}

fn write(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sfco-edge-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn help_lists_the_confidence_command_and_the_robot_flags() {
    let out = edge().arg("--help").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for needle in ["confidence", "--robot", "--tau", "--connect", "--listen"] {
        assert!(text.contains(needle), "--help lacks {needle}:\n{text}");
    }
    let out = edge().args(["confidence", "--help"]).output().unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("--input"));
}

#[test]
fn confidence_agrees_with_the_reference_on_many_histories() {
    let vocab = [
        "chair", "table", "couch", "sofa", "lamp", "bed", "fridge", "tv", "plant",
    ];
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move |n: usize| {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed % n as u64) as usize
    };
    for case in 0..20 {
        let steps = 1 + next(12);
        let mut gp: Vec<Vec<&str>> = Vec::new();
        let mut gi: Vec<Vec<&str>> = Vec::new();
        for _ in 0..steps {
            gp.push((0..next(5)).map(|_| vocab[next(vocab.len())]).collect());
            gi.push((0..next(5)).map(|_| vocab[next(vocab.len())]).collect());
        }
        let input = serde_json::json!({"perceived": gp, "imagined": gi}).to_string();
        let path = write(&format!("case{case}.json"), &input);
        for (flag, kind) in [("paper", BoundKind::Paper), ("psi", BoundKind::Psi)] {
            let out = edge()
                .args(["confidence", "--input"])
                .arg(&path)
                .args(["--bound", flag])
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            let want = serde_json::to_value(compute(kind, &gp, &gi)).unwrap();
            for key in [
                "n",
                "m",
                "p",
                "q",
                "psi_u",
                "psi_a",
                "exponent",
                "bound",
                "confidence",
            ] {
                assert_eq!(got[key], want[key], "case {case} {flag}: {key}");
            }
            let c = got["confidence"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&c));
        }
    }
}

#[test]
fn bad_input_exits_2_with_a_clear_error() {
    let cases = [
        (r#"{"perceived": [["a"]], "imagined": []}"#, "same length"),
        (r#"{"perceived": [["a"]]"#, "malformed"),
        (r#"{"perceived": [["a"]], "imagined": [[3]]}"#, "malformed"),
    ];
    for (i, (text, needle)) in cases.iter().enumerate() {
        let path = write(&format!("bad{i}.json"), text);
        let out = edge()
            .args(["confidence", "--input"])
            .arg(&path)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{text}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{text}: {err}");
        assert!(out.stdout.is_empty());
    }
    let out = edge()
        .args(["confidence", "--input", "/nonexistent/history.json"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/history.json"));
}
