//! Rerun recordings of what a robot perceived, imagined and decided.
//!
//! Off by default: the shells hold an `Option<Recorder>` and only call in when it is
//! `Some`, so a run without `--rrd`/`--rrd-dir`/`--rerun` pays one branch per step and
//! nothing else (the navigator keeps no scores either).
//!
//! Where it goes: one recording for the run (`--rrd FILE`, `--rerun ADDR`), or one file
//! per episode (`--rrd-dir DIR` writes `DIR/<instr_id>.rrd`, complete once the episode is
//! over). `--rrd-episodes ID,..` records those episodes only. Either way every entity sits
//! under the episode's id (application id [`APP_ID`]), and every recording carries a
//! [`blueprint`] laying the episode out (one tab per episode when there are several):
//!
//! | entity | archetype | logged by |
//! |---|---|---|
//! | `{episode}/task` | `TextDocument` (static) | edge |
//! | `{episode}/outcome` | `TextDocument` (static, at the end) | simulator |
//! | `{episode}/events` | `TextLog`: start, left the route, end | simulator |
//! | `{episode}/world` | `ViewCoordinates` (z up, static) | simulator |
//! | `{episode}/world/nav_graph` (+ `/edges`) | `Points3D` + `LineStrips3D` (static): the episode's floor | simulator |
//! | `{episode}/world/other_floors` (+ `/edges`) | the same, the rest of the building (hidden in the layout) | simulator |
//! | `{episode}/world/start`, `world/goal`, `world/reference` | `Points3D`, `LineStrips3D` (static) | simulator |
//! | `{episode}/world/trajectory` (+ `/current`) | `LineStrips3D`, `Points3D` | simulator |
//! | `{episode}/world/agent` | `Transform3D`: the agent's pose (agent frame: x forward, y left, z up) | simulator |
//! | `{episode}/world/agent/heading` | `Arrows3D`: the heading, labelled in degrees | simulator |
//! | `{episode}/world/agent/candidates` (+ `/rays`) | `Points3D` labelled with the navigator's scores, chosen one marked | edge |
//! | `{episode}/world/left_route` | `Points3D`: where the path first left the reference by more than 3 m | simulator |
//! | `{episode}/world/objects` | `Points3D` with labels | simulator |
//! | `{episode}/route/{off_path_m,limit_m,left_at}` | `Scalars`: distance from the reference, the limit, the step it was crossed | simulator |
//! | `{episode}/graph/perceived`, `graph/imagined` | `GraphNodes` + `GraphEdges` | edge |
//! | `{episode}/bridge/{confidence,psi_a,psi_u,threshold}` | `Scalars`: the trigger's `C_t` and the bridge's terms | edge |
//! | `{episode}/bridge/alignment` | `Scalars`: the bridge's own confidence `1 - bound`, before the progress term caps it | edge |
//! | `{episode}/bridge/requests` | `Scalars`: a point at each plan request | edge |
//! | `{episode}/bridge/detail/{n,m,exponent}` | `Scalars` | edge |
//! | `{episode}/bridge/trigger` | `TextLog` | edge |
//! | `{episode}/decision` | `TextDocument`: candidates, scores, choice | edge |
//! | `{episode}/plan/{chain,reasoning}` | `TextDocument` (the chain marks the active subgoal) | edge |
//! | `{episode}/planner/{latency_ms,rtt_ms,tokens}` | `Scalars` | edge |
//! | `{episode}/cloud/{requests,latency_ms,tokens}` | `TextLog`, `Scalars` | cloud |
//!
//! Time: the `step` sequence timeline (the control step of the observation), plus the
//! SDK's automatic wall-clock `log_time`. Timeline state is per thread in rerun, so every
//! method sets `step` right before its own logs, with no `.await` in between.

pub mod blueprint;
pub mod graphs;

use crate::episode::{DecisionTrace, PlanSource};
use anyhow::{anyhow, Context};
use rerun::external::re_uri::ProxyUri;
use rerun::{EntityPath, EntityPathPart, RecordingStream, RecordingStreamBuilder};
use sfco_shared::graph::PerceivedGraph;
use sfco_shared::msg::{Plan, PlanRequest, Subgoal, Task, Telemetry, Trigger};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::{Arc, Mutex, MutexGuard};

/// Rerun application id of every SFCo-Nav recording.
pub const APP_ID: &str = "sfco_nav";

/// Name of the step timeline.
pub const STEP: &str = "step";

pub use crate::recording::{RecordArgs, RecorderConfig};

/// `host:port` or a full `rerun+http://host:port/proxy` URL, as a proxy URL string.
pub fn proxy_url(addr: &str) -> String {
    if addr.contains("://") {
        addr.to_owned()
    } else {
        format!("rerun+http://{addr}/proxy")
    }
}

