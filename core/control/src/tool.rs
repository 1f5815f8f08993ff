//! The tool controller's teleoperation layer (thesis, future work): a
//! surgical instrument held by a serial arm through its own trocar, moved by
//! the surgeon *in the endoscope image*.
//!
//! The hand's displacement (haptic device frame) is mapped into the image
//! frame of the camera (the camera arm's effector: x right, y down, z along
//! the view), scaled, and added to the tool tip's position in the room; the
//! tip target is then expressed as an RCM command `u = (α, β, γ, z)` of the
//! tool's own trocar frame and handed to the same RCM controller as the
//! camera's ([`crate::rcm::RcmController`]), with its constrained
//! interpolation. So moving the hand to the right moves the tool to the
//! right on the screen, whatever the arm's side of the table — the
//! mirrored-motion problem of thesis §1.2 solved in software.
//!
//! The clutch is incremental, as on the dVRK: while it is held the tip
//! follows `tip₀ + s·R_cam·M·(hand − hand₀)`, with `hand₀` and `tip₀` taken
//! when it was pressed; released, the target stays; pressed again, the
//! motion continues from where the target is — no jump.

use trocar_dq::{Quaternion, UnitDualQuaternion};

use crate::error::positive;
use crate::rcm::CameraCommand;
use crate::{Error, Result};

/// How hand motion becomes tip motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolMapping {
    /// Tip metres per hand metre (motion scaling; 0.2–0.5 is usual).
    pub scale: f64,
    /// The device axes in the image frame: row `i` is image axis `i`
    /// (x right, y down, z into the scene) as a combination of device
    /// axes. The default is the Omega 7's (x toward the user, y right, z
    /// up): right = +y, down = −z, into the scene = −x.
    pub device_to_image: [[f64; 3]; 3],
    /// The shallowest tip depth past the trocar, m: the instrument never
    /// leaves its port.
    pub min_depth: f64,
    /// The deepest, m.
    pub max_depth: f64,
    /// The largest shaft tilt from the trocar frame's z axis, rad.
    pub max_tilt: f64,
}

impl Default for ToolMapping {
    fn default() -> Self {
        Self {
            scale: 0.3,
            device_to_image: [[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]],
            min_depth: 0.01,
            max_depth: 0.25,
            max_tilt: 1.0,
        }
    }
}

/// The surgeon's hand, one sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Hand {
    /// Position in the device frame, m.
    pub position: [f64; 3],
    /// Wrist roll, rad (becomes the instrument's roll).
    pub roll: f64,
    /// Gripper opening, 0 (closed) … 1 (open); passed to the driver.
    pub grip: f64,
    /// Clutch held.
    pub clutch: bool,
}

#[derive(Debug, Clone, Copy)]
struct Clutch {
    hand: [f64; 3],
    roll: f64,
    tip: [f64; 3],
    tool_roll: f64,
}

/// The teleoperation state of one instrument.
#[derive(Debug, Clone)]
pub struct ToolTeleop {
    mapping: ToolMapping,
    /// The instrument's trocar frame in the room (its RCM pose).
    rcm: UnitDualQuaternion,
    /// The tip target in the room, m.
    tip: [f64; 3],
    roll: f64,
    grip: f64,
    clutch: Option<Clutch>,
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

impl ToolTeleop {
    /// A teleoperation whose instrument goes through the trocar frame `rcm`
    /// (room frame) and starts with its tip at `depth` along the trocar's z.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a non-positive scale or depth bounds
    /// out of order, a tilt outside (0, π/2), a non-finite mapping.
    pub fn new(mapping: ToolMapping, rcm: UnitDualQuaternion, depth: f64) -> Result<Self> {
        positive("motion scale", mapping.scale)?;
        positive("minimum depth", mapping.min_depth)?;
        if !(mapping.max_depth > mapping.min_depth && mapping.max_depth.is_finite()) {
            return Err(Error::InvalidParameter {
                name: "maximum depth",
                value: mapping.max_depth,
                expected: "finite and above the minimum depth",
            });
        }
        if !(mapping.max_tilt > 0.0 && mapping.max_tilt < std::f64::consts::FRAC_PI_2) {
            return Err(Error::InvalidParameter {
                name: "maximum tilt",
                value: mapping.max_tilt,
                expected: "in (0, π/2) rad",
            });
        }
        if mapping
            .device_to_image
            .iter()
            .flatten()
            .any(|v| !v.is_finite())
        {
            return Err(Error::InvalidParameter {
                name: "device_to_image",
                value: f64::NAN,
                expected: "finite entries",
            });
        }
        let d = depth.clamp(mapping.min_depth, mapping.max_depth);
        let tip = rcm.transform_point([0.0, 0.0, d]);
        Ok(Self {
            mapping,
            rcm,
            tip,
            roll: 0.0,
            grip: 0.0,
            clutch: None,
        })
    }

