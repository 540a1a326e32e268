//! Simulator and evaluation settings.
//!
//! Precedence: built-in defaults < the TOML file (`--config FILE`, else `config/sim.toml`
//! of the workspace or of the current folder when it exists) < `SFCO_DATA` (data folder
//! only) < command-line flags. Every section has `deny_unknown_fields`, so a typo in the
//! file is an error, not a silently ignored setting.

use crate::error::{ConfigFileError, SimError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Which REVERIE instruction list to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReverieInstructions {
    /// `instructions`: the short, object-oriented REVERIE instructions (the official ones).
    #[default]
    Short,
    /// `instructions_l`: the long, R2R-like instructions.
    Long,
}

impl ReverieInstructions {
    /// The JSON field this choice reads.
    pub fn field(self) -> &'static str {
        match self {
            ReverieInstructions::Short => "instructions",
            ReverieInstructions::Long => "instructions_l",
        }
    }
}

/// The detector model (see [`crate::detector`]). The default is deterministic: full
/// panorama, no dropout, no noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorConfig {
    /// Horizontal field of view centred on the agent's heading, degrees; 360 = panorama.
    pub fov_deg: f64,
    /// Which objects annotated at other viewpoints the robot may see ([`LineOfSight`]).
    pub line_of_sight: LineOfSight,
    /// Range of the line-of-sight objects, metres.
    pub range_m: f64,
    /// Probability that a detection is dropped, in `[0, 1)`.
    pub dropout: f64,
    /// Standard deviation of Gaussian noise added to each position, metres.
    pub position_noise_m: f64,
    /// Seed of the dropout and noise (mixed with the episode seed).
    pub seed: u64,
    /// Which detector the robot runs: the REVERIE boxes, DETR's boxes of
    /// `captions/<scan>.json`, or both.
    pub source: DetectorSource,
    /// DETR detections below this confidence are dropped.
    pub detr_min_confidence: f32,
    /// Distance given to a DETR box whose bottom edge is not below the horizon (not on
    /// the floor, so the camera height gives no range), metres.
    pub detr_unknown_range_m: f64,
    /// Modelled DETR time per view it runs on, seconds, added to V-Time.
    pub detr_s_per_view: f64,
    /// The describer: each step the robot captions the view ahead and the view towards
    /// each candidate (`captions/<scan>.json`) and sends the text with its observation.
    pub captions: bool,
    /// Vision tokens the captioner reads per caption, added to V-Tok.
    pub caption_tokens: u32,
    /// Modelled captioner time per caption, seconds, added to V-Time.
    pub caption_s: f64,
}

/// Which REVERIE objects annotated at *other* viewpoints the simulated robot reports.
/// REVERIE annotates each object at the viewpoints it was labelled from (within about
/// 3 m); its standard protocol gives an agent the boxes of the viewpoint it stands on.
///
/// In TOML: `"off"`, `"seen"` or `"all"`; `false` and `true` (the boolean of before) read
/// as `"off"` and `"all"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum LineOfSight {
    /// The boxes of the robot's own viewpoint only (REVERIE's protocol).
    Off,
    /// Also an object annotated at a line-of-sight (`visible`) viewpoint within
    /// `range_m`, but only when one of the robot's own images supports it: a view from
    /// where it stands that takes in the object's direction (the view nearest it and the
    /// two beside it in that row, which a 60-degree image overlaps) names the object's
    /// label in its caption, in a DETR box's class or in a box's caption. What a robot
    /// with a camera and a detector could report; nothing behind a wall, unless a view
    /// happens to name the same kind of object. The default.
    #[default]
    Seen,
    /// Every object annotated at a line-of-sight viewpoint within `range_m`, with no
    /// occlusion check (the default before; a detector of longer range that sees through
    /// walls).
    All,
}

impl LineOfSight {
    /// The setting's name: off, seen or all.
    pub fn name(self) -> &'static str {
        match self {
            LineOfSight::Off => "off",
            LineOfSight::Seen => "seen",
            LineOfSight::All => "all",
        }
    }

    /// Whether other viewpoints' objects are reported at all.
    pub fn borrows(self) -> bool {
        self != LineOfSight::Off
    }
}

impl std::str::FromStr for LineOfSight {
    type Err = SimError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "off" | "false" => Ok(LineOfSight::Off),
            "seen" => Ok(LineOfSight::Seen),
            "all" | "true" => Ok(LineOfSight::All),
            _ => Err(SimError::Config(format!(
                "unknown line_of_sight {s:?} (off, seen or all)"
            ))),
        }
    }
}

impl<'de> Deserialize<'de> for LineOfSight {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Bool(bool),
            Name(String),
        }
        match Raw::deserialize(d)? {
            Raw::Bool(true) => Ok(LineOfSight::All),
            Raw::Bool(false) => Ok(LineOfSight::Off),
            Raw::Name(n) => n.parse().map_err(serde::de::Error::custom),
        }
    }
}

