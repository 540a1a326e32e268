//! L-Tok: tokens counted with the GPT-4o tokenizer (`o200k_base`), loaded once.
//!
//! The same count is used for every planner: the prompt and the completion that were (or,
//! for `rules`, would have been) exchanged. Chat messages are counted the way OpenAI
//! counts them for GPT-4o: each message costs its role and content tokens plus
//! [`TOKENS_PER_MESSAGE`], and the reply is primed with [`TOKENS_REPLY_PRIMING`] more.

use crate::prompt::ChatMessage;
use tiktoken_rs::CoreBPE;

/// Per-message overhead of the chat format.
pub const TOKENS_PER_MESSAGE: u32 = 3;
/// Every reply is primed with `<|start|>assistant<|message|>`.
pub const TOKENS_REPLY_PRIMING: u32 = 3;

/// The process-wide `o200k_base` tokenizer (built on first use).
fn bpe() -> &'static CoreBPE {
    tiktoken_rs::o200k_base_singleton()
}

/// Tokens of a plain text.
pub fn count_text(text: &str) -> u32 {
    if text.is_empty() {
        return 0;
    }
    u32::try_from(bpe().encode_ordinary(text).len()).unwrap_or(u32::MAX)
}

/// Tokens of a chat prompt (all messages plus the reply priming).
pub fn count_messages(messages: &[ChatMessage]) -> u32 {
    let body: u32 = messages
        .iter()
        .map(|m| TOKENS_PER_MESSAGE + count_text(&m.role) + count_text(&m.content))
        .fold(0u32, u32::saturating_add);
    body.saturating_add(TOKENS_REPLY_PRIMING)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_known_strings() {
        assert_eq!(count_text(""), 0);
        // "hello world" is two tokens in o200k_base.
        assert_eq!(count_text("hello world"), 2);
        assert!(count_text("Walk past the sofa and stop at the fridge.") >= 9);
        let msgs = vec![ChatMessage::system("hi"), ChatMessage::user("hello world")];
        // 2 * 3 overhead + role tokens (1 each) + 1 + 2 content + 3 priming.
        assert_eq!(count_messages(&msgs), 6 + 2 + 3 + 3);
    }
}
