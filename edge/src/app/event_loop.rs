//! One robot's event loop: its inputs merged into one stream of [`Event`]s, dispatched
//! by one `match` to the handlers of [`EdgeLoop`], which holds the loop's state.
//!
//! Each episode has a `tracing` span (robot, episode id, task kind): everything the loop
//! does for the episode (its observations, plan replies and requests, effects and
//! report) runs inside it.

use super::pairing::{micros, micros_of, Pairing, Recent, MAX_UNPAIRED};
use super::{EdgeStats, RunParts};
use crate::client::{Outcome, PlanClient};
use crate::episode::{CoreConfig, Effects, EpisodeCore};
use crate::motion::{ClosedLoop, Motion, Next};
use crate::places::Places;
use crate::ros2::{EdgeNode, Input};
use anyhow::{anyhow, Context};
use sfco_record::Recorder;
use sfco_shared::msg::{
    Action, ActionKind, Cancel, Candidates, Detections, Message, MoveOutcome, Odometry, Task,
};
use sfco_shared::stats::RobotStats;
use sfco_shared::{keys, wire};
use std::collections::BTreeMap;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::time::Instant;
use tokio::sync::mpsc;
use tracing::{Instrument, Span};
use zenoh::bytes::Encoding;
use zenoh::handlers::FifoChannelHandler;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::query::{Query, Queryable};
use zenoh::sample::Sample;

/// One input of the loop.
enum Event {
    /// The shutdown future resolved.
    Shutdown,
    /// One of the native subscriptions closed (the session is gone).
    Closed,
    /// A sample on the task key, not yet decoded.
    Task(Sample),
    /// A sample on the detections key, with its arrival.
    Detections(Sample, Instant),
    /// A sample on the candidates key, with its arrival.
    Candidates(Sample, Instant),
    /// A sample on the odometry key (robot protocol 7).
    Odometry(Sample),
    /// A sample on the move-outcome key (robot protocol 7).
    Outcome(Sample),
    /// The move under way has had no outcome for `[core.motion] move_timeout_s`.
    MoveTimeout,
    /// An input from the ROS 2 node.
    Ros2(Input),
    /// The outcome of a plan request.
    Plan(Outcome),
    /// A question on the robot's stats queryable (`sfco-cloud status`).
    Stats(Query),
    /// Time for the once-a-second `/diagnostics` status (`--ros2` only).
    Diagnostics,
}

/// `/diagnostics` says ERROR after this long without detections while an episode runs,
/// seconds.
const NO_DETECTIONS_S: f64 = 5.0;

/// The next tick of an optional interval; never resolves without one.
async fn tick(interval: Option<&mut tokio::time::Interval>) {
    match interval {
        Some(i) => {
            i.tick().await;
        }
        None => std::future::pending().await,
    }
}

/// How the edge writes its outputs (action, telemetry, report).
#[derive(Debug, Clone, Copy)]
struct Outputs {
    /// JSON (`application/json`) for robots without bincode.
    json: bool,
    /// The robot protocol version of the robot's latest observation (today's before any):
    /// an older robot gets frames of the version it speaks.
    version: u16,
}

/// Encodes an output message as `out` says.
fn encode_out<M: Message>(msg: &M, out: Outputs) -> Result<(Vec<u8>, Encoding), wire::WireError> {
    if out.json {
        Ok((
            wire::encode_json_version(msg, out.version)?,
            Encoding::APPLICATION_JSON,
        ))
    } else {
        Ok((
            wire::encode_version(msg, out.version)?,
            Encoding::ZENOH_BYTES,
        ))
    }
}

/// Decodes an input, with the robot protocol version it was written in.
fn decode<M: Message>(sample: &Sample) -> Result<(M, u16), wire::WireError> {
    let json = sample.encoding() == &Encoding::APPLICATION_JSON;
    wire::decode_any_versioned(&sample.payload().to_bytes(), json)
}

/// What differs between the two halves of a step's observation, which the loop pairs
/// by step.
struct Half<H> {
    /// Its name in logs.
    name: &'static str,
    step: fn(&H) -> u32,
    /// Where it waits for its other half.
    slot: fn(&mut Pairing) -> &mut BTreeMap<u32, (H, Instant)>,
    /// The count of messages of its kind refused whole.
    refused: fn(&mut EdgeStats) -> &mut u32,
}

const DETECTIONS: Half<Detections> = Half {
    name: "detections",
    step: |d| d.step,
    slot: |p| &mut p.det,
    refused: |s| &mut s.rejected_detections,
};

const CANDIDATES: Half<Candidates> = Half {
    name: "candidates",
    step: |c| c.step,
    slot: |p| &mut p.cands,
    refused: |s| &mut s.rejected_candidates,
};

