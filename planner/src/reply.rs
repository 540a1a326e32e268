//! Parsing and validation of a planner reply (pure).
//!
//! A reply is ONE JSON object (a surrounding ```json fence is tolerated):
//! `{"goal": str, "reasoning": str, "chain": [{"object": str, "skill": str,
//! "imagined": [str, ...]}]}`, as published in `planner/plan.schema.json` (a test checks
//! that the schema and the constants below agree). Every label goes through
//! [`normalize`]. Errors say exactly what is wrong, since they are sent back to the model
//! in the repair re-ask. Unknown extra fields are ignored.

use serde_json::{Map, Value};
use sfco_shared::labels::normalize;
use sfco_shared::msg::{ImaginedGraph, Plan, PlanOptions, Skill, Subgoal, Usage};
use thiserror::Error;

/// Most subgoals in a chain.
pub const MAX_CHAIN: usize = 16;
/// Longest object label (goal, subgoal object, imagined label), in characters.
pub const MAX_LABEL_CHARS: usize = 64;
/// Longest reasoning trace, in characters.
pub const MAX_REASONING_CHARS: usize = 4000;
/// Most imagined labels per subgoal.
pub const MAX_IMAGINED: usize = 16;
/// Largest reply accepted, in bytes.
pub const MAX_REPLY_BYTES: usize = 64 * 1024;
/// Longest route estimate a reply may give, metres.
pub const MAX_ROUTE_M: f64 = 1000.0;
/// The JSON Schema of a reply (`planner/plan.schema.json`), as sent to a model server
/// that holds its output to a schema.
pub const PLAN_SCHEMA: &str = include_str!("../plan.schema.json");
/// Fields every reply must have.
pub const REQUIRED_FIELDS: [&str; 3] = ["goal", "reasoning", "chain"];
/// Fields every subgoal must have.
pub const REQUIRED_SUBGOAL_FIELDS: [&str; 3] = ["object", "skill", "imagined"];

/// What is wrong with a reply.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ReplyError {
    #[error("the reply is {bytes} bytes long, more than the {max} allowed")]
    TooLarge { bytes: usize, max: usize },
    #[error("the reply is not JSON ({message})")]
    NotJson { message: String },
    #[error("the reply is JSON but not an object (it is {found})")]
    NotObject { found: &'static str },
    #[error("field `{field}` is missing")]
    MissingField { field: String },
    #[error("field `{field}` must be {expected}, not {found}")]
    WrongType {
        field: String,
        expected: &'static str,
        found: &'static str,
    },
    #[error("field `{field}`: {message}")]
    UnknownSkill { field: String, message: String },
    #[error(
        "field `{field}` names the waypoint {name:?}, which is not on the map (use a name #n \
         of the map in the request)"
    )]
    UnknownWaypoint { field: String, name: String },
    #[error("field `chain` is empty; it needs at least one subgoal")]
    EmptyChain,
    #[error("field `chain` has {len} subgoals, more than the {max} allowed")]
    ChainTooLong { len: usize, max: usize },
    #[error("field `{field}` is {chars} characters long, more than the {max} allowed")]
    TooLong {
        field: String,
        chars: usize,
        max: usize,
    },
    #[error("field `{field}` has {len} labels, more than the {max} allowed")]
    TooManyImagined {
        field: String,
        len: usize,
        max: usize,
    },
    #[error("field `{field}` ({raw:?}) is not an object label (it holds no letters)")]
    EmptyLabel { field: String, raw: String },
    #[error(
        "field `route_m` is {value}; a route estimate is a length in metres in (0, {MAX_ROUTE_M}]"
    )]
    BadRoute { value: String },
    #[error("field `reasoning` is empty")]
    EmptyReasoning,
    #[error(
        "the reply was cut off at max_tokens = {max_tokens} (finish_reason \"length\"); \
         answer with a shorter JSON object"
    )]
    Truncated { max_tokens: u32 },
    #[error(
        "field `{field}` names the object {object:?}, which is neither in the instruction \
         nor on the robot's map or in its view (use an object named there)"
    )]
    UngroundedObject { field: String, object: String },
}

