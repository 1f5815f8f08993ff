//! Thesis §3.3 (constrained interpolation) and §3.4 (helix on two arm
//! geometries, [`crate::helix`], re-exported here) with the RCM camera
//! controller of §3.2.

use std::path::{Path, PathBuf};

use serde::Serialize;
use trocar_control::rcm::{
    CameraCommand, RcmConfig, RcmController, ReferenceSwitch, camera_error, rcm_error,
};
use trocar_dq::{Quaternion, UnitDualQuaternion};
use trocar_kinematics::SerialChain;

use crate::plot::{Markers, Panel, Series, write_panels};
use crate::{Result, ensure_dir};

/// The start of §3.3 (and of the helix runs on the LWA3).
pub const LWA3_START: [f64; 7] = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0];

/// The Panda's start for the helix: the hand pointing down, elbow up, well
/// away from singularities and limits (the thesis' second arm, a Meka A2,
/// is not available; see docs/experiments.md).
pub const PANDA_START: [f64; 7] = [0.0, 0.2, 0.0, -1.8, 0.0, 2.0, 0.785];

/// The §3.3 command: 5° about x, 35° about y, 5 cm in.
pub const SECTION_3_3_COMMAND: CameraCommand = CameraCommand {
    u_alpha: 0.0872,
    u_beta: 0.61,
    u_gamma: 0.0,
    u_z: 0.05,
};

/// The N values of Figs. 3.9/3.10.
pub const SECTION_3_3_N: [usize; 6] = [0, 5, 10, 20, 50, 100];

/// One row of the §3.3 sweep.
#[derive(Debug, Clone, Serialize)]
pub struct InterpolationRow {
    /// N, the number of intermediate poses.
    pub n: usize,
    /// Iterations until `e(k) < 0.001` toward `x_d`.
    pub iterations: usize,
    /// The largest `e(k)` toward the reference being tracked (Fig. 3.9).
    pub max_error: f64,
    /// The largest `e(k)` toward the final `x_d`.
    pub max_error_final: f64,
    /// The largest RCM error, millimetres.
    pub max_rcm_error_mm: f64,
    /// `e(k)` toward `x_d` at the end.
    pub final_error: f64,
    /// Whether the run reached the tolerance within the iteration budget.
    pub converged: bool,
    /// Time series for plots (not in the JSON).
    #[serde(skip)]
    pub trace: InterpolationTrace,
}

/// Time series of one §3.3 run.
#[derive(Debug, Clone, Default)]
pub struct InterpolationTrace {
    /// `e(k)` toward the tracked reference.
    pub error: Vec<f64>,
    /// RCM error, mm.
    pub rcm_mm: Vec<f64>,
    /// Iterations at which a new reference was sent.
    pub new_reference: Vec<usize>,
}

/// How `x_d = x_rcm r_x(0.0872) r_y(0.61) t_z(0.05)` of §3.3 is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Reading {
    /// As printed: about x, then about y (the default).
    #[default]
    Printed,
    /// The rotations' order swapped: `r_y(0.61) r_x(0.0872)`.
    Swapped,
    /// Both about y (a plausible typo): `r_y(0.0872) r_y(0.61)`.
    BothY,
}

impl Reading {
    /// The name the command line and the JSON use.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Printed => "printed",
            Self::Swapped => "swapped",
            Self::BothY => "both-y",
        }
    }

    /// `x_d` in words.
    #[must_use]
    pub fn formula(self) -> &'static str {
        match self {
            Self::Printed => "x_rcm r_x(0.0872) r_y(0.61) t_z(0.05)",
            Self::Swapped => "x_rcm r_y(0.61) r_x(0.0872) t_z(0.05)",
            Self::BothY => "x_rcm r_y(0.0872) r_y(0.61) t_z(0.05)",
        }
    }

    /// The motion after `x_rcm`.
    #[must_use]
    pub fn motion(self) -> UnitDualQuaternion {
        let c = SECTION_3_3_COMMAND;
        let rot = |axis: [f64; 3], a: f64| {
            UnitDualQuaternion::from_rotation(Quaternion::from_axis_angle(axis, a))
        };
        let (x, y) = ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        let t = UnitDualQuaternion::from_translation([0.0, 0.0, c.u_z]);
        match self {
            Self::Printed => c.motion(),
            Self::Swapped => rot(y, c.u_beta) * rot(x, c.u_alpha) * t,
            Self::BothY => rot(y, c.u_alpha) * rot(y, c.u_beta) * t,
        }
    }
}

/// The name of a reference switch for the command line and the JSON.
#[must_use]
pub fn switch_name(s: ReferenceSwitch) -> &'static str {
    match s {
        ReferenceSwitch::Same => "same",
        ReferenceSwitch::Next => "next",
    }
}

/// The §3.3 result (`--json`).
#[derive(Debug, Clone, Serialize)]
pub struct InterpolationOutcome {
    /// `"rcm-interpolation"`.
    pub experiment: &'static str,
    /// The robot.
    pub robot: String,
    /// When a reached intermediate pose is replaced: `"same"` (default) or
    /// `"next"` iteration.
    pub switch: &'static str,
    /// How `x_d` is read: `"printed"` (default), `"swapped"`, `"both-y"`.
    pub reading: &'static str,
    /// `x_d` in words.
    pub x_d: &'static str,
    /// One row per N.
    pub rows: Vec<InterpolationRow>,
}

/// The §3.3 controller: (3.9) with K = 0.3 per iteration, steps reached at
/// e(k) < 0.001, no singularity evasion.
#[must_use]
pub fn section_3_3_config(n: usize) -> RcmConfig {
    RcmConfig {
        gain: 0.3,
        period: 1.0,
        interpolation_points: n,
        interpolation_threshold: 0.01,
        step_tolerance: 1e-3,
        singularity_threshold: 1e-3,
        evasion: None,
        rcm_tolerance: 1e-6,
    }
}