/// The robot's native Zenoh endpoints (`sfco/robot/<id>/*`) and its liveliness token.
struct Ports {
    task: Subscriber<FifoChannelHandler<Sample>>,
    detections: Subscriber<FifoChannelHandler<Sample>>,
    candidates: Subscriber<FifoChannelHandler<Sample>>,
    odom: Subscriber<FifoChannelHandler<Sample>>,
    outcome: Subscriber<FifoChannelHandler<Sample>>,
    action: Publisher<'static>,
    cancel: Publisher<'static>,
    telemetry: Publisher<'static>,
    report: Publisher<'static>,
    /// `sfco/robot/{robot}/stats`: the robot's [`RobotStats`] as JSON.
    stats: Queryable<FifoChannelHandler<Query>>,
    _alive: LivelinessToken,
}

impl Ports {
    async fn declare(session: &zenoh::Session, robot: &str) -> anyhow::Result<Self> {
        let key =
            |k: Result<String, keys::KeyError>| k.with_context(|| format!("robot id {robot:?}"));
        let z = |e: zenoh::Error| anyhow!(e);
        let subscriber = |k| async { session.declare_subscriber(key(k)?).await.map_err(z) };
        let publisher = |k| async { session.declare_publisher(key(k)?).await.map_err(z) };
        Ok(Ports {
            task: subscriber(keys::task(robot)).await?,
            detections: subscriber(keys::detections(robot)).await?,
            candidates: subscriber(keys::candidates(robot)).await?,
            odom: subscriber(keys::odom(robot)).await?,
            outcome: subscriber(keys::outcome(robot)).await?,
            action: publisher(keys::action(robot)).await?,
            cancel: publisher(keys::cancel(robot)).await?,
            telemetry: publisher(keys::telemetry(robot)).await?,
            report: publisher(keys::report(robot)).await?,
            stats: session
                .declare_queryable(key(keys::robot_stats(robot))?)
                .await
                .map_err(z)?,
            _alive: (session.liveliness())
                .declare_token(key(keys::edge_alive(robot))?)
                .await
                .map_err(z)?,
        })
    }
}

/// Publishes `bytes` on `publisher` with `enc`.
async fn put(publisher: &Publisher<'_>, (bytes, enc): (Vec<u8>, Encoding)) -> anyhow::Result<()> {
    publisher
        .put(bytes)
        .encoding(enc)
        .await
        .map_err(|e| anyhow!(e))
}

/// Encodes `msg` as `out` says and publishes it on `publisher`.
async fn send<M: Message>(publisher: &Publisher<'_>, msg: &M, out: Outputs) -> anyhow::Result<()> {
    put(publisher, encode_out(msg, out)?).await
}

/// The state of one robot's event loop, with a handler per [`Event`].
pub(super) struct EdgeLoop {
    robot: String,
    cfg: CoreConfig,
    client: Arc<PlanClient>,
    recorder: Option<Recorder>,
    ros2: Option<EdgeNode>,
    ports: Ports,
    plan_tx: mpsc::UnboundedSender<Outcome>,
    plan_rx: mpsc::UnboundedReceiver<Outcome>,
    /// The current (or last) episode.
    core: Option<EpisodeCore>,
    /// The span the loop was made in: the parent of every episode's span.
    root: Span,
    /// The current (or last) episode's span; none before the first task.
    span: Span,
    pairing: Pairing,
    stats: EdgeStats,
    out: Outputs,
    step_recent: Recent,
    /// The same steps split by whether a plan request was in flight.
    step_in_flight_recent: Recent,
    step_idle_recent: Recent,
    decide_recent: Recent,
    /// Plan round trips of the answered requests, microseconds.
    plan_rtt_recent: Recent,
    /// The last action published, for the stats queryable.
    last_action: Option<String>,
    /// The `/diagnostics` clock (`--ros2` only).
    diagnostics: Option<tokio::time::Interval>,
    /// When detections last arrived, and when the current episode started.
    last_detections: Option<Instant>,
    episode_started: Option<Instant>,
    /// When the last move ended (its outcome came).
    move_ended: Option<Instant>,
    /// [`Self::rejected_inputs`] at the last `/diagnostics` status.
    rejected_reported: u64,
    /// Recording only: the step each outstanding request was made at.
    request_steps: BTreeMap<u64, u32>,
    /// The closed loop with the robot's motion stack ([`crate::motion`]).
    closed: ClosedState,
}

/// Most odometry messages kept, newest last.
const ODOM_KEPT: usize = 64;

/// The closed loop's state: on once the robot speaks it (odometry or a move outcome).
#[derive(Default)]
struct ClosedState {
    /// The robot has sent odometry or a move outcome, and the config allows the loop.
    on: bool,
    /// The robot has sent odometry (its steps then wait for the pose).
    odometry: bool,
    /// The latest odometry, oldest first.
    odom: std::collections::VecDeque<Odometry>,
    /// The episode's loop and places (from its start).
    motion: Option<Motion>,
    places: Places,
    /// The freshest detections and candidates, with their arrival.
    det: Option<(Detections, Instant)>,
    cands: Option<(Candidates, Instant)>,
    /// The steps acted on in the episode: the next step's number.
    step: u32,
    /// The place of the move under way, and one that failed (left out of the next step).
    moving_to: Option<String>,
    blocked: Option<String>,
    /// When the move under way times out.
    deadline: Option<tokio::time::Instant>,
    /// The latest robot stamp seen, nanoseconds.
    now_ns: u64,
}