impl ReplyError {
    /// Every [`ReplyError::kind`], for counters that show each kind from the start.
    pub const KINDS: [&'static str; 10] = [
        "not_json",
        "truncated",
        "missing_chain",
        "missing_field",
        "bad_field",
        "empty_chain",
        "unknown_skill",
        "unknown_object",
        "unknown_waypoint",
        "too_long",
    ];

    /// What kind of mistake this is, one of [`ReplyError::KINDS`] (a fixed label for
    /// counters; the message says the details).
    pub fn kind(&self) -> &'static str {
        match self {
            ReplyError::NotJson { .. } | ReplyError::NotObject { .. } => "not_json",
            ReplyError::Truncated { .. } => "truncated",
            ReplyError::MissingField { field } if field == "chain" => "missing_chain",
            ReplyError::MissingField { .. } => "missing_field",
            ReplyError::WrongType { .. }
            | ReplyError::EmptyLabel { .. }
            | ReplyError::BadRoute { .. }
            | ReplyError::EmptyReasoning => "bad_field",
            ReplyError::EmptyChain => "empty_chain",
            ReplyError::UnknownSkill { .. } => "unknown_skill",
            ReplyError::UngroundedObject { .. } => "unknown_object",
            ReplyError::UnknownWaypoint { .. } => "unknown_waypoint",
            ReplyError::TooLarge { .. }
            | ReplyError::TooLong { .. }
            | ReplyError::ChainTooLong { .. }
            | ReplyError::TooManyImagined { .. } => "too_long",
        }
    }
}

/// The planner-independent part of a [`Plan`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlanBody {
    pub goal: String,
    pub reasoning: String,
    pub chain: Vec<Subgoal>,
    /// The expected length of the whole route, metres ([`Plan::route_m`]).
    pub route_m: Option<f32>,
}

impl PlanBody {
    pub fn into_plan(self, usage: Usage, planner: impl Into<String>) -> Plan {
        Plan {
            goal: self.goal,
            reasoning: self.reasoning,
            chain: self.chain,
            route_m: self.route_m,
            usage,
            planner: planner.into(),
        }
    }
}

fn type_name(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// Removes a surrounding Markdown code fence (```json ... ``` or ``` ... ```).
pub fn strip_fence(raw: &str) -> &str {
    let t = raw.trim();
    let Some(rest) = t.strip_prefix("```") else {
        return t;
    };
    // Drop the info string (`json`) up to the end of the first line.
    let body = match rest.find('\n') {
        Some(i) => &rest[i + 1..],
        None => rest.trim_start_matches(|c: char| c.is_ascii_alphabetic()),
    };
    body.trim_end().strip_suffix("```").unwrap_or(body).trim()
}

/// The JSON object of a reply: the reply without its fence when that is JSON, else the
/// first balanced `{...}` in it (a model that was not held to JSON wraps the object in
/// prose), else the reply without its fence (which then fails to parse, saying why).
pub fn json_text(raw: &str) -> &str {
    let text = strip_fence(raw);
    if text.starts_with('{') && serde_json::from_str::<serde::de::IgnoredAny>(text).is_ok() {
        return text;
    }
    let Some(start) = text.find('{') else {
        return text;
    };
    let (mut depth, mut in_string, mut escaped) = (0usize, false, false);
    for (i, c) in text[start..].char_indices() {
        if in_string {
            match c {
                _ if escaped => escaped = false,
                '\\' => escaped = true,
                '"' => in_string = false,
                _ => {}
            }
            continue;
        }
        match c {
            '"' => in_string = true,
            '{' => depth += 1,
            '}' => {
                depth -= 1;
                if depth == 0 {
                    return &text[start..start + i + 1];
                }
            }
            _ => {}
        }
    }
    text
}

fn field<'v>(obj: &'v Map<String, Value>, path: &str, name: &str) -> Result<&'v Value, ReplyError> {
    obj.get(name).ok_or_else(|| ReplyError::MissingField {
        field: format!("{path}{name}"),
    })
}

fn string<'v>(v: &'v Value, field: &str) -> Result<&'v str, ReplyError> {
    v.as_str().ok_or_else(|| ReplyError::WrongType {
        field: field.to_owned(),
        expected: "a string",
        found: type_name(v),
    })
}

