//! `export_plugin!`'s descriptor (typed ports, declared configuration) as
//! a host reads it, and `testing::Harness` driving the plugin through it.
#![allow(
    clippy::expect_used,
    clippy::unwrap_used,
    reason = "tests: a panic is a failed test"
)]

use serde::Deserialize;
use trocar_plugin_api::config::{RunConfig, parse};
use trocar_plugin_api::declared::ConfigType;
use trocar_plugin_api::msg::{JointState, Metrics};
use trocar_plugin_api::testing::Harness;
use trocar_plugin_api::{Context, Plugin, export_plugin, raw};

#[derive(Debug, Deserialize)]
struct Config {
    run: RunConfig,
    gain: f64,
    offset: f64,
    label: String,
    #[allow(
        dead_code,
        reason = "declared, read by the test through the descriptor"
    )]
    q: Vec<f64>,
    fault_at: Option<u64>,
}

#[derive(Debug)]
struct Scale {
    gain: f64,
    offset: f64,
    label: String,
    fault_at: Option<u64>,
    steps: u64,
    rate: f64,
}

impl Plugin for Scale {
    fn create(ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        ctx.info(&format!("created at {} Hz", c.run.rate_hz));
        Ok(Self {
            gain: c.gain,
            offset: c.offset,
            label: c.label,
            fault_at: c.fault_at,
            steps: 0,
            rate: c.run.rate_hz,
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        self.steps += 1;
        if Some(self.steps) == self.fault_at {
            return Err(format!("asked to fault at step {}", self.steps));
        }
        if self.steps == 3 {
            // The raw index API can still write the wrong type: the host refuses it.
            let _ = ctx.write_at(1, &JointState::default());
        }
        let Some(s) = ctx.read(ports::state)?.fresh() else {
            return Ok(());
        };
        ctx.write(
            ports::scaled,
            &Metrics {
                time_ns: ctx.now_ns(),
                values: vec![
                    (self.label.clone(), s.position[0] * self.gain + self.offset),
                    ("rate".into(), self.rate),
                ],
            },
        )
    }
}

export_plugin! {
    plugin: Scale,
    name: "scale",
    kind: Sink,
    ports: [input state: JointState, output scaled: Metrics, input "raw0": Any],
    config: [
        gain: required float, "multiplies the first joint", unit "1/rad";
        offset: float = -0.5, "added after", unit "rad";
        label: string = "value", "the metric's name";
        q: floats = [1.0, -2.0], "an array default";
        fault_at: int, "fault at this step (testing)";
    ],
}

#[test]
fn the_descriptor_declares_typed_ports_and_keys() {
    assert_eq!(ports::state.index(), 0);
    assert_eq!(ports::scaled.index(), 1);
    let setup = Harness::setup(&trocar_plugin_descriptor);
    let d = setup.description();
    assert_eq!(d.abi, (raw::ABI_MAJOR, raw::ABI_MINOR));
    assert_eq!(
        d.ports
            .iter()
            .map(|p| (p.name.as_str(), p.input, p.msg_type))
            .collect::<Vec<_>>(),
        vec![
            ("state", true, 1),
            ("scaled", false, 6),
            ("raw0", true, raw::MSG_ANY)
        ]
    );
    let keys = d.config.as_ref().expect("declared");
    let row = |n: &str| keys.iter().find(|k| k.name == n).unwrap();
    assert!(row("gain").required && row("gain").default.is_none());
    assert_eq!(row("gain").unit, "1/rad");
    assert_eq!(row("offset").default.as_deref(), Some("-0.5"));
    assert_eq!(row("label").default.as_deref(), Some("\"value\""));
    assert_eq!(row("q").value_type, ConfigType::Floats);
    assert_eq!(
        row("q").default_value().unwrap(),
        Some(toml::Value::Array(vec![1.0.into(), (-2.0).into()]))
    );
    assert_eq!(row("fault_at").value_type, ConfigType::Int);
    assert!(!row("fault_at").required && row("fault_at").default.is_none());
}

#[test]
fn the_harness_checks_config_fills_defaults_and_steps_on_a_simulated_clock() {
    // A required key left out, a typo and a wrong type: refused before create.
    let e = Harness::setup(&trocar_plugin_descriptor)
        .create()
        .unwrap_err()
        .to_string();
    assert!(e.contains("needs config key `gain`"), "{e}");
    let e = Harness::setup(&trocar_plugin_descriptor)
        .config("gain = 1.0\nofset = 2.0")
        .create()
        .unwrap_err()
        .to_string();
    assert!(e.contains("did you mean `offset`?"), "{e}");
    let e = Harness::setup(&trocar_plugin_descriptor)
        .config("gain = \"big\"")
        .create()
        .unwrap_err()
        .to_string();
    assert!(e.contains("`gain` is a string"), "{e}");

    let mut h = Harness::setup(&trocar_plugin_descriptor)
        .config("gain = 2.0")
        .rate_hz(50.0)
        .create()
        .unwrap();
    assert!(h.log()[0].text.contains("created at 50 Hz"));
    h.step().unwrap(); // nothing fed yet: nothing written
    assert!(h.output(ports::scaled).is_none());
    h.feed(
        ports::state,
        &JointState {
            time_ns: 0,
            position: vec![1.5],
            velocity: vec![0.0],
        },
    );
    h.step().unwrap();
    let m = h.output(ports::scaled).unwrap();
    assert_eq!(
        h.now_ns(),
        20_000_000,
        "the second step is one 50 Hz period in"
    );
    assert_eq!(m.time_ns, 20_000_000);
    assert_eq!(
        m.values[0],
        ("value".to_string(), 2.5),
        "2 × 1.5 + the default −0.5"
    );
    assert_eq!(m.values[1], ("rate".to_string(), 50.0));
    // Not fed again: read as the same message, so nothing new is written.
    h.step().unwrap();
    assert!(h.output(ports::scaled).is_none());
    assert_eq!(h.refusals().len(), 1, "{:?}", h.refusals());
    assert!(
        h.refusals()[0]
            .reason
            .contains("takes Metrics, not JointState")
    );
}

#[test]
fn a_fault_ends_the_instance_with_its_reason() {
    let mut h = Harness::setup(&trocar_plugin_descriptor)
        .config("gain = 1.0\nfault_at = 2")
        .create()
        .unwrap();
    h.step().unwrap();
    assert_eq!(h.step().unwrap_err(), "asked to fault at step 2");
    assert_eq!(h.fault(), Some("asked to fault at step 2"));
    assert!(h.step().unwrap_err().starts_with("faulted earlier"));
}
