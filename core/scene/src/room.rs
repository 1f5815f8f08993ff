//! The room as a log's 3D scene shows it: the solids of its
//! `foxglove.SceneUpdate` messages (cylinders and spheres, each in its
//! entity's frame), placed by its `foxglove.FrameTransforms`, drawn from
//! outside by the ray caster — the picture of the 3D view `trocar report`
//! puts next to its plots. It reads the messages as Foxglove does (JSON),
//! so it shows what the log holds, not what trocar meant to write.

use std::collections::BTreeMap;

use serde_json::Value;
use trocar_dq::{Quaternion, UnitDualQuaternion};

use crate::body::z_to;
use crate::camera::Intrinsics;
use crate::render::{Frame, Lighting, Material, Solid, render_lit};

/// The frame tree and the scene entities seen so far (later messages
/// replace earlier ones, as in Foxglove).
#[derive(Debug, Default, Clone)]
pub struct Room {
    /// Child frame → (parent frame, pose in the parent).
    frames: BTreeMap<String, (String, UnitDualQuaternion)>,
    /// Entity id → (frame, its solids in that frame).
    entities: BTreeMap<String, (String, Vec<Solid>)>,
}

fn num(v: &Value, k: &str) -> f64 {
    v.get(k).and_then(Value::as_f64).unwrap_or(0.0)
}

fn pose_of(translation: &Value, rotation: &Value) -> Option<UnitDualQuaternion> {
    let q = Quaternion::new(
        num(rotation, "w"),
        num(rotation, "x"),
        num(rotation, "y"),
        num(rotation, "z"),
    )
    .try_normalize()?;
    let t = [
        num(translation, "x"),
        num(translation, "y"),
        num(translation, "z"),
    ];
    Some(UnitDualQuaternion::from_rotation_translation(q, t))
}

/// A colour's sRGB bytes and opacity.
fn paint(c: Option<&Value>) -> Material {
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        reason = "clamped to 0…255"
    )]
    let byte = |k: &str| (c.map_or(0.7, |c| num(c, k)).clamp(0.0, 1.0) * 255.0).round() as u8;
    Material::Paint {
        rgb: [byte("r"), byte("g"), byte("b")],
        alpha: c.map_or(255, |_| byte("a")),
    }
}

