//! Recording and replay of planner exchanges.
//!
//! [`Recording`] wraps any planner and appends one JSON line per exchange to a file
//! (`--record FILE`): `{request_hash, prompt, reply, usage, latency_ms, planner,
//! provider_usage}`. [`ReplayPlanner`] (`--replay FILE`) answers from such a file: it
//! looks the request up by its hash (SHA-256 over the canonical prompt messages, so robot,
//! episode and request ids do not matter), parses the recorded reply through
//! [`sfco_planner::reply`] and returns the recorded usage and planner name, so a replayed run
//! gives exactly the plans of the recorded one. The same prompt recorded several times is
//! answered in recorded order (the last answer repeats once they are used up).
//!
//! Failed exchanges that reached a model are recorded too, in the same file: the prompt,
//! every raw reply (`replies`: the first and the repaired one), the tokens spent and
//! `error` (`kind`, e.g. `invalid_after_repair` or `timeout`, the message and whether it
//! was retryable). Replaying such a line gives the same error (message and
//! retryability) again, in its turn among the answers to that prompt. Requests that
//! never reached a model (busy, superseded, over the context window) are not recorded.
//!
//! The hash is over the prompt that was sent: for a prompt the `openai` planner cut to
//! its `context_tokens`, [`ReplayPlanner::with_openai`] looks the cut prompt up too.

use crate::backend::{
    Backend, BoxFuture, Exchange, Failed, PlanError, PlanFuture, ProviderUsage, TracedFuture,
};
use crate::openai::{OpenAiConfig, OpenAiPlanner};
use serde::{Deserialize, Serialize};
use sfco_planner::prompt::{build_messages, request_hash, ChatMessage};
use sfco_planner::reply::parse_reply_for;
use sfco_shared::msg::{PlanRequest, Usage};
use std::collections::HashMap;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// One line of a recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordLine {
    pub request_hash: String,
    /// The prompt messages (of the first call; the hash is computed over them).
    pub prompt: Vec<ChatMessage>,
    /// The raw reply the plan was parsed from.
    pub reply: String,
    pub usage: Usage,
    pub latency_ms: f64,
    pub planner: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub provider_usage: Option<ProviderUsage>,
    /// Every raw reply of a failed exchange, in order (`reply` is the last one).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub replies: Vec<String>,
    /// Why the exchange failed; None for a plan.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<RecordedError>,
}

/// The error of a failed exchange, as recorded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordedError {
    /// [`PlanError::kind`].
    pub kind: String,
    pub message: String,
    pub retryable: bool,
}

impl RecordedError {
    fn of(e: &PlanError) -> Self {
        RecordedError {
            kind: e.kind().to_owned(),
            message: e.to_string(),
            retryable: e.retryable(),
        }
    }

    /// The error it stands for.
    pub fn to_error(&self) -> PlanError {
        PlanError::Recorded {
            kind: self.kind.clone(),
            message: self.message.clone(),
            retryable: self.retryable,
        }
    }
}

/// A planner wrapper that records every exchange.
#[derive(Debug)]
pub struct Recording<P> {
    inner: P,
    path: PathBuf,
    file: Mutex<File>,
}

impl<P: Backend> Recording<P> {
    /// Wraps `inner`, appending to `path` (created when missing).
    pub fn new(inner: P, path: impl Into<PathBuf>) -> Result<Self, PlanError> {
        let path = path.into();
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|source| PlanError::Record {
                path: path.clone(),
                source,
            })?;
        Ok(Self {
            inner,
            path,
            file: Mutex::new(file),
        })
    }

    pub fn inner(&self) -> &P {
        &self.inner
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn append(&self, ex: &Exchange) -> Result<(), PlanError> {
        self.write(&RecordLine {
            request_hash: request_hash(&ex.messages),
            prompt: ex.messages.clone(),
            reply: ex.reply.clone(),
            usage: ex.plan.usage,
            latency_ms: ex.plan.usage.latency_ms,
            planner: ex.plan.planner.clone(),
            provider_usage: ex.provider_usage,
            replies: Vec::new(),
            error: None,
        })
    }

    /// Appends a failed exchange, when it reached a model.
    fn append_failed(&self, failed: &Failed) -> Result<(), PlanError> {
        let Some(trace) = &failed.trace else {
            return Ok(());
        };
        self.write(&RecordLine {
            request_hash: request_hash(&trace.messages),
            prompt: trace.messages.clone(),
            reply: trace.replies.last().cloned().unwrap_or_default(),
            usage: trace.usage,
            latency_ms: trace.usage.latency_ms,
            planner: self.inner.name(),
            provider_usage: trace.provider_usage,
            replies: trace.replies.clone(),
            error: Some(RecordedError::of(&failed.error)),
        })
    }

    fn write(&self, line: &RecordLine) -> Result<(), PlanError> {
        let mut text = serde_json::to_string(line).map_err(|e| PlanError::Record {
            path: self.path.clone(),
            source: std::io::Error::other(e),
        })?;
        text.push('\n');
        let mut file = self.file.lock().map_err(|_| PlanError::Record {
            path: self.path.clone(),
            source: std::io::Error::other("the recording lock is poisoned"),
        })?;
        file.write_all(text.as_bytes())
            .and_then(|()| file.flush())
            .map_err(|source| PlanError::Record {
                path: self.path.clone(),
                source,
            })
    }
}

impl<P: Backend> Backend for Recording<P> {
    fn name(&self) -> String {
        self.inner.name()
    }

