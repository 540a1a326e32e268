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
//! It returns the plan's body; [`crate::finish`] adds the usage (the tokens of the prompt
//! [`crate::prompt`] would send and of the JSON reply the plan corresponds to).

use crate::lexicon::Lexicon;
use crate::progress::{align, Evidence, ProgressConfig};
use crate::reply::{star_graph, PlanBody, MAX_CHAIN, MAX_IMAGINED, MAX_REASONING_CHARS};
use crate::route::words;
use crate::stats::ObjectStats;
use crate::{PlanError, Planner};
use serde::{Deserialize, Serialize};
use sfco_shared::labels::normalize;
use sfco_shared::msg::{PlanRequest, Skill, Subgoal, Waypoint, WorldView};
use std::collections::HashMap;
use std::sync::Arc;

/// Configuration of the rules planner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RulesConfig {
    /// Co-occurring objects added to each imagined graph (besides the subgoal object).
    pub imagined_k: usize,
    /// Most subgoals in a chain (at most 16).
    pub max_chain: usize,
    /// How the robot's world moves the plan on ([`crate::progress`]).
    pub progress: ProgressConfig,
    /// Quantile of the route prior given as the route's length ([`crate::route`]; the
    /// plan has none when the statistics have no prior).
    pub route_quantile: f32,
}

impl Default for RulesConfig {
    fn default() -> Self {
        Self {
            imagined_k: 6,
            max_chain: MAX_CHAIN,
            progress: ProgressConfig::default(),
            route_quantile: 0.5,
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
        if !(0.0..=1.0).contains(&self.route_quantile) {
            return Err(format!(
                "route_quantile = {} must be between 0 and 1",
                self.route_quantile
            ));
        }
        self.progress.validate()
    }
}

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
    /// Named to say where the landmark before it is ("the door to the left of the
    /// stairs", "the chair closest to the sofa"): a landmark on the way, not the goal.
    describes: bool,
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

fn tokenize(text: &str, lex: &Lexicon) -> Vec<Vec<Vec<String>>> {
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
                    let split = lex.clauses.breaks.contains(&w.as_str())
                        || ((w == "and" || w == "but") && lex.clauses.verbs.contains(&next));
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

/// What the robot's world changes in a plan ([`RulesPlanner::read_world`]).
struct FromWorld<'r> {
    /// Steps passed (reached or seen).
    start: usize,
    /// The waypoint to go back to first.
    back: Option<&'r str>,
    /// The judgement, for the reasoning.
    note: String,
}

/// The rules planner.
#[derive(Debug, Clone)]
pub struct RulesPlanner {
    stats: Arc<ObjectStats>,
    lex: Arc<Lexicon>,
    cfg: RulesConfig,
    /// Normalised phrase -> target.
    lexicon: HashMap<String, Target>,
    /// Longest phrase in words.
    max_words: usize,
    fallback: String,
}

impl RulesPlanner {
    /// Builds the planner on statistics already loaded, with the shipped lexicon.
    pub fn new(stats: Arc<ObjectStats>, cfg: RulesConfig) -> Result<Self, PlanError> {
        Self::with_lexicon(stats, cfg, Arc::new(Lexicon::builtin().clone()))
    }

    /// Builds the planner on statistics already loaded and a lexicon of its own.
    pub fn with_lexicon(
        stats: Arc<ObjectStats>,
        cfg: RulesConfig,
        lex: Arc<Lexicon>,
    ) -> Result<Self, PlanError> {
        cfg.validate().map_err(PlanError::Config)?;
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
                .ok_or_else(|| PlanError::Config("the object vocabulary is empty".into()))?
        };
        Ok(Self {
            stats,
            lex,
            cfg,
            lexicon,
            max_words,
            fallback,
        })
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

    fn events(&self, instruction: &str) -> Vec<Event> {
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

    /// An act verb used as one: "open the door", "move the chair", not "the open door",
    /// "move forward", "the empty room" or "close to the sofa".
    fn is_act(&self, words: &[String], i: usize) -> bool {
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

    /// The request's world, when the plan reads it: progress on, not ablated, and the
    /// robot has moved.
    fn world_of<'r>(&self, req: &'r PlanRequest) -> Option<&'r WorldView> {
        (self.cfg.progress.enabled && !req.options.no_world)
            .then_some(req.world.as_ref())
            .flatten()
            .filter(|w| w.visited.len() >= 2)
    }

