//! Facts about the RCM camera controller of thesis §3.2.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::PathBuf;

use proptest::prelude::*;
use trocar_control::rcm::{
    AxisShaping, CameraCommand, ConstrainedPath, Fault, InputFilter, RcmConfig, RcmController,
    camera_error, rcm_error,
};
use trocar_dq::UnitDualQuaternion;
use trocar_kinematics::{SerialChain, load_robot};

fn endoscope_arm() -> SerialChain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../workspaces/robots/schunk-lwa3-endoscope.toml");
    load_robot(&p, None, None).unwrap()
}

const Q0: [f64; 7] = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0];

fn command() -> impl Strategy<Value = CameraCommand> {
    (-0.6f64..0.6, -0.6f64..0.6, -1.5f64..1.5, 0.0f64..0.12).prop_map(|(a, b, g, z)| {
        CameraCommand {
            u_alpha: a,
            u_beta: b,
            u_gamma: g,
            u_z: z,
        }
    })
}

fn pose_near(x_rcm: UnitDualQuaternion) -> impl Strategy<Value = UnitDualQuaternion> {
    // A current pose near the RCM, deliberately off it by up to 5 mm.
    (command(), prop::array::uniform3(-0.005f64..0.005))
        .prop_map(move |(c, off)| UnitDualQuaternion::from_translation(off) * x_rcm * c.motion())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, failure_persistence: None, ..ProptestConfig::default() })]

    /// Every interpolated pose keeps the RCM (an algebraic property), and the
    /// last one is x_d.
    #[test]
    fn interpolated_poses_keep_the_rcm(cmd in command(), x in pose_near(endoscope_arm().fkm(&Q0).unwrap()), n in 0usize..60) {
        let chain = endoscope_arm();
        let ctrl = RcmController::new(chain, &Q0, RcmConfig::default()).unwrap();
        let x_rcm = ctrl.rcm_pose();
        let xd = ctrl.reference(&cmd);
        let path = ConstrainedPath::new(&x_rcm, &x, &xd, n);
        prop_assert_eq!(path.len(), n + 1);
        for m in 0..=path.len() {
            let e = rcm_error(&path.pose(m), ctrl.rcm_point());
            prop_assert!(e <= 1e-9, "pose {} of {}: RCM error {} m", m, n + 1, e);
        }
        prop_assert!(path.pose(n + 1).approx_eq_pose(&xd, 1e-10));
        // The generated reference keeps the RCM too.
        prop_assert!(rcm_error(&xd, ctrl.rcm_point()) <= 1e-12);
    }
}

/// The documented directions: +u_α down (−y), +u_β left (+x), +u_γ
/// clockwise seen from behind (x turns toward +y), +u_z in (+z) — in the
/// reference, and in the motion the controller produces.
#[test]
fn commands_move_the_camera_in_the_documented_directions() {
    let chain = endoscope_arm();
    let cases = [
        (
            CameraCommand {
                u_alpha: 0.1,
                u_z: 0.05,
                ..Default::default()
            },
            "down",
        ),
        (
            CameraCommand {
                u_beta: 0.1,
                u_z: 0.05,
                ..Default::default()
            },
            "left",
        ),
        (
            CameraCommand {
                u_gamma: 0.3,
                ..Default::default()
            },
            "clockwise",
        ),
        (
            CameraCommand {
                u_z: 0.03,
                ..Default::default()
            },
            "in",
        ),
    ];
    for (cmd, what) in cases {
        let mut ctrl = RcmController::new(chain.clone(), &Q0, RcmConfig::default()).unwrap();
        let x_rcm = ctrl.rcm_pose();
        let rel = |x: &UnitDualQuaternion| x_rcm.conjugate() * *x;
        let mut q = Q0.to_vec();
        let mut next = vec![0.0; 7];
        for _ in 0..400 {
            ctrl.step(&q, &cmd, &mut next).unwrap();
            q.copy_from_slice(&next);
        }
        let moved = rel(&chain.fkm(&q).unwrap());
        // The tip 5 cm down the shaft, and the camera's x axis, in the RCM frame.
        let tip = moved.transform_point([0.0, 0.0, 0.05]);
        let x_axis = moved.rotation().rotate([1.0, 0.0, 0.0]);
        match what {
            "down" => assert!(tip[1] < -0.004 && tip[0].abs() < 1e-4, "{what}: {tip:?}"),
            "left" => assert!(tip[0] > 0.004 && tip[1].abs() < 1e-4, "{what}: {tip:?}"),
            "clockwise" => assert!(
                x_axis[1] > 0.29 && tip[0].abs() < 1e-6 && tip[1].abs() < 1e-6,
                "{what}: {x_axis:?}"
            ),
            _ => assert!(
                moved.translation()[2] > 0.029,
                "{what}: {:?}",
                moved.translation()
            ),
        }
        assert!(
            camera_error(&chain.fkm(&q).unwrap(), &ctrl.reference(&cmd)) < 1e-3,
            "{what} converged"
        );
    }
}

