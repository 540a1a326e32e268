//! The recorder: where each episode's logs go (one stream for the run, or one file per
//! episode), which episodes are recorded, and the layout each episode gets once it is
//! over.

use crate::blueprint;
use crate::palette::{blue, grey, orange, red, rgb};
use crate::plan_table::PlanDoc;
use crate::settings::{RecordArgs, RecorderConfig};
use crate::stream::{log_static, open_episode_file, open_stream};
use anyhow::{anyhow, Context};
use rerun::RecordingStream;
use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};

#[derive(Default)]
pub(crate) struct EpisodeState {
    /// `--rrd-dir`: the episode's own stream while it is open.
    pub(crate) stream: Option<RecordingStream>,
    pub(crate) finished: bool,
    /// Its file could not be opened (reported once).
    pub(crate) failed: bool,
    pub(crate) bounds: Option<([f32; 3], [f32; 3])>,
    pub(crate) has_world: bool,
    pub(crate) plan: Option<PlanDoc>,
    /// The active index the plan table was last logged with.
    pub(crate) plan_active: Option<Option<usize>>,
}

impl EpisodeState {
    fn grow(&mut self, points: &[[f32; 3]]) {
        for p in points.iter().filter(|p| p.iter().all(|v| v.is_finite())) {
            let (lo, hi) = self.bounds.get_or_insert((*p, *p));
            for i in 0..3 {
                lo[i] = lo[i].min(p[i]);
                hi[i] = hi[i].max(p[i]);
            }
        }
    }
}

enum Sinks {
    /// One stream for every episode.
    One(RecordingStream),
    /// One file per episode in this folder.
    PerEpisode {
        dir: PathBuf,
        recording_id: Option<String>,
    },
}

pub(crate) struct Inner {
    sinks: Sinks,
    /// `--rrd-episodes`: None records every episode.
    only: Option<BTreeSet<String>>,
    pub(crate) cfg: RecorderConfig,
    episodes: Mutex<BTreeMap<String, EpisodeState>>,
    /// [`Recorder::name_episode`]: the name each opaque episode id is recorded under.
    names: Mutex<BTreeMap<String, String>>,
}

/// Recorders made in this process ([`Recorder::made`]).
static MADE: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// A cheap handle on the run's recordings (clones share them).
#[derive(Clone)]
pub struct Recorder {
    pub(crate) inner: Arc<Inner>,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder").finish_non_exhaustive()
    }
}

impl Recorder {
    /// The recorder the flags ask for; `None` when recording is off. Creates the folder
    /// of `--rrd` or `--rrd-dir`.
    pub fn open(args: &RecordArgs, cfg: &RecorderConfig) -> anyhow::Result<Option<Recorder>> {
        cfg.validate()?;
        let only = (!args.rrd_episodes.is_empty()).then(|| {
            args.rrd_episodes
                .iter()
                .map(|s| s.trim().to_owned())
                .filter(|s| !s.is_empty())
                .collect::<BTreeSet<String>>()
        });
        if !args.is_on() {
            if only.is_some() {
                return Err(anyhow!(
                    "--rrd-episodes needs somewhere to record: --rrd FILE, --rrd-dir DIR or --rerun ADDR"
                ));
            }
            return Ok(None);
        }
        let sinks = match &args.rrd_dir {
            Some(dir) => {
                std::fs::create_dir_all(dir).with_context(|| {
                    format!("cannot create the recording folder {}", dir.display())
                })?;
                Sinks::PerEpisode {
                    dir: dir.clone(),
                    recording_id: args.recording_id.clone(),
                }
            }
            None => match open_stream(
                args.rrd.as_deref(),
                args.rerun.as_deref(),
                args.recording_id.as_deref(),
            )? {
                Some(rec) => Sinks::One(rec),
                None => return Ok(None),
            },
        };
        Ok(Some(Recorder::new(sinks, only, cfg.clone())))
    }

    /// A recorder writing every episode to `rec` (tests: a memory stream).
    pub fn from_stream(rec: RecordingStream) -> Recorder {
        Recorder::new(Sinks::One(rec), None, RecorderConfig::default())
    }

    /// Recorders made so far in this process (a recording that is off makes none).
    pub fn made() -> usize {
        MADE.load(std::sync::atomic::Ordering::Relaxed)
    }

