//! Thesis §2.5: four kinematic controllers move the LWA3 from a singular
//! start to a singular target pose; who converges, how fast, and how fast
//! the joints are asked to move on the way.

use std::path::Path;

use serde::Serialize;
use trocar_control::{
    Controller, Damped, Filtered, MoorePenrose, PoseController, PoseError, TaskPriorityController,
    integrate_limited,
};
use trocar_dq::{DualQuaternion, Quaternion, UnitDualQuaternion};
use trocar_kinematics::SerialChain;

use crate::plot::{Panel, Series, write_panels};
use crate::{Result, ensure_dir};

/// Which target pose to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Target {
    /// As printed: `p_d = k̂ − ε 1.305/2` (z = 1.305 m, turned π about z).
    Printed,
    /// The printed pose with z = the arm's full stretch (1.0838 m for the
    /// LWA3 of Table 3.1): the singular, reachable pose the printed one
    /// becomes if the printed 1.305 m counts from a base 0.2212 m lower.
    Stretched,
}

/// The experiment's setup.
#[derive(Debug, Clone)]
pub struct Options {
    /// Which target.
    pub target: Target,
    /// Enforce the joint position and velocity limits (the thesis' ideal
    /// simulation had none; a real arm has them).
    pub limits: bool,
    /// Give up after this many seconds of simulated time.
    pub max_time: f64,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            target: Target::Printed,
            limits: true,
            max_time: 60.0,
        }
    }
}

/// The control rate of §2.5.
pub const RATE_HZ: f64 = 100.0;
/// The convergence tolerance of §2.5.
pub const TOLERANCE: f64 = 1e-2;

/// One controller's run.
#[derive(Debug, Clone, Serialize)]
pub struct Run {
    /// `pinv`, `damped`, `filtered` or `priority`.
    pub name: String,
    /// Whether the error fell below 1e-2 within the time allowed.
    pub converged: bool,
    /// When it did, in seconds.
    pub time_s: Option<f64>,
    /// Control iterations run (to convergence, or all of them).
    pub iterations: usize,
    /// The largest joint speed the law asked for, rad/s.
    pub peak_joint_velocity: f64,
    /// The largest joint speed applied after limits, rad/s.
    pub peak_applied_velocity: f64,
    /// The error the thesis names for this controller at the end.
    pub final_error: f64,
    /// Which error: `pose` (‖vec8(p − p_d)‖) or `translation` (‖t − t_d‖).
    pub error_metric: &'static str,
    /// The time series (for plots; not in the JSON).
    #[serde(skip)]
    pub trace: Trace,
}

/// Time series of one run.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// Time, s.
    pub t: Vec<f64>,
    /// The law's joint velocities, one vector per joint.
    pub qdot: Vec<Vec<f64>>,
    /// The error.
    pub error: Vec<f64>,
}

/// The whole result (the `--json` output).
#[derive(Debug, Clone, Serialize)]
pub struct Outcome {
    /// `"controllers"`.
    pub experiment: &'static str,
    /// The robot's name.
    pub robot: String,
    /// The robot's setup: `"table3.1"` (thesis Table 3.1,
    /// `schunk-lwa3.toml`), `"dqr2013"` (DQ Robotics' 2013 LWA3 with its
    /// gripper, `schunk-lwa3-dqr2013.toml`) or `"custom"`.
    pub setup: &'static str,
    /// Which target was used.
    pub target: Target,
    /// The target pose, vec8.
    pub target_pose: [f64; 8],
    /// Whether some configuration within the limits reaches the target to
    /// within the tolerance: a damped least-squares search from 24 starts,
    /// or any pose controller of the run that got there.
    pub target_reachable: bool,
    /// The closest any search came, in the pose metric.
    pub closest_reachable_error: f64,
    /// The start configuration.
    pub start: Vec<f64>,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// Whether joint limits were enforced.
    pub limits_enforced: bool,
    /// One entry per controller.
    pub controllers: Vec<Run>,
}

/// The setup a robot of this name stands for (see [`Outcome::setup`]).
#[must_use]
pub fn setup_of(robot: &str) -> &'static str {
    match robot {
        "schunk-lwa3" => "table3.1",
        "schunk-lwa3-dqr2013" => "dqr2013",
        _ => "custom",
    }
}

/// The start of §2.5. The thesis prints six entries for a 7-joint arm,
/// `[0, π/2, 0, 0, 0, 0]`; the seventh (the wrist roll) is taken as 0.
#[must_use]
pub fn start(n: usize) -> Vec<f64> {
    let mut q = vec![0.0; n];
    if n > 1 {
        q[1] = std::f64::consts::FRAC_PI_2;
    }
    q
}