impl ClosedState {
    /// The odometry at `stamp_ns`: the latest at or before it, else the oldest of the
    /// episode's.
    fn odom_at(&self, stamp_ns: u64) -> Option<&Odometry> {
        (self.odom.iter().rev())
            .find(|o| o.stamp_ns <= stamp_ns)
            .or(self.odom.front())
    }
}

/// Sleeps until `deadline`; never resolves without one.
async fn until(deadline: Option<tokio::time::Instant>) {
    match deadline {
        Some(d) => tokio::time::sleep_until(d).await,
        None => std::future::pending().await,
    }
}

impl EdgeLoop {
    /// Checks the config and declares the robot's endpoints.
    pub(super) async fn open(parts: RunParts) -> anyhow::Result<Self> {
        let RunParts {
            robot,
            cfg,
            json_outputs,
            session,
            client,
            recorder,
            ros2,
        } = parts;
        cfg.validate()?;
        let ports = Ports::declare(&session, &robot).await?;
        tracing::info!(robot, tau = cfg.tau, "edge ready");
        let (plan_tx, plan_rx) = mpsc::unbounded_channel::<Outcome>();
        let ros2_clock = ros2.as_ref().map(|_| {
            let mut i = tokio::time::interval(std::time::Duration::from_secs(1));
            i.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
            i
        });
        Ok(EdgeLoop {
            robot,
            cfg,
            client,
            recorder,
            ros2,
            ports,
            plan_tx,
            plan_rx,
            core: None,
            root: Span::current(),
            span: Span::none(),
            pairing: Pairing::default(),
            stats: EdgeStats::default(),
            out: Outputs {
                json: json_outputs,
                version: sfco_shared::ROBOT_PROTOCOL_VERSION,
            },
            step_recent: Recent::default(),
            step_in_flight_recent: Recent::default(),
            step_idle_recent: Recent::default(),
            decide_recent: Recent::default(),
            plan_rtt_recent: Recent::default(),
            last_action: None,
            diagnostics: ros2_clock,
            last_detections: None,
            episode_started: None,
            move_ended: None,
            rejected_reported: 0,
            request_steps: BTreeMap::new(),
            closed: ClosedState::default(),
        })
    }

    /// Runs until `shutdown` resolves or the session closes; cancels the episode left
    /// running and returns the totals.
    pub(super) async fn run(
        mut self,
        shutdown: impl Future<Output = ()>,
    ) -> anyhow::Result<EdgeStats> {
        tokio::pin!(shutdown);
        loop {
            let event = self.next_event(shutdown.as_mut()).await;
            if matches!(
                event,
                Event::Detections(..) | Event::Ros2(Input::Detections(_))
            ) {
                self.last_detections = Some(Instant::now());
            }
            // Each event is handled in the span of the episode current when it arrives
            // (a task's own episode gets a span of its own as it starts).
            let span = self.span.clone();
            match event {
                Event::Shutdown | Event::Closed => break,
                Event::Task(sample) => self.on_task(&sample).instrument(span).await?,
                Event::Ros2(input) => self.on_ros2(input).instrument(span).await?,
                Event::Detections(sample, arrived) => {
                    let handled = self.on_half(DETECTIONS, &sample, arrived);
                    handled.instrument(span).await?;
                }
                Event::Candidates(sample, arrived) => {
                    let handled = self.on_half(CANDIDATES, &sample, arrived);
                    handled.instrument(span).await?;
                }
                Event::Odometry(sample) => self.on_odometry(&sample).instrument(span).await?,
                Event::Outcome(sample) => self.on_outcome(&sample).instrument(span).await?,
                Event::MoveTimeout => self.on_move_timeout().instrument(span).await?,
                Event::Plan(outcome) => self.on_plan(outcome).instrument(span).await?,
                Event::Stats(query) => self.on_stats(&query).await,
                Event::Diagnostics => self.on_diagnostics().await,
            }
        }
        self.cancel().await?;
        let mut stats = self.stats;
        stats.ros2 = self.ros2.as_ref().map(EdgeNode::stats);
        stats.step_us_p50 = self.step_recent.percentile(50.0);
        stats.step_us_p99 = self.step_recent.percentile(99.0);
        stats.step_us_p99_in_flight = self.step_in_flight_recent.percentile(99.0);
        stats.step_us_p99_idle = self.step_idle_recent.percentile(99.0);
        stats.decide_us_p50 = self.decide_recent.percentile(50.0);
        stats.decide_us_p99 = self.decide_recent.percentile(99.0);
        Ok(stats)
    }

