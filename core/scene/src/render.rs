//! A CPU renderer for the simulated endoscope: one ray per pixel, cast
//! against analytic solids (spheres, capsules, the abdominal floor), shaded
//! by a light at the camera (an endoscope carries its light at the tip:
//! the image darkens with depth as a real one does), with a procedural
//! tissue texture. Why a ray caster of our own rather than a rasteriser or
//! a rendering crate: the scene is a few dozen analytic solids, for which a
//! ray caster is exact — a sphere's silhouette is the true perspective
//! ellipse, with no tessellation error, which the image tests rely on to
//! 1 px — and small (this file); the well-kept Rust renderers (wgpu, bevy,
//! three-d) need a GPU or a windowing stack this project does not have, and
//! the CPU rasterisers on crates.io would need our solids tessellated
//! first. A 640×480 frame costs some 10–30 ms on one core (`trocar bench`
//! measures it), off the control thread.

use trocar_dq::UnitDualQuaternion;

use crate::camera::Intrinsics;
use crate::geometry::{axpy, dot, hit_capsule, hit_cylinder, hit_sphere, sub, unit};
use crate::texture::tissue;
pub use crate::texture::{TexFrame, Texture};

/// What a solid is made of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Material {
    /// Moist tissue: a procedural texture of reds, fat and vessels.
    Tissue,
    /// A task target (green).
    Target,
    /// An obstacle (blue).
    Obstacle,
    /// Steel: an instrument's shaft.
    Steel,
    /// Black: an instrument's jaws.
    Black,
    /// A plain colour, sRGB, with its opacity (255: opaque; a translucent
    /// solid shows the nearest opaque one behind it through it).
    Paint {
        /// Red, green, blue.
        rgb: [u8; 3],
        /// Opacity.
        alpha: u8,
    },
}

/// An analytic solid in the room's coordinates, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Solid {
    /// A sphere.
    Sphere {
        /// Centre.
        center: [f64; 3],
        /// Radius.
        radius: f64,
        /// Material.
        material: Material,
    },
    /// A capsule: the points within `radius` of the segment `a`–`b`.
    Capsule {
        /// One end of the axis.
        a: [f64; 3],
        /// The other end.
        b: [f64; 3],
        /// Radius.
        radius: f64,
        /// Material.
        material: Material,
    },
    /// A solid cylinder with flat ends: the points within `radius` of the
    /// axis between `a` and `b`.
    Cylinder {
        /// One end of the axis.
        a: [f64; 3],
        /// The other end.
        b: [f64; 3],
        /// Radius.
        radius: f64,
        /// Material.
        material: Material,
    },
    /// The half-space behind a plane (the abdominal floor): the points `p`
    /// with `normal · p ≥ offset`, seen from where `normal · p < offset`.
    Floor {
        /// Unit normal, pointing away from the camera's side.
        normal: [f64; 3],
        /// `normal · p` on the plane.
        offset: f64,
    },
}

/// A rendered frame: RGB8 rows, top first, and for each pixel the index
/// of the solid it shows (`u16::MAX`: none).
#[derive(Debug, Clone, Default)]
pub struct Frame {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// Pixels.
    pub rgb: Vec<u8>,
    /// Solid per pixel.
    pub ids: Vec<u16>,
}

impl Solid {
    /// The entry distance along the unit ray, if it hits beyond `near`.
    #[must_use]
    pub fn hit(&self, o: [f64; 3], d: [f64; 3], near: f64) -> Option<f64> {
        match *self {
            Self::Sphere { center, radius, .. } => hit_sphere(o, d, center, radius, near),
            Self::Capsule { a, b, radius, .. } => hit_capsule(o, d, a, b, radius, near),
            Self::Cylinder { a, b, radius, .. } => hit_cylinder(o, d, a, b, radius, near),
            Self::Floor { normal, offset } => {
                let dn = dot(d, normal);
                (dn > 1e-12)
                    .then(|| (offset - dot(o, normal)) / dn)
                    .filter(|t| *t > near)
            }
        }
    }

    /// The outward normal at a surface point `p`.
    fn normal(&self, p: [f64; 3]) -> [f64; 3] {
        match *self {
            Self::Sphere { center, .. } => unit(sub(p, center)),
            Self::Capsule { a, b, .. } => {
                let ba = sub(b, a);
                let len2 = dot(ba, ba).max(1e-18);
                let s = (dot(sub(p, a), ba) / len2).clamp(0.0, 1.0);
                unit(sub(p, axpy(a, s, ba)))
            }
            Self::Cylinder { a, b, radius, .. } => {
                let ba = sub(b, a);
                let len2 = dot(ba, ba).max(1e-18);
                let s = dot(sub(p, a), ba) / len2;
                let r = sub(p, axpy(a, s.clamp(0.0, 1.0), ba));
                // On an end disc (within its radius of the axis, at an end).
                let len = len2.sqrt();
                let eps = 1e-9 * len.max(radius);
                if s * len <= eps && dot(r, r) < radius * radius * (1.0 - 1e-6) {
                    unit([-ba[0], -ba[1], -ba[2]])
                } else if (1.0 - s) * len <= eps && dot(r, r) < radius * radius * (1.0 - 1e-6) {
                    unit(ba)
                } else {
                    unit(sub(p, axpy(a, s, ba)))
                }
            }
            Self::Floor { normal, .. } => [-normal[0], -normal[1], -normal[2]],
        }
    }

