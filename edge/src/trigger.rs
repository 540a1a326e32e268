//! The trigger's `C_t`, learned (pure): how likely the robot is to be off its route now.
//!
//! The bridge alone does no better than chance at telling "on the route" from "lost"
//! (`docs/benchmark.md`), and its progress cap knows only the metres travelled. What else
//! the edge knows is evidence too: how often the robot comes back to where it was, how
//! far through the chain it is, and, when the robot captions its views, whether the
//! places (rooms) the instruction names have shown up in them. [`TriggerModel`] is a
//! logistic regression over [`FEATURES`] of each step, and `C_t = 1 - P(off the route)`.
//!
//! [`Evidence`] gathers the features online, from what the edge receives (never from
//! the route, which the edge does not know). `sfco-sim fit-trigger` fits the weights on
//! R2R training episodes, labelling each step by whether the robot is more than 3 m from
//! every viewpoint of the reference path, and writes the file the build embeds
//! (`config/trigger.json`); `[core.bridge] trigger = "learned"` uses it.
//!
//! The captions' words are not among the features: counting the instruction's words
//! named by the view ahead tokenises a caption every step, which cost the edge more
//! than it told (`docs/benchmark.md`, "The learned trigger").

use crate::learned::LearnedFile;
use crate::scene::SceneRooms;
use serde::{Deserialize, Serialize};
use sfco_planner::places::Places;
use thiserror::Error;

/// The `format` field of a trigger model file.
pub const MODEL_FORMAT: &str = "sfco-trigger";
/// The version of the model file (and of [`FEATURES`]) this build reads and writes.
pub const MODEL_VERSION: u32 = 1;
/// The command that makes a model file.
pub const MODEL_COMMAND: &str = "sfco-sim fit-trigger --out config/trigger.json";

const EMBEDDED: &str = include_str!("../../config/trigger.json");

/// Number of features per step.
pub const N_FEATURES: usize = 11;

/// The features' names, in order (a model file lists them, and a file with others is
/// refused).
///
/// The metres travelled enter once, as `ln(1 + d)`: a logistic regression given them
/// also linearly, and the steps and the metres over the route's estimate beside them
/// (all near collinear), weighs some of them negatively and so turns less sure the
/// robot is lost the farther it goes beyond the routes it was fitted on.
pub const FEATURES: [&str; N_FEATURES] = [
    "ln_1p_travelled_m",
    "revisit_share",
    "backtracks",
    "bridge",
    "chain_done_share",
    "describes",
    "instruction_places",
    "place_ahead",
    "place_around",
    "place_seen",
    "steps_since_place",
];

/// Steps since a place of the instruction was last seen count up to this.
const MAX_SINCE_PLACE: u32 = 10;

/// What the edge knows of the episode so far, for the trigger's features.
#[derive(Debug, Clone, Default)]
pub struct Evidence {
    /// The places (rooms) the instruction names, and whether each has been seen.
    places: Vec<(String, bool)>,
    visited: std::collections::HashSet<String>,
    /// The last two places the robot was at, the latest last.
    last: [Option<String>; 2],
    revisits: u32,
    backtracks: u32,
    place_ahead: bool,
    place_around: bool,
    since_place: Option<u32>,
}

/// What the navigator and the bridge say at a step (the rest of the features).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepFacts {
    pub travelled_m: f32,
    /// Moves made.
    pub steps: u32,
    /// The bridge's confidence (1 when its bound is vacuous: it abstains).
    pub bridge: f32,
    /// Share of the chain's subgoals done.
    pub chain_done: f32,
    /// The robot has sent scene text in this episode (it captions its views).
    pub describes: bool,
}

impl Evidence {
    /// The evidence of an episode whose instruction is `instruction`.
    pub fn new(places: &Places, instruction: &str) -> Self {
        Evidence {
            places: (places.in_text(instruction).into_iter())
                .map(|p| (p, false))
                .collect(),
            ..Evidence::default()
        }
    }

    /// One step's observation: where the robot is and the rooms its scene texts named
    /// ([`crate::scene::read_scenes`]).
    pub fn observe(&mut self, at: &str, rooms: &SceneRooms) {
        if !at.is_empty() {
            if self.visited.contains(at) {
                self.revisits += 1;
            } else {
                self.visited.insert(at.to_owned());
            }
            if self.last[0].as_deref() == Some(at) {
                self.backtracks += 1;
            }
            if self.last[1].as_deref() != Some(at) {
                self.last = [self.last[1].take(), Some(at.to_owned())];
            }
        }
        let (mut ahead_hit, mut around_hit) = (false, false);
        for (p, seen) in &mut self.places {
            if rooms.around.contains(p) {
                *seen = true;
                around_hit = true;
                ahead_hit |= rooms.ahead.contains(p);
            }
        }
        self.place_ahead = ahead_hit;
        self.place_around = around_hit;
        self.since_place = if around_hit {
            Some(0)
        } else {
            self.since_place.map(|s| s.saturating_add(1))
        };
    }

