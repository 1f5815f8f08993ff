//! `sensor-endoscope`: the simulated endoscope's image. From the camera
//! arm's joint state (in `joint_state`) it renders, at its own rate, what a
//! camera at the tip of the shaft sees (trocar-scene's ray caster, on a
//! thread of its own): the synthetic abdomen placed at the trocar (the
//! effector's place at the first joint state, as the tracker takes it), the
//! §3.5 task's targets and obstacle, and the shafts and jaws of the
//! instruments whose joint states arrive on `tool0`…`tool3` (their robots
//! named by `instruments`, in that order). Out `image` (Image: JPEG or
//! RGB8, with the intrinsics and the frame `<robot>/camera`), out
//! `metrics` (frames, frames dropped, render time).
//!
//! The optics (0° or 30°) and the field of view come from the robot
//! file's `[tool]` (an endoscope), or `optics` / `fov` here. On the
//! simulated clock every due frame is rendered and the loop waits for it
//! (the log is complete and identical run after run); on the wall clock
//! the loop never waits: a frame due while the previous one is still being
//! rendered is dropped and counted (`frames_dropped`), and a frame is
//! published at the first cycle after it is ready, stamped with the time
//! of the pose it shows. Rendering uses every core on the simulated clock
//! (the loop waits anyway) and one on the wall clock (`threads`).

use serde::Deserialize;
use trocar_dq::UnitDualQuaternion;
use trocar_kinematics::{SerialChain, Tool, ToolKind};
use trocar_plugin_api::config::{RobotConfig, RunConfig, parse};
use trocar_plugin_api::msg::{Image, JointState, Message, Metrics};
use trocar_plugin_api::{Context, Plugin, export_plugin};
use trocar_scene::abdomen::{Abdomen, instrument};
use trocar_scene::body::{Dims, Part, in_room, robot_body};
use trocar_scene::camera::{Intrinsics, camera_on_shaft};
use trocar_scene::render::Solid;

mod worker;
use worker::{Format, Job, Worker};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    run: RunConfig,
    robot: Option<RobotConfig>,
    width: Option<u32>,
    height: Option<u32>,
    rate_hz: Option<f64>,
    format: Option<String>,
    quality: Option<u8>,
    /// Degrees.
    fov: Option<f64>,
    /// Degrees.
    optics: Option<f64>,
    #[serde(default)]
    instruments: Vec<String>,
    floor_depth: Option<f64>,
    /// x, y, z of each target, one after the other.
    targets: Option<Vec<f64>>,
    target_radius: Option<f64>,
    obstacle: Option<[f64; 3]>,
    obstacle_radius: Option<f64>,
    threads: Option<usize>,
}

/// The most instruments shown (ports `tool0`…`tool3`).
const TOOLS: usize = 4;

/// An instrument in view.
#[derive(Debug)]
struct Shown {
    chain: SerialChain,
    parts: Vec<Part>,
    port: u32,
}

/// The simulated endoscope.
#[derive(Debug)]
pub struct Endoscope {
    chain: SerialChain,
    tool: Tool,
    abdomen: Abdomen,
    scene: Option<(UnitDualQuaternion, Vec<Solid>)>,
    instruments: Vec<Shown>,
    k: Intrinsics,
    format: Format,
    frame_id: String,
    period_ns: u64,
    next_due_ns: u64,
    wait: bool,
    threads: usize,
    worker: Option<Worker>,
    frames: u64,
    dropped: u64,
    render_ms: f64,
}

fn positive(name: &str, v: Option<f64>, default: f64, unit: &str) -> Result<f64, String> {
    match v {
        None => Ok(default),
        Some(x) if x.is_finite() && x > 0.0 => Ok(x),
        Some(x) => Err(format!("{name} = {x}: give a positive number ({unit})")),
    }
}

