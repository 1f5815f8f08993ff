//! `trocar fmu info [--json]`: what an FMU is, without running it.

use std::fmt::Write as _;

use trocar_fmi::{Fmu, ModelDescription};

use super::InfoArgs;
use crate::error::{CliError, CliResult};

fn or_dash(v: Option<f64>) -> String {
    v.map_or_else(|| "-".into(), |v| v.to_string())
}

fn describe(md: &ModelDescription) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "  {:<26} {:<8} {:<20} {:<11} {:<11} {:>5} {:<12} description",
        "variable", "type", "causality", "variability", "initial", "vr", "start"
    );
    for v in &md.variables {
        let _ = writeln!(
            s,
            "  {:<26} {:<8} {:<20} {:<11} {:<11} {:>5} {:<12} {}",
            v.name,
            v.ty.name(md.fmi_version),
            format!("{:?}", v.causality).to_lowercase(),
            format!("{:?}", v.variability).to_lowercase(),
            v.initial
                .map_or_else(|| "-".into(), |i| format!("{i:?}").to_lowercase()),
            v.value_reference,
            v.start
                .as_ref()
                .map_or_else(|| "-".into(), ToString::to_string),
            v.description
        );
    }
    s
}

pub(super) fn info(a: &InfoArgs) -> CliResult {
    let mut fmu = Fmu::open(&a.file)?;
    if a.json {
        let loaded = fmu.load();
        return info_json(&fmu, loaded.err().map(|e| e.to_string()));
    }
    let md = fmu.model.clone();
    let cs = md.co_simulation.clone();
    println!(
        "{}: FMI {} FMU \"{}\"",
        a.file.display(),
        md.fmi_version.as_str(),
        md.model_name
    );
    if !md.description.is_empty() {
        println!("  description       {}", md.description);
    }
    println!("  guid              {}", md.guid);
    if !md.generation_tool.is_empty() {
        println!("  generation tool   {}", md.generation_tool);
    }
    let mut interfaces = Vec::new();
    if let Some(c) = &cs {
        interfaces.push(format!(
            "co-simulation ({}{})",
            c.model_identifier,
            if c.can_handle_variable_step {
                ", variable step"
            } else {
                ", fixed step"
            }
        ));
    }
    if let Some(m) = &md.model_exchange {
        interfaces.push(format!(
            "model exchange ({}, {} states, {} event indicators{})",
            m.model_identifier,
            m.states.len(),
            m.event_indicators,
            if m.needs_completed_integrator_step {
                ", completedIntegratorStep"
            } else {
                ""
            }
        ));
    }
    if let Some(m) = &md.scheduled_execution {
        interfaces.push(format!("scheduled execution ({m}; not run by trocar)"));
    }
    println!("  interfaces        {}", interfaces.join(", "));
    let load = match fmu.load() {
        Ok(()) => format!(
            "loads here (the binary reports FMI {})",
            fmu.binary_version().unwrap_or_default()
        ),
        Err(e) => format!("does not load here: {e}"),
    };
    println!(
        "  platforms         {} — {load}",
        if fmu.platforms.is_empty() {
            "none".to_string()
        } else {
            fmu.platforms.join(", ")
        }
    );
    let e = md.default_experiment;
    println!(
        "  default experiment  start {}, stop {}, step {}, tolerance {}",
        or_dash(e.start_time),
        or_dash(e.stop_time),
        or_dash(e.step_size),
        or_dash(e.tolerance)
    );
    println!("  {} variables:", md.variables.len());
    print!("{}", describe(&md));
    Ok(())
}

/// `trocar fmu info --json`; `load_error` is why the binary does not load
/// here, if it does not.
fn info_json(fmu: &Fmu, load_error: Option<String>) -> CliResult {
    use serde_json::json;
    let md = &fmu.model;
    let e = md.default_experiment;
    let variables: Vec<_> = md
        .variables
        .iter()
        .map(|v| {
            json!({
                "name": v.name,
                "type": v.ty.name(md.fmi_version),
                "causality": format!("{:?}", v.causality).to_lowercase(),
                "variability": format!("{:?}", v.variability).to_lowercase(),
                "initial": v.initial.map(|i| format!("{i:?}").to_lowercase()),
                "value_reference": v.value_reference,
                "start": v.start.as_ref().map(ToString::to_string),
                "description": v.description,
            })
        })
        .collect();
    let out = json!({
        "fmi_version": md.fmi_version.as_str(),
        "model_name": md.model_name,
        "description": md.description,
        "guid": md.guid,
        "generation_tool": md.generation_tool,
        "co_simulation": md.co_simulation.as_ref().map(|c| json!({
            "model_identifier": c.model_identifier,
            "variable_step": c.can_handle_variable_step,
            "fixed_internal_step_size": c.fixed_internal_step_size,
        })),
        "model_exchange": md.model_exchange.as_ref().map(|m| json!({
            "model_identifier": m.model_identifier,
            "states": m.states.len(),
            "event_indicators": m.event_indicators,
            "needs_completed_integrator_step": m.needs_completed_integrator_step,
        })),
        "scheduled_execution": md.scheduled_execution,
        "platforms": fmu.platforms,
        "loads": load_error.is_none(),
        "load_error": load_error,
        "binary_version": fmu.binary_version(),
        "default_experiment": {
            "start_time": e.start_time, "stop_time": e.stop_time,
            "step_size": e.step_size, "tolerance": e.tolerance,
        },
        "variables": variables,
    });
    let text = serde_json::to_string_pretty(&out).map_err(|e| CliError(e.to_string()))?;
    println!("{text}");
    Ok(())
}