    /// Information of a label in the training scans, in (0, 1]: `ln(V / n) / ln(V)` for
    /// a label seen from `n` of `V` viewpoints.
    fn information(&self, label: &str) -> f32 {
        let v = self.stats.sources().1.max(2) as f32;
        let n = self.stats.count(label).max(1) as f32;
        ((v / n).ln() / v.ln()).clamp(0.01, 1.0)
    }

    /// What shows a step's landmark: its object, and for a room its typical objects at
    /// half weight. Seeing is passing only for a landmark to go to, past or stop at:
    /// stairs to climb, a doorway to go through and a turn to make are passed when the
    /// navigator reports them reached.
    fn evidence(&self, step: &Step) -> Evidence {
        let skill = step.skill;
        if !matches!(step.skill, Skill::Approach | Skill::Forward | Skill::Stop) {
            return Evidence {
                labels: Vec::new(),
                skill,
            };
        }
        let mut labels = vec![(step.object.clone(), self.information(&step.object))];
        if let Some(objects) = step
            .room
            .as_deref()
            .and_then(|r| self.stats.room_objects(r))
        {
            for o in objects.iter().take(4) {
                if !labels.iter().any(|(l, _)| l == o) {
                    labels.push((o.clone(), 0.5 * self.information(o)));
                }
            }
        }
        Evidence { labels, skill }
    }

    /// The waypoint the robot last made progress at: the later of `aligned` (where the
    /// last landmark passed by sight was seen) and the last subgoal the navigator
    /// reached; the start when there is neither.
    fn anchor<'w>(&self, world: &'w WorldView, aligned: Option<usize>) -> Option<&'w Waypoint> {
        let aligned = aligned.and_then(|j| world.visited.get(j));
        let reached = world.reached.last().and_then(|r| {
            (world.visited.iter())
                .rfind(|w| w.id == r.waypoint && w.step.is_some_and(|s| s <= r.step))
        });
        match (aligned, reached) {
            (Some(a), Some(r)) => Some(if r.step > a.step { r } else { a }),
            (a, r) => a.or(r).or(world.visited.first()),
        }
    }

    /// What the robot's world changes in the plan of `steps`, the first `start` of them
    /// reached (see [`crate::progress`]):
    /// - passed: the landmarks from `start` on, as long as each was seen, in order, and
    ///   after the last subgoal reached (what the robot saw before that shows the way to
    ///   it, not the landmarks after it);
    /// - the goal counts as found only when every landmark before it was: a goal-like
    ///   object near the start is most often another one;
    /// - with `patience_moves`, back to where the robot last made progress when the next
    ///   landmark has not appeared for that long.
    fn read_world<'r>(
        &self,
        req: &'r PlanRequest,
        world: &'r WorldView,
        steps: &[Step],
        start: usize,
    ) -> FromWorld<'r> {
        let evidence: Vec<Evidence> = steps.iter().map(|s| self.evidence(s)).collect();
        // The labels as the planner's own (a robot may send raw ones). The landmarks
        // after the subgoals reached come after them on the route: what the robot saw
        // before it reached the last one does not show them.
        let since = world.reached.last().map(|r| r.step);
        let before = |w: &Waypoint| matches!((w.step, since), (Some(at), Some(s)) if at < s);
        let labels: Vec<Vec<String>> = (world.visited.iter())
            .map(|w| {
                if before(w) {
                    Vec::new()
                } else {
                    w.labels.iter().map(|l| normalize(l)).collect()
                }
            })
            .collect();
        let a = align(&evidence, &labels, self.cfg.progress.min_match);
        let last = steps.len() - 1;
        let seen = start
            + a.matched[start..]
                .iter()
                .take_while(|m| m.is_some())
                .count();
        if seen > last {
            return FromWorld {
                start: last,
                back: None,
                note: format!(
                    " The {} was seen on the way: going to it.",
                    steps[last].object
                ),
            };
        }
        let mut out = FromWorld {
            start,
            back: None,
            note: String::new(),
        };
        let mut aligned = None;
        if seen > start {
            let names: Vec<&str> = steps[start..seen]
                .iter()
                .map(|s| s.object.as_str())
                .collect();
            out.note = format!(" Seen on the way: {}.", names.join(", "));
            aligned = a.matched[seen - 1].map(|(j, _)| j);
            out.start = seen;
        }
        let patience = self.cfg.progress.patience_moves;
        if patience == 0 || req.options.no_chain {
            return out;
        }
        let Some(anchor) = self.anchor(world, aligned) else {
            return out;
        };
        let now = world
            .visited
            .last()
            .and_then(|w| w.step)
            .unwrap_or(req.step);
        // Since the robot last stood there (it may have come back before).
        let left = (world.visited.iter())
            .filter(|w| w.id == anchor.id)
            .filter_map(|w| w.step)
            .max()
            .unwrap_or(now);
        if now.saturating_sub(left) >= patience && world.at.as_deref() != Some(anchor.id.as_str()) {
            out.note.push_str(&format!(
                " No {} since {}: back there for another way.",
                steps[out.start].object, anchor.id
            ));
            out.back = Some(anchor.id.as_str());
        }
        out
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
        // The world: landmarks seen along the way are passed; the goal seen is gone to;
        // a next landmark that does not appear sends the robot back.
        let mut back: Option<&str> = None;
        let mut judged = String::new();
        if let Some(world) = self.world_of(req) {
            let w = self.read_world(req, world, &steps, start);
            (start, back, judged) = (w.start, w.back, w.note);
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
        if let Some(id) = back {
            // Room for it within max_chain, the final stop kept.
            if chain.len() >= self.cfg.max_chain {
                chain.remove(chain.len() - 2);
            }
            chain.insert(
                0,
                Subgoal {
                    object: id.to_owned(),
                    skill: Skill::Return,
                    imagined: star_graph(id, Vec::new()),
                },
            );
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
        reasoning.push_str(&judged);
        reasoning.push_str(&format!(" Plan: {}.", plan_steps.join("; then ")));
        let reasoning: String = reasoning.chars().take(MAX_REASONING_CHARS).collect();
        let route_m = self.route_estimate(&req.instruction);
        Ok(PlanBody {
            goal,
            reasoning,
            chain,
            route_m,
        })
    }
}

