//! Thesis §3.4: a conical helix with the RCM camera controller on two arm
//! geometries (the LWA3 of Table 3.1, the Panda from its URDF).

use std::path::{Path, PathBuf};

use serde::Serialize;
use trocar_control::Evasion;
use trocar_control::rcm::{CameraCommand, RcmConfig, RcmController, rcm_error, tip_error};
use trocar_kinematics::SerialChain;

use crate::plot::{Panel, Series, write_panels};
use crate::rcm::{LWA3_START, PANDA_START, section_3_3_config};
use crate::{Result, ensure_dir};

/// The conical helix of the §3.4 runs, in the RCM frame (metres): after a
/// straight insertion to `depth_start`, the tip circles `turns` times while
/// its radius grows linearly from 0 to `radius` and its depth from
/// `depth_start` to `depth_end`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Helix {
    /// Depth where the helix starts, m.
    pub depth_start: f64,
    /// Depth where it ends, m.
    pub depth_end: f64,
    /// Final radius, m.
    pub radius: f64,
    /// Number of turns.
    pub turns: f64,
    /// Iterations of the straight insertion before the helix.
    pub insertion_points: usize,
    /// Iterations (one reference each) along the helix.
    pub helix_points: usize,
}

impl Default for Helix {
    fn default() -> Self {
        Self {
            depth_start: 0.04,
            depth_end: 0.08,
            radius: 0.02,
            turns: 4.0,
            insertion_points: 400,
            helix_points: 4000,
        }
    }
}

impl Helix {
    /// The desired tip position at reference `k` (RCM frame).
    #[must_use]
    pub fn point(&self, k: usize) -> [f64; 3] {
        #[allow(clippy::cast_precision_loss)]
        if k < self.insertion_points {
            let s = (k + 1) as f64 / self.insertion_points as f64;
            return [0.0, 0.0, s * self.depth_start];
        }
        #[allow(clippy::cast_precision_loss)]
        let s = ((k - self.insertion_points) as f64 / self.helix_points.max(1) as f64).min(1.0);
        let a = std::f64::consts::TAU * self.turns * s;
        let rho = self.radius * s;
        [
            rho * a.cos(),
            rho * a.sin(),
            self.depth_start + (self.depth_end - self.depth_start) * s,
        ]
    }

    /// All references.
    #[must_use]
    pub fn len(&self) -> usize {
        self.insertion_points + self.helix_points + 1
    }

    /// Never empty.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        false
    }
}

/// One arm of the §3.4 comparison.
#[derive(Debug, Clone, Serialize)]
pub struct HelixRow {
    /// The robot.
    pub robot: String,
    /// Largest tip tracking error, mm.
    pub max_tip_error_mm: f64,
    /// RMS tip tracking error, mm.
    pub rms_tip_error_mm: f64,
    /// Largest RCM error, mm.
    pub max_rcm_error_mm: f64,
    /// RMS RCM error, mm.
    pub rms_rcm_error_mm: f64,
    /// Iterations run.
    pub iterations: usize,
    /// The smallest `σ_min(N)` met on the way.
    pub min_sigma_min: f64,
    /// Set when the controller stopped the arm (a singularity or a limit).
    pub fault: Option<String>,
    /// Time series for plots (not in the JSON).
    #[serde(skip)]
    pub trace: HelixTrace,
}

/// Time series of one helix run, in the RCM frame.
#[derive(Debug, Clone, Default)]
pub struct HelixTrace {
    /// Desired tip, m.
    pub desired: Vec<[f64; 3]>,
    /// Actual tip, m.
    pub actual: Vec<[f64; 3]>,
    /// Tip error, mm.
    pub tip_mm: Vec<f64>,
    /// RCM error, mm.
    pub rcm_mm: Vec<f64>,
}

/// The §3.4 result (`--json`).
#[derive(Debug, Clone, Serialize)]
pub struct HelixOutcome {
    /// `"helix"`.
    pub experiment: &'static str,
    /// The path.
    pub helix: Helix,
    /// The controller gain (per iteration).
    pub gain: f64,
    /// The singularity-evasion gain `K_s` (0: off), with `s = 1/κ`, `s_d = 1`.
    pub evasion_gain: f64,
    /// The halt threshold on `σ_min(N)`.
    pub singularity_threshold: f64,
    /// Where each arm starts (its trocar is its effector there), in the
    /// order of `robots`.
    pub starts: Vec<Vec<f64>>,
    /// One row per robot.
    pub robots: Vec<HelixRow>,
}