    /// The solid in other coordinates: `to` takes room points to them.
    #[must_use]
    pub fn moved(&self, to: &UnitDualQuaternion) -> Self {
        match *self {
            Self::Sphere {
                center,
                radius,
                material,
            } => Self::Sphere {
                center: to.transform_point(center),
                radius,
                material,
            },
            Self::Capsule {
                a,
                b,
                radius,
                material,
            } => Self::Capsule {
                a: to.transform_point(a),
                b: to.transform_point(b),
                radius,
                material,
            },
            Self::Cylinder {
                a,
                b,
                radius,
                material,
            } => Self::Cylinder {
                a: to.transform_point(a),
                b: to.transform_point(b),
                radius,
                material,
            },
            Self::Floor { normal, offset } => {
                // A point of the plane, moved, fixes the new offset.
                let p = to.transform_point([
                    normal[0] * offset,
                    normal[1] * offset,
                    normal[2] * offset,
                ]);
                let normal = to.rotation().rotate(normal);
                Self::Floor {
                    normal,
                    offset: dot(normal, p),
                }
            }
        }
    }

    fn material(&self) -> Material {
        match *self {
            Self::Sphere { material, .. }
            | Self::Capsule { material, .. }
            | Self::Cylinder { material, .. } => material,
            Self::Floor { .. } => Material::Tissue,
        }
    }
}

fn albedo(m: Material, p: [f64; 3]) -> ([f64; 3], f64, i32) {
    // (colour, specular strength, shininess)
    match m {
        Material::Tissue => (tissue(p), 0.35, 40),
        Material::Target => ([0.15, 0.80, 0.25], 0.5, 60),
        Material::Obstacle => ([0.15, 0.35, 0.90], 0.5, 60),
        Material::Steel => ([0.62, 0.64, 0.68], 0.9, 80),
        Material::Black => ([0.05, 0.05, 0.06], 0.6, 60),
        Material::Paint { rgb, .. } => {
            // sRGB to linear light (the output is gamma-encoded again).
            let lin = |c: u8| (f64::from(c) / 255.0).powf(2.2);
            ([lin(rgb[0]), lin(rgb[1]), lin(rgb[2])], 0.15, 30)
        }
    }
}

/// How a frame is lit: a light at the camera, whose strength falls with
/// the square of the distance beyond `distance` (1 there, at most 2.5),
/// over an `ambient` floor; pixels that show nothing are `background`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Where the light's strength is 1, m.
    pub distance: f64,
    /// The light every surface gets, in linear units of its colour.
    pub ambient: f64,
    /// The colour of empty pixels.
    pub background: [u8; 3],
}

impl Lighting {
    /// An endoscope's: its light at the tip, strong at 8 cm, dark beyond;
    /// black where nothing is.
    pub const ENDOSCOPE: Self = Self {
        distance: LIGHT_DISTANCE,
        ambient: 0.02,
        background: [0, 0, 0],
    };

    /// A view of the room from `distance` away: lit evenly as far as the
    /// scene reaches, over a pale grey.
    #[must_use]
    pub fn room(distance: f64) -> Self {
        Self {
            distance,
            ambient: 0.15,
            background: [236, 238, 241],
        }
    }
}

/// The light's strength: 1 at this distance from the tip, falling with its
/// square (clamped near the lens).
const LIGHT_DISTANCE: f64 = 0.08;

/// Linear light to gamma 2.2, by a table of 4096 steps (a `powf` per
/// channel was a third of a frame's time).
struct Gamma([u8; 4096]);

impl Gamma {
    fn new() -> Self {
        let mut t = [0u8; 4096];
        for (i, b) in t.iter_mut().enumerate() {
            #[allow(clippy::cast_precision_loss, reason = "i < 4096")]
            let v = i as f64 / 4095.0;
            #[allow(
                clippy::cast_possible_truncation,
                clippy::cast_sign_loss,
                reason = "0…255"
            )]
            let x = (v.powf(1.0 / 2.2) * 255.0).round() as u8;
            *b = x;
        }
        Self(t)
    }

    fn byte(&self, v: f64) -> u8 {
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            reason = "0…4095"
        )]
        let i = (v.clamp(0.0, 1.0) * 4095.0 + 0.5) as usize;
        self.0[i.min(4095)]
    }
}