    /// The next input. Biased: a task is handled before observations that arrived after
    /// it (Zenoh delivers in order, but into separate channels).
    async fn next_event(&mut self, shutdown: Pin<&mut impl Future<Output = ()>>) -> Event {
        let ports = &self.ports;
        tokio::select! {
            biased;
            () = shutdown => Event::Shutdown,
            // Rare and cheap: ahead of the inputs, so a busy robot still answers them.
            q = ports.stats.recv_async() => q.map_or(Event::Closed, Event::Stats),
            () = tick(self.diagnostics.as_mut()) => Event::Diagnostics,
            s = ports.task.recv_async() => s.map_or(Event::Closed, Event::Task),
            // Ahead of the observations: the pose and the outcome they are read with.
            s = ports.odom.recv_async() => s.map_or(Event::Closed, Event::Odometry),
            s = ports.outcome.recv_async() => s.map_or(Event::Closed, Event::Outcome),
            () = until(self.closed.deadline) => Event::MoveTimeout,
            Some(input) = crate::ros2::recv(self.ros2.as_mut()) => Event::Ros2(input),
            s = ports.detections.recv_async() => {
                s.map_or(Event::Closed, |s| Event::Detections(s, Instant::now()))
            }
            s = ports.candidates.recv_async() => {
                s.map_or(Event::Closed, |s| Event::Candidates(s, Instant::now()))
            }
            Some(outcome) = self.plan_rx.recv() => Event::Plan(outcome),
        }
    }

    /// A task on the native key: starts its episode unless it cannot be read or is for
    /// another robot.
    async fn on_task(&mut self, sample: &Sample) -> anyhow::Result<()> {
        let task: Task = match decode(sample) {
            Ok((t, _)) => t,
            Err(e) => {
                self.stats.bad_messages += 1;
                tracing::warn!(%e, "bad task");
                return Ok(());
            }
        };
        if task.robot != self.robot {
            self.stats.bad_messages += 1;
            tracing::warn!(robot = task.robot, "task for another robot ignored");
            return Ok(());
        }
        self.start(task).await
    }

    /// Starts the episode of a task (from the native key or from ROS 2), after ending
    /// the one before: its last report goes out before the new episode starts.
    async fn start(&mut self, task: Task) -> anyhow::Result<()> {
        self.cancel_move().await;
        self.cancel().await?;
        self.episode_started = Some(Instant::now());
        self.span = tracing::info_span!(
            parent: &self.root,
            "episode",
            robot = %self.robot,
            episode = %task.episode,
            kind = ?task.kind,
        );
        self.span.clone().in_scope(|| self.begin(task));
        Ok(())
    }

    /// Makes the episode of `task` the current one.
    fn begin(&mut self, task: Task) {
        tracing::info!(episode = task.episode, "episode start");
        self.pairing = Pairing::default();
        let motion = &self.cfg.motion;
        let on = self.closed.on;
        // Odometry from before the task is not this episode's: each step waits for one
        // sent since (a robot of protocol 7 sends one with the task's first frames).
        self.closed = ClosedState {
            on,
            odometry: self.closed.odometry,
            motion: Some(Motion::new(motion)),
            places: Places::new(motion.places),
            now_ns: self.closed.now_ns,
            ..ClosedState::default()
        };
        if let Some(r) = &self.recorder {
            r.log_task(&task);
        }
        // Request ids keep increasing across episodes, so a late reply to the last
        // episode can never be taken for one of this episode.
        let first_id = self.core.as_ref().map_or(1, EpisodeCore::next_request_id);
        let recorded = (self.recorder.as_ref()).is_some_and(|r| r.records(&task.episode));
        // The initial plan request goes out with the episode's first observation.
        let route = self.client.route_estimate(&task.instruction);
        let mut c = EpisodeCore::start(self.cfg.clone(), task, first_id).with_route_estimate(route);
        if recorded {
            c.keep_trace();
        }
        self.core = Some(c);
    }

    /// Cancels the current episode, in its span (nothing once it is done).
    async fn cancel(&mut self) -> anyhow::Result<()> {
        if let Some(c) = self.core.as_mut() {
            let fx = c.cancel();
            let span = self.span.clone();
            self.apply(fx, None).instrument(span).await?;
        }
        Ok(())
    }

    /// An input from the ROS 2 node.
    async fn on_ros2(&mut self, input: Input) -> anyhow::Result<()> {
        match input {
            Input::Task(task) => return self.start(task).await,
            Input::Odometry(odom) => return self.accept_odometry(odom).await,
            Input::Outcome(outcome) => return self.accept_outcome(outcome).await,
            Input::Detections(d) if self.closed.on => {
                return self.keep_closed(d, Instant::now()).await
            }
            Input::Candidates(c) if self.closed.on => {
                return self.keep_closed(c, Instant::now()).await
            }
            Input::Detections(d) => {
                self.pairing.det.insert(d.step, (d, Instant::now()));
            }
            Input::Candidates(c) => {
                self.pairing.cands.insert(c.step, (c, Instant::now()));
            }
            Input::Dropped => {
                self.stats.bad_messages += 1;
                return Ok(());
            }
        }
        self.pairing.trim();
        self.act_if_ready().await
    }

