//! The simulated endoscope's image: a target sphere is where the pinhole
//! model says (its silhouette's centre within 1 px of the analytic
//! ellipse centre, its centre's projection inside it), and the commands
//! move the view as docs/experiments.md says: u_α down, u_β left, u_γ
//! clockwise, u_z in.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use trocar_dq::{Quaternion, UnitDualQuaternion};
use trocar_kinematics::{Tool, ToolKind};
use trocar_scene::abdomen::Abdomen;
use trocar_scene::camera::{Intrinsics, camera_on_shaft, sphere_image_center};
use trocar_scene::render::{Frame, Solid, render};

/// The RCM frame of the room: the trocar 0.5 m up, the shaft pointing
/// down into the patient (z = −room z), the camera's up (y) along room y.
fn rcm() -> UnitDualQuaternion {
    UnitDualQuaternion::from_rotation_translation(
        Quaternion::from_axis_angle([1.0, 0.0, 0.0], std::f64::consts::PI),
        [0.3, -0.1, 0.5],
    )
}

/// The command motion of thesis (3.1): x = x_rcm r_x(α) r_y(β) r_z(γ) t_z(z).
fn effector(a: f64, b: f64, g: f64, z: f64) -> UnitDualQuaternion {
    let r = Quaternion::from_axis_angle([1.0, 0.0, 0.0], a)
        * Quaternion::from_axis_angle([0.0, 1.0, 0.0], b)
        * Quaternion::from_axis_angle([0.0, 0.0, 1.0], g);
    rcm()
        * UnitDualQuaternion::from_rotation(r)
        * UnitDualQuaternion::from_translation([0.0, 0.0, z])
}

struct Shot {
    /// Centroid of the pixels showing solid `id`, px.
    centroid: [f64; 2],
    /// How many.
    pixels: usize,
    /// The analytic centre of its image, px.
    expected: [f64; 2],
    /// The projection of its centre.
    projected: [f64; 2],
    /// The target's solid index.
    id: usize,
    frame: Frame,
}

fn shoot(tool: &Tool, x: &UnitDualQuaternion, scene: &Abdomen, target: usize) -> Shot {
    let k = Intrinsics::from_fov(640, 480, tool.fov);
    let camera = *x * camera_on_shaft(tool);
    let solids = scene.solids(&rcm());
    let id = 4 + target; // floor, 3 bulges, then the targets
    let Solid::Sphere { center, radius, .. } = solids[id] else {
        panic!("solid {id} is not a target");
    };
    let mut frame = Frame::default();
    render(&solids, None, &camera, &k, &mut frame);
    let (mut su, mut sv, mut n) = (0.0, 0.0, 0usize);
    for (i, s) in frame.ids.iter().enumerate() {
        if usize::from(*s) == id {
            su += (i % 640) as f64 + 0.5;
            sv += (i / 640) as f64 + 0.5;
            n += 1;
        }
    }
    assert!(n > 20, "the target covers {n} px");
    let c = camera.inverse().transform_point(center);
    Shot {
        centroid: [su / n as f64, sv / n as f64],
        pixels: n,
        expected: sphere_image_center(&k, c, radius).unwrap(),
        projected: k.project(c).unwrap(),
        id,
        frame,
    }
}

fn check(s: &Shot, what: &str) {
    let e =
        ((s.centroid[0] - s.expected[0]).powi(2) + (s.centroid[1] - s.expected[1]).powi(2)).sqrt();
    println!(
        "{what}: target at ({:.2}, {:.2}) px, {} px, {e:.3} px from the model; centre projects to ({:.2}, {:.2})",
        s.centroid[0], s.centroid[1], s.pixels, s.projected[0], s.projected[1]
    );
    assert!(e < 1.0, "{what}: {e} px off");
    // The centre's projection shows the target too, and the target is
    // whole in the image (not cut by its border).
    let (u, v) = (s.projected[0] as usize, s.projected[1] as usize);
    assert_eq!(usize::from(s.frame.ids[v * 640 + u]), s.id, "{what}");
    for (i, id) in s.frame.ids.iter().enumerate() {
        let (u, v) = (i % 640, i / 640);
        if u == 0 || v == 0 || u == 639 || v == 479 {
            assert_ne!(
                usize::from(*id),
                s.id,
                "{what}: the target touches the border"
            );
        }
    }
}

