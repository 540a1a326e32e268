//! `sfco-cloud status`: the live planner replicas and robots of a fleet, from their
//! liveliness tokens (`sfco/alive/planner/*`, `sfco/alive/edge/*`) and their stats
//! queryables (`sfco/planner/{replica}/stats`, `sfco/robot/{robot}/stats`).
//!
//! Every wait is bounded by the timeout: a token that is alive but whose stats do not
//! come back in time is listed as `unresponsive`, never waited on. The rows are sorted
//! by id. [`render_table`] is pure, for people; [`FleetStatus`] serialises for programs.

use crate::metrics::ServeStats;
use serde::{Deserialize, Serialize};
use sfco_shared::keys;
use sfco_shared::stats::RobotStats;
use std::time::Duration;
use zenoh::Session;

/// Whether a live member answered its stats query.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum State {
    Ok,
    /// Its token is alive, but its stats did not come back within the timeout (or did
    /// not parse).
    Unresponsive,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Replica {
    pub id: String,
    pub state: State,
    pub stats: Option<ServeStats>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Robot {
    pub id: String,
    pub state: State,
    pub stats: Option<RobotStats>,
}

/// One look at the fleet.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FleetStatus {
    pub replicas: Vec<Replica>,
    pub robots: Vec<Robot>,
}

/// Why the fleet could not be looked at.
#[derive(Debug, thiserror::Error)]
pub enum StatusError {
    #[error("liveliness query {key}: {message}")]
    Liveliness { key: String, message: String },
}

/// The ids of the live tokens on `key` (a `*` pattern), sorted, deduplicated; what
/// arrives within `timeout`.
async fn alive(
    session: &Session,
    key: &str,
    of: fn(&str) -> Option<&str>,
    timeout: Duration,
) -> Result<Vec<String>, StatusError> {
    let replies = tokio::time::timeout(timeout, session.liveliness().get(key).timeout(timeout))
        .await
        .map_err(|_| StatusError::Liveliness {
            key: key.to_owned(),
            message: format!("no answer within {timeout:?}"),
        })?
        .map_err(|e| StatusError::Liveliness {
            key: key.to_owned(),
            message: e.to_string(),
        })?;
    let deadline = tokio::time::Instant::now() + timeout;
    let mut ids = Vec::new();
    while let Ok(Ok(reply)) = tokio::time::timeout_at(deadline, replies.recv_async()).await {
        if let Ok(sample) = reply.result() {
            if let Some(id) = of(sample.key_expr().as_str()) {
                ids.push(id.to_owned());
            }
        }
    }
    ids.sort();
    ids.dedup();
    Ok(ids)
}

/// The first reply on `key` parsed as `T`, or None when nothing valid comes within
/// `timeout`.
///
/// Replies are taken as they come (no consolidation): zenoh's default holds them until
/// every route has answered, and a peer edge whose router has just gone keeps routing
/// queries to it for a while, so its own answer would wait out the timeout.
async fn ask<T: serde::de::DeserializeOwned>(
    session: &Session,
    key: &str,
    timeout: Duration,
) -> Option<T> {
    let get = session
        .get(key)
        .consolidation(zenoh::query::ConsolidationMode::None)
        .timeout(timeout);
    let replies = tokio::time::timeout(timeout, get).await.ok()?.ok()?;
    let deadline = tokio::time::Instant::now() + timeout;
    while let Ok(Ok(reply)) = tokio::time::timeout_at(deadline, replies.recv_async()).await {
        if let Ok(sample) = reply.result() {
            match serde_json::from_slice(&sample.payload().to_bytes()) {
                Ok(v) => return Some(v),
                Err(e) => tracing::warn!(key, %e, "stats reply is not valid JSON"),
            }
        }
    }
    None
}

