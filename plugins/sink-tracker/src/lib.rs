//! `sink-tracker`: measures what matters in a laparoscopic run from the
//! robot's joint state and the surgeon's commands, and publishes it as
//! Metrics every cycle, with running maxima and RMS values that `trocar run`
//! prints at the end.
//!
//! The RCM is the effector pose at the first joint state, or, when the
//! workspace gives the robot a registered `trocar.point`, that point. Measured: the RCM
//! error (trocar point to shaft line), the tip tracking error (the shaft
//! point of the actual pose vs the commanded pose `x_rcm r_x r_y r_z t_z`),
//! the smallest joint-limit margin, and σ_min and κ of the frame-invariant
//! Jacobian N toward the commanded pose; and the controlled shaft point
//! ("tip") in the RCM frame, for path plots. On the wall clock it also
//! times the loop from its own steps (period mean/max, jitter RMS/max,
//! late periods: periods over 1.5× the nominal). `rate_hz` sets how often it
//! publishes (default: every cycle); the statistics take every cycle.
//!
//! With its optional input `wall` bound to a physics driver's Metrics
//! (`driver-mujoco`'s `wall`), it also reports the force on the abdominal
//! wall: `trocar_force_n`, its maximum and RMS over the run.

use serde::Deserialize;
use trocar_control::MoorePenrose;
use trocar_control::decomposition::{PoseTask, invariant_factor};
use trocar_control::rcm::{CameraCommand, rcm_error, tip_error};
use trocar_dq::UnitDualQuaternion;
use trocar_kinematics::{Matrix6xX, SerialChain};
use trocar_plugin_api::config::{RobotConfig, RunConfig, parse};
use trocar_plugin_api::msg::Message;
use trocar_plugin_api::msg::{CameraCommandMsg, JointState, Metrics};
use trocar_plugin_api::{Context, Plugin, export_plugin};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    run: RunConfig,
    robot: Option<RobotConfig>,
    /// How often to publish, Hz (default: every cycle). Statistics still
    /// take every cycle.
    rate_hz: Option<f64>,
}

/// Loop timing seen from the tracker's steps (one per cycle), on the wall
/// clock only: on the simulated clock wall periods mean nothing.
#[derive(Debug)]
struct Timing {
    nominal: f64,
    last: Option<std::time::Instant>,
    period: Stat,
    jitter: Stat,
    overruns: u64,
}

#[derive(Debug, Default, Clone, Copy)]
struct Stat {
    max: f64,
    sum: f64,
    sum_sq: f64,
    n: u64,
}

impl Stat {
    fn add(&mut self, v: f64) {
        self.max = self.max.max(v);
        self.sum += v;
        self.sum_sq += v * v;
        self.n += 1;
    }
    #[allow(clippy::cast_precision_loss)]
    fn rms(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            (self.sum_sq / self.n as f64).sqrt()
        }
    }
}

/// The tracker.
#[derive(Debug)]
pub struct Tracker {
    chain: SerialChain,
    x_rcm: Option<UnitDualQuaternion>,
    /// A registered trocar point (the workspace's), else the start pose's.
    trocar: Option<[f64; 3]>,
    w: Matrix6xX,
    rcm: Stat,
    tip: Stat,
    min_margin: f64,
    min_sigma: f64,
    warm: trocar_control::nalgebra::Matrix6<f64>,
    every: u64,
    cycle: u64,
    timing: Option<Timing>,
    /// The metrics message, refilled every cycle.
    metrics: Metrics,
    /// The wall force, when `wall` is bound.
    wall: Option<Stat>,
}