/// A conservative image box `[u0, v0, u1, v1]` (px) outside which `s`
/// cannot show: the projected corners of the cubes around its spheres; the
/// whole plane for the floor or a solid that reaches behind the camera.
fn screen_box(s: &Solid, camera: &UnitDualQuaternion, k: &Intrinsics) -> [f64; 4] {
    const ALL: [f64; 4] = [
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::INFINITY,
    ];
    let balls: Vec<([f64; 3], f64)> = match *s {
        Solid::Sphere { center, radius, .. } => vec![(center, radius)],
        Solid::Capsule { a, b, radius, .. } | Solid::Cylinder { a, b, radius, .. } => {
            vec![(a, radius), (b, radius)]
        }
        Solid::Floor { .. } => return ALL,
    };
    let to_cam = camera.inverse();
    let mut bx = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for (c, r) in balls {
        let c = to_cam.transform_point(c);
        // A margin of a pixel's worth for rounding.
        let r = r * 1.01 + 1e-6;
        for corner in 0..8 {
            let p = [
                c[0] + if corner & 1 == 0 { -r } else { r },
                c[1] + if corner & 2 == 0 { -r } else { r },
                c[2] + if corner & 4 == 0 { -r } else { r },
            ];
            let Some([u, v]) = k.project(p).filter(|_| p[2] > 1e-6) else {
                return ALL;
            };
            bx = [bx[0].min(u), bx[1].min(v), bx[2].max(u), bx[3].max(v)];
        }
    }
    [bx[0] - 1.0, bx[1] - 1.0, bx[2] + 1.0, bx[3] + 1.0]
}

/// Renders `solids` from a camera at `camera` (its pose in the room; x
/// right, y down, z forward) with intrinsics `k`, into `frame`, reusing its
/// buffers; tissue takes its colours from `tex` (else computed per pixel,
/// slowly). Nothing nearer than 1 mm to the lens is seen. Bands of rows go
/// to `threads` threads (1: this one only).
pub fn render(
    solids: &[Solid],
    tex: Option<&Texture>,
    camera: &UnitDualQuaternion,
    k: &Intrinsics,
    frame: &mut Frame,
) {
    render_with(solids, tex, camera, k, frame, 1);
}

/// What every pixel of one frame shares: the solids in camera
/// coordinates and their image boxes.
struct Prepared<'a> {
    local: Vec<Solid>,
    sphere_q: Vec<f64>,
    boxes: Vec<[f64; 4]>,
    tex: Option<(&'a Texture, TexFrame)>,
    camera: UnitDualQuaternion,
    gamma: Gamma,
    light: Lighting,
    /// Whether any solid is translucent (else the second look is skipped).
    translucent: bool,
}

/// [`render`] on `threads` threads.
pub fn render_with(
    solids: &[Solid],
    tex: Option<&Texture>,
    camera: &UnitDualQuaternion,
    k: &Intrinsics,
    frame: &mut Frame,
    threads: usize,
) {
    render_lit(solids, tex, camera, k, frame, threads, &Lighting::ENDOSCOPE);
}

/// [`render_with`] under other `light` (e.g. [`Lighting::room`]).
pub fn render_lit(
    solids: &[Solid],
    tex: Option<&Texture>,
    camera: &UnitDualQuaternion,
    k: &Intrinsics,
    frame: &mut Frame,
    threads: usize,
    light: &Lighting,
) {
    let (w, h) = (k.width as usize, k.height as usize);
    frame.width = k.width;
    frame.height = k.height;
    frame.rgb.resize(w * h * 3, 0);
    frame.ids.resize(w * h, u16::MAX);
    // Everything in camera coordinates: rays start at 0 and need no
    // rotation; a sphere's test is then a few products.
    let inv = camera.inverse();
    let local: Vec<Solid> = solids.iter().map(|s| s.moved(&inv)).collect();
    let p = Prepared {
        sphere_q: local
            .iter()
            .map(|s| match *s {
                Solid::Sphere { center, radius, .. } => dot(center, center) - radius * radius,
                _ => 0.0,
            })
            .collect(),
        local,
        boxes: solids.iter().map(|s| screen_box(s, camera, k)).collect(),
        tex: tex.map(|t| (t, t.seen_from(&inv))),
        camera: *camera,
        gamma: Gamma::new(),
        light: *light,
        translucent: solids
            .iter()
            .any(|s| matches!(s.material(), Material::Paint { alpha, .. } if alpha < 255)),
    };
    let threads = threads.clamp(1, 16).min(h.max(1));
    let band = h.div_ceil(threads);
    if threads == 1 {
        rows(&p, k, 0, &mut frame.rgb, &mut frame.ids);
        return;
    }
    std::thread::scope(|scope| {
        for (i, (rgb, ids)) in frame
            .rgb
            .chunks_mut(band * w * 3)
            .zip(frame.ids.chunks_mut(band * w))
            .enumerate()
        {
            let p = &p;
            scope.spawn(move || rows(p, k, i * band, rgb, ids));
        }
    });
}

