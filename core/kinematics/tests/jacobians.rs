//! Every Jacobian against central finite differences of its FKM, on random
//! configurations of every shipped robot.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::PathBuf;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use trocar_dq::{DualQuaternion, Quaternion, UnitDualQuaternion};
use trocar_kinematics::{
    Manipulability, Matrix6xX, Matrix8xX, SerialChain, frame_invariant_jacobian, load_robot,
    rotation_jacobian, translation_jacobian,
};

fn robots() -> Vec<(String, SerialChain)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../workspaces/robots");
    let mut out = Vec::new();
    for entry in std::fs::read_dir(&dir).expect("workspaces/robots exists") {
        let path = entry.expect("readable").path();
        if path.extension().is_some_and(|e| e == "toml") {
            let chain = load_robot(&path, None, None).unwrap_or_else(|e| panic!("{e}"));
            out.push((path.display().to_string(), chain));
        }
    }
    let urdf = dir.join("panda/panda.urdf");
    for tip in [
        "panda_link8",
        "panda_hand",
        "panda_hand_tcp",
        "panda_leftfinger",
    ] {
        let chain =
            load_robot(&urdf, Some("panda_link0"), Some(tip)).unwrap_or_else(|e| panic!("{e}"));
        out.push((format!("panda.urdf → {tip}"), chain));
    }
    assert!(out.len() >= 9, "all shipped robots found: {}", out.len());
    out
}

/// A random configuration inside the limits (±π where a joint has none).
fn random_q(chain: &SerialChain, rng: &mut StdRng) -> Vec<f64> {
    chain
        .joints()
        .iter()
        .map(|j| {
            let lo = j.limits.lower.max(-std::f64::consts::PI);
            let hi = j.limits.upper.min(std::f64::consts::PI);
            rng.random_range(lo..=hi)
        })
        .collect()
}

/// Central difference of `f` at `q` along each joint (h = 1e-6: error O(h²) ≈ 1e-12).
fn central_difference<const R: usize>(q: &[f64], f: impl Fn(&[f64]) -> [f64; R]) -> Vec<[f64; R]> {
    let h = 1e-6;
    (0..q.len())
        .map(|i| {
            let mut qp = q.to_vec();
            let mut qm = q.to_vec();
            qp[i] += h;
            qm[i] -= h;
            let (a, b) = (f(&qp), f(&qm));
            std::array::from_fn(|r| (a[r] - b[r]) / (2.0 * h))
        })
        .collect()
}

fn assert_columns_close<const R: usize>(
    what: &str,
    robot: &str,
    analytic: impl Fn(usize, usize) -> f64,
    numeric: &[[f64; R]],
) {
    for (c, col) in numeric.iter().enumerate() {
        for (r, v) in col.iter().enumerate() {
            let a = analytic(r, c);
            assert!(
                (a - v).abs() < 1e-7,
                "{robot}: {what}[{r},{c}] analytic {a} vs finite difference {v}"
            );
        }
    }
}

#[test]
fn jacobians_match_finite_differences_on_every_robot() {
    let mut rng = StdRng::seed_from_u64(0x7120_c4a2);
    for (name, chain) in robots() {
        for _ in 0..50 {
            let q = random_q(&chain, &mut rng);
            let (x, j) = chain.pose_jacobian(&q).expect("right length");
            assert!(x.approx_eq(&chain.fkm(&q).expect("right length"), 1e-15));
            let fkm = |q: &[f64]| chain.fkm(q).expect("right length").to_array();
            assert_columns_close("J", &name, |r, c| j[(r, c)], &central_difference(&q, fkm));

            // J = ½ H⁻(x) S W.
            let mut w = Matrix6xX::zeros(chain.dof());
            let xw = chain.twist_jacobian_into(&q, &mut w).expect("right length");
            assert!(xw.approx_eq(&x, 0.0));
            for c in 0..chain.dof() {
                let line = DualQuaternion::from_array([
                    0.0,
                    w[(0, c)],
                    w[(1, c)],
                    w[(2, c)],
                    0.0,
                    w[(3, c)],
                    w[(4, c)],
                    w[(5, c)],
                ]);
                let col = (line * x.into_inner() * 0.5).to_array();
                for r in 0..8 {
                    assert!((col[r] - j[(r, c)]).abs() < 1e-15, "{name}: ½ w x vs J");
                }
            }

            let jt = translation_jacobian(&j, &x);
            let trans = |q: &[f64]| {
                let t = chain.fkm(q).expect("right length").translation();
                [0.0, t[0], t[1], t[2]]
            };
            assert_columns_close(
                "J_t",
                &name,
                |r, c| jt[(r, c)],
                &central_difference(&q, trans),
            );

            let jr = rotation_jacobian(&j);
            let rot = |q: &[f64]| chain.fkm(q).expect("right length").rotation().to_array();
            assert_columns_close(
                "J_r",
                &name,
                |r, c| jr[(r, c)],
                &central_difference(&q, rot),
            );

            // N against d/dq vec8(x* x_d) for a random desired pose.
            let xd = UnitDualQuaternion::from_rotation_translation(
                Quaternion::from_axis_angle(
                    [rng.random(), rng.random(), 1.0],
                    rng.random_range(-3.0..3.0),
                ),
                [rng.random(), rng.random(), rng.random()],
            );
            let n = frame_invariant_jacobian(&j, &xd);
            let err = |q: &[f64]| {
                let x = chain.fkm(q).expect("right length");
                (x.conjugate().into_inner() * xd.into_inner()).to_array()
            };
            assert_columns_close("N", &name, |r, c| n[(r, c)], &central_difference(&q, err));
        }
    }
}

