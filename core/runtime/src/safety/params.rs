//! A robot's safety parameters: the `[robots.safety]` table resolved over
//! the model's limits and the defaults (`docs/safety.md`).

use trocar_kinematics::SerialChain;

/// Where the robot's remote center of motion is, for the RCM bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RcmSetting {
    /// No RCM check (an arm that holds nothing through a trocar).
    Off,
    /// The effector origin at the robot's `initial_joints` (what the RCM
    /// controllers take as `x_rcm`); without them, at the first joint state.
    Start,
    /// A fixed point, m, in the room's frame (the robot's own base frame
    /// when it has no `base`): `rcm = [x, y, z]`.
    Point([f64; 3]),
    /// The robot's registered trocar (`trocar = { point = … }`, as `trocar
    /// register trocar --write` stores it), room frame, m: what the RCM
    /// controllers use when `rcm` is not given.
    Registered([f64; 3]),
}

/// How the first engage happens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EngageMode {
    /// The first fresh command engages (simulations, scripted runs). Every
    /// later engage (after a hold or a reset) still needs a command.
    Auto,
    /// Only an explicit [`trocar_msg::SafetyAction::Engage`] engages.
    Command,
}

/// A robot's safety parameters, resolved (defaults filled in, limits
/// taken from the model where the workspace gives none).
#[derive(Debug, Clone, PartialEq)]
pub struct SafetyParams {
    /// Lowest joint positions.
    pub lower: Vec<f64>,
    /// Highest joint positions.
    pub upper: Vec<f64>,
    /// Largest joint speeds (> 0).
    pub velocity: Vec<f64>,
    /// Largest joint accelerations, when configured.
    pub acceleration: Option<Vec<f64>>,
    /// No fresh command (or controller input) for this long → HOLD, s.
    pub stale_command_s: f64,
    /// No joint state for this long → FAULT, s.
    pub driver_timeout_s: f64,
    /// The RCM.
    pub rcm: RcmSetting,
    /// Largest predicted RCM error of a sent step, m.
    pub rcm_bound_m: f64,
    /// Largest distance between the measured and the commanded effector, m.
    pub tracking_bound_m: f64,
    /// Smallest singular value of the commanded configuration's twist
    /// Jacobian; below it (and getting smaller) the step is refused.
    pub singularity_sigma_min: f64,
    /// How the first engage happens.
    pub engage: EngageMode,
    /// Length of the instrument shaft behind the effector tip, m (for the
    /// inter-robot distance check; robots with `rcm = "off"` have none).
    pub shaft_length_m: f64,
    /// Smallest allowed distance between this shaft and another robot's, m.
    pub shaft_margin_m: f64,
    /// Fastest jaw opening speed forwarded, fraction per second.
    pub gripper_speed: f64,
    /// Largest lateral force on the abdominal wall, N, when the driver
    /// reports one (`trocar_force_n`, e.g. `driver-mujoco`); above it the
    /// robot holds. `None`: off.
    pub max_trocar_force_n: Option<f64>,
}

/// Default shaft length, m.
pub const DEFAULT_SHAFT_LENGTH_M: f64 = 0.3;
/// Default shaft margin, m.
pub const DEFAULT_SHAFT_MARGIN_M: f64 = 0.01;

/// Default largest force on the abdominal wall, N (docs/physics.md).
pub const DEFAULT_MAX_TROCAR_FORCE_N: f64 = 10.0;

/// Default fastest jaw speed, opening fraction per second.
pub const DEFAULT_GRIPPER_SPEED: f64 = 2.0;

/// Default stale-command period, ms.
pub const DEFAULT_STALE_COMMAND_MS: f64 = 50.0;
/// Default driver timeout, ms.
pub const DEFAULT_DRIVER_TIMEOUT_MS: f64 = 100.0;
/// Default RCM bound, m.
pub const DEFAULT_RCM_BOUND_M: f64 = 0.002;
/// Default tracking-error bound, m.
pub const DEFAULT_TRACKING_BOUND_M: f64 = 0.02;
/// Default singularity threshold (σ_min of the twist Jacobian).
pub const DEFAULT_SINGULARITY_SIGMA_MIN: f64 = 1e-3;

