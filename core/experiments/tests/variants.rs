//! §3.3's open points as variants (`--switch`, `--reading`): each pinned
//! by its measured results (regression), the defaults unchanged.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::PathBuf;

use trocar_control::rcm::ReferenceSwitch;
use trocar_experiments::rcm::{
    LWA3_START, Reading, SECTION_3_3_N, interpolation, interpolation_variant,
};

fn robot(file: &str) -> trocar_kinematics::SerialChain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../workspaces/robots")
        .join(file);
    trocar_kinematics::load_robot(&p, None, None).unwrap()
}

fn lwa3() -> trocar_kinematics::SerialChain {
    robot("schunk-lwa3-endoscope.toml")
}

/// Iterations for N = 0, 5, 10, 20, 50, 100 and the largest RCM error at
/// N = 0 (mm), as measured when the variants were added.
const PINNED: [(ReferenceSwitch, Reading, [usize; 6], f64); 6] = [
    (
        ReferenceSwitch::Same,
        Reading::Printed,
        [17, 72, 110, 168, 306, 404],
        4.4931,
    ),
    (
        ReferenceSwitch::Same,
        Reading::Swapped,
        [17, 72, 110, 168, 306, 404],
        4.3292,
    ),
    (
        ReferenceSwitch::Same,
        Reading::BothY,
        [17, 72, 110, 180, 306, 479],
        7.6216,
    ),
    (
        ReferenceSwitch::Next,
        Reading::Printed,
        [17, 77, 120, 188, 356, 504],
        4.4931,
    ),
    (
        ReferenceSwitch::Next,
        Reading::Swapped,
        [17, 77, 120, 188, 356, 504],
        4.3292,
    ),
    (
        ReferenceSwitch::Next,
        Reading::BothY,
        [17, 77, 120, 189, 356, 504],
        7.6216,
    ),
];

#[test]
fn every_variant_gives_its_pinned_results_and_the_default_is_todays() {
    let chain = lwa3();
    let default = interpolation(&chain, &LWA3_START, &SECTION_3_3_N, 200_000).unwrap();
    assert_eq!((default.switch, default.reading), ("same", "printed"));
    for (switch, reading, iterations, rcm0) in PINNED {
        let out = interpolation_variant(
            &chain,
            &LWA3_START,
            &SECTION_3_3_N,
            200_000,
            switch,
            reading,
        )
        .unwrap();
        let got: Vec<usize> = out.rows.iter().map(|r| r.iterations).collect();
        println!(
            "switch={} reading={}: iterations {got:?}, max RCM at N = 0 {:.4} mm, at N = 100 {:.4} mm",
            out.switch, out.reading, out.rows[0].max_rcm_error_mm, out.rows[5].max_rcm_error_mm
        );
        assert_eq!(got, iterations, "{} {}", out.switch, out.reading);
        assert!(
            (out.rows[0].max_rcm_error_mm - rcm0).abs() < 1e-4,
            "{out:?}"
        );
        assert!(out.rows.iter().all(|r| r.converged), "{out:?}");
        if (switch, reading) == (ReferenceSwitch::Same, Reading::Printed) {
            // The variant code path with the defaults is today's run.
            for (a, b) in out.rows.iter().zip(&default.rows) {
                assert_eq!(
                    (a.iterations, a.max_error, a.max_rcm_error_mm, a.final_error),
                    (b.iterations, b.max_error, b.max_rcm_error_mm, b.final_error)
                );
            }
        }
    }
}

/// Switching in the next iteration costs one iteration per intermediate
/// pose reached: N more in all for the printed reading.
#[test]
fn switching_in_the_next_iteration_costs_one_iteration_per_pose() {
    let chain = lwa3();
    let run = |s| {
        interpolation_variant(
            &chain,
            &LWA3_START,
            &SECTION_3_3_N,
            200_000,
            s,
            Reading::Printed,
        )
        .unwrap()
    };
    let (same, next) = (run(ReferenceSwitch::Same), run(ReferenceSwitch::Next));
    for (a, b) in same.rows.iter().zip(&next.rows) {
        assert_eq!(b.iterations, a.iterations + a.n, "N = {}", a.n);
        // The same number of references is sent either way.
        assert_eq!(a.trace.new_reference.len(), b.trace.new_reference.len());
    }
}

