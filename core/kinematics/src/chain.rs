//! Serial chains: joints, limits, and the frames between them.

use trocar_dq::{Quaternion, UnitDualQuaternion};

use crate::{Error, Result};

/// How a joint moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the joint axis; the joint value is an angle in radians.
    Revolute,
    /// Translation along the joint axis; the joint value is a length in metres.
    Prismatic,
}

/// Position and velocity limits of one joint, in the joint's units
/// (rad and rad/s, or m and m/s). Infinite values mean "no limit".
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lowest allowed position.
    pub lower: f64,
    /// Highest allowed position.
    pub upper: f64,
    /// Largest allowed speed (absolute value), > 0.
    pub velocity: f64,
}

impl JointLimits {
    /// No position limit, no velocity limit.
    pub const NONE: Self = Self {
        lower: f64::NEG_INFINITY,
        upper: f64::INFINITY,
        velocity: f64::INFINITY,
    };
}

/// The default encoder resolution λ (rad or m) where a model gives none: a
/// 22-bit absolute encoder on a revolute joint (2π / 2²² ≈ 1.5 µrad).
pub const DEFAULT_RESOLUTION: f64 = std::f64::consts::TAU / 4_194_304.0;

/// One movable joint of a serial chain.
///
/// The joint's motion happens in its *joint frame*: `before` takes the
/// previous link frame to it, the joint then rotates about (or translates
/// along) `axis`, and `after` takes the moved joint frame to this joint's
/// *link frame* (the DH frame `i`, or the URDF child link). So link frame `i`
/// is `link(i−1) · before · M(q) · after`, with `M(q)` the motion.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// The joint's name (from the file, or `joint<i>` from 1).
    pub name: String,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// The unit axis of motion, in the joint frame.
    pub axis: [f64; 3],
    /// From the previous link frame to the joint frame.
    pub before: UnitDualQuaternion,
    /// From the moved joint frame to this joint's link frame.
    pub after: UnitDualQuaternion,
    /// Position and velocity limits.
    pub limits: JointLimits,
    /// Encoder resolution λ (rad or m): a reading is only known within ±λ.
    pub resolution: f64,
}

impl Joint {
    /// The motion `M(q)` of this joint at value `q`.
    #[inline]
    #[must_use]
    pub fn motion(&self, q: f64) -> UnitDualQuaternion {
        match self.kind {
            JointKind::Revolute => {
                UnitDualQuaternion::from_rotation(Quaternion::from_axis_angle(self.axis, q))
            }
            JointKind::Prismatic => UnitDualQuaternion::from_translation([
                q * self.axis[0],
                q * self.axis[1],
                q * self.axis[2],
            ]),
        }
    }
}

/// A serial kinematic chain: a base frame, movable joints, an effector frame.
///
/// All poses are unit dual quaternions in metres and radians. The pose of the
/// effector in the base's reference frame (the "world" of the chain) is
/// `x = base · Πᵢ (beforeᵢ · Mᵢ(qᵢ) · afterᵢ) · effector`.
#[derive(Debug, Clone, PartialEq)]
pub struct SerialChain {
    name: String,
    base: UnitDualQuaternion,
    effector: UnitDualQuaternion,
    joints: Vec<Joint>,
    /// `fixed[i]`: everything between the motion of joint i−1 and that of
    /// joint i (`after[i−1] · before[i]`, with `base · before[0]` for i = 0).
    fixed: Vec<UnitDualQuaternion>,
    /// `after[n−1] · effector`.
    tail: UnitDualQuaternion,
}

impl SerialChain {
    /// A chain from its joints, with identity base and effector frames.
    ///
    /// # Errors
    /// [`Error::EmptyChain`] without joints; [`Error::InvalidJoint`] for a
    /// zero or non-finite axis, limits with `lower > upper`, a non-positive
    /// velocity limit or resolution.
    pub fn new(name: impl Into<String>, mut joints: Vec<Joint>) -> Result<Self> {
        if joints.is_empty() {
            return Err(Error::EmptyChain);
        }
        for j in &mut joints {
            let a = j.axis;
            let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
            if !(n.is_finite() && n > 1e-12) {
                return Err(invalid(j, format!("axis {a:?} has no direction")));
            }
            j.axis = [a[0] / n, a[1] / n, a[2] / n];
            let l = j.limits;
            if l.lower.is_nan() || l.upper.is_nan() || l.lower > l.upper {
                return Err(invalid(
                    j,
                    format!("lower limit {} is above upper limit {}", l.lower, l.upper),
                ));
            }
            if l.velocity.is_nan() || l.velocity <= 0.0 {
                return Err(invalid(
                    j,
                    format!("velocity limit {} must be > 0", l.velocity),
                ));
            }
            if !(j.resolution.is_finite() && j.resolution > 0.0) {
                return Err(invalid(
                    j,
                    format!(
                        "encoder resolution {} must be a positive number",
                        j.resolution
                    ),
                ));
            }
        }
        let mut chain = Self {
            name: name.into(),
            base: UnitDualQuaternion::IDENTITY,
            effector: UnitDualQuaternion::IDENTITY,
            joints,
            fixed: Vec::new(),
            tail: UnitDualQuaternion::IDENTITY,
        };
        chain.rebuild();
        Ok(chain)
    }

