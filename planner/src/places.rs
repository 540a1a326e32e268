//! Places in scene text: the room words of the lexicon (`[landmarks] rooms`, with their
//! synonyms as data: "restroom", "washroom" and "powder room" are all `bathroom`) found
//! in a caption such as "a hallway leading to a bathroom".
//!
//! The same table serves the rules planner (a room word in an instruction) and the edge
//! (a room word in what the robot's captioner says), so a place named in an instruction
//! and a place seen are the same label.

use crate::lexicon::Lexicon;
use sfco_shared::labels;
use std::borrow::Cow;
use std::collections::{BTreeMap, HashSet};
use std::sync::OnceLock;

/// Longest room phrase, words.
const MAX_WORDS: usize = 3;

/// Room words -> the room they name, normalised with [`labels::normalize`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Places {
    rooms: BTreeMap<String, String>,
    /// The first word of every phrase of singular words that names a room, itself or
    /// through a synonym: a caption's phrase starting with another word is not looked up.
    starts: HashSet<String>,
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
        let first = |phrase: &str| phrase.split(' ').next().unwrap_or_default().to_owned();
        let mut starts: HashSet<String> = rooms.keys().map(|k| first(k)).collect();
        for (phrase, canon) in labels::synonyms() {
            if rooms.contains_key(*canon) {
                starts.insert(first(phrase));
            }
        }
        Places { rooms, starts }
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
        self.rooms_in(&singulars(&words))
    }

    /// The rooms of a caption's words, given as their singulars.
    fn rooms_in(&self, singular: &[Cow<'_, str>]) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        let mut phrase = String::new();
        let mut i = 0;
        while i < singular.len() {
            if !self.starts.contains(singular[i].as_ref()) {
                i += 1;
                continue;
            }
            let hit = (1..=MAX_WORDS.min(singular.len() - i)).rev().find_map(|n| {
                join_into(&mut phrase, &singular[i..i + n]);
                let canon = labels::synonym(&phrase).unwrap_or(&phrase);
                self.room(canon).map(|r| (n, r))
            });
            match hit {
                Some((n, room)) => {
                    if !out.iter().any(|r| r == room) {
                        out.push(room.to_owned());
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
    let words = words(text);
    labels_of(&words, &singulars(&words))
}

/// The [`word_labels`] of a caption's `words`, whose singulars are `singular`.
fn labels_of(words: &[Cow<'_, str>], singular: &[Cow<'_, str>]) -> Vec<String> {
    let kept: Vec<&str> = (words.iter().zip(singular))
        .filter(|(w, _)| w.len() > 2 && !FUNCTION_WORDS.contains(&w.as_ref()))
        .map(|(_, s)| s.as_ref())
        .collect();
    let mut out: Vec<String> = Vec::new();
    let mut push = |phrase: &str| {
        let label = labels::synonym(phrase).unwrap_or(phrase);
        if !label.is_empty() && !out.iter().any(|l| l == label) {
            out.push(label.to_owned());
        }
    };
    let mut phrase = String::new();
    for pair in kept.windows(2) {
        join_into(&mut phrase, pair);
        push(&phrase);
    }
    for w in &kept {
        push(w);
    }
    out
}

/// Each word's singular, once: [`labels::normalize`] of a phrase of [`words`] is the
/// [`labels::synonym`] of their singulars joined by spaces, so a caption's phrases are
/// looked up without normalising each of them again.
fn singulars<'a>(words: &'a [Cow<'_, str>]) -> Vec<Cow<'a, str>> {
    words.iter().map(|w| labels::singular(w)).collect()
}

/// `words` joined by single spaces, into `out` (cleared first).
fn join_into<S: AsRef<str>>(out: &mut String, words: &[S]) {
    out.clear();
    for (k, w) in words.iter().enumerate() {
        if k > 0 {
            out.push(' ');
        }
        out.push_str(w.as_ref());
    }
}

/// The words a captioner joins its nouns with; never a landmark.
const FUNCTION_WORDS: &[&str] = &[
    "and", "are", "for", "from", "has", "into", "its", "next", "that", "the", "there", "this",
    "with", "filled", "sitting", "standing", "close", "view", "room",
];

/// Lower-case words of letters (and inner apostrophes dropped); a word that is already
/// so (most of a captioner's) is borrowed, not copied.
fn words(text: &str) -> Vec<Cow<'_, str>> {
    text.split(|c: char| !c.is_alphabetic() && c != '\'')
        .filter(|w| !w.is_empty())
        .filter_map(|w| {
            let word = if w.chars().all(char::is_lowercase) {
                Cow::Borrowed(w)
            } else {
                let mut word = String::with_capacity(w.len());
                for c in w.chars().filter(|c| *c != '\'') {
                    word.extend(c.to_lowercase());
                }
                Cow::Owned(word)
            };
            (!word.is_empty()).then_some(word)
        })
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

    /// `in_text` and `word_labels` as they were written first: every word copied, every
    /// phrase normalised on its own. The ones above must give the same labels.
    fn words_copied(text: &str) -> Vec<String> {
        text.split(|c: char| !c.is_alphabetic() && c != '\'')
            .map(|w| w.replace('\'', "").to_lowercase())
            .filter(|w| !w.is_empty())
            .collect()
    }

    fn in_text_by_normalize(p: &Places, text: &str) -> Vec<String> {
        let words = words_copied(text);
        let mut out: Vec<String> = Vec::new();
        let mut i = 0;
        while i < words.len() {
            let hit = (1..=MAX_WORDS.min(words.len() - i)).rev().find_map(|n| {
                let phrase = labels::normalize(&words[i..i + n].join(" "));
                p.room(&phrase).map(|r| (n, r.to_owned()))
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

    fn word_labels_by_normalize(text: &str) -> Vec<String> {
        let words: Vec<String> = words_copied(text)
            .into_iter()
            .filter(|w| w.len() > 2 && !FUNCTION_WORDS.contains(&w.as_str()))
            .collect();
        let mut out: Vec<String> = Vec::new();
        let phrases = (words.windows(2).map(|p| p.join(" "))).chain(words.iter().cloned());
        for label in phrases.map(|p| labels::normalize(&p)) {
            if !label.is_empty() && !out.contains(&label) {
                out.push(label);
            }
        }
        out
    }

    /// Words of captions: rooms and their synonyms (some of two or three words),
    /// plurals, irregular plurals, synonyms of objects, function words.
    const VOCABULARY: &[&str] = &[
        "a",
        "the",
        "with",
        "and",
        "room",
        "living",
        "dining",
        "powder",
        "rest",
        "restroom",
        "restrooms",
        "washroom",
        "bathroom",
        "bathrooms",
        "bedroom",
        "kitchen",
        "kitchens",
        "hallway",
        "hall",
        "hallways",
        "stairs",
        "staircase",
        "night",
        "stand",
        "stands",
        "couch",
        "couches",
        "sofa",
        "shelves",
        "knives",
        "people",
        "women",
        "glasses",
        "boxes",
        "chairs",
        "table",
        "tables",
        "laundry",
        "family",
        "closet",
        "walk",
        "in",
        "blue",
        "Kitchen",
        "LIVING",
        "ROOM",
        "men's",
        "it's",
        "bus",
        "glass",
        "tv",
    ];

    proptest::proptest! {
        #[test]
        fn phrases_of_singulars_read_as_normalised_phrases(
            picks in proptest::collection::vec(0..VOCABULARY.len(), 0..12),
            seps in proptest::collection::vec(0usize..4, 12),
        ) {
            let mut text = String::new();
            for (k, i) in picks.iter().enumerate() {
                text.push_str(VOCABULARY[*i]);
                text.push_str([" ", ", ", " - ", "  "][seps[k]]);
            }
            let p = Places::builtin();
            proptest::prop_assert_eq!(p.in_text(&text), in_text_by_normalize(p, &text), "{}", text);
            proptest::prop_assert_eq!(word_labels(&text), word_labels_by_normalize(&text), "{}", text);
        }
    }
}
