//! The prompt of the slow planner (pure).
//!
//! One chat exchange carries the three stages of the paper's slow planner: the Final
//! Object Identifier (`goal`), the Policy Analyzer (`reasoning`, whose first subgoal is
//! `(o_t, sk_t)`) and the Subgoal Chain Generator (`chain`), answered as ONE JSON object
//! that follows `planner/plan.schema.json`.
//!
//! The prompt holds only what planning depends on (instruction, history, perceived
//! objects, trigger kind, options), never robot, episode or request ids, so the request
//! hash of [`request_hash`] is the same for the same planning problem.

use crate::reply::{ReplyError, MAX_CHAIN, MAX_IMAGINED, MAX_LABEL_CHARS, MAX_REASONING_CHARS};
use crate::waypoints::waypoint_names;
use serde::{Deserialize, Serialize};
use sfco_shared::labels::normalize;
use sfco_shared::msg::{PlanRequest, Skill, Trigger};
use sha2::{Digest, Sha256};

/// Perceived objects listed in the prompt, nearest first.
pub const MAX_PERCEIVED: usize = 24;
/// Reached subgoals listed in the prompt, most recent kept.
pub const MAX_HISTORY: usize = 32;
/// Characters of the instruction kept in the prompt.
pub const MAX_INSTRUCTION_CHARS: usize = 4000;
/// Characters of the map section at most (about 1,100 o200k tokens), captions included:
/// the visits kept are the latest, the frontier waypoints the nearest.
pub const MAX_MAP_CHARS: usize = 4400;
/// Characters of the map's captions at most, of [`MAX_MAP_CHARS`]: as NavGPT and MapGPT
/// give their LLM the captions of the views, within a stated budget. The ways on from
/// where the robot stands come first, then the frontier (nearest first), then the
/// visits (latest first); a caption that does not fit is left out whole.
pub const MAX_MAP_SCENE_CHARS: usize = 1200;
/// Characters of one caption in the map at most.
pub const MAX_SCENE_CHARS: usize = 160;

/// How much of a request the prompt shows. [`PromptBudget::default`] is the full prompt
/// ([`build_messages`]); a smaller budget, for a model with a small context window
/// ([`fit_messages`]), cuts by the same rules: the map keeps its latest visits and
/// nearest frontier waypoints ([`map_section`]), the captions the ways on first, the
/// history its latest subgoals and the view its nearest objects.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PromptBudget {
    /// Characters of the map section ([`MAX_MAP_CHARS`]).
    pub map_chars: usize,
    /// Characters of the map's captions ([`MAX_MAP_SCENE_CHARS`]).
    pub map_scene_chars: usize,
    /// Reached subgoals listed ([`MAX_HISTORY`]).
    pub history: usize,
    /// Perceived objects listed ([`MAX_PERCEIVED`]).
    pub perceived: usize,
}

impl Default for PromptBudget {
    fn default() -> Self {
        PromptBudget {
            map_chars: MAX_MAP_CHARS,
            map_scene_chars: MAX_MAP_SCENE_CHARS,
            history: MAX_HISTORY,
            perceived: MAX_PERCEIVED,
        }
    }
}

impl PromptBudget {
    /// The next smaller budget on the way to the least prompt, None at the least: the
    /// map shrinks first (by about `excess_chars`, at least an eighth), its captions in
    /// proportion; then the history and the view are halved.
    fn smaller(self, excess_chars: usize) -> Option<PromptBudget> {
        let mut b = self;
        if b.map_chars > 0 {
            let cut = excess_chars.max(b.map_chars / 8).max(64);
            b.map_chars = b.map_chars.saturating_sub(cut);
            let scene = MAX_MAP_SCENE_CHARS * b.map_chars / MAX_MAP_CHARS;
            b.map_scene_chars = b.map_scene_chars.min(scene);
        } else if b.history > 0 || b.perceived > 0 {
            b.history /= 2;
            b.perceived /= 2;
        } else {
            return None;
        }
        Some(b)
    }
}

