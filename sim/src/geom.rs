//! Angles and frames at the simulator boundary.
//!
//! Simulator convention (Matterport3D): heading 0 looks along world `+y` and grows
//! clockwise seen from above (towards `+x`), so the heading from A to B is
//! `atan2(B.x - A.x, B.y - A.y)`; elevation is positive upwards.
//!
//! Agent frame (ROS REP-103, as in `sfco_shared::msg`): `x` forward, `y` left, `z` up;
//! bearings grow counter-clockwise (left positive), so
//! `bearing = -wrap(target_heading - agent_heading)`.

use std::f64::consts::PI;

/// Wraps an angle into `(-pi, pi]`.
pub fn wrap_rad(a: f64) -> f64 {
    let mut x = (a + PI).rem_euclid(2.0 * PI) - PI;
    if x <= -PI {
        x += 2.0 * PI;
    }
    x
}

/// Simulator heading of a world-frame offset.
pub fn heading_of(delta: [f64; 3]) -> f64 {
    delta[0].atan2(delta[1])
}

/// Elevation of a world-frame offset.
pub fn elevation_of(delta: [f64; 3]) -> f64 {
    delta[2].atan2(delta[0].hypot(delta[1]))
}

/// Unit world-frame direction of a simulator heading and elevation.
pub fn direction(heading_rad: f64, elevation_rad: f64) -> [f64; 3] {
    let (sh, ch) = heading_rad.sin_cos();
    let (se, ce) = elevation_rad.sin_cos();
    [sh * ce, ch * ce, se]
}

/// Agent-frame bearing (left positive) of a simulator heading seen from an agent facing
/// `agent_heading_rad`.
pub fn bearing_from_heading(target_heading_rad: f64, agent_heading_rad: f64) -> f64 {
    -wrap_rad(target_heading_rad - agent_heading_rad)
}

/// A world-frame offset expressed in the agent frame (x forward, y left, z up) of an agent
/// facing simulator heading `agent_heading_rad` (level camera).
pub fn agent_from_world(delta: [f64; 3], agent_heading_rad: f64) -> [f64; 3] {
    let (sh, ch) = agent_heading_rad.sin_cos();
    // forward = (sin h, cos h, 0), left = (-cos h, sin h, 0)
    [
        delta[0] * sh + delta[1] * ch,
        -delta[0] * ch + delta[1] * sh,
        delta[2],
    ]
}

/// Inverse of [`agent_from_world`].
pub fn world_from_agent(local: [f64; 3], agent_heading_rad: f64) -> [f64; 3] {
    let (sh, ch) = agent_heading_rad.sin_cos();
    [
        local[0] * sh - local[1] * ch,
        local[0] * ch + local[1] * sh,
        local[2],
    ]
}

pub fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

pub fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    norm(sub(a, b))
}

/// Angle between two directions, radians in `[0, pi]` (0 when either is zero).
pub fn angle_between(a: [f64; 3], b: [f64; 3]) -> f64 {
    let (na, nb) = (norm(a), norm(b));
    if na == 0.0 || nb == 0.0 {
        return 0.0;
    }
    let cos = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) / (na * nb);
    cos.clamp(-1.0, 1.0).acos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conventions_agree() {
        // Target to the east (+x) of an agent facing north (+y): heading +90 deg
        // (clockwise), bearing -90 deg (to the right), agent-frame y negative.
        let delta = [2.0, 0.0, 0.0];
        let h = heading_of(delta);
        assert!((h - PI / 2.0).abs() < 1e-12);
        assert!((bearing_from_heading(h, 0.0) + PI / 2.0).abs() < 1e-12);
        let local = agent_from_world(delta, 0.0);
        assert!((local[0]).abs() < 1e-12 && (local[1] + 2.0).abs() < 1e-12);
        let back = world_from_agent(local, 0.0);
        assert!(dist(back, delta) < 1e-12);
        // Facing the target: straight ahead.
        let local = agent_from_world(delta, h);
        assert!((local[0] - 2.0).abs() < 1e-12 && local[1].abs() < 1e-12);
        assert!((wrap_rad(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_rad(-PI) - PI).abs() < 1e-12);
        let d = direction(h, 0.3);
        assert!((heading_of(d) - h).abs() < 1e-12 && (elevation_of(d) - 0.3).abs() < 1e-12);
    }
}