impl Room {
    /// An empty room.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes in a `foxglove.FrameTransforms` message.
    pub fn transforms(&mut self, m: &Value) {
        for t in m
            .get("transforms")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            let (Some(parent), Some(child)) = (
                t.get("parent_frame_id").and_then(Value::as_str),
                t.get("child_frame_id").and_then(Value::as_str),
            ) else {
                continue;
            };
            let (Some(tr), Some(rot)) = (t.get("translation"), t.get("rotation")) else {
                continue;
            };
            if let Some(p) = pose_of(tr, rot) {
                self.frames
                    .insert(child.to_string(), (parent.to_string(), p));
            }
        }
    }

    /// Takes in a `foxglove.SceneUpdate` message: its deletions, then its
    /// entities' cylinders and spheres (other primitives are not drawn).
    pub fn scene(&mut self, m: &Value) {
        for d in m
            .get("deletions")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            match d.get("id").and_then(Value::as_str) {
                Some(id) if d.get("type").and_then(Value::as_u64) == Some(0) => {
                    self.entities.remove(id);
                }
                _ => self.entities.clear(),
            }
        }
        for e in m
            .get("entities")
            .and_then(Value::as_array)
            .into_iter()
            .flatten()
        {
            let (Some(id), Some(frame)) = (
                e.get("id").and_then(Value::as_str),
                e.get("frame_id").and_then(Value::as_str),
            ) else {
                continue;
            };
            let mut solids = Vec::new();
            let list = |k: &str| {
                e.get(k)
                    .and_then(Value::as_array)
                    .cloned()
                    .unwrap_or_default()
            };
            for c in list("cylinders") {
                let (Some(pose), Some(size)) = (c.get("pose"), c.get("size")) else {
                    continue;
                };
                let (Some(p), Some(o)) = (pose.get("position"), pose.get("orientation")) else {
                    continue;
                };
                let Some(x) = pose_of(p, o) else { continue };
                let half = num(size, "z") / 2.0;
                let radius = num(size, "x").max(num(size, "y")) / 2.0;
                if !(half > 0.0 && radius > 0.0) {
                    continue;
                }
                solids.push(Solid::Cylinder {
                    a: x.transform_point([0.0, 0.0, -half]),
                    b: x.transform_point([0.0, 0.0, half]),
                    radius,
                    material: paint(c.get("color")),
                });
            }
            for s in list("spheres") {
                let (Some(pose), Some(size)) = (s.get("pose"), s.get("size")) else {
                    continue;
                };
                let radius = num(size, "x").max(num(size, "y")).max(num(size, "z")) / 2.0;
                let Some(p) = pose.get("position") else {
                    continue;
                };
                if radius > 0.0 {
                    solids.push(Solid::Sphere {
                        center: [num(p, "x"), num(p, "y"), num(p, "z")],
                        radius,
                        material: paint(s.get("color")),
                    });
                }
            }
            self.entities
                .insert(id.to_string(), (frame.to_string(), solids));
        }
    }

    /// The pose of `frame` in `world` (the root of the tree), if its chain
    /// of parents reaches it.
    #[must_use]
    pub fn pose(&self, frame: &str) -> Option<UnitDualQuaternion> {
        let mut x = UnitDualQuaternion::IDENTITY;
        let mut f = frame;
        for _ in 0..256 {
            if f == "world" {
                return Some(x);
            }
            let (parent, p) = self.frames.get(f)?;
            x = *p * x;
            f = parent;
        }
        None
    }

    /// Every entity's solids in `world` (those whose frame is unknown are
    /// left out).
    #[must_use]
    pub fn solids(&self) -> Vec<Solid> {
        let mut out = Vec::new();
        for (frame, solids) in self.entities.values() {
            if let Some(x) = self.pose(frame) {
                out.extend(solids.iter().map(|s| s.moved(&x)));
            }
        }
        out
    }

    /// How many entities are drawn (their frame is known).
    #[must_use]
    pub fn drawn(&self) -> usize {
        self.entities
            .values()
            .filter(|(f, _)| self.pose(f).is_some())
            .count()
    }
}

