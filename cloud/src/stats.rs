//! Object statistics of the R2R training scans (never other scans).
//!
//! Built from the `reverie/bbox` boxes of the scans listed in `r2r/R2R_train.json`:
//! - the label vocabulary: normalised labels with the number of viewpoints that see them;
//! - per-viewpoint co-occurrence counts (two labels seen from the same viewpoint);
//! - a room table: room words mapped to typical objects, seeded by hand and expanded and
//!   ranked with the co-occurrence statistics.
//!
//! Raw Matterport labels are cleaned before [`normalize`]: `door /otherroom` becomes
//! `door` (-> `doorway`), and labels that name no object (`unknown object`, `misc`,
//! `wall`, `floor`, ...) or are seen from a single viewpoint only (typos) are dropped.
//! Loading takes well under a second in release builds; [`ObjectStats::train`] computes
//! once per data folder and process.

use sfco_shared::data::{load_boxes, load_r2r, DataError};
use sfco_shared::labels::normalize;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

/// Labels seen from fewer viewpoints than this are dropped (mostly typos).
pub const MIN_VIEWPOINTS: u32 = 2;
/// Co-occurrences below this do not count as "typically near".
pub const MIN_COOCCURRENCE: u32 = 2;
/// Labels seen from fewer viewpoints than this are not imagined (too rare to expect).
pub const MIN_IMAGINED_VIEWPOINTS: u32 = 5;
/// A neighbour must co-occur in at least this share of the label's viewpoints.
pub const MIN_COOCCURRENCE_SHARE: f64 = 0.05;
/// Objects kept per room in the room table.
pub const ROOM_OBJECTS: usize = 10;

/// Words that mark a label as not an object.
const NOT_OBJECT_WORDS: &[&str] = &[
    "unknown",
    "unkown",
    "misc",
    "miscellaneous",
    "junk",
    "clutter",
    "object",
    "stuff",
    "wall",
    "floor",
    "ceiling",
    "roof",
];

/// Hand-made seeds of the room table: room -> typical objects, most typical first (the
/// first one in the vocabulary becomes the room's anchor object).
const ROOM_SEEDS: &[(&str, &[&str])] = &[
    (
        "bathroom",
        &[
            "toilet",
            "bathtub",
            "sink",
            "shower",
            "towel",
            "bath cabinet",
            "toilet paper",
            "mirror",
            "shower curtain",
        ],
    ),
    (
        "bedroom",
        &[
            "bed",
            "nightstand",
            "dresser",
            "pillow",
            "wardrobe",
            "blanket",
            "lamp",
        ],
    ),
    (
        "closet",
        &["closet", "clothes", "clothes hanger", "shelf", "wardrobe"],
    ),
    (
        "dining room",
        &[
            "dining table",
            "dining chair",
            "chandelier",
            "table",
            "chair",
        ],
    ),
    (
        "entryway",
        &["doorway", "rug", "bench", "coat rack", "mirror", "stairs"],
    ),
    ("garage", &["garage door", "car", "box", "shelf"]),
    (
        "gym",
        &[
            "treadmill",
            "exercise machine",
            "exercise equipment",
            "mirror",
        ],
    ),
    ("hallway", &["doorway", "picture", "light", "rug", "arch"]),
    (
        "kitchen",
        &[
            "kitchen cabinet",
            "refrigerator",
            "stove",
            "kitchen counter",
            "oven",
            "microwave",
            "kitchen island",
            "sink",
            "dishwasher",
        ],
    ),
    (
        "laundry room",
        &[
            "washing machine",
            "clothes dryer",
            "cabinet",
            "sink",
            "shelf",
        ],
    ),
    ("library", &["bookshelf", "book", "armchair", "desk"]),
    (
        "living room",
        &[
            "sofa",
            "coffee table",
            "armchair",
            "tv",
            "fireplace",
            "cushion",
            "rug",
        ],
    ),
    (
        "office",
        &[
            "desk",
            "office chair",
            "monitor",
            "keyboard",
            "bookshelf",
            "computer",
        ],
    ),
    ("pantry", &["pantry", "shelf", "box", "cabinet"]),
    (
        "porch",
        &[
            "plant",
            "bench",
            "lounge chair",
            "umbrella",
            "column",
            "railing",
        ],
    ),
    ("spa", &["massage table", "towel", "bathtub"]),
    (
        "stairs",
        &[
            "stairs",
            "railing",
            "staircase railing",
            "banister",
            "landing",
        ],
    ),
    ("theater", &["screen", "tv", "sofa", "armchair"]),
    ("game room", &["pool table", "bar", "stool", "tv"]),
];

