//! The README stays a user's README: its workspace tree names every crate (the members of
//! the root `Cargo.toml`) and every tracked top-level folder (`git ls-files`), it is at
//! most 450 lines, and it links the notes that moved out of it, which exist.
//!
//! The tree may name folders that are not there yet (crates other branches are adding);
//! only a folder that exists and is missing from the tree fails.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;

/// The README's hard length limit, in lines.
const MAX_LINES: usize = 450;

/// The notes the README links to, which must exist.
const LINKED_DOCS: [&str; 2] = ["docs/benchmark.md", "docs/latency.md"];

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn read(path: &str) -> String {
    let full = root().join(path);
    std::fs::read_to_string(&full).unwrap_or_else(|e| panic!("reading {}: {e}", full.display()))
}

/// The lines of the tree: the first code block under `## Workspace`, before the next
/// `## ` heading.
fn workspace_section(readme: &str) -> Vec<&str> {
    readme
        .lines()
        .skip_while(|l| l.trim_end() != "## Workspace")
        .skip(1)
        .take_while(|l| !l.starts_with("## "))
        .skip_while(|l| !l.starts_with("```"))
        .skip(1)
        .take_while(|l| !l.starts_with("```"))
        .collect()
}

/// The folders the tree names: the first word of a line, when it ends in `/`
/// (`shared/      sfco-shared: ...` names `shared`).
fn tree_folders(section: &[&str]) -> BTreeSet<String> {
    section
        .iter()
        .filter_map(|l| l.split_whitespace().next())
        .filter_map(|w| w.strip_suffix('/'))
        .map(str::to_string)
        .collect()
}

/// The workspace members of a root `Cargo.toml`.
fn members(cargo_toml: &str) -> Vec<String> {
    let doc: toml::Table = cargo_toml.parse().expect("the root Cargo.toml parses");
    doc["workspace"]["members"]
        .as_array()
        .expect("[workspace] members is a list")
        .iter()
        .map(|m| m.as_str().expect("a member is a path").to_string())
        .collect()
}

/// The first path component of every tracked path that lies in a folder.
fn top_folders<'a>(paths: impl Iterator<Item = &'a str>) -> BTreeSet<String> {
    paths
        .filter_map(|p| p.split_once('/'))
        .map(|(first, _)| first.to_string())
        .collect()
}

fn tracked_top_folders() -> BTreeSet<String> {
    let out = Command::new("git")
        .arg("-C")
        .arg(root())
        .args(["ls-files", "-z"])
        .output()
        .expect("git runs (the test reads the tracked files with git ls-files)");
    assert!(
        out.status.success(),
        "git ls-files failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let listing = String::from_utf8(out.stdout).expect("tracked paths are UTF-8");
    top_folders(listing.split('\0').filter(|p| !p.is_empty()))
}

/// What `expected` names that the tree does not, sorted.
fn missing<'a>(
    expected: impl IntoIterator<Item = &'a String>,
    tree: &BTreeSet<String>,
) -> Vec<String> {
    let mut left: Vec<String> = expected
        .into_iter()
        .filter(|f| !tree.contains(f.as_str()))
        .cloned()
        .collect();
    left.sort();
    left
}

fn readme_tree() -> BTreeSet<String> {
    let readme = read("README.md");
    let section = workspace_section(&readme);
    assert!(
        !section.is_empty(),
        "README.md has no tree (a code block) under \"## Workspace\""
    );
    tree_folders(&section)
}

#[test]
fn every_workspace_member_is_in_the_readme_tree() {
    let members = members(&read("Cargo.toml"));
    assert!(
        members.len() >= 6,
        "members of the root Cargo.toml: {members:?}"
    );
    let left = missing(&members, &readme_tree());
    assert!(
        left.is_empty(),
        "workspace members missing from the README's workspace tree: {left:?}"
    );
}

#[test]
fn every_tracked_top_level_folder_is_in_the_readme_tree() {
    let folders = tracked_top_folders();
    assert!(
        folders.contains(".ci") && folders.contains("tests"),
        "tracked top-level folders: {folders:?}"
    );
    let left = missing(&folders, &readme_tree());
    assert!(
        left.is_empty(),
        "tracked top-level folders missing from the README's workspace tree: {left:?}"
    );
}

#[test]
fn readme_is_at_most_450_lines() {
    let lines = read("README.md").lines().count();
    assert!(
        lines <= MAX_LINES,
        "README.md has {lines} lines; at most {MAX_LINES} (move notes to docs/)"
    );
}

#[test]
fn readme_links_the_benchmark_and_latency_notes_which_exist() {
    let readme = read("README.md");
    for doc in LINKED_DOCS {
        assert!(readme.contains(doc), "README.md does not mention {doc}");
        assert!(root().join(doc).is_file(), "{doc} is linked but missing");
    }
}

// The checks above on hand-made inputs, so each can be seen to fail.

const TREE: &str = "# T\n\n## Workspace\n\n```\nCargo.toml   the workspace\nshared/      \
sfco-shared: messages\n             keys, the bridge (bridge.rs)\n.ci/         run\nros2/        \
not there yet\n```\n\nsim/ is mentioned in prose, not in the tree\n\n## Configuration\n\nedge/ \
after the section\n";

#[test]
fn the_tree_names_the_first_word_of_each_line_of_its_block_that_ends_in_a_slash() {
    let tree = tree_folders(&workspace_section(TREE));
    let want: BTreeSet<String> = ["shared", ".ci", "ros2"].map(String::from).into();
    assert_eq!(tree, want);
}

#[test]
fn a_member_or_folder_missing_from_the_tree_is_reported() {
    let tree = tree_folders(&workspace_section(TREE));
    let members = members("[workspace]\nmembers = [\"shared\", \"edge\", \"cloud\"]\n");
    assert_eq!(missing(&members, &tree), ["cloud", "edge"]);
    let folders = top_folders(
        [
            "Cargo.toml",
            ".ci/run",
            ".cargo/config.toml",
            "shared/src/lib.rs",
            "x",
        ]
        .into_iter(),
    );
    assert_eq!(missing(&folders, &tree), [".cargo"]);
    assert!(missing(&["ros2".to_string()], &tree).is_empty());
}

#[test]
fn a_readme_without_a_workspace_section_has_no_tree() {
    assert!(workspace_section("# T\n\n## Quick start\n\n```\nshared/ x\n```\n").is_empty());
    assert!(
        workspace_section("## Workspace\n\nno tree\n\n## Next\n\n```\nshared/\n```\n").is_empty()
    );
}
