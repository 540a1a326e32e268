//! `sfco-net`: the process plumbing every SFCo-Nav binary shares: the Zenoh session
//! from the command line, SIGINT/SIGTERM, tracing, liveliness waits, free ports for tests.
//!
//! Zenoh settings precedence: zenoh's defaults < the json5 file (`--zenoh-config FILE`,
//! else `ZENOH_CONFIG`) < `--mode`, `--listen`, `--connect` and `--no-multicast` flags.

use std::path::{Path, PathBuf};
use thiserror::Error;

/// Why a session could not be configured or opened.
#[derive(Debug, Error)]
pub enum NetError {
    #[error("zenoh config {path}: {message}")]
    File { path: PathBuf, message: String },
    #[error("--mode must be peer or client, got {0:?}")]
    Mode(String),
    #[error("zenoh config {key} = {value}: {message}")]
    Setting {
        key: String,
        value: String,
        message: String,
    },
    #[error("cannot open zenoh session: {0}")]
    Open(String),
    #[error("liveliness query {key}: {message}")]
    Liveliness { key: String, message: String },
}

/// Connection settings every binary accepts on its command line.
#[derive(Debug, Clone, Default, PartialEq, clap::Args)]
pub struct NetArgs {
    /// Zenoh json5 config file (default: $ZENOH_CONFIG, else zenoh's defaults).
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<std::path::PathBuf>,
    /// Zenoh mode: peer or client (a router is zenohd's job).
    #[arg(long, value_name = "MODE")]
    pub mode: Option<String>,
    /// Endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Endpoint to connect to, e.g. tcp/10.0.0.5:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Turn multicast scouting off.
    #[arg(long)]
    pub no_multicast: bool,
}

fn json_list(items: &[String]) -> String {
    serde_json::to_string(items).unwrap_or_else(|_| "[]".into())
}

/// Builds the zenoh config for `args`.
pub fn zenoh_config(args: &NetArgs) -> Result<zenoh::Config, NetError> {
    let mut cfg = match &args.zenoh_config {
        Some(path) => load(path)?,
        None => match std::env::var_os("ZENOH_CONFIG") {
            Some(path) => load(Path::new(&path))?,
            None => zenoh::Config::default(),
        },
    };
    let set = |cfg: &mut zenoh::Config, key: &str, value: String| {
        cfg.insert_json5(key, &value)
            .map_err(|e| NetError::Setting {
                key: key.to_owned(),
                message: e.to_string(),
                value,
            })
    };
    if let Some(mode) = &args.mode {
        if !matches!(mode.as_str(), "peer" | "client") {
            return Err(NetError::Mode(mode.clone()));
        }
        set(&mut cfg, "mode", format!("{mode:?}"))?;
    }
    if !args.listen.is_empty() {
        set(&mut cfg, "listen/endpoints", json_list(&args.listen))?;
    }
    if !args.connect.is_empty() {
        set(&mut cfg, "connect/endpoints", json_list(&args.connect))?;
    }
    if args.no_multicast {
        set(&mut cfg, "scouting/multicast/enabled", "false".into())?;
    }
    if !is_set(&cfg, "connect/retry") {
        set(&mut cfg, "connect/retry", RECONNECT.into())?;
    }
    Ok(cfg)
}

/// How a session retries a link it lost, unless the config file says: after 250 ms, then
/// every 500 ms, then every second. Zenoh's own default waits 1 s, then doubles up to
/// 4 s, so an edge or a replica finds a router that was down for a few seconds up to 4 s
/// after it is back; with this, within a second.
pub const RECONNECT: &str =
    "{ period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2.0 }";

/// Whether `key` has a value in `cfg` (zenoh's defaults leave it null).
fn is_set(cfg: &zenoh::Config, key: &str) -> bool {
    cfg.get_json(key).is_ok_and(|v| v != "null")
}

fn load(path: &Path) -> Result<zenoh::Config, NetError> {
    zenoh::Config::from_file(path).map_err(|e| NetError::File {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// A loopback-only peer config: listens on `listen` (if any), connects to `connect`,
/// no multicast, no gossip beyond the given links. For tests and the in-process eval.
pub fn loopback(listen: Option<u16>, connect: &[u16]) -> Result<zenoh::Config, NetError> {
    zenoh_config(&NetArgs {
        zenoh_config: None,
        mode: Some("peer".into()),
        // Port 0: an ephemeral port, still on loopback only.
        listen: vec![format!("tcp/127.0.0.1:{}", listen.unwrap_or(0))],
        connect: connect
            .iter()
            .map(|p| format!("tcp/127.0.0.1:{p}"))
            .collect(),
        no_multicast: true,
    })
}

/// A TCP port that was free a moment ago on 127.0.0.1.
pub fn free_port() -> std::io::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// Opens a zenoh session for `args`.
pub async fn open(args: &NetArgs) -> Result<zenoh::Session, NetError> {
    let cfg = zenoh_config(args)?;
    zenoh::open(cfg)
        .await
        .map_err(|e| NetError::Open(e.to_string()))
}

/// Resolves on SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = term => {},
    }
}

/// Sets up `tracing` from `RUST_LOG` (default `info,zenoh=warn`), logging to stderr so
/// stdout stays machine-readable.
pub fn init_tracing() {
    use tracing_subscriber::EnvFilter;
    let filter =
        EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info,zenoh=warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Waits until a liveliness token matching `key` is alive, polling every 50 ms; false
/// when `timeout` passes first.
pub async fn wait_for_token(
    session: &zenoh::Session,
    key: &str,
    timeout: std::time::Duration,
) -> Result<bool, NetError> {
    let deadline = tokio::time::Instant::now() + timeout;
    loop {
        let replies = session
            .liveliness()
            .get(key)
            .timeout(std::time::Duration::from_millis(500))
            .await
            .map_err(|e| NetError::Liveliness {
                key: key.to_owned(),
                message: e.to_string(),
            })?;
        if let Ok(Ok(reply)) = tokio::time::timeout_at(deadline, replies.recv_async()).await {
            if reply.result().is_ok() {
                return Ok(true);
            }
        }
        if tokio::time::Instant::now() >= deadline {
            return Ok(false);
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links_are_retried_within_a_second_unless_the_file_says_otherwise() {
        let cfg = zenoh_config(&NetArgs::default()).unwrap();
        let retry: serde_json::Value =
            serde_json::from_str(&cfg.get_json("connect/retry").unwrap()).unwrap();
        assert_eq!(retry["period_init_ms"], 250, "{retry}");
        assert_eq!(retry["period_max_ms"], 1000, "{retry}");

        let dir = std::env::temp_dir().join(format!("sfco-net-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("retry.json5");
        std::fs::write(&file, "{ connect: { retry: { period_max_ms: 8000 } } }").unwrap();
        let cfg = zenoh_config(&NetArgs {
            zenoh_config: Some(file),
            ..NetArgs::default()
        })
        .unwrap();
        let retry: serde_json::Value =
            serde_json::from_str(&cfg.get_json("connect/retry").unwrap()).unwrap();
        assert_eq!(retry["period_max_ms"], 8000, "{retry}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