/// §3.3: more intermediate poses, smaller RCM error, more iterations.
#[test]
fn section_3_3_sweep_trades_iterations_for_rcm_error() {
    let chain = endoscope_arm();
    let cmd = CameraCommand {
        u_alpha: 0.0872,
        u_beta: 0.61,
        u_gamma: 0.0,
        u_z: 0.05,
    };
    let mut last: Option<(f64, usize)> = None;
    for n in [0usize, 5, 10, 20, 50, 100] {
        let config = RcmConfig {
            interpolation_points: n,
            ..RcmConfig::default()
        };
        let mut ctrl = RcmController::new(chain.clone(), &Q0, config).unwrap();
        let xd = ctrl.reference(&cmd);
        let (mut q, mut next) = (Q0.to_vec(), vec![0.0; 7]);
        let (mut max_rcm, mut k) = (0.0f64, 0usize);
        while camera_error(&chain.fkm(&q).unwrap(), &xd) >= 1e-3 {
            let s = ctrl.step(&q, &cmd, &mut next).unwrap();
            assert!(s.fault.is_none());
            max_rcm = max_rcm.max(s.rcm_error);
            q.copy_from_slice(&next);
            k += 1;
            assert!(k < 100_000);
        }
        if let Some((rcm, iters)) = last {
            assert!(max_rcm < rcm, "N = {n}: max RCM {max_rcm} not below {rcm}");
            assert!(k > iters, "N = {n}: {k} iterations not above {iters}");
        }
        last = Some((max_rcm, k));
    }
}

/// Near a singularity the controller halts, and no joint moves until reset.
#[test]
fn halts_near_a_singularity_and_stays_halted() {
    let chain = endoscope_arm();
    // The elbow almost straight: σ_min(N) tiny.
    let q = [0.0, 0.75, 0.0, 1e-4, 0.0, 1.5, 0.0];
    let mut ctrl = RcmController::new(chain, &q, RcmConfig::default()).unwrap();
    let mut next = [0.0; 7];
    let cmd = CameraCommand {
        u_beta: 0.2,
        u_z: 0.02,
        ..Default::default()
    };
    let s = ctrl.step(&q, &cmd, &mut next).unwrap();
    assert!(
        matches!(s.fault, Some(Fault::Singularity { .. })),
        "{:?}",
        s.fault
    );
    assert!(
        s.fault
            .as_ref()
            .unwrap()
            .to_string()
            .contains("reconfigure")
    );
    assert_eq!(next, q);
    let mut moved = 0.0f64;
    for _ in 0..50 {
        let s = ctrl.step(&q, &cmd, &mut next).unwrap();
        assert!(s.fault.is_some());
        moved = moved.max(
            next.iter()
                .zip(&q)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max),
        );
    }
    assert_eq!(moved, 0.0, "no joint moves while halted");
    assert!(ctrl.fault().is_some());
}

