//! The detector model: what an agent at a viewpoint "sees", from the REVERIE boxes.
//!
//! - Objects annotated at the agent's viewpoint come with the bearing of their box centre
//!   (view heading plus the centre's offset through the 60-degree pinhole) and a distance
//!   estimate from the triangulated position (the fixed fallback range for objects seen
//!   from one viewpoint).
//! - With `line_of_sight`, objects annotated at line-of-sight (`visible`) viewpoints whose
//!   triangulated position lies within `range_m` are added, bearing and distance from that
//!   position.
//! - Then the field of view, dropout and position noise of [`DetectorConfig`] apply, with
//!   the caller's random generator (nothing random is drawn when both are zero, so the
//!   default is deterministic).

use crate::config::DetectorConfig;
use crate::geom::{self, direction, elevation_of, heading_of, wrap_rad};
use crate::scan::Scan;
use rand::Rng;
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
        });
    }
    if cfg.line_of_sight {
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
                seen.insert(s.object_id.as_str());
                out.push(SimDetection {
                    object_id: s.object_id.clone(),
                    label: obj.label.clone(),
                    heading_rad: heading_of(delta_m),
                    elevation_rad: elevation_of(delta_m),
                    dist_m,
                    delta_m,
                    direct: false,
                });
            }
        }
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

/// A standard normal sample (Box-Muller).
fn gaussian<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    let u1: f64 = rng.gen::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}
