//! The instruction grammar of the rules planner: an instruction in, the steps of its
//! chain and its goal out (pure).
//!
//! 1. The instruction is split into sentences (`.`, `!`, `?`, `;`, new lines) and clauses
//!    (`,`, `then`, `until`, `when`, `once`, `where`, `while`, and `and`/`but` before a
//!    verb) ([`sentences`]).
//! 2. Landmarks are matched against the training-scan vocabulary ([`ObjectStats`]),
//!    longest multi-word match first, through [`normalize`] (so synonyms and plurals
//!    merge), plus room words (rooms map to their typical objects; the room's anchor
//!    object becomes the subgoal object) and a few phrases (`entrance`, `opening` ->
//!    doorway) ([`Grammar::match_at`]).
//! 3. Skills come from the cue words before each landmark ([`events`], with the act
//!    verbs told from motion in [`verbs`]): `past`/`pass` -> forward;
//!    `through`/`into`/`enter`/`across`/`down the hallway` -> through; `exit`/`leave`/
//!    `out of` X -> through the doorway; `up`/`down`/`climb`/`descend` the stairs,
//!    `upstairs`/`downstairs` -> up/down; `turn`/`veer`/`bear`/`make a` left/right and
//!    `to your left/right` -> turn_left/turn_right (towards the next landmark);
//!    `stop`/`wait`/`stand` at/near/next to/in front of Y -> the final stop. Landmarks
//!    after a relational word (`next to`, `with`, `in`, `on`, ...) describe the previous
//!    landmark and join its imagined graph. Ordinals (`second door`) are kept as a note in
//!    the reasoning.
//! 4. Final Object Identifier: the object acted on (REVERIE: "wipe down the coffee
//!    table") when there is one, else the last landmark. The chain ends with
//!    `approach goal, stop goal` ([`steps`]).
//!
//! The word lists are data ([`Lexicon`]); what the planner makes of the steps is
//! [`crate::rules`].

mod events;
mod sentences;
mod steps;
mod verbs;

use crate::lexicon::Lexicon;
use crate::stats::ObjectStats;
use crate::PlanError;
use sfco_shared::labels::normalize;
use sfco_shared::msg::Skill;
use std::collections::HashMap;
use std::sync::Arc;

/// What a landmark refers to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Target {
    Object(String),
    Room(String),
}

/// One subgoal before its imagined graph is built.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Step {
    pub(crate) object: String,
    pub(crate) skill: Skill,
    /// How the step reads in the reasoning trace.
    pub(crate) phrase: String,
    /// Room the object stands for.
    pub(crate) room: Option<String>,
    /// Describing landmarks (vocabulary labels) for the imagined graph.
    pub(crate) context: Vec<String>,
}

/// The grammar of one object vocabulary and lexicon: the phrases that name landmarks.
#[derive(Debug, Clone)]
pub(crate) struct Grammar {
    stats: Arc<ObjectStats>,
    lex: Arc<Lexicon>,
    /// Normalised phrase -> target.
    lexicon: HashMap<String, Target>,
    /// Longest phrase in words.
    max_words: usize,
    /// The object of a room without typical objects and of a turn with no landmark:
    /// the doorway, else the most frequent label.
    fallback: String,
}

impl Grammar {
    /// The grammar of the vocabulary of `stats` with the word lists of `lex`.
    pub(crate) fn new(stats: Arc<ObjectStats>, lex: Arc<Lexicon>) -> Result<Self, PlanError> {
        let mut lexicon = HashMap::new();
        for (label, _) in stats.vocabulary() {
            if !lex.landmarks.not_landmarks.contains(label) {
                lexicon.insert(label.to_owned(), Target::Object(label.to_owned()));
            }
        }
        for (phrase, label) in &lex.landmarks.phrases {
            if stats.contains(label) {
                lexicon.insert(normalize(phrase), Target::Object(label.clone()));
            }
        }
        for (word, room) in &lex.landmarks.rooms {
            let key = normalize(word);
            // A vocabulary object of that name (closet, pantry, landing) stays an object.
            if stats.room_objects(room).is_some() && !lexicon.contains_key(&key) {
                lexicon.insert(key, Target::Room(room.clone()));
            }
        }
        let max_words = lexicon
            .keys()
            .map(|k| k.split(' ').count())
            .max()
            .unwrap_or(1)
            .min(5);
        let fallback = if stats.contains("doorway") {
            "doorway".to_owned()
        } else {
            stats
                .vocabulary()
                .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(a.0)))
                .map(|(l, _)| l.to_owned())
                .ok_or(PlanError::EmptyVocabulary)?
        };
        Ok(Self {
            stats,
            lex,
            lexicon,
            max_words,
            fallback,
        })
    }

    /// Longest landmark match starting at `i`: (target, words used).
    fn match_at(&self, words: &[String], i: usize) -> Option<(Target, usize)> {
        let max = self.max_words.min(words.len() - i);
        for n in (1..=max).rev() {
            let phrase = words[i..i + n].join(" ");
            let key = normalize(&phrase);
            if let Some(t) = self.lexicon.get(&key) {
                // "a few steps", "two steps": a distance, not stairs.
                // "step into the bedroom", "and step out": the verb.
                if n == 1 && matches!(words[i].as_str(), "step" | "steps") {
                    let prev = if i > 0 { words[i - 1].as_str() } else { "" };
                    let next = words.get(i + 1).map(String::as_str).unwrap_or("");
                    let verb = matches!(prev, "" | "and" | "then" | "to" | "please")
                        && self.lex.acts.step_verb_next.contains(&next);
                    if verb || self.lex.clauses.count_words.contains(&prev) {
                        return None;
                    }
                }
                // "bedroom door", "laundry room door": the doorway.
                if let Target::Room(_) = t {
                    if let Some(next) = words.get(i + n) {
                        if normalize(next) == "doorway" && self.stats.contains("doorway") {
                            return Some((Target::Object("doorway".into()), n + 1));
                        }
                    }
                }
                return Some((t.clone(), n));
            }
        }
        None
    }

    /// The object a landmark names and, for a room, the room (its anchor object is the
    /// first of its typical objects).
    fn target_object(&self, target: &Target) -> (String, Option<String>) {
        match target {
            Target::Object(l) => (l.clone(), None),
            Target::Room(r) => {
                let anchor = self
                    .stats
                    .room_objects(r)
                    .and_then(|o| o.first().cloned())
                    .unwrap_or_else(|| self.fallback.clone());
                (anchor, Some(r.clone()))
            }
        }
    }
}

