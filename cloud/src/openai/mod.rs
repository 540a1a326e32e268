//! The `openai` planner: any OpenAI-compatible chat-completions endpoint (OpenAI,
//! DeepSeek, vLLM, Ollama, llama.cpp's llama-server), through reqwest. A thin async shell
//! around the pure [`sfco_planner::prompt`] and [`sfco_planner::reply`].
//!
//! - POST `{base_url}/chat/completions` with the messages, `temperature`, `max_tokens`,
//!   a `response_format` ([`ResponseFormat`]) and `Authorization: Bearer <key>` when a
//!   key is configured. The key is read from the environment variable named by
//!   `api_key_env` (an empty name means no key, for local servers), is never logged and
//!   is redacted from `Debug` and from every error.
//! - Structured output: `response_format = "auto"` first sends the plan schema
//!   (`json_schema`); a server that refuses it (HTTP 4xx/5xx whose body names the
//!   response format) is asked again at once with `{"type": "json_object", "schema"}`,
//!   then `{"type": "json_object"}`, then without one (the JSON object is taken out of
//!   the text). The mode accepted is kept for the planner's later calls and logged once.
//! - Context window: the prompt gets `context_tokens` less the room kept for the reply
//!   (`max_tokens`, at most half the window), in the server's tokens as estimated from
//!   o200k ([`PROVIDER_TOKENS_PER_O200K`]); a longer prompt is cut by the map's rules
//!   ([`sfco_planner::prompt::fit_messages`]) and counted; `max_tokens` is capped to
//!   what the prompt leaves.
//! - One model server is shared: at most `max_in_flight` exchanges call it at once, at
//!   most `max_queued` wait for a slot (each at most `timeout_ms`), one more is refused at
//!   once ([`PlanError::Busy`]). A newer request of the same robot drops the robot's
//!   older exchange, queued or running (its HTTP call is aborted, which closes the
//!   connection), and that request is answered [`PlanError::Superseded`].
//! - Each call has its own timeout (`timeout_ms`). 429, 5xx and broken connections are
//!   retried up to `max_retries` times with exponential backoff (`backoff_ms * 2^n`,
//!   capped at `backoff_max_ms`); a `Retry-After` header (seconds) replaces the computed
//!   delay, under the same cap. A timeout is retried only with `retry_timeouts` (the
//!   timed-out call may still run on the server). Other 4xx fail at once. Retries and the
//!   repair run in the exchange's slot, so they never run beside their own first call.
//! - A reply that is not a valid plan (not JSON, cut at `max_tokens`, a field missing,
//!   an unknown skill, an object named neither in the instruction nor on the robot's
//!   map or in its view, a return to a waypoint not on the map, a field too long) gets
//!   exactly one repair re-ask (the bad reply and the error are sent back); if that is
//!   invalid too, the error names both problems. Each mistake is counted by kind.
//! - L-Tok: prompt tokens of every call that reached the server (a response or a
//!   timeout; connection failures are not counted) plus completion tokens of every reply
//!   received, counted with [`crate::tokens`]; the provider's own `usage` is summed
//!   beside them. Both are counted into [`LlmMetrics`] for every call, failed ones too;
//!   a plan's [`Usage`] holds those of its exchange.

pub mod config;

pub use config::{OnInvalid, OpenAiConfig, OpenAiConfigError, ResponseFormat};

use crate::backend::{
    Backend, BoxFuture, Exchange, Failed, FailedTrace, PlanError, PlanFuture, ProviderUsage,
    TracedFuture,
};
use crate::metrics::{LlmMetrics, FORMAT_MODES};
use crate::tokens::O200k;
use serde_json::{json, Value};
use sfco_planner::prompt::{fit_messages, repair_messages, ChatMessage, Fitted};
use sfco_planner::reply::{check_grounded, parse_reply_for, PlanBody, ReplyError};
use sfco_planner::TokenCounter;
use sfco_shared::msg::{PlanRequest, Usage};
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{oneshot, Semaphore};

/// Server tokens per o200k token assumed when fitting a prompt into `context_tokens`:
/// small open models have smaller vocabularies than GPT-4o's, so the same text is more
/// of their tokens.
pub const PROVIDER_TOKENS_PER_O200K: f64 = 1.3;
/// Tokens a chat template adds around the messages, assumed on top.
const TEMPLATE_TOKENS: u32 = 32;
/// The least room for a reply: below it the prompt does not fit.
pub const MIN_REPLY_TOKENS: u32 = 64;