/// §3.4 on the LWA3 (issue item 3): the helix halts on its last turn from
/// the §3.3 start whatever the redundancy does — from starts across the
/// start pose's self-motion, and with evasion on any measure — and
/// completes from a start whose trocar is 11.6 mm nearer the base.
#[test]
fn the_lwa3_helix_halts_whatever_the_self_motion_and_completes_from_a_nearer_trocar() {
    use trocar_control::nalgebra::{DMatrix, SymmetricEigen};
    use trocar_control::{Controller, Evasion, Gradient, Measure, MoorePenrose, PoseController};
    use trocar_experiments::rcm::{Helix, HelixSettings, LWA3_NEARER_START, helix_run};
    let chain = lwa3();
    let helix = Helix::default();
    let run = |q0: &[f64], s: &HelixSettings| helix_run(&chain, q0, &helix, s).unwrap();
    let default = run(&LWA3_START, &HelixSettings::default());
    assert!(
        default.fault.is_some() && default.iterations == 4093,
        "{default:?}"
    );

    // Starts on the self-motion of the §3.3 start pose: the same effector
    // pose (the same trocar and shaft), other joints.
    let x0 = chain.fkm(&LWA3_START).unwrap();
    let mut pc = PoseController::new(
        chain.clone(),
        trocar_control::PoseError::Invariant,
        0.5,
        Box::new(MoorePenrose),
    )
    .unwrap();
    let mut w = trocar_kinematics::Matrix6xX::zeros(7);
    for sign in [1.0, -1.0] {
        let mut q = LWA3_START.to_vec();
        for _ in 0..12 {
            chain.twist_jacobian_into(&q, &mut w).unwrap();
            let m = DMatrix::from_column_slice(6, 7, w.as_slice());
            let e = SymmetricEigen::new(m.transpose() * &m);
            let i = (0..7)
                .min_by(|a, b| e.eigenvalues[*a].total_cmp(&e.eigenvalues[*b]))
                .unwrap();
            // Keep going the same way along the self-motion (joint 1's sign).
            let s = sign * e.eigenvectors[(0, i)].signum();
            for (k, qk) in q.iter_mut().enumerate() {
                *qk += 0.08 * s * e.eigenvectors[(k, i)];
            }
            let mut next = vec![0.0; 7];
            for _ in 0..60 {
                pc.step(&q, &x0, 1.0, &mut next).unwrap();
                q.copy_from_slice(&next);
            }
        }
        assert!(trocar_control::rcm::camera_error(&chain.fkm(&q).unwrap(), &x0) < 1e-12);
        assert!(
            (q[2] - LWA3_START[2]).abs() > 0.5,
            "moved along the self-motion: {q:?}"
        );
        let r = run(&q, &HelixSettings::default());
        println!(
            "self-motion start {:?}: {} iterations, min σ(N) {:.2e}",
            q.iter()
                .map(|v| (v * 1e3).round() / 1e3)
                .collect::<Vec<_>>(),
            r.iterations,
            r.min_sigma_min
        );
        assert!(r.fault.is_some() && r.iterations == 4093, "{r:?}");
    }
    for measure in [
        Measure::InverseKappa,
        Measure::SigmaMin,
        Measure::Manipulability,
    ] {
        let s = HelixSettings {
            evasion: Some(Evasion {
                measure,
                gradient: Gradient::Analytic,
                desired: 1.0,
                gain: 0.01,
            }),
            ..HelixSettings::default()
        };
        let r = run(&LWA3_START, &s);
        println!(
            "evasion {measure:?}, K_s = 0.01: {} iterations, {:?}",
            r.iterations, r.fault
        );
        assert!(
            r.fault.is_some() && r.iterations <= 4093,
            "{measure:?}: {r:?}"
        );
    }

    // The nearer trocar: the same shaft direction, 11.6 mm toward the base.
    let (a, b) = (
        chain.fkm(&LWA3_START).unwrap(),
        chain.fkm(&LWA3_NEARER_START).unwrap(),
    );
    let z = |x: &trocar_dq::UnitDualQuaternion| x.rotation().rotate([0.0, 0.0, 1.0]);
    assert!(z(&a).iter().zip(z(&b)).all(|(u, v)| (u - v).abs() < 1e-12));
    let d = a.translation()[0] - b.translation()[0];
    assert!((d - 0.0116).abs() < 1e-4, "{d}");
    let nearer = run(&LWA3_NEARER_START, &HelixSettings::default());
    println!(
        "nearer start: {} of {} iterations, max tip {:.4} mm, max RCM {:.6} mm, min σ(N) {:.3e}",
        nearer.iterations,
        helix.len(),
        nearer.max_tip_error_mm,
        nearer.max_rcm_error_mm,
        nearer.min_sigma_min
    );
    assert!(nearer.fault.is_none() && nearer.iterations == helix.len());
    assert!(
        nearer.max_rcm_error_mm < 0.01 && nearer.min_sigma_min > 1e-2,
        "{nearer:?}"
    );
}

