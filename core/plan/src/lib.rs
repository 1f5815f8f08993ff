#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

pub mod arm;
pub mod cone;
pub mod drive;
pub mod pairs;
pub mod plot;
mod report;
pub mod suggest;
pub mod verdict;

use std::time::Instant;

use serde::Serialize;

pub use arm::{Arm, Skipped, arms};
pub use cone::Sample;
pub use drive::Outcome;
pub use pairs::Pair;
pub use verdict::{Findings, Verdict};

/// What can stop a plan.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A robot could not be set up as the run would set it up.
    #[error("robot `{robot}`: {message}")]
    Robot {
        /// The robot.
        robot: String,
        /// What is wrong, and what to do.
        message: String,
    },
    /// The workspace file could not be read, parsed or written.
    #[error("{0}")]
    Workspace(String),
    /// A figure could not be written.
    #[error(transparent)]
    Plot(#[from] trocar_experiments::plot::PlotError),
    /// The plot directory could not be created.
    #[error("cannot create plot directory {path}: {source}")]
    PlotDir {
        /// The directory.
        path: String,
        /// The reason.
        source: std::io::Error,
    },
}

/// The crate's result.
pub type Result<T> = std::result::Result<T, Error>;

/// An extreme value met on the way, and where.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Extreme {
    /// The value.
    pub value: f64,
    /// The sample it happened on (`None`: at the start).
    pub sample: Option<usize>,
    /// The configuration.
    pub q: Vec<f64>,
}

/// How an arm came to its start.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Start {
    /// The configuration every sample is driven from.
    pub q: Vec<f64>,
    /// Distance from the effector at `initial_joints` to the trocar, m.
    pub offset_m: f64,
    /// Whether `q` was found by docking (`initial_joints` are not at the
    /// trocar).
    pub docked: bool,
    /// Whether the arm can be at its trocar at all.
    pub at_trocar: bool,
}

/// One arm's plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArmPlan {
    /// The robot.
    pub name: String,
    /// The controller instance whose law was driven, and its plugin.
    pub controller: (String, String),
    /// Its start.
    pub start: Start,
    /// Every sample's outcome.
    pub outcomes: Vec<Outcome>,
    /// Reached samples over all samples (0 when none were driven).
    pub reachable_fraction: f64,
    /// The smallest `σ_min(N)` met.
    pub min_sigma: Extreme,
    /// The smallest joint-limit margin met, and the joint's name.
    pub min_joint_margin: (Extreme, String),
    /// The largest RCM error met, m.
    pub max_rcm_error: Extreme,
    /// What it found.
    pub findings: Findings,
    /// Control steps simulated.
    pub steps: usize,
}

/// A room's plan.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Plan {
    /// The workspace's name.
    pub workspace: String,
    /// Each planned arm.
    pub robots: Vec<ArmPlan>,
    /// Each pair of planned arms.
    pub pairs: Vec<Pair>,
    /// Robots left out, and why.
    #[serde(skip)]
    pub skipped: Vec<Skipped>,
    /// Pair findings.
    pub pair_findings: Findings,
    /// Wall time of the plan, s.
    pub time_s: f64,
}

impl Plan {
    /// The room's verdict: the worst of every robot's and pair's.
    #[must_use]
    pub fn verdict(&self) -> Verdict {
        self.robots
            .iter()
            .map(|r| r.findings.verdict())
            .chain([self.pair_findings.verdict()])
            .max()
            .unwrap_or(Verdict::Ok)
    }

    /// Every reason, robots first, each naming its robot or pair.
    #[must_use]
    pub fn reasons(&self) -> Vec<String> {
        let mut out: Vec<String> = self
            .robots
            .iter()
            .flat_map(|r| {
                r.findings
                    .reasons()
                    .into_iter()
                    .map(move |m| format!("{}: {m}", r.name))
            })
            .collect();
        out.extend(self.pair_findings.reasons());
        out
    }

    /// Control steps simulated in all.
    #[must_use]
    pub fn steps(&self) -> usize {
        self.robots.iter().map(|r| r.steps).sum()
    }
}

