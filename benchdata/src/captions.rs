//! What a captioner and a second detector say of each view: `captions/<scan>.json`.
//!
//! For each of the 36 discretised views of every included viewpoint (the boxes' own
//! convention: views 0-11 look 30 degrees down, 12-23 horizontal, 24-35 30 degrees up;
//! view `i` has heading `(i % 12) * 30` degrees), a BLIP caption of the whole 640x480 view
//! and DETR detections, each with its COCO class, pixel box, confidence and a caption of
//! its crop. These are model outputs, often wrong, as a robot's own captioner would give.
//!
//! A scan without a captions file has no views (hand-made test graphs); a file that does
//! not parse, or a view whose box or confidence does not parse, is an error naming it.

use crate::{read_json, DataError};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Views per viewpoint: 12 headings in 3 rows.
pub const VIEWS: usize = 36;

/// One DETR detection in one view.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewBox {
    /// COCO class name as DETR gives it (`couch`, `dining table`, `potted plant`).
    pub class: String,
    /// `[x1, y1, x2, y2]` in the view's 640x480 image, pixels.
    pub bbox_px: [f64; 4],
    /// The detector's confidence in `[0, 1]`.
    pub confidence: f32,
    /// A caption of the box's crop.
    pub caption: String,
}

/// What is said of one view.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ViewText {
    /// The captioner's sentence for the whole view.
    pub caption: String,
    pub boxes: Vec<ViewBox>,
}

#[derive(Deserialize)]
struct RawView {
    global_cap: String,
    #[serde(default)]
    dense_cap: Vec<RawBox>,
}

#[derive(Deserialize)]
struct RawBox {
    obj_class: String,
    coordinates: String,
    confidence: String,
    #[serde(default)]
    caption: String,
}

/// `viewpoint -> "0".."35" -> view` as in the file.
type RawScan = BTreeMap<String, BTreeMap<String, RawView>>;

pub fn captions_path(data: &Path, scan: &str) -> PathBuf {
    data.join("captions").join(format!("{scan}.json"))
}

/// Reads `captions/<scan>.json` into `viewpoint -> 36 views` (index = view number). A
/// missing file gives an empty map.
pub fn load_captions(
    data: &Path,
    scan: &str,
) -> Result<BTreeMap<String, Vec<ViewText>>, DataError> {
    let path = captions_path(data, scan);
    if !path.exists() {
        return Ok(BTreeMap::new());
    }
    let raw: RawScan = read_json(&path)?;
    let mut out = BTreeMap::new();
    for (vp, views) in raw {
        let mut list = vec![ViewText::default(); VIEWS];
        for (key, view) in views {
            let invalid = |message: String| DataError::Invalid {
                path: path.clone(),
                message: format!("viewpoint {vp}, view {key}: {message}"),
            };
            let i: usize = key
                .parse()
                .ok()
                .filter(|&i| i < VIEWS)
                .ok_or_else(|| invalid("a view is numbered 0 to 35".into()))?;
            let boxes = view
                .dense_cap
                .into_iter()
                .map(|b| parse_box(b).map_err(|e| invalid(e.to_string())))
                .collect::<Result<Vec<_>, _>>()?;
            list[i] = ViewText {
                caption: view.global_cap,
                boxes,
            };
        }
        out.insert(vp, list);
    }
    Ok(out)
}

/// What is wrong with a box of a view.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
enum BadBox {
    #[error("box {0:?} is not four numbers")]
    NotFourNumbers(String),
    /// Not finite, or a corner after the other.
    #[error("box {0:?} is not x1 y1 x2 y2")]
    NotCorners(String),
    #[error("confidence {0:?} is not in [0, 1]")]
    Confidence(String),
}