    fn plan<'a>(&'a self, req: &'a PlanRequest) -> PlanFuture<'a> {
        Box::pin(async move { self.plan_exchange(req).await.map(|e| e.plan) })
    }

    fn plan_exchange<'a>(&'a self, req: &'a PlanRequest) -> BoxFuture<'a, Exchange> {
        Box::pin(async move { self.plan_traced(req).await.map_err(|f| f.error) })
    }

    fn plan_traced<'a>(&'a self, req: &'a PlanRequest) -> TracedFuture<'a> {
        Box::pin(async move {
            match self.inner.plan_traced(req).await {
                Ok(ex) => {
                    self.append(&ex)?;
                    Ok(ex)
                }
                Err(failed) => {
                    // The planner's error is the answer; a recording that cannot be
                    // written is logged.
                    if let Err(e) = self.append_failed(&failed) {
                        tracing::warn!(%e, "failed exchange not recorded");
                    }
                    Err(failed)
                }
            }
        })
    }

    fn llm_metrics(&self) -> Option<crate::metrics::LlmMetrics> {
        self.inner.llm_metrics()
    }
}

/// Recorded answers of one prompt, and how many were served.
#[derive(Debug)]
struct Entry {
    lines: Vec<RecordLine>,
    served: usize,
}

/// A planner answering from a recording.
#[derive(Debug)]
pub struct ReplayPlanner {
    path: PathBuf,
    entries: Mutex<HashMap<String, Entry>>,
    /// The openai settings the recording was made with, for prompts cut to fit them.
    openai: Option<OpenAiConfig>,
}

impl ReplayPlanner {
    /// Loads a recording; every line must parse and its hash must match its prompt.
    pub fn load(path: impl Into<PathBuf>) -> Result<Self, PlanError> {
        let path = path.into();
        let text = std::fs::read_to_string(&path).map_err(|e| PlanError::ReplayFile {
            path: path.clone(),
            message: e.to_string(),
        })?;
        let mut entries: HashMap<String, Entry> = HashMap::new();
        for (n, raw) in text.lines().enumerate() {
            if raw.trim().is_empty() {
                continue;
            }
            let line: RecordLine =
                serde_json::from_str(raw).map_err(|e| PlanError::ReplayFile {
                    path: path.clone(),
                    message: format!("line {}: {e}", n + 1),
                })?;
            let hash = request_hash(&line.prompt);
            if hash != line.request_hash {
                return Err(PlanError::ReplayFile {
                    path,
                    message: format!(
                        "line {}: request_hash {} does not match its prompt (hash {hash})",
                        n + 1,
                        line.request_hash
                    ),
                });
            }
            entries
                .entry(hash)
                .or_insert_with(|| Entry {
                    lines: Vec::new(),
                    served: 0,
                })
                .lines
                .push(line);
        }
        Ok(Self {
            path,
            entries: Mutex::new(entries),
            openai: None,
        })
    }

    /// Also answers prompts as the `openai` planner with `cfg` sent them (cut to fit its
    /// `context_tokens`).
    pub fn with_openai(mut self, cfg: OpenAiConfig) -> Self {
        self.openai = Some(cfg);
        self
    }

    /// Number of distinct prompts recorded.
    pub fn len(&self) -> usize {
        self.entries.lock().map_or(0, |e| e.len())
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn next_line(&self, hash: &str) -> Result<RecordLine, PlanError> {
        let mut entries = self.entries.lock().map_err(|_| PlanError::ReplayFile {
            path: self.path.clone(),
            message: "the replay lock is poisoned".into(),
        })?;
        let entry = entries
            .get_mut(hash)
            .ok_or_else(|| PlanError::NoReplayEntry {
                hash: hash.to_owned(),
                path: self.path.clone(),
            })?;
        let i = entry.served.min(entry.lines.len().saturating_sub(1));
        entry.served += 1;
        entry
            .lines
            .get(i)
            .cloned()
            .ok_or_else(|| PlanError::NoReplayEntry {
                hash: hash.to_owned(),
                path: self.path.clone(),
            })
    }

    fn replay(&self, req: &PlanRequest) -> Result<Exchange, PlanError> {
        let mut messages = build_messages(req);
        if let Some(cfg) = &self.openai {
            let fitted = OpenAiPlanner::fit_prompt(cfg, req);
            let known = |m: &[sfco_planner::prompt::ChatMessage]| {
                self.entries
                    .lock()
                    .is_ok_and(|e| e.contains_key(&request_hash(m)))
            };
            if fitted.cut && !known(&messages) && known(&fitted.messages) {
                messages = fitted.messages;
            }
        }
        let line = self.next_line(&request_hash(&messages))?;
        if let Some(error) = &line.error {
            return Err(error.to_error());
        }
        let body = parse_reply_for(&line.reply, req)?;
        Ok(Exchange {
            plan: body.into_plan(line.usage, line.planner),
            messages,
            reply: line.reply,
            provider_usage: line.provider_usage,
        })
    }
}

impl Backend for ReplayPlanner {
    fn name(&self) -> String {
        "replay".into()
    }

    fn plan<'a>(&'a self, req: &'a PlanRequest) -> PlanFuture<'a> {
        Box::pin(std::future::ready(self.replay(req).map(|e| e.plan)))
    }

    fn plan_exchange<'a>(&'a self, req: &'a PlanRequest) -> BoxFuture<'a, Exchange> {
        Box::pin(std::future::ready(self.replay(req)))
    }
}
