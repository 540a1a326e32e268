//! The first move of a route, learned (pure).
//!
//! Before its first move the robot has no way it came from, and the heading it was put
//! down in says little, so the hand-set score that explores underway (the navigator's
//! `ExploreScorer`) is a weak guide there. [`FirstMoveModel`] is a
//! conditional logit over the start's ways on instead: each candidate gets
//! [`FEATURES`] (its bearing, length, slope and free space, the objects in its view and
//! whether they are the plan's, and the first skill's pull on the bearing), and the
//! robot moves to the one with the highest `weights . standardised features`.
//!
//! `sfco-sim fit-first-move` fits the weights on R2R training episodes (the path's next
//! viewpoint is the right answer) by maximum likelihood with an L2 penalty, and writes
//! the file this build embeds (`config/first-move.json`); the navigator uses it on
//! routes (`[core.navigator] first_move_model`).

use crate::learned::LearnedFile;
use serde::{Deserialize, Serialize};
use sfco_shared::graph::{wrap_angle, PerceivedGraph};
use sfco_shared::msg::{Candidate, Skill, Subgoal};
use thiserror::Error;

/// The `format` field of a first-move model file.
pub const MODEL_FORMAT: &str = "sfco-first-move";
/// The version of the model file (and of [`FEATURES`]) this build reads and writes.
pub const MODEL_VERSION: u32 = 1;
/// The command that makes a model file.
pub const MODEL_COMMAND: &str = "sfco-sim fit-first-move --out config/first-move.json";

const EMBEDDED: &str = include_str!("../../config/first-move.json");

/// The skills whose pull on a way on's bearing the model weighs (first subgoal only).
const BEARING_SKILLS: [(Skill, &str); 6] = [
    (Skill::TurnLeft, "turn_left"),
    (Skill::TurnRight, "turn_right"),
    (Skill::TurnAround, "turn_around"),
    (Skill::Forward, "forward"),
    (Skill::Up, "up"),
    (Skill::Down, "down"),
];

/// Number of features per way on.
pub const N_FEATURES: usize = 28;

/// The features' names, in order (a model file lists them, and a file with others is
/// refused).
pub const FEATURES: [&str; N_FEATURES] = [
    "cos_bearing",
    "sin_bearing",
    "dist_m",
    "elevation_rad",
    "is_stairs",
    "free_m",
    "ln_1p_free_m",
    "free_share",
    "clutter",
    "labels_in_view",
    "first_object_in_view",
    "first_three_objects_in_view",
    "any_object_in_view",
    "turn_left_cos",
    "turn_left_sin",
    "turn_right_cos",
    "turn_right_sin",
    "turn_around_cos",
    "turn_around_sin",
    "forward_cos",
    "forward_sin",
    "up_cos",
    "up_sin",
    "down_cos",
    "down_sin",
    "up_ahead_elevation",
    "down_ahead_elevation",
    "policy_choice",
];

/// How near and how wide a way on's view is (the navigator's is
/// `NavigatorConfig::view_geometry`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewGeometry {
    /// An object within this planar distance of a way on is in its view (and clutter).
    pub near_m: f32,
    /// An object within this bearing of a way on is in its view, radians.
    pub half_angle_rad: f32,
    /// A way on steeper than this is stairs, radians.
    pub stairs_rad: f32,
}

