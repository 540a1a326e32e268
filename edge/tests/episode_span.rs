//! The edge's span per episode, over real Zenoh on loopback (multicast scouting off,
//! every await under a timeout): a layer records every span's fields, and every event of
//! the edge is checked to sit in the span of the episode it belongs to.
//!
//! Two episodes run one after the other on one edge with its local fallback planner
//! (no cloud): the task of the second ends the first, and shutdown ends the second.

use sfco_edge::client::{ClientConfig, PlanClient};
use sfco_edge::episode::CoreConfig;
use sfco_net as net;
use sfco_shared::msg::{
    Action, Candidate, Candidates, Detection, Detections, EpisodeReport, Task, TaskKind,
};
use sfco_shared::{keys, wire};
use std::collections::BTreeMap;
use std::future::IntoFuture;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tracing::field::{Field, Visit};
use tracing::span::{Attributes, Id};
use tracing::{Event, Subscriber};
use tracing_subscriber::layer::{Context, SubscriberExt};
use tracing_subscriber::registry::LookupSpan;
use tracing_subscriber::{filter, Layer};
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber as ZSubscriber;
use zenoh::sample::Sample;
use zenoh::Session;

const ROBOT: &str = "spanbot";

/// Awaits `f` for at most 60 s, else fails the test naming `what`.
async fn bounded<F: IntoFuture>(what: &str, f: F) -> F::Output {
    tokio::time::timeout(Duration::from_secs(60), f)
        .await
        .unwrap_or_else(|_| panic!("{what} timed out"))
}

/// A span's or an event's fields, as text.
#[derive(Debug, Clone, Default, PartialEq)]
struct Fields(BTreeMap<String, String>);

impl Fields {
    fn get(&self, name: &str) -> Option<&str> {
        self.0.get(name).map(String::as_str)
    }
}

impl Visit for Fields {
    fn record_str(&mut self, field: &Field, value: &str) {
        self.0.insert(field.name().into(), value.into());
    }

    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        self.0.insert(field.name().into(), format!("{value:?}"));
    }
}

/// One event of the edge, with the fields of the `episode` spans it sits in (innermost
/// first).
#[derive(Debug, Clone)]
struct Seen {
    fields: Fields,
    episodes: Vec<Fields>,
}

impl Seen {
    fn message(&self) -> &str {
        self.fields.get("message").unwrap_or("")
    }
}

/// Records span fields when a span is made, and every event with its episode spans.
#[derive(Clone, Default)]
struct Capture(Arc<Mutex<Vec<Seen>>>);

impl<S: Subscriber + for<'a> LookupSpan<'a>> Layer<S> for Capture {
    fn on_new_span(&self, attrs: &Attributes<'_>, id: &Id, ctx: Context<'_, S>) {
        let mut fields = Fields::default();
        attrs.record(&mut fields);
        if let Some(span) = ctx.span(id) {
            span.extensions_mut().insert(fields);
        }
    }

    fn on_event(&self, event: &Event<'_>, ctx: Context<'_, S>) {
        let mut fields = Fields::default();
        event.record(&mut fields);
        let episodes = (ctx.event_scope(event).into_iter().flatten())
            .filter(|span| span.name() == "episode")
            .filter_map(|span| span.extensions().get::<Fields>().cloned())
            .collect();
        let seen = Seen { fields, episodes };
        self.0.lock().unwrap().push(seen);
    }
}

fn fallback() -> Arc<dyn sfco_planner::Planner> {
    sfco_edge::fallback_planner(None, &Default::default()).expect("embedded statistics")
}

fn task(episode: &str, kind: TaskKind) -> Task {
    Task {
        robot: ROBOT.into(),
        episode: episode.into(),
        instruction: "Walk past the sofa and stop at the fridge.".into(),
        kind,
    }
}

/// A step-0 observation: a couch ahead, two ways on.
fn observation() -> (Detections, Candidates) {
    let det = Detections {
        robot: ROBOT.into(),
        step: 0,
        stamp_ns: 1,
        objects: vec![Detection {
            label: "couch".into(),
            score: 0.87,
            position_m: [2.1, 0.4, -0.3],
            dist_m: 2.16,
            bearing_rad: 0.19,
            elevation_rad: -0.14,
            track_id: None,
        }],
        ..Detections::default()
    };
    let way = |id: &str, position_m: [f32; 3], bearing_rad: f32| Candidate {
        id: id.into(),
        position_m,
        dist_m: 1.8,
        bearing_rad,
        ..Candidate::default()
    };
    let cands = Candidates {
        robot: ROBOT.into(),
        step: 0,
        stamp_ns: 1,
        at: "wp-17".into(),
        candidates: vec![
            way("wp-18", [1.8, -0.2, 0.0], -0.11),
            way("wp-22", [0.1, 1.8, 0.0], 1.53),
        ],
    };
    (det, cands)
}

async fn put(robot: &Session, key: String, bytes: Vec<u8>) {
    bounded("put", robot.put(key, bytes)).await.unwrap();
}

type Sub = ZSubscriber<FifoChannelHandler<Sample>>;

/// The next action of `episode` (actions of an episode before it are skipped).
async fn action_of(actions: &Sub, episode: &str) -> Action {
    loop {
        let sample = bounded("action", actions.recv_async()).await.unwrap();
        let action: Action = wire::decode(&sample.payload().to_bytes()).unwrap();
        if action.episode == episode {
            return action;
        }
    }
}

