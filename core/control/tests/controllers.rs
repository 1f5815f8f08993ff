//! Facts about the inverses and control laws of thesis chapter 2.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::PathBuf;

use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use trocar_control::decomposition::{PoseTask, Vector8, invariant_factor, pose_factor};
use trocar_control::{
    Controller, Damped, Evasion, Filtered, Gradient, Inverse, Measure, MoorePenrose,
    NullspaceController, Part, PartialController, PoseController, PoseError,
    TaskPriorityController, singularity_gradient, singularity_measure,
};
use trocar_dq::{Quaternion, UnitDualQuaternion};
use trocar_kinematics::{Matrix6xX, SerialChain, frame_invariant_jacobian, load_robot};

fn robot(name: &str) -> SerialChain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../workspaces/robots")
        .join(name);
    load_robot(&p, None, None).expect("shipped robot loads")
}

fn lwa3() -> SerialChain {
    robot("schunk-lwa3.toml")
}

const Q_REGULAR: [f64; 7] = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0];

fn random_q(chain: &SerialChain, rng: &mut StdRng) -> Vec<f64> {
    chain
        .joints()
        .iter()
        .map(|j| rng.random_range(j.limits.lower.max(-3.0)..=j.limits.upper.min(3.0)))
        .collect()
}

fn dm(j: &trocar_kinematics::Matrix8xX) -> DMatrix<f64> {
    DMatrix::from_column_slice(8, j.ncols(), j.as_slice())
}

/// The structured exact Moore–Penrose inverse equals the SVD one, for J and N.
#[test]
fn structured_moore_penrose_matches_svd() {
    let mut rng = StdRng::seed_from_u64(3);
    for name in [
        "schunk-lwa3.toml",
        "kuka-lwr4.toml",
        "franka-panda.toml",
        "franka-panda-urdf.toml",
    ] {
        let chain = robot(name);
        let n = chain.dof();
        let mut w = Matrix6xX::zeros(n);
        for _ in 0..50 {
            let q = random_q(&chain, &mut rng);
            let x = chain.twist_jacobian_into(&q, &mut w).unwrap();
            let (_, j) = chain.pose_jacobian(&q).unwrap();
            let xd = UnitDualQuaternion::from_rotation_translation(
                Quaternion::from_axis_angle(
                    [rng.random(), rng.random(), 1.0],
                    rng.random_range(-3.0..3.0),
                ),
                [rng.random(), rng.random(), rng.random()],
            );
            let nj = frame_invariant_jacobian(&j, &xd);
            for (c, a) in [
                (pose_factor(&x), dm(&j)),
                (invariant_factor(&x, &xd), dm(&nj)),
            ] {
                let task = PoseTask::new(&c, &w, &MoorePenrose).unwrap();
                let pinv = a.clone().pseudo_inverse(1e-12).unwrap();
                let b = Vector8::from_fn(|_, _| rng.random_range(-1.0..1.0));
                let mut ours = vec![0.0; n];
                task.solve(&w, &b, &mut ours);
                let theirs = &pinv * DVector::from_column_slice(b.as_slice());
                // Exact in exact arithmetic; in floating point the 6×6
                // eigenproblem of Lᵀ W Wᵀ L costs accuracy like normal
                // equations do: relative error ≈ ε κ², against ε κ for the SVD.
                let kappa = task.spectrum().kappa();
                let scale = theirs.amax().max(1.0);
                let tol = (1e-13 * kappa * kappa).max(1e-10) * scale;
                for i in 0..n {
                    assert!(
                        (ours[i] - theirs[i]).abs() < tol,
                        "{name} κ={kappa}: {} vs {}",
                        ours[i],
                        theirs[i]
                    );
                }
                // And its singular values are the SVD's.
                let svd = a.svd(false, false);
                let mut s: Vec<f64> = svd.singular_values.iter().copied().collect();
                s.sort_by(|a, b| b.total_cmp(a));
                for (k, sv) in task.singular_values().iter().enumerate() {
                    assert!(
                        (sv - s[k]).abs() < 1e-9 * s[0],
                        "{name}: σ{k} {sv} vs {}",
                        s[k]
                    );
                }
            }
        }
    }
}