impl Plugin for Endoscope {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        let robot = RobotConfig::required(c.robot, "sensor-endoscope")?;
        let chain = trocar_plugin_support::load_chain(&robot)?;
        let mut tool = trocar_kinematics::load_tool(&robot.model)
            .map_err(|e| e.to_string())?
            .filter(|t| t.kind == ToolKind::Endoscope)
            .ok_or_else(|| {
                format!(
                    "robot `{}` holds no endoscope: give its robot file a [tool] with kind = \"endoscope\" (docs/robot-files.md#tool)",
                    robot.name
                )
            })?;
        if let Some(f) = c.fov {
            if !(f.is_finite() && f > 0.0 && f < 170.0) {
                return Err(format!(
                    "fov = {f}: a field of view is between 0 and 170 degrees"
                ));
            }
            tool.fov = f.to_radians();
        }
        if let Some(o) = c.optics {
            if !(o.is_finite() && (0.0..90.0).contains(&o)) {
                return Err(format!(
                    "optics = {o}: an optics angle is 0 to 90 degrees (0 or 30 on most laparoscopes)"
                ));
            }
            tool.optics = o.to_radians();
        }
        let (width, height) = (c.width.unwrap_or(640), c.height.unwrap_or(480));
        for (name, v) in [("width", width), ("height", height)] {
            if !(16..=4096).contains(&v) {
                return Err(format!("{name} = {v}: an image side is 16 to 4096 px"));
            }
        }
        let format = match (c.format.as_deref(), c.quality) {
            (None | Some("jpeg"), q) => {
                let q = q.unwrap_or(85);
                if !(1..=100).contains(&q) {
                    return Err(format!("quality = {q}: JPEG quality is 1 to 100"));
                }
                Format::Jpeg(q)
            }
            (Some("rgb8"), None) => {
                if u64::from(width) * u64::from(height) * 3 > 1 << 20 {
                    return Err(format!(
                        "format = \"rgb8\" at {width}×{height} is over the 1 MiB message limit: use \"jpeg\" or a smaller image"
                    ));
                }
                Format::Rgb8
            }
            (Some("rgb8"), Some(_)) => {
                return Err("quality is for format = \"jpeg\"".into());
            }
            (Some(other), _) => {
                return Err(format!(
                    "format = \"{other}\": the image is \"jpeg\" (the default) or \"rgb8\""
                ));
            }
        };
        let rate = positive("rate_hz", c.rate_hz, 30.0, "frames per second")?;
        if c.instruments.len() > TOOLS {
            return Err(format!(
                "instruments: at most {TOOLS} (ports tool0…tool3), {} given",
                c.instruments.len()
            ));
        }
        let mut instruments = Vec::new();
        for (i, name) in c.instruments.iter().enumerate() {
            let r = c.run.robots.get(name).ok_or_else(|| {
                let known: Vec<&str> = c.run.robots.keys().map(String::as_str).collect();
                format!(
                    "instruments: no robot `{name}` (the workspace has {})",
                    known.join(", ")
                )
            })?;
            let ch = trocar_plugin_support::load_chain(r)?;
            let t = trocar_kinematics::load_tool(&r.model).map_err(|e| e.to_string())?;
            let parts = robot_body(&ch, t.as_ref(), &Dims::default());
            instruments.push(Shown {
                chain: ch,
                parts,
                port: ports::tool0.index() + u32::try_from(i).unwrap_or(0),
            });
        }
        let mut abdomen = Abdomen::default();
        abdomen.floor_depth = positive("floor_depth", c.floor_depth, abdomen.floor_depth, "m")?;
        if let Some(t) = c.targets {
            if t.len() % 3 != 0 || t.iter().any(|v| !v.is_finite()) {
                return Err(format!(
                    "targets: {} numbers; give x, y, z (m, trocar frame) of each target one after the other, e.g. [0.0, 0.0, 0.07, 0.01, -0.02, 0.075]",
                    t.len()
                ));
            }
            abdomen.targets = t.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
        }
        abdomen.target_radius =
            positive("target_radius", c.target_radius, abdomen.target_radius, "m")?;
        if let Some(o) = c.obstacle {
            let r = positive("obstacle_radius", c.obstacle_radius, 0.008, "m")?;
            abdomen.obstacle = Some((o, r));
        }
        // The simulated clock waits for each frame: every core helps. On the
        // wall clock one render thread, so that the loop keeps a core.
        let threads = match c.threads {
            Some(t) if (1..=16).contains(&t) => t,
            Some(t) => return Err(format!("threads = {t}: 1 to 16 render threads")),
            None if c.run.simulated() => {
                std::thread::available_parallelism().map_or(1, usize::from)
            }
            None => 1,
        };
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            reason = "a positive rate"
        )]
        let period_ns = (1e9 / rate).round().max(1.0) as u64;
        Ok(Self {
            k: Intrinsics::from_fov(width, height, tool.fov),
            frame_id: format!("{}/camera", robot.name),
            chain,
            tool,
            abdomen,
            scene: None,
            instruments,
            format,
            period_ns,
            next_due_ns: 0,
            wait: c.run.simulated(),
            threads,
            worker: None,
            frames: 0,
            dropped: 0,
            render_ms: 0.0,
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        // A frame finished since the last cycle (the wall clock).
        if !self.wait {
            self.publish(ctx, false)?;
        }
        let Some(state) = ctx.read(ports::joint_state)?.latest() else {
            return self.metrics(ctx);
        };
        let effector = self.chain.fkm(&state.position).map_err(|e| e.to_string())?;
        if self.scene.is_none() {
            let solids = self.abdomen.solids(&effector);
            // The texture is painted on the render thread (some 100 ms):
            // never in the loop.
            self.worker = Some(Worker::start(
                self.k,
                (self.abdomen.clone(), effector),
                self.format,
                self.frame_id.clone(),
                self.threads,
            )?);
            self.scene = Some((effector, solids));
            self.next_due_ns = state.time_ns;
        }
        if state.time_ns < self.next_due_ns {
            return self.metrics(ctx);
        }
        // The next frame is one period on; frames whose time has passed
        // without a cycle (a loop slower than the camera) are not due.
        self.next_due_ns += self.period_ns;
        if self.next_due_ns <= state.time_ns {
            let behind = (state.time_ns - self.next_due_ns) / self.period_ns + 1;
            self.next_due_ns += behind * self.period_ns;
        }
        let mut solids = self.scene.as_ref().map(|s| s.1.clone()).unwrap_or_default();
        for s in &self.instruments {
            let Some((bytes, _)) = ctx.read_bytes(s.port)? else {
                continue;
            };
            let js = JointState::decode(bytes).map_err(|e| {
                format!(
                    "tool{}: {e} (bind an instrument's joint state here)",
                    s.port - ports::tool0.index()
                )
            })?;
            if let (Ok(links), Ok(eff)) =
                (s.chain.link_frames(&js.position), s.chain.fkm(&js.position))
            {
                let base = s.chain.base();
                let posed: Vec<_> = s
                    .parts
                    .iter()
                    .map(|p| (*p, in_room(p, &base, &links, &eff, &eff)))
                    .collect();
                solids.extend(instrument(&posed));
            }
        }
        let job = Job {
            time_ns: state.time_ns,
            camera: effector * camera_on_shaft(&self.tool),
            solids,
        };
        let submitted = self.worker.as_ref().is_some_and(|w| w.submit(job));
        if !submitted {
            self.dropped += 1;
        }
        if self.wait {
            self.publish(ctx, true)?;
        }
        self.metrics(ctx)
    }
}

