//! The workspace's `[security]` table: where a distributed run's
//! credentials are, which nodes may engage and reset robots, and how old a
//! message from the network may be.

use std::collections::BTreeSet;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::Spanned;

use crate::error::Problem;
use crate::workspace::Location;

/// The name of the credential `trocar secure init` makes for people at the
/// console (`trocar safety`): always an operator.
pub const OPERATOR: &str = "operator";

/// Default largest age of a message from the network, ms.
pub const DEFAULT_MAX_AGE_MS: f64 = 500.0;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SecuritySpec {
    dir: Option<Spanned<String>>,
    #[serde(default)]
    operators: Vec<Spanned<String>>,
    max_age_ms: Option<Spanned<f64>>,
}

/// The `[security]` table, checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Security {
    /// The credentials directory (`trocar secure init … --out DIR`),
    /// resolved against the workspace file's directory.
    pub dir: Option<PathBuf>,
    /// Nodes whose instances and credentials may engage, reset and release
    /// a hold (besides the `operator` credential).
    pub operators: Vec<String>,
    /// Messages from the network sent longer ago than this (on the
    /// receiver's clock) are dropped, ns.
    pub max_age_ns: u64,
    /// Where the table is.
    pub at: Location,
}

impl Default for Security {
    fn default() -> Self {
        Self {
            dir: None,
            operators: Vec::new(),
            #[expect(
                clippy::cast_possible_truncation,
                clippy::cast_sign_loss,
                reason = "a positive constant"
            )]
            max_age_ns: (DEFAULT_MAX_AGE_MS * 1e6) as u64,
            at: Location::default(),
        }
    }
}

impl Security {
    /// Whether node `node` may engage, reset and release holds.
    #[must_use]
    pub fn is_operator(&self, node: &str) -> bool {
        node == OPERATOR || self.operators.iter().any(|o| o == node)
    }
}

/// Checks `[security]`: `nodes` are the nodes instances are placed on.
pub(crate) fn parse(
    spec: Option<&Spanned<SecuritySpec>>,
    dir: &Path,
    nodes: &BTreeSet<String>,
    at: &dyn Fn(Range<usize>) -> Location,
    problem: &dyn Fn(Range<usize>, String) -> Problem,
    problems: &mut Vec<Problem>,
) -> Security {
    let mut out = Security::default();
    let Some(spec) = spec else {
        return out;
    };
    out.at = at(spec.span());
    let s = spec.get_ref();
    out.dir = s.dir.as_ref().map(|d| dir.join(d.get_ref()));
    for o in &s.operators {
        let n = o.get_ref();
        if n != OPERATOR && !nodes.contains(n) {
            problems.push(problem(
                o.span(),
                format!(
                    "operators: no instance is placed on node `{n}` (nodes: {}); name a node of this workspace",
                    nodes.iter().cloned().collect::<Vec<_>>().join(", ")
                ),
            ));
        } else {
            out.operators.push(n.clone());
        }
    }
    if let Some(m) = &s.max_age_ms {
        let v = *m.get_ref();
        if v.is_finite() && (1.0..=60_000.0).contains(&v) {
            #[expect(
                clippy::cast_possible_truncation,
                clippy::cast_sign_loss,
                reason = "checked to 1 … 60000 ms"
            )]
            {
                out.max_age_ns = (v * 1e6) as u64;
            }
        } else {
            problems.push(problem(
                m.span(),
                format!(
                    "max_age_ms = {v}: write a number of milliseconds from 1 to 60000 (default {DEFAULT_MAX_AGE_MS})"
                ),
            ));
        }
    }
    out
}
