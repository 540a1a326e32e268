//! The simulated robot's body (`[robot]` in the sim config, `--robot ideal|realistic`).
//!
//! `ideal` is the benchmark's robot: every move arrives exactly at its viewpoint, facing
//! the bearing of the move, the pose is exact, perception comes once per step and the
//! candidate ids are the graph's own. It speaks robot protocol 6 as it always did.
//!
//! `realistic` is a Nav2 robot, and speaks robot protocol 7 (odometry and move outcomes):
//! - **moves**: a move is a goal pose. The robot ends it within Nav2's goal tolerances,
//!   anywhere its goal checker accepts (a Gaussian clipped to the tolerance), or with
//!   probability `abort_p` aborts and stays where it was. A move takes its length over
//!   `speed_mps`, on the simulator's clock;
//! - **odometry** drifts: a scale error drawn per episode and a heading random walk per
//!   metre driven, relative to where the robot truly is;
//! - **perception** streams at `detect_hz`: a frame captured on the way arrives after the
//!   move's outcome (stamped before it), and the next one from the new pose;
//! - **waypoints** come from a generator whose positions are jittered and whose ids are
//!   new at every step.
//!
//! The robot's true pose is a viewpoint with an error (where it stopped within the
//! tolerance, and its heading). What it perceives is computed from the viewpoint's data
//! and from the true pose; success is scored on the viewpoint, as the benchmark's.

use crate::detector::gaussian;
use crate::error::SimError;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The two presets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
#[clap(rename_all = "lowercase")]
pub enum Preset {
    /// Arrives exactly, knows its pose, sees once per step (the paper's tables).
    #[default]
    Ideal,
    /// A Nav2 robot: tolerances, aborts, drifting odometry, a perception stream.
    Realistic,
}

/// `[robot]`: a preset, and any of its figures set otherwise.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    pub preset: Preset,
    /// Each figure of [`RobotModel`], when set, replaces the preset's.
    pub abort_p: Option<f64>,
    pub xy_tolerance_m: Option<f64>,
    pub yaw_tolerance_rad: Option<f64>,
    pub speed_mps: Option<f64>,
    pub odom_scale_sigma: Option<f64>,
    pub odom_yaw_walk: Option<f64>,
    pub detect_hz: Option<f64>,
    pub waypoint_jitter_m: Option<f64>,
    pub fresh_ids: Option<bool>,
}

impl RobotConfig {
    /// The model the settings make.
    pub fn model(&self) -> RobotModel {
        let mut m = RobotModel::preset(self.preset);
        let set = |v: &mut f64, o: Option<f64>| *v = o.unwrap_or(*v);
        set(&mut m.abort_p, self.abort_p);
        set(&mut m.xy_tolerance_m, self.xy_tolerance_m);
        set(&mut m.yaw_tolerance_rad, self.yaw_tolerance_rad);
        set(&mut m.speed_mps, self.speed_mps);
        set(&mut m.odom_scale_sigma, self.odom_scale_sigma);
        set(&mut m.odom_yaw_walk, self.odom_yaw_walk);
        set(&mut m.detect_hz, self.detect_hz);
        set(&mut m.waypoint_jitter_m, self.waypoint_jitter_m);
        m.fresh_ids = self.fresh_ids.unwrap_or(m.fresh_ids);
        m
    }

    pub fn validate(&self) -> Result<(), SimError> {
        self.model().validate()
    }
}

