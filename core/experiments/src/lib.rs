#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

pub mod contact_sheet;
pub mod controllers;
pub mod helix;
pub mod log_info;
pub mod plot;
pub mod qp;
pub mod rcm;
pub mod report;
pub mod room_view;
pub mod target_task;

use std::path::PathBuf;

/// What can stop an experiment.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The robot model would not load.
    #[error(transparent)]
    Kinematics(#[from] trocar_kinematics::Error),
    /// A controller refused its parameters or input.
    #[error(transparent)]
    Control(#[from] trocar_control::Error),
    /// A figure could not be written.
    #[error(transparent)]
    Plot(#[from] plot::PlotError),
    /// The plot directory could not be created.
    #[error("cannot create plot directory {}: {source}", path.display())]
    PlotDir {
        /// The directory.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// This crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Creates `dir` (and parents) for figures.
///
/// # Errors
/// [`Error::PlotDir`].
pub fn ensure_dir(dir: &std::path::Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| Error::PlotDir {
        path: dir.to_path_buf(),
        source,
    })
}