    fn new(sinks: Sinks, only: Option<BTreeSet<String>>, cfg: RecorderConfig) -> Recorder {
        MADE.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        Recorder {
            inner: Arc::new(Inner {
                sinks,
                only,
                cfg,
                episodes: Mutex::new(BTreeMap::new()),
                names: Mutex::new(BTreeMap::new()),
            }),
        }
    }

    fn episodes(&self) -> MutexGuard<'_, BTreeMap<String, EpisodeState>> {
        self.inner
            .episodes
            .lock()
            .unwrap_or_else(|p| p.into_inner())
    }

    /// Records the episode that the agent knows as `id` under `name` (the dataset's
    /// `instr_id`): its entity paths, its tab, its file (`--rrd-dir`) and `--rrd-episodes`
    /// all use `name`. The simulator gives the agent an opaque id and names it here, so a
    /// recording is still found by the dataset's id while the agent never sees that id.
    pub fn name_episode(&self, id: &str, name: &str) {
        if id != name {
            (self.inner.names.lock().unwrap_or_else(|p| p.into_inner()))
                .insert(id.to_owned(), name.to_owned());
        }
    }

    /// The name the episode `id` is recorded under ([`Recorder::name_episode`]; else `id`).
    pub fn name(&self, id: &str) -> String {
        let names = self.inner.names.lock().unwrap_or_else(|p| p.into_inner());
        names.get(id).cloned().unwrap_or_else(|| id.to_owned())
    }

    /// Whether `episode` is recorded (`--rrd-episodes`, by its name).
    pub fn records(&self, episode: &str) -> bool {
        let only = self.inner.only.as_ref();
        only.is_none_or(|o| o.contains(episode) || o.contains(&self.name(episode)))
    }

    /// The stream `episode`'s logs go to: None when it is not recorded, or when its own
    /// file is already complete (late logs of a finished episode are dropped). `episode`
    /// may be the agent's id or its name; logs go under the name.
    pub fn stream_for(&self, episode: &str) -> Option<RecordingStream> {
        let episode = self.name(episode);
        let episode = episode.as_str();
        if !self.records(episode) {
            return None;
        }
        let (stream, first) = {
            let mut eps = self.episodes();
            let first = !eps.contains_key(episode);
            let e = eps.entry(episode.to_owned()).or_default();
            if e.finished || e.failed {
                return None;
            }
            let stream = match &self.inner.sinks {
                Sinks::One(rec) => rec.clone(),
                Sinks::PerEpisode { dir, recording_id } => match &e.stream {
                    Some(s) => s.clone(),
                    None => match open_episode_file(dir, recording_id.as_deref(), episode) {
                        Ok(s) => {
                            e.stream = Some(s.clone());
                            s
                        }
                        Err(err) => {
                            tracing::warn!(episode, "{err:#}");
                            e.failed = true;
                            return None;
                        }
                    },
                },
            };
            (stream, first)
        };
        if first {
            style_series(&stream, episode);
        }
        Some(stream)
    }

    /// The episode's state, when it is recorded and still open.
    pub(crate) fn with_state<R>(
        &self,
        episode: &str,
        f: impl FnOnce(&mut EpisodeState) -> R,
    ) -> Option<R> {
        let episode = self.name(episode);
        let mut eps = self.episodes();
        eps.get_mut(&episode).filter(|e| !e.finished).map(f)
    }

    /// The episode has a 3D world view (the simulator logs one), framed on `points`
    /// (world frame, metres) and on what [`Recorder::frame`] adds later.
    pub fn show_world(&self, episode: &str, points: &[[f32; 3]]) {
        self.with_state(episode, |e| {
            e.has_world = true;
            e.grow(points);
        });
    }

    /// Widens the frame of the episode's 3D view to take in `points` (world frame,
    /// metres).
    pub fn frame(&self, episode: &str, points: &[[f32; 3]]) {
        self.with_state(episode, |e| e.grow(points));
    }

    /// The episode is over: its layout goes in, and (`--rrd-dir`) its file is completed.
    /// Logs of it that come later are dropped from its own file.
    pub fn finish_episode(&self, episode: &str) {
        let episode = self.name(episode);
        let episode = episode.as_str();
        if !self.records(episode) {
            return;
        }
        let (layout, own) = {
            let mut eps = self.episodes();
            let Some(e) = eps.get_mut(episode).filter(|e| !e.finished) else {
                return;
            };
            let layout = self.layout(episode, e);
            match &self.inner.sinks {
                Sinks::One(_) => (layout, None),
                Sinks::PerEpisode { .. } => {
                    e.finished = true;
                    (layout, e.stream.take())
                }
            }
        };
        if let Some(rec) = own {
            if let Err(e) = blueprint::send(&rec, &[layout]) {
                tracing::warn!(%e, episode, "rerun blueprint failed");
            }
            if let Err(e) = rec.flush_blocking() {
                tracing::warn!(%e, episode, "rerun flush failed");
            }
        }
    }

    /// The end of the run: the layout of every episode goes in (one tab each) and
    /// everything is written out. With `--rrd-dir`, episodes still open are finished.
    pub fn finish_run(&self) {
        match &self.inner.sinks {
            Sinks::One(rec) => {
                // One tab per episode, by id.
                let layouts: Vec<blueprint::EpisodeLayout> = {
                    let eps = self.episodes();
                    eps.iter().map(|(id, e)| self.layout(id, e)).collect()
                };
                if let Err(e) = blueprint::send(rec, &layouts) {
                    tracing::warn!(%e, "rerun blueprint failed");
                }
                if let Err(e) = rec.flush_blocking() {
                    tracing::warn!(%e, "rerun flush failed");
                }
            }
            Sinks::PerEpisode { .. } => {
                let open: Vec<String> = {
                    let eps = self.episodes();
                    (eps.iter())
                        .filter(|(_, e)| !e.finished && e.stream.is_some())
                        .map(|(id, _)| id.clone())
                        .collect()
                };
                for id in open {
                    self.finish_episode(&id);
                }
            }
        }
    }

    fn layout(&self, episode: &str, e: &EpisodeState) -> blueprint::EpisodeLayout {
        blueprint::EpisodeLayout {
            episode: episode.to_owned(),
            bounds: e.bounds,
            has_world: e.has_world,
            perceived_max: self.inner.cfg.perceived_max,
        }
    }
}

