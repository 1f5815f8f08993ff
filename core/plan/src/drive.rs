//! Driving an arm's own controller to one sample in simulated time, and
//! bringing an arm onto its trocar (docking) when its start is not there.

use serde::Serialize;
use trocar_control::rcm::RcmController;
use trocar_control::{Controller, Damped, PoseController, PoseError};
use trocar_dq::UnitDualQuaternion;
use trocar_kinematics::SerialChain;

use crate::arm::Arm;
use crate::cone::Sample;

/// A sample is reached when the orientation is this close, too, rad (1°).
pub const ANGLE_TOLERANCE_RAD: f64 = 0.017_453_292_519_943_295;

/// Configurations kept per sample for the distance checks: one every this
/// many control steps (and the last).
const KEEP_EVERY: usize = 10;

/// What driving to one sample showed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Outcome {
    /// The sample.
    pub sample: Sample,
    /// Where the tip is asked to go (the effector origin of the sample's
    /// pose), room frame, m.
    pub target_m: [f64; 3],
    /// Whether the tip came within the tolerance (and 1°) of it.
    pub reached: bool,
    /// Why not, when not.
    pub why: Option<String>,
    /// Simulated time until reached (or given up), s.
    pub time_s: f64,
    /// Tip distance to the sample at the end, m.
    pub tip_error_m: f64,
    /// Smallest `σ_min(N)` on the way.
    pub min_sigma: f64,
    /// Smallest distance of a joint to its limit on the way (rad or m),
    /// and the joint's index.
    pub min_joint_margin: (f64, usize),
    /// Largest RCM error on the way, m.
    pub max_rcm_error_m: f64,
    /// The configuration where `σ_min(N)` was smallest.
    #[serde(skip)]
    pub q_min_sigma: Vec<f64>,
    /// The configuration where the joint margin was smallest.
    #[serde(skip)]
    pub q_min_margin: Vec<f64>,
    /// The configurations on the way (every few steps, and the last).
    #[serde(skip)]
    pub path: Vec<Vec<f64>>,
}