/// A prompt fitted into a token budget ([`fit_messages`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Fitted {
    pub messages: Vec<ChatMessage>,
    /// The budget the prompt was built with.
    pub budget: PromptBudget,
    /// Its tokens, by the counter it was fitted with.
    pub tokens: u32,
    /// True when the prompt is not the full one ([`build_messages`]).
    pub cut: bool,
}

/// The prompt of `req` within `max_tokens` (by `counter`): the full prompt when it fits,
/// else the first smaller [`PromptBudget`] whose prompt fits, else the least prompt
/// (which may still be over: the instruction and the system message are never cut).
pub fn fit_messages(
    req: &PlanRequest,
    max_tokens: u32,
    counter: &dyn crate::TokenCounter,
) -> Fitted {
    let mut budget = PromptBudget::default();
    let mut messages = build_messages(req);
    let mut tokens = counter.count_messages(&messages);
    while tokens > max_tokens {
        // About four characters to a token.
        let excess_chars = (tokens - max_tokens) as usize * 4;
        let Some(next) = budget.smaller(excess_chars) else {
            break;
        };
        budget = next;
        messages = build_messages_within(req, &budget);
        tokens = counter.count_messages(&messages);
    }
    Fitted {
        cut: budget != PromptBudget::default(),
        messages,
        budget,
        tokens,
    }
}

/// One chat message (`role` is `system`, `user` or `assistant`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChatMessage {
    pub role: String,
    pub content: String,
}

impl ChatMessage {
    pub fn system(content: impl Into<String>) -> Self {
        Self {
            role: "system".into(),
            content: content.into(),
        }
    }
    pub fn user(content: impl Into<String>) -> Self {
        Self {
            role: "user".into(),
            content: content.into(),
        }
    }
    pub fn assistant(content: impl Into<String>) -> Self {
        Self {
            role: "assistant".into(),
            content: content.into(),
        }
    }
}

/// The system message: the three stages and the reply format (the same on every call:
/// formatted once per process).
pub fn system_prompt() -> String {
    static SYSTEM: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    SYSTEM.get_or_init(format_system_prompt).clone()
}

fn format_system_prompt() -> String {
    let skills = Skill::ALL.map(Skill::as_str).join(", ");
    format!(
        "You are the slow planner of an indoor robot that follows navigation instructions.\n\
         Work in three stages.\n\
         1. Final Object Identifier: name the object where the task ends (the object to \
         stop at or act on): \"goal\".\n\
         2. Policy Analyzer: given the instruction, the subgoals already reached and the \
         objects the robot sees now, explain the plan in a few short sentences: \
         \"reasoning\". Its first step is the immediate subgoal.\n\
         3. Subgoal Chain Generator: turn the reasoning into an ordered chain of the \
         remaining subgoals, immediate subgoal first: \"chain\". Each subgoal has an \
         \"object\" (a short object label such as \"sofa\", \"doorway\", \"stairs\", \
         \"refrigerator\"), a \"skill\" and \"imagined\": the labels of objects you expect \
         to see near that object. Skip subgoals that were already reached. End with the \
         goal object and the skill stop.\n\
         Skills: {skills}. approach = go to the object; through = pass through a doorway, \
         hallway or room; up/down = take the stairs; turn_left/turn_right = turn and head \
         for the object; forward = go straight, past the object; stop = stop at the \
         object; turn_around = head back the way you came; return = walk back to a \
         waypoint of the map, its object being the waypoint's name such as \"#3\", then \
         go on with the next subgoal (use it when the robot went the wrong way); \
         stop_here = stop where the robot is now (when it has arrived).\n\
         Answer with ONE JSON object and nothing else:\n\
         {{\"goal\": string, \"reasoning\": string, \"chain\": [{{\"object\": string, \
         \"skill\": string, \"imagined\": [string, ...]}}, ...], \"route_m\": number}}\n\
         route_m (optional) = how long the whole route of the instruction is from the start, \
         in metres; the robot spreads the chain over it.\n\
         Limits: object labels at most {MAX_LABEL_CHARS} characters, reasoning at most \
         {MAX_REASONING_CHARS} characters, 1 to {MAX_CHAIN} subgoals, at most \
         {MAX_IMAGINED} imagined labels per subgoal."
    )
}

