//! What the learned files of the edge share (the first-move model, the pacing prior and
//! the trigger): a small versioned JSON file that the build embeds, checked when read,
//! which a robot may replace with a file of its own (`--first-move FILE`, `--pacing
//! FILE`, `--trigger FILE`); and, for the two linear models, their checks and the pieces
//! of their fits.

use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a learned file's text is not one this build can use; `E` is the kind's own
/// [`LearnedFile::Invalid`].
#[derive(Debug, Error)]
pub enum LearnedError<E> {
    /// Not JSON, or not a file of this kind.
    #[error("not {what} ({error}); make one with `{command}`")]
    Parse {
        /// The kind ([`LearnedFile::WHAT`]).
        what: &'static str,
        /// The command that makes one ([`LearnedFile::COMMAND`]).
        command: &'static str,
        error: serde_json::Error,
    },
    /// Read, but its format, version or values are wrong.
    #[error(transparent)]
    Invalid(E),
}

/// Why a learned file cannot be loaded; both name the file.
#[derive(Debug, Error)]
pub enum LoadError<E> {
    #[error("{}: {error}", path.display())]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{}: {error}", path.display())]
    Bad {
        path: PathBuf,
        error: LearnedError<E>,
    },
}

/// A learned file's contents.
pub trait LearnedFile: DeserializeOwned {
    /// What it is, for errors ("a first-move model").
    const WHAT: &'static str;
    /// The command that makes one.
    const COMMAND: &'static str;
    /// The file the build embeds (`include_str!`).
    const EMBEDDED: &'static str;
    /// What [`LearnedFile::validate`] finds wrong.
    type Invalid: std::error::Error;
    /// Checks format, version and values.
    fn validate(&self) -> Result<(), Self::Invalid>;
    /// What it was fitted on (for people).
    fn fitted_on(&self) -> &str;

    /// The file this build embeds, parsed and checked. A bad one is a build defect (a
    /// test of each kind checks it), so it panics.
    fn embedded() -> Self {
        from_json(Self::EMBEDDED)
            .unwrap_or_else(|e| panic!("the embedded {} is bad: {e}", Self::WHAT))
    }

    /// Reads and checks a file; errors name it.
    fn load(path: &Path) -> Result<Self, LoadError<Self::Invalid>> {
        load(path)
    }

    /// Parses and checks one.
    fn from_json(text: &str) -> Result<Self, LearnedError<Self::Invalid>> {
        from_json(text)
    }
}

/// Parses and checks one.
pub fn from_json<T: LearnedFile>(text: &str) -> Result<T, LearnedError<T::Invalid>> {
    let v: T = serde_json::from_str(text).map_err(|error| LearnedError::Parse {
        what: T::WHAT,
        command: T::COMMAND,
        error,
    })?;
    v.validate().map_err(LearnedError::Invalid)?;
    Ok(v)
}

/// Reads and checks one; errors name the file.
pub fn load<T: LearnedFile>(path: &Path) -> Result<T, LoadError<T::Invalid>> {
    let text = std::fs::read_to_string(path).map_err(|error| LoadError::Read {
        path: path.to_path_buf(),
        error,
    })?;
    from_json(&text).map_err(|error| LoadError::Bad {
        path: path.to_path_buf(),
        error,
    })
}

/// Mean and standard deviation of each feature over `rows`, for standardising a linear
/// model's inputs. A feature that never varies gets scale 1: it learns no weight, and a
/// value off its mean later weighs nothing.
pub fn standardisation<'a, const N: usize>(
    rows: impl Iterator<Item = &'a [f32; N]> + Clone,
) -> (Vec<f64>, Vec<f64>) {
    let count = rows.clone().count().max(1) as f64;
    let mut mean = vec![0.0_f64; N];
    for row in rows.clone() {
        for (m, f) in mean.iter_mut().zip(row) {
            *m += f64::from(*f);
        }
    }
    mean.iter_mut().for_each(|m| *m /= count);
    let mut var = vec![0.0_f64; N];
    for row in rows {
        for ((v, m), f) in var.iter_mut().zip(&mean).zip(row) {
            *v += (f64::from(*f) - m).powi(2);
        }
    }
    let scale = (var.iter())
        .map(|v| {
            let sd = (v / count).sqrt();
            if sd > 1e-6 {
                sd
            } else {
                1.0
            }
        })
        .collect();
    (mean, scale)
}

/// One row standardised by [`standardisation`]'s mean and scale.
pub fn standardise<const N: usize>(row: &[f32; N], mean: &[f64], scale: &[f64]) -> Vec<f64> {
    (0..N)
        .map(|k| (f64::from(row[k]) - mean[k]) / scale[k])
        .collect()
}

/// Adam, for the full-batch gradient steps of a fit.
#[derive(Debug, Clone)]
pub struct Adam {
    learning_rate: f64,
    m1: Vec<f64>,
    m2: Vec<f64>,
    t: u32,
}

impl Adam {
    const B1: f64 = 0.9;
    const B2: f64 = 0.999;

    /// An optimiser of `n` weights.
    pub fn new(n: usize, learning_rate: f64) -> Self {
        Adam {
            learning_rate,
            m1: vec![0.0; n],
            m2: vec![0.0; n],
            t: 0,
        }
    }

    /// One step of the weights `w` down the gradient `grad`.
    pub fn step(&mut self, w: &mut [f64], grad: &[f64]) {
        self.t += 1;
        let t = f64::from(self.t);
        for (k, g) in grad.iter().enumerate() {
            self.m1[k] = Self::B1 * self.m1[k] + (1.0 - Self::B1) * g;
            self.m2[k] = Self::B2 * self.m2[k] + (1.0 - Self::B2) * g * g;
            let mh = self.m1[k] / (1.0 - Self::B1.powf(t));
            let vh = self.m2[k] / (1.0 - Self::B2.powf(t));
            w[k] -= self.learning_rate * mh / (vh.sqrt() + 1e-8);
        }
    }
}

/// What is wrong with a standardised linear model read from a file ([`check_linear`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinearFault {
    /// Its feature names are not the build's.
    Features,
    /// `mean`, `scale` or `weights` has not one value per feature.
    Lengths,
    /// A mean or weight is not finite, or a scale not finite and positive.
    NotFinite,
}

/// Checks a standardised linear model's feature names against this build's `names`,
/// and its numbers: one mean, scale and weight per feature, means and weights finite,
/// scales finite and positive.
pub fn check_linear(
    names: &[&str],
    features: &[String],
    mean: &[f32],
    scale: &[f32],
    weights: &[f32],
) -> Result<(), LinearFault> {
    if features.len() != names.len() || features.iter().zip(names).any(|(a, b)| a != b) {
        return Err(LinearFault::Features);
    }
    if [mean, scale, weights]
        .iter()
        .any(|v| v.len() != names.len())
    {
        return Err(LinearFault::Lengths);
    }
    let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
    if !(finite(mean) && finite(weights) && scale.iter().all(|s| s.is_finite() && *s > 0.0)) {
        return Err(LinearFault::NotFinite);
    }
    Ok(())
}
