//! `{{name}}`: an input plugin — a camera command that sweeps the view
//! left and right (u_β) as a slow sine. Replace the logic with your device.

use serde::Deserialize;
use trocar_plugin_api::config::{RunConfig, parse};
use trocar_plugin_api::msg::CameraCommandMsg;
use trocar_plugin_api::{Context, Plugin, export_plugin};

/// The configuration: `[run]` (added by the host) and the declared keys.
#[derive(Debug, Deserialize)]
struct Config {
    #[allow(dead_code, reason = "part of every configuration")]
    run: RunConfig,
    amplitude: f64,
    period_s: f64,
}

/// One instance's state.
#[derive(Debug)]
pub struct {{Type}} {
    amplitude: f64,
    period_s: f64,
}

impl Plugin for {{Type}} {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        if !(c.period_s.is_finite() && c.period_s > 0.0) {
            return Err(format!("period_s = {}: give a positive number of seconds", c.period_s));
        }
        if !(c.amplitude.is_finite() && c.amplitude.abs() < 1.0) {
            return Err(format!("amplitude = {}: give less than 1 rad", c.amplitude));
        }
        Ok(Self { amplitude: c.amplitude, period_s: c.period_s })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        let now = ctx.now_ns();
        #[allow(clippy::cast_precision_loss, reason = "seconds of a run")]
        let t = now as f64 * 1e-9;
        let u_beta = self.amplitude * (std::f64::consts::TAU * t / self.period_s).sin();
        ctx.write(ports::camera_command, &CameraCommandMsg::from_u(now, [0.0, u_beta, 0.0, 0.02], 0))
    }
}

export_plugin! {
    plugin: {{Type}},
    name: "{{name}}",
    kind: Input,
    ports: [output camera_command: CameraCommandMsg],
    config: [
        amplitude: float = 0.1, "how far the view sweeps (u_β)", unit "rad";
        period_s: float = 20.0, "the time of one sweep", unit "s";
    ],
}

#[cfg(test)]
mod tests {
    use super::*;
    use trocar_plugin_api::testing::Harness;

    #[test]
    fn sweeps_a_quarter_period_later() -> Result<(), Box<dyn std::error::Error>> {
        let mut h = Harness::setup(&trocar_plugin_descriptor)
            .config("period_s = 4.0")
            .rate_hz(100.0)
            .create()?;
        h.run_until(1_000_000_000)?; // t = 1 s: a quarter of the period
        let u = h.output(ports::camera_command).ok_or("no camera command")?;
        assert!((u.u_beta - 0.1).abs() < 1e-9, "{u:?}"); // the default amplitude
        Ok(())
    }
}
