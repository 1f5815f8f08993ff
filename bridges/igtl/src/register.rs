//! The registrations of surgical navigation, robust to outliers:
//!
//! - the **trocar point**: the point closest, in least squares, to the
//!   shaft lines of an instrument pivoted through the incision;
//! - the **pivot calibration** of a tracked pointer: its tip in its own
//!   frame and the fixed point it pivoted about;
//! - the **tracker-to-robot** transform from paired points (a marker at
//!   the tool tip measured by the tracker, the tip computed by the robot's
//!   kinematics): the closed-form least-squares rigid transform of Arun,
//!   Huang & Blostein (1987) / Kabsch, by SVD. Point-based rather than
//!   hand-eye (AX = XB), because a marker at the tool tip gives the pairs
//!   directly and the closed form has no iteration to converge; hand-eye is
//!   the method when only a marker's pose at an unknown offset is known.
//!
//! Each first finds the inliers by least median of squares over minimal
//! samples (two lines, three pivots, three pairs; deterministic), then
//! refits on the points within 2.5 robust standard deviations.

use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3, Vector6};

use crate::{Error, Result};

/// A tracked line: a point on it and its direction (any length > 0).
pub type Line = (Vector3<f64>, Vector3<f64>);

/// A rigid pose: rotation and translation.
pub type Pose = (Matrix3<f64>, Vector3<f64>);

/// A fitted point with its quality.
#[derive(Debug, Clone, PartialEq)]
pub struct PointFit {
    /// The point (the inputs' units).
    pub point: Vector3<f64>,
    /// RMS distance of the inliers to the model (the inputs' units).
    pub rms: f64,
    /// Samples given.
    pub samples: usize,
    /// Samples rejected as outliers.
    pub rejected: usize,
    /// The largest angle between a line and their mean direction, degrees
    /// (for lines; 0 otherwise).
    pub spread_deg: f64,
}

/// A small deterministic generator of sample indices (no `rand`: the
/// result must not change from run to run).
struct Lcg(u64);

