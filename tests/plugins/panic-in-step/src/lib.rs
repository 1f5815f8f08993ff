//! A controller that commands the robot's current position (holds it) and
//! panics in `step` at cycle `panic_at_cycle`: the conformance tests check
//! that the panic faults this instance only.

use serde::Deserialize;
use trocar_plugin_api::config::{RunConfig, parse};
use trocar_plugin_api::msg::{CameraCommandMsg, CommandMode, JointCommand, JointState};
use trocar_plugin_api::{Context, Plugin, export_plugin};

#[derive(Debug, Deserialize)]
struct Config {
    #[allow(dead_code, reason = "part of every configuration")]
    run: RunConfig,
    panic_at_cycle: u64,
}

/// The plugin.
#[derive(Debug)]
pub struct PanicInStep {
    at: u64,
    cycle: u64,
}

impl Plugin for PanicInStep {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        Ok(Self {
            at: c.panic_at_cycle,
            cycle: 0,
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        self.cycle += 1;
        assert!(
            self.cycle < self.at,
            "deliberate panic at cycle {}",
            self.cycle
        );
        let _ = ctx.read(ports::camera_command)?;
        if let Some(s) = ctx.read(ports::joint_state)?.latest() {
            // Creep the first joint so that "holds after the fault" is visible.
            let mut values = s.position;
            values[0] += 0.001;
            ctx.write(
                ports::joint_command,
                &JointCommand {
                    time_ns: ctx.now_ns(),
                    mode: CommandMode::Position,
                    values,
                },
            )?;
        }
        Ok(())
    }
}

export_plugin! {
    plugin: PanicInStep,
    name: "test-panic-in-step",
    kind: Controller,
    ports: [input camera_command: CameraCommandMsg, input(feedback) joint_state: JointState, output joint_command: JointCommand],
}
