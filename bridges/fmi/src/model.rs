//! `modelDescription.xml` of FMI 2.0 and 3.0: the parts co-simulation needs.

use crate::Error;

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
    /// The model-exchange interface's identifier, if any (listed by
    /// `trocar fmu info`, not run).
    pub model_exchange: Option<String>,
    /// FMI 3.0 scheduled execution's identifier, if any (listed only).
    pub scheduled_execution: Option<String>,
    /// `<DefaultExperiment>`.
    pub default_experiment: DefaultExperiment,
    /// The variables, in file order.
    pub variables: Vec<Variable>,
}

impl ModelDescription {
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
                "ModelExchange" => md.model_exchange = at(child, "modelIdentifier"),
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

fn causality(s: Option<&str>, line: u32) -> Result<Causality, Error> {
    Ok(match s.unwrap_or("local") {
        "parameter" => Causality::Parameter,
        "calculatedParameter" => Causality::CalculatedParameter,
        "structuralParameter" => Causality::StructuralParameter,
        "input" => Causality::Input,
        "output" => Causality::Output,
        "local" => Causality::Local,
        "independent" => Causality::Independent,
        o => {
            return Err(Error::ModelDescription(format!(
                "line {line}: unknown causality \"{o}\""
            )));
        }
    })
}

fn variability(s: Option<&str>, default: Variability, line: u32) -> Result<Variability, Error> {
    Ok(match s {
        None => default,
        Some("constant") => Variability::Constant,
        Some("fixed") => Variability::Fixed,
        Some("tunable") => Variability::Tunable,
        Some("discrete") => Variability::Discrete,
        Some("continuous") => Variability::Continuous,
        Some(o) => {
            return Err(Error::ModelDescription(format!(
                "line {line}: unknown variability \"{o}\""
            )));
        }
    })
}

fn initial(s: Option<&str>, line: u32) -> Result<Option<Initial>, Error> {
    Ok(match s {
        None => None,
        Some("exact") => Some(Initial::Exact),
        Some("approx") => Some(Initial::Approx),
        Some("calculated") => Some(Initial::Calculated),
        Some(o) => {
            return Err(Error::ModelDescription(format!(
                "line {line}: unknown initial \"{o}\""
            )));
        }
    })
}

/// Parses a start value given as text.
///
/// # Errors
/// A message saying why `s` is not a value of `ty`.
pub fn parse_value(ty: VarType, s: &str) -> Result<Value, String> {
    let t = s.trim();
    match ty {
        VarType::Real => t
            .parse::<f64>()
            .map(Value::Real)
            .map_err(|_| format!("\"{s}\" is not a real number")),
        VarType::Integer => t
            .parse::<i32>()
            .map(|v| Value::Integer(i64::from(v)))
            .map_err(|_| format!("\"{s}\" is not a 32-bit integer")),
        VarType::Int64 => t
            .parse::<i64>()
            .map(Value::Integer)
            .map_err(|_| format!("\"{s}\" is not a 64-bit integer")),
        VarType::Boolean => match t {
            "true" | "1" | "True" => Ok(Value::Boolean(true)),
            "false" | "0" | "False" => Ok(Value::Boolean(false)),
            _ => Err(format!("\"{s}\" is not a Boolean (true/false, 1/0)")),
        },
        VarType::String => Ok(Value::String(s.to_string())),
        VarType::Unsupported(n) => {
            Err(format!("variables of type {n} are not exchanged by trocar"))
        }
    }
}

fn base(
    v: roxmltree::Node<'_, '_>,
    ty: VarType,
    default_var: Variability,
    line: u32,
) -> Result<Variable, Error> {
    let name = v.attribute("name").ok_or_else(|| {
        Error::ModelDescription(format!("line {line}: a variable without a name"))
    })?;
    let vr = v.attribute("valueReference").ok_or_else(|| {
        Error::ModelDescription(format!(
            "line {line}: variable \"{name}\" has no valueReference"
        ))
    })?;
    let value_reference = vr.trim().parse::<u32>().map_err(|_| {
        Error::ModelDescription(format!(
            "line {line}: variable \"{name}\": valueReference=\"{vr}\" is not an unsigned 32-bit number"
        ))
    })?;
    Ok(Variable {
        name: name.to_string(),
        value_reference,
        ty,
        causality: causality(v.attribute("causality"), line)?,
        variability: variability(v.attribute("variability"), default_var, line)?,
        initial: initial(v.attribute("initial"), line)?,
        start: None,
        description: v.attribute("description").unwrap_or_default().to_string(),
    })
}

fn start_of(var: &mut Variable, s: Option<&str>, line: u32) -> Result<(), Error> {
    if let Some(s) = s
        && !matches!(var.ty, VarType::Unsupported(_))
    {
        var.start = Some(parse_value(var.ty, s).map_err(|e| {
            Error::ModelDescription(format!("line {line}: variable \"{}\": start {e}", var.name))
        })?);
    }
    Ok(())
}

fn variable2(v: roxmltree::Node<'_, '_>, line: u32) -> Result<Variable, Error> {
    if v.tag_name().name() != "ScalarVariable" {
        return Err(Error::ModelDescription(format!(
            "line {line}: <{}> in <ModelVariables> of an FMI 2.0 FMU (expected <ScalarVariable>)",
            v.tag_name().name()
        )));
    }
    let ty_node = v
        .children()
        .find(roxmltree::Node::is_element)
        .ok_or_else(|| {
            Error::ModelDescription(format!(
                "line {line}: <ScalarVariable> without a type element"
            ))
        })?;
    let ty = match ty_node.tag_name().name() {
        "Real" => VarType::Real,
        "Integer" => VarType::Integer,
        "Boolean" => VarType::Boolean,
        "String" => VarType::String,
        "Enumeration" => VarType::Unsupported("Enumeration"),
        o => {
            return Err(Error::ModelDescription(format!(
                "line {line}: unknown FMI 2.0 type <{o}>"
            )));
        }
    };
    let mut var = base(v, ty, Variability::Continuous, line)?;
    start_of(&mut var, ty_node.attribute("start"), line)?;
    Ok(var)
}

fn variable3(v: roxmltree::Node<'_, '_>, line: u32) -> Result<Variable, Error> {
    let tag = v.tag_name().name();
    let (ty, default_var) = match tag {
        "Float64" => (VarType::Real, Variability::Continuous),
        "Int32" => (VarType::Integer, Variability::Discrete),
        "Int64" => (VarType::Int64, Variability::Discrete),
        "Boolean" => (VarType::Boolean, Variability::Discrete),
        "String" => (VarType::String, Variability::Discrete),
        "Float32" => (VarType::Unsupported("Float32"), Variability::Continuous),
        "Int8" => (VarType::Unsupported("Int8"), Variability::Discrete),
        "UInt8" => (VarType::Unsupported("UInt8"), Variability::Discrete),
        "Int16" => (VarType::Unsupported("Int16"), Variability::Discrete),
        "UInt16" => (VarType::Unsupported("UInt16"), Variability::Discrete),
        "UInt32" => (VarType::Unsupported("UInt32"), Variability::Discrete),
        "UInt64" => (VarType::Unsupported("UInt64"), Variability::Discrete),
        "Enumeration" => (VarType::Unsupported("Enumeration"), Variability::Discrete),
        "Binary" => (VarType::Unsupported("Binary"), Variability::Discrete),
        "Clock" => (VarType::Unsupported("Clock"), Variability::Discrete),
        o => {
            return Err(Error::ModelDescription(format!(
                "line {line}: unknown FMI 3.0 variable <{o}>"
            )));
        }
    };
    let mut var = base(v, ty, default_var, line)?;
    if v.children().any(|c| c.has_tag_name("Dimension")) {
        var.ty = VarType::Unsupported("array");
    }
    if ty == VarType::String {
        let s = v
            .children()
            .find(|c| c.has_tag_name("Start"))
            .and_then(|c| c.attribute("value"));
        start_of(&mut var, s, line)?;
    } else {
        start_of(&mut var, v.attribute("start"), line)?;
    }
    Ok(var)
}

#[cfg(test)]
#[path = "model_tests.rs"]
mod tests;