/// The target pose: rotation k̂ (π about z) at height `z`:
/// `k̂ − ε z/2`, since `D = ½ t r = ½ (z k̂) k̂ = −z/2`.
#[must_use]
pub fn target_pose(z: f64) -> UnitDualQuaternion {
    UnitDualQuaternion::new_unchecked(DualQuaternion::new(
        Quaternion::K,
        Quaternion::new(-0.5 * z, 0.0, 0.0, 0.0),
    ))
}

/// `min(‖vec8(x − x_d)‖, ‖vec8(x + x_d)‖)`: the printed `‖vec8(p − p_d)‖`
/// on the double cover.
#[must_use]
pub fn pose_error(x: &UnitDualQuaternion, xd: &UnitDualQuaternion) -> f64 {
    let a = (x.into_inner() - xd.into_inner()).vec_norm();
    let b = (x.into_inner() + xd.into_inner()).vec_norm();
    a.min(b)
}

fn translation_error(x: &UnitDualQuaternion, xd: &UnitDualQuaternion) -> f64 {
    let (t, td) = (x.translation(), xd.translation());
    ((t[0] - td[0]).powi(2) + (t[1] - td[1]).powi(2) + (t[2] - td[2]).powi(2)).sqrt()
}

/// Whether any configuration within the limits reaches `target`: damped
/// least squares (α² = 1e-3, unit step gain) from 24 deterministic starts
/// spread over the joint ranges, 2000 iterations each. Returns the best
/// pose error found.
///
/// # Errors
/// Only if the controller refuses its (fixed, valid) parameters.
pub fn closest_reach(chain: &SerialChain, target: &UnitDualQuaternion) -> Result<f64> {
    let mut ik = PoseController::new(
        chain.clone(),
        PoseError::Subtractive,
        0.5,
        Box::new(Damped::new(1e-3)?),
    )?;
    let n = chain.dof();
    let mut best = f64::INFINITY;
    let mut next = vec![0.0; n];
    for s in 0..24u32 {
        // A low-discrepancy spread of starts (golden-ratio sequence per joint).
        let mut q: Vec<f64> = chain
            .joints()
            .iter()
            .enumerate()
            .map(|(i, j)| {
                let lo = j.limits.lower.max(-std::f64::consts::PI);
                let hi = j.limits.upper.min(std::f64::consts::PI);
                let u = (f64::from(s) * 0.618_033_988_75 + (i as f64) * 0.414_213_562_37).fract();
                lo + u * (hi - lo)
            })
            .collect();
        for _ in 0..2000 {
            ik.step(&q, target, 1.0, &mut next)?;
            q.copy_from_slice(&next);
        }
        best = best.min(pose_error(&chain.fkm(&q)?, target));
    }
    Ok(best)
}

/// A controller of the comparison: its name, its error metric, the law.
type Contender = (&'static str, &'static str, Box<dyn Controller>);

fn controllers(chain: &SerialChain) -> Result<Vec<Contender>> {
    Ok(vec![
        (
            "pinv",
            "pose",
            Box::new(PoseController::new(
                chain.clone(),
                PoseError::Subtractive,
                0.35,
                Box::new(MoorePenrose),
            )?),
        ),
        (
            "damped",
            "pose",
            Box::new(PoseController::new(
                chain.clone(),
                PoseError::Subtractive,
                0.35,
                Box::new(Damped::new(0.1)?),
            )?),
        ),
        (
            "filtered",
            "pose",
            Box::new(PoseController::new(
                chain.clone(),
                PoseError::Subtractive,
                0.35,
                Box::new(Filtered::new(0.1, 0.01, 0.1)?),
            )?),
        ),
        (
            "priority",
            "translation",
            Box::new(TaskPriorityController::new(
                chain.clone(),
                0.25,
                0.05,
                Box::new(Damped::new(0.15)?),
                Box::new(Damped::new(0.4)?),
            )?),
        ),
    ])
}

