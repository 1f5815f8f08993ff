#![doc = include_str!("../README.md")]

#[expect(
    unsafe_code,
    reason = "MuJoCo's C library: loading, symbols, model and data pointers; every block has a SAFETY line"
)]
pub mod ffi;
pub mod find;
pub mod mjcf;
pub mod urdf;

use std::path::PathBuf;

pub use ffi::{Library, Sim};
pub use find::{LIBRARY_ENV, find_library, install_hint};
pub use mjcf::{Generated, ModelOptions, Wall, generate};
pub use urdf::{Inertial, urdf_inertials};

/// Why a model could not be generated, loaded or stepped.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// MuJoCo's library could not be found, opened or used.
    #[error("{}: {message}", path.display())]
    Library {
        /// The file tried.
        path: PathBuf,
        /// What went wrong, and what to do.
        message: String,
    },
    /// No library was found at all.
    #[error("MuJoCo's library was not found ({tried}): {hint}")]
    NotFound {
        /// Where it was looked for.
        tried: String,
        /// How to install it.
        hint: String,
    },
    /// MuJoCo refused the model.
    #[error("{}: MuJoCo refused the model: {message}", path.display())]
    Compile {
        /// The model file.
        path: PathBuf,
        /// MuJoCo's message.
        message: String,
    },
    /// A model option out of range.
    #[error("{0}")]
    Option(String),
    /// The model or its use is inconsistent.
    #[error("{0}")]
    Model(String),
}

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