/// The LWA3's endoscope: the lens at the effector (the trocar mark).
fn endoscope(optics_deg: f64) -> Tool {
    let mut t = Tool::new(ToolKind::Endoscope);
    t.tip = 0.0;
    t.optics = optics_deg.to_radians();
    t
}

#[test]
fn a_target_is_where_the_pinhole_model_puts_it() {
    let scene = Abdomen::default();
    for (optics, x, target, what) in [
        (
            0.0,
            effector(0.0, 0.0, 0.0, 0.0),
            0,
            "0° optics, at the start, target 1",
        ),
        (
            0.0,
            effector(0.1, 0.1, 0.3, 0.02),
            2,
            "0° optics, tilted and turned, target 3",
        ),
        (
            30.0,
            effector(-0.45, 0.05, 0.0, 0.0),
            1,
            "30° optics, target 2",
        ),
    ] {
        let s = shoot(&endoscope(optics), &x, &scene, target);
        check(&s, what);
        // A target is green (on average: its highlight may burn out white,
        // as on a real endoscope close up).
        let mut sum = [0u64; 3];
        for (i, id) in s.frame.ids.iter().enumerate() {
            if usize::from(*id) == s.id {
                for (c, total) in sum.iter_mut().enumerate() {
                    *total += u64::from(s.frame.rgb[i * 3 + c]);
                }
            }
        }
        let [r, g, b] = sum.map(|v| v / s.pixels as u64);
        assert!(g > r + 40 && g > b + 40, "{what}: mean rgb {r} {g} {b}");
    }
}

#[test]
fn the_commands_move_the_view_as_documented() {
    let scene = Abdomen::default();
    let tool = endoscope(0.0);
    let base = shoot(&tool, &effector(0.0, 0.0, 0.0, 0.0), &scene, 0);
    let [u0, v0] = base.centroid;
    // u_α > 0: the view tilts down, so what it sees moves up the image.
    let s = shoot(&tool, &effector(0.05, 0.0, 0.0, 0.0), &scene, 0);
    check(&s, "u_alpha = +0.05");
    assert!(s.centroid[1] < v0 - 10.0, "{:?} vs {v0}", s.centroid);
    // u_β > 0: the view pans left, so what it sees moves right.
    let s = shoot(&tool, &effector(0.0, 0.05, 0.0, 0.0), &scene, 0);
    check(&s, "u_beta = +0.05");
    assert!(s.centroid[0] > u0 + 10.0, "{:?} vs {u0}", s.centroid);
    // u_γ > 0: the camera turns clockwise, so the image turns
    // anticlockwise about its centre (seen on the screen, y down: the
    // angle atan2(v, u) decreases).
    let angle = |p: [f64; 2]| (p[1] - 240.0).atan2(p[0] - 320.0);
    let s = shoot(&tool, &effector(0.0, 0.0, 0.2, 0.0), &scene, 0);
    check(&s, "u_gamma = +0.2");
    let turned = angle(s.centroid) - angle(base.centroid);
    assert!((turned + 0.2).abs() < 0.01, "turned {turned} rad");
    // u_z > 0: in, deeper: the target grows.
    let s = shoot(&tool, &effector(0.0, 0.0, 0.0, 0.01), &scene, 0);
    check(&s, "u_z = +0.01");
    assert!(
        s.pixels as f64 > 1.2 * base.pixels as f64,
        "{} vs {}",
        s.pixels,
        base.pixels
    );
}
