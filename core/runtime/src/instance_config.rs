//! The configuration text an instance's `create` receives: its own table,
//! `[robot]` and `[run]`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use trocar_plugin_api::declared::ConfigKey;

use crate::workspace::{ClockMode, Instance, Robot, Workspace};

/// The configuration text an instance's `create` receives: its own table,
/// plus `[robot]` (name, model, links, initial joints, base, trocar) when it
/// has a robot, and `[run]` (workspace, instance, rate, directory, and the
/// key each input is bound to). A plugin that declares its configuration
/// (ABI 1.2) gets the declared default of every key the instance leaves
/// out. Keys come first, one per line (`key = value`), then the tables:
/// the order the C helpers of `trocar_plugin.h` read.
#[must_use]
pub fn instance_config(
    ws: &Workspace,
    inst: &Instance,
    run_dir: &Path,
    inputs: &BTreeMap<String, String>,
    declared: Option<&[ConfigKey]>,
) -> String {
    let mut t = inst.config.clone();
    if let Some(keys) = declared {
        trocar_plugin_api::declared::fill_defaults(keys, &mut t);
    }
    if let Some(r) = inst.robot.as_deref().and_then(|n| ws.robot(n)) {
        t.insert("robot".into(), toml::Value::Table(robot_table(r)));
    }
    let mut run = toml::Table::new();
    let mut robots = toml::Table::new();
    for r in &ws.robots {
        robots.insert(r.name.clone(), toml::Value::Table(robot_table(r)));
    }
    run.insert("robots".into(), toml::Value::Table(robots));
    run_table(ws, inst, run_dir, inputs, t, run)
}

/// A robot as the `[robot]` table plugins read.
fn robot_table(r: &Robot) -> toml::Table {
    {
        let mut rt = toml::Table::new();
        rt.insert("name".into(), r.name.clone().into());
        rt.insert("model".into(), r.model.display().to_string().into());
        if let Some(b) = &r.base_link {
            rt.insert("base_link".into(), b.clone().into());
        }
        if let Some(b) = &r.tip_link {
            rt.insert("tip_link".into(), b.clone().into());
        }
        rt.insert(
            "initial_joints".into(),
            toml::Value::Array(
                r.initial_joints
                    .iter()
                    .map(|v| toml::Value::Float(*v))
                    .collect(),
            ),
        );
        if let Some(b) = &r.base {
            rt.insert("base".into(), toml::Value::Table(b.clone()));
        }
        if let Some(b) = &r.trocar {
            rt.insert("trocar".into(), toml::Value::Table(b.clone()));
        }
        rt
    }
}

fn run_table(
    ws: &Workspace,
    inst: &Instance,
    run_dir: &Path,
    inputs: &BTreeMap<String, String>,
    mut t: toml::Table,
    mut run: toml::Table,
) -> String {
    run.insert("workspace".into(), ws.name.clone().into());
    run.insert("instance".into(), inst.name.clone().into());
    run.insert("rate_hz".into(), ws.rate_hz.into());
    // The run's default length (Prepared::run's) when the workspace gives none.
    run.insert("duration_s".into(), ws.duration_s.unwrap_or(10.0).into());
    run.insert(
        "clock".into(),
        if ws.clock == ClockMode::Wall {
            "wall"
        } else {
            "simulated"
        }
        .into(),
    );
    run.insert("dir".into(), run_dir.display().to_string().into());
    let ws_dir = ws
        .path
        .parent()
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    run.insert("workspace_dir".into(), ws_dir.display().to_string().into());
    let abs = |p: &Path| {
        std::fs::canonicalize(p)
            .unwrap_or_else(|_| p.to_path_buf())
            .display()
            .to_string()
    };
    run.insert("workspace_file".into(), abs(&ws.path).into());
    run.insert(
        "robot_models".into(),
        toml::Value::Array(
            ws.robots
                .iter()
                .map(|r| toml::Value::String(abs(&r.model)))
                .collect(),
        ),
    );
    let mut ins = toml::Table::new();
    for (port, key) in inputs {
        ins.insert(port.clone(), key.clone().into());
    }
    run.insert("inputs".into(), toml::Value::Table(ins));
    t.insert("run".into(), toml::Value::Table(run));
    toml::to_string(&t).unwrap_or_default()
}
