//! `<ModelVariables>`: one variable of FMI 2.0 (`<ScalarVariable>` and
//! its type element) or FMI 3.0 (an element per type), and start values
//! given as text.

use super::{Causality, Initial, Value, VarType, Variability, Variable};
use crate::Error;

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

pub(super) fn variable2(v: roxmltree::Node<'_, '_>, line: u32) -> Result<Variable, Error> {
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

pub(super) fn variable3(v: roxmltree::Node<'_, '_>, line: u32) -> Result<Variable, Error> {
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