/// Checks the length of a raw label and normalises it.
fn label(v: &Value, field: &str) -> Result<String, ReplyError> {
    let raw = string(v, field)?;
    let chars = raw.chars().count();
    if chars > MAX_LABEL_CHARS {
        return Err(ReplyError::TooLong {
            field: field.to_owned(),
            chars,
            max: MAX_LABEL_CHARS,
        });
    }
    let norm = normalize(raw);
    if norm.is_empty() {
        return Err(ReplyError::EmptyLabel {
            field: field.to_owned(),
            raw: raw.to_owned(),
        });
    }
    Ok(norm)
}

/// The imagined graph of a subgoal: the object as node 0, then the imagined labels (in
/// order, without duplicates), with "near" edges from node 0 to every other node.
pub fn star_graph(object: &str, imagined: impl IntoIterator<Item = String>) -> ImaginedGraph {
    let mut nodes = vec![object.to_owned()];
    for l in imagined {
        if !nodes.contains(&l) {
            nodes.push(l);
        }
    }
    let edges = (1..nodes.len())
        .filter_map(|i| u16::try_from(i).ok().map(|i| [0, i]))
        .collect();
    ImaginedGraph { nodes, edges }
}

/// [`parse_reply`] for a request: also turns every `return` subgoal's waypoint name
/// (`#3`, as the request's map names them, or a waypoint id) into the waypoint's id.
pub fn parse_reply_for(
    raw: &str,
    req: &sfco_shared::msg::PlanRequest,
) -> Result<PlanBody, ReplyError> {
    let mut body = parse_reply(raw, req.options)?;
    resolve_waypoints(&mut body, req.world.as_ref())?;
    Ok(body)
}

/// Turns the waypoint names of `return` subgoals into ids of `world`
/// ([`crate::waypoints::waypoint_names`]); a name not on the map is an error.
pub fn resolve_waypoints(
    body: &mut PlanBody,
    world: Option<&sfco_shared::msg::WorldView>,
) -> Result<(), ReplyError> {
    let names = world
        .map(crate::waypoints::waypoint_names)
        .unwrap_or_default();
    for (i, sg) in body.chain.iter_mut().enumerate() {
        if sg.skill != Skill::Return {
            continue;
        }
        let name = sg.object.trim();
        let by_alias = name
            .strip_prefix('#')
            .and_then(|k| k.parse::<usize>().ok())
            .and_then(|k| k.checked_sub(1))
            .and_then(|k| names.get(k));
        let id = match by_alias {
            Some(id) => (*id).to_owned(),
            None if names.contains(&name) => name.to_owned(),
            None => {
                return Err(ReplyError::UnknownWaypoint {
                    field: format!("chain[{i}].object"),
                    name: name.to_owned(),
                })
            }
        };
        sg.imagined = star_graph(&id, Vec::new());
        sg.object = id;
    }
    Ok(())
}

/// Checks that every subgoal object a model chose is named in the request: in the
/// instruction, the subgoals reached, the objects seen, or the map (labels and captions).
/// An object is named there when its label is, or when each of its words is (a
/// "kitchen table" for "the table in the kitchen"). Waypoint returns and `stop_here`
/// name no object; imagined labels are imagined and not checked.
pub fn check_grounded(
    body: &PlanBody,
    req: &sfco_shared::msg::PlanRequest,
) -> Result<(), ReplyError> {
    let mut phrases = std::collections::HashSet::new();
    let mut words = std::collections::HashSet::new();
    let mut add_text = |text: &str| {
        let tokens: Vec<String> = text
            .split(|c: char| !c.is_alphabetic())
            .filter(|w| !w.is_empty())
            .map(str::to_lowercase)
            .collect();
        for n in 1..=3 {
            for gram in tokens.windows(n) {
                let label = normalize(&gram.join(" "));
                if n == 1 {
                    words.insert(sfco_shared::labels::singular(&gram[0]).into_owned());
                    words.extend(label.split_whitespace().map(str::to_owned));
                }
                phrases.insert(label);
            }
        }
    };
    add_text(&req.instruction);
    for label in req
        .history
        .iter()
        .chain(req.perceived.iter().map(|o| &o.label))
    {
        add_text(label);
    }
    if let Some(world) = &req.world {
        for w in world.visited.iter().chain(&world.frontier) {
            for label in &w.labels {
                add_text(label);
            }
            if let Some(scene) = &w.scene {
                add_text(scene);
            }
        }
        for r in &world.reached {
            add_text(&r.object);
        }
    }
    for (i, sg) in body.chain.iter().enumerate() {
        if matches!(sg.skill, Skill::Return | Skill::StopHere) {
            continue;
        }
        let named =
            phrases.contains(&sg.object) || sg.object.split_whitespace().all(|w| words.contains(w));
        if !named {
            return Err(ReplyError::UngroundedObject {
                field: format!("chain[{i}].object"),
                object: sg.object.clone(),
            });
        }
    }
    Ok(())
}

