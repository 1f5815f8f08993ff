//! Thesis §3.5 without the humans: a scripted surgeon drives the camera
//! through four targets at the corners of a 5 × 5 cm square while avoiding an
//! obstacle sphere, and the run is scored like Table 3.3.
//!
//! # The scripted surgeon
//! The hand holds the haptic device; its deviation from the engage position
//! is the command `u = (u_α, u_β, u_z)` (u_γ = 0, a 0° endoscope as in
//! §3.5). The hand aims at the commands that put the endoscope tip on the
//! next waypoint ([`CameraCommand::toward`]) and moves toward them as a
//! proportional controller, `u̇ = sat(K_h (u_goal − u), v_max)`, plus
//! tremor: white noise of a fixed standard deviation per sample, through
//! the device's viscosity (a first-order low-pass). A target counts as
//! reached when the actual tip is within 1 mm of it (§3.5); the detour
//! waypoints that take the tip over the obstacle need only 3 mm.

use std::path::{Path, PathBuf};

use serde::Serialize;
use trocar_control::rcm::{CameraCommand, RcmConfig, RcmController, rcm_error, tip_error};
use trocar_control::{Evasion, Gradient, Measure};
use trocar_dq::UnitDualQuaternion;
use trocar_kinematics::SerialChain;

use crate::plot::{Markers, Panel, Series, write_panels};
use crate::{Result, ensure_dir};

/// The default start. §3.5 does not give one; from the §3.3 start
/// `[0, 0.75, 0, 0.75, 0, 1.5, 0]` the task stretches the elbow into its
/// singularity (θ4 → 0) on the way to target 3 and the controller halts, so
/// the default bends the elbow more: θ2 0.75 → 0.5, θ4 0.75 → 1.2,
/// θ6 1.5 → 1.4 (see docs/experiments.md for both runs).
pub const START: [f64; 7] = [0.0, 0.5, 0.0, 1.2, 0.0, 1.4, 0.0];

/// The task and surgeon parameters.
#[derive(Debug, Clone, Serialize)]
pub struct Setup {
    /// Targets (tip positions in the RCM frame, m), in order.
    pub targets: [[f64; 3]; 4],
    /// Obstacle sphere centre (RCM frame, m).
    pub obstacle_center: [f64; 3],
    /// Obstacle radius, m.
    pub obstacle_radius: f64,
    /// Depth the surgeon retracts to when passing over the obstacle, m.
    pub detour_depth: f64,
    /// Tolerance on the targets, m (§3.5: 1 mm).
    pub tolerance: f64,
    /// Tolerance on detour waypoints, m.
    pub waypoint_tolerance: f64,
    /// Control rate, Hz.
    pub rate_hz: f64,
    /// Controller gain K of (3.3), 1/s (§3.5: 60).
    pub gain: f64,
    /// Singularity evasion gain K_c (§3.5: 7), with s = 1/κ and s_d = 1.
    pub evasion_gain: f64,
    /// Take ∇s by forward differences (Eq. 2.32, the reference) instead
    /// of in closed form.
    pub numeric_gradient: bool,
    /// Hand gain K_h, 1/s.
    pub hand_gain: f64,
    /// Hand speed limits: rad/s for u_α, u_β; m/s for u_z.
    pub hand_speed: [f64; 2],
    /// Tremor standard deviation per sample: rad for angles, m for u_z.
    pub tremor: [f64; 2],
    /// Viscosity time constant of the device, s.
    pub viscosity_tau: f64,
    /// Give up after this long, s.
    pub max_time: f64,
    /// Seed of the tremor.
    pub seed: u64,
}

impl Default for Setup {
    fn default() -> Self {
        let z = 0.07;
        let h = 0.025;
        Self {
            targets: [[-h, h, z], [h, h, z], [h, -h, z], [-h, -h, z]],
            // Between targets 2 and 3, on the straight path.
            obstacle_center: [h, 0.0, z],
            obstacle_radius: 0.008,
            detour_depth: 0.05,
            tolerance: 1e-3,
            waypoint_tolerance: 3e-3,
            rate_hz: 1000.0,
            gain: 60.0,
            evasion_gain: 7.0,
            numeric_gradient: false,
            hand_gain: 2.0,
            hand_speed: [0.3, 0.03],
            tremor: [2e-4, 2e-5],
            viscosity_tau: 0.05,
            max_time: 120.0,
            seed: 18,
        }
    }
}