/// Where the arm starts: at `initial_joints` when they put the effector on
/// its trocar, else docked onto it (a fixed trocar the start is not at).
fn start_of(arm: &Arm, findings: &mut Findings) -> Start {
    let q0 = &arm.initial_joints;
    let offset = arm.chain.fkm(q0).map_or(f64::INFINITY, |x| {
        distance(x.translation(), arm.trocar.translation())
    });
    let mut start = Start {
        q: q0.clone(),
        offset_m: offset,
        docked: false,
        at_trocar: true,
    };
    if let Err(e) = arm.chain.check_within_limits(q0) {
        findings.add(
            Verdict::Fail,
            format!("initial_joints are outside its supervisor's limits: {e}"),
        );
    }
    let Some(max) = arm.fixed_trocar else {
        return start;
    };
    if offset <= max {
        return start;
    }
    let d = drive::dock(&arm.chain, &arm.trocar, &suggest::seeds(arm));
    let base = arm.chain.base().translation();
    let p = arm.trocar.translation();
    if d.docked() {
        findings.add(
            Verdict::Fail,
            format!(
                "initial_joints put the effector {:.1} mm from its trocar (the controller accepts {:.1} mm and refuses to start); initial_joints = {} reach it",
                offset * 1e3,
                max * 1e3,
                report::joints(&d.q)
            ),
        );
        start.q = d.q;
        start.docked = true;
    } else {
        findings.add(
            Verdict::Fail,
            format!(
                "cannot reach its trocar: the effector comes no closer than {:.0} mm to it (base {:.2} m from the trocar point [{:.3}, {:.3}, {:.3}]); move the base (trocar plan --suggest)",
                d.position_error_m * 1e3,
                distance(base, p),
                p[0],
                p[1],
                p[2]
            ),
        );
        start.at_trocar = false;
    }
    start
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Plans one arm: its start, then its controller driven to every sample
/// of its task.
#[must_use]
pub fn plan_arm(arm: &Arm) -> ArmPlan {
    plan_arm_on(arm, &cone::samples(&arm.task))
}

/// Plans one arm on `samples` of its task (all of them: [`plan_arm`]).
#[must_use]
pub fn plan_arm_on(arm: &Arm, samples: &[cone::Sample]) -> ArmPlan {
    let mut findings = Findings::default();
    let start = start_of(arm, &mut findings);
    let outcomes: Vec<Outcome> = if start.at_trocar {
        samples
            .iter()
            .map(|s| drive::drive(arm, &start.q, s))
            .collect()
    } else {
        Vec::new()
    };
    summarize(arm, start, outcomes, findings)
}

fn summarize(arm: &Arm, start: Start, outcomes: Vec<Outcome>, mut findings: Findings) -> ArmPlan {
    let at = |value: f64| Extreme {
        value,
        sample: None,
        q: start.q.clone(),
    };
    let m0 = drive::joint_margin(&arm.chain, &start.q);
    let mut min_sigma = at(f64::INFINITY);
    let mut margin = at(m0.0);
    let mut margin_joint = m0.1;
    let mut rcm = at(0.0);
    let mut steps = 0usize;
    for (i, o) in outcomes.iter().enumerate() {
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        {
            steps += (o.time_s / arm.control.period).round() as usize + 1;
        }
        if o.min_sigma < min_sigma.value {
            min_sigma = Extreme {
                value: o.min_sigma,
                sample: Some(i),
                q: o.q_min_sigma.clone(),
            };
        }
        if o.min_joint_margin.0 < margin.value {
            margin = Extreme {
                value: o.min_joint_margin.0,
                sample: Some(i),
                q: o.q_min_margin.clone(),
            };
            margin_joint = o.min_joint_margin.1;
        }
        if o.max_rcm_error_m > rcm.value {
            rcm = Extreme {
                value: o.max_rcm_error_m,
                sample: Some(i),
                q: o.path.last().cloned().unwrap_or_default(),
            };
        }
    }
    let reached = outcomes.iter().filter(|o| o.reached).count();
    #[allow(clippy::cast_precision_loss)]
    let fraction = if outcomes.is_empty() {
        0.0
    } else {
        reached as f64 / outcomes.len() as f64
    };
    let joint_name = arm
        .chain
        .joints()
        .get(margin_joint)
        .map_or_else(String::new, |j| j.name.clone());
    report::judge_arm(
        arm,
        &outcomes,
        fraction,
        &min_sigma,
        (&margin, &joint_name),
        &rcm,
        &mut findings,
    );
    ArmPlan {
        name: arm.name.clone(),
        controller: arm.controller.clone(),
        start,
        outcomes,
        reachable_fraction: fraction,
        min_sigma,
        min_joint_margin: (margin, joint_name),
        max_rcm_error: rcm,
        findings,
        steps,
    }
}

/// Plans a room: every arm (in parallel, one thread per arm), then every
/// pair. `progress` hears a line as each arm finishes.
#[must_use]
pub fn plan_room(
    workspace: &str,
    arms: &[Arm],
    skipped: Vec<Skipped>,
    progress: &(dyn Fn(&str) + Sync),
) -> Plan {
    let t0 = Instant::now();
    let robots: Vec<ArmPlan> = std::thread::scope(|s| {
        let handles: Vec<_> = arms
            .iter()
            .map(|arm| {
                s.spawn(move || {
                    let t = Instant::now();
                    let p = plan_arm(arm);
                    progress(&format!(
                        "{}: {} samples, {} control steps in {:.2} s: {}",
                        arm.name,
                        p.outcomes.len(),
                        p.steps,
                        t.elapsed().as_secs_f64(),
                        p.findings.verdict()
                    ));
                    p
                })
            })
            .collect();
        handles
            .into_iter()
            .zip(arms)
            .map(|(h, arm)| {
                h.join().unwrap_or_else(|_| {
                    let mut f = Findings::default();
                    f.add(Verdict::Fail, "its plan failed unexpectedly".into());
                    let start = Start {
                        q: arm.initial_joints.clone(),
                        offset_m: f64::NAN,
                        docked: false,
                        at_trocar: false,
                    };
                    summarize(arm, start, Vec::new(), f)
                })
            })
            .collect()
    });
    let (pairs, pair_findings) = report::pairs(arms, &robots);
    Plan {
        workspace: workspace.to_string(),
        robots,
        pairs,
        skipped,
        pair_findings,
        time_s: t0.elapsed().as_secs_f64(),
    }
}

/// Loads `path` and plans its room.
///
/// # Errors
/// [`Error::Workspace`] when it does not parse (every problem with its
/// line), [`Error::Robot`] when a robot cannot be set up.
pub fn plan_file(path: &std::path::Path, progress: &(dyn Fn(&str) + Sync)) -> Result<Plan> {
    let ws = trocar_runtime::Workspace::load(path).map_err(|e| Error::Workspace(e.to_string()))?;
    let (arms, skipped) = arms(&ws)?;
    Ok(plan_room(&ws.name, &arms, skipped, progress))
}