/// Runs the §3.3 sweep on `chain` (the LWA3 with the endoscope frame of
/// Table 3.2) from `q0`.
///
/// # Errors
/// When `q0` does not fit the chain, or a step fails.
pub fn interpolation(
    chain: &SerialChain,
    q0: &[f64],
    ns: &[usize],
    max_iterations: usize,
) -> Result<InterpolationOutcome> {
    interpolation_variant(
        chain,
        q0,
        ns,
        max_iterations,
        ReferenceSwitch::Same,
        Reading::Printed,
    )
}

/// [`interpolation`] with the reference switched in the `switch` iteration
/// and `x_d` read as `reading` (issue: §3.3's open points).
///
/// # Errors
/// As [`interpolation`].
pub fn interpolation_variant(
    chain: &SerialChain,
    q0: &[f64],
    ns: &[usize],
    max_iterations: usize,
    switch: ReferenceSwitch,
    reading: Reading,
) -> Result<InterpolationOutcome> {
    let mut rows = Vec::new();
    for &n in ns {
        let mut ctrl = RcmController::new(chain.clone(), q0, section_3_3_config(n))?
            .with_reference_switch(switch);
        let xd = if reading == Reading::Printed {
            ctrl.reference(&SECTION_3_3_COMMAND)
        } else {
            (ctrl.x_rcm() * reading.motion()).renormalize()
        };
        let p_rcm = ctrl.rcm_point();
        let mut q = q0.to_vec();
        let mut next = vec![0.0; q.len()];
        let mut trace = InterpolationTrace::default();
        let (mut max_e, mut max_ef, mut max_rcm) = (0.0f64, 0.0f64, 0.0f64);
        let mut iterations = 0;
        let mut converged = false;
        for k in 0..max_iterations {
            let x = chain.fkm(&q)?;
            let ef = camera_error(&x, &xd);
            let r = rcm_error(&x, p_rcm);
            max_rcm = max_rcm.max(r);
            max_ef = max_ef.max(ef);
            if ef < 1e-3 {
                converged = true;
                iterations = k;
                break;
            }
            let step = if reading == Reading::Printed {
                ctrl.step(&q, &SECTION_3_3_COMMAND, &mut next)?
            } else {
                ctrl.step_pose(&q, &xd, &mut next)?
            };
            if step.fault.is_some() {
                iterations = k;
                break;
            }
            max_e = max_e.max(step.report.error_norm);
            trace.error.push(step.report.error_norm);
            trace.rcm_mm.push(r * 1e3);
            if step.new_reference {
                trace.new_reference.push(k);
            }
            q.copy_from_slice(&next);
            iterations = k + 1;
        }
        let final_error = camera_error(&chain.fkm(&q)?, &xd);
        rows.push(InterpolationRow {
            n,
            iterations,
            max_error: max_e,
            max_error_final: max_ef,
            max_rcm_error_mm: max_rcm * 1e3,
            final_error,
            converged,
            trace,
        });
    }
    Ok(InterpolationOutcome {
        experiment: "rcm-interpolation",
        robot: chain.name().to_string(),
        switch: switch_name(switch),
        reading: reading.name(),
        x_d: reading.formula(),
        rows,
    })
}

/// Writes Figs. 3.9 and 3.10: for each N, `e(k)` (log scale, crosses where
/// a new reference is sent) and the RCM error, into `dir`.
///
/// # Errors
/// When a file cannot be written.
pub fn plot_interpolation(outcome: &InterpolationOutcome, dir: &Path) -> Result<Vec<PathBuf>> {
    ensure_dir(dir)?;
    let mut files = Vec::new();
    for (fig, chunk) in outcome.rows.chunks(3).enumerate() {
        let mut panels = Vec::new();
        for row in chunk {
            #[allow(clippy::cast_precision_loss)]
            let pts = |v: &[f64]| -> Vec<(f64, f64)> {
                v.iter().enumerate().map(|(k, e)| (k as f64, *e)).collect()
            };
            #[allow(clippy::cast_precision_loss)]
            let marks = row
                .trace
                .new_reference
                .iter()
                .filter_map(|&k| row.trace.error.get(k).map(|e| (k as f64, *e)))
                .collect();
            panels.push(Panel {
                title: format!("N = {}: dual quaternion error e(k)", row.n),
                x_label: "iteration".into(),
                y_label: "e(k)".into(),
                series: vec![Series {
                    label: "e(k), tracked reference".into(),
                    points: pts(&row.trace.error),
                }],
                markers: Some(Markers {
                    label: "new reference sent".into(),
                    points: marks,
                }),
                guides: vec![1e-3],
                log_y: true,
            });
            panels.push(Panel {
                title: format!(
                    "N = {}: RCM error (max {:.3} mm)",
                    row.n, row.max_rcm_error_mm
                ),
                x_label: "iteration".into(),
                y_label: "RCM error [mm]".into(),
                series: vec![Series {
                    label: "distance trocar point – shaft".into(),
                    points: pts(&row.trace.rcm_mm),
                }],
                markers: None,
                guides: vec![],
                log_y: false,
            });
        }
        let path = dir.join(format!("rcm-interpolation-fig3.{}.png", 9 + fig));
        write_panels(
            &path,
            &format!("§3.3 on {}: constrained interpolation", outcome.robot),
            &panels,
            2,
            (640, 330),
        )?;
        files.push(path);
    }
    Ok(files)
}

pub use crate::helix::{
    Helix, HelixOutcome, HelixRow, HelixSettings, HelixTrace, LWA3_NEARER_START, helix_outcome,
    helix_outcome_from, helix_run, plot_helix,
};
