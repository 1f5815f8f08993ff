//! Rays against the renderer's solids: the vector helpers and the entry
//! distances of a unit ray `o + t d` into a sphere, a capsule and a capped
//! cylinder.

pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
pub(crate) fn axpy(o: [f64; 3], t: f64, d: [f64; 3]) -> [f64; 3] {
    [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]]
}
pub(crate) fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = dot(v, v).sqrt();
    if n > 0.0 {
        let m = 1.0 / n;
        [v[0] * m, v[1] * m, v[2] * m]
    } else {
        v
    }
}

/// The nearest ray parameter t > `near` at which the unit ray `o + t d`
/// enters a sphere.
pub(crate) fn hit_sphere(o: [f64; 3], d: [f64; 3], c: [f64; 3], r: f64, near: f64) -> Option<f64> {
    let oc = sub(o, c);
    let b = dot(oc, d);
    let q = dot(oc, oc) - r * r;
    let disc = b * b - q;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    [-b - s, -b + s].into_iter().find(|t| *t > near)
}

pub(crate) fn hit_capsule(
    o: [f64; 3],
    d: [f64; 3],
    a: [f64; 3],
    b: [f64; 3],
    r: f64,
    near: f64,
) -> Option<f64> {
    // The infinite cylinder, clipped to the segment, then the end spheres.
    let ba = sub(b, a);
    let len2 = dot(ba, ba);
    let mut best: Option<f64> = None;
    let mut keep = |t: f64| {
        if t > near && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    };
    if len2 > 0.0 {
        let oa = sub(o, a);
        let dd = dot(d, ba) / len2;
        let od = dot(oa, ba) / len2;
        // Components perpendicular to the axis.
        let dp = sub(d, [ba[0] * dd, ba[1] * dd, ba[2] * dd]);
        let op = sub(oa, [ba[0] * od, ba[1] * od, ba[2] * od]);
        let qa = dot(dp, dp);
        let qb = dot(op, dp);
        let qc = dot(op, op) - r * r;
        let disc = qb * qb - qa * qc;
        if qa > 0.0 && disc >= 0.0 {
            let t = (-qb - disc.sqrt()) / qa;
            let s = od + t * dd;
            if (0.0..=1.0).contains(&s) {
                keep(t);
            }
        }
    }
    for c in [a, b] {
        if let Some(t) = hit_sphere(o, d, c, r, near) {
            keep(t);
        }
    }
    best
}

/// The nearest entry t > `near` into the solid cylinder of radius `r`
/// whose axis runs from `a` to `b` (flat ends): the side, clipped to the
/// segment, or an end disc.
pub(crate) fn hit_cylinder(
    o: [f64; 3],
    d: [f64; 3],
    a: [f64; 3],
    b: [f64; 3],
    r: f64,
    near: f64,
) -> Option<f64> {
    let ba = sub(b, a);
    let len2 = dot(ba, ba);
    if len2 <= 0.0 {
        return None;
    }
    let len = len2.sqrt();
    let w = [ba[0] / len, ba[1] / len, ba[2] / len];
    let oa = sub(o, a);
    let (od, dd) = (dot(oa, w), dot(d, w));
    let mut best: Option<f64> = None;
    let mut keep = |t: f64| {
        if t > near && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    };
    // The side: the perpendicular parts of o − a and d.
    let dp = sub(d, [w[0] * dd, w[1] * dd, w[2] * dd]);
    let op = sub(oa, [w[0] * od, w[1] * od, w[2] * od]);
    let qa = dot(dp, dp);
    let qb = dot(op, dp);
    let qc = dot(op, op) - r * r;
    let disc = qb * qb - qa * qc;
    if qa > 0.0 && disc >= 0.0 {
        let s = disc.sqrt();
        for t in [(-qb - s) / qa, (-qb + s) / qa] {
            if (0.0..=len).contains(&(od + t * dd)) {
                keep(t);
            }
        }
    }
    // The end discs.
    if dd.abs() > 1e-12 {
        for h in [0.0, len] {
            let t = (h - od) / dd;
            let p = axpy(oa, t, d);
            let along = dot(p, w);
            let q = sub(p, [w[0] * along, w[1] * along, w[2] * along]);
            if dot(q, q) <= r * r {
                keep(t);
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_enters_a_cylinder_by_its_side_or_its_end() {
        // Axis along x from 0 to 1, radius 0.1.
        let (a, b) = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]);
        // From above, down onto the side at x = 0.5: enters at z = 0.1.
        let t = hit_cylinder([0.5, 0.0, 1.0], [0.0, 0.0, -1.0], a, b, 0.1, 0.0);
        assert!((t.unwrap() - 0.9).abs() < 1e-12, "{t:?}");
        // Along the axis from x = −1: enters by the end disc at x = 0 (a
        // capsule would be entered 0.1 earlier, at its round end).
        let t = hit_cylinder([-1.0, 0.05, 0.0], [1.0, 0.0, 0.0], a, b, 0.1, 0.0);
        assert!((t.unwrap() - 1.0).abs() < 1e-12, "{t:?}");
        let c = hit_capsule([-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], a, b, 0.1, 0.0);
        assert!((c.unwrap() - 0.9).abs() < 1e-12, "{c:?}");
        // Past the end: misses the cylinder.
        assert!(hit_cylinder([1.05, 0.0, 1.0], [0.0, 0.0, -1.0], a, b, 0.1, 0.0).is_none());
        // From inside (near 0): leaves, so the entry is the far wall.
        let t = hit_cylinder([0.5, 0.0, 0.0], [0.0, 0.0, 1.0], a, b, 0.1, 0.0);
        assert!((t.unwrap() - 0.1).abs() < 1e-12, "{t:?}");
    }
}
