//! `fmu`: any FMU (FMI 2.0 or 3.0, co-simulation or model exchange) in a workspace — a tissue
//! model at the trocar, a force sensor, a disturbance — run in lock-step
//! with the loop. Its inputs come from fields of the messages on its ports
//! `in0` … `in3` (a JointState's `position[i]`, a CameraCommand's
//! `u_alpha`, a Metrics value by name…); its outputs go out every cycle as
//! one Metrics message on `metrics`, by variable name.
//!
//! Configuration (see `docs/fmi.md`): `fmu` (relative to the workspace
//! file), `inputs = [{ port, field, variable }, …]`, `outputs` (default:
//! every numeric output), `step` (default: the run period), `parameters`,
//! `interface`, `solver`, `tolerance` (a model-exchange FMU is integrated
//! by trocar between the communication points, events handled).
//! Until a port's first message its inputs keep their start values. A
//! message without the field, or an FMU that fails or ends its run, faults
//! the instance.

use serde::Deserialize;
use trocar_fmi::binding::{Field, ModelBinding, RunningModel};
use trocar_plugin_api::config::{RunConfig, parse};
use trocar_plugin_api::msg::{self, CameraCommandMsg, JointCommand, JointState, Message, Metrics};
use trocar_plugin_api::{Context, Plugin, export_plugin};

#[derive(Debug, Deserialize)]
struct Config {
    run: RunConfig,
    #[serde(flatten)]
    binding: ModelBinding,
}

/// The plugin.
#[derive(Debug)]
pub struct FmuModel {
    model: RunningModel,
}

/// The value of `field` in the message `bytes`.
fn field_of(bytes: &[u8], field: &Field) -> Result<f64, String> {
    let (ty, _) = msg::peek(bytes).map_err(|e| e.to_string())?;
    let missing = || format!("a {} message has no field {field}", msg::type_name(ty));
    let at = |v: &[f64], i: usize| v.get(i).copied().ok_or_else(missing);
    match field {
        Field::Position(i) | Field::Velocity(i) if ty == JointState::TYPE_ID => {
            let s = JointState::decode(bytes).map_err(|e| e.to_string())?;
            if matches!(field, Field::Position(_)) {
                at(&s.position, *i)
            } else {
                at(&s.velocity, *i)
            }
        }
        Field::Values(i) if ty == JointCommand::TYPE_ID => at(
            &JointCommand::decode(bytes)
                .map_err(|e| e.to_string())?
                .values,
            *i,
        ),
        Field::Camera(k) if ty == CameraCommandMsg::TYPE_ID => Ok(CameraCommandMsg::decode(bytes)
            .map_err(|e| e.to_string())?
            .u()[*k]),
        Field::Metric(name) if ty == Metrics::TYPE_ID => Metrics::decode(bytes)
            .map_err(|e| e.to_string())?
            .values
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| *v)
            .ok_or_else(missing),
        _ => Err(missing()),
    }
}

impl Plugin for FmuModel {
    fn create(ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        let model = c.binding.resolve(&c.run.workspace_dir, c.run.period())?;
        let (name, substeps) = (
            model.loaded().fmu().model.model_name.clone(),
            model.loaded().substeps(),
        );
        let model = model.start(&c.run.instance).map_err(|e| e.to_string())?;
        ctx.info(&format!(
            "FMU {name}: {substeps} step(s) per cycle, {} input(s) bound",
            model.inputs().len()
        ));
        Ok(Self { model })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        for k in 0..self.model.inputs().len() {
            let (port, field, var) = &self.model.inputs()[k];
            let Some((bytes, _)) = ctx.read_bytes(u32::try_from(*port).unwrap_or(0))? else {
                continue; // nothing yet: the start value stands
            };
            let x = field_of(bytes, field)
                .map_err(|e| format!("input \"{}\" from in{port}: {e}", var.name))?;
            if !x.is_finite() {
                return Err(format!(
                    "input \"{}\" from in{port}: {x} is not finite",
                    var.name
                ));
            }
            self.model.set_input(k, x)?;
        }
        self.model.cycle()?;
        let values = self.model.outputs()?;
        ctx.write(
            ports::metrics,
            &Metrics {
                time_ns: ctx.now_ns(),
                values,
            },
        )
    }
}

export_plugin! {
    plugin: FmuModel,
    name: "fmu",
    kind: Sink,
    ports: [
        input "in0": Any,
        input "in1": Any,
        input "in2": Any,
        input "in3": Any,
        output metrics: Metrics,
    ],
    config: [
        fmu: required path, "the .fmu file";
        step: float, "communication step (default: the run period)", unit "s";
        inputs: any, "the FMU inputs, each from a message field [{ port, field, variable }, …]";
        outputs: strings, "the outputs to publish (default: every numeric output)";
        parameters: table, "start values by variable name";
        interface: string, "co-simulation or model-exchange (default: co-simulation if the FMU has it)";
        solver: string, "model exchange: adaptive (default) or euler";
        tolerance: float, "model exchange, adaptive solver: relative tolerance (default 1e-5)";
    ],
}
