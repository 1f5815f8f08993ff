//! `trocar bench --zenoh`: end-to-end latency input → controller → driver
//! across three processes, next to raw Zenoh hops between the same
//! processes, in the same run.
//!
//! This process is the console (A); it starts two relays of itself
//! (`trocar bench-relay`), the controller (B) and the driver (C). Each round
//! trip goes A → B → C → A. Raw: B and C re-publish the bytes as they come.
//! trocar: A publishes a CameraCommand; B validates it, runs one RCM
//! controller step (`core/control`) and publishes the JointCommand; C
//! validates it, runs the robot's safety supervisor and publishes the
//! JointState; A receives it. Raw and trocar round trips alternate, so both
//! see the same machine load. The relays react to each message (they poll
//! without a cycle); a workspace's scheduler adds up to one control period
//! per hop on top, by design (docs/distributed.md).

use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

use serde::Serialize;
use trocar_control::rcm::{CameraCommand, RcmConfig, RcmController};
use trocar_msg::{CameraCommandMsg, CommandMode, JointCommand, JointState, Message};
use trocar_runtime::safety::Supervisor;
use trocar_runtime::workspace::SafetySpec;
use zenoh::Wait;

use crate::error::{CliError, CliResult};

/// Arguments of the hidden `trocar bench-relay`.
#[derive(Debug, clap::Args)]
pub(crate) struct RelayArgs {
    /// `controller` or `driver`.
    role: String,
    /// Listen on this endpoint.
    #[arg(long)]
    listen: Option<String>,
    /// Connect to these endpoints.
    #[arg(long)]
    connect: Vec<String>,
    /// The robot file (from the repository root).
    #[arg(long)]
    robot: std::path::PathBuf,
}

/// The latency figures, µs.
#[derive(Debug, Serialize)]
pub(crate) struct ZenohLatency {
    /// Round trips timed, each kind.
    pub samples: usize,
    /// Raw Zenoh A → B → C → A: median, p99.
    pub raw_us: (f64, f64),
    /// trocar A → controller → driver → A: median, p99.
    pub trocar_us: (f64, f64),
    /// trocar median / raw median.
    pub ratio_median: f64,
    /// trocar p99 / raw p99.
    pub ratio_p99: f64,
}

const Q0: [f64; 7] = [0.0, 0.75, 0.0, 0.75, 0.0, 1.5, 0.0];

fn session(listen: Option<&str>, connect: &[String]) -> Result<zenoh::Session, CliError> {
    let opts = trocar_zenoh::Options {
        mode: trocar_zenoh::Mode::Peer,
        listen: listen.map(|l| vec![l.to_string()]).unwrap_or_default(),
        connect: connect.to_vec(),
        config_file: None,
        multicast: false,
        // Loopback between this command's own processes.
        tls: None,
        acl: None,
    };
    trocar_zenoh::open(&opts).map_err(|e| CliError(e.to_string()))
}

fn subscribe(s: &zenoh::Session, key: &str) -> Result<Receiver<(String, Vec<u8>)>, CliError> {
    subscribe_all(s, &[key])
}

/// One channel for several keys, so that a relay waits on whichever comes.
fn subscribe_all(
    s: &zenoh::Session,
    keys: &[&str],
) -> Result<Receiver<(String, Vec<u8>)>, CliError> {
    let (tx, rx) = channel();
    for key in keys {
        let tx = tx.clone();
        s.declare_subscriber((*key).to_string())
            .callback(move |sample| {
                let _ = tx.send((
                    sample.key_expr().as_str().to_string(),
                    sample.payload().to_bytes().into_owned(),
                ));
            })
            .background()
            .wait()
            .map_err(|e| CliError(format!("subscribe {key}: {e}")))?;
    }
    Ok(rx)
}

fn publisher(s: &zenoh::Session, key: &str) -> Result<zenoh::pubsub::Publisher<'static>, CliError> {
    s.declare_publisher(key.to_string())
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .priority(zenoh::qos::Priority::RealTime)
        .express(true)
        .wait()
        .map_err(|e| CliError(format!("publish {key}: {e}")))
}

/// The relay processes: forward raw bytes, or do the trocar work.
pub(crate) fn run_relay(a: &RelayArgs) -> CliResult {
    let s = session(a.listen.as_deref(), &a.connect)?;
    let (raw_in, raw_out, t_in, t_out) = match a.role.as_str() {
        "controller" => (
            "bench/raw/1",
            "bench/raw/2",
            "trocar/bench/surgeon/camera_command",
            "trocar/bench/ctrl/joint_command",
        ),
        "driver" => (
            "bench/raw/2",
            "bench/raw/3",
            "trocar/bench/ctrl/joint_command",
            "trocar/bench/driver/joint_state",
        ),
        r => return Err(CliError(format!("bench-relay {r}: controller or driver"))),
    };
    let rx = subscribe_all(&s, &[raw_in, t_in])?;
    let p_raw = publisher(&s, raw_out)?;
    let p_t = publisher(&s, t_out)?;
    let chain =
        trocar_kinematics::load_robot(&a.robot, None, None).map_err(|e| CliError(e.to_string()))?;
    let mut ctrl = RcmController::new(
        chain.clone(),
        &Q0,
        RcmConfig {
            period: 0.001,
            gain: 300.0,
            ..RcmConfig::default()
        },
    )
    .map_err(|e| CliError(e.to_string()))?;
    let params = trocar_runtime::safety::resolve(&SafetySpec::default(), &chain)
        .map_err(|e| CliError(e.join("; ")))?;
    let mut sup = Supervisor::new("arm", chain, params, 0.001, vec!["ctrl".into()]);
    sup.set_start(&Q0);
    let start = Instant::now();
    let mut next = vec![0.0; 7];
    let mut q = Q0.to_vec();
    println!("ready");
    loop {
        let Ok((k, b)) = rx.recv() else {
            return Ok(());
        };
        if k == raw_in {
            let _ = p_raw.put(b).wait();
            continue;
        }
        let out = if a.role == "controller" {
            let Ok(m) = CameraCommandMsg::decode(&b) else {
                continue;
            };
            let u = CameraCommand {
                u_alpha: m.u_alpha,
                u_beta: m.u_beta,
                u_gamma: m.u_gamma,
                u_z: m.u_z,
            };
            if ctrl.step(&Q0, &u, &mut next).is_err() {
                continue;
            }
            JointCommand {
                time_ns: m.time_ns,
                mode: CommandMode::Position,
                values: next.clone(),
            }
            .encode()
        } else {
            let Ok(c) = JointCommand::decode(&b) else {
                continue;
            };
            #[allow(clippy::cast_possible_truncation)]
            let now = start.elapsed().as_nanos() as u64;
            let state = JointState {
                time_ns: now,
                position: q.clone(),
                velocity: vec![0.0; 7],
            };
            if let Some(cmd) = sup.cycle(now, Some(&state), Some(&c)) {
                q.clone_from(&cmd.values);
            }
            JointState {
                time_ns: c.time_ns,
                position: q.clone(),
                velocity: vec![0.0; 7],
            }
            .encode()
        };
        let _ = p_t.put(out).wait();
    }
}

