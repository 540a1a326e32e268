//! Object statistics of the R2R training scans (never other scans), as a small
//! versioned file.
//!
//! What they hold:
//! - the label vocabulary: normalised labels with the number of viewpoints that see them;
//! - per-viewpoint co-occurrence counts (two labels seen from the same viewpoint);
//! - a room table: room words mapped to typical objects, seeded by hand and expanded and
//!   ranked with the co-occurrence statistics;
//! - a route prior: how long the training routes are for instructions of each length
//!   ([`crate::route_prior`]).
//!
//! `sfco-sim stats --out planner-stats.json` builds them from the benchmark's boxes
//! ([`ObjectStats::from_viewpoints`] over per-viewpoint label sets cleaned by
//! [`clean_label`]) and writes the file. The build embeds the one made from R2R train
//! (`config/stats.json`, [`ObjectStats::embedded`]); a file of one's own is loaded by
//! path with [`ObjectStats::load`] (`--stats FILE`). Neither the cloud nor the robot
//! reads the benchmark. The file carries a format name and a version; another version is
//! refused with the command that makes a current one.
//!
//! Raw Matterport labels are cleaned before [`normalize`]: `door /otherroom` becomes
//! `door` (-> `doorway`), and labels that name no object (`unknown object`, `misc`,
//! `wall`, `floor`, ...) or are seen from a single viewpoint only (typos) are dropped.

use crate::lexicon::Lexicon;
use crate::route_prior::RoutePrior;
use serde::{Deserialize, Serialize};
use sfco_shared::labels::normalize;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};
use thiserror::Error;

/// The `format` field of a statistics file.
pub const STATS_FORMAT: &str = "sfco-planner-stats";
/// The version of the statistics file this build reads and writes.
pub const STATS_VERSION: u32 = 2;
/// The command that makes a statistics file.
pub const STATS_COMMAND: &str = "sfco-sim stats --out planner-stats.json";
/// The statistics file this build embeds: `config/stats.json`, written by `sfco-sim
/// stats --out config/stats.json` from the R2R training scans (a test checks that it is
/// what the command writes now).
pub const EMBEDDED_JSON: &str = include_str!("../../config/stats.json");
/// Where [`EMBEDDED_JSON`] comes from, for errors.
pub const EMBEDDED_PATH: &str = "config/stats.json";

/// Why a statistics file cannot be used.
#[derive(Debug, Error)]
pub enum StatsError {
    #[error("the planner statistics file {path} does not exist; make it with `{STATS_COMMAND}`")]
    Missing { path: PathBuf },
    #[error("cannot read the planner statistics file {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "{path} is not a planner statistics file ({message}); make one with `{STATS_COMMAND}`"
    )]
    Malformed { path: PathBuf, message: String },
    #[error(
        "{path} is a planner statistics file of version {found}, this build reads version \
         {STATS_VERSION}; make a new one with `{STATS_COMMAND}`"
    )]
    Version { path: PathBuf, found: u32 },
    #[error("the planner statistics in {path} are inconsistent: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("cannot write the planner statistics file {path}: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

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
    let not_object = &Lexicon::builtin().labels.not_object_words;
    if norm.split(' ').any(|w| not_object.contains(w)) {
        return String::new();
    }
    norm
}

/// The on-disk form of [`ObjectStats`].
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StatsFile {
    format: String,
    version: u32,
    scans: usize,
    viewpoints: usize,
    labels: Vec<String>,
    counts: Vec<u32>,
    /// Per label: (other label's index, co-occurrence count), index ascending.
    cooccurrence: Vec<Vec<(u32, u32)>>,
    rooms: BTreeMap<String, Vec<String>>,
    /// Route lengths by instruction length (empty when the statistics have none).
    route: RoutePrior,
}

/// Vocabulary, co-occurrence and room statistics.
#[derive(Debug, Clone, PartialEq)]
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
    route: RoutePrior,
    scans: usize,
    viewpoints: usize,
}

