//! How long an instructed route is, judged from its instruction (pure).
//!
//! Longer instructions describe longer routes. [`RoutePrior`] holds, per band of
//! instruction lengths in words, the deciles of the route lengths (metres) of the
//! training instructions; `sfco-sim stats` fits it on `R2R_train` and writes it into the
//! statistics file. A planner reads a quantile of it as the length it expects the route
//! to have ([`sfco_shared::msg::Plan::route_m`]), and the navigator spreads the chain
//! over that distance instead of over a fixed number of moves.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Upper bounds (exclusive) of the word-count bands the prior is fitted in.
pub const BANDS: [u32; 5] = [15, 22, 30, 40, 60];

/// Route lengths of the training instructions by instruction length.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoutePrior {
    /// Upper bounds (exclusive) of the word-count bands, ascending; the last band has none.
    pub bands: Vec<u32>,
    /// Per band (one more than `bands`): the 0, 10, ..., 100 % quantiles of the route
    /// length, metres.
    pub deciles: Vec<[f32; 11]>,
    /// Training instructions per band.
    pub samples: Vec<u32>,
}

/// What is wrong with a [`RoutePrior`] read from a file.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum RoutePriorError {
    #[error("the route prior's bands are not ascending")]
    BandsNotAscending,
    #[error("the route prior has {bands} bands but {rows} decile rows and {counts} counts")]
    Shape {
        bands: usize,
        rows: usize,
        counts: usize,
    },
    #[error("a route prior row is not ascending lengths >= 0")]
    RowNotAscending,
}

/// Words of an instruction.
pub fn words(instruction: &str) -> u32 {
    instruction.split_whitespace().count() as u32
}

impl RoutePrior {
    /// Fits the prior on `(words, route length in metres)` pairs; a band without samples
    /// takes the deciles of the nearest shorter band that has some (or, for the first,
    /// of all samples). Non-finite or negative lengths are left out.
    pub fn fit(samples: impl IntoIterator<Item = (u32, f32)>) -> Self {
        let mut per_band: Vec<Vec<f32>> = vec![Vec::new(); BANDS.len() + 1];
        let mut all = Vec::new();
        for (w, m) in samples {
            if !(m.is_finite() && m >= 0.0) {
                continue;
            }
            per_band[band_of(&BANDS, w)].push(m);
            all.push(m);
        }
        let all_deciles = deciles(&mut all);
        let mut out: Vec<[f32; 11]> = Vec::with_capacity(per_band.len());
        let mut counts = Vec::with_capacity(per_band.len());
        for mut band in per_band {
            counts.push(band.len() as u32);
            let d = if band.is_empty() {
                out.last().copied().unwrap_or(all_deciles)
            } else {
                deciles(&mut band)
            };
            out.push(d);
        }
        RoutePrior {
            bands: BANDS.to_vec(),
            deciles: out,
            samples: counts,
        }
    }

    /// The `quantile` (0..=1) of the route length for an instruction of `words` words,
    /// metres; None when the prior is empty.
    pub fn metres(&self, words: u32, quantile: f32) -> Option<f32> {
        let d = self.deciles.get(band_of(&self.bands, words))?;
        let x = quantile.clamp(0.0, 1.0) * 10.0;
        let i = (x.floor() as usize).min(9);
        let t = x - i as f32;
        Some(d[i] + t * (d[i + 1] - d[i]))
    }

    /// Checks a prior read from a file.
    pub fn validate(&self) -> Result<(), RoutePriorError> {
        if self.bands.is_empty() && self.deciles.is_empty() && self.samples.is_empty() {
            return Ok(()); // no prior
        }
        if self.bands.windows(2).any(|w| w[0] >= w[1]) {
            return Err(RoutePriorError::BandsNotAscending);
        }
        if self.deciles.len() != self.bands.len() + 1 || self.samples.len() != self.deciles.len() {
            return Err(RoutePriorError::Shape {
                bands: self.bands.len(),
                rows: self.deciles.len(),
                counts: self.samples.len(),
            });
        }
        for d in &self.deciles {
            if d.iter().any(|m| !(m.is_finite() && *m >= 0.0)) || d.windows(2).any(|w| w[0] > w[1])
            {
                return Err(RoutePriorError::RowNotAscending);
            }
        }
        Ok(())
    }
}

fn band_of(bands: &[u32], words: u32) -> usize {
    bands.iter().take_while(|&&b| words >= b).count()
}

/// Deciles by linear interpolation between order statistics (0 for no samples).
fn deciles(xs: &mut [f32]) -> [f32; 11] {
    let mut d = [0.0; 11];
    if xs.is_empty() {
        return d;
    }
    xs.sort_by(f32::total_cmp);
    let n = xs.len();
    for (k, slot) in d.iter_mut().enumerate() {
        let pos = k as f32 / 10.0 * (n - 1) as f32;
        let i = pos.floor() as usize;
        let j = (i + 1).min(n - 1);
        *slot = xs[i] + (pos - i as f32) * (xs[j] - xs[i]);
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_grow_with_the_instruction_and_interpolate() {
        // Short instructions: 1..=11 m; long ones: 10..=20 m.
        let samples = (0..=10)
            .map(|i| (10, 1.0 + i as f32))
            .chain((0..=10).map(|i| (45, 10.0 + i as f32)));
        let p = RoutePrior::fit(samples);
        p.validate().unwrap();
        assert_eq!(p.samples, vec![11, 0, 0, 0, 11, 0]);
        assert_eq!(p.metres(10, 0.5), Some(6.0));
        assert_eq!(p.metres(10, 0.75), Some(8.5));
        assert_eq!(p.metres(45, 0.9), Some(19.0));
        // Empty bands borrow from the shorter band before them.
        assert_eq!(p.metres(25, 0.5), Some(6.0));
        assert_eq!(p.metres(80, 0.5), Some(15.0));
        assert_eq!(RoutePrior::default().metres(10, 0.5), None);
    }

    #[test]
    fn a_bad_prior_is_refused() {
        let mut p = RoutePrior::fit([(10, 3.0), (50, 9.0)]);
        p.deciles[0][3] = f32::NAN;
        assert_eq!(p.validate(), Err(RoutePriorError::RowNotAscending));
        let mut p = RoutePrior::fit([(10, 3.0)]);
        p.samples.pop();
        assert_eq!(
            p.validate(),
            Err(RoutePriorError::Shape {
                bands: 5,
                rows: 6,
                counts: 5
            })
        );
        let mut p = RoutePrior::fit([(10, 3.0)]);
        p.bands.swap(0, 1);
        assert_eq!(p.validate(), Err(RoutePriorError::BandsNotAscending));
        assert_eq!(words("  walk  past the sofa "), 4);
    }
}