    /// A sample on the detections or the candidates key: paired with its other half if
    /// it decodes, else counted and logged.
    async fn on_half<H: Message + Fresh>(
        &mut self,
        half: Half<H>,
        sample: &Sample,
        arrived: Instant,
    ) -> anyhow::Result<()> {
        match decode::<H>(sample) {
            Ok((h, v)) => {
                self.out.version = v;
                if self.closed.on {
                    return self.keep_closed(h, arrived).await;
                }
                (half.slot)(&mut self.pairing).insert((half.step)(&h), (h, arrived));
            }
            Err(e) if e.is_invalid_content() => {
                *(half.refused)(&mut self.stats) += 1;
                tracing::warn!(%e, "{} refused", half.name);
                return Ok(());
            }
            Err(e) => {
                self.stats.bad_messages += 1;
                tracing::warn!(%e, "bad {}", half.name);
                return Ok(());
            }
        }
        self.pairing.trim();
        self.act_if_ready().await
    }

    /// Odometry from the robot: kept for the steps it was stamped before; the first one
    /// turns the closed loop on.
    async fn on_odometry(&mut self, sample: &Sample) -> anyhow::Result<()> {
        match decode(sample) {
            Ok((o, _)) => self.accept_odometry(o).await,
            Err(e) => {
                self.stats.bad_messages += 1;
                tracing::warn!(%e, "bad odometry");
                Ok(())
            }
        }
    }

    /// With the closed loop: keeps the freshest of an observation half, then acts if
    /// the step is ready.
    async fn keep_closed<H: Fresh>(&mut self, h: H, arrived: Instant) -> anyhow::Result<()> {
        self.closed.now_ns = self.closed.now_ns.max(h.stamp());
        h.keep(&mut self.closed, arrived);
        self.act_closed().await
    }

    /// Odometry, native or from ROS 2: kept, then a step made if one is ready.
    async fn accept_odometry(&mut self, odom: Odometry) -> anyhow::Result<()> {
        let finite = odom.position_m.iter().all(|v| v.is_finite()) && odom.yaw_rad.is_finite();
        if odom.robot != self.robot || !finite {
            self.stats.bad_messages += 1;
            tracing::warn!(robot = odom.robot, finite, "odometry refused");
            return Ok(());
        }
        self.closed.on |= self.cfg.motion.closed_loop == ClosedLoop::Auto;
        self.closed.odometry = true;
        self.closed.now_ns = self.closed.now_ns.max(odom.stamp_ns);
        if self.closed.odom.len() == ODOM_KEPT {
            self.closed.odom.pop_front();
        }
        self.closed.odom.push_back(odom);
        match self.closed.on {
            true => self.act_closed().await,
            false => Ok(()),
        }
    }

    /// A move's outcome from the robot.
    async fn on_outcome(&mut self, sample: &Sample) -> anyhow::Result<()> {
        match decode(sample) {
            Ok((o, _)) => self.accept_outcome(o).await,
            Err(e) => {
                self.stats.bad_messages += 1;
                tracing::warn!(%e, "bad move outcome");
                Ok(())
            }
        }
    }

    /// A move's outcome, native or from Nav2's goal status.
    async fn accept_outcome(&mut self, outcome: MoveOutcome) -> anyhow::Result<()> {
        self.move_ended = Some(Instant::now());
        if outcome.robot != self.robot {
            self.stats.bad_messages += 1;
            return Ok(());
        }
        self.closed.on |= self.cfg.motion.closed_loop == ClosedLoop::Auto;
        self.closed.now_ns = self.closed.now_ns.max(outcome.stamp_ns);
        let Some(m) = self.closed.motion.as_mut() else {
            return Ok(());
        };
        let next = m.on_outcome(&outcome);
        tracing::debug!(step = outcome.step, status = ?outcome.status, ?next, "move outcome");
        self.on_next(next).await
    }

    /// The move under way had no outcome in time: cancelled, then handled as aborted.
    async fn on_move_timeout(&mut self) -> anyhow::Result<()> {
        self.closed.deadline = None;
        tracing::warn!(
            timeout_s = self.cfg.motion.move_timeout_s,
            "move timed out; cancelling it"
        );
        self.cancel_move().await;
        let now = self.closed.now_ns;
        let Some(m) = self.closed.motion.as_mut() else {
            return Ok(());
        };
        let next = m.on_timeout(now);
        self.on_next(next).await
    }

