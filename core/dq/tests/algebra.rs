//! Property tests of the algebra identities of the thesis appendix I.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use proptest::prelude::*;
use trocar_dq::{DualQuaternion, Quaternion, UnitDualQuaternion, c4, c8};

fn quat() -> impl Strategy<Value = Quaternion> {
    prop::array::uniform4(-2.0f64..2.0).prop_map(|a| Quaternion::new(a[0], a[1], a[2], a[3]))
}

fn dq() -> impl Strategy<Value = DualQuaternion> {
    (quat(), quat()).prop_map(|(p, d)| DualQuaternion::new(p, d))
}

/// A random pose: axis, angle in (−2π, 2π), translation within ±2 m.
fn pose() -> impl Strategy<Value = UnitDualQuaternion> {
    (
        prop::array::uniform3(-1.0f64..1.0),
        -6.2f64..6.2,
        prop::array::uniform3(-2.0f64..2.0),
    )
        .prop_filter("axis needs a direction", |(a, _, _)| {
            a[0] * a[0] + a[1] * a[1] + a[2] * a[2] > 1e-4
        })
        .prop_map(|(axis, angle, t)| {
            UnitDualQuaternion::from_rotation_translation(
                Quaternion::from_axis_angle(axis, angle),
                t,
            )
        })
}

