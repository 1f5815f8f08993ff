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
/// (on `s`, on `t`). Degenerate (zero-length) segments are points. The
/// closest-point parameters are the kinematics crate's (the ones the QP
/// controller's shaft–shaft constraints use).
#[must_use]
pub fn segment_distance(s: &Segment, t: &Segment) -> (f64, [f64; 3], [f64; 3]) {
    let (u, v) = trocar_kinematics::distance::closest_parameters(s.a, s.b, t.a, t.b);
    let p = at(s.a, sub(s.b, s.a), u);
    let q = at(t.a, sub(t.b, t.a), v);
    let w = sub(p, q);
    (dot(w, w).sqrt(), p, q)
}