    /// Tells the robot to stop the move under way, if any (a failure is logged).
    async fn cancel_move(&mut self) {
        let Some(a) = self.closed.motion.as_ref().and_then(Motion::moving) else {
            return;
        };
        let cancel = Cancel {
            robot: a.robot.clone(),
            episode: a.episode.clone(),
            step: a.step,
        };
        self.closed.deadline = None;
        let sent = send(&self.ports.cancel, &cancel, self.out).await;
        if let Err(e) = sent {
            self.stats.failed_publishes += 1;
            tracing::warn!(%e, "cancel not published");
        }
        if let Some(n) = self.ros2.as_mut() {
            n.cancel_goal();
        }
    }

    /// Carries out what the loop said about a move.
    async fn on_next(&mut self, next: Next) -> anyhow::Result<()> {
        match next {
            Next::Ignore => Ok(()),
            Next::Resend(action) => {
                tracing::info!(step = action.step, "move failed; sending it again");
                self.publish_action(&action).await;
                self.arm_deadline();
                Ok(())
            }
            Next::Step { blocked, .. } => {
                self.closed.deadline = None;
                let moving_to = self.closed.moving_to.take();
                self.closed.blocked = blocked.and(moving_to);
                self.act_closed().await
            }
        }
    }

    fn arm_deadline(&mut self) {
        let timeout = std::time::Duration::from_secs_f64(self.cfg.motion.move_timeout_s);
        self.closed.deadline = Some(tokio::time::Instant::now() + timeout);
    }

    /// With the closed loop: acts when the robot is ready for a step and the freshest
    /// detections and candidates are both stamped after it got there.
    async fn act_closed(&mut self) -> anyhow::Result<()> {
        let cl = &mut self.closed;
        let (Some(after), Some(c)) = (
            cl.motion.as_ref().and_then(Motion::ready_after),
            self.core.as_mut(),
        ) else {
            return Ok(());
        };
        // A robot that sends odometry: the step waits for the episode's first pose, and
        // inputs stamped before it are from before the task.
        let posed = !cl.odometry || !cl.odom.is_empty();
        let after = after.max(cl.odom.front().map_or(0, |o| o.stamp_ns));
        let fresh = |stamp: u64| stamp >= after;
        let ready = posed
            && cl.det.as_ref().is_some_and(|(d, _)| fresh(d.stamp_ns))
            && cl.cands.as_ref().is_some_and(|(k, _)| fresh(k.stamp_ns));
        if !ready {
            return Ok(());
        }
        let (Some((mut det, td)), Some((mut cands, tc))) = (cl.det.take(), cl.cands.take()) else {
            return Ok(());
        };
        det.step = cl.step;
        cands.step = cl.step;
        cl.step += 1;
        if let Some(odom) = cl.odom_at(cands.stamp_ns).cloned() {
            let pose = cl.places.observe(&odom, &mut cands);
            c.set_pose(pose);
        }
        if let Some(blocked) = cl.blocked.take() {
            cands.candidates.retain(|k| k.id != blocked);
        }
        // Nothing is acted on until this step's move has its outcome.
        if let Some(m) = cl.motion.as_mut() {
            m.deciding();
        }
        let decide_start = Instant::now();
        let fx = c.on_observation(&det, cands);
        let decide_us = micros(decide_start, Instant::now());
        if fx.action.is_some() {
            self.decide_recent.push(decide_us);
        }
        self.apply(fx, Some((td.min(tc), td.max(tc)))).await
    }

    /// Publishes an action; a failure is counted and logged, and the edge keeps running
    /// (the robot re-sends its observation, or the move times out, and it goes out again).
    async fn publish_action(&mut self, action: &Action) {
        let sent = send(&self.ports.action, action, self.out).await;
        if let Err(e) = sent {
            self.stats.failed_publishes += 1;
            tracing::warn!(%e, step = action.step, "action not published");
        }
        if let Some(n) = self.ros2.as_mut() {
            if let Err(e) = n.on_action(action).await {
                self.stats.failed_publishes += 1;
                tracing::warn!(%e, "ROS 2 goal not published");
            }
        }
    }

    /// After an observation: acts on the latest step whose two inputs are both in.
    async fn act_if_ready(&mut self) -> anyhow::Result<()> {
        let (Some(step), Some(c)) = (self.pairing.ready(), self.core.as_mut()) else {
            return Ok(());
        };
        let Some(p) = self.pairing.take(step) else {
            return Ok(());
        };
        let decide_start = Instant::now();
        let fx = c.on_observation(&p.det, p.cands);
        let decide_us = micros(decide_start, Instant::now());
        let held = fx.action.is_none() || fx.resent;
        if !held {
            self.decide_recent.push(decide_us);
        }
        self.apply(fx, if held { None } else { Some((p.first, p.last)) })
            .await
    }

