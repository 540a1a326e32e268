//! The data folder plus a thread-safe cache of scans, each built once.

use crate::config::WorldConfig;
use crate::error::SimError;
use crate::scan::Scan;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};

type Slot = Arc<Mutex<Option<Arc<Scan>>>>;

/// Every scan of the data folder, loaded lazily and cached (all-pairs distances and
/// object triangulation happen once per scan). Cheap to share: `&World` is `Sync`.
#[derive(Debug)]
pub struct World {
    data_dir: PathBuf,
    cfg: WorldConfig,
    slots: Mutex<HashMap<String, Slot>>,
}

impl World {
    pub fn new(data_dir: impl Into<PathBuf>, cfg: WorldConfig) -> World {
        World {
            data_dir: data_dir.into(),
            cfg,
            slots: Mutex::new(HashMap::new()),
        }
    }

    /// Resolves the data folder (`--data` > `SFCO_DATA` > `../shared/data`).
    pub fn open(data_dir: Option<&Path>, cfg: WorldConfig) -> Result<World, SimError> {
        Ok(World::new(crate::data::resolve_data_dir(data_dir)?, cfg))
    }

    pub fn data_dir(&self) -> &Path {
        &self.data_dir
    }

    pub fn config(&self) -> &WorldConfig {
        &self.cfg
    }

    fn slot(&self, id: &str) -> Slot {
        let mut slots = self.slots.lock().unwrap_or_else(PoisonError::into_inner);
        slots.entry(id.to_owned()).or_default().clone()
    }

    /// The scan `id`, built on first use. Concurrent callers of the same scan wait for one
    /// build; a failed build is not cached (the next call retries and reports again).
    pub fn scan(&self, id: &str) -> Result<Arc<Scan>, SimError> {
        let slot = self.slot(id);
        let mut guard = slot.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(s) = guard.as_ref() {
            return Ok(s.clone());
        }
        let scan = Arc::new(Scan::load(&self.data_dir, id, &self.cfg)?);
        *guard = Some(scan.clone());
        Ok(scan)
    }

    /// Puts an already built scan in the cache (hand-made graphs in tests, replays).
    pub fn insert(&self, scan: Scan) -> Arc<Scan> {
        let scan = Arc::new(scan);
        let slot = self.slot(&scan.id);
        *slot.lock().unwrap_or_else(PoisonError::into_inner) = Some(scan.clone());
        scan
    }

    /// Builds the given scans on all cores; the first error (by scan order) is returned.
    pub fn preload<S: AsRef<str> + Sync>(&self, ids: &[S]) -> Result<(), SimError> {
        crate::par::map_ordered(ids, |id| self.scan(id.as_ref()).map(|_| ()))
            .ok_or(SimError::WorkerPanicked)?
            .into_iter()
            .collect()
    }
}
