//! The rules planner's words, as data: `planner/lexicon.toml`, embedded at build time.
//!
//! Every word list the rules planner and the statistics builder read is one field here;
//! the TOML file documents what each list does. [`Lexicon::builtin`] is the shipped
//! table; [`Lexicon::from_toml`] reads another (a different language, a different
//! building vocabulary) with the same shape.

use serde::Deserialize;
use std::collections::BTreeSet;
use std::sync::OnceLock;
use thiserror::Error;

/// The shipped lexicon's text.
pub const BUILTIN_TOML: &str = include_str!("../lexicon.toml");

/// A lexicon that cannot be used.
#[derive(Debug, Error)]
pub enum LexiconError {
    #[error("lexicon: {0}")]
    Parse(#[from] toml::de::Error),
    #[error("lexicon: {list} lists {word:?}, which is not lower-case words")]
    BadWord { list: &'static str, word: String },
}

/// A set of lower-case words.
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(from = "Vec<String>")]
pub struct Words(BTreeSet<String>);

impl From<Vec<String>> for Words {
    fn from(v: Vec<String>) -> Self {
        Words(v.into_iter().collect())
    }
}

impl Words {
    /// True when `w` is one of the words (`contains(&"left")`, `contains(&w.as_str())`).
    pub fn contains<S: AsRef<str> + ?Sized>(&self, w: &S) -> bool {
        self.0.contains(w.as_ref())
    }

    pub fn iter(&self) -> impl Iterator<Item = &str> {
        self.0.iter().map(String::as_str)
    }

    pub fn len(&self) -> usize {
        self.0.len()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Landmarks {
    pub not_landmarks: Words,
    /// `(phrase, vocabulary label)`, in file order.
    pub phrases: Vec<(String, String)>,
    /// `(room word, room table key)`, in file order (the first of two words that
    /// normalise alike wins).
    pub rooms: Vec<(String, String)>,
}

#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Labels {
    pub not_object_words: Words,
}

#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoomSeed {
    pub room: String,
    /// Most typical first.
    pub objects: Vec<String>,
}

#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cues {
    pub strong_turn: Words,
    pub turn: Words,
    pub right_adverb_next: Words,
    pub forward: Words,
    pub through: Words,
    pub exit: Words,
    pub stop: Words,
    pub approach: Words,
    pub up: Words,
    pub down: Words,
    pub relational: Words,
}

#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Acts {
    pub verbs: Words,
    pub not_before: Words,
    pub adjective_next: Words,
    pub move_motion_next: Words,
    pub step_verb_next: Words,
    pub particles: Words,
}

#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Clauses {
    pub ordinals: Words,
    pub count_words: Words,
    pub verbs: Words,
    pub breaks: Words,
}

/// Every word list of the rules planner.
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lexicon {
    pub landmarks: Landmarks,
    pub labels: Labels,
    /// In file order.
    pub room_seeds: Vec<RoomSeed>,
    pub cues: Cues,
    pub acts: Acts,
    pub clauses: Clauses,
}

impl Lexicon {
    /// The shipped lexicon (parsed once per process).
    pub fn builtin() -> &'static Lexicon {
        static LEX: OnceLock<Lexicon> = OnceLock::new();
        // The embedded file is checked by a unit test; an empty lexicon would only plan
        // "approach the doorway".
        LEX.get_or_init(|| Lexicon::from_toml(BUILTIN_TOML).unwrap_or_default())
    }

    /// Reads a lexicon and checks that every single-word list holds single lower-case
    /// words.
    pub fn from_toml(text: &str) -> Result<Lexicon, LexiconError> {
        let lex: Lexicon = toml::from_str(text)?;
        for (list, words) in lex.word_lists() {
            if let Some(bad) = words
                .iter()
                .find(|w| w.is_empty() || !w.chars().all(|c| c.is_ascii_lowercase()))
            {
                return Err(LexiconError::BadWord {
                    list,
                    word: bad.to_owned(),
                });
            }
        }
        Ok(lex)
    }

    /// The single-word lists, by name.
    pub fn word_lists(&self) -> Vec<(&'static str, &Words)> {
        vec![
            ("labels.not_object_words", &self.labels.not_object_words),
            ("cues.strong_turn", &self.cues.strong_turn),
            ("cues.turn", &self.cues.turn),
            ("cues.right_adverb_next", &self.cues.right_adverb_next),
            ("cues.forward", &self.cues.forward),
            ("cues.through", &self.cues.through),
            ("cues.exit", &self.cues.exit),
            ("cues.stop", &self.cues.stop),
            ("cues.approach", &self.cues.approach),
            ("cues.up", &self.cues.up),
            ("cues.down", &self.cues.down),
            ("cues.relational", &self.cues.relational),
            ("acts.verbs", &self.acts.verbs),
            ("acts.not_before", &self.acts.not_before),
            ("acts.adjective_next", &self.acts.adjective_next),
            ("acts.move_motion_next", &self.acts.move_motion_next),
            ("acts.step_verb_next", &self.acts.step_verb_next),
            ("acts.particles", &self.acts.particles),
            ("clauses.ordinals", &self.clauses.ordinals),
            ("clauses.count_words", &self.clauses.count_words),
            ("clauses.verbs", &self.clauses.verbs),
            ("clauses.breaks", &self.clauses.breaks),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_lexicon_parses_and_every_list_is_filled() {
        let lex = Lexicon::from_toml(BUILTIN_TOML).expect("planner/lexicon.toml parses");
        assert_eq!(&lex, Lexicon::builtin());
        for (name, words) in lex.word_lists() {
            assert!(!words.is_empty(), "{name} is empty");
        }
        assert!(!lex.landmarks.phrases.is_empty());
        assert!(!lex.landmarks.rooms.is_empty());
        assert!(!lex.landmarks.not_landmarks.is_empty());
        assert!(!lex.room_seeds.is_empty());
        // Every room word points at a seeded room.
        for (word, room) in &lex.landmarks.rooms {
            assert!(
                lex.room_seeds.iter().any(|s| &s.room == room),
                "{word} -> {room}, which has no seeds"
            );
        }
    }

    #[test]
    fn a_bad_lexicon_is_a_clear_error() {
        let broken = BUILTIN_TOML.replace("[cues]", "[cuez]");
        assert!(Lexicon::from_toml(&broken).is_err());
        let upper = BUILTIN_TOML.replacen("\"turn\", ", "\"Turn\", ", 1);
        let e = Lexicon::from_toml(&upper).unwrap_err().to_string();
        assert!(e.contains("Turn"), "{e}");
    }
}
