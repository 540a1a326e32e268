//! Topological memory of one episode (pure): the waypoints the robot has seen, the edges
//! between them, and the objects it has detected, all in one odometry frame.
//!
//! The frame is the agent frame (REP-103: x forward, y left, z up) at the first
//! observation. Every later observation is placed by dead reckoning: a move to a
//! candidate adds the candidate's offset, rotated by the current yaw, to the pose, and
//! turns the yaw by the candidate's bearing (the robot faces the way it moved). A
//! waypoint seen before snaps the position back to where it was first placed, so drift
//! cannot accumulate over loops.
//!
//! With it the navigator can search beyond its current view: score every frontier (a
//! waypoint seen but not visited) by the remembered objects around it, and walk the
//! known edges to the best one.

use sfco_shared::graph::{wrap_angle, PerceivedGraph};
use sfco_shared::msg::Candidate;
use std::collections::{BinaryHeap, HashMap};

/// Objects of one label closer than this are taken for the same object, metres.
const SAME_OBJECT_M: f32 = 0.75;
/// Most remembered objects (a bound on memory whatever the input).
const MAX_OBJECTS: usize = 4096;
/// Most remembered waypoints.
const MAX_NODES: usize = 4096;

/// A remembered object.
#[derive(Debug, Clone, PartialEq)]
pub struct MapObject {
    pub label: String,
    /// Odometry frame, metres.
    pub position_m: [f32; 3],
}

/// A waypoint seen but not visited, and the known way to it.
#[derive(Debug, Clone, PartialEq)]
pub struct Frontier {
    pub id: String,
    /// Odometry frame, metres.
    pub position_m: [f32; 3],
    /// Agent frame (the robot's pose now), metres.
    pub local_m: [f32; 3],
    /// Length of the shortest known path from the robot, metres.
    pub path_m: f32,
    /// The candidate id of that path's first hop.
    pub first_hop: String,
}

#[derive(Debug, Clone, PartialEq)]
struct Node {
    id: String,
    position_m: [f32; 3],
    visited: bool,
    /// Neighbours and edge lengths, metres.
    edges: Vec<(usize, f32)>,
    /// The caption of the view towards it, the last time it was a candidate.
    scene: Option<String>,
}

/// The memory.
#[derive(Debug, Clone, Default)]
pub struct TopoMap {
    ids: HashMap<String, usize>,
    nodes: Vec<Node>,
    objects: Vec<MapObject>,
    /// Label -> indices into `objects`.
    by_label: HashMap<String, Vec<usize>>,
    position_m: [f32; 3],
    yaw_rad: f32,
    at: Option<usize>,
    /// The waypoint of each of the latest observations (at most [`MAX_NODES`]), with the
    /// observation's index.
    visits: std::collections::VecDeque<(u32, usize)>,
    /// Observations so far.
    observations: u32,
    /// The pose comes from odometry ([`Self::set_pose`]), not dead reckoning.
    posed: bool,
}

impl TopoMap {
    pub fn new() -> Self {
        Self::default()
    }

    /// The robot's pose in the odometry frame: position and yaw (left positive).
    pub fn pose(&self) -> ([f32; 3], f32) {
        (self.position_m, self.yaw_rad)
    }

    /// An agent-frame point in the odometry frame.
    pub fn to_odom(&self, p: [f32; 3]) -> [f32; 3] {
        let (s, c) = self.yaw_rad.sin_cos();
        [
            self.position_m[0] + c * p[0] - s * p[1],
            self.position_m[1] + s * p[0] + c * p[1],
            self.position_m[2] + p[2],
        ]
    }

