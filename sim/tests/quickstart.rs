//! The README's quick start runs as written: its first command, read out of the README
//! (so the two cannot drift), is run with the `sfco-sim` cargo built for this test on
//! `--limit 5` into a temporary `--out`, and writes the three files the README names.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

mod common;

use common::{sim, wait_with_timeout, Guard};

/// The prefix of the quick start's first command: everything after it is `sfco-sim`'s.
const CARGO_RUN: &str = "cargo run --release -p sfco-sim -- ";

fn readme() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../README.md");
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

/// The first command of the first code block under `## Quick start`: its first line that
/// is neither blank nor a comment.
fn first_command(readme: &str) -> Option<&str> {
    readme
        .lines()
        .skip_while(|l| l.trim_end() != "## Quick start")
        .skip(1)
        .take_while(|l| !l.starts_with("## "))
        .skip_while(|l| !l.starts_with("```"))
        .skip(1)
        .take_while(|l| !l.starts_with("```"))
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
}

/// `sfco-sim`'s arguments in a `cargo run ... -- ARGS` command, with `--out`'s value
/// replaced by `out` (the README's folder would land in the source tree).
fn sim_args(command: &str, out: &Path) -> Vec<String> {
    let rest = command.strip_prefix(CARGO_RUN).unwrap_or_else(|| {
        panic!("the quick start's first command is not {CARGO_RUN}...: {command}")
    });
    let mut args: Vec<String> = rest.split_whitespace().map(String::from).collect();
    assert!(
        !args.iter().any(|a| a == "--limit"),
        "the quick start runs the whole split: {command}"
    );
    let at = args
        .iter()
        .position(|a| a == "--out")
        .unwrap_or_else(|| panic!("the quick start names no --out: {command}"));
    assert!(at + 1 < args.len(), "--out has no value: {command}");
    args[at + 1] = out.to_str().expect("a UTF-8 temp dir").to_string();
    args
}

#[test]
fn the_quick_starts_first_command_runs_on_five_episodes() {
    let readme = readme();
    let command = first_command(&readme).expect("the README has a quick start command");
    let out = std::env::temp_dir().join(format!("sfco-quickstart-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let args = sim_args(command, &out);

    let mut run = Guard::new(
        Command::new(sim())
            .args(&args)
            .args(["--limit", "5"])
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .spawn()
            .expect("sfco-sim starts"),
    );
    let status = wait_with_timeout(run.child(), Duration::from_secs(600));
    run.0 = None;
    assert!(
        status.success(),
        "`sfco-sim {}` --limit 5 failed: {status:?}",
        args.join(" ")
    );

    let read = |name: &str| {
        std::fs::read_to_string(out.join(name))
            .unwrap_or_else(|e| panic!("the quick start writes {name}: {e}"))
    };
    let summary: serde_json::Value = serde_json::from_str(&read("summary.json")).unwrap();
    assert_eq!(summary["episodes"], 5, "{summary}");
    let results: serde_json::Value = serde_json::from_str(&read("results.json")).unwrap();
    assert_eq!(
        results.as_array().map(Vec::len),
        Some(5),
        "results.json: {results}"
    );
    assert_eq!(read("episodes.jsonl").lines().count(), 5);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_command_is_read_from_the_first_code_block_of_the_quick_start() {
    let text = "# T\n\n## Quick start\n\n```sh\n# 1. a comment\n\ncargo run --release -p \
                sfco-sim -- eval --split s --out runs/x\ncargo test\n```\n\n## Next\n";
    let command = first_command(text).unwrap();
    assert_eq!(
        sim_args(command, Path::new("/tmp/o")),
        ["eval", "--split", "s", "--out", "/tmp/o"]
    );
    assert_eq!(
        first_command("## Quick start\n\nno block\n\n## Next\n```\nx\n```\n"),
        None
    );
}

#[test]
#[should_panic(expected = "names no --out")]
fn a_command_without_out_is_refused() {
    sim_args(
        "cargo run --release -p sfco-sim -- eval",
        Path::new("/tmp/o"),
    );
}