/// Strips Matterport's `/ other room` style suffixes, then normalises; empty when the
/// label names no object.
pub fn clean_label(raw: &str) -> String {
    let lower = raw.to_lowercase();
    let head = lower
        .split(['/', '\\'])
        .next()
        .unwrap_or_default()
        .replace(['?', '\''], "");
    let norm = normalize(&head);
    if norm.split(' ').any(|w| NOT_OBJECT_WORDS.contains(&w)) {
        return String::new();
    }
    norm
}

/// Vocabulary, co-occurrence and room statistics.
#[derive(Debug, Clone)]
pub struct ObjectStats {
    /// Sorted labels.
    labels: Vec<String>,
    index: HashMap<String, u32>,
    /// Viewpoints that see each label.
    counts: Vec<u32>,
    /// Per label: (other label, co-occurrence count), other label ascending.
    cooc: Vec<Vec<(u32, u32)>>,
    /// Room -> typical objects (vocabulary labels), most typical first.
    rooms: BTreeMap<String, Vec<String>>,
    scans: usize,
    viewpoints: usize,
}

impl ObjectStats {
    /// The statistics of the R2R training scans of a data folder, computed once per folder
    /// and process.
    pub fn train(data: &Path) -> Result<Arc<Self>, DataError> {
        static CACHE: OnceLock<Mutex<HashMap<PathBuf, Arc<ObjectStats>>>> = OnceLock::new();
        let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
        let key = data.to_path_buf();
        if let Some(s) = cache.lock().ok().and_then(|c| c.get(&key).cloned()) {
            return Ok(s);
        }
        let stats = Arc::new(Self::load_train(data)?);
        if let Ok(mut c) = cache.lock() {
            c.entry(key).or_insert_with(|| stats.clone());
        }
        Ok(stats)
    }

    /// The scan ids of the R2R training split.
    pub fn train_scans(data: &Path) -> Result<Vec<String>, DataError> {
        let train = load_r2r(&data.join("r2r/R2R_train.json"))?;
        let scans: BTreeSet<String> = train.into_iter().map(|p| p.scan).collect();
        Ok(scans.into_iter().collect())
    }

    /// Loads the statistics of the R2R training scans (no caching).
    pub fn load_train(data: &Path) -> Result<Self, DataError> {
        let scans = Self::train_scans(data)?;
        Self::from_scans(data, &scans)
    }

    /// Loads the statistics of the given scans.
    pub fn from_scans(data: &Path, scans: &[String]) -> Result<Self, DataError> {
        let mut clean: HashMap<String, String> = HashMap::new();
        let mut per_viewpoint: Vec<BTreeSet<String>> = Vec::new();
        for scan in scans {
            let boxes = load_boxes(data, scan)?;
            for objects in boxes.values() {
                let mut set = BTreeSet::new();
                for o in objects.values() {
                    let label = clean
                        .entry(o.name.clone())
                        .or_insert_with(|| clean_label(&o.name));
                    if !label.is_empty() {
                        set.insert(label.clone());
                    }
                }
                per_viewpoint.push(set);
            }
        }
        Ok(Self::from_viewpoints(per_viewpoint, scans.len()))
    }

