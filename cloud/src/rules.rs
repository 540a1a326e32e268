//! The `rules` planner: offline, deterministic, the default (pure).
//!
//! It answers the three stages of the slow planner without a model:
//! 1. The instruction is split into sentences (`.`, `!`, `?`, `;`, new lines) and clauses
//!    (`,`, `then`, `until`, `when`, `once`, `where`, `while`, and `and`/`but` before a
//!    verb).
//! 2. Landmarks are matched against the training-scan vocabulary ([`ObjectStats`]),
//!    longest multi-word match first, through [`normalize`] (so synonyms and plurals
//!    merge), plus room words (rooms map to their typical objects; the room's anchor
//!    object becomes the subgoal object) and a few phrases (`entrance`, `opening` ->
//!    doorway).
//! 3. Skills come from the cue words before each landmark: `past`/`pass` -> forward;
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
//!    `approach goal, stop goal`.
//! 5. History: subgoals already reached (matched in order) are not repeated.
//! 6. Each subgoal's imagined graph: the object as node 0, then (after the describing
//!    landmarks) the top-k co-occurring objects, star edges from node 0; for rooms, the
//!    room's typical objects.
//!
//! Usage: prompt tokens are those of the prompt [`crate::prompt`] would send, completion
//! tokens those of the JSON reply the plan corresponds to, `calls = 0`.

use crate::planner::{PlanError, PlanFuture, Planner};
use crate::prompt::build_messages;
use crate::reply::{
    render_reply, star_graph, PlanBody, MAX_CHAIN, MAX_IMAGINED, MAX_REASONING_CHARS,
};
use crate::stats::ObjectStats;
use crate::tokens::{count_messages, count_text};
use serde::{Deserialize, Serialize};
use sfco_shared::labels::normalize;
use sfco_shared::msg::{Plan, PlanRequest, Skill, Subgoal, Usage};
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// Configuration of the rules planner.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RulesConfig {
    /// Co-occurring objects added to each imagined graph (besides the subgoal object).
    pub imagined_k: usize,
    /// Most subgoals in a chain (at most 16).
    pub max_chain: usize,
}

impl Default for RulesConfig {
    fn default() -> Self {
        Self {
            imagined_k: 6,
            max_chain: MAX_CHAIN,
        }
    }
}

impl RulesConfig {
    /// Checks the limits (pure).
    pub fn validate(&self) -> Result<(), String> {
        if self.imagined_k > MAX_IMAGINED {
            return Err(format!(
                "imagined_k = {} is more than the {MAX_IMAGINED} imagined labels a subgoal may have",
                self.imagined_k
            ));
        }
        if self.max_chain < 2 || self.max_chain > MAX_CHAIN {
            return Err(format!(
                "max_chain = {} must be between 2 and {MAX_CHAIN}",
                self.max_chain
            ));
        }
        Ok(())
    }
}

/// Vocabulary labels that are never landmarks (parts, positions, adjectives, verbs).
const NOT_LANDMARKS: &[&str] = &[
    "area", "back", "bottom", "case", "center", "corner", "cross", "edge", "end", "entry", "frame",
    "front", "glass", "left", "level", "machine", "middle", "right", "room", "set", "side",
    "stand", "top", "way", "wood",
];

