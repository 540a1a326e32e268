//! The navigator's settings, and the object-goal preset over them.

use crate::first_move::ViewGeometry;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// What is wrong with navigator settings; `table` is where they were read
/// (`navigator`, or `object_goal` for the object-goal navigator).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum NavigatorConfigError {
    #[error("{table}.{field} must be a positive number, got {value}")]
    NotPositive {
        table: &'static str,
        field: &'static str,
        value: f32,
    },
    #[error("{table}.{field} must be >= 0, got {value}")]
    Negative {
        table: &'static str,
        field: &'static str,
        value: f32,
    },
    /// `max_steps` or `max_moves_per_subgoal` is 0.
    #[error("{table}.max_steps and max_moves_per_subgoal must be >= 1")]
    NoMoves {
        table: &'static str,
        max_steps: u32,
        max_moves_per_subgoal: u32,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NavigatorConfig {
    /// A subgoal object is reached within this distance, metres: near enough for a person
    /// who asked the robot to go to it. The final `stop` closes in on its object while a
    /// candidate is nearer to it than the robot. (R2R and REVERIE count a stop within 3 m
    /// as success; `sfco-sim` sets its own reach, `[eval] reach_m` of `config/sim.toml`.)
    pub reach_m: f32,
    /// Step cap per episode.
    pub max_steps: u32,
    /// Half width of a candidate's view sector, radians.
    pub view_half_angle_rad: f32,
    /// Score subtracted per earlier visit of a candidate.
    pub revisit_penalty: f32,
    /// Elevation beyond which a candidate counts as stairs, radians.
    pub stairs_elevation_rad: f32,
    /// Moves after which an unreached subgoal is given up.
    pub max_moves_per_subgoal: u32,
    /// Pace the chain over this many moves: a subgoal before the final `stop` is given
    /// up after `ceil((pace_moves - moves made) / subgoals left before the stop)` moves
    /// (at least 1, at most `max_moves_per_subgoal`), so the chain reaches its final
    /// stop, where the robot stops on purpose, instead of running into the step cap
    /// half way. 0: no fixed budget ([`Self::pace_prior`] gives one, else pacing is
    /// off). [`Self::pace_from_plan`] paces over the plan's own estimate instead, and
    /// wins when the plan has one.
    pub pace_moves: u32,
    /// Without `pace_moves`: the budget is the learned prior's
    /// ([`crate::pacing::PacingPrior`], fitted on R2R training episodes by outcome by
    /// `sfco-sim fit-pacing`) for the number of subgoals before the stop in the route's
    /// first plan, fixed for the episode.
    pub pace_prior: bool,
    /// Pace the chain over the plan's estimate of the route's length
    /// ([`Plan::route_m`]), as `pace_moves` does over a fixed count: the moves left are
    /// `ceil((route_m - metres travelled) / metres per move)`, the metres per move being
    /// the mean of the moves made (before the first, the nearest candidate's distance). A plan
    /// without an estimate is not paced (unless `pace_moves` is set).
    pub pace_from_plan: bool,
    /// Weight of "keep going the way you face" (cosine of a candidate's bearing) when
    /// exploring: paths rarely double back.
    pub forward_weight: f32,
    /// Weight of the later subgoals' objects seen in a candidate's view when exploring
    /// (halved per subgoal further down the chain); 0 looks at the current subgoal only.
    pub lookahead_weight: f32,
    /// Weight of the current subgoal's imagined objects seen in a candidate's view when
    /// exploring (the subgoal object itself weighs 2).
    pub imagined_weight: f32,
    /// An object within this planar distance of a candidate's position counts as in its
    /// view, whatever its bearing, metres.
    pub near_candidate_m: f32,
    /// A `stop` subgoal that is not the last one of the chain is treated as `approach`
    /// (only the final landmark ends the episode).
    pub stop_only_at_end: bool,
    /// The final `stop`: move while a candidate is this much nearer to the goal object
    /// than the agent is, metres. Without `memory`, 0 stops as soon as the object is
    /// within `reach_m`; with it and `stop_walks_on`, 0 moves to any nearer waypoint.
    pub stop_closer_m: f32,
    /// With `memory`, the final `stop` walks on to the known waypoint nearest to its
    /// object, seen or remembered (while one is `stop_closer_m` nearer). Off, it goes
    /// towards the object only while it is in view beyond `reach_m`, and stops once it
    /// is within reach or only remembered: on a described route the robot is then most
    /// likely where the instruction ends, and closing in on an estimated position, or
    /// walking back to an object seen earlier, overshoots it. An object not known yet
    /// is searched for either way (`search_moves`).
    pub stop_walks_on: bool,
    /// A re-plan whose first subgoal is the active one keeps the moves made on it.
    pub keep_progress: bool,
    /// The final `stop` with its object not perceived: explore this many moves looking
    /// for it before stopping (0 stops at once).
    pub search_moves: u32,
    /// Keep a topological memory of the episode ([`crate::topo`]): explore towards the
    /// best frontier anywhere on the known graph (not only the current candidates), and
    /// go back to the final stop's object when it was seen earlier but is out of view now.
    pub memory: bool,
    /// With `memory`: path length cost of reaching a frontier, score per metre, once
    /// the robot has moved ([`Outset::Underway`]).
    pub frontier_cost_per_m: f32,
    /// With `memory`: a remembered object this close to a frontier counts in its view,
    /// metres.
    pub frontier_radius_m: f32,
    /// Exploring before the first move ([`Outset::Start`]): score lost per object
    /// within `near_candidate_m` of a way on. The way on from the start is through free
    /// floor, not into the furniture around the robot. Once the robot has moved it is
    /// not used: the frontiers were seen from different places, so their object counts
    /// do not compare.
    pub first_move_clutter: f32,
    /// Exploring before the first move ([`Outset::Start`]): score per metre of free
    /// space the robot sees along a way on ([`Candidate::free_m`]). At the start the
    /// robot has no way it came from to keep to, and the heading it was put down in
    /// says little; the way on is into open space rather than to the nearest wall.
    /// Underway it is not used: going on the way the robot faces says more.
    pub free_weight: f32,
    /// The first move of the episode goes where the learned first-move model
    /// ([`crate::first_move`], fitted on R2R training starts by `sfco-sim
    /// fit-first-move`) scores best, whatever the first subgoal's policy chose: before
    /// its first move the robot has no way it came from, and the model weighs the start's
    /// evidence (bearing, slope, free space, what is in view, the plan's objects and first
    /// skill) as the training routes did.
    pub first_move_model: bool,
}

impl Default for NavigatorConfig {
    fn default() -> Self {
        NavigatorConfig {
            reach_m: 1.0,
            max_steps: 15,
            view_half_angle_rad: 0.6,
            revisit_penalty: 2.0,
            stairs_elevation_rad: 0.15,
            max_moves_per_subgoal: 4,
            pace_moves: 0,
            pace_prior: true,
            pace_from_plan: false,
            forward_weight: 1.0,
            lookahead_weight: 0.5,
            imagined_weight: 0.0,
            near_candidate_m: 1.5,
            stop_only_at_end: true,
            stop_closer_m: 1.0,
            stop_walks_on: false,
            keep_progress: true,
            search_moves: 0,
            memory: true,
            frontier_cost_per_m: 0.5,
            frontier_radius_m: 4.0,
            first_move_clutter: 1.0,
            free_weight: 1.0,
            first_move_model: true,
        }
    }
}

impl NavigatorConfig {
    /// The view of a way on the first-move model sees: `near_candidate_m`,
    /// `view_half_angle_rad` and `stairs_elevation_rad`.
    pub fn view_geometry(&self) -> ViewGeometry {
        ViewGeometry {
            near_m: self.near_candidate_m,
            half_angle_rad: self.view_half_angle_rad,
            stairs_rad: self.stairs_elevation_rad,
        }
    }

    /// The object-goal preset over these route settings, for tasks such as REVERIE's ("go
    /// to the bathroom and clean the sink"): the route is not described, so the robot
    /// searches longer, keeps going the way it faces, judges frontiers by more of their
    /// surroundings, and lets the imagined objects (the room's) guide it. The fields it
    /// does not name keep their values here.
    pub fn object_goal(&self) -> NavigatorConfig {
        NavigatorConfig {
            max_steps: 30,
            max_moves_per_subgoal: 5,
            // No pacing: the route is not described.
            pace_moves: 0,
            pace_prior: false,
            pace_from_plan: false,
            search_moves: 20,
            memory: true,
            forward_weight: 6.0,
            imagined_weight: 1.0,
            frontier_radius_m: 5.0,
            frontier_cost_per_m: 0.35,
            stop_closer_m: 0.0,
            stop_walks_on: true,
            first_move_clutter: 0.0,
            free_weight: 0.0,
            // Fitted on routes, not on object-goal tasks.
            first_move_model: false,
            ..self.clone()
        }
    }

    /// These settings with `keys` (a TOML table of some of them, such as
    /// `[core.object_goal]`) written over them; a key left out keeps its value here, and
    /// an unknown key or a value of the wrong type is refused.
    pub fn with_keys(&self, keys: &toml::Table) -> Result<NavigatorConfig, toml::de::Error> {
        let mut table = toml::Table::try_from(self).map_err(serde::de::Error::custom)?;
        table.extend(keys.clone());
        toml::Value::Table(table).try_into()
    }
}

impl NavigatorConfig {
    /// Checks the ranges of the `[core.navigator]` settings.
    pub fn validate(&self) -> Result<(), NavigatorConfigError> {
        self.validate_in("navigator")
    }

    /// Checks the ranges, naming the settings as keys of `table`.
    pub(crate) fn validate_in(&self, table: &'static str) -> Result<(), NavigatorConfigError> {
        let positive = [
            ("reach_m", self.reach_m),
            ("view_half_angle_rad", self.view_half_angle_rad),
            ("stairs_elevation_rad", self.stairs_elevation_rad),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(NavigatorConfigError::NotPositive {
                    table,
                    field,
                    value,
                });
            }
        }
        let non_negative = [
            ("revisit_penalty", self.revisit_penalty),
            ("forward_weight", self.forward_weight),
            ("lookahead_weight", self.lookahead_weight),
            ("imagined_weight", self.imagined_weight),
            ("near_candidate_m", self.near_candidate_m),
            ("stop_closer_m", self.stop_closer_m),
            ("frontier_cost_per_m", self.frontier_cost_per_m),
            ("frontier_radius_m", self.frontier_radius_m),
            ("first_move_clutter", self.first_move_clutter),
            ("free_weight", self.free_weight),
        ];
        for (field, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(NavigatorConfigError::Negative {
                    table,
                    field,
                    value,
                });
            }
        }
        if self.max_steps == 0 || self.max_moves_per_subgoal == 0 {
            return Err(NavigatorConfigError::NoMoves {
                table,
                max_steps: self.max_steps,
                max_moves_per_subgoal: self.max_moves_per_subgoal,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::navigator::fixtures::*;
    use crate::navigator::{NavigatorConfig, NavigatorConfigError};

    #[test]
    fn object_goal_overrides_only_their_fields() {
        let base = NavigatorConfig {
            reach_m: 2.5,
            ..policy_cfg()
        };
        let keys = |text: &str| toml::from_str::<toml::Table>(text).unwrap();
        let preset = base.object_goal();
        let cfg = preset.with_keys(&keys("max_steps = 12")).unwrap();
        assert_eq!(cfg.max_steps, 12);
        assert_eq!(cfg.reach_m, 2.5, "the preset keeps what it does not name");
        assert_eq!(cfg.search_moves, 20);
        assert_eq!(preset.with_keys(&keys("")).unwrap(), preset);
        assert!(cfg.validate().is_ok());
        assert!(preset.with_keys(&keys("max_step = 12")).is_err());
        assert!(preset.with_keys(&keys("max_steps = \"12\"")).is_err());
    }

    #[test]
    fn config_validation_names_the_field() {
        let bad = NavigatorConfig {
            reach_m: f32::NAN,
            ..policy_cfg()
        };
        let e = bad.validate().unwrap_err();
        let want = NavigatorConfigError::NotPositive {
            table: "navigator",
            field: "reach_m",
            value: f32::NAN,
        };
        // NaN is not equal to itself: compare the names, then the text.
        assert!(
            matches!(e, NavigatorConfigError::NotPositive { field: "reach_m", value, .. } if value.is_nan()),
            "{e:?}"
        );
        assert_eq!(e.to_string(), want.to_string());
        assert_eq!(
            e.to_string(),
            "navigator.reach_m must be a positive number, got NaN"
        );
        let bad = NavigatorConfig {
            free_weight: -1.0,
            ..policy_cfg()
        };
        assert_eq!(
            bad.validate_in("object_goal"),
            Err(NavigatorConfigError::Negative {
                table: "object_goal",
                field: "free_weight",
                value: -1.0
            })
        );
        let bad = NavigatorConfig {
            max_moves_per_subgoal: 0,
            ..policy_cfg()
        };
        let e = bad.validate().unwrap_err();
        assert!(
            matches!(
                e,
                NavigatorConfigError::NoMoves {
                    max_moves_per_subgoal: 0,
                    ..
                }
            ),
            "{e}"
        );
        assert!(NavigatorConfig::default().validate().is_ok());
    }
}
