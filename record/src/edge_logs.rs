//! What the edge logs: the task, its plan requests, every acted step (the bridge's
//! figures, the perceived and imagined graphs, the navigator's decision) and its plans.

use crate::graphs;
use crate::palette::{blue, grey, label_color, orange, white};
use crate::plan_table::PlanDoc;
use crate::recorder::Recorder;
use crate::stream::{at, log, log_static, scalar};
use rerun::RecordingStream;
use sfco_shared::graph::PerceivedGraph;
use sfco_shared::msg::{Plan, PlanRequest, Subgoal, Task, Telemetry, Trigger};
use sfco_shared::trace::{DecisionTrace, PlanSource};
use std::collections::BTreeSet;

impl Recorder {
    /// The episode's instruction (static).
    pub fn log_task(&self, task: &Task) {
        let Some(rec) = self.stream_for(&task.episode) else {
            return;
        };
        let ep = self.name(&task.episode);
        let text = format!(
            "**{ep}** ({:?}, robot `{}`)\n\n{}",
            task.kind, task.robot, task.instruction
        );
        log_static(&rec, &ep, "task", &rerun::TextDocument::from_markdown(text));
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
        let ep = self.name(&req.episode);
        let ep = ep.as_str();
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
        let ep = self.name(&tel.episode);
        let ep = ep.as_str();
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
        let ep = self.name(&tel.episode);
        let ep = ep.as_str();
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
        let episode = self.name(episode);
        let episode = episode.as_str();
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
}

/// The first characters of a long viewpoint id.
fn short_id(id: &str) -> &str {
    id.get(..8).unwrap_or(id)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stream::APP_ID;
    use rerun::RecordingStreamBuilder;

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
}