    /// The features of the step just observed.
    pub fn features(&self, facts: StepFacts) -> [f32; N_FEATURES] {
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        let steps = facts.steps.max(1) as f32;
        let has_places = facts.describes && !self.places.is_empty();
        [
            facts.travelled_m.max(0.0).ln_1p(),
            self.revisits as f32 / steps,
            self.backtracks as f32,
            facts.bridge,
            facts.chain_done,
            flag(facts.describes),
            flag(has_places),
            flag(has_places && self.place_ahead),
            flag(has_places && self.place_around),
            flag(has_places && self.places.iter().any(|(_, s)| *s)),
            if has_places {
                self.since_place
                    .unwrap_or(MAX_SINCE_PLACE)
                    .min(MAX_SINCE_PLACE) as f32
            } else {
                0.0
            },
        ]
    }
}

/// What is wrong with a trigger model.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum TriggerModelError {
    #[error("format is {0:?}, not {MODEL_FORMAT:?}")]
    Format(String),
    #[error(
        "a trigger model of version {0}, this build reads version {MODEL_VERSION}; \
         make a new one with `{MODEL_COMMAND}`"
    )]
    Version(u32),
    /// The features named are not [`FEATURES`].
    #[error("its features are not this build's ({})", FEATURES.join(", "))]
    Features(Vec<String>),
    #[error("mean, scale and weights must have {N_FEATURES} values each")]
    Lengths,
    #[error("a mean, scale, weight or the bias is not a finite number (scales > 0)")]
    NotFinite,
}

/// A logistic regression of "off the route now" on a step's features, as a small
/// versioned file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TriggerModel {
    pub format: String,
    pub version: u32,
    /// What it was fitted on (for people).
    pub fitted_on: String,
    /// Steps it was fitted on.
    pub samples: u32,
    /// The features' names ([`FEATURES`]).
    pub features: Vec<String>,
    /// Mean and standard deviation of each feature over the fitting steps.
    pub mean: Vec<f32>,
    pub scale: Vec<f32>,
    /// Weight of each standardised feature, and the intercept.
    pub weights: Vec<f32>,
    pub bias: f32,
}

impl LearnedFile for TriggerModel {
    const WHAT: &'static str = "a trigger model";
    const COMMAND: &'static str = MODEL_COMMAND;
    type Invalid = TriggerModelError;
    fn validate(&self) -> Result<(), TriggerModelError> {
        TriggerModel::validate(self)
    }
    fn fitted_on(&self) -> &str {
        &self.fitted_on
    }
    const EMBEDDED: &'static str = EMBEDDED;
}

/// One fitting step: its features and whether the robot was off the route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub features: [f32; N_FEATURES],
    pub off_route: bool,
}

/// How the weights are fitted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitConfig {
    /// L2 penalty on the standardised weights (not on the bias).
    pub l2: f64,
    /// Full-batch gradient steps (Adam).
    pub iterations: u32,
    pub learning_rate: f64,
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig {
            l2: 1e-3,
            iterations: 800,
            learning_rate: 0.05,
        }
    }
}

fn sigmoid(z: f64) -> f64 {
    1.0 / (1.0 + (-z).exp())
}

impl TriggerModel {
    /// Checks format, version, feature names and that every number is usable.
    pub fn validate(&self) -> Result<(), TriggerModelError> {
        if self.format != MODEL_FORMAT {
            return Err(TriggerModelError::Format(self.format.clone()));
        }
        if self.version != MODEL_VERSION {
            return Err(TriggerModelError::Version(self.version));
        }
        use crate::learned::{check_linear, LinearFault};
        check_linear(
            &FEATURES,
            &self.features,
            &self.mean,
            &self.scale,
            &self.weights,
        )
        .map_err(|fault| match fault {
            LinearFault::Features => TriggerModelError::Features(self.features.clone()),
            LinearFault::Lengths => TriggerModelError::Lengths,
            LinearFault::NotFinite => TriggerModelError::NotFinite,
        })?;
        if !self.bias.is_finite() {
            return Err(TriggerModelError::NotFinite);
        }
        Ok(())
    }

