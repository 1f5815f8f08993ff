//! `trocar bench`: the simulated endoscope — a frame's render time — and
//! the 100 Hz wall-clock workspace with and without the camera and the
//! live Foxglove server, timed by its tracker (the camera must not slow
//! the loop: its frames are dropped instead).

use std::path::Path;

use trocar_dq::{Quaternion, UnitDualQuaternion};
use trocar_kinematics::{Tool, ToolKind};
use trocar_runtime::Workspace;
use trocar_scene::abdomen::Abdomen;
use trocar_scene::camera::{Intrinsics, camera_on_shaft};
use trocar_scene::render::{Frame, render_with};

use crate::bench::{Figure, measure};
use crate::bench_loops::LoopFigures;

/// Render times of one frame of the default abdomen from the port.
pub(crate) fn render_figures(batches: usize) -> Vec<Figure> {
    let rcm = UnitDualQuaternion::from_rotation(Quaternion::from_axis_angle(
        [1.0, 0.0, 0.0],
        std::f64::consts::PI,
    ));
    let mut tool = Tool::new(ToolKind::Endoscope);
    tool.tip = 0.0;
    let abdomen = Abdomen::default();
    let texture = abdomen.texture(&rcm);
    let solids = abdomen.solids(&rcm);
    let camera = rcm * camera_on_shaft(&tool);
    let mut frame = Frame::default();
    let mut out = Vec::new();
    for (w, h, threads) in [(640, 480, 1), (640, 480, 2), (320, 240, 1)] {
        let k = Intrinsics::from_fov(w, h, tool.fov);
        out.push(measure(
            &format!("endoscope frame {w}×{h}, render on {threads} thread(s)"),
            batches,
            1,
            || render_with(&solids, Some(&texture), &camera, &k, &mut frame, threads),
        ));
    }
    let k = Intrinsics::from_fov(640, 480, tool.fov);
    render_with(&solids, Some(&texture), &camera, &k, &mut frame, 1);
    out.push(measure(
        "endoscope frame 640×480, JPEG encoding (q 85)",
        batches,
        1,
        || {
            let mut jpeg = Vec::with_capacity(64 * 1024);
            let _ = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 85).encode(
                &frame.rgb,
                frame.width,
                frame.height,
                image::ColorType::Rgb8,
            );
        },
    ));
    out
}

/// The 100 Hz wall-clock workspace for `seconds`, as shipped or with the
/// endoscope (640×480 at 30 Hz, one render thread) and the live server.
pub(crate) fn camera_loop(seconds: f64, with_camera: bool) -> Result<LoopFigures, String> {
    let file = Path::new("workspaces/lwa3-camera-live.toml");
    let mut text = std::fs::read_to_string(file).map_err(|e| format!("{}: {e}", file.display()))?;
    if with_camera {
        text = text.replace(
            "frames_from = \"in0\"",
            "frames_from = \"in0\"\nlive = \"127.0.0.1:0\"",
        );
        text.push_str(
            "\n[[instances]]\nname = \"endoscope\"\nplugin = \"sensor-endoscope\"\nrobot = \"camera_arm\"\n\
             [instances.config]\nthreads = 1\n\n[[bindings]]\nfrom = \"camera_arm_driver/joint_state\"\n\
             to = \"endoscope/joint_state\"\n[[bindings]]\nfrom = \"endoscope/image\"\nto = \"logger/in14\"\n",
        );
    }
    let ws_file = file.with_file_name(format!(".bench-camera-{}.toml", std::process::id()));
    std::fs::write(&ws_file, &text).map_err(|e| e.to_string())?;
    let result = run_loop(&ws_file, seconds, with_camera);
    // Kept until the run ends: the logger attaches the workspace file.
    let _ = std::fs::remove_file(&ws_file);
    result
}

fn run_loop(ws_file: &Path, seconds: f64, with_camera: bool) -> Result<LoopFigures, String> {
    let ws = Workspace::load(ws_file).map_err(|p| p.to_string())?;
    crate::bench_loops::timed_run(
        ws,
        seconds,
        "trocar/lwa3-camera-live/tracker/metrics",
        if with_camera {
            "live workspace + endoscope 640×480 at 30 Hz + live Foxglove server"
        } else {
            "live workspace (5 plugins, MCAP + CSV logging)"
        },
    )
}
