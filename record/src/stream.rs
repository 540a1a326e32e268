//! Recording streams and the names in them: the application id, the step timeline, the
//! entity path of an episode's entity, the sinks (file, viewer), and the few log calls
//! every recording side uses (a failed log is a warning, never an error).

use anyhow::{anyhow, Context};
use rerun::external::re_uri::ProxyUri;
use rerun::{EntityPath, EntityPathPart, RecordingStream, RecordingStreamBuilder};
use std::path::Path;
use std::str::FromStr;

/// Rerun application id of every SFCo-Nav recording.
pub const APP_ID: &str = "sfco_nav";

/// Name of the step timeline.
pub const STEP: &str = "step";

/// `host:port` or a full `rerun+http://host:port/proxy` URL, as a proxy URL string.
pub fn proxy_url(addr: &str) -> String {
    if addr.contains("://") {
        addr.to_owned()
    } else {
        format!("rerun+http://{addr}/proxy")
    }
}

/// Creates the folder a file goes into, naming the folder when it cannot.
fn create_parent(path: &Path) -> anyhow::Result<()> {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => {
            std::fs::create_dir_all(dir).with_context(|| {
                format!(
                    "cannot create the folder {} for {}",
                    dir.display(),
                    path.display()
                )
            })
        }
        _ => Ok(()),
    }
}

fn file_sink(path: &Path) -> anyhow::Result<rerun::sink::FileSink> {
    create_parent(path)?;
    // FileSinkError's own message already holds the OS error and the path.
    rerun::sink::FileSink::new(path).map_err(|e| anyhow!("rerun recording file: {e}"))
}

/// Opens a recording stream with the sinks `rrd` and/or `rerun` ask for (None: both off).
/// The folder of `rrd` is created when missing.
pub fn open_stream(
    rrd: Option<&Path>,
    rerun: Option<&str>,
    recording_id: Option<&str>,
) -> anyhow::Result<Option<RecordingStream>> {
    if rrd.is_none() && rerun.is_none() {
        return Ok(None);
    }
    let mut builder = RecordingStreamBuilder::new(APP_ID);
    if let Some(id) = recording_id {
        builder = builder.recording_id(id.to_owned());
    }
    let grpc = |addr: &str| {
        let url = proxy_url(addr);
        ProxyUri::from_str(&url)
            .map(rerun::sink::GrpcSink::new)
            .map_err(|e| anyhow!("--rerun {addr:?}: not a rerun proxy address ({e})"))
    };
    let rec = match (rrd, rerun) {
        (Some(path), None) => builder.set_sinks((file_sink(path)?,)),
        (None, Some(addr)) => builder.set_sinks((grpc(addr)?,)),
        (Some(path), Some(addr)) => builder.set_sinks((file_sink(path)?, grpc(addr)?)),
        (None, None) => return Ok(None),
    }
    .map_err(|e| anyhow!("rerun recording: {e}"))?;
    Ok(Some(rec))
}

/// The entity path `{episode}/{rest}`; the episode id is one path part, escaped as needed.
pub fn entity(episode: &str, rest: &str) -> EntityPath {
    let mut parts = vec![EntityPathPart::new(episode)];
    parts.extend(
        rest.split('/')
            .filter(|p| !p.is_empty())
            .map(EntityPathPart::new),
    );
    EntityPath::new(parts)
}

/// The file name of an episode's recording: its id, with anything but `[A-Za-z0-9_.-]`
/// replaced by `_`.
pub fn episode_file(episode: &str) -> String {
    let safe: String = episode
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '_' | '.' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("{safe}.rrd")
}

/// The stream of one episode's own file, `dir/<episode_file>`.
pub(crate) fn open_episode_file(
    dir: &Path,
    recording_id: Option<&str>,
    episode: &str,
) -> anyhow::Result<RecordingStream> {
    let path = dir.join(episode_file(episode));
    let mut builder = RecordingStreamBuilder::new(APP_ID);
    if let Some(id) = recording_id {
        builder = builder.recording_id(format!("{id}-{episode}"));
    }
    builder
        .set_sinks((file_sink(&path)?,))
        .map_err(|e| anyhow!("rerun recording {}: {e}", path.display()))
}

/// Sets the step timeline to `step`, right before the logs of that step (timeline state
/// is per thread).
pub fn at(rec: &RecordingStream, step: u32) {
    rec.set_time_sequence(STEP, i64::from(step));
}

/// Logs `what` at `{episode}/{rest}` on the current timeline.
pub fn log<A: ?Sized + rerun::AsComponents>(
    rec: &RecordingStream,
    episode: &str,
    rest: &str,
    what: &A,
) {
    if let Err(e) = rec.log(entity(episode, rest), what) {
        tracing::warn!(%e, rest, "rerun log failed");
    }
}

/// Logs `what` at `{episode}/{rest}` as static data.
pub fn log_static<A: ?Sized + rerun::AsComponents>(
    rec: &RecordingStream,
    episode: &str,
    rest: &str,
    what: &A,
) {
    if let Err(e) = rec.log_static(entity(episode, rest), what) {
        tracing::warn!(%e, rest, "rerun log failed");
    }
}

/// Logs one scalar at `{episode}/{rest}`; a value that is not finite is skipped.
pub fn scalar(rec: &RecordingStream, episode: &str, rest: &str, v: f64) {
    if v.is_finite() {
        log(rec, episode, rest, &rerun::Scalars::single(v));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entity_paths_keep_the_episode_as_one_part() {
        assert_eq!(
            entity("4332_0", "bridge/confidence").to_string(),
            "/4332_0/bridge/confidence"
        );
        assert_eq!(entity("a/b", "x").len(), 2);
    }

    #[test]
    fn episode_files_are_safe_names() {
        assert_eq!(episode_file("4332_0"), "4332_0.rrd");
        assert_eq!(episode_file("../a b"), ".._a_b.rrd");
    }

    #[test]
    fn proxy_urls() {
        assert_eq!(
            proxy_url("127.0.0.1:9876"),
            "rerun+http://127.0.0.1:9876/proxy"
        );
        assert_eq!(
            proxy_url("rerun+http://h:1/proxy"),
            "rerun+http://h:1/proxy"
        );
        assert!(ProxyUri::from_str(&proxy_url("127.0.0.1:9876")).is_ok());
    }

    #[test]
    fn a_file_in_a_missing_folder_gets_its_folder_and_an_unwritable_one_is_named() {
        let base = std::env::temp_dir().join(format!("sfco-rec-unit-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        let file = base.join("a/b/run.rrd");
        let rec = open_stream(Some(&file), None, None).unwrap().unwrap();
        drop(rec);
        assert!(file.exists());
        // A folder that cannot be made: its would-be parent is a file.
        let blocked = file.join("x.rrd");
        let err = format!("{:#}", open_stream(Some(&blocked), None, None).unwrap_err());
        assert!(err.contains("cannot create the folder"), "{err}");
        assert!(err.contains(&file.display().to_string()), "{err}");
        let _ = std::fs::remove_dir_all(&base);
    }
}
