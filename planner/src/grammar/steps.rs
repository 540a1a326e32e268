//! From events to steps: the goal (the Final Object Identifier) and the chain of steps
//! that ends at it (pure).

use super::events::{Cue, Event, Mention};
use super::{Grammar, Step, Target};
use sfco_shared::msg::Skill;

impl Grammar {
    /// The full chain for an instruction (before history and options) and the goal.
    pub(crate) fn steps(&self, instruction: &str) -> (Vec<Step>, String) {
        let events = self.events(instruction);
        let mentions: Vec<(usize, &Mention)> = events
            .iter()
            .enumerate()
            .filter_map(|(i, e)| match e {
                Event::Mention(m) => Some((i, m)),
                Event::Turn { .. } => None,
            })
            .collect();
        // Final Object Identifier.
        // The acted-on object, else the last landmark but those that only say where the
        // one before them is.
        let acted = mentions.iter().rev().find(|(_, m)| m.cue == Cue::Act);
        let described = acted
            .is_none()
            .then(|| mentions.iter().rev().find(|(_, m)| !m.describes))
            .flatten()
            .filter(|(i, _)| Some(*i) != mentions.last().map(|(j, _)| *j));
        let goal_idx = (acted.or(described).or_else(|| mentions.last())).map(|(i, _)| *i);

        let mut steps: Vec<Step> = Vec::new();
        let mut i = 0;
        while i < events.len() {
            match &events[i] {
                Event::Turn {
                    skill,
                    sentence,
                    clause,
                    note,
                } => {
                    let next = events[i + 1..]
                        .iter()
                        .enumerate()
                        .find_map(|(k, e)| match e {
                            Event::Mention(m) => Some((i + 1 + k, m)),
                            Event::Turn { .. } => None,
                        });
                    let dir = match skill {
                        Skill::TurnLeft => "left",
                        Skill::TurnAround => "around",
                        _ => "right",
                    };
                    // Turning around keeps the next landmark as its own subgoal.
                    if *skill == Skill::TurnAround {
                        let (object, room) = match next {
                            Some((_, m)) => self.target_object(&m.target),
                            None => (
                                steps
                                    .last()
                                    .map_or_else(|| self.fallback.clone(), |s| s.object.clone()),
                                None,
                            ),
                        };
                        steps.push(Step {
                            phrase: "turn around".into(),
                            object,
                            skill: *skill,
                            room,
                            context: vec![],
                        });
                        i += 1;
                        continue;
                    }
                    let note = note
                        .as_ref()
                        .map(|n| format!(" (the {n} one)"))
                        .unwrap_or_default();
                    match next {
                        // "turn left to the kitchen", "turn left into the bedroom"
                        Some((j, m))
                            if m.sentence == *sentence
                                && m.clause == *clause
                                && matches!(m.cue, Cue::None | Cue::Approach)
                                && m.vertical.is_none()
                                && Some(j) != goal_idx =>
                        {
                            let (object, room) = self.target_object(&m.target);
                            steps.push(Step {
                                phrase: format!("turn {dir}{note} towards the {}", m.surface),
                                object,
                                skill: *skill,
                                room,
                                context: m.context.clone(),
                            });
                            i = j + 1;
                            continue;
                        }
                        // "turn left at the sofa": reach the sofa, then turn.
                        Some((j, m))
                            if m.cue == Cue::TurnAt
                                && m.sentence == *sentence
                                && m.clause == *clause =>
                        {
                            self.push_mention(&mut steps, m, Some(j) == goal_idx);
                            let after = events[j + 1..].iter().find_map(|e| match e {
                                Event::Mention(m2) => Some(m2),
                                Event::Turn { .. } => None,
                            });
                            let target = after.map_or(&m.target, |m2| &m2.target);
                            let surface = after.map_or(&m.surface, |m2| &m2.surface);
                            let (object, room) = self.target_object(target);
                            steps.push(Step {
                                phrase: format!("turn {dir}{note} towards the {surface}"),
                                object,
                                skill: *skill,
                                room,
                                context: vec![],
                            });
                            i = j + 1;
                            continue;
                        }
                        Some((_, m)) => {
                            let (object, room) = self.target_object(&m.target);
                            steps.push(Step {
                                phrase: format!("turn {dir}{note} towards the {}", m.surface),
                                object,
                                skill: *skill,
                                room,
                                context: vec![],
                            });
                        }
                        None => {
                            if let Some(prev) = steps.last().cloned() {
                                steps.push(Step {
                                    phrase: format!("turn {dir}{note} at the {}", prev.object),
                                    skill: *skill,
                                    context: vec![],
                                    ..prev
                                });
                            }
                        }
                    }
                }
                Event::Mention(m) => self.push_mention(&mut steps, m, Some(i) == goal_idx),
            }
            i += 1;
        }
        let goal = goal_idx
            .and_then(|g| match &events[g] {
                Event::Mention(m) => Some(self.target_object(&m.target).0),
                Event::Turn { .. } => None,
            })
            .unwrap_or_else(|| self.fallback.clone());
        // An acted-on or described goal: drop what the instruction says after it.
        if acted.is_some() || described.is_some() {
            if let Some(last) = steps.iter().rposition(|s| s.object == goal) {
                steps.truncate(last + 1);
            }
        }
        // The chain ends with approach goal, stop goal.
        match steps.last() {
            Some(s) if s.object == goal && s.skill == Skill::Stop => {}
            Some(s) if s.object == goal => {
                let mut stop = s.clone();
                stop.skill = Skill::Stop;
                stop.phrase = format!("stop at the {goal}");
                steps.push(stop);
            }
            _ => {
                let (room, context) = mentions
                    .iter()
                    .find(|(i, _)| Some(*i) == goal_idx)
                    .map(|(_, m)| (self.target_object(&m.target).1, m.context.clone()))
                    .unwrap_or((None, vec![]));
                for (skill, verb) in [(Skill::Approach, "go to"), (Skill::Stop, "stop at")] {
                    steps.push(Step {
                        object: goal.clone(),
                        skill,
                        phrase: format!("{verb} the {goal}"),
                        room: room.clone(),
                        context: context.clone(),
                    });
                }
            }
        }
        steps.dedup_by(|b, a| a.object == b.object && a.skill == b.skill);
        (steps, goal)
    }