/// The figures of a robot model (see the module doc; `docs/benchmark.md` gives each
/// preset figure with its source).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobotModel {
    pub preset: Preset,
    /// Goal checker's position tolerance, metres (0: exact arrival).
    pub xy_tolerance_m: f64,
    /// Goal checker's heading tolerance, radians (0: facing the bearing of the move).
    pub yaw_tolerance_rad: f64,
    /// Probability that a move aborts and the robot stays where it was.
    pub abort_p: f64,
    /// Driving speed, metres per second (the simulator's clock).
    pub speed_mps: f64,
    /// Odometry scale error, standard deviation of the per-episode factor.
    pub odom_scale_sigma: f64,
    /// Odometry heading random walk, radians per square root of a metre driven.
    pub odom_yaw_walk: f64,
    /// Detector frame rate, Hz (0: one observation per step, no stream).
    pub detect_hz: f64,
    /// Waypoint generator's position jitter, standard deviation per axis, metres.
    pub waypoint_jitter_m: f64,
    /// Waypoint ids are new at every step (else the graph's viewpoint ids).
    pub fresh_ids: bool,
}

impl RobotModel {
    pub fn preset(p: Preset) -> Self {
        match p {
            Preset::Ideal => RobotModel {
                preset: p,
                xy_tolerance_m: 0.0,
                yaw_tolerance_rad: 0.0,
                abort_p: 0.0,
                speed_mps: 0.26,
                odom_scale_sigma: 0.0,
                odom_yaw_walk: 0.0,
                detect_hz: 0.0,
                waypoint_jitter_m: 0.0,
                fresh_ids: false,
            },
            Preset::Realistic => RobotModel {
                preset: p,
                xy_tolerance_m: 0.25,
                yaw_tolerance_rad: 0.25,
                abort_p: 0.02,
                speed_mps: 0.26,
                odom_scale_sigma: 0.01,
                odom_yaw_walk: 0.01,
                detect_hz: 5.0,
                waypoint_jitter_m: 0.10,
                fresh_ids: true,
            },
        }
    }

    /// A robot of robot protocol 7 (odometry, move outcomes, a perception stream).
    pub fn closed_loop(&self) -> bool {
        self.preset == Preset::Realistic
    }

    pub fn validate(&self) -> Result<(), SimError> {
        let ok = |v: f64| v.is_finite() && v >= 0.0;
        let all = [
            self.xy_tolerance_m,
            self.yaw_tolerance_rad,
            self.odom_scale_sigma,
            self.odom_yaw_walk,
            self.detect_hz,
            self.waypoint_jitter_m,
        ];
        if !(all.into_iter().all(ok) && self.speed_mps.is_finite() && self.speed_mps > 0.0) {
            return Err(SimError::Config(format!(
                "robot: every figure must be finite and >= 0, the speed > 0 ({self:?})"
            )));
        }
        if !(0.0..=1.0).contains(&self.abort_p) {
            return Err(SimError::Config(format!(
                "robot.abort_p must lie in [0, 1], got {}",
                self.abort_p
            )));
        }
        Ok(())
    }
}

impl std::fmt::Display for RobotModel {
    /// `ideal`, or the preset's name with every figure (for the report's "Made with").
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if *self == RobotModel::preset(Preset::Ideal) {
            return f.write_str("ideal");
        }
        write!(
            f,
            "{:?} (goal within {} m and {} rad, {} % of moves abort, {} m/s, odometry scale \
             error {} and heading walk {} rad/sqrt(m), detector at {} Hz, waypoints jittered \
             {} m{})",
            self.preset,
            self.xy_tolerance_m,
            self.yaw_tolerance_rad,
            self.abort_p * 100.0,
            self.speed_mps,
            self.odom_scale_sigma,
            self.odom_yaw_walk,
            self.detect_hz,
            self.waypoint_jitter_m,
            if self.fresh_ids {
                ", new ids every step"
            } else {
                ""
            }
        )
    }
}

/// A Gaussian of standard deviation `limit / 2`, clipped to `[-limit, limit]`.
fn within(rng: &mut ChaCha8Rng, limit: f64) -> f64 {
    (gaussian(rng) * limit / 2.0).clamp(-limit, limit)
}