/// The nearest solid the unit ray `d` (from the lens) enters beyond
/// `near`, other than `skip`, at the image point (`fu`, `fv`).
fn nearest(
    p: &Prepared<'_>,
    d: [f64; 3],
    fu: f64,
    fv: f64,
    near: f64,
    skip: usize,
) -> Option<(f64, usize)> {
    let mut best: Option<(f64, usize)> = None;
    for (i, s) in p.local.iter().enumerate() {
        let b = p.boxes[i];
        if i == skip || fu < b[0] || fu > b[2] || fv < b[1] || fv > b[3] {
            continue;
        }
        let t = match *s {
            Solid::Sphere { center, .. } => {
                // |t d − c|² = r²: t² − 2 t (c·d) + q = 0.
                let cd = dot(center, d);
                let disc = cd * cd - p.sphere_q[i];
                if disc < 0.0 {
                    continue;
                }
                let r = disc.sqrt();
                if cd - r > near {
                    cd - r
                } else if cd + r > near {
                    cd + r
                } else {
                    continue;
                }
            }
            _ => match s.hit([0.0; 3], d, near) {
                Some(t) => t,
                None => continue,
            },
        };
        if best.is_none_or(|(b, _)| t < b) {
            best = Some((t, i));
        }
    }
    best
}

/// The linear colour of solid `i` where the ray `d` enters it at `t`.
fn shade(p: &Prepared<'_>, i: usize, t: f64, d: [f64; 3]) -> [f64; 3] {
    let s = &p.local[i];
    let hit = [t * d[0], t * d[1], t * d[2]];
    let nrm = s.normal(hit);
    let (c, ks, shine) = match (s.material(), &p.tex) {
        (Material::Tissue, Some((tx, f))) => (tx.at(hit, f), 0.35, 40),
        // Without a texture, tissue is computed in the room's frame.
        (m, _) => albedo(m, p.camera.transform_point(hit)),
    };
    // The light is at the lens: l = v = −d, so n·l = n·h (a surface seen
    // from inside, e.g. a cylinder's far wall, is lit as seen).
    let cos = dot(nrm, d).abs();
    let fall = (p.light.distance / t.max(0.02)).powi(2).min(2.5);
    let spec = ks * cos.powi(shine) * fall;
    let a = p.light.ambient;
    [0, 1, 2].map(|k| a * c[k] + c[k] * cos * fall + spec)
}

/// Renders the rows from `v0` into `rgb` and `ids` (as many rows as they
/// hold).
fn rows(p: &Prepared<'_>, k: &Intrinsics, v0: usize, rgb: &mut [u8], ids: &mut [u16]) {
    let w = k.width as usize;
    let near = 1e-3;
    let (mut u, mut v) = (0usize, v0);
    for (n, id_out) in ids.iter_mut().enumerate() {
        if n > 0 {
            u += 1;
            if u == w {
                u = 0;
                v += 1;
            }
        }
        #[allow(
            clippy::cast_possible_truncation,
            reason = "image sides are at most 8192"
        )]
        let d = unit(k.ray(u as u32, v as u32));
        #[allow(clippy::cast_precision_loss, reason = "image sides are small")]
        let (fu, fv) = (u as f64 + 0.5, v as f64 + 0.5);
        let px = &mut rgb[n * 3..n * 3 + 3];
        let Some((t, i)) = nearest(p, d, fu, fv, near, usize::MAX) else {
            px.copy_from_slice(&p.light.background);
            *id_out = u16::MAX;
            continue;
        };
        let mut c = shade(p, i, t, d);
        if p.translucent
            && let Material::Paint { alpha, .. } = p.local[i].material()
            && alpha < 255
        {
            // One look through: the nearest other solid behind it.
            let a = f64::from(alpha) / 255.0;
            let behind = nearest(p, d, fu, fv, t + 1e-6, i).map_or_else(
                || p.light.background.map(|b| (f64::from(b) / 255.0).powf(2.2)),
                |(t2, j)| shade(p, j, t2, d),
            );
            c = [0, 1, 2].map(|k| a * c[k] + (1.0 - a) * behind[k]);
        }
        px.copy_from_slice(&c.map(|x| p.gamma.byte(x)));
        *id_out = u16::try_from(i).unwrap_or(u16::MAX - 1);
    }
}
