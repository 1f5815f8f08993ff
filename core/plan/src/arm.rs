//! What the plan needs of one robot, read from the workspace the way the
//! run reads it: its chain in the room with the supervisor's (tightened)
//! limits, its tool, its trocar, its controller's settings and its task.

use trocar_control::rcm::RcmConfig;
use trocar_control::{Evasion, Gradient, Measure};
use trocar_dq::UnitDualQuaternion;
use trocar_kinematics::{SerialChain, Tool};
use trocar_runtime::Workspace;
use trocar_runtime::plan_spec::PlanTask;
use trocar_runtime::safety::{RcmSetting, SafetyParams};

use crate::{Error, Result};

/// The controller plugins whose law the plan drives.
pub const PLANNED_CONTROLLERS: [&str; 3] = [
    "controller-camera-rcm",
    "controller-tool-rcm",
    "controller-camera-qp",
];

/// Without a `plan.time_s`, each sample gets at least this many control
/// periods (and at least the default 5 s).
pub const MIN_PERIODS: f64 = 500.0;

/// One robot to plan.
#[derive(Debug, Clone)]
pub struct Arm {
    /// The robot's name.
    pub name: String,
    /// Its index in the workspace's `[[robots]]`.
    pub index: usize,
    /// Its chain in the room, with the supervisor's joint limits.
    pub chain: SerialChain,
    /// The model's own base (the chain's base without the room's `base`).
    pub model_base: UnitDualQuaternion,
    /// The room `base` of the workspace (identity without one).
    pub room_base: UnitDualQuaternion,
    /// The tool it holds, if its file has one.
    pub tool: Option<Tool>,
    /// `initial_joints`.
    pub initial_joints: Vec<f64>,
    /// The trocar frame: the trocar point, and the insertion axis as z
    /// (the effector's orientation at `initial_joints`).
    pub trocar: UnitDualQuaternion,
    /// A trocar given as a point (registered, or the supervisor's `rcm`):
    /// the start must be within this distance of it, m.
    pub fixed_trocar: Option<f64>,
    /// The controller instance driving it, and its plugin.
    pub controller: (String, String),
    /// The controller's settings, as the plugin resolves them.
    pub control: RcmConfig,
    /// The task to sample.
    pub task: PlanTask,
    /// Its supervisor's parameters.
    pub safety: SafetyParams,
}

/// A robot the plan leaves out, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Skipped {
    /// The robot.
    pub name: String,
    /// Why it is not planned.
    pub why: String,
}

