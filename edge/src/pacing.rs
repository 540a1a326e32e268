//! The route's move budget, learned (pure).
//!
//! A route's subgoals before its final stop are paced over a budget of moves (the
//! navigator's `pace_prior`): a subgoal that does not show
//! itself is given up after its share of the moves left, so the chain reaches its stop
//! rather than the step cap. [`PacingPrior`] says how many moves a route of a given
//! plan gets, by the number of subgoals before the stop in the route's first plan.
//!
//! `sfco-sim fit-pacing` fits it by outcome on R2R training episodes: every episode is
//! run through the whole stack once per candidate budget, and each group of plans gets
//! the budget under which most of its episodes succeed. It writes the file this build
//! embeds (`config/pacing.json`), so a robot needs no file for it; a fleet whose
//! instructions read otherwise fits its own.

use crate::learned::LearnedFile;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The `format` field of a pacing prior file.
pub const PRIOR_FORMAT: &str = "sfco-pacing-prior";
/// The version of the pacing prior file this build reads and writes.
pub const PRIOR_VERSION: u32 = 1;
/// The command that makes a pacing prior file.
pub const PRIOR_COMMAND: &str = "sfco-sim fit-pacing --out config/pacing.json";
const EMBEDDED: &str = include_str!("../../config/pacing.json");

/// What a group's `subgoals` counts.
pub const PRIOR_KEY: &str = "subgoals before the final stop in the route's first plan";

/// What is wrong with a pacing prior.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum PacingError {
    #[error("format is {0:?}, not {PRIOR_FORMAT:?}")]
    Format(String),
    #[error(
        "a pacing prior of version {0}, this build reads version {PRIOR_VERSION}; \
         make a new one with `{PRIOR_COMMAND}`"
    )]
    Version(u32),
    /// The groups count something else than [`PRIOR_KEY`].
    #[error(
        "groups by {0:?}, this build groups by {PRIOR_KEY:?}; make a new one with \
         `{PRIOR_COMMAND}`"
    )]
    Key(String),
    #[error("no groups")]
    NoGroups,
    #[error("the pooled budget is 0 moves")]
    PooledZero,
    /// Group `group` (from 1) is not for `group` subgoals.
    #[error("group {group} is for {subgoals} subgoals, expected {group}")]
    Gap { group: usize, subgoals: u32 },
    #[error("the budget for {subgoals} subgoals is 0 moves")]
    ZeroBudget { subgoals: u32 },
}

/// The plans with this many subgoals before their stop (the last group: this many or
/// more), and their budget.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PacingGroup {
    pub subgoals: u32,
    /// Moves the route gets.
    pub moves: u32,
    /// Training episodes in the group (0: too few for a budget of their own, so the
    /// group has the pooled budget).
    pub episodes: u32,
}

/// Move budgets by the number of subgoals before the stop (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PacingPrior {
    pub format: String,
    pub version: u32,
    /// What `subgoals` counts ([`PRIOR_KEY`]).
    pub key: String,
    /// What the budgets were chosen on.
    pub fitted_on: String,
    /// The one budget under which most of all those episodes succeed: what a fixed
    /// budget for every route would be (`--ablate pacing-prior`).
    pub pooled_moves: u32,
    /// Groups by increasing `subgoals`, the first for 1, each one more than the one
    /// before; the last also takes every longer plan.
    pub groups: Vec<PacingGroup>,
}

impl LearnedFile for PacingPrior {
    const WHAT: &'static str = "a pacing prior";
    const COMMAND: &'static str = PRIOR_COMMAND;
    type Invalid = PacingError;
    fn validate(&self) -> Result<(), PacingError> {
        PacingPrior::validate(self)
    }
    fn fitted_on(&self) -> &str {
        &self.fitted_on
    }
    const EMBEDDED: &'static str = EMBEDDED;
}

/// The group key of a plan of `chain_len` subgoals whose last is its stop.
pub fn subgoals_before_stop(chain_len: usize) -> u32 {
    chain_len.saturating_sub(1).max(1).min(u32::MAX as usize) as u32
}

