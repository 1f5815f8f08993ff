//! `sink-igtl`: a robot's effector pose (the endoscope or the instrument
//! tip) sent to a navigation system over OpenIGTLink as TRANSFORM messages
//! (millimetres), so 3D Slicer shows it moving; the endoscope's image as
//! IMAGE, placed where the camera saw it; the supervisor's state as STATUS.
//!
//! Configuration: the instance's `robot`; `connect` (`host:port` of a
//! server, e.g. 3D Slicer's OpenIGTLinkIF connector in server mode) or
//! `listen` (`host:port`: trocar is the server, clients connect);
//! `device` (default: the robot's name, at most 20 bytes); `queue`
//! (default 64 messages). Each fresh joint state's forward kinematics, in
//! the room's frame, is queued for a background thread that sends it; the
//! step never waits for the network, and a full queue drops the message
//! (counted).
//!
//! Optional inputs (declared of any type, so that they may stay unbound;
//! a message of another type is refused and counted): `image` (bind the
//! `sensor-endoscope`'s `image`): each
//! frame (rgb8, or JPEG decoded) goes as an IMAGE of device `image_device`
//! (default: the device's first 14 bytes and `_image`), on a plane
//! `image_distance_mm` (50) in front of the camera, posed by the joint
//! state of the frame's time (see [`image`]); `safety` (bind
//! `supervisor/<robot>_state`): a STATUS of the device at each change of
//! state and once a second (so a navigation system that connects later
//! learns it; see [`status`]; a message that is not a Metrics with a
//! `state` is ignored). Metrics on `status`: `sent`, `dropped`,
//! `connected`, `images`, `images_refused`, `statuses`.

pub mod image;
pub mod status;

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde::Deserialize;
use trocar_dq::UnitDualQuaternion;
use trocar_igtl::{Connection, Content, Limits, Message, Server};
use trocar_kinematics::SerialChain;
use trocar_plugin_api::config::{RobotConfig, RunConfig, parse};
use trocar_plugin_api::msg::Message as _;
use trocar_plugin_api::msg::{Image, JointState, Metrics};
use trocar_plugin_api::{Context, Plugin, export_plugin};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    #[allow(
        dead_code,
        reason = "every plugin gets it; this one needs nothing of it"
    )]
    run: RunConfig,
    robot: Option<RobotConfig>,
    connect: Option<String>,
    listen: Option<String>,
    device: Option<String>,
    queue: Option<usize>,
    image_device: Option<String>,
    image_distance_mm: Option<f64>,
}

/// Where the sending thread sends.
#[derive(Debug, Clone)]
enum Peer {
    Connect(String),
    Listen(Arc<Server>),
}

#[derive(Debug, Default)]
struct Counters {
    sent: AtomicU64,
    connected: AtomicBool,
}

/// How many joint states are kept to pose a frame by its time.
const POSES_KEPT: usize = 64;

/// A STATUS goes at least this often, ns.
const STATUS_EVERY_NS: u64 = 1_000_000_000;

/// The plugin.
#[derive(Debug)]
pub struct IgtlSink {
    chain: SerialChain,
    robot: String,
    device: String,
    image_device: String,
    image_distance_m: f64,
    /// The camera on the effector (the endoscope's optics), if the robot
    /// holds one; else frames are placed at the effector.
    camera: UnitDualQuaternion,
    /// The effector at the last joint states, by their time.
    poses: VecDeque<(u64, UnitDualQuaternion)>,
    /// The last STATUS's state and when it went.
    last_status: Option<(u8, u64)>,
    images: u64,
    images_refused: u64,
    statuses: u64,
    tx: Option<SyncSender<Message>>,
    counters: Arc<Counters>,
    dropped: u64,
    stop: Arc<AtomicBool>,
    _thread: Mutex<Option<std::thread::JoinHandle<()>>>,
}

