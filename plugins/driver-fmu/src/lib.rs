//! `driver-fmu`: a robot driver whose joint dynamics are an FMU (FMI 2.0 or
//! 3.0, co-simulation or model exchange), run in lock-step with the control loop: every cycle
//! the latest joint command goes to the FMU's command inputs, the FMU makes
//! `period / step` communication steps from `t_n = n·step`, and its
//! position (and velocity) outputs go out as the JointState.
//!
//! Configuration (see `docs/fmi.md`): `fmu` (relative to the workspace
//! file), `commands`, `positions`, optional `velocities`, `initial`,
//! `step`, `parameters`, `interface`, `solver`, `tolerance`; the robot
//! comes from `[robot]`. Position commands
//! are targets held until replaced; a velocity command is integrated over
//! one period into a target. An FMU that fails or ends its run faults this
//! instance (and the supervisor then faults the robot: its state is no
//! longer known).

use serde::Deserialize;
use trocar_fmi::binding::{DriverBinding, Running};
use trocar_plugin_api::config::{RobotConfig, RunConfig, parse};
use trocar_plugin_api::msg::{CommandMode, JointCommand, JointState};
use trocar_plugin_api::{Context, Plugin, export_plugin};

#[derive(Debug, Deserialize)]
struct Config {
    run: RunConfig,
    robot: Option<RobotConfig>,
    #[serde(flatten)]
    binding: DriverBinding,
}

/// The FMU driver.
#[derive(Debug)]
pub struct FmuDriver {
    fmu: Running,
    target: Vec<f64>,
    last: Vec<f64>,
    period: f64,
}

impl Plugin for FmuDriver {
    fn create(ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        let robot = RobotConfig::required(c.robot, "driver-fmu")?;
        let chain = trocar_plugin_support::load_chain(&robot)?;
        let n = chain.dof();
        let period = c.run.period();
        let driver = c
            .binding
            .resolve(&c.run.workspace_dir, n, period, &robot.initial_joints)?;
        let substeps = driver.loaded().substeps();
        let name = driver.loaded().fmu().model.model_name.clone();
        let mut fmu = driver.start(&c.run.instance).map_err(|e| e.to_string())?;
        fmu.check_start(&robot.initial_joints)?;
        let (q, _) = fmu.read().map_err(|e| e.to_string())?;
        ctx.info(&format!(
            "FMU {name}: {substeps} step(s) of {} s per cycle; starts at {q:?}",
            period / substeps as f64
        ));
        Ok(Self {
            fmu,
            target: robot.initial_joints,
            last: q,
            period,
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        if let Some(cmd) = ctx.read(ports::joint_command)?.fresh() {
            if cmd.values.len() != self.target.len() {
                return Err(format!(
                    "joint command with {} values for a {}-joint robot",
                    cmd.values.len(),
                    self.target.len()
                ));
            }
            match cmd.mode {
                CommandMode::Position => self.target.clone_from(&cmd.values),
                CommandMode::Velocity => {
                    for (t, (q, v)) in self
                        .target
                        .iter_mut()
                        .zip(self.last.iter().zip(&cmd.values))
                    {
                        *t = q + v * self.period;
                    }
                }
            }
        }
        self.fmu.cycle(&self.target)?;
        let (q, qd) = self.fmu.read().map_err(|e| e.to_string())?;
        let velocity = qd.unwrap_or_else(|| {
            q.iter()
                .zip(&self.last)
                .map(|(a, b)| (a - b) / self.period)
                .collect()
        });
        if q.iter().chain(&velocity).any(|x| !x.is_finite()) {
            return Err(format!(
                "the FMU's joint state is not finite at t = {}: {q:?}",
                self.fmu.time()
            ));
        }
        self.last.clone_from(&q);
        ctx.write(
            ports::joint_state,
            &JointState {
                time_ns: ctx.now_ns(),
                position: q,
                velocity,
            },
        )
    }
}

export_plugin! {
    plugin: FmuDriver,
    name: "driver-fmu",
    kind: Driver,
    ports: [
        input joint_command: JointCommand,
        output joint_state: JointState,
    ],
    config: [
        fmu: required path, "the .fmu file";
        step: float, "communication step (default: one per cycle)", unit "s";
        commands: required strings, "one FMU input per joint, set from the joint command";
        positions: required strings, "one FMU output per joint, read into the joint state";
        velocities: strings, "one FMU output per joint for the velocities";
        initial: strings, "one parameter per joint set to the robot's initial_joints";
        parameters: table, "start values by variable name";
        interface: string, "co-simulation or model-exchange (default: co-simulation if the FMU has it)";
        solver: string, "model exchange: adaptive (default) or euler";
        tolerance: float, "model exchange, adaptive solver: relative tolerance (default 1e-5)";
    ],
}