#[test]
fn bad_commands_do_not_move_the_robot() {
    let chain = endoscope_arm();
    let mut ctrl = RcmController::new(chain.clone(), &Q0, RcmConfig::default()).unwrap();
    let mut next = [9.0; 7];
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let e = ctrl
            .step(
                &Q0,
                &CameraCommand {
                    u_beta: bad,
                    ..Default::default()
                },
                &mut next,
            )
            .unwrap_err();
        assert!(e.to_string().contains("u_beta"), "{e}");
        assert_eq!(next, Q0, "no motion on a refused command");
    }
    // A pose off the RCM is refused with the distance.
    let off = UnitDualQuaternion::from_translation([0.01, 0.0, 0.0]) * ctrl.rcm_pose();
    let e = ctrl.step_pose(&Q0, &off, &mut next).unwrap_err();
    assert!(e.to_string().contains("mm from the trocar point"), "{e}");
    assert_eq!(next, Q0);
    // A command that needs a joint past its limit: start with the wrist
    // (joint 6) at its limit and push it further.
    let mut at_limit = Q0;
    at_limit[5] = 170f64.to_radians();
    let mut ctrl = RcmController::new(chain.clone(), &at_limit, RcmConfig::default()).unwrap();
    let mut blocked = None;
    let mut q = at_limit.to_vec();
    let mut qn = vec![0.0; 7];
    for sign in [1.0, -1.0] {
        for axis in 0..4 {
            let mut u = [0.0; 4];
            u[axis] = sign * 0.2;
            let s = ctrl
                .step(&q, &CameraCommand::from_array(u), &mut qn)
                .unwrap();
            if let Some(Fault::JointLimit { joint }) = &s.fault {
                blocked = Some(joint.clone());
                assert_eq!(qn, q, "no motion when a limit blocks the step");
                break;
            }
            q.copy_from_slice(&at_limit);
            ctrl.reset();
        }
        if blocked.is_some() {
            break;
        }
    }
    assert_eq!(blocked.as_deref(), Some("lwa3_joint6"));
    for (qj, j) in q.iter().zip(chain.joints()) {
        assert!(*qj <= j.limits.upper && *qj >= j.limits.lower);
    }
    // Start outside the limits: refused.
    let mut outside = Q0;
    outside[1] = 4.0;
    assert!(RcmController::new(chain.clone(), &outside, RcmConfig::default()).is_err());
    assert!(
        RcmController::new(
            chain,
            &Q0,
            RcmConfig {
                gain: -0.3,
                ..RcmConfig::default()
            }
        )
        .is_err()
    );
}

#[test]
fn input_filter_starts_at_zero() {
    let mut f = InputFilter::new(
        [AxisShaping {
            scale: 2.0,
            deadband: 0.01,
        }; 4],
    )
    .unwrap();
    // Whatever the device reads at engage, u(0) = 0.
    let u0 = f.apply([0.3, -0.2, 0.1, 0.05]).unwrap();
    assert_eq!(u0.to_array(), [0.0; 4]);
    let u = f.apply([0.305, -0.1, 0.1, 0.06]).unwrap();
    assert_eq!(u.u_alpha, 0.0, "inside the deadband");
    assert!((u.u_beta - 2.0 * (0.1 - 0.01)).abs() < 1e-15);
    assert!((u.u_z - 2.0 * (0.01 - 0.01)).abs() < 1e-15);
    assert!(f.apply([f64::NAN, 0.0, 0.0, 0.0]).is_err());
    f.rebias();
    assert_eq!(f.apply([1.0, 1.0, 1.0, 1.0]).unwrap().to_array(), [0.0; 4]);
    assert!(
        InputFilter::new(
            [AxisShaping {
                scale: 1.0,
                deadband: -1.0
            }; 4]
        )
        .is_err()
    );
}

#[test]
fn toward_inverts_the_reference() {
    for p in [[0.01, 0.02, 0.07], [-0.03, 0.0, 0.05], [0.0, -0.02, 0.1]] {
        let m = CameraCommand::toward(p).motion();
        let got = m.translation();
        for i in 0..3 {
            assert!((got[i] - p[i]).abs() < 1e-15, "{p:?} → {got:?}");
        }
    }
}
