//! The runtime's one error type, and the problems of a workspace file.

use std::fmt;
use std::path::PathBuf;

use crate::workspace::Location;

/// What went wrong in the runtime: a workspace with problems, a plugin
/// library that was refused, an instance whose `create` failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The workspace has problems, each with its file and line.
    #[error("{0}")]
    Workspace(Problems),
    /// The dynamic loader refused the file.
    #[error("{}: cannot load: {message}", path.display())]
    Open {
        /// The file.
        path: PathBuf,
        /// The loader's message.
        message: String,
    },
    /// The library has no `trocar_plugin_descriptor` symbol.
    #[error("{}: not a trocar plugin: it exports no `trocar_plugin_descriptor` symbol", path.display())]
    NoEntry {
        /// The file.
        path: PathBuf,
    },
    /// The plugin was built against another ABI major version.
    #[error("{}: plugin ABI version {plugin_major}.{plugin_minor} is not supported by this host (ABI {host_major}.{host_minor}); rebuild the plugin against trocar-plugin-api {host_major}.x", path.display())]
    AbiMismatch {
        /// The file.
        path: PathBuf,
        /// The plugin's major.
        plugin_major: u16,
        /// The plugin's minor.
        plugin_minor: u16,
        /// The host's major.
        host_major: u16,
        /// The host's minor.
        host_minor: u16,
    },
    /// The descriptor is malformed (null names, a short struct, bad UTF-8).
    #[error("{}: malformed plugin descriptor: {reason}", path.display())]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// An instance's `create` refused its configuration.
    #[error("instance `{instance}`: {reason}")]
    Create {
        /// The instance.
        instance: String,
        /// The plugin's reason.
        reason: String,
    },
}

/// The name the plugin-loading errors had before the runtime had one error
/// type; every variant of [`Error`] is available under it.
pub type LoadError = Error;

/// The runtime's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// The workspace problems, when this is [`Error::Workspace`].
    #[must_use]
    pub fn problems(&self) -> Option<&Problems> {
        match self {
            Self::Workspace(p) => Some(p),
            _ => None,
        }
    }
}

impl From<Problems> for Error {
    fn from(p: Problems) -> Self {
        Self::Workspace(p)
    }
}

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