/// Collapses whitespace and caps the length (on a character boundary).
fn clean_text(text: &str, max_chars: usize) -> String {
    let joined = text.split_whitespace().collect::<Vec<_>>().join(" ");
    joined.chars().take(max_chars).collect()
}

/// Degrees, left positive, rounded.
fn bearing_words(bearing_rad: f32) -> String {
    if !bearing_rad.is_finite() {
        return "direction unknown".into();
    }
    let deg = bearing_rad.to_degrees().round() as i64;
    match deg {
        d if d.abs() <= 15 => "ahead".into(),
        d if d > 0 => format!("{d} deg left"),
        d => format!("{} deg right", -d),
    }
}

/// The user message for one request.
pub fn user_prompt(req: &PlanRequest) -> String {
    user_prompt_within(req, &PromptBudget::default())
}

/// [`user_prompt`] within `budget`.
pub fn user_prompt_within(req: &PlanRequest, budget: &PromptBudget) -> String {
    let mut out = String::new();
    out.push_str("Instruction: ");
    out.push_str(&clean_text(&req.instruction, MAX_INSTRUCTION_CHARS));
    out.push('\n');

    let history: Vec<String> = req
        .history
        .iter()
        .map(|h| normalize(h))
        .filter(|h| !h.is_empty())
        .collect();
    let skip = history.len().saturating_sub(budget.history);
    out.push_str("Subgoals already reached (oldest first): ");
    if history.len() == skip {
        out.push_str("none");
    } else {
        out.push_str(&history[skip..].join(", "));
    }
    out.push('\n');

    // Nearest sighting of each label, nearest first, ties by label.
    let mut seen: Vec<(String, f32, f32)> = Vec::new();
    for o in &req.perceived {
        let label = normalize(&o.label);
        if label.is_empty() {
            continue;
        }
        let dist = if o.dist_m.is_finite() {
            o.dist_m
        } else {
            f32::MAX
        };
        match seen.iter_mut().find(|(l, _, _)| *l == label) {
            Some(e) if dist < e.1 => {
                e.1 = dist;
                e.2 = o.bearing_rad;
            }
            Some(_) => {}
            None => seen.push((label, dist, o.bearing_rad)),
        }
    }
    seen.sort_by(|a, b| a.1.total_cmp(&b.1).then_with(|| a.0.cmp(&b.0)));
    out.push_str("Objects the robot sees now: ");
    if seen.is_empty() || budget.perceived == 0 {
        out.push_str("none");
    } else {
        let items: Vec<String> = seen
            .iter()
            .take(budget.perceived)
            .map(|(l, d, b)| {
                if *d == f32::MAX {
                    format!("{l} ({})", bearing_words(*b))
                } else {
                    format!("{l} ({d:.1} m, {})", bearing_words(*b))
                }
            })
            .collect();
        out.push_str(&items.join("; "));
    }
    out.push('\n');

    if let Some(world) = &req.world {
        out.push_str(&map_section_within(world, budget));
    }

    out.push_str("Why you are asked: ");
    out.push_str(match req.trigger {
        Trigger::Initial => "start of the episode",
        Trigger::LowConfidence { .. } => {
            "the robot's view no longer matches the imagined scene of its subgoal; replan"
        }
        Trigger::ChainExhausted => "the chain ran out before the goal was reached",
    });
    out.push('\n');
    if req.options.no_chain {
        out.push_str("Return a chain with exactly one subgoal (the immediate one).\n");
    }
    if req.options.no_object_skill {
        out.push_str("Use the skill approach for every subgoal.\n");
    }
    out.push_str("Reply with the JSON object only.");
    out
}

