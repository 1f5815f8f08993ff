//! The constrained (QP) camera controller.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::PathBuf;

use proptest::prelude::*;
use trocar_control::qp::{QpConfig, QpController, TipRegion};
use trocar_control::rcm::{CameraCommand, RcmConfig, RcmController, rcm_error};
use trocar_kinematics::{SerialChain, load_robot};

fn arm() -> SerialChain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../workspaces/robots/schunk-lwa3-endoscope.toml");
    load_robot(&p, None, None).unwrap()
}

const Q0: [f64; 7] = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0];
/// The QP's guarantee is first order: over one 10 ms step the distance can
/// exceed the bound by a second-order term; 1 µm covers it here.
const DISCRETISATION: f64 = 1e-6;

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, failure_persistence: None, ..ProptestConfig::default() })]

    /// Random camera commands, changing every 20 steps: the QP never lets
    /// the RCM distance past its radius; the interpolating controller's RCM
    /// error on the same commands is reported for comparison.
    #[test]
    fn the_rcm_bound_holds_under_random_commands(cmds in prop::collection::vec((-0.3f64..0.3, -0.3f64..0.3, -0.5f64..0.5, 0.0f64..0.06), 4)) {
        let chain = arm();
        let radius = 5e-4;
        let mut qp = QpController::new(chain.clone(), &Q0, QpConfig { rcm_radius: radius, ..QpConfig::default() }).unwrap();
        let mut interp = RcmController::new(chain.clone(), &Q0, RcmConfig { gain: 30.0, period: 0.01, ..RcmConfig::default() }).unwrap();
        let x_rcm = chain.fkm(&Q0).unwrap();
        let (mut q, mut qi) = (Q0.to_vec(), Q0.to_vec());
        let mut next = vec![0.0; 7];
        let (mut worst_qp, mut worst_interp) = (0.0f64, 0.0f64);
        for (a, b, g, z) in cmds {
            let cmd = CameraCommand { u_alpha: a, u_beta: b, u_gamma: g, u_z: z };
            let xd = (x_rcm * cmd.motion()).renormalize();
            for _ in 0..20 {
                if qp.step(&q, &xd, &mut next).is_ok() {
                    q.copy_from_slice(&next);
                }
                worst_qp = worst_qp.max(rcm_error(&chain.fkm(&q).unwrap(), qp.rcm_point()));
                if interp.step(&qi, &cmd, &mut next).is_ok() {
                    qi.copy_from_slice(&next);
                }
                worst_interp = worst_interp.max(rcm_error(&chain.fkm(&qi).unwrap(), qp.rcm_point()));
            }
        }
        prop_assert!(worst_qp <= radius + DISCRETISATION, "QP RCM error {} mm > {} mm", worst_qp * 1e3, radius * 1e3);
        eprintln!("rcm_error_mm qp={:.4} interpolating={:.4}", worst_qp * 1e3, worst_interp * 1e3);
    }
}

#[test]
fn the_qp_tracks_a_reachable_target() {
    let chain = arm();
    let mut qp = QpController::new(chain.clone(), &Q0, QpConfig::default()).unwrap();
    let cmd = CameraCommand {
        u_alpha: 0.0872,
        u_beta: 0.61,
        u_gamma: 0.0,
        u_z: 0.05,
    };
    let xd = (chain.fkm(&Q0).unwrap() * cmd.motion()).renormalize();
    let mut q = Q0.to_vec();
    let mut next = vec![0.0; 7];
    let mut last = f64::INFINITY;
    for _ in 0..3000 {
        let s = qp.step(&q, &xd, &mut next).unwrap();
        last = s.error;
        q.copy_from_slice(&next);
    }
    assert!(last < 1e-3, "e = {last}");
}

#[test]
fn infeasible_constraints_hold_the_arm_with_a_reason() {
    let chain = arm();
    let tip = chain.fkm(&Q0).unwrap().translation();
    // The tip must be both 5 cm above and 5 cm below where it is.
    let regions = vec![
        TipRegion::HalfSpace {
            point: [tip[0], tip[1], tip[2] + 0.05],
            normal: [0.0, 0.0, 1.0],
        },
        TipRegion::HalfSpace {
            point: [tip[0], tip[1], tip[2] - 0.05],
            normal: [0.0, 0.0, -1.0],
        },
    ];
    let mut qp = QpController::new(
        chain.clone(),
        &Q0,
        QpConfig {
            tip_regions: regions,
            ..QpConfig::default()
        },
    )
    .unwrap();
    let xd = chain.fkm(&[0.1, 0.7, 0.0, 0.8, 0.0, 1.4, 0.1]).unwrap();
    let mut next = [9.0; 7];
    let e = qp.step(&Q0, &xd, &mut next).unwrap_err();
    assert!(
        e.to_string().contains("holding") && e.to_string().contains("constraints"),
        "{e}"
    );
    assert_eq!(next, Q0, "the arm holds");
    assert!(next.iter().all(|v| v.is_finite()));
    // Bad parameters and input.
    assert!(
        QpController::new(
            chain.clone(),
            &Q0,
            QpConfig {
                gain: 0.0,
                ..QpConfig::default()
            }
        )
        .is_err()
    );
    assert!(
        QpController::new(
            chain.clone(),
            &Q0,
            QpConfig {
                rcm_radius: -1.0,
                ..QpConfig::default()
            }
        )
        .is_err()
    );
    let mut qp = QpController::new(chain, &Q0, QpConfig::default()).unwrap();
    let mut bad = Q0;
    bad[2] = f64::NAN;
    assert!(qp.step(&bad, &xd, &mut next).is_err());
}