/// The outcome (`--json`), the columns of Table 3.3.
#[derive(Debug, Clone, Serialize)]
pub struct Outcome {
    /// `"target-task"`.
    pub experiment: &'static str,
    /// The robot.
    pub robot: String,
    /// Whether all four targets were reached.
    pub completed: bool,
    /// Time at which the last target was reached, s.
    pub completion_time_s: Option<f64>,
    /// Time each target was reached, s.
    pub target_times_s: Vec<f64>,
    /// RMS RCM error, mm.
    pub rms_rcm_error_mm: f64,
    /// Largest RCM error, mm.
    pub max_rcm_error_mm: f64,
    /// RMS tip tracking error (actual vs commanded tip), mm.
    pub rms_tip_error_mm: f64,
    /// Largest tip tracking error, mm.
    pub max_tip_error_mm: f64,
    /// Smallest distance between the shaft (trocar to tip) and the obstacle
    /// surface, mm (negative: collision).
    pub min_obstacle_distance_mm: f64,
    /// Set when the controller stopped the arm.
    pub fault: Option<String>,
    /// The setup that produced this.
    pub setup: Setup,
    /// Time series for plots (not in the JSON).
    #[serde(skip)]
    pub trace: Trace,
}

/// Time series of a run.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// Time, s.
    pub t: Vec<f64>,
    /// Actual tip (RCM frame), m.
    pub tip: Vec<[f64; 3]>,
    /// RCM error, mm.
    pub rcm_mm: Vec<f64>,
    /// Tip tracking error, mm.
    pub tip_mm: Vec<f64>,
    /// Obstacle distance, mm.
    pub obstacle_mm: Vec<f64>,
    /// Tip positions when each target was reached.
    pub reached: Vec<[f64; 3]>,
}

/// A small deterministic PRNG (xorshift64*) and Box–Muller normals, so the
/// tremor is the same on every machine.
struct Tremor(u64);

impl Tremor {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let v = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11;
        #[allow(clippy::cast_precision_loss)]
        let u = (v as f64 + 0.5) / (1u64 << 53) as f64;
        u
    }

    fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Distance from `p` to the segment `a`–`b`.