struct Relays(Vec<Child>);

impl Drop for Relays {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        clippy::cast_precision_loss
    )]
    let i = ((v.len() as f64 - 1.0) * p).round() as usize;
    v.get(i).copied().unwrap_or(f64::NAN)
}

/// Runs the three-process measurement.
pub(crate) fn measure(samples: usize, robot: &std::path::Path) -> Result<ZenohLatency, CliError> {
    let exe = std::env::current_exe().map_err(|e| CliError(e.to_string()))?;
    let (pa, pb) = (
        trocar_zenoh::free_loopback_port(),
        trocar_zenoh::free_loopback_port(),
    );
    let ep = |p: u16| format!("tcp/127.0.0.1:{p}");
    let s = session(Some(&ep(pa)), &[])?;
    let rx_raw = subscribe(&s, "bench/raw/3")?;
    let rx_t = subscribe(&s, "trocar/bench/driver/joint_state")?;
    let p_raw = publisher(&s, "bench/raw/1")?;
    let p_t = publisher(&s, "trocar/bench/surgeon/camera_command")?;
    let spawn = |role: &str, listen: Option<u16>, connect: &[u16]| -> Result<Child, CliError> {
        let mut c = Command::new(&exe);
        c.args(["bench-relay", role, "--robot"]).arg(robot);
        if let Some(l) = listen {
            c.args(["--listen", &ep(l)]);
        }
        for p in connect {
            c.args(["--connect", &ep(*p)]);
        }
        c.stdout(Stdio::null()).stderr(Stdio::null());
        c.spawn()
            .map_err(|e| CliError(format!("cannot start a relay: {e}")))
    };
    let _relays = Relays(vec![
        spawn("controller", Some(pb), &[pa])?,
        spawn("driver", None, &[pa, pb])?,
    ]);
    let u = CameraCommandMsg::from_u(0, [0.01, 0.02, 0.0, 0.001], 0);
    let mut raw = Vec::with_capacity(samples);
    let mut tro = Vec::with_capacity(samples);
    let timeout = Duration::from_millis(500);
    // Warm up until both paths answer (discovery), at most 20 s.
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let _ = p_raw.put(vec![0u8; 16]).wait();
        let _ = p_t.put(u.encode()).wait();
        let a = rx_raw.recv_timeout(Duration::from_millis(100)).is_ok();
        let b = rx_t.recv_timeout(Duration::from_millis(100)).is_ok();
        if a && b {
            break;
        }
        if Instant::now() > deadline {
            return Err(CliError(
                "the relay processes did not answer within 20 s".into(),
            ));
        }
    }
    while rx_raw.try_recv().is_ok() || rx_t.try_recv().is_ok() {}
    for i in 0..samples {
        let bytes = vec![0u8; 52];
        let t0 = Instant::now();
        p_raw
            .put(bytes)
            .wait()
            .map_err(|e| CliError(e.to_string()))?;
        rx_raw
            .recv_timeout(timeout)
            .map_err(|_| CliError("raw round trip lost".into()))?;
        raw.push(t0.elapsed().as_secs_f64() * 1e6);
        #[allow(clippy::cast_possible_truncation)]
        let m = CameraCommandMsg::from_u(i as u64, [0.01, 0.02, 0.0, 0.001], 0);
        let t0 = Instant::now();
        p_t.put(m.encode())
            .wait()
            .map_err(|e| CliError(e.to_string()))?;
        let (_, b) = rx_t
            .recv_timeout(timeout)
            .map_err(|_| CliError("trocar round trip lost".into()))?;
        tro.push(t0.elapsed().as_secs_f64() * 1e6);
        JointState::decode(&b).map_err(|e| CliError(format!("the driver's answer: {e}")))?;
    }
    let raw_us = (percentile(&mut raw, 0.5), percentile(&mut raw, 0.99));
    let trocar_us = (percentile(&mut tro, 0.5), percentile(&mut tro, 0.99));
    Ok(ZenohLatency {
        samples,
        ratio_median: trocar_us.0 / raw_us.0,
        ratio_p99: trocar_us.1 / raw_us.1,
        raw_us,
        trocar_us,
    })
}