    fn push_mention(&self, steps: &mut Vec<Step>, m: &Mention, is_goal: bool) {
        let (object, room) = self.target_object(&m.target);
        let note = m.note.as_ref().map(|n| format!("{n} ")).unwrap_or_default();
        let what = format!("the {note}{}", m.surface);
        let mut push = |skill: Skill, phrase: String, object: String, context: Vec<String>| {
            steps.push(Step {
                object,
                skill,
                phrase,
                room: room.clone(),
                context,
            });
        };
        if let Some(v) = m.vertical {
            let dir = if v == Skill::Up { "up" } else { "down" };
            push(v, format!("go {dir} {what}"), object, m.context.clone());
            return;
        }
        match m.cue {
            Cue::Forward => push(
                Skill::Forward,
                format!("go forward past {what}"),
                object,
                m.context.clone(),
            ),
            // "Walk into the bedroom", "through the kitchen": a room is reached at its anchor
            // object (the bed, the kitchen cabinet); going one step past that object, as
            // `through` does, overshoots the room. A hallway is still gone through.
            Cue::Through if matches!(&m.target, Target::Room(r) if r != "hallway") => push(
                Skill::Approach,
                format!("go into {what}"),
                object,
                m.context.clone(),
            ),
            Cue::Through => push(
                Skill::Through,
                format!("go through {what}"),
                object,
                m.context.clone(),
            ),
            Cue::Exit => {
                let door = if self.stats.contains("doorway") {
                    "doorway".to_owned()
                } else {
                    object
                };
                push(
                    Skill::Through,
                    format!("leave {what} through the doorway"),
                    door,
                    vec![],
                );
            }
            Cue::Stop | Cue::Act => {
                push(
                    Skill::Approach,
                    format!("go to {what}"),
                    object.clone(),
                    m.context.clone(),
                );
                if is_goal {
                    let why = if m.cue == Cue::Act {
                        " to act on it"
                    } else {
                        ""
                    };
                    push(
                        Skill::Stop,
                        format!("stop at {what}{why}"),
                        object,
                        m.context.clone(),
                    );
                }
            }
            Cue::None | Cue::Approach | Cue::TurnAt => push(
                Skill::Approach,
                format!("go to {what}"),
                object,
                m.context.clone(),
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::testkit::{body, chain};
    use sfco_shared::msg::Skill::*;

    #[test]
    fn a_landmark_that_says_where_the_last_one_is_is_on_the_way_but_not_the_goal() {
        // "next to", "closest to", "to the left of": the lamp, the sofa and the stairs
        // say where the goal is, and the chain ends there.
        for (instruction, goal) in [
            ("Walk to the plant next to the lamp.", "plant"),
            ("Go to the armchair closest to the sofa.", "armchair"),
            ("Stop at the doorway to the left of the stairs.", "doorway"),
        ] {
            let b = body(instruction);
            assert_eq!(b.goal, goal, "{instruction}");
            let last = b.chain.last().unwrap();
            assert_eq!(
                (last.skill, last.object.as_str()),
                (Stop, goal),
                "{instruction}"
            );
        }
        // On the way, such a landmark is still one to pass.
        let c = chain("Go through the doorway to the left of the stairs and stop at the bed.");
        assert!(c.iter().any(|(_, o)| o == "stairs"), "{c:?}");
        assert_eq!(c.last(), Some(&(Stop, "bed".to_owned())), "{c:?}");
        // A landmark after a plain "to" is one to go to, and "to the left" alone is
        // still a turn.
        assert_eq!(body("Walk past the sofa to the bed.").goal, "bed");
        let c = chain("Walk past the sofa to the left and stop at the bed.");
        assert!(c.iter().any(|(s, _)| *s == TurnLeft), "{c:?}");
    }
}
