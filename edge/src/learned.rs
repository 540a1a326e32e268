//! What the learned files of the edge share (the first-move model and the pacing
//! prior): a small versioned JSON file that the build embeds,
//! checked when read, which a robot may replace with a file of its own (`--first-move
//! FILE`, `--pacing FILE`). The navigator's `Learned` carries the ones in use into
//! it.

use serde::de::DeserializeOwned;
use std::path::Path;

/// A learned file's contents.
pub trait LearnedFile: DeserializeOwned {
    /// What it is, for errors ("a first-move model").
    const WHAT: &'static str;
    /// The command that makes one.
    const COMMAND: &'static str;
    /// The file the build embeds (`include_str!`).
    const EMBEDDED: &'static str;
    /// Checks format, version and values.
    fn validate(&self) -> Result<(), String>;
    /// What it was fitted on (for people).
    fn fitted_on(&self) -> &str;

    /// The file this build embeds, parsed and checked. A bad one is a build defect (a
    /// test of each kind checks it), so it panics.
    fn embedded() -> Self {
        from_json(Self::EMBEDDED)
            .unwrap_or_else(|e| panic!("the embedded {} is bad: {e}", Self::WHAT))
    }

    /// Reads and checks a file; errors name it.
    fn load(path: &Path) -> Result<Self, String> {
        load(path)
    }

    /// Parses and checks one.
    fn from_json(text: &str) -> Result<Self, String> {
        from_json(text)
    }
}

/// Parses and checks one.
pub fn from_json<T: LearnedFile>(text: &str) -> Result<T, String> {
    let v: T = serde_json::from_str(text)
        .map_err(|e| format!("not {} ({e}); make one with `{}`", T::WHAT, T::COMMAND))?;
    v.validate()?;
    Ok(v)
}

/// Reads and checks one; errors name the file.
pub fn load<T: LearnedFile>(path: &Path) -> Result<T, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    from_json(&text).map_err(|e| format!("{}: {e}", path.display()))
}
