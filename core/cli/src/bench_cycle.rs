//! `trocar bench`: the main workspace's cycle, end to end through the
//! runtime, with and without its logger (`trocar bench --cycle` times this
//! alone, for profiling: `perf record -g trocar bench --cycle`).
//!
//! The workspace is `workspaces/lwa3-camera.toml` without the endoscope
//! (on the simulated clock the loop would wait for its frames; its own
//! figures are timed apart). Each run's per-cycle time is its loop's wall
//! time over its cycles; the figure is the median and the worst of
//! several runs.

use std::path::Path;

use trocar_runtime::{RunOptions, Workspace, check, prepare};

use crate::bench::Figure;

/// The workspace, without the endoscope and, unless `logging`, without
/// its logger.
fn workspace(logging: bool) -> Result<Workspace, String> {
    let mut ws =
        Workspace::load(Path::new("workspaces/lwa3-camera.toml")).map_err(|p| p.to_string())?;
    let keep = |name: &str| name != "endoscope" && (logging || name != "logger");
    ws.instances.retain(|i| keep(&i.name));
    ws.bindings.retain(|b| keep(&b.from.0) && keep(&b.to.0));
    Ok(ws)
}

/// One run of `cycles` cycles: ns per cycle, and with `profile` each
/// node's share (see [`trocar_runtime::RunReport::profile`]).
fn run_once(
    logging: bool,
    cycles: u64,
    tag: usize,
    profile: bool,
) -> Result<(f64, Vec<(String, f64)>), String> {
    let dir = std::env::temp_dir().join(format!("trocar-bench-cycle-{}-{tag}", std::process::id()));
    let prepared = prepare(check(workspace(logging)?).map_err(|p| p.to_string())?, &dir)
        .map_err(|p| p.to_string())?;
    let mut opts = RunOptions::new(dir.clone());
    #[allow(clippy::cast_precision_loss, reason = "a few thousand cycles")]
    let duration = cycles as f64;
    opts.duration_s = Some(duration); // 1 Hz: one cycle per second of simulated time
    opts.profile = profile;
    let report = prepared.run(&opts, |_| {});
    let _ = std::fs::remove_dir_all(&dir);
    if !report.faults.is_empty() {
        return Err(format!(
            "the main workspace faulted while timed: {:?}",
            report.faults
        ));
    }
    #[allow(clippy::cast_precision_loss)]
    let per_cycle = report.wall_s * 1e9 / report.cycles.max(1) as f64;
    Ok((per_cycle, report.profile()))
}

/// One profiled run of each kind: each node's mean step, ns.
///
/// # Errors
/// The workspace's, as text.
pub(crate) fn cycle_profile(cycles: u64) -> Result<[Vec<(String, f64)>; 2], String> {
    Ok([
        run_once(true, cycles, 90, true)?.1,
        run_once(false, cycles, 91, true)?.1,
    ])
}

/// The cycle with its logger (MCAP + CSV) and without: `runs` runs of
/// `cycles` cycles each, alternating, after one untimed run of each.
///
/// # Errors
/// The workspace's, as text.
pub(crate) fn cycle_figures(cycles: u64, runs: usize) -> Result<Vec<Figure>, String> {
    let mut with = Vec::new();
    let mut without = Vec::new();
    run_once(true, cycles.min(500), 0, false)?;
    run_once(false, cycles.min(500), 1, false)?;
    for r in 0..runs {
        with.push(run_once(true, cycles, 2 * r + 2, false)?.0);
        without.push(run_once(false, cycles, 2 * r + 3, false)?.0);
    }
    let figure = |name: &str, mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        Figure {
            name: name.to_string(),
            median_ns: v[v.len() / 2],
            p99_ns: v[v.len() - 1],
            samples: cycles * v.len() as u64,
        }
    };
    Ok(vec![
        figure("main workspace cycle (5 plugins, MCAP + CSV logging)", with),
        figure("main workspace cycle (4 plugins, no logger)", without),
    ])
}