/// The features of each way on from the start (one row per candidate, in order);
/// `policy` is the way on the first subgoal's own policy chose (the model learns how far
/// to trust it: an object in view it heads for is strong evidence, a guess is not).
pub fn features(
    cands: &[Candidate],
    g: &PerceivedGraph,
    chain: &[Subgoal],
    policy: Option<usize>,
    view: ViewGeometry,
) -> Vec<[f32; N_FEATURES]> {
    let norm = sfco_shared::labels::normalize;
    let objects: Vec<String> = chain
        .iter()
        .filter(|s| !matches!(s.skill, Skill::Return | Skill::StopHere))
        .map(|s| norm(&s.object))
        .filter(|o| !o.is_empty())
        .collect();
    let first_skill = chain.first().map(|s| s.skill);
    let ahead = |k: Skill| chain.iter().take(3).any(|s| s.skill == k);
    let max_free = cands.iter().map(|c| c.free_m).fold(0.0_f32, f32::max);
    let max_free = if max_free > 0.0 { max_free } else { 1.0 };
    cands
        .iter()
        .enumerate()
        .map(|(i, c)| {
            // The view as the model was fitted on it: strict bounds and the perceived
            // objects only. The navigator's own `in_view` is inclusive and adds the
            // candidate's view labels, so the two are not one function.
            let (cx, cy) = (c.position_m[0], c.position_m[1]);
            let mut clutter = 0usize;
            let mut in_view: Vec<&str> = Vec::new();
            for o in &g.objects {
                let near = (o.position_m[0] - cx).hypot(o.position_m[1] - cy) < view.near_m;
                if near {
                    clutter += 1;
                }
                let ahead_of =
                    wrap_angle(o.bearing_rad - c.bearing_rad).abs() < view.half_angle_rad;
                if (near || ahead_of) && !in_view.contains(&o.label.as_str()) {
                    in_view.push(o.label.as_str());
                }
            }
            let seen = |o: &String| in_view.contains(&o.as_str());
            let (cos, sin) = (c.bearing_rad.cos(), c.bearing_rad.sin());
            let flag = |b: bool| if b { 1.0 } else { 0.0 };
            let mut f = [0.0_f32; N_FEATURES];
            f[0] = cos;
            f[1] = sin;
            f[2] = c.dist_m;
            f[3] = c.elevation_rad;
            f[4] = flag(c.elevation_rad.abs() > view.stairs_rad);
            f[5] = c.free_m;
            f[6] = c.free_m.max(0.0).ln_1p();
            f[7] = c.free_m / max_free;
            f[8] = clutter as f32;
            f[9] = in_view.len() as f32;
            f[10] = flag(objects.first().is_some_and(seen));
            f[11] = flag(objects.iter().take(3).any(seen));
            f[12] = flag(objects.iter().any(seen));
            for (k, (skill, _)) in BEARING_SKILLS.iter().enumerate() {
                let on = flag(first_skill == Some(*skill));
                f[13 + 2 * k] = on * cos;
                f[14 + 2 * k] = on * sin;
            }
            f[25] = flag(ahead(Skill::Up)) * c.elevation_rad;
            f[26] = flag(ahead(Skill::Down)) * c.elevation_rad;
            f[27] = flag(policy == Some(i));
            f
        })
        .collect()
}

/// What is wrong with a first-move model.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum FirstMoveError {
    #[error("format is {0:?}, not {MODEL_FORMAT:?}")]
    Format(String),
    #[error(
        "a first-move model of version {0}, this build reads version {MODEL_VERSION}; \
         make a new one with `{MODEL_COMMAND}`"
    )]
    Version(u32),
    /// The features named are not [`FEATURES`].
    #[error("its features are not this build's ({})", FEATURES.join(", "))]
    Features(Vec<String>),
    /// The lengths of `mean`, `scale` and `weights`, one of them not [`N_FEATURES`].
    #[error("mean, scale and weights must have {N_FEATURES} values each")]
    Lengths {
        mean: usize,
        scale: usize,
        weights: usize,
    },
    #[error("a mean, scale or weight is not a finite number (scales > 0)")]
    NotFinite,
}

/// A conditional logit over the ways on from the start, as a small versioned file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FirstMoveModel {
    pub format: String,
    pub version: u32,
    /// What it was fitted on (for people).
    pub fitted_on: String,
    /// Starts it was fitted on (with a choice and a right way on among them).
    pub samples: u32,
    /// The features' names ([`FEATURES`]).
    pub features: Vec<String>,
    /// Mean and standard deviation of each feature over the fitting ways on.
    pub mean: Vec<f32>,
    pub scale: Vec<f32>,
    /// Weight of each standardised feature.
    pub weights: Vec<f32>,
}

