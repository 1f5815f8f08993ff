//! `driver-mujoco`: the robot as a MuJoCo physics model, with the abdominal
//! wall at its trocar.
//!
//! At `create` it finds MuJoCo's library (`library`, `TROCAR_MUJOCO_LIB`,
//! or the installed `mujoco` Python package), generates the robot's MJCF
//! (`trocar_mujoco::mjcf`: capsule links of stated masses — a URDF robot's
//! own inertials unless `urdf_inertials = false` —, position
//! actuators of gains `kp`/`kv`, gravity compensated unless
//! `gravity_compensation = false`, and the wall as a spring-damper on the
//! shaft at the trocar), writes it to the run directory as
//! `<instance>.mjcf.xml` — the exact model a run can be re-simulated from —
//! and compiles it at the keyframe `initial` (the robot's `initial_joints`).
//!
//! Every cycle: the latest supervised joint command becomes the position
//! actuators' targets (a velocity command is integrated over one period
//! into a target), the model makes `period / timestep` physics steps, and
//! the measured positions and velocities go out as JointState. With a wall
//! (`wall = true`, the default), `wall` publishes Metrics
//! `trocar_force_n` (the lateral force on the wall, `|k·d + c·ḋ|`),
//! `trocar_displacement_m` (`|d|`) and their run maxima: the supervisor
//! holds the robot when the force passes its `max_trocar_force_n`.
//!
//! An instrument's jaw (optional input `gripper`, from the supervisor) is
//! kinematic, as `driver-sim`'s (`trocar_plugin_support::SimJaw`): it
//! moves toward the opening at the command's speed, at most
//! `gripper_speed`, and is reported on `gripper_state`; it is not part of
//! the physics.

use serde::Deserialize;
use trocar_kinematics::SerialChain;
use trocar_mujoco::{Library, ModelOptions, Sim, Wall, mjcf};
use trocar_plugin_api::config::{RobotConfig, RunConfig, parse};
use trocar_plugin_api::msg::{
    CommandMode, GripperCommand, GripperState, JointCommand, JointState, Metrics,
};
use trocar_plugin_api::{Context, Plugin, export_plugin};

/// A number for every joint, or one list of them.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum PerJoint {
    All(f64),
    Each(Vec<f64>),
}

