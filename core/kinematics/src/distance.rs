//! Point, line and distance Jacobians for vector-field inequalities (VFIs):
//! how fast a point on the arm, the shaft line, and the squared distances
//! between them and other primitives change with the joint velocities.
//!
//! Everything is built from the twist Jacobian `W` (see
//! [`SerialChain::twist_jacobian_into`](crate::SerialChain::twist_jacobian_into)):
//! column `i` gives joint `i`'s contribution `ω_i` (angular velocity) and
//! `v_i` (velocity of the point at the base origin), so a point `p` moving
//! with the effector has `ṗ = Σ (v_i + ω_i × p) q̇_i` and a direction `z`
//! fixed in the effector has `ż = Σ (ω_i × z) q̇_i`. Squared distances are
//! used (as in DQ Robotics' VFIs): smooth everywhere, also at zero.

use nalgebra::Matrix3xX;
use trocar_dq::cross;

use crate::Matrix6xX;

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn col(m: &Matrix3xX<f64>, i: usize) -> [f64; 3] {
    [m[(0, i)], m[(1, i)], m[(2, i)]]
}

/// The 3×n Jacobian of the point `p` (base frame, metres) moving rigidly
/// with the effector: `ṗ = J q̇`.
#[must_use]
pub fn point_jacobian(w: &Matrix6xX, p: [f64; 3]) -> Matrix3xX<f64> {
    let mut j = Matrix3xX::zeros(w.ncols());
    for (i, c) in w.column_iter().enumerate() {
        let (o, v) = ([c[0], c[1], c[2]], [c[3], c[4], c[5]]);
        let oxp = cross(o, p);
        j.column_mut(i)
            .copy_from_slice(&[v[0] + oxp[0], v[1] + oxp[1], v[2] + oxp[2]]);
    }
    j
}

/// The 3×n Jacobian of the unit direction `z` (base frame) fixed in the
/// effector: `ż = J q̇` with `ż = ω × z`.
#[must_use]
pub fn direction_jacobian(w: &Matrix6xX, z: [f64; 3]) -> Matrix3xX<f64> {
    let mut j = Matrix3xX::zeros(w.ncols());
    for (i, c) in w.column_iter().enumerate() {
        let oz = cross([c[0], c[1], c[2]], z);
        j.column_mut(i).copy_from_slice(&oz);
    }
    j
}

/// A line attached to the effector: through `point` along the unit `dir`,
/// with their Jacobians (the shaft of an endoscope or instrument).
#[derive(Debug, Clone)]
pub struct MovingLine {
    /// A point on the line, base frame.
    pub point: [f64; 3],
    /// Its unit direction.
    pub dir: [f64; 3],
    /// `∂point/∂q` (3×n).
    pub point_jacobian: Matrix3xX<f64>,
    /// `∂dir/∂q` (3×n).
    pub dir_jacobian: Matrix3xX<f64>,
}

impl MovingLine {
    /// The effector's z axis through its origin (the shaft), from the
    /// effector pose `x` and the twist Jacobian `w` at the same `q`.
    #[must_use]
    pub fn shaft(x: &trocar_dq::UnitDualQuaternion, w: &Matrix6xX) -> Self {
        let point = x.translation();
        let dir = x.rotation().rotate([0.0, 0.0, 1.0]);
        Self {
            point,
            dir,
            point_jacobian: point_jacobian(w, point),
            dir_jacobian: direction_jacobian(w, dir),
        }
    }
}

/// Squared distance `D` from the fixed point `p` to a moving line, and its
/// 1×n Jacobian `∂D/∂q` (returned as a vector). With `u = p − point` and
/// `c = u × dir`, `D = ‖c‖²` and `Ḋ = 2 c · (−ṗoint × dir + u × ḋir)`.
#[must_use]
pub fn point_to_line_squared_distance(p: [f64; 3], line: &MovingLine) -> (f64, Vec<f64>) {
    let u = sub(p, line.point);
    let c = cross(u, line.dir);
    let n = line.point_jacobian.ncols();
    let row = (0..n)
        .map(|i| {
            let dp = col(&line.point_jacobian, i);
            let dd = col(&line.dir_jacobian, i);
            let dc = sub(cross(u, dd), cross(dp, line.dir));
            2.0 * dot(c, dc)
        })
        .collect();
    (dot(c, c), row)
}