    /// Builds the statistics from per-viewpoint label sets (normalised labels).
    pub fn from_viewpoints(per_viewpoint: Vec<BTreeSet<String>>, scans: usize) -> Self {
        let mut raw_counts: BTreeMap<&str, u32> = BTreeMap::new();
        for set in &per_viewpoint {
            for l in set {
                *raw_counts.entry(l.as_str()).or_default() += 1;
            }
        }
        let labels: Vec<String> = raw_counts
            .iter()
            .filter(|(_, &n)| n >= MIN_VIEWPOINTS)
            .map(|(l, _)| (*l).to_owned())
            .collect();
        let index: HashMap<String, u32> = labels
            .iter()
            .enumerate()
            .map(|(i, l)| (l.clone(), i as u32))
            .collect();
        let mut counts = vec![0u32; labels.len()];
        let mut pairs: Vec<BTreeMap<u32, u32>> = vec![BTreeMap::new(); labels.len()];
        for set in &per_viewpoint {
            let ids: Vec<u32> = set.iter().filter_map(|l| index.get(l).copied()).collect();
            for &a in &ids {
                counts[a as usize] += 1;
                for &b in &ids {
                    if a != b {
                        *pairs[a as usize].entry(b).or_default() += 1;
                    }
                }
            }
        }
        let cooc = pairs.into_iter().map(|m| m.into_iter().collect()).collect();
        let mut stats = Self {
            labels,
            index,
            counts,
            cooc,
            rooms: BTreeMap::new(),
            scans,
            viewpoints: per_viewpoint.len(),
        };
        stats.rooms = stats.build_rooms();
        stats
    }

    /// Association of two labels: co-occurrences over the geometric mean of their counts
    /// (cosine); 0 below [`MIN_COOCCURRENCE`], below [`MIN_COOCCURRENCE_SHARE`] of `a`'s
    /// viewpoints, or when `b` is rarer than [`MIN_IMAGINED_VIEWPOINTS`].
    fn association(&self, a: u32, b: u32, n_ab: u32) -> f64 {
        let na = f64::from(self.counts[a as usize]);
        let nb = f64::from(self.counts[b as usize]);
        if n_ab < MIN_COOCCURRENCE
            || f64::from(n_ab) < MIN_COOCCURRENCE_SHARE * na
            || self.counts[b as usize] < MIN_IMAGINED_VIEWPOINTS
        {
            return 0.0;
        }
        f64::from(n_ab) / (na * nb).sqrt()
    }

    fn build_rooms(&self) -> BTreeMap<String, Vec<String>> {
        let mut rooms = BTreeMap::new();
        for (room, seeds) in ROOM_SEEDS {
            let seeds: Vec<u32> = seeds
                .iter()
                .filter_map(|s| self.index.get(&normalize(s)).copied())
                .collect();
            let mut objects: Vec<String> = Vec::new();
            for &s in &seeds {
                let l = &self.labels[s as usize];
                if !objects.contains(l) {
                    objects.push(l.clone());
                }
            }
            // Expand with the labels most associated with the seeds.
            let mut score: BTreeMap<u32, f64> = BTreeMap::new();
            for &s in &seeds {
                for &(o, n) in &self.cooc[s as usize] {
                    *score.entry(o).or_default() += self.association(s, o, n);
                }
            }
            let mut ranked: Vec<(u32, f64)> = score
                .into_iter()
                .filter(|(o, sc)| *sc > 0.0 && !seeds.contains(o))
                .collect();
            ranked.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            for (o, _) in ranked {
                if objects.len() >= ROOM_OBJECTS {
                    break;
                }
                objects.push(self.labels[o as usize].clone());
            }
            objects.truncate(ROOM_OBJECTS);
            if !objects.is_empty() {
                rooms.insert((*room).to_owned(), objects);
            }
        }
        rooms
    }

    /// True when the (normalised) label is in the vocabulary.
    pub fn contains(&self, label: &str) -> bool {
        self.index.contains_key(label)
    }

    /// Viewpoints that see the label (0 when unknown).
    pub fn count(&self, label: &str) -> u32 {
        self.index
            .get(label)
            .map_or(0, |&i| self.counts[i as usize])
    }

    /// Number of labels in the vocabulary.
    pub fn vocabulary_len(&self) -> usize {
        self.labels.len()
    }

