//! `trocar report`'s picture of the 3D view (`room.png`): the log's
//! `/scene` placed by its `/tf`, as Foxglove's 3D panel shows them, at the
//! run's first scene and at its end, side by side, from one camera (drawn
//! by trocar-scene's ray caster, from the messages themselves).

use std::path::Path;

use serde_json::Value;
use trocar_scene::render::Solid;
use trocar_scene::room::{Room, View, picture};

use crate::Result;
use crate::contact_sheet::save_captioned;
use crate::report::Log;

/// The room at time `t` (s): every `/tf` and `/scene` message up to it.
fn room_at(tf: &[(f64, Value)], scene: &[(f64, Value)], t: f64) -> Room {
    let mut room = Room::new();
    for (_, m) in tf.iter().take_while(|(s, _)| *s <= t) {
        room.transforms(m);
    }
    for (_, m) in scene.iter().take_while(|(s, _)| *s <= t) {
        room.scene(m);
    }
    room
}

/// Writes `room.png`-style pictures of `log`'s 3D scene to `file`;
/// `Ok(false)` when the log has no scene (no `/tf` or no `/scene`) or
/// nothing of it can be placed.
///
/// # Errors
/// When the PNG cannot be written.
pub fn write_room(log: &Log, file: &Path) -> Result<bool> {
    let (Some(tf), Some(scene)) = (log.topics.get("/tf"), log.topics.get("/scene")) else {
        return Ok(false);
    };
    let (Some((t0, _)), Some((t1, _))) = (scene.first(), tf.last()) else {
        return Ok(false);
    };
    let start = room_at(tf, scene, *t0);
    let end = room_at(tf, scene, *t1);
    let (a, b) = (start.solids(), end.solids());
    if a.is_empty() && b.is_empty() {
        return Ok(false);
    }
    let fit: Vec<Solid> = a.iter().chain(&b).copied().collect();
    let view = View::default();
    let threads = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let frames = [
        (*t0, picture(&a, &fit, &view, threads), start.drawn()),
        (*t1, picture(&b, &fit, &view, threads), end.drawn()),
    ];
    let (tw, th) = (view.width, view.height);
    let (w, h) = (2 * tw, th + 30);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    for (i, (_, f, _)) in frames.iter().enumerate() {
        let x0 = i as u32 * tw;
        for y in 0..th {
            let s = (y * tw * 3) as usize;
            let d = (((30 + y) * w + x0) * 3) as usize;
            buf[d..d + (tw * 3) as usize].copy_from_slice(&f.rgb[s..s + (tw * 3) as usize]);
        }
    }
    let captions: Vec<(String, (i32, i32), u32)> = frames
        .iter()
        .enumerate()
        .map(|(i, (t, _, n))| {
            let what = if i == 0 { "first scene" } else { "end" };
            (
                format!("/scene + /tf at t = {t:.2} s ({what}): {n} entities"),
                (i as i32 * tw as i32 + 8, 8),
                16,
            )
        })
        .collect();
    save_captioned(file, &mut buf, (w, h), &captions)?;
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;
    use trocar_dq::UnitDualQuaternion;
    use trocar_scene::body::{Dims, Frame, robot_body};

    /// A `foxglove.FrameTransforms` of `chain` at `q`, as the logger
    /// writes it: base in world, each link a child of the one before.
    fn tf(chain: &trocar_kinematics::SerialChain, q: &[f64]) -> Value {
        let json = |parent: &str, child: &str, x: &UnitDualQuaternion| {
            let (t, r) = (x.translation(), x.rotation());
            serde_json::json!({"parent_frame_id": parent, "child_frame_id": child,
                "translation": {"x": t[0], "y": t[1], "z": t[2]},
                "rotation": {"x": r.x, "y": r.y, "z": r.z, "w": r.w}})
        };
        let links = chain.link_frames(q).unwrap();
        let mut out = vec![json("world", &Frame::Base.id("r"), &chain.base())];
        let mut parent = (Frame::Base.id("r"), chain.base());
        for (i, x) in links.iter().enumerate() {
            let name = Frame::Link(i + 1).id("r");
            out.push(json(&parent.0, &name, &(parent.1.inverse() * *x)));
            parent = (name, *x);
        }
        serde_json::json!({ "transforms": out })
    }

    fn pixels(png: &Path) -> image::RgbImage {
        image::open(png).unwrap().to_rgb8()
    }

    #[test]
    fn the_room_shows_the_arm_where_its_frames_put_it_at_the_start_and_the_end() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../workspaces/robots");
        let chain = trocar_kinematics::load_robot_file(&root.join("schunk-lwa3.toml")).unwrap();
        let parts = robot_body(&chain, None, &Dims::default());
        let n = chain.dof();
        let q0 = vec![0.0; n];
        let mut q1 = vec![0.0; n];
        q1[0] = 1.2;
        q1[1] = 0.8;
        let mut log = Log::default();
        log.topics.insert(
            "/scene".into(),
            vec![(
                0.0,
                serde_json::from_str(&trocar_scene::foxglove::body_update("r", &parts, &[], 0))
                    .unwrap(),
            )],
        );
        log.topics.insert(
            "/tf".into(),
            vec![(0.0, tf(&chain, &q0)), (2.0, tf(&chain, &q1))],
        );
        let dir = std::env::temp_dir().join(format!("trocar-room-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let png = dir.join("room.png");
        assert!(write_room(&log, &png).unwrap());
        let img = pixels(&png);
        let half = img.width() / 2;
        // The joint housings' blue, in both panels.
        let blue = |x0: u32| {
            (30..img.height())
                .flat_map(|y| (x0..x0 + half).map(move |x| (x, y)))
                .filter(|&(x, y)| {
                    let p = img.get_pixel(x, y).0;
                    i32::from(p[2]) > i32::from(p[0]) + 50
                })
                .count()
        };
        let (b0, b1) = (blue(0), blue(half));
        assert!(b0 > 2000 && b1 > 2000, "{b0} {b1}");
        // The arm moved between the panels: many pixels differ.
        let differ = (30..img.height())
            .flat_map(|y| (0..half).map(move |x| (x, y)))
            .filter(|&(x, y)| img.get_pixel(x, y) != img.get_pixel(x + half, y))
            .count();
        assert!(differ > 5000, "{differ}");
        // No scene: no picture.
        log.topics.remove("/scene");
        assert!(!write_room(&log, &png).unwrap());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
