//! `modelDescription.xml` of FMI 2.0 and 3.0: the parts co-simulation
//! and model exchange need.

use crate::Error;

mod exchange;
mod variables;
pub use exchange::ModelExchange;
pub use variables::parse_value;
use variables::{variable2, variable3};

/// Which of an FMU's interfaces to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interface {
    /// Co-simulation: the FMU integrates itself (`doStep`).
    CoSimulation,
    /// Model exchange: the importer integrates the FMU's derivatives.
    ModelExchange,
}

impl Interface {
    /// "co-simulation" or "model exchange".
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::CoSimulation => "co-simulation",
            Self::ModelExchange => "model exchange",
        }
    }
}

/// The FMI version of an FMU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FmiVersion {
    /// FMI 2.0.
    V2,
    /// FMI 3.0.
    V3,
}

impl FmiVersion {
    /// "2.0" or "3.0".
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::V2 => "2.0",
            Self::V3 => "3.0",
        }
    }
}

/// A variable's base type. FMI 2.0 names first; FMI 3.0's `Float64`,
/// `Int32`, `Int64` map to the same value kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType {
    /// FMI 2.0 `Real`, FMI 3.0 `Float64`.
    Real,
    /// FMI 2.0 `Integer`, FMI 3.0 `Int32`.
    Integer,
    /// FMI 3.0 `Int64`.
    Int64,
    /// `Boolean`.
    Boolean,
    /// `String`.
    String,
    /// A type trocar reads from the description but does not exchange
    /// (FMI 3.0 `Float32`, `Int8`… `UInt64`, `Binary`, `Clock`,
    /// enumerations): its element name.
    Unsupported(&'static str),
}

impl VarType {
    /// The element name for `version`.
    #[must_use]
    pub fn name(self, version: FmiVersion) -> &'static str {
        match (self, version) {
            (Self::Real, FmiVersion::V2) => "Real",
            (Self::Real, FmiVersion::V3) => "Float64",
            (Self::Integer, FmiVersion::V2) => "Integer",
            (Self::Integer, FmiVersion::V3) => "Int32",
            (Self::Int64, _) => "Int64",
            (Self::Boolean, _) => "Boolean",
            (Self::String, _) => "String",
            (Self::Unsupported(n), _) => n,
        }
    }
}

/// A variable's causality.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// `parameter`.
    Parameter,
    /// `calculatedParameter`.
    CalculatedParameter,
    /// `structuralParameter` (FMI 3.0).
    StructuralParameter,
    /// `input`.
    Input,
    /// `output`.
    Output,
    /// `local` (the default).
    Local,
    /// `independent` (time).
    Independent,
}

/// A variable's variability.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    /// `constant`.
    Constant,
    /// `fixed`.
    Fixed,
    /// `tunable`.
    Tunable,
    /// `discrete`.
    Discrete,
    /// `continuous`.
    Continuous,
}

/// A variable's `initial` attribute.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Initial {
    /// `exact`.
    Exact,
    /// `approx`.
    Approx,
    /// `calculated`.
    Calculated,
}

/// A value of one of the exchanged types.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// Real / Float64.
    Real(f64),
    /// Integer / Int32 / Int64.
    Integer(i64),
    /// Boolean.
    Boolean(bool),
    /// String.
    String(String),
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Real(v) => write!(f, "{v}"),
            Self::Integer(v) => write!(f, "{v}"),
            Self::Boolean(v) => write!(f, "{v}"),
            Self::String(v) => write!(f, "{v:?}"),
        }
    }
}

/// One model variable.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    /// Its name.
    pub name: String,
    /// Its value reference (unique per base type in FMI 2.0, unique in 3.0).
    pub value_reference: u32,
    /// Its type.
    pub ty: VarType,
    /// Its causality.
    pub causality: Causality,
    /// Its variability.
    pub variability: Variability,
    /// Its `initial`, when given.
    pub initial: Option<Initial>,
    /// Its start value, when given.
    pub start: Option<Value>,
    /// Its description.
    pub description: String,
}