impl LearnedFile for FirstMoveModel {
    const WHAT: &'static str = "a first-move model";
    const COMMAND: &'static str = MODEL_COMMAND;
    type Invalid = FirstMoveError;
    fn validate(&self) -> Result<(), FirstMoveError> {
        FirstMoveModel::validate(self)
    }
    fn fitted_on(&self) -> &str {
        &self.fitted_on
    }
    const EMBEDDED: &'static str = EMBEDDED;
}

/// One fitting start: the features of its ways on and which of them are on the path.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub ways: Vec<[f32; N_FEATURES]>,
    pub on_path: Vec<bool>,
}

impl Sample {
    /// Whether the start has a choice (two ways on or more, each labelled) and a right
    /// way on among them: the only samples a fit or a hit rate counts.
    pub fn has_choice(&self) -> bool {
        self.ways.len() >= 2
            && self.ways.len() == self.on_path.len()
            && self.on_path.contains(&true)
    }
}

/// How the weights are fitted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitConfig {
    /// L2 penalty on the standardised weights.
    pub l2: f64,
    /// Full-batch gradient steps (Adam).
    pub iterations: u32,
    pub learning_rate: f64,
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig {
            l2: 1e-3,
            iterations: 600,
            learning_rate: 0.05,
        }
    }
}