/// The detector a simulated robot runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum DetectorSource {
    /// REVERIE's hand-made boxes (within about 3 m), triangulated ranges.
    #[default]
    Reverie,
    /// DETR's boxes, ranged from the box's bottom edge on the floor.
    Detr,
    /// Both lists.
    Both,
}

impl DetectorSource {
    pub fn reverie(self) -> bool {
        matches!(self, DetectorSource::Reverie | DetectorSource::Both)
    }

    pub fn detr(self) -> bool {
        matches!(self, DetectorSource::Detr | DetectorSource::Both)
    }

    /// The name of the setting: reverie, detr or both.
    pub fn name(self) -> &'static str {
        match self {
            DetectorSource::Reverie => "reverie",
            DetectorSource::Detr => "detr",
            DetectorSource::Both => "both",
        }
    }
}

impl std::str::FromStr for DetectorSource {
    type Err = SimError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        [
            DetectorSource::Reverie,
            DetectorSource::Detr,
            DetectorSource::Both,
        ]
        .into_iter()
        .find(|d| d.name() == s)
        .ok_or_else(|| SimError::Config(format!("unknown detector {s:?} (reverie, detr or both)")))
    }
}

impl Default for DetectorConfig {
    fn default() -> Self {
        DetectorConfig {
            fov_deg: 360.0,
            line_of_sight: LineOfSight::default(),
            range_m: 5.0,
            dropout: 0.0,
            position_noise_m: 0.0,
            seed: 0,
            source: DetectorSource::Reverie,
            detr_min_confidence: 0.3,
            detr_unknown_range_m: 1.5,
            detr_s_per_view: DETR_S_PER_VIEW,
            captions: false,
            caption_tokens: BLIP_VISION_TOKENS,
            caption_s: CAPTION_S,
        }
    }
}

/// DETR-R50 runs at 28 images per second on a V100 (Carion et al. 2020, Table 1).
pub const DETR_S_PER_VIEW: f64 = 1.0 / 28.0;

/// BLIP's ViT-B/16 reads a 384x384 view as 24 x 24 patches plus the class token.
pub const BLIP_VISION_TOKENS: u32 = 24 * 24 + 1;

/// Modelled time of one BLIP-base caption (ViT-B/16 encoder and a short greedy decode)
/// on a robot's embedded GPU; an assumption, not a measurement: set it to your
/// captioner's measured time.
pub const CAPTION_S: f64 = 0.1;

impl DetectorConfig {
    pub fn validate(&self) -> Result<(), SimError> {
        if !(self.fov_deg > 0.0 && self.fov_deg <= 360.0) {
            return Err(SimError::Config(format!(
                "detector.fov_deg = {} is not in (0, 360]",
                self.fov_deg
            )));
        }
        if !(self.range_m.is_finite() && self.range_m >= 0.0) {
            return Err(SimError::Config(format!(
                "detector.range_m = {} must be finite and >= 0",
                self.range_m
            )));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return Err(SimError::Config(format!(
                "detector.dropout = {} is not in [0, 1)",
                self.dropout
            )));
        }
        if !(0.0..=1.0).contains(&self.detr_min_confidence) {
            return Err(SimError::Config(format!(
                "detector.detr_min_confidence = {} is not in [0, 1]",
                self.detr_min_confidence
            )));
        }
        for (name, v) in [
            ("detr_unknown_range_m", self.detr_unknown_range_m),
            ("detr_s_per_view", self.detr_s_per_view),
            ("caption_s", self.caption_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimError::Config(format!(
                    "detector.{name} = {v} must be finite and >= 0"
                )));
            }
        }
        if !(self.position_noise_m.is_finite() && self.position_noise_m >= 0.0) {
            return Err(SimError::Config(format!(
                "detector.position_noise_m = {} must be finite and >= 0",
                self.position_noise_m
            )));
        }
        Ok(())
    }
}

/// How object positions are triangulated once per scan (see [`crate::scan`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldConfig {
    /// Range along the ray used when an object is seen from one viewpoint only, or when
    /// the least-squares intersection is not plausible, metres.
    pub fallback_range_m: f64,
    /// A least-squares position is accepted only when it lies in front of every ray and
    /// within this distance of every viewpoint that sees the object (REVERIE annotates
    /// objects within about 3 m of a viewpoint), metres.
    pub max_sight_m: f64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig {
            fallback_range_m: 1.5,
            max_sight_m: 3.0,
        }
    }
}

impl WorldConfig {
    pub fn validate(&self) -> Result<(), SimError> {
        if !(self.fallback_range_m.is_finite() && self.fallback_range_m > 0.0) {
            return Err(SimError::Config(format!(
                "world.fallback_range_m = {} must be finite and > 0",
                self.fallback_range_m
            )));
        }
        if !(self.max_sight_m.is_finite() && self.max_sight_m > 0.0) {
            return Err(SimError::Config(format!(
                "world.max_sight_m = {} must be finite and > 0",
                self.max_sight_m
            )));
        }
        Ok(())
    }
}

