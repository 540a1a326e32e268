//! Every Zenoh key expression of the system is built here; no key string literal appears
//! anywhere else.
//!
//! | key | publisher | payload |
//! |---|---|---|
//! | `sfco/robot/{robot}/task` | operator / simulator | [`crate::msg::Task`] |
//! | `sfco/robot/{robot}/detections` | detector / simulator | [`crate::msg::Detections`] |
//! | `sfco/robot/{robot}/candidates` | waypoint generator / simulator | [`crate::msg::Candidates`] |
//! | `sfco/robot/{robot}/action` | edge | [`crate::msg::Action`] |
//! | `sfco/robot/{robot}/telemetry` | edge | [`crate::msg::Telemetry`] |
//! | `sfco/robot/{robot}/report` | edge | [`crate::msg::EpisodeReport`] |
//! | `sfco/planner/{replica}/plan` | cloud (queryable) | [`crate::msg::PlanRequest`] -> [`crate::msg::PlanReply`] |
//! | `sfco/planner/{replica}/stats` | cloud (queryable) | JSON counters and latency percentiles |
//! | `sfco/robot/{robot}/stats` | edge (queryable) | JSON counters, step and plan-RTT percentiles |
//! | `sfco/alive/planner/{replica}` | cloud (liveliness token) | - |
//! | `sfco/alive/edge/{robot}` | edge (liveliness token) | - |

use thiserror::Error;

/// Root of every key.
const ROOT: &str = "sfco";

#[derive(Debug, Error, PartialEq, Eq)]
pub enum KeyError {
    #[error("id {0:?} is empty or longer than 64 characters")]
    Length(String),
    #[error("id {0:?} may only hold ASCII letters, digits, '-', '_' and '.'")]
    Chars(String),
}

/// Checks a robot or replica id: 1..=64 characters of `[A-Za-z0-9_.-]`, so it can never
/// inject a `/`, `*`, `$` or `?` into a key expression.
pub fn validate_id(id: &str) -> Result<(), KeyError> {
    if id.is_empty() || id.len() > 64 {
        return Err(KeyError::Length(id.to_owned()));
    }
    if !id
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.'))
    {
        return Err(KeyError::Chars(id.to_owned()));
    }
    Ok(())
}

fn robot_key(robot: &str, leaf: &str) -> Result<String, KeyError> {
    validate_id(robot)?;
    Ok(format!("{ROOT}/robot/{robot}/{leaf}"))
}

pub fn task(robot: &str) -> Result<String, KeyError> {
    robot_key(robot, "task")
}
pub fn detections(robot: &str) -> Result<String, KeyError> {
    robot_key(robot, "detections")
}
pub fn candidates(robot: &str) -> Result<String, KeyError> {
    robot_key(robot, "candidates")
}
/// The robot's odometry (robot protocol 7).
pub fn odom(robot: &str) -> Result<String, KeyError> {
    robot_key(robot, "odom")
}
/// The outcome of each move (robot protocol 7).
pub fn outcome(robot: &str) -> Result<String, KeyError> {
    robot_key(robot, "outcome")
}
/// Move cancels, edge to robot (robot protocol 7).
pub fn cancel(robot: &str) -> Result<String, KeyError> {
    robot_key(robot, "cancel")
}
pub fn action(robot: &str) -> Result<String, KeyError> {
    robot_key(robot, "action")
}
pub fn telemetry(robot: &str) -> Result<String, KeyError> {
    robot_key(robot, "telemetry")
}
pub fn report(robot: &str) -> Result<String, KeyError> {
    robot_key(robot, "report")
}

/// The queryable of one planner replica.
pub fn planner(replica: &str) -> Result<String, KeyError> {
    validate_id(replica)?;
    Ok(format!("{ROOT}/planner/{replica}/plan"))
}

/// The stats queryable of one planner replica (JSON counters and latency percentiles).
pub fn planner_stats(replica: &str) -> Result<String, KeyError> {
    validate_id(replica)?;
    Ok(format!("{ROOT}/planner/{replica}/stats"))
}

/// The stats queryable of one edge (JSON counters, step and plan-RTT percentiles).
pub fn robot_stats(robot: &str) -> Result<String, KeyError> {
    robot_key(robot, "stats")
}

/// Liveliness token of one planner replica.
pub fn planner_alive(replica: &str) -> Result<String, KeyError> {
    validate_id(replica)?;
    Ok(format!("{ROOT}/alive/planner/{replica}"))
}

/// Matches the liveliness tokens of every planner replica.
pub fn planner_alive_any() -> String {
    format!("{ROOT}/alive/planner/*")
}

/// The replica id of a planner liveliness key, if `key` is one.
pub fn replica_of_alive(key: &str) -> Option<&str> {
    let rest = key.strip_prefix(ROOT)?.strip_prefix("/alive/planner/")?;
    validate_id(rest).ok().map(|_| rest)
}

/// Liveliness token of one edge.
pub fn edge_alive(robot: &str) -> Result<String, KeyError> {
    validate_id(robot)?;
    Ok(format!("{ROOT}/alive/edge/{robot}"))
}

/// Matches the liveliness tokens of every edge.
pub fn edge_alive_any() -> String {
    format!("{ROOT}/alive/edge/*")
}

/// The robot id of an edge liveliness key, if `key` is one.
pub fn robot_of_alive(key: &str) -> Option<&str> {
    let rest = key.strip_prefix(ROOT)?.strip_prefix("/alive/edge/")?;
    validate_id(rest).ok().map(|_| rest)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_built_from_valid_ids_only() {
        assert_eq!(action("r1").unwrap(), "sfco/robot/r1/action");
        assert_eq!(planner("a").unwrap(), "sfco/planner/a/plan");
        assert_eq!(planner_stats("a").unwrap(), "sfco/planner/a/stats");
        assert_eq!(robot_stats("r1").unwrap(), "sfco/robot/r1/stats");
        assert!(planner_stats("a/b").is_err());
        assert!(matches!(detections(""), Err(KeyError::Length(_))));
        assert!(matches!(detections("a/b"), Err(KeyError::Chars(_))));
        assert!(matches!(planner("**"), Err(KeyError::Chars(_))));
        assert!(validate_id(&"x".repeat(65)).is_err());
    }

    #[test]
    fn replica_round_trips_through_its_alive_key() {
        let key = planner_alive("cloud-2").unwrap();
        assert_eq!(replica_of_alive(&key), Some("cloud-2"));
        assert_eq!(replica_of_alive("sfco/alive/edge/r1"), None);
        assert_eq!(robot_of_alive(&edge_alive("r-1").unwrap()), Some("r-1"));
        assert_eq!(robot_of_alive("sfco/alive/planner/c1"), None);
        assert_eq!(replica_of_alive("sfco/alive/planner/a/b"), None);
    }
}
