//! `trocar bench`: how many cycles a surgeon's command takes to reach the
//! driver, measured on the main workspace with its instances listed in
//! reverse (the driver first): the graph's schedule makes it zero whatever
//! the file's order.

use std::path::Path;

use trocar_msg::{JointState, Message};
use trocar_runtime::{RunOptions, Workspace, check, prepare};

/// Cycles from a step of the camera command (at t = 5 s) to the first
/// cycle in which the driver's joint state changes.
pub(crate) fn input_to_driver_cycles(ws_file: &Path) -> Result<u64, String> {
    let mut ws = Workspace::load(ws_file).map_err(|p| p.to_string())?;
    ws.instances.reverse();
    let surgeon = ws
        .instances
        .iter_mut()
        .find(|i| i.plugin == "input-script")
        .ok_or("the main workspace has no input-script instance")?;
    let keys: toml::Value = toml::from_str::<toml::Table>(
        "keys = [{ t = 0.0, u = [0.0, 0.0, 0.0, 0.0] }, { t = 5.0, u = [0.0, 0.0, 0.0, 0.02] }]",
    )
    .map_err(|e| e.to_string())?["keys"]
        .clone();
    surgeon.config.insert("keys".into(), keys);
    let name = surgeon.name.clone();
    let dir = std::env::temp_dir().join(format!("trocar-bench-latency-{}", std::process::id()));
    let prepared =
        prepare(check(ws).map_err(|e| e.to_string())?, &dir).map_err(|e| e.to_string())?;
    let mut opts = RunOptions::new(dir.clone());
    opts.duration_s = Some(10.0);
    opts.record = true;
    let report = prepared.run(&opts, |_| {});
    let _ = std::fs::remove_dir_all(&dir);
    let period_ns = report.time_s * 1e9 / report.cycles.max(1) as f64;
    let step_ns = (5.0 * 1e9_f64).round() as u64;
    let sent = report
        .recorded
        .iter()
        .find(|(k, t, _)| k.ends_with(&format!("/{name}/camera_command")) && *t >= step_ns)
        .map(|(_, t, _)| *t)
        .ok_or("the command step was not published")?;
    let states: Vec<(u64, Vec<f64>)> = report
        .recorded
        .iter()
        .filter(|(k, _, _)| k.ends_with("/joint_state"))
        .filter_map(|(_, t, b)| JointState::decode(b).ok().map(|s| (*t, s.position)))
        .collect();
    let moved = states
        .windows(2)
        .find(|w| {
            // Rounding moves a standing arm by 1e-16 rad: motion is more.
            w[1].0 >= sent
                && w[1]
                    .1
                    .iter()
                    .zip(&w[0].1)
                    .any(|(a, b)| (a - b).abs() > 1e-9)
        })
        .map(|w| w[1].0)
        .ok_or("the driver never moved after the command")?;
    #[allow(
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss,
        clippy::cast_precision_loss
    )]
    Ok(((moved - sent) as f64 / period_ns).round() as u64)
}
