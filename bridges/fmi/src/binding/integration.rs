//! How a workspace instance runs its FMU: the interface (co-simulation,
//! or model exchange integrated by trocar between the communication
//! points) and, for model exchange, the solver and its tolerance. The
//! `interface`, `solver` and `tolerance` keys of both bindings.

use std::path::Path;

use serde::Deserialize;

use crate::simulate::Solver;
use crate::{Fmu, Interface};

/// The `interface` key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InterfaceKey {
    /// `"co-simulation"`: the FMU integrates itself.
    CoSimulation,
    /// `"model-exchange"`: trocar integrates it (`solver`).
    ModelExchange,
}

/// What a model-exchange instance is integrated with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeSettings {
    /// The solver.
    pub solver: Solver,
    /// The adaptive solver's relative tolerance.
    pub rtol: f64,
}

/// Opens `base/file` and loads the interface asked for (default:
/// co-simulation if the FMU has it, else model exchange); the settings of
/// a model-exchange run, `None` for co-simulation.
///
/// # Errors
/// A message naming the key and what to write instead.
pub(super) fn open(
    base: &Path,
    file: &Path,
    interface: Option<InterfaceKey>,
    solver: Option<Solver>,
    tolerance: Option<f64>,
) -> Result<(Fmu, Option<MeSettings>), String> {
    let named = || format!("fmu = {:?}", file.display().to_string());
    let mut fmu = Fmu::open(&base.join(file)).map_err(|e| format!("{}: {e}", named()))?;
    let chosen = match interface {
        Some(InterfaceKey::CoSimulation) => Interface::CoSimulation,
        Some(InterfaceKey::ModelExchange) => Interface::ModelExchange,
        None => fmu.model.default_interface().ok_or_else(|| {
            format!(
                "{}: the FMU has neither co-simulation nor model exchange",
                named()
            )
        })?,
    };
    fmu.load_interface(chosen).map_err(|e| {
        format!(
            "{}{}: {e}",
            named(),
            if interface.is_some() {
                " with interface"
            } else {
                ""
            }
        )
    })?;
    if chosen == Interface::CoSimulation {
        if solver.is_some() || tolerance.is_some() {
            return Err(format!(
                "solver/tolerance: {} runs as co-simulation, which integrates itself; remove them, or set interface = \"model-exchange\"",
                fmu.model.model_name
            ));
        }
        return Ok((fmu, None));
    }
    let rtol = tolerance
        .or(fmu.model.default_experiment.tolerance)
        .unwrap_or(1e-5);
    if !(rtol.is_finite() && rtol > 0.0 && rtol < 1.0) {
        return Err(format!("tolerance = {rtol}: must be in (0, 1), e.g. 1e-6"));
    }
    Ok((
        fmu,
        Some(MeSettings {
            solver: solver.unwrap_or_default(),
            rtol,
        }),
    ))
}
