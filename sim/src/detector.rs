//! The detector model: what an agent at a viewpoint "sees", from the REVERIE boxes.
//!
//! - Objects annotated at the agent's viewpoint come with the bearing of their box centre
//!   (view heading plus the centre's offset through the 60-degree pinhole) and a distance
//!   estimate from the triangulated position (the fixed fallback range for objects seen
//!   from one viewpoint).
//! - With `line_of_sight = "all"`, objects annotated at line-of-sight (`visible`)
//!   viewpoints whose triangulated position lies within `range_m` are added, bearing and
//!   distance from that position; with `"seen"`, only those that one of the robot's own
//!   views towards them names (caption, DETR class or box caption); with `"off"`, none
//!   ([`LineOfSight`]).
//! - With `source = "detr"` or `"both"`, DETR's boxes of `captions/<scan>.json` at the
//!   agent's viewpoint (see [`detr`]): bearing from the box centre, range from the box's
//!   bottom edge on the floor below the camera, score the detector's confidence.
//! - Then the field of view, dropout and position noise of [`DetectorConfig`] apply, with
//!   the caller's random generator (nothing random is drawn when both are zero, so the
//!   default is deterministic).

use crate::config::{DetectorConfig, LineOfSight};
use crate::geom::{self, direction, elevation_of, heading_of, wrap_rad};
use crate::scan::{pixel_ray, Scan, IMAGE_H, IMAGE_W};
use rand::Rng;
use sfco_benchdata::captions;
use sfco_shared::labels;
use std::collections::BTreeSet;

/// One detected object, simulator convention.
#[derive(Debug, Clone, PartialEq)]
pub struct SimDetection {
    pub object_id: String,
    /// Normalised label.
    pub label: String,
    /// Absolute simulator heading of the object, radians.
    pub heading_rad: f64,
    pub elevation_rad: f64,
    /// Estimated distance, metres.
    pub dist_m: f64,
    /// Estimated world-frame offset from the agent's camera, metres.
    pub delta_m: [f64; 3],
    /// True when the boxes of the agent's own viewpoint list it.
    pub direct: bool,
    /// The detector's score in `[0, 1]` (1 for the hand-made REVERIE boxes).
    pub score: f32,
}

/// Detections for an agent at viewpoint `at` facing `heading_rad`, sorted by distance
/// then object id.
pub fn detect<R: Rng + ?Sized>(
    scan: &Scan,
    at: usize,
    heading_rad: f64,
    cfg: &DetectorConfig,
    rng: &mut R,
) -> Vec<SimDetection> {
    let mut out = Vec::new();
    if cfg.source.reverie() {
        out = reverie(scan, at, cfg);
    }
    if cfg.source.detr() {
        out.extend(detr(scan, at, cfg));
    }
    out.retain(|d| !d.label.is_empty());
    if cfg.fov_deg < 360.0 {
        let half = cfg.fov_deg.to_radians() / 2.0;
        out.retain(|d| wrap_rad(d.heading_rad - heading_rad).abs() <= half);
    }
    if cfg.dropout > 0.0 {
        out.retain(|_| rng.gen::<f64>() >= cfg.dropout);
    }
    if cfg.position_noise_m > 0.0 {
        for d in &mut out {
            for k in 0..3 {
                d.delta_m[k] += cfg.position_noise_m * gaussian(rng);
            }
            d.dist_m = geom::norm(d.delta_m);
            d.heading_rad = heading_of(d.delta_m);
            d.elevation_rad = elevation_of(d.delta_m);
        }
    }
    out.sort_by(|a, b| {
        a.dist_m
            .total_cmp(&b.dist_m)
            .then_with(|| a.object_id.cmp(&b.object_id))
    });
    out
}

/// The REVERIE objects at `at` (and at its line-of-sight viewpoints with `line_of_sight`).
fn reverie(scan: &Scan, at: usize, cfg: &DetectorConfig) -> Vec<SimDetection> {
    let origin = scan.positions_m[at];
    let mut out = Vec::new();
    let mut seen = BTreeSet::new();
    for s in &scan.sightings[at] {
        let Some(obj) = scan.objects.get(&s.object_id) else {
            continue;
        };
        let dist_m = geom::dist(obj.position_m, origin);
        let d = direction(s.heading_rad, s.elevation_rad);
        seen.insert(s.object_id.as_str());
        out.push(SimDetection {
            object_id: s.object_id.clone(),
            label: obj.label.clone(),
            heading_rad: s.heading_rad,
            elevation_rad: s.elevation_rad,
            dist_m,
            delta_m: [d[0] * dist_m, d[1] * dist_m, d[2] * dist_m],
            direct: true,
            score: 1.0,
        });
    }
    if cfg.line_of_sight.borrows() {
        for &v in &scan.line_of_sight[at] {
            for s in &scan.sightings[v] {
                if seen.contains(s.object_id.as_str()) {
                    continue;
                }
                let Some(obj) = scan.objects.get(&s.object_id) else {
                    continue;
                };
                let delta_m = geom::sub(obj.position_m, origin);
                let dist_m = geom::norm(delta_m);
                if dist_m > cfg.range_m {
                    continue;
                }
                let (heading_rad, elevation_rad) = (heading_of(delta_m), elevation_of(delta_m));
                if cfg.line_of_sight == LineOfSight::Seen
                    && !seen_from(scan, at, heading_rad, elevation_rad, &obj.label, cfg)
                {
                    continue;
                }
                seen.insert(s.object_id.as_str());
                out.push(SimDetection {
                    object_id: s.object_id.clone(),
                    label: obj.label.clone(),
                    heading_rad,
                    elevation_rad,
                    dist_m,
                    delta_m,
                    direct: false,
                    score: 1.0,
                });
            }
        }
    }
    out
}