/// The robot's map as text, within [`MAX_MAP_CHARS`]. Waypoints are named `#1`, `#2`,
/// ... in the order they appear (visits first, then the frontier), since their ids are
/// long; positions are in the odometry frame (the episode's start), metres.
pub fn map_section(world: &sfco_shared::msg::WorldView) -> String {
    map_section_within(world, &PromptBudget::default())
}

/// [`map_section`] within `budget.map_chars`, captions within `budget.map_scene_chars`.
pub fn map_section_within(world: &sfco_shared::msg::WorldView, budget: &PromptBudget) -> String {
    use std::fmt::Write as _;
    const HEAD: &str = "Map so far (waypoints as #n, x forward and y left of the start, metres; \
                        -> the waypoints it leads to).\n\
                        Stood on, oldest first:\n";
    const MIDDLE: &str = "Not visited yet, nearest first:\n";
    const NONE: &str = "none\n";
    const CAPTIONED: &str =
        "\"looks like\": what the robot's captioner said of the view towards a \
                             waypoint (a model: often right about rooms, sometimes wrong).\n";
    let names: std::collections::HashMap<&str, usize> = waypoint_names(world)
        .into_iter()
        .enumerate()
        .map(|(k, id)| (id, k + 1))
        .collect();
    let name = |id: &str| -> usize { names.get(id).copied().unwrap_or(0) };
    let captions = map_captions(world, budget.map_scene_chars);
    let labels = |w: &sfco_shared::msg::Waypoint| -> String {
        let l: Vec<String> = w.labels.iter().map(|l| normalize(l)).collect();
        let mut out = if l.is_empty() {
            "nothing remembered".into()
        } else {
            l.join(", ")
        };
        if let Some(text) = captions.get(w.id.as_str()) {
            let _ = write!(out, "; looks like \"{text}\"");
        }
        out
    };
    // One waypoint per line: most lines repeat from one request to the next.
    let visits: Vec<String> = world
        .visited
        .iter()
        .map(|w| {
            let k = name(&w.id);
            let step = w.step.map_or_else(String::new, |s| format!("step {s}, "));
            let p = w.position_m;
            let mut links = String::new();
            for e in w.edges.iter().map(|e| name(e)).filter(|&e| e > 0) {
                let arrow = if links.is_empty() { " ->" } else { "" };
                let _ = write!(links, "{arrow} #{e}");
            }
            format!(
                "#{k} ({step}{:.1} {:.1}){links}: {}\n",
                p[0],
                p[1],
                labels(w)
            )
        })
        .collect();
    let frontier: Vec<String> = world
        .frontier
        .iter()
        .map(|w| {
            let k = name(&w.id);
            let p = w.position_m;
            format!("#{k} ({:.1} {:.1}): {}\n", p[0], p[1], labels(w))
        })
        .collect();
    let mut tail = String::new();
    if let Some(k) = world.at.as_deref().map(name) {
        let _ = write!(tail, "The robot is at #{k}. ");
    }
    let reached: Vec<String> = world
        .reached
        .iter()
        .map(|r| {
            format!(
                "{} at #{} (step {})",
                normalize(&r.object),
                name(&r.waypoint),
                r.step
            )
        })
        .collect();
    let _ = writeln!(
        tail,
        "Subgoals reached: {}.",
        if reached.is_empty() {
            "none".to_owned()
        } else {
            reached.join(", ")
        }
    );
    // Over the budget: drop the oldest visits and the farthest frontier waypoints in turn,
    // by length, then render once.
    let list_len = |lines: &[String]| -> usize {
        if lines.is_empty() {
            NONE.len()
        } else {
            lines.iter().map(String::len).sum()
        }
    };
    let (mut first, mut last) = (0, frontier.len());
    loop {
        let (v, f) = (&visits[first..], &frontier[..last]);
        let len =
            HEAD.len() + CAPTIONED.len() + MIDDLE.len() + tail.len() + list_len(v) + list_len(f);
        if len <= budget.map_chars || (v.is_empty() && f.is_empty()) {
            break;
        }
        if v.len() >= f.len() && !v.is_empty() {
            first += 1;
        } else {
            last -= 1;
        }
    }
    let list = |lines: &[String]| -> String {
        if lines.is_empty() {
            NONE.to_owned()
        } else {
            lines.concat()
        }
    };
    let mut out = String::from(HEAD);
    if !captions.is_empty() {
        out.insert_str(HEAD.find('\n').map_or(0, |i| i + 1), CAPTIONED);
    }
    out.push_str(&list(&visits[first..]));
    out.push_str(MIDDLE);
    out.push_str(&list(&frontier[..last]));
    out.push_str(&tail);
    out
}

