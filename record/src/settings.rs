//! The recording settings: the flags and the `[recorder]` config. They need no Rerun
//! SDK, so they exist whether or not this crate is built with its `rerun` feature
//! (without it, asking for a recording is a clear error, see [`crate::Recorder`]).

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Recording flags, shared by `sfco-edge`, `sfco-sim eval` and `sfco-sim serve`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct RecordArgs {
    /// Save a Rerun recording of the run to this .rrd file (its folder is created)
    #[arg(long, value_name = "FILE")]
    pub rrd: Option<PathBuf>,
    /// Save one Rerun recording per episode, DIR/<instr_id>.rrd, each with its layout
    /// (the folder is created)
    #[arg(long, value_name = "DIR", conflicts_with_all = ["rrd", "rerun"])]
    pub rrd_dir: Option<PathBuf>,
    /// Record only these episodes (instr_id, comma separated); needs --rrd, --rrd-dir or
    /// --rerun
    #[arg(long, value_name = "ID,...", value_delimiter = ',')]
    pub rrd_episodes: Vec<String>,
    /// Stream a Rerun recording to a running viewer: host:port or
    /// rerun+http://host:port/proxy (the viewer's default is 127.0.0.1:9876)
    #[arg(long, value_name = "ADDR")]
    pub rerun: Option<String>,
    /// Rerun recording id; give sfco-cloud (and other processes) the same one to merge
    /// their logs into one recording [default: random]
    #[arg(long, value_name = "ID", env = "SFCO_RECORDING_ID")]
    pub recording_id: Option<String>,
}

impl RecordArgs {
    pub fn is_on(&self) -> bool {
        self.rrd.is_some() || self.rrd_dir.is_some() || self.rerun.is_some()
    }
}

/// What the recordings show (`[recorder]` in the edge config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecorderConfig {
    /// Perceived objects drawn in the perceived graph, nearest first (one node per label).
    pub perceived_max: usize,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        RecorderConfig { perceived_max: 8 }
    }
}

/// A `[recorder]` setting out of range.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RecorderConfigError {
    #[error("recorder.perceived_max must be at least 1")]
    NoPerceived,
}

impl RecorderConfig {
    pub fn validate(&self) -> Result<(), RecorderConfigError> {
        if self.perceived_max == 0 {
            return Err(RecorderConfigError::NoPerceived);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn at_least_one_perceived_object_is_drawn() {
        assert_eq!(RecorderConfig::default().validate(), Ok(()));
        let none = RecorderConfig { perceived_max: 0 };
        assert_eq!(none.validate(), Err(RecorderConfigError::NoPerceived));
        assert!(none
            .validate()
            .unwrap_err()
            .to_string()
            .contains("perceived_max"));
    }
}
