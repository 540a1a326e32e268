//! L-Tok in the cloud: GPT-4o's tokenizer (`o200k_base`), built once per process.
//!
//! [`O200k`] is the [`TokenCounter`] the cloud gives every planner, so the offline `rules`
//! planner and the `openai` backend count the same way (see [`sfco_planner::tokens`] for
//! the chat overhead).
//!
//! Every prompt carries the same system message (and the same role names): [`O200k`]
//! counts those once per process and only the changing texts (the user message, the
//! reply) per call. A chat message's content is counted on its own, so a whole-text
//! cache is exact; [`O200kUncached`] recounts everything, for the comparison.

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
            None => recount(text),
        }
    }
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