/// The body's state in one episode: where it truly is beside its viewpoint, what its
/// odometry says, its clock and its waypoint ids.
#[derive(Debug, Clone)]
pub struct Body {
    pub model: RobotModel,
    rng: ChaCha8Rng,
    /// True position minus the viewpoint's, world frame, metres.
    pub offset_m: [f64; 3],
    /// The odometry: position in the `odom` frame, and its yaw minus the true yaw
    /// (REP-103, left positive), which starts so that the odometry starts at yaw 0.
    pub odom_m: [f64; 3],
    yaw_offset_rad: f64,
    scale: f64,
    /// The simulator's clock, nanoseconds.
    pub clock_ns: u64,
    /// Waypoint ids handed out so far, each to its viewpoint index.
    ids: Vec<usize>,
}

/// How a move ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MoveEnd {
    Arrived,
    Aborted,
}

/// The wall clock, nanoseconds since the Unix epoch: where an episode's simulated clock
/// starts (its stamps then read as times).
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Where a robot's next episode starts its clock: now, or a second after the last
/// episode's end when that ran ahead of the wall clock (a robot's clock never goes back).
pub fn next_clock(last_ns: u64) -> u64 {
    now_ns().max(last_ns.saturating_add(1_000_000_000))
}

/// REP-103 yaw of a simulator heading (heading 0 looks along `+y`, clockwise).
pub fn yaw_of_heading(heading_rad: f64) -> f64 {
    std::f64::consts::FRAC_PI_2 - heading_rad
}

impl Body {
    /// A body at the start of an episode facing `heading_rad`, its clock at `start_ns`.
    pub fn new(model: RobotModel, mut rng: ChaCha8Rng, heading_rad: f64, start_ns: u64) -> Self {
        let scale = 1.0 + gaussian(&mut rng) * model.odom_scale_sigma;
        Body {
            model,
            rng,
            offset_m: [0.0; 3],
            odom_m: [0.0; 3],
            yaw_offset_rad: -yaw_of_heading(heading_rad),
            scale,
            clock_ns: start_ns,
            ids: Vec::new(),
        }
    }

    /// A new waypoint id for viewpoint `vp`.
    pub fn name(&mut self, vp: usize) -> String {
        self.ids.push(vp);
        format!("w{}", self.ids.len() - 1)
    }

    /// The viewpoint a waypoint id of this episode names.
    pub fn named(&self, id: &str) -> Option<usize> {
        let k: usize = id.strip_prefix('w')?.parse().ok()?;
        self.ids.get(k).copied()
    }

    /// The odometry's yaw for a true simulator heading.
    pub fn odom_yaw(&self, heading_rad: f64) -> f64 {
        crate::geom::wrap_rad(yaw_of_heading(heading_rad) + self.yaw_offset_rad)
    }

    /// Jitter of one waypoint position, world frame.
    pub fn jitter(&mut self) -> [f64; 3] {
        let s = self.model.waypoint_jitter_m;
        [
            gaussian(&mut self.rng) * s,
            gaussian(&mut self.rng) * s,
            0.0,
        ]
    }

    /// A move from `from` (true position) to viewpoint position `to`, with the true
    /// heading after it, or an abort. Advances the clock and the odometry; returns the
    /// outcome, the new offset from `to`'s viewpoint and the new heading.
    pub fn drive(&mut self, from: [f64; 3], to: [f64; 3]) -> (MoveEnd, [f64; 3], f64) {
        let m = self.model;
        let goal = crate::geom::sub(to, from);
        let length = goal[0].hypot(goal[1]);
        if self.rng.gen::<f64>() < m.abort_p {
            // The motion stack gave up after a while (half the move's time).
            self.clock_ns += (0.5 * length / m.speed_mps * 1e9) as u64;
            return (MoveEnd::Aborted, [0.0; 3], f64::NAN);
        }
        // Anywhere in the goal checker's disc, most often in its inner half.
        let (r, a) = (
            within(&mut self.rng, m.xy_tolerance_m).abs(),
            self.rng.gen::<f64>() * std::f64::consts::TAU,
        );
        let offset = [r * a.cos(), r * a.sin(), 0.0];
        let end = [to[0] + offset[0], to[1] + offset[1], to[2]];
        let driven = crate::geom::sub(end, from);
        let heading = crate::geom::heading_of(goal) + within(&mut self.rng, m.yaw_tolerance_rad);
        // Odometry: the true displacement, scaled and turned by the odometry's heading
        // error, then the heading error walks on.
        let (s, c) = self.yaw_offset_rad.sin_cos();
        let (dx, dy) = (driven[0] * self.scale, driven[1] * self.scale);
        self.odom_m[0] += c * dx - s * dy;
        self.odom_m[1] += s * dx + c * dy;
        let d = driven[0].hypot(driven[1]);
        self.yaw_offset_rad += gaussian(&mut self.rng) * m.odom_yaw_walk * d.sqrt();
        self.clock_ns += (d / m.speed_mps * 1e9) as u64;
        (MoveEnd::Arrived, offset, heading)
    }