impl PacingPrior {
    /// A prior of these groups (budgets by `subgoals` 1, 2, ...).
    pub fn new(fitted_on: String, pooled_moves: u32, groups: Vec<PacingGroup>) -> Self {
        PacingPrior {
            format: PRIOR_FORMAT.into(),
            version: PRIOR_VERSION,
            key: PRIOR_KEY.into(),
            fitted_on,
            pooled_moves,
            groups,
        }
    }

    /// Checks format, version, key and that the groups cover 1, 2, ... with budgets.
    pub fn validate(&self) -> Result<(), PacingError> {
        if self.format != PRIOR_FORMAT {
            return Err(PacingError::Format(self.format.clone()));
        }
        if self.version != PRIOR_VERSION {
            return Err(PacingError::Version(self.version));
        }
        if self.key != PRIOR_KEY {
            return Err(PacingError::Key(self.key.clone()));
        }
        if self.groups.is_empty() {
            return Err(PacingError::NoGroups);
        }
        if self.pooled_moves == 0 {
            return Err(PacingError::PooledZero);
        }
        for (i, g) in self.groups.iter().enumerate() {
            if g.subgoals as usize != i + 1 {
                return Err(PacingError::Gap {
                    group: i + 1,
                    subgoals: g.subgoals,
                });
            }
            if g.moves == 0 {
                return Err(PacingError::ZeroBudget {
                    subgoals: g.subgoals,
                });
            }
        }
        Ok(())
    }

    /// The moves a route gets whose first plan has `subgoals` before its stop.
    pub fn budget(&self, subgoals: u32) -> u32 {
        let i = (subgoals.max(1) as usize - 1).min(self.groups.len() - 1);
        self.groups[i].moves
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learned::LearnedError;

    fn prior(moves: &[u32]) -> PacingPrior {
        PacingPrior::new(
            "test".into(),
            7,
            (moves.iter().enumerate())
                .map(|(i, &m)| PacingGroup {
                    subgoals: i as u32 + 1,
                    moves: m,
                    episodes: 10,
                })
                .collect(),
        )
    }

    #[test]
    fn budgets_by_group_and_the_last_takes_longer_plans() {
        let p = prior(&[8, 7, 6]);
        assert_eq!(p.budget(0), 8);
        assert_eq!(p.budget(1), 8);
        assert_eq!(p.budget(2), 7);
        assert_eq!(p.budget(3), 6);
        assert_eq!(p.budget(9), 6);
        assert_eq!(subgoals_before_stop(0), 1);
        assert_eq!(subgoals_before_stop(1), 1);
        assert_eq!(subgoals_before_stop(4), 3);
    }

    #[test]
    fn the_embedded_prior_is_valid_and_bad_files_are_refused() {
        let p = &PacingPrior::embedded();
        assert!(p.validate().is_ok());
        assert!(p.groups.iter().all(|g| g.moves > 0));
        let text = serde_json::to_string(p).unwrap();
        assert_eq!(&PacingPrior::from_json(&text).unwrap(), p);

        let mut old = p.clone();
        old.version = PRIOR_VERSION + 1;
        let e = old.validate().unwrap_err();
        assert_eq!(e, PacingError::Version(PRIOR_VERSION + 1));
        assert!(e.to_string().contains("fit-pacing"), "{e}");
        let e = PacingPrior::from_json("{\"format\": 1}").unwrap_err();
        assert!(matches!(e, LearnedError::Parse { .. }), "{e}");
        assert!(e.to_string().contains("fit-pacing"), "{e}");
        let mut gap = prior(&[8, 7]);
        gap.groups[1].subgoals = 3;
        let e = gap.validate().unwrap_err();
        assert_eq!(
            e,
            PacingError::Gap {
                group: 2,
                subgoals: 3
            }
        );
        assert_eq!(e.to_string(), "group 2 is for 3 subgoals, expected 2");
        let e = prior(&[8, 0]).validate().unwrap_err();
        assert_eq!(e, PacingError::ZeroBudget { subgoals: 2 });
        assert_eq!(e.to_string(), "the budget for 2 subgoals is 0 moves");
        assert_eq!(prior(&[]).validate(), Err(PacingError::NoGroups));
        let mut key = prior(&[7]);
        key.key = "words".into();
        let e = key.validate().unwrap_err();
        assert_eq!(e, PacingError::Key("words".into()));
        assert!(e.to_string().contains("fit-pacing"), "{e}");
    }
}