/// The caption shown for each waypoint of the map, cleaned, within
/// [`MAX_MAP_SCENE_CHARS`] in the order of [`MAX_MAP_SCENE_CHARS`]'s doc.
fn map_captions(
    world: &sfco_shared::msg::WorldView,
    max_chars: usize,
) -> std::collections::HashMap<&str, String> {
    let here = (world.at.as_deref()).and_then(|at| world.visited.iter().rev().find(|w| w.id == at));
    let ways_on: Vec<&str> =
        here.map_or_else(Vec::new, |w| w.edges.iter().map(String::as_str).collect());
    let all = || world.frontier.iter().chain(world.visited.iter().rev());
    let order = (ways_on.iter())
        .filter_map(|id| all().find(|w| w.id == *id))
        .chain(all());
    let mut out = std::collections::HashMap::new();
    let mut used = 0;
    for w in order {
        let Some(text) = w.scene.as_deref() else {
            continue;
        };
        if out.contains_key(w.id.as_str()) {
            continue;
        }
        let text = clean_text(&text.replace('"', "'"), MAX_SCENE_CHARS);
        if text.is_empty() || used + text.len() > max_chars {
            continue;
        }
        used += text.len();
        out.insert(w.id.as_str(), text);
    }
    out
}

/// The chat messages of the planning call for a request.
pub fn build_messages(req: &PlanRequest) -> Vec<ChatMessage> {
    build_messages_within(req, &PromptBudget::default())
}

/// [`build_messages`] within `budget`.
pub fn build_messages_within(req: &PlanRequest, budget: &PromptBudget) -> Vec<ChatMessage> {
    vec![
        ChatMessage::system(system_prompt()),
        ChatMessage::user(user_prompt_within(req, budget)),
    ]
}

/// The messages of the one repair re-ask: the original prompt, the bad reply, and what
/// was wrong with it.
pub fn repair_messages(
    base: &[ChatMessage],
    bad_reply: &str,
    error: &ReplyError,
) -> Vec<ChatMessage> {
    let mut msgs = base.to_vec();
    msgs.push(ChatMessage::assistant(clean_reply_for_repair(bad_reply)));
    msgs.push(ChatMessage::user(format!(
        "That reply is not a valid plan: {error}. Answer again with only the corrected \
         JSON object {{\"goal\", \"reasoning\", \"chain\"}}, nothing else."
    )));
    msgs
}

/// Bad replies are sent back, but never more than 8000 characters of them.
fn clean_reply_for_repair(reply: &str) -> String {
    reply.chars().take(8000).collect()
}