    fn rebuild(&mut self) {
        self.fixed.clear();
        let mut prev_after = self.base;
        for j in &self.joints {
            self.fixed.push((prev_after * j.before).renormalize());
            prev_after = j.after;
        }
        self.tail = (prev_after * self.effector).renormalize();
    }

    /// Sets the base frame: the pose of the chain's first frame in the
    /// reference frame all results are given in.
    #[must_use]
    pub fn with_base(mut self, base: UnitDualQuaternion) -> Self {
        self.set_base(base);
        self
    }

    /// Sets the effector frame: the pose of the effector in the last link frame.
    #[must_use]
    pub fn with_effector(mut self, effector: UnitDualQuaternion) -> Self {
        self.set_effector(effector);
        self
    }

    /// The same chain under another name.
    #[must_use]
    pub fn renamed(mut self, name: impl Into<String>) -> Self {
        self.name = name.into();
        self
    }

    /// Sets the base frame in place.
    pub fn set_base(&mut self, base: UnitDualQuaternion) {
        self.base = base;
        self.rebuild();
    }

    /// Sets the effector frame in place.
    pub fn set_effector(&mut self, effector: UnitDualQuaternion) {
        self.effector = effector;
        self.rebuild();
    }

    /// The chain's name.
    #[must_use]
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The base frame.
    #[must_use]
    pub fn base(&self) -> UnitDualQuaternion {
        self.base
    }

    /// The effector frame (in the last link frame).
    #[must_use]
    pub fn effector(&self) -> UnitDualQuaternion {
        self.effector
    }

    /// The joints, from base to tip.
    #[must_use]
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The number of joints `n`.
    #[must_use]
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Lower position limits.
    pub fn lower_limits(&self) -> impl Iterator<Item = f64> + '_ {
        self.joints.iter().map(|j| j.limits.lower)
    }

    /// Upper position limits.
    pub fn upper_limits(&self) -> impl Iterator<Item = f64> + '_ {
        self.joints.iter().map(|j| j.limits.upper)
    }

    /// Checks that `q` has one finite value per joint.
    ///
    /// # Errors
    /// [`Error::WrongJointCount`] or [`Error::NonFinite`].
    pub fn check_configuration(&self, q: &[f64]) -> Result<()> {
        self.check_len(q)?;
        for (i, (v, j)) in q.iter().zip(&self.joints).enumerate() {
            if !v.is_finite() {
                return Err(Error::NonFinite {
                    index: i,
                    name: j.name.clone(),
                    value: *v,
                });
            }
        }
        Ok(())
    }

    /// Checks [`SerialChain::check_configuration`] and that every value lies
    /// within its position limits.
    ///
    /// # Errors
    /// As `check_configuration`, and [`Error::OutOfLimits`].
    pub fn check_within_limits(&self, q: &[f64]) -> Result<()> {
        self.check_configuration(q)?;
        for (v, j) in q.iter().zip(&self.joints) {
            if *v < j.limits.lower || *v > j.limits.upper {
                return Err(Error::OutOfLimits {
                    name: j.name.clone(),
                    position: *v,
                    lower: j.limits.lower,
                    upper: j.limits.upper,
                });
            }
        }
        Ok(())
    }

    #[inline]
    pub(crate) fn check_len(&self, q: &[f64]) -> Result<()> {
        if q.len() == self.joints.len() {
            Ok(())
        } else {
            Err(Error::WrongJointCount {
                expected: self.joints.len(),
                got: q.len(),
            })
        }
    }

    #[inline]
    pub(crate) fn fixed(&self) -> &[UnitDualQuaternion] {
        &self.fixed
    }

    #[inline]
    pub(crate) fn tail(&self) -> UnitDualQuaternion {
        self.tail
    }
}

fn invalid(j: &Joint, reason: String) -> Error {
    Error::InvalidJoint {
        name: j.name.clone(),
        reason,
    }
}
