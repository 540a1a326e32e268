//! The settings of one episode's state machine (`[core]` in the edge config).

use crate::navigator::{Learned, NavigatorConfig, NavigatorConfigError};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use sfco_shared::bridge::BoundKind;
use sfco_shared::msg::PlanOptions;
use thiserror::Error;

/// What is wrong with the `[core]` settings.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CoreConfigError {
    #[error("tau must lie in [0, 1], got {0}")]
    Tau(f64),
    #[error("bridge.perceived_within_m must be a distance >= 0, got {0}")]
    PerceivedWithin(f32),
    #[error("bridge.progress_scale must be a number >= 0 (0: off), got {0}")]
    ProgressScale(f32),
    /// `[core.navigator]` or `[core.object_goal]`.
    #[error(transparent)]
    Navigator(#[from] NavigatorConfigError),
    /// `[core.motion]`.
    #[error("{0}")]
    Motion(String),
}

/// What the edge does while a plan request is outstanding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PendingPolicy {
    /// Hold the action until the plan arrives (Algorithm 2).
    #[default]
    Wait,
    /// Keep executing the current chain; switch when the plan arrives.
    Continue,
}

/// Settings of the pure core.
///
/// In TOML, `[core.object_goal]` holds only the navigator keys object-goal tasks set
/// otherwise: they are read over [`NavigatorConfig::object_goal`], the preset over
/// `[core.navigator]` as read, so a key left out keeps the preset's value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(remote = "Self", deny_unknown_fields, default)]
pub struct CoreConfig {
    /// Confidence threshold `tau`: plan when `C_t <= tau` (1.0: every step).
    pub tau: f64,
    pub bound: BoundKind,
    pub pending: PendingPolicy,
    pub options: PlanOptions,
    /// Perceived objects sent to the planner, nearest first.
    pub max_seen_in_request: usize,
    /// The navigator for route instructions ([`sfco_shared::msg::TaskKind::R2r`]).
    pub navigator: NavigatorConfig,
    /// The navigator for object-goal instructions ([`sfco_shared::msg::TaskKind::Reverie`]), which name
    /// where to end but not how to get there: by default
    /// [`NavigatorConfig::object_goal`] over `navigator`.
    #[serde(skip_deserializing)]
    pub object_goal: NavigatorConfig,
    /// What goes into the bridge's graphs, and when it may trigger.
    pub bridge: BridgeConfig,
    /// The learned files the navigators decide with; not in TOML: the edge config's
    /// `first_move` and `pacing` name files to read instead of the embedded ones
    /// (`EdgeConfig::load_learned`).
    #[serde(skip)]
    pub learned: Learned,
    /// The closed loop with the robot's motion stack ([`crate::motion`]).
    pub motion: crate::motion::MotionConfig,
}

/// When the bridge's time nodes start over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Restart {
    /// Never: the whole episode is one history (the paper).
    #[default]
    Episode,
    /// At every plan received: the evidence is about the plan being followed.
    Plan,
    /// At every subgoal switch: the evidence is about the subgoal being walked to.
    Subgoal,
}

/// The inputs of the bridge and the evidence the trigger needs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    /// Only perceived objects within this distance go into `G^p_t`, metres (0: all
    /// that were detected).
    pub perceived_within_m: f32,
    /// When the history restarts.
    pub restart: Restart,
    /// What `G^i_t` holds.
    pub imagined: ImaginedSource,
    /// A low-confidence request needs at least this many steps seen by the bridge since
    /// the last plan arrived (0: none). Right after a plan the bridge has one time node,
    /// no pairs and `C_t = 0`: that says nothing about the plan. `tau = 1.0` (plan every
    /// step, SF-Nav) ignores it.
    pub min_evidence_steps: u32,
    /// The progress term of the trigger's confidence (0: off, the paper's bridge
    /// alone). With an estimate of the route's length (the plan's [`Plan::route_m`], else
    /// the edge's own, [`super::EpisodeCore::with_route_estimate`]), the trigger's `C_t` is
    /// `min(C_bridge, exp(-(d / (s route_m))^2))`, `d` the metres travelled and `s` this
    /// scale: a robot that has gone its route's length without stopping is likely lost,
    /// whatever it sees. A vacuous bound (`bound = 1`, `C_bridge
    /// = 0`: not enough agreement to say anything) abstains then, so the robot does not
    /// call at the start only because it has seen little yet.
    ///
    /// [`Plan::route_m`]: sfco_shared::msg::Plan::route_m
    pub progress_scale: f32,
    /// How the trigger's `C_t` is made.
    pub trigger: TriggerKind,
}