/// Room words (normalised) -> key of the room table in [`ObjectStats`].
const ROOM_WORDS: &[(&str, &str)] = &[
    ("balcony", "porch"),
    ("basement", "game room"),
    ("bath room", "bathroom"),
    ("bathroom", "bathroom"),
    ("bed room", "bedroom"),
    ("bedroom", "bedroom"),
    ("billiard room", "game room"),
    ("closet", "closet"),
    ("deck", "porch"),
    ("den", "living room"),
    ("dining area", "dining room"),
    ("dining room", "dining room"),
    ("dinning room", "dining room"),
    ("entrance hall", "entryway"),
    ("entryway", "entryway"),
    ("exercise room", "gym"),
    ("family room", "living room"),
    ("foyer", "entryway"),
    ("game room", "game room"),
    ("garage", "garage"),
    ("guest bedroom", "bedroom"),
    ("guest room", "bedroom"),
    ("gym", "gym"),
    ("hallway", "hallway"),
    ("kitchen", "kitchen"),
    ("landing", "stairs"),
    ("laundry", "laundry room"),
    ("laundry room", "laundry room"),
    ("library", "library"),
    ("living area", "living room"),
    ("living room", "living room"),
    ("lobby", "entryway"),
    ("lounge", "living room"),
    ("massage room", "spa"),
    ("master bathroom", "bathroom"),
    ("master bedroom", "bedroom"),
    ("media room", "theater"),
    ("movie room", "theater"),
    ("office", "office"),
    ("pantry", "pantry"),
    ("passage", "hallway"),
    ("passageway", "hallway"),
    ("pathway", "hallway"),
    ("patio", "porch"),
    ("porch", "porch"),
    ("powder room", "bathroom"),
    ("restroom", "bathroom"),
    ("sitting area", "living room"),
    ("sitting room", "living room"),
    ("spa", "spa"),
    ("study", "office"),
    ("terrace", "porch"),
    ("theater", "theater"),
    ("theatre", "theater"),
    ("tv room", "living room"),
    ("veranda", "porch"),
    ("walkway", "hallway"),
    ("washroom", "bathroom"),
    ("workout room", "gym"),
];

/// Extra phrases (normalised) -> vocabulary label.
const PHRASES: &[(&str, &str)] = &[
    ("banister", "railing"),
    ("door frame", "doorway"),
    ("double doorway", "doorway"),
    ("entrance", "doorway"),
    ("entrance way", "doorway"),
    ("glass doorway", "doorway"),
    ("opening", "doorway"),
    ("set of stairs", "stairs"),
    ("sliding doorway", "doorway"),
];

/// Turn verbs: "left" / "right" after one of these is a turn, whatever follows.
const STRONG_TURN_CUES: &[&str] = &[
    "turn", "turning", "turns", "make", "making", "makes", "take", "taking", "takes", "veer",
    "veering", "bear", "bearing", "hang", "swing",
];
/// Other words that make a following "left" / "right" a turn ("go left", "slightly right").
const TURN_CUES: &[&str] = &[
    "slight", "slightly", "sharp", "hard", "go", "head", "walk", "step", "to", "towards", "toward",
    "curve", "quick",
];
const RIGHT_ADVERB_NEXT: &[&str] = &[
    "next", "in", "at", "before", "after", "away", "there", "here", "now", "up", "by", "beside",
    "outside", "inside", "behind", "into", "on", "of",
];
const FORWARD_CUES: &[&str] = &["past", "pass", "passing", "passed", "passes", "beyond"];
const THROUGH_CUES: &[&str] = &[
    "through", "thru", "into", "enter", "entering", "enters", "inside", "across", "cross",
    "crossing", "along", "onto",
];
const EXIT_CUES: &[&str] = &[
    "exit", "exits", "exiting", "leave", "leaving", "leaves", "out",
];
const STOP_CUES: &[&str] = &[
    "stop", "stopping", "stops", "wait", "waiting", "stand", "standing", "halt", "stay", "remain",
];
const APPROACH_CUES: &[&str] = &[
    "to",
    "towards",
    "toward",
    "reach",
    "reaching",
    "approach",
    "approaching",
    "at",
    "after",
    "before",
    "until",
    "find",
];
const UP_CUES: &[&str] = &["up", "climb", "climbing", "ascend", "ascending"];
const DOWN_CUES: &[&str] = &["down", "descend", "descending"];
const RELATIONAL: &[&str] = &[
    "with",
    "next",
    "near",
    "beside",
    "by",
    "on",
    "under",
    "behind",
    "between",
    "in",
    "of",
    "from",
    "above",
    "below",
    "opposite",
    "against",
    "underneath",
    "beneath",
    "containing",
    "has",
    "have",
    "that",
    "which",
];
const ACT_VERBS: &[&str] = &[
    "adjust",
    "arrange",
    "bring",
    "carry",
    "check",
    "clean",
    "close",
    "dust",
    "empty",
    "examine",
    "feed",
    "fetch",
    "fix",
    "flip",
    "fluff",
    "fold",
    "grab",
    "inspect",
    "lift",
    "lower",
    "move",
    "open",
    "organize",
    "pick",
    "place",
    "plug",
    "polish",
    "pull",
    "push",
    "put",
    "raise",
    "remove",
    "replace",
    "retrieve",
    "rotate",
    "scrub",
    "shut",
    "sit",
    "spray",
    "straighten",
    "sweep",
    "switch",
    "tidy",
    "touch",
    "tuck",
    "unplug",
    "vacuum",
    "wash",
    "water",
    "wipe",
];
/// An act verb after one of these is an adjective or a noun ("the open door", "through
/// open doors", "a water fountain").
const NOT_ACT_BEFORE: &[&str] = &[
    "a", "an", "the", "this", "that", "through", "thru", "into", "past", "by", "near", "of",
    "with", "towards", "toward", "at", "large", "big", "small", "wide", "two", "double",
];
/// "move" before one of these is motion ("move forward", "move through the hall").
const MOVE_MOTION_NEXT: &[&str] = &[
    "forward", "foward", "ahead", "onward", "onwards", "straight", "to", "towards", "toward",
    "through", "into", "past", "pass", "down", "up", "along", "across", "around", "behind", "back",
    "just", "in", "out", "left", "right", "closer", "away", "over", "on",
];
/// An act verb before one of these is an adjective or a noun ("open area", "empty room",
/// "water fountain").
const ADJECTIVE_NEXT: &[&str] = &[
    "room", "area", "space", "doorway", "doorways", "door", "doors", "fountain", "hallway",
    "floor", "plan", "entry", "entryway", "archway", "closet", "kitchen", "bedroom", "hall",
];

