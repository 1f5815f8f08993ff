#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

mod controller;
pub mod decomposition;
mod error;
pub mod geometry;
mod gradient;
mod inverse;
mod laws;
mod nullspace;
pub mod qp;
mod qp_dense;
pub mod rcm;
pub mod tool;

/// The linear algebra crate the decompositions use, for their warm-start bases.
pub use nalgebra;

pub use controller::{Controller, StepReport, integrate_limited, limit_scale};
pub use error::{Error, Result};
pub use inverse::{Damped, Filtered, Inverse, MoorePenrose, RANK_TOLERANCE, Spectrum};
pub use laws::{
    Part, PartialController, PoseController, PoseError, TaskPriorityController, invariant_error,
    nearest_cover,
};
pub use nullspace::{
    Evasion, Gradient, Measure, NullspaceController, singularity_gradient,
    singularity_gradient_analytic, singularity_measure,
};
