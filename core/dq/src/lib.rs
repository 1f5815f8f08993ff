#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

mod dual_quaternion;
mod quaternion;
mod unit;

pub use dual_quaternion::{DualQuaternion, Matrix8, Vector8, c8};
pub use quaternion::{Quaternion, c4, cross};
pub use unit::{NotUnit, UnitDualQuaternion};