/// For a robot that describes what it sees: each step whose landmark is a room gets the
/// room itself as its object, in place of the object typical of it (the room's objects
/// stay in its imagined graph), and so does the goal when the last step is a room.
pub(crate) fn rooms_by_name(steps: &mut [Step], goal: &mut String) {
    if let Some(r) = steps.last().and_then(|s| s.room.clone()) {
        *goal = r;
    }
    for s in steps.iter_mut() {
        if let Some(r) = &s.room {
            s.object = r.clone();
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::lexicon::Lexicon;
    use crate::rules::{RulesConfig, RulesPlanner};
    use crate::testkit::{body, chain, has, request, tiny_stats};
    use crate::Planner;
    use sfco_shared::msg::Skill::*;
    use std::sync::Arc;

    #[test]
    fn landmarks_phrases_and_rooms() {
        // landmarks.not_landmarks: "corner" is never a landmark; the sofa is.
        let c = chain("Walk to the corner of the sofa.");
        assert!(!c.iter().any(|(_, o)| o == "corner"), "{c:?}");
        assert!(has(&c, Approach, "sofa"), "{c:?}");
        // landmarks.phrases: "entrance" names the doorway.
        let c = chain("Walk through the entrance and stop at the plant.");
        assert_eq!(c[0], (Through, "doorway".into()), "{c:?}");
        // landmarks.rooms: a room word becomes its anchor object.
        let c = chain("Go into the kitchen and stop at the sofa.");
        assert_eq!(c[0].1, "kitchen cabinet", "{c:?}");
        let b = body("Go into the kitchen and stop at the sofa.");
        assert!(b.reasoning.contains("kitchen"), "{}", b.reasoning);
    }

    #[test]
    fn a_robot_that_describes_places_gets_rooms_by_name() {
        let cfg = RulesConfig {
            rooms_by_name: true,
            ..RulesConfig::default()
        };
        let planner = RulesPlanner::new(Arc::new(crate::testkit::tiny_stats()), cfg).unwrap();
        let ask = |instruction: &str, places: bool| {
            let mut req = request(instruction);
            req.options.places = places;
            planner.plan_body(&req).unwrap()
        };
        let objects = |b: &crate::reply::PlanBody| -> Vec<String> {
            b.chain.iter().map(|s| s.object.clone()).collect()
        };
        // Without scene text the room is its anchor object, as before.
        let without = ask("Go into the kitchen and stop at the sofa.", false);
        assert_eq!(objects(&without)[0], "kitchen cabinet");
        // So it is by default, scene text or not.
        let mut req = request("Go into the kitchen and stop at the sofa.");
        req.options.places = true;
        let default = crate::testkit::tiny().plan_body(&req).unwrap();
        assert_eq!(objects(&default)[0], "kitchen cabinet");
        // With it, the room itself; its typical objects stay in the imagined graph.
        let with = ask("Go into the kitchen and stop at the sofa.", true);
        assert_eq!(objects(&with)[0], "kitchen", "{:?}", with.chain);
        let labels = &with.chain[0].imagined.nodes;
        assert!(labels.iter().any(|l| l == "kitchen cabinet"), "{labels:?}");
        assert_eq!(with.goal, "sofa");
        // A room as the goal is the goal by name.
        let room_goal = ask("Walk down the hall and into the bedroom.", true);
        assert_eq!(room_goal.goal, "bedroom", "{:?}", room_goal.chain);
        assert_eq!(
            objects(&room_goal).last().map(String::as_str),
            Some("bedroom")
        );
    }

    #[test]
    fn a_lexicon_of_its_own_changes_the_rules() {
        // Without "veer" among the strong turn cues, "veer left" is no longer a turn.
        let text = crate::lexicon::BUILTIN_TOML.replacen("\"veer\", ", "", 1);
        let lex = Lexicon::from_toml(&text).unwrap();
        assert!(!lex.cues.strong_turn.contains("veer"));
        let p = RulesPlanner::with_lexicon(
            Arc::new(tiny_stats()),
            RulesConfig::default(),
            Arc::new(lex),
        )
        .unwrap();
        let own = p.plan(&request("Veer left and stop at the bed.")).unwrap();
        let shipped = body("Veer left and stop at the bed.");
        assert!(
            shipped.chain.iter().any(|s| s.skill == TurnLeft),
            "{:?}",
            shipped.chain
        );
        assert!(
            !own.chain.iter().any(|s| s.skill == TurnLeft),
            "{:?}",
            own.chain
        );
    }
}