/// Parses and validates a reply, then applies the options: `no_chain` keeps only the
/// first subgoal, `no_object_skill` sets every skill to `approach`.
pub fn parse_reply(raw: &str, options: PlanOptions) -> Result<PlanBody, ReplyError> {
    if raw.len() > MAX_REPLY_BYTES {
        return Err(ReplyError::TooLarge {
            bytes: raw.len(),
            max: MAX_REPLY_BYTES,
        });
    }
    let text = json_text(raw);
    let value: Value = serde_json::from_str(text).map_err(|e| ReplyError::NotJson {
        message: e.to_string(),
    })?;
    let Value::Object(obj) = &value else {
        return Err(ReplyError::NotObject {
            found: type_name(&value),
        });
    };
    let goal = label(field(obj, "", "goal")?, "goal")?;
    let reasoning = string(field(obj, "", "reasoning")?, "reasoning")?.trim();
    let chars = reasoning.chars().count();
    if chars > MAX_REASONING_CHARS {
        return Err(ReplyError::TooLong {
            field: "reasoning".into(),
            chars,
            max: MAX_REASONING_CHARS,
        });
    }
    if reasoning.is_empty() {
        return Err(ReplyError::EmptyReasoning);
    }
    let chain_v = field(obj, "", "chain")?;
    let Value::Array(items) = chain_v else {
        return Err(ReplyError::WrongType {
            field: "chain".into(),
            expected: "an array",
            found: type_name(chain_v),
        });
    };
    if items.is_empty() {
        return Err(ReplyError::EmptyChain);
    }
    if items.len() > MAX_CHAIN {
        return Err(ReplyError::ChainTooLong {
            len: items.len(),
            max: MAX_CHAIN,
        });
    }
    let mut chain = Vec::with_capacity(items.len());
    for (i, item) in items.iter().enumerate() {
        let path = format!("chain[{i}]");
        let Value::Object(sg) = item else {
            return Err(ReplyError::WrongType {
                field: path,
                expected: "an object",
                found: type_name(item),
            });
        };
        let prefix = format!("{path}.");
        let skill_field = format!("{path}.skill");
        let skill_raw = string(field(sg, &prefix, "skill")?, &skill_field)?;
        let skill = skill_raw
            .parse::<Skill>()
            .map_err(|e| ReplyError::UnknownSkill {
                field: skill_field.clone(),
                message: e.to_string(),
            })?;
        let object_v = field(sg, &prefix, "object")?;
        let object_field = format!("{path}.object");
        let object = match skill {
            // A waypoint's map name (`#3`) or id: kept as written, resolved against the
            // request's world by `resolve_waypoints`.
            Skill::Return => {
                let raw = string(object_v, &object_field)?.trim();
                let chars = raw.chars().count();
                if chars == 0 || chars > MAX_LABEL_CHARS {
                    return Err(ReplyError::UnknownWaypoint {
                        field: object_field,
                        name: raw.chars().take(MAX_LABEL_CHARS).collect(),
                    });
                }
                raw.to_owned()
            }
            // Nothing is looked for; the object only describes where the robot is.
            Skill::StopHere => label(object_v, &object_field).unwrap_or_else(|_| "here".into()),
            _ => label(object_v, &object_field)?,
        };
        let imagined_field = format!("{path}.imagined");
        let imagined_v = field(sg, &prefix, "imagined")?;
        let Value::Array(labels) = imagined_v else {
            return Err(ReplyError::WrongType {
                field: imagined_field,
                expected: "an array of strings",
                found: type_name(imagined_v),
            });
        };
        if labels.len() > MAX_IMAGINED {
            return Err(ReplyError::TooManyImagined {
                field: imagined_field,
                len: labels.len(),
                max: MAX_IMAGINED,
            });
        }
        let imagined = labels
            .iter()
            .enumerate()
            .map(|(j, l)| label(l, &format!("{imagined_field}[{j}]")))
            .collect::<Result<Vec<_>, _>>()?;
        chain.push(Subgoal {
            imagined: star_graph(&object, imagined),
            object,
            skill,
        });
    }
    if options.no_chain {
        chain.truncate(1);
    }
    if options.no_object_skill {
        for sg in chain
            .iter_mut()
            .filter(|sg| !matches!(sg.skill, Skill::Return | Skill::StopHere))
        {
            sg.skill = Skill::Approach;
        }
    }
    let route_m = match obj.get("route_m") {
        None | Some(Value::Null) => None,
        Some(Value::Number(n)) => {
            let value = n.as_f64().unwrap_or(f64::NAN);
            // Checked as kept: a tiny length is 0 as an f32.
            let metres = value as f32;
            if !(metres > 0.0 && value <= MAX_ROUTE_M) {
                return Err(ReplyError::BadRoute {
                    value: n.to_string(),
                });
            }
            Some(metres)
        }
        Some(other) => {
            return Err(ReplyError::WrongType {
                field: "route_m".into(),
                expected: "a number of metres",
                found: type_name(other),
            })
        }
    };
    Ok(PlanBody {
        goal,
        reasoning: reasoning.to_owned(),
        chain,
        route_m,
    })
}

