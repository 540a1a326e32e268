//! One Matterport3D scan: its navigation graph with all-pairs shortest-path distances, the
//! REVERIE object boxes seen from each viewpoint, and object positions triangulated from
//! those boxes. Built once per scan (see [`crate::world::World`]) and then read-only.

use crate::config::WorldConfig;
use crate::data::{self, BoxObject, ConnectivityEntry, ScanBoxes};
use crate::error::SimError;
use crate::geom::{self, direction, elevation_of, heading_of, wrap_rad};
use nalgebra::{Matrix3, Vector3};
use sfco_benchdata::captions::{self, ViewText};
use sfco_shared::labels;
use std::cmp::Ordering;
use std::collections::{BTreeMap, BinaryHeap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Width and height of the discretised views the boxes are drawn in, pixels.
pub const IMAGE_W: f64 = 640.0;
pub const IMAGE_H: f64 = 480.0;
/// Vertical field of view of those views, degrees.
pub const VFOV_DEG: f64 = 60.0;

/// One object as annotated from one viewpoint: the ray towards its box centre.
#[derive(Debug, Clone, PartialEq)]
pub struct Sighting {
    pub object_id: String,
    /// Simulator heading of the ray (clockwise from `+y`), radians.
    pub heading_rad: f64,
    /// Elevation of the ray, radians, up positive.
    pub elevation_rad: f64,
    /// The view (0..35) the ray was taken from: the one whose box centre is nearest the
    /// image centre (the least truncated box).
    pub view_index: u32,
}

/// An object of the scan with its triangulated position.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneObject {
    pub id: String,
    /// Raw Matterport label (`kitchen#cabinet`).
    pub raw_name: String,
    /// [`labels::normalize`]d label.
    pub label: String,
    /// World position, metres.
    pub position_m: [f64; 3],
    /// True when the position is the least-squares intersection of several rays; false
    /// when it is the fixed-range fallback.
    pub triangulated: bool,
    /// Viewpoints (indices) whose boxes list the object, ascending: the REVERIE goal set.
    pub seen_from: Vec<usize>,
}

/// A navigable neighbour as seen from an agent at a viewpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavCandidate {
    /// Viewpoint index of the neighbour.
    pub vp: usize,
    /// World-frame offset from the agent's viewpoint, metres.
    pub delta_m: [f64; 3],
    /// Absolute simulator heading towards it (`atan2(dx, dy)`), radians.
    pub heading_rad: f64,
    /// Heading relative to the agent's, simulator convention (clockwise positive),
    /// wrapped to `(-pi, pi]`.
    pub rel_heading_rad: f64,
    /// Elevation towards it, radians (the agent's camera is level).
    pub elevation_rad: f64,
    /// Euclidean distance, metres (the edge weight).
    pub dist_m: f64,
    /// How far the agent sees along the candidate's direction: the farthest
    /// line-of-sight viewpoint within [`FREE_HALF_ANGLE_RAD`] of its heading, metres
    /// (what a depth camera or a laser scan measures there).
    pub free_m: f64,
}

/// Half width of the sector [`NavCandidate::free_m`] looks along.
pub const FREE_HALF_ANGLE_RAD: f64 = std::f64::consts::PI / 6.0;

