//! Edge configuration.
//!
//! Precedence: built-in defaults < TOML file (`--config FILE`, e.g. `config/edge.toml`) <
//! `SFCO_*` environment variables < command-line flags (clap reads the env variables of
//! the flags that have one, so a flag beats its variable).

use crate::client::{ClientConfig, ClientConfigError};
use crate::episode::{CoreConfig, CoreConfigError};
use crate::navigator::{Learned, LearnedFilesError};
use serde::{Deserialize, Serialize};
use sfco_record::RecorderConfig;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a config file cannot be loaded.
#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {error}")]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    /// Not TOML, or not an edge config (unknown fields, wrong types).
    #[error("{path}: {error}")]
    Parse {
        path: PathBuf,
        error: toml::de::Error,
    },
}

/// What is wrong with an edge config, by the part it is in.
#[derive(Debug, Error)]
pub enum InvalidConfig {
    #[error("robot: {0}")]
    Robot(sfco_shared::keys::KeyError),
    #[error(transparent)]
    Core(#[from] CoreConfigError),
    #[error(transparent)]
    Recorder(#[from] sfco_record::RecorderConfigError),
    #[error(transparent)]
    Ros2(#[from] sfco_ros2::Ros2Error),
    #[error("fallback_rules: {0}")]
    FallbackRules(sfco_planner::RulesConfigError),
    #[error(transparent)]
    Client(#[from] ClientConfigError),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EdgeConfig {
    /// Robot id: `[A-Za-z0-9_.-]{1,64}`.
    pub robot: String,
    /// A statistics file for the fallback planner (made by `sfco-sim stats`) instead of
    /// the one the build embeds (`config/stats.json`).
    pub stats: Option<PathBuf>,
    /// A first-move model file (made by `sfco-sim fit-first-move`) instead of the one
    /// the build embeds (`config/first-move.json`).
    pub first_move: Option<PathBuf>,
    /// A pacing prior file (made by `sfco-sim fit-pacing`) instead of the one the build
    /// embeds (`config/pacing.json`).
    pub pacing: Option<PathBuf>,
    /// A trigger model file (made by `sfco-sim fit-trigger`) instead of the one the build
    /// embeds (`config/trigger.json`).
    pub trigger: Option<PathBuf>,
    /// Publish actions, telemetry and reports as JSON (`application/json`) instead of
    /// bincode, for robots without the Rust types.
    pub json_outputs: bool,
    pub core: CoreConfig,
    pub client: ClientConfig,
    /// What Rerun recordings show (when `--rrd`, `--rrd-dir` or `--rerun` is on).
    pub recorder: RecorderConfig,
    /// ROS 2 over rmw_zenoh (`--ros2`), beside the native keys.
    pub ros2: sfco_ros2::Ros2Config,
    /// The local rules planner used when the cloud cannot answer (`[client] fallback`):
    /// the same settings as `sfco-cloud`'s `[rules]`.
    pub fallback_rules: sfco_planner::RulesConfig,
}

impl Default for EdgeConfig {
    fn default() -> Self {
        EdgeConfig {
            robot: "robot1".into(),
            stats: None,
            first_move: None,
            pacing: None,
            trigger: None,
            json_outputs: false,
            core: CoreConfig::default(),
            client: ClientConfig::default(),
            recorder: RecorderConfig::default(),
            ros2: sfco_ros2::Ros2Config::default(),
            fallback_rules: sfco_planner::RulesConfig::default(),
        }
    }
}

impl EdgeConfig {
    /// Reads the learned files named by `first_move` and `pacing` into `core.learned`
    /// (the embedded ones where none is named).
    pub fn load_learned(&mut self) -> Result<(), LearnedFilesError> {
        self.core.learned = Learned::load(
            self.first_move.as_deref(),
            self.pacing.as_deref(),
            self.trigger.as_deref(),
        )?;
        Ok(())
    }

    /// Reads a TOML config file (no validation).
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Read {
            path: path.to_path_buf(),
            error,
        })?;
        toml::from_str(&text).map_err(|error| ConfigError::Parse {
            path: path.to_path_buf(),
            error,
        })
    }

    /// Checks every part (pure).
    pub fn validate(&self) -> Result<(), InvalidConfig> {
        sfco_shared::keys::validate_id(&self.robot).map_err(InvalidConfig::Robot)?;
        self.core.validate()?;
        self.recorder.validate()?;
        self.ros2.validate()?;
        (self.fallback_rules.validate()).map_err(InvalidConfig::FallbackRules)?;
        Ok(self.client.validate()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_config_parses_and_validates() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/edge.toml");
        let cfg = EdgeConfig::load(&path).unwrap();
        cfg.validate().unwrap();
        assert_eq!(
            cfg,
            EdgeConfig::default(),
            "config/edge.toml documents the defaults"
        );
    }

    #[test]
    fn unreadable_and_malformed_files_name_the_file() {
        let dir = std::env::temp_dir().join(format!("sfco-edge-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let missing = dir.join("missing.toml");
        let e = EdgeConfig::load(&missing).unwrap_err();
        assert!(matches!(e, ConfigError::Read { .. }), "{e}");
        assert!(e.to_string().starts_with("cannot read "), "{e}");
        let bad = dir.join("bad.toml");
        std::fs::write(&bad, "robto = \"x\"\n").unwrap();
        let e = EdgeConfig::load(&bad).unwrap_err();
        assert!(matches!(e, ConfigError::Parse { .. }), "{e}");
        assert!(
            e.to_string().contains("bad.toml") && e.to_string().contains("robto"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn object_goal_keys_are_read_over_the_preset_of_the_route_navigator() {
        let text = "[core.navigator]\nreach_m = 2.5\nmax_steps = 9\n\n[core.object_goal]\nsearch_moves = 7\n";
        let cfg: EdgeConfig = toml::from_str(text).unwrap();
        let (nav, og) = (&cfg.core.navigator, &cfg.core.object_goal);
        assert_eq!((nav.reach_m, nav.max_steps), (2.5, 9));
        assert_eq!(og.search_moves, 7, "written");
        assert_eq!(og.reach_m, 2.5, "not in the preset: the route's");
        assert_eq!(og.max_steps, 30, "the preset's");
        let want = crate::navigator::NavigatorConfig {
            search_moves: 7,
            ..nav.object_goal()
        };
        assert_eq!(*og, want);
        // Unknown keys and values of the wrong kind are refused, naming the table.
        let e = toml::from_str::<EdgeConfig>("[core.object_goal]\nmax_step = 1").unwrap_err();
        let e = e.to_string();
        assert!(e.contains("object_goal") && e.contains("max_step"), "{e}");
        assert!(toml::from_str::<EdgeConfig>("[core]\nobject_goal = 3").is_err());
        assert!(toml::from_str::<EdgeConfig>("[core]\ntua = 0.5").is_err());
        // Written out in full and read back, the settings are the same.
        let text = toml::to_string(&cfg.core).unwrap();
        assert_eq!(
            toml::from_str::<crate::episode::CoreConfig>(&text).unwrap(),
            cfg.core
        );
    }

    #[test]
    fn unknown_fields_and_bad_values_are_rejected() {
        assert!(toml::from_str::<EdgeConfig>("robto = \"x\"").is_err());
        let cfg: EdgeConfig = toml::from_str("[core]\ntau = 1.5").unwrap();
        let e = cfg.validate().unwrap_err();
        assert!(
            matches!(e, InvalidConfig::Core(CoreConfigError::Tau(t)) if t == 1.5),
            "{e}"
        );
        assert_eq!(e.to_string(), "tau must lie in [0, 1], got 1.5");
        let cfg: EdgeConfig = toml::from_str("robot = \"a/b\"").unwrap();
        let e = cfg.validate().unwrap_err();
        assert!(matches!(e, InvalidConfig::Robot(_)), "{e}");
        assert!(e.to_string().starts_with("robot: "), "{e}");
        let cfg: EdgeConfig = toml::from_str("[core.object_goal]\nreach_m = 0.0").unwrap();
        let e = cfg.validate().unwrap_err();
        assert_eq!(
            e.to_string(),
            "object_goal.reach_m must be a positive number, got 0"
        );
        let cfg: EdgeConfig =
            toml::from_str("[client]\nbackoff_ms = 9\nbackoff_max_ms = 3").unwrap();
        let e = cfg.validate().unwrap_err();
        let want = ClientConfigError::BackoffMax {
            backoff_ms: 9,
            backoff_max_ms: 3,
        };
        assert!(matches!(e, InvalidConfig::Client(c) if c == want));
    }
}
