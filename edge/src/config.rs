//! Edge configuration.
//!
//! Precedence: built-in defaults < TOML file (`--config FILE`, e.g. `config/edge.toml`) <
//! `SFCO_*` environment variables < command-line flags (clap reads the env variables of
//! the flags that have one, so a flag beats its variable).

use crate::client::ClientConfig;
use crate::core::CoreConfig;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EdgeConfig {
    /// Robot id: `[A-Za-z0-9_.-]{1,64}`.
    pub robot: String,
    /// Data folder for the fallback planner's statistics (None: the default lookup).
    pub data: Option<PathBuf>,
    /// Publish actions, telemetry and reports as JSON (`application/json`) instead of
    /// bincode, for robots without the Rust types.
    pub json_outputs: bool,
    pub core: CoreConfig,
    pub client: ClientConfig,
    /// ROS 2 over rmw_zenoh (`--ros2`), beside the native keys.
    pub ros2: crate::ros2::Ros2Config,
}

impl Default for EdgeConfig {
    fn default() -> Self {
        EdgeConfig {
            robot: "robot1".into(),
            data: None,
            json_outputs: false,
            core: CoreConfig::default(),
            client: ClientConfig::default(),
            ros2: crate::ros2::Ros2Config::default(),
        }
    }
}

impl EdgeConfig {
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        toml::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    pub fn validate(&self) -> Result<(), String> {
        sfco_shared::keys::validate_id(&self.robot).map_err(|e| format!("robot: {e}"))?;
        self.core.validate()?;
        self.ros2.validate().map_err(|e| e.to_string())?;
        self.client.validate()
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
    fn unknown_fields_and_bad_values_are_rejected() {
        assert!(toml::from_str::<EdgeConfig>("robto = \"x\"").is_err());
        let cfg: EdgeConfig = toml::from_str("[core]\ntau = 1.5").unwrap();
        assert!(cfg.validate().unwrap_err().contains("tau"));
        let cfg: EdgeConfig = toml::from_str("robot = \"a/b\"").unwrap();
        assert!(cfg.validate().unwrap_err().contains("robot"));
    }
}