impl PerJoint {
    fn expand(self, n: usize) -> Vec<f64> {
        match self {
            Self::All(x) => vec![x; n],
            Self::Each(v) => v,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Config {
    run: RunConfig,
    robot: Option<RobotConfig>,
    library: Option<String>,
    python: Option<String>,
    timestep: Option<f64>,
    link_mass: Option<PerJoint>,
    link_radius: Option<f64>,
    kp: Option<PerJoint>,
    kv: Option<PerJoint>,
    armature: Option<f64>,
    joint_damping: Option<f64>,
    gravity_compensation: Option<bool>,
    urdf_inertials: Option<bool>,
    wall: Option<bool>,
    wall_stiffness: Option<f64>,
    wall_damping: Option<f64>,
    gripper_speed: Option<f64>,
}

/// The most physics steps one control cycle may take (10 s of physics at
/// 1 kHz per cycle).
pub const MAX_SUBSTEPS: usize = 10_000;

/// The wall's readings of one cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WallReading {
    /// Lateral force on the wall, N.
    pub force_n: f64,
    /// The wall's lateral displacement at the trocar, m.
    pub displacement_m: f64,
}

/// The MuJoCo driver.
#[derive(Debug)]
pub struct MujocoDriver {
    sim: Sim,
    dof: usize,
    substeps: usize,
    timestep: f64,
    period: f64,
    target: Vec<f64>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// With a wall: (stiffness, damping).
    wall: Option<(f64, f64)>,
    qpos: Vec<f64>,
    qvel: Vec<f64>,
    steps: u64,
    force_max: f64,
    displacement_max: f64,
    metrics: Metrics,
    jaw: trocar_plugin_support::SimJaw,
}

/// The model options of a configuration over the defaults.
fn options(c: &Config, chain: &SerialChain, robot: &RobotConfig) -> Result<ModelOptions, String> {
    let n = chain.dof();
    let mut o = ModelOptions::defaults(n);
    if let Some(t) = c.timestep {
        o.timestep = t;
    }
    if let Some(m) = c.link_mass.clone() {
        o.link_masses = m.expand(n);
    }
    if let Some(r) = c.link_radius {
        o.link_radius = r;
    }
    if let Some(k) = c.kp.clone() {
        o.kp = k.expand(n);
    }
    if let Some(k) = c.kv.clone() {
        o.kv = k.expand(n);
    }
    if let Some(a) = c.armature {
        o.armature = a;
    }
    if let Some(d) = c.joint_damping {
        o.joint_damping = d;
    }
    if let Some(g) = c.gravity_compensation {
        o.gravity_compensation = g;
    }
    if c.urdf_inertials.unwrap_or(true)
        && let Some(src) = trocar_kinematics::urdf_source(
            &robot.model,
            robot.base_link.as_deref(),
            robot.tip_link.as_deref(),
        )
        .map_err(|e| e.to_string())?
    {
        o.inertials = Some(trocar_mujoco::urdf_inertials(chain, &src).map_err(|e| e.to_string())?);
    }
    if c.wall.unwrap_or(true) {
        // The registered trocar, else where the effector starts (what the
        // RCM controllers and the supervisor take as the RCM).
        let point = match trocar_plugin_support::registered_trocar(robot)? {
            Some((p, _)) => p,
            None => chain
                .fkm(&robot.initial_joints)
                .map_err(|e| format!("initial_joints: {e}"))?
                .translation(),
        };
        o.wall = Some(Wall {
            point,
            stiffness: c.wall_stiffness.unwrap_or(mjcf::DEFAULT_WALL_STIFFNESS),
            damping: c.wall_damping.unwrap_or(mjcf::DEFAULT_WALL_DAMPING),
        });
    }
    Ok(o)
}

impl MujocoDriver {
    /// The wall's force and displacement now (zero without a wall).
    #[must_use]
    pub fn wall_reading(&self) -> WallReading {
        let Some((k, c)) = self.wall else {
            return WallReading::default();
        };
        let n = self.dof;
        let (dx, dy) = (self.qpos[n + 1], self.qpos[n + 2]);
        let (vx, vy) = (self.qvel[n + 1], self.qvel[n + 2]);
        let (fx, fy) = (k * dx + c * vx, k * dy + c * vy);
        WallReading {
            force_n: fx.hypot(fy),
            displacement_m: dx.hypot(dy),
        }
    }

    /// Physics steps per control cycle.
    #[must_use]
    pub fn substeps(&self) -> usize {
        self.substeps
    }
}

impl Plugin for MujocoDriver {
    fn create(ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        let robot = RobotConfig::required(c.robot.clone(), "driver-mujoco")?;
        let chain = trocar_plugin_support::load_chain(&robot)?;
        chain
            .check_within_limits(&robot.initial_joints)
            .map_err(|e| format!("initial_joints: {e}"))?;
        let opts = options(&c, &chain, &robot)?;
        let period = c.run.period();
        let ratio = period / opts.timestep;
        let substeps = ratio.round();
        if substeps < 1.0 || (ratio - substeps).abs() > 1e-6 * ratio {
            return Err(format!(
                "timestep = {} s does not divide the control period {period} s: choose a timestep of period / n (e.g. {} s)",
                opts.timestep,
                period / (period / opts.timestep).ceil()
            ));
        }
        // A cycle runs its physics steps in a row: bound them, so that a
        // tiny timestep on a slow clock is refused instead of hanging.
        if substeps > MAX_SUBSTEPS as f64 {
            return Err(format!(
                "timestep = {} s makes {substeps} physics steps per {period} s cycle: at most {MAX_SUBSTEPS}; raise the timestep or the workspace's rate_hz",
                opts.timestep
            ));
        }
        let model =
            mjcf::generate(&chain, &robot.initial_joints, &opts).map_err(|e| e.to_string())?;
        let lib_path = trocar_mujoco::find_library(
            c.library
                .as_deref()
                .map(|p| c.run.workspace_dir.join(p))
                .as_deref(),
            c.python.as_deref(),
        )
        .map_err(|e| format!("driver-mujoco: {e}"))?;
        let lib = Library::open(&lib_path).map_err(|e| format!("driver-mujoco: {e}"))?;
        std::fs::create_dir_all(&c.run.dir).map_err(|e| format!("{}: {e}", c.run.dir.display()))?;
        let file = c.run.dir.join(format!("{}.mjcf.xml", c.run.instance));
        std::fs::write(&file, &model.xml).map_err(|e| format!("{}: {e}", file.display()))?;
        let sim = Sim::load(&lib, &file, Some("initial")).map_err(|e| e.to_string())?;
        let n = chain.dof();
        let extra = if model.wall { 3 } else { 0 };
        if sim.nq() != n + extra || sim.nu() != n {
            return Err(format!(
                "the compiled model has {} positions and {} actuators; {} and {n} were generated (a MuJoCo whose state layout differs from 4.x?)",
                sim.nq(),
                sim.nu(),
                n + extra
            ));
        }
        ctx.info(&format!(
            "MuJoCo {} from {}: {} physics steps of {} s per cycle; model {}",
            lib.version(),
            lib_path.display(),
            substeps,
            opts.timestep,
            file.display()
        ));
        let joints = chain.joints();
        let mut d = Self {
            sim,
            dof: n,
            substeps: substeps as usize,
            timestep: opts.timestep,
            period,
            target: robot.initial_joints.clone(),
            lower: joints.iter().map(|j| j.limits.lower).collect(),
            upper: joints.iter().map(|j| j.limits.upper).collect(),
            wall: opts.wall.map(|w| (w.stiffness, w.damping)),
            qpos: Vec::new(),
            qvel: Vec::new(),
            steps: 0,
            force_max: 0.0,
            displacement_max: 0.0,
            metrics: Metrics::default(),
            jaw: trocar_plugin_support::SimJaw::new(c.gripper_speed)?,
        };
        d.sim.qpos_into(&mut d.qpos);
        d.sim.qvel_into(&mut d.qvel);
        Ok(d)
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        if let Some(cmd) = ctx.read(ports::joint_command)?.fresh() {
            if cmd.values.len() != self.dof {
                return Err(format!(
                    "joint command with {} values for a {}-joint robot",
                    cmd.values.len(),
                    self.dof
                ));
            }
            if cmd.values.iter().any(|v| !v.is_finite()) {
                return Err("joint command with a value that is not finite".into());
            }
            match cmd.mode {
                CommandMode::Position => self.target.clone_from(&cmd.values),
                CommandMode::Velocity => {
                    for (i, t) in self.target.iter_mut().enumerate() {
                        *t = (self.qpos[i] + cmd.values[i] * self.period)
                            .clamp(self.lower[i], self.upper[i]);
                    }
                }
            }
        }
        self.sim.set_ctrl(&self.target).map_err(|e| e.to_string())?;
        for _ in 0..self.substeps {
            self.sim.step();
        }
        self.steps += self.substeps as u64;
        let t = self.sim.time();
        let expected = self.steps as f64 * self.timestep;
        if (t - expected).abs() > 0.5 * self.timestep {
            return Err(format!(
                "MuJoCo reset the simulation at t = {expected:.3} s (its time reads {t} s): the model went unstable; lower kp or the timestep"
            ));
        }
        self.sim.qpos_into(&mut self.qpos);
        self.sim.qvel_into(&mut self.qvel);
        if self.qpos.iter().chain(&self.qvel).any(|x| !x.is_finite()) {
            return Err(format!("MuJoCo's state is not finite at t = {t} s"));
        }
        let now = ctx.now_ns();
        if let Some(g) = ctx.read(ports::gripper)?.fresh() {
            self.jaw.command(&g);
        }
        if let Some(s) = self.jaw.step(self.period, now) {
            ctx.write(ports::gripper_state, &s)?;
        }
        if self.wall.is_some() {
            let r = self.wall_reading();
            self.force_max = self.force_max.max(r.force_n);
            self.displacement_max = self.displacement_max.max(r.displacement_m);
            let mut m = self.metrics.refill(now);
            m.push("trocar_force_n", r.force_n);
            m.push("trocar_displacement_m", r.displacement_m);
            m.push("trocar_force_max_n", self.force_max);
            m.push("trocar_displacement_max_m", self.displacement_max);
            drop(m);
            ctx.write(ports::wall, &self.metrics)?;
        }
        ctx.write(
            ports::joint_state,
            &JointState {
                time_ns: now,
                position: self.qpos[..self.dof].to_vec(),
                velocity: self.qvel[..self.dof].to_vec(),
            },
        )
    }
}

export_plugin! {
    plugin: MujocoDriver,
    name: "driver-mujoco",
    kind: Driver,
    ports: [
        input joint_command: JointCommand,
        output joint_state: JointState,
        output wall: Metrics,
        input gripper: GripperCommand,
        output gripper_state: GripperState,
    ],
    config: [
        library: path, "MuJoCo's libmujoco.so (default: TROCAR_MUJOCO_LIB, else the `mujoco` Python package's)";
        python: string = "python3", "the Python that finds the `mujoco` package";
        timestep: float = 0.001, "physics time step; must divide the control period", unit "s";
        link_mass: any = 2.0, "each link's mass: a number, or one per joint", unit "kg";
        link_radius: float = 0.04, "the links' capsule radius", unit "m";
        kp: any = 50000.0, "position actuator stiffness: a number, or one per joint", unit "N·m/rad";
        kv: any = 800.0, "position actuator damping: a number, or one per joint", unit "N·m·s/rad";
        armature: float = 0.5, "reflected rotor inertia of every joint", unit "kg·m²";
        joint_damping: float = 0.5, "viscous friction of every joint", unit "N·m·s/rad";
        gravity_compensation: bool = true, "the arm's controller compensates gravity";
        urdf_inertials: bool = true, "a URDF robot's own link inertials (false: capsules of link_mass)";
        wall: bool = true, "the abdominal wall at the trocar (registered, else the start pose's effector)";
        wall_stiffness: float = 1000.0, "the wall's lateral stiffness", unit "N/m";
        wall_damping: float = 5.0, "the wall's lateral damping", unit "N·s/m";
        gripper_speed: float = 2.0, "jaw opening speed (the jaw is kinematic, as driver-sim's)", unit "1/s";
    ],
}