/// Damped (2.23) and filtered (2.25) inverses equal their closed forms.
#[test]
fn damped_and_filtered_match_closed_forms() {
    let chain = lwa3();
    let mut rng = StdRng::seed_from_u64(5);
    let mut w = Matrix6xX::zeros(7);
    for _ in 0..30 {
        // Near-singular configurations so that the filter engages.
        let mut q = random_q(&chain, &mut rng);
        q[1] = std::f64::consts::FRAC_PI_2 + rng.random_range(-0.05..0.05);
        for k in [2, 3, 4] {
            q[k] = rng.random_range(-0.05..0.05);
        }
        let x = chain.twist_jacobian_into(&q, &mut w).unwrap();
        let (_, j) = chain.pose_jacobian(&q).unwrap();
        let a = dm(&j);
        let b = Vector8::from_fn(|_, _| rng.random_range(-1.0..1.0));
        let bd = DVector::from_column_slice(b.as_slice());
        let aat = &a * a.transpose();

        let damped = Damped::new(0.1).unwrap();
        let closed = a.transpose()
            * (&aat + DMatrix::identity(8, 8) * 0.1)
                .try_inverse()
                .unwrap()
            * &bd;
        let task = PoseTask::new(&pose_factor(&x), &w, &damped).unwrap();
        let mut ours = vec![0.0; 7];
        task.solve(&w, &b, &mut ours);
        for i in 0..7 {
            assert!(
                (ours[i] - closed[i]).abs() < 1e-10,
                "damped {} vs {}",
                ours[i],
                closed[i]
            );
        }

        let filtered = Filtered::new(0.1, 0.01, 0.1).unwrap();
        let svd = a.clone().svd(true, false);
        let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
        order.sort_by(|&p, &r| svd.singular_values[r].total_cmp(&svd.singular_values[p]));
        let s6 = svd.singular_values[order[5]];
        let u6 = svd.u.as_ref().unwrap().column(order[5]).into_owned();
        let alpha2 = filtered.alpha2(s6);
        let m = &aat + DMatrix::identity(8, 8) * 0.01 + &u6 * u6.transpose() * alpha2;
        let closed = a.transpose() * m.try_inverse().unwrap() * &bd;
        let task = PoseTask::new(&pose_factor(&x), &w, &filtered).unwrap();
        task.solve(&w, &b, &mut ours);
        for i in 0..7 {
            assert!(
                (ours[i] - closed[i]).abs() < 1e-9,
                "filtered {} vs {}",
                ours[i],
                closed[i]
            );
        }
        assert!(filtered.damping_active(&task.spectrum()));
    }
}

/// Near the singular start of §2.5 the damped inverses bound the joint
/// velocity; Moore–Penrose does not.
#[test]
fn damping_bounds_velocity_near_singularity() {
    let chain = lwa3();
    // Just off θ = [0, π/2, 0, 0, 0, 0, 0]: σ₆ small but not zero.
    let q = [0.0, std::f64::consts::FRAC_PI_2, 0.0, 1e-3, 0.0, 1e-3, 0.0];
    let target = UnitDualQuaternion::from_rotation_translation(
        Quaternion::from_axis_angle([0.0, 1.0, 0.0], 0.4),
        [0.5, 0.2, 0.6],
    );
    let peak = |inv: Box<dyn Inverse>| {
        let mut c = PoseController::new(chain.clone(), PoseError::Subtractive, 0.35, inv).unwrap();
        let mut v = [0.0; 7];
        c.velocity(&q, &target, &mut v)
            .unwrap()
            .requested_peak_velocity
    };
    let pinv = peak(Box::new(MoorePenrose));
    let damped = peak(Box::new(Damped::new(0.1).unwrap()));
    let filtered = peak(Box::new(Filtered::new(0.1, 0.01, 0.1).unwrap()));
    assert!(pinv > 50.0 * damped, "pinv {pinv} vs damped {damped}");
    assert!(pinv > 50.0 * filtered, "pinv {pinv} vs filtered {filtered}");
    // The damped bound ‖θ̇‖ ≤ K ‖e‖ / (2α).
    let e = 2.0; // ‖vec8(x_d − x)‖ ≤ 2 for unit dual quaternions of nearby translations
    assert!(
        damped <= 0.35 * e / (2.0 * 0.1f64.sqrt()) + 1e-12,
        "{damped}"
    );
}

