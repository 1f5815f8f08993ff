//! The one error type of this crate.

use std::path::PathBuf;

/// Everything that can go wrong building or evaluating a chain.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A configuration has the wrong number of joint values.
    #[error("expected {expected} joint values, got {got}")]
    WrongJointCount {
        /// The chain's number of joints.
        expected: usize,
        /// The number given.
        got: usize,
    },
    /// A joint value is NaN or infinite.
    #[error("joint value {index} ({name}) is {value}, not a finite number")]
    NonFinite {
        /// Index of the joint, from 0.
        index: usize,
        /// Name of the joint.
        name: String,
        /// The value given.
        value: f64,
    },
    /// A joint value lies outside its position limits.
    #[error("joint {name} at {position} is outside its limits [{lower}, {upper}]")]
    OutOfLimits {
        /// Name of the joint.
        name: String,
        /// The value given.
        position: f64,
        /// Lower position limit.
        lower: f64,
        /// Upper position limit.
        upper: f64,
    },
    /// A chain needs at least one joint.
    #[error("a serial chain needs at least one movable joint")]
    EmptyChain,
    /// A joint's description does not make sense (zero axis, limits upside down…).
    #[error("joint {name}: {reason}")]
    InvalidJoint {
        /// Name of the joint.
        name: String,
        /// What is wrong.
        reason: String,
    },
    /// A robot file could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why it could not be read.
        source: std::io::Error,
    },
    /// A robot file is malformed or incomplete.
    #[error("{}:{line}:{column}: {message}", path.display())]
    RobotFile {
        /// The file.
        path: PathBuf,
        /// 1-based line of the offending item.
        line: usize,
        /// 1-based column of the offending item.
        column: usize,
        /// What is wrong and, where it helps, what to write instead.
        message: String,
    },
    /// A URDF file is not valid XML or not a valid URDF.
    #[error("{}: not a valid URDF: {message}", path.display())]
    UrdfParse {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// A URDF names no such link.
    #[error("{}: no link named `{link}` (links: {known})", path.display())]
    UrdfUnknownLink {
        /// The file.
        path: PathBuf,
        /// The link asked for.
        link: String,
        /// The links the file has.
        known: String,
    },
    /// The tip link is not below the base link.
    #[error("{}: no serial path from link `{base}` to link `{tip}`: `{tip}` is not a descendant of `{base}`", path.display())]
    UrdfNoPath {
        /// The file.
        path: PathBuf,
        /// Base link.
        base: String,
        /// Tip link.
        tip: String,
    },
    /// The path from base to tip has only fixed joints.
    #[error("{}: the path from `{base}` to `{tip}` has no movable joint", path.display())]
    UrdfNoJoints {
        /// The file.
        path: PathBuf,
        /// Base link.
        base: String,
        /// Tip link.
        tip: String,
    },
    /// The base or tip link cannot be chosen without help.
    #[error("{}: {message}", path.display())]
    UrdfAmbiguous {
        /// The file.
        path: PathBuf,
        /// Which links are candidates and the flag that picks one.
        message: String,
    },
    /// A model file that is not a regular file, or too large to be one.
    #[error("{}: {message}", path.display())]
    ModelFile {
        /// The file.
        path: PathBuf,
        /// What is wrong and what to do.
        message: String,
    },
    /// A URDF joint names a link that does not exist, or a URDF still has
    /// xacro expressions in it.
    #[error("{}: {message}", path.display())]
    UrdfInvalid {
        /// The file.
        path: PathBuf,
        /// What is wrong and what to do.
        message: String,
    },
    /// A joint on the path is of a type a serial chain cannot have.
    #[error("{}: joint `{joint}` has type `{kind}`; only revolute, continuous, prismatic and fixed joints can be on the path", path.display())]
    UrdfJointType {
        /// The file.
        path: PathBuf,
        /// The joint.
        joint: String,
        /// Its type.
        kind: String,
    },
    /// A robot's registered trocar (`trocar = { point = … }`) is malformed
    /// or does not fit the robot.
    #[error("{0}")]
    Trocar(String),
}

/// This crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
