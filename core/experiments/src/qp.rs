//! The interpolating RCM controller of §3.2 and the constrained QP
//! controller side by side, on the §3.3 task and the §3.4 helix.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;
use trocar_control::qp::{QpConfig, QpController};
use trocar_control::rcm::{CameraCommand, RcmController, camera_error, rcm_error, tip_error};
use trocar_kinematics::SerialChain;

use crate::plot::{Panel, Series, write_panels};
use crate::rcm::{Helix, SECTION_3_3_COMMAND, section_3_3_config};
use crate::{Result, ensure_dir};

/// One controller on one task.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// `"§3.3"` or `"helix"`.
    pub task: String,
    /// The robot.
    pub robot: String,
    /// `"interpolating"` (§3.2, N = 5) or `"qp"`.
    pub controller: String,
    /// Largest RCM error, mm.
    pub max_rcm_error_mm: f64,
    /// RMS RCM error, mm.
    pub rms_rcm_error_mm: f64,
    /// Largest tip error against the reference of each step (helix), or the
    /// final `e(k)` toward x_d (§3.3), as named in `tip_metric`.
    pub tip_error: f64,
    /// What `tip_error` is.
    pub tip_metric: &'static str,
    /// Iterations run (§3.3: until `e(k) < 0.001`).
    pub iterations: usize,
    /// Mean wall time per control step, µs (a measurement on this machine).
    pub time_per_step_us: f64,
    /// Set when the controller stopped the arm.
    pub fault: Option<String>,
    /// RCM error per iteration, mm (for plots; not in the JSON).
    #[serde(skip)]
    pub rcm_trace_mm: Vec<f64>,
}

/// The whole comparison (`--json`).
#[derive(Debug, Clone, Serialize)]
pub struct Outcome {
    /// `"rcm-qp"`.
    pub experiment: &'static str,
    /// The QP's RCM radius, mm.
    pub qp_rcm_radius_mm: f64,
    /// All rows.
    pub rows: Vec<Row>,
}

/// The QP settings used: the §3.3 gain per iteration (T = 1), a VFI gain
/// of 0.5 per iteration, an RCM radius of 0.1 mm.
#[must_use]
pub fn qp_config() -> QpConfig {
    QpConfig {
        objective: trocar_control::qp::QpObjective::Invariant,
        solver: trocar_control::qp::QpSolver::ActiveSet,
        gain: 0.3,
        damping: 1e-6,
        period: 1.0,
        rcm_radius: 1e-4,
        vfi_gain: 0.5,
        tip_regions: Vec::new(),
        clearances: Vec::new(),
    }
}

fn stats(v: &[f64]) -> (f64, f64) {
    let max = v.iter().fold(0.0f64, |m, x| m.max(*x));
    #[allow(clippy::cast_precision_loss)]
    let rms = (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
    (max, rms)
}

/// The §3.3 task with both controllers.
///
/// # Errors
/// When a controller refuses its setup.
pub fn section_3_3(chain: &SerialChain, q0: &[f64]) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    let mut interp = RcmController::new(chain.clone(), q0, section_3_3_config(5))?;
    let xd = interp.reference(&SECTION_3_3_COMMAND);
    let mut qp = QpController::new(chain.clone(), q0, qp_config())?;
    let p = interp.rcm_point();
    for name in ["interpolating", "qp"] {
        let mut q = q0.to_vec();
        let mut next = vec![0.0; q.len()];
        let mut trace = Vec::new();
        let mut fault = None;
        let start = Instant::now();
        let mut k = 0;
        while k < 20_000 {
            let x = chain.fkm(&q)?;
            trace.push(rcm_error(&x, p) * 1e3);
            if camera_error(&x, &xd) < 1e-3 {
                break;
            }
            let ok = if name == "qp" {
                qp.step(&q, &xd, &mut next)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            } else {
                interp
                    .step(&q, &SECTION_3_3_COMMAND, &mut next)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            };
            if let Err(e) = ok {
                fault = Some(e);
                break;
            }
            q.copy_from_slice(&next);
            k += 1;
        }
        #[allow(clippy::cast_precision_loss)]
        let t = start.elapsed().as_secs_f64() * 1e6 / k.max(1) as f64;
        let (max, rms) = stats(&trace);
        rows.push(Row {
            task: "§3.3".into(),
            robot: chain.name().into(),
            controller: name.into(),
            max_rcm_error_mm: max,
            rms_rcm_error_mm: rms,
            tip_error: camera_error(&chain.fkm(&q)?, &xd),
            tip_metric: "final e(k) toward x_d",
            iterations: k,
            time_per_step_us: t,
            fault,
            rcm_trace_mm: trace,
        });
    }
    Ok(rows)
}

