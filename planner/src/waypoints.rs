//! The names a model calls the robot's waypoints by: `#1`, `#2`, ... in the order the
//! map in the prompt lists them ([`crate::prompt::map_section`]), which a reply's return
//! subgoal names ([`crate::reply::resolve_waypoints`]) (pure).

use sfco_shared::msg::WorldView;

/// The waypoint ids of a world in the order the map names them: `#1` is the first.
/// Visits first, then the frontier, the current waypoint and the reached ones; each id
/// once.
pub fn waypoint_names(world: &WorldView) -> Vec<&str> {
    let mut names: Vec<&str> = Vec::new();
    let ids = (world.visited.iter().map(|w| w.id.as_str()))
        .chain(world.frontier.iter().map(|w| w.id.as_str()))
        .chain(world.at.as_deref())
        .chain(world.reached.iter().map(|r| r.waypoint.as_str()));
    for id in ids {
        if !names.contains(&id) {
            names.push(id);
        }
    }
    names
}

#[cfg(test)]
mod tests {
    use super::*;
    use sfco_shared::msg::{Reached, Waypoint};

    fn wp(id: &str) -> Waypoint {
        Waypoint {
            id: id.into(),
            ..Waypoint::default()
        }
    }

    #[test]
    fn visits_come_first_then_the_frontier_and_each_id_once() {
        let world = WorldView {
            visited: vec![wp("a"), wp("b"), wp("a")],
            frontier: vec![wp("c"), wp("b")],
            at: Some("e".into()),
            reached: vec![Reached {
                object: "bed".into(),
                waypoint: "d".into(),
                step: 1,
            }],
        };
        assert_eq!(waypoint_names(&world), ["a", "b", "c", "e", "d"]);
    }
}