/// A scan, ready for simulation and scoring.
#[derive(Debug)]
pub struct Scan {
    pub id: String,
    /// Ids of the included viewpoints, in file order.
    pub viewpoints: Vec<String>,
    index: HashMap<String, usize>,
    /// Camera positions, metres.
    pub positions_m: Vec<[f64; 3]>,
    /// Camera heights above the floor, metres.
    pub heights_m: Vec<f64>,
    /// Navigable neighbours with Euclidean edge weights, ascending by index.
    pub neighbours: Vec<Vec<(usize, f64)>>,
    /// Line-of-sight viewpoints (`visible`), ascending.
    pub line_of_sight: Vec<Vec<usize>>,
    /// All-pairs shortest-path distances, row-major `n x n`; infinite when unreachable.
    dist_m: Vec<f64>,
    /// Objects annotated at each viewpoint, ascending by object id.
    pub sightings: Vec<Vec<Sighting>>,
    /// Every annotated object of the scan.
    pub objects: BTreeMap<String, SceneObject>,
    /// What the captioner and DETR say of each of the 36 views of each viewpoint
    /// ([`sfco_benchdata::captions`]), read on first use by [`Scan::views`]: only a run
    /// with the describer or DETR reads `captions/<scan>.json`.
    views: OnceLock<Vec<Vec<ViewText>>>,
    /// What each view names ([`Scan::view_names`]), per viewpoint, made on first use.
    view_names: Vec<OnceLock<Vec<ViewNames>>>,
    /// Where the captions are read from (`None`: a scan built from parts has none).
    data_dir: Option<PathBuf>,
}

/// What one view names ([`Scan::view_names`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ViewNames {
    /// The phrases of the view's caption.
    pub caption: std::collections::BTreeSet<String>,
    /// Per DETR box: its confidence, and its class with the phrases of its caption.
    pub boxes: Vec<(f32, std::collections::BTreeSet<String>)>,
}

impl ViewNames {
    fn of(view: &ViewText) -> ViewNames {
        ViewNames {
            caption: phrases(&view.caption),
            boxes: (view.boxes.iter())
                .map(|b| {
                    let mut names = phrases(&b.caption);
                    names.insert(labels::normalize(&b.class));
                    (b.confidence, names)
                })
                .collect(),
        }
    }

    /// Whether the view names `label` (normalised), counting boxes of at least
    /// `min_confidence`.
    pub fn names(&self, label: &str, min_confidence: f32) -> bool {
        self.caption.contains(label)
            || (self.boxes.iter()).any(|(c, n)| *c >= min_confidence && n.contains(label))
    }
}

/// The normalised phrases of one to three consecutive words of `text`.
fn phrases(text: &str) -> std::collections::BTreeSet<String> {
    let words: Vec<&str> = text
        .split(|c: char| !c.is_alphabetic())
        .filter(|w| !w.is_empty())
        .collect();
    let mut out = std::collections::BTreeSet::new();
    for n in 1..=3 {
        for w in words.windows(n) {
            let p = labels::normalize(&w.join(" "));
            if !p.is_empty() {
                out.insert(p);
            }
        }
    }
    out
}

impl Scan {
    /// Reads `mp3d/connectivity/<id>_connectivity.json` and `reverie/bbox/<id>.json`.
    pub fn load(data_dir: &Path, id: &str, cfg: &WorldConfig) -> Result<Scan, SimError> {
        if id.is_empty() || !id.chars().all(|c| c.is_ascii_alphanumeric()) {
            return Err(SimError::BadScan {
                scan: id.to_owned(),
                message: "a scan id is ASCII letters and digits".into(),
            });
        }
        let entries = data::load_connectivity(data_dir, id)?;
        let boxes = data::load_boxes(data_dir, id)?;
        let mut scan = Scan::from_parts(id, &entries, &boxes, cfg)?;
        scan.data_dir = Some(data_dir.to_path_buf());
        Ok(scan)
    }

    /// The views of every viewpoint (index = viewpoint index; empty for a viewpoint
    /// without captions), reading `captions/<scan>.json` the first time.
    pub fn views(&self) -> Result<&[Vec<ViewText>], SimError> {
        if let Some(v) = self.views.get() {
            return Ok(v);
        }
        let mut read = match &self.data_dir {
            Some(dir) => captions::load_captions(dir, &self.id)?,
            None => BTreeMap::new(),
        };
        let list = (self.viewpoints.iter())
            .map(|vp| read.remove(vp).unwrap_or_default())
            .collect();
        Ok(self.views.get_or_init(|| list))
    }