    /// What the robot is doing and its counters so far, for its stats queryable.
    fn robot_stats(&self) -> RobotStats {
        let core = self.core.as_ref();
        let ms = |us: u32| f64::from(us) / 1e3;
        let live = core.map(|c| c.live_stats()).unwrap_or_default();
        // A finished episode's counts are in the totals already.
        let running = match core.is_some_and(|c| !c.is_done()) {
            true => live,
            false => Default::default(),
        };
        RobotStats {
            robot: self.robot.clone(),
            episode: core.map(|c| c.task().episode.clone()).unwrap_or_default(),
            step: live.steps,
            last_confidence: live.confidence.map(f64::from),
            last_action: self.last_action.clone(),
            degraded: self.client.live_replicas().is_empty(),
            planner_calls: u64::from(self.stats.planner_calls + running.planner_calls),
            fallbacks: u64::from(self.stats.fallbacks + running.fallbacks),
            episodes: u64::from(self.stats.episodes),
            steps: u64::from(self.stats.steps + running.steps),
            bad_messages: u64::from(self.stats.bad_messages),
            stale_replies: u64::from(self.stats.stale_replies + running.stale_replies),
            step_ms_p50: ms(self.step_recent.percentile(50.0)),
            step_ms_p99: ms(self.step_recent.percentile(99.0)),
            plan_rtt_ms_p50: ms(self.plan_rtt_recent.percentile(50.0)),
            plan_rtt_ms_p99: ms(self.plan_rtt_recent.percentile(99.0)),
        }
    }

    /// Answers a stats query; a reply that cannot go out is logged, never fatal.
    async fn on_stats(&self, query: &Query) {
        let sent = match serde_json::to_vec(&self.robot_stats()) {
            Ok(json) => query.reply(query.key_expr().clone(), json).await,
            Err(e) => query.reply_err(e.to_string()).await,
        };
        if let Err(e) = sent {
            tracing::warn!(%e, "stats reply failed");
        }
    }

    /// Inputs refused so far, whole or in part, for `/diagnostics`' "rejected in the last
    /// period".
    fn rejected_inputs(&self) -> u64 {
        let ros2 = self.ros2.as_ref().map(|n| n.stats());
        let partial = ros2.map_or(0, |r| {
            r.rejected_detections + r.rejected_waypoints + r.rejected_odometry
        });
        u64::from(self.stats.bad_messages)
            + u64::from(self.stats.rejected_detections + self.stats.rejected_candidates)
            + u64::from(partial)
    }

    /// Publishes the robot's status on `/diagnostics`; a failure is logged, never fatal.
    async fn on_diagnostics(&mut self) {
        let stats = self.robot_stats();
        let rejected = self.rejected_inputs();
        // While the robot drives, a detector may be quiet (or run only when standing):
        // the clock runs from the end of the last move, and stops during one.
        let moving = (self.closed.motion.as_ref()).is_some_and(|m| m.moving().is_some());
        let running = self.core.as_ref().is_some_and(|c| !c.is_done()) && !moving;
        let since = [self.last_detections, self.episode_started, self.move_ended]
            .into_iter()
            .flatten()
            .max();
        let period = sfco_ros2::diagnostics::Period {
            rejected: rejected.saturating_sub(self.rejected_reported),
            since_detections_s: since.filter(|_| running).map(|t| t.elapsed().as_secs_f64()),
            no_detections_s: NO_DETECTIONS_S,
        };
        self.rejected_reported = rejected;
        let status =
            sfco_ros2::diagnostics::status(&format!("sfco_edge: {}", self.robot), &stats, period);
        if let Some(n) = self.ros2.as_mut() {
            if let Err(e) = n.on_diagnostics(status).await {
                tracing::warn!(%e, "diagnostics not published");
            }
        }
    }

    /// The outcome of a plan request.
    async fn on_plan(&mut self, outcome: Outcome) -> anyhow::Result<()> {
        if outcome.result.is_ok() {
            self.plan_rtt_recent.push(micros_of(outcome.rtt));
        }
        let Some(c) = self.core.as_mut() else {
            return Ok(());
        };
        let fx = match outcome.result {
            Ok(plan) => {
                if let Some(r) = &self.recorder {
                    let step = self.request_steps.remove(&outcome.request_id);
                    if c.pending() == Some(outcome.request_id) {
                        let ep = c.task().episode.clone();
                        let rtt_ms = outcome.rtt.as_secs_f64() * 1e3;
                        r.log_plan(&ep, step.unwrap_or(0), &plan, outcome.source, rtt_ms);
                    }
                }
                let rtt_s = outcome.rtt.as_secs_f64();
                c.on_plan(outcome.request_id, &plan, outcome.source, rtt_s)
            }
            Err(e) => {
                // No cloud and no fallback: the episode cannot go on.
                tracing::error!(%e, "no plan");
                c.cancel()
            }
        };
        self.apply(fx, None).await
    }

    /// With the closed loop: `action` as the robot knows it (its own id for the place),
    /// and the move under way from now on; else `action` as it is.
    fn closed_action(&mut self, action: &Action) -> Action {
        let mut out = action.clone();
        let cl = &mut self.closed;
        let Some(m) = cl.motion.as_mut().filter(|_| cl.on) else {
            return out;
        };
        if let ActionKind::MoveTo { candidate, .. } = &mut out.kind {
            cl.moving_to = Some(candidate.clone());
            *candidate = cl.places.robot_id(candidate).to_owned();
        }
        m.sent(&out);
        if matches!(out.kind, ActionKind::MoveTo { .. }) {
            self.arm_deadline();
        }
        out
    }

