//! The rules planner's object statistics, built from the benchmark (`sfco-sim stats`).
//!
//! The statistics come from the `reverie/bbox` boxes of the scans listed in
//! `r2r/R2R_train.json`, never other scans; the route prior from that split's
//! instructions and path lengths. [`train_stats`] computes them once per data
//! folder and process (the in-process eval uses them directly); `sfco-sim stats --out
//! FILE` writes them as the versioned file ([`write_train_stats`],
//! [`sfco_planner::stats`]) that the build embeds as `config/stats.json` and that
//! `sfco-cloud` and `sfco-edge` take instead with `--stats FILE`, so neither of them reads
//! the benchmark.

use crate::{load_boxes, load_r2r, DataError, R2rPath};
use sfco_planner::route_prior::{words, RoutePrior};
use sfco_planner::stats::{clean_label, ObjectStats, StatsError};
use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};
use thiserror::Error;

/// Why the statistics file could not be written.
#[derive(Debug, Error)]
pub enum WriteStatsError {
    #[error(transparent)]
    Data(#[from] DataError),
    #[error("cannot create the folder {path}: {source}")]
    Folder {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Stats(#[from] StatsError),
}

/// `sfco-sim stats --out FILE`: the statistics of the R2R training scans of `data`
/// ([`train_stats`]) written to `out`, its folder made when missing.
pub fn write_train_stats(data: &Path, out: &Path) -> Result<Arc<ObjectStats>, WriteStatsError> {
    let stats = train_stats(data)?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| WriteStatsError::Folder {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    stats.save(out)?;
    Ok(stats)
}

/// The statistics of the R2R training scans of a data folder, computed once per folder
/// and process.
pub fn train_stats(data: &Path) -> Result<Arc<ObjectStats>, DataError> {
    static CACHE: OnceLock<Mutex<HashMap<PathBuf, Arc<ObjectStats>>>> = OnceLock::new();
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    let key = data.to_path_buf();
    if let Some(s) = cache.lock().ok().and_then(|c| c.get(&key).cloned()) {
        return Ok(s);
    }
    let train = load_r2r(&data.join("r2r/R2R_train.json"))?;
    let stats = Arc::new(stats_of_scans(data, &scans_of(&train))?.with_route(route_prior(&train)));
    if let Ok(mut c) = cache.lock() {
        c.entry(key).or_insert_with(|| stats.clone());
    }
    Ok(stats)
}

/// The scan ids of the R2R training split, sorted.
pub fn train_scans(data: &Path) -> Result<Vec<String>, DataError> {
    Ok(scans_of(&load_r2r(&data.join("r2r/R2R_train.json"))?))
}

/// The scan ids of some R2R paths, sorted and distinct.
fn scans_of(paths: &[R2rPath]) -> Vec<String> {
    let scans: BTreeSet<&str> = paths.iter().map(|p| p.scan.as_str()).collect();
    scans.into_iter().map(str::to_owned).collect()
}

/// The route prior of R2R paths: every instruction's word count with its path's length.
pub fn route_prior(paths: &[R2rPath]) -> RoutePrior {
    RoutePrior::fit(
        paths
            .iter()
            .flat_map(|p| (p.instructions.iter()).map(move |i| (words(i), p.distance as f32))),
    )
}

/// The statistics of the given scans.
pub fn stats_of_scans(data: &Path, scans: &[String]) -> Result<ObjectStats, DataError> {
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
    Ok(ObjectStats::from_viewpoints(per_viewpoint, scans.len()))
}