fn all_controllers(chain: &SerialChain) -> Vec<Box<dyn Controller>> {
    vec![
        Box::new(
            PoseController::new(
                chain.clone(),
                PoseError::Subtractive,
                0.35,
                Box::new(MoorePenrose),
            )
            .unwrap(),
        ),
        Box::new(
            PoseController::new(
                chain.clone(),
                PoseError::Subtractive,
                0.35,
                Box::new(Damped::new(0.1).unwrap()),
            )
            .unwrap(),
        ),
        Box::new(
            PoseController::new(
                chain.clone(),
                PoseError::Subtractive,
                0.35,
                Box::new(Filtered::new(0.1, 0.01, 0.1).unwrap()),
            )
            .unwrap(),
        ),
        Box::new(
            PoseController::new(
                chain.clone(),
                PoseError::Invariant,
                0.35,
                Box::new(MoorePenrose),
            )
            .unwrap(),
        ),
        Box::new(
            PartialController::new(
                chain.clone(),
                Part::Translation,
                0.35,
                Box::new(MoorePenrose),
            )
            .unwrap(),
        ),
        Box::new(
            PartialController::new(chain.clone(), Part::Rotation, 0.35, Box::new(MoorePenrose))
                .unwrap(),
        ),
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
        Box::new(
            NullspaceController::new(
                chain.clone(),
                0.35,
                Box::new(MoorePenrose),
                Box::new(Damped::new(1e-4).unwrap()),
                Evasion {
                    measure: Measure::InverseKappa,
                    gradient: Gradient::Analytic,
                    desired: 1.0,
                    gain: 0.05,
                },
            )
            .unwrap(),
        ),
    ]
}

/// On a reachable, singularity-free target every law's own error falls at
/// every step.
#[test]
fn every_controller_reduces_its_error_monotonically() {
    let chain = lwa3();
    let goal: Vec<f64> = Q_REGULAR
        .iter()
        .zip([0.1, -0.1, 0.1, 0.1, -0.1, 0.1, 0.1])
        .map(|(a, b)| a + b)
        .collect();
    let target = chain.fkm(&goal).unwrap();
    for mut c in all_controllers(&chain) {
        let mut q = Q_REGULAR.to_vec();
        let mut next = vec![0.0; 7];
        let mut last = f64::INFINITY;
        for k in 0..300 {
            let r = c.step(&q, &target, 0.1, &mut next).unwrap();
            assert!(
                r.error_norm <= last + 1e-15,
                "{}: step {k}: {} after {last}",
                c.name(),
                r.error_norm
            );
            assert!(r.sigma_min > 1e-3, "{}: the path stays regular", c.name());
            last = r.error_norm;
            q.copy_from_slice(&next);
        }
        let first = c
            .step(&Q_REGULAR, &target, 0.1, &mut next)
            .unwrap()
            .error_norm;
        assert!(last < 0.5 * first, "{}: {first} → {last}", c.name());
    }
}