    /// A scan built from parts with these views (index = viewpoint index), instead of
    /// none: hand-made scans of tests, whose robot captions or runs DETR.
    pub fn with_views(self, views: Vec<Vec<ViewText>>) -> Scan {
        let _ = self.views.set(views);
        self
    }

    /// What the 36 views at `at` name (empty until [`Scan::views`] has read them): the
    /// normalised phrases of one to three words of each view's caption, and per DETR box
    /// its class and the phrases of its caption, with its confidence.
    pub fn view_names(&self, at: usize) -> &[ViewNames] {
        let Some(cell) = self.view_names.get(at) else {
            return &[];
        };
        if self.views.get().is_none() {
            return &[];
        }
        cell.get_or_init(|| self.views_at(at).iter().map(ViewNames::of).collect())
    }

    /// The views at viewpoint `at`: empty until [`Scan::views`] has read them, or when
    /// it has no captions.
    pub fn views_at(&self, at: usize) -> &[ViewText] {
        (self.views.get())
            .and_then(|v| v.get(at))
            .map_or(&[], Vec::as_slice)
    }

    /// Builds a scan from parsed files (also used by tests with hand-made graphs).
    pub fn from_parts(
        id: &str,
        entries: &[ConnectivityEntry],
        boxes: &ScanBoxes,
        cfg: &WorldConfig,
    ) -> Result<Scan, SimError> {
        let bad = |message: String| SimError::BadScan {
            scan: id.to_owned(),
            message,
        };
        let n_all = entries.len();
        // Map file index -> included index.
        let mut included = vec![None; n_all];
        let mut viewpoints = Vec::new();
        let mut index = HashMap::new();
        let mut positions_m = Vec::new();
        let mut heights_m = Vec::new();
        for (i, e) in entries.iter().enumerate() {
            if e.pose.len() != 16 || e.unobstructed.len() != n_all || e.visible.len() != n_all {
                return Err(bad(format!("entry {i} ({}) has a bad shape", e.image_id)));
            }
            if !e.included {
                continue;
            }
            let p = [e.pose[3], e.pose[7], e.pose[11]];
            if p.iter().any(|v| !v.is_finite()) {
                return Err(bad(format!(
                    "viewpoint {} has a non-finite pose",
                    e.image_id
                )));
            }
            if index.insert(e.image_id.clone(), viewpoints.len()).is_some() {
                return Err(bad(format!("viewpoint {} appears twice", e.image_id)));
            }
            included[i] = Some(viewpoints.len());
            viewpoints.push(e.image_id.clone());
            positions_m.push(p);
            heights_m.push(e.height);
        }
        let n = viewpoints.len();
        // Undirected edges: an edge listed in either direction counts (as networkx does).
        let mut adj = vec![Vec::new(); n];
        let mut los = vec![Vec::new(); n];
        for (i, e) in entries.iter().enumerate() {
            let Some(a) = included[i] else { continue };
            for (j, (&unob, &vis)) in e.unobstructed.iter().zip(&e.visible).enumerate() {
                let Some(b) = included[j] else { continue };
                if a == b {
                    continue;
                }
                if unob {
                    adj[a].push(b);
                    adj[b].push(a);
                }
                if vis {
                    los[a].push(b);
                }
            }
        }
        let neighbours: Vec<Vec<(usize, f64)>> = adj
            .into_iter()
            .enumerate()
            .map(|(a, mut list)| {
                list.sort_unstable();
                list.dedup();
                list.into_iter()
                    .map(|b| (b, geom::dist(positions_m[a], positions_m[b])))
                    .collect()
            })
            .collect();
        for l in &mut los {
            l.sort_unstable();
            l.dedup();
        }
        let dist_m = all_pairs(&neighbours);

        // Sightings from the boxes; a viewpoint not in the graph is skipped.
        let mut sightings = vec![Vec::new(); n];
        let mut names: BTreeMap<String, String> = BTreeMap::new();
        let mut rays: BTreeMap<String, Vec<(usize, [f64; 3])>> = BTreeMap::new();
        for (vp, objects) in boxes {
            let Some(&v) = index.get(vp) else { continue };
            for (obj_id, obj) in objects {
                let Some(s) = sighting(obj_id, obj) else {
                    continue;
                };
                names
                    .entry(obj_id.clone())
                    .or_insert_with(|| obj.name.clone());
                rays.entry(obj_id.clone())
                    .or_default()
                    .push((v, direction(s.heading_rad, s.elevation_rad)));
                sightings[v].push(s);
            }
        }
        for list in &mut sightings {
            list.sort_by(|a, b| a.object_id.cmp(&b.object_id));
        }
        let mut objects = BTreeMap::new();
        for (obj_id, mut obj_rays) in rays {
            obj_rays.sort_by_key(|r| r.0);
            let (position_m, triangulated) = triangulate(&positions_m, &obj_rays, cfg);
            let raw_name = names.remove(&obj_id).unwrap_or_default();
            objects.insert(
                obj_id.clone(),
                SceneObject {
                    label: labels::normalize(&raw_name),
                    raw_name,
                    position_m,
                    triangulated,
                    seen_from: obj_rays.iter().map(|r| r.0).collect(),
                    id: obj_id,
                },
            );
        }
        Ok(Scan {
            id: id.to_owned(),
            viewpoints,
            index,
            positions_m,
            heights_m,
            neighbours,
            line_of_sight: los,
            dist_m,
            sightings,
            objects,
            views: OnceLock::new(),
            view_names: (0..n).map(|_| OnceLock::new()).collect(),
            data_dir: None,
        })
    }