    /// The probability that the robot is off its route, from a step's features.
    pub fn p_off(&self, f: &[f32; N_FEATURES]) -> f64 {
        let z: f64 = (0..N_FEATURES)
            .map(|k| {
                f64::from(self.weights[k]) * f64::from(f[k] - self.mean[k])
                    / f64::from(self.scale[k])
            })
            .sum::<f64>()
            + f64::from(self.bias);
        sigmoid(z)
    }

    /// Fits the weights on `samples` by maximum likelihood with an L2 penalty.
    /// Deterministic: the same samples give the same model.
    pub fn fit(samples: &[Sample], cfg: FitConfig, fitted_on: impl Into<String>) -> Self {
        let n = N_FEATURES;
        let count = samples.len().max(1) as f64;
        let (mean, scale) = crate::learned::standardisation(samples.iter().map(|s| &s.features));
        let x: Vec<Vec<f64>> = (samples.iter())
            .map(|s| crate::learned::standardise(&s.features, &mean, &scale))
            .collect();
        let y: Vec<f64> = samples
            .iter()
            .map(|s| if s.off_route { 1.0 } else { 0.0 })
            .collect();
        // Weights, then the bias last.
        let mut w = vec![0.0_f64; n + 1];
        let mut adam = crate::learned::Adam::new(n + 1, cfg.learning_rate);
        for _ in 0..cfg.iterations {
            let mut grad = vec![0.0_f64; n + 1];
            for (r, yi) in x.iter().zip(&y) {
                let z = r.iter().zip(&w).map(|(a, b)| a * b).sum::<f64>() + w[n];
                let d = sigmoid(z) - yi;
                for k in 0..n {
                    grad[k] += d * r[k];
                }
                grad[n] += d;
            }
            for k in 0..=n {
                let penalty = if k < n { cfg.l2 * w[k] } else { 0.0 };
                grad[k] = grad[k] / count + penalty;
            }
            adam.step(&mut w, &grad);
        }
        TriggerModel {
            format: MODEL_FORMAT.into(),
            version: MODEL_VERSION,
            fitted_on: fitted_on.into(),
            samples: samples.len() as u32,
            features: FEATURES.iter().map(|s| (*s).to_owned()).collect(),
            mean: mean.iter().map(|v| *v as f32).collect(),
            scale: scale.iter().map(|v| *v as f32).collect(),
            weights: w[..n].iter().map(|v| *v as f32).collect(),
            bias: w[n] as f32,
        }
    }
}