    /// The next detector frame's capture time at or after now (the stream's grid).
    pub fn next_frame_ns(&self) -> u64 {
        if self.model.detect_hz <= 0.0 {
            return self.clock_ns;
        }
        let period = (1e9 / self.model.detect_hz) as u64;
        self.clock_ns.div_ceil(period.max(1)) * period.max(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn moves_end_within_the_tolerances_and_abort_at_their_rate() {
        let model = RobotModel::preset(Preset::Realistic);
        let mut body = Body::new(model, ChaCha8Rng::seed_from_u64(1), 0.0, 0);
        let (mut aborted, n) = (0, 4000);
        for _ in 0..n {
            let (end, offset, heading) = body.drive([0.0; 3], [0.0, 2.0, 0.0]);
            match end {
                MoveEnd::Aborted => aborted += 1,
                MoveEnd::Arrived => {
                    assert!(offset[0].hypot(offset[1]) <= model.xy_tolerance_m + 1e-9);
                    assert!(heading.abs() <= model.yaw_tolerance_rad + 1e-9);
                }
            }
        }
        let rate = f64::from(aborted) / f64::from(n);
        assert!((rate - model.abort_p).abs() < 0.01, "abort rate {rate}");
        assert!(body.clock_ns > 0, "moves take time");
    }

    #[test]
    fn odometry_follows_the_true_motion_within_its_drift() {
        let model = RobotModel::preset(Preset::Realistic);
        // Facing +x (simulator heading pi/2): the odometry starts at yaw 0, so a move
        // along world +x is along odom +x.
        let mut body = Body::new(
            model,
            ChaCha8Rng::seed_from_u64(2),
            std::f64::consts::FRAC_PI_2,
            0,
        );
        assert!(body.odom_yaw(std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        let (end, offset, _) = loop {
            let r = body.drive([0.0; 3], [3.0, 0.0, 0.0]);
            if r.0 == MoveEnd::Arrived {
                break r;
            }
        };
        assert_eq!(end, MoveEnd::Arrived);
        let truth = [3.0 + offset[0], offset[1]];
        let err = (body.odom_m[0] - truth[0]).hypot(body.odom_m[1] - truth[1]);
        assert!(err < 0.1, "odometry {:?} against {truth:?}", body.odom_m);
        assert!(err > 0.0, "it drifts");
    }

    #[test]
    fn ids_are_new_each_time_and_name_their_viewpoint() {
        let model = RobotModel::preset(Preset::Realistic);
        let mut body = Body::new(model, ChaCha8Rng::seed_from_u64(3), 0.0, 0);
        let (a, b) = (body.name(7), body.name(7));
        assert_ne!(a, b);
        assert_eq!((body.named(&a), body.named(&b)), (Some(7), Some(7)));
        assert_eq!(body.named("x3"), None);
        assert!(RobotConfig {
            abort_p: Some(1.5),
            ..RobotConfig::default()
        }
        .validate()
        .is_err());
    }
}
