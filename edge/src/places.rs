//! Places by position (pure): a robot's waypoint generator may give the same place a new
//! id at every step, and its odometry drifts, so the edge names places itself.
//!
//! Each observation comes with the robot's pose in the `odom` frame. Where the robot
//! stands, and each candidate (its agent-frame offset turned into the `odom` frame),
//! is matched to the nearest known place within a tolerance, else it is a new place. The
//! tolerance follows the pose error: `place_m` after a match, growing by `drift` of every
//! metre driven since, up to `max_place_m`. The robot's own ids are hints: a place the
//! robot names as before is that place when it lies within `max_place_m`.
//!
//! A place is first put where the waypoint generator saw it; the first time the robot
//! stands on it, it moves to where the odometry puts the robot (the robot's own pose is
//! better than a waypoint estimate). Standing again on a place stood on before is a loop
//! closure: the pose is corrected (in translation) so that the robot is where it stood
//! then, which keeps drift from building up over loops. The rest of the edge (the navigator, its topological
//! memory, the plan requests) sees the places' ids only, stable over the episode; an
//! action goes out under the id the robot gave the place last.

use serde::{Deserialize, Serialize};
use sfco_shared::msg::{Candidates, Odometry};
use std::collections::HashMap;

/// How places are matched.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlaceConfig {
    /// Two positions closer than this right after a match are one place, metres.
    pub place_m: f32,
    /// The tolerance grows by this much per metre driven since the last match (odometry
    /// drift, as a fraction of distance).
    pub drift: f32,
    /// The tolerance never exceeds this, metres (nor does a robot's id hint reach
    /// further).
    pub max_place_m: f32,
}

impl Default for PlaceConfig {
    fn default() -> Self {
        PlaceConfig {
            place_m: 0.5,
            drift: 0.05,
            max_place_m: 1.0,
        }
    }
}

impl PlaceConfig {
    pub fn validate(&self) -> Result<(), String> {
        let ok = |v: f32| v.is_finite() && v >= 0.0;
        if !(ok(self.place_m) && ok(self.drift) && ok(self.max_place_m)) {
            return Err(format!(
                "place_m, drift and max_place_m must be finite and >= 0 (got {}, {}, {})",
                self.place_m, self.drift, self.max_place_m
            ));
        }
        if self.max_place_m < self.place_m {
            return Err(format!(
                "max_place_m {} is below place_m {}",
                self.max_place_m, self.place_m
            ));
        }
        Ok(())
    }
}

/// The robot's pose the edge works with: the odometry corrected by the loop closures,
/// planar.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    pub position_m: [f32; 3],
    pub yaw_rad: f32,
}

impl Pose {
    /// An agent-frame point in this pose's frame.
    pub fn to_frame(&self, p: [f32; 3]) -> [f32; 3] {
        let (s, c) = self.yaw_rad.sin_cos();
        [
            self.position_m[0] + c * p[0] - s * p[1],
            self.position_m[1] + s * p[0] + c * p[1],
            self.position_m[2] + p[2],
        ]
    }
}

#[derive(Debug, Clone)]
struct Place {
    id: String,
    position_m: [f32; 3],
    /// The robot has stood here: `position_m` is its own pose then.
    stood: bool,
}

/// The places of one episode.
#[derive(Debug, Clone, Default)]
pub struct Places {
    cfg: PlaceConfig,
    places: Vec<Place>,
    /// Place ids, and the robot ids seen for each place, to the place.
    names: HashMap<String, usize>,
    /// What the robot called each place at the latest observation.
    robot_ids: HashMap<String, String>,
    /// Added to the odometry position: the loop closures' correction.
    offset_m: [f32; 3],
    /// Where the robot was at the latest observation (corrected), and how far it has
    /// driven since the last match of where it stood.
    last: Option<[f32; 3]>,
    since_match_m: f32,
    /// The observation's place matches that were loop closures, and new places.
    pub closures: u32,
}

fn planar(a: [f32; 3], b: [f32; 3]) -> f32 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