/// Runs the experiment on `chain` (the LWA3 of Table 3.1 without endoscope).
///
/// # Errors
/// When the robot has the wrong number of joints for its own start, or a
/// controller refuses its parameters.
pub fn run(chain: &SerialChain, opts: &Options) -> Result<Outcome> {
    let n = chain.dof();
    let q0 = start(n);
    let stretched = chain.fkm(&vec![0.0; n])?.translation()[2];
    let z = match opts.target {
        Target::Printed => 1.305,
        Target::Stretched => stretched,
    };
    let target = target_pose(z);
    let closest = closest_reach(chain, &target)?;
    let period = 1.0 / RATE_HZ;
    // Float to count: max_time is a few minutes at most.
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let max_iter = (opts.max_time * RATE_HZ).round().max(1.0) as usize;
    let mut runs = Vec::new();
    for (name, metric, mut ctrl) in controllers(chain)? {
        let mut q = q0.clone();
        let mut qdot = vec![0.0; n];
        let mut trace = Trace {
            qdot: vec![Vec::new(); n],
            ..Trace::default()
        };
        let (mut peak, mut peak_applied) = (0.0f64, 0.0f64);
        let mut converged_at = None;
        let mut iterations = 0;
        let err = |x: &UnitDualQuaternion| {
            if metric == "pose" {
                pose_error(x, &target)
            } else {
                translation_error(x, &target)
            }
        };
        for k in 0..max_iter {
            let x = chain.fkm(&q)?;
            let e = err(&x);
            if e < TOLERANCE {
                converged_at = Some(k);
                break;
            }
            let r = ctrl.velocity(&q, &target, &mut qdot)?;
            peak = peak.max(r.requested_peak_velocity);
            #[allow(clippy::cast_precision_loss)]
            trace.t.push(k as f64 * period);
            trace.error.push(e);
            for (i, v) in qdot.iter().enumerate() {
                trace.qdot[i].push(*v);
            }
            let applied = if opts.limits {
                integrate_limited(chain, &q, &mut qdot, period).1
            } else {
                let p = qdot.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                for (v, qi) in qdot.iter_mut().zip(&q) {
                    *v = qi + period * *v;
                }
                p
            };
            peak_applied = peak_applied.max(applied);
            q.copy_from_slice(&qdot);
            iterations = k + 1;
        }
        let final_error = err(&chain.fkm(&q)?);
        #[allow(clippy::cast_precision_loss)]
        let time_s = converged_at.map(|k| k as f64 * period);
        runs.push(Run {
            name: name.to_string(),
            converged: converged_at.is_some(),
            time_s,
            iterations,
            peak_joint_velocity: peak,
            peak_applied_velocity: peak_applied,
            final_error,
            error_metric: metric,
            trace,
        });
    }
    // A pose controller that converged proves the target reachable; the
    // search may miss a singular target, which every method nears slowly.
    let closest = runs
        .iter()
        .filter(|r| r.error_metric == "pose")
        .map(|r| r.final_error)
        .fold(closest, f64::min);
    Ok(Outcome {
        experiment: "controllers",
        robot: chain.name().to_string(),
        setup: setup_of(chain.name()),
        target: opts.target,
        target_pose: target.to_array(),
        target_reachable: closest < TOLERANCE,
        closest_reachable_error: closest,
        start: q0,
        rate_hz: RATE_HZ,
        limits_enforced: opts.limits,
        controllers: runs,
    })
}

/// Writes `controllers-velocities.png` (Fig. 2.2: the law's joint velocities
/// over time, one panel per controller, with the joint speed limit dashed)
/// and `controllers-error.png` (each controller's error, log scale) into
/// `dir`. Returns the files written.
///
/// # Errors
/// When the directory or a file cannot be written.
pub fn plot(outcome: &Outcome, chain: &SerialChain, dir: &Path) -> Result<Vec<std::path::PathBuf>> {
    ensure_dir(dir)?;
    let vmax = chain
        .joints()
        .iter()
        .map(|j| j.limits.velocity)
        .fold(0.0f64, f64::max);
    let panels: Vec<Panel> = outcome
        .controllers
        .iter()
        .map(|r| Panel {
            title: format!(
                "{}: {} (peak {:.2} rad/s)",
                r.name,
                r.time_s.map_or_else(
                    || "not converged".to_string(),
                    |t| format!("converged in {t:.2} s")
                ),
                r.peak_joint_velocity
            ),
            x_label: "time [s]".into(),
            y_label: "joint velocity [rad/s]".into(),
            series: r
                .trace
                .qdot
                .iter()
                .enumerate()
                .map(|(i, v)| Series {
                    label: format!("joint {}", i + 1),
                    points: r.trace.t.iter().copied().zip(v.iter().copied()).collect(),
                })
                .collect(),
            markers: None,
            guides: if vmax.is_finite() {
                vec![vmax, -vmax]
            } else {
                vec![]
            },
            log_y: false,
        })
        .collect();
    let title = format!(
        "§2.5 controllers, {} target{}",
        match outcome.target {
            Target::Printed => "printed",
            Target::Stretched => "stretched",
        },
        if outcome.limits_enforced {
            ", limits enforced"
        } else {
            ", no limits"
        }
    );
    let vel = dir.join("controllers-velocities.png");
    write_panels(&vel, &title, &panels, 2, (720, 420))?;
    let err_panel = Panel {
        title: "error the thesis names (pose: ‖vec8(p − p_d)‖, priority: ‖t − t_d‖)".into(),
        x_label: "time [s]".into(),
        y_label: "error".into(),
        series: outcome
            .controllers
            .iter()
            .map(|r| Series {
                label: r.name.clone(),
                points: r
                    .trace
                    .t
                    .iter()
                    .copied()
                    .zip(r.trace.error.iter().copied())
                    .collect(),
            })
            .collect(),
        markers: None,
        guides: vec![TOLERANCE],
        log_y: true,
    };
    let errp = dir.join("controllers-error.png");
    write_panels(&errp, &title, &[err_panel], 1, (900, 480))?;
    Ok(vec![vel, errp])
}