impl Plugin for Tracker {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        let robot = RobotConfig::required(c.robot, "sink-tracker")?;
        let chain = trocar_plugin_support::load_chain(&robot)?;
        let every = match c.rate_hz {
            None => 1,
            Some(r) if r.is_finite() && r > 0.0 => {
                #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                let k = (c.run.rate_hz / r).round().max(1.0) as u64;
                k
            }
            Some(r) => return Err(format!("rate_hz = {r}: must be a positive number of Hz")),
        };
        let timing = (!c.run.simulated()).then(|| Timing {
            nominal: c.run.period(),
            last: None,
            period: Stat::default(),
            jitter: Stat::default(),
            overruns: 0,
        });
        Ok(Self {
            wall: c.run.inputs.contains_key("wall").then(Stat::default),
            every,
            cycle: 0,
            timing,
            metrics: Metrics::default(),
            w: Matrix6xX::zeros(chain.dof()),
            chain,
            x_rcm: None,
            trocar: trocar_plugin_support::registered_trocar(&robot)?.map(|(p, _)| p),
            rcm: Stat::default(),
            tip: Stat::default(),
            min_margin: f64::INFINITY,
            min_sigma: f64::INFINITY,
            warm: trocar_control::nalgebra::Matrix6::identity(),
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        self.cycle += 1;
        if let Some(t) = &mut self.timing {
            let now = std::time::Instant::now();
            if let Some(last) = t.last {
                let p = (now - last).as_secs_f64();
                t.period.add(p);
                t.jitter.add((p - t.nominal).abs());
                // A cycle more than half a period late missed its slot.
                if p > 1.5 * t.nominal {
                    t.overruns += 1;
                }
            }
            t.last = Some(now);
        }
        let Some(state) = ctx.read(ports::joint_state)?.fresh() else {
            return Ok(());
        };
        let q = &state.position;
        self.chain
            .check_configuration(q)
            .map_err(|e| e.to_string())?;
        let x = self
            .chain
            .twist_jacobian_into(q, &mut self.w)
            .map_err(|e| e.to_string())?;
        let trocar = self.trocar;
        let x_rcm = *self.x_rcm.get_or_insert_with(|| match trocar {
            // A registered trocar: the RCM error is measured from it.
            Some(p) => UnitDualQuaternion::from_rotation_translation(x.rotation(), p),
            None => x,
        });
        let rcm = rcm_error(&x, x_rcm.translation());
        self.rcm.add(rcm);
        let margin = self
            .chain
            .joints()
            .iter()
            .zip(q)
            .map(|(j, v)| (j.limits.upper - v).min(v - j.limits.lower))
            .fold(f64::INFINITY, f64::min);
        self.min_margin = self.min_margin.min(margin);
        let tip = (x_rcm.conjugate() * x).translation();
        // The same names in every message (a CSV's columns are fixed by the
        // first one): 0 until there is a camera command to compare with.
        let (mut te_now, mut kappa, mut sigma) = (0.0, 0.0, 0.0);
        if let Some(cmd) = ctx.read(ports::camera_command)?.latest() {
            let u = CameraCommand {
                u_alpha: cmd.u_alpha,
                u_beta: cmd.u_beta,
                u_gamma: cmd.u_gamma,
                u_z: cmd.u_z,
            };
            let xd = (x_rcm * u.motion()).renormalize();
            let te = tip_error(&x, &xd, 0.0);
            self.tip.add(te);
            te_now = te;
            if let Some(task) = PoseTask::new_warm(
                &invariant_factor(&x, &xd),
                &self.w,
                &MoorePenrose,
                &mut self.warm,
            ) {
                let spectrum = task.spectrum();
                let s = spectrum.sigma_min;
                if spectrum.kappa().is_finite() {
                    kappa = spectrum.kappa();
                }
                self.min_sigma = self.min_sigma.min(s);
                sigma = s;
            }
        }
        let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
        // One message refilled in place: the same names every cycle.
        let mut m = self.metrics.refill(state.time_ns);
        m.push("rcm_error_m", rcm);
        m.push("tip_x_m", tip[0]);
        m.push("tip_y_m", tip[1]);
        m.push("tip_z_m", tip[2]);
        m.push("tip_error_m", te_now);
        m.push("kappa_n", kappa);
        m.push("sigma_min_n", sigma);
        m.push("rcm_error_max_m", self.rcm.max);
        m.push("rcm_error_rms_m", self.rcm.rms());
        m.push("tip_error_max_m", self.tip.max);
        m.push("tip_error_rms_m", self.tip.rms());
        m.push("joint_margin_min", finite(self.min_margin));
        m.push("sigma_min_n_min", finite(self.min_sigma));
        #[allow(clippy::cast_precision_loss)]
        m.push("samples", self.rcm.n as f64);
        if let Some(w) = &mut self.wall {
            // Any-typed, so that it may stay unbound: a Metrics, or a fault.
            let wall = match ctx.read_bytes(ports::wall)? {
                Some((b, _)) => Some(Metrics::decode(b).map_err(|e| {
                    format!("input wall: not a physics driver's Metrics ({e}); bind it to e.g. driver-mujoco's `wall`")
                })?),
                None => None,
            };
            if let Some(f) = wall.and_then(|m| {
                m.values
                    .iter()
                    .find(|(k, _)| k == "trocar_force_n")
                    .map(|(_, v)| *v)
            }) {
                w.add(f);
                m.push("trocar_force_n", f);
            } else {
                m.push("trocar_force_n", 0.0);
            }
            m.push("trocar_force_max_n", w.max);
            m.push("trocar_force_rms_n", w.rms());
        }
        if let Some(t) = &self.timing {
            #[allow(clippy::cast_precision_loss)]
            let mean = if t.period.n > 0 {
                t.period.sum / t.period.n as f64
            } else {
                0.0
            };
            m.push("loop_period_mean_s", mean);
            m.push("loop_period_max_s", t.period.max);
            m.push("loop_jitter_rms_s", t.jitter.rms());
            m.push("loop_jitter_max_s", t.jitter.max);
            #[allow(clippy::cast_precision_loss)]
            m.push("loop_late_periods", t.overruns as f64);
        }
        drop(m);
        if !self.cycle.is_multiple_of(self.every) {
            return Ok(());
        }
        ctx.write(ports::metrics, &self.metrics)
    }
}

export_plugin! {
    plugin: Tracker,
    name: "sink-tracker",
    kind: Sink,
    ports: [input joint_state: JointState, input camera_command: CameraCommandMsg, input wall: Any, output metrics: Metrics],
    config: [
        rate_hz: float, "how often to publish (default: every cycle; statistics take every cycle)", unit "Hz";
    ],
}
