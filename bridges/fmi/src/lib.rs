#![doc = include_str!("../README.md")]

pub mod binding;
#[expect(
    unsafe_code,
    reason = "the FMI C interface: library loading, symbols, callbacks; every block has a SAFETY line"
)]
pub mod ffi;
pub mod model;
pub mod package;
pub mod simulate;

use std::path::PathBuf;

pub use ffi::exchange::EventUpdate;
pub use ffi::instance::{Fmu, Instance, StepOutcome};
pub use model::{Causality, FmiVersion, Interface, ModelDescription, Value, VarType, Variable};

/// Why an FMU could not be opened, loaded or run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The file is missing or unreadable.
    #[error("{}: {message}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// Not a zip archive.
    #[error("{}: not an FMU: an FMU is a zip archive, and this file does not start like one (first bytes {magic})", path.display())]
    NotZip {
        /// The file.
        path: PathBuf,
        /// Its first bytes, in hex.
        magic: String,
    },
    /// The zip has no `modelDescription.xml` at its top.
    #[error("{}: not an FMU: there is no modelDescription.xml at the archive's top level{}", path.display(), if found.is_empty() { String::new() } else { format!(" (it holds: {found})") })]
    NoModelDescription {
        /// The file.
        path: PathBuf,
        /// The first entries it does hold.
        found: String,
    },
    /// `modelDescription.xml` does not parse or is not FMI 2.0/3.0.
    #[error("modelDescription.xml: {0}")]
    ModelDescription(String),
    /// The FMU has neither a co-simulation nor a model-exchange interface.
    #[error("{model}: the FMU has neither <CoSimulation> nor <ModelExchange>; trocar runs those two interfaces{}", if *scheduled { " (this one is scheduled execution only)" } else { "" })]
    NoInterface {
        /// The model name.
        model: String,
        /// Whether it has scheduled execution instead.
        scheduled: bool,
    },
    /// The FMU lacks the interface asked for.
    #[error(
        "{model}: the FMU has no {interface} interface; run it with the one it has (trocar fmu info lists them)"
    )]
    NoSuchInterface {
        /// The model name.
        model: String,
        /// "co-simulation" or "model exchange".
        interface: &'static str,
    },
    /// No binary for this platform.
    #[error("{model}: no binary for this platform: expected {expected}{}", if found.is_empty() { " (the FMU has no binaries/ at all: a source-only FMU must be compiled first)".to_string() } else { format!(" (the FMU has binaries for: {found})") })]
    NoBinary {
        /// The model name.
        model: String,
        /// The path looked for, inside the FMU.
        expected: String,
        /// The platforms the FMU has.
        found: String,
    },
    /// The binary is for another platform.
    #[error("{}: the binary is not a shared library for this platform ({})", path.display(), what)]
    WrongPlatform {
        /// The binary.
        path: PathBuf,
        /// What it is instead.
        what: String,
    },
    /// The dynamic loader refused the binary.
    #[error("{}: cannot load the FMU's binary: {message}", library.display())]
    Load {
        /// The binary.
        library: PathBuf,
        /// The loader's message.
        message: String,
    },
    /// The binary lacks a function of the interface.
    #[error("{}: the FMU's binary does not export {symbol}, which the FMI interface it is run with requires", library.display())]
    MissingSymbol {
        /// The binary.
        library: PathBuf,
        /// The function.
        symbol: String,
    },
    /// `fmi2Instantiate` / `fmi3InstantiateCoSimulation` returned null.
    #[error(
        "{instance}: the FMU refused to instantiate{}",
        messages_suffix(messages)
    )]
    Instantiate {
        /// The instance name.
        instance: String,
        /// What the FMU logged.
        messages: Vec<String>,
    },
    /// A call returned Error or Fatal (or Discard where that is not allowed).
    #[error("{instance}: {function} returned {status}{}{}", at.map(|t| format!(" at t = {t}")).unwrap_or_default(), messages_suffix(messages))]
    Status {
        /// The instance name.
        instance: String,
        /// The function.
        function: &'static str,
        /// "Error", "Fatal", "Discard".
        status: &'static str,
        /// The communication point, for doStep.
        at: Option<f64>,
        /// What the FMU logged.
        messages: Vec<String>,
    },
    /// A variable name that is not in the model.
    #[error("{model} has no variable \"{name}\" (some it has: {known})")]
    NoSuchVariable {
        /// The model name.
        model: String,
        /// The name asked for.
        name: String,
        /// Nearby names.
        known: String,
    },
    /// A value of the wrong type, or for a variable that cannot take it.
    #[error("{0}")]
    Value(String),
    /// The instance failed earlier and is not called again.
    #[error("{instance}: the FMU failed earlier ({cause}); it is not called again")]
    Failed {
        /// The instance name.
        instance: String,
        /// The earlier failure.
        cause: String,
    },
}

fn messages_suffix(m: &[String]) -> String {
    if m.is_empty() {
        String::new()
    } else {
        format!("; the FMU said: {}", m.join(" | "))
    }
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