/// The effective parameters of a robot: its `[robots.safety]` table over
/// the model's limits and the defaults.
///
/// # Errors
/// What is missing or wrong, naming the field: a joint without a finite
/// position or velocity limit (in the model or the table), a list of the
/// wrong length, a bound that is not a positive number, an unknown word.
pub fn resolve(
    spec: &crate::workspace::SafetySpec,
    chain: &SerialChain,
) -> Result<SafetyParams, Vec<String>> {
    let n = chain.dof();
    let mut problems = Vec::new();
    let joints = chain.joints();
    let mut list = |name: &str, given: Option<&Vec<f64>>, model: &dyn Fn(usize) -> f64| {
        let v: Vec<f64> = match given {
            Some(v) if v.len() != n => {
                problems.push(format!(
                    "safety.{name}: {} values for a {n}-joint robot",
                    v.len()
                ));
                return vec![0.0; n];
            }
            Some(v) => v.clone(),
            None => (0..n).map(model).collect(),
        };
        for (i, x) in v.iter().enumerate() {
            if !x.is_finite() {
                problems.push(format!(
                    "joint {} ({}) has no finite {name} limit: give one in the robot file or in [robots.safety] {name} = [...]; a robot without limits is refused",
                    i + 1,
                    joints[i].name
                ));
                break;
            }
        }
        v
    };
    let lower = list("lower", spec.lower.as_ref(), &|i| joints[i].limits.lower);
    let upper = list("upper", spec.upper.as_ref(), &|i| joints[i].limits.upper);
    let velocity = list("velocity", spec.velocity.as_ref(), &|i| {
        joints[i].limits.velocity
    });
    let acceleration = spec
        .acceleration
        .as_ref()
        .map(|a| list("acceleration", Some(a), &|_| f64::INFINITY));
    // The table may tighten the model's limits, never widen them: a
    // supervisor that allows more than the robot was built for protects
    // nothing.
    for (name, given, wider, model) in [
        (
            "lower",
            spec.lower.is_some(),
            &lower,
            &(|i: usize| joints[i].limits.lower) as &dyn Fn(usize) -> f64,
        ),
        ("upper", spec.upper.is_some(), &upper, &|i| {
            joints[i].limits.upper
        }),
        ("velocity", spec.velocity.is_some(), &velocity, &|i| {
            joints[i].limits.velocity
        }),
    ] {
        if !given || wider.len() != n {
            continue;
        }
        for (i, x) in wider.iter().enumerate() {
            let m = model(i);
            let widens = m.is_finite() && if name == "lower" { *x < m } else { *x > m };
            if widens {
                problems.push(format!(
                    "safety.{name}: joint {} ({}) = {x} is {} the model's {m}: [robots.safety] may tighten a model's limits, never widen them",
                    i + 1,
                    joints[i].name,
                    if name == "lower" { "below" } else { "above" }
                ));
            }
        }
    }
    for (i, (lo, hi)) in lower.iter().zip(&upper).enumerate() {
        if lo > hi {
            problems.push(format!(
                "joint {}: lower limit {lo} is above the upper limit {hi}",
                i + 1
            ));
        }
    }
    for (name, v) in [
        ("velocity", Some(&velocity)),
        ("acceleration", acceleration.as_ref()),
    ] {
        if let Some(v) = v
            && v.iter().any(|x| *x <= 0.0)
        {
            problems.push(format!("safety.{name}: every limit must be > 0"));
        }
    }
    let mut positive = |name: &str, v: Option<f64>, default: f64, zero_ok: bool| -> f64 {
        let x = v.unwrap_or(default);
        if !(x.is_finite() && (x > 0.0 || zero_ok && x == 0.0)) {
            problems.push(format!(
                "safety.{name} = {x}: must be a {} number",
                if zero_ok { "non-negative" } else { "positive" }
            ));
        }
        x
    };
    let stale = positive(
        "stale_command_ms",
        spec.stale_command_ms,
        DEFAULT_STALE_COMMAND_MS,
        false,
    );
    let driver = positive(
        "driver_timeout_ms",
        spec.driver_timeout_ms,
        DEFAULT_DRIVER_TIMEOUT_MS,
        false,
    );
    let rcm_bound = positive(
        "rcm_bound_mm",
        spec.rcm_bound_mm,
        DEFAULT_RCM_BOUND_M * 1e3,
        false,
    );
    let tracking = positive(
        "tracking_bound_mm",
        spec.tracking_bound_mm,
        DEFAULT_TRACKING_BOUND_M * 1e3,
        false,
    );
    let sigma = positive(
        "singularity_sigma_min",
        spec.singularity_sigma_min,
        DEFAULT_SINGULARITY_SIGMA_MIN,
        true,
    );
    let shaft_length = positive(
        "shaft_length_mm",
        spec.shaft_length_mm,
        DEFAULT_SHAFT_LENGTH_M * 1e3,
        false,
    );
    let shaft_margin = positive(
        "shaft_margin_mm",
        spec.shaft_margin_mm,
        DEFAULT_SHAFT_MARGIN_M * 1e3,
        true,
    );
    let gripper_speed = positive(
        "gripper_speed",
        spec.gripper_speed,
        DEFAULT_GRIPPER_SPEED,
        true,
    );
    let max_force = positive(
        "max_trocar_force_n",
        spec.max_trocar_force_n,
        DEFAULT_MAX_TROCAR_FORCE_N,
        true,
    );
    let rcm = match &spec.rcm {
        None => RcmSetting::Start,
        Some(crate::workspace::RcmSpec::Word(w)) if w == "start" => RcmSetting::Start,
        Some(crate::workspace::RcmSpec::Word(w)) if w == "off" => RcmSetting::Off,
        Some(crate::workspace::RcmSpec::Word(w)) => {
            problems.push(format!(
                "safety.rcm = \"{w}\": write \"start\", \"off\" or [x, y, z] (m, base frame)"
            ));
            RcmSetting::Off
        }
        Some(crate::workspace::RcmSpec::Point(p)) => {
            if p.iter().all(|v| v.is_finite()) {
                RcmSetting::Point(*p)
            } else {
                problems.push("safety.rcm: the point must be finite".into());
                RcmSetting::Off
            }
        }
    };
    let engage = match spec.engage.as_deref() {
        None | Some("auto") => EngageMode::Auto,
        Some("command") => EngageMode::Command,
        Some(w) => {
            problems.push(format!(
                "safety.engage = \"{w}\": write \"auto\" or \"command\""
            ));
            EngageMode::Auto
        }
    };
    if !problems.is_empty() {
        return Err(problems);
    }
    Ok(SafetyParams {
        lower,
        upper,
        velocity,
        acceleration,
        stale_command_s: stale * 1e-3,
        driver_timeout_s: driver * 1e-3,
        rcm,
        rcm_bound_m: rcm_bound * 1e-3,
        tracking_bound_m: tracking * 1e-3,
        singularity_sigma_min: sigma,
        engage,
        shaft_length_m: shaft_length * 1e-3,
        shaft_margin_m: shaft_margin * 1e-3,
        gripper_speed,
        max_trocar_force_n: (max_force > 0.0).then_some(max_force),
    })
}