/// Creates the folder a file goes into, naming the folder when it cannot.
fn create_parent(path: &Path) -> anyhow::Result<()> {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => {
            std::fs::create_dir_all(dir).with_context(|| {
                format!(
                    "cannot create the folder {} for {}",
                    dir.display(),
                    path.display()
                )
            })
        }
        _ => Ok(()),
    }
}

fn file_sink(path: &Path) -> anyhow::Result<rerun::sink::FileSink> {
    create_parent(path)?;
    // FileSinkError's own message already holds the OS error and the path.
    rerun::sink::FileSink::new(path).map_err(|e| anyhow!("rerun recording file: {e}"))
}

/// Opens a recording stream with the sinks `rrd` and/or `rerun` ask for (None: both off).
/// The folder of `rrd` is created when missing.
pub fn open_stream(
    rrd: Option<&Path>,
    rerun: Option<&str>,
    recording_id: Option<&str>,
) -> anyhow::Result<Option<RecordingStream>> {
    if rrd.is_none() && rerun.is_none() {
        return Ok(None);
    }
    let mut builder = RecordingStreamBuilder::new(APP_ID);
    if let Some(id) = recording_id {
        builder = builder.recording_id(id.to_owned());
    }
    let grpc = |addr: &str| {
        let url = proxy_url(addr);
        ProxyUri::from_str(&url)
            .map(rerun::sink::GrpcSink::new)
            .map_err(|e| anyhow!("--rerun {addr:?}: not a rerun proxy address ({e})"))
    };
    let rec = match (rrd, rerun) {
        (Some(path), None) => builder.set_sinks((file_sink(path)?,)),
        (None, Some(addr)) => builder.set_sinks((grpc(addr)?,)),
        (Some(path), Some(addr)) => builder.set_sinks((file_sink(path)?, grpc(addr)?)),
        (None, None) => return Ok(None),
    }
    .map_err(|e| anyhow!("rerun recording: {e}"))?;
    Ok(Some(rec))
}

/// The entity path `{episode}/{rest}`; the episode id is one path part, escaped as needed.
pub fn entity(episode: &str, rest: &str) -> EntityPath {
    let mut parts = vec![EntityPathPart::new(episode)];
    parts.extend(
        rest.split('/')
            .filter(|p| !p.is_empty())
            .map(EntityPathPart::new),
    );
    EntityPath::new(parts)
}

/// The file name of an episode's recording: its id, with anything but `[A-Za-z0-9_.-]`
/// replaced by `_`.
pub fn episode_file(episode: &str) -> String {
    let safe: String = episode
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{safe}.rrd")
}

/// A stable colour per (normalised) label, so a label has the same colour in the
/// perceived graph, the imagined graph and the 3D view.
pub fn label_color(label: &str) -> rerun::Color {
    let mut h: u32 = 0x811c_9dc5;
    for b in label.bytes() {
        h ^= u32::from(b);
        h = h.wrapping_mul(0x0100_0193);
    }
    let hue = f64::from(h % 360) / 60.0;
    let (s, v) = (0.75, 0.95);
    let c = v * s;
    let x = c * (1.0 - ((hue % 2.0) - 1.0).abs());
    let (r, g, b) = match hue as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    let to = |f: f64| ((f + m) * 255.0).round() as u8;
    rerun::Color::from_rgb(to(r), to(g), to(b))
}

fn rgb(r: u8, g: u8, b: u8) -> rerun::Color {
    rerun::Color::from_rgb(r, g, b)
}

fn grey() -> rerun::Color {
    rgb(150, 150, 150)
}

fn white() -> rerun::Color {
    rgb(255, 255, 255)
}

fn green() -> rerun::Color {
    rgb(40, 220, 90)
}

fn orange() -> rerun::Color {
    rgb(255, 140, 0)
}

fn red() -> rerun::Color {
    rgb(235, 50, 50)
}

fn blue() -> rerun::Color {
    rgb(80, 160, 255)
}

/// Viewpoints within this height of the episode's reference path and goal are drawn as
/// its floor; the rest of the building goes to `world/other_floors`, metres.
const FLOOR_BAND_M: f32 = 1.5;

/// What the episode's outcome text says (the simulator knows it).
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub instruction: String,
    pub success: bool,
    /// How success is judged (e.g. "NE < 3 m").
    pub success_rule: String,
    /// Shortest-path distance from the final viewpoint to the goal, metres.
    pub final_dist_m: f64,
    pub path_m: f64,
    pub steps: u32,
    /// The step at which the path first left the reference, and its distance then.
    pub left_route: Option<(u32, f64)>,
    pub off_route_limit_m: f64,
}

/// The plan table of an episode, as last received.
#[derive(Debug, Clone)]
struct PlanDoc {
    goal: String,
    planner: String,
    source: PlanSource,
    chain: Vec<Subgoal>,
}