/// Asks every one of `ids` at once (`ask(id)`, itself bounded by twice `timeout`), and
/// waits for the answers at most three times `timeout` in all. Every id comes back, in
/// the order given: None when its answer did not come in time (or its task failed).
async fn ask_all<T, F, Fut>(ids: Vec<String>, timeout: Duration, ask: F) -> Vec<(String, Option<T>)>
where
    T: Send + 'static,
    F: Fn(String) -> Fut,
    Fut: std::future::Future<Output = Option<T>> + Send + 'static,
{
    let mut tasks = tokio::task::JoinSet::new();
    for id in &ids {
        let asked = ask(id.clone());
        let id = id.clone();
        tasks.spawn(async move { (id, asked.await) });
    }
    let mut answers = std::collections::HashMap::new();
    let deadline = tokio::time::Instant::now() + timeout * 3;
    while let Ok(Some(joined)) = tokio::time::timeout_at(deadline, tasks.join_next()).await {
        if let Ok((id, stats)) = joined {
            answers.insert(id, stats);
        }
    }
    // Dropping the set aborts the tasks still running.
    ids.into_iter()
        .map(|id| {
            let stats = answers.remove(&id).flatten();
            (id, stats)
        })
        .collect()
}

/// The stats of `id` on `key(id)`, within `timeout`.
fn stats_of<T: serde::de::DeserializeOwned + Send + 'static>(
    session: &Session,
    key: fn(&str) -> Result<String, keys::KeyError>,
    timeout: Duration,
) -> impl Fn(String) -> std::pin::Pin<Box<dyn std::future::Future<Output = Option<T>> + Send>> {
    let session = session.clone();
    move |id| {
        let session = session.clone();
        Box::pin(async move {
            match key(&id) {
                Ok(k) => ask::<T>(&session, &k, timeout).await,
                Err(_) => None,
            }
        })
    }
}

/// Asks every live replica and robot for its stats at once, each within `timeout`.
pub async fn gather(session: &Session, timeout: Duration) -> Result<FleetStatus, StatusError> {
    let replica_ids = alive(
        session,
        &keys::planner_alive_any(),
        keys::replica_of_alive,
        timeout,
    )
    .await?;
    let robot_ids = alive(
        session,
        &keys::edge_alive_any(),
        keys::robot_of_alive,
        timeout,
    )
    .await?;
    let state = |ok: bool| if ok { State::Ok } else { State::Unresponsive };
    let mut out = FleetStatus::default();
    let replica_stats = stats_of::<ServeStats>(session, keys::planner_stats, timeout);
    for (id, stats) in ask_all(replica_ids, timeout, replica_stats).await {
        out.replicas.push(Replica {
            state: state(stats.is_some()),
            id,
            stats,
        });
    }
    let robot_stats = stats_of::<RobotStats>(session, keys::robot_stats, timeout);
    for (id, stats) in ask_all(robot_ids, timeout, robot_stats).await {
        out.robots.push(Robot {
            state: state(stats.is_some()),
            id,
            stats,
        });
    }
    out.replicas.sort_by(|a, b| a.id.cmp(&b.id));
    out.robots.sort_by(|a, b| a.id.cmp(&b.id));
    Ok(out)
}

fn table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut widths: Vec<usize> = header.iter().map(|h| h.len()).collect();
    for row in rows {
        for (w, cell) in widths.iter_mut().zip(row) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let line = |cells: Vec<String>| {
        let padded: Vec<String> = cells
            .iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c:<w$}"))
            .collect();
        padded.join("  ").trim_end().to_owned() + "\n"
    };
    let mut out = line(header.iter().map(|h| h.to_string()).collect());
    for row in rows {
        out.push_str(&line(row.clone()));
    }
    out
}

