//! `trocar bench`: the QP camera step, and one solution for the comparison
//! with DQ Robotics' `DQ_ClassicQPController` + `DQ_QuadprogSolver`
//! (`benches/compare/compare.py` solves the same program with them).
//!
//! The case: the LWA3 (standard DH, `schunk-lwa3.toml`) inserted at the
//! §3.3 start, the trocar at its effector there, the §3.3 step as the
//! target (`x_rcm r_x(0.0872) r_y(0.61) t_z(0.05)`); 20 QP steps from the
//! start, so that the shaft is off the trocar point (at the start the RCM
//! VFI's gradient is zero) and the velocity limits bind, then the step timed
//! and recorded. The pose objective is DQ Robotics' program; the invariant
//! one, trocar's default, is timed next to it.

use std::hint::black_box;

use serde::Serialize;
use trocar_control::qp::{QpConfig, QpController, QpObjective};
use trocar_control::rcm::CameraCommand;
use trocar_kinematics::SerialChain;

use crate::bench::{Figure, measure};

/// QP steps before the timed one (see the module doc).
const WARM_UP: usize = 3;

/// The §3.3 start.
const START: [f64; 7] = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0];

/// One QP step's problem and trocar's solution.
#[derive(Debug, Serialize)]
pub(crate) struct QpCheck {
    /// The robot file.
    robot: &'static str,
    /// The joint positions of the step.
    q: Vec<f64>,
    /// The target pose, vec8.
    target: Vec<f64>,
    /// The trocar point, m.
    rcm_point: [f64; 3],
    /// Task gain η, 1/s.
    gain: f64,
    /// Damping λ.
    damping: f64,
    /// Control period, s.
    period: f64,
    /// RCM radius, m (the VFI aims at 0.9 of it).
    rcm_radius: f64,
    /// VFI gain η_d, 1/s.
    vfi_gain: f64,
    /// trocar's joint velocity (after the exact check).
    qdot: Vec<f64>,
    /// The program's solution (before it).
    solution: Vec<f64>,
    /// The share of the QP's step kept by the exact check (1: all of it).
    step_scale: f64,
}

/// The QP figures and the recorded step.
///
/// # Errors
/// The controller's, as text.
pub(crate) fn qp_figures(
    lwa3: &SerialChain,
    batches: usize,
    scale: u64,
) -> Result<(Vec<Figure>, QpCheck), String> {
    let config = |objective| QpConfig {
        objective,
        ..QpConfig::default()
    };
    let x_rcm = lwa3.fkm(&START).map_err(|e| e.to_string())?;
    let target = (x_rcm
        * CameraCommand {
            u_alpha: 0.0872,
            u_beta: 0.61,
            u_gamma: 0.0,
            u_z: 0.05,
        }
        .motion())
    .renormalize();
    let mut figures = Vec::new();
    let mut check = None;
    for (name, objective) in [
        (
            "QP camera step, pose objective (DQ_ClassicQPController's program)",
            QpObjective::Pose,
        ),
        (
            "QP camera step, invariant objective (controller-camera-qp)",
            QpObjective::Invariant,
        ),
    ] {
        let mut qp = QpController::new(lwa3.clone(), &START, config(objective))
            .map_err(|e| e.to_string())?;
        let mut q = START.to_vec();
        let mut next = vec![0.0; 7];
        for _ in 0..WARM_UP {
            qp.step(&q, &target, &mut next).map_err(|e| e.to_string())?;
            q.copy_from_slice(&next);
        }
        if objective == QpObjective::Pose {
            let s = qp.step(&q, &target, &mut next).map_err(|e| e.to_string())?;
            let c = config(objective);
            check = Some(QpCheck {
                robot: "workspaces/robots/schunk-lwa3.toml",
                q: q.clone(),
                target: target.as_dual_quaternion().vec8().iter().copied().collect(),
                rcm_point: qp.rcm_point(),
                gain: c.gain,
                damping: c.damping,
                period: c.period,
                rcm_radius: c.rcm_radius,
                vfi_gain: c.vfi_gain,
                qdot: s.qdot,
                solution: s.solution,
                step_scale: s.step_scale,
            });
        }
        figures.push(measure(name, batches, 100 * scale, || {
            black_box(qp.step(black_box(&q), &target, &mut next).ok());
        }));
    }
    let check = check.ok_or("no pose-objective step")?;
    Ok((figures, check))
}
