//! The simulator's side of a recording: the world only the simulator knows (the scan's
//! nav graph, the reference route, the agent's pose and path, the detected objects, the
//! episode's events and outcome), logged over `sfco-record`'s stream API under the same
//! episode as the edge's logs.

use crate::env::EpisodeSim;
use crate::episodes::Episode;
use crate::route::{reference_positions, RouteWatch};
use sfco_record::palette::{green, grey, label_color, orange, red, rgb, white};
use sfco_record::stream::{at, log, log_static, scalar};
use sfco_record::Recorder;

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

/// The scan's nav graph (the episode's floor, and the other floors apart), the
/// start, the goal and the reference path (static), world frame.
fn log_nav_graph(
    recorder: &Recorder,
    episode: &str,
    positions_m: &[[f32; 3]],
    labels: &[String],
    edges: &[[usize; 2]],
    goal_m: Option<[f32; 3]>,
    reference_m: &[[f32; 3]],
) {
    let Some(rec) = recorder.stream_for(episode) else {
        return;
    };
    // The episode's floor: heights near those of the reference path and the goal.
    let heights = reference_m.iter().chain(goal_m.iter()).map(|p| p[2]);
    let (lo, hi) = heights.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), z| {
        (a.min(z), b.max(z))
    });
    let on_floor =
        |p: &[f32; 3]| !lo.is_finite() || (lo - FLOOR_BAND_M..=hi + FLOOR_BAND_M).contains(&p[2]);
    let here: Vec<bool> = positions_m.iter().map(on_floor).collect();
    let framed: Vec<[f32; 3]> = reference_m.iter().copied().chain(goal_m).collect();
    recorder.show_world(episode, &framed);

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
fn log_trajectory(recorder: &Recorder, episode: &str, step: u32, path_m: &[[f32; 3]]) {
    let Some(rec) = recorder.stream_for(episode) else {
        return;
    };
    recorder.frame(episode, path_m);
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
fn log_agent(
    recorder: &Recorder,
    episode: &str,
    step: u32,
    position_m: [f32; 3],
    heading_rad: f64,
) {
    let Some(rec) = recorder.stream_for(episode) else {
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
fn log_route(
    recorder: &Recorder,
    episode: &str,
    step: u32,
    off_path_m: f64,
    limit_m: f64,
    left: Option<[f32; 3]>,
) {
    let Some(rec) = recorder.stream_for(episode) else {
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
fn log_event(recorder: &Recorder, episode: &str, step: u32, text: &str) {
    let Some(rec) = recorder.stream_for(episode) else {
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
fn log_outcome_text(recorder: &Recorder, episode: &str, step: u32, o: &Outcome) {
    let Some(rec) = recorder.stream_for(episode) else {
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
fn log_objects(recorder: &Recorder, episode: &str, step: u32, objects: &[([f32; 3], String)]) {
    let Some(rec) = recorder.stream_for(episode) else {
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

/// World-frame positions (metres, `f32`) of viewpoints by index.
fn positions_f32(scan: &crate::scan::Scan) -> Vec<[f32; 3]> {
    scan.positions_m
        .iter()
        .map(|p| p.map(|v| v as f32))
        .collect()
}

/// The static `world/*` entities of an episode (nav graph, goal, reference path), and a
/// watch on its reference route.
pub fn log_world(rec: &Recorder, sim: &EpisodeSim, episode: &Episode) -> RouteWatch {
    let scan = sim.scan();
    let pos = positions_f32(scan);
    let edges: Vec<[usize; 2]> = scan
        .neighbours
        .iter()
        .enumerate()
        .flat_map(|(a, ns)| {
            ns.iter()
                .filter(move |(b, _)| a < *b)
                .map(move |(b, _)| [a, *b])
        })
        .collect();
    let goal = scan.index_of(episode.goal()).map(|i| pos[i]);
    let reference: Vec<[f32; 3]> = episode
        .reference_path
        .iter()
        .filter_map(|v| scan.index_of(v))
        .map(|i| pos[i])
        .collect();
    log_nav_graph(
        rec,
        &episode.instr_id,
        &pos,
        &scan.viewpoints,
        &edges,
        goal,
        &reference,
    );
    log_event(
        rec,
        &episode.instr_id,
        0,
        &format!("episode start: {}", episode.instruction),
    );
    RouteWatch::new(
        reference_positions(scan, episode),
        crate::route::OFF_ROUTE_M,
    )
}

/// The agent's path so far, its pose, its distance from the route and (with `det`) the
/// objects detected at `step`.
pub fn log_world_step(
    rec: &Recorder,
    route: &mut RouteWatch,
    sim: &EpisodeSim,
    episode: &Episode,
    step: u32,
    det: Option<&sfco_shared::msg::Detections>,
) {
    let scan = sim.scan();
    let here = scan.positions_m[sim.at()];
    let here_f32 = here.map(|v| v as f32);
    log_agent(rec, &episode.instr_id, step, here_f32, sim.heading_rad());
    let (off_m, left) = route.observe(step, here);
    if off_m.is_finite() {
        log_route(
            rec,
            &episode.instr_id,
            step,
            off_m,
            route.limit_m(),
            left.then_some(here_f32),
        );
    }
    let path: Vec<[f32; 3]> = sim
        .trajectory()
        .iter()
        .filter_map(|(vp, _, _)| scan.index_of(vp))
        .map(|i| scan.positions_m[i].map(|v| v as f32))
        .collect();
    log_trajectory(rec, &episode.instr_id, step, &path);
    if let Some(det) = det {
        let objects: Vec<([f32; 3], String)> = det
            .objects
            .iter()
            .filter_map(|d| {
                let o = scan
                    .objects
                    .get(sim.object_of_track(d.track_id.as_deref()?)?)?;
                Some((o.position_m.map(|v| v as f32), o.label.clone()))
            })
            .collect();
        log_objects(rec, &episode.instr_id, step, &objects);
    }
}

/// The episode's outcome text (official metrics of its trajectory), then its layout:
/// the episode's recording is complete.
pub fn finish(rec: &Recorder, route: &RouteWatch, sim: &EpisodeSim, episode: &Episode, step: u32) {
    match crate::eval::score_episode(sim.scan(), episode, sim.trajectory()) {
        Ok(s) => {
            let success_rule = match episode.kind {
                sfco_shared::msg::TaskKind::R2r => {
                    format!("NE < {} m", crate::eval::SUCCESS_RADIUS_M)
                }
                sfco_shared::msg::TaskKind::Reverie => {
                    "the final viewpoint sees the target object".to_owned()
                }
            };
            log_outcome_text(
                rec,
                &episode.instr_id,
                step,
                &Outcome {
                    instruction: episode.instruction.clone(),
                    success: s.success,
                    success_rule,
                    final_dist_m: s.ne_m,
                    path_m: s.tl_m,
                    steps: sim.steps(),
                    left_route: route.left(),
                    off_route_limit_m: route.limit_m(),
                },
            );
        }
        Err(e) => tracing::warn!(%e, episode = episode.instr_id, "no outcome to record"),
    }
    rec.finish_episode(&episode.instr_id);
}