/// A camera looking at `solids` from azimuth `az` and elevation `el`
/// (rad; z up) at their bounding box's centre, as near as lets all of them
/// fill about 90 % of a picture of horizontal field of view `fov` and
/// height/width `aspect`; its pose (x right, y down, z forward) and
/// distance to the centre.
#[must_use]
pub fn camera_around(
    solids: &[Solid],
    az: f64,
    el: f64,
    fov: f64,
    aspect: f64,
) -> (UnitDualQuaternion, f64) {
    // The solids as balls (a capsule or cylinder: one at each end).
    let mut balls: Vec<([f64; 3], f64)> = Vec::new();
    for s in solids {
        match *s {
            Solid::Sphere { center, radius, .. } => balls.push((center, radius)),
            Solid::Capsule { a, b, radius, .. } | Solid::Cylinder { a, b, radius, .. } => {
                balls.push((a, radius));
                balls.push((b, radius));
            }
            Solid::Floor { .. } => {}
        }
    }
    if balls.is_empty() {
        balls.push(([0.0; 3], 1.0));
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for (p, r) in &balls {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k] - r);
            hi[k] = hi[k].max(p[k] + r);
        }
    }
    let c = [0, 1, 2].map(|k| (lo[k] + hi[k]) / 2.0);
    let r = ((0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f64>()).sqrt() / 2.0;
    let back = [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()];
    let f = back.map(|v| -v);
    // z onto the view direction, then rolled so that x is level (right).
    let q0 = z_to(f);
    let x0 = q0.rotate([1.0, 0.0, 0.0]);
    let right = trocar_dq::cross(f, [0.0, 0.0, 1.0]);
    let n = right.iter().map(|v| v * v).sum::<f64>().sqrt();
    let q = if n > 1e-9 {
        let right = right.map(|v| v / n);
        let x = trocar_dq::cross(x0, right);
        let phi = (f[0] * x[0] + f[1] * x[1] + f[2] * x[2])
            .atan2(x0[0] * right[0] + x0[1] * right[1] + x0[2] * right[2]);
        Quaternion::from_axis_angle(f, phi) * q0
    } else {
        q0
    };
    let at = |c: [f64; 3], dist: f64| {
        let eye = [0, 1, 2].map(|k| c[k] + dist * back[k]);
        UnitDualQuaternion::from_rotation_translation(q, eye)
    };
    let (tx, ty) = ((fov / 2.0).tan(), (fov / 2.0).tan() * aspect);
    // From the bounding sphere's safe distance: re-aimed at the middle of
    // what it sees and brought closer until that fills 90 % of the
    // picture's width or height.
    let mut c = c;
    let mut dist = r.max(0.05) / (ty.min(tx)).atan().sin();
    for _ in 0..6 {
        let cam = at(c, dist);
        let to_cam = cam.inverse();
        let (mut u0, mut u1, mut v0, mut v1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for (p, rad) in &balls {
            let p = to_cam.transform_point(*p);
            let z = (p[2] - rad).max(1e-3);
            u0 = u0.min((p[0] - rad) / z);
            u1 = u1.max((p[0] + rad) / z);
            v0 = v0.min((p[1] - rad) / z);
            v1 = v1.max((p[1] + rad) / z);
        }
        let fill = ((u1 - u0) / (2.0 * tx)).max((v1 - v0) / (2.0 * ty));
        if !(fill.is_finite() && fill > 0.0) {
            break;
        }
        // Aim at the middle of the extents (at the centre's depth)…
        let shift = cam
            .rotation()
            .rotate([dist * (u0 + u1) / 2.0, dist * (v0 + v1) / 2.0, 0.0]);
        c = [0, 1, 2].map(|k| c[k] + shift[k]);
        // …and, as the image size goes as 1/distance, step towards 90 %,
        // never nearer than the bounding sphere allows.
        dist = (dist * fill / 0.9).max(r * 1.05);
    }
    (at(c, dist), dist)
}

/// Where the room is seen from: azimuth and elevation (rad, z up) and
/// the picture's size (px).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Azimuth of the eye about z, from x.
    pub az: f64,
    /// Elevation of the eye above the xy plane.
    pub el: f64,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
}

impl Default for View {
    /// From the front left, above: the arms and their trocars in view.
    fn default() -> Self {
        Self {
            az: -0.9,
            el: 0.45,
            width: 640,
            height: 480,
        }
    }
}

