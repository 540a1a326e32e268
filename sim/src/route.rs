//! Where a trajectory leaves the reference path (for recordings).
//!
//! Definition: the distance of the agent from the route at step `t` is the straight-line
//! (3D Euclidean, world frame) distance from the viewpoint it stands on at `t` to the
//! nearest viewpoint of the episode's reference path. The trajectory *leaves the route*
//! at the first step whose distance is strictly greater than [`OFF_ROUTE_M`]. Viewpoints
//! of a reference path are about 2 m apart, so a point on the route is never more than
//! about 1 m from one of them and the limit does not fire between them.

use crate::episodes::Episode;
use crate::scan::Scan;

/// The limit past which the agent has left the route, metres (the R2R success radius).
pub const OFF_ROUTE_M: f64 = 3.0;

/// Distance from `p` to the nearest point of `reference` (metres; infinite when empty).
pub fn off_route_m(p: [f64; 3], reference: &[[f64; 3]]) -> f64 {
    reference
        .iter()
        .map(|r| {
            let d = [p[0] - r[0], p[1] - r[1], p[2] - r[2]];
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

/// The episode's reference path as positions, metres (for the distance from the route).
pub fn reference_positions(scan: &Scan, episode: &Episode) -> Vec<[f64; 3]> {
    (episode.reference_path.iter())
        .filter_map(|v| scan.index_of(v))
        .map(|i| scan.positions_m[i])
        .collect()
}

/// Follows one episode step by step.
#[derive(Debug, Clone)]
pub struct RouteWatch {
    reference: Vec<[f64; 3]>,
    limit_m: f64,
    left: Option<(u32, f64)>,
}

impl RouteWatch {
    pub fn new(reference: Vec<[f64; 3]>, limit_m: f64) -> Self {
        RouteWatch {
            reference,
            limit_m,
            left: None,
        }
    }

    pub fn limit_m(&self) -> f64 {
        self.limit_m
    }

    /// The agent is at `p` at `step`: its distance from the route, and whether this is
    /// the step it first left it.
    pub fn observe(&mut self, step: u32, p: [f64; 3]) -> (f64, bool) {
        let d = off_route_m(p, &self.reference);
        let first = self.left.is_none() && d.is_finite() && d > self.limit_m;
        if first {
            self.left = Some((step, d));
        }
        (d, first)
    }

    /// The step it first left the route, and its distance then.
    pub fn left(&self) -> Option<(u32, f64)> {
        self.left
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_is_to_the_nearest_reference_viewpoint() {
        let reference = [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [4.0, 0.0, 0.0]];
        assert_eq!(off_route_m([2.0, 0.0, 0.0], &reference), 0.0);
        // 3-4-5 triangle to the middle viewpoint.
        assert_eq!(off_route_m([5.0, 4.0, 0.0], &reference), 4.123105625617661);
        assert_eq!(off_route_m([2.0, 3.0, 4.0], &reference), 5.0);
        assert!(off_route_m([0.0; 3], &[]).is_infinite());
    }

    #[test]
    fn the_route_is_left_once_at_the_first_step_past_the_limit() {
        let mut w = RouteWatch::new(vec![[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]], OFF_ROUTE_M);
        assert_eq!(w.observe(0, [0.0, 0.0, 0.0]), (0.0, false));
        // Exactly at the limit is still on the route.
        assert_eq!(w.observe(1, [2.0, 3.0, 0.0]), (3.0, false));
        assert_eq!(w.observe(2, [2.0, 4.0, 0.0]), (4.0, true));
        assert_eq!(
            w.observe(3, [2.0, 5.0, 0.0]),
            (5.0, false),
            "only the first time"
        );
        // Coming back does not reset it.
        assert_eq!(w.observe(4, [2.0, 0.0, 0.0]), (0.0, false));
        assert_eq!(w.left(), Some((2, 4.0)));
    }
}
