//! Rerun recordings of what a robot perceived, imagined and decided.
//!
//! Off by default: the shells hold an `Option<Recorder>` and only call in when it is
//! `Some`, so a run without `--rrd`/`--rerun` pays one branch per step and nothing else.
//!
//! One recording per run (application id [`APP_ID`]); every entity sits under the
//! episode's id, so several episodes (and several robots driving in parallel) share one
//! file without mixing:
//!
//! | entity | archetype | logged by |
//! |---|---|---|
//! | `{episode}/task` | `TextDocument` (static) | edge |
//! | `{episode}/world` | `ViewCoordinates` (z up, static) | simulator |
//! | `{episode}/world/nav_graph` (+ `/edges`) | `Points3D` + `LineStrips3D` (static) | simulator |
//! | `{episode}/world/goal`, `world/reference` | `Points3D`, `LineStrips3D` (static) | simulator |
//! | `{episode}/world/trajectory` (+ `/current`) | `LineStrips3D`, `Points3D` | simulator |
//! | `{episode}/world/objects` | `Points3D` with labels | simulator |
//! | `{episode}/graph/perceived`, `graph/imagined` | `GraphNodes` + `GraphEdges` | edge |
//! | `{episode}/bridge/{confidence,psi_a,psi_u,threshold}` | `Scalars` | edge |
//! | `{episode}/bridge/detail/{n,m,exponent}` | `Scalars` | edge |
//! | `{episode}/bridge/trigger` | `TextLog` | edge |
//! | `{episode}/plan/{chain,reasoning}` | `TextDocument` | edge |
//! | `{episode}/planner/{latency_ms,rtt_ms,tokens}` | `Scalars` | edge |
//! | `{episode}/cloud/{requests,latency_ms,tokens}` | `TextLog`, `Scalars` | cloud |
//!
//! Time: the `step` sequence timeline (the control step of the observation), plus the
//! SDK's automatic wall-clock `log_time`. Timeline state is per thread in rerun, so every
//! method sets `step` right before its own logs, with no `.await` in between.

use crate::core::PlanSource;
use anyhow::{anyhow, Context};
use rerun::external::re_uri::ProxyUri;
use rerun::{EntityPath, EntityPathPart, RecordingStream, RecordingStreamBuilder};
use sfco_shared::graph::PerceivedGraph;
use sfco_shared::msg::{Plan, PlanRequest, Subgoal, Task, Telemetry, Trigger};
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::str::FromStr;

/// Rerun application id of every SFCo-Nav recording.
pub const APP_ID: &str = "sfco_nav";

/// Name of the step timeline.
pub const STEP: &str = "step";

/// Recording flags, shared by `sfco-edge`, `sfco-sim eval` and `sfco-sim serve`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct RecordArgs {
    /// Save a Rerun recording of the run to this .rrd file
    #[arg(long, value_name = "FILE")]
    pub rrd: Option<PathBuf>,
    /// Stream a Rerun recording to a running viewer: host:port or
    /// rerun+http://host:port/proxy (the viewer's default is 127.0.0.1:9876)
    #[arg(long, value_name = "ADDR")]
    pub rerun: Option<String>,
    /// Rerun recording id; give sfco-cloud (and other processes) the same one to merge
    /// their logs into one recording [default: random]
    #[arg(long, value_name = "ID", env = "SFCO_RECORDING_ID")]
    pub recording_id: Option<String>,
}

impl RecordArgs {
    pub fn is_on(&self) -> bool {
        self.rrd.is_some() || self.rerun.is_some()
    }
}

/// `host:port` or a full `rerun+http://host:port/proxy` URL, as a proxy URL string.
pub fn proxy_url(addr: &str) -> String {
    if addr.contains("://") {
        addr.to_owned()
    } else {
        format!("rerun+http://{addr}/proxy")
    }
}

