//! The event loop's bookkeeping: observations waiting for their other half, and the
//! latest per-step latencies.

use sfco_shared::msg::{Candidates, Detections};
use std::collections::{BTreeMap, VecDeque};
use std::time::Instant;

/// How many steps of unpaired observations (and of recorded request steps) are kept.
pub(super) const MAX_UNPAIRED: usize = 8;

/// The latest samples of a per-step figure, bounded, for the exit line's percentiles.
#[derive(Default)]
pub(super) struct Recent(VecDeque<u32>);

impl Recent {
    pub(super) const CAP: usize = 8192;

    pub(super) fn push(&mut self, v: u32) {
        if self.0.len() == Self::CAP {
            self.0.pop_front();
        }
        self.0.push_back(v);
    }

    /// Nearest-rank percentile ([`sfco_shared::percentile`]; 0 without samples).
    pub(super) fn percentile(&self, p: f64) -> u32 {
        let v: Vec<f64> = self.0.iter().map(|&u| f64::from(u)).collect();
        sfco_shared::percentile(&v, p) as u32
    }
}

/// Observations waiting for their other half, by step (bounded), each with the instant
/// its message arrived (taken on receipt, before decoding).
#[derive(Default)]
pub(super) struct Pairing {
    pub(super) det: BTreeMap<u32, (Detections, Instant)>,
    pub(super) cands: BTreeMap<u32, (Candidates, Instant)>,
}

/// A step whose two inputs are both in.
pub(super) struct Paired {
    pub(super) det: Detections,
    pub(super) cands: Candidates,
    /// The arrival of the step's first input.
    pub(super) first: Instant,
    /// The arrival of its last input: where the edge step starts.
    pub(super) last: Instant,
}

impl Pairing {
    pub(super) fn trim(&mut self) {
        while self.det.len() > MAX_UNPAIRED {
            self.det.pop_first();
        }
        while self.cands.len() > MAX_UNPAIRED {
            self.cands.pop_first();
        }
    }

    /// The latest step with both halves in.
    pub(super) fn ready(&self) -> Option<u32> {
        self.det
            .keys()
            .rev()
            .copied()
            .find(|s| self.cands.contains_key(s))
    }

    pub(super) fn take(&mut self, step: u32) -> Option<Paired> {
        if self.det.contains_key(&step) && self.cands.contains_key(&step) {
            let (det, td) = self.det.remove(&step)?;
            let (cands, tc) = self.cands.remove(&step)?;
            // Anything older can never be used now.
            self.det.retain(|s, _| *s > step);
            self.cands.retain(|s, _| *s > step);
            return Some(Paired {
                det,
                cands,
                first: td.min(tc),
                last: td.max(tc),
            });
        }
        None
    }
}

/// A duration in whole microseconds, saturating at `u32::MAX`.
pub(super) fn micros_of(d: std::time::Duration) -> u32 {
    u32::try_from(d.as_micros()).unwrap_or(u32::MAX)
}

/// Microseconds from `from` to `to`, saturating at `u32::MAX`.
pub(super) fn micros(from: Instant, to: Instant) -> u32 {
    micros_of(to.saturating_duration_since(from))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pairing(det: &[u32], cands: &[u32], now: Instant) -> Pairing {
        let mut p = Pairing::default();
        for &step in det {
            let d = Detections {
                step,
                ..Detections::default()
            };
            p.det.insert(step, (d, now));
        }
        for &step in cands {
            let c = Candidates {
                step,
                ..Candidates::default()
            };
            p.cands.insert(step, (c, now));
        }
        p
    }

    #[test]
    fn the_latest_complete_step_is_taken_and_older_halves_dropped() {
        let now = Instant::now();
        let mut p = pairing(&[1, 2, 3], &[1, 2, 4], now);
        assert_eq!(p.ready(), Some(2));
        let taken = p.take(2).expect("both halves of step 2");
        assert_eq!((taken.det.step, taken.cands.step), (2, 2));
        assert_eq!(p.det.keys().copied().collect::<Vec<_>>(), [3]);
        assert_eq!(p.cands.keys().copied().collect::<Vec<_>>(), [4]);
        assert_eq!(p.ready(), None);
        assert!(p.take(3).is_none(), "step 3 has no candidates");
    }

    #[test]
    fn unpaired_halves_are_bounded_oldest_first() {
        let steps: Vec<u32> = (0..12).collect();
        let mut p = pairing(&steps, &[], Instant::now());
        p.trim();
        assert_eq!(p.det.len(), MAX_UNPAIRED);
        assert_eq!(p.det.keys().next(), Some(&4));
    }

    #[test]
    fn recent_keeps_the_latest_and_gives_nearest_rank_percentiles() {
        let mut r = Recent::default();
        assert_eq!(r.percentile(50.0), 0, "no samples");
        for v in 1..=(Recent::CAP as u32 + 10) {
            r.push(v);
        }
        assert_eq!(r.0.len(), Recent::CAP);
        assert_eq!(r.0.front(), Some(&11), "the 10 oldest went");
        assert_eq!(r.percentile(100.0), Recent::CAP as u32 + 10);
    }
}