/// The status as two tables, for people.
pub fn render_table(status: &FleetStatus) -> String {
    let dash = || "-".to_owned();
    let replicas: Vec<Vec<String>> = status
        .replicas
        .iter()
        .map(|r| match (&r.state, &r.stats) {
            (State::Ok, Some(s)) => vec![
                r.id.clone(),
                "ok".into(),
                s.planner.clone(),
                s.served.to_string(),
                s.errors.to_string(),
                format!("{:.1}", s.latency_ms_p50),
                format!("{:.1}", s.latency_ms_p99),
            ],
            _ => vec![
                r.id.clone(),
                "unresponsive".into(),
                dash(),
                dash(),
                dash(),
                dash(),
                dash(),
            ],
        })
        .collect();
    let robots: Vec<Vec<String>> = status
        .robots
        .iter()
        .map(|r| match (&r.state, &r.stats) {
            (State::Ok, Some(s)) => vec![
                r.id.clone(),
                if s.degraded { "degraded" } else { "ok" }.into(),
                if s.episode.is_empty() {
                    dash()
                } else {
                    s.episode.clone()
                },
                s.step.to_string(),
                s.last_confidence.map_or_else(dash, |c| format!("{c:.2}")),
                s.last_action.clone().unwrap_or_else(dash),
                s.fallbacks.to_string(),
            ],
            _ => {
                let mut row = vec![r.id.clone(), "unresponsive".into()];
                row.extend(std::iter::repeat_with(dash).take(5));
                row
            }
        })
        .collect();
    let mut out = table(
        &[
            "REPLICA", "STATE", "PLANNER", "SERVED", "ERRORS", "P50_MS", "P99_MS",
        ],
        &replicas,
    );
    out.push('\n');
    out.push_str(&table(
        &[
            "ROBOT",
            "STATE",
            "EPISODE",
            "STEP",
            "C_T",
            "LAST_ACTION",
            "FALLBACKS",
        ],
        &robots,
    ));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_member_whose_answer_never_comes_is_listed_without_stats() {
        let timeout = Duration::from_millis(50);
        let t0 = std::time::Instant::now();
        let got = ask_all(
            vec!["hangs".to_owned(), "answers".to_owned(), "fails".to_owned()],
            timeout,
            |id: String| async move {
                match id.as_str() {
                    "answers" => Some(7),
                    "fails" => None,
                    // Past every bound: the task is still running when the wait ends.
                    _ => {
                        tokio::time::sleep(Duration::from_secs(3600)).await;
                        Some(0)
                    }
                }
            },
        )
        .await;
        assert_eq!(
            got,
            [
                ("hangs".to_owned(), None),
                ("answers".to_owned(), Some(7)),
                ("fails".to_owned(), None)
            ]
        );
        assert!(t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());
    }

    #[test]
    fn the_table_lists_every_member_and_marks_the_silent_ones() {
        let status = FleetStatus {
            replicas: vec![
                Replica {
                    id: "cloud1".into(),
                    state: State::Ok,
                    stats: Some(ServeStats {
                        planner: "rules".into(),
                        served: 12,
                        errors: 1,
                        latency_ms_p50: 1.25,
                        latency_ms_p99: 9.0,
                        ..ServeStats::default()
                    }),
                },
                Replica {
                    id: "cloud2".into(),
                    state: State::Unresponsive,
                    stats: None,
                },
            ],
            robots: vec![Robot {
                id: "robot1".into(),
                state: State::Ok,
                stats: Some(RobotStats {
                    episode: "ep7".into(),
                    step: 4,
                    last_confidence: Some(0.5),
                    last_action: Some("forward".into()),
                    degraded: true,
                    fallbacks: 2,
                    ..RobotStats::default()
                }),
            }],
        };
        let text = render_table(&status);
        let lines: Vec<&str> = text.lines().collect();
        assert!(
            lines[0].starts_with("REPLICA  STATE         PLANNER"),
            "{text}"
        );
        assert_eq!(
            lines[1].split_whitespace().collect::<Vec<_>>(),
            ["cloud1", "ok", "rules", "12", "1", "1.2", "9.0"]
        );
        assert!(lines[2].starts_with("cloud2   unresponsive  -"), "{text}");
        assert_eq!(lines[3], "");
        assert!(lines[4].starts_with("ROBOT"), "{text}");
        assert_eq!(
            lines[5].split_whitespace().collect::<Vec<_>>(),
            ["robot1", "degraded", "ep7", "4", "0.50", "forward", "2"]
        );
        let json = serde_json::to_string(&status).unwrap();
        assert_eq!(serde_json::from_str::<FleetStatus>(&json).unwrap(), status);
        assert!(json.contains(r#""state":"unresponsive""#), "{json}");
    }
}