fn segment_point_distance(a: [f64; 3], b: [f64; 3], p: [f64; 3]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let ap = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
    let l2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
    let t = if l2 > 0.0 {
        ((ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist([a[0] + t * ab[0], a[1] + t * ab[1], a[2] + t * ab[2]], p)
}

/// The surgeon's waypoints: the targets, with a retract–cross–descend
/// detour where the straight move passes the obstacle. `(point, is_target)`.
fn waypoints(s: &Setup) -> Vec<([f64; 3], bool)> {
    let mut w = Vec::new();
    let mut prev: Option<[f64; 3]> = None;
    for t in s.targets {
        if let Some(p) = prev
            && segment_point_distance(p, t, s.obstacle_center) < s.obstacle_radius + 0.005
        {
            w.push(([p[0], p[1], s.detour_depth], false));
            w.push(([t[0], t[1], s.detour_depth], false));
        }
        w.push((t, true));
        prev = Some(t);
    }
    w
}

/// Runs the task on `chain` (the LWA3 with the endoscope of Table 3.2) from `q0`.
///
/// # Errors
/// When `q0` does not fit the chain or the controller refuses the setup.
pub fn run(chain: &SerialChain, q0: &[f64], setup: &Setup) -> Result<Outcome> {
    let period = 1.0 / setup.rate_hz;
    let config = RcmConfig {
        gain: setup.gain,
        period,
        interpolation_points: 5,
        interpolation_threshold: 0.01,
        step_tolerance: 1e-3,
        singularity_threshold: 1e-3,
        evasion: (setup.evasion_gain > 0.0).then_some(Evasion {
            measure: Measure::InverseKappa,
            gradient: if setup.numeric_gradient {
                Gradient::Numeric
            } else {
                Gradient::Analytic
            },
            desired: 1.0,
            gain: setup.evasion_gain,
        }),
        rcm_tolerance: 1e-6,
    };
    let mut ctrl = RcmController::new(chain.clone(), q0, config)?;
    let x_rcm = ctrl.rcm_pose();
    let p_rcm = ctrl.rcm_point();
    let to_rcm = |x: &UnitDualQuaternion| (x_rcm.conjugate() * *x).translation();
    let plan = waypoints(setup);
    let mut tremor = Tremor(setup.seed.max(1));
    let mut q = q0.to_vec();
    let mut next = vec![0.0; q.len()];
    let mut hand = [0.0f64; 3]; // the u_α, u_β, u_z the hand means
    let mut noise = [0.0f64; 3];
    let alpha = period / (setup.viscosity_tau + period);
    let mut trace = Trace::default();
    let mut target_times = Vec::new();
    let mut fault = None;
    let mut wp = 0;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let steps = (setup.max_time * setup.rate_hz) as usize;
    let (mut sum_rcm, mut sum_tip, mut max_rcm, mut max_tip) = (0.0, 0.0, 0.0f64, 0.0f64);
    let mut min_obstacle = f64::INFINITY;
    let mut n = 0usize;
    for k in 0..steps {
        let (goal, is_target) = plan[wp];
        let aim = CameraCommand::toward(goal);
        let aim = [aim.u_alpha, aim.u_beta, aim.u_z];
        for i in 0..3 {
            let lim = if i < 2 {
                setup.hand_speed[0]
            } else {
                setup.hand_speed[1]
            };
            let sigma = if i < 2 {
                setup.tremor[0]
            } else {
                setup.tremor[1]
            };
            let v = (setup.hand_gain * (aim[i] - hand[i])).clamp(-lim, lim);
            // Tremor through the device's viscosity.
            noise[i] += alpha * (sigma * tremor.normal() - noise[i]);
            hand[i] += v * period;
        }
        // What the device reads: the intended motion plus tremor.
        let cmd = CameraCommand {
            u_alpha: hand[0] + noise[0],
            u_beta: hand[1] + noise[1],
            u_gamma: 0.0,
            u_z: (hand[2] + noise[2]).max(0.0),
        };
        let xd = ctrl.reference(&cmd);
        let step = ctrl.step(&q, &cmd, &mut next)?;
        q.copy_from_slice(&next);
        let x = chain.fkm(&q)?;
        let tip = to_rcm(&x);
        let r = rcm_error(&x, p_rcm) * 1e3;
        let te = tip_error(&x, &xd, 0.0) * 1e3;
        let od = (segment_point_distance([0.0; 3], tip, setup.obstacle_center)
            - setup.obstacle_radius)
            * 1e3;
        sum_rcm += r * r;
        sum_tip += te * te;
        max_rcm = max_rcm.max(r);
        max_tip = max_tip.max(te);
        min_obstacle = min_obstacle.min(od);
        n += 1;
        #[allow(clippy::cast_precision_loss)]
        let t = (k + 1) as f64 * period;
        if k % 10 == 0 {
            trace.t.push(t);
            trace.tip.push(tip);
            trace.rcm_mm.push(r);
            trace.tip_mm.push(te);
            trace.obstacle_mm.push(od);
        }
        if let Some(f) = step.fault {
            fault = Some(f.to_string());
            break;
        }
        let tol = if is_target {
            setup.tolerance
        } else {
            setup.waypoint_tolerance
        };
        if dist(tip, goal) < tol {
            if is_target {
                target_times.push(t);
                trace.reached.push(tip);
            }
            wp += 1;
            if wp == plan.len() {
                break;
            }
        }
    }
    #[allow(clippy::cast_precision_loss)]
    let nf = n.max(1) as f64;
    let completed = target_times.len() == setup.targets.len();
    Ok(Outcome {
        experiment: "target-task",
        robot: chain.name().to_string(),
        completed,
        completion_time_s: if completed {
            target_times.last().copied()
        } else {
            None
        },
        target_times_s: target_times,
        rms_rcm_error_mm: (sum_rcm / nf).sqrt(),
        max_rcm_error_mm: max_rcm,
        rms_tip_error_mm: (sum_tip / nf).sqrt(),
        max_tip_error_mm: max_tip,
        min_obstacle_distance_mm: min_obstacle,
        fault,
        setup: setup.clone(),
        trace,
    })
}

/// Writes Fig. 3.16: the tip path (x–y and x–z, with the targets and the
/// obstacle) and the errors over time, into `dir`.
///
/// # Errors
/// When a file cannot be written.
pub fn plot(outcome: &Outcome, dir: &Path) -> Result<Vec<PathBuf>> {
    ensure_dir(dir)?;
    let s = &outcome.setup;
    let circle = |a: usize, b: usize| -> Vec<(f64, f64)> {
        (0..=64)
            .map(|i| {
                let th = std::f64::consts::TAU * f64::from(i) / 64.0;
                (
                    (s.obstacle_center[a] + s.obstacle_radius * th.cos()) * 1e3,
                    (s.obstacle_center[b] + s.obstacle_radius * th.sin()) * 1e3,
                )
            })
            .collect()
    };
    let path = |a: usize, b: usize| -> Vec<(f64, f64)> {
        outcome
            .trace
            .tip
            .iter()
            .map(|p| (p[a] * 1e3, p[b] * 1e3))
            .collect()
    };
    let targets = |a: usize, b: usize| -> Vec<(f64, f64)> {
        s.targets.iter().map(|p| (p[a] * 1e3, p[b] * 1e3)).collect()
    };
    let mut panels = Vec::new();
    for (a, b, name) in [(0, 1, "x–y (camera view plane)"), (0, 2, "x–z (side)")] {
        panels.push(Panel {
            title: format!("tip path, {name}"),
            x_label: format!("{} [mm]", ["x", "y", "z"][a]),
            y_label: format!("{} [mm]", ["x", "y", "z"][b]),
            series: vec![
                Series {
                    label: "tip".into(),
                    points: path(a, b),
                },
                Series {
                    label: "obstacle".into(),
                    points: circle(a, b),
                },
            ],
            markers: Some(Markers {
                label: "targets".into(),
                points: targets(a, b),
            }),
            guides: vec![],
            log_y: false,
        });
    }
    let ts = |v: &[f64]| -> Vec<(f64, f64)> {
        outcome
            .trace
            .t
            .iter()
            .copied()
            .zip(v.iter().copied())
            .collect()
    };
    panels.push(Panel {
        title: format!("RCM error (RMS {:.3} mm)", outcome.rms_rcm_error_mm),
        x_label: "time [s]".into(),
        y_label: "RCM error [mm]".into(),
        series: vec![Series {
            label: "RCM".into(),
            points: ts(&outcome.trace.rcm_mm),
        }],
        markers: None,
        guides: vec![],
        log_y: false,
    });
    panels.push(Panel {
        title: format!(
            "tip tracking error and obstacle distance (min {:.1} mm)",
            outcome.min_obstacle_distance_mm
        ),
        x_label: "time [s]".into(),
        y_label: "[mm]".into(),
        series: vec![
            Series {
                label: "tip tracking error".into(),
                points: ts(&outcome.trace.tip_mm),
            },
            Series {
                label: "shaft–obstacle distance".into(),
                points: ts(&outcome.trace.obstacle_mm),
            },
        ],
        markers: None,
        guides: vec![0.0],
        log_y: false,
    });
    let f = dir.join("target-task-fig3.16.png");
    write_panels(
        &f,
        &format!("§3.5 scripted target task on {}", outcome.robot),
        &panels,
        2,
        (640, 420),
    )?;
    Ok(vec![f])
}
