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

fn margin_for_test() -> f64 {
    0.003
}

/// A second shaft in the way: the QP keeps this shaft at least the margin
/// away from it, where without the constraint it would pass through.
#[test]
fn shaft_clearance_is_kept() {
    use trocar_control::qp::Clearance;
    use trocar_kinematics::distance::closest_parameters;
    let chain = arm();
    let x_rcm = chain.fkm(&Q0).unwrap();
    let cmd = CameraCommand {
        u_alpha: 0.0,
        u_beta: 0.4,
        u_gamma: 0.0,
        u_z: 0.02,
    };
    let xd = (x_rcm * cmd.motion()).renormalize();
    let len = 0.12;
    let shaft = |q: &[f64]| {
        let x = chain.fkm(q).unwrap();
        (x.translation(), x.transform_point([0.0, 0.0, len]))
    };
    let dist = |s: ([f64; 3], [f64; 3]), a: [f64; 3], b: [f64; 3]| {
        let (u, v) = closest_parameters(s.0, s.1, a, b);
        let p = |x: [f64; 3], y: [f64; 3], k: f64| {
            [
                x[0] + k * (y[0] - x[0]),
                x[1] + k * (y[1] - x[1]),
                x[2] + k * (y[2] - x[2]),
            ]
        };
        let (p1, p2) = (p(s.0, s.1, u), p(a, b, v));
        ((p1[0] - p2[0]).powi(2) + (p1[1] - p2[1]).powi(2) + (p1[2] - p2[2]).powi(2)).sqrt()
    };
    let run = |clearances: Vec<Clearance>, other: ([f64; 3], [f64; 3])| {
        let mut qp = QpController::new(
            chain.clone(),
            &Q0,
            QpConfig {
                clearances,
                ..QpConfig::default()
            },
        )
        .unwrap();
        let (mut q, mut next) = (Q0.to_vec(), vec![0.0; 7]);
        let mut min_d = f64::INFINITY;
        let mut last_tip = [0.0; 3];
        for _ in 0..400 {
            if qp.step(&q, &xd, &mut next).is_ok() {
                q.copy_from_slice(&next);
            }
            let s = shaft(&q);
            last_tip = s.1;
            min_d = min_d.min(dist(s, other.0, other.1));
        }
        (min_d, last_tip)
    };
    // Where the shaft's far end goes without an obstacle …
    let (_, end) = run(vec![], ([9.0; 3], [9.0, 9.0, 9.1]));
    // … put a short shaft across its path there: perpendicular to the
    // motion and to the shaft.
    let start = shaft(&Q0).1;
    let x_end = shaft(&Q0).0;
    let m = [end[0] - start[0], end[1] - start[1], end[2] - start[2]];
    let z = [end[0] - x_end[0], end[1] - x_end[1], end[2] - x_end[2]];
    let c = trocar_dq::cross(m, z);
    let n = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    let d = [0.03 * c[0] / n, 0.03 * c[1] / n, 0.03 * c[2] / n];
    // Across the middle of the far end's sweep.
    let mid = [
        (start[0] + end[0]) / 2.0,
        (start[1] + end[1]) / 2.0,
        (start[2] + end[2]) / 2.0,
    ];
    let other = (
        [mid[0] - d[0], mid[1] - d[1], mid[2] - d[2]],
        [mid[0] + d[0], mid[1] + d[1], mid[2] + d[2]],
    );
    let initial = dist(shaft(&Q0), other.0, other.1);
    assert!(
        initial > 2.0 * margin_for_test(),
        "the shafts start apart: {initial} (sweep {:.4} m)",
        (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt()
    );
    let (free, _) = run(vec![], other);
    assert!(
        free < 0.002,
        "without the constraint the shafts meet: {free}"
    );
    let margin = margin_for_test();
    let (kept, _) = run(
        vec![Clearance {
            a: other.0,
            b: other.1,
            min_distance: margin,
            shaft_length: len,
        }],
        other,
    );
    assert!(
        kept >= margin - 1e-9,
        "min shaft distance {kept} < {margin}"
    );
}