fn is_unit(x: &UnitDualQuaternion, tol: f64) -> bool {
    UnitDualQuaternion::try_new(x.into_inner(), tol).is_ok()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn quaternion_hamilton_operators(a in quat(), b in quat()) {
        let ab = (a * b).vec4();
        prop_assert!((a.hamiplus4() * b.vec4() - ab).amax() < 1e-12);
        prop_assert!((b.haminus4() * a.vec4() - ab).amax() < 1e-12);
        prop_assert!((c4() * a.vec4() - a.conjugate().vec4()).amax() == 0.0);
    }

    #[test]
    fn dual_quaternion_hamilton_operators(a in dq(), b in dq()) {
        let ab = (a * b).vec8();
        prop_assert!((a.hamiplus8() * b.vec8() - ab).amax() < 1e-12);
        prop_assert!((b.haminus8() * a.vec8() - ab).amax() < 1e-12);
        prop_assert!((c8() * a.vec8() - a.conjugate().vec8()).amax() == 0.0);
    }

    #[test]
    fn product_is_associative_and_distributive(a in dq(), b in dq(), c in dq()) {
        prop_assert!(((a * b) * c).approx_eq(&(a * (b * c)), 1e-11));
        prop_assert!((a * (b + c)).approx_eq(&(a * b + a * c), 1e-11));
        prop_assert!(((a * b).conjugate()).approx_eq(&(b.conjugate() * a.conjugate()), 1e-12));
    }

    #[test]
    fn products_of_unit_dual_quaternions_stay_unit(a in pose(), b in pose(), c in pose()) {
        prop_assert!(is_unit(&a, 1e-14));
        prop_assert!(is_unit(&(a * b * c), 1e-13));
    }

    #[test]
    fn conjugate_is_inverse_for_unit(x in pose()) {
        prop_assert!((x * x.conjugate()).approx_eq(&UnitDualQuaternion::IDENTITY, 1e-13));
        prop_assert!((x.conjugate() * x).approx_eq(&UnitDualQuaternion::IDENTITY, 1e-13));
        let inv = x.try_inverse().expect("a unit dual quaternion is invertible");
        prop_assert!(inv.approx_eq(&x.conjugate(), 1e-13));
    }

    #[test]
    fn general_inverse(a in dq()) {
        prop_assume!(a.p.norm() > 0.1);
        let inv = a.try_inverse().expect("P ≠ 0");
        prop_assert!((a * inv).approx_eq(&DualQuaternion::ONE, 1e-10));
        prop_assert!((inv * a).approx_eq(&DualQuaternion::ONE, 1e-10));
    }

    #[test]
    fn normalize_gives_unit_and_norm_is_dual_number(a in dq()) {
        prop_assume!(a.p.norm() > 0.1);
        let n = a.norm();
        // ‖h‖² = h h* as dual numbers.
        let hh = a * a.conjugate();
        prop_assert!((n * n).approx_eq(&hh.re(), 1e-10));
        let u = a.try_normalize().expect("P ≠ 0");
        prop_assert!(is_unit(&u, 1e-12));
        // Normalising a unit dual quaternion changes nothing.
        prop_assert!(u.renormalize().approx_eq(&u, 1e-14));
    }

    #[test]
    fn exp_of_log_is_identity(x in pose()) {
        let l = x.log();
        prop_assert!(l.re().approx_eq(&DualQuaternion::ZERO, 0.0), "log is pure");
        prop_assert!(UnitDualQuaternion::exp(&l).approx_eq(&x, 1e-12));
    }

    #[test]
    fn quaternion_pow_matches_repeated_products(axis in prop::array::uniform3(-1.0f64..1.0), angle in -6.2f64..6.2, n in 0u32..6) {
        prop_assume!(axis.iter().map(|v| v * v).sum::<f64>() > 1e-3);
        let r = Quaternion::from_axis_angle(axis, angle);
        let mut acc = Quaternion::ONE;
        for _ in 0..n { acc *= r; }
        prop_assert!(r.pow_unit(f64::from(n)).approx_eq(&acc, 1e-12));
        let h = r.pow_unit(0.5);
        prop_assert!((h * h).approx_eq(&r, 1e-12));
    }

    /// Definition I.15 with the logarithm of Definition I.13 (DQ Robotics'):
    /// it agrees with repeated products whenever rotation and translation
    /// commute — a screw along the rotation axis, which includes pure
    /// rotations and pure translations.
    #[test]
    fn dual_quaternion_pow_matches_repeated_products_for_screws(axis in prop::array::uniform3(-1.0f64..1.0), angle in -3.0f64..3.0, along in -1.0f64..1.0, n in 0u32..6) {
        let norm = axis.iter().map(|v| v * v).sum::<f64>().sqrt();
        prop_assume!(norm > 1e-2);
        let t = [along * axis[0] / norm, along * axis[1] / norm, along * axis[2] / norm];
        let x = UnitDualQuaternion::from_rotation_translation(Quaternion::from_axis_angle(axis, angle), t);
        let mut acc = UnitDualQuaternion::IDENTITY;
        for _ in 0..n { acc = acc * x; }
        prop_assert!(x.pow(f64::from(n)).approx_eq_pose(&acc, 1e-11));
        let h = x.pow(0.5);
        prop_assert!((h * h).approx_eq_pose(&x, 1e-11));
        let pure_t = UnitDualQuaternion::from_translation(t);
        prop_assert!(pure_t.pow(f64::from(n)).approx_eq(&(0..n).fold(UnitDualQuaternion::IDENTITY, |a, _| a * pure_t), 1e-12));
    }

    /// Outside screws the thesis's power scales rotation angle and
    /// translation independently: x^{a} has rotation r^{a} and translation a·t.
    #[test]
    fn dual_quaternion_pow_scales_rotation_and_translation(x in pose(), e in -2.0f64..2.0) {
        let y = x.pow(e);
        prop_assert!(y.rotation().approx_eq(&x.rotation().pow_unit(e), 1e-12));
        let (ty, tx) = (y.translation(), x.translation());
        for i in 0..3 { prop_assert!((ty[i] - e * tx[i]).abs() < 1e-12); }
    }

    #[test]
    fn rotation_translation_round_trip(axis in prop::array::uniform3(-1.0f64..1.0), angle in 0.01f64..3.1, t in prop::array::uniform3(-2.0f64..2.0)) {
        prop_assume!(axis.iter().map(|v| v * v).sum::<f64>() > 1e-3);
        let r = Quaternion::from_axis_angle(axis, angle);
        let x = UnitDualQuaternion::from_rotation_translation(r, t);
        let back = x.translation();
        for i in 0..3 { prop_assert!((back[i] - t[i]).abs() < 1e-12); }
        prop_assert!((x.rotation_angle() - angle).abs() < 1e-12);
        let n = axis.iter().map(|v| v * v).sum::<f64>().sqrt();
        let ax = x.rotation_axis();
        for i in 0..3 { prop_assert!((ax[i] - axis[i] / n).abs() < 1e-10); }
        // x = t r as a product of the two pure motions.
        let composed = UnitDualQuaternion::from_translation(t) * UnitDualQuaternion::from_rotation(r);
        prop_assert!(composed.approx_eq(&x, 1e-14));
    }

    #[test]
    fn transform_point_matches_homogeneous_matrix(x in pose(), p in prop::array::uniform3(-1.0f64..1.0)) {
        let m = x.to_homogeneous();
        let q = x.transform_point(p);
        let h = m * nalgebra::Vector4::new(p[0], p[1], p[2], 1.0);
        for i in 0..3 { prop_assert!((q[i] - h[i]).abs() < 1e-12); }
        // The sandwich x l x* moves a Plücker line l = n + ε m (n a unit
        // direction through the point p, m = p × n) to the line through the
        // moved point along R n: the identity the Jacobians rest on.
        let n = [0.0, 0.6, 0.8];
        let line = DualQuaternion::new(Quaternion::pure(n), Quaternion::pure(trocar_dq::cross(p, n)));
        let moved = x * line * x.conjugate();
        let rn = x.rotation().rotate(n);
        let m = trocar_dq::cross(q, rn);
        for i in 0..3 {
            prop_assert!((moved.p.vector()[i] - rn[i]).abs() < 1e-12);
            prop_assert!((moved.d.vector()[i] - m[i]).abs() < 1e-11);
        }
    }

    #[test]
    fn vec8_round_trip(a in dq()) {
        prop_assert_eq!(DualQuaternion::from_vec8(&a.vec8()), a);
        prop_assert_eq!(DualQuaternion::from_array(a.to_array()), a);
    }
}

