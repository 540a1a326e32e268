//! What a clause says: turns and landmark mentions, each landmark with the cue before it
//! (pure).

use super::sentences::tokenize;
use super::{Grammar, Target};
use sfco_shared::msg::Skill;

/// The cue word before a landmark, which chooses its skill.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Cue {
    None,
    Approach,
    /// `at`/`after` right after a turn: the turn happens at the landmark.
    TurnAt,
    Forward,
    Through,
    Exit,
    Stop,
    Act,
}

/// A landmark named in the instruction.
#[derive(Debug, Clone)]
pub(super) struct Mention {
    pub(super) target: Target,
    pub(super) surface: String,
    pub(super) cue: Cue,
    pub(super) vertical: Option<Skill>,
    pub(super) context: Vec<String>,
    pub(super) note: Option<String>,
    pub(super) sentence: usize,
    pub(super) clause: usize,
    /// Named to say where the landmark before it is ("the door to the left of the
    /// stairs", "the chair closest to the sofa"): a landmark on the way, not the goal.
    pub(super) describes: bool,
}

/// A turn or a landmark, in the order the instruction says them.
#[derive(Debug, Clone)]
pub(super) enum Event {
    Turn {
        skill: Skill,
        sentence: usize,
        clause: usize,
        note: Option<String>,
    },
    Mention(Mention),
}

/// Whether `words[i]`, "left" or "right", says where rather than which way: "the left
/// of", "the right side of", "your left hand".
fn says_where(words: &[String], i: usize) -> bool {
    matches!(words.get(i).map(String::as_str), Some("left" | "right"))
        && matches!(
            words.get(i + 1).map(String::as_str),
            Some("side" | "of" | "hand")
        )
}

/// Whether the words after `i` begin with a "left" or "right" that says where ("(to) the
/// left of the stairs"): [`says_where`] after the determiners.
fn where_ahead(words: &[String], i: usize) -> bool {
    let skip = (words[i + 1..].iter())
        .take_while(|w| matches!(w.as_str(), "the" | "your" | "its" | "their"))
        .count();
    says_where(words, i + 1 + skip)
}

/// "The couch cushion", "the stair railing": an object named right after another names
/// what the compound is, and the first says which one. The mention `last` (an object)
/// becomes `label`, the object it named joining its context. False when `last` is no
/// object mention.
fn compound(out: &mut [Event], last: Option<usize>, label: &str, words: &[String]) -> bool {
    let Some(Event::Mention(m)) = last.and_then(|k| out.get_mut(k)) else {
        return false;
    };
    let Target::Object(first) = &m.target else {
        return false;
    };
    if first == label {
        return false;
    }
    let first = first.clone();
    if !m.context.contains(&first) {
        m.context.insert(0, first);
    }
    m.context.retain(|c| c != label);
    m.target = Target::Object(label.to_owned());
    m.surface = format!("{} {}", m.surface, words.join(" "));
    true
}

impl Grammar {
    /// The turns and mentions of an instruction, in order.
    pub(super) fn events(&self, instruction: &str) -> Vec<Event> {
        let mut events = Vec::new();
        for (si, sentence) in tokenize(instruction, &self.lex).iter().enumerate() {
            for (ci, words) in sentence.iter().enumerate() {
                self.clause_events(words, si, ci, &mut events);
            }
        }
        events
    }