    /// The tip target in the room, m.
    #[must_use]
    pub fn tip_target(&self) -> [f64; 3] {
        self.tip
    }

    /// The gripper command, 0 … 1.
    #[must_use]
    pub fn grip(&self) -> f64 {
        self.grip
    }

    /// Whether the clutch is engaged.
    #[must_use]
    pub fn engaged(&self) -> bool {
        self.clutch.is_some()
    }

    /// The hand displacement `d` (device frame, m) in the room, for the
    /// camera pose `camera` (room frame): `R_cam · M · d`, unscaled.
    #[must_use]
    pub fn hand_to_room(&self, camera: &UnitDualQuaternion, d: [f64; 3]) -> [f64; 3] {
        let m = &self.mapping.device_to_image;
        let img = [
            m[0][0] * d[0] + m[0][1] * d[1] + m[0][2] * d[2],
            m[1][0] * d[0] + m[1][1] * d[1] + m[1][2] * d[2],
            m[2][0] * d[0] + m[2][1] * d[1] + m[2][2] * d[2],
        ];
        camera.rotation().rotate(img)
    }

    /// One sample of the hand with the camera at `camera` (room frame):
    /// updates the tip target and returns the RCM command of the
    /// instrument's trocar frame that puts the tip there (with the roll).
    ///
    /// # Errors
    /// [`Error::InvalidCommand`] for a non-finite hand sample or camera
    /// pose; nothing changes then.
    pub fn step(&mut self, hand: &Hand, camera: &UnitDualQuaternion) -> Result<CameraCommand> {
        let finite = hand.position.iter().all(|v| v.is_finite())
            && hand.roll.is_finite()
            && hand.grip.is_finite()
            && camera.vec8().iter().all(|v| v.is_finite());
        if !finite {
            return Err(Error::InvalidCommand {
                reason: "hand sample or camera pose is not finite".into(),
            });
        }
        self.grip = hand.grip.clamp(0.0, 1.0);
        match (hand.clutch, self.clutch) {
            (true, None) => {
                self.clutch = Some(Clutch {
                    hand: hand.position,
                    roll: hand.roll,
                    tip: self.tip,
                    tool_roll: self.roll,
                });
            }
            (true, Some(c)) => {
                let d = self.hand_to_room(camera, sub(hand.position, c.hand));
                let s = self.mapping.scale;
                self.tip = self.bounded(add(c.tip, [s * d[0], s * d[1], s * d[2]]));
                self.roll = c.tool_roll + (hand.roll - c.roll);
            }
            (false, _) => self.clutch = None,
        }
        Ok(self.command())
    }

    /// The RCM command of the current target.
    #[must_use]
    pub fn command(&self) -> CameraCommand {
        let local = self.rcm.conjugate().transform_point(self.tip);
        let mut u = CameraCommand::toward(local);
        u.u_gamma = self.roll;
        u
    }

    /// Keeps a tip target within the depth and tilt bounds: the closest
    /// point of the allowed cone section, along the ray and in angle.
    fn bounded(&self, p: [f64; 3]) -> [f64; 3] {
        let m = &self.mapping;
        let local = self.rcm.conjugate().transform_point(p);
        let d = norm(local);
        let mut dir = if d > 0.0 {
            [local[0] / d, local[1] / d, local[2] / d]
        } else {
            [0.0, 0.0, 1.0]
        };
        let tilt = dir[2].clamp(-1.0, 1.0).acos();
        if tilt > m.max_tilt {
            let h = (dir[0] * dir[0] + dir[1] * dir[1]).sqrt();
            let (sx, sy) = if h > 0.0 {
                (dir[0] / h, dir[1] / h)
            } else {
                (1.0, 0.0)
            };
            let (st, ct) = m.max_tilt.sin_cos();
            dir = [sx * st, sy * st, ct];
        }
        let d = d.clamp(m.min_depth, m.max_depth);
        let back = [dir[0] * d, dir[1] * d, dir[2] * d];
        self.rcm.transform_point(back)
    }
}

/// The rotation taking the z axis to the unit vector `v` with the least
/// turn (for shaft frames in tests and plots).
#[must_use]
pub fn z_to(v: [f64; 3]) -> Quaternion {
    let n = norm(v);
    if n == 0.0 {
        return Quaternion::ONE;
    }
    let v = [v[0] / n, v[1] / n, v[2] / n];
    let axis = [-v[1], v[0], 0.0];
    let s = norm(axis);
    if s < 1e-15 {
        return if v[2] > 0.0 {
            Quaternion::ONE
        } else {
            Quaternion::from_axis_angle([1.0, 0.0, 0.0], std::f64::consts::PI)
        };
    }
    Quaternion::from_axis_angle([axis[0] / s, axis[1] / s, 0.0], s.atan2(v[2]))
}
