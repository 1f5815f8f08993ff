#![doc = include_str!("../README.md")]

pub mod bus;
pub mod distributed;
#[expect(
    unsafe_code,
    reason = "loading plugin libraries and the ABI callbacks; every block has a SAFETY line"
)]
mod ffi;
mod host;
pub mod safety;
pub mod workspace;

use std::fmt;
use std::path::PathBuf;

pub use ffi::{LoadError, PluginInfo, PluginInstance, PluginLibrary, PortInfo};
pub use host::{
    Checked, Guard, InstanceFault, Prepared, Progress, RunOptions, RunReport, SafetySummary, check,
    discover, find_plugin, plugin_file_name, plugin_search_path, prepare, prepare_node,
};
pub use workspace::{ClockMode, Location, Workspace};

/// One problem with a workspace, where it is and what to do.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    /// The file at fault.
    pub file: PathBuf,
    /// Line and column, when known.
    pub at: Option<Location>,
    /// What is wrong and what to do.
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.at {
            Some(l) => write!(
                f,
                "{}:{}:{}: {}",
                self.file.display(),
                l.line,
                l.column,
                self.message
            ),
            None => write!(f, "{}: {}", self.file.display(), self.message),
        }
    }
}

/// Every problem found, in file order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problems(pub Vec<Problem>);

impl Problems {
    pub(crate) fn one(p: Problem) -> Self {
        Self(vec![p])
    }
}

impl fmt::Display for Problems {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, p) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{p}")?;
        }
        Ok(())
    }
}

impl std::error::Error for Problems {}
