//! What the learned files of the edge share ([`crate::first_move::FirstMoveModel`],
//! [`crate::pacing::PacingPrior`]): a small versioned JSON file that the build embeds,
//! checked when read, which a process may replace once, before its first episode, with
//! a file of its own (`--first-move FILE`, `--pacing FILE`).

use serde::de::DeserializeOwned;
use std::path::Path;
use std::sync::OnceLock;

/// A learned file's contents.
pub trait LearnedFile: DeserializeOwned + PartialEq + Send + Sync + 'static {
    /// What it is, for errors ("a first-move model").
    const WHAT: &'static str;
    /// The command that makes one.
    const COMMAND: &'static str;
    /// Checks format, version and values.
    fn validate(&self) -> Result<(), String>;
    /// What it was fitted on (for people).
    fn fitted_on(&self) -> &str;
    /// The file the build embeds (`include_str!`).
    const EMBEDDED: &'static str;
    /// This kind's embedded and installed files.
    fn slot() -> &'static Slot<Self>;

    /// The file this build embeds.
    fn embedded() -> &'static Self {
        Self::slot().embedded(Self::EMBEDDED)
    }

    /// The file this process uses: the one [`Self::install`]ed (`--first-move FILE`,
    /// `--pacing FILE`), else the embedded one.
    fn active() -> &'static Self {
        Self::slot().active(Self::EMBEDDED)
    }

    /// Makes `self` this process's file ([`Self::active`]) from now on, for navigators
    /// made after this (call it before the first episode). A second call with another
    /// is refused: episodes already running use the first.
    fn install(self) -> Result<(), String> {
        Self::slot().install(self)
    }

    /// Reads `path` and installs it, logging what it was fitted on.
    fn install_file(path: &Path) -> Result<(), String> {
        install_file(Self::slot(), path)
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

/// The embedded file of a kind, and the one a process installed over it.
pub struct Slot<T> {
    embedded: OnceLock<T>,
    installed: OnceLock<T>,
}

impl<T: LearnedFile> Slot<T> {
    pub const fn new() -> Self {
        Slot {
            embedded: OnceLock::new(),
            installed: OnceLock::new(),
        }
    }

    /// The embedded file, parsed and checked once (a test of each kind checks it).
    pub fn embedded(&self, text: &'static str) -> &T {
        self.embedded.get_or_init(|| {
            from_json(text).unwrap_or_else(|e| panic!("the embedded {} is bad: {e}", T::WHAT))
        })
    }

    /// The installed file, else the embedded one.
    pub fn active(&self, text: &'static str) -> &T {
        match self.installed.get() {
            Some(v) => v,
            None => self.embedded(text),
        }
    }

    /// Makes `v` the active file from now on. A second call with another is refused:
    /// episodes already running use the first.
    pub fn install(&self, v: T) -> Result<(), String> {
        v.validate()?;
        match self.installed.set(v) {
            Ok(()) => Ok(()),
            Err(v) if self.installed.get() == Some(&v) => Ok(()),
            Err(_) => Err(format!(
                "another {} is already in use in this process",
                T::WHAT.trim_start_matches("a ")
            )),
        }
    }
}

impl<T: LearnedFile> Default for Slot<T> {
    fn default() -> Self {
        Self::new()
    }
}

/// Loads the file at `path` and installs it in `slot`, logging what it was fitted on.
pub fn install_file<T: LearnedFile>(slot: &Slot<T>, path: &Path) -> Result<(), String> {
    let v: T = load(path)?;
    tracing::info!(file = %path.display(), fitted_on = v.fitted_on(), "{}", T::WHAT);
    slot.install(v)
        .map_err(|e| format!("{}: {e}", path.display()))
}