/// The LWA3 start with the trocar 11.6 mm nearer its base than
/// [`LWA3_START`]'s and the shaft in the same direction (the elbow bent
/// 0.1 rad more): from it the helix completes, where from the §3.3 start
/// the last turn straightens the elbow (docs/experiments.md, §3.4).
pub const LWA3_NEARER_START: [f64; 7] = [0.0, 0.7, 0.0, 0.85, 0.0, 1.45, 0.0];

/// The tip (the controlled shaft point) of pose `x` in the RCM frame.
fn in_rcm_frame(ctrl: &RcmController, x: &trocar_dq::UnitDualQuaternion) -> [f64; 3] {
    (ctrl.rcm_pose().conjugate() * *x).translation()
}

/// The controller settings of a helix run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HelixSettings {
    /// Gain K per iteration (§3.3: 0.3).
    pub gain: f64,
    /// Optional singularity evasion.
    pub evasion: Option<Evasion>,
    /// Halt below this `σ_min(N)`.
    pub singularity_threshold: f64,
}

impl Default for HelixSettings {
    fn default() -> Self {
        Self {
            gain: 0.3,
            evasion: None,
            singularity_threshold: 1e-3,
        }
    }
}

/// Runs the helix on one arm from `q0`: one reference per iteration, the
/// §3.3 controller (K = 0.3, no interpolation: the references are close),
/// optionally with singularity evasion (3.3).
///
/// # Errors
/// When `q0` does not fit the chain, or a step fails.
pub fn helix_run(
    chain: &SerialChain,
    q0: &[f64],
    helix: &Helix,
    settings: &HelixSettings,
) -> Result<HelixRow> {
    let config = RcmConfig {
        gain: settings.gain,
        interpolation_points: 0,
        interpolation_threshold: 1.0,
        evasion: settings.evasion,
        singularity_threshold: settings.singularity_threshold,
        ..section_3_3_config(0)
    };
    let mut ctrl = RcmController::new(chain.clone(), q0, config)?;
    let p_rcm = ctrl.rcm_point();
    let mut q = q0.to_vec();
    let mut next = vec![0.0; q.len()];
    let mut trace = HelixTrace::default();
    let mut fault = None;
    let mut iterations = 0;
    let mut min_sigma = f64::INFINITY;
    for k in 0..helix.len() {
        let cmd = CameraCommand::toward(helix.point(k));
        let xd = ctrl.reference(&cmd);
        let step = ctrl.step(&q, &cmd, &mut next)?;
        min_sigma = min_sigma.min(step.report.sigma_min);
        q.copy_from_slice(&next);
        iterations = k + 1;
        // Errors of the pose reached after the step, against this reference.
        let x = chain.fkm(&q)?;
        trace.desired.push(in_rcm_frame(&ctrl, &xd));
        trace.actual.push(in_rcm_frame(&ctrl, &x));
        trace.tip_mm.push(tip_error(&x, &xd, 0.0) * 1e3);
        trace.rcm_mm.push(rcm_error(&x, p_rcm) * 1e3);
        if let Some(f) = step.fault {
            fault = Some(f.to_string());
            break;
        }
    }
    let stats = |v: &[f64]| {
        let max = v.iter().fold(0.0f64, |m, x| m.max(*x));
        #[allow(clippy::cast_precision_loss)]
        let rms = (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
        (max, rms)
    };
    let (max_tip, rms_tip) = stats(&trace.tip_mm);
    let (max_rcm, rms_rcm) = stats(&trace.rcm_mm);
    Ok(HelixRow {
        robot: chain.name().to_string(),
        max_tip_error_mm: max_tip,
        rms_tip_error_mm: rms_tip,
        max_rcm_error_mm: max_rcm,
        rms_rcm_error_mm: rms_rcm,
        iterations,
        min_sigma_min: min_sigma,
        fault,
        trace,
    })
}

/// The §3.4 helix on both arms of the thesis' comparison, each from its
/// start ([`LWA3_START`], [`PANDA_START`]), with `settings`: what `trocar
/// experiment helix` prints.
///
/// # Errors
/// As [`helix_run`].
pub fn helix_outcome(
    lwa3: &SerialChain,
    panda: &SerialChain,
    settings: &HelixSettings,
) -> Result<HelixOutcome> {
    helix_outcome_from(lwa3, panda, settings, &LWA3_START)
}

/// [`helix_outcome`] with the LWA3 starting at `lwa3_start` (e.g.
/// [`LWA3_NEARER_START`]); the Panda from [`PANDA_START`].
///
/// # Errors
/// As [`helix_run`].
pub fn helix_outcome_from(
    lwa3: &SerialChain,
    panda: &SerialChain,
    settings: &HelixSettings,
    lwa3_start: &[f64],
) -> Result<HelixOutcome> {
    let helix = Helix::default();
    let robots = vec![
        helix_run(lwa3, lwa3_start, &helix, settings)?,
        helix_run(panda, &PANDA_START, &helix, settings)?,
    ];
    Ok(HelixOutcome {
        experiment: "helix",
        helix,
        gain: settings.gain,
        evasion_gain: settings.evasion.map_or(0.0, |e| e.gain),
        singularity_threshold: settings.singularity_threshold,
        starts: vec![lwa3_start.to_vec(), PANDA_START.to_vec()],
        robots,
    })
}

/// Writes Fig. 3.11 (the tip path: x–y and x–z projections, desired and
/// actual, per robot) and Fig. 3.12 (tip and RCM errors) into `dir`.
///
/// # Errors
/// When a file cannot be written.
pub fn plot_helix(outcome: &HelixOutcome, dir: &Path) -> Result<Vec<PathBuf>> {
    ensure_dir(dir)?;
    let mut path_panels = Vec::new();
    let mut err_panels = Vec::new();
    let proj = |v: &[[f64; 3]], a: usize, b: usize| -> Vec<(f64, f64)> {
        v.iter().map(|p| (p[a] * 1e3, p[b] * 1e3)).collect()
    };
    for row in &outcome.robots {
        for (a, b, name) in [
            (0, 1, "x–y (looking down the trocar)"),
            (0, 2, "x–z (side)"),
        ] {
            path_panels.push(Panel {
                title: format!("{}: tip path, {name}", row.robot),
                x_label: format!("{} [mm]", ["x", "y", "z"][a]),
                y_label: format!("{} [mm]", ["x", "y", "z"][b]),
                series: vec![
                    Series {
                        label: "desired".into(),
                        points: proj(&row.trace.desired, a, b),
                    },
                    Series {
                        label: "actual".into(),
                        points: proj(&row.trace.actual, a, b),
                    },
                ],
                markers: None,
                guides: vec![],
                log_y: false,
            });
        }
    }
    for (label, pick) in [("tip tracking error [mm]", 0usize), ("RCM error [mm]", 1)] {
        #[allow(clippy::cast_precision_loss)]
        err_panels.push(Panel {
            title: label.to_string(),
            x_label: "iteration".into(),
            y_label: label.into(),
            series: outcome
                .robots
                .iter()
                .map(|r| Series {
                    label: r.robot.clone(),
                    points: (if pick == 0 {
                        &r.trace.tip_mm
                    } else {
                        &r.trace.rcm_mm
                    })
                    .iter()
                    .enumerate()
                    .map(|(k, v)| (k as f64, *v))
                    .collect(),
                })
                .collect(),
            markers: None,
            guides: vec![],
            log_y: false,
        });
    }
    let f1 = dir.join("helix-fig3.11-path.png");
    write_panels(
        &f1,
        "§3.4 conical helix: tip path in the RCM frame",
        &path_panels,
        2,
        (560, 440),
    )?;
    let f2 = dir.join("helix-fig3.12-errors.png");
    write_panels(
        &f2,
        "§3.4 conical helix: errors",
        &err_panels,
        1,
        (1000, 360),
    )?;
    Ok(vec![f1, f2])
}