/// The JSON reply a plan corresponds to (what a model would have answered); parsing it
/// with [`parse_reply`] gives the plan back.
pub fn render_reply(plan: &Plan) -> String {
    let chain: Vec<Value> = plan
        .chain
        .iter()
        .map(|sg| {
            let nodes = &sg.imagined.nodes;
            let rest = match nodes.first() {
                Some(first) if *first == sg.object => &nodes[1..],
                _ => &nodes[..],
            };
            serde_json::json!({
                "object": sg.object,
                "skill": sg.skill.as_str(),
                "imagined": rest,
            })
        })
        .collect();
    let mut reply = serde_json::json!({
        "goal": plan.goal,
        "reasoning": plan.reasoning,
        "chain": chain,
    });
    if let (Some(m), Value::Object(o)) = (plan.route_m, &mut reply) {
        // The shortest decimal that reads back as the same f32.
        if let Ok(v) = serde_json::from_str::<Value>(&m.to_string()) {
            o.insert("route_m".into(), v);
        }
    }
    reply.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{"goal": "Fridge", "reasoning": "Pass the couch, then stop at the fridge.",
        "chain": [{"object": "couches", "skill": "forward", "imagined": ["tv", "Pillows", "tv"]},
                  {"object": "fridge", "skill": "stop", "imagined": []}]}"#;

    fn err(raw: &str) -> ReplyError {
        parse_reply(raw, PlanOptions::default()).unwrap_err()
    }

    #[test]
    fn a_route_estimate_is_optional_and_must_be_a_length() {
        let with =
            |v: &str| GOOD.replacen("{\"goal\"", &format!("{{\"route_m\": {v}, \"goal\""), 1);
        assert_eq!(
            parse_reply(GOOD, PlanOptions::default()).unwrap().route_m,
            None
        );
        let p = parse_reply(&with("12.5"), PlanOptions::default()).unwrap();
        assert_eq!(p.route_m, Some(12.5));
        assert_eq!(
            parse_reply(&with("null"), PlanOptions::default())
                .unwrap()
                .route_m,
            None
        );
        // What a plan carries reads back the same from its reply.
        let mut plan = p.into_plan(Default::default(), "x");
        for m in [12.34f32, 0.04, 987.6] {
            plan.route_m = Some(m);
            let back = parse_reply(&render_reply(&plan), PlanOptions::default()).unwrap();
            assert_eq!(back.route_m, Some(m));
        }
        for bad in ["0", "-3", "1e9", "1e-50"] {
            assert!(
                matches!(err(&with(bad)), ReplyError::BadRoute { .. }),
                "{bad}"
            );
        }
        assert!(matches!(
            err(&with("\"far\"")),
            ReplyError::WrongType { .. }
        ));
    }

    #[test]
    fn parses_and_normalises() {
        let p = parse_reply(GOOD, PlanOptions::default()).unwrap();
        assert_eq!(p.goal, "refrigerator");
        assert_eq!(p.chain.len(), 2);
        assert_eq!(p.chain[0].object, "sofa");
        assert_eq!(p.chain[0].skill, Skill::Forward);
        assert_eq!(p.chain[0].imagined.nodes, ["sofa", "tv", "pillow"]);
        assert_eq!(p.chain[0].imagined.edges, [[0, 1], [0, 2]]);
        assert_eq!(p.chain[1].imagined.nodes, ["refrigerator"]);
        assert!(p.chain[1].imagined.edges.is_empty());
    }

    #[test]
    fn tolerates_a_fence() {
        let fenced = format!("```json\n{GOOD}\n```");
        assert_eq!(
            parse_reply(&fenced, PlanOptions::default()).unwrap(),
            parse_reply(GOOD, PlanOptions::default()).unwrap()
        );
        let bare = format!("```\n{GOOD}```");
        assert!(parse_reply(&bare, PlanOptions::default()).is_ok());
    }

    #[test]
    fn return_subgoals_name_waypoints_of_the_map() {
        use sfco_shared::msg::{Waypoint, WorldView};
        let wp = |id: &str| Waypoint {
            id: id.into(),
            ..Waypoint::default()
        };
        let world = WorldView {
            visited: vec![wp("start0"), wp("hall1")],
            frontier: vec![wp("door2")],
            at: Some("hall1".into()),
            reached: vec![],
        };
        let reply = |object: &str| {
            format!(
                r#"{{"goal": "bed", "reasoning": "wrong way", "chain": [
                    {{"object": "{object}", "skill": "return", "imagined": ["x"]}},
                    {{"object": "here", "skill": "stop_here", "imagined": []}}]}}"#
            )
        };
        let mut req = crate::testkit::prompt_request();
        req.world = Some(world);
        let p = parse_reply_for(&reply("#2"), &req).unwrap();
        assert_eq!(
            (p.chain[0].skill, p.chain[0].object.as_str()),
            (Skill::Return, "hall1")
        );
        assert_eq!(p.chain[0].imagined.nodes, ["hall1"]);
        assert_eq!(p.chain[1].skill, Skill::StopHere);
        // An id of the map is accepted as it is; names off the map are errors.
        assert_eq!(
            parse_reply_for(&reply("door2"), &req).unwrap().chain[0].object,
            "door2"
        );
        for bad in ["#4", "#0", "kitchen", "#x"] {
            let e = parse_reply_for(&reply(bad), &req).unwrap_err();
            assert!(
                matches!(e, ReplyError::UnknownWaypoint { .. }) && e.to_string().contains("#n"),
                "{bad}: {e}"
            );
        }
        // Without a world there is nothing to return to.
        req.world = None;
        assert!(parse_reply_for(&reply("#1"), &req).is_err());
        // no-object-skill leaves return and stop_here alone.
        let opts = PlanOptions {
            no_object_skill: true,
            ..PlanOptions::default()
        };
        let p = parse_reply(&reply("#1"), opts).unwrap();
        assert_eq!(p.chain[0].skill, Skill::Return);
        assert_eq!(p.chain[1].skill, Skill::StopHere);
    }

    #[test]
    fn options_are_honoured() {
        let p = parse_reply(
            GOOD,
            PlanOptions {
                no_chain: true,
                no_object_skill: false,
                no_world: false,
                places: false,
            },
        )
        .unwrap();
        assert_eq!(p.chain.len(), 1);
        assert_eq!(p.chain[0].skill, Skill::Forward);
        let p = parse_reply(
            GOOD,
            PlanOptions {
                no_chain: false,
                no_object_skill: true,
                no_world: false,
                places: false,
            },
        )
        .unwrap();
        assert_eq!(p.chain.len(), 2);
        assert!(p.chain.iter().all(|s| s.skill == Skill::Approach));
    }

    #[test]
    fn rejects_with_precise_errors() {
        assert!(matches!(
            err("stop at the fridge"),
            ReplyError::NotJson { .. }
        ));
        assert_eq!(err("[1, 2]"), ReplyError::NotObject { found: "an array" });
        assert_eq!(
            err(r#"{"goal": "x", "reasoning": "r"}"#).to_string(),
            "field `chain` is missing"
        );
        assert_eq!(
            err(r#"{"goal": "x", "reasoning": "r", "chain": []}"#),
            ReplyError::EmptyChain
        );
        let e = err(
            r#"{"goal": "x", "reasoning": "r", "chain": [{"object": "sofa", "skill": "fly", "imagined": []}]}"#,
        );
        let s = e.to_string();
        assert!(
            s.contains("chain[0].skill") && s.contains("\"fly\"") && s.contains("turn_left"),
            "{s}"
        );
        let e = err(
            r#"{"goal": "x", "reasoning": "r", "chain": [{"object": "sofa", "imagined": []}]}"#,
        );
        assert_eq!(e.to_string(), "field `chain[0].skill` is missing");
        let e = err(
            r#"{"goal": "x", "reasoning": "r", "chain": [{"object": 3, "skill": "stop", "imagined": []}]}"#,
        );
        assert_eq!(
            e.to_string(),
            "field `chain[0].object` must be a string, not a number"
        );
        let e = err(
            r#"{"goal": "4 2", "reasoning": "r", "chain": [{"object": "a", "skill": "stop", "imagined": []}]}"#,
        );
        assert!(matches!(e, ReplyError::EmptyLabel { .. }), "{e}");
        let e = err(
            r#"{"goal": "x", "reasoning": "  ", "chain": [{"object": "a", "skill": "stop", "imagined": []}]}"#,
        );
        assert_eq!(e, ReplyError::EmptyReasoning);
        let long = "a".repeat(65);
        let e = err(&format!(
            r#"{{"goal": "{long}", "reasoning": "r", "chain": []}}"#
        ));
        assert_eq!(
            e.to_string(),
            "field `goal` is 65 characters long, more than the 64 allowed"
        );
        let reasoning = "r".repeat(4001);
        let e = err(&format!(
            r#"{{"goal": "x", "reasoning": "{reasoning}", "chain": []}}"#
        ));
        assert!(matches!(e, ReplyError::TooLong { max: 4000, .. }));
        let sg = r#"{"object": "a", "skill": "stop", "imagined": []}"#;
        let chain = vec![sg; 17].join(",");
        let e = err(&format!(
            r#"{{"goal": "x", "reasoning": "r", "chain": [{chain}]}}"#
        ));
        assert_eq!(e, ReplyError::ChainTooLong { len: 17, max: 16 });
        let labels = vec!["\"tv\""; 17].join(",");
        let e = err(&format!(
            r#"{{"goal": "x", "reasoning": "r", "chain": [{{"object": "a", "skill": "stop", "imagined": [{labels}]}}]}}"#
        ));
        assert!(matches!(e, ReplyError::TooManyImagined { len: 17, .. }));
        let e = err(
            r#"{"goal": "x", "reasoning": "r", "chain": [{"object": "a", "skill": "stop", "imagined": ["ok", "42"]}]}"#,
        );
        assert!(e.to_string().contains("chain[0].imagined[1]"), "{e}");
        let huge = format!("\"{}\"", "x".repeat(MAX_REPLY_BYTES));
        assert!(matches!(err(&huge), ReplyError::TooLarge { .. }));
    }

    #[test]
    fn render_then_parse_is_identity() {
        let p = parse_reply(GOOD, PlanOptions::default())
            .unwrap()
            .into_plan(Usage::default(), "x");
        let again = parse_reply(&render_reply(&p), PlanOptions::default())
            .unwrap()
            .into_plan(Usage::default(), "x");
        assert_eq!(p, again);
    }

    #[test]
    fn json_is_found_in_prose_and_fences() {
        let prose = format!("Here is the plan:\n{GOOD}\nHope it helps {{:}}");
        assert_eq!(json_text(&prose), GOOD);
        assert!(parse_reply(&prose, PlanOptions::default()).is_ok());
        // Braces inside strings do not end the object.
        let tricky = r#"ok {"goal": "a}b", "x": "\"}"} tail"#;
        assert_eq!(json_text(tricky), r#"{"goal": "a}b", "x": "\"}"}"#);
        assert_eq!(json_text(&format!("```json\n{GOOD}\n```")), GOOD);
        // A cut-off object stays not JSON, and so does prose without an object.
        let cut = &GOOD[..40];
        assert_eq!(json_text(cut), cut);
        assert_eq!(err(cut).kind(), "not_json");
        assert_eq!(err("Sure! Walk to the couch.").kind(), "not_json");
    }

    #[test]
    fn every_mistake_has_a_kind() {
        let kind = |raw: &str| err(raw).kind();
        assert_eq!(kind(r#"{"goal": "a", "reasoning": "r"}"#), "missing_chain");
        assert_eq!(kind(r#"{"goal": "a", "chain": []}"#), "missing_field");
        assert_eq!(
            kind(r#"{"goal": "a", "reasoning": "r", "chain": []}"#),
            "empty_chain"
        );
        assert_eq!(
            kind(
                r#"{"goal": "a", "reasoning": "r", "chain": [{"object": "a", "skill": "to_walk_through_the_room", "imagined": []}]}"#
            ),
            "unknown_skill"
        );
        let long = "g".repeat(66);
        assert_eq!(
            kind(&format!(
                r#"{{"goal": "{long}", "reasoning": "r", "chain": []}}"#
            )),
            "too_long"
        );
        assert_eq!(
            kind(r#"{"goal": 3, "reasoning": "r", "chain": []}"#),
            "bad_field"
        );
        assert_eq!(kind("[1, 2]"), "not_json");
        assert_eq!(ReplyError::Truncated { max_tokens: 9 }.kind(), "truncated");
        let kinds = [
            ReplyError::Truncated { max_tokens: 9 },
            ReplyError::UngroundedObject {
                field: "f".into(),
                object: "o".into(),
            },
            ReplyError::UnknownWaypoint {
                field: "f".into(),
                name: "#9".into(),
            },
            ReplyError::EmptyChain,
        ];
        for e in kinds {
            assert!(ReplyError::KINDS.contains(&e.kind()), "{e}");
        }
    }

    #[test]
    fn subgoal_objects_must_be_named_in_the_request() {
        use sfco_shared::msg::{Trigger, Waypoint, WorldView};
        let mut req = sfco_shared::msg::PlanRequest {
            robot: "r".into(),
            episode: "e".into(),
            request_id: 1,
            step: 0,
            trigger: Trigger::Initial,
            instruction: "Walk past the couches and stop at the table in the kitchen.".into(),
            history: vec![],
            perceived: vec![],
            options: PlanOptions::default(),
            world: None,
        };
        let body = |object: &str, skill: &str| {
            parse_reply(
                &format!(r#"{{"goal": "table", "reasoning": "r", "chain": [{{"object": "couch", "skill": "forward", "imagined": ["unicorn"]}}, {{"object": "{object}", "skill": "{skill}", "imagined": []}}]}}"#),
                PlanOptions::default(),
            )
            .unwrap()
        };
        // A synonym (couches -> sofa), a phrase of the instruction's words, stop_here.
        assert_eq!(check_grounded(&body("table", "stop"), &req), Ok(()));
        assert_eq!(check_grounded(&body("kitchen table", "stop"), &req), Ok(()));
        assert_eq!(check_grounded(&body("anything", "stop_here"), &req), Ok(()));
        let e = check_grounded(&body("bathtub", "stop"), &req).unwrap_err();
        assert_eq!(
            e,
            ReplyError::UngroundedObject {
                field: "chain[1].object".into(),
                object: "bathtub".into()
            }
        );
        assert_eq!(e.kind(), "unknown_object");
        // On the map (a label or a caption) or in view: named.
        req.world = Some(WorldView {
            visited: vec![Waypoint {
                id: "w1".into(),
                labels: vec!["lamp".into()],
                scene: Some("a bathroom with a bathtub".into()),
                ..Waypoint::default()
            }],
            ..WorldView::default()
        });
        assert_eq!(check_grounded(&body("bathtub", "stop"), &req), Ok(()));
        assert_eq!(check_grounded(&body("lamp", "approach"), &req), Ok(()));
        assert!(check_grounded(&body("piano", "approach"), &req).is_err());
        req.perceived.push(sfco_shared::msg::SeenObject {
            label: "piano".into(),
            dist_m: 1.0,
            bearing_rad: 0.0,
        });
        assert_eq!(check_grounded(&body("piano", "approach"), &req), Ok(()));
    }
}