impl ObjectStats {
    /// The statistics this build embeds ([`EMBEDDED_JSON`]), parsed once per process:
    /// what `sfco-cloud` and `sfco-edge` plan with unless given `--stats FILE`.
    pub fn embedded() -> Result<Arc<Self>, StatsError> {
        static EMBEDDED: OnceLock<Arc<ObjectStats>> = OnceLock::new();
        if let Some(s) = EMBEDDED.get() {
            return Ok(s.clone());
        }
        let stats = Arc::new(Self::from_json(
            EMBEDDED_JSON.as_bytes(),
            Path::new(EMBEDDED_PATH),
        )?);
        Ok(EMBEDDED.get_or_init(|| stats).clone())
    }

    /// Loads a statistics file made by `sfco-sim stats` (see the module docs).
    pub fn load(path: &Path) -> Result<Self, StatsError> {
        let bytes = std::fs::read(path).map_err(|source| {
            if source.kind() == std::io::ErrorKind::NotFound {
                StatsError::Missing {
                    path: path.to_path_buf(),
                }
            } else {
                StatsError::Io {
                    path: path.to_path_buf(),
                    source,
                }
            }
        })?;
        Self::from_json(&bytes, path)
    }

    /// Parses the bytes of a statistics file; `path` names it in errors.
    pub fn from_json(bytes: &[u8], path: &Path) -> Result<Self, StatsError> {
        let malformed = |message: String| StatsError::Malformed {
            path: path.to_path_buf(),
            message,
        };
        #[derive(Deserialize)]
        struct Header {
            format: Option<String>,
            version: Option<u32>,
        }
        let header: Header =
            serde_json::from_slice(bytes).map_err(|e| malformed(format!("not JSON: {e}")))?;
        if header.format.as_deref() != Some(STATS_FORMAT) {
            return Err(malformed(format!(
                "its format is {:?}, not {STATS_FORMAT:?}",
                header.format
            )));
        }
        match header.version {
            Some(STATS_VERSION) => {}
            Some(found) => {
                return Err(StatsError::Version {
                    path: path.to_path_buf(),
                    found,
                })
            }
            None => return Err(malformed("it has no version".into())),
        }
        let file: StatsFile =
            serde_json::from_slice(bytes).map_err(|e| malformed(e.to_string()))?;
        Self::from_file(file, path)
    }

    /// The statistics as the JSON of a statistics file.
    pub fn to_json(&self) -> Vec<u8> {
        let file = StatsFile {
            format: STATS_FORMAT.to_owned(),
            version: STATS_VERSION,
            scans: self.scans,
            viewpoints: self.viewpoints,
            labels: self.labels.clone(),
            counts: self.counts.clone(),
            cooccurrence: self.cooc.clone(),
            rooms: self.rooms.clone(),
            route: self.route.clone(),
        };
        // A struct of strings, integers and maps always serialises.
        serde_json::to_vec(&file).unwrap_or_default()
    }

