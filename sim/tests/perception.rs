//! The describer and the detector choice from the command line: `--captions true` makes
//! the robot send scene texts, counted in V-Tok and V-Time, `--detector` picks the
//! detector, and a detector that does not exist is refused naming the choices.

use std::process::Command;

fn eval(out: &std::path::Path, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sfco-sim"))
        .args([
            "eval",
            "--split",
            "r2r_train",
            "--limit",
            "4",
            "--agent",
            "sfco",
        ])
        .args(extra)
        .arg("--out")
        .arg(out)
        .env("RUST_LOG", "warn")
        .output()
        .expect("sfco-sim runs")
}

fn summary(out: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json parses")
}

#[test]
fn captions_cost_vision_tokens_and_the_detector_is_chosen_on_the_command_line() {
    let dir = std::env::temp_dir().join(format!("sfco-perception-{}", std::process::id()));
    let (off, on) = (dir.join("off"), dir.join("on"));
    assert!(eval(&off, &[]).status.success());
    let run = eval(&on, &["--detector", "both", "--captions", "true"]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let (off, on) = (summary(&off), summary(&on));
    assert_eq!(
        off["V_Tok"].as_f64(),
        Some(0.0),
        "no captioner, no vision tokens"
    );
    let v_tok = on["V_Tok"].as_f64().expect("V_Tok");
    // Every step captions at least the view ahead: 577 tokens each.
    assert!(v_tok >= 577.0, "V_Tok {v_tok}");
    assert!(on["V_Time"].as_f64() > off["V_Time"].as_f64());

    let bad = eval(&dir.join("bad"), &["--detector", "lidar"]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("reverie, detr or both"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
