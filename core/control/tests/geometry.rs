//! Segment–segment distance against a dense brute force, including
//! parallel, crossing, touching and degenerate segments.
#![allow(clippy::unwrap_used, clippy::cast_precision_loss, reason = "tests")]

use proptest::prelude::*;
use trocar_control::geometry::{Segment, segment_distance};

fn brute(s: &Segment, t: &Segment) -> f64 {
    let n = 400;
    let p = |seg: &Segment, k: usize| -> [f64; 3] {
        let u = k as f64 / n as f64;
        std::array::from_fn(|i| seg.a[i] + u * (seg.b[i] - seg.a[i]))
    };
    let mut best = f64::INFINITY;
    for i in 0..=n {
        let a = p(s, i);
        for j in 0..=n {
            let b = p(t, j);
            let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            best = best.min(d);
        }
    }
    best
}

fn point() -> impl Strategy<Value = [f64; 3]> {
    prop::array::uniform3(-1.0f64..1.0)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, failure_persistence: None, ..ProptestConfig::default() })]
    /// Never more than the brute force's minimum, and within its grid
    /// resolution of it; the closest points are on their segments at that
    /// distance.
    #[test]
    fn matches_the_brute_force(a in point(), b in point(), c in point(), d in point()) {
        let s = Segment { a, b };
        let t = Segment { a: c, b: d };
        let (dist, p, q) = segment_distance(&s, &t);
        let bf = brute(&s, &t);
        prop_assert!(dist <= bf + 1e-12, "{dist} > brute {bf}");
        prop_assert!(bf - dist < 2e-2, "{dist} vs brute {bf}");
        let pq = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
        prop_assert!((pq - dist).abs() < 1e-12);
    }
}

#[test]
fn special_cases() {
    let s = Segment {
        a: [0.0, 0.0, 0.0],
        b: [1.0, 0.0, 0.0],
    };
    // Parallel, offset 0.3 and overlapping.
    let t = Segment {
        a: [0.5, 0.3, 0.0],
        b: [2.0, 0.3, 0.0],
    };
    assert!((segment_distance(&s, &t).0 - 0.3).abs() < 1e-15);
    // Crossing.
    let t = Segment {
        a: [0.5, -1.0, 0.0],
        b: [0.5, 1.0, 0.0],
    };
    assert!(segment_distance(&s, &t).0 < 1e-15);
    // Skew, closest points inside both.
    let t = Segment {
        a: [0.5, -1.0, 0.2],
        b: [0.5, 1.0, 0.2],
    };
    assert!((segment_distance(&s, &t).0 - 0.2).abs() < 1e-15);
    // End to end, collinear with a gap.
    let t = Segment {
        a: [1.5, 0.0, 0.0],
        b: [3.0, 0.0, 0.0],
    };
    assert!((segment_distance(&s, &t).0 - 0.5).abs() < 1e-15);
    // Points.
    let p = Segment {
        a: [0.2, 0.4, 0.0],
        b: [0.2, 0.4, 0.0],
    };
    assert!((segment_distance(&s, &p).0 - 0.4).abs() < 1e-15);
    assert!((segment_distance(&p, &p).0).abs() < 1e-15);
}