    /// Writes a statistics file.
    pub fn save(&self, path: &Path) -> Result<(), StatsError> {
        std::fs::write(path, self.to_json()).map_err(|source| StatsError::Write {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Checks a parsed file of `path`: every index in range, every list sorted.
    fn from_file(f: StatsFile, path: &Path) -> Result<Self, StatsError> {
        let invalid = |message: String| StatsError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        let n = f.labels.len();
        if f.counts.len() != n || f.cooccurrence.len() != n {
            return Err(invalid(format!(
                "{n} labels but {} counts and {} co-occurrence rows",
                f.counts.len(),
                f.cooccurrence.len()
            )));
        }
        if f.labels.windows(2).any(|w| w[0] >= w[1]) {
            return Err(invalid("the labels are not sorted and distinct".into()));
        }
        for (a, row) in f.cooccurrence.iter().enumerate() {
            if row.windows(2).any(|w| w[0].0 >= w[1].0) {
                return Err(invalid(format!("co-occurrence row {a} is not sorted")));
            }
            if let Some(&(b, _)) = row
                .iter()
                .find(|(b, _)| *b as usize >= n || *b as usize == a)
            {
                return Err(invalid(format!("co-occurrence row {a} names label {b}")));
            }
        }
        let index: HashMap<String, u32> = f
            .labels
            .iter()
            .enumerate()
            .map(|(i, l)| (l.clone(), i as u32))
            .collect();
        for (room, objects) in &f.rooms {
            if let Some(o) = objects.iter().find(|o| !index.contains_key(*o)) {
                return Err(invalid(format!(
                    "room {room:?} lists {o:?}, which is not a label"
                )));
            }
        }
        f.route.validate().map_err(|e| invalid(e.to_string()))?;
        Ok(Self {
            labels: f.labels,
            index,
            counts: f.counts,
            cooc: f.cooccurrence,
            rooms: f.rooms,
            route: f.route,
            scans: f.scans,
            viewpoints: f.viewpoints,
        })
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
            route: RoutePrior::default(),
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
        for seed in &Lexicon::builtin().room_seeds {
            let room = &seed.room;
            let seeds: Vec<u32> = seed
                .objects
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
                rooms.insert(room.clone(), objects);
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

    /// The same statistics with a route prior.
    pub fn with_route(mut self, route: RoutePrior) -> Self {
        self.route = route;
        self
    }

    /// Route lengths by instruction length (empty when the statistics have none).
    pub fn route(&self) -> &RoutePrior {
        &self.route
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

    fn sample() -> ObjectStats {
        let vp = |ls: &[&str]| ls.iter().map(|s| (*s).to_owned()).collect::<BTreeSet<_>>();
        let mut vps = Vec::new();
        for _ in 0..6 {
            vps.push(vp(&["bed", "pillow", "nightstand"]));
            vps.push(vp(&["toilet", "sink", "towel"]));
        }
        ObjectStats::from_viewpoints(vps, 2)
    }

    #[test]
    fn the_embedded_file_is_current_and_parsed_once() {
        let s = ObjectStats::embedded().unwrap();
        assert!(s.contains("doorway") && s.contains("bed"));
        assert!(s.vocabulary_len() > 100, "{}", s.vocabulary_len());
        assert!(s.route().metres(20, 0.5).is_some(), "it has a route prior");
        assert!(Arc::ptr_eq(&s, &ObjectStats::embedded().unwrap()));
        // Written by this build's writer: parsing and writing it again changes no byte.
        assert_eq!(s.to_json(), EMBEDDED_JSON.as_bytes());
    }

    #[test]
    fn the_file_round_trips_exactly() {
        let s = sample();
        let path = Path::new("stats.json");
        let back = ObjectStats::from_json(&s.to_json(), path).unwrap();
        assert_eq!(back, s);
        assert_eq!(back.room_objects("bedroom").unwrap()[0], "bed");
        assert_eq!(back.top_cooccurring("bed", 3), s.top_cooccurring("bed", 3));
    }

    #[test]
    fn a_missing_foreign_or_old_file_names_the_command_that_makes_one() {
        let missing = std::env::temp_dir().join(format!("no-stats-{}.json", std::process::id()));
        let e = ObjectStats::load(&missing).unwrap_err();
        assert!(matches!(e, StatsError::Missing { .. }), "{e}");
        assert!(e.to_string().contains(STATS_COMMAND), "{e}");

        let p = Path::new("x.json");
        let e = ObjectStats::from_json(b"[1, 2]", p).unwrap_err();
        assert!(e.to_string().contains(STATS_COMMAND), "{e}");
        let e = ObjectStats::from_json(br#"{"format": "other", "version": 1}"#, p).unwrap_err();
        assert!(matches!(e, StatsError::Malformed { .. }), "{e}");

        let old = String::from_utf8(sample().to_json())
            .unwrap()
            .replace(&format!("\"version\":{STATS_VERSION}"), "\"version\":0");
        let e = ObjectStats::from_json(old.as_bytes(), p).unwrap_err();
        assert!(matches!(e, StatsError::Version { found: 0, .. }), "{e}");
        assert!(e.to_string().contains(STATS_COMMAND), "{e}");
    }

    #[test]
    fn an_inconsistent_file_is_refused() {
        let mut v: serde_json::Value = serde_json::from_slice(&sample().to_json()).unwrap();
        v["counts"].as_array_mut().unwrap().pop();
        let e = ObjectStats::from_json(v.to_string().as_bytes(), Path::new("x.json")).unwrap_err();
        assert!(matches!(e, StatsError::Invalid { .. }), "{e}");
        let mut v: serde_json::Value = serde_json::from_slice(&sample().to_json()).unwrap();
        v["rooms"]["bedroom"][0] = "unicorn".into();
        let e = ObjectStats::from_json(v.to_string().as_bytes(), Path::new("x.json")).unwrap_err();
        assert!(e.to_string().contains("unicorn"), "{e}");
    }
}