impl Planner for RulesPlanner {
    fn name(&self) -> &str {
        "rules"
    }

    /// The `route_quantile` of the route prior for an instruction of this many words,
    /// in whole decimetres (an estimate, not a measurement).
    fn route_estimate(&self, instruction: &str) -> Option<f32> {
        (self.stats.route())
            .metres(words(instruction), self.cfg.route_quantile)
            .map(|m| (m * 10.0).round() / 10.0)
    }

    fn plan(&self, req: &PlanRequest) -> Result<PlanBody, PlanError> {
        self.plan_body(req)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use sfco_shared::msg::{PlanOptions, Trigger};
    use std::collections::BTreeSet;
    use Skill::*;

    /// A hand-made house: each group of labels is seen together from six viewpoints.
    fn tiny_stats() -> ObjectStats {
        let groups: &[&[&str]] = &[
            &["sofa", "coffee table", "tv", "armchair"],
            &["refrigerator", "kitchen cabinet", "stove", "sink"],
            &["bed", "nightstand", "lamp", "pillow"],
            &["toilet", "sink", "towel", "bathtub"],
            &["stairs", "railing"],
            &["doorway", "picture"],
            &["desk", "office chair", "bookshelf"],
            &["plant", "bench"],
            &["dining table", "chair", "chandelier"],
            &["window", "curtain"],
            &["treadmill", "mirror"],
        ];
        let mut vps = Vec::new();
        for g in groups {
            for _ in 0..6 {
                vps.push(g.iter().map(|s| (*s).to_owned()).collect::<BTreeSet<_>>());
            }
        }
        ObjectStats::from_viewpoints(vps, 1)
    }

    fn tiny() -> RulesPlanner {
        RulesPlanner::new(Arc::new(tiny_stats()), RulesConfig::default()).unwrap()
    }

    fn request(instruction: &str) -> PlanRequest {
        PlanRequest {
            robot: "r".into(),
            episode: "e".into(),
            request_id: 1,
            step: 0,
            trigger: Trigger::Initial,
            instruction: instruction.into(),
            history: vec![],
            perceived: vec![],
            options: PlanOptions::default(),
            world: None,
        }
    }

    fn body(instruction: &str) -> PlanBody {
        tiny().plan(&request(instruction)).unwrap()
    }

    fn chain(instruction: &str) -> Vec<(Skill, String)> {
        body(instruction)
            .chain
            .into_iter()
            .map(|s| (s.skill, s.object))
            .collect()
    }

    fn has(c: &[(Skill, String)], skill: Skill, object: &str) -> bool {
        c.iter().any(|(s, o)| *s == skill && o == object)
    }

    /// A request whose world is the given visits, in order, the robot at the last one.
    fn with_world(instruction: &str, visits: &[&[&str]]) -> PlanRequest {
        use sfco_shared::msg::{Waypoint, WorldView};
        let mut req = request(instruction);
        let visited: Vec<Waypoint> = (visits.iter().enumerate())
            .map(|(i, labels)| Waypoint {
                id: format!("w{i}"),
                step: Some(i as u32),
                labels: labels.iter().map(|l| (*l).to_owned()).collect(),
                ..Waypoint::default()
            })
            .collect();
        req.step = visits.len().saturating_sub(1) as u32;
        req.world = Some(WorldView {
            at: visited.last().map(|w| w.id.clone()),
            visited,
            frontier: vec![],
            reached: vec![],
        });
        req
    }

    fn planned(p: &RulesPlanner, req: &PlanRequest) -> Vec<(Skill, String)> {
        (p.plan(req).unwrap().chain.into_iter())
            .map(|s| (s.skill, s.object))
            .collect()
    }

    #[test]
    fn landmarks_seen_in_order_are_passed_and_the_goal_after_them_is_gone_to() {
        let p = tiny();
        let text = "Walk past the sofa, go to the bed and stop at the toilet.";
        let plain = chain(text);
        assert_eq!(
            plain.first().map(|(_, o)| o.as_str()),
            Some("sofa"),
            "{plain:?}"
        );
        // The sofa was seen after the start: the plan goes on from the bed.
        let req = with_world(text, &[&[], &["sofa"]]);
        let c = planned(&p, &req);
        assert_eq!(c.first().map(|(_, o)| o.as_str()), Some("bed"), "{c:?}");
        assert_eq!(c.last(), plain.last());
        // Everything seen, in order: only the final stop is left.
        let c = planned(&p, &with_world(text, &[&["sofa"], &["bed"], &["toilet"]]));
        assert_eq!(c, vec![(Stop, "toilet".to_owned())]);
        // The goal seen before the landmarks that lead to it: another toilet.
        let c = planned(&p, &with_world(text, &[&["toilet"], &[]]));
        assert_eq!(c, plain);
        // Seen out of order (the bed before the sofa): only the sofa is passed.
        let c = planned(&p, &with_world(text, &[&["bed"], &["sofa"]]));
        assert_eq!(c.first().map(|(_, o)| o.as_str()), Some("bed"), "{c:?}");
        // Without the world (the ablation), or before the first move, nothing changes.
        let mut req = with_world(text, &[&["sofa"], &["bed"], &["toilet"]]);
        req.options.no_world = true;
        assert_eq!(planned(&p, &req), plain);
        assert_eq!(planned(&p, &with_world(text, &[&["sofa", "bed"]])), plain);
    }

    #[test]
    fn what_was_seen_before_the_last_subgoal_reached_does_not_pass_the_landmarks_after_it() {
        let p = tiny();
        let text = "Walk past the sofa, go to the bed and stop at the toilet.";
        // The bed and a toilet seen from the start; the sofa reached at step 2.
        let world = |after: &[&str]| {
            let mut req = with_world(text, &[&["bed", "toilet"], &[], &["sofa"], after]);
            req.history = vec!["sofa".into()];
            if let Some(w) = req.world.as_mut() {
                w.reached = vec![sfco_shared::msg::Reached {
                    object: "sofa".into(),
                    waypoint: "w2".into(),
                    step: 2,
                }];
            }
            req
        };
        // Without the world: the rest of the chain after the sofa.
        let mut blind = world(&[]);
        blind.options.no_world = true;
        let rest = planned(&p, &blind);
        assert_eq!(
            rest.first().map(|(_, o)| o.as_str()),
            Some("bed"),
            "{rest:?}"
        );
        // The start's bed and toilet were seen before the sofa was reached: they do not
        // show the bed and the toilet after it.
        assert_eq!(planned(&p, &world(&[])), rest);
        // The bed seen after the sofa is passed.
        assert_eq!(planned(&p, &world(&["bed"])), rest[1..].to_vec());
    }

    #[test]
    fn stairs_in_sight_are_not_stairs_climbed() {
        let p = tiny();
        let text = "Go up the stairs and stop at the bed.";
        let plain = chain(text);
        assert!(has(&plain, Up, "stairs"), "{plain:?}");
        let c = planned(&p, &with_world(text, &[&["stairs"], &["stairs", "bed"]]));
        assert_eq!(c, plain);
    }

    #[test]
    fn a_landmark_that_does_not_appear_sends_the_robot_back() {
        let cfg = RulesConfig {
            progress: ProgressConfig {
                patience_moves: 2,
                ..ProgressConfig::default()
            },
            ..RulesConfig::default()
        };
        let p = RulesPlanner::new(Arc::new(tiny_stats()), cfg).unwrap();
        let text = "Walk past the sofa, go to the bed and stop at the toilet.";
        // Sofa seen at w1, then two moves without a bed: back to w1, then the bed.
        let c = planned(&p, &with_world(text, &[&[], &["sofa"], &[], &[]]));
        assert_eq!(c[0], (Return, "w1".to_owned()), "{c:?}");
        assert_eq!(c[1].1, "bed", "{c:?}");
        // One move only: patience.
        let c = planned(&p, &with_world(text, &[&[], &["sofa"], &[]]));
        assert_eq!(c[0].1, "bed", "{c:?}");
        // Back at w1 after trying a branch: the count starts again.
        let mut req = with_world(text, &[&[], &["sofa"], &[], &[], &["sofa"]]);
        if let Some(w) = req.world.as_mut() {
            w.visited[4].id = "w1".into();
            w.at = Some("w1".into());
        }
        let c = planned(&p, &req);
        assert_eq!(c[0].1, "bed", "{c:?}");
        // A full chain keeps its final stop; no_chain asks for one subgoal, not a return.
        let short = RulesConfig {
            max_chain: 2,
            ..p.config().clone()
        };
        let p2 = RulesPlanner::new(Arc::new(tiny_stats()), short).unwrap();
        let req = with_world(text, &[&[], &["sofa"], &[], &[]]);
        let c = planned(&p2, &req);
        assert_eq!(
            c,
            vec![(Return, "w1".to_owned()), (Stop, "toilet".to_owned())]
        );
        let mut one = req.clone();
        one.options.no_chain = true;
        assert_eq!(planned(&p, &one).len(), 1);
        assert_ne!(planned(&p, &one)[0].0, Return);
        // Off by default.
        let c = planned(&tiny(), &with_world(text, &[&[], &["sofa"], &[], &[]]));
        assert_eq!(c[0].1, "bed", "{c:?}");
    }

    #[test]
    fn the_plan_carries_the_route_prior_when_the_statistics_have_one() {
        use crate::route::RoutePrior;
        assert_eq!(body("Stop at the bed.").route_m, None);
        let prior = RoutePrior::fit((0..=10).map(|i| (4, i as f32)));
        let stats = tiny_stats().with_route(prior);
        let p = RulesPlanner::new(Arc::new(stats), RulesConfig::default()).unwrap();
        assert_eq!(
            p.plan(&request("Stop at the bed.")).unwrap().route_m,
            Some(5.0)
        );
        // The same estimate without planning, for an edge whose cloud gives none; a
        // planner without a prior cannot say.
        assert_eq!(p.route_estimate("Stop at the bed."), Some(5.0));
        assert_eq!(tiny().route_estimate("Stop at the bed."), None);
    }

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

    #[test]
    fn clause_words_split_and_annotate() {
        // clauses.breaks and clauses.verbs.
        let t = tokenize("walk past the sofa then stop", Lexicon::builtin());
        assert_eq!(t[0].len(), 2, "{t:?}");
        let t = tokenize("walk past the sofa and turn left", Lexicon::builtin());
        assert_eq!(t[0].len(), 2, "{t:?}");
        // acts.step_verb_next and clauses.count_words: "step into" is the verb, "a few
        // steps" a count, neither is the stairs.
        let c = chain("Step into the bedroom, take a few steps and stop at the desk.");
        assert!(!c.iter().any(|(_, o)| o == "stairs"), "{c:?}");
        // clauses.ordinals: kept as a note in the reasoning.
        let b = body("Walk to the second doorway and stop at the plant.");
        assert!(b.reasoning.contains("second"), "{}", b.reasoning);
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

    #[test]
    fn tokenizes_sentences_and_clauses() {
        let t = tokenize(
            "Walk past the sofa, turn left and go up the stairs. Stop at the fridge.",
            Lexicon::builtin(),
        );
        assert_eq!(t.len(), 2);
        assert_eq!(t[0].len(), 3, "{t:?}");
        assert_eq!(t[0][1], ["turn", "left"]);
        assert_eq!(t[0][2], ["go", "up", "the", "stairs"]);
        assert_eq!(t[1][0], ["stop", "at", "the", "fridge"]);
        // "and" before a noun does not split.
        let t = tokenize(
            "walk past the table and chairs then stop",
            Lexicon::builtin(),
        );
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
                ..RulesConfig::default()
            }
        );
        assert!(serde_json::from_str::<RulesConfig>(r#"{"k": 3}"#).is_err());
    }
}
