//! One control step of each controller on the 7-DOF LWA3.
//! Goals: plain pose step ≤ 2 µs, nullspace step with the numerical κ
//! gradient ≤ 15 µs.
#![allow(
    missing_docs,
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "benchmark"
)]

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use trocar_control::{
    Controller, Damped, Evasion, Filtered, Gradient, Measure, MoorePenrose, NullspaceController,
    Part, PartialController, PoseController, PoseError, TaskPriorityController,
};
use trocar_kinematics::load_robot;

fn bench(c: &mut Criterion) {
    let p =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../workspaces/robots/schunk-lwa3.toml");
    let chain = load_robot(&p, None, None).unwrap();
    let q = [0.1, 0.75, -0.1, 0.75, 0.1, 1.5, 0.1];
    let target = chain.fkm(&[0.2, 0.7, 0.0, 0.8, 0.0, 1.4, 0.2]).unwrap();
    let controllers: Vec<(&str, Box<dyn Controller>)> = vec![
        (
            "pose invariant pinv (plain)",
            Box::new(
                PoseController::new(
                    chain.clone(),
                    PoseError::Invariant,
                    0.3,
                    Box::new(MoorePenrose),
                )
                .unwrap(),
            ),
        ),
        (
            "pose subtractive pinv",
            Box::new(
                PoseController::new(
                    chain.clone(),
                    PoseError::Subtractive,
                    0.35,
                    Box::new(MoorePenrose),
                )
                .unwrap(),
            ),
        ),
        (
            "pose subtractive damped",
            Box::new(
                PoseController::new(
                    chain.clone(),
                    PoseError::Subtractive,
                    0.35,
                    Box::new(Damped::new(0.1).unwrap()),
                )
                .unwrap(),
            ),
        ),
        (
            "pose subtractive filtered",
            Box::new(
                PoseController::new(
                    chain.clone(),
                    PoseError::Subtractive,
                    0.35,
                    Box::new(Filtered::new(0.1, 0.01, 0.1).unwrap()),
                )
                .unwrap(),
            ),
        ),
        (
            "translation only damped",
            Box::new(
                PartialController::new(
                    chain.clone(),
                    Part::Translation,
                    0.35,
                    Box::new(Damped::new(0.1).unwrap()),
                )
                .unwrap(),
            ),
        ),
        (
            "rotation only damped",
            Box::new(
                PartialController::new(
                    chain.clone(),
                    Part::Rotation,
                    0.35,
                    Box::new(Damped::new(0.1).unwrap()),
                )
                .unwrap(),
            ),
        ),
        (
            "task priority",
            Box::new(
                TaskPriorityController::new(
                    chain.clone(),
                    0.25,
                    0.05,
                    Box::new(Damped::new(0.15).unwrap()),
                    Box::new(Damped::new(0.4).unwrap()),
                )
                .unwrap(),
            ),
        ),
        (
            "nullspace singularity evasion (n+1 κ)",
            Box::new(
                NullspaceController::new(
                    chain.clone(),
                    0.3,
                    Box::new(MoorePenrose),
                    Box::new(Damped::new(1e-4).unwrap()),
                    Evasion {
                        measure: Measure::InverseKappa,
                        gradient: Gradient::Analytic,
                        desired: 1.0,
                        gain: 0.1,
                    },
                )
                .unwrap(),
            ),
        ),
    ];
    let mut next = [0.0; 7];
    for (name, mut ctrl) in controllers {
        c.bench_function(&format!("step {name}"), |b| {
            b.iter(|| {
                ctrl.step(black_box(&q), black_box(&target), 0.01, &mut next)
                    .unwrap()
            })
        });
    }
}

fn bench_rcm(c: &mut Criterion) {
    use trocar_control::rcm::{CameraCommand, ConstrainedPath, RcmConfig, RcmController};
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../workspaces/robots/schunk-lwa3-endoscope.toml");
    let chain = load_robot(&p, None, None).unwrap();
    let q0 = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0];
    let cmd = CameraCommand {
        u_alpha: 0.0872,
        u_beta: 0.61,
        u_gamma: 0.0,
        u_z: 0.05,
    };
    for (name, evasion) in [
        ("rcm step (interpolating, N = 5)", None),
        (
            "rcm step with singularity evasion",
            Some(Evasion {
                measure: Measure::InverseKappa,
                gradient: Gradient::Analytic,
                desired: 1.0,
                gain: 0.01,
            }),
        ),
    ] {
        let mut ctrl = RcmController::new(
            chain.clone(),
            &q0,
            RcmConfig {
                evasion,
                ..RcmConfig::default()
            },
        )
        .unwrap();
        let mut q = q0;
        let mut next = [0.0; 7];
        let mut k = 0u32;
        c.bench_function(name, |b| {
            b.iter(|| {
                ctrl.step(black_box(&q), black_box(&cmd), &mut next)
                    .unwrap();
                k += 1;
                if k == 300 {
                    k = 0;
                    q = q0;
                    ctrl.reset();
                } else {
                    q = next;
                }
            })
        });
    }
    let ctrl = RcmController::new(chain.clone(), &q0, RcmConfig::default()).unwrap();
    let x = chain.fkm(&[0.05, 0.7, 0.02, 0.8, 0.0, 1.45, 0.01]).unwrap();
    let xd = ctrl.reference(&cmd);
    c.bench_function("interpolation build N = 100", |b| {
        b.iter(|| {
            ConstrainedPath::new(
                black_box(&ctrl.rcm_pose()),
                black_box(&x),
                black_box(&xd),
                100,
            )
        })
    });
    c.bench_function("interpolation build + all 101 poses, N = 100", |b| {
        b.iter(|| {
            let p = ConstrainedPath::new(
                black_box(&ctrl.rcm_pose()),
                black_box(&x),
                black_box(&xd),
                100,
            );
            (0..=p.len()).map(|m| p.pose(m)).fold(0.0, |a, x| a + x.p.w)
        })
    });
}

fn bench_qp(c: &mut Criterion) {
    use trocar_control::qp::{QpConfig, QpController};
    use trocar_control::rcm::CameraCommand;
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../workspaces/robots/schunk-lwa3-endoscope.toml");
    let chain = load_robot(&p, None, None).unwrap();
    let q0 = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0];
    let mut qp = QpController::new(chain.clone(), &q0, QpConfig::default()).unwrap();
    let cmd = CameraCommand {
        u_alpha: 0.0872,
        u_beta: 0.61,
        u_gamma: 0.0,
        u_z: 0.05,
    };
    let xd = (chain.fkm(&q0).unwrap() * cmd.motion()).renormalize();
    let mut q = q0;
    let mut next = [0.0; 7];
    let mut k = 0u32;
    c.bench_function("QP camera step (RCM VFI, limits; 7-DOF LWA3)", |b| {
        b.iter(|| {
            if qp.step(black_box(&q), &xd, &mut next).is_ok() {
                q = next;
            }
            k += 1;
            if k == 300 {
                k = 0;
                q = q0;
            }
        })
    });
}

criterion_group!(benches, bench, bench_rcm, bench_qp);
criterion_main!(benches);