    fn clause_events(
        &self,
        words: &[String],
        sentence: usize,
        clause: usize,
        out: &mut Vec<Event>,
    ) {
        let mut cue = Cue::None;
        let mut vertical: Option<Skill> = None;
        let mut after_turn = false;
        // Index in `out` of the last mention of this clause made after the current cue.
        let mut last_mention: Option<usize> = None;
        let mut relational = false;
        let mut acted_clause = false;
        let mut note: Option<String> = None;
        // The next landmark says where the last one is.
        let mut describing = false;
        // Where the words of the last mention end.
        let mut last_end: Option<usize> = None;
        let mut i = 0;
        while i < words.len() {
            let w = words[i].as_str();
            let next = words.get(i + 1).map(String::as_str).unwrap_or("");
            // "The couch cushion": an object named right after the last one is what it is.
            if last_end == Some(i) {
                if let Some((Target::Object(label), n)) = self.match_at(words, i) {
                    if compound(out, last_mention, &label, &words[i..i + n]) {
                        last_end = Some(i + n);
                        i += n;
                        continue;
                    }
                }
            }
            // After "stop at Y" or "wipe the Y", the rest of the clause describes Y.
            if acted_clause {
                if let Some((Target::Object(label), n)) = self.match_at(words, i) {
                    if let Some(Event::Mention(m)) = last_mention.and_then(|k| out.get_mut(k)) {
                        if !m.context.contains(&label) && m.target != Target::Object(label.clone())
                        {
                            m.context.push(label);
                        }
                    }
                    i += n;
                } else {
                    i += 1;
                }
                continue;
            }
            // "turn around", "u turn (left)": head back.
            let prev = if i > 0 { words[i - 1].as_str() } else { "" };
            let around = w == "around" && matches!(prev, "turn" | "turning" | "turns" | "spin");
            let u_turn = w == "u" && next == "turn";
            // A turn word: the turn (if it is one) and the words it uses.
            let turn: Option<(Option<Skill>, usize)> = if around || u_turn {
                let used = if !u_turn {
                    1
                } else if matches!(words.get(i + 2).map(String::as_str), Some("left" | "right")) {
                    3
                } else {
                    2
                };
                Some((Some(Skill::TurnAround), used))
            } else if w == "left" || w == "right" {
                // Directions.
                let start = i.saturating_sub(3);
                let window = &words[start..i];
                let strong = window
                    .iter()
                    .any(|x| self.lex.cues.strong_turn.contains(&x.as_str()));
                let cued = strong
                    || window
                        .iter()
                        .any(|x| self.lex.cues.turn.contains(&x.as_str()));
                let on = window.iter().any(|x| x == "on");
                // "right at the door" is "exactly at", unless a turn verb says turn.
                let adverb =
                    w == "right" && self.lex.cues.right_adverb_next.contains(&next) && !strong;
                // "past the left side of the table", "to the left of the stairs": where,
                // not a turn (unless a turn verb says so).
                let positional = says_where(words, i) && !strong;
                let skill = if w == "left" {
                    Skill::TurnLeft
                } else {
                    Skill::TurnRight
                };
                Some(((cued && !on && !adverb && !positional).then_some(skill), 1))
            } else {
                None
            };
            if let Some((skill, used)) = turn {
                if let Some(skill) = skill {
                    out.push(Event::Turn {
                        skill,
                        sentence,
                        clause,
                        note: note.take(),
                    });
                    cue = Cue::None;
                    after_turn = true;
                    last_mention = None;
                    relational = false;
                }
                i += used;
                continue;
            }
            if w == "upstairs" || w == "downstairs" {
                let skill = if w == "upstairs" {
                    Skill::Up
                } else {
                    Skill::Down
                };
                if self.stats.contains("stairs") {
                    out.push(Event::Mention(Mention {
                        target: Target::Object("stairs".into()),
                        surface: "stairs".into(),
                        cue: Cue::None,
                        vertical: Some(skill),
                        context: vec![],
                        note: None,
                        sentence,
                        clause,
                        describes: false,
                    }));
                }
                i += 1;
                continue;
            }
            if self.lex.cues.up.contains(&w) && next != "to" {
                vertical = Some(Skill::Up);
            } else if self.lex.cues.down.contains(&w) {
                vertical = Some(Skill::Down);
            }
            if self.lex.clauses.ordinals.contains(&w) {
                note = Some(w.to_owned());
            }
            // "pull out the chair", "pick up the towel", "wipe down the table": the
            // particle of an act verb is part of the verb, not a way to go.
            if cue == Cue::Act && last_mention.is_none() && self.lex.acts.particles.contains(&w) {
                vertical = None;
                i += 1;
                continue;
            }
            // "the door next to the stairs", "the chair closest to the sofa", "the vase
            // to the left of the table": the landmark after it says where the one before
            // is. It stays a landmark on the way, but it is not the goal.
            let describes_next = last_mention.is_some()
                && self.lex.cues.approach.contains(&w)
                && (relational || where_ahead(words, i));
            // Cues (a cue word is never the start of a one-word landmark).
            let new_cue = if self.lex.cues.forward.contains(&w) {
                Some(Cue::Forward)
            } else if self.lex.cues.exit.contains(&w) && !(w == "out" && next == "to") {
                Some(Cue::Exit)
            } else if self.lex.cues.through.contains(&w) {
                Some(Cue::Through)
            } else if self.lex.cues.stop.contains(&w) {
                Some(Cue::Stop)
            } else if self.is_act(words, i)
                || (w == "turn" && (next == "on" || next == "off"))
                || (w == "make"
                    && !matches!(
                        next,
                        "a" | "an" | "the" | "your" | "sure" | "it" | "left" | "right" | "way"
                    ))
                || (w == "get"
                    && !matches!(
                        next,
                        "to" | "into"
                            | "out"
                            | "up"
                            | "down"
                            | "off"
                            | "on"
                            | "past"
                            | "through"
                            | "in"
                    ))
                || (w == "take" && !self.take_is_motion(words, i))
                || (w == "look" && next == "for")
            {
                Some(Cue::Act)
            } else if after_turn && matches!(w, "at" | "after" | "by") && last_mention.is_none() {
                Some(Cue::TurnAt)
            } else if self.lex.cues.approach.contains(&w) {
                // "stop at", "walk past the sofa to": keep a stronger cue that has not been
                // used yet.
                match cue {
                    Cue::Stop | Cue::Act | Cue::Exit | Cue::Through | Cue::Forward
                        if last_mention.is_none() =>
                    {
                        None
                    }
                    _ => Some(Cue::Approach),
                }
            } else {
                None
            };
            if let Some(c) = new_cue {
                // A stop or act cue after a landmark in the same clause starts fresh;
                // other cues after a relational word do too.
                describing = describes_next;
                cue = c;
                last_mention = None;
                relational = false;
                i += 1;
                continue;
            }
            if self.lex.cues.relational.contains(&w) && last_mention.is_some() {
                relational = true;
            }
            if let Some((target, n)) = self.match_at(words, i) {
                let surface = words[i..i + n].join(" ");
                if relational {
                    // Describes the previous landmark of this clause.
                    if let (Some(idx), Target::Object(label)) = (last_mention, &target) {
                        if let Some(Event::Mention(m)) = out.get_mut(idx) {
                            if !m.context.contains(label) && m.target != target {
                                m.context.push(label.clone());
                            }
                        }
                    }
                } else {
                    let is_stairs = target == Target::Object("stairs".into());
                    let v = if is_stairs {
                        vertical.or_else(|| {
                            // "take the stairs up"
                            words[i + n..]
                                .iter()
                                .take(2)
                                .find_map(|x| match x.as_str() {
                                    "up" => Some(Skill::Up),
                                    "down" => Some(Skill::Down),
                                    _ => None,
                                })
                        })
                    } else {
                        None
                    };
                    // "down the hallway": traverse it.
                    let mention_cue = if !is_stairs
                        && vertical.is_some()
                        && matches!(cue, Cue::None | Cue::Approach)
                        && matches!(&target, Target::Room(r) if r == "hallway")
                    {
                        Cue::Through
                    } else {
                        cue
                    };
                    if matches!(mention_cue, Cue::Act | Cue::Stop) {
                        acted_clause = true;
                    }
                    out.push(Event::Mention(Mention {
                        target,
                        surface,
                        cue: mention_cue,
                        vertical: v,
                        context: vec![],
                        note: note.take(),
                        sentence,
                        clause,
                        describes: std::mem::take(&mut describing),
                    }));
                    last_mention = Some(out.len() - 1);
                    last_end = Some(i + n);
                    vertical = None;
                    if cue == Cue::TurnAt {
                        cue = Cue::None;
                    }
                }
                relational = false;
                i += n;
                continue;
            }
            i += 1;
        }
        // "Exit the room", "walk out": no landmark named, but a doorway to go through.
        if cue == Cue::Exit && last_mention.is_none() && self.stats.contains("doorway") {
            out.push(Event::Mention(Mention {
                target: Target::Object("doorway".into()),
                surface: "room".into(),
                cue: Cue::Exit,
                vertical: None,
                context: vec![],
                note: note.take(),
                sentence,
                clause,
                describes: false,
            }));
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::testkit::{body, chain, has};
    use sfco_shared::msg::Skill::*;

    #[test]
    fn cue_words_choose_the_skill() {
        // cues.strong_turn and cues.turn.
        assert!(has(
            &chain("Turn left and stop at the bed."),
            TurnLeft,
            "bed"
        ));
        assert!(chain("Go right and stop at the bed.")
            .iter()
            .any(|(s, _)| *s == TurnRight));
        // cues.right_adverb_next: "right next to" is a place, not a turn.
        let c = chain("Stop right next to the bed.");
        assert!(!c.iter().any(|(s, _)| *s == TurnRight), "{c:?}");
        // cues.forward.
        assert_eq!(
            chain("Walk past the sofa and stop at the bed.")[0],
            (Forward, "sofa".into())
        );
        // cues.through.
        assert_eq!(
            chain("Go through the doorway and stop at the bed.")[0],
            (Through, "doorway".into())
        );
        // cues.exit: an unnamed room is left through a doorway.
        assert_eq!(
            chain("Exit the room and stop at the plant.")[0],
            (Through, "doorway".into())
        );
        // cues.stop: the final stop.
        assert_eq!(
            chain("Wait by the plant.").last(),
            Some(&(Stop, "plant".into()))
        );
        // cues.approach.
        assert_eq!(
            chain("Walk towards the desk. Stop.")[0],
            (Approach, "desk".into())
        );
        // cues.up and cues.down.
        assert_eq!(
            chain("Go up the stairs and stop at the bed.")[0],
            (Up, "stairs".into())
        );
        assert_eq!(
            chain("Go down the stairs and stop at the bed.")[0],
            (Down, "stairs".into())
        );
    }

    #[test]
    fn relational_words_describe_the_previous_landmark() {
        // cues.relational: the lamp describes the bed and joins its imagined graph.
        let b = body("Stop at the bed with the lamp.");
        let last = b.chain.last().unwrap();
        assert_eq!((last.skill, last.object.as_str()), (Stop, "bed"));
        assert!(last.imagined.nodes.iter().any(|n| n == "lamp"), "{last:?}");
        assert!(!b.chain.iter().any(|s| s.object == "lamp"), "{:?}", b.chain);
    }

    #[test]
    fn an_object_named_right_after_another_is_what_the_compound_names() {
        // "the couch pillow" is a pillow (the one on the sofa), as the goal and on the way.
        let b = body("Go to the bedroom and pick up the couch pillow.");
        assert_eq!(b.goal, "pillow");
        let last = b.chain.last().unwrap();
        assert!(last.imagined.nodes.iter().any(|n| n == "sofa"), "{last:?}");
        let c = chain("Walk past the stairs railing and stop at the desk.");
        assert!(c.contains(&(Forward, "railing".to_owned())), "{c:?}");
        // Two objects apart are two landmarks.
        let c = chain("Walk past the sofa to the lamp and stop at the desk.");
        assert!(c.iter().any(|(_, o)| o == "sofa"), "{c:?}");
        assert!(c.iter().any(|(_, o)| o == "lamp"), "{c:?}");
    }

    #[test]
    fn the_particle_of_an_act_verb_is_no_way_to_go() {
        // acts.particles: "pull out" is no exit (no doorway to go through), and "pick
        // up" no stairs to climb.
        let c = chain("Go to the kitchen and pull out the chair next to the sink.");
        assert_eq!(c.last(), Some(&(Stop, "chair".to_owned())), "{c:?}");
        assert!(!c.iter().any(|(_, o)| o == "doorway"), "{c:?}");
        let c = chain("Go to the bathroom and pick up the towel.");
        assert_eq!(c.last(), Some(&(Stop, "towel".to_owned())), "{c:?}");
        assert!(!c.iter().any(|(s, _)| *s == Up), "{c:?}");
    }
}