/// An API key; never printed.
#[derive(Clone)]
struct ApiKey(String);

impl std::fmt::Debug for ApiKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("ApiKey([redacted])")
    }
}

/// Counters over all calls of one plan.
#[derive(Debug, Default)]
struct Tally {
    calls: u32,
    prompt_tokens: u32,
    completion_tokens: u32,
    provider: Option<ProviderUsage>,
    replies: Vec<String>,
}

/// One successful completion.
struct Completion {
    content: String,
    finish_reason: Option<String>,
    usage: Option<ProviderUsage>,
}

/// A failed call, with whether the prompt reached the server and the `Retry-After`.
struct Failure {
    error: PlanError,
    sent: bool,
    retry_after: Option<Duration>,
}

/// The `response_format` modes, in the order `auto` tries them (index = the atomic).
const JSON_SCHEMA: u8 = 0;
const TEXT: u8 = 3;

/// The schema sent to a server that holds its output to one: `planner/plan.schema.json`
/// with the properties in the order a reply should think in (goal, reasoning, then the
/// chain; a grammar-constrained server writes them in the order given, and a JSON map
/// would sort them), and tighter bounds than the validator's, so that a small model held
/// to it cannot run a reply on past `max_tokens` (a test checks it against the file).
pub const SENT_SCHEMA: &str = r#"{"type":"object","required":["goal","reasoning","chain"],"properties":{"goal":{"type":"string","minLength":1,"maxLength":64},"reasoning":{"type":"string","minLength":1,"maxLength":400},"chain":{"type":"array","minItems":1,"maxItems":8,"items":{"type":"object","required":["object","skill","imagined"],"properties":{"object":{"type":"string","minLength":1,"maxLength":64},"skill":{"type":"string","enum":["approach","through","up","down","turn_left","turn_right","forward","stop","turn_around","return","stop_here"]},"imagined":{"type":"array","maxItems":6,"items":{"type":"string","minLength":1,"maxLength":64}}}}},"route_m":{"type":["number","null"],"exclusiveMinimum":0,"maximum":1000}}}"#;

/// The `response_format` of a mode, as JSON text in [`SENT_SCHEMA`]'s order (None: send
/// none).
fn response_format(mode: u8) -> Option<String> {
    match mode {
        JSON_SCHEMA => Some(format!(
            r#"{{"type":"json_schema","json_schema":{{"name":"plan","schema":{SENT_SCHEMA}}}}}"#
        )),
        1 => Some(format!(
            r#"{{"type":"json_object","schema":{SENT_SCHEMA}}}"#
        )),
        2 => Some(r#"{"type":"json_object"}"#.to_owned()),
        _ => None,
    }
}

/// True for an HTTP error that refuses the `response_format` sent (llama-cpp-python
/// answers 500 "Input should be 'text' or 'json_object'", others 400 or 422 naming it).
fn refuses_format(e: &PlanError) -> bool {
    let PlanError::Http { status, body, .. } = e else {
        return false;
    };
    if matches!(status, 401 | 403 | 404 | 408 | 429) || *status < 400 {
        return false;
    }
    let body = body.to_lowercase();
    [
        "response_format",
        "json_schema",
        "json_object",
        "schema",
        "grammar",
    ]
    .iter()
    .any(|m| body.contains(m))
}

/// The robot whose exchange runs now, and how to drop it.
#[derive(Debug)]
struct Current {
    ticket: u64,
    /// The plan request this exchange answers: a retry of it is not newer.
    request_id: u64,
    cancel: oneshot::Sender<()>,
}

/// What the clones of one planner share: the mode the server accepted, the slots and
/// the queue, and each robot's current exchange.
#[derive(Debug)]
struct Shared {
    format: AtomicU8,
    settled: AtomicBool,
    slots: Semaphore,
    queued: AtomicUsize,
    tickets: AtomicU64,
    robots: Mutex<HashMap<String, Current>>,
}

/// Removes a robot's entry when its exchange ends, unless a newer one replaced it.
struct Registered<'a> {
    shared: &'a Shared,
    robot: &'a str,
    ticket: u64,
}

impl Drop for Registered<'_> {
    fn drop(&mut self) {
        let mut robots = self.shared.robots.lock().unwrap_or_else(|p| p.into_inner());
        if robots.get(self.robot).map(|c| c.ticket) == Some(self.ticket) {
            robots.remove(self.robot);
        }
    }
}