/// The request hash: SHA-256 (hex) over the canonical JSON of the prompt messages.
pub fn request_hash(messages: &[ChatMessage]) -> String {
    let canonical = serde_json::to_string(messages).unwrap_or_default();
    let digest = Sha256::digest(canonical.as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit::prompt_request as req;

    #[test]
    fn prompt_holds_the_inputs_normalised() {
        let msgs = build_messages(&req());
        assert_eq!(msgs.len(), 2);
        assert_eq!(msgs[0].role, "system");
        for skill in Skill::ALL {
            assert!(msgs[0].content.contains(skill.as_str()), "{skill}");
        }
        let u = &msgs[1].content;
        assert!(
            u.contains("Instruction: Walk past the couch, and stop at the fridge."),
            "{u}"
        );
        assert!(u.contains("(oldest first): sofa\n"), "{u}");
        // nearest sighting only, nearest first
        assert!(
            u.contains("refrigerator (2.0 m, 57 deg right); kitchen cabinet (3.0 m, 29 deg left)"),
            "{u}"
        );
        assert!(!u.contains("exactly one subgoal"));
    }

    #[test]
    fn hash_ignores_ids_but_not_content() {
        let a = req();
        let mut b = req();
        b.robot = "r2".into();
        b.request_id = 99;
        b.step = 40;
        b.episode = "other".into();
        let h = |r: &PlanRequest| request_hash(&build_messages(r));
        assert_eq!(h(&a), h(&b));
        assert_eq!(h(&a).len(), 64);
        b.options.no_chain = true;
        assert_ne!(h(&a), h(&b));
        let mut c = req();
        c.history.push("sofa".into());
        assert_ne!(h(&a), h(&c));
    }

    #[test]
    fn the_map_names_waypoints_briefly_and_stays_within_its_budget() {
        use sfco_shared::msg::{Reached, Waypoint, WorldView};
        let wp = |id: &str, step: Option<u32>, labels: &[&str]| Waypoint {
            id: id.into(),
            position_m: [1.25, -0.5, 0.0],
            step,
            labels: labels.iter().map(|l| (*l).to_owned()).collect(),
            edges: vec![],
            scene: None,
        };
        let long = "0123456789abcdef0123456789abcdef";
        let mut b = wp("b", Some(1), &[]);
        // Known neighbours show as links; one that is not on the map does not.
        b.edges = vec![long.into(), "c".into(), "unknown".into()];
        let world = WorldView {
            visited: vec![wp(long, Some(0), &["Sofa"]), b],
            frontier: vec![wp("c", None, &["kitchen#fridge", "door"])],
            at: Some("b".into()),
            reached: vec![Reached {
                object: "sofa".into(),
                waypoint: long.into(),
                step: 1,
            }],
        };
        let text = map_section(&world);
        assert!(!text.contains(long), "ids are replaced by #n: {text}");
        assert!(text.contains("#1 (step 0, 1.2 -0.5): sofa"), "{text}");
        assert!(
            text.contains("#2 (step 1, 1.2 -0.5) -> #1 #3: nothing remembered"),
            "{text}"
        );
        assert!(
            text.contains("#3 (1.2 -0.5): kitchen fridge, doorway"),
            "{text}"
        );
        assert!(text.contains("The robot is at #2."), "{text}");
        assert!(
            text.contains("Subgoals reached: sofa at #1 (step 1)."),
            "{text}"
        );
        // In the user prompt only when the request carries a world.
        let mut r = req();
        assert!(!user_prompt(&r).contains("Map so far"));
        r.world = Some(world);
        assert!(user_prompt(&r).contains("Map so far"));

        // A world at its caps: the latest visits are kept, within the budget.
        let labels = ["refrigerator"; 12];
        let big = WorldView {
            visited: (0..64)
                .map(|i| wp(&format!("v{i}"), Some(i), &labels))
                .collect(),
            frontier: (0..64)
                .map(|i| wp(&format!("f{i}"), None, &labels))
                .collect(),
            at: Some("v63".into()),
            reached: vec![],
        };
        let text = map_section(&big);
        assert!(text.len() <= MAX_MAP_CHARS, "{} chars", text.len());
        assert!(text.contains("(step 63,"), "the latest visit is kept");
        assert!(!text.contains("(step 0,"), "the oldest visit went first");
        assert!(text.contains("The robot is at #"), "{text}");
    }

    #[test]
    fn the_map_shows_captions_ways_on_first_within_their_budget() {
        use sfco_shared::msg::{Waypoint, WorldView};
        const KITCHEN: &str = "a kitchen with a stove and a window over the sink, view";
        let wp = |id: &str, step: Option<u32>, scene: &str| Waypoint {
            id: id.into(),
            step,
            scene: Some(scene.into()),
            ..Waypoint::default()
        };
        let mut here = wp("here", Some(3), "a bedroom with a bed");
        // The way on from here is a far frontier waypoint.
        here.edges = vec!["f25".into()];
        let world = WorldView {
            visited: (0..3)
                .map(|i| wp(&format!("v{i}"), Some(i), "a hallway with a \"door\""))
                .chain([here])
                .collect(),
            frontier: (0..30)
                .map(|i| wp(&format!("f{i}"), None, &format!("{KITCHEN} {i:02}")))
                .collect(),
            at: Some("here".into()),
            reached: vec![],
        };
        let text = map_section(&world);
        assert!(text.len() <= MAX_MAP_CHARS, "{} chars", text.len());
        let shown: Vec<&str> = (text.lines())
            .filter_map(|l| {
                l.split_once("looks like \"")
                    .map(|(_, c)| c.trim_end_matches('"'))
            })
            .collect();
        let chars: usize = shown.iter().map(|c| c.len()).sum();
        assert!(
            chars <= MAX_MAP_SCENE_CHARS && chars > MAX_MAP_SCENE_CHARS - 40,
            "{chars}"
        );
        // The way on is captioned although it is far; so are the nearest frontier
        // waypoints, but not all thirty.
        assert!(shown.contains(&format!("{KITCHEN} 25").as_str()), "{text}");
        assert!(shown.contains(&format!("{KITCHEN} 00").as_str()), "{text}");
        assert!(!shown.contains(&format!("{KITCHEN} 22").as_str()), "{text}");
        // Quotes in a caption cannot close the prompt's own.
        let mut small = world.clone();
        small.frontier.clear();
        let text = map_section(&small);
        assert!(
            text.contains("looks like \"a hallway with a 'door'\""),
            "{text}"
        );
        // No caption, no mention.
        small.visited.iter_mut().for_each(|w| w.scene = None);
        assert!(!map_section(&small).contains("looks like"));
    }

    #[test]
    fn repair_carries_the_error() {
        let base = build_messages(&req());
        let err = ReplyError::EmptyChain;
        let msgs = repair_messages(&base, "{\"goal\": 1}", &err);
        assert_eq!(msgs.len(), 4);
        assert_eq!(msgs[2].role, "assistant");
        assert_eq!(msgs[2].content, "{\"goal\": 1}");
        assert!(msgs[3].content.contains(&err.to_string()));
    }

    #[test]
    fn a_prompt_is_fitted_into_a_token_budget_by_the_map_rules() {
        use crate::testkit::big_world_request;
        struct Chars;
        impl crate::TokenCounter for Chars {
            fn count_text(&self, text: &str) -> u32 {
                (text.len() / 4) as u32
            }
        }
        let r = big_world_request();
        let full = build_messages(&r);
        let full_tokens = crate::TokenCounter::count_messages(&Chars, &full);
        // Room enough: the full prompt, uncut.
        let f = fit_messages(&r, full_tokens, &Chars);
        assert!(!f.cut);
        assert_eq!(f.messages, full);
        assert_eq!(f.tokens, full_tokens);
        // 300 tokens less: the map is cut, the latest visit kept, the rest as it was.
        let f = fit_messages(&r, full_tokens - 300, &Chars);
        assert!(f.cut && f.tokens <= full_tokens - 300, "{f:?}");
        assert!(f.budget.map_chars < MAX_MAP_CHARS);
        let u = &f.messages[1].content;
        assert!(u.contains("(step 63,"), "{u}");
        assert!(u.starts_with("Instruction: "), "{u}");
        assert_eq!(f.messages[0], full[0]);
        // Nothing fits: the least prompt, still with its instruction.
        let f = fit_messages(&r, 10, &Chars);
        assert!(f.cut && f.tokens > 10);
        assert_eq!(f.budget.map_chars, 0);
        assert_eq!((f.budget.history, f.budget.perceived), (0, 0));
        assert!(f.messages[1].content.contains("Instruction: "));
    }
}
