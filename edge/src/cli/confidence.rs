//! `sfco-edge confidence --input FILE`: the bridge on a history given as JSON.
//!
//! Input: `{"perceived": [[label, ...], ...], "imagined": [[label, ...], ...]}`, one list
//! per step (step k of "imagined" is the imagined graph active at step k). Output: one
//! JSON object `{"n", "m", "p", "q", "psi_u", "psi_a", "exponent", "bound",
//! "confidence"}` as [`sfco_shared::bridge::BridgeReport`].

use serde::Deserialize;
use sfco_shared::bridge::{compute, BoundKind, Bridge, BridgeReport};
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct History {
    perceived: Vec<Vec<String>>,
    imagined: Vec<Vec<String>>,
}

/// Why a history is not one the bridge can run.
#[derive(Debug, Error)]
pub enum HistoryError {
    #[error("malformed input: {0}")]
    Malformed(serde_json::Error),
    #[error(
        "\"perceived\" has {perceived} steps but \"imagined\" has {imagined}; they must be \
         the same length"
    )]
    UnequalLengths { perceived: usize, imagined: usize },
}

/// Why a history file gives no report.
#[derive(Debug, Error)]
pub enum ConfidenceError {
    #[error("cannot read {path}: {error}")]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{path}: {error}")]
    History { path: PathBuf, error: HistoryError },
}

/// Reads a history file and returns the bridge's report at its last step.
pub fn from_file(path: &Path, kind: BoundKind) -> Result<BridgeReport, ConfidenceError> {
    let text = std::fs::read_to_string(path).map_err(|error| ConfidenceError::Read {
        path: path.to_path_buf(),
        error,
    })?;
    from_str(&text, kind).map_err(|error| ConfidenceError::History {
        path: path.to_path_buf(),
        error,
    })
}

/// The bridge's report at the last step of the history `text` (JSON).
pub fn from_str(text: &str, kind: BoundKind) -> Result<BridgeReport, HistoryError> {
    let h: History = serde_json::from_str(text).map_err(HistoryError::Malformed)?;
    if h.perceived.len() != h.imagined.len() {
        return Err(HistoryError::UnequalLengths {
            perceived: h.perceived.len(),
            imagined: h.imagined.len(),
        });
    }
    // The incremental bridge is what the robot runs; check it against Algorithm 1.
    let mut bridge = Bridge::new(kind);
    for (p, i) in h.perceived.iter().zip(&h.imagined) {
        bridge.push(p.iter().map(String::as_str), i.iter().map(String::as_str));
    }
    let report = bridge.last();
    debug_assert_eq!(report, compute(kind, &h.perceived, &h.imagined));
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unequal_lengths_and_bad_json_are_errors() {
        let e = from_str(
            r#"{"perceived": [["a"]], "imagined": []}"#,
            BoundKind::Paper,
        );
        let e = e.unwrap_err();
        assert!(
            matches!(
                e,
                HistoryError::UnequalLengths {
                    perceived: 1,
                    imagined: 0
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("same length"), "{e}");
        assert!(from_str("{", BoundKind::Paper)
            .unwrap_err()
            .to_string()
            .contains("malformed"));
        assert!(from_str(r#"{"perceived": []}"#, BoundKind::Paper).is_err());
    }

    #[test]
    fn matches_the_reference() {
        let text = r#"{"perceived": [["chair", "table"], ["couch"]],
                       "imagined": [["chair"], ["chair", "sofa"]]}"#;
        let r = from_str(text, BoundKind::Paper).unwrap();
        let reference = compute(
            BoundKind::Paper,
            &[vec!["chair", "table"], vec!["couch"]],
            &[vec!["chair"], vec!["chair", "sofa"]],
        );
        assert_eq!(r, reference);
        assert_eq!((r.n, r.m), (2, 3));
    }
}
