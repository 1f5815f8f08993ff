//! `<ModelExchange>` and what an importer needs to integrate the model:
//! its continuous states and their derivatives (FMI 2.0
//! `<ModelStructure><Derivatives>`, FMI 3.0 `<ContinuousStateDerivative>`,
//! each derivative's `derivative` attribute naming its state), the number
//! of event indicators, and whether `completedIntegratorStep` must be
//! called.

use super::{FmiVersion, ModelDescription};
use crate::Error;

/// The model-exchange interface of an FMU.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelExchange {
    /// `modelIdentifier`: the binary's file name without extension.
    pub model_identifier: String,
    /// FMI 2.0 `!completedIntegratorStepNotNeeded`, FMI 3.0
    /// `needsCompletedIntegratorStep`.
    pub needs_completed_integrator_step: bool,
    /// The continuous states' value references, in the FMU's state order.
    pub states: Vec<u32>,
    /// Their derivatives' value references, in the same order.
    pub derivatives: Vec<u32>,
    /// FMI 2.0 `numberOfEventIndicators`, FMI 3.0 the `<EventIndicator>`s.
    pub event_indicators: usize,
}

fn attr_bool(n: roxmltree::Node<'_, '_>, name: &str) -> Option<bool> {
    match n.attribute(name)? {
        "true" | "1" => Some(true),
        _ => Some(false),
    }
}

/// Reads the model-exchange interface of `doc` (whose variables `md`
/// holds), or `None` if it has none.
///
/// # Errors
/// A derivative that names no variable, or a count that is not a number.
pub(super) fn parse(
    doc: &roxmltree::Document<'_>,
    md: &ModelDescription,
) -> Result<Option<ModelExchange>, Error> {
    let root = doc.root_element();
    let Some(me) = root.children().find(|c| c.has_tag_name("ModelExchange")) else {
        return Ok(None);
    };
    let line = |n: roxmltree::Node<'_, '_>| doc.text_pos_at(n.range().start).row;
    let bad = |n: roxmltree::Node<'_, '_>, what: String| {
        Error::ModelDescription(format!("line {}: {what}", line(n)))
    };
    let model_identifier = me
        .attribute("modelIdentifier")
        .ok_or_else(|| bad(me, "<ModelExchange> has no modelIdentifier".into()))?
        .to_string();
    let vars: Vec<roxmltree::Node<'_, '_>> = root
        .children()
        .find(|c| c.has_tag_name("ModelVariables"))
        .map(|mv| mv.children().filter(roxmltree::Node::is_element).collect())
        .unwrap_or_default();
    let structure = root.children().find(|c| c.has_tag_name("ModelStructure"));
    let mut states = Vec::new();
    let mut derivatives = Vec::new();
    let number = |n: roxmltree::Node<'_, '_>, name: &str| -> Result<Option<usize>, Error> {
        n.attribute(name)
            .map(|s| {
                s.trim()
                    .parse::<usize>()
                    .map_err(|_| bad(n, format!("{name}=\"{s}\" is not a non-negative integer")))
            })
            .transpose()
    };
    let (needs, event_indicators) = match md.fmi_version {
        FmiVersion::V2 => {
            // Derivatives list indices (1-based) into ModelVariables; the
            // derivative's <Real derivative="k"> is its state's index.
            for u in structure
                .into_iter()
                .flat_map(|s| s.children())
                .filter(|c| c.has_tag_name("Derivatives"))
                .flat_map(|d| d.children())
                .filter(|c| c.has_tag_name("Unknown"))
            {
                let k =
                    number(u, "index")?.ok_or_else(|| bad(u, "<Unknown> without index".into()))?;
                let der = k
                    .checked_sub(1)
                    .and_then(|i| md.variables.get(i).zip(vars.get(i)))
                    .ok_or_else(|| bad(u, format!("<Derivatives> index {k} names no variable")))?;
                let of = der
                    .1
                    .children()
                    .find(roxmltree::Node::is_element)
                    .and_then(|t| t.attribute("derivative"))
                    .and_then(|s| s.trim().parse::<usize>().ok())
                    .and_then(|i| i.checked_sub(1))
                    .and_then(|i| md.variables.get(i))
                    .ok_or_else(|| {
                        bad(u, format!("derivative \"{}\" has no valid derivative=\"…\" attribute naming its state", der.0.name))
                    })?;
                states.push(of.value_reference);
                derivatives.push(der.0.value_reference);
            }
            (
                !attr_bool(me, "completedIntegratorStepNotNeeded").unwrap_or(false),
                number(root, "numberOfEventIndicators")?.unwrap_or(0),
            )
        }
        FmiVersion::V3 => {
            let mut events = 0;
            for c in structure.into_iter().flat_map(|s| s.children()) {
                if c.has_tag_name("EventIndicator") {
                    events += 1;
                } else if c.has_tag_name("ContinuousStateDerivative") {
                    let vr = c
                        .attribute("valueReference")
                        .and_then(|s| s.trim().parse::<u32>().ok())
                        .ok_or_else(|| {
                            bad(
                                c,
                                "<ContinuousStateDerivative> without a valueReference".into(),
                            )
                        })?;
                    let node = md
                        .variables
                        .iter()
                        .position(|v| v.value_reference == vr)
                        .and_then(|i| vars.get(i))
                        .ok_or_else(|| bad(c, format!("<ContinuousStateDerivative valueReference=\"{vr}\"> names no variable")))?;
                    let of = node
                        .attribute("derivative")
                        .and_then(|s| s.trim().parse::<u32>().ok())
                        .filter(|s| md.variables.iter().any(|v| v.value_reference == *s))
                        .ok_or_else(|| bad(c, format!("the derivative with value reference {vr} has no valid derivative=\"…\" attribute naming its state")))?;
                    states.push(of);
                    derivatives.push(vr);
                }
            }
            (
                attr_bool(me, "needsCompletedIntegratorStep").unwrap_or(false),
                events,
            )
        }
    };
    Ok(Some(ModelExchange {
        model_identifier,
        needs_completed_integrator_step: needs,
        states,
        derivatives,
        event_indicators,
    }))
}