/// Counts an exchange waiting for a slot while it waits.
struct Queued<'a>(&'a AtomicUsize);

impl Drop for Queued<'_> {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

/// The `openai` planner. Clones share the slots, the queue and the accepted mode.
#[derive(Debug, Clone)]
pub struct OpenAiPlanner {
    cfg: OpenAiConfig,
    url: String,
    client: reqwest::Client,
    api_key: Option<ApiKey>,
    metrics: LlmMetrics,
    shared: Arc<Shared>,
}

impl OpenAiPlanner {
    /// Builds the planner, reading the key from the environment variable named by
    /// `cfg.api_key_env` (none when the name is empty).
    pub fn new(cfg: OpenAiConfig) -> Result<Self, PlanError> {
        let key = if cfg.api_key_env.is_empty() {
            None
        } else {
            Some(
                std::env::var(&cfg.api_key_env).map_err(|_| PlanError::MissingApiKey {
                    var: cfg.api_key_env.clone(),
                })?,
            )
        };
        Self::with_api_key(cfg, key)
    }

    /// Builds the planner with an explicit key (`None`: no Authorization header).
    pub fn with_api_key(cfg: OpenAiConfig, api_key: Option<String>) -> Result<Self, PlanError> {
        cfg.validate()?;
        let client = reqwest::Client::builder()
            .connect_timeout(Duration::from_millis(cfg.timeout_ms))
            .build()
            .map_err(PlanError::HttpClient)?;
        let format = match cfg.response_format {
            ResponseFormat::Auto | ResponseFormat::JsonSchema => JSON_SCHEMA,
            ResponseFormat::JsonObjectSchema => 1,
            ResponseFormat::JsonObject => 2,
            ResponseFormat::Text => TEXT,
        };
        Ok(Self {
            url: cfg.url(),
            shared: Arc::new(Shared {
                format: AtomicU8::new(format),
                settled: AtomicBool::new(false),
                slots: Semaphore::new(cfg.max_in_flight),
                queued: AtomicUsize::new(0),
                tickets: AtomicU64::new(0),
                robots: Mutex::new(HashMap::new()),
            }),
            cfg,
            client,
            api_key: api_key.filter(|k| !k.is_empty()).map(ApiKey),
            metrics: LlmMetrics::default(),
        })
    }

    /// Counts every call, retry, repair and call latency into `metrics` (instead of the
    /// planner's own counters).
    pub fn with_metrics(mut self, metrics: LlmMetrics) -> Self {
        self.metrics = metrics;
        self
    }

    pub fn config(&self) -> &OpenAiConfig {
        &self.cfg
    }

