//! The CLI's error: one line that says what, where and what to do.

/// An error to print as `error: …` before exiting with status 1.
#[derive(Debug)]
pub(crate) struct CliError(pub(crate) String);

impl std::fmt::Display for CliError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl From<trocar_kinematics::Error> for CliError {
    fn from(e: trocar_kinematics::Error) -> Self {
        Self(e.to_string())
    }
}

/// The CLI's result type.
pub(crate) type CliResult<T = ()> = Result<T, CliError>;

impl From<trocar_experiments::Error> for CliError {
    fn from(e: trocar_experiments::Error) -> Self {
        Self(e.to_string())
    }
}

impl From<trocar_control::Error> for CliError {
    fn from(e: trocar_control::Error) -> Self {
        Self(e.to_string())
    }
}