/// The area under the ROC curve of `score` for `positive` (ties count half); None
/// without both classes.
pub fn auroc(scored: &[(f64, bool)]) -> Option<f64> {
    let pos = scored.iter().filter(|(_, p)| *p).count();
    let neg = scored.len() - pos;
    if pos == 0 || neg == 0 {
        return None;
    }
    let mut v: Vec<(f64, bool)> = scored.to_vec();
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut rank_sum = 0.0_f64;
    let mut i = 0;
    while i < v.len() {
        let mut j = i;
        while j < v.len() && v[j].0 == v[i].0 {
            j += 1;
        }
        // Ranks i+1..=j share their average.
        let avg = (i + 1 + j) as f64 / 2.0;
        rank_sum += avg * v[i..j].iter().filter(|(_, p)| *p).count() as f64;
        i = j;
    }
    let pos_f = pos as f64;
    Some((rank_sum - pos_f * (pos_f + 1.0) / 2.0) / (pos_f * neg as f64))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What `read_scenes` makes of a step's captions.
    fn rooms(places: &Places, ahead: Option<&str>, cands: &[&str]) -> SceneRooms {
        let det = sfco_shared::msg::Detections {
            scene: ahead.map(str::to_owned),
            ..sfco_shared::msg::Detections::default()
        };
        let mut cands: Vec<sfco_shared::msg::Candidate> = (cands.iter().enumerate())
            .map(|(i, text)| sfco_shared::msg::Candidate {
                scene: Some((*text).to_owned()),
                ..crate::fixtures::cand(&i.to_string(), 0.0, 2.0, 0.0)
            })
            .collect();
        crate::scene::read_scenes(places, &det, &mut Vec::new(), &mut cands)
    }

    #[test]
    fn evidence_counts_revisits_backtracks_and_the_places_seen() {
        let places = Places::builtin();
        // A robot that sends captions.
        let captioned = StepFacts {
            describes: true,
            ..StepFacts::default()
        };
        let mut e = Evidence::new(places, "Walk down the hallway into the kitchen and stop.");
        let r = rooms(places, Some("a white wall"), &["a bedroom"]);
        e.observe("a", &r);
        let f = e.features(captioned);
        // Captions came, the instruction names places, none seen yet.
        assert_eq!((f[5], f[6], f[7], f[8], f[9]), (1.0, 1.0, 0.0, 0.0, 0.0));
        assert_eq!(f[10], MAX_SINCE_PLACE as f32);
        let r = rooms(places, None, &["a kitchen with a stove"]);
        e.observe("b", &r);
        let f = e.features(captioned);
        assert_eq!((f[7], f[8], f[9], f[10]), (0.0, 1.0, 1.0, 0.0));
        let r = rooms(places, Some("a long hallway"), &[]);
        e.observe("a", &r);
        let f = e.features(StepFacts {
            steps: 2,
            ..captioned
        });
        // Back at a: a revisit and a backtrack; the hallway is seen ahead.
        assert_eq!((f[1], f[2], f[7]), (0.5, 1.0, 1.0));
    }

    #[test]
    fn without_captions_the_place_features_are_zero() {
        let places = Places::builtin();
        let mut e = Evidence::new(places, "Go into the kitchen.");
        e.observe("a", &SceneRooms::default());
        let f = e.features(StepFacts {
            travelled_m: 3.0,
            steps: 1,
            bridge: 1.0,
            chain_done: 0.5,
            describes: false,
        });
        assert_eq!(&f[5..], &[0.0; 6]);
        assert_eq!((f[0], f[1], f[3], f[4]), (4.0_f32.ln(), 0.0, 1.0, 0.5));
    }

    /// Steps off the route when far travelled, with noise: the fit must rank them.
    fn synthetic(n: usize, seed: u64) -> Vec<Sample> {
        let mut state = seed;
        let mut next = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 33) as f32) / (1u64 << 31) as f32
        };
        (0..n)
            .map(|_| {
                let mut f = [0.0_f32; N_FEATURES];
                f[0] = next() * 3.0;
                f[3] = next();
                Sample {
                    features: f,
                    off_route: f[0] + 0.6 * (next() - 0.5) > 2.0,
                }
            })
            .collect()
    }

    #[test]
    fn the_fit_ranks_what_predicts_off_route_and_is_deterministic() {
        let train = synthetic(600, 1);
        let test = synthetic(300, 2);
        let m = TriggerModel::fit(&train, FitConfig::default(), "synthetic");
        m.validate().unwrap();
        let scored: Vec<(f64, bool)> = test
            .iter()
            .map(|s| (m.p_off(&s.features), s.off_route))
            .collect();
        let a = auroc(&scored).unwrap();
        assert!(a > 0.9, "held-out AUROC {a}");
        // Travelled metres push towards off, the noise feature barely.
        assert!(
            m.weights[0] > 1.0 && m.weights[3].abs() < 0.3,
            "{:?}",
            m.weights
        );
        assert_eq!(
            m,
            TriggerModel::fit(&train, FitConfig::default(), "synthetic")
        );
    }

    #[test]
    fn auroc_counts_ties_half() {
        assert_eq!(auroc(&[(0.0, false), (1.0, true)]), Some(1.0));
        assert_eq!(auroc(&[(1.0, false), (0.0, true)]), Some(0.0));
        assert_eq!(auroc(&[(0.5, false), (0.5, true)]), Some(0.5));
        assert_eq!(auroc(&[(0.5, true)]), None);
    }

    #[test]
    fn the_embedded_model_is_valid_and_bad_files_are_refused() {
        let m = &TriggerModel::embedded();
        m.validate().unwrap();
        let mut bad = m.clone();
        bad.version = MODEL_VERSION + 1;
        let e = bad.validate().unwrap_err();
        assert!(e.to_string().contains("fit-trigger"), "{e}");
        let mut bad = m.clone();
        bad.bias = f32::NAN;
        assert_eq!(bad.validate(), Err(TriggerModelError::NotFinite));
        let mut bad = m.clone();
        bad.features.swap(0, 1);
        assert!(matches!(
            bad.validate(),
            Err(TriggerModelError::Features(_))
        ));
        let mut bad = m.clone();
        bad.weights.pop();
        assert_eq!(bad.validate(), Err(TriggerModelError::Lengths));
        assert!(TriggerModel::from_json("{\"format\": 1}").is_err());
    }
}
