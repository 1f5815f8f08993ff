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

/// With no constraint active, the pose objective's step is the damped
/// least-squares one, `(JᵀJ + λI) q̇ = η Jᵀ vec8(x_d − x)` (the program of
/// DQ Robotics' `DQ_ClassicQPController`), and the invariant objective's
/// is `(NᵀN + λI) q̇ = η Nᵀ vec8(1 − x* x_d)`: different steps.
#[test]
fn the_pose_objective_is_the_classic_damped_least_squares_step() {
    use nalgebra::{DMatrix, DVector};
    use trocar_control::qp::QpObjective;
    let chain = arm();
    let x0 = chain.fkm(&Q0).unwrap();
    // A small motion about the trocar: no limit and no VFI binds (at the
    // start the shaft passes through the point: the VFI's gradient is 0).
    let target = (x0
        * CameraCommand {
            u_alpha: 0.002,
            u_beta: -0.001,
            u_gamma: 0.003,
            u_z: 0.0005,
        }
        .motion())
    .renormalize();
    let config = QpConfig {
        objective: QpObjective::Pose,
        ..QpConfig::default()
    };
    let mut qp = QpController::new(chain.clone(), &Q0, config.clone()).unwrap();
    let mut next = [0.0; 7];
    let s = qp.step(&Q0, &target, &mut next).unwrap();
    assert_eq!(s.step_scale, 1.0);
    let (_, j) = chain.pose_jacobian(&Q0).unwrap();
    let j = DMatrix::from_column_slice(8, 7, j.as_slice());
    let e = DVector::from_column_slice(
        (target.as_dual_quaternion().vec8() - x0.as_dual_quaternion().vec8()).as_slice(),
    );
    let h = j.transpose() * &j + DMatrix::identity(7, 7) * config.damping;
    let want = h.lu().solve(&(j.transpose() * e * config.gain)).unwrap();
    let diff = (0..7)
        .map(|i| (s.qdot[i] - want[i]).abs())
        .fold(0.0, f64::max);
    let size = want.amax();
    println!("qp_pose_objective max_diff={diff:e} rad/s (|q̇| up to {size:e})");
    assert!(diff < 1e-6 * size.max(1e-3), "{:?} vs {want}", s.qdot);
    let mut inv = QpController::new(chain, &Q0, QpConfig::default()).unwrap();
    let si = inv.step(&Q0, &target, &mut next).unwrap();
    let apart = (0..7)
        .map(|i| (si.qdot[i] - s.qdot[i]).abs())
        .fold(0.0, f64::max);
    assert!(apart > 100.0 * diff, "the objectives differ: {apart:e}");
}

/// The active-set solver and Clarabel solve the same programs: on random
/// configurations near the start, targets, RCM radii and tip regions, the
/// same solution (within Clarabel's tolerance), or both refuse.
#[test]
fn the_active_set_solver_agrees_with_clarabel() {
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};
    use trocar_control::qp::QpSolver;
    let chain = arm();
    let mut rng = StdRng::seed_from_u64(31);
    let (mut worst, mut cases, mut refused) = (0.0f64, 0, 0);
    for k in 0..300 {
        let mut q = Q0.to_vec();
        for v in &mut q {
            // Near the start: the shaft within millimetres of the trocar.
            *v += rng.random_range(-0.01..0.01);
        }
        let x0 = chain.fkm(&Q0).unwrap();
        let target = (x0
            * CameraCommand {
                u_alpha: rng.random_range(-0.5..0.5),
                u_beta: rng.random_range(-0.5..0.5),
                u_gamma: rng.random_range(-1.0..1.0),
                u_z: rng.random_range(0.0..0.08),
            }
            .motion())
        .renormalize();
        let regions = if k % 3 == 0 {
            vec![TipRegion::Sphere {
                center: x0.translation(),
                radius: rng.random_range(0.05..0.3),
            }]
        } else {
            Vec::new()
        };
        let cfg = QpConfig {
            solver: QpSolver::ActiveSet,
            rcm_radius: rng.random_range(1e-4..5e-3),
            tip_regions: regions.clone(),
            ..QpConfig::default()
        };
        let reference = QpConfig {
            solver: QpSolver::Clarabel,
            ..cfg.clone()
        };
        let mut a = QpController::new(chain.clone(), &Q0, cfg).unwrap();
        let mut b = QpController::new(chain.clone(), &Q0, reference).unwrap();
        let mut next = [0.0; 7];
        match (
            a.step(&q, &target, &mut next),
            b.step(&q, &target, &mut next),
        ) {
            (Ok(sa), Ok(sb)) => {
                let size = sb.solution.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let d = sa
                    .solution
                    .iter()
                    .zip(&sb.solution)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f64::max)
                    / size.max(1e-3);
                worst = worst.max(d);
                cases += 1;
            }
            (Err(_), Err(_)) => refused += 1,
            (ra, rb) => panic!("case {k}: active set {ra:?}, Clarabel {rb:?}"),
        }
    }
    println!(
        "qp_active_set_vs_clarabel cases={cases} refused_by_both={refused} max_rel_diff={worst:e}"
    );
    assert!(cases > 200, "{cases}");
    // Clarabel's interior point stops at its own tolerance (its x carries
    // ~1e-4 relative where constraints bind); the active set's is exact
    // (the next test checks it is feasible and no worse on random programs).
    assert!(worst < 1e-3, "{worst}");
}

