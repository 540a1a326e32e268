//! How a run was made, for its `summary.json` and `report.md`: every setting that
//! changes results, so that two runs that differ in any of them have different summaries
//! and a reader can tell an analysis run (an oracle mode) from the agent's own scores.
//!
//! - the simulated robot and its detector, as configured (`[detector]`, `[world]`);
//! - the episode's limits (`[eval]` max steps and reach);
//! - the oracle modes (`--oracle-moves`, first moves led by `fit-first-move`);
//! - with `--agent sfco`: tau, the planner, the robots, a digest of the whole edge core
//!   (every `[core]` setting as run) and of each learned file it decides with (its
//!   version, what it was fitted on, and whether it is the embedded one);
//! - the config files read, with their SHA-256.

use crate::config::{DetectorConfig, SimConfig, WorldConfig};
use crate::sfco::RunConfig;
use serde::Serialize;
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// What a run was made with (the `provenance` field of `summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Provenance {
    /// The simulated robot's body: its preset and every figure of it
    /// ([`crate::robot`]).
    pub robot: crate::robot::RobotModel,
    pub detector: DetectorConfig,
    pub world: WorldConfig,
    pub max_steps: u32,
    pub reach_m: f32,
    pub oracle: Oracle,
    /// `--agent sfco` only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sfco: Option<SfcoProvenance>,
    /// The config files read, in the order sim, edge, cloud.
    pub config_files: Vec<ConfigFile>,
    /// This binary's version and profile.
    pub build: String,
}

/// The analysis modes that lead the robot by the reference path (not the agent's own
/// scores).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Oracle {
    /// `--oracle-moves N`: led along the first N moves of the reference path.
    pub moves: usize,
    /// Episodes led to a chosen way on at their first move (`sfco-sim fit-first-move`).
    pub first_moves_led: usize,
}

impl Oracle {
    /// Whether any oracle mode is on.
    pub fn any(&self) -> bool {
        self.moves > 0 || self.first_moves_led > 0
    }

    /// A short mark for tables: `oracle: 2 moves led`, or None.
    pub fn mark(&self) -> Option<String> {
        match (self.moves, self.first_moves_led) {
            (0, 0) => None,
            (m, 0) => Some(format!("oracle: first {m} moves led")),
            (0, f) => Some(format!("oracle: first move of {f} episodes led")),
            (m, f) => Some(format!(
                "oracle: first {m} moves led, first move of {f} episodes led"
            )),
        }
    }
}

/// The SFCo-Nav agent's side of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SfcoProvenance {
    pub tau: f64,
    pub planner: String,
    pub robots: usize,
    /// SHA-256 (first 16 hex digits) of the edge core's settings as run, learned files
    /// aside: any `[core]` setting that differs gives another digest.
    pub core_sha256: String,
    pub first_move: ModelFile,
    pub pacing: ModelFile,
    pub trigger: ModelFile,
}

/// One learned file the edge decides with.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelFile {
    pub version: u32,
    pub fitted_on: String,
    /// SHA-256 (first 16 hex digits) of the model as loaded, so a file refitted or read
    /// from `--first-move FILE` and the like shows.
    pub sha256: String,
    /// Whether it is the file this build embeds.
    pub embedded: bool,
}

/// A config file that was read.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ConfigFile {
    /// `sim`, `edge` or `cloud`.
    pub role: &'static str,
    pub path: PathBuf,
    /// Of its bytes (`unreadable` when it could not be read again).
    pub sha256: String,
}

impl ConfigFile {
    /// `path` as read for `role`.
    pub fn read(role: &'static str, path: &Path) -> ConfigFile {
        ConfigFile {
            role,
            path: path.to_path_buf(),
            sha256: std::fs::read(path)
                .map(|b| hex(&Sha256::digest(&b)))
                .unwrap_or_else(|_| "unreadable".into()),
        }
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// SHA-256 of `value`'s JSON, first 16 hex digits.
fn digest<T: Serialize>(value: &T) -> String {
    let json = serde_json::to_vec(value).unwrap_or_default();
    let mut h = hex(&Sha256::digest(&json));
    h.truncate(16);
    h
}

fn model<T: Serialize + PartialEq>(
    m: &T,
    embedded: &T,
    version: u32,
    fitted_on: &str,
) -> ModelFile {
    ModelFile {
        version,
        fitted_on: fitted_on.to_owned(),
        sha256: digest(m),
        embedded: m == embedded,
    }
}

impl Provenance {
    /// A run of `sim`'s robot, with the SFCo-Nav agent's settings when `run` is given
    /// (its detector then wins: a setting may change it).
    pub fn of(sim: &SimConfig, run: Option<&RunConfig>) -> Provenance {
        let mut config_files: Vec<ConfigFile> = (sim.file.iter())
            .map(|p| ConfigFile::read("sim", p))
            .collect();
        let sfco = run.map(|r| {
            config_files.extend(r.config_files.iter().cloned());
            let l = &r.core.learned;
            let e = sfco_edge::navigator::Learned::embedded();
            SfcoProvenance {
                tau: r.core.tau,
                planner: crate::sweep::planner_name(r),
                robots: r.robots,
                core_sha256: digest(&r.core),
                first_move: model(
                    &*l.first_move,
                    &*e.first_move,
                    l.first_move.version,
                    &l.first_move.fitted_on,
                ),
                pacing: model(
                    &*l.pacing,
                    &*e.pacing,
                    l.pacing.version,
                    &l.pacing.fitted_on,
                ),
                trigger: model(
                    &*l.trigger,
                    &*e.trigger,
                    l.trigger.version,
                    &l.trigger.fitted_on,
                ),
            }
        });
        Provenance {
            robot: run.map_or_else(|| sim.robot.model(), |r| r.robot),
            detector: run.map_or(&sim.detector, |r| &r.detector).clone(),
            world: sim.world.clone(),
            max_steps: sim.eval.max_steps,
            reach_m: sim.eval.reach_m,
            oracle: Oracle {
                moves: run.map_or(0, |r| r.oracle_moves),
                first_moves_led: run
                    .and_then(|r| r.first_moves.as_ref())
                    .map_or(0, |m| m.len()),
            },
            sfco,
            config_files,
            build: format!(
                "sfco-sim {} ({})",
                env!("CARGO_PKG_VERSION"),
                crate::sweep::build_profile()
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn oracle_marks_name_the_mode() {
        assert_eq!(Oracle::default().mark(), None);
        assert!(!Oracle::default().any());
        let o = Oracle {
            moves: 2,
            first_moves_led: 0,
        };
        assert!(o.any());
        assert_eq!(o.mark().as_deref(), Some("oracle: first 2 moves led"));
    }

    #[test]
    fn a_different_detector_robot_or_limit_gives_a_different_provenance() {
        let base = SimConfig::default();
        let p = Provenance::of(&base, None);
        assert_eq!(p.robot.preset, crate::robot::Preset::Ideal);
        let mut other = base.clone();
        other.detector.line_of_sight = crate::config::LineOfSight::Off;
        assert_ne!(Provenance::of(&other, None), p);
        let mut other = base.clone();
        other.eval.max_steps += 1;
        assert_ne!(Provenance::of(&other, None), p);
        let mut other = base.clone();
        other.robot.preset = crate::robot::Preset::Realistic;
        assert_ne!(Provenance::of(&other, None), p);
        let mut other = base.clone();
        other.robot.abort_p = Some(0.1);
        assert_ne!(Provenance::of(&other, None), p);
        let a = serde_json::to_value(&p).unwrap();
        assert!(a["detector"].is_object() && a.get("sfco").is_none());
    }
}