fn send_loop(peer: &Peer, rx: &Receiver<Message>, counters: &Counters, stop: &AtomicBool) {
    while !stop.load(Ordering::Relaxed) {
        let conn = match peer {
            Peer::Connect(addr) => {
                Connection::connect(addr, Duration::from_millis(500), Limits::default())
            }
            Peer::Listen(server) => server.accept(),
        };
        let Ok(mut c) = conn else {
            std::thread::sleep(Duration::from_millis(500));
            continue;
        };
        counters.connected.store(true, Ordering::Relaxed);
        loop {
            match rx.recv_timeout(Duration::from_millis(100)) {
                Ok(m) => {
                    if c.send(&m).is_err() {
                        break;
                    }
                    counters.sent.fetch_add(1, Ordering::Relaxed);
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                }
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return,
            }
        }
        counters.connected.store(false, Ordering::Relaxed);
    }
}

impl Plugin for IgtlSink {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        let robot = RobotConfig::required(c.robot, "sink-igtl")?;
        let chain = trocar_plugin_support::load_chain(&robot)?;
        let device = c
            .device
            .unwrap_or_else(|| robot.name.chars().take(20).collect());
        let image_device = c
            .image_device
            .unwrap_or_else(|| format!("{}_image", device.chars().take(14).collect::<String>()));
        for (key, d) in [("device", &device), ("image_device", &image_device)] {
            if d.is_empty() || d.len() > 20 {
                return Err(format!(
                    "{key} = {d:?}: an OpenIGTLink device name has 1 to 20 bytes"
                ));
            }
        }
        let image_distance_m = match c.image_distance_mm {
            None => 0.05,
            Some(d) if d.is_finite() && d > 0.0 => d / 1000.0,
            Some(d) => {
                return Err(format!(
                    "image_distance_mm = {d}: give a positive distance (mm)"
                ));
            }
        };
        let camera = trocar_kinematics::load_tool(&robot.model)
            .map_err(|e| e.to_string())?
            .filter(|t| t.kind == trocar_kinematics::ToolKind::Endoscope)
            .map_or(UnitDualQuaternion::IDENTITY, |t| {
                trocar_scene::camera::camera_on_shaft(&t)
            });
        let peer = match (c.connect, c.listen) {
            (Some(a), None) => Peer::Connect(a),
            (None, Some(a)) => Peer::Listen(Arc::new(
                Server::bind(&a, Limits::default()).map_err(|e| format!("listen = {a:?}: {e}"))?,
            )),
            _ => {
                return Err(
                    "give one of connect = \"host:port\" (a navigation system's server) or listen = \"host:port\""
                        .into(),
                );
            }
        };
        let queue = c.queue.unwrap_or(64);
        if queue == 0 {
            return Err("queue = 0: give at least 1".into());
        }
        let (tx, rx) = sync_channel(queue);
        let counters = Arc::new(Counters::default());
        let stop = Arc::new(AtomicBool::new(false));
        let (k, f) = (Arc::clone(&counters), Arc::clone(&stop));
        let thread = std::thread::Builder::new()
            .name("sink-igtl".into())
            .spawn(move || send_loop(&peer, &rx, &k, &f))
            .map_err(|e| format!("cannot start the sending thread: {e}"))?;
        Ok(Self {
            chain,
            robot: robot.name,
            device,
            image_device,
            image_distance_m,
            camera,
            poses: VecDeque::with_capacity(POSES_KEPT),
            last_status: None,
            images: 0,
            images_refused: 0,
            statuses: 0,
            tx: Some(tx),
            counters,
            dropped: 0,
            stop,
            _thread: Mutex::new(Some(thread)),
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        let now = ctx.now_ns();
        if let Some(js) = ctx.read(ports::joint_state)?.fresh() {
            let x = self.chain.fkm(&js.position).map_err(|e| e.to_string())?;
            if self.poses.len() == POSES_KEPT {
                self.poses.pop_front();
            }
            self.poses.push_back((js.time_ns, x));
            let h = x.to_homogeneous();
            #[allow(
                clippy::cast_possible_truncation,
                reason = "OpenIGTLink carries float32"
            )]
            let m: [[f32; 4]; 3] = std::array::from_fn(|i| {
                std::array::from_fn(|j| {
                    if j == 3 {
                        (h[(i, j)] * 1000.0) as f32
                    } else {
                        h[(i, j)] as f32
                    }
                })
            });
            let msg = Message::new(&self.device, seconds(js.time_ns), Content::Transform(m));
            self.queue(msg);
        }
        // Optional inputs are of any type (an unbound typed input is an
        // error of the workspace): what is not an Image or a Metrics is
        // refused and counted.
        if let Some((bytes, true)) = ctx.read_bytes(ports::image.index())? {
            match Image::decode(bytes) {
                Ok(im) => self.send_image(ctx, &im),
                Err(e) => self.refuse_image(ctx, &format!("not an Image: {e}")),
            }
        }
        let safety = match ctx.read_bytes(ports::safety.index())? {
            Some((bytes, true)) => Metrics::decode(bytes).ok(),
            _ => None,
        };
        if let Some(m) = safety
            && let Some((state, content)) = status::from_state(&self.robot, &m)
        {
            let due = match self.last_status {
                None => true,
                Some((s, at)) => s != state || now.saturating_sub(at) >= STATUS_EVERY_NS,
            };
            if due {
                self.last_status = Some((state, now));
                self.statuses += 1;
                self.queue(Message::new(&self.device, seconds(m.time_ns), content));
            }
        }
        #[allow(clippy::cast_precision_loss, reason = "counters")]
        ctx.write(
            ports::status,
            &Metrics {
                time_ns: now,
                values: vec![
                    (
                        "sent".into(),
                        self.counters.sent.load(Ordering::Relaxed) as f64,
                    ),
                    ("dropped".into(), self.dropped as f64),
                    (
                        "connected".into(),
                        f64::from(u8::from(self.counters.connected.load(Ordering::Relaxed))),
                    ),
                    ("images".into(), self.images as f64),
                    ("images_refused".into(), self.images_refused as f64),
                    ("statuses".into(), self.statuses as f64),
                ],
            },
        )
    }
}