impl Endoscope {
    fn publish(&mut self, ctx: &Context<'_>, wait: bool) -> Result<(), String> {
        let Some(done) = self.worker.as_ref().and_then(|w| w.take(wait)) else {
            return Ok(());
        };
        let (image, ms) = done?;
        self.frames += 1;
        self.render_ms = ms;
        ctx.write(ports::image, &image)
    }

    fn metrics(&self, ctx: &Context<'_>) -> Result<(), String> {
        #[allow(clippy::cast_precision_loss, reason = "counts")]
        let mut values = vec![
            ("frames".to_string(), self.frames as f64),
            ("frames_dropped".to_string(), self.dropped as f64),
        ];
        // A wall-clock time: on the simulated clock it would make two
        // identical runs' logs differ.
        if !self.wait {
            values.push(("render_ms".to_string(), self.render_ms));
        }
        ctx.write(
            ports::metrics,
            &Metrics {
                time_ns: ctx.now_ns(),
                values,
            },
        )
    }
}

export_plugin! {
    plugin: Endoscope,
    name: "sensor-endoscope",
    kind: Sink,
    ports: [
        input joint_state: JointState,
        // Any: optional (a room without instruments binds none); each
        // must carry a JointState.
        input tool0: Any, input tool1: Any, input tool2: Any, input tool3: Any,
        output image: Image,
        output metrics: Metrics,
    ],
    config: [
        width: int = 640, "image width", unit "px";
        height: int = 480, "image height", unit "px";
        rate_hz: float = 30.0, "frames per second", unit "Hz";
        format: string = "jpeg", "\"jpeg\" or \"rgb8\" (rgb8 up to 1 MiB a frame: 640×480 fits)";
        quality: int, "JPEG quality, 1 to 100 (default 85)";
        fov: float, "horizontal field of view (default: the robot file's [tool] fov, else 70)", unit "deg";
        optics: float, "viewing angle from the shaft (default: the robot file's [tool] optics, else 0)", unit "deg";
        instruments: strings, "the robots whose joint states arrive on tool0…tool3, in order";
        floor_depth: float = 0.12, "tissue floor below the trocar, along the shaft at the start", unit "m";
        targets: floats, "target sphere centres in the trocar frame, x, y, z of each one after the other (default: the §3.5 square, 0.07 m deep)", unit "m";
        target_radius: float = 0.004, "target radius", unit "m";
        obstacle: floats, "obstacle centre in the trocar frame [x, y, z] (default: between targets 2 and 3)";
        obstacle_radius: float = 0.008, "obstacle radius", unit "m";
        threads: int, "render threads (default: every core on the simulated clock, 1 on the wall clock)";
    ],
}
