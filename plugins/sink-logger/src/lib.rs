//! `sink-logger`: writes every message on its bound inputs to CSV files in
//! the run directory, one file per port, named after the key it is bound to
//! (`trocar/ws/arm/joint_state` → `arm.joint_state.csv`), with headers MATLAB
//! and pandas read directly (`time_s,q1,…`). Sixteen inputs `in0`…`in15`
//! take any message type; unbound ones are ignored. Numbers are written in
//! Rust's shortest round-trip form, so two identical runs give identical
//! files.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;

use serde::Deserialize;
use trocar_plugin_api::config::{RunConfig, parse};
use trocar_plugin_api::msg::{
    self, CameraCommandMsg, Event, JointCommand, JointState, Message, Metrics, PoseMsg,
};
use trocar_plugin_api::{Context, Plugin, export_plugin};

#[derive(Debug, Deserialize)]
struct Config {
    run: RunConfig,
    dir: Option<String>,
}

/// The number of inputs.
pub const INPUTS: u32 = 16;

#[derive(Debug)]
struct Port {
    file: BufWriter<File>,
    header: bool,
}

/// The logger.
#[derive(Debug)]
pub struct Logger {
    dir: PathBuf,
    keys: BTreeMap<u32, String>,
    files: BTreeMap<u32, Port>,
}

fn secs(ns: u64) -> f64 {
    #[allow(clippy::cast_precision_loss)]
    let s = ns as f64 * 1e-9;
    s
}

fn row(values: impl IntoIterator<Item = String>) -> String {
    let mut s = values.into_iter().collect::<Vec<_>>().join(",");
    s.push('\n');
    s
}

fn numbered(prefix: &str, n: usize) -> impl Iterator<Item = String> + '_ {
    (1..=n).map(move |i| format!("{prefix}{i}"))
}

/// Header and row of one message.
fn csv(bytes: &[u8]) -> Result<(String, String), String> {
    let (t, _) = msg::peek(bytes).map_err(|e| e.to_string())?;
    let f = |v: &f64| format!("{v}");
    let err = |e: msg::DecodeError| e.to_string();
    Ok(match t {
        JointState::TYPE_ID => {
            let m = JointState::decode(bytes).map_err(err)?;
            let n = m.position.len();
            (
                row(std::iter::once("time_s".into())
                    .chain(numbered("q", n))
                    .chain(numbered("qd", n))),
                row(std::iter::once(f(&secs(m.time_ns)))
                    .chain(m.position.iter().map(f))
                    .chain(m.velocity.iter().map(f))),
            )
        }
        JointCommand::TYPE_ID => {
            let m = JointCommand::decode(bytes).map_err(err)?;
            (
                row(["time_s".to_string(), "mode".into()]
                    .into_iter()
                    .chain(numbered("v", m.values.len()))),
                row([f(&secs(m.time_ns)), (m.mode as u8).to_string()]
                    .into_iter()
                    .chain(m.values.iter().map(f))),
            )
        }
        CameraCommandMsg::TYPE_ID => {
            let m = CameraCommandMsg::decode(bytes).map_err(err)?;
            (
                "time_s,u_alpha,u_beta,u_gamma,u_z,buttons\n".into(),
                row([secs(m.time_ns), m.u_alpha, m.u_beta, m.u_gamma, m.u_z]
                    .iter()
                    .map(f)
                    .chain([m.buttons.to_string()])),
            )
        }
        PoseMsg::TYPE_ID => {
            let m = PoseMsg::decode(bytes).map_err(err)?;
            (
                "time_s,p_w,p_x,p_y,p_z,d_w,d_x,d_y,d_z\n".into(),
                row(std::iter::once(f(&secs(m.time_ns))).chain(m.vec8.iter().map(f))),
            )
        }
        Metrics::TYPE_ID => {
            let m = Metrics::decode(bytes).map_err(err)?;
            (
                row(std::iter::once("time_s".to_string())
                    .chain(m.values.iter().map(|(k, _)| k.clone()))),
                row(std::iter::once(f(&secs(m.time_ns))).chain(m.values.iter().map(|(_, v)| f(v)))),
            )
        }
        Event::TYPE_ID => {
            let m = Event::decode(bytes).map_err(err)?;
            (
                "time_s,kind,source,text\n".into(),
                format!(
                    "{},{},{},\"{}\"\n",
                    secs(m.time_ns),
                    m.kind as u8,
                    m.source,
                    m.text.replace('"', "'")
                ),
            )
        }
        other => return Err(format!("unknown message type {other}")),
    })
}

impl Plugin for Logger {
    fn create(_ctx: &mut Context<'_>, config: &str) -> Result<Self, String> {
        let c: Config = parse(config)?;
        let dir = c
            .dir
            .map_or_else(|| c.run.dir.clone(), |d| c.run.dir.join(d));
        std::fs::create_dir_all(&dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let mut keys = BTreeMap::new();
        for (port, key) in &c.run.inputs {
            let Some(i) = port.strip_prefix("in").and_then(|n| n.parse::<u32>().ok()) else {
                return Err(format!("unexpected input `{port}`"));
            };
            keys.insert(i, key.clone());
        }
        Ok(Self {
            dir,
            keys,
            files: BTreeMap::new(),
        })
    }

    fn step(&mut self, ctx: &mut Context<'_>) -> Result<(), String> {
        for (port, key) in &self.keys {
            let Some((bytes, true)) = ctx.read_bytes(*port)? else {
                continue;
            };
            let (header, line) = csv(bytes).map_err(|e| format!("{key}: {e}"))?;
            let p = match self.files.get_mut(port) {
                Some(p) => p,
                None => {
                    // trocar/<ws>/<instance>/<port> → <instance>.<port>.csv
                    let name = key.splitn(3, '/').nth(2).unwrap_or(key).replace('/', ".");
                    let path = self.dir.join(format!("{name}.csv"));
                    let file = File::create(&path)
                        .map_err(|e| format!("cannot create {}: {e}", path.display()))?;
                    self.files.entry(*port).or_insert(Port {
                        file: BufWriter::new(file),
                        header: false,
                    })
                }
            };
            if !p.header {
                p.file
                    .write_all(header.as_bytes())
                    .map_err(|e| e.to_string())?;
                p.header = true;
            }
            p.file
                .write_all(line.as_bytes())
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    }
}

impl Drop for Logger {
    fn drop(&mut self) {
        for p in self.files.values_mut() {
            let _ = p.file.flush();
        }
    }
}

export_plugin! {
    plugin: Logger,
    name: "sink-logger",
    kind: Sink,
    ports: [
        input "in0": Any, input "in1": Any, input "in2": Any, input "in3": Any,
        input "in4": Any, input "in5": Any, input "in6": Any, input "in7": Any,
        input "in8": Any, input "in9": Any, input "in10": Any, input "in11": Any,
        input "in12": Any, input "in13": Any, input "in14": Any, input "in15": Any,
    ],
}