/// "step" before one of these is the verb.
const STEP_VERB_NEXT: &[&str] = &[
    "into", "in", "inside", "out", "outside", "through", "onto", "forward", "foward", "ahead",
    "over", "past", "back", "off", "to", "towards", "toward", "left", "right", "just", "around",
];

const ORDINALS: &[&str] = &[
    "first", "second", "third", "fourth", "fifth", "last", "next",
];
const COUNT_WORDS: &[&str] = &[
    "a", "one", "two", "three", "four", "five", "few", "couple", "several", "some", "small",
];
/// Words after which `and` starts a new clause.
const CLAUSE_VERBS: &[&str] = &[
    "walk", "go", "turn", "take", "head", "continue", "enter", "exit", "stop", "wait", "make",
    "proceed", "move", "climb", "pass", "veer", "bear", "keep", "follow", "leave", "descend",
    "ascend", "cross", "stand", "step", "travel", "hang", "get", "come", "approach", "reach",
    "you", "look", "face", "then", "walking", "going", "exiting", "entering", "turning", "stay",
    "halt", "find", "once", "when", "after", "before",
];
const CLAUSE_BREAKS: &[&str] = &["then", "until", "when", "once", "where", "while"];

/// What a landmark refers to.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Target {
    Object(String),
    Room(String),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Cue {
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

#[derive(Debug, Clone)]
struct Mention {
    target: Target,
    surface: String,
    cue: Cue,
    vertical: Option<Skill>,
    context: Vec<String>,
    note: Option<String>,
    sentence: usize,
    clause: usize,
}

#[derive(Debug, Clone)]
enum Event {
    Turn {
        skill: Skill,
        sentence: usize,
        clause: usize,
        note: Option<String>,
    },
    Mention(Mention),
}

/// One subgoal before its imagined graph is built.
#[derive(Debug, Clone, PartialEq)]
struct Step {
    object: String,
    skill: Skill,
    /// How the step reads in the reasoning trace.
    phrase: String,
    /// Room the object stands for.
    room: Option<String>,
    /// Describing landmarks (vocabulary labels) for the imagined graph.
    context: Vec<String>,
}

fn tokenize(text: &str) -> Vec<Vec<Vec<String>>> {
    // sentences -> clauses -> words
    let mut sentences: Vec<Vec<Vec<String>>> = vec![vec![vec![]]];
    let mut word = String::new();
    let flush = |word: &mut String, sentences: &mut Vec<Vec<Vec<String>>>| {
        if !word.is_empty() {
            if let Some(c) = sentences.last_mut().and_then(|s| s.last_mut()) {
                c.push(std::mem::take(word));
            }
        }
    };
    for ch in text.chars() {
        match ch {
            c if c.is_alphabetic() => word.extend(c.to_lowercase()),
            '\'' | '\u{2019}' => {}
            '.' | '!' | '?' | ';' | '\n' => {
                flush(&mut word, &mut sentences);
                sentences.push(vec![vec![]]);
            }
            ',' | ':' | '(' | ')' => {
                flush(&mut word, &mut sentences);
                if let Some(s) = sentences.last_mut() {
                    s.push(vec![]);
                }
            }
            _ => flush(&mut word, &mut sentences),
        }
    }
    flush(&mut word, &mut sentences);
    // Split clauses on clause words.
    sentences
        .into_iter()
        .map(|clauses| {
            let mut out: Vec<Vec<String>> = Vec::new();
            for clause in clauses {
                let mut cur: Vec<String> = Vec::new();
                for (i, w) in clause.iter().enumerate() {
                    let next = clause.get(i + 1).map(String::as_str).unwrap_or("");
                    let split = CLAUSE_BREAKS.contains(&w.as_str())
                        || ((w == "and" || w == "but") && CLAUSE_VERBS.contains(&next));
                    if split {
                        if !cur.is_empty() {
                            out.push(std::mem::take(&mut cur));
                        }
                        if w != "and" && w != "but" && w != "then" {
                            cur.push(w.clone());
                        }
                    } else {
                        cur.push(w.clone());
                    }
                }
                if !cur.is_empty() {
                    out.push(cur);
                }
            }
            out
        })
        .filter(|c| !c.is_empty())
        .collect()
}

/// The rules planner.
#[derive(Debug, Clone)]
pub struct RulesPlanner {
    stats: Arc<ObjectStats>,
    cfg: RulesConfig,
    /// Normalised phrase -> target.
    lexicon: HashMap<String, Target>,
    /// Longest phrase in words.
    max_words: usize,
    fallback: String,
}

impl RulesPlanner {
    /// Builds the planner on statistics already loaded.
    pub fn new(stats: Arc<ObjectStats>, cfg: RulesConfig) -> Result<Self, PlanError> {
        cfg.validate().map_err(PlanError::Config)?;
        // Build the tokenizer now rather than on the first request.
        let _ = count_text("warm up");
        let mut lexicon = HashMap::new();
        for (label, _) in stats.vocabulary() {
            if !NOT_LANDMARKS.contains(&label) {
                lexicon.insert(label.to_owned(), Target::Object(label.to_owned()));
            }
        }
        for (phrase, label) in PHRASES {
            if stats.contains(label) {
                lexicon.insert(normalize(phrase), Target::Object((*label).to_owned()));
            }
        }
        for (word, room) in ROOM_WORDS {
            let key = normalize(word);
            // A vocabulary object of that name (closet, pantry, landing) stays an object.
            if stats.room_objects(room).is_some() && !lexicon.contains_key(&key) {
                lexicon.insert(key, Target::Room((*room).to_owned()));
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
                .ok_or_else(|| PlanError::Config("the object vocabulary is empty".into()))?
        };
        Ok(Self {
            stats,
            cfg,
            lexicon,
            max_words,
            fallback,
        })
    }

    /// Builds the planner from a data folder (statistics of the R2R training scans,
    /// computed once per process).
    pub fn from_data_dir(data: &Path, cfg: RulesConfig) -> Result<Self, PlanError> {
        Self::new(ObjectStats::train(data)?, cfg)
    }

    pub fn stats(&self) -> &ObjectStats {
        &self.stats
    }

    pub fn config(&self) -> &RulesConfig {
        &self.cfg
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
                        && STEP_VERB_NEXT.contains(&next);
                    if verb || COUNT_WORDS.contains(&prev) {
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

    fn events(&self, instruction: &str) -> Vec<Event> {
        let mut events = Vec::new();
        for (si, sentence) in tokenize(instruction).iter().enumerate() {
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
        let mut i = 0;
        while i < words.len() {
            let w = words[i].as_str();
            let next = words.get(i + 1).map(String::as_str).unwrap_or("");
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
                    .any(|x| STRONG_TURN_CUES.contains(&x.as_str()));
                let cued = strong || window.iter().any(|x| TURN_CUES.contains(&x.as_str()));
                let on = window.iter().any(|x| x == "on");
                // "right at the door" is "exactly at", unless a turn verb says turn.
                let adverb = w == "right" && RIGHT_ADVERB_NEXT.contains(&next) && !strong;
                // "past the left side of the table", "to the left of the stairs": where,
                // not a turn (unless a turn verb says so).
                let positional = matches!(next, "side" | "of" | "hand") && !strong;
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
                    }));
                }
                i += 1;
                continue;
            }
            if UP_CUES.contains(&w) && next != "to" {
                vertical = Some(Skill::Up);
            } else if DOWN_CUES.contains(&w) {
                vertical = Some(Skill::Down);
            }
            if ORDINALS.contains(&w) {
                note = Some(w.to_owned());
            }
            // Cues (a cue word is never the start of a one-word landmark).
            let new_cue = if FORWARD_CUES.contains(&w) {
                Some(Cue::Forward)
            } else if EXIT_CUES.contains(&w) && !(w == "out" && next == "to") {
                Some(Cue::Exit)
            } else if THROUGH_CUES.contains(&w) {
                Some(Cue::Through)
            } else if STOP_CUES.contains(&w) {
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
            } else if APPROACH_CUES.contains(&w) {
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
                cue = c;
                last_mention = None;
                relational = false;
                i += 1;
                continue;
            }
            if RELATIONAL.contains(&w) && last_mention.is_some() {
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
                    }));
                    last_mention = Some(out.len() - 1);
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
            }));
        }
    }

    /// An act verb used as one: "open the door", "move the chair", not "the open door",
    /// "move forward", "the empty room" or "close to the sofa".
    fn is_act(&self, words: &[String], i: usize) -> bool {
        let w = words[i].as_str();
        if !ACT_VERBS.contains(&w) {
            return false;
        }
        let prev = if i > 0 { words[i - 1].as_str() } else { "" };
        let next = words.get(i + 1).map(String::as_str).unwrap_or("");
        let adjective = NOT_ACT_BEFORE.contains(&prev) || ADJECTIVE_NEXT.contains(&next);
        let motion = (w == "move" && MOVE_MOTION_NEXT.contains(&next))
            || (w == "close" && matches!(next, "to" | "by"));
        !adjective && !motion
    }

    /// "take the stairs", "take a left", "take the hallway": motion, not an act.
    fn take_is_motion(&self, words: &[String], i: usize) -> bool {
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

    /// The full chain for an instruction (before history and options) and the goal.
    fn steps(&self, instruction: &str) -> (Vec<Step>, String) {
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
        let acted = mentions.iter().rev().find(|(_, m)| m.cue == Cue::Act);
        let goal_idx = acted.or_else(|| mentions.last()).map(|(i, _)| *i);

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
        // An acted-on goal: drop what the instruction says after it.
        if acted.is_some() {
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
            // `through` does, overshoots (R2R val-seen SR 28.31 -> 28.99, train 23.30 ->
            // 23.40). A hallway is still gone through.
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

    fn imagined(&self, step: &Step) -> sfco_shared::msg::ImaginedGraph {
        let k = self.cfg.imagined_k;
        let mut labels: Vec<String> = Vec::new();
        let add = |l: &str, labels: &mut Vec<String>| {
            if labels.len() < k
                && l != step.object
                && !labels.iter().any(|x| x == l)
                && self.stats.contains(l)
            {
                labels.push(l.to_owned());
            }
        };
        for c in &step.context {
            add(c, &mut labels);
        }
        if let Some(objs) = step.room.as_ref().and_then(|r| self.stats.room_objects(r)) {
            for o in objs {
                add(o, &mut labels);
            }
        }
        for o in self.stats.top_cooccurring(&step.object, k + 2) {
            add(o, &mut labels);
        }
        star_graph(&step.object, labels)
    }

    /// The plan body for a request (pure and deterministic).
    pub fn plan_body(&self, req: &PlanRequest) -> Result<PlanBody, PlanError> {
        if req.instruction.trim().is_empty() {
            return Err(PlanError::InvalidRequest("the instruction is empty".into()));
        }
        let (mut steps, goal) = self.steps(&req.instruction);
        // History: skip the subgoals already reached, matched in order.
        let mut start = 0;
        let mut reached: Vec<String> = Vec::new();
        for h in &req.history {
            let h = normalize(h);
            if let Some(k) = steps[start..].iter().position(|s| s.object == h) {
                // Never skip the final stop.
                if start + k + 1 < steps.len() {
                    start += k + 1;
                    reached.push(h);
                }
            }
        }
        steps.drain(..start);
        if steps.len() > self.cfg.max_chain {
            let last = steps.split_off(self.cfg.max_chain - 1);
            if let Some(stop) = last.into_iter().last() {
                steps.push(stop);
            }
        }
        if req.options.no_chain {
            steps.truncate(1);
        }
        let mut chain: Vec<Subgoal> = steps
            .iter()
            .map(|s| Subgoal {
                object: s.object.clone(),
                skill: s.skill,
                imagined: self.imagined(s),
            })
            .collect();
        if req.options.no_object_skill {
            for sg in &mut chain {
                sg.skill = Skill::Approach;
            }
        }
        let mut reasoning = format!("The goal is the {goal}.");
        if !reached.is_empty() {
            reasoning.push_str(&format!(" Already reached: {}.", reached.join(", ")));
        }
        let plan_steps: Vec<String> = steps
            .iter()
            .map(|s| match &s.room {
                Some(r) if !s.phrase.contains(r.as_str()) => format!("{} (in the {r})", s.phrase),
                _ => s.phrase.clone(),
            })
            .collect();
        reasoning.push_str(&format!(" Plan: {}.", plan_steps.join("; then ")));
        let reasoning: String = reasoning.chars().take(MAX_REASONING_CHARS).collect();
        Ok(PlanBody {
            goal,
            reasoning,
            chain,
        })
    }

    /// A complete plan with usage; `latency_ms` is the measured wall time.
    pub fn plan_now(&self, req: &PlanRequest) -> Result<Plan, PlanError> {
        let t0 = Instant::now();
        let body = self.plan_body(req)?;
        let mut plan = body.into_plan(Usage::default(), "rules");
        plan.usage.prompt_tokens = count_messages(&build_messages(req));
        plan.usage.completion_tokens = count_text(&render_reply(&plan));
        plan.usage.calls = 0;
        plan.usage.latency_ms = t0.elapsed().as_secs_f64() * 1e3;
        Ok(plan)
    }
}

impl Planner for RulesPlanner {
    fn name(&self) -> String {
        "rules".into()
    }

    fn plan<'a>(&'a self, req: &'a PlanRequest) -> PlanFuture<'a> {
        Box::pin(std::future::ready(self.plan_now(req)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokenizes_sentences_and_clauses() {
        let t = tokenize("Walk past the sofa, turn left and go up the stairs. Stop at the fridge.");
        assert_eq!(t.len(), 2);
        assert_eq!(t[0].len(), 3, "{t:?}");
        assert_eq!(t[0][1], ["turn", "left"]);
        assert_eq!(t[0][2], ["go", "up", "the", "stairs"]);
        assert_eq!(t[1][0], ["stop", "at", "the", "fridge"]);
        // "and" before a noun does not split.
        let t = tokenize("walk past the table and chairs then stop");
        assert_eq!(t[0].len(), 2, "{t:?}");
        assert_eq!(t[0][0], ["walk", "past", "the", "table", "and", "chairs"]);
    }

    #[test]
    fn config_validation() {
        assert!(RulesConfig::default().validate().is_ok());
        assert!(RulesConfig {
            imagined_k: 17,
            ..Default::default()
        }
        .validate()
        .is_err());
        assert!(RulesConfig {
            max_chain: 1,
            ..Default::default()
        }
        .validate()
        .is_err());
        assert!(RulesConfig {
            max_chain: 17,
            ..Default::default()
        }
        .validate()
        .is_err());
        let cfg: RulesConfig = serde_json::from_str(r#"{"imagined_k": 3}"#).unwrap();
        assert_eq!(
            cfg,
            RulesConfig {
                imagined_k: 3,
                max_chain: 16
            }
        );
        assert!(serde_json::from_str::<RulesConfig>(r#"{"k": 3}"#).is_err());
    }
}