#[test]
fn double_cover_equality() {
    let x = UnitDualQuaternion::from_rotation_translation(
        Quaternion::from_axis_angle([0.0, 1.0, 0.0], 1.0),
        [0.1, 0.2, 0.3],
    );
    let minus = UnitDualQuaternion::new_unchecked(-x.into_inner());
    assert!(!x.approx_eq(&minus, 1e-9));
    assert!(x.approx_eq_pose(&minus, 1e-15));
    let other = UnitDualQuaternion::from_translation([0.1, 0.2, 0.31]);
    assert!(!x.approx_eq_pose(&other, 1e-3));
}

#[test]
fn try_new_rejects_non_unit() {
    let bad = DualQuaternion::new(Quaternion::new(1.1, 0.0, 0.0, 0.0), Quaternion::ZERO);
    let e = UnitDualQuaternion::try_new(bad, 1e-9).expect_err("norm 1.1 is not unit");
    assert!((e.primary_norm_error - 0.1).abs() < 1e-12);
    let nan = DualQuaternion::new(Quaternion::ONE, Quaternion::new(0.0, f64::NAN, 0.0, 0.0));
    assert!(UnitDualQuaternion::try_new(nan, 1e-9).is_err());
    assert!(DualQuaternion::ZERO.try_normalize().is_none());
    assert!(DualQuaternion::ZERO.try_inverse().is_none());
}

#[test]
fn rpy_matches_urdf_convention() {
    // Yaw of +90° turns x into y.
    let r = Quaternion::from_rpy(0.0, 0.0, std::f64::consts::FRAC_PI_2);
    let v = r.rotate([1.0, 0.0, 0.0]);
    assert!((v[0]).abs() < 1e-15 && (v[1] - 1.0).abs() < 1e-15);
    // Roll then pitch: R = Ry(p) Rx(r); check against the matrix product.
    let (roll, pitch, yaw) = (0.3, -0.7, 1.1);
    let m = Quaternion::from_rpy(roll, pitch, yaw).to_rotation_matrix();
    let rz = Quaternion::from_axis_angle([0.0, 0.0, 1.0], yaw).to_rotation_matrix();
    let ry = Quaternion::from_axis_angle([0.0, 1.0, 0.0], pitch).to_rotation_matrix();
    let rx = Quaternion::from_axis_angle([1.0, 0.0, 0.0], roll).to_rotation_matrix();
    assert!((m - rz * ry * rx).amax() < 1e-15);
}

#[test]
fn log_and_angle_near_pi() {
    // A rotation of π: the angle must come out as π, not NaN.
    let r = Quaternion::from_axis_angle([1.0, 0.0, 0.0], std::f64::consts::PI);
    assert!((r.rotation_angle() - std::f64::consts::PI).abs() < 1e-15);
    let l = r.log_unit();
    assert!((l.x - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    // Identity: zero log, k̂ axis by convention.
    assert_eq!(Quaternion::ONE.log_unit(), Quaternion::ZERO);
    assert_eq!(Quaternion::ONE.rotation_axis(), [0.0, 0.0, 1.0]);
}
