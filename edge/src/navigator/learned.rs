//! The learned files a navigator decides with, passed in when it is made.

use crate::first_move::{FirstMoveError, FirstMoveModel};
use crate::learned::{LearnedFile, LoadError};
use crate::pacing::{PacingError, PacingPrior};
use crate::trigger::{TriggerModel, TriggerModelError};
use std::path::Path;
use std::sync::Arc;
use thiserror::Error;

/// Why the learned files named cannot be used: the file that is wrong, and how.
#[derive(Debug, Error)]
pub enum LearnedFilesError {
    #[error(transparent)]
    FirstMove(#[from] LoadError<FirstMoveError>),
    #[error(transparent)]
    Pacing(#[from] LoadError<PacingError>),
    #[error(transparent)]
    Trigger(#[from] LoadError<TriggerModelError>),
}

/// The learned files a navigator decides with: the first-move model (used with
/// [`super::NavigatorConfig::first_move_model`]) and the pacing prior (with
/// [`super::NavigatorConfig::pace_prior`]). Read-only, and shared by every episode made
/// with it. The default is the files this build embeds.
#[derive(Clone, PartialEq)]
pub struct Learned {
    pub first_move: Arc<FirstMoveModel>,
    pub pacing: Arc<PacingPrior>,
    /// The trigger model (used with `[core.bridge] trigger = "learned"`).
    pub trigger: Arc<TriggerModel>,
}

impl Learned {
    /// The files this build embeds (`config/first-move.json`, `config/pacing.json`).
    pub fn embedded() -> Self {
        Learned {
            first_move: Arc::new(FirstMoveModel::embedded()),
            pacing: Arc::new(PacingPrior::embedded()),
            trigger: Arc::new(TriggerModel::embedded()),
        }
    }

    /// The files at these paths (made by `sfco-sim fit-first-move` and `sfco-sim
    /// fit-pacing`), the embedded one where a path is None; logs what each file read was
    /// fitted on.
    pub fn load(
        first_move: Option<&Path>,
        pacing: Option<&Path>,
        trigger: Option<&Path>,
    ) -> Result<Self, LearnedFilesError> {
        Ok(Learned {
            first_move: Arc::new(file_or_embedded(first_move)?),
            pacing: Arc::new(file_or_embedded(pacing)?),
            trigger: Arc::new(file_or_embedded(trigger)?),
        })
    }
}

impl Default for Learned {
    fn default() -> Self {
        Learned::embedded()
    }
}

impl std::fmt::Debug for Learned {
    /// What each file was fitted on, not its numbers.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Learned")
            .field("first_move", &self.first_move.fitted_on)
            .field("pacing", &self.pacing.fitted_on)
            .field("trigger", &self.trigger.fitted_on)
            .finish()
    }
}

fn file_or_embedded<T: LearnedFile>(path: Option<&Path>) -> Result<T, LoadError<T::Invalid>> {
    let Some(path) = path else {
        return Ok(T::embedded());
    };
    let v: T = T::load(path)?;
    tracing::info!(file = %path.display(), fitted_on = v.fitted_on(), "{}", T::WHAT);
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learned::LearnedError;

    #[test]
    fn a_file_given_replaces_the_embedded_one_and_a_bad_one_is_refused() {
        assert_eq!(
            Learned::load(None, None, None).unwrap(),
            Learned::embedded()
        );
        let dir = std::env::temp_dir().join(format!("sfco-learned-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut prior = PacingPrior::embedded();
        prior.pooled_moves += 1;
        let path = dir.join("pacing.json");
        std::fs::write(&path, serde_json::to_string(&prior).unwrap()).unwrap();
        let learned = Learned::load(None, Some(&path), None).unwrap();
        assert_eq!(*learned.pacing, prior);
        assert_eq!(learned.first_move, Learned::embedded().first_move);
        prior.groups[0].moves = 0;
        std::fs::write(&path, serde_json::to_string(&prior).unwrap()).unwrap();
        let e = Learned::load(None, Some(&path), None).unwrap_err();
        let LearnedFilesError::Pacing(LoadError::Bad { path: named, error }) = &e else {
            panic!("not a bad pacing file: {e:?}");
        };
        assert_eq!(named, &path);
        let zero = PacingError::ZeroBudget { subgoals: 1 };
        assert!(
            matches!(error, LearnedError::Invalid(z) if *z == zero),
            "{e}"
        );
        let e = e.to_string();
        assert!(e.contains("pacing.json") && e.contains("0 moves"), "{e}");
        let e = Learned::load(Some(&path), None, None).unwrap_err();
        assert!(matches!(e, LearnedFilesError::FirstMove(_)), "{e}");
        assert!(e.to_string().contains("fit-first-move"), "{e}");
        let missing = dir.join("missing.json");
        let e = Learned::load(Some(&missing), None, None).unwrap_err();
        let read = matches!(&e, LearnedFilesError::FirstMove(LoadError::Read { .. }));
        assert!(read, "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
