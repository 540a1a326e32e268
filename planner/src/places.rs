//! Places in scene text: the room words of the lexicon (`[landmarks] rooms`, with their
//! synonyms as data: "restroom", "washroom" and "powder room" are all `bathroom`) found
//! in a caption such as "a hallway leading to a bathroom".
//!
//! The same table serves the rules planner (a room word in an instruction) and the edge
//! (a room word in what the robot's captioner says), so a place named in an instruction
//! and a place seen are the same label.

use crate::lexicon::Lexicon;
use sfco_shared::labels;
use std::collections::BTreeMap;
use std::sync::OnceLock;

/// Longest room phrase, words.
const MAX_WORDS: usize = 3;

/// Room words -> the room they name, normalised with [`labels::normalize`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Places {
    rooms: BTreeMap<String, String>,
}

impl Places {
    /// The rooms of `lex`; the first of two words that normalise alike wins, as in the
    /// planner.
    pub fn new(lex: &Lexicon) -> Places {
        let mut rooms = BTreeMap::new();
        for (word, room) in &lex.landmarks.rooms {
            rooms
                .entry(labels::normalize(word))
                .or_insert_with(|| room.clone());
        }
        Places { rooms }
    }

    /// The places of the shipped lexicon ([`Lexicon::builtin`]), built once.
    pub fn builtin() -> &'static Places {
        static PLACES: OnceLock<Places> = OnceLock::new();
        PLACES.get_or_init(|| Places::new(Lexicon::builtin()))
    }

    /// The room a normalised phrase names, if any.
    pub fn room(&self, phrase: &str) -> Option<&str> {
        self.rooms.get(phrase).map(String::as_str)
    }

    /// The rooms named in `text`, in order of first mention, each once: at each word the
    /// longest phrase of up to three words that names a room ("living room" before
    /// "room"; "dining room" is not also "room").
    pub fn in_text(&self, text: &str) -> Vec<String> {
        let words = words(text);
        let mut out: Vec<String> = Vec::new();
        let mut i = 0;
        while i < words.len() {
            let hit = (1..=MAX_WORDS.min(words.len() - i)).rev().find_map(|n| {
                let phrase = labels::normalize(&words[i..i + n].join(" "));
                self.room(&phrase).map(|r| (n, r.to_owned()))
            });
            match hit {
                Some((n, room)) => {
                    if !out.contains(&room) {
                        out.push(room);
                    }
                    i += n;
                }
                None => i += 1,
            }
        }
        out
    }
}

/// What a caption names, as labels the navigator can match against a landmark: its
/// rooms, then its [`word_labels`].
pub fn scene_labels(places: &Places, text: &str) -> Vec<String> {
    let mut out = places.in_text(text);
    for label in word_labels(text) {
        if !out.contains(&label) {
            out.push(label);
        }
    }
    out
}

/// Each word of a caption and each pair of adjacent words, normalised (so "a blue couch"
/// gives `sofa` and "night stand" gives `nightstand`), each once. Words of one or two
/// letters and the caption's function words are left out.
pub fn word_labels(text: &str) -> Vec<String> {
    let words: Vec<String> = words(text)
        .into_iter()
        .filter(|w| w.len() > 2 && !FUNCTION_WORDS.contains(&w.as_str()))
        .collect();
    let mut out: Vec<String> = Vec::new();
    let mut push = |label: String| {
        if !label.is_empty() && !out.contains(&label) {
            out.push(label);
        }
    };
    for pair in words.windows(2) {
        push(labels::normalize(&pair.join(" ")));
    }
    for w in &words {
        push(labels::normalize(w));
    }
    out
}

/// The words a captioner joins its nouns with; never a landmark.
const FUNCTION_WORDS: &[&str] = &[
    "and", "are", "for", "from", "has", "into", "its", "next", "that", "the", "there", "this",
    "with", "filled", "sitting", "standing", "close", "view", "room",
];

/// Lower-case words of letters (and inner apostrophes dropped).
fn words(text: &str) -> Vec<String> {
    text.split(|c: char| !c.is_alphabetic() && c != '\'')
        .map(|w| w.replace('\'', "").to_lowercase())
        .filter(|w| !w.is_empty())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn places() -> Places {
        Places::new(Lexicon::builtin())
    }

    #[test]
    fn rooms_are_found_with_their_synonyms_longest_first() {
        let p = places();
        assert_eq!(
            p.in_text("a hallway leading to a bathroom"),
            ["hallway", "bathroom"]
        );
        assert_eq!(p.in_text("A RESTROOM with a sink"), ["bathroom"]);
        assert_eq!(
            p.in_text("a living room filled with furniture"),
            ["living room"]
        );
        assert_eq!(p.in_text("a powder room and a washroom"), ["bathroom"]);
        assert_eq!(p.in_text("a dining room table"), ["dining room"]);
        assert!(p.in_text("a white wall with a picture").is_empty());
        assert!(p.in_text("").is_empty());
    }

    #[test]
    fn scene_labels_are_rooms_then_normalised_words() {
        let p = places();
        let l = scene_labels(&p, "a bedroom with a blue couch and a night stand");
        assert_eq!(l[0], "bedroom");
        for want in ["sofa", "nightstand", "blue"] {
            assert!(l.iter().any(|x| x == want), "{want} in {l:?}");
        }
        for not in ["with", "and", "a", "room"] {
            assert!(!l.iter().any(|x| x == not), "{not} not in {l:?}");
        }
    }
}
