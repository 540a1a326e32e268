//! `sfco-benchdata`: readers of the benchmark data files (`../shared/data`, see its
//! README) and the rules planner's statistics made from them. The simulator builds its
//! graphs and detectors on them; the cloud's tests and benches read the benchmark through
//! them too.
//!
//! One module per kind of file, every error naming the file:
//! - [`connectivity`]: `mp3d/connectivity/<scan>_connectivity.json` (the nav graphs) and
//!   `mp3d/scans.txt`;
//! - [`boxes`]: `reverie/bbox/<scan>.json` (the objects seen from each viewpoint);
//! - [`captions`]: `captions/<scan>.json` (a captioner's and DETR's words for each of the
//!   36 views of every viewpoint);
//! - [`tasks`]: the R2R and REVERIE episode files (`r2r/R2R_*.json`,
//!   `reverie/REVERIE_*.json`);
//! - [`stats`]: the rules planner's object statistics from the R2R training scans, and
//!   the file `sfco-sim stats` writes.
//!
//! Data folder precedence: `--data DIR` (or `data` in `config/sim.toml`) > `SFCO_DATA` >
//! `../shared/data` from the current folder. Nothing of the machine that built the binary
//! is looked at; `cargo run` and `cargo test` set `SFCO_DATA` to the workspace's
//! `../shared/data` (`.cargo/config.toml`).

pub mod boxes;
pub mod captions;
pub mod connectivity;
pub mod stats;
pub mod tasks;

pub use boxes::{boxes_path, load_boxes, BoxObject, ScanBoxes};
pub use connectivity::{connectivity_path, load_connectivity, load_scans, ConnectivityEntry};
pub use tasks::{load_r2r, load_reverie, R2rPath, ReveriePath};

use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum DataError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("malformed {path}: {source}")]
    Parse {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("invalid {path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error(
        "no data folder: tried {tried:?}; pass --data DIR or set SFCO_DATA to the folder \
         holding mp3d/, r2r/ and reverie/"
    )]
    NoDataDir { tried: Vec<PathBuf> },
}

/// Finds the data folder (see the module docs for the precedence).
pub fn resolve_data_dir(cli: Option<&Path>) -> Result<PathBuf, DataError> {
    let mut tried = Vec::new();
    let mut candidates: Vec<PathBuf> = Vec::new();
    if let Some(p) = cli {
        candidates.push(p.to_path_buf());
    } else if let Some(p) = std::env::var_os("SFCO_DATA") {
        candidates.push(PathBuf::from(p));
    } else {
        candidates.push(PathBuf::from("../shared/data"));
    }
    for c in candidates {
        if c.join("mp3d").is_dir() {
            return Ok(c);
        }
        tried.push(c);
    }
    Err(DataError::NoDataDir { tried })
}

/// Reads and parses one JSON file.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, DataError> {
    let bytes = std::fs::read(path).map_err(|source| DataError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_slice(&bytes).map_err(|source| DataError::Parse {
        path: path.to_path_buf(),
        source,
    })
}