async fn report(reports: &Sub) -> EpisodeReport {
    let sample = bounded("report", reports.recv_async()).await.unwrap();
    wire::decode(&sample.payload().to_bytes()).unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn everything_the_edge_does_for_an_episode_is_in_that_episodes_span() {
    let capture = Capture::default();
    let only_ours = filter::filter_fn(|meta| meta.target().starts_with("sfco_edge"));
    let subscriber = tracing_subscriber::registry().with(capture.clone().with_filter(only_ours));
    tracing::subscriber::set_global_default(subscriber).unwrap();

    let port = net::free_port().unwrap();
    let robot = bounded("open", zenoh::open(net::loopback(Some(port), &[]).unwrap()))
        .await
        .unwrap();
    let edge_s = bounded("open", zenoh::open(net::loopback(None, &[port]).unwrap()))
        .await
        .unwrap();
    let cfg = ClientConfig {
        fallback: true,
        ..Default::default()
    };
    let client = PlanClient::new(edge_s.clone(), cfg, Some(fallback()));
    let client = Arc::new(bounded("client", client).await.unwrap());
    let (stop_tx, mut stop_rx) = tokio::sync::watch::channel(false);
    let edge = tokio::spawn(sfco_edge::app::run(
        ROBOT.into(),
        CoreConfig::default(),
        false,
        edge_s.clone(),
        client.clone(),
        async move {
            let _ = stop_rx.wait_for(|s| *s).await;
        },
    ));
    let actions = robot.declare_subscriber(keys::action(ROBOT).unwrap());
    let actions = bounded("subscribe", actions).await.unwrap();
    let reports = robot.declare_subscriber(keys::report(ROBOT).unwrap());
    let reports = bounded("subscribe", reports).await.unwrap();
    let alive = keys::edge_alive(ROBOT).unwrap();
    let up = net::wait_for_token(&robot, &alive, Duration::from_secs(10));
    assert!(bounded("liveliness", up).await.unwrap(), "edge token");

    let (det, cands) = observation();
    let [task_key, det_key, cands_key] = [
        keys::task(ROBOT).unwrap(),
        keys::detections(ROBOT).unwrap(),
        keys::candidates(ROBOT).unwrap(),
    ];
    for (episode, kind) in [("ep-1", TaskKind::R2r), ("ep-2", TaskKind::Reverie)] {
        put(
            &robot,
            task_key.clone(),
            wire::encode(&task(episode, kind)).unwrap(),
        )
        .await;
        if episode == "ep-2" {
            // Not a detections message: refused (and logged) while ep-2 is current.
            put(&robot, det_key.clone(), b"not bincode".to_vec()).await;
            let ended = report(&reports).await;
            assert_eq!(ended.episode, "ep-1", "the new task ends the old episode");
        }
        put(&robot, det_key.clone(), wire::encode(&det).unwrap()).await;
        put(&robot, cands_key.clone(), wire::encode(&cands).unwrap()).await;
        let action = action_of(&actions, episode).await;
        assert_eq!(action.step, 0, "{action:?}");
    }
    let _ = stop_tx.send(true);
    let stats = bounded("edge stop", edge).await.unwrap().unwrap();
    assert_eq!(stats.episodes, 2, "{stats:?}");
    assert_eq!(stats.bad_messages, 1, "{stats:?}");
    assert_eq!(report(&reports).await.episode, "ep-2", "shutdown ends ep-2");
    drop(client);
    for s in [robot, edge_s] {
        bounded("close", s.close()).await.unwrap();
    }

    let seen = capture.0.lock().unwrap().clone();
    // An episode's span is never inside another's.
    for s in &seen {
        assert!(s.episodes.len() <= 1, "nested episode spans: {s:?}");
    }
    let span_of = |s: &Seen| s.episodes.first().cloned();
    let with = |message: &str| -> Vec<Seen> {
        (seen.iter().filter(|s| s.message() == message).cloned()).collect()
    };
    let ready = with("edge ready");
    assert_eq!(ready.len(), 1, "{seen:?}");
    assert_eq!(
        span_of(&ready[0]),
        None,
        "the edge is ready before any episode"
    );

    for (episode, kind) in [("ep-1", "R2r"), ("ep-2", "Reverie")] {
        let want = Fields(BTreeMap::from(
            [("robot", ROBOT), ("episode", episode), ("kind", kind)]
                .map(|(k, v)| (k.to_owned(), v.to_owned())),
        ));
        let in_episode = |s: &Seen| span_of(s).as_ref() == Some(&want);
        let of_episode = |s: &&Seen| s.fields.get("episode") == Some(episode);
        let starts: Vec<Seen> = with("episode start")
            .iter()
            .filter(of_episode)
            .cloned()
            .collect();
        assert_eq!(starts.len(), 1, "{seen:?}");
        assert!(in_episode(&starts[0]), "{:?}", starts[0]);
        // ep-1 ends when ep-2's task arrives: its report is still in ep-1's span.
        let done: Vec<Seen> = with("episode done")
            .iter()
            .filter(of_episode)
            .cloned()
            .collect();
        assert_eq!(done.len(), 1, "{seen:?}");
        assert!(in_episode(&done[0]), "{:?}", done[0]);
        // The plan request is a task of its own, in the span of its episode.
        let fallbacks = with("cloud unavailable, local fallback planner");
        assert!(fallbacks.iter().any(in_episode), "{fallbacks:?}");
    }
    for s in with("cloud unavailable, local fallback planner") {
        assert!(
            span_of(&s).is_some(),
            "a plan request outside its episode: {s:?}"
        );
    }
    let bad = with("bad detections");
    assert_eq!(bad.len(), 1, "{seen:?}");
    assert_eq!(
        span_of(&bad[0]).as_ref().and_then(|f| f.get("episode")),
        Some("ep-2")
    );
}
