//! The nav graphs: `mp3d/connectivity/<scan>_connectivity.json`, and the scan list
//! `mp3d/scans.txt`.

use crate::{read_json, DataError};
use serde::Deserialize;
use std::path::{Path, PathBuf};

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

#[cfg(test)]
mod tests {
    use super::*;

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
