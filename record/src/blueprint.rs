//! The viewer layout that every recording carries (a Rerun blueprint).
//!
//! Without one the viewer guesses a layout from the entity tree: dozens of views, a
//! different pile on each launch, the confidence plot often left out. The layout here is
//! fixed and the same for every episode:
//!
//! ```text
//! +----------------------------+-----------------------+-------------------+
//! |                            | confidence C_t, tau,  | distance from the |
//! |  3D world, camera on the   | plan requests         | reference path    |
//! |  episode's start, goal,    +-----------------------+-------------------+
//! |  reference and trajectory  | perceived graph       | imagined graph    |
//! +-------------+--------------+--------------+--------+---------+---------+
//! | task and    | plan, active | decision:    | reasoning        | log     |
//! | outcome     | subgoal      | scores       |                  |         |
//! +-------------+--------------+--------------+------------------+---------+
//! ```
//!
//! Every view's title starts with the episode id. A file with several episodes gets one
//! tab per episode, each with this layout inside.
//!
//! The blueprint is written with the blueprint archetypes directly rather than with
//! `rerun::blueprint`'s builders, because those cannot set a 3D view's eye (0.36).
//! Container and view ids are derived from the episode id, so the same episode gives the
//! same blueprint.

use rerun::external::re_log_types::BlueprintActivationCommand;
use rerun::external::re_sdk_types::blueprint::archetypes as bp;
use rerun::external::re_sdk_types::blueprint::components as bpc;
use rerun::external::re_sdk_types::blueprint::datatypes as bpd;
use rerun::external::re_sdk_types::{components, datatypes};
use rerun::{AsComponents, RecordingStream, RecordingStreamBuilder, RecordingStreamResult};

/// What the layout of one episode needs to know.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeLayout {
    pub episode: String,
    /// World-frame box around the start, goal, reference path and trajectory (min, max),
    /// when the simulator logged them; the 3D camera is put on it.
    pub bounds: Option<([f32; 3], [f32; 3])>,
    /// The simulator logged the episode's world (`outcome` exists; otherwise the task
    /// view shows the edge's `task`).
    pub has_world: bool,
    /// Perceived objects shown (for the graph view's title).
    pub perceived_max: usize,
}

/// Where the 3D eye goes for a box: above it, looking down at about 60 degrees, far
/// enough back for the whole box to fit a 60 degree field of view with a margin.
pub fn eye_for(min: [f32; 3], max: [f32; 3]) -> ([f32; 3], [f32; 3]) {
    let c = [0, 1, 2].map(|i| (min[i] + max[i]) / 2.0);
    let half = ((max[0] - min[0]).max(max[1] - min[1]) / 2.0).max(0.0);
    let dist = 1.5 * half + 4.0;
    // Down 60 degrees, from the -y side, a little to the -x side for depth.
    let dir = [-0.25f32, -0.45, 0.86];
    let n = dir.iter().map(|d| d * d).sum::<f32>().sqrt();
    let eye = [0, 1, 2].map(|i| c[i] + dir[i] / n * dist);
    (eye, c)
}

/// Logs the layout of `episodes` (one tab each when there are several) to `rec` as its
/// active and default blueprint.
pub fn send(rec: &RecordingStream, episodes: &[EpisodeLayout]) -> RecordingStreamResult<()> {
    if episodes.is_empty() {
        return Ok(());
    }
    let seed = episodes
        .iter()
        .map(|e| e.episode.as_str())
        .collect::<Vec<_>>()
        .join("\n");
    let (bp_rec, storage) = RecordingStreamBuilder::new(crate::stream::APP_ID)
        .recording_id(format!("blueprint-{}", hex_id(&seed, "blueprint")))
        .blueprint()
        .memory()?;
    bp_rec.set_time_sequence("blueprint", 0);
    let b = Builder { rec: &bp_rec };
    let tabs: Vec<String> = episodes
        .iter()
        .map(|e| b.episode(e))
        .collect::<RecordingStreamResult<_>>()?;
    // The root container's id, as in its path.
    let root_id = if tabs.len() == 1 {
        let ep = &episodes[0].episode;
        uuid_bytes(ep, &format!("container {ep}"))
    } else {
        b.container(
            &seed,
            "episodes",
            bpc::ContainerKind::Tabs,
            &tabs,
            Shares::None,
        )?;
        uuid_bytes(&seed, "container episodes")
    };
    b.rec.log(
        "viewport",
        &bp::ViewportBlueprint::new()
            .with_root_container(bpc::RootContainer(datatypes::Uuid::from(root_id)))
            .with_auto_layout(false)
            .with_auto_views(false),
    )?;
    b.rec.log(
        "blueprint_panel",
        &bp::PanelBlueprint::new().with_state(bpc::PanelState::Collapsed),
    )?;
    b.rec.log(
        "selection_panel",
        &bp::PanelBlueprint::new().with_state(bpc::PanelState::Collapsed),
    )?;
    b.rec.log(
        "time_panel",
        &bp::TimePanelBlueprint::new()
            .with_state(bpc::PanelState::Collapsed)
            .with_timeline(bpc::TimelineName::from(crate::stream::STEP))
            // Open at the end of the episode: the whole path and the outcome.
            .with_play_state(bpc::PlayState::Following),
    )?;
    let msgs = storage.take();
    let Some(blueprint_id) = bp_rec.store_info().map(|i| i.store_id) else {
        return Ok(());
    };
    rec.send_blueprint(
        msgs,
        BlueprintActivationCommand {
            blueprint_id,
            make_active: true,
            make_default: true,
        },
    );
    Ok(())
}

