//! Verbs that act on an object and verbs that move: "open the door" names the goal,
//! "take the stairs" is a way to go (pure).

use super::{Grammar, Target};

impl Grammar {
    /// An act verb used as one: "open the door", "move the chair", not "the open door",
    /// "move forward", "the empty room" or "close to the sofa".
    pub(super) fn is_act(&self, words: &[String], i: usize) -> bool {
        let w = words[i].as_str();
        if !self.lex.acts.verbs.contains(&w) {
            return false;
        }
        let prev = if i > 0 { words[i - 1].as_str() } else { "" };
        let next = words.get(i + 1).map(String::as_str).unwrap_or("");
        let adjective = self.lex.acts.not_before.contains(&prev)
            || self.lex.acts.adjective_next.contains(&next);
        let motion = (w == "move" && self.lex.acts.move_motion_next.contains(&next))
            || (w == "close" && matches!(next, "to" | "by"));
        !adjective && !motion
    }

    /// "take the stairs", "take a left", "take the hallway": motion, not an act.
    pub(super) fn take_is_motion(&self, words: &[String], i: usize) -> bool {
        let rest: Vec<&str> = words[i + 1..]
            .iter()
            .map(String::as_str)
            .filter(|w| {
                !matches!(
                    *w,
                    "a" | "an"
                        | "the"
                        | "your"
                        | "first"
                        | "second"
                        | "third"
                        | "next"
                        | "immediate"
                        | "sharp"
                        | "slight"
                        | "quick"
                        | "hard"
                )
            })
            .take(2)
            .collect();
        match rest.first() {
            None => true,
            Some(w)
                if matches!(
                    *w,
                    "left"
                        | "right"
                        | "stairs"
                        | "steps"
                        | "stair"
                        | "staircase"
                        | "elevator"
                        | "hallway"
                        | "hall"
                        | "door"
                        | "doorway"
                        | "few"
                        | "two"
                        | "one"
                        | "three"
                        | "it"
                        | "that"
                        | "this"
                        | "another"
                        | "exit"
                        | "path"
                        | "walkway"
                        | "corridor"
                        | "up"
                        | "down"
                        | "to"
                        | "towards"
                        | "upstairs"
                        | "downstairs"
                ) =>
            {
                true
            }
            Some(_) => {
                // motion when the phrase after "take the" is stairs or a room or doorway
                match self.match_at(
                    words,
                    i + 1
                        + words[i + 1..]
                            .iter()
                            .position(|w| !matches!(w.as_str(), "a" | "an" | "the" | "your"))
                            .unwrap_or(0),
                ) {
                    Some((Target::Room(_), _)) => true,
                    Some((Target::Object(l), _)) => l == "stairs" || l == "doorway",
                    None => true,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::testkit::body;

    #[test]
    fn act_verbs_name_the_goal_unless_they_are_adjectives_or_motion() {
        // acts.verbs: the object acted on is the goal.
        assert_eq!(body("Go to the bedroom and clean the sink.").goal, "sink");
        // acts.not_before: "the open door" is a doorway, not an act.
        let b = body("Go through the open door and wait by the plant.");
        assert_eq!(b.goal, "plant");
        // acts.adjective_next: "an empty room" is not an act.
        assert_eq!(
            body("Walk into the empty room and stop at the desk.").goal,
            "desk"
        );
        // acts.move_motion_next: "move forward" is motion.
        assert_eq!(
            body("Move forward to the sofa and stop at the bed.").goal,
            "bed"
        );
    }
}