/// On random strictly convex programs of the controller's size (7
/// unknowns, 18 inequalities), the active set's answer is feasible and at
/// least as good as Clarabel's (it is the exact optimum; Clarabel's stops
/// at its tolerance), and where it refuses the program has no solution for
/// Clarabel either — or it is one it could not certify, counted.
#[test]
fn the_active_set_solution_is_feasible_and_optimal_on_random_programs() {
    use nalgebra::DMatrix;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};
    use trocar_control::qp::{QpSolver, solve_program};
    let mut rng = StdRng::seed_from_u64(37);
    let (mut solved, mut uncertified, mut infeasible) = (0, 0, 0);
    let mut worst_violation = 0.0f64;
    for _ in 0..2000 {
        let m = DMatrix::from_fn(8, 7, |_, _| rng.random_range(-1.0..1.0));
        let p = (m.transpose() * &m + DMatrix::identity(7, 7) * 1e-3) * 2.0;
        let f: Vec<f64> = (0..7).map(|_| rng.random_range(-5.0..5.0)).collect();
        let mut rows: Vec<(Vec<f64>, f64)> = Vec::new();
        for i in 0..7 {
            let mut a = vec![0.0; 7];
            a[i] = 1.0;
            rows.push((a.clone(), rng.random_range(0.0..1.0)));
            a[i] = -1.0;
            rows.push((a, rng.random_range(0.0..1.0)));
        }
        for _ in 0..4 {
            let a: Vec<f64> = (0..7).map(|_| rng.random_range(-1.0..1.0)).collect();
            rows.push((a, rng.random_range(-0.5..1.0)));
        }
        let obj = |x: &[f64]| {
            let xv = nalgebra::DVector::from_column_slice(x);
            0.5 * (xv.transpose() * &p * &xv)[(0, 0)]
                + f.iter().zip(x).map(|(a, b)| a * b).sum::<f64>()
        };
        let active = solve_program(&p, &f, &rows, QpSolver::ActiveSet);
        let reference = solve_program(&p, &f, &rows, QpSolver::Clarabel);
        match (active, reference) {
            (Ok(xa), Ok(xc)) => {
                let v = rows
                    .iter()
                    .map(|(a, b)| a.iter().zip(&xa).map(|(a, x)| a * x).sum::<f64>() - b)
                    .fold(f64::NEG_INFINITY, f64::max);
                worst_violation = worst_violation.max(v);
                assert!(v <= 1e-9, "infeasible by {v}");
                let (oa, oc) = (obj(&xa), obj(&xc));
                assert!(oa <= oc + 1e-7 * oc.abs().max(1.0), "{oa} vs Clarabel {oc}");
                solved += 1;
            }
            (Err(_), Err(_)) => infeasible += 1,
            (Err(_), Ok(_)) => uncertified += 1,
            (Ok(x), Err(e)) => panic!("the active set solved what Clarabel calls {e}: {x:?}"),
        }
    }
    println!(
        "qp_random_programs solved={solved} infeasible_for_both={infeasible} not_certified={uncertified} worst_violation={worst_violation:e}"
    );
    assert!(solved > 1500, "{solved}");
    // The rest go to Clarabel in the controller: a fallback, not the rule.
    assert!(uncertified * 20 < solved, "{uncertified} left to Clarabel");
}