/// Settings of `sfco-sim eval`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalConfig {
    /// Step cap per episode (moves; the R2R random agent also counts its turns).
    pub max_steps: u32,
    /// The SFCo-Nav agent's reach (the edge's `reach_m`, route and object-goal alike),
    /// metres: R2R and REVERIE count a stop within 3 m of the goal as success, so the
    /// benchmark's robot need not close in further, where a robot's default does.
    pub reach_m: f32,
    /// Seed of the agents (mixed with each episode's `instr_id`, so results do not depend
    /// on the order or parallelism of the run).
    pub seed: u64,
    /// Which REVERIE instructions to run.
    pub reverie_instructions: ReverieInstructions,
    /// Show a progress bar.
    pub progress: bool,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            max_steps: 30,
            reach_m: 3.0,
            seed: 0,
            reverie_instructions: ReverieInstructions::Short,
            progress: true,
        }
    }
}

impl EvalConfig {
    pub fn validate(&self) -> Result<(), SimError> {
        if self.max_steps == 0 {
            return Err(SimError::Config("eval.max_steps must be > 0".into()));
        }
        if !(self.reach_m.is_finite() && self.reach_m > 0.0) {
            return Err(SimError::Config(format!(
                "eval.reach_m must be a positive number of metres, got {}",
                self.reach_m
            )));
        }
        Ok(())
    }
}

/// The whole `config/sim.toml`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Data folder; `None` resolves through `SFCO_DATA` and `../shared/data`.
    pub data: Option<PathBuf>,
    pub world: WorldConfig,
    pub detector: DetectorConfig,
    /// The simulated robot's body ([`crate::robot`]).
    pub robot: crate::robot::RobotConfig,
    pub eval: EvalConfig,
    /// The file these settings were read from (None: the built-in defaults).
    #[serde(skip)]
    pub file: Option<PathBuf>,
}

impl SimConfig {
    /// Checks every section; pure.
    pub fn validate(&self) -> Result<(), SimError> {
        self.world.validate()?;
        self.detector.validate()?;
        self.robot.validate()?;
        self.eval.validate()
    }

    /// Parses a TOML text (no validation).
    pub fn from_toml(text: &str) -> Result<SimConfig, ConfigFileError> {
        toml::from_str(text).map_err(ConfigFileError::Parse)
    }

    /// Reads `path`, or the default file when `path` is `None` (defaults when there is
    /// none), and validates the result.
    pub fn load(path: Option<&Path>) -> Result<SimConfig, SimError> {
        let file = match path {
            Some(p) => Some(p.to_path_buf()),
            None => default_config_file(),
        };
        let cfg = match file {
            None => SimConfig::default(),
            Some(path) => {
                let text = std::fs::read_to_string(&path).map_err(|e| SimError::ConfigFile {
                    path: path.clone(),
                    error: ConfigFileError::Read(e),
                })?;
                let cfg = SimConfig::from_toml(&text).map_err(|error| SimError::ConfigFile {
                    path: path.clone(),
                    error,
                })?;
                SimConfig {
                    file: Some(path),
                    ..cfg
                }
            }
        };
        cfg.validate()?;
        Ok(cfg)
    }
}

/// `config/sim.toml` of the current folder, when there is one (its values are the
/// built-in defaults unless someone edited it).
pub fn default_config_file() -> Option<PathBuf> {
    Some(PathBuf::from("config/sim.toml")).filter(|p| p.is_file())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_file_parses_and_equals_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/sim.toml");
        let text = std::fs::read_to_string(&path).expect("config/sim.toml");
        let cfg = SimConfig::from_toml(&text).expect("parses");
        assert_eq!(cfg, SimConfig::default());
        cfg.validate().expect("valid");
    }

    #[test]
    fn unknown_fields_and_bad_values_are_errors() {
        let err = SimConfig::from_toml("[detector]\nfov = 90\n").unwrap_err();
        assert!(matches!(err, ConfigFileError::Parse(_)), "{err}");
        assert!(err.to_string().contains("fov"), "{err}");
        let cfg = SimConfig::from_toml("[detector]\ndropout = 1.5\n").expect("parses");
        let err = cfg.validate().unwrap_err().to_string();
        assert!(err.contains("dropout"), "{err}");
        let cfg = SimConfig::from_toml("[eval]\nmax_steps = 0\n").expect("parses");
        assert!(cfg.validate().is_err());
        let cfg = SimConfig::from_toml("[detector]\nfov_deg = 90.0\n").expect("parses");
        assert_eq!(cfg.detector.fov_deg, 90.0);
        assert_eq!(cfg.detector.range_m, DetectorConfig::default().range_m);
    }
}
