//! `{{name}}`: a sink — watches its robot's joint speeds, publishes the
//! fastest as Metrics every cycle and warns once when it passes a limit.
//! Replace the logic with your logger or monitor.

use serde::Deserialize;
use trocar_plugin_api::config::parse;
use trocar_plugin_api::msg::{JointState, Metrics};
use trocar_plugin_api::{Context, Plugin, export_plugin};

/// The declared keys (the host adds `[run]`, which this sink ignores).
#[derive(Debug, Deserialize)]
struct Config {
    warn_above: f64,
}

/// One instance's state.
#[derive(Debug)]
pub struct {{Type}} {
    warn_above: f64,
    max: f64,
    warned: bool,
}

impl Plugin for {{Type}} {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        if !(c.warn_above.is_finite() && c.warn_above > 0.0) {
            return Err(format!("warn_above = {}: give a positive number of rad/s", c.warn_above));
        }
        Ok(Self { warn_above: c.warn_above, max: 0.0, warned: false })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        let Some(state) = ctx.read(ports::joint_state)?.fresh() else {
            return Ok(());
        };
        let fastest = state.velocity.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        self.max = self.max.max(fastest);
        if fastest > self.warn_above && !self.warned {
            ctx.warn(&format!("a joint moves at {fastest:.3} rad/s, over {}", self.warn_above));
            self.warned = true;
        }
        ctx.write(
            ports::metrics,
            &Metrics {
                time_ns: ctx.now_ns(),
                values: vec![("joint_speed".into(), fastest), ("joint_speed_max".into(), self.max)],
            },
        )
    }
}

export_plugin! {
    plugin: {{Type}},
    name: "{{name}}",
    kind: Sink,
    ports: [input joint_state: JointState, output metrics: Metrics],
    config: [
        warn_above: float = 0.5, "joint speed that earns a warning", unit "rad/s";
    ],
}

#[cfg(test)]
mod tests {
    use super::*;
    use trocar_plugin_api::testing::Harness;

    #[test]
    fn reports_the_fastest_joint_and_warns_once() -> Result<(), Box<dyn std::error::Error>> {
        let mut h = Harness::setup(&trocar_plugin_descriptor).create()?;
        for v in [0.2, -0.9, 0.7] {
            h.feed(
                ports::joint_state,
                &JointState { time_ns: 0, position: vec![0.0, 0.0], velocity: vec![0.1, v] },
            );
            h.step()?;
        }
        let m = h.output(ports::metrics).ok_or("no metrics")?;
        assert_eq!(m.values[0], ("joint_speed".to_string(), 0.7));
        assert_eq!(m.values[1], ("joint_speed_max".to_string(), 0.9));
        assert_eq!(h.log().iter().filter(|l| l.text.contains("over 0.5")).count(), 1);
        Ok(())
    }
}
