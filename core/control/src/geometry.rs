//! Distances between instrument shafts: segment–segment distance
//! (closest points of two segments), for the supervisor's inter-robot check.

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn at(p: [f64; 3], d: [f64; 3], t: f64) -> [f64; 3] {
    [p[0] + t * d[0], p[1] + t * d[1], p[2] + t * d[2]]
}

/// A straight segment from `a` to `b` (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// One end.
    pub a: [f64; 3],
    /// The other end.
    pub b: [f64; 3],
}

/// The smallest distance between two segments, and the closest points
/// (on `s`, on `t`). Degenerate (zero-length) segments are points.
#[must_use]
pub fn segment_distance(s: &Segment, t: &Segment) -> (f64, [f64; 3], [f64; 3]) {
    let d1 = sub(s.b, s.a);
    let d2 = sub(t.b, t.a);
    let r = sub(s.a, t.a);
    let a = dot(d1, d1);
    let e = dot(d2, d2);
    let f = dot(d2, r);
    let eps = 1e-18;
    let (u, v) = if a <= eps && e <= eps {
        (0.0, 0.0)
    } else if a <= eps {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = dot(d1, r);
        if e <= eps {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = dot(d1, d2);
            let denom = a * e - b * b;
            // Closest point on the infinite lines, clamped to the first
            // segment (any point if parallel), then the second recomputed.
            let mut u = if denom > eps * a * e {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut v = (b * u + f) / e;
            if v < 0.0 {
                v = 0.0;
                u = (-c / a).clamp(0.0, 1.0);
            } else if v > 1.0 {
                v = 1.0;
                u = ((b - c) / a).clamp(0.0, 1.0);
            }
            (u, v)
        }
    };
    let p = at(s.a, d1, u);
    let q = at(t.a, d2, v);
    let w = sub(p, q);
    (dot(w, w).sqrt(), p, q)
}