    pub fn len(&self) -> usize {
        self.viewpoints.len()
    }

    pub fn is_empty(&self) -> bool {
        self.viewpoints.is_empty()
    }

    pub fn index_of(&self, viewpoint: &str) -> Option<usize> {
        self.index.get(viewpoint).copied()
    }

    /// The index of a viewpoint, or a typed error naming it.
    pub fn require(&self, viewpoint: &str) -> Result<usize, SimError> {
        self.index_of(viewpoint)
            .ok_or_else(|| SimError::UnknownViewpoint {
                scan: self.id.clone(),
                viewpoint: viewpoint.to_owned(),
            })
    }

    /// Shortest-path distance between two viewpoint indices, metres (infinite when
    /// unreachable).
    pub fn dist_m(&self, a: usize, b: usize) -> f64 {
        self.dist_m[a * self.len() + b]
    }

    /// Shortest-path distance between two viewpoint ids.
    pub fn dist_between_m(&self, a: &str, b: &str) -> Result<f64, SimError> {
        Ok(self.dist_m(self.require(a)?, self.require(b)?))
    }

    pub fn is_neighbour(&self, a: usize, b: usize) -> bool {
        self.neighbours[a].binary_search_by_key(&b, |e| e.0).is_ok()
    }

    /// The navigable neighbours of `at` relative to an agent facing `heading_rad`
    /// (simulator convention), ascending by viewpoint index.
    pub fn candidates(&self, at: usize, heading_rad: f64) -> Vec<NavCandidate> {
        self.neighbours[at]
            .iter()
            .map(|&(vp, dist_m)| {
                let delta_m = geom::sub(self.positions_m[vp], self.positions_m[at]);
                let heading = heading_of(delta_m);
                NavCandidate {
                    vp,
                    delta_m,
                    heading_rad: heading,
                    rel_heading_rad: wrap_rad(heading - heading_rad),
                    elevation_rad: elevation_of(delta_m),
                    dist_m,
                    free_m: self.free_m(at, heading),
                }
            })
            .collect()
    }