/// The distance of `q` to the chain's limits: the smallest margin and
/// its joint.
#[must_use]
pub fn joint_margin(chain: &SerialChain, q: &[f64]) -> (f64, usize) {
    let mut best = (f64::INFINITY, 0);
    for (i, (j, &qi)) in chain.joints().iter().zip(q).enumerate() {
        let m = (qi - j.limits.lower).min(j.limits.upper - qi);
        if m < best.0 {
            best = (m, i);
        }
    }
    best
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The rotation angle between two poses, rad.
#[must_use]
pub fn angle_between(a: &UnitDualQuaternion, b: &UnitDualQuaternion) -> f64 {
    (a.rotation().conjugate() * b.rotation()).rotation_angle()
}

/// A controller for `arm` started at `start`, as its plugin builds it: the
/// RCM pose is the effector at `start`, moved onto the fixed trocar point
/// when the workspace gives one.
///
/// # Errors
/// The controller's refusal (a parameter out of range, a start outside
/// the limits, a start too far from the fixed trocar), as text.
pub fn controller(arm: &Arm, start: &[f64]) -> Result<RcmController, String> {
    let c = RcmController::new(arm.chain.clone(), start, arm.control).map_err(|e| e.to_string())?;
    match arm.fixed_trocar {
        Some(max) => c
            .with_rcm_point(arm.trocar.translation(), max)
            .map_err(|e| e.to_string()),
        None => Ok(c),
    }
}

/// Drives `arm`'s controller from `start` toward `sample` for at most the
/// task's time, at the workspace's rate, stopping when reached, when the
/// controller halts (a singularity, a joint limit) or when a step leaves
/// the supervisor's RCM bound (the supervisor would refuse it).
#[must_use]
pub fn drive(arm: &Arm, start: &[f64], sample: &Sample) -> Outcome {
    let mut out = Outcome {
        sample: *sample,
        target_m: [f64::NAN; 3],
        reached: false,
        why: None,
        time_s: 0.0,
        tip_error_m: f64::INFINITY,
        min_sigma: f64::INFINITY,
        min_joint_margin: joint_margin(&arm.chain, start),
        max_rcm_error_m: 0.0,
        q_min_sigma: start.to_vec(),
        q_min_margin: start.to_vec(),
        path: vec![start.to_vec()],
    };
    let mut ctrl = match controller(arm, start) {
        Ok(c) => c,
        Err(e) => {
            out.why = Some(e);
            return out;
        }
    };
    let cmd = sample.command();
    let target = ctrl.reference(&cmd);
    let goal = target.translation();
    out.target_m = goal;
    let period = arm.control.period;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let steps = (arm.task.time_s / period).ceil().max(1.0) as usize;
    let mut q = start.to_vec();
    let mut next = vec![0.0; q.len()];
    for k in 0..=steps {
        #[allow(clippy::cast_precision_loss)]
        let now = k as f64 * period;
        let step = match ctrl.step(&q, &cmd, &mut next) {
            Ok(s) => s,
            Err(e) => {
                out.why = Some(e.to_string());
                break;
            }
        };
        let pose = step.report.pose;
        out.tip_error_m = distance(pose.translation(), goal);
        out.time_s = now;
        if step.rcm_error > out.max_rcm_error_m {
            out.max_rcm_error_m = step.rcm_error;
        }
        if step.report.sigma_min < out.min_sigma {
            out.min_sigma = step.report.sigma_min;
            out.q_min_sigma.clone_from(&q);
        }
        let m = joint_margin(&arm.chain, &q);
        if m.0 < out.min_joint_margin.0 {
            out.min_joint_margin = m;
            out.q_min_margin.clone_from(&q);
        }
        if out.tip_error_m <= arm.task.tolerance_m
            && angle_between(&pose, &target) <= ANGLE_TOLERANCE_RAD
        {
            out.reached = true;
            break;
        }
        if step.rcm_error > arm.safety.rcm_bound_m {
            out.why = Some(format!(
                "the RCM error reaches {:.2} mm, beyond the supervisor's {:.1} mm bound (it would hold the arm)",
                step.rcm_error * 1e3,
                arm.safety.rcm_bound_m * 1e3
            ));
            break;
        }
        if let Some(f) = &step.fault {
            out.why = Some(format!("the controller halts: {f}"));
            break;
        }
        if k == steps {
            out.why = Some(format!(
                "not reached in {:.1} s: the tip stops {:.1} mm short",
                arm.task.time_s,
                out.tip_error_m * 1e3
            ));
            break;
        }
        std::mem::swap(&mut q, &mut next);
        if k % KEEP_EVERY == 0 {
            out.path.push(q.clone());
        }
    }
    if out.path.last() != Some(&q) {
        out.path.push(q);
    }
    out
}

/// How an arm came onto its trocar.
#[derive(Debug, Clone, PartialEq)]
pub struct Docking {
    /// The configuration found.
    pub q: Vec<f64>,
    /// Its effector's distance to the trocar point, m.
    pub position_error_m: f64,
    /// Its orientation's angle to the trocar frame, rad.
    pub angle_error_rad: f64,
}

impl Docking {
    /// Whether the effector sits on the trocar (0.1 mm, 0.1°).
    #[must_use]
    pub fn docked(&self) -> bool {
        self.position_error_m < 1e-4 && self.angle_error_rad < 1.745e-3
    }
}

/// Finds joints within the limits that put `chain`'s effector on `target`
/// (position and orientation), by a damped pose controller from each of
/// `seeds`; the best found is returned, docked or not.
#[must_use]
pub fn dock(chain: &SerialChain, target: &UnitDualQuaternion, seeds: &[Vec<f64>]) -> Docking {
    dock_within(chain, target, seeds, 600)
}

/// [`dock`] with at most `iterations` steps per seed.
#[must_use]
pub fn dock_within(
    chain: &SerialChain,
    target: &UnitDualQuaternion,
    seeds: &[Vec<f64>],
    iterations: usize,
) -> Docking {
    let mut best = Docking {
        q: seeds
            .first()
            .cloned()
            .unwrap_or_else(|| vec![0.0; chain.dof()]),
        position_error_m: f64::INFINITY,
        angle_error_rad: f64::INFINITY,
    };
    let law = Damped::new(1e-4).and_then(|damped| {
        PoseController::new(chain.clone(), PoseError::Invariant, 0.5, Box::new(damped))
    });
    let Ok(mut law) = law else {
        return best;
    };
    for seed in seeds {
        let mut q: Vec<f64> = seed
            .iter()
            .zip(chain.joints())
            .map(|(v, j)| v.clamp(j.limits.lower, j.limits.upper))
            .collect();
        let mut next = vec![0.0; q.len()];
        for _ in 0..iterations {
            let Ok(r) = law.step(&q, target, 1.0, &mut next) else {
                break;
            };
            if r.error_norm < 1e-10 {
                break;
            }
            std::mem::swap(&mut q, &mut next);
        }
        let Ok(x) = chain.fkm(&q) else { continue };
        let found = Docking {
            position_error_m: distance(x.translation(), target.translation()),
            angle_error_rad: angle_between(&x, target),
            q,
        };
        let score = |d: &Docking| d.position_error_m + 0.1 * d.angle_error_rad;
        let better = match (found.docked(), best.docked()) {
            (true, false) => true,
            (false, true) => false,
            (true, true) => joint_margin(chain, &found.q).0 > joint_margin(chain, &best.q).0,
            (false, false) => score(&found) < score(&best),
        };
        if better {
            best = found;
        }
    }
    best
}
