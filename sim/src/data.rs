//! Readers of the benchmark data files (`../shared/data`, see its README).
//!
//! Only file formats live here: the simulator builds graphs and detectors on top, and
//! [`crate::stats`] the offline planner's object statistics. Every error names the file.
//!
//! Data folder precedence: `--data DIR` (or `data` in `config/sim.toml`) > `SFCO_DATA` >
//! `../shared/data` from the current folder. Nothing of the machine that built the binary
//! is looked at; `cargo run` and `cargo test` set `SFCO_DATA` to the workspace's
//! `../shared/data` (`.cargo/config.toml`).

use serde::{Deserialize, Deserializer};
use std::collections::BTreeMap;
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

/// One entry of `mp3d/connectivity/<scan>_connectivity.json`.
#[derive(Debug, Clone, Deserialize)]
pub struct ConnectivityEntry {
    pub image_id: String,
    /// 4x4 row-major camera-to-world; position is `pose[3], pose[7], pose[11]`.
    pub pose: Vec<f64>,
    pub included: bool,
    pub unobstructed: Vec<bool>,
    pub visible: Vec<bool>,
    #[serde(default)]
    pub height: f64,
}

pub fn connectivity_path(data: &Path, scan: &str) -> PathBuf {
    data.join("mp3d/connectivity")
        .join(format!("{scan}_connectivity.json"))
}

/// Reads a connectivity file and checks its shape (16-element poses, square adjacency).
pub fn load_connectivity(data: &Path, scan: &str) -> Result<Vec<ConnectivityEntry>, DataError> {
    let path = connectivity_path(data, scan);
    let entries: Vec<ConnectivityEntry> = read_json(&path)?;
    let n = entries.len();
    for (i, e) in entries.iter().enumerate() {
        let bad = if e.pose.len() != 16 {
            Some(format!(
                "entry {i} ({}): pose has {} values, not 16",
                e.image_id,
                e.pose.len()
            ))
        } else if e.pose.iter().any(|v| !v.is_finite()) {
            Some(format!("entry {i} ({}): pose is not finite", e.image_id))
        } else if e.unobstructed.len() != n || e.visible.len() != n {
            Some(format!(
                "entry {i} ({}): unobstructed/visible have {}/{} values for {n} viewpoints",
                e.image_id,
                e.unobstructed.len(),
                e.visible.len()
            ))
        } else {
            None
        };
        if let Some(message) = bad {
            return Err(DataError::Invalid { path, message });
        }
    }
    Ok(entries)
}

/// The scan ids of `mp3d/scans.txt`.
pub fn load_scans(data: &Path) -> Result<Vec<String>, DataError> {
    let path = data.join("mp3d/scans.txt");
    let text = std::fs::read_to_string(&path).map_err(|source| DataError::Io {
        path: path.clone(),
        source,
    })?;
    Ok(text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .map(str::to_owned)
        .collect())
}

/// One object as annotated from one viewpoint.
#[derive(Debug, Clone, Deserialize)]
pub struct BoxObject {
    pub name: String,
    pub visible_pos: Vec<u32>,
    pub bbox2d: Vec<[f64; 4]>,
}

/// `viewpoint -> object_id -> object` for one scan.
pub type ScanBoxes = BTreeMap<String, BTreeMap<String, BoxObject>>;

pub fn boxes_path(data: &Path, scan: &str) -> PathBuf {
    data.join("reverie/bbox").join(format!("{scan}.json"))
}

/// Reads `reverie/bbox/<scan>.json`; a missing file means a scan without annotations and
/// gives an empty map.
pub fn load_boxes(data: &Path, scan: &str) -> Result<ScanBoxes, DataError> {
    let path = boxes_path(data, scan);
    if !path.exists() {
        return Ok(ScanBoxes::new());
    }
    let boxes: ScanBoxes = read_json(&path)?;
    for (vp, objects) in &boxes {
        for (id, o) in objects {
            if o.visible_pos.len() != o.bbox2d.len() || o.visible_pos.iter().any(|&v| v > 35) {
                return Err(DataError::Invalid {
                    path,
                    message: format!("viewpoint {vp}, object {id}: bad visible_pos/bbox2d"),
                });
            }
        }
    }
    Ok(boxes)
}

