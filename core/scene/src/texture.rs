//! The tissue's look: a procedural texture (value noise: reds and pinks,
//! patches of fat, vessels as an iso-line), painted once on the trocar's
//! plane and looked up bilinearly where a ray hits.

use trocar_dq::UnitDualQuaternion;

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Value noise on the integer lattice, smoothly interpolated: 0…1.
fn noise(p: [f64; 3]) -> f64 {
    fn hash(x: i64, y: i64, z: i64) -> f64 {
        let mut h = (x.wrapping_mul(73_856_093)
            ^ y.wrapping_mul(19_349_663)
            ^ z.wrapping_mul(83_492_791)) as u64;
        h ^= h >> 13;
        h = h.wrapping_mul(0x5bd1_e995);
        h ^= h >> 15;
        #[allow(clippy::cast_precision_loss, reason = "a 16-bit fraction")]
        let f = (h & 0xFFFF) as f64 / 65_535.0;
        f
    }
    // floor() without a libm call (it was 7 % of a frame).
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_precision_loss,
        reason = "lattice cells of a small scene"
    )]
    let fl = |v: f64| {
        let i = v as i64;
        if (i as f64) > v { i - 1 } else { i }
    };
    let (ix, iy, iz) = (fl(p[0]), fl(p[1]), fl(p[2]));
    #[allow(clippy::cast_precision_loss, reason = "as above")]
    let f = |v: f64| v - fl(v) as f64;
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (fx, fy, fz) = (s(f(p[0])), s(f(p[1])), s(f(p[2])));
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    let c = |dx, dy, dz| hash(ix + dx, iy + dy, iz + dz);
    lerp(
        lerp(
            lerp(c(0, 0, 0), c(1, 0, 0), fx),
            lerp(c(0, 1, 0), c(1, 1, 0), fx),
            fy,
        ),
        lerp(
            lerp(c(0, 0, 1), c(1, 0, 1), fx),
            lerp(c(0, 1, 1), c(1, 1, 1), fx),
            fy,
        ),
        fz,
    )
}

/// Tissue colour at a point (m): reds and pinks, patches of yellow fat,
/// dark vessels.
pub(crate) fn tissue(p: [f64; 3]) -> [f64; 3] {
    let q = |k: f64| [p[0] * k, p[1] * k, p[2] * k];
    let coarse = noise(q(40.0));
    let n = 0.5 * coarse + 0.3 * noise(q(130.0)) + 0.2 * noise(q(420.0));
    let mut c = [0.50 + 0.45 * n, 0.10 + 0.25 * n, 0.10 + 0.20 * n];
    let fat = noise(q(18.0));
    if fat > 0.68 {
        let w = ((fat - 0.68) / 0.1).min(1.0);
        c = [
            c[0] + (0.92 - c[0]) * w,
            c[1] + (0.74 - c[1]) * w,
            c[2] + (0.42 - c[2]) * w,
        ];
    }
    // Vessels: an iso-line of the coarse noise.
    let vessel = (coarse - 0.5).abs();
    if vessel < 0.02 {
        let w = 1.0 - vessel / 0.02;
        c = [
            c[0] * (1.0 - 0.5 * w),
            c[1] * (1.0 - 0.7 * w),
            c[2] * (1.0 - 0.6 * w),
        ];
    }
    c
}

/// The tissue's colours, painted once on a square of the trocar's plane
/// and looked up (bilinearly) where a ray hits: the procedural texture per
/// pixel cost most of a frame.
#[derive(Debug, Clone)]
pub struct Texture {
    frame: TexFrame,
    /// Texels per metre.
    scale: f64,
    side: usize,
    texels: Vec<[f32; 3]>,
}

/// Where a texture lies: its centre and its axes.
#[derive(Debug, Clone, Copy)]
pub struct TexFrame {
    origin: [f64; 3],
    ex: [f64; 3],
    ey: [f64; 3],
}

impl Texture {
    /// A `side`×`side` texture over the square of half-width `half` (m)
    /// about `frame`'s origin in its x–y plane (for the abdomen: the RCM
    /// frame; points are projected along its z).
    #[must_use]
    pub fn paint(frame: &UnitDualQuaternion, half: f64, side: usize) -> Self {
        let origin = frame.translation();
        let ex = frame.rotation().rotate([1.0, 0.0, 0.0]);
        let ey = frame.rotation().rotate([0.0, 1.0, 0.0]);
        let side = side.max(2);
        #[allow(clippy::cast_precision_loss, reason = "side is small")]
        let scale = side as f64 / (2.0 * half);
        let mut texels = Vec::with_capacity(side * side);
        for j in 0..side {
            for i in 0..side {
                #[allow(clippy::cast_precision_loss, reason = "side is small")]
                let (x, y) = (i as f64 / scale - half, j as f64 / scale - half);
                #[allow(clippy::cast_possible_truncation, reason = "colours")]
                let c = tissue([x, y, 0.0]).map(|v| v as f32);
                texels.push(c);
            }
        }
        Self {
            frame: TexFrame { origin, ex, ey },
            scale,
            side,
            texels,
        }
    }

    /// Its frame in other coordinates (`to` takes room points to them).
    #[must_use]
    pub fn seen_from(&self, to: &UnitDualQuaternion) -> TexFrame {
        let r = to.rotation();
        TexFrame {
            origin: to.transform_point(self.frame.origin),
            ex: r.rotate(self.frame.ex),
            ey: r.rotate(self.frame.ey),
        }
    }

    pub(crate) fn at(&self, p: [f64; 3], f: &TexFrame) -> [f64; 3] {
        let d = sub(p, f.origin);
        #[allow(clippy::cast_precision_loss, reason = "side is small")]
        let half = self.side as f64 / 2.0;
        let x = dot(d, f.ex) * self.scale + half;
        let y = dot(d, f.ey) * self.scale + half;
        #[allow(clippy::cast_precision_loss, reason = "side is small")]
        let max = (self.side - 2) as f64;
        let (x, y) = (x.clamp(0.0, max), y.clamp(0.0, max));
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            reason = "clamped"
        )]
        let (i, j) = (x as usize, y as usize);
        #[allow(clippy::cast_precision_loss, reason = "small")]
        let (fx, fy) = ((x - i as f64) as f32, (y - j as f64) as f32);
        let t = |i: usize, j: usize| self.texels[j * self.side + i];
        let (a, b, c, e) = (t(i, j), t(i + 1, j), t(i, j + 1), t(i + 1, j + 1));
        let mut out = [0.0; 3];
        for k in 0..3 {
            let top = a[k] + (b[k] - a[k]) * fx;
            let bottom = c[k] + (e[k] - c[k]) * fx;
            out[k] = f64::from(top + (bottom - top) * fy);
        }
        out
    }
}