impl std::fmt::Display for SafetyParams {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let list = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.4}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        writeln!(f, "lower [{}]", list(&self.lower))?;
        writeln!(f, "upper [{}]", list(&self.upper))?;
        writeln!(f, "velocity [{}]", list(&self.velocity))?;
        match &self.acceleration {
            Some(a) => writeln!(f, "acceleration [{}]", list(a))?,
            None => writeln!(f, "acceleration (none)")?,
        }
        writeln!(
            f,
            "stale command {:.0} ms, driver timeout {:.0} ms (each at least two cycles)",
            self.stale_command_s * 1e3,
            self.driver_timeout_s * 1e3
        )?;
        match self.rcm {
            RcmSetting::Off => writeln!(f, "rcm off")?,
            RcmSetting::Start => writeln!(
                f,
                "rcm at the effector's start position, bound {:.2} mm",
                self.rcm_bound_m * 1e3
            )?,
            RcmSetting::Point(p) => writeln!(
                f,
                "rcm at [{:.4}, {:.4}, {:.4}] m, bound {:.2} mm",
                p[0],
                p[1],
                p[2],
                self.rcm_bound_m * 1e3
            )?,
            RcmSetting::Registered(p) => writeln!(
                f,
                "rcm at the registered trocar [{:.4}, {:.4}, {:.4}] m, bound {:.2} mm",
                p[0],
                p[1],
                p[2],
                self.rcm_bound_m * 1e3
            )?,
        }
        writeln!(
            f,
            "tracking bound {:.1} mm, singularity σ_min {:.1e}",
            self.tracking_bound_m * 1e3,
            self.singularity_sigma_min
        )?;
        if self.rcm != RcmSetting::Off {
            writeln!(
                f,
                "shaft {:.0} mm behind the tip, kept {:.1} mm from other shafts",
                self.shaft_length_m * 1e3,
                self.shaft_margin_m * 1e3
            )?;
        }
        writeln!(
            f,
            "jaw speed at most {} opening per second",
            self.gripper_speed
        )?;
        match self.max_trocar_force_n {
            Some(n) => writeln!(
                f,
                "abdominal wall force at most {n} N (where the driver reports it)"
            )?,
            None => writeln!(f, "abdominal wall force unlimited")?,
        }
        write!(
            f,
            "engage {}",
            match self.engage {
                EngageMode::Auto => "auto (first command), then by command",
                EngageMode::Command => "by command only",
            }
        )
    }
}