/// How the trigger's `C_t` is made.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TriggerKind {
    /// `1 - P(off the route)` of the learned trigger model ([`crate::trigger`]), whose
    /// features include the bridge's confidence, the progress term's ratio and what the
    /// captions showed of the instruction's places.
    #[default]
    Learned,
    /// The bridge's confidence capped by the progress term ([`BridgeConfig::progress_scale`]).
    Progress,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        BridgeConfig {
            perceived_within_m: 0.0,
            restart: Restart::Episode,
            min_evidence_steps: 2,
            imagined: ImaginedSource::Subgoal,
            progress_scale: 1.0,
            trigger: TriggerKind::Learned,
        }
    }
}

/// Where the bridge's imagined graph comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImaginedSource {
    /// The active subgoal's imagined graph (its object and the objects the planner
    /// expects near it; the paper).
    #[default]
    Subgoal,
    /// The landmarks still ahead: the objects of the active subgoal and of every later
    /// one in the chain.
    Chain,
}

impl Default for CoreConfig {
    fn default() -> Self {
        CoreConfig {
            tau: 0.85,
            bound: BoundKind::Paper,
            pending: PendingPolicy::Wait,
            options: PlanOptions::default(),
            max_seen_in_request: 24,
            navigator: NavigatorConfig::default(),
            object_goal: NavigatorConfig::default().object_goal(),
            bridge: BridgeConfig::default(),
            learned: Learned::embedded(),
            motion: crate::motion::MotionConfig::default(),
        }
    }
}

impl Serialize for CoreConfig {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        CoreConfig::serialize(self, s)
    }
}

impl<'de> Deserialize<'de> for CoreConfig {
    /// The derived reading of every field but `object_goal`, whose keys are then read
    /// over the object-goal preset of `navigator` (see [`CoreConfig`]).
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut table = toml::Table::deserialize(d)?;
        let keys = match table.remove("object_goal") {
            None => toml::Table::new(),
            Some(toml::Value::Table(keys)) => keys,
            Some(other) => {
                return Err(D::Error::custom(format!(
                    "object_goal: expected a table of navigator settings, found a {}",
                    other.type_str()
                )))
            }
        };
        let mut cfg =
            CoreConfig::deserialize(toml::Value::Table(table)).map_err(D::Error::custom)?;
        cfg.object_goal = (cfg.navigator.object_goal().with_keys(&keys))
            .map_err(|e| D::Error::custom(format!("object_goal: {e}")))?;
        Ok(cfg)
    }
}

impl CoreConfig {
    /// Checks the ranges of the settings, the two navigators' included.
    pub fn validate(&self) -> Result<(), CoreConfigError> {
        if !(0.0..=1.0).contains(&self.tau) {
            return Err(CoreConfigError::Tau(self.tau));
        }
        let within = self.bridge.perceived_within_m;
        if !(within.is_finite() && within >= 0.0) {
            return Err(CoreConfigError::PerceivedWithin(within));
        }
        let scale = self.bridge.progress_scale;
        if !(scale.is_finite() && scale >= 0.0) {
            return Err(CoreConfigError::ProgressScale(scale));
        }
        self.navigator.validate()?;
        self.motion.validate().map_err(CoreConfigError::Motion)?;
        Ok(self.object_goal.validate_in("object_goal")?)
    }
}
