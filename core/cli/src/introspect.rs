//! `trocar topics` and `trocar echo`: a running workspace looked at from
//! the terminal over Zenoh (as `ros2 topic list` / `ros2 topic echo` do),
//! with the same credentials and access control as `trocar safety`
//! (`--secure DIR`, as `operator` by default; or `--insecure`). Both only
//! read: they publish nothing and declare no liveliness token.

use std::collections::BTreeMap;
use std::sync::mpsc::{RecvTimeoutError, channel};
use std::time::{Duration, Instant};

use trocar_runtime::security::OPERATOR;
use zenoh::Wait as _;

use crate::error::{CliError, CliResult};
use crate::network::ZenohArgs;

/// Arguments of `trocar topics`.
#[derive(Debug, clap::Args)]
pub(crate) struct TopicsArgs {
    /// The workspace's name (its `name`, not the file).
    #[arg(long, value_name = "NAME")]
    workspace: String,
    /// How long to listen, s.
    #[arg(long, value_name = "S", default_value_t = 2.0)]
    duration: f64,
    /// One JSON object (docs/cli.md).
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// Arguments of `trocar echo`.
#[derive(Debug, clap::Args)]
pub(crate) struct EchoArgs {
    /// The key: `trocar/<workspace>/<instance>/<port>`, or
    /// `<instance>/<port>` with `--workspace`; `*` and `**` match as in Zenoh.
    key: String,
    /// The workspace's name, when KEY is `<instance>/<port>`.
    #[arg(long, value_name = "NAME")]
    workspace: Option<String>,
    /// Stop after this many messages.
    #[arg(long, value_name = "N")]
    count: Option<u64>,
    /// Stop after this many seconds (default: with --count, or never).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// One JSON object per line: `key`, `type`, `message`.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// One key as `trocar topics` saw it.
#[derive(Debug, Default)]
struct Seen {
    messages: u64,
    bytes: u64,
    /// The message type (by its header), or why the payload has none.
    ty: String,
}

/// A received sample: its key and payload.
type Sample = (String, Vec<u8>);

/// Subscribes to `key` on a session opened with `zenoh`'s options; the
/// samples arrive on the returned channel.
fn listen(
    zenoh: &ZenohArgs,
    key: &str,
) -> CliResult<(
    zenoh::Session,
    zenoh::pubsub::Subscriber<()>,
    std::sync::mpsc::Receiver<Sample>,
)> {
    let opts = zenoh.options(None, Some(OPERATOR), None)?;
    let session = trocar_zenoh::open(&opts).map_err(|e| CliError(e.to_string()))?;
    let (tx, rx) = channel();
    let subscriber = session
        .declare_subscriber(key.to_string())
        .callback(move |s| {
            let _ = tx.send((
                s.key_expr().to_string(),
                s.payload().to_bytes().into_owned(),
            ));
        })
        .wait()
        .map_err(|e| CliError(format!("cannot subscribe to `{key}`: {e}")))?;
    Ok((session, subscriber, rx))
}

/// The message type a payload says it is.
fn type_of(bytes: &[u8]) -> String {
    match trocar_msg::peek(bytes) {
        Ok((t, _)) => trocar_msg::type_name(t).to_string(),
        Err(e) => format!("not a trocar message ({e})"),
    }
}

fn seconds(what: &str, s: f64) -> CliResult<Duration> {
    if s.is_finite() && s > 0.0 && s <= 86_400.0 {
        Ok(Duration::from_secs_f64(s))
    } else {
        Err(CliError(format!(
            "{what} {s}: a number of seconds, more than 0 and at most 86400"
        )))
    }
}

/// `trocar topics`: every key of the workspace that carries messages
/// within `--duration`, with its type, count, rate and mean size.
pub(crate) fn run_topics(a: &TopicsArgs) -> CliResult {
    let span = seconds("--duration", a.duration)?;
    let key = format!("trocar/{}/**", a.workspace);
    let (_session, _subscriber, rx) = listen(&a.zenoh, &key)?;
    let mut seen: BTreeMap<String, Seen> = BTreeMap::new();
    let end = Instant::now() + span;
    while let Some(left) = end.checked_duration_since(Instant::now()) {
        match rx.recv_timeout(left) {
            Ok((k, bytes)) => {
                let s = seen.entry(k).or_default();
                if s.messages == 0 {
                    s.ty = type_of(&bytes);
                }
                s.messages += 1;
                s.bytes += bytes.len() as u64;
            }
            Err(RecvTimeoutError::Timeout) => break,
            Err(RecvTimeoutError::Disconnected) => break,
        }
    }
    let secs = span.as_secs_f64();
    #[allow(clippy::cast_precision_loss, reason = "counts to rates")]
    let rate = |s: &Seen| s.messages as f64 / secs;
    #[allow(clippy::cast_precision_loss, reason = "a mean size")]
    let mean = |s: &Seen| s.bytes as f64 / s.messages.max(1) as f64;
    if a.json {
        let keys: Vec<_> = seen
            .iter()
            .map(|(k, s)| {
                serde_json::json!({"key": k, "type": s.ty, "messages": s.messages,
                                   "rate_hz": rate(s), "mean_bytes": mean(s)})
            })
            .collect();
        let out = serde_json::json!({"workspace": a.workspace, "listened_s": secs, "keys": keys});
        let text = serde_json::to_string_pretty(&out).map_err(|e| CliError(e.to_string()))?;
        println!("{text}");
        return Ok(());
    }
    if seen.is_empty() {
        println!(
            "nothing on {key} in {secs} s: is workspace `{}` running, and reachable with these --connect endpoints?",
            a.workspace
        );
        return Ok(());
    }
    let width = seen.keys().map(String::len).max().unwrap_or(3);
    println!(
        "{:width$}  {:<14} {:>8} {:>10} {:>8}",
        "key", "type", "messages", "rate", "bytes"
    );
    for (k, s) in &seen {
        println!(
            "{k:width$}  {:<14} {:>8} {:>7.1} Hz {:>8.0}",
            s.ty,
            s.messages,
            rate(s),
            mean(s)
        );
    }
    println!("listened {secs} s on {key}");
    Ok(())
}

/// `trocar echo`: the messages on a key, decoded, as they arrive.
pub(crate) fn run_echo(a: &EchoArgs) -> CliResult {
    let key = match (&a.workspace, a.key.starts_with("trocar/")) {
        (_, true) => a.key.clone(),
        (Some(ws), false) => format!("trocar/{ws}/{}", a.key),
        (None, false) => {
            return Err(CliError(format!(
                "`{}`: give the whole key (trocar/<workspace>/<instance>/<port>) or --workspace NAME",
                a.key
            )));
        }
    };
    let deadline = a
        .duration
        .map(|s| seconds("--duration", s))
        .transpose()?
        .map(|d| Instant::now() + d);
    if a.count == Some(0) {
        return Err(CliError("--count 0: give 1 or more".into()));
    }
    let (_session, _subscriber, rx) = listen(&a.zenoh, &key)?;
    let mut printed = 0u64;
    let mut undecodable = 0u64;
    loop {
        let wait = deadline.map_or(Duration::from_secs(3600), |d| {
            d.saturating_duration_since(Instant::now())
        });
        if wait.is_zero() {
            break;
        }
        let (k, bytes) = match rx.recv_timeout(wait) {
            Ok(s) => s,
            Err(RecvTimeoutError::Timeout) if deadline.is_none() => continue,
            Err(_) => break,
        };
        match trocar_msg::json::to_json(&bytes) {
            Ok(m) => {
                let ty = type_of(&bytes);
                if a.json {
                    println!(
                        "{}",
                        serde_json::json!({"key": k, "type": ty, "message": m})
                    );
                } else {
                    println!("{k} ({ty}): {m}");
                }
                printed += 1;
            }
            Err(e) => {
                undecodable += 1;
                eprintln!(
                    "{k}: {} bytes that are not a trocar message: {e}",
                    bytes.len()
                );
            }
        }
        if a.count.is_some_and(|n| printed >= n) {
            break;
        }
    }
    if printed == 0 {
        return Err(CliError(format!(
            "nothing decodable on {key}{}: is the workspace running, the key right (trocar topics lists them), and the endpoint reachable?",
            if undecodable > 0 {
                format!(" ({undecodable} undecodable payloads)")
            } else {
                String::new()
            }
        )));
    }
    Ok(())
}