/// The nullspace term does not change the primary task's first-order
/// velocity: N P v = 0 with the Moore–Penrose projector.
#[test]
fn nullspace_term_leaves_the_primary_task_alone() {
    let chain = lwa3();
    let mut rng = StdRng::seed_from_u64(9);
    let mut c = NullspaceController::new(
        chain.clone(),
        0.3,
        Box::new(MoorePenrose),
        Box::new(MoorePenrose),
        Evasion {
            measure: Measure::InverseKappa,
            gradient: Gradient::Analytic,
            desired: 1.0,
            gain: 1.0,
        },
    )
    .unwrap();
    let mut w = Matrix6xX::zeros(7);
    for _ in 0..20 {
        let q = random_q(&chain, &mut rng);
        let target = chain.fkm(&random_q(&chain, &mut rng)).unwrap();
        let mut v = [0.0; 7];
        c.velocity(&q, &target, &mut v).unwrap();
        let v2 = c.secondary_velocity().to_vec();
        assert!(
            v2.iter().any(|x| x.abs() > 1e-8),
            "the secondary objective acts"
        );
        let x = chain.twist_jacobian_into(&q, &mut w).unwrap();
        let task = PoseTask::new(
            &invariant_factor(&x, &trocar_control::nearest_cover(&x, &target)),
            &w,
            &MoorePenrose,
        )
        .unwrap();
        let nv = task.apply(&w, &v2);
        let scale = v2.iter().fold(0.0f64, |m, a| m.max(a.abs()));
        assert!(nv.amax() < 1e-10 * scale.max(1.0), "N P v = {}", nv.amax());
    }
}

/// The forward difference of (2.32) matches a finer central difference.
#[test]
fn kappa_gradient_matches_central_difference() {
    let chain = lwa3();
    let mut rng = StdRng::seed_from_u64(13);
    let mut w = Matrix6xX::zeros(7);
    for measure in [Measure::Kappa, Measure::InverseKappa] {
        for _ in 0..10 {
            let q = random_q(&chain, &mut rng);
            let mut grad = vec![0.0; 7];
            let mut scratch = vec![0.0; 7];
            singularity_gradient(&chain, &q, measure, &mut grad, &mut scratch, &mut w).unwrap();
            for i in 0..7 {
                let h = 1e-5;
                let mut qp = q.clone();
                let mut qm = q.clone();
                qp[i] += h;
                qm[i] -= h;
                let fine = (singularity_measure(&chain, &qp, measure, &mut w).unwrap()
                    - singularity_measure(&chain, &qm, measure, &mut w).unwrap())
                    / (2.0 * h);
                // Forward differences at the encoder resolution (1.5 µrad)
                // carry the rounding noise of κ divided by δ.
                let tol = 1e-3 * fine.abs().max(1.0);
                assert!(
                    (grad[i] - fine).abs() < tol,
                    "{measure:?} ∂/∂θ{i}: {} vs {fine}",
                    grad[i]
                );
            }
        }
    }
}

/// Limits hold for every controller, even with gains 100× too large and
/// targets far away.
#[test]
fn limits_are_never_exceeded() {
    let chain = lwa3();
    let mut rng = StdRng::seed_from_u64(17);
    let big = |c: &SerialChain| -> Vec<Box<dyn Controller>> {
        vec![
            Box::new(
                PoseController::new(
                    c.clone(),
                    PoseError::Subtractive,
                    35.0,
                    Box::new(MoorePenrose),
                )
                .unwrap(),
            ),
            Box::new(
                PoseController::new(
                    c.clone(),
                    PoseError::Invariant,
                    30.0,
                    Box::new(MoorePenrose),
                )
                .unwrap(),
            ),
            Box::new(
                PartialController::new(
                    c.clone(),
                    Part::Translation,
                    35.0,
                    Box::new(Damped::new(0.1).unwrap()),
                )
                .unwrap(),
            ),
            Box::new(
                TaskPriorityController::new(
                    c.clone(),
                    25.0,
                    5.0,
                    Box::new(Damped::new(0.15).unwrap()),
                    Box::new(Damped::new(0.4).unwrap()),
                )
                .unwrap(),
            ),
            Box::new(
                NullspaceController::new(
                    c.clone(),
                    30.0,
                    Box::new(MoorePenrose),
                    Box::new(MoorePenrose),
                    Evasion {
                        measure: Measure::InverseKappa,
                        gradient: Gradient::Analytic,
                        desired: 1.0,
                        gain: 100.0,
                    },
                )
                .unwrap(),
            ),
        ]
    };
    let mut violations = 0usize;
    for mut c in big(&chain) {
        for _ in 0..5 {
            let mut q = random_q(&chain, &mut rng);
            let target = chain.fkm(&random_q(&chain, &mut rng)).unwrap();
            let mut next = vec![0.0; 7];
            for _ in 0..200 {
                let r = c.step(&q, &target, 0.01, &mut next).unwrap();
                for (i, j) in chain.joints().iter().enumerate() {
                    let v = (next[i] - q[i]) / 0.01;
                    if v.abs() > j.limits.velocity * (1.0 + 1e-12)
                        || next[i] > j.limits.upper
                        || next[i] < j.limits.lower
                    {
                        violations += 1;
                    }
                }
                assert!(r.peak_velocity <= 0.8 * (1.0 + 1e-12));
                q.copy_from_slice(&next);
            }
        }
    }
    assert_eq!(violations, 0);
}

