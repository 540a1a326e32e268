//! The native keys: the simulated robot speaks the robot protocol of `docs/robot.md`
//! (task, detections, candidates out; actions and the episode report in).

use super::{Answer, RobotPort};
use crate::episodes::Episode;
use anyhow::anyhow;
use sfco_shared::msg::{
    Action, Candidates, Detections, EpisodeReport, Message, MoveOutcome, Odometry, Task,
};
use sfco_shared::{keys, wire};
use std::time::Duration;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
use zenoh::Session;

/// One simulated robot's Zenoh endpoints.
pub struct RobotLink {
    robot: String,
    session: Session,
    actions: Subscriber<FifoChannelHandler<Sample>>,
    reports: Subscriber<FifoChannelHandler<Sample>>,
}

impl RobotLink {
    pub async fn new(session: Session, robot: &str) -> anyhow::Result<Self> {
        let z = |e: zenoh::Error| anyhow!(e);
        Ok(RobotLink {
            robot: robot.to_owned(),
            actions: session
                .declare_subscriber(keys::action(robot)?)
                .await
                .map_err(z)?,
            reports: session
                .declare_subscriber(keys::report(robot)?)
                .await
                .map_err(z)?,
            session,
        })
    }

    async fn put(&self, key: String, bytes: Vec<u8>) -> anyhow::Result<()> {
        self.session.put(key, bytes).await.map_err(|e| anyhow!(e))
    }

    /// The next message on `sub` that decodes and that `keep` takes, or None after `wait`.
    async fn next<M: Message, T>(
        sub: &Subscriber<FifoChannelHandler<Sample>>,
        what: &str,
        wait: Duration,
        keep: impl Fn(M) -> Option<T>,
    ) -> anyhow::Result<Option<T>> {
        let deadline = tokio::time::Instant::now() + wait;
        loop {
            let sample = match tokio::time::timeout_at(deadline, sub.recv_async()).await {
                Err(_) => return Ok(None),
                Ok(Err(e)) => return Err(anyhow!("{what} subscriber closed: {e}")),
                Ok(Ok(s)) => s,
            };
            match wire::decode::<M>(&sample.payload().to_bytes()) {
                Ok(m) => {
                    if let Some(t) = keep(m) {
                        return Ok(Some(t));
                    }
                }
                Err(e) => tracing::warn!(%e, "bad {what} ignored"),
            }
        }
    }
}

/// Detections and candidates, encoded, with their keys.
pub struct NativeObservation {
    detections: (String, Vec<u8>),
    candidates: (String, Vec<u8>),
}

impl RobotPort for RobotLink {
    type Sent = NativeObservation;

    fn robot(&self) -> &str {
        &self.robot
    }

    async fn begin(&mut self, episode: &Episode, id: &str) -> anyhow::Result<()> {
        // Reports and actions of an earlier episode that arrived late must not be taken
        // for this one.
        while let Ok(Some(_)) = self.reports.try_recv() {}
        while let Ok(Some(_)) = self.actions.try_recv() {}
        let task = Task {
            robot: self.robot.clone(),
            episode: id.to_owned(),
            instruction: episode.instruction.clone(),
            kind: episode.kind,
        };
        self.put(keys::task(&self.robot)?, wire::encode(&task)?)
            .await
    }

    fn prepare(&mut self, det: &Detections, cands: &Candidates) -> anyhow::Result<Self::Sent> {
        Ok(NativeObservation {
            detections: (keys::detections(&self.robot)?, wire::encode(det)?),
            candidates: (keys::candidates(&self.robot)?, wire::encode(cands)?),
        })
    }

    async fn send(&mut self, sent: &Self::Sent) -> anyhow::Result<()> {
        for (key, bytes) in [&sent.detections, &sent.candidates] {
            self.put(key.clone(), bytes.clone()).await?;
        }
        Ok(())
    }

    async fn answer(
        &self,
        episode: &str,
        step: u32,
        _: &Self::Sent,
        wait: Duration,
    ) -> anyhow::Result<Option<Answer>> {
        // An older step's or episode's action is skipped.
        Self::next(&self.actions, "action", wait, |a: Action| {
            (a.episode == episode && a.step == step).then_some(Answer::Act(a.kind))
        })
        .await
    }

    async fn action_from(
        &self,
        episode: &str,
        min_step: u32,
        wait: Duration,
    ) -> anyhow::Result<Option<(u32, Answer)>> {
        Self::next(&self.actions, "action", wait, |a: Action| {
            (a.episode == episode && a.step >= min_step).then_some((a.step, Answer::Act(a.kind)))
        })
        .await
    }

    async fn send_odometry(&mut self, odom: &Odometry) -> anyhow::Result<()> {
        self.put(keys::odom(&self.robot)?, wire::encode(odom)?)
            .await
    }

    async fn send_outcome(&mut self, outcome: &MoveOutcome) -> anyhow::Result<()> {
        self.put(keys::outcome(&self.robot)?, wire::encode(outcome)?)
            .await
    }

    async fn report(&self, episode: &str, wait: Duration) -> anyhow::Result<Option<EpisodeReport>> {
        Self::next(&self.reports, "report", wait, |r: EpisodeReport| {
            (r.episode == episode).then_some(r)
        })
        .await
    }
}