    /// The vocabulary with counts, sorted by label.
    pub fn vocabulary(&self) -> impl Iterator<Item = (&str, u32)> + '_ {
        self.labels
            .iter()
            .zip(&self.counts)
            .map(|(l, &n)| (l.as_str(), n))
    }

    /// How often two labels are seen from the same viewpoint.
    pub fn cooccurrence(&self, a: &str, b: &str) -> u32 {
        let (Some(&ia), Some(&ib)) = (self.index.get(a), self.index.get(b)) else {
            return 0;
        };
        let row = &self.cooc[ia as usize];
        row.binary_search_by_key(&ib, |&(o, _)| o)
            .map_or(0, |i| row[i].1)
    }

    /// The `k` labels most associated with `label` (cosine of co-occurrence; ties by
    /// label), strongest first.
    pub fn top_cooccurring(&self, label: &str, k: usize) -> Vec<&str> {
        let Some(&i) = self.index.get(label) else {
            return Vec::new();
        };
        let mut ranked: Vec<(u32, f64)> = self.cooc[i as usize]
            .iter()
            .map(|&(o, n)| (o, self.association(i, o, n)))
            .filter(|(_, s)| *s > 0.0)
            .collect();
        ranked.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        ranked
            .into_iter()
            .take(k)
            .map(|(o, _)| self.labels[o as usize].as_str())
            .collect()
    }

    /// Typical objects of a room (a key of the room table), most typical first.
    pub fn room_objects(&self, room: &str) -> Option<&[String]> {
        self.rooms.get(room).map(Vec::as_slice)
    }

    /// The room table, sorted by room.
    pub fn rooms(&self) -> impl Iterator<Item = (&str, &[String])> + '_ {
        self.rooms.iter().map(|(r, o)| (r.as_str(), o.as_slice()))
    }

    /// Number of scans and viewpoints the statistics come from.
    pub fn sources(&self) -> (usize, usize) {
        (self.scans, self.viewpoints)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cleans_matterport_labels() {
        assert_eq!(clean_label("door /otherroom"), "doorway");
        assert_eq!(clean_label("kitchen#cabinet"), "kitchen cabinet");
        assert_eq!(clean_label("toaster?"), "toaster");
        assert_eq!(clean_label("unknown / other room"), "");
        assert_eq!(clean_label("kitchen countertop object"), "");
        assert_eq!(clean_label("shower wall"), "");
        assert_eq!(clean_label("Stairs"), "stairs");
    }

    #[test]
    fn counts_and_cooccurrence_from_viewpoints() {
        let vp = |ls: &[&str]| ls.iter().map(|s| (*s).to_owned()).collect::<BTreeSet<_>>();
        let mut vps = vec![
            vp(&["bed", "pillow", "lamp"]),
            vp(&["sofa", "lamp"]),
            vp(&["sofa", "tv"]),
            vp(&["typo"]),
            vp(&["bed", "rare"]),
            vp(&["bed", "rare"]),
        ];
        for _ in 0..4 {
            vps.push(vp(&["bed", "pillow", "sofa"]));
        }
        let s = ObjectStats::from_viewpoints(vps, 1);
        assert!(!s.contains("typo"));
        assert!(s.contains("rare"));
        assert_eq!(s.count("bed"), 7);
        assert_eq!(s.count("pillow"), 5);
        assert_eq!(s.cooccurrence("bed", "pillow"), 5);
        assert_eq!(s.cooccurrence("pillow", "bed"), 5);
        assert_eq!(s.cooccurrence("bed", "lamp"), 1);
        // bed-lamp co-occur once only (below MIN_COOCCURRENCE); `rare` is seen from two
        // viewpoints only (below MIN_IMAGINED_VIEWPOINTS).
        assert_eq!(s.top_cooccurring("bed", 5), ["pillow", "sofa"]);
        assert_eq!(s.room_objects("bedroom").unwrap()[0], "bed");
        assert_eq!(s.sources(), (1, 10));
    }
}