    /// An odometry-frame point in the agent frame.
    pub fn to_agent(&self, p: [f32; 3]) -> [f32; 3] {
        let (s, c) = self.yaw_rad.sin_cos();
        let d = [
            p[0] - self.position_m[0],
            p[1] - self.position_m[1],
            p[2] - self.position_m[2],
        ];
        [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]]
    }

    fn node(&mut self, id: &str, position_m: [f32; 3]) -> Option<usize> {
        if let Some(&i) = self.ids.get(id) {
            return Some(i);
        }
        if self.nodes.len() >= MAX_NODES {
            return None;
        }
        self.nodes.push(Node {
            id: id.to_owned(),
            position_m,
            visited: false,
            edges: Vec::new(),
            scene: None,
        });
        self.ids.insert(id.to_owned(), self.nodes.len() - 1);
        Some(self.nodes.len() - 1)
    }

    /// Records one observation made at waypoint `at`.
    pub fn observe(&mut self, at: &str, g: &PerceivedGraph, cands: &[Candidate]) {
        match (self.ids.get(at).copied(), self.posed) {
            // Dead reckoning: snap to a known waypoint.
            (Some(i), false) => self.position_m = self.nodes[i].position_m,
            // The pose came from odometry ([`Self::set_pose`]): a waypoint first stood on
            // moves to it (the robot's pose beats the estimate it was seen at).
            (Some(i), true) if !self.nodes[i].visited => self.nodes[i].position_m = self.position_m,
            _ => {}
        }
        let Some(here) = self.node(at, self.position_m) else {
            return;
        };
        self.at = Some(here);
        self.nodes[here].visited = true;
        if self.visits.len() == MAX_NODES {
            self.visits.pop_front();
        }
        self.visits.push_back((self.observations, here));
        self.observations = self.observations.saturating_add(1);
        for c in cands {
            let p = self.to_odom(c.position_m);
            let Some(j) = self.node(&c.id, p) else {
                continue;
            };
            if j == here {
                continue;
            }
            if let Some(text) = c.scene.as_deref() {
                if self.nodes[j].scene.as_deref() != Some(text) {
                    self.nodes[j].scene = Some(text.to_owned());
                }
            }
            let d = c.dist_m.max(0.0);
            if !self.nodes[here].edges.iter().any(|(k, _)| *k == j) {
                self.nodes[here].edges.push((j, d));
            }
            if !self.nodes[j].edges.iter().any(|(k, _)| *k == here) {
                self.nodes[j].edges.push((here, d));
            }
        }
        for o in &g.objects {
            if self.objects.len() >= MAX_OBJECTS {
                break;
            }
            let p = self.to_odom(o.position_m);
            // Look up first: most labels are known, and a new key costs a copy.
            let known = self.by_label.get(o.label.as_str()).is_some_and(|same| {
                same.iter()
                    .any(|&i| planar(self.objects[i].position_m, p) < SAME_OBJECT_M)
            });
            if !known {
                let index = self.objects.len();
                match self.by_label.get_mut(o.label.as_str()) {
                    Some(same) => same.push(index),
                    None => {
                        self.by_label.insert(o.label.clone(), vec![index]);
                    }
                }
                self.objects.push(MapObject {
                    label: o.label.clone(),
                    position_m: p,
                });
            }
        }
    }

    /// The robot's pose from its odometry (the closed loop, [`crate::motion`]): replaces
    /// the dead reckoning of [`Self::moved`] before the next observation.
    pub fn set_pose(&mut self, position_m: [f32; 3], yaw_rad: f32) {
        self.posed = true;
        self.position_m = position_m;
        self.yaw_rad = wrap_angle(yaw_rad);
    }

    /// The robot moves to `c` (a candidate of the last observation).
    pub fn moved(&mut self, c: &Candidate) {
        self.position_m = self.to_odom(c.position_m);
        self.yaw_rad = wrap_angle(self.yaw_rad + c.bearing_rad);
    }

    /// Remembered objects.
    pub fn objects(&self) -> &[MapObject] {
        &self.objects
    }

    /// The remembered object of `label` nearest to the robot, if any.
    pub fn nearest_object(&self, label: &str) -> Option<&MapObject> {
        self.by_label
            .get(label)?
            .iter()
            .map(|&i| &self.objects[i])
            .min_by(|a, b| {
                planar(a.position_m, self.position_m)
                    .total_cmp(&planar(b.position_m, self.position_m))
            })
    }

    /// Graph distances from the current waypoint over known edges (Dijkstra), with the
    /// first hop of each shortest path.
    fn distances(&self) -> Vec<(f32, Option<usize>)> {
        let mut out = vec![(f32::INFINITY, None); self.nodes.len()];
        let Some(start) = self.at else {
            return out;
        };
        #[derive(PartialEq)]
        struct Item(f32, usize);
        impl Eq for Item {}
        impl PartialOrd for Item {
            fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
                Some(self.cmp(o))
            }
        }
        impl Ord for Item {
            fn cmp(&self, o: &Self) -> std::cmp::Ordering {
                o.0.total_cmp(&self.0).then(o.1.cmp(&self.1))
            }
        }
        out[start] = (0.0, None);
        let mut heap = BinaryHeap::from([Item(0.0, start)]);
        while let Some(Item(d, i)) = heap.pop() {
            if d > out[i].0 {
                continue;
            }
            // Paths pass through visited waypoints only (their edges are known).
            if i != start && !self.nodes[i].visited {
                continue;
            }
            for &(j, w) in &self.nodes[i].edges {
                let nd = d + w;
                if nd < out[j].0 {
                    let hop = if i == start { Some(j) } else { out[i].1 };
                    out[j] = (nd, hop);
                    heap.push(Item(nd, j));
                }
            }
        }
        out
    }

    /// The frontiers: the waypoints seen but not visited that known edges reach, in the
    /// order they were first seen.
    pub fn frontiers(&self) -> Vec<Frontier> {
        let dist = self.distances();
        (self.nodes.iter().zip(dist))
            .filter_map(|(n, (path_m, hop))| {
                let hop = hop?;
                (!n.visited && path_m.is_finite()).then(|| Frontier {
                    id: n.id.clone(),
                    position_m: n.position_m,
                    local_m: self.to_agent(n.position_m),
                    path_m,
                    first_hop: self.nodes[hop].id.clone(),
                })
            })
            .collect()
    }

    /// The map as a plan request carries it: the latest `max_waypoints` visits in order
    /// (the step of each is its observation's index), the frontiers nearest first by
    /// known path, and per waypoint the labels of remembered objects within `radius_m`
    /// (nearest first, at most `max_labels`), its known neighbours and the caption of
    /// the view towards it.
    pub fn world(
        &self,
        max_waypoints: usize,
        max_labels: usize,
        max_edges: usize,
        radius_m: f32,
    ) -> sfco_shared::msg::WorldView {
        use sfco_shared::msg::{Waypoint, WorldView};
        let grid = Grid::of(&self.objects, radius_m);
        let waypoint = |i: usize, step: Option<u32>| {
            let n = &self.nodes[i];
            let mut near: Vec<(f32, &str)> = (grid.around(n.position_m))
                .map(|k| &self.objects[k])
                .map(|o| (planar(o.position_m, n.position_m), o.label.as_str()))
                .filter(|(d, _)| *d <= radius_m)
                .collect();
            near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(b.1)));
            let mut labels: Vec<String> = Vec::new();
            for (_, l) in near {
                if labels.len() >= max_labels {
                    break;
                }
                if !labels.iter().any(|x| x == l) {
                    labels.push(l.to_owned());
                }
            }
            Waypoint {
                id: n.id.clone(),
                position_m: n.position_m,
                step,
                labels,
                edges: (n.edges.iter().take(max_edges))
                    .map(|&(j, _)| self.nodes[j].id.clone())
                    .collect(),
                scene: n.scene.clone(),
            }
        };
        let skip = self.visits.len().saturating_sub(max_waypoints);
        let visited = (self.visits.iter().skip(skip))
            .map(|&(step, i)| waypoint(i, Some(step)))
            .collect();
        let mut frontier: Vec<(f32, usize)> = self
            .distances()
            .into_iter()
            .enumerate()
            .filter(|(i, (d, _))| !self.nodes[*i].visited && d.is_finite())
            .map(|(i, (d, _))| (d, i))
            .collect();
        frontier.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        WorldView {
            visited,
            frontier: (frontier.into_iter().take(max_waypoints))
                .map(|(_, i)| waypoint(i, None))
                .collect(),
            at: self.at.map(|i| self.nodes[i].id.clone()),
            reached: Vec::new(),
        }
    }

    /// The waypoint the robot stands on.
    pub fn at_id(&self) -> Option<&str> {
        self.at.map(|i| self.nodes[i].id.as_str())
    }

    /// The first hop of the shortest known path to waypoint `id` (None when it is the
    /// current one, unknown, or not reachable over known edges).
    pub fn hop_to(&self, id: &str) -> Option<String> {
        let &target = self.ids.get(id)?;
        let (d, hop) = *self.distances().get(target)?;
        hop.filter(|_| d.is_finite())
            .map(|h| self.nodes[h].id.clone())
    }

    /// The first hop towards the known waypoint nearest to `p` (odometry frame) other
    /// than the current one, if that waypoint is more than `gain_m` nearer to `p` than
    /// the robot is.
    pub fn hop_towards(&self, p: [f32; 3], gain_m: f32) -> Option<String> {
        let dist = self.distances();
        let here = planar(self.position_m, p);
        let mut best: Option<(f32, f32, usize, usize)> = None;
        for (i, n) in self.nodes.iter().enumerate() {
            let (d, Some(hop)) = dist[i] else {
                continue;
            };
            let e = planar(n.position_m, p);
            if !d.is_finite() || e >= here - gain_m {
                continue;
            }
            let key = (e, d);
            let better = match best {
                None => true,
                Some((be, bd, bi, _)) => {
                    key < (be, bd) || (key == (be, bd) && n.id < self.nodes[bi].id)
                }
            };
            if better {
                best = Some((e, d, i, hop));
            }
        }
        best.map(|(_, _, _, hop)| self.nodes[hop].id.clone())
    }
}