#[test]
fn link_frames_chain_up_to_the_effector() {
    let mut rng = StdRng::seed_from_u64(7);
    for (name, chain) in robots() {
        let q = random_q(&chain, &mut rng);
        let frames = chain.link_frames(&q).expect("right length");
        assert_eq!(frames.len(), chain.dof());
        let last = *frames.last().expect("n ≥ 1");
        assert!(
            (last * chain.effector()).approx_eq(&chain.fkm(&q).expect("right length"), 1e-14),
            "{name}"
        );
        // Each joint frame is the previous link frame times `before`.
        let jf = chain.joint_frames(&q).expect("right length");
        for i in 1..chain.dof() {
            let expect = frames[i - 1] * chain.joints()[i].before;
            assert!(expect.approx_eq(&jf[i], 1e-14), "{name}: joint frame {i}");
        }
        assert!((chain.base() * chain.joints()[0].before).approx_eq(&jf[0], 1e-15));
    }
}

#[test]
fn jacobian_rank_is_at_most_six() {
    let mut rng = StdRng::seed_from_u64(11);
    for (name, chain) in robots() {
        let q = random_q(&chain, &mut rng);
        let (_, j) = chain.pose_jacobian(&q).expect("right length");
        let m = Manipulability::of(&j);
        // Two constraints of unit dual quaternions: σ7, σ8 vanish.
        for s in m.singular_values.iter().skip(6) {
            assert!(*s < 1e-12, "{name}: σ beyond the 6th is {s}");
        }
        assert!(
            m.kappa >= 1.0 && m.inv_kappa <= 1.0 && m.inv_kappa > 0.0,
            "{name}: {m:?}"
        );
        assert!((m.kappa * m.inv_kappa - 1.0).abs() < 1e-12);
        let w: f64 = m.singular_values.iter().take(6).product();
        assert!((w - m.w_dq).abs() <= 1e-15 * w.abs().max(1.0));
    }
}

#[test]
fn lwa3_start_of_section_2_5_is_singular() {
    // The thesis picks θ = [0, π/2, 0, 0, 0, 0, 0] because it is singular:
    // joints 1, 3, 5 and 7 line up on one axis.
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../workspaces/robots");
    let chain = load_robot(&dir.join("schunk-lwa3.toml"), None, None).expect("ships");
    let q = [0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, 0.0];
    let (_, j) = chain.pose_jacobian(&q).expect("7 values");
    let singular = Manipulability::of(&j);
    assert!(singular.sigma_min < 1e-12, "σ6 = {}", singular.sigma_min);
    let (_, j) = chain
        .pose_jacobian(&[0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0])
        .expect("7 values");
    let regular = Manipulability::of(&j);
    assert!(regular.sigma_min > 1e-2, "σ6 = {}", regular.sigma_min);
}

#[test]
fn endoscope_frame_sits_on_the_trocar_mark() {
    // Table 3.2: the endoscope frame is 0.2 m along the flange's z axis and
    // turned +π/2 about it.
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../workspaces/robots");
    let bare = load_robot(&dir.join("schunk-lwa3.toml"), None, None).expect("ships");
    let endo = load_robot(&dir.join("schunk-lwa3-endoscope.toml"), None, None).expect("ships");
    let q = [0.1, 0.75, -0.2, 0.75, 0.3, 1.5, 0.4];
    let flange = bare.fkm(&q).expect("7 values");
    let cam = endo.fkm(&q).expect("7 values");
    let expect = flange.transform_point([0.0, 0.0, 0.2]);
    let got = cam.translation();
    for k in 0..3 {
        assert!((expect[k] - got[k]).abs() < 1e-14);
    }
    // Camera x is the flange's y.
    let cam_x = cam.rotation().rotate([1.0, 0.0, 0.0]);
    let flange_y = flange.rotation().rotate([0.0, 1.0, 0.0]);
    for k in 0..3 {
        assert!((cam_x[k] - flange_y[k]).abs() < 1e-14);
    }
}

#[test]
fn preallocated_jacobian_of_wrong_width_is_refused() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../workspaces/robots");
    let chain = load_robot(&dir.join("kuka-lwr4.toml"), None, None).expect("ships");
    let mut j = Matrix8xX::zeros(6);
    let e = chain
        .pose_jacobian_into(&[0.0; 7], &mut j)
        .expect_err("6 columns for 7 joints");
    assert!(e.to_string().contains("expected 7"), "{e}");
    assert!(chain.fkm(&[0.0; 6]).is_err());
    let e = chain
        .check_configuration(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0])
        .expect_err("NaN");
    assert!(e.to_string().contains("lwr4_a3"), "{e}");
    let e = chain
        .check_within_limits(&[0.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        .expect_err("±120°");
    assert!(e.to_string().contains("lwr4_a2"), "{e}");
}