impl Places {
    pub fn new(cfg: PlaceConfig) -> Self {
        Places {
            cfg,
            ..Self::default()
        }
    }

    /// The matching tolerance now, metres.
    pub fn tolerance_m(&self) -> f32 {
        (self.cfg.place_m + self.cfg.drift * self.since_match_m).min(self.cfg.max_place_m)
    }

    /// The place at `p`: the one the robot's id `hint` names when it lies within
    /// `max_place_m`, else the nearest within the tolerance that `taken` does not hold,
    /// else a new one (named `hint` when that is free).
    fn place(&mut self, hint: &str, p: [f32; 3], taken: &[usize]) -> (usize, bool) {
        let free = |i: &usize| !taken.contains(i);
        if let Some(&i) = self.names.get(hint).filter(|i| free(i)) {
            if planar(self.places[i].position_m, p) <= self.cfg.max_place_m {
                return (i, true);
            }
        }
        let tol = self.tolerance_m();
        let nearest = (0..self.places.len())
            .filter(free)
            .map(|i| (planar(self.places[i].position_m, p), i))
            .filter(|(d, _)| *d <= tol)
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((_, i)) = nearest {
            self.name(hint, i);
            return (i, true);
        }
        let id = match self.names.contains_key(hint) || hint.is_empty() {
            false => hint.to_owned(),
            true => format!("p{}", self.places.len()),
        };
        let i = self.places.len();
        self.places.push(Place {
            id: id.clone(),
            position_m: p,
            stood: false,
        });
        self.names.insert(id, i);
        self.name(hint, i);
        (i, false)
    }

    /// Remembers the robot's id `hint` for place `i` (the first place it named keeps it).
    fn name(&mut self, hint: &str, i: usize) {
        if !hint.is_empty() && !self.names.contains_key(hint) {
            self.names.insert(hint.to_owned(), i);
        }
    }

    /// Renames `cands` (where the robot stands and every candidate) to place ids, with
    /// the robot at `odom`, and returns the corrected pose.
    pub fn observe(&mut self, odom: &Odometry, cands: &mut Candidates) -> Pose {
        let raw = [
            odom.position_m[0] + self.offset_m[0],
            odom.position_m[1] + self.offset_m[1],
            odom.position_m[2] + self.offset_m[2],
        ];
        if let Some(last) = self.last {
            self.since_match_m += planar(last, raw);
        }
        let (here, known) = self.place(&cands.at, raw, &[]);
        let mut at = raw;
        if known && self.places[here].stood {
            // A loop closure: back where the robot stood before.
            let p = self.places[here].position_m;
            for (k, o) in self.offset_m.iter_mut().enumerate() {
                *o += p[k] - raw[k];
            }
            at = p;
            self.since_match_m = 0.0;
            self.closures += 1;
        } else {
            self.places[here].position_m = raw;
            self.places[here].stood = true;
        }
        self.last = Some(at);
        let pose = Pose {
            position_m: at,
            yaw_rad: odom.yaw_rad,
        };
        self.robot_ids.clear();
        self.robot_ids
            .insert(self.places[here].id.clone(), cands.at.clone());
        cands.at = self.places[here].id.clone();
        let mut taken = vec![here];
        for c in &mut cands.candidates {
            let (i, _) = self.place(&c.id, pose.to_frame(c.position_m), &taken);
            taken.push(i);
            let id = self.places[i].id.clone();
            self.robot_ids
                .insert(id.clone(), std::mem::replace(&mut c.id, id));
        }
        pose
    }

    /// The id the robot gave place `id` at the latest observation (the id itself when it
    /// was not in it).
    pub fn robot_id<'a>(&'a self, id: &'a str) -> &'a str {
        self.robot_ids.get(id).map_or(id, String::as_str)
    }

    /// Places known so far.
    pub fn len(&self) -> usize {
        self.places.len()
    }