    /// How far the agent at `at` sees along the absolute `heading`: the farthest
    /// line-of-sight viewpoint within [`FREE_HALF_ANGLE_RAD`] of it, metres (0: none).
    pub fn free_m(&self, at: usize, heading: f64) -> f64 {
        (self.line_of_sight[at].iter())
            .map(|&v| geom::sub(self.positions_m[v], self.positions_m[at]))
            .filter(|d| wrap_rad(heading_of(*d) - heading).abs() <= FREE_HALF_ANGLE_RAD)
            .map(|d| d[0].hypot(d[1]))
            .fold(0.0, f64::max)
    }

    /// True when the boxes of viewpoint `vp` list `object_id` (with at least one view):
    /// the official REVERIE success test.
    pub fn sees(&self, vp: usize, object_id: &str) -> bool {
        self.sightings[vp]
            .binary_search_by(|s| s.object_id.as_str().cmp(object_id))
            .is_ok()
    }

    /// Viewpoints whose boxes list `object_id`, ascending (empty for unknown objects).
    pub fn goal_viewpoints(&self, object_id: &str) -> &[usize] {
        self.objects
            .get(object_id)
            .map(|o| o.seen_from.as_slice())
            .unwrap_or(&[])
    }
}

/// The ray from a viewpoint to an object's box: the view whose box centre is nearest the
/// image centre, then the pinhole model of a 640x480 image with a 60-degree vertical field
/// of view, pitched by the view's row (-30, 0, +30 degrees) and turned by its column
/// (`(i % 12) * 30` degrees).
/// Focal length of the discretised views' pinhole, pixels.
pub fn focal_px() -> f64 {
    (IMAGE_H / 2.0) / (VFOV_DEG.to_radians() / 2.0).tan()
}

/// World-frame direction (not normalised) of the ray through a pixel of view `view`
/// (0..35), given as its offset from the image centre: `right_px` to the right, `up_px`
/// up.
pub fn pixel_ray(view: u32, right_px: f64, up_px: f64) -> [f64; 3] {
    let view_heading = f64::from(view % 12) * 30f64.to_radians();
    let view_elevation = (f64::from(view / 12) - 1.0) * 30f64.to_radians();
    let (sh, ch) = view_heading.sin_cos();
    let (se, ce) = view_elevation.sin_cos();
    let forward = [sh * ce, ch * ce, se];
    let right = [ch, -sh, 0.0];
    let up = [-sh * se, -ch * se, ce];
    let (r, u) = (right_px / focal_px(), up_px / focal_px());
    [
        forward[0] + r * right[0] + u * up[0],
        forward[1] + r * right[1] + u * up[1],
        forward[2] + r * right[2] + u * up[2],
    ]
}

fn sighting(object_id: &str, obj: &BoxObject) -> Option<Sighting> {
    let (view, bbox) = obj
        .visible_pos
        .iter()
        .zip(&obj.bbox2d)
        .map(|(&v, b)| {
            let cx = b[0] + b[2] / 2.0 - IMAGE_W / 2.0;
            let cy = b[1] + b[3] / 2.0 - IMAGE_H / 2.0;
            (v, b, cx * cx + cy * cy)
        })
        .min_by(|a, b| a.2.total_cmp(&b.2).then(a.0.cmp(&b.0)))
        .map(|(v, b, _)| (v, b))?;
    let right_px = bbox[0] + bbox[2] / 2.0 - IMAGE_W / 2.0;
    let up_px = IMAGE_H / 2.0 - (bbox[1] + bbox[3] / 2.0);
    let d = pixel_ray(view, right_px, up_px);
    Some(Sighting {
        object_id: object_id.to_owned(),
        heading_rad: heading_of(d),
        elevation_rad: elevation_of(d),
        view_index: view,
    })
}