impl Lcg {
    fn below(&mut self, n: usize) -> usize {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        #[allow(clippy::cast_possible_truncation, reason = "reduced mod n")]
        let k = ((self.0 >> 33) % n as u64) as usize;
        k
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The inliers of `residuals` around the best candidate: within 2.5 robust
/// standard deviations (1.4826 × the median residual), never tighter than
/// `floor`.
fn inliers(residuals: &[f64], floor: f64) -> Vec<bool> {
    let sigma = 1.4826 * median(residuals.to_vec());
    let limit = (2.5 * sigma).max(floor);
    residuals.iter().map(|r| *r <= limit).collect()
}

/// A fit refined on its inliers: the model, which samples it kept, and
/// their RMS residual.
struct Refined<M> {
    model: M,
    keep: Vec<bool>,
    rms: f64,
}

/// Refits `start` on the samples within the inlier bound until they stop
/// changing (at most five times). `solve` fits the kept samples (`None`:
/// degenerate, then `bad`), `residuals` gives every sample's.
fn refine<M>(
    start: M,
    floor: f64,
    solve: impl Fn(&[bool]) -> Option<M>,
    residuals: impl Fn(&M) -> Vec<f64>,
    bad: impl Fn() -> Error,
) -> Result<Refined<M>> {
    let mut model = start;
    let mut keep = inliers(&residuals(&model), floor);
    for _ in 0..5 {
        model = solve(&keep).ok_or_else(&bad)?;
        let next = inliers(&residuals(&model), floor);
        if next == keep {
            break;
        }
        keep = next;
    }
    let r: Vec<f64> = residuals(&model)
        .into_iter()
        .zip(&keep)
        .filter(|(_, k)| **k)
        .map(|(v, _)| v)
        .collect();
    #[allow(clippy::cast_precision_loss, reason = "sample counts")]
    let rms = (r.iter().map(|v| v * v).sum::<f64>() / r.len().max(1) as f64).sqrt();
    Ok(Refined { model, keep, rms })
}

fn projector(d: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::identity() - d * d.transpose()
}

fn solve_lines(lines: &[Line], keep: &[bool]) -> Option<Vector3<f64>> {
    let mut a = Matrix3::zeros();
    let mut b = Vector3::zeros();
    for ((p, d), k) in lines.iter().zip(keep) {
        if *k {
            let m = projector(d);
            a += m;
            b += m * p;
        }
    }
    a.try_inverse().map(|inv| inv * b)
}

fn line_residuals(lines: &[Line], x: &Vector3<f64>) -> Vec<f64> {
    lines
        .iter()
        .map(|(p, d)| (projector(d) * (x - p)).norm())
        .collect()
}

/// The trocar point from shaft lines. `floor` is the smallest inlier
/// distance (the tracker's noise level; e.g. 0.5 mm).
///
/// # Errors
/// Fewer than 10 lines, a zero direction, or too little angular spread
/// (the lines nearly parallel: the point along them is not determined).
pub fn trocar_point(lines: &[Line], floor: f64) -> Result<PointFit> {
    if lines.len() < 10 {
        return Err(Error::Registration(format!(
            "{} samples: at least 10 are needed (pivot the instrument through the incision while recording)",
            lines.len()
        )));
    }
    let mut unit = Vec::with_capacity(lines.len());
    for (i, (p, d)) in lines.iter().enumerate() {
        let n = d.norm();
        if !(n > 0.0 && n.is_finite() && p.iter().all(|x| x.is_finite())) {
            return Err(Error::Registration(format!(
                "sample {}: the direction or position is zero or not a number",
                i + 1
            )));
        }
        unit.push((*p, d / n));
    }
    let mean: Vector3<f64> = unit
        .iter()
        .map(|(_, d)| *d)
        .sum::<Vector3<f64>>()
        .normalize();
    let spread = unit
        .iter()
        .map(|(_, d)| d.dot(&mean).clamp(-1.0, 1.0).acos().to_degrees())
        .fold(0.0, f64::max);
    // Least median of squares over pairs of lines.
    let mut rng = Lcg(0x5eed);
    let mut best: Option<(f64, Vector3<f64>)> = None;
    for _ in 0..300 {
        let (i, j) = (rng.below(unit.len()), rng.below(unit.len()));
        if i == j {
            continue;
        }
        let mut keep = vec![false; unit.len()];
        keep[i] = true;
        keep[j] = true;
        let Some(x) = solve_lines(&unit, &keep) else {
            continue;
        };
        let m = median(line_residuals(&unit, &x));
        if best.as_ref().is_none_or(|(b, _)| m < *b) {
            best = Some((m, x));
        }
    }
    let start = best
        .map(|b| b.1)
        .or_else(|| solve_lines(&unit, &vec![true; unit.len()]));
    let Some(start) = start else {
        return Err(spread_error(spread));
    };
    let Refined {
        model: x,
        keep,
        rms,
    } = refine(
        start,
        floor,
        |keep| solve_lines(&unit, keep),
        |x| line_residuals(&unit, x),
        || spread_error(spread),
    )?;
    // Conditioning: the smallest eigenvalue of the mean projector is about
    // sin² of the lines' spread; below sin²(3°) the depth is not known.
    let kept: Vec<Line> = unit
        .iter()
        .zip(&keep)
        .filter(|(_, k)| **k)
        .map(|(l, _)| *l)
        .collect();
    #[allow(clippy::cast_precision_loss, reason = "sample counts")]
    let a = kept.iter().map(|(_, d)| projector(d)).sum::<Matrix3<f64>>() / kept.len() as f64;
    let min_eig = a.symmetric_eigenvalues().min();
    if min_eig < 3f64.to_radians().sin().powi(2) {
        return Err(spread_error(spread));
    }
    Ok(PointFit {
        point: x,
        rms,
        samples: lines.len(),
        rejected: lines.len() - kept.len(),
        spread_deg: spread,
    })
}

fn spread_error(spread: f64) -> Error {
    Error::Registration(format!(
        "too little angular spread ({spread:.1}° at most from the mean direction): pivot the instrument further, at least ±10° in two directions"
    ))
}

/// Pivot calibration: poses of a tracked pointer whose tip rests in a
/// divot. Returns the tip in the pointer's frame and the pivot point in
/// the tracker's (both as a [`PointFit`]: `point` is the pivot).
///
/// # Errors
/// Fewer than 10 poses, or rotations too alike to determine the tip.
pub fn pivot(poses: &[Pose], floor: f64) -> Result<(Vector3<f64>, PointFit)> {
    if poses.len() < 10 {
        return Err(Error::Registration(format!(
            "{} poses: at least 10 are needed",
            poses.len()
        )));
    }
    let solve = |keep: &[bool]| -> Option<Vector6<f64>> {
        let mut ata = Matrix6::zeros();
        let mut atb = Vector6::zeros();
        for ((r, t), k) in poses.iter().zip(keep) {
            if !*k {
                continue;
            }
            let mut a = SMatrix::<f64, 3, 6>::zeros();
            a.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
            a.fixed_view_mut::<3, 3>(0, 3)
                .copy_from(&(-Matrix3::identity()));
            ata += a.transpose() * a;
            atb += a.transpose() * (-t);
        }
        ata.try_inverse().map(|inv| inv * atb)
    };
    let residuals = |s: &Vector6<f64>| -> Vec<f64> {
        let (tip, piv) = (
            s.fixed_rows::<3>(0).into_owned(),
            s.fixed_rows::<3>(3).into_owned(),
        );
        poses
            .iter()
            .map(|(r, t)| (r * tip + t - piv).norm())
            .collect()
    };
    let mut rng = Lcg(0x9e3779b9);
    let mut best: Option<(f64, Vector6<f64>)> = None;
    for _ in 0..300 {
        let mut keep = vec![false; poses.len()];
        for _ in 0..3 {
            keep[rng.below(poses.len())] = true;
        }
        if keep.iter().filter(|k| **k).count() < 3 {
            continue;
        }
        if let Some(s) = solve(&keep) {
            let m = median(residuals(&s));
            if best.as_ref().is_none_or(|(b, _)| m < *b) {
                best = Some((m, s));
            }
        }
    }
    let bad = || {
        Error::Registration("the poses' rotations are too alike to find the tip: tilt the pointer about its tip in two directions".into())
    };
    let start = best.map(|b| b.1).ok_or_else(bad)?;
    let Refined {
        model: s,
        keep,
        rms,
    } = refine(start, floor, solve, residuals, bad)?;
    let kept = keep.iter().filter(|k| **k).count();
    Ok((
        s.fixed_rows::<3>(0).into_owned(),
        PointFit {
            point: s.fixed_rows::<3>(3).into_owned(),
            rms,
            samples: poses.len(),
            rejected: poses.len() - kept,
            spread_deg: 0.0,
        },
    ))
}

/// A rigid transform `b = R a + t` fitted to paired points, with its RMS
/// residual (the inputs' units) and the pairs rejected.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidFit {
    /// R.
    pub rotation: Matrix3<f64>,
    /// t.
    pub translation: Vector3<f64>,
    /// RMS of |R a + t − b| over the inliers.
    pub rms: f64,
    /// Pairs given.
    pub samples: usize,
    /// Pairs rejected as outliers.
    pub rejected: usize,
}

fn kabsch(a: &[Vector3<f64>], b: &[Vector3<f64>], keep: &[bool]) -> Option<Pose> {
    let n = keep.iter().filter(|k| **k).count();
    if n < 3 {
        return None;
    }
    #[allow(clippy::cast_precision_loss, reason = "sample counts")]
    let nf = n as f64;
    let pick = |v: &[Vector3<f64>]| -> Vector3<f64> {
        v.iter()
            .zip(keep)
            .filter(|(_, k)| **k)
            .map(|(x, _)| *x)
            .sum::<Vector3<f64>>()
            / nf
    };
    let (ca, cb) = (pick(a), pick(b));
    let mut h = Matrix3::zeros();
    for ((x, y), k) in a.iter().zip(b).zip(keep) {
        if *k {
            h += (x - ca) * (y - cb).transpose();
        }
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let s = svd.singular_values;
    if s[1] < 1e-12 * s[0].max(1e-300) {
        return None; // collinear points: the rotation about their line is free
    }
    let d = (vt.transpose() * u.transpose()).determinant().signum();
    let fix = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d));
    let r = vt.transpose() * fix * u.transpose();
    Some((r, cb - r * ca))
}