/// The room's picture: `solids` over a grey floor disc at z = 0 (or at
/// their lowest point when below it), seen as `view` says by a camera
/// placed so that all of `fit` is in the picture (pass the same `fit` for
/// pictures to compare), on `threads` threads.
#[must_use]
pub fn picture(solids: &[Solid], fit: &[Solid], view: &View, threads: usize) -> Frame {
    let fov: f64 = 0.7;
    let (w, h) = (view.width.max(1), view.height.max(1));
    let (camera, dist) = camera_around(fit, view.az, view.el, fov, f64::from(h) / f64::from(w));
    let mut all = solids.to_vec();
    let floor_z = fit
        .iter()
        .filter_map(|s| match *s {
            Solid::Sphere { center, radius, .. } => Some(center[2] - radius),
            Solid::Capsule { a, b, radius, .. } | Solid::Cylinder { a, b, radius, .. } => {
                Some(a[2].min(b[2]) - radius)
            }
            Solid::Floor { .. } => None,
        })
        .fold(0.0_f64, f64::min);
    all.push(Solid::Cylinder {
        a: [0.0, 0.0, floor_z - 0.01],
        b: [0.0, 0.0, floor_z],
        radius: dist * 8.0,
        material: Material::Paint {
            rgb: [200, 203, 208],
            alpha: 255,
        },
    });
    let k = Intrinsics::from_fov(w, h, fov);
    let mut frame = Frame::default();
    render_lit(
        &all,
        None,
        &camera,
        &k,
        &mut frame,
        threads,
        &Lighting::room(dist),
    );
    frame
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn an_entity_is_drawn_where_its_frames_put_it() {
        let mut room = Room::new();
        // world → a (1 m along x) → b (turned 90° about z, 0.5 m along a's x).
        room.transforms(&json!({"transforms": [
            {"parent_frame_id": "world", "child_frame_id": "a",
             "translation": {"x": 1.0, "y": 0.0, "z": 0.0},
             "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
            {"parent_frame_id": "a", "child_frame_id": "b",
             "translation": {"x": 0.5, "y": 0.0, "z": 0.0},
             "rotation": {"x": 0.0, "y": 0.0, "z": std::f64::consts::FRAC_1_SQRT_2, "w": std::f64::consts::FRAC_1_SQRT_2}}
        ]}));
        room.scene(&json!({"deletions": [], "entities": [
            {"id": "e", "frame_id": "b", "spheres": [
                {"pose": {"position": {"x": 0.2, "y": 0.0, "z": 0.0},
                          "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
                 "size": {"x": 0.1, "y": 0.1, "z": 0.1},
                 "color": {"r": 0.0, "g": 1.0, "b": 0.0, "a": 1.0}}],
             "cylinders": [
                {"pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                          "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
                 "size": {"x": 0.02, "y": 0.02, "z": 0.4}}]},
            {"id": "lost", "frame_id": "nowhere", "spheres": []}
        ]}));
        assert_eq!(room.drawn(), 1);
        let solids = room.solids();
        assert_eq!(solids.len(), 2);
        // b's x is world y: the sphere 0.2 along it from (1.5, 0, 0).
        let Solid::Sphere {
            center,
            radius,
            material,
        } = solids[1]
        else {
            panic!("{solids:?}");
        };
        for (k, want) in [1.5, 0.2, 0.0].into_iter().enumerate() {
            assert!((center[k] - want).abs() < 1e-12, "{center:?}");
        }
        assert!((radius - 0.05).abs() < 1e-12);
        assert_eq!(
            material,
            Material::Paint {
                rgb: [0, 255, 0],
                alpha: 255
            }
        );
        // The cylinder along b's z (world z), 0.4 long, centred on b.
        let Solid::Cylinder { a, b, radius, .. } = solids[0] else {
            panic!("{solids:?}");
        };
        assert!(
            (a[2] + 0.2).abs() < 1e-12 && (b[2] - 0.2).abs() < 1e-12,
            "{a:?} {b:?}"
        );
        assert!((radius - 0.01).abs() < 1e-12);
        // A deletion of every entity empties the room.
        room.scene(&json!({"deletions": [{"type": 1}], "entities": []}));
        assert!(room.solids().is_empty());
    }

    #[test]
    fn the_picture_shows_a_sphere_where_the_camera_projects_it() {
        let ball = Solid::Sphere {
            center: [0.3, -0.2, 0.5],
            radius: 0.1,
            material: Material::Paint {
                rgb: [255, 0, 0],
                alpha: 255,
            },
        };
        let view = View::default();
        let f = picture(&[ball], &[ball], &view, 1);
        // The camera looks at the fitted scene's centre: the ball's centre
        // is the middle of the picture, and red.
        let (w, h) = (view.width as usize, view.height as usize);
        let px = &f.rgb[((h / 2) * w + w / 2) * 3..][..3];
        assert!(
            px[0] > 150 && px[0] > px[1] + 80 && px[0] > px[2] + 80,
            "{px:?}"
        );
        assert_eq!(f.ids[(h / 2) * w + w / 2], 0);
        // A corner shows the floor or the background, not the ball.
        assert_ne!(f.ids[0], 0);
    }
}