/// Whether a view from `at` that takes in the direction (`heading_rad`, `elevation_rad`)
/// names `label` ([`LineOfSight::Seen`]): the view nearest it and the two beside it in
/// its row, which a 60-degree image overlaps.
fn seen_from(
    scan: &Scan,
    at: usize,
    heading_rad: f64,
    elevation_rad: f64,
    label: &str,
    cfg: &DetectorConfig,
) -> bool {
    let label = labels::normalize(label);
    let views = scan.view_names(at);
    if label.is_empty() || views.is_empty() {
        return false;
    }
    let nearest = captions::view_towards(heading_rad, elevation_rad);
    let (row, col) = (nearest / 12, nearest % 12);
    [col, (col + 1) % 12, (col + 11) % 12].into_iter().any(|c| {
        (views.get(row * 12 + c)).is_some_and(|v| v.names(&label, cfg.detr_min_confidence))
    })
}

/// Angle within which two DETR boxes of one class in overlapping views are one object.
const SAME_OBJECT_RAD: f64 = 15.0 * std::f64::consts::PI / 180.0;

/// A box bottom must look at least this far below the horizon to be ranged on the floor.
const MIN_DEPRESSION_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;

/// DETR's detections at `at`, over its 36 views.
///
/// - Bearing and elevation: the ray through the box centre.
/// - Range: the ray through the middle of the box's bottom edge meets the floor
///   `heights_m[at]` below the camera; the object stands there, at the centre ray's
///   elevation. A bottom edge on or above the horizon (a picture, a tv on a wall) gives no
///   range, and the object gets `detr_unknown_range_m` along the centre ray. A box cut by
///   the image's bottom edge is nearer than that estimate.
/// - The same object seen in two overlapping views (same class, centres within
///   [`SAME_OBJECT_RAD`]) is kept once, from the more confident box.
/// - Objects beyond `range_m` are dropped, like the REVERIE line-of-sight objects.
pub fn detr(scan: &Scan, at: usize, cfg: &DetectorConfig) -> Vec<SimDetection> {
    let views = scan.views_at(at);
    let height = scan.heights_m.get(at).copied().unwrap_or(0.0);
    let mut found: Vec<SimDetection> = Vec::new();
    for (view, text) in views.iter().enumerate() {
        for (k, b) in text.boxes.iter().enumerate() {
            if b.confidence < cfg.detr_min_confidence {
                continue;
            }
            let [x1, y1, x2, y2] = b.bbox_px;
            let right_px = (x1 + x2) / 2.0 - IMAGE_W / 2.0;
            let centre = pixel_ray(view as u32, right_px, IMAGE_H / 2.0 - (y1 + y2) / 2.0);
            let bottom = pixel_ray(view as u32, right_px, IMAGE_H / 2.0 - y2);
            let (heading_rad, elevation_rad) = (heading_of(centre), elevation_of(centre));
            let depression = -elevation_of(bottom);
            let delta_m = if depression > MIN_DEPRESSION_RAD && height > 0.0 {
                let ground_m = height / depression.tan();
                let d = direction(heading_rad, 0.0);
                [
                    d[0] * ground_m,
                    d[1] * ground_m,
                    ground_m * elevation_rad.tan(),
                ]
            } else {
                let d = direction(heading_rad, elevation_rad);
                d.map(|v| v * cfg.detr_unknown_range_m)
            };
            let dist_m = geom::norm(delta_m);
            if dist_m > cfg.range_m.max(cfg.detr_unknown_range_m) {
                continue;
            }
            found.push(SimDetection {
                object_id: format!("detr:{view}:{k}"),
                label: labels::normalize(&b.class),
                heading_rad,
                elevation_rad,
                dist_m,
                delta_m,
                direct: true,
                score: b.confidence,
            });
        }
    }
    // Most confident first (then by id, so ties are deterministic), each kept unless a
    // kept box of its class lies within SAME_OBJECT_RAD.
    found.sort_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then_with(|| a.object_id.cmp(&b.object_id))
    });
    let mut kept: Vec<SimDetection> = Vec::new();
    for d in found {
        let near = |k: &SimDetection| {
            k.label == d.label && geom::angle_between(k.delta_m, d.delta_m) < SAME_OBJECT_RAD
        };
        if !kept.iter().any(near) {
            kept.push(d);
        }
    }
    kept
}

/// A standard normal sample (Box-Muller).
pub(crate) fn gaussian<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    let u1: f64 = rng.gen::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}
