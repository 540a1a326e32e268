//! The simulator's error type.

use crate::data::DataError;
use std::path::PathBuf;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum SimError {
    /// A data file is missing or malformed (the error names the file).
    #[error(transparent)]
    Data(#[from] DataError),
    #[error("scan {scan}: unknown viewpoint {viewpoint}")]
    UnknownViewpoint { scan: String, viewpoint: String },
    #[error("scan {scan}: {message}")]
    BadScan { scan: String, message: String },
    #[error("cannot move from {from} to {to}: not a navigable neighbour")]
    NotANeighbour { from: String, to: String },
    #[error("the episode is over; no further action is accepted")]
    EpisodeOver,
    #[error("unknown split {name:?}; known splits: {known}")]
    UnknownSplit { name: String, known: String },
    #[error("{path}: episode {instr_id}: {message}")]
    BadEpisode {
        path: PathBuf,
        instr_id: String,
        message: String,
    },
    #[error("no episode with instr_id {0} in the split")]
    UnknownEpisode(String),
    #[error("a worker thread panicked")]
    WorkerPanicked,
    #[error("invalid config: {0}")]
    Config(String),
    #[error("cannot read config {path}: {error}")]
    ConfigFile {
        path: PathBuf,
        error: ConfigFileError,
    },
    #[error("cannot serialise the summary fields: {0}")]
    SummaryFields(#[source] serde_json::Error),
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// Why a config file cannot be read.
#[derive(Debug, Error)]
pub enum ConfigFileError {
    #[error("{0}")]
    Read(std::io::Error),
    /// Not TOML, or not a simulator config (unknown fields, wrong types).
    #[error("{0}")]
    Parse(toml::de::Error),
}