impl Variable {
    /// Whether `--set` may set it after instantiation (FMPy's rule, so that
    /// both tools set the same variables at the same moment).
    #[must_use]
    pub fn settable_in_instantiated(&self) -> bool {
        self.causality == Causality::Input
            || (self.variability != Variability::Constant
                && matches!(self.initial, Some(Initial::Exact | Initial::Approx)))
    }

    /// Whether it may be set in initialization mode (FMPy's rule).
    #[must_use]
    pub fn settable_in_initialization(&self) -> bool {
        self.causality == Causality::Input
            || (self.causality != Causality::Parameter && self.variability == Variability::Tunable)
            || (self.variability != Variability::Constant && self.initial == Some(Initial::Exact))
    }
}

/// `<DefaultExperiment>`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DefaultExperiment {
    /// `startTime`.
    pub start_time: Option<f64>,
    /// `stopTime`.
    pub stop_time: Option<f64>,
    /// `tolerance`.
    pub tolerance: Option<f64>,
    /// `stepSize`.
    pub step_size: Option<f64>,
}

/// `<CoSimulation>`.
#[derive(Debug, Clone, PartialEq)]
pub struct CoSimulation {
    /// `modelIdentifier`: the binary's file name without extension.
    pub model_identifier: String,
    /// `canHandleVariableCommunicationStepSize`.
    pub can_handle_variable_step: bool,
    /// `fixedInternalStepSize` (FMI 3.0).
    pub fixed_internal_step_size: Option<f64>,
}

/// The parsed `modelDescription.xml`.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelDescription {
    /// FMI 2.0 or 3.0.
    pub fmi_version: FmiVersion,
    /// `modelName`.
    pub model_name: String,
    /// FMI 2.0 `guid` / FMI 3.0 `instantiationToken`.
    pub guid: String,
    /// `description`.
    pub description: String,
    /// `generationTool`.
    pub generation_tool: String,
    /// The co-simulation interface, if the FMU has one.
    pub co_simulation: Option<CoSimulation>,
    /// The model-exchange interface, if the FMU has one.
    pub model_exchange: Option<ModelExchange>,
    /// FMI 3.0 scheduled execution's identifier, if any (listed only).
    pub scheduled_execution: Option<String>,
    /// `<DefaultExperiment>`.
    pub default_experiment: DefaultExperiment,
    /// The variables, in file order.
    pub variables: Vec<Variable>,
}

impl ModelDescription {
    /// The interface a run uses when none is asked for: co-simulation if
    /// the FMU has it, else model exchange (FMPy's choice).
    #[must_use]
    pub fn default_interface(&self) -> Option<Interface> {
        if self.co_simulation.is_some() {
            Some(Interface::CoSimulation)
        } else if self.model_exchange.is_some() {
            Some(Interface::ModelExchange)
        } else {
            None
        }
    }

    /// A variable by name.
    #[must_use]
    pub fn variable(&self, name: &str) -> Option<&Variable> {
        self.variables.iter().find(|v| v.name == name)
    }

    /// A variable by name, or an error naming the FMU's closest names.
    ///
    /// # Errors
    /// [`Error::NoSuchVariable`].
    pub fn require(&self, name: &str) -> Result<&Variable, Error> {
        self.variable(name).ok_or_else(|| {
            // The names closest in edit distance, so a typo shows its fix.
            let mut near: Vec<(usize, &str)> = self
                .variables
                .iter()
                .map(|v| (edit_distance(name, &v.name), v.name.as_str()))
                .collect();
            near.sort_by_key(|(d, _)| *d);
            Error::NoSuchVariable {
                model: self.model_name.clone(),
                name: name.to_string(),
                known: near
                    .iter()
                    .take(5)
                    .map(|(_, n)| *n)
                    .collect::<Vec<_>>()
                    .join(", "),
            }
        })
    }

