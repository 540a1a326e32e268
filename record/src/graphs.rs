//! Node layouts for the two graph views, with labels that do not overlap.
//!
//! The viewer draws a labelled graph node as its label, centred on the node's position,
//! in graph units (the text scales with the zoom). So labels stay apart at every zoom,
//! the default one included, when their boxes are apart in graph units. Boxes are
//! estimated from the label length ([`label_box`]) and placed greedily, nearest object
//! first: each goes where it should be (bearing and distance from the agent) or, when
//! that spot is taken, at the nearest free spot of a spiral around it.

use sfco_shared::graph::PerceivedObject;

/// The perceived star graph: each object at its bearing (forward is up), from `RING`
/// graph units away (the nearest, whatever its distance, so that its label clears the
/// agent's) out to `RING_MAX` (the farthest shown), in proportion to distance.
pub const RING: f32 = 55.0;
pub const RING_MAX: f32 = 105.0;
/// What the graph views show, in graph units (half width, half height): the layouts fit
/// in it, so the views neither zoom nor jump from one step to the next.
pub const VIEW_HALF: [f32; 2] = [215.0, 160.0];
/// Estimated width of one label character and height of a label line, graph units.
pub const CHAR_W: f32 = 7.5;
pub const LINE_H: f32 = 18.0;
/// Free space kept around every label box, graph units.
pub const PAD: f32 = 4.0;

/// An axis-aligned box: centre and half sizes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LabelBox {
    pub center: [f32; 2],
    pub half: [f32; 2],
}

impl LabelBox {
    pub fn overlaps(&self, o: &LabelBox) -> bool {
        (self.center[0] - o.center[0]).abs() < self.half[0] + o.half[0]
            && (self.center[1] - o.center[1]).abs() < self.half[1] + o.half[1]
    }
}

/// The box a label takes when centred on `center` (padding included).
pub fn label_box(label: &str, center: [f32; 2]) -> LabelBox {
    let chars = label.chars().count().max(1) as f32;
    LabelBox {
        center,
        half: [
            (chars * CHAR_W + 2.0 * PAD) / 2.0,
            (LINE_H + 2.0 * PAD) / 2.0,
        ],
    }
}

/// Places labels in order, each at its wanted centre or at the nearest free spot around
/// it (a spiral of growing radius); returns the centres. A label never overlaps an
/// earlier one.
pub fn place(wanted: &[([f32; 2], &str)]) -> Vec<[f32; 2]> {
    let mut placed: Vec<LabelBox> = Vec::with_capacity(wanted.len());
    for &(want, label) in wanted {
        let free = |b: &LabelBox| placed.iter().all(|p| !p.overlaps(b));
        let mut at = label_box(label, want);
        if !free(&at) {
            // Rings a line height apart, 24 directions each: the first free spot wins.
            // The ring count bounds the search; beyond it the label goes past every box.
            let found = (1..200).find_map(|ring| {
                let r = ring as f32 * LINE_H * 0.75;
                (0..24).find_map(|k| {
                    let a = k as f32 * std::f32::consts::TAU / 24.0;
                    let c = [want[0] + r * a.cos(), want[1] + r * a.sin()];
                    let b = label_box(label, c);
                    free(&b).then_some(b)
                })
            });
            at = found.unwrap_or_else(|| {
                let top = placed
                    .iter()
                    .map(|p| p.center[1] + p.half[1])
                    .fold(want[1], f32::max);
                label_box(label, [want[0], top + at.half[1] + 1.0])
            });
        }
        placed.push(at);
    }
    placed.into_iter().map(|b| b.center).collect()
}

/// One node of a laid out graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Node {
    pub id: String,
    pub label: String,
    /// The object label this node stands for (None: the agent).
    pub object: Option<String>,
    pub position: [f32; 2],
}

