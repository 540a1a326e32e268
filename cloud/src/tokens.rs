//! L-Tok in the cloud: GPT-4o's tokenizer (`o200k_base`), built once per process.
//!
//! [`O200k`] is the [`TokenCounter`] the cloud gives every planner, so the offline `rules`
//! planner and the `openai` backend count the same way (see [`sfco_planner::tokens`] for
//! the chat overhead).

use sfco_planner::TokenCounter;
use tiktoken_rs::CoreBPE;

/// Counts with `o200k_base`.
#[derive(Debug, Clone, Copy, Default)]
pub struct O200k;

impl O200k {
    /// The counter, with the vocabulary built now rather than on the first request.
    pub fn warmed() -> Self {
        let _ = bpe();
        O200k
    }
}

/// The process-wide `o200k_base` tokenizer (built on first use).
fn bpe() -> &'static CoreBPE {
    tiktoken_rs::o200k_base_singleton()
}

impl TokenCounter for O200k {
    fn count_text(&self, text: &str) -> u32 {
        if text.is_empty() {
            return 0;
        }
        u32::try_from(bpe().encode_ordinary(text).len()).unwrap_or(u32::MAX)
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
    }
}
