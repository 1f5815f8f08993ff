//! The VFI Jacobians against central finite differences.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use std::path::PathBuf;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use trocar_kinematics::distance::*;
use trocar_kinematics::{Matrix6xX, SerialChain, load_robot};

fn robot(name: &str) -> SerialChain {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../workspaces/robots")
        .join(name);
    load_robot(&p, None, None).unwrap()
}

fn fd(q: &[f64], f: impl Fn(&[f64]) -> f64) -> Vec<f64> {
    let h = 1e-6;
    (0..q.len())
        .map(|i| {
            let (mut a, mut b) = (q.to_vec(), q.to_vec());
            a[i] += h;
            b[i] -= h;
            (f(&a) - f(&b)) / (2.0 * h)
        })
        .collect()
}

fn close(what: &str, a: &[f64], b: &[f64]) {
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() < 1e-7 * (1.0 + y.abs()),
            "{what}[{i}]: analytic {x} vs finite difference {y}"
        );
    }
}

fn shaft(chain: &SerialChain, q: &[f64]) -> MovingLine {
    let mut w = Matrix6xX::zeros(chain.dof());
    let x = chain.twist_jacobian_into(q, &mut w).unwrap();
    MovingLine::shaft(&x, &w)
}

#[test]
fn distance_jacobians_match_finite_differences() {
    let chain = robot("schunk-lwa3-endoscope.toml");
    let other =
        robot("kuka-lwr4.toml").with_base(trocar_dq::UnitDualQuaternion::from_translation([
            0.9, 0.3, 0.0,
        ]));
    let mut rng = StdRng::seed_from_u64(21);
    for _ in 0..40 {
        let q: Vec<f64> = (0..7).map(|_| rng.random_range(-2.0..2.0)).collect();
        let q2: Vec<f64> = (0..7).map(|_| rng.random_range(-2.0..2.0)).collect();
        let p = [
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
            rng.random_range(0.0..0.8),
        ];

        // Point to line (trocar point to the shaft).
        let (d, row) = point_to_line_squared_distance(p, &shaft(&chain, &q));
        let f = |q: &[f64]| point_to_line_squared_distance(p, &shaft(&chain, q)).0;
        assert!((d - f(&q)).abs() < 1e-15);
        close("point-line", &row, &fd(&q, f));

        // The effector point: point to point and point to plane.
        let tip = |q: &[f64]| chain.fkm(q).unwrap().translation();
        let mut w = Matrix6xX::zeros(7);
        let x = chain.twist_jacobian_into(&q, &mut w).unwrap();
        let jt = point_jacobian(&w, x.translation());
        let (_, row) = point_to_point_squared_distance(tip(&q), &jt, p);
        close(
            "point-point",
            &row,
            &fd(&q, |q| point_to_point_squared_distance(tip(q), &jt, p).0),
        );
        let n = [0.6, 0.0, 0.8];
        let (_, row) = point_to_plane_distance(tip(&q), &jt, p, n);
        close(
            "point-plane",
            &row,
            &fd(&q, |q| point_to_plane_distance(tip(q), &jt, p, n).0),
        );

        // Shaft segments of two robots.
        let seg = |c: &SerialChain, q: &[f64]| {
            let mut w = Matrix6xX::zeros(7);
            let x = c.twist_jacobian_into(q, &mut w).unwrap();
            let a = x.translation();
            let b = x.transform_point([0.0, 0.0, 0.15]);
            MovingSegment {
                a,
                b,
                ja: point_jacobian(&w, a),
                jb: point_jacobian(&w, b),
            }
        };
        let (_, r1, r2) = segment_to_segment_squared_distance(&seg(&chain, &q), &seg(&other, &q2));
        close(
            "segment-segment (arm 1)",
            &r1,
            &fd(&q, |q| {
                segment_to_segment_squared_distance(&seg(&chain, q), &seg(&other, &q2)).0
            }),
        );
        close(
            "segment-segment (arm 2)",
            &r2,
            &fd(&q2, |q2| {
                segment_to_segment_squared_distance(&seg(&chain, &q), &seg(&other, q2)).0
            }),
        );
    }
}

#[test]
fn closest_points_of_segments() {
    // Crossing segments: distance along z.
    let (s, t) = closest_parameters(
        [-1.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, -1.0, 1.0],
        [0.0, 1.0, 1.0],
    );
    assert!((s - 0.5).abs() < 1e-15 && (t - 0.5).abs() < 1e-15);
    // Parallel, offset: an end point.
    let (s, t) = closest_parameters([0.0; 3], [1.0, 0.0, 0.0], [2.0, 1.0, 0.0], [3.0, 1.0, 0.0]);
    assert!((s - 1.0).abs() < 1e-15 && t.abs() < 1e-15);
}