    /// The `response_format` mode in use now ([`FORMAT_MODES`]).
    pub fn response_format_mode(&self) -> &'static str {
        let mode = usize::from(self.shared.format.load(Ordering::SeqCst));
        FORMAT_MODES.get(mode).copied().unwrap_or("text")
    }

    /// The prompt `cfg` sends for `req`: the full prompt, or one cut to fit
    /// `context_tokens` (pure; [`crate::record::ReplayPlanner`] builds the same).
    pub fn fit_prompt(cfg: &OpenAiConfig, req: &PlanRequest) -> Fitted {
        let reply = cfg.max_tokens.min(cfg.context_tokens / 2);
        let room = cfg
            .context_tokens
            .saturating_sub(reply)
            .saturating_sub(TEMPLATE_TOKENS);
        let o200k = (f64::from(room) / PROVIDER_TOKENS_PER_O200K).floor() as u32;
        fit_messages(req, o200k, &O200k)
    }

    /// The server's tokens of a prompt of `o200k` tokens, as estimated.
    fn server_tokens(o200k: u32) -> u32 {
        ((f64::from(o200k) * PROVIDER_TOKENS_PER_O200K).ceil() as u32)
            .saturating_add(TEMPLATE_TOKENS)
    }

    /// `max_tokens` for a prompt of `o200k` tokens: what the window leaves, at most the
    /// configured one; an error when that is less than [`MIN_REPLY_TOKENS`].
    fn reply_room(&self, o200k: u32) -> Result<u32, PlanError> {
        let prompt = Self::server_tokens(o200k);
        let room = self.cfg.context_tokens.saturating_sub(prompt);
        if room < MIN_REPLY_TOKENS.min(self.cfg.max_tokens) {
            return Err(PlanError::ContextTooSmall {
                prompt_tokens: prompt,
                context_tokens: self.cfg.context_tokens,
            });
        }
        Ok(room.min(self.cfg.max_tokens))
    }

    /// Removes the key from a text that may echo it.
    fn redact(&self, text: &str) -> String {
        match &self.api_key {
            Some(ApiKey(k)) if !k.is_empty() => text.replace(k.as_str(), "[redacted]"),
            _ => text.to_owned(),
        }
    }

    fn transport(&self, e: reqwest::Error) -> Failure {
        if e.is_timeout() {
            return Failure {
                error: PlanError::Timeout {
                    url: self.url.clone(),
                    timeout_ms: self.cfg.timeout_ms,
                },
                sent: true,
                retry_after: None,
            };
        }
        let sent = !e.is_connect();
        let mut message = e.to_string();
        let mut source = std::error::Error::source(&e);
        while let Some(s) = source {
            message.push_str(": ");
            message.push_str(&s.to_string());
            source = s.source();
        }
        Failure {
            error: PlanError::Transport {
                url: self.url.clone(),
                message: self.redact(&message),
            },
            sent,
            retry_after: None,
        }
    }

    /// The request body as JSON text (the response format is spliced in as text, to
    /// keep its schema's order).
    fn body(&self, messages: &[ChatMessage], max_tokens: u32, mode: u8) -> String {
        let body = json!({
            "model": self.cfg.model,
            "messages": messages,
            "temperature": self.cfg.temperature,
            "max_tokens": max_tokens,
        })
        .to_string();
        match (response_format(mode), body.strip_suffix('}')) {
            (Some(rf), Some(open)) => format!(r#"{open},"response_format":{rf}}}"#),
            _ => body,
        }
    }

    /// One HTTP call.
    async fn attempt(&self, body: &str) -> Result<Completion, Failure> {
        let mut rb = self
            .client
            .post(&self.url)
            .timeout(Duration::from_millis(self.cfg.timeout_ms))
            .header(reqwest::header::CONTENT_TYPE, "application/json")
            .body(body.to_owned());
        if let Some(ApiKey(k)) = &self.api_key {
            rb = rb.bearer_auth(k);
        }
        let resp = rb.send().await.map_err(|e| self.transport(e))?;
        let status = resp.status();
        let retry_after = resp
            .headers()
            .get(reqwest::header::RETRY_AFTER)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.trim().parse::<f64>().ok())
            .filter(|s| s.is_finite() && *s >= 0.0)
            .map(Duration::from_secs_f64);
        let text = self.read_body(resp).await?;
        if !status.is_success() {
            let excerpt: String = text.chars().take(300).collect();
            return Err(Failure {
                error: PlanError::Http {
                    url: self.url.clone(),
                    status: status.as_u16(),
                    body: self.redact(&excerpt),
                },
                sent: true,
                retry_after,
            });
        }
        let bad = |message: String| Failure {
            error: PlanError::BadResponse {
                url: self.url.clone(),
                message: self.redact(&message),
            },
            sent: true,
            retry_after: None,
        };
        let value: Value =
            serde_json::from_str(&text).map_err(|e| bad(format!("the body is not JSON ({e})")))?;
        let content = value
            .pointer("/choices/0/message/content")
            .and_then(Value::as_str)
            .ok_or_else(|| bad("no string at choices[0].message.content".into()))?;
        let finish_reason = value
            .pointer("/choices/0/finish_reason")
            .and_then(Value::as_str)
            .map(str::to_owned);
        let usage = value
            .get("usage")
            .and_then(|u| serde_json::from_value::<ProviderUsage>(u.clone()).ok());
        Ok(Completion {
            content: content.to_owned(),
            finish_reason,
            usage,
        })
    }

    /// The response body, read in chunks up to `max_response_bytes` (a server that sends
    /// more is refused, whatever its `Content-Length` says).
    async fn read_body(&self, mut resp: reqwest::Response) -> Result<String, Failure> {
        let max = self.cfg.max_response_bytes;
        let too_large = |bytes: u64| Failure {
            error: PlanError::BadResponse {
                url: self.url.clone(),
                message: format!("the response body is over {max} bytes ({bytes} or more)"),
            },
            sent: true,
            retry_after: None,
        };
        if let Some(n) = resp.content_length().filter(|&n| n > max as u64) {
            return Err(too_large(n));
        }
        let mut body: Vec<u8> = Vec::new();
        while let Some(chunk) = resp.chunk().await.map_err(|e| self.transport(e))? {
            if body.len() + chunk.len() > max {
                return Err(too_large((body.len() + chunk.len()) as u64));
            }
            body.extend_from_slice(&chunk);
        }
        Ok(String::from_utf8_lossy(&body).into_owned())
    }

    fn backoff(&self, retry: u32, retry_after: Option<Duration>) -> Duration {
        let cap = Duration::from_millis(self.cfg.backoff_max_ms);
        let computed =
            Duration::from_millis(self.cfg.backoff_ms.saturating_mul(1u64 << retry.min(20)));
        retry_after.unwrap_or(computed).min(cap)
    }

    /// The server accepted `mode`: logged the first time.
    fn settle(&self, mode: u8) {
        if !self.shared.settled.swap(true, Ordering::SeqCst) {
            let name = FORMAT_MODES
                .get(usize::from(mode))
                .copied()
                .unwrap_or("text");
            tracing::info!(
                response_format = name,
                url = %self.url,
                "the LLM server accepts this response_format"
            );
            self.metrics.response_format(name);
        }
    }

    /// One completion, with retries (and, in `auto` mode, the next response format when
    /// the server refuses one).
    async fn complete(
        &self,
        messages: &[ChatMessage],
        max_tokens: u32,
        tally: &mut Tally,
    ) -> Result<Completion, PlanError> {
        let prompt_tokens = O200k.count_messages(messages);
        let mut retry = 0u32;
        loop {
            let mode = self.shared.format.load(Ordering::SeqCst);
            let body = self.body(messages, max_tokens, mode);
            tally.calls += 1;
            let t0 = Instant::now();
            let attempt = self.attempt(&body).await;
            self.metrics.call(t0.elapsed());
            match attempt {
                Ok(c) => {
                    let completion = O200k.count_text(&c.content);
                    tally.prompt_tokens = tally.prompt_tokens.saturating_add(prompt_tokens);
                    tally.completion_tokens = tally.completion_tokens.saturating_add(completion);
                    self.metrics
                        .tokens("prompt", "o200k", u64::from(prompt_tokens));
                    self.metrics
                        .tokens("completion", "o200k", u64::from(completion));
                    if let Some(u) = c.usage {
                        self.metrics.tokens("prompt", "provider", u.prompt_tokens);
                        self.metrics
                            .tokens("completion", "provider", u.completion_tokens);
                        tally
                            .provider
                            .get_or_insert_with(ProviderUsage::default)
                            .add(u);
                    }
                    tally.replies.push(c.content.clone());
                    self.settle(mode);
                    return Ok(c);
                }
                Err(f) => {
                    if f.sent {
                        tally.prompt_tokens = tally.prompt_tokens.saturating_add(prompt_tokens);
                        self.metrics
                            .tokens("prompt", "o200k", u64::from(prompt_tokens));
                    }
                    if self.cfg.response_format == ResponseFormat::Auto
                        && mode < TEXT
                        && refuses_format(&f.error)
                    {
                        let next = mode + 1;
                        if self
                            .shared
                            .format
                            .compare_exchange(mode, next, Ordering::SeqCst, Ordering::SeqCst)
                            .is_ok()
                        {
                            self.shared.settled.store(false, Ordering::SeqCst);
                            tracing::warn!(
                                error = %f.error,
                                refused = FORMAT_MODES[usize::from(mode)],
                                next = FORMAT_MODES[usize::from(next)],
                                "the LLM server refuses this response_format; trying the next"
                            );
                        }
                        continue;
                    }
                    let timeout = matches!(f.error, PlanError::Timeout { .. });
                    if !f.error.retryable() || (timeout && !self.cfg.retry_timeouts) {
                        return Err(f.error);
                    }
                    if retry >= self.cfg.max_retries {
                        return Err(if retry == 0 {
                            f.error
                        } else {
                            PlanError::RetriesExhausted {
                                attempts: retry + 1,
                                last: Box::new(f.error),
                            }
                        });
                    }
                    let delay = self.backoff(retry, f.retry_after);
                    tracing::warn!(
                        error = %f.error,
                        retry = retry + 1,
                        delay_ms = delay.as_millis() as u64,
                        "planner call failed; retrying"
                    );
                    tokio::time::sleep(delay).await;
                    retry += 1;
                    self.metrics.retry();
                }
            }
        }
    }

    /// Parses and checks one reply for `req`; a reply cut at `max_tokens` that is not a
    /// plan is [`ReplyError::Truncated`].
    fn check(
        &self,
        c: &Completion,
        req: &PlanRequest,
        max_tokens: u32,
    ) -> Result<PlanBody, ReplyError> {
        let checked = parse_reply_for(&c.content, req).and_then(|body| {
            check_grounded(&body, req)?;
            Ok(body)
        });
        let checked = match checked {
            Err(_) if c.finish_reason.as_deref() == Some("length") => {
                Err(ReplyError::Truncated { max_tokens })
            }
            other => other,
        };
        if let Err(e) = &checked {
            self.metrics.invalid(e.kind());
        }
        checked
    }

    /// The repair prompt within the context window: the bad reply is shortened until
    /// the prompt leaves room for a reply. Returns it with its `max_tokens`.
    fn repair_prompt(
        &self,
        base: &[ChatMessage],
        bad: &str,
        error: &ReplyError,
    ) -> Result<(Vec<ChatMessage>, u32), PlanError> {
        let mut keep = bad.chars().count();
        loop {
            let shown: String = bad.chars().take(keep).collect();
            let msgs = repair_messages(base, &shown, error);
            match self.reply_room(O200k.count_messages(&msgs)) {
                Ok(room) if room >= self.cfg.max_tokens.min(4 * MIN_REPLY_TOKENS) || keep == 0 => {
                    return Ok((msgs, room))
                }
                Err(e) if keep == 0 => return Err(e),
                _ => keep = if keep > 64 { keep / 2 } else { 0 },
            }
        }
    }

    /// The exchange, once it holds a slot: the first call, and the repair when needed.
    async fn run(
        &self,
        req: &PlanRequest,
        messages: &[ChatMessage],
        max_tokens: u32,
        tally: &mut Tally,
    ) -> Result<(PlanBody, String), PlanError> {
        let first = self.complete(messages, max_tokens, tally).await?;
        let e1 = match self.check(&first, req, max_tokens) {
            Ok(body) => {
                self.metrics.reply("valid");
                return Ok((body, first.content));
            }
            Err(e1) => e1,
        };
        tracing::warn!(error = %e1, kind = e1.kind(), "invalid plan reply; asking once for a repair");
        self.metrics.repair();
        let (repair, max_tokens) = self.repair_prompt(messages, &first.content, &e1)?;
        let second = self.complete(&repair, max_tokens, tally).await?;
        match self.check(&second, req, max_tokens) {
            Ok(body) => {
                self.metrics.reply("repaired");
                Ok((body, second.content))
            }
            Err(e2) => {
                self.metrics.reply("invalid");
                Err(PlanError::InvalidAfterRepair {
                    first: e1,
                    second: e2,
                })
            }
        }
    }

    /// Waits for an LLM slot, or refuses when the queue is full (or the wait outlasts
    /// `timeout_ms`).
    async fn slot(&self) -> Result<tokio::sync::SemaphorePermit<'_>, PlanError> {
        let t0 = Instant::now();
        let busy = || PlanError::Busy {
            in_flight: self.cfg.max_in_flight,
            queued: self.shared.queued.load(Ordering::SeqCst),
        };
        let permit = match self.shared.slots.try_acquire() {
            Ok(p) => p,
            Err(_) => {
                let ahead = self.shared.queued.fetch_add(1, Ordering::SeqCst);
                let _queued = Queued(&self.shared.queued);
                if ahead >= self.cfg.max_queued {
                    self.metrics.busy();
                    return Err(busy());
                }
                let wait = Duration::from_millis(self.cfg.timeout_ms);
                match tokio::time::timeout(wait, self.shared.slots.acquire()).await {
                    Ok(Ok(p)) => p,
                    _ => {
                        self.metrics.busy();
                        return Err(busy());
                    }
                }
            }
        };
        self.metrics.queue_wait(t0.elapsed());
        Ok(permit)
    }

    /// Makes `robot`'s exchange the current one, dropping its older one; the receiver
    /// fires when a newer one drops this one.
    /// A retry of the same request (the edge asked again after its own timeout) does not
    /// drop the exchange still running for it: that one answers first.
    fn register(&self, robot: &str, request_id: u64) -> (u64, oneshot::Receiver<()>) {
        let (tx, rx) = oneshot::channel();
        let ticket = self.shared.tickets.fetch_add(1, Ordering::SeqCst);
        let current = Current {
            ticket,
            request_id,
            cancel: tx,
        };
        let older = {
            let mut robots = self.shared.robots.lock().unwrap_or_else(|p| p.into_inner());
            match robots.get(robot) {
                Some(c) if c.request_id == request_id => None,
                _ => robots.insert(robot.to_owned(), current),
            }
        };
        if let Some(older) = older {
            // The older exchange may have ended already: nothing to drop then.
            let _ = older.cancel.send(());
        }
        (ticket, rx)
    }

    async fn exchange(&self, req: &PlanRequest) -> Result<Exchange, Failed> {
        let (ticket, superseded) = self.register(&req.robot, req.request_id);
        let _registered = Registered {
            shared: &self.shared,
            robot: &req.robot,
            ticket,
        };
        let superseded = async {
            if superseded.await.is_err() {
                // The sender went without a word: this exchange is not dropped.
                std::future::pending::<()>().await;
            }
        };
        tokio::select! {
            biased;
            done = self.exchange_in_slot(req) => done,
            () = superseded => {
                tracing::info!("dropped: a newer request of this robot arrived");
                self.metrics.superseded();
                Err(Failed::from(PlanError::Superseded { robot: req.robot.clone() }))
            }
        }
    }

    async fn exchange_in_slot(&self, req: &PlanRequest) -> Result<Exchange, Failed> {
        let t0 = Instant::now();
        let fitted = Self::fit_prompt(&self.cfg, req);
        if fitted.cut {
            self.metrics.prompt_cut();
            tracing::info!(
                o200k_tokens = fitted.tokens,
                context_tokens = self.cfg.context_tokens,
                map_chars = fitted.budget.map_chars,
                "prompt cut to fit the context window"
            );
        }
        let max_tokens = self.reply_room(fitted.tokens)?;
        let _slot = self.slot().await?;
        let messages = fitted.messages;
        let mut tally = Tally::default();
        let result = self.run(req, &messages, max_tokens, &mut tally).await;
        let usage = Usage {
            prompt_tokens: tally.prompt_tokens,
            completion_tokens: tally.completion_tokens,
            latency_ms: t0.elapsed().as_secs_f64() * 1e3,
            calls: tally.calls,
        };
        match result {
            Ok((body, reply)) => Ok(Exchange {
                plan: body.into_plan(usage, self.name()),
                messages,
                reply,
                provider_usage: tally.provider,
            }),
            Err(error) => {
                let trace = (tally.calls > 0).then(|| {
                    Box::new(FailedTrace {
                        messages,
                        replies: tally.replies,
                        usage,
                        provider_usage: tally.provider,
                    })
                });
                Err(Failed { error, trace })
            }
        }
    }
}