/// Least-squares intersection of the rays `(origin, unit direction)` of the viewpoints
/// that see one object: minimises the sum of squared distances to the lines,
/// `sum (I - d d^T) x = sum (I - d d^T) p` (solved with nalgebra). The solution is kept
/// when the system is well conditioned and the point lies in front of every ray;
/// otherwise (and for a single ray) the estimate is the mean of the points at
/// `fallback_range_m` along each ray. Because REVERIE annotates an object only from
/// viewpoints within about 3 m of it, the estimate is finally projected onto the
/// intersection of the balls of radius `max_sight_m` around those viewpoints
/// (alternating projections). Returns the position and whether the least-squares point
/// was used as is.
fn triangulate(
    positions_m: &[[f64; 3]],
    rays: &[(usize, [f64; 3])],
    cfg: &WorldConfig,
) -> ([f64; 3], bool) {
    let (x, least_squares) = match least_squares(positions_m, rays) {
        Some(x) => (x, true),
        None => {
            let mut sum = [0.0; 3];
            for &(v, d) in rays {
                for k in 0..3 {
                    sum[k] += positions_m[v][k] + cfg.fallback_range_m * d[k];
                }
            }
            let n = rays.len().max(1) as f64;
            ([sum[0] / n, sum[1] / n, sum[2] / n], false)
        }
    };
    let centres: Vec<[f64; 3]> = rays.iter().map(|r| positions_m[r.0]).collect();
    let (y, moved) = project_into_balls(x, &centres, cfg.max_sight_m);
    (y, least_squares && !moved)
}

fn least_squares(positions_m: &[[f64; 3]], rays: &[(usize, [f64; 3])]) -> Option<[f64; 3]> {
    if rays.len() < 2 {
        return None;
    }
    let mut a = Matrix3::<f64>::zeros();
    let mut b = Vector3::<f64>::zeros();
    for &(v, d) in rays {
        let d = Vector3::new(d[0], d[1], d[2]);
        let p = positions_m[v];
        let m = Matrix3::identity() - d * d.transpose();
        a += m;
        b += m * Vector3::new(p[0], p[1], p[2]);
    }
    // Near-parallel rays leave one direction unconstrained.
    if a.symmetric_eigenvalues().min() < 1e-3 * rays.len() as f64 {
        return None;
    }
    let x = a.cholesky()?.solve(&b);
    let x = [x[0], x[1], x[2]];
    let in_front = rays.iter().all(|&(v, d)| {
        let off = geom::sub(x, positions_m[v]);
        off[0] * d[0] + off[1] * d[1] + off[2] * d[2] > 0.0
    });
    in_front.then_some(x)
}

/// Moves `x` into the intersection of the balls `|x - c| <= r` by alternating
/// projections (a no-op when it already is inside); returns the point and whether it
/// moved. When the balls do not intersect, the result is the last iterate.
fn project_into_balls(mut x: [f64; 3], centres: &[[f64; 3]], r: f64) -> ([f64; 3], bool) {
    let inside = |x: [f64; 3]| centres.iter().all(|&c| geom::dist(x, c) <= r);
    if inside(x) {
        return (x, false);
    }
    // Aim slightly inside so that the final point satisfies every ball exactly.
    let r_in = r * (1.0 - 1e-9);
    for _ in 0..1000 {
        for &c in centres {
            let off = geom::sub(x, c);
            let d = geom::norm(off);
            if d > r_in {
                let s = r_in / d;
                x = [c[0] + off[0] * s, c[1] + off[1] * s, c[2] + off[2] * s];
            }
        }
        if inside(x) {
            break;
        }
    }
    (x, true)
}

/// Total order on distances for the heap (smallest first).
#[derive(PartialEq)]
struct Entry(f64, usize);
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

