//! What the learned files of the edge share (the first-move model and the pacing
//! prior): a small versioned JSON file that the build embeds,
//! checked when read, which a robot may replace with a file of its own (`--first-move
//! FILE`, `--pacing FILE`). The navigator's `Learned` carries the ones in use into
//! it.

use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a learned file's text is not one this build can use; `E` is the kind's own
/// [`LearnedFile::Invalid`].
#[derive(Debug, Error)]
pub enum LearnedError<E> {
    /// Not JSON, or not a file of this kind.
    #[error("not {what} ({error}); make one with `{command}`")]
    Parse {
        /// The kind ([`LearnedFile::WHAT`]).
        what: &'static str,
        /// The command that makes one ([`LearnedFile::COMMAND`]).
        command: &'static str,
        error: serde_json::Error,
    },
    /// Read, but its format, version or values are wrong.
    #[error(transparent)]
    Invalid(E),
}

/// Why a learned file cannot be loaded; both name the file.
#[derive(Debug, Error)]
pub enum LoadError<E> {
    #[error("{}: {error}", path.display())]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{}: {error}", path.display())]
    Bad {
        path: PathBuf,
        error: LearnedError<E>,
    },
}

/// A learned file's contents.
pub trait LearnedFile: DeserializeOwned {
    /// What it is, for errors ("a first-move model").
    const WHAT: &'static str;
    /// The command that makes one.
    const COMMAND: &'static str;
    /// The file the build embeds (`include_str!`).
    const EMBEDDED: &'static str;
    /// What [`LearnedFile::validate`] finds wrong.
    type Invalid: std::error::Error;
    /// Checks format, version and values.
    fn validate(&self) -> Result<(), Self::Invalid>;
    /// What it was fitted on (for people).
    fn fitted_on(&self) -> &str;

    /// The file this build embeds, parsed and checked. A bad one is a build defect (a
    /// test of each kind checks it), so it panics.
    fn embedded() -> Self {
        from_json(Self::EMBEDDED)
            .unwrap_or_else(|e| panic!("the embedded {} is bad: {e}", Self::WHAT))
    }

    /// Reads and checks a file; errors name it.
    fn load(path: &Path) -> Result<Self, LoadError<Self::Invalid>> {
        load(path)
    }

    /// Parses and checks one.
    fn from_json(text: &str) -> Result<Self, LearnedError<Self::Invalid>> {
        from_json(text)
    }
}

/// Parses and checks one.
pub fn from_json<T: LearnedFile>(text: &str) -> Result<T, LearnedError<T::Invalid>> {
    let v: T = serde_json::from_str(text).map_err(|error| LearnedError::Parse {
        what: T::WHAT,
        command: T::COMMAND,
        error,
    })?;
    v.validate().map_err(LearnedError::Invalid)?;
    Ok(v)
}

/// Reads and checks one; errors name the file.
pub fn load<T: LearnedFile>(path: &Path) -> Result<T, LoadError<T::Invalid>> {
    let text = std::fs::read_to_string(path).map_err(|error| LoadError::Read {
        path: path.to_path_buf(),
        error,
    })?;
    from_json(&text).map_err(|error| LoadError::Bad {
        path: path.to_path_buf(),
        error,
    })
}
