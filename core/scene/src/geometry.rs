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

/// The nearest entry t > `near` into the capsule of radius `r` about the
/// segment from `a` to `b`.
pub(crate) fn hit_capsule(
    o: [f64; 3],
    d: [f64; 3],
    a: [f64; 3],
    b: [f64; 3],
    r: f64,
    near: f64,
) -> Option<f64> {
    // The side, clipped to the segment, then the end spheres.
    let mut best = Nearest { near, best: None };
    if let Some((w, len)) = axis(a, b) {
        side_hits(sub(o, a), d, (w, len), r).for_each(|t| best.keep(t));
    }
    for c in [a, b] {
        if let Some(t) = hit_sphere(o, d, c, r, near) {
            best.keep(t);
        }
    }
    best.best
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
    let (w, len) = axis(a, b)?;
    let oa = sub(o, a);
    let mut best = Nearest { near, best: None };
    side_hits(oa, d, (w, len), r).for_each(|t| best.keep(t));
    // The end discs.
    let (od, dd) = (dot(oa, w), dot(d, w));
    if dd.abs() > 1e-12 {
        for h in [0.0, len] {
            let t = (h - od) / dd;
            let p = axpy(oa, t, d);
            let along = dot(p, w);
            let q = sub(p, [w[0] * along, w[1] * along, w[2] * along]);
            if dot(q, q) <= r * r {
                best.keep(t);
            }
        }
    }
    best.best
}

/// The smallest distance offered beyond `near`.
struct Nearest {
    near: f64,
    best: Option<f64>,
}

impl Nearest {
    fn keep(&mut self, t: f64) {
        if t > self.near && self.best.is_none_or(|b| t < b) {
            self.best = Some(t);
        }
    }
}

/// The unit axis from `a` to `b` and its length (none for a point).
fn axis(a: [f64; 3], b: [f64; 3]) -> Option<([f64; 3], f64)> {
    let ba = sub(b, a);
    let len = dot(ba, ba).sqrt();
    (len > 0.0).then(|| ([ba[0] / len, ba[1] / len, ba[2] / len], len))
}

/// Where the ray `a + oa + t d` meets the side of the cylinder of radius
/// `r` about the segment from `a` along the unit `w` for `len`: the `t` of
/// each crossing within the segment.
fn side_hits(
    oa: [f64; 3],
    d: [f64; 3],
    (w, len): ([f64; 3], f64),
    r: f64,
) -> impl Iterator<Item = f64> {
    side_roots(oa, d, w, r)
        .into_iter()
        .flatten()
        .filter(move |(_, h)| (0.0..=len).contains(h))
        .map(|(t, _)| t)
}

/// Where the ray `a + oa + t d` meets the side of the infinite cylinder of
/// radius `r` about the line through `a` along the unit `w`: each root's
/// `t` and its height along the axis.
fn side_roots(oa: [f64; 3], d: [f64; 3], w: [f64; 3], r: f64) -> [Option<(f64, f64)>; 2] {
    let (od, dd) = (dot(oa, w), dot(d, w));
    // The perpendicular parts of o − a and d.
    let dp = sub(d, [w[0] * dd, w[1] * dd, w[2] * dd]);
    let op = sub(oa, [w[0] * od, w[1] * od, w[2] * od]);
    let qa = dot(dp, dp);
    let qb = dot(op, dp);
    let qc = dot(op, op) - r * r;
    let disc = qb * qb - qa * qc;
    if qa <= 0.0 || disc < 0.0 {
        return [None, None];
    }
    let s = disc.sqrt();
    [(-qb - s) / qa, (-qb + s) / qa].map(|t| Some((t, od + t * dd)))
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