/// The rigid transform from `a` (e.g. tracker) to `b` (e.g. robot base)
/// frames from paired points.
///
/// # Errors
/// Fewer than 6 pairs, lengths that differ, or points on one line.
pub fn rigid(a: &[Vector3<f64>], b: &[Vector3<f64>], floor: f64) -> Result<RigidFit> {
    if a.len() != b.len() {
        return Err(Error::Registration(format!(
            "{} points paired with {}",
            a.len(),
            b.len()
        )));
    }
    if a.len() < 6 {
        return Err(Error::Registration(format!(
            "{} pairs: at least 6 are needed (move the robot to poses spread over its workspace)",
            a.len()
        )));
    }
    let residuals = |(r, t): &Pose| -> Vec<f64> {
        a.iter()
            .zip(b)
            .map(|(x, y)| (r * x + t - y).norm())
            .collect()
    };
    let mut rng = Lcg(0xc0ffee);
    let mut best: Option<(f64, Pose)> = None;
    for _ in 0..300 {
        let mut keep = vec![false; a.len()];
        for _ in 0..3 {
            keep[rng.below(a.len())] = true;
        }
        if let Some(p) = kabsch(a, b, &keep) {
            let m = median(residuals(&p));
            if best.as_ref().is_none_or(|(bm, _)| m < *bm) {
                best = Some((m, p));
            }
        }
    }
    let bad = || {
        Error::Registration("the points lie on one line: the rotation about it is not determined; use poses spread in all three directions".into())
    };
    let start = best.map(|x| x.1).ok_or_else(bad)?;
    let Refined {
        model: p,
        keep,
        rms,
    } = refine(start, floor, |keep| kabsch(a, b, keep), residuals, bad)?;
    let kept = keep.iter().filter(|k| **k).count();
    Ok(RigidFit {
        rotation: p.0,
        translation: p.1,
        rms,
        samples: a.len(),
        rejected: a.len() - kept,
    })
}

/// The 4×4 row-major matrix of a rigid transform.
#[must_use]
pub fn row_major(r: &Matrix3<f64>, t: &Vector3<f64>) -> [f64; 16] {
    let mut m = [0.0; 16];
    for i in 0..3 {
        for j in 0..3 {
            m[4 * i + j] = r[(i, j)];
        }
        m[4 * i + 3] = t[i];
    }
    m[15] = 1.0;
    m
}

#[cfg(test)]
#[path = "register_tests.rs"]
mod tests;
