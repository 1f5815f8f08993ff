//! From figures to a verdict: the thresholds, each tied to what the
//! supervisor or the controller would do at run time
//! (docs/operating-room.md#what-the-numbers-mean).

use serde::Serialize;

/// Below this reachable fraction an arm fails: a tenth of the task the
/// surgery needs is out of reach.
pub const FAIL_BELOW_FRACTION: f64 = 0.9;
/// An arm whose `σ_min(N)` comes within this factor of its controller's
/// singularity threshold warns: it is a decade from the halt.
pub const SIGMA_WARN_FACTOR: f64 = 10.0;
/// An arm coming closer than this to a joint limit warns, rad (or m for a
/// prismatic joint): 0.1 rad is 5.7°, a few tenths of a second at the
/// LWA3's 0.8 rad/s.
pub const MARGIN_WARN: f64 = 0.1;
/// An arm whose RCM error passes this fraction of its supervisor's bound
/// warns.
pub const RCM_WARN_FRACTION: f64 = 0.5;
/// Two arms' bodies closer than this warn, m: the capsules approximate
/// the arms' outsides to a few centimetres.
pub const CLEARANCE_WARN_M: f64 = 0.05;

/// How a robot, a pair or the room fares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// Every check passes.
    Ok,
    /// It will work, with little to spare somewhere.
    Warn,
    /// The run would stop, refuse or collide.
    Fail,
}

impl Verdict {
    /// `ok`, `warn` or `fail`.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Ok => "ok",
            Self::Warn => "warn",
            Self::Fail => "fail",
        }
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Reasons gathered with their severity; the verdict is the worst.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Findings {
    /// Each reason and its severity.
    pub items: Vec<(Verdict, String)>,
}

impl Findings {
    /// Adds a reason.
    pub fn add(&mut self, v: Verdict, reason: String) {
        self.items.push((v, reason));
    }

    /// The worst severity (`ok` without reasons).
    #[must_use]
    pub fn verdict(&self) -> Verdict {
        self.items
            .iter()
            .map(|(v, _)| *v)
            .max()
            .unwrap_or(Verdict::Ok)
    }

    /// The reasons, worst first, each prefixed with its severity.
    #[must_use]
    pub fn reasons(&self) -> Vec<String> {
        let mut items = self.items.clone();
        items.sort_by_key(|b| std::cmp::Reverse(b.0));
        items
            .into_iter()
            .map(|(v, r)| format!("{v}: {r}"))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_verdict_is_the_worst_finding_and_reasons_come_worst_first() {
        let mut f = Findings::default();
        assert_eq!(f.verdict(), Verdict::Ok);
        f.add(Verdict::Warn, "close".into());
        assert_eq!(f.verdict(), Verdict::Warn);
        f.add(Verdict::Fail, "collides".into());
        f.add(Verdict::Warn, "tight".into());
        assert_eq!(f.verdict(), Verdict::Fail);
        assert_eq!(
            f.reasons(),
            ["fail: collides", "warn: close", "warn: tight"]
        );
    }
}