    /// Carries out what the core asked for. `since`: the step's (first, last) input
    /// arrivals, for a fresh action.
    async fn apply(
        &mut self,
        fx: Effects,
        since: Option<(Instant, Instant)>,
    ) -> anyhow::Result<()> {
        if let Some(req) = fx.request {
            if let Some(r) = &self.recorder {
                r.log_request(&req);
                self.request_steps.insert(req.request_id, req.step);
                while self.request_steps.len() > MAX_UNPAIRED {
                    self.request_steps.pop_first();
                }
            }
            let client = self.client.clone();
            let tx = self.plan_tx.clone();
            // The request is the episode's: it runs in the episode's span.
            let request = async move {
                let outcome = client.request(&req).await;
                let _ = tx.send(outcome);
            };
            tokio::spawn(request.instrument(Span::current()));
        }
        if let Some(action) = &fx.action {
            let action = &self.closed_action(action);
            self.publish_action(action).await;
            self.last_action = Some(match &action.kind {
                ActionKind::MoveTo { candidate, .. } => format!("move_to {candidate}"),
                ActionKind::Stop => "stop".to_owned(),
            });
            if let (Some((first, last)), Some(c)) = (since, self.core.as_mut()) {
                let step_us = micros(last, Instant::now());
                c.record_step_latency(step_us, micros(first, last));
                self.step_recent.push(step_us);
                match c.pending().is_some() {
                    true => {
                        self.stats.steps_in_flight += 1;
                        self.step_in_flight_recent.push(step_us);
                    }
                    false => self.step_idle_recent.push(step_us),
                }
            }
        }
        if let Some(tel) = &fx.telemetry {
            if let (Some(r), Some(c)) = (&self.recorder, self.core.as_ref()) {
                let (graph, subgoal) = (c.last_graph(), c.current_subgoal());
                r.log_step(tel, self.cfg.tau, graph, subgoal, c.last_trace());
            }
            let sent = send(&self.ports.telemetry, tel, self.out).await;
            let ros2 = match self.ros2.as_mut() {
                Some(n) => n.on_telemetry(tel).await,
                None => Ok(()),
            };
            for e in [sent.err(), ros2.err().map(anyhow::Error::from)]
                .into_iter()
                .flatten()
            {
                self.stats.failed_publishes += 1;
                tracing::warn!(%e, "telemetry not published");
            }
        }
        if let Some(mut report) = fx.report {
            if let Some(m) = self.closed.motion.as_ref() {
                report.moves = m.counts;
            }
            let stats = &mut self.stats;
            stats.episodes += 1;
            stats.steps += report.steps;
            stats.planner_calls += report.planner_calls;
            stats.fallbacks += report.fallbacks;
            stats.rejected_detections += report.rejected_detections;
            stats.rejected_candidates += report.rejected_candidates;
            stats.stale_replies += report.stale_replies;
            let (m, t) = (report.moves, &mut stats.moves);
            t.arrived += m.arrived;
            t.aborted += m.aborted;
            t.timed_out += m.timed_out;
            t.retried += m.retried;
            t.rechosen += m.rechosen;
            tracing::info!(
                episode = report.episode,
                steps = report.steps,
                calls = report.planner_calls,
                stop = ?report.stop,
                "episode done"
            );
            let sent = send(&self.ports.report, &report, self.out).await;
            let ros2 = match self.ros2.as_mut() {
                Some(n) => n.on_report(&report).await,
                None => Ok(()),
            };
            for e in [sent.err(), ros2.err().map(anyhow::Error::from)]
                .into_iter()
                .flatten()
            {
                self.stats.failed_publishes += 1;
                tracing::warn!(%e, "episode report not published");
            }
        }
        Ok(())
    }
}

/// What the closed loop keeps of an observation half: the freshest by stamp.
trait Fresh: Sized {
    fn stamp(&self) -> u64;
    fn keep(self, closed: &mut ClosedState, arrived: Instant);
}

impl Fresh for Detections {
    fn stamp(&self) -> u64 {
        self.stamp_ns
    }
    fn keep(self, closed: &mut ClosedState, arrived: Instant) {
        if closed
            .det
            .as_ref()
            .is_none_or(|(d, _)| d.stamp_ns <= self.stamp_ns)
        {
            closed.det = Some((self, arrived));
        }
    }
}

impl Fresh for Candidates {
    fn stamp(&self) -> u64 {
        self.stamp_ns
    }
    fn keep(self, closed: &mut ClosedState, arrived: Instant) {
        if closed
            .cands
            .as_ref()
            .is_none_or(|(c, _)| c.stamp_ns <= self.stamp_ns)
        {
            closed.cands = Some((self, arrived));
        }
    }
}
