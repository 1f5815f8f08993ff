//! The surgeon's camera commands (§3.2.1) and their shaping before the
//! controller: per-axis gain, dead band and rate, and the input filter.

use trocar_dq::{Quaternion, UnitDualQuaternion};

use crate::error::non_negative;
use crate::{Error, Result};

/// The four camera commands of §3.2.1 (radians, metres).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CameraCommand {
    /// Up-down: rotation about the effector x axis.
    pub u_alpha: f64,
    /// Right-left: rotation about the effector y axis.
    pub u_beta: f64,
    /// Around-itself: rotation about the shaft (z).
    pub u_gamma: f64,
    /// In-out: translation along the shaft.
    pub u_z: f64,
}

impl CameraCommand {
    /// The commands as `[u_α, u_β, u_γ, u_z]`.
    #[must_use]
    pub const fn to_array(&self) -> [f64; 4] {
        [self.u_alpha, self.u_beta, self.u_gamma, self.u_z]
    }

    /// The commands from `[u_α, u_β, u_γ, u_z]`.
    #[must_use]
    pub const fn from_array(a: [f64; 4]) -> Self {
        Self {
            u_alpha: a[0],
            u_beta: a[1],
            u_gamma: a[2],
            u_z: a[3],
        }
    }

    pub(crate) fn check(&self) -> Result<()> {
        for (name, v) in ["u_alpha", "u_beta", "u_gamma", "u_z"]
            .into_iter()
            .zip(self.to_array())
        {
            if !v.is_finite() {
                return Err(Error::InvalidCommand {
                    reason: format!("{name} is {v}; commands must be finite numbers"),
                });
            }
        }
        Ok(())
    }

    /// The motion `r_x(u_α) r_y(u_β) r_z(u_γ) t_z(u_z)` relative to the RCM.
    #[must_use]
    pub fn motion(&self) -> UnitDualQuaternion {
        UnitDualQuaternion::from_rotation(self.rotation()) * tz(self.u_z)
    }

    /// `r_x(u_α) r_y(u_β) r_z(u_γ)`.
    #[must_use]
    pub fn rotation(&self) -> Quaternion {
        Quaternion::from_axis_angle([1.0, 0.0, 0.0], self.u_alpha)
            * Quaternion::from_axis_angle([0.0, 1.0, 0.0], self.u_beta)
            * Quaternion::from_axis_angle([0.0, 0.0, 1.0], self.u_gamma)
    }

    /// The commands that put the shaft point at depth `‖p‖` on the ray from
    /// the RCM through `p` (RCM frame, `p_z > 0`), with no roll: the inverse
    /// of [`CameraCommand::motion`] for `u_γ = 0`.
    #[must_use]
    pub fn toward(p: [f64; 3]) -> Self {
        let d = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        if d == 0.0 {
            return Self::default();
        }
        let v = [p[0] / d, p[1] / d, p[2] / d];
        Self {
            u_alpha: (-v[1]).atan2(v[2]),
            u_beta: v[0].clamp(-1.0, 1.0).asin(),
            u_gamma: 0.0,
            u_z: d,
        }
    }
}

pub(crate) fn tz(z: f64) -> UnitDualQuaternion {
    UnitDualQuaternion::from_translation([0.0, 0.0, z])
}

/// Shaping of one raw input axis into a command: `u = scale · dz(raw − bias)`
/// with a deadband `dz(v) = sign(v) max(|v| − deadband, 0)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisShaping {
    /// Multiplies the input after the deadband.
    pub scale: f64,
    /// Inputs within ±deadband of the bias give 0.
    pub deadband: f64,
}

impl Default for AxisShaping {
    fn default() -> Self {
        Self {
            scale: 1.0,
            deadband: 0.0,
        }
    }
}

/// Input filtering for the reference (§3.2.1: "bias, scaling, and so on";
/// `u(0) = 0` for all inputs). The bias is the first raw sample, so the
/// first command is exactly zero whatever the device reads at engage.
#[derive(Debug, Clone, PartialEq)]
pub struct InputFilter {
    axes: [AxisShaping; 4],
    bias: Option<[f64; 4]>,
}

impl InputFilter {
    /// One shaping per axis `[α, β, γ, z]`.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a non-finite scale or a negative or
    /// non-finite deadband.
    pub fn new(axes: [AxisShaping; 4]) -> Result<Self> {
        for a in &axes {
            if !a.scale.is_finite() {
                return Err(Error::InvalidParameter {
                    name: "input scale",
                    value: a.scale,
                    expected: "a finite number",
                });
            }
            non_negative("input deadband", a.deadband)?;
        }
        Ok(Self { axes, bias: None })
    }

    /// The command for a raw input sample; the first sample ever sets the
    /// bias and gives `u = 0`.
    ///
    /// # Errors
    /// [`Error::InvalidCommand`] for a non-finite sample (the bias is not
    /// taken from it).
    pub fn apply(&mut self, raw: [f64; 4]) -> Result<CameraCommand> {
        CameraCommand::from_array(raw).check()?;
        let bias = *self.bias.get_or_insert(raw);
        let u = std::array::from_fn(|i| {
            let v = raw[i] - bias[i];
            let a = self.axes[i];
            a.scale * v.signum() * (v.abs() - a.deadband).max(0.0)
        });
        Ok(CameraCommand::from_array(u))
    }

    /// Forgets the bias: the next sample becomes the new zero (re-engage).
    pub fn rebias(&mut self) {
        self.bias = None;
    }
}
