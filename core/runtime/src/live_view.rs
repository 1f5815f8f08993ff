//! The workspace's `[foxglove]` table: the run served live over the
//! Foxglove WebSocket protocol by one of its sink-loggers, as
//! `trocar run --foxglove ADDR` does (the flag wins over the table).
//!
//! ```toml
//! [foxglove]
//! listen = "127.0.0.1:8765"   # the default
//! logger = "logger"           # the sink-logger that serves (default: the first)
//! ```

use std::net::SocketAddr;
use std::ops::Range;

use serde::Deserialize;
use toml::Spanned;

use crate::error::Problem;
use crate::workspace::{Instance, Location};

/// The address served when `listen` is left out.
pub const DEFAULT_LISTEN: &str = "127.0.0.1:8765";

/// `[foxglove]` as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct FoxgloveSpec {
    listen: Option<Spanned<String>>,
    logger: Option<Spanned<String>>,
}

/// The live view a workspace asks for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LiveView {
    /// Where it listens (`host:port`).
    pub listen: String,
    /// The sink-logger instance that serves it.
    pub logger: String,
    /// Where the table is.
    pub at: Location,
}

/// The checked table, or `None` without one (problems pushed: an address
/// that is not `host:port`, a logger that is not a sink-logger instance).
pub(crate) fn parse(
    spec: Option<&Spanned<FoxgloveSpec>>,
    instances: &[Instance],
    at: &dyn Fn(Range<usize>) -> Location,
    problem: &dyn Fn(Range<usize>, String) -> Problem,
    problems: &mut Vec<Problem>,
) -> Option<LiveView> {
    let table = spec?;
    let s = table.get_ref();
    let listen = match &s.listen {
        Some(l) => {
            if l.get_ref().parse::<SocketAddr>().is_err() {
                problems.push(problem(
                    l.span(),
                    format!(
                        "listen = \"{}\": give an IP address and port, e.g. \"{DEFAULT_LISTEN}\"",
                        l.get_ref()
                    ),
                ));
            }
            l.get_ref().clone()
        }
        None => DEFAULT_LISTEN.to_string(),
    };
    let loggers: Vec<&str> = instances
        .iter()
        .filter(|i| i.plugin == "sink-logger")
        .map(|i| i.name.as_str())
        .collect();
    let logger = match &s.logger {
        Some(l) if loggers.contains(&l.get_ref().as_str()) => l.get_ref().clone(),
        Some(l) => {
            problems.push(problem(
                l.span(),
                format!(
                    "logger = \"{}\": the live view is served by a sink-logger instance; {}",
                    l.get_ref(),
                    if loggers.is_empty() {
                        "this workspace has none (add one: docs/logs.md)".to_string()
                    } else {
                        format!("name one of: {}", loggers.join(", "))
                    }
                ),
            ));
            return None;
        }
        None => {
            let Some(first) = loggers.first() else {
                problems.push(problem(
                    table.span(),
                    "[foxglove]: the live view is served by a sink-logger instance, and this workspace has none (add one: docs/logs.md)".into(),
                ));
                return None;
            };
            (*first).to_string()
        }
    };
    Some(LiveView {
        listen,
        logger,
        at: at(table.span()),
    })
}