/// Dijkstra from every node (distances accumulate along the path from the source, as in
/// networkx), row-major.
fn all_pairs(neighbours: &[Vec<(usize, f64)>]) -> Vec<f64> {
    let n = neighbours.len();
    let mut out = vec![f64::INFINITY; n * n];
    let mut heap = BinaryHeap::new();
    for s in 0..n {
        let row = &mut out[s * n..(s + 1) * n];
        row[s] = 0.0;
        heap.clear();
        heap.push(Entry(0.0, s));
        while let Some(Entry(d, u)) = heap.pop() {
            if d > row[u] {
                continue;
            }
            for &(v, w) in &neighbours[u] {
                let nd = d + w;
                if nd < row[v] {
                    row[v] = nd;
                    heap.push(Entry(nd, v));
                }
            }
        }
    }
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A connectivity entry at `pos` with edges to `edges` (indices into `n` entries).
    pub(crate) fn entry(id: &str, pos: [f64; 3], n: usize, edges: &[usize]) -> ConnectivityEntry {
        let mut pose = vec![0.0; 16];
        pose[3] = pos[0];
        pose[7] = pos[1];
        pose[11] = pos[2];
        let mut unobstructed = vec![false; n];
        for &e in edges {
            unobstructed[e] = true;
        }
        ConnectivityEntry {
            image_id: id.to_owned(),
            pose,
            included: true,
            unobstructed: unobstructed.clone(),
            visible: unobstructed,
            height: 1.5,
        }
    }

    #[test]
    fn free_space_is_the_farthest_viewpoint_in_sight_within_the_sector() {
        // From a: b 1 m north and d 3 m east are navigable; c 6 m north and g (6, 6),
        // 45 degrees off both, are only in sight.
        let mut e = vec![
            entry("a", [0.0, 0.0, 0.0], 5, &[1, 3]),
            entry("b", [0.0, 1.0, 0.0], 5, &[0]),
            entry("c", [0.0, 6.0, 0.0], 5, &[]),
            entry("d", [3.0, 0.0, 0.0], 5, &[0]),
            entry("g", [6.0, 6.0, 0.0], 5, &[]),
        ];
        e[0].visible = vec![false, true, true, true, true];
        let s = Scan::from_parts("t", &e, &ScanBoxes::new(), &WorldConfig::default()).unwrap();
        let cands = s.candidates(0, 0.0);
        let free = |vp: usize| cands.iter().find(|c| c.vp == vp).unwrap().free_m;
        assert_eq!(cands.len(), 2);
        assert!((free(1) - 6.0).abs() < 1e-9, "north sees c: {}", free(1));
        assert!(
            (free(3) - 3.0).abs() < 1e-9,
            "east sees d only: {}",
            free(3)
        );
        // Nothing in sight that way: no free space known.
        assert_eq!(s.free_m(0, std::f64::consts::PI), 0.0);
    }

    #[test]
    fn dijkstra_on_a_hand_made_graph() {
        // a - b - c in a line (1 m, 2 m), plus a long a - c edge (5 m) and an excluded d.
        let mut e = vec![
            entry("a", [0.0, 0.0, 0.0], 4, &[1, 2, 3]),
            entry("b", [1.0, 0.0, 0.0], 4, &[0, 2]),
            entry("c", [3.0, 4.0, 0.0], 4, &[1, 0]),
            entry("d", [9.0, 9.0, 0.0], 4, &[0]),
        ];
        e[3].included = false;
        let s = Scan::from_parts("t", &e, &ScanBoxes::new(), &WorldConfig::default()).unwrap();
        assert_eq!(s.len(), 3);
        let (a, b, c) = (0, 1, 2);
        assert!((s.dist_m(a, b) - 1.0).abs() < 1e-12);
        // b - c = hypot(2, 4); a - c direct = 5 > 1 + hypot(2, 4) = 5.47? No: direct wins.
        assert!((s.dist_m(a, c) - 5.0).abs() < 1e-12);
        assert!((s.dist_m(b, c) - 20f64.sqrt()).abs() < 1e-12);
        assert!(s.is_neighbour(a, c) && !s.neighbours[a].iter().any(|e| e.0 == 3));
    }
}
