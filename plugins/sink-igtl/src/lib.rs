//! `sink-igtl`: a robot's effector pose (the endoscope or the instrument
//! tip) sent to a navigation system over OpenIGTLink as TRANSFORM messages
//! (millimetres), so 3D Slicer shows it moving.
//!
//! Configuration: the instance's `robot`; `connect` (`host:port` of a
//! server, e.g. 3D Slicer's OpenIGTLinkIF connector in server mode) or
//! `listen` (`host:port`: trocar is the server, clients connect);
//! `device` (default: the robot's name, at most 20 bytes); `queue`
//! (default 64 messages). Each fresh joint state's forward kinematics, in
//! the room's frame, is queued for a background thread that sends it; the
//! step never waits for the network, and a full queue drops the pose
//! (counted). Metrics on `status`: `sent`, `dropped`, `connected`.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde::Deserialize;
use trocar_igtl::{Connection, Content, Limits, Message, Server};
use trocar_kinematics::SerialChain;
use trocar_plugin_api::config::{RobotConfig, RunConfig, parse};
use trocar_plugin_api::msg::{JointState, Metrics};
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

/// The plugin.
#[derive(Debug)]
pub struct IgtlSink {
    chain: SerialChain,
    device: String,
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
        if device.is_empty() || device.len() > 20 {
            return Err(format!(
                "device = {device:?}: an OpenIGTLink device name has 1 to 20 bytes"
            ));
        }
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
            device,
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
            #[allow(clippy::cast_precision_loss, reason = "ns to s")]
            let msg = Message::new(
                &self.device,
                js.time_ns as f64 * 1e-9,
                Content::Transform(m),
            );
            if let Some(tx) = &self.tx
                && let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = tx.try_send(msg)
            {
                self.dropped += 1;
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
                ],
            },
        )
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
    ports: [input joint_state: JointState, output status: Metrics],
    config: [
        connect: string, "host:port of a navigation system's OpenIGTLink server (3D Slicer)";
        listen: string, "host:port to serve on instead (clients connect)";
        device: string, "the TRANSFORM's device name (default: the robot's name)";
        queue: int = 64, "poses queued for the network; a full queue drops (counted)";
    ],
}