/// Squared distance between a moving point (with its 3×n Jacobian) and a
/// fixed point `b`, and its Jacobian: `D = ‖a − b‖²`, `Ḋ = 2 (a − b)·ȧ`.
#[must_use]
pub fn point_to_point_squared_distance(
    a: [f64; 3],
    ja: &Matrix3xX<f64>,
    b: [f64; 3],
) -> (f64, Vec<f64>) {
    let d = sub(a, b);
    let row = (0..ja.ncols()).map(|i| 2.0 * dot(d, col(ja, i))).collect();
    (dot(d, d), row)
}

/// Signed distance from a moving point to the fixed plane through `p0` with
/// unit normal `n` (positive on the normal's side), and its Jacobian
/// `n · ȧ`.
#[must_use]
pub fn point_to_plane_distance(
    a: [f64; 3],
    ja: &Matrix3xX<f64>,
    p0: [f64; 3],
    n: [f64; 3],
) -> (f64, Vec<f64>) {
    let row = (0..ja.ncols()).map(|i| dot(n, col(ja, i))).collect();
    (dot(n, sub(a, p0)), row)
}

/// A segment attached to a robot: its end points and their Jacobians.
#[derive(Debug, Clone)]
pub struct MovingSegment {
    /// First end, base frame.
    pub a: [f64; 3],
    /// Second end.
    pub b: [f64; 3],
    /// `∂a/∂q` (3×n).
    pub ja: Matrix3xX<f64>,
    /// `∂b/∂q` (3×n).
    pub jb: Matrix3xX<f64>,
}

/// The parameters `(s, t) ∈ [0, 1]²` of the closest points of segments
/// `p0 + s (p1 − p0)` and `q0 + t (q1 − q0)`.
#[must_use]
pub fn closest_parameters(p0: [f64; 3], p1: [f64; 3], q0: [f64; 3], q1: [f64; 3]) -> (f64, f64) {
    let d1 = sub(p1, p0);
    let d2 = sub(q1, q0);
    let r = sub(p0, q0);
    let (a, e, f) = (dot(d1, d1), dot(d2, d2), dot(d2, r));
    let eps = 1e-18;
    if a <= eps && e <= eps {
        return (0.0, 0.0);
    }
    if a <= eps {
        return (0.0, (f / e).clamp(0.0, 1.0));
    }
    let c = dot(d1, r);
    if e <= eps {
        return ((-c / a).clamp(0.0, 1.0), 0.0);
    }
    let b = dot(d1, d2);
    let denom = a * e - b * b;
    let mut s = if denom > eps {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    (s, t)
}

/// Squared distance between two moving segments (two shafts, possibly of two
/// robots) and its Jacobians with respect to each robot's joints. The
/// closest-point parameters are held fixed in the derivative, which is exact
/// where they are unique (at the optimum their own variation does not
/// change `D` to first order).
#[must_use]
pub fn segment_to_segment_squared_distance(
    s1: &MovingSegment,
    s2: &MovingSegment,
) -> (f64, Vec<f64>, Vec<f64>) {
    let (s, t) = closest_parameters(s1.a, s1.b, s2.a, s2.b);
    let lerp = |a: [f64; 3], b: [f64; 3], k: f64| {
        [
            a[0] + k * (b[0] - a[0]),
            a[1] + k * (b[1] - a[1]),
            a[2] + k * (b[2] - a[2]),
        ]
    };
    let d = sub(lerp(s1.a, s1.b, s), lerp(s2.a, s2.b, t));
    let row = |seg: &MovingSegment, k: f64, sign: f64| -> Vec<f64> {
        (0..seg.ja.ncols())
            .map(|i| {
                let v = lerp(col(&seg.ja, i), col(&seg.jb, i), k);
                2.0 * sign * dot(d, v)
            })
            .collect()
    };
    (dot(d, d), row(s1, s, 1.0), row(s2, t, -1.0))
}
