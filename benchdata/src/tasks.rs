//! The episode files of the two tasks: R2R (`r2r/R2R_<split>.json`, instructions that
//! describe a route) and REVERIE (`reverie/REVERIE_<split>.json`, instructions that name
//! an object to find).

use crate::{read_json, DataError};
use serde::{Deserialize, Deserializer};
use std::path::Path;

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
    use crate::{load_boxes, load_connectivity, load_scans, resolve_data_dir};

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
}