    /// Parses the text of a `modelDescription.xml`.
    ///
    /// # Errors
    /// [`Error::ModelDescription`] with the line and what is wrong.
    pub fn parse(xml: &str) -> Result<Self, Error> {
        let doc =
            roxmltree::Document::parse(xml).map_err(|e| Error::ModelDescription(e.to_string()))?;
        let root = doc.root_element();
        if root.tag_name().name() != "fmiModelDescription" {
            return Err(Error::ModelDescription(format!(
                "the root element is <{}>, not <fmiModelDescription>",
                root.tag_name().name()
            )));
        }
        let at = |n: roxmltree::Node<'_, '_>, name: &str| n.attribute(name).map(str::to_string);
        let version = at(root, "fmiVersion").unwrap_or_default();
        let fmi_version = if version == "2.0" {
            FmiVersion::V2
        } else if version.starts_with("3.") {
            FmiVersion::V3
        } else {
            return Err(Error::ModelDescription(format!(
                "fmiVersion = \"{version}\": trocar reads FMI 2.0 and 3.0 (an FMI 1.0 FMU needs converting)"
            )));
        };
        let guid_attr = match fmi_version {
            FmiVersion::V2 => "guid",
            FmiVersion::V3 => "instantiationToken",
        };
        let guid = at(root, guid_attr).ok_or_else(|| {
            Error::ModelDescription(format!("<fmiModelDescription> has no {guid_attr}"))
        })?;
        let mut md = Self {
            fmi_version,
            model_name: at(root, "modelName").unwrap_or_default(),
            guid,
            description: at(root, "description").unwrap_or_default(),
            generation_tool: at(root, "generationTool").unwrap_or_default(),
            co_simulation: None,
            model_exchange: None,
            scheduled_execution: None,
            default_experiment: DefaultExperiment::default(),
            variables: Vec::new(),
        };
        for child in root.children().filter(roxmltree::Node::is_element) {
            let line = doc.text_pos_at(child.range().start).row;
            match child.tag_name().name() {
                "CoSimulation" => {
                    md.co_simulation = Some(CoSimulation {
                        model_identifier: at(child, "modelIdentifier").ok_or_else(|| {
                            Error::ModelDescription(format!(
                                "line {line}: <CoSimulation> has no modelIdentifier"
                            ))
                        })?,
                        can_handle_variable_step: parse_bool(
                            child.attribute("canHandleVariableCommunicationStepSize"),
                        )
                        .unwrap_or(false),
                        fixed_internal_step_size: real_attr(child, "fixedInternalStepSize", line)?,
                    });
                }
                "ScheduledExecution" => md.scheduled_execution = at(child, "modelIdentifier"),
                "DefaultExperiment" => {
                    md.default_experiment = DefaultExperiment {
                        start_time: real_attr(child, "startTime", line)?,
                        stop_time: real_attr(child, "stopTime", line)?,
                        tolerance: real_attr(child, "tolerance", line)?,
                        step_size: real_attr(child, "stepSize", line)?,
                    };
                }
                "ModelVariables" => {
                    for v in child.children().filter(roxmltree::Node::is_element) {
                        let line = doc.text_pos_at(v.range().start).row;
                        md.variables.push(match fmi_version {
                            FmiVersion::V2 => variable2(v, line)?,
                            FmiVersion::V3 => variable3(v, line)?,
                        });
                    }
                }
                _ => {}
            }
        }
        md.model_exchange = exchange::parse(&doc, &md)?;
        Ok(md)
    }
}

/// Levenshtein distance (by characters).
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut prev = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let cur = row[j + 1];
            row[j + 1] = (prev + usize::from(ca != *cb)).min(row[j] + 1).min(cur + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

fn parse_bool(s: Option<&str>) -> Option<bool> {
    match s? {
        "true" | "1" => Some(true),
        "false" | "0" => Some(false),
        _ => None,
    }
}

fn real_attr(n: roxmltree::Node<'_, '_>, name: &str, line: u32) -> Result<Option<f64>, Error> {
    n.attribute(name)
        .map(|s| {
            s.trim().parse::<f64>().map_err(|_| {
                Error::ModelDescription(format!("line {line}: {name}=\"{s}\" is not a number"))
            })
        })
        .transpose()
}

#[cfg(test)]
#[path = "model_tests.rs"]
mod tests;