/// The arms of `ws` to plan, and the robots left out (no trocar, no RCM
/// controller).
///
/// # Errors
/// [`Error::Robot`] for a model that does not load, safety limits or a
/// plan table that do not resolve, a controller setting of the wrong type,
/// or start joints outside the limits.
pub fn arms(ws: &Workspace) -> Result<(Vec<Arm>, Vec<Skipped>)> {
    let mut arms = Vec::new();
    let mut skipped = Vec::new();
    for (index, r) in ws.robots.iter().enumerate() {
        let bad = |message: String| Error::Robot {
            robot: r.name.clone(),
            message,
        };
        let loaded = trocar_kinematics::load_robot_in_room(
            &r.model,
            r.base_link.as_deref(),
            r.tip_link.as_deref(),
            r.base.as_ref(),
        )
        .map_err(|e| bad(e.to_string()))?;
        let safety =
            trocar_runtime::safety::resolve(&r.safety, &loaded).map_err(|e| bad(e.join("; ")))?;
        let room_base = match &r.base {
            Some(t) => trocar_kinematics::frame_from_table(
                std::path::Path::new("the robot's base in the workspace"),
                t,
            )
            .map_err(|e| bad(e.to_string()))?,
            None => UnitDualQuaternion::IDENTITY,
        };
        let model_base = (room_base.conjugate() * loaded.base()).renormalize();
        let chain = with_limits(&loaded, &safety).map_err(|e| bad(e.to_string()))?;
        let registered = trocar_kinematics::registered_trocar(r.trocar.as_ref())
            .map_err(|e| bad(e.to_string()))?;
        // As the runtime resolves it: `safety.rcm` first, then a registered
        // trocar, then the start.
        let point = match safety.rcm {
            RcmSetting::Off => {
                skipped.push(Skipped {
                    name: r.name.clone(),
                    why: "safety.rcm = \"off\": it holds nothing through a trocar".into(),
                });
                continue;
            }
            RcmSetting::Start => registered.map(|t| t.point),
            RcmSetting::Point(p) | RcmSetting::Registered(p) => Some(p),
        };
        let Some(inst) = ws.instances.iter().find(|i| {
            i.robot.as_deref() == Some(r.name.as_str())
                && PLANNED_CONTROLLERS.contains(&i.plugin.as_str())
        }) else {
            skipped.push(Skipped {
                name: r.name.clone(),
                why: format!(
                    "no RCM controller drives it (one of {})",
                    PLANNED_CONTROLLERS.join(", ")
                ),
            });
            continue;
        };
        if r.initial_joints.len() != chain.dof() {
            return Err(bad(format!(
                "initial_joints has {} values for a {}-joint robot",
                r.initial_joints.len(),
                chain.dof()
            )));
        }
        let x0 = chain
            .fkm(&r.initial_joints)
            .map_err(|e| bad(e.to_string()))?;
        let trocar = UnitDualQuaternion::from_rotation_translation(
            x0.rotation(),
            point.unwrap_or(x0.translation()),
        );
        let fixed_trocar = match (&registered, point) {
            (Some(t), _) => Some(t.max_offset_m),
            (None, Some(_)) => Some(trocar_kinematics::TROCAR_MAX_OFFSET_MM / 1000.0),
            (None, None) => None,
        };
        let control = controller_config(&inst.config, ws.rate_hz)
            .map_err(|m| bad(format!("instance `{}`: {m}", inst.name)))?;
        let mut task = r.plan.resolve().map_err(|e| bad(e.join("; ")))?;
        if r.plan.time_s.is_none() {
            // A slow loop (the thesis' §3.3 counts iterations at 1 Hz) gets
            // as many periods as a fast one gets in the default time.
            task.time_s = task.time_s.max(MIN_PERIODS * control.period);
        }
        arms.push(Arm {
            name: r.name.clone(),
            index,
            chain,
            model_base,
            room_base,
            tool: trocar_kinematics::load_tool(&r.model).map_err(|e| bad(e.to_string()))?,
            initial_joints: r.initial_joints.clone(),
            trocar,
            fixed_trocar,
            controller: (inst.name.clone(), inst.plugin.clone()),
            control,
            task,
            safety,
        });
    }
    Ok((arms, skipped))
}

/// `chain` with the supervisor's joint limits (which may only tighten the
/// model's): the controller then stops where the supervisor would.
///
/// # Errors
/// The kinematics' refusal of a limit (lower above upper).
pub fn with_limits(
    chain: &SerialChain,
    p: &SafetyParams,
) -> trocar_kinematics::Result<SerialChain> {
    let mut joints = chain.joints().to_vec();
    for (i, j) in joints.iter_mut().enumerate() {
        j.limits.lower = p.lower[i];
        j.limits.upper = p.upper[i];
        j.limits.velocity = p.velocity[i];
    }
    Ok(SerialChain::new(chain.name(), joints)?
        .with_base(chain.base())
        .with_effector(chain.effector()))
}

impl Arm {
    /// This arm with its room base moved to `room_base` (the model's own
    /// base kept), as `--suggest` tries it.
    #[must_use]
    pub fn moved_to(&self, room_base: UnitDualQuaternion) -> Self {
        let mut a = self.clone();
        a.room_base = room_base;
        a.chain
            .set_base((room_base * self.model_base).renormalize());
        a
    }
}

/// The RCM controller settings of a controller instance's `[config]`, as
/// its plugin resolves them (`trocar_plugin_support::RcmSettings`, plus the
/// camera controller's `evasion_gain`).
fn controller_config(config: &toml::Table, rate_hz: f64) -> std::result::Result<RcmConfig, String> {
    let settings: trocar_plugin_support::RcmSettings = toml::Value::Table(config.clone())
        .try_into()
        .map_err(|e: toml::de::Error| e.message().to_string())?;
    let evasion_gain = match config.get("evasion_gain") {
        None => None,
        Some(toml::Value::Float(f)) => Some(*f),
        #[allow(clippy::cast_precision_loss)]
        Some(toml::Value::Integer(i)) => Some(*i as f64),
        Some(v) => return Err(format!("evasion_gain = {v}: give a number")),
    };
    Ok(RcmConfig {
        evasion: evasion_gain.filter(|g| *g > 0.0).map(|gain| Evasion {
            measure: Measure::InverseKappa,
            gradient: Gradient::Analytic,
            desired: 1.0,
            gain,
        }),
        ..settings.config_at(1.0 / rate_hz)
    })
}
