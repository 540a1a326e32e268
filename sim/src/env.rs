//! One episode in the simulator: observe, act, record the trajectory.

use crate::config::DetectorConfig;
use crate::detector;
use crate::episodes::Episode;
use crate::error::SimError;
use crate::geom::{self, agent_from_world, bearing_from_heading, heading_of};
use crate::robot::{Body, MoveEnd, RobotModel};
use crate::scan::{NavCandidate, Scan};
use crate::world::World;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sfco_benchdata::captions;
use sfco_shared::msg::{ActionKind, Candidate, Candidates, Detection, Detections, Odometry};
use std::collections::BTreeSet;
use std::sync::Arc;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

/// A seed for one episode: `seed` mixed with the episode's `instr_id` (FNV-1a), so a
/// run's results do not depend on the order or parallelism of its episodes.
pub fn episode_seed(seed: u64, instr_id: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ seed.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    for b in instr_id.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// The episode id the agent is given: a hash (SHA-256, 16 hex digits) of the dataset's
/// `instr_id` and the run's seed, which names nothing (not the path, the scan or a REVERIE object). The simulator
/// keeps `instr_id` for scoring, results and recordings; the edge and the cloud see only
/// this.
pub fn agent_episode_id(seed: u64, instr_id: &str) -> String {
    use sha2::{Digest, Sha256};
    // A cryptographic hash, so that neighbouring instr_ids give unrelated ids.
    let mut h = Sha256::new();
    h.update(b"sfco-agent-episode\0");
    h.update(seed.to_le_bytes());
    h.update(instr_id.as_bytes());
    h.finalize()[..8]
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// What the describer said at one step.
struct Described {
    /// The caption of the view ahead.
    ahead: Option<String>,
    /// The caption of the view towards each candidate, in order.
    towards: Vec<Option<String>>,
    /// Distinct views captioned.
    captions: u32,
}

/// The state of one episode.
#[derive(Debug)]
pub struct EpisodeSim {
    scan: Arc<Scan>,
    detector: DetectorConfig,
    rng: ChaCha8Rng,
    at: usize,
    heading_rad: f64,
    elevation_rad: f64,
    trajectory: Vec<(String, f64, f64)>,
    done: bool,
    v_time_s: f64,
    detector_calls: u32,
    /// The start of the reference path the agent is led along ([`Self::lead_along`]).
    lead: Vec<String>,
    /// [`agent_episode_id`].
    agent_episode: String,
    /// The objects detected so far, in the order first seen: the track id `t<k>` of a
    /// detection is its object's place here, so it is stable within the episode and says
    /// nothing across episodes or about the dataset's object ids.
    tracks: Vec<String>,
    /// The robot's body when it is not the ideal robot ([`crate::robot`]).
    body: Option<Body>,
    /// How the latest move ended (None before the first, and for the ideal robot's).
    last_move: Option<MoveEnd>,
}

impl EpisodeSim {
    /// Starts `episode` on `scan` at its start viewpoint and heading.
    pub fn new(
        scan: Arc<Scan>,
        episode: &Episode,
        detector: &DetectorConfig,
        seed: u64,
    ) -> Result<EpisodeSim, SimError> {
        let at = scan.require(&episode.start)?;
        if detector.captions
            || detector.source.detr()
            || detector.line_of_sight == crate::config::LineOfSight::Seen
        {
            // Read once per scan, here, so a bad captions file is an error of the episode's
            // start rather than silence at a step.
            scan.views()?;
        }
        let mix = seed ^ detector.seed.wrapping_mul(0xd134_2543_de82_ef95);
        Ok(EpisodeSim {
            rng: ChaCha8Rng::seed_from_u64(episode_seed(mix, &episode.instr_id)),
            detector: detector.clone(),
            at,
            heading_rad: episode.heading_rad,
            elevation_rad: 0.0,
            trajectory: vec![(episode.start.clone(), episode.heading_rad, 0.0)],
            done: false,
            v_time_s: 0.0,
            detector_calls: 0,
            lead: Vec::new(),
            agent_episode: agent_episode_id(seed, &episode.instr_id),
            tracks: Vec::new(),
            body: None,
            last_move: None,
            scan,
        })
    }

    /// Plays the robot of `model` (the ideal robot leaves the episode as it is), its
    /// clock starting at `start_ns`. Its own random stream: the ideal robot's draws, and
    /// so its runs, do not change.
    pub fn with_robot(
        mut self,
        model: &RobotModel,
        seed: u64,
        instr_id: &str,
        start_ns: u64,
    ) -> Self {
        if *model == RobotModel::preset(crate::robot::Preset::Ideal) {
            return self;
        }
        let mix = seed ^ 0x6a09_e667_f3bc_c908;
        let rng = ChaCha8Rng::seed_from_u64(episode_seed(mix, instr_id));
        self.body = Some(Body::new(*model, rng, self.heading_rad, start_ns));
        self
    }

    /// The robot's body, when it is not the ideal robot.
    pub fn body(&self) -> Option<&Body> {
        self.body.as_ref()
    }

    pub fn body_mut(&mut self) -> Option<&mut Body> {
        self.body.as_mut()
    }

    /// How the latest move ended.
    pub fn last_move(&self) -> Option<MoveEnd> {
        self.last_move
    }

    /// The robot's odometry now (None for the ideal robot, which has none).
    pub fn odometry(&self, robot: &str) -> Option<Odometry> {
        let b = self.body.as_ref()?;
        Some(Odometry {
            robot: robot.to_owned(),
            stamp_ns: b.clock_ns,
            position_m: b.odom_m.map(|v| v as f32),
            yaw_rad: b.odom_yaw(self.heading_rad) as f32,
        })
    }

    /// Where the robot truly is minus its viewpoint's position, metres (0 for the ideal
    /// robot).
    fn offset_m(&self) -> [f64; 3] {
        self.body.as_ref().map_or([0.0; 3], |b| b.offset_m)
    }

    /// Same, taking the scan from a [`World`].
    pub fn from_world(
        world: &World,
        episode: &Episode,
        detector: &DetectorConfig,
        seed: u64,
    ) -> Result<EpisodeSim, SimError> {
        EpisodeSim::new(world.scan(&episode.scan)?, episode, detector, seed)
    }

    /// Leads the agent along the first `moves` moves of the reference path, an upper
    /// bound for analysis (`sfco-sim eval --oracle-moves`): while the agent has followed
    /// the path so far, its candidates are only the path's next viewpoint. It still
    /// decides when to stop; once it has left the path or gone `moves` moves, every
    /// candidate is back.
    pub fn lead_along(self, episode: &Episode, moves: usize) -> Self {
        let path = episode
            .reference_path
            .iter()
            .take(moves + 1)
            .cloned()
            .collect();
        self.lead_path(path)
    }

    /// Leads the agent along `path` (start first) as [`Self::lead_along`] does along the
    /// reference path.
    pub fn lead_path(mut self, path: Vec<String>) -> Self {
        self.lead = path;
        self
    }

    /// The path's next viewpoint while the agent is being led along it.
    fn led_to(&self) -> Option<&str> {
        if self.lead.is_empty() {
            return None;
        }
        let on_path = (self.trajectory.iter())
            .zip(&self.lead)
            .all(|(t, v)| t.0 == *v);
        (on_path && self.trajectory.len() < self.lead.len())
            .then(|| self.lead[self.trajectory.len()].as_str())
    }

    pub fn scan(&self) -> &Arc<Scan> {
        &self.scan
    }

    /// The episode id the agent is given ([`agent_episode_id`]).
    pub fn agent_episode(&self) -> &str {
        &self.agent_episode
    }

    /// The track id of `object_id` in this episode, assigned on first sight.
    fn track_of(&mut self, object_id: &str) -> String {
        let k = match self.tracks.iter().position(|o| o == object_id) {
            Some(k) => k,
            None => {
                self.tracks.push(object_id.to_owned());
                self.tracks.len() - 1
            }
        };
        format!("t{k}")
    }

    /// The scan object behind a track id of this episode (the simulator's side only:
    /// recordings and tests).
    pub fn object_of_track(&self, track_id: &str) -> Option<&str> {
        let k: usize = track_id.strip_prefix('t')?.parse().ok()?;
        self.tracks.get(k).map(String::as_str)
    }

    /// Current viewpoint index.
    pub fn at(&self) -> usize {
        self.at
    }

    /// Current viewpoint id.
    pub fn viewpoint(&self) -> &str {
        &self.scan.viewpoints[self.at]
    }

    /// Current heading, simulator convention, radians.
    pub fn heading_rad(&self) -> f64 {
        self.heading_rad
    }

    pub fn is_done(&self) -> bool {
        self.done
    }

    /// Visited viewpoints with heading and elevation, start first (official format).
    pub fn trajectory(&self) -> &[(String, f64, f64)] {
        &self.trajectory
    }

    /// Moves made so far.
    pub fn steps(&self) -> u32 {
        (self.trajectory.len() - 1) as u32
    }

    /// Accumulated detector wall time (V-Time), seconds.
    pub fn v_time_s(&self) -> f64 {
        self.v_time_s
    }

    pub fn detector_calls(&self) -> u32 {
        self.detector_calls
    }

    /// Navigable candidates in the simulator convention, without calling the detector.
    pub fn nav_candidates(&self) -> Vec<NavCandidate> {
        self.scan.candidates(self.at, self.heading_rad)
    }

    /// Turns the agent in place (simulator convention); not recorded in the trajectory,
    /// which holds one entry per viewpoint.
    pub fn set_heading(&mut self, heading_rad: f64) {
        self.heading_rad = heading_rad.rem_euclid(std::f64::consts::TAU);
    }

    /// What the agent perceives now, as the shared messages (agent frame, REP-103).
    pub fn observe(&mut self, robot: &str, step: u32) -> (Detections, Candidates) {
        let stamp_ns = match &self.body {
            Some(b) => b.next_frame_ns(),
            None => SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map(|d| d.as_nanos() as u64)
                .unwrap_or(0),
        };
        let offset = self.offset_m();
        let started = Instant::now();
        let seen = detector::detect(
            &self.scan,
            self.at,
            self.heading_rad,
            &self.detector,
            &mut self.rng,
        );
        let objects = seen
            .into_iter()
            .map(|d| {
                let track_id = self.track_of(&d.object_id);
                // From where the robot truly is (the viewpoint, for the ideal robot).
                let (local, dist_m, bearing_rad) = match self.body.is_some() {
                    false => (
                        agent_from_world(d.delta_m, self.heading_rad),
                        d.dist_m,
                        bearing_from_heading(d.heading_rad, self.heading_rad),
                    ),
                    true => {
                        let l = agent_from_world(geom::sub(d.delta_m, offset), self.heading_rad);
                        (l, geom::norm(l), l[1].atan2(l[0]))
                    }
                };
                Detection {
                    label: d.label,
                    score: d.score,
                    position_m: local.map(|v| v as f32),
                    dist_m: dist_m as f32,
                    bearing_rad: bearing_rad as f32,
                    elevation_rad: d.elevation_rad as f32,
                    track_id: Some(track_id),
                }
            })
            .collect();
        let led_to = self.led_to().and_then(|v| self.scan.index_of(v));
        let nav: Vec<NavCandidate> = (self.nav_candidates().into_iter())
            .filter(|c| led_to.is_none_or(|to| c.vp == to))
            .collect();
        let seen = self.describe(&nav);
        let mut detect_s = started.elapsed().as_secs_f64();
        detect_s += self.modelled_s(seen.captions);
        self.v_time_s += detect_s;
        self.detector_calls += 1;
        let heading = self.heading_rad;
        let candidates = (nav.into_iter().zip(seen.towards))
            .map(|(c, scene)| match self.body.as_mut() {
                None => Candidate {
                    id: self.scan.viewpoints[c.vp].clone(),
                    position_m: agent_from_world(c.delta_m, heading).map(|v| v as f32),
                    dist_m: c.dist_m as f32,
                    bearing_rad: bearing_from_heading(c.heading_rad, heading) as f32,
                    elevation_rad: c.elevation_rad as f32,
                    view_labels: Vec::new(),
                    free_m: c.free_m as f32,
                    scene,
                },
                Some(b) => {
                    // A waypoint generator's: from the true pose, jittered, named anew.
                    let j = b.jitter();
                    let delta = geom::sub(c.delta_m, offset);
                    let l = agent_from_world([delta[0] + j[0], delta[1] + j[1], delta[2]], heading);
                    let id = match b.model.fresh_ids {
                        true => b.name(c.vp),
                        false => self.scan.viewpoints[c.vp].clone(),
                    };
                    Candidate {
                        id,
                        position_m: l.map(|v| v as f32),
                        dist_m: geom::norm(l) as f32,
                        bearing_rad: l[1].atan2(l[0]) as f32,
                        elevation_rad: c.elevation_rad as f32,
                        view_labels: Vec::new(),
                        free_m: c.free_m as f32,
                        scene,
                    }
                }
            })
            .collect();
        let at = match self.body.as_mut() {
            Some(b) if b.model.fresh_ids => b.name(self.at),
            _ => self.viewpoint().to_owned(),
        };
        (
            Detections {
                robot: robot.to_owned(),
                step,
                stamp_ns,
                objects,
                detect_s,
                vision_tokens: seen.captions * self.detector.caption_tokens,
                scene: seen.ahead,
            },
            Candidates {
                robot: robot.to_owned(),
                step,
                stamp_ns,
                at,
                candidates,
            },
        )
    }

    /// The describer: with `captions` on, the caption of the view ahead and of the view
    /// towards each candidate, from where the agent stands (never another viewpoint's).
    fn describe(&self, nav: &[NavCandidate]) -> Described {
        let none = Described {
            ahead: None,
            towards: vec![None; nav.len()],
            captions: 0,
        };
        if !self.detector.captions {
            return none;
        }
        let caption = |view: usize| {
            (self.scan.views_at(self.at).get(view))
                .map(|v| v.caption.clone())
                .filter(|c| !c.is_empty())
        };
        let ahead_view = captions::view_towards(self.heading_rad, self.elevation_rad);
        let views: Vec<usize> = (nav.iter())
            .map(|c| captions::view_towards(c.heading_rad, c.elevation_rad))
            .collect();
        let ahead = caption(ahead_view);
        if ahead.is_none() {
            return none;
        }
        // Each distinct view is captioned once a step.
        let distinct: BTreeSet<usize> = views.iter().copied().chain([ahead_view]).collect();
        Described {
            ahead,
            towards: views.into_iter().map(caption).collect(),
            captions: distinct.len() as u32,
        }
    }

    /// Modelled perception time of one observation: DETR over the views it runs on,
    /// and the captioner over `captions` views, seconds.
    fn modelled_s(&self, captions: u32) -> f64 {
        let mut s = f64::from(captions) * self.detector.caption_s;
        if self.detector.source.detr() {
            let views = (captions::VIEWS as f64 * self.detector.fov_deg / 360.0).ceil();
            s += views * self.detector.detr_s_per_view;
        }
        s
    }

    /// Applies an action; returns whether the episode is over. A move must name a
    /// navigable neighbour (else a typed error and the agent stays); after it the agent
    /// faces the direction it moved. `Stop` ends the episode.
    pub fn apply(&mut self, action: &ActionKind) -> Result<bool, SimError> {
        if self.done {
            return Err(SimError::EpisodeOver);
        }
        match action {
            ActionKind::Stop => {
                self.done = true;
                Ok(true)
            }
            ActionKind::MoveTo { candidate, .. } => {
                let named = match self.body.as_ref() {
                    Some(b) if b.model.fresh_ids => b.named(candidate),
                    _ => self.scan.index_of(candidate),
                };
                let to = named
                    .filter(|&to| self.scan.is_neighbour(self.at, to))
                    .ok_or_else(|| SimError::NotANeighbour {
                        from: self.viewpoint().to_owned(),
                        to: candidate.clone(),
                    })?;
                // The heading after the move: the bearing of the move (the ideal robot), or
                // what the body's goal checker accepted.
                let heading = match self.body.as_mut() {
                    Some(b) => {
                        let here = self.scan.positions_m[self.at];
                        let from = [here[0] + b.offset_m[0], here[1] + b.offset_m[1], here[2]];
                        let (end, offset, heading) = b.drive(from, self.scan.positions_m[to]);
                        self.last_move = Some(end);
                        if end == MoveEnd::Aborted {
                            return Ok(false);
                        }
                        b.offset_m = offset;
                        heading
                    }
                    None => heading_of(geom::sub(
                        self.scan.positions_m[to],
                        self.scan.positions_m[self.at],
                    )),
                };
                self.heading_rad = heading.rem_euclid(std::f64::consts::TAU);
                self.elevation_rad = 0.0;
                self.at = to;
                self.trajectory.push((
                    self.scan.viewpoints[to].clone(),
                    self.heading_rad,
                    self.elevation_rad,
                ));
                Ok(false)
            }
        }
    }

    /// Moves to viewpoint index `to` (a neighbour), for agents that work on indices.
    pub fn move_to(&mut self, to: usize) -> Result<bool, SimError> {
        let candidate = self.scan.viewpoints.get(to).cloned().unwrap_or_default();
        self.apply(&ActionKind::MoveTo {
            candidate,
            position_m: [0.0; 3],
            bearing_rad: 0.0,
        })
    }
}

#[cfg(test)]
mod tests {
    //! Perception comes from where the robot is: a robot that never stands on the goal's
    //! or the path's viewpoints, nor sees them, never perceives what only they carry.

    use super::*;
    use crate::config::LineOfSight;
    use crate::data::{BoxObject, ScanBoxes};
    use crate::scan::tests::entry;
    use sfco_benchdata::captions::ViewText;
    use sfco_shared::msg::TaskKind;
    use std::collections::BTreeMap;

    const GOAL_LABEL: &str = "goalvase";
    const PATH_LABEL: &str = "pathvase";
    const GOAL_WORD: &str = "goalcaption";

    /// s (start) with a side room w; the path s -> p1 -> p2 -> g runs north, 2 m a hop.
    /// s sees w and p1 only; p1 sees p2. p2 and g carry labels and captions of their own.
    fn scan(p1_names_path_object: bool) -> Arc<Scan> {
        let n = 5;
        let mut e = vec![
            entry("s", [0.0, 0.0, 0.0], n, &[1, 2]),
            entry("w", [-2.0, 0.0, 0.0], n, &[0]),
            entry("p1", [0.0, 2.0, 0.0], n, &[0, 3]),
            entry("p2", [0.0, 4.0, 0.0], n, &[2, 4]),
            entry("g", [0.0, 6.0, 0.0], n, &[3]),
        ];
        e[0].visible = vec![false, true, true, false, false];
        e[1].visible = vec![true, false, false, false, false];
        e[2].visible = vec![true, false, false, true, false];
        let object = |name: &str| BoxObject {
            name: name.into(),
            visible_pos: vec![12],
            bbox2d: vec![[300.0, 200.0, 40.0, 80.0]],
        };
        let mut boxes = ScanBoxes::new();
        for (vp, id, name) in [
            ("s", "19", "table"),
            ("p1", "20", "chair"),
            ("p2", "21", PATH_LABEL),
            ("g", "22", GOAL_LABEL),
        ] {
            boxes.insert(vp.into(), BTreeMap::from([(id.to_owned(), object(name))]));
        }
        let plain = |text: &str| ViewText {
            caption: text.into(),
            boxes: Vec::new(),
        };
        let views: Vec<Vec<ViewText>> = (0..n)
            .map(|vp| {
                (0..captions::VIEWS)
                    .map(|view| match vp {
                        3 | 4 => plain(&format!("a {GOAL_WORD} room with a {GOAL_LABEL}")),
                        2 if view == 12 && p1_names_path_object => {
                            plain(&format!("a {PATH_LABEL} by the door"))
                        }
                        _ => plain("a plain white wall"),
                    })
                    .collect()
            })
            .collect();
        let scan = Scan::from_parts("t", &e, &boxes, &crate::config::WorldConfig::default())
            .unwrap()
            .with_views(views);
        Arc::new(scan)
    }

    fn episode(start: &str) -> Episode {
        Episode {
            instr_id: "4242_0".into(),
            scan: "t".into(),
            start: start.into(),
            heading_rad: 0.0,
            reference_path: vec!["s".into(), "p1".into(), "p2".into(), "g".into()],
            instruction: "walk north to the goalvase".into(),
            kind: TaskKind::Reverie,
            target_obj: Some("22".into()),
            path_id: 4242,
            distance_m: 6.0,
        }
    }

    fn detector(line_of_sight: LineOfSight) -> DetectorConfig {
        DetectorConfig {
            line_of_sight,
            captions: true,
            ..DetectorConfig::default()
        }
    }

    /// Every label and scene text of one observation.
    fn perceived(det: &Detections, cands: &Candidates) -> Vec<String> {
        let mut out: Vec<String> = det.objects.iter().map(|o| o.label.clone()).collect();
        out.extend(det.scene.iter().cloned());
        out.extend(cands.candidates.iter().filter_map(|c| c.scene.clone()));
        out
    }

    #[test]
    fn a_robot_that_never_stands_on_or_sees_the_goal_never_perceives_it() {
        for los in [LineOfSight::Off, LineOfSight::Seen, LineOfSight::All] {
            let mut sim = EpisodeSim::new(scan(true), &episode("s"), &detector(los), 1).unwrap();
            let mut seen = Vec::new();
            for (step, to) in ["w", "s"].into_iter().enumerate() {
                let (det, cands) = sim.observe("r", step as u32);
                seen.extend(perceived(&det, &cands));
                sim.apply(&ActionKind::MoveTo {
                    candidate: to.into(),
                    position_m: [0.0; 3],
                    bearing_rad: 0.0,
                })
                .unwrap();
            }
            let (det, cands) = sim.observe("r", 2);
            seen.extend(perceived(&det, &cands));
            assert!(
                seen.iter().any(|s| s.contains("table")),
                "{los:?}: {seen:?}"
            );
            for t in &seen {
                assert!(
                    !t.contains(GOAL_LABEL) && !t.contains(PATH_LABEL) && !t.contains(GOAL_WORD),
                    "{los:?}: perceived {t:?} from s and w"
                );
            }
        }
    }

    #[test]
    fn another_viewpoints_object_is_seen_only_as_the_variant_says() {
        let labels_at_p1 = |names: bool, los: LineOfSight| {
            let mut sim = EpisodeSim::new(scan(names), &episode("p1"), &detector(los), 1).unwrap();
            let (det, _) = sim.observe("r", 0);
            det.objects
                .iter()
                .map(|o| o.label.clone())
                .collect::<Vec<_>>()
        };
        // p2 is in sight of p1 and its object within range.
        assert!(labels_at_p1(false, LineOfSight::All).contains(&PATH_LABEL.to_owned()));
        // No view from p1 names it: the strict variant does not report it ...
        assert!(!labels_at_p1(false, LineOfSight::Seen).contains(&PATH_LABEL.to_owned()));
        // ... until the view towards it does.
        assert!(labels_at_p1(true, LineOfSight::Seen).contains(&PATH_LABEL.to_owned()));
        assert!(!labels_at_p1(true, LineOfSight::Off).contains(&PATH_LABEL.to_owned()));
        // The robot's own viewpoint's box is there in every variant.
        for los in [LineOfSight::Off, LineOfSight::Seen, LineOfSight::All] {
            assert!(
                labels_at_p1(false, los).contains(&"chair".to_owned()),
                "{los:?}"
            );
        }
    }

    #[test]
    fn track_ids_and_the_episode_id_name_nothing_of_the_dataset() {
        let ep = episode("p1");
        let mut sim = EpisodeSim::new(scan(false), &ep, &detector(LineOfSight::All), 1).unwrap();
        let (det, _) = sim.observe("r", 0);
        let (again, _) = sim.observe("r", 1);
        let ids: Vec<&str> = det
            .objects
            .iter()
            .filter_map(|o| o.track_id.as_deref())
            .collect();
        assert_eq!(ids.len(), det.objects.len());
        for (o, id) in det.objects.iter().zip(&ids) {
            // Not the REVERIE object id, and the same track the next step.
            assert!(id.starts_with('t') && !["19", "20", "21", "22"].contains(id));
            let same = again.objects.iter().find(|a| a.label == o.label).unwrap();
            assert_eq!(same.track_id.as_deref(), Some(*id));
            assert!(sim.object_of_track(id).is_some());
        }
        let id = sim.agent_episode();
        assert_eq!(id.len(), 16);
        assert!(id.chars().all(|c| c.is_ascii_hexdigit()));
        assert_eq!(id, agent_episode_id(1, &ep.instr_id));
        assert_ne!(
            id,
            agent_episode_id(2, &ep.instr_id),
            "the run's seed is in it"
        );
    }
}