enum Shares<'a> {
    None,
    Columns(&'a [f32]),
    Rows(&'a [f32]),
}

struct Builder<'a> {
    rec: &'a RecordingStream,
}

impl Builder<'_> {
    /// The layout of one episode; returns its container's blueprint path.
    fn episode(&self, e: &EpisodeLayout) -> RecordingStreamResult<String> {
        let ep = e.episode.as_str();
        let root = crate::stream::entity(ep, "").to_string();
        let at = |rest: &str| crate::stream::entity(ep, rest).to_string();

        let mut eye = bp::EyeControls3D::new()
            .with_kind(bpc::Eye3DKind::Orbital)
            .with_eye_up(components::Vector3D::from([0.0, 0.0, 1.0]));
        if let Some((min, max)) = e.bounds {
            let (pos, target) = eye_for(min, max);
            eye = eye
                .with_position(components::Position3D::from(pos))
                .with_look_target(components::Position3D::from(target));
        }
        let world = self.view(
            ep,
            "3D",
            &format!("{ep} · world: reference green, robot orange, candidates blue"),
            &at("world"),
            &[
                "+ $origin/**".to_owned(),
                format!("- {}/**", at("world/other_floors")),
            ],
            &[("EyeControls3D", &eye)],
        )?;

        // Node positions are laid out by the recorder (labels apart, see `graphs`); the
        // viewer keeps nodes that have a position where they are, and shows a fixed box.
        let [hx, hy] = crate::graphs::VIEW_HALF;
        let bounds = bp::VisualBounds2D::new(bpc::VisualBounds2D(datatypes::Range2D {
            x_range: datatypes::Range1D([-f64::from(hx), f64::from(hx)]),
            y_range: datatypes::Range1D([-f64::from(hy), f64::from(hy)]),
        }));
        let perceived = self.view(
            ep,
            "Graph",
            &format!("{ep} · perceived G^p_t, nearest {}", e.perceived_max),
            &at("graph/perceived"),
            &["+ $origin/**".to_owned()],
            &[("VisualBounds2D", &bounds)],
        )?;
        let imagined = self.view(
            ep,
            "Graph",
            &format!("{ep} · imagined G^i, active subgoal"),
            &at("graph/imagined"),
            &["+ $origin/**".to_owned()],
            &[("VisualBounds2D", &bounds)],
        )?;

        let axis = bp::ScalarAxis::new().with_range(components::Range1D::from([-0.02, 1.05]));
        // Lower left: C_t starts high and falls as the robot travels (the progress
        // term), so the lower right is where it ends; only the vacuous bridge's first
        // step is low on the left.
        let legend = bp::PlotLegend::new().with_corner(bpc::Corner2D::LeftBottom);
        let confidence = self.view(
            ep,
            "TimeSeries",
            &format!("{ep} · confidence C_t, threshold tau, plan requests"),
            &at("bridge"),
            &[
                format!("+ {}", at("bridge/confidence")),
                format!("+ {}", at("bridge/alignment")),
                format!("+ {}", at("bridge/threshold")),
                format!("+ {}", at("bridge/requests")),
            ],
            &[("ScalarAxis", &axis), ("PlotLegend", &legend)],
        )?;
        let route = self.view(
            ep,
            "TimeSeries",
            &format!("{ep} · distance from the reference path (m)"),
            &at("route"),
            &[
                format!("+ {}", at("route/off_path_m")),
                format!("+ {}", at("route/limit_m")),
                format!("+ {}", at("route/left_at")),
            ],
            &[("PlotLegend", &legend)],
        )?;

        let task = self.text(
            ep,
            &format!("{ep} · task and outcome"),
            &at(if e.has_world { "outcome" } else { "task" }),
        )?;
        let plan = self.text(
            ep,
            &format!("{ep} · plan (▶ active subgoal)"),
            &at("plan/chain"),
        )?;
        let decision = self.text(
            ep,
            &format!("{ep} · decision: candidates and scores"),
            &at("decision"),
        )?;
        let reasoning = self.text(ep, &format!("{ep} · reasoning"), &at("plan/reasoning"))?;
        // The log of one episode: its entity paths would only repeat the episode id.
        let column = |kind, visible: bool| {
            bpc::TextLogColumn(bpd::TextLogColumn {
                visible: visible.into(),
                kind,
            })
        };
        let columns = bp::TextLogColumns::new().with_text_log_columns([
            column(bpd::TextLogColumnKind::EntityPath, false),
            column(bpd::TextLogColumnKind::LogLevel, true),
            column(bpd::TextLogColumnKind::Body, true),
        ]);
        let log = self.view(
            ep,
            "TextLog",
            &format!("{ep} · log"),
            &root,
            &["+ $origin/**".to_owned()],
            &[("TextLogColumns", &columns)],
        )?;

        let plots = self.container(
            ep,
            "plots",
            bpc::ContainerKind::Horizontal,
            &[confidence, route],
            Shares::Columns(&[0.55, 0.45]),
        )?;
        let graphs = self.container(
            ep,
            "graphs",
            bpc::ContainerKind::Horizontal,
            &[perceived, imagined],
            Shares::Columns(&[0.55, 0.45]),
        )?;
        let right = self.container(
            ep,
            "right",
            bpc::ContainerKind::Vertical,
            &[plots, graphs],
            Shares::Rows(&[0.45, 0.55]),
        )?;
        let top = self.container(
            ep,
            "top",
            bpc::ContainerKind::Horizontal,
            &[world, right],
            Shares::Columns(&[0.5, 0.5]),
        )?;
        let bottom = self.container(
            ep,
            "bottom",
            bpc::ContainerKind::Horizontal,
            &[task, plan, decision, reasoning, log],
            Shares::Columns(&[0.19, 0.2, 0.2, 0.2, 0.21]),
        )?;
        self.container(
            ep,
            ep,
            bpc::ContainerKind::Vertical,
            &[top, bottom],
            Shares::Rows(&[0.64, 0.36]),
        )
    }

    fn text(&self, ep: &str, name: &str, origin: &str) -> RecordingStreamResult<String> {
        self.view(
            ep,
            "TextDocument",
            name,
            origin,
            &["+ $origin".to_owned()],
            &[],
        )
    }

    /// Logs a view; returns its blueprint path.
    fn view(
        &self,
        ep: &str,
        class: &str,
        name: &str,
        origin: &str,
        contents: &[String],
        properties: &[(&str, &dyn AsComponents)],
    ) -> RecordingStreamResult<String> {
        let path = format!("view/{}", hex_id(ep, name));
        self.rec.log(
            format!("{path}/ViewContents"),
            &bp::ViewContents::new(
                contents
                    .iter()
                    .map(|q| bpc::QueryExpression(q.as_str().into())),
            ),
        )?;
        self.rec.log(
            path.as_str(),
            &bp::ViewBlueprint::new(bpc::ViewClass(class.into()))
                .with_display_name(components::Name::from(name))
                .with_space_origin(origin),
        )?;
        for (prop, arch) in properties {
            self.rec.log(format!("{path}/{prop}"), *arch)?;
        }
        Ok(path)
    }

    /// Logs a container of already logged children; returns its blueprint path.
    fn container(
        &self,
        ep: &str,
        name: &str,
        kind: bpc::ContainerKind,
        children: &[String],
        shares: Shares<'_>,
    ) -> RecordingStreamResult<String> {
        let path = format!("container/{}", hex_id(ep, &format!("container {name}")));
        let mut arch = bp::ContainerBlueprint::new(kind)
            .with_display_name(components::Name::from(name))
            .with_contents(
                children
                    .iter()
                    .map(|c| bpc::IncludedContent(datatypes::EntityPath::from(c.as_str()))),
            );
        match shares {
            Shares::None => {}
            Shares::Columns(s) => {
                arch = arch.with_col_shares(s.iter().map(|&x| bpc::ColumnShare::from(x)));
            }
            Shares::Rows(s) => {
                arch = arch.with_row_shares(s.iter().map(|&x| bpc::RowShare::from(x)));
            }
        }
        if kind == bpc::ContainerKind::Tabs {
            if let Some(first) = children.first() {
                arch = arch
                    .with_active_tab(bpc::ActiveTab(datatypes::EntityPath::from(first.as_str())));
            }
        }
        self.rec.log(path.as_str(), &arch)?;
        Ok(path)
    }
}

