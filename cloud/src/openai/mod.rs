//! The `openai` planner: any OpenAI-compatible chat-completions endpoint (OpenAI,
//! DeepSeek, vLLM, Ollama, llama.cpp server), through reqwest. A thin async shell around
//! the pure [`sfco_planner::prompt`] and [`sfco_planner::reply`].
//!
//! - POST `{base_url}/chat/completions` with `response_format: {"type": "json_object"}`,
//!   `temperature` and `max_tokens` from the config, and `Authorization: Bearer <key>`
//!   when a key is configured. The key is read from the environment variable named by
//!   `api_key_env` (an empty name means no key, for local servers), is never logged and
//!   is redacted from `Debug` and from every error.
//! - Each call has its own timeout (`timeout_ms`). 429, 5xx, timeouts and broken
//!   connections are retried up to `max_retries` times with exponential backoff
//!   (`backoff_ms * 2^n`, capped at `backoff_max_ms`); a `Retry-After` header (seconds)
//!   replaces the computed delay, under the same cap. Other 4xx fail at once.
//! - A reply that is not a valid plan gets exactly one repair re-ask (the bad reply and
//!   the validation error are sent back); if that is invalid too, the error names both
//!   problems.
//! - L-Tok: prompt tokens of every call that reached the server (a response or a
//!   timeout; connection failures are not counted) plus completion tokens of every reply
//!   received, counted with [`crate::tokens`]. The provider's own `usage` is summed and
//!   kept in [`Exchange::provider_usage`] (and in recordings).

pub mod config;

pub use config::{OpenAiConfig, OpenAiConfigError};

use crate::backend::{Backend, BoxFuture, Exchange, PlanError, PlanFuture, ProviderUsage};
use crate::metrics::LlmMetrics;
use crate::tokens::O200k;
use serde_json::{json, Value};
use sfco_planner::prompt::{build_messages, repair_messages, ChatMessage};
use sfco_planner::reply::parse_reply_for;
use sfco_planner::TokenCounter;
use sfco_shared::msg::{PlanRequest, Usage};
use std::time::{Duration, Instant};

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
}

/// One successful completion.
struct Completion {
    content: String,
    usage: Option<ProviderUsage>,
}

/// A failed call, with whether the prompt reached the server and the `Retry-After`.
struct Failure {
    error: PlanError,
    sent: bool,
    retry_after: Option<Duration>,
}

/// The `openai` planner.
#[derive(Debug, Clone)]
pub struct OpenAiPlanner {
    cfg: OpenAiConfig,
    url: String,
    client: reqwest::Client,
    api_key: Option<ApiKey>,
    metrics: Option<LlmMetrics>,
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
        Ok(Self {
            url: cfg.url(),
            cfg,
            client,
            api_key: api_key.filter(|k| !k.is_empty()).map(ApiKey),
            metrics: None,
        })
    }

    /// Counts every call, retry, repair and call latency into `metrics`.
    pub fn with_metrics(mut self, metrics: LlmMetrics) -> Self {
        self.metrics = Some(metrics);
        self
    }

    pub fn config(&self) -> &OpenAiConfig {
        &self.cfg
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

    fn body(&self, messages: &[ChatMessage]) -> Value {
        json!({
            "model": self.cfg.model,
            "messages": messages,
            "temperature": self.cfg.temperature,
            "max_tokens": self.cfg.max_tokens,
            "response_format": {"type": "json_object"},
        })
    }

    /// One HTTP call.
    async fn attempt(&self, body: &Value) -> Result<Completion, Failure> {
        let mut rb = self
            .client
            .post(&self.url)
            .timeout(Duration::from_millis(self.cfg.timeout_ms))
            .json(body);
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
        let usage = value
            .get("usage")
            .and_then(|u| serde_json::from_value::<ProviderUsage>(u.clone()).ok());
        Ok(Completion {
            content: content.to_owned(),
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

    /// One completion, with retries.
    async fn complete(
        &self,
        messages: &[ChatMessage],
        tally: &mut Tally,
    ) -> Result<String, PlanError> {
        let body = self.body(messages);
        let prompt_tokens = O200k.count_messages(messages);
        let mut retry = 0u32;
        loop {
            tally.calls += 1;
            let t0 = Instant::now();
            let attempt = self.attempt(&body).await;
            if let Some(m) = &self.metrics {
                m.call(t0.elapsed());
            }
            match attempt {
                Ok(c) => {
                    tally.prompt_tokens = tally.prompt_tokens.saturating_add(prompt_tokens);
                    tally.completion_tokens = tally
                        .completion_tokens
                        .saturating_add(O200k.count_text(&c.content));
                    if let Some(u) = c.usage {
                        tally
                            .provider
                            .get_or_insert_with(ProviderUsage::default)
                            .add(u);
                    }
                    return Ok(c.content);
                }
                Err(f) => {
                    if f.sent {
                        tally.prompt_tokens = tally.prompt_tokens.saturating_add(prompt_tokens);
                    }
                    if !f.error.retryable() {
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
                    if let Some(m) = &self.metrics {
                        m.retry();
                    }
                }
            }
        }
    }

    async fn exchange(&self, req: &PlanRequest) -> Result<Exchange, PlanError> {
        let t0 = Instant::now();
        let messages = build_messages(req);
        let mut tally = Tally::default();
        let first = self.complete(&messages, &mut tally).await?;
        let (body, reply) = match parse_reply_for(&first, req) {
            Ok(body) => (body, first),
            Err(e1) => {
                tracing::warn!(error = %e1, "invalid plan reply; asking once for a repair");
                if let Some(m) = &self.metrics {
                    m.repair();
                }
                let repair = repair_messages(&messages, &first, &e1);
                let second = self.complete(&repair, &mut tally).await?;
                match parse_reply_for(&second, req) {
                    Ok(body) => (body, second),
                    Err(e2) => {
                        return Err(PlanError::InvalidAfterRepair {
                            first: e1,
                            second: e2,
                        })
                    }
                }
            }
        };
        let usage = Usage {
            prompt_tokens: tally.prompt_tokens,
            completion_tokens: tally.completion_tokens,
            latency_ms: t0.elapsed().as_secs_f64() * 1e3,
            calls: tally.calls,
        };
        Ok(Exchange {
            plan: body.into_plan(usage, self.name()),
            messages,
            reply,
            provider_usage: tally.provider,
        })
    }
}

impl Backend for OpenAiPlanner {
    fn name(&self) -> String {
        format!("openai:{}", self.cfg.model)
    }

    fn plan<'a>(&'a self, req: &'a PlanRequest) -> PlanFuture<'a> {
        Box::pin(async move { self.exchange(req).await.map(|e| e.plan) })
    }

    fn plan_exchange<'a>(&'a self, req: &'a PlanRequest) -> BoxFuture<'a, Exchange> {
        Box::pin(self.exchange(req))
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
