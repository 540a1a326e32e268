//! The objects seen from each viewpoint: `reverie/bbox/<scan>.json`.

use crate::{read_json, DataError};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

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