/// 16 bytes from two FNV-1a 64-bit hashes of `scope` and `name`, with the UUID version
/// (4) and variant bits set, so ids are stable per episode and view.
fn uuid_bytes(scope: &str, name: &str) -> [u8; 16] {
    let fnv = |seed: u64| {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ seed;
        for b in scope.bytes().chain([0u8]).chain(name.bytes()) {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        h
    };
    let mut out = [0u8; 16];
    out[..8].copy_from_slice(&fnv(0).to_be_bytes());
    out[8..].copy_from_slice(&fnv(0x9e37_79b9_7f4a_7c15).to_be_bytes());
    out[6] = (out[6] & 0x0f) | 0x40;
    out[8] = (out[8] & 0x3f) | 0x80;
    out
}

/// The hyphenated lower-case form of [`uuid_bytes`] (what the viewer parses).
fn hex_id(scope: &str, name: &str) -> String {
    format_uuid(&uuid_bytes(scope, name))
}

fn format_uuid(b: &[u8; 16]) -> String {
    let hex: String = b.iter().map(|x| format!("{x:02x}")).collect();
    format!(
        "{}-{}-{}-{}-{}",
        &hex[0..8],
        &hex[8..12],
        &hex[12..16],
        &hex[16..20],
        &hex[20..32]
    )
}

#[cfg(test)]
fn parse_uuid(s: &str) -> Option<[u8; 16]> {
    let hex: String = s.chars().filter(|c| *c != '-').collect();
    if hex.len() != 32 {
        return None;
    }
    let mut out = [0u8; 16];
    for (i, o) in out.iter_mut().enumerate() {
        *o = u8::from_str_radix(hex.get(2 * i..2 * i + 2)?, 16).ok()?;
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_stable_uuids_that_round_trip() {
        let a = hex_id("4332_0", "world");
        assert_eq!(a, hex_id("4332_0", "world"));
        assert_ne!(a, hex_id("4332_1", "world"));
        assert_ne!(a, hex_id("4332_0", "log"));
        assert_eq!(a.len(), 36);
        assert_eq!(&a[14..15], "4", "version nibble: {a}");
        assert_eq!(parse_uuid(&a).map(|b| format_uuid(&b)), Some(a));
    }

    #[test]
    fn the_eye_looks_at_the_box_centre_from_above_and_backs_off_with_its_size() {
        let (eye, target) = eye_for([0.0, 0.0, 1.0], [10.0, 4.0, 1.0]);
        assert_eq!(target, [5.0, 2.0, 1.0]);
        assert!(eye[2] > target[2] + 5.0, "{eye:?}");
        let d = |e: [f32; 3]| (0..3).map(|i| (e[i] - target[i]).powi(2)).sum::<f32>();
        let (far, _) = eye_for([0.0, 0.0, 1.0], [40.0, 4.0, 1.0]);
        let t2 = [20.0, 2.0, 1.0];
        let d2 = (0..3).map(|i| (far[i] - t2[i]).powi(2)).sum::<f32>();
        assert!(d2 > d(eye), "a bigger box puts the eye further away");
    }

    #[test]
    fn a_blueprint_is_sent_in_its_own_store() {
        let (rec, storage) = RecordingStreamBuilder::new(crate::stream::APP_ID)
            .memory()
            .unwrap();
        let layout = EpisodeLayout {
            episode: "e1".into(),
            bounds: Some(([0.0; 3], [5.0, 5.0, 0.0])),
            has_world: true,
            perceived_max: 8,
        };
        send(
            &rec,
            &[
                layout.clone(),
                EpisodeLayout {
                    episode: "e2".into(),
                    ..layout
                },
            ],
        )
        .unwrap();
        rec.flush_blocking().unwrap();
        let msgs = storage.take();
        let blueprint_rows = msgs
            .iter()
            .filter(|m| m.store_id().kind() == rerun::StoreKind::Blueprint)
            .count();
        assert!(blueprint_rows > 20, "{blueprint_rows} blueprint messages");
        assert!(msgs
            .iter()
            .any(|m| matches!(m, rerun::log::LogMsg::BlueprintActivationCommand(_))));
    }
}