    pub fn is_empty(&self) -> bool {
        self.places.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sfco_shared::msg::Candidate;

    fn odom(x: f32, y: f32, yaw: f32) -> Odometry {
        Odometry {
            robot: "r".into(),
            stamp_ns: 0,
            position_m: [x, y, 0.0],
            yaw_rad: yaw,
        }
    }

    fn cands(at: &str, list: &[(&str, f32, f32)]) -> Candidates {
        Candidates {
            robot: "r".into(),
            at: at.into(),
            candidates: (list.iter())
                .map(|&(id, x, y)| Candidate {
                    id: id.into(),
                    position_m: [x, y, 0.0],
                    dist_m: x.hypot(y),
                    bearing_rad: y.atan2(x),
                    ..Candidate::default()
                })
                .collect(),
            ..Candidates::default()
        }
    }

    #[test]
    fn fresh_ids_for_the_same_places_get_the_same_place_ids() {
        let mut places = Places::new(PlaceConfig::default());
        // At the origin facing +x: a waypoint 2 m ahead.
        let mut c = cands("a0", &[("a1", 2.0, 0.0)]);
        places.observe(&odom(0.0, 0.0, 0.0), &mut c);
        assert_eq!((c.at.as_str(), c.candidates[0].id.as_str()), ("a0", "a1"));
        // Moved there, 10 cm short and turned a little; the generator names both anew.
        let mut c = cands("b0", &[("b1", -1.9, 0.1)]);
        places.observe(&odom(1.9, 0.0, 0.05), &mut c);
        assert_eq!(
            c.at, "a1",
            "where the robot stands is the place it drove to"
        );
        assert_eq!(c.candidates[0].id, "a0", "the waypoint behind is the start");
        assert_eq!(
            places.robot_id("a0"),
            "b1",
            "an action goes out under the robot's id"
        );
        assert_eq!(places.len(), 2);
        // The place moved to where the robot stood; back at the start after drifting
        // 20 cm, the pose is corrected to where the robot stood then.
        let mut c = cands("c0", &[]);
        let pose = places.observe(&odom(0.2, 0.0, 0.0), &mut c);
        assert_eq!(c.at, "a0");
        assert!(planar(pose.position_m, [0.0; 3]) < 1e-5, "{pose:?}");
        assert_eq!(places.closures, 1);
    }

    #[test]
    fn a_place_beyond_the_tolerance_is_new_and_ids_never_collide() {
        let mut places = Places::new(PlaceConfig::default());
        let mut c = cands("w", &[("w", 2.0, 0.0), ("x", 0.0, 3.0)]);
        places.observe(&odom(0.0, 0.0, 0.0), &mut c);
        let ids: Vec<&str> = c.candidates.iter().map(|c| c.id.as_str()).collect();
        assert_eq!(c.at, "w");
        assert_eq!(
            ids,
            ["p1", "x"],
            "a reused robot id gets a place id of its own"
        );
        // Two candidates near one known place: only one of them takes it.
        let mut c = cands("q", &[("q1", 2.1, 0.0), ("q2", 1.9, 0.1)]);
        places.observe(&odom(0.0, 0.0, 0.0), &mut c);
        assert_eq!(c.at, "w");
        assert_ne!(c.candidates[0].id, c.candidates[1].id);
    }

    #[test]
    fn the_tolerance_grows_with_distance_driven_and_is_capped() {
        let cfg = PlaceConfig::default();
        let mut places = Places::new(cfg);
        let mut c = cands("a", &[]);
        places.observe(&odom(0.0, 0.0, 0.0), &mut c);
        assert_eq!(places.tolerance_m(), cfg.place_m);
        for k in 1..=4 {
            let mut c = cands(&format!("n{k}"), &[]);
            places.observe(&odom(3.0 * k as f32, 0.0, 0.0), &mut c);
        }
        let expect = (cfg.place_m + cfg.drift * 12.0).min(cfg.max_place_m);
        assert!((places.tolerance_m() - expect).abs() < 1e-5);
        assert!(PlaceConfig {
            max_place_m: 0.1,
            ..cfg
        }
        .validate()
        .is_err());
    }
}