/// Names and colours of the plotted series (static, once per episode and stream).
fn style_series(rec: &RecordingStream, ep: &str) {
    let line = |rest: &str, name: &str, color: rerun::Color, width: f32| {
        log_static(
            rec,
            ep,
            rest,
            &rerun::SeriesLines::new()
                .with_names([name])
                .with_colors([color])
                .with_widths([width]),
        );
    };
    let points = |rest: &str,
                  name: &str,
                  color: rerun::Color,
                  marker: rerun::components::MarkerShape,
                  size: f32| {
        log_static(
            rec,
            ep,
            rest,
            &rerun::SeriesPoints::new()
                .with_names([name])
                .with_colors([color])
                .with_markers([marker])
                .with_marker_sizes([size]),
        );
    };
    line("bridge/confidence", "confidence C_t", blue(), 2.5);
    // Violet, thin: under C_t where the bridge decides, above it where the progress
    // term caps it.
    line(
        "bridge/alignment",
        "bridge alone (1 - bound)",
        rgb(190, 120, 255),
        1.5,
    );
    line("bridge/threshold", "threshold tau", grey(), 1.5);
    points(
        "bridge/requests",
        "plan request",
        red(),
        rerun::components::MarkerShape::Circle,
        5.0,
    );
    line(
        "route/off_path_m",
        "distance to the nearest reference viewpoint",
        orange(),
        2.5,
    );
    line("route/limit_m", "limit", red(), 1.0);
    points(
        "route/left_at",
        "left the route",
        red(),
        rerun::components::MarkerShape::Cross,
        8.0,
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stream::APP_ID;
    use rerun::RecordingStreamBuilder;

    #[test]
    fn recording_off_opens_nothing() {
        let cfg = RecorderConfig::default();
        assert!(open_stream(None, None, None).unwrap().is_none());
        assert!(Recorder::open(&RecordArgs::default(), &cfg)
            .unwrap()
            .is_none());
        let only = RecordArgs {
            rrd_episodes: vec!["e1".into()],
            ..RecordArgs::default()
        };
        let err = Recorder::open(&only, &cfg).unwrap_err().to_string();
        assert!(err.contains("--rrd-episodes"), "{err}");
    }

    #[test]
    fn episodes_not_asked_for_are_not_recorded() {
        let (rec, _storage) = RecordingStreamBuilder::new(APP_ID).memory().unwrap();
        let r = Recorder::new(
            Sinks::One(rec),
            Some(BTreeSet::from(["e2".to_owned()])),
            RecorderConfig::default(),
        );
        assert!(r.stream_for("e1").is_none());
        assert!(r.stream_for("e2").is_some());
    }
}
