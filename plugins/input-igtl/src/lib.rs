//! `input-igtl`: a tracked tool's pose from an OpenIGTLink server (a
//! tracker through PLUS, 3D Slicer), published as a Pose every cycle a new
//! one has arrived, and Metrics saying how fresh it is.
//!
//! Configuration: `connect` (`host:port` of the server), `device` (the
//! tool's device name, e.g. `StylusToTracker`), `stale_after_s` (default
//! 0.2). A background thread connects (and reconnects every 0.5 s after a
//! failure), receives TRANSFORM and POSITION messages of the device
//! (millimetres, converted to metres) and keeps the latest; the step never
//! waits for the network. Malformed messages are refused and counted.
//! Metrics on `status`: `age_s` (since the latest pose arrived, wall
//! clock; −1 before the first), `stale` (1 when none arrived within `stale_after_s`),
//! `received`, `refused`, `connected`, and the tracker's own time of the
//! latest pose: `tracker_time_s` (the message's timestamp, s since the Unix
//! epoch; 0 when the sender stamps none, −1 before the first) and
//! `tracker_delay_s` (how long after that time it arrived, by this
//! machine's clock: the tracker's latency plus the network's, meaningful
//! when the clocks are synchronised, e.g. by PTP or NTP; −1 without a
//! timestamp). The Pose itself is stamped with the run's clock, as every
//! message on the bus is.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nalgebra::{Matrix3, UnitQuaternion};
use serde::Deserialize;
use trocar_dq::{Quaternion, UnitDualQuaternion};
use trocar_igtl::{Connection, Content, Limits};
use trocar_plugin_api::config::{RunConfig, parse};
use trocar_plugin_api::msg::{Metrics, PoseMsg};
use trocar_plugin_api::{Context, Plugin, export_plugin};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    #[allow(
        dead_code,
        reason = "every plugin gets it; this one needs nothing of it"
    )]
    run: RunConfig,
    connect: String,
    device: String,
    stale_after_s: Option<f64>,
}

/// What the receiving thread shares with the step.
#[derive(Debug, Default)]
struct Shared {
    /// The latest pose (vec8, metres), its arrival, and a sequence number.
    latest: Option<([f64; 8], Instant, u64)>,
    /// The latest pose's timestamp (s since the epoch, 0 for none) and the
    /// delay to its arrival, s (−1 without a timestamp).
    tracker: Option<(f64, f64)>,
    received: u64,
    refused: u64,
    connected: bool,
}

/// The plugin.
#[derive(Debug)]
pub struct IgtlInput {
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
    sent: u64,
    stale_after: Duration,
}

/// A pose (rotation, translation in mm) as a unit dual quaternion in metres.
fn vec8(r: &Matrix3<f64>, t_mm: [f64; 3]) -> [f64; 8] {
    let q = UnitQuaternion::from_matrix(r);
    let rot = Quaternion::new(q.w, q.i, q.j, q.k);
    let x = UnitDualQuaternion::from_rotation_translation(rot, t_mm.map(|v| v / 1000.0));
    let v = x.as_dual_quaternion().vec8();
    std::array::from_fn(|i| v[i])
}

fn receive_loop(addr: &str, device: &str, shared: &Mutex<Shared>, stop: &AtomicBool) {
    let mut seq = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let Ok(mut c) = Connection::connect(addr, Duration::from_millis(500), Limits::default())
        else {
            std::thread::sleep(Duration::from_millis(500));
            continue;
        };
        if let Ok(mut s) = shared.lock() {
            s.connected = true;
        }
        while !stop.load(Ordering::Relaxed) {
            match c.receive() {
                Ok(None) => {}
                Ok(Some(m)) if m.device == device => {
                    let v = match m.content {
                        Content::Transform(t) => {
                            let r = Matrix3::from_fn(|i, j| f64::from(t[i][j]));
                            vec8(&r, [0, 1, 2].map(|i| f64::from(t[i][3])))
                        }
                        Content::Position {
                            position,
                            quaternion: q,
                        } => {
                            let r = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                                f64::from(q[3]),
                                f64::from(q[0]),
                                f64::from(q[1]),
                                f64::from(q[2]),
                            ))
                            .to_rotation_matrix()
                            .into_inner();
                            vec8(&r, position.map(f64::from))
                        }
                        _ => continue,
                    };
                    seq += 1;
                    let delay = if m.timestamp > 0.0 {
                        std::time::SystemTime::now()
                            .duration_since(std::time::UNIX_EPOCH)
                            .map_or(-1.0, |d| d.as_secs_f64() - m.timestamp)
                    } else {
                        -1.0
                    };
                    if let Ok(mut s) = shared.lock() {
                        s.latest = Some((v, Instant::now(), seq));
                        s.tracker = Some((m.timestamp, delay));
                        s.received += 1;
                    }
                }
                Ok(Some(_)) => {}
                Err(trocar_igtl::Error::Refused(_)) => {
                    if let Ok(mut s) = shared.lock() {
                        s.refused += 1;
                    }
                }
                Err(e) => {
                    if let Ok(mut s) = shared.lock() {
                        s.connected = false;
                        if matches!(e, trocar_igtl::Error::Protocol(_)) {
                            s.refused += 1;
                        }
                    }
                    break;
                }
            }
        }
    }
}