/// The map's objects bucketed in square cells about as wide as the radius looked within,
/// so that the objects near a point are found in the 3 x 3 cells around it rather than
/// by a scan of every object (the world view looks around up to 128 waypoints).
struct Grid {
    cell_m: f32,
    cells: HashMap<(i64, i64), Vec<usize>>,
}

impl Grid {
    fn of(objects: &[MapObject], radius_m: f32) -> Grid {
        // A little wider than the radius: two points within it are never two cells
        // apart, however their coordinates round. A radius that is not a positive
        // finite number puts every object in one cell (the distance check decides).
        let cell_m = match radius_m.is_finite() && radius_m > 0.0 {
            true => radius_m * 1.01,
            false => f32::INFINITY,
        };
        let mut cells: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
        for (k, o) in objects.iter().enumerate() {
            cells
                .entry(Self::cell(o.position_m, cell_m))
                .or_default()
                .push(k);
        }
        Grid { cell_m, cells }
    }

    fn cell(p: [f32; 3], cell_m: f32) -> (i64, i64) {
        // `as` saturates (and takes NaN to 0): a far point lands in an edge cell, and
        // the distance check that follows decides.
        (
            (p[0] / cell_m).floor() as i64,
            (p[1] / cell_m).floor() as i64,
        )
    }

