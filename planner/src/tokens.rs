//! Token counting, injected.
//!
//! L-Tok is the same count for every planner: the prompt and the completion that were
//! (or, for `rules`, would have been) exchanged. The cloud counts them with GPT-4o's
//! tokenizer (`o200k_base`, in `sfco-cloud`); the robot's local fallback sends nothing to
//! a model and counts nothing (`PlanBody::into_plan`, no prompt built). Chat messages are counted the way OpenAI counts
//! them for GPT-4o: each message costs its role and content tokens plus
//! [`TOKENS_PER_MESSAGE`], and the reply is primed with [`TOKENS_REPLY_PRIMING`] more.

use crate::prompt::ChatMessage;

/// Per-message overhead of the chat format.
pub const TOKENS_PER_MESSAGE: u32 = 3;
/// Every reply is primed with `<|start|>assistant<|message|>`.
pub const TOKENS_REPLY_PRIMING: u32 = 3;

/// Counts the tokens of a text, and of a chat prompt.
pub trait TokenCounter: Send + Sync {
    fn count_text(&self, text: &str) -> u32;

    /// Tokens of a chat prompt: all messages plus the reply priming.
    fn count_messages(&self, messages: &[ChatMessage]) -> u32 {
        messages
            .iter()
            .map(|m| {
                TOKENS_PER_MESSAGE
                    .saturating_add(self.count_text(&m.role))
                    .saturating_add(self.count_text(&m.content))
            })
            .fold(0u32, u32::saturating_add)
            .saturating_add(TOKENS_REPLY_PRIMING)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One token per whitespace-separated word: enough to check the arithmetic.
    struct Words;
    impl TokenCounter for Words {
        fn count_text(&self, text: &str) -> u32 {
            text.split_whitespace().count() as u32
        }
    }

    #[test]
    fn chat_overhead_is_added_per_message_and_once_for_the_reply() {
        let msgs = vec![ChatMessage::system("hi"), ChatMessage::user("hello world")];
        // 2 * 3 overhead + 1 role word each + 1 + 2 content words + 3 priming.
        assert_eq!(Words.count_messages(&msgs), 6 + 2 + 3 + 3);
        assert_eq!(Words.count_messages(&[]), 3);
    }
}