impl Backend for OpenAiPlanner {
    fn name(&self) -> String {
        format!("openai:{}", self.cfg.model)
    }

    fn plan<'a>(&'a self, req: &'a PlanRequest) -> PlanFuture<'a> {
        Box::pin(async move {
            self.exchange(req)
                .await
                .map(|e| e.plan)
                .map_err(|f| f.error)
        })
    }

    fn plan_exchange<'a>(&'a self, req: &'a PlanRequest) -> BoxFuture<'a, Exchange> {
        Box::pin(async move { self.exchange(req).await.map_err(|f| f.error) })
    }

    fn plan_traced<'a>(&'a self, req: &'a PlanRequest) -> TracedFuture<'a> {
        Box::pin(self.exchange(req))
    }

    fn llm_metrics(&self) -> Option<LlmMetrics> {
        Some(self.metrics.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_defaults_and_validation() {
        let cfg = OpenAiConfig::default();
        assert!(cfg.validate().is_ok());
        assert_eq!(cfg.temperature, 0.0);
        assert_eq!(cfg.url(), "https://api.openai.com/v1/chat/completions");
        let c: OpenAiConfig =
            serde_json::from_str(r#"{"base_url": "http://127.0.0.1:8080/v1/", "model": "m"}"#)
                .unwrap();
        assert_eq!(c.url(), "http://127.0.0.1:8080/v1/chat/completions");
        assert_eq!(c.max_retries, 3);
        assert!(serde_json::from_str::<OpenAiConfig>(r#"{"api_key": "sk-x"}"#).is_err());
        for bad in [
            OpenAiConfig {
                base_url: "ftp://x".into(),
                ..Default::default()
            },
            OpenAiConfig {
                timeout_ms: 0,
                ..Default::default()
            },
            OpenAiConfig {
                backoff_ms: 10,
                backoff_max_ms: 5,
                ..Default::default()
            },
            OpenAiConfig {
                temperature: f32::NAN,
                ..Default::default()
            },
            OpenAiConfig {
                model: " ".into(),
                ..Default::default()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }

    #[test]
    fn the_sent_schema_is_the_plan_schema_in_order_and_tighter() {
        let sent: Value = serde_json::from_str(SENT_SCHEMA).unwrap();
        let file: Value = serde_json::from_str(sfco_planner::reply::PLAN_SCHEMA).unwrap();
        assert_eq!(sent["required"], file["required"]);
        let (s, f) = (&sent["properties"], &file["properties"]);
        let keys = |v: &Value| -> Vec<String> {
            let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
            k.sort();
            k
        };
        assert_eq!(keys(s), keys(f));
        let (si, fi) = (&s["chain"]["items"], &f["chain"]["items"]);
        assert_eq!(si["required"], fi["required"]);
        assert_eq!(si["properties"]["skill"], fi["properties"]["skill"]);
        assert_eq!(s["route_m"]["type"], f["route_m"]["type"]);
        for (a, b) in [
            (&s["goal"]["maxLength"], &f["goal"]["maxLength"]),
            (&s["reasoning"]["maxLength"], &f["reasoning"]["maxLength"]),
            (&s["chain"]["maxItems"], &f["chain"]["maxItems"]),
            (
                &si["properties"]["imagined"]["maxItems"],
                &fi["properties"]["imagined"]["maxItems"],
            ),
            (
                &si["properties"]["object"]["maxLength"],
                &fi["properties"]["object"]["maxLength"],
            ),
        ] {
            assert!(a.as_u64().unwrap() <= b.as_u64().unwrap(), "{a} > {b}");
        }
        // In the text, goal and reasoning come before the chain.
        let at = |k: &str| SENT_SCHEMA.find(&format!("\"{k}\":{{")).unwrap();
        assert!(at("goal") < at("reasoning") && at("reasoning") < at("chain"));
        assert!(at("object") < at("skill") && at("skill") < at("imagined"));
        // The body carries it as is.
        let p = OpenAiPlanner::with_api_key(OpenAiConfig::default(), None).unwrap();
        let body = p.body(&[ChatMessage::user("hi")], 9, JSON_SCHEMA);
        assert!(body.contains(SENT_SCHEMA), "{body}");
        let v: Value = serde_json::from_str(&body).unwrap();
        assert_eq!(v["max_tokens"], 9);
        assert_eq!(v["response_format"]["json_schema"]["schema"], sent);
        let v: Value = serde_json::from_str(&p.body(&[], 9, TEXT)).unwrap();
        assert!(v.get("response_format").is_none());
    }

    #[test]
    fn backoff_doubles_caps_and_honours_retry_after() {
        let p = OpenAiPlanner::with_api_key(
            OpenAiConfig {
                backoff_ms: 100,
                backoff_max_ms: 1000,
                ..Default::default()
            },
            None,
        )
        .unwrap();
        assert_eq!(p.backoff(0, None), Duration::from_millis(100));
        assert_eq!(p.backoff(2, None), Duration::from_millis(400));
        assert_eq!(p.backoff(10, None), Duration::from_millis(1000));
        assert_eq!(
            p.backoff(0, Some(Duration::from_millis(700))),
            Duration::from_millis(700)
        );
        assert_eq!(
            p.backoff(0, Some(Duration::from_secs(60))),
            Duration::from_millis(1000)
        );
    }

    #[test]
    fn debug_redacts_the_key() {
        let p = OpenAiPlanner::with_api_key(OpenAiConfig::default(), Some("sk-secret-123".into()))
            .unwrap();
        let dbg = format!("{p:?}");
        assert!(!dbg.contains("sk-secret-123"), "{dbg}");
        assert!(dbg.contains("[redacted]"));
        assert_eq!(p.redact("echo sk-secret-123 back"), "echo [redacted] back");
    }

    #[test]
    fn missing_key_variable_is_named() {
        let cfg = OpenAiConfig {
            api_key_env: "SFCO_TEST_SURELY_UNSET_KEY_VAR".into(),
            ..Default::default()
        };
        let e = OpenAiPlanner::new(cfg).unwrap_err();
        assert!(
            e.to_string().contains("SFCO_TEST_SURELY_UNSET_KEY_VAR"),
            "{e}"
        );
        assert!(!e.retryable());
    }
}