    /// The indices of every object within one cell of `p`'s, which holds every object
    /// within the radius of `p`, and more.
    fn around(&self, p: [f32; 3]) -> impl Iterator<Item = usize> + '_ {
        let (cx, cy) = Self::cell(p, self.cell_m);
        (-1..=1_i64)
            .flat_map(move |dx| (-1..=1_i64).map(move |dy| (dx, dy)))
            .filter_map(move |(dx, dy)| {
                (self.cells).get(&(cx.saturating_add(dx), cy.saturating_add(dy)))
            })
            .flatten()
            .copied()
    }
}

pub fn planar(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::{prop_oneof, Just};
    use sfco_shared::graph::PerceivedObject;

    fn cand(id: &str, x: f32, y: f32) -> Candidate {
        Candidate {
            id: id.into(),
            position_m: [x, y, 0.0],
            dist_m: (x * x + y * y).sqrt(),
            bearing_rad: y.atan2(x),
            elevation_rad: 0.0,
            view_labels: vec![],
            free_m: 0.0,
            scene: None,
        }
    }

    fn obj(label: &str, x: f32, y: f32) -> PerceivedObject {
        PerceivedObject {
            label: label.into(),
            score: 1.0,
            position_m: [x, y, 0.0],
            dist_m: (x * x + y * y).sqrt(),
            bearing_rad: y.atan2(x),
            elevation_rad: 0.0,
            last_seen: 0,
        }
    }

    proptest::proptest! {
        /// The grid finds exactly the objects a scan of all of them finds within the
        /// radius, wherever the point and whatever the radius.
        #[test]
        fn the_grid_finds_what_a_scan_finds(
            points in proptest::collection::vec((-60.0f32..60.0, -60.0f32..60.0), 0..200),
            at in (-60.0f32..60.0, -60.0f32..60.0),
            radius_m in prop_oneof![Just(1.0f32), 0.01f32..8.0, Just(0.0), Just(f32::NAN)],
        ) {
            let objects: Vec<MapObject> = (points.iter())
                .map(|&(x, y)| MapObject { label: "o".into(), position_m: [x, y, 0.0] })
                .collect();
            let p = [at.0, at.1, 0.0];
            let within = |k: &usize| planar(objects[*k].position_m, p) <= radius_m;
            let mut found: Vec<usize> = Grid::of(&objects, radius_m).around(p).filter(within).collect();
            found.sort_unstable();
            let scan: Vec<usize> = (0..objects.len()).filter(within).collect();
            proptest::prop_assert_eq!(found, scan);
        }
    }

    fn graph(objects: Vec<PerceivedObject>) -> PerceivedGraph {
        PerceivedGraph { step: 0, objects }
    }

    #[test]
    fn dead_reckoning_places_a_turned_observation_in_the_first_frame() {
        let mut m = TopoMap::new();
        // Start at a; b is 2 m to the left. Move there (now facing +y of the first frame).
        let b = cand("b", 0.0, 2.0);
        m.observe("a", &graph(vec![]), std::slice::from_ref(&b));
        m.moved(&b);
        // At b, an object 1 m ahead is at (0, 3) in the first frame.
        m.observe(
            "b",
            &graph(vec![obj("sofa", 1.0, 0.0)]),
            &[cand("a", -2.0, 0.0)],
        );
        let sofa = m.nearest_object("sofa").unwrap().position_m;
        assert!(planar(sofa, [0.0, 3.0, 0.0]) < 1e-5, "{sofa:?}");
        let (p, yaw) = m.pose();
        assert!(planar(p, [0.0, 2.0, 0.0]) < 1e-5);
        assert!((yaw - std::f32::consts::FRAC_PI_2).abs() < 1e-5);
        // Back at a, the pose snaps to where a was first placed.
        m.moved(&cand("a", -2.0, 0.0));
        m.observe("a", &graph(vec![]), &[]);
        assert!(planar(m.pose().0, [0.0; 3]) < 1e-5);
        // The same object seen again is not stored twice.
        let local = m.to_agent(sofa);
        assert!(planar(local, [-3.0, 0.0, 0.0]) < 1e-5, "{local:?}");
        m.observe("a", &graph(vec![obj("sofa", local[0], local[1])]), &[]);
        assert_eq!(m.objects().len(), 1, "{:?}", m.objects());
    }

    #[test]
    fn a_waypoint_keeps_the_latest_caption_of_the_view_towards_it() {
        let mut m = TopoMap::new();
        let mut b = cand("b", 2.0, 0.0);
        b.scene = Some("a hallway with a door".into());
        m.observe("a", &graph(vec![]), &[b.clone(), cand("c", 0.0, 2.0)]);
        let scene = |m: &TopoMap, id: &str| {
            let w = m.world(8, 8, 8, 1.0);
            (w.visited.iter().chain(&w.frontier))
                .find(|w| w.id == id)
                .and_then(|w| w.scene.clone())
        };
        assert_eq!(scene(&m, "b").as_deref(), Some("a hallway with a door"));
        // Uncaptioned: nothing, not an empty text.
        assert_eq!(scene(&m, "c"), None);
        // Seen again without a caption, it keeps the last one; with one, it takes it.
        m.observe("a", &graph(vec![]), &[cand("b", 2.0, 0.0)]);
        assert_eq!(scene(&m, "b").as_deref(), Some("a hallway with a door"));
        b.scene = Some("a kitchen with a stove".into());
        m.observe("a", &graph(vec![]), &[b]);
        assert_eq!(scene(&m, "b").as_deref(), Some("a kitchen with a stove"));
    }

    #[test]
    fn frontiers_are_reached_through_visited_waypoints() {
        let mut m = TopoMap::new();
        // a -- b (visited) -- c (frontier, next to a sink); a -- d (frontier, nothing).
        let b = cand("b", 2.0, 0.0);
        m.observe("a", &graph(vec![]), &[b.clone(), cand("d", 0.0, -2.0)]);
        m.moved(&b);
        m.observe(
            "b",
            &graph(vec![obj("sink", 2.0, 0.5)]),
            &[cand("a", -2.0, 0.0), cand("c", 2.0, 0.0)],
        );
        // Back at a: the way to c goes through b.
        m.moved(&cand("a", -2.0, 0.0));
        m.observe(
            "a",
            &graph(vec![]),
            &[cand("b", 2.0, 0.0), cand("d", 0.0, -2.0)],
        );
        // c is reached through b (2 m + 2 m), d directly (2 m).
        let f: Vec<_> = (m.frontiers().into_iter())
            .map(|f| (f.id, f.first_hop, f.path_m))
            .collect();
        let f: Vec<_> = f
            .iter()
            .map(|(i, h, d)| (i.as_str(), h.as_str(), *d))
            .collect();
        assert_eq!(f, [("d", "d", 2.0), ("c", "b", 4.0)]);
        let sink = m.nearest_object("sink").unwrap().position_m;
        // Towards the sink: first hop b.
        assert_eq!(m.hop_towards(sink, 0.0).as_deref(), Some("b"));
    }

    #[test]
    fn memory_is_bounded() {
        let mut m = TopoMap::new();
        let objs: Vec<_> = (0..MAX_OBJECTS + 10)
            .map(|i| obj("chair", i as f32, 0.0))
            .collect();
        m.observe("a", &graph(objs), &[]);
        assert_eq!(m.objects().len(), MAX_OBJECTS);
    }
}
