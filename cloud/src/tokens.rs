//! L-Tok in the cloud: GPT-4o's tokenizer (`o200k_base`), built once per process.
//!
//! [`O200k`] is the [`TokenCounter`] the cloud gives every planner, so the offline `rules`
//! planner and the `openai` backend count the same way (see [`sfco_planner::tokens`] for
//! the chat overhead).
//!
//! Every prompt carries the same system message (and the same role names): [`O200k`]
//! counts those once per process and only the changing texts (the user message, the
//! reply) per call. A chat message's content is counted on its own, so a whole-text
//! cache is exact. Within a changing text, lines repeat from one request of an episode
//! to the next (the instruction, most of the map): [`O200k`] counts a text as the sum of
//! its lines, cut only where the pre-tokenizer cuts too, and remembers each line's count
//! per thread. [`O200kUncached`] recounts everything, for the comparison.

use sfco_planner::prompt::system_prompt;
use sfco_planner::TokenCounter;
use std::sync::OnceLock;
use tiktoken_rs::CoreBPE;

/// Counts with `o200k_base`; the texts every prompt carries are counted once.
#[derive(Debug, Clone, Copy, Default)]
pub struct O200k;

impl O200k {
    /// The counter, with the vocabulary built and the fixed texts counted now rather than
    /// on the first request.
    pub fn warmed() -> Self {
        let _ = fixed();
        O200k
    }
}

/// Counts with `o200k_base`, every text every time: the baseline [`O200k`] must equal.
#[derive(Debug, Clone, Copy, Default)]
pub struct O200kUncached;

/// The process-wide `o200k_base` tokenizer (built on first use).
fn bpe() -> &'static CoreBPE {
    tiktoken_rs::o200k_base_singleton()
}

fn recount(text: &str) -> u32 {
    if text.is_empty() {
        return 0;
    }
    u32::try_from(bpe().encode_ordinary(text).len()).unwrap_or(u32::MAX)
}

/// The texts of every prompt (the system message and the chat roles), with their counts.
fn fixed() -> &'static [(String, u32)] {
    static FIXED: OnceLock<Vec<(String, u32)>> = OnceLock::new();
    FIXED.get_or_init(|| {
        [
            system_prompt(),
            "system".into(),
            "user".into(),
            "assistant".into(),
        ]
        .into_iter()
        .map(|t| {
            let n = recount(&t);
            (t, n)
        })
        .collect()
    })
}

impl TokenCounter for O200k {
    fn count_text(&self, text: &str) -> u32 {
        // A length check first: a changing text is almost never as long as a fixed one.
        match fixed()
            .iter()
            .find(|(t, _)| t.len() == text.len() && t == text)
        {
            Some((_, n)) => *n,
            None => count_by_lines(text),
        }
    }
}

/// Lines a worker thread remembers the counts of (the table starts over when full).
const LINE_CACHE: usize = 8192;

/// The count of `text` as the sum of its lines' counts, each line counted once per
/// thread while it stays in the cache.
///
/// Exact: `o200k_base`'s pre-tokenizer never makes a piece that runs over a newline into
/// a following character that is neither whitespace nor `/` (its word, number and
/// punctuation pieces hold no newline, or end with their newlines; its whitespace pieces
/// stop at a non-space), and the byte-pair merges stay within a piece. So the text is
/// cut only after a `\n` followed by such a character, and every other text is counted
/// whole. A test checks the sum against a full recount on real prompts.
fn count_by_lines(text: &str) -> u32 {
    thread_local! {
        static LINES: std::cell::RefCell<std::collections::HashMap<String, u32>> =
            std::cell::RefCell::new(std::collections::HashMap::new());
    }
    LINES.with(|lines| {
        let mut lines = lines.borrow_mut();
        let mut total = 0u32;
        for line in safe_lines(text) {
            let n = match lines.get(line) {
                Some(&n) => n,
                None => {
                    let n = recount(line);
                    if lines.len() >= LINE_CACHE {
                        lines.clear();
                    }
                    lines.insert(line.to_owned(), n);
                    n
                }
            };
            total = total.saturating_add(n);
        }
        total
    })
}

/// `text` cut after every `\n` whose next character is neither whitespace nor `/`.
fn safe_lines(text: &str) -> impl Iterator<Item = &str> {
    let mut rest = text;
    std::iter::from_fn(move || {
        if rest.is_empty() {
            return None;
        }
        let bytes = rest.as_bytes();
        let cut = (0..bytes.len())
            .filter(|&i| bytes[i] == b'\n')
            .find(|&i| {
                rest[i + 1..]
                    .chars()
                    .next()
                    .is_some_and(|c| !c.is_whitespace() && c != '/')
            })
            .map_or(rest.len(), |i| i + 1);
        let (line, tail) = rest.split_at(cut);
        rest = tail;
        Some(line)
    })
}

impl TokenCounter for O200kUncached {
    fn count_text(&self, text: &str) -> u32 {
        recount(text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sfco_planner::prompt::ChatMessage;

    #[test]
    fn counts_known_strings() {
        assert_eq!(O200k.count_text(""), 0);
        // "hello world" is two tokens in o200k_base.
        assert_eq!(O200k.count_text("hello world"), 2);
        assert!(O200k.count_text("Walk past the sofa and stop at the fridge.") >= 9);
        let msgs = vec![ChatMessage::system("hi"), ChatMessage::user("hello world")];
        // 2 * 3 overhead + role tokens (1 each) + 1 + 2 content + 3 priming.
        assert_eq!(O200k.count_messages(&msgs), 6 + 2 + 3 + 3);
        assert_eq!(O200kUncached.count_messages(&msgs), 6 + 2 + 3 + 3);
    }

    #[test]
    fn lines_are_cut_only_where_the_tokenizer_cuts() {
        let text = "Instruction: walk.\nMap:\n#1 (step 0): sofa\n  indented\n/path\n\nend";
        let lines: Vec<&str> = safe_lines(text).collect();
        assert_eq!(
            lines,
            [
                "Instruction: walk.\n",
                "Map:\n",
                "#1 (step 0): sofa\n  indented\n/path\n\n",
                "end"
            ]
        );
        assert_eq!(lines.concat(), text);
        for t in [
            text,
            "a\nb",
            "\n\nx",
            "x\n",
            "",
            "é\nü. \n?!\n#",
            "a \nb\t\nc",
        ] {
            assert_eq!(O200k.count_text(t), O200kUncached.count_text(t), "{t:?}");
            // Twice: the second time from the cache.
            assert_eq!(O200k.count_text(t), O200kUncached.count_text(t), "{t:?}");
        }
    }

    #[test]
    fn the_fixed_texts_count_as_a_recount_does() {
        let system = system_prompt();
        assert!(O200k.count_text(&system) > 100);
        assert_eq!(O200k.count_text(&system), O200kUncached.count_text(&system));
        for role in ["system", "user", "assistant"] {
            assert_eq!(O200k.count_text(role), O200kUncached.count_text(role));
        }
        // The same length as the system message, other text: recounted.
        let other = "a".repeat(system.len());
        assert_eq!(O200k.count_text(&other), O200kUncached.count_text(&other));
    }
}
