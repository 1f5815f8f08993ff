//! Renders the default abdomen from the start pose to a PPM file (a quick
//! look at the renderer): `cargo run --release -p trocar-scene --example
//! look -- OUT.ppm [OPTICS_DEG]`.
use trocar_dq::{Quaternion, UnitDualQuaternion};
use trocar_kinematics::{Tool, ToolKind};
use trocar_scene::abdomen::Abdomen;
use trocar_scene::camera::{Intrinsics, camera_on_shaft};
use trocar_scene::render::{Frame, render, render_with};

fn main() -> std::io::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let out = args.get(1).map_or("look.ppm", String::as_str);
    let mut tool = Tool::new(ToolKind::Endoscope);
    tool.optics = args
        .get(2)
        .and_then(|a| a.parse::<f64>().ok())
        .unwrap_or(0.0)
        .to_radians();
    let rcm = UnitDualQuaternion::from_rotation(Quaternion::from_axis_angle(
        [1.0, 0.0, 0.0],
        std::f64::consts::PI,
    ));
    let k = Intrinsics::from_fov(640, 480, tool.fov);
    let mut frame = Frame::default();
    let ab = Abdomen::default();
    let tex = ab.texture(&rcm);
    let solids = ab.solids(&rcm);
    let camera = rcm * camera_on_shaft(&tool);
    render(&solids, Some(&tex), &camera, &k, &mut frame);
    let t = std::time::Instant::now();
    for _ in 0..10 {
        render(&solids, Some(&tex), &camera, &k, &mut frame);
    }
    eprintln!(
        "640×480 in {:.1} ms (mean of 10)",
        t.elapsed().as_secs_f64() * 1e2
    );
    let t = std::time::Instant::now();
    for _ in 0..10 {
        render_with(&solids, Some(&tex), &camera, &k, &mut frame, 2);
    }
    eprintln!(
        "on 2 threads: {:.1} ms (mean of 10)",
        t.elapsed().as_secs_f64() * 1e2
    );
    let mut ppm = format!("P6 {} {} 255\n", frame.width, frame.height).into_bytes();
    ppm.extend_from_slice(&frame.rgb);
    std::fs::write(out, ppm)
}