/// Opens a recording stream with the sinks `rrd` and/or `rerun` ask for (None: both off).
pub fn open_stream(
    rrd: Option<&std::path::Path>,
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
    let file = |path: &std::path::Path| {
        rerun::sink::FileSink::new(path)
            .with_context(|| format!("rerun recording file {}", path.display()))
    };
    let grpc = |addr: &str| {
        let url = proxy_url(addr);
        ProxyUri::from_str(&url)
            .map(rerun::sink::GrpcSink::new)
            .map_err(|e| anyhow!("--rerun {addr:?}: not a rerun proxy address ({e})"))
    };
    let rec = match (rrd, rerun) {
        (Some(path), None) => builder.set_sinks((file(path)?,)),
        (None, Some(addr)) => builder.set_sinks((grpc(addr)?,)),
        (Some(path), Some(addr)) => builder.set_sinks((file(path)?, grpc(addr)?)),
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

fn grey() -> rerun::Color {
    rerun::Color::from_rgb(150, 150, 150)
}

fn white() -> rerun::Color {
    rerun::Color::from_rgb(255, 255, 255)
}

/// Graph-view pixels per metre for the perceived star graph.
const GRAPH_PX_PER_M: f32 = 40.0;

/// A cheap handle on one recording (clones share the stream).
#[derive(Clone)]
pub struct Recorder {
    rec: RecordingStream,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder").finish_non_exhaustive()
    }
}

impl Recorder {
    /// The recorder the flags ask for; `None` when recording is off.
    pub fn open(args: &RecordArgs) -> anyhow::Result<Option<Recorder>> {
        Ok(open_stream(
            args.rrd.as_deref(),
            args.rerun.as_deref(),
            args.recording_id.as_deref(),
        )?
        .map(Recorder::from_stream))
    }

    pub fn from_stream(rec: RecordingStream) -> Recorder {
        Recorder { rec }
    }

    pub fn stream(&self) -> &RecordingStream {
        &self.rec
    }

    /// Writes out what is buffered (the file is complete once the last clone is dropped).
    pub fn flush(&self) {
        if let Err(e) = self.rec.flush_blocking() {
            tracing::warn!(%e, "rerun flush failed");
        }
    }

    fn at(&self, step: u32) {
        self.rec.set_time_sequence(STEP, i64::from(step));
    }

    fn log<A: ?Sized + rerun::AsComponents>(&self, episode: &str, rest: &str, what: &A) {
        if let Err(e) = self.rec.log(entity(episode, rest), what) {
            tracing::warn!(%e, rest, "rerun log failed");
        }
    }

    fn log_static<A: ?Sized + rerun::AsComponents>(&self, episode: &str, rest: &str, what: &A) {
        if let Err(e) = self.rec.log_static(entity(episode, rest), what) {
            tracing::warn!(%e, rest, "rerun log failed");
        }
    }

    fn scalar(&self, episode: &str, rest: &str, v: f64) {
        if v.is_finite() {
            self.log(episode, rest, &rerun::Scalars::single(v));
        }
    }

    // ---------------------------------------------------------------------------------
    // edge side

    /// The episode's instruction (static).
    pub fn log_task(&self, task: &Task) {
        let text = format!(
            "**{}** ({:?}, robot `{}`)\n\n{}",
            task.episode, task.kind, task.robot, task.instruction
        );
        self.log_static(
            &task.episode,
            "task",
            &rerun::TextDocument::from_markdown(text),
        );
    }

    /// A plan request went out: a `bridge/trigger` event at the request's step.
    pub fn log_request(&self, req: &PlanRequest) {
        self.at(req.step);
        let (text, level) = match req.trigger {
            Trigger::Initial => (
                format!("plan request {}: initial", req.request_id),
                rerun::TextLogLevel::INFO,
            ),
            Trigger::LowConfidence { confidence } => (
                format!(
                    "plan request {}: low confidence C_t = {confidence:.3}",
                    req.request_id
                ),
                rerun::TextLogLevel::WARN,
            ),
            Trigger::ChainExhausted => (
                format!("plan request {}: chain exhausted", req.request_id),
                rerun::TextLogLevel::WARN,
            ),
        };
        self.log(
            &req.episode,
            "bridge/trigger",
            &rerun::TextLog::new(text).with_level(level),
        );
    }

    /// One acted step: the bridge's figures, `G^p_t` and the active imagined graph.
    pub fn log_step(
        &self,
        tel: &Telemetry,
        tau: f64,
        graph: &PerceivedGraph,
        imagined: Option<&Subgoal>,
    ) {
        let ep = tel.episode.as_str();
        self.at(tel.step);
        let b = &tel.bridge;
        self.scalar(ep, "bridge/confidence", b.confidence);
        self.scalar(ep, "bridge/psi_a", b.psi_a);
        self.scalar(ep, "bridge/psi_u", b.psi_u);
        self.scalar(ep, "bridge/threshold", tau);
        self.scalar(ep, "bridge/detail/n", f64::from(b.n));
        self.scalar(ep, "bridge/detail/m", f64::from(b.m));
        self.scalar(ep, "bridge/detail/exponent", b.exponent);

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
        let mut ids = vec!["agent".to_owned()];
        let mut labels = vec![format!("t={}", tel.step)];
        let mut colors = vec![white()];
        let mut positions = vec![[0.0f32, 0.0]];
        let mut edges = Vec::with_capacity(graph.objects.len());
        for (i, o) in graph.objects.iter().enumerate() {
            let id = format!("{}#{i}", o.label);
            edges.push(("agent".to_owned(), id.clone()));
            ids.push(id);
            labels.push(format!("{} {:.1} m", o.label, o.dist_m));
            colors.push(color(&o.label));
            positions.push([
                -o.position_m[1] * GRAPH_PX_PER_M,
                -o.position_m[0] * GRAPH_PX_PER_M,
            ]);
        }
        self.log(
            ep,
            "graph/perceived",
            &rerun::GraphNodes::new(ids)
                .with_labels(labels)
                .with_colors(colors)
                .with_positions(positions),
        );
        self.log(
            ep,
            "graph/perceived",
            &rerun::GraphEdges::new(edges).with_undirected_edges(),
        );

        // G^i of the subgoal active after this step's decision.
        let (ids, labels, colors, edges) = match imagined {
            Some(sg) => {
                let g = &sg.imagined;
                let ids: Vec<String> = g
                    .nodes
                    .iter()
                    .enumerate()
                    .map(|(i, l)| format!("{l}#{i}"))
                    .collect();
                let labels: Vec<String> = g
                    .nodes
                    .iter()
                    .enumerate()
                    .map(|(i, l)| {
                        if i == 0 {
                            format!("{} {}", sg.skill, l)
                        } else {
                            l.clone()
                        }
                    })
                    .collect();
                let colors: Vec<rerun::Color> = g.nodes.iter().map(|l| color(l)).collect();
                let edges: Vec<(String, String)> = g
                    .edges
                    .iter()
                    .filter_map(|[a, b]| {
                        Some((
                            ids.get(usize::from(*a))?.clone(),
                            ids.get(usize::from(*b))?.clone(),
                        ))
                    })
                    .collect();
                (ids, labels, colors, edges)
            }
            None => Default::default(),
        };
        self.log(
            ep,
            "graph/imagined",
            &rerun::GraphNodes::new(ids)
                .with_labels(labels)
                .with_colors(colors),
        );
        self.log(
            ep,
            "graph/imagined",
            &rerun::GraphEdges::new(edges).with_undirected_edges(),
        );
    }

    /// A new plan arrived for the request made at `step`.
    pub fn log_plan(&self, episode: &str, step: u32, plan: &Plan, source: PlanSource, rtt_ms: f64) {
        self.at(step);
        let mut chain = format!(
            "**goal:** {}  \n**planner:** {} ({:?})\n\n| # | skill | object | imagined graph |\n|---|---|---|---|\n",
            plan.goal, plan.planner, source
        );
        for (i, sg) in plan.chain.iter().enumerate() {
            chain.push_str(&format!(
                "| {i} | {} | {} | {} |\n",
                sg.skill,
                sg.object,
                sg.imagined.nodes.join(", ")
            ));
        }
        self.log(
            episode,
            "plan/chain",
            &rerun::TextDocument::from_markdown(chain),
        );
        self.log(
            episode,
            "plan/reasoning",
            &rerun::TextDocument::new(plan.reasoning.clone()),
        );
        self.scalar(episode, "planner/latency_ms", plan.usage.latency_ms);
        self.scalar(episode, "planner/rtt_ms", rtt_ms);
        self.scalar(
            episode,
            "planner/tokens",
            f64::from(plan.usage.prompt_tokens) + f64::from(plan.usage.completion_tokens),
        );
    }

    // ---------------------------------------------------------------------------------
    // world side (the simulator, which knows the scan)

    /// The scan's nav graph, the goal and the reference path (static), world frame.
    pub fn log_nav_graph(
        &self,
        episode: &str,
        positions_m: &[[f32; 3]],
        labels: &[String],
        edges: &[[usize; 2]],
        goal_m: Option<[f32; 3]>,
        reference_m: &[[f32; 3]],
    ) {
        // Matterport world frame: z up.
        self.log_static(episode, "world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP());
        self.log_static(
            episode,
            "world/nav_graph",
            &rerun::Points3D::new(positions_m.iter().copied())
                .with_radii([0.08])
                .with_colors([grey()])
                .with_labels(labels.iter().cloned())
                .with_show_labels(false),
        );
        let strips: Vec<Vec<[f32; 3]>> = edges
            .iter()
            .filter_map(|[a, b]| Some(vec![*positions_m.get(*a)?, *positions_m.get(*b)?]))
            .collect();
        self.log_static(
            episode,
            "world/nav_graph/edges",
            &rerun::LineStrips3D::new(strips)
                .with_radii([0.015])
                .with_colors([grey()]),
        );
        if let Some(goal) = goal_m {
            self.log_static(
                episode,
                "world/goal",
                &rerun::Points3D::new([goal])
                    .with_radii([0.25])
                    .with_colors([rerun::Color::from_rgb(40, 220, 90)])
                    .with_labels(["goal"]),
            );
        }
        if reference_m.len() > 1 {
            self.log_static(
                episode,
                "world/reference",
                &rerun::LineStrips3D::new([reference_m.to_vec()])
                    .with_radii([0.03])
                    .with_colors([rerun::Color::from_rgb(40, 220, 90)]),
            );
        }
    }

    /// The agent's path so far (start first) and where it is now, at `step`.
    pub fn log_trajectory(&self, episode: &str, step: u32, path_m: &[[f32; 3]]) {
        self.at(step);
        let orange = rerun::Color::from_rgb(255, 140, 0);
        self.log(
            episode,
            "world/trajectory",
            &rerun::LineStrips3D::new([path_m.to_vec()])
                .with_radii([0.05])
                .with_colors([orange]),
        );
        if let Some(now) = path_m.last() {
            self.log(
                episode,
                "world/trajectory/current",
                &rerun::Points3D::new([*now])
                    .with_radii([0.2])
                    .with_colors([orange])
                    .with_labels([format!("t={step}")]),
            );
        }
    }

    /// The objects detected at `step`, at their (triangulated) world positions.
    pub fn log_objects(&self, episode: &str, step: u32, objects: &[([f32; 3], String)]) {
        self.at(step);
        self.log(
            episode,
            "world/objects",
            &rerun::Points3D::new(objects.iter().map(|(p, _)| *p))
                .with_radii([0.12])
                .with_colors(objects.iter().map(|(_, l)| label_color(l)))
                .with_labels(objects.iter().map(|(_, l)| l.clone())),
        );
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
        assert!(open_stream(None, None, None).unwrap().is_none());
        assert!(Recorder::open(&RecordArgs::default()).unwrap().is_none());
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
        r.log_step(&tel, 0.85, &PerceivedGraph::default(), None);
        r.flush();
        assert!(!storage.take().is_empty());
    }
}
