//! Cloud configuration.
//!
//! Precedence: built-in defaults < TOML file (`--config FILE`, e.g. `config/cloud.toml`) <
//! `SFCO_*` environment variables < command-line flags.

use crate::backend::Backend;
use crate::backend::RulesOnInvalid;
use crate::metrics::LlmMetrics;
use crate::openai::{OnInvalid, OpenAiConfig, OpenAiConfigError, OpenAiPlanner};
use crate::record::{Recording, ReplayPlanner};
use crate::service::{ServiceConfig, ServiceConfigError};
use anyhow::Context;
use serde::{Deserialize, Serialize};
use sfco_planner::{ObjectStats, RulesConfig, RulesConfigError};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use thiserror::Error;

/// Which planner answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlannerKind {
    /// Offline, deterministic (the default).
    #[default]
    Rules,
    /// An OpenAI-compatible chat-completions endpoint.
    Openai,
}

/// A planner name that is not one of [`PlannerKind`]'s.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("unknown planner {0:?}: expected rules or openai")]
pub struct UnknownPlanner(pub String);

impl std::str::FromStr for PlannerKind {
    type Err = UnknownPlanner;
    fn from_str(s: &str) -> Result<Self, UnknownPlanner> {
        match s {
            "rules" => Ok(PlannerKind::Rules),
            "openai" => Ok(PlannerKind::Openai),
            _ => Err(UnknownPlanner(s.to_owned())),
        }
    }
}

