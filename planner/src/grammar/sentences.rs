//! Sentences and clauses: an instruction as words (pure).

use crate::lexicon::Lexicon;

/// The instruction's words, lower case, by sentence and clause: a sentence ends at `.`,
/// `!`, `?`, `;` or a new line; a clause at `,`, `:`, a bracket, a clause word
/// ([`crate::lexicon`]'s `clauses.breaks`), or `and`/`but` before a verb.
pub(super) fn tokenize(text: &str, lex: &Lexicon) -> Vec<Vec<Vec<String>>> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit::{body, chain};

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
}