#[test]
fn bad_parameters_are_errors() {
    let chain = lwa3();
    assert!(Damped::new(-0.1).is_err());
    assert!(Damped::new(0.0).is_err());
    assert!(Damped::new(f64::NAN).is_err());
    assert!(Filtered::new(0.1, -0.01, 0.1).is_err());
    assert!(Filtered::new(0.1, 0.01, 0.0).is_err());
    let e = PoseController::new(
        chain.clone(),
        PoseError::Invariant,
        0.0,
        Box::new(MoorePenrose),
    )
    .unwrap_err();
    assert!(e.to_string().contains("gain K"), "{e}");
    assert!(
        PoseController::new(
            chain.clone(),
            PoseError::Invariant,
            -1.0,
            Box::new(MoorePenrose)
        )
        .is_err()
    );
    assert!(
        TaskPriorityController::new(
            chain.clone(),
            0.25,
            f64::INFINITY,
            Box::new(MoorePenrose),
            Box::new(MoorePenrose)
        )
        .is_err()
    );
    assert!(
        NullspaceController::new(
            chain.clone(),
            0.3,
            Box::new(MoorePenrose),
            Box::new(MoorePenrose),
            Evasion {
                measure: Measure::Kappa,
                gradient: Gradient::Analytic,
                desired: 1.0,
                gain: -1.0
            }
        )
        .is_err()
    );

    let mut c = PoseController::new(
        chain.clone(),
        PoseError::Invariant,
        0.3,
        Box::new(MoorePenrose),
    )
    .unwrap();
    let mut v = [0.0; 7];
    let nan = UnitDualQuaternion::new_unchecked(trocar_dq::DualQuaternion::from_array([
        f64::NAN,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ]));
    let e = c.velocity(&Q_REGULAR, &nan, &mut v).unwrap_err();
    assert!(e.to_string().contains("NaN"), "{e}");
    let scaled = UnitDualQuaternion::new_unchecked(trocar_dq::DualQuaternion::ONE * 2.0);
    assert!(c.velocity(&Q_REGULAR, &scaled, &mut v).is_err());
    let target = chain.fkm(&Q_REGULAR).unwrap();
    let e = c.velocity(&Q_REGULAR[..6], &target, &mut v).unwrap_err();
    assert!(e.to_string().contains("expected 7"), "{e}");
    let mut short = [0.0; 6];
    assert!(c.velocity(&Q_REGULAR, &target, &mut short).is_err());
    let mut bad_q = Q_REGULAR;
    bad_q[3] = f64::NAN;
    assert!(c.velocity(&bad_q, &target, &mut v).is_err());
    assert!(c.step(&Q_REGULAR, &target, 0.0, &mut v).is_err());
    assert!(c.step(&Q_REGULAR, &target, -0.01, &mut v).is_err());
}