/// An R2R episode (one path, several instructions).
#[derive(Debug, Clone, Deserialize)]
pub struct R2rPath {
    pub scan: String,
    pub path_id: u64,
    pub path: Vec<String>,
    pub heading: f64,
    #[serde(default)]
    pub distance: f64,
    pub instructions: Vec<String>,
}

/// A REVERIE episode.
#[derive(Debug, Clone, Deserialize)]
pub struct ReveriePath {
    pub scan: String,
    pub id: String,
    pub path_id: u64,
    #[serde(rename = "objId", deserialize_with = "string_or_number")]
    pub obj_id: String,
    pub path: Vec<String>,
    pub heading: f64,
    #[serde(default)]
    pub distance: f64,
    pub instructions: Vec<String>,
    #[serde(default)]
    pub instructions_l: Vec<String>,
}

fn string_or_number<'de, D: Deserializer<'de>>(d: D) -> Result<String, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Id {
        S(String),
        N(u64),
    }
    Ok(match Id::deserialize(d)? {
        Id::S(s) => s,
        Id::N(n) => n.to_string(),
    })
}

pub fn load_r2r(path: &Path) -> Result<Vec<R2rPath>, DataError> {
    let paths: Vec<R2rPath> = read_json(path)?;
    check_paths(
        path,
        paths.iter().map(|p| (p.path.len(), p.instructions.len())),
    )?;
    Ok(paths)
}

pub fn load_reverie(path: &Path) -> Result<Vec<ReveriePath>, DataError> {
    let paths: Vec<ReveriePath> = read_json(path)?;
    check_paths(
        path,
        paths.iter().map(|p| (p.path.len(), p.instructions.len())),
    )?;
    Ok(paths)
}

fn check_paths(path: &Path, shapes: impl Iterator<Item = (usize, usize)>) -> Result<(), DataError> {
    for (i, (len, instr)) in shapes.enumerate() {
        if len == 0 || instr == 0 {
            return Err(DataError::Invalid {
                path: path.to_path_buf(),
                message: format!("episode {i} has an empty path or no instructions"),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_real_data() {
        let data = resolve_data_dir(None).expect("../shared/data");
        let scans = load_scans(&data).unwrap();
        assert_eq!(scans.len(), 90);
        let conn = load_connectivity(&data, &scans[0]).unwrap();
        assert!(conn.iter().any(|e| e.included));
        let r2r = load_r2r(&data.join("r2r/R2R_val_seen.json")).unwrap();
        assert_eq!(r2r.len(), 340);
        let rev = load_reverie(&data.join("reverie/REVERIE_val_seen.json")).unwrap();
        assert_eq!(rev.len(), 515);
        let boxes = load_boxes(&data, &rev[0].scan).unwrap();
        assert!(boxes.values().any(|objs| objs.contains_key(&rev[0].obj_id)));
    }

    #[test]
    fn corrupt_files_name_themselves() {
        let dir = std::env::temp_dir().join(format!("sfco-data-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("mp3d/connectivity")).unwrap();
        std::fs::write(connectivity_path(&dir, "bad"), b"[{\"image_id\": 3").unwrap();
        let err = load_connectivity(&dir, "bad").unwrap_err().to_string();
        assert!(err.contains("bad_connectivity.json"), "{err}");
        std::fs::write(
            connectivity_path(&dir, "short"),
            br#"[{"image_id":"a","pose":[1,2],"included":true,"unobstructed":[false],"visible":[false]}]"#,
        )
        .unwrap();
        let err = load_connectivity(&dir, "short").unwrap_err().to_string();
        assert!(err.contains("not 16"), "{err}");
        let err = load_connectivity(&dir, "missing").unwrap_err().to_string();
        assert!(err.contains("missing_connectivity.json"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