#[allow(clippy::cast_precision_loss, reason = "ns to s")]
fn seconds(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

impl IgtlSink {
    /// Queues `msg` for the sending thread; a full queue drops it.
    fn queue(&mut self, msg: Message) {
        if let Some(tx) = &self.tx
            && let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = tx.try_send(msg)
        {
            self.dropped += 1;
        }
    }

    /// A frame as IMAGE, posed by the joint state of its time (the latest
    /// before it). A frame that cannot be sent is counted and said once.
    fn send_image(&mut self, ctx: &Context<'_>, im: &Image) {
        let Some(x) = self
            .poses
            .iter()
            .rev()
            .find(|(t, _)| *t <= im.time_ns)
            .or_else(|| self.poses.front())
            .map(|(_, x)| *x)
        else {
            self.images_refused += 1; // No joint state yet: nowhere to put it.
            return;
        };
        match image::to_igtl(im, &(x * self.camera), self.image_distance_m) {
            Ok(content) => {
                self.images += 1;
                let msg = Message::new(
                    &self.image_device,
                    seconds(im.time_ns),
                    Content::Image(content),
                );
                self.queue(msg);
            }
            Err(e) => self.refuse_image(ctx, &e),
        }
    }

    /// Counts a frame not sent, and says why the first time.
    fn refuse_image(&mut self, ctx: &Context<'_>, why: &str) {
        if self.images_refused == 0 {
            ctx.warn(&format!(
                "a frame not sent (counted in images_refused from now on): {why}"
            ));
        }
        self.images_refused += 1;
    }
}

impl Drop for IgtlSink {
    fn drop(&mut self) {
        // Let the thread send what is queued (up to its next timeout), then stop.
        self.tx = None;
        self.stop.store(true, Ordering::Relaxed);
    }
}

export_plugin! {
    plugin: IgtlSink,
    name: "sink-igtl",
    kind: Sink,
    ports: [
        input joint_state: JointState,
        input image: Any,
        input safety: Any,
        output status: Metrics,
    ],
    config: [
        connect: string, "host:port of a navigation system's OpenIGTLink server (3D Slicer)";
        listen: string, "host:port to serve on instead (clients connect)";
        device: string, "the TRANSFORM's device name (default: the robot's name)";
        queue: int = 64, "messages queued for the network; a full queue drops (counted)";
        image_device: string, "the IMAGE's device name (default: the device's first 14 bytes and _image)";
        image_distance_mm: float = 50.0, "the image plane's distance in front of the camera", unit "mm";
    ],
}