impl PlanDoc {
    /// Markdown: the chain, done subgoals ticked, the active one marked and bold.
    fn markdown(&self, active: Option<usize>) -> String {
        let mut md = format!(
            "**goal:** {}  \n**planner:** {} ({:?})\n\n| | # | skill | object | imagined graph |\n|---|---|---|---|---|\n",
            self.goal, self.planner, self.source
        );
        for (i, sg) in self.chain.iter().enumerate() {
            let (mark, b) = match active {
                Some(a) if a == i => ("▶", "**"),
                Some(a) if i > a => ("", ""),
                _ => ("✓", ""),
            };
            md.push_str(&format!(
                "| {mark} | {b}{i}{b} | {b}{}{b} | {b}{}{b} | {} |\n",
                sg.skill,
                sg.object,
                sg.imagined.nodes.join(", ")
            ));
        }
        if active.is_none() {
            md.push_str("\nchain done\n");
        }
        md
    }
}

#[derive(Default)]
struct EpisodeState {
    /// `--rrd-dir`: the episode's own stream while it is open.
    stream: Option<RecordingStream>,
    finished: bool,
    /// Its file could not be opened (reported once).
    failed: bool,
    bounds: Option<([f32; 3], [f32; 3])>,
    has_world: bool,
    plan: Option<PlanDoc>,
    /// The active index the plan table was last logged with.
    plan_active: Option<Option<usize>>,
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

struct Inner {
    sinks: Sinks,
    /// `--rrd-episodes`: None records every episode.
    only: Option<BTreeSet<String>>,
    cfg: RecorderConfig,
    episodes: Mutex<BTreeMap<String, EpisodeState>>,
}

/// Recorders made in this process ([`Recorder::made`]).
static MADE: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// A cheap handle on the run's recordings (clones share them).
#[derive(Clone)]
pub struct Recorder {
    inner: Arc<Inner>,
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
        cfg.validate().map_err(|e| anyhow!(e))?;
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
            }),
        }
    }

    fn episodes(&self) -> MutexGuard<'_, BTreeMap<String, EpisodeState>> {
        self.inner
            .episodes
            .lock()
            .unwrap_or_else(|p| p.into_inner())
    }

    /// Whether `episode` is recorded (`--rrd-episodes`).
    pub fn records(&self, episode: &str) -> bool {
        self.inner.only.as_ref().is_none_or(|o| o.contains(episode))
    }

    /// The stream `episode`'s logs go to: None when it is not recorded, or when its own
    /// file is already complete (late logs of a finished episode are dropped).
    pub fn stream_for(&self, episode: &str) -> Option<RecordingStream> {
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
    fn with_state<R>(&self, episode: &str, f: impl FnOnce(&mut EpisodeState) -> R) -> Option<R> {
        let mut eps = self.episodes();
        eps.get_mut(episode).filter(|e| !e.finished).map(f)
    }

    /// The episode is over: its layout goes in, and (`--rrd-dir`) its file is completed.
    /// Logs of it that come later are dropped from its own file.
    pub fn finish_episode(&self, episode: &str) {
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

    // ---------------------------------------------------------------------------------
    // edge side

    /// The episode's instruction (static).
    pub fn log_task(&self, task: &Task) {
        let Some(rec) = self.stream_for(&task.episode) else {
            return;
        };
        let text = format!(
            "**{}** ({:?}, robot `{}`)\n\n{}",
            task.episode, task.kind, task.robot, task.instruction
        );
        log_static(
            &rec,
            &task.episode,
            "task",
            &rerun::TextDocument::from_markdown(text),
        );
    }

    /// A plan request went out: a `bridge/trigger` event and a `bridge/requests` point
    /// at the request's step (at `C_t` for a low-confidence request, at 1 otherwise).
    pub fn log_request(&self, req: &PlanRequest) {
        let Some(rec) = self.stream_for(&req.episode) else {
            return;
        };
        at(&rec, req.step);
        let (text, level, mark) = match req.trigger {
            Trigger::Initial => (
                format!("plan request {}: initial", req.request_id),
                rerun::TextLogLevel::INFO,
                1.0,
            ),
            Trigger::LowConfidence { confidence } => (
                format!(
                    "plan request {}: low confidence C_t = {confidence:.3}",
                    req.request_id
                ),
                rerun::TextLogLevel::WARN,
                confidence,
            ),
            Trigger::ChainExhausted => (
                format!("plan request {}: chain exhausted", req.request_id),
                rerun::TextLogLevel::WARN,
                1.0,
            ),
        };
        let ep = req.episode.as_str();
        log(
            &rec,
            ep,
            "bridge/trigger",
            &rerun::TextLog::new(text).with_level(level),
        );
        scalar(&rec, ep, "bridge/requests", mark);
    }

    /// One acted step: the bridge's figures, `G^p_t`, the active imagined graph, and
    /// (with `trace`) the candidates with their scores and the plan's active subgoal.
    pub fn log_step(
        &self,
        tel: &Telemetry,
        tau: f64,
        graph: &PerceivedGraph,
        imagined: Option<&Subgoal>,
        trace: Option<&DecisionTrace>,
    ) {
        let ep = tel.episode.as_str();
        let Some(rec) = self.stream_for(ep) else {
            return;
        };
        at(&rec, tel.step);
        let b = &tel.bridge;
        scalar(&rec, ep, "bridge/confidence", b.confidence);
        scalar(&rec, ep, "bridge/alignment", b.alignment());
        scalar(&rec, ep, "bridge/psi_a", b.psi_a);
        scalar(&rec, ep, "bridge/psi_u", b.psi_u);
        scalar(&rec, ep, "bridge/threshold", tau);
        scalar(&rec, ep, "bridge/detail/n", f64::from(b.n));
        scalar(&rec, ep, "bridge/detail/m", f64::from(b.m));
        scalar(&rec, ep, "bridge/detail/exponent", b.exponent);

        let perceived: BTreeSet<&str> = graph.objects.iter().map(|o| o.label.as_str()).collect();
        let imagined_labels: BTreeSet<&str> = imagined
            .map(|s| s.imagined.nodes.iter().map(String::as_str).collect())
            .unwrap_or_default();
        let color = |label: &str| {
            if perceived.contains(label) && imagined_labels.contains(label) {
                label_color(label)
            } else {
                grey()
            }
        };

        // G^p_t: a star around the agent, laid out in the agent frame (forward up).
        let nodes = graphs::perceived(tel.step, &graph.objects, self.inner.cfg.perceived_max);
        let edges: Vec<(String, String)> = nodes
            .iter()
            .skip(1)
            .map(|n| ("agent".to_owned(), n.id.clone()))
            .collect();
        log(
            &rec,
            ep,
            "graph/perceived",
            &rerun::GraphNodes::new(nodes.iter().map(|n| n.id.clone()))
                .with_labels(nodes.iter().map(|n| n.label.clone()))
                .with_colors(
                    nodes
                        .iter()
                        .map(|n| n.object.as_deref().map_or_else(white, color)),
                )
                .with_positions(nodes.iter().map(|n| n.position)),
        );
        log(
            &rec,
            ep,
            "graph/perceived",
            &rerun::GraphEdges::new(edges).with_undirected_edges(),
        );

        // G^i of the subgoal active after this step's decision (once the chain is done,
        // the last one stays on view).
        if let Some(sg) = imagined {
            let g = &sg.imagined;
            let ids: Vec<String> = (g.nodes.iter().enumerate())
                .map(|(i, l)| format!("{l}#{i}"))
                .collect();
            let labels: Vec<String> = (g.nodes.iter().enumerate())
                .map(|(i, l)| {
                    if i == 0 {
                        format!("{} {}", sg.skill, l)
                    } else {
                        l.clone()
                    }
                })
                .collect();
            let colors: Vec<rerun::Color> = g.nodes.iter().map(|l| color(l)).collect();
            let edges: Vec<(String, String)> = (g.edges.iter())
                .filter_map(|[a, b]| {
                    Some((
                        ids.get(usize::from(*a))?.clone(),
                        ids.get(usize::from(*b))?.clone(),
                    ))
                })
                .collect();
            let positions = graphs::imagined(&labels);
            log(
                &rec,
                ep,
                "graph/imagined",
                &rerun::GraphNodes::new(ids)
                    .with_labels(labels)
                    .with_colors(colors)
                    .with_positions(positions),
            );
            log(
                &rec,
                ep,
                "graph/imagined",
                &rerun::GraphEdges::new(edges).with_undirected_edges(),
            );
        }

        if let Some(trace) = trace {
            self.log_decision(&rec, tel, trace);
        }
    }

    /// The candidates of a step in the agent frame, labelled with the navigator's scores,
    /// the chosen one marked; the same as a table; and the plan table's active row.
    fn log_decision(&self, rec: &RecordingStream, tel: &Telemetry, trace: &DecisionTrace) {
        let ep = tel.episode.as_str();
        let score_of = |id: &str| trace.scores.iter().find(|(c, _)| c == id).map(|(_, s)| *s);
        let chosen = |id: &str| trace.chosen.as_deref() == Some(id);
        let label = |id: &str| match (score_of(id), chosen(id)) {
            (Some(s), true) => format!("▶ {s:.2}"),
            (Some(s), false) => format!("{s:.2}"),
            (None, true) => "▶ chosen".to_owned(),
            (None, false) => String::new(),
        };
        let cands = &trace.candidates;
        log(
            rec,
            ep,
            "world/agent/candidates",
            &rerun::Points3D::new(cands.iter().map(|c| c.position_m))
                .with_radii(
                    cands
                        .iter()
                        .map(|c| if chosen(&c.id) { 0.22 } else { 0.14 }),
                )
                .with_colors(
                    cands
                        .iter()
                        .map(|c| if chosen(&c.id) { orange() } else { blue() }),
                )
                .with_labels(cands.iter().map(|c| label(&c.id))),
        );
        log(
            rec,
            ep,
            "world/agent/candidates/rays",
            &rerun::LineStrips3D::new(cands.iter().map(|c| vec![[0.0, 0.0, 0.0], c.position_m]))
                .with_radii(
                    cands
                        .iter()
                        .map(|c| if chosen(&c.id) { 0.03 } else { 0.012 }),
                )
                .with_colors(
                    cands
                        .iter()
                        .map(|c| if chosen(&c.id) { orange() } else { blue() }),
                ),
        );

        let mut md = format!(
            "**step {}** at `{}`  \n**subgoal:** {}\n\n",
            tel.step,
            short_id(&tel.at),
            tel.subgoal.as_deref().unwrap_or("none (chain done)")
        );
        if let Some((made, budget)) = trace.pace {
            md.push_str(&format!(
                "**moves:** {made} made of the route's budget of {budget}\n\n"
            ));
        }
        if trace.scores.is_empty() {
            md.push_str("no scored choice this step (a planned stop or a hop towards the goal on the map)\n\n");
        }
        md.push_str("| | candidate | bearing | dist | score |\n|---|---|---|---|---|\n");
        let mut rows: Vec<&sfco_shared::msg::Candidate> = cands.iter().collect();
        rows.sort_by(|a, b| {
            let s = |c: &sfco_shared::msg::Candidate| score_of(&c.id).unwrap_or(f32::NEG_INFINITY);
            s(b).total_cmp(&s(a)).then_with(|| a.id.cmp(&b.id))
        });
        for c in rows {
            let deg = c.bearing_rad.to_degrees();
            let side = if deg > 1.0 {
                "left"
            } else if deg < -1.0 {
                "right"
            } else {
                "ahead"
            };
            md.push_str(&format!(
                "| {} | `{}` | {:.0}° {side} | {:.1} m | {} |\n",
                if chosen(&c.id) { "▶" } else { "" },
                short_id(&c.id),
                deg.abs(),
                c.dist_m,
                score_of(&c.id).map_or_else(|| "-".to_owned(), |s| format!("{s:.2}")),
            ));
        }
        if trace.chosen.is_none() {
            md.push_str("\n**stop**\n");
        }
        log(rec, ep, "decision", &rerun::TextDocument::from_markdown(md));

        // The plan table, re-logged when the active subgoal moved.
        let doc = self.with_state(ep, |e| {
            let changed = e.plan_active != Some(trace.active);
            e.plan_active = Some(trace.active);
            e.plan.clone().filter(|_| changed)
        });
        if let Some(Some(plan)) = doc {
            log(
                rec,
                ep,
                "plan/chain",
                &rerun::TextDocument::from_markdown(plan.markdown(trace.active)),
            );
        }
    }

    /// A new plan arrived for the request made at `step`.
    pub fn log_plan(&self, episode: &str, step: u32, plan: &Plan, source: PlanSource, rtt_ms: f64) {
        let Some(rec) = self.stream_for(episode) else {
            return;
        };
        at(&rec, step);
        let doc = PlanDoc {
            goal: plan.goal.clone(),
            planner: plan.planner.clone(),
            source,
            chain: plan.chain.clone(),
        };
        let active = (!plan.chain.is_empty()).then_some(0);
        log(
            &rec,
            episode,
            "plan/chain",
            &rerun::TextDocument::from_markdown(doc.markdown(active)),
        );
        self.with_state(episode, |e| {
            e.plan = Some(doc);
            e.plan_active = Some(active);
        });
        log(
            &rec,
            episode,
            "plan/reasoning",
            &rerun::TextDocument::new(plan.reasoning.clone()),
        );
        scalar(&rec, episode, "planner/latency_ms", plan.usage.latency_ms);
        scalar(&rec, episode, "planner/rtt_ms", rtt_ms);
        scalar(
            &rec,
            episode,
            "planner/tokens",
            f64::from(plan.usage.prompt_tokens) + f64::from(plan.usage.completion_tokens),
        );
    }

    // ---------------------------------------------------------------------------------
    // world side (the simulator, which knows the scan)

    /// The scan's nav graph (the episode's floor, and the other floors apart), the
    /// start, the goal and the reference path (static), world frame.
    pub fn log_nav_graph(
        &self,
        episode: &str,
        positions_m: &[[f32; 3]],
        labels: &[String],
        edges: &[[usize; 2]],
        goal_m: Option<[f32; 3]>,
        reference_m: &[[f32; 3]],
    ) {
        let Some(rec) = self.stream_for(episode) else {
            return;
        };
        // The episode's floor: heights near those of the reference path and the goal.
        let heights = reference_m.iter().chain(goal_m.iter()).map(|p| p[2]);
        let (lo, hi) = heights.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), z| {
            (a.min(z), b.max(z))
        });
        let on_floor = |p: &[f32; 3]| {
            !lo.is_finite() || (lo - FLOOR_BAND_M..=hi + FLOOR_BAND_M).contains(&p[2])
        };
        let here: Vec<bool> = positions_m.iter().map(on_floor).collect();
        self.with_state(episode, |e| {
            e.has_world = true;
            e.grow(reference_m);
            e.grow(&goal_m.into_iter().collect::<Vec<_>>());
        });

        // Matterport world frame: z up.
        log_static(
            &rec,
            episode,
            "world",
            &rerun::ViewCoordinates::RIGHT_HAND_Z_UP(),
        );
        for (floor, rest) in [(true, "world/nav_graph"), (false, "world/other_floors")] {
            let idx: Vec<usize> = (0..positions_m.len())
                .filter(|&i| here[i] == floor)
                .collect();
            if idx.is_empty() {
                continue;
            }
            let color = if floor { grey() } else { rgb(90, 90, 90) };
            log_static(
                &rec,
                episode,
                rest,
                &rerun::Points3D::new(idx.iter().map(|&i| positions_m[i]))
                    .with_radii([0.08])
                    .with_colors([color])
                    .with_labels(
                        idx.iter()
                            .map(|&i| labels.get(i).cloned().unwrap_or_default()),
                    )
                    .with_show_labels(false),
            );
            let strips: Vec<Vec<[f32; 3]>> = edges
                .iter()
                .filter(|[a, b]| {
                    let both = here.get(*a).copied().unwrap_or(false)
                        && here.get(*b).copied().unwrap_or(false);
                    both == floor
                })
                .filter_map(|[a, b]| Some(vec![*positions_m.get(*a)?, *positions_m.get(*b)?]))
                .collect();
            log_static(
                &rec,
                episode,
                &format!("{rest}/edges"),
                &rerun::LineStrips3D::new(strips)
                    .with_radii([0.015])
                    .with_colors([color]),
            );
        }
        if let Some(start) = reference_m.first() {
            log_static(
                &rec,
                episode,
                "world/start",
                &rerun::Points3D::new([*start])
                    .with_radii([0.25])
                    .with_colors([white()])
                    .with_labels(["start"]),
            );
        }
        if let Some(goal) = goal_m {
            log_static(
                &rec,
                episode,
                "world/goal",
                &rerun::Points3D::new([goal])
                    .with_radii([0.3])
                    .with_colors([green()])
                    .with_labels(["goal"]),
            );
        }
        if reference_m.len() > 1 {
            log_static(
                &rec,
                episode,
                "world/reference",
                &rerun::LineStrips3D::new([reference_m.to_vec()])
                    .with_radii([0.05])
                    .with_colors([green()]),
            );
        }
    }

    /// The agent's path so far (start first) and where it is now, at `step`.
    pub fn log_trajectory(&self, episode: &str, step: u32, path_m: &[[f32; 3]]) {
        let Some(rec) = self.stream_for(episode) else {
            return;
        };
        self.with_state(episode, |e| e.grow(path_m));
        at(&rec, step);
        log(
            &rec,
            episode,
            "world/trajectory",
            &rerun::LineStrips3D::new([path_m.to_vec()])
                .with_radii([0.06])
                .with_colors([orange()]),
        );
        if let Some(now) = path_m.last() {
            log(
                &rec,
                episode,
                "world/trajectory/current",
                &rerun::Points3D::new([*now])
                    .with_radii([0.2])
                    .with_colors([orange()])
                    .with_labels([format!("t={step}")]),
            );
        }
    }

    /// The agent's pose at `step`: `world/agent` (x forward, y left, z up) at
    /// `position_m`, facing simulator heading `heading_rad` (clockwise from world +y),
    /// and its heading arrow. The edge's candidates are drawn in this frame.
    pub fn log_agent(&self, episode: &str, step: u32, position_m: [f32; 3], heading_rad: f64) {
        let Some(rec) = self.stream_for(episode) else {
            return;
        };
        at(&rec, step);
        // Forward (sin h, cos h) is the x axis turned by pi/2 - h about z.
        let yaw = (std::f64::consts::FRAC_PI_2 - heading_rad) as f32;
        log(
            &rec,
            episode,
            "world/agent",
            &rerun::Transform3D::from_translation_rotation(
                position_m,
                rerun::RotationAxisAngle::new([0.0, 0.0, 1.0], rerun::Angle::from_radians(yaw)),
            ),
        );
        let deg = heading_rad.to_degrees().rem_euclid(360.0);
        log(
            &rec,
            episode,
            "world/agent/heading",
            &rerun::Arrows3D::from_vectors([[1.2, 0.0, 0.0]])
                .with_radii([0.04])
                .with_colors([white()])
                .with_labels([format!("heading {deg:.0}°")]),
        );
    }

    /// The path's distance from the reference at `step`, the limit, and (`left`) the
    /// marks of the step it first went past the limit, at `position_m`.
    pub fn log_route(
        &self,
        episode: &str,
        step: u32,
        off_path_m: f64,
        limit_m: f64,
        left: Option<[f32; 3]>,
    ) {
        let Some(rec) = self.stream_for(episode) else {
            return;
        };
        at(&rec, step);
        scalar(&rec, episode, "route/off_path_m", off_path_m);
        scalar(&rec, episode, "route/limit_m", limit_m);
        if let Some(p) = left {
            scalar(&rec, episode, "route/left_at", off_path_m);
            // A pin above the spot, so its label clears the agent's.
            let top = [p[0], p[1], p[2] + 1.0];
            log(
                &rec,
                episode,
                "world/left_route/pin",
                &rerun::LineStrips3D::new([vec![p, top]])
                    .with_radii([0.03])
                    .with_colors([red()]),
            );
            log(
                &rec,
                episode,
                "world/left_route",
                &rerun::Points3D::new([top])
                    .with_radii([0.35])
                    .with_colors([red()])
                    .with_labels([format!(
                        "left the route at t={step} ({off_path_m:.1} m off)"
                    )]),
            );
            log(
                &rec,
                episode,
                "events",
                &rerun::TextLog::new(format!(
                    "step {step}: left the reference route, {off_path_m:.1} m from its nearest viewpoint (limit {limit_m:.0} m)"
                ))
                .with_level(rerun::TextLogLevel::WARN),
            );
        }
    }

    /// A simulator event on the episode's log at `step`.
    pub fn log_event(&self, episode: &str, step: u32, text: &str) {
        let Some(rec) = self.stream_for(episode) else {
            return;
        };
        at(&rec, step);
        log(
            &rec,
            episode,
            "events",
            &rerun::TextLog::new(text.to_owned()).with_level(rerun::TextLogLevel::INFO),
        );
    }

    /// The end of the episode at `step`: the candidates are cleared (the agent no longer
    /// chooses), and the outcome text (static) and an end event go in.
    pub fn log_outcome(&self, episode: &str, step: u32, o: &Outcome) {
        let Some(rec) = self.stream_for(episode) else {
            return;
        };
        at(&rec, step);
        log(
            &rec,
            episode,
            "world/agent/candidates",
            &rerun::Clear::recursive(),
        );
        let verdict = if o.success { "success" } else { "failure" };
        let route = match o.left_route {
            Some((s, d)) => format!(
                "left the reference route at **step {s}** ({d:.1} m from its nearest viewpoint; limit {:.0} m)",
                o.off_route_limit_m
            ),
            None => format!(
                "stayed within {:.0} m of the reference route",
                o.off_route_limit_m
            ),
        };
        let md = format!(
            "**{episode}**\n\n{}\n\n---\n\n**{}** (success: {}): ended **{:.1} m** from the goal after {} steps, {:.1} m walked.  \n{route}.\n",
            o.instruction,
            verdict.to_uppercase(),
            o.success_rule,
            o.final_dist_m,
            o.steps,
            o.path_m
        );
        log_static(
            &rec,
            episode,
            "outcome",
            &rerun::TextDocument::from_markdown(md),
        );
        let level = if o.success {
            rerun::TextLogLevel::INFO
        } else {
            rerun::TextLogLevel::WARN
        };
        log(
            &rec,
            episode,
            "events",
            &rerun::TextLog::new(format!(
                "step {step}: episode over, {verdict}, {:.1} m from the goal",
                o.final_dist_m
            ))
            .with_level(level),
        );
    }

    /// The objects detected at `step`, at their (triangulated) world positions.
    pub fn log_objects(&self, episode: &str, step: u32, objects: &[([f32; 3], String)]) {
        let Some(rec) = self.stream_for(episode) else {
            return;
        };
        at(&rec, step);
        log(
            &rec,
            episode,
            "world/objects",
            &rerun::Points3D::new(objects.iter().map(|(p, _)| *p))
                .with_radii([0.12])
                .with_colors(objects.iter().map(|(_, l)| label_color(l)))
                .with_labels(objects.iter().map(|(_, l)| l.clone()))
                // Dozens of names on top of each other: the perceived graph names
                // them (same colours); hovering shows one.
                .with_show_labels(false),
        );
    }
}