/// §2.5 on DQ Robotics' 2013 LWA3 (issue item 1, its robot): the model
/// file is the 2013 unit test's, to the digits that test asserts; the
/// printed target is its full stretch; the run is pinned.
#[test]
fn the_2013_lwa3_is_dq_robotics_own_and_reaches_the_printed_target() {
    use trocar_experiments::controllers::{self, Options, Target};
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../workspaces/robots/schunk-lwa3-dqr2013.toml");
    let chain = trocar_kinematics::load_robot(&p, None, None).unwrap();
    // DQTest::kinematicsTest (dqrobotics/cpp trunk/C++/unit_testing/
    // DQTest.cpp @ 985ba220): fkm([0, pi2, 0, 0, 0, 0, 0]) with that test's
    // pi2 = 3.14159/2, in the joint and in the DH alphas alike.
    let text = std::fs::read_to_string(&p)
        .unwrap()
        .replace("\"-pi/2\"", "-1.570795")
        .replace("\"pi/2\"", "1.570795");
    let theirs = trocar_kinematics::parse_robot_file(&p, &text).unwrap();
    #[allow(clippy::approx_constant, reason = "DQTest's own pi, 3.14159")]
    let pi2 = 3.14159 / 2.0;
    let x = theirs.fkm(&[0.0, pi2, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
    let expected = [
        0.707_107_250_279_226_3,
        0.0,
        0.707_106_312_092_935_2,
        9.381_850_463_204_672e-7,
        -6.121_610_518_039_718e-7,
        0.249_251_439_481_199_2,
        0.0,
        0.461_383_945_270_943_8,
    ];
    let ours = x.into_inner().to_array();
    for (a, b) in ours.iter().zip(expected) {
        assert!((a - b).abs() < 1e-12, "{ours:?} vs {expected:?}");
    }
    // Stretched straight up it reaches z = 2 × 0.652495 m, the 2013
    // example's reference DQ(1, 0, 0, 0, 0, 0, 0, 0.652495).
    let z = chain.fkm(&[0.0; 7]).unwrap().translation()[2];
    assert!((z - 2.0 * 0.652_495).abs() < 1e-9, "{z}");

    let run = |chain: &trocar_kinematics::SerialChain| {
        controllers::run(
            chain,
            &Options {
                target: Target::Printed,
                ..Options::default()
            },
        )
        .unwrap()
    };
    let table = run(&robot("schunk-lwa3.toml"));
    let dqr = run(&chain);
    assert_eq!((table.setup, dqr.setup), ("table3.1", "dqr2013"));
    assert!(!table.target_reachable && dqr.target_reachable);
    let converged: Vec<(&str, Option<usize>)> = dqr
        .controllers
        .iter()
        .map(|r| (r.name.as_str(), r.converged.then_some(r.iterations)))
        .collect();
    println!("§2.5 on the 2013 LWA3, limits enforced: {converged:?}");
    assert_eq!(
        converged,
        [
            ("pinv", Some(1670)),
            ("damped", None),
            ("filtered", Some(2285)),
            ("priority", None)
        ]
    );
}