/// `G^p_t` as a star: the agent at the centre, the `max` nearest labels around it (one
/// node per label, at its nearest instance, with the instance count), forward up.
pub fn perceived(step: u32, objects: &[PerceivedObject], max: usize) -> Vec<Node> {
    let mut nearest: Vec<(&PerceivedObject, usize)> = Vec::new();
    let mut sorted: Vec<&PerceivedObject> = objects.iter().collect();
    sorted.sort_by(|a, b| {
        a.dist_m
            .total_cmp(&b.dist_m)
            .then_with(|| a.label.cmp(&b.label))
    });
    for o in sorted {
        match nearest.iter_mut().find(|(n, _)| n.label == o.label) {
            Some((_, count)) => *count += 1,
            None => nearest.push((o, 1)),
        }
    }
    nearest.truncate(max);
    let (near, far) = match (nearest.first(), nearest.last()) {
        (Some((a, _)), Some((b, _))) => (a.dist_m, b.dist_m),
        _ => (0.0, 0.0),
    };
    let agent = format!("t={step}");
    let mut wanted: Vec<([f32; 2], String)> = vec![([0.0, 0.0], agent.clone())];
    for (o, count) in &nearest {
        let label = if *count > 1 {
            format!("{} ×{} {:.1} m", o.label, count, o.dist_m)
        } else {
            format!("{} {:.1} m", o.label, o.dist_m)
        };
        // Agent frame x forward, y left; graph view x right, y down.
        let t = if far > near {
            (o.dist_m - near) / (far - near)
        } else {
            0.0
        };
        let r = RING + (RING_MAX - RING) * t;
        let (s, c) = o.bearing_rad.sin_cos();
        let p = [-s * r, -c * r];
        wanted.push((p, label));
    }
    let refs: Vec<([f32; 2], &str)> = wanted.iter().map(|(p, l)| (*p, l.as_str())).collect();
    let at = place(&refs);
    let mut nodes = vec![Node {
        id: "agent".into(),
        label: agent,
        object: None,
        position: at[0],
    }];
    for (i, ((o, _), (_, label))) in nearest.iter().zip(wanted.iter().skip(1)).enumerate() {
        nodes.push(Node {
            id: format!("{}#{i}", o.label),
            label: label.clone(),
            object: Some(o.label.clone()),
            position: at[i + 1],
        });
    }
    nodes
}

/// The corners of the box around every node's label.
pub fn extent(nodes: &[Node]) -> ([f32; 2], [f32; 2]) {
    let mut lo = [0.0f32; 2];
    let mut hi = [0.0f32; 2];
    for n in nodes {
        let b = label_box(&n.label, n.position);
        for i in 0..2 {
            lo[i] = lo[i].min(b.center[i] - b.half[i]);
            hi[i] = hi[i].max(b.center[i] + b.half[i]);
        }
    }
    (lo, hi)
}

