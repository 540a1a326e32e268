//! R2R and REVERIE episodes, one per instruction.
//!
//! - R2R: `instr_id = <path_id>_<k>`, one episode per entry of `instructions`.
//! - REVERIE: `instr_id = <id>_<k>` (`id` is `<path_id>_<objId>`), target `objId`, one
//!   episode per entry of `instructions` (official) or `instructions_l` (long).

use crate::config::ReverieInstructions;
use crate::data;
use crate::error::SimError;
use serde::{Deserialize, Serialize};
use sfco_shared::msg::TaskKind;
use std::path::{Path, PathBuf};

/// One instruction to follow.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    pub instr_id: String,
    pub scan: String,
    /// Start viewpoint id (`reference_path[0]`).
    pub start: String,
    /// Start heading, simulator convention (clockwise from `+y`), radians.
    pub heading_rad: f64,
    /// The reference path, start first, goal last.
    pub reference_path: Vec<String>,
    pub instruction: String,
    pub kind: TaskKind,
    /// REVERIE target object (`objId`).
    pub target_obj: Option<String>,
    pub path_id: u64,
    /// Length of the reference path as given in the file, metres.
    pub distance_m: f64,
}

impl Episode {
    /// Goal viewpoint of the reference path.
    pub fn goal(&self) -> &str {
        self.reference_path
            .last()
            .map(String::as_str)
            .unwrap_or(&self.start)
    }
}

/// Named splits and the files they resolve to inside the data folder.
pub const NAMED_SPLITS: &[(&str, TaskKind, &str)] = &[
    ("r2r_val_seen", TaskKind::R2r, "r2r/R2R_val_seen.json"),
    ("r2r_train", TaskKind::R2r, "r2r/R2R_train.json"),
    (
        "reverie_val_seen",
        TaskKind::Reverie,
        "reverie/REVERIE_val_seen.json",
    ),
];

/// Which episodes to load.
#[derive(Debug, Clone, PartialEq)]
pub enum SplitSpec {
    /// One of [`NAMED_SPLITS`].
    Named(String),
    /// Any file in the R2R or REVERIE format.
    File { path: PathBuf, task: TaskKind },
}

impl SplitSpec {
    /// The file and task this spec stands for.
    pub fn resolve(&self, data_dir: &Path) -> Result<(PathBuf, TaskKind), SimError> {
        match self {
            SplitSpec::Named(name) => NAMED_SPLITS
                .iter()
                .find(|(n, _, _)| n == name)
                .map(|(_, task, rel)| (data_dir.join(rel), *task))
                .ok_or_else(|| SimError::UnknownSplit {
                    name: name.clone(),
                    known: NAMED_SPLITS
                        .iter()
                        .map(|s| s.0)
                        .collect::<Vec<_>>()
                        .join(", "),
                }),
            SplitSpec::File { path, task } => Ok((path.clone(), *task)),
        }
    }

    /// A short name for logs and summaries.
    pub fn name(&self) -> String {
        match self {
            SplitSpec::Named(n) => n.clone(),
            SplitSpec::File { path, .. } => path.display().to_string(),
        }
    }
}

/// Loads every episode of a split, in file order (then instruction order); REVERIE
/// splits use the official `instructions`.
pub fn load_split(data_dir: &Path, spec: &SplitSpec) -> Result<Vec<Episode>, SimError> {
    load_split_with(data_dir, spec, ReverieInstructions::Short)
}

/// [`load_split`] with a choice of REVERIE instruction list.
pub fn load_split_with(
    data_dir: &Path,
    spec: &SplitSpec,
    reverie_instructions: ReverieInstructions,
) -> Result<Vec<Episode>, SimError> {
    let (path, task) = spec.resolve(data_dir)?;
    load_file(&path, task, reverie_instructions)
}

/// Loads one split file of the given task.
pub fn load_file(
    path: &Path,
    task: TaskKind,
    reverie_instructions: ReverieInstructions,
) -> Result<Vec<Episode>, SimError> {
    let mut out = Vec::new();
    match task {
        TaskKind::R2r => {
            for p in data::load_r2r(path)? {
                for (k, instruction) in p.instructions.iter().enumerate() {
                    out.push(Episode {
                        instr_id: format!("{}_{k}", p.path_id),
                        scan: p.scan.clone(),
                        start: p.path[0].clone(),
                        heading_rad: p.heading,
                        reference_path: p.path.clone(),
                        instruction: instruction.clone(),
                        kind: TaskKind::R2r,
                        target_obj: None,
                        path_id: p.path_id,
                        distance_m: p.distance,
                    });
                }
            }
        }
        TaskKind::Reverie => {
            for p in data::load_reverie(path)? {
                let list = match reverie_instructions {
                    ReverieInstructions::Short => &p.instructions,
                    ReverieInstructions::Long => &p.instructions_l,
                };
                if list.is_empty() {
                    return Err(SimError::BadEpisode {
                        path: path.to_path_buf(),
                        instr_id: p.id.clone(),
                        message: format!("no `{}`", reverie_instructions.field()),
                    });
                }
                for (k, instruction) in list.iter().enumerate() {
                    out.push(Episode {
                        instr_id: format!("{}_{k}", p.id),
                        scan: p.scan.clone(),
                        start: p.path[0].clone(),
                        heading_rad: p.heading,
                        reference_path: p.path.clone(),
                        instruction: instruction.clone(),
                        kind: TaskKind::Reverie,
                        target_obj: Some(p.obj_id.clone()),
                        path_id: p.path_id,
                        distance_m: p.distance,
                    });
                }
            }
        }
    }
    if let Some(e) = out.iter().find(|e| !e.heading_rad.is_finite()) {
        return Err(SimError::BadEpisode {
            path: path.to_path_buf(),
            instr_id: e.instr_id.clone(),
            message: "heading is not finite".into(),
        });
    }
    Ok(out)
}

/// The distinct scans of some episodes, sorted.
pub fn scans_of(episodes: &[Episode]) -> Vec<String> {
    let mut scans: Vec<String> = episodes.iter().map(|e| e.scan.clone()).collect();
    scans.sort();
    scans.dedup();
    scans
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_splits_resolve_and_ids_follow_the_official_scheme() {
        let data = data::resolve_data_dir(None).expect("data folder");
        let r2r = load_split(&data, &SplitSpec::Named("r2r_val_seen".into())).unwrap();
        assert_eq!(r2r.len(), 1021);
        assert_eq!(scans_of(&r2r).len(), 56);
        let e = &r2r[0];
        assert_eq!(e.instr_id, format!("{}_0", e.path_id));
        assert_eq!(e.start, e.reference_path[0]);
        let rev = load_split(&data, &SplitSpec::Named("reverie_val_seen".into())).unwrap();
        assert_eq!(rev.len(), 1423);
        let e = &rev[0];
        let obj = e.target_obj.clone().unwrap();
        assert_eq!(e.instr_id, format!("{}_{obj}_0", e.path_id));
        let long = load_split_with(
            &data,
            &SplitSpec::Named("reverie_val_seen".into()),
            ReverieInstructions::Long,
        )
        .unwrap();
        assert_eq!(long.len(), 3 * 515);
        let err = load_split(&data, &SplitSpec::Named("r2r_test".into()))
            .unwrap_err()
            .to_string();
        assert!(err.contains("r2r_val_seen"), "{err}");
        let missing = SplitSpec::File {
            path: data.join("nope.json"),
            task: TaskKind::R2r,
        };
        let err = load_split(&data, &missing).unwrap_err().to_string();
        assert!(err.contains("nope.json"), "{err}");
    }
}