fn parse_box(b: RawBox) -> Result<ViewBox, BadBox> {
    let c: Vec<f64> = b
        .coordinates
        .split_whitespace()
        .map(str::parse)
        .collect::<Result<_, _>>()
        .map_err(|_| BadBox::NotFourNumbers(b.coordinates.clone()))?;
    let bbox_px: [f64; 4] = c
        .try_into()
        .map_err(|_| BadBox::NotFourNumbers(b.coordinates.clone()))?;
    if bbox_px.iter().any(|v| !v.is_finite()) || bbox_px[2] < bbox_px[0] || bbox_px[3] < bbox_px[1]
    {
        return Err(BadBox::NotCorners(b.coordinates));
    }
    let confidence: f32 = b
        .confidence
        .trim()
        .parse()
        .ok()
        .filter(|c: &f32| (0.0..=1.0).contains(c))
        .ok_or_else(|| BadBox::Confidence(b.confidence.clone()))?;
    Ok(ViewBox {
        class: b.obj_class,
        bbox_px,
        confidence,
        caption: b.caption,
    })
}

/// The view (0..35) an agent looks through towards absolute simulator heading
/// `heading_rad` at elevation `elevation_rad`: the view of nearest heading, in the row
/// nearest the elevation (rows at -30, 0 and +30 degrees).
pub fn view_towards(heading_rad: f64, elevation_rad: f64) -> usize {
    let step = 30f64.to_radians();
    let col = (heading_rad / step).round().rem_euclid(12.0) as usize;
    let row = ((elevation_rad / step).round().clamp(-1.0, 1.0) + 1.0) as usize;
    row * 12 + col
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn views_are_chosen_by_nearest_heading_and_row() {
        let deg = |d: f64| d.to_radians();
        assert_eq!(view_towards(0.0, 0.0), 12);
        assert_eq!(view_towards(deg(44.0), 0.0), 13);
        assert_eq!(view_towards(deg(46.0), 0.0), 14);
        assert_eq!(view_towards(deg(350.0), 0.0), 12);
        assert_eq!(view_towards(deg(-100.0), 0.0), 12 + 9);
        // Stairs: a candidate 20 degrees down is seen in the lower row, 10 degrees is not.
        assert_eq!(view_towards(0.0, deg(-20.0)), 0);
        assert_eq!(view_towards(0.0, deg(-10.0)), 12);
        assert_eq!(view_towards(deg(90.0), deg(25.0)), 24 + 3);
        assert_eq!(view_towards(0.0, deg(-80.0)), 0);
    }

    #[test]
    fn bad_boxes_are_named() {
        let raw = |coords: &str, conf: &str| RawBox {
            obj_class: "bed".into(),
            coordinates: coords.into(),
            confidence: conf.into(),
            caption: String::new(),
        };
        let b = parse_box(raw("10 20 30 40", "0.5")).expect("parses");
        assert_eq!(b.bbox_px, [10.0, 20.0, 30.0, 40.0]);
        assert_eq!(b.confidence, 0.5);
        let e = parse_box(raw("10 20 30", "0.5")).unwrap_err();
        assert_eq!(e, BadBox::NotFourNumbers("10 20 30".into()));
        assert_eq!(e.to_string(), "box \"10 20 30\" is not four numbers");
        let e = parse_box(raw("30 20 10 40", "0.5")).unwrap_err();
        assert_eq!(e, BadBox::NotCorners("30 20 10 40".into()));
        assert!(e.to_string().contains("x1 y1 x2 y2"), "{e}");
        let e = parse_box(raw("10 20 30 40", "1.5")).unwrap_err();
        assert_eq!(e, BadBox::Confidence("1.5".into()));
        assert_eq!(e.to_string(), "confidence \"1.5\" is not in [0, 1]");
        let e = parse_box(raw("10 20 30 nan", "0.5")).unwrap_err();
        assert_eq!(e, BadBox::NotCorners("10 20 30 nan".into()));
    }

    #[test]
    fn a_real_scan_has_36_views_at_every_included_viewpoint() {
        let Ok(data) = crate::resolve_data_dir(None) else {
            panic!("the benchmark data is needed (SFCO_DATA or ../shared/data)");
        };
        let views = load_captions(&data, "17DRP5sb8fy").expect("loads");
        let conn = crate::connectivity::load_connectivity(&data, "17DRP5sb8fy").expect("loads");
        let included = conn.iter().filter(|e| e.included).count();
        assert_eq!(views.len(), included);
        for list in views.values() {
            assert_eq!(list.len(), VIEWS);
            assert!(list.iter().all(|v| !v.caption.is_empty()));
        }
    }
}