/// Why a config file cannot be loaded.
#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("cannot read {path}: {error}")]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    /// Not TOML, or not a cloud config (unknown fields, wrong types).
    #[error("{path}: {error}")]
    Parse {
        path: PathBuf,
        error: toml::de::Error,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CloudConfig {
    pub planner: PlannerKind,
    /// Append every exchange to this JSON-lines file.
    pub record: Option<PathBuf>,
    /// Answer from this JSON-lines file instead of a planner.
    pub replay: Option<PathBuf>,
    /// A statistics file for the rules planner (made by `sfco-sim stats`) instead of the
    /// embedded one ([`ObjectStats::embedded`]).
    pub stats: Option<PathBuf>,
    pub service: ServiceConfig,
    pub rules: RulesConfig,
    pub openai: OpenAiConfig,
}

impl Default for CloudConfig {
    fn default() -> Self {
        CloudConfig {
            planner: PlannerKind::Rules,
            record: None,
            replay: None,
            stats: None,
            service: ServiceConfig::default(),
            rules: RulesConfig::default(),
            openai: OpenAiConfig::default(),
        }
    }
}

/// What is wrong with a [`CloudConfig`] ([`CloudConfig::validate`]).
#[derive(Debug, PartialEq, Error)]
pub enum InvalidConfig {
    #[error(transparent)]
    Service(#[from] ServiceConfigError),
    #[error(transparent)]
    Rules(#[from] RulesConfigError),
    #[error("openai: {0}")]
    Openai(#[from] OpenAiConfigError),
    #[error("record and replay cannot be used together")]
    RecordAndReplay,
}

impl CloudConfig {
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

    /// Checks the values (pure).
    pub fn validate(&self) -> Result<(), InvalidConfig> {
        self.service.validate()?;
        self.rules.validate()?;
        if self.planner == PlannerKind::Openai {
            self.openai.validate()?;
        }
        if self.record.is_some() && self.replay.is_some() {
            return Err(InvalidConfig::RecordAndReplay);
        }
        Ok(())
    }

    /// Builds the configured planner (wrapped for recording or replaced by a replay);
    /// the rules planner loads its statistics from [`CloudConfig::stats`], else uses the
    /// embedded ones.
    pub fn planner(&self) -> anyhow::Result<Arc<dyn Backend>> {
        self.planner_with(None)
    }

    /// [`CloudConfig::planner`], with statistics already in memory for the rules planner
    /// (the simulator's embedded cloud) instead of the file.
    pub fn planner_with(
        &self,
        stats: Option<Arc<ObjectStats>>,
    ) -> anyhow::Result<Arc<dyn Backend>> {
        self.planner_metered(stats, None)
    }

    /// [`CloudConfig::planner_with`], the openai planner counting its calls, retries,
    /// repairs and call latency into `llm`.
    pub fn planner_metered(
        &self,
        stats: Option<Arc<ObjectStats>>,
        llm: Option<LlmMetrics>,
    ) -> anyhow::Result<Arc<dyn Backend>> {
        let rules = |stats: Option<Arc<ObjectStats>>| -> anyhow::Result<Box<dyn Backend>> {
            let stats = match (stats, &self.stats) {
                (Some(s), _) => s,
                (None, Some(path)) => {
                    Arc::new(ObjectStats::load(path).context("the rules planner's statistics")?)
                }
                (None, None) => {
                    ObjectStats::embedded().context("the embedded planner statistics")?
                }
            };
            Ok(Box::new(crate::rules_backend(stats, self.rules.clone())?))
        };
        let openai = self.planner == PlannerKind::Openai;
        let on_invalid_rules = openai && self.openai.on_invalid == OnInvalid::Rules;
        let with_fallback = |inner: Arc<dyn Backend>,
                             stats: Option<Arc<ObjectStats>>|
         -> anyhow::Result<Arc<dyn Backend>> {
            Ok(if on_invalid_rules {
                Arc::new(RulesOnInvalid::new(inner, Arc::from(rules(stats)?)))
            } else {
                inner
            })
        };
        if let Some(path) = &self.replay {
            let mut replay = ReplayPlanner::load(path)?;
            if openai {
                replay = replay.with_openai(self.openai.clone());
            }
            return with_fallback(Arc::new(replay), stats);
        }
        let inner: Box<dyn Backend> = match self.planner {
            PlannerKind::Rules => rules(stats.clone())?,
            PlannerKind::Openai => {
                let planner = OpenAiPlanner::new(self.openai.clone())?;
                Box::new(match llm {
                    Some(m) => planner.with_metrics(m),
                    None => planner,
                })
            }
        };
        let inner: Arc<dyn Backend> = match &self.record {
            Some(path) => Arc::new(Recording::new(inner, path)?),
            None => Arc::from(inner),
        };
        with_fallback(inner, stats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_config_parses_validates_and_documents_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/cloud.toml");
        let cfg = CloudConfig::load(&path).unwrap();
        cfg.validate().unwrap();
        assert_eq!(cfg, CloudConfig::default());
    }

    #[test]
    fn planner_names_parse_or_name_the_choices() {
        assert_eq!("openai".parse::<PlannerKind>(), Ok(PlannerKind::Openai));
        let e = "gpt".parse::<PlannerKind>().unwrap_err();
        assert_eq!(e, UnknownPlanner("gpt".into()));
        assert_eq!(
            e.to_string(),
            "unknown planner \"gpt\": expected rules or openai"
        );
        let missing = Path::new("/nonexistent/sfco-cloud.toml");
        let e = CloudConfig::load(missing).unwrap_err();
        assert!(matches!(e, ConfigError::Read { .. }), "{e}");
        assert!(e.to_string().contains("sfco-cloud.toml"), "{e}");
    }

    #[test]
    fn bad_configs_are_rejected_with_the_reason() {
        assert!(toml::from_str::<CloudConfig>("planer = \"rules\"").is_err());
        assert!(toml::from_str::<CloudConfig>("planner = \"gpt\"").is_err());
        let cfg: CloudConfig = toml::from_str("record = \"a\"\nreplay = \"b\"").unwrap();
        assert_eq!(cfg.validate(), Err(InvalidConfig::RecordAndReplay));
        let cfg: CloudConfig = toml::from_str("[service]\nmax_concurrency = 0").unwrap();
        let e = cfg.validate().unwrap_err();
        assert!(e.to_string().contains("max_concurrency"), "{e}");
    }
}