/// The first characters of a long viewpoint id.
fn short_id(id: &str) -> &str {
    id.get(..8).unwrap_or(id)
}

fn open_episode_file(
    dir: &Path,
    recording_id: Option<&str>,
    episode: &str,
) -> anyhow::Result<RecordingStream> {
    let path = dir.join(episode_file(episode));
    let mut builder = RecordingStreamBuilder::new(APP_ID);
    if let Some(id) = recording_id {
        builder = builder.recording_id(format!("{id}-{episode}"));
    }
    builder
        .set_sinks((file_sink(&path)?,))
        .map_err(|e| anyhow!("rerun recording {}: {e}", path.display()))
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

fn at(rec: &RecordingStream, step: u32) {
    rec.set_time_sequence(STEP, i64::from(step));
}

fn log<A: ?Sized + rerun::AsComponents>(
    rec: &RecordingStream,
    episode: &str,
    rest: &str,
    what: &A,
) {
    if let Err(e) = rec.log(entity(episode, rest), what) {
        tracing::warn!(%e, rest, "rerun log failed");
    }
}

fn log_static<A: ?Sized + rerun::AsComponents>(
    rec: &RecordingStream,
    episode: &str,
    rest: &str,
    what: &A,
) {
    if let Err(e) = rec.log_static(entity(episode, rest), what) {
        tracing::warn!(%e, rest, "rerun log failed");
    }
}

fn scalar(rec: &RecordingStream, episode: &str, rest: &str, v: f64) {
    if v.is_finite() {
        log(rec, episode, rest, &rerun::Scalars::single(v));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entity_paths_keep_the_episode_as_one_part() {
        assert_eq!(
            entity("4332_0", "bridge/confidence").to_string(),
            "/4332_0/bridge/confidence"
        );
        assert_eq!(entity("a/b", "x").len(), 2);
    }

    #[test]
    fn episode_files_are_safe_names() {
        assert_eq!(episode_file("4332_0"), "4332_0.rrd");
        assert_eq!(episode_file("../a b"), ".._a_b.rrd");
    }

    #[test]
    fn proxy_urls() {
        assert_eq!(
            proxy_url("127.0.0.1:9876"),
            "rerun+http://127.0.0.1:9876/proxy"
        );
        assert_eq!(
            proxy_url("rerun+http://h:1/proxy"),
            "rerun+http://h:1/proxy"
        );
        assert!(ProxyUri::from_str(&proxy_url("127.0.0.1:9876")).is_ok());
    }

    #[test]
    fn label_colours_are_stable_and_distinct() {
        assert_eq!(label_color("sofa"), label_color("sofa"));
        assert_ne!(label_color("sofa"), label_color("table"));
    }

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
    fn a_file_in_a_missing_folder_gets_its_folder_and_an_unwritable_one_is_named() {
        let base = std::env::temp_dir().join(format!("sfco-rec-unit-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        let file = base.join("a/b/run.rrd");
        let rec = open_stream(Some(&file), None, None).unwrap().unwrap();
        drop(rec);
        assert!(file.exists());
        // A folder that cannot be made: its would-be parent is a file.
        let blocked = file.join("x.rrd");
        let err = format!("{:#}", open_stream(Some(&blocked), None, None).unwrap_err());
        assert!(err.contains("cannot create the folder"), "{err}");
        assert!(err.contains(&file.display().to_string()), "{err}");
        let _ = std::fs::remove_dir_all(&base);
    }

    #[test]
    fn plan_tables_mark_the_active_subgoal() {
        let sg = |o: &str| Subgoal {
            object: o.into(),
            skill: sfco_shared::msg::Skill::Approach,
            imagined: Default::default(),
        };
        let doc = PlanDoc {
            goal: "sofa".into(),
            planner: "rules".into(),
            source: PlanSource::Cloud,
            chain: vec![sg("door"), sg("table"), sg("sofa")],
        };
        let md = doc.markdown(Some(1));
        assert!(md.contains("| ✓ | 0 | approach | door |"), "{md}");
        assert!(
            md.contains("| ▶ | **1** | **approach** | **table** |"),
            "{md}"
        );
        assert!(md.contains("|  | 2 | approach | sofa |"), "{md}");
        assert!(doc.markdown(None).contains("chain done"));
    }

    #[test]
    fn memory_recording_takes_a_step() {
        let (rec, storage) = RecordingStreamBuilder::new(APP_ID).memory().unwrap();
        let r = Recorder::from_stream(rec);
        let tel = Telemetry {
            robot: "r1".into(),
            episode: "e1".into(),
            step: 3,
            at: "vp".into(),
            bridge: Default::default(),
            triggered: false,
            subgoal: None,
            step_us: 0,
        };
        r.log_step(&tel, 0.85, &PerceivedGraph::default(), None, None);
        r.finish_run();
        assert!(!storage.take().is_empty());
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