impl FirstMoveModel {
    /// Checks format, version, feature names and that every number is usable.
    pub fn validate(&self) -> Result<(), FirstMoveError> {
        if self.format != MODEL_FORMAT {
            return Err(FirstMoveError::Format(self.format.clone()));
        }
        if self.version != MODEL_VERSION {
            return Err(FirstMoveError::Version(self.version));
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
            LinearFault::Features => FirstMoveError::Features(self.features.clone()),
            LinearFault::Lengths => FirstMoveError::Lengths {
                mean: self.mean.len(),
                scale: self.scale.len(),
                weights: self.weights.len(),
            },
            LinearFault::NotFinite => FirstMoveError::NotFinite,
        })
    }

    /// The score of one way on (higher is better).
    pub fn score(&self, f: &[f32; N_FEATURES]) -> f32 {
        (0..N_FEATURES)
            .map(|k| self.weights[k] * (f[k] - self.mean[k]) / self.scale[k])
            .sum()
    }

    /// The way on with the highest score (the first of equals); None without ways on.
    pub fn choose(&self, ways: &[[f32; N_FEATURES]]) -> Option<usize> {
        let mut best: Option<(usize, f32)> = None;
        for (i, f) in ways.iter().enumerate() {
            let s = self.score(f);
            if best.is_none_or(|(_, b)| s > b) {
                best = Some((i, s));
            }
        }
        best.map(|(i, _)| i)
    }

    /// Fits the weights on `samples` (those without a choice, or without a way on the
    /// path, are left out). Deterministic: the same samples give the same model.
    pub fn fit(samples: &[Sample], cfg: FitConfig, fitted_on: impl Into<String>) -> Self {
        let used: Vec<&Sample> = samples.iter().filter(|s| s.has_choice()).collect();
        let n = N_FEATURES;
        // Standardise over every way on.
        let (mean, scale) =
            crate::learned::standardisation(used.iter().flat_map(|s| s.ways.iter()));
        let x: Vec<Vec<Vec<f64>>> = used
            .iter()
            .map(|s| {
                (s.ways.iter())
                    .map(|f| crate::learned::standardise(f, &mean, &scale))
                    .collect()
            })
            .collect();
        // Target: the path's ways on share the probability.
        let y: Vec<Vec<f64>> = used
            .iter()
            .map(|s| {
                let on = s.on_path.iter().filter(|b| **b).count() as f64;
                s.on_path
                    .iter()
                    .map(|b| if *b { 1.0 / on } else { 0.0 })
                    .collect()
            })
            .collect();
        let mut w = vec![0.0_f64; n];
        let mut adam = crate::learned::Adam::new(n, cfg.learning_rate);
        let count = used.len().max(1) as f64;
        for _ in 0..cfg.iterations {
            let mut grad = vec![0.0_f64; n];
            for (xs, ys) in x.iter().zip(&y) {
                let scores: Vec<f64> = xs
                    .iter()
                    .map(|r| r.iter().zip(&w).map(|(a, b)| a * b).sum())
                    .collect();
                let top = scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let e: Vec<f64> = scores.iter().map(|s| (s - top).exp()).collect();
                let z: f64 = e.iter().sum();
                for ((r, ei), yi) in xs.iter().zip(&e).zip(ys) {
                    let d = ei / z - yi;
                    for k in 0..n {
                        grad[k] += d * r[k];
                    }
                }
            }
            for (g, wk) in grad.iter_mut().zip(&w) {
                *g = *g / count + cfg.l2 * wk;
            }
            adam.step(&mut w, &grad);
        }
        FirstMoveModel {
            format: MODEL_FORMAT.into(),
            version: MODEL_VERSION,
            fitted_on: fitted_on.into(),
            samples: used.len() as u32,
            features: FEATURES.iter().map(|s| (*s).to_owned()).collect(),
            mean: mean.iter().map(|v| *v as f32).collect(),
            scale: scale.iter().map(|v| *v as f32).collect(),
            weights: w.iter().map(|v| *v as f32).collect(),
        }
    }

    /// The share of `samples` (with a choice and a way on the path) whose chosen way on
    /// is on the path, and how many there were.
    pub fn hit_rate(&self, samples: &[Sample]) -> (f64, usize) {
        let used: Vec<&Sample> = samples.iter().filter(|s| s.has_choice()).collect();
        let hits = used
            .iter()
            .filter(|s| self.choose(&s.ways).is_some_and(|i| s.on_path[i]))
            .count();
        (hits as f64 / used.len().max(1) as f64, used.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::obj as object;
    use crate::learned::LoadError;
    use sfco_shared::msg::ImaginedGraph;

    /// A way on with free space beyond it.
    fn cand(id: &str, bearing: f32, dist: f32, free: f32) -> Candidate {
        Candidate {
            free_m: free,
            ..crate::fixtures::cand(id, bearing, dist, 0.0)
        }
    }

    fn subgoal(skill: Skill, object: &str) -> Subgoal {
        Subgoal {
            object: object.into(),
            skill,
            imagined: ImaginedGraph::default(),
        }
    }

    const VIEW: ViewGeometry = ViewGeometry {
        near_m: 1.5,
        half_angle_rad: 0.6,
        stairs_rad: 0.15,
    };

    #[test]
    fn features_see_the_plan_objects_and_the_first_skill() {
        let cands = [cand("a", 0.0, 2.0, 6.0), cand("b", 1.5, 2.0, 3.0)];
        let g = PerceivedGraph {
            step: 0,
            objects: vec![object("sofa", 1.5, 4.0), object("lamp", 1.6, 2.2)],
        };
        let chain = [
            subgoal(Skill::TurnLeft, "sofa"),
            subgoal(Skill::Stop, "bed"),
        ];
        let f = features(&cands, &g, &chain, Some(0), VIEW);
        assert_eq!(f.len(), 2);
        // Way a: nothing in view, all the free space.
        assert_eq!((f[0][8], f[0][9], f[0][10], f[0][7]), (0.0, 0.0, 0.0, 1.0));
        // Way b: the lamp within 1.5 m (clutter), the sofa 2 m beyond it in its view, the
        // first subgoal's object.
        assert_eq!((f[1][8], f[1][9], f[1][10], f[1][12]), (1.0, 2.0, 1.0, 1.0));
        assert!((f[1][7] - 0.5).abs() < 1e-6);
        // The first skill is turn_left: its bearing terms carry the bearing, the others 0.
        assert!((f[1][14] - 1.5_f32.sin()).abs() < 1e-6 && f[1][16] == 0.0);
        // The policy chose way a.
        assert_eq!((f[0][27], f[1][27]), (1.0, 0.0));
    }

    /// Samples whose right way on is the one with the most free space, the others
    /// random: the fitted model must learn to prefer free space.
    fn synthetic(n: usize, seed: u64) -> Vec<Sample> {
        let mut state = seed;
        let mut next = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 33) as f32) / (1u64 << 31) as f32
        };
        let g = PerceivedGraph::default();
        (0..n)
            .map(|_| {
                let cands: Vec<Candidate> = (0..4)
                    .map(|i| {
                        cand(
                            &i.to_string(),
                            next() * 6.0 - 3.0,
                            1.0 + next() * 2.0,
                            next() * 10.0,
                        )
                    })
                    .collect();
                let best = (0..4)
                    .max_by(|a, b| cands[*a].free_m.total_cmp(&cands[*b].free_m))
                    .unwrap();
                Sample {
                    ways: features(&cands, &g, &[subgoal(Skill::Forward, "")], None, VIEW),
                    on_path: (0..4).map(|i| i == best).collect(),
                }
            })
            .collect()
    }

    #[test]
    fn the_fit_learns_what_picks_the_path_and_is_deterministic() {
        let train = synthetic(400, 1);
        let test = synthetic(200, 2);
        let m = FirstMoveModel::fit(&train, FitConfig::default(), "synthetic");
        m.validate().unwrap();
        assert_eq!(m.samples, 400);
        let (hit, n) = m.hit_rate(&test);
        assert_eq!(n, 200);
        // Chance is 1 in 4.
        assert!(hit > 0.9, "held-out hit rate {hit}");
        assert_eq!(
            m,
            FirstMoveModel::fit(&train, FitConfig::default(), "synthetic")
        );
        // Samples without a choice or without the path's way on are left out.
        let mut odd = train[..2].to_vec();
        odd[0].on_path = vec![false; 4];
        odd[1].ways.truncate(1);
        odd[1].on_path.truncate(1);
        assert_eq!(
            FirstMoveModel::fit(&odd, FitConfig::default(), "x").samples,
            0
        );
    }

    #[test]
    fn the_embedded_model_is_valid_and_bad_files_are_refused() {
        let m = &FirstMoveModel::embedded();
        m.validate().unwrap();
        assert!(m.samples > 1000, "fitted on {} starts", m.samples);
        let mut bad = m.clone();
        bad.version = MODEL_VERSION + 1;
        let e = bad.validate().unwrap_err();
        assert_eq!(e, FirstMoveError::Version(MODEL_VERSION + 1));
        assert!(e.to_string().contains("fit-first-move"), "{e}");
        let mut bad = m.clone();
        bad.weights[3] = f32::NAN;
        assert_eq!(bad.validate(), Err(FirstMoveError::NotFinite));
        let mut bad = m.clone();
        bad.features.swap(0, 1);
        let e = bad.validate().unwrap_err();
        assert_eq!(e, FirstMoveError::Features(bad.features.clone()));
        assert!(e.to_string().contains("features"), "{e}");
        let mut bad = m.clone();
        bad.scale[0] = 0.0;
        assert_eq!(bad.validate(), Err(FirstMoveError::NotFinite));
        let mut bad = m.clone();
        bad.mean.pop();
        let e = bad.validate().unwrap_err();
        let n = N_FEATURES;
        let want = FirstMoveError::Lengths {
            mean: n - 1,
            scale: n,
            weights: n,
        };
        assert_eq!(e, want);
        let dir = std::env::temp_dir().join(format!("sfco-first-move-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("m.json");
        std::fs::write(&path, "{\"format\": 1}").unwrap();
        let e = FirstMoveModel::load(&path).unwrap_err();
        assert!(matches!(e, LoadError::Bad { .. }), "{e}");
        assert!(e.to_string().contains("m.json"), "{e}");
        assert!(e.to_string().contains("fit-first-move"), "{e}");
        std::fs::write(&path, serde_json::to_string(m).unwrap()).unwrap();
        assert_eq!(&FirstMoveModel::load(&path).unwrap(), m);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