/// An imagined graph: node 0 (the subgoal's object) at the centre, the others on a
/// circle around it, labels apart.
pub fn imagined(labels: &[String]) -> Vec<[f32; 2]> {
    let n = labels.len();
    let ring = (n.saturating_sub(1)).max(1) as f32;
    let r = (70.0 + 12.0 * ring).min(125.0);
    let wanted: Vec<([f32; 2], &str)> = labels
        .iter()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 {
                ([0.0, 0.0], l.as_str())
            } else {
                let a = (i - 1) as f32 * std::f32::consts::TAU / ring - std::f32::consts::FRAC_PI_2;
                ([r * a.cos(), r * a.sin()], l.as_str())
            }
        })
        .collect();
    place(&wanted)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obj(label: &str, x: f32, y: f32) -> PerceivedObject {
        PerceivedObject {
            label: label.into(),
            score: 1.0,
            position_m: [x, y, 0.0],
            dist_m: x.hypot(y),
            bearing_rad: y.atan2(x),
            elevation_rad: 0.0,
            last_seen: 0,
        }
    }

    fn no_overlap(boxes: &[LabelBox]) {
        for (i, a) in boxes.iter().enumerate() {
            for b in &boxes[i + 1..] {
                assert!(!a.overlaps(b), "{a:?} overlaps {b:?}");
            }
        }
    }

    #[test]
    fn boxes_overlap_only_when_they_share_area() {
        let a = label_box("chair", [0.0, 0.0]);
        assert!(a.overlaps(&label_box("chair", [10.0, 5.0])));
        assert!(!a.overlaps(&label_box("chair", [0.0, 2.0 * a.half[1]])));
        assert!(!a.overlaps(&label_box("chair", [2.0 * a.half[0], 0.0])));
        // Width grows with the label.
        assert!(label_box("television 2.4 m", [0.0; 2]).half[0] > a.half[0]);
    }

    #[test]
    fn stacked_labels_are_pulled_apart_and_free_ones_stay_put() {
        // Five labels wanted on one spot, one far away.
        let mut wanted: Vec<([f32; 2], &str)> =
            (0..5).map(|_| ([0.0, 0.0], "object 2.4 m")).collect();
        wanted.push(([500.0, 0.0], "far"));
        let at = place(&wanted);
        let boxes: Vec<LabelBox> = wanted
            .iter()
            .zip(&at)
            .map(|((_, l), c)| label_box(l, *c))
            .collect();
        no_overlap(&boxes);
        assert_eq!(at[0], [0.0, 0.0], "the first keeps its place");
        assert_eq!(at[5], [500.0, 0.0], "a label in free space keeps its place");
    }

    #[test]
    fn the_perceived_star_keeps_the_nearest_labels_once_each_without_overlaps() {
        // Twenty objects of four labels in a tight cluster ahead, as in the issue.
        let mut objects = Vec::new();
        for i in 0..20 {
            let label = ["chair", "table", "lamp", "plant"][i % 4];
            objects.push(obj(label, 2.0 + 0.05 * i as f32, 0.02 * i as f32));
        }
        objects.push(obj("door", 0.5, 0.0));
        let nodes = perceived(3, &objects, 3);
        let labels: Vec<&str> = nodes.iter().map(|n| n.label.as_str()).collect();
        assert_eq!(labels[0], "t=3");
        assert_eq!(nodes.len(), 4, "{labels:?}");
        assert!(labels[1].starts_with("door "), "nearest first: {labels:?}");
        assert!(labels[2].starts_with("chair ×5 "), "{labels:?}");
        let boxes: Vec<LabelBox> = nodes
            .iter()
            .map(|n| label_box(&n.label, n.position))
            .collect();
        no_overlap(&boxes);
        // Forward is up: an object ahead is above the agent (graph y grows down).
        assert!(nodes[1].position[1] < 0.0);
        fits(&nodes);
    }

    fn fits(nodes: &[Node]) {
        let (lo, hi) = extent(nodes);
        for i in 0..2 {
            assert!(
                lo[i] >= -VIEW_HALF[i] && hi[i] <= VIEW_HALF[i],
                "{lo:?} {hi:?}"
            );
        }
    }

    #[test]
    fn eight_objects_all_around_fit_the_view() {
        let labels = [
            "chair",
            "table",
            "lamp",
            "plant",
            "television",
            "door",
            "window",
            "kitchen counter",
        ];
        let objects: Vec<PerceivedObject> = labels
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let a = i as f32 * 0.8;
                let d = 0.5 + 0.6 * i as f32;
                obj(l, d * a.cos(), d * a.sin())
            })
            .collect();
        let nodes = perceived(0, &objects, 8);
        assert_eq!(nodes.len(), 9);
        let boxes: Vec<LabelBox> = nodes
            .iter()
            .map(|n| label_box(&n.label, n.position))
            .collect();
        no_overlap(&boxes);
        fits(&nodes);
    }

    #[test]
    fn imagined_nodes_sit_around_the_subgoal_object_apart() {
        let labels: Vec<String> = ["sofa", "table", "lamp", "rug", "tv", "plant"]
            .map(String::from)
            .to_vec();
        let at = imagined(&labels);
        assert_eq!(at[0], [0.0, 0.0]);
        let boxes: Vec<LabelBox> = labels
            .iter()
            .zip(&at)
            .map(|(l, c)| label_box(l, *c))
            .collect();
        no_overlap(&boxes);
        let (mut lo, mut hi) = ([0.0f32; 2], [0.0f32; 2]);
        for b in &boxes {
            for i in 0..2 {
                lo[i] = lo[i].min(b.center[i] - b.half[i]);
                hi[i] = hi[i].max(b.center[i] + b.half[i]);
            }
        }
        assert!(hi[0] <= VIEW_HALF[0] && hi[1] <= VIEW_HALF[1] && lo[0] >= -VIEW_HALF[0]);
        assert!(imagined(&[]).is_empty());
    }
}
