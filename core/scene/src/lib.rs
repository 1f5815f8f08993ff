#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

pub mod abdomen;
pub mod body;
pub mod camera;
pub mod foxglove;
mod geometry;
pub mod render;
pub mod room;
pub mod schemas;
mod texture;
pub mod urdf_body;
mod urdf_export;

pub use urdf_export::{rpy, to_urdf};

/// What can go wrong making a scene.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The URDF could not be written.
    #[error("cannot write the URDF: {0}")]
    Urdf(String),
}
