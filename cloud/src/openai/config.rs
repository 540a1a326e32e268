//! The `openai` planner's settings (`[openai]` of the cloud config) and their checks.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Configuration of the `openai` planner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OpenAiConfig {
    /// Base URL of the API, without `/chat/completions`
    /// (e.g. `https://api.openai.com/v1`, `http://127.0.0.1:11434/v1`).
    pub base_url: String,
    pub model: String,
    /// Name of the environment variable holding the API key; empty for no key.
    pub api_key_env: String,
    /// Timeout of one HTTP call, milliseconds.
    pub timeout_ms: u64,
    /// Retries after the first call (on 429, 5xx, timeouts, broken connections).
    pub max_retries: u32,
    /// First backoff delay, milliseconds; doubles on every retry.
    pub backoff_ms: u64,
    /// Cap of one backoff delay (also of `Retry-After`), milliseconds.
    pub backoff_max_ms: u64,
    /// `max_tokens` of the completion.
    pub max_tokens: u32,
    pub temperature: f32,
    /// Largest response body read, bytes; a longer one is refused unread.
    pub max_response_bytes: usize,
    /// How the reply is held to the plan's JSON ([`ResponseFormat`]).
    pub response_format: ResponseFormat,
    /// The model's context window, tokens: the prompt is cut to leave room for the
    /// reply, and `max_tokens` is capped to what is left.
    pub context_tokens: u32,
    /// LLM HTTP calls at once (the model server's slots).
    pub max_in_flight: usize,
    /// Exchanges waiting for a slot at most; one more is refused at once ("busy").
    pub max_queued: usize,
    /// Retry a call that timed out. Off: on a server with one slot the timed-out call
    /// may still run there, and a resent one would only queue behind it.
    pub retry_timeouts: bool,
    /// What a reply that is not a plan even after the repair re-ask gives.
    pub on_invalid: OnInvalid,
}

/// How the reply is held to the plan's JSON: the `response_format` sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResponseFormat {
    /// The first of the modes below the server accepts: a server that refuses one
    /// (HTTP 4xx/5xx naming the response format) is asked with the next, and the
    /// planner keeps the one accepted for its later calls.
    #[default]
    Auto,
    /// `{"type": "json_schema", "json_schema": {"name": "plan", "schema": ...}}`, the
    /// plan schema (OpenAI structured outputs; llama.cpp's llama-server, vLLM).
    JsonSchema,
    /// `{"type": "json_object", "schema": ...}` (llama-cpp-python's server).
    JsonObjectSchema,
    /// `{"type": "json_object"}`: JSON, any shape.
    JsonObject,
    /// No `response_format`; the JSON object is taken out of the text.
    Text,
}

/// What a reply that is not a plan even after the repair re-ask gives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnInvalid {
    /// A non-retryable error: the edge falls back to its local planner.
    #[default]
    Error,
    /// A plan of the cloud's rules planner, named `rules (on invalid openai:MODEL)`.
    Rules,
}

impl Default for OpenAiConfig {
    fn default() -> Self {
        Self {
            base_url: "https://api.openai.com/v1".into(),
            model: "gpt-4o".into(),
            api_key_env: "OPENAI_API_KEY".into(),
            timeout_ms: 20_000,
            max_retries: 3,
            backoff_ms: 500,
            backoff_max_ms: 8_000,
            max_tokens: 1024,
            temperature: 0.0,
            max_response_bytes: 1 << 20,
            response_format: ResponseFormat::Auto,
            context_tokens: 8192,
            max_in_flight: 1,
            max_queued: 4,
            retry_timeouts: false,
            on_invalid: OnInvalid::Error,
        }
    }
}

/// What is wrong with an [`OpenAiConfig`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum OpenAiConfigError {
    #[error("max_response_bytes = {0} is too small for a chat completion (at least 1024)")]
    ResponseTooSmall(usize),
    #[error("base_url {0:?} must start with http:// or https://")]
    BaseUrl(String),
    #[error("model is empty")]
    EmptyModel,
    #[error("timeout_ms must be positive")]
    ZeroTimeout,
    #[error("max_retries = {0} is more than 10")]
    TooManyRetries(u32),
    #[error("backoff_max_ms = {max} is below backoff_ms = {min}")]
    Backoff { min: u64, max: u64 },
    #[error("max_tokens must be positive")]
    ZeroMaxTokens,
    #[error("temperature = {0} is not in [0, 2]")]
    Temperature(f32),
    #[error("max_in_flight must be positive")]
    NoSlots,
    #[error(
        "context_tokens = {context} leaves no room: it must be at least 512 and above \
         max_tokens = {max_tokens}"
    )]
    Context { context: u32, max_tokens: u32 },
}

impl OpenAiConfig {
    /// Checks the values (pure).
    pub fn validate(&self) -> Result<(), OpenAiConfigError> {
        if self.max_response_bytes < 1024 {
            return Err(OpenAiConfigError::ResponseTooSmall(self.max_response_bytes));
        }
        if !(self.base_url.starts_with("http://") || self.base_url.starts_with("https://")) {
            return Err(OpenAiConfigError::BaseUrl(self.base_url.clone()));
        }
        if self.model.trim().is_empty() {
            return Err(OpenAiConfigError::EmptyModel);
        }
        if self.timeout_ms == 0 {
            return Err(OpenAiConfigError::ZeroTimeout);
        }
        if self.max_retries > 10 {
            return Err(OpenAiConfigError::TooManyRetries(self.max_retries));
        }
        if self.backoff_max_ms < self.backoff_ms {
            return Err(OpenAiConfigError::Backoff {
                min: self.backoff_ms,
                max: self.backoff_max_ms,
            });
        }
        if self.max_tokens == 0 {
            return Err(OpenAiConfigError::ZeroMaxTokens);
        }
        if !self.temperature.is_finite() || !(0.0..=2.0).contains(&self.temperature) {
            return Err(OpenAiConfigError::Temperature(self.temperature));
        }
        if self.max_in_flight == 0 {
            return Err(OpenAiConfigError::NoSlots);
        }
        if self.context_tokens < 512 || self.context_tokens <= self.max_tokens {
            return Err(OpenAiConfigError::Context {
                context: self.context_tokens,
                max_tokens: self.max_tokens,
            });
        }
        Ok(())
    }

    /// The chat-completions URL.
    pub fn url(&self) -> String {
        format!("{}/chat/completions", self.base_url.trim_end_matches('/'))
    }
}