impl Plugin for IgtlInput {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        if c.device.is_empty() || c.device.len() > 20 {
            return Err(format!(
                "device = {:?}: an OpenIGTLink device name has 1 to 20 bytes",
                c.device
            ));
        }
        let stale = c.stale_after_s.unwrap_or(0.2);
        if !(stale.is_finite() && stale > 0.0) {
            return Err(format!(
                "stale_after_s = {stale}: give a positive number of seconds"
            ));
        }
        let shared = Arc::new(Mutex::new(Shared::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let (s, f) = (Arc::clone(&shared), Arc::clone(&stop));
        let (addr, device) = (c.connect.clone(), c.device.clone());
        std::thread::Builder::new()
            .name("input-igtl".into())
            .spawn(move || receive_loop(&addr, &device, &s, &f))
            .map_err(|e| format!("cannot start the receiving thread: {e}"))?;
        Ok(Self {
            shared,
            stop,
            sent: 0,
            stale_after: Duration::from_secs_f64(stale),
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        let now = ctx.now_ns();
        let (latest, tracker, received, refused, connected) = {
            let s = self
                .shared
                .lock()
                .map_err(|_| "the receiving thread panicked".to_string())?;
            (s.latest, s.tracker, s.received, s.refused, s.connected)
        };
        let (tracker_time, tracker_delay) = tracker.unwrap_or((-1.0, -1.0));
        let age = latest.map(|(_, at, _)| at.elapsed());
        if let Some((v, _, seq)) = latest
            && seq != self.sent
        {
            self.sent = seq;
            ctx.write(
                ports::pose,
                &PoseMsg {
                    time_ns: now,
                    vec8: v,
                },
            )?;
        }
        #[allow(clippy::cast_precision_loss, reason = "counters")]
        ctx.write(
            ports::status,
            &Metrics {
                time_ns: now,
                values: vec![
                    ("age_s".into(), age.map_or(-1.0, |a| a.as_secs_f64())),
                    (
                        "stale".into(),
                        f64::from(u8::from(age.is_none_or(|a| a > self.stale_after))),
                    ),
                    ("received".into(), received as f64),
                    ("refused".into(), refused as f64),
                    ("connected".into(), f64::from(u8::from(connected))),
                    ("tracker_time_s".into(), finite_or(tracker_time, -1.0)),
                    ("tracker_delay_s".into(), finite_or(tracker_delay, -1.0)),
                ],
            },
        )
    }
}

/// `v`, or `otherwise` when it is not finite (Metrics carry finite values
/// only; a sender's timestamp is whatever it wrote).
fn finite_or(v: f64, otherwise: f64) -> f64 {
    if v.is_finite() { v } else { otherwise }
}

impl Drop for IgtlInput {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

export_plugin! {
    plugin: IgtlInput,
    name: "input-igtl",
    kind: Input,
    ports: [output pose: PoseMsg, output status: Metrics],
    config: [
        connect: required string, "host:port of the OpenIGTLink server (a tracker through PLUS, 3D Slicer)";
        device: required string, "the tracked tool's device name, e.g. StylusToTracker";
        stale_after_s: float = 0.2, "the pose is stale when none arrived for this long", unit "s";
    ],
}