/// Both controllers on the §3.3 task (the LWA3) and the helix (the LWA3
/// and the Panda): what `trocar experiment rcm-qp` prints.
///
/// # Errors
/// As [`section_3_3`] and [`helix`].
pub fn outcome(lwa3: &SerialChain, panda: &SerialChain) -> Result<Outcome> {
    use crate::rcm::{Helix, LWA3_START, PANDA_START};
    let h = Helix::default();
    let mut rows = section_3_3(lwa3, &LWA3_START)?;
    rows.extend(helix(lwa3, &LWA3_START, &h)?);
    rows.extend(helix(panda, &PANDA_START, &h)?);
    Ok(Outcome {
        experiment: "rcm-qp",
        qp_rcm_radius_mm: qp_config().rcm_radius * 1e3,
        rows,
    })
}

/// The helix on one arm with both controllers, one reference per iteration.
///
/// # Errors
/// When a controller refuses its setup.
pub fn helix(chain: &SerialChain, q0: &[f64], helix: &Helix) -> Result<Vec<Row>> {
    let mut rows = Vec::new();
    let cfg = trocar_control::rcm::RcmConfig {
        interpolation_points: 0,
        interpolation_threshold: 1.0,
        ..section_3_3_config(0)
    };
    let mut interp = RcmController::new(chain.clone(), q0, cfg)?;
    let mut qp = QpController::new(chain.clone(), q0, qp_config())?;
    let p = interp.rcm_point();
    for name in ["interpolating", "qp"] {
        let mut q = q0.to_vec();
        let mut next = vec![0.0; q.len()];
        let (mut rcm, mut tip) = (Vec::new(), Vec::new());
        let mut fault = None;
        let start = Instant::now();
        let mut k = 0;
        for i in 0..helix.len() {
            let cmd = CameraCommand::toward(helix.point(i));
            let xd = interp.reference(&cmd);
            let ok = if name == "qp" {
                qp.step(&q, &xd, &mut next)
                    .map(|_| ())
                    .map_err(|e| e.to_string())
            } else {
                interp
                    .step(&q, &cmd, &mut next)
                    .map_err(|e| e.to_string())
                    .and_then(|s| s.fault.map_or(Ok(()), |f| Err(f.to_string())))
            };
            if let Err(e) = ok {
                fault = Some(e);
                break;
            }
            q.copy_from_slice(&next);
            let x = chain.fkm(&q)?;
            rcm.push(rcm_error(&x, p) * 1e3);
            tip.push(tip_error(&x, &xd, 0.0) * 1e3);
            k += 1;
        }
        #[allow(clippy::cast_precision_loss)]
        let t = start.elapsed().as_secs_f64() * 1e6 / k.max(1) as f64;
        let (max, rms) = stats(&rcm);
        rows.push(Row {
            task: "helix".into(),
            robot: chain.name().into(),
            controller: name.into(),
            max_rcm_error_mm: max,
            rms_rcm_error_mm: rms,
            tip_error: stats(&tip).0,
            tip_metric: "max tip error, mm",
            iterations: k,
            time_per_step_us: t,
            fault,
            rcm_trace_mm: rcm,
        });
    }
    Ok(rows)
}

/// Writes `rcm-qp.png`: the RCM error of both controllers on each task.
///
/// # Errors
/// When the file cannot be written.
pub fn plot(outcome: &Outcome, dir: &Path) -> Result<Vec<PathBuf>> {
    ensure_dir(dir)?;
    let mut panels = Vec::new();
    let mut tasks: Vec<(String, String)> = outcome
        .rows
        .iter()
        .map(|r| (r.task.clone(), r.robot.clone()))
        .collect();
    tasks.dedup();
    for (task, robot) in tasks {
        #[allow(clippy::cast_precision_loss)]
        let series = outcome
            .rows
            .iter()
            .filter(|r| r.task == task && r.robot == robot)
            .map(|r| Series {
                label: r.controller.clone(),
                points: r
                    .rcm_trace_mm
                    .iter()
                    .enumerate()
                    .map(|(k, v)| (k as f64, *v))
                    .collect(),
            })
            .collect();
        panels.push(Panel {
            title: format!("{task} on {robot}: RCM error"),
            x_label: "iteration".into(),
            y_label: "RCM error [mm]".into(),
            series,
            markers: None,
            guides: vec![outcome.qp_rcm_radius_mm],
            log_y: false,
        });
    }
    let f = dir.join("rcm-qp.png");
    write_panels(
        &f,
        "interpolating (§3.2) vs QP with the RCM as a VFI",
        &panels,
        1,
        (1000, 320),
    )?;
    Ok(vec![f])
}
