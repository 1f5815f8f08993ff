//! `trocar bench`: wall-clock loops — a bare sleep-until-deadline loop and
//! the Omega 7 workspace — timed at a fixed rate.

use std::path::Path;

use serde::Serialize;
use trocar_runtime::{RunOptions, Workspace, check, prepare};

/// Timing of a wall-clock loop.
#[derive(Debug, Serialize)]
pub(crate) struct LoopFigures {
    pub(crate) name: String,
    pub(crate) rate_hz: f64,
    pub(crate) cycles: u64,
    pub(crate) period_mean_us: f64,
    pub(crate) period_max_us: f64,
    /// RMS and max of |period − nominal|.
    pub(crate) jitter_rms_us: f64,
    pub(crate) jitter_max_us: f64,
    /// Cycles whose deadline had passed when their work ended.
    pub(crate) overruns: u64,
}

/// The bare loop: sleep until each absolute deadline (`std::thread::sleep`,
/// i.e. `nanosleep`, the same wait the runtime uses) and timestamp the
/// wake-ups — the floor any loop on this machine and kernel sits on.
pub(crate) fn bare_loop(rate_hz: f64, seconds: f64) -> LoopFigures {
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let n = (rate_hz * seconds) as u64;
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let dt_ns = (1e9 / rate_hz) as u64;
    let start = std::time::Instant::now();
    let mut wakes = Vec::with_capacity(usize::try_from(n).unwrap_or(0) + 1);
    wakes.push(start);
    let mut overruns = 0;
    for k in 0..n {
        let deadline = start + std::time::Duration::from_nanos((k + 1) * dt_ns);
        let now = std::time::Instant::now();
        if now > deadline {
            overruns += 1;
        } else {
            std::thread::sleep(deadline - now);
        }
        wakes.push(std::time::Instant::now());
    }
    #[allow(clippy::cast_precision_loss)]
    let dt_us = dt_ns as f64 / 1e3;
    let periods: Vec<f64> = wakes
        .windows(2)
        .map(|w| (w[1] - w[0]).as_secs_f64() * 1e6)
        .collect();
    #[allow(clippy::cast_precision_loss)]
    let count = periods.len().max(1) as f64;
    LoopFigures {
        name: "bare sleep-until-deadline loop".into(),
        rate_hz,
        cycles: n,
        period_mean_us: periods.iter().sum::<f64>() / count,
        period_max_us: periods.iter().copied().fold(0.0, f64::max),
        jitter_rms_us: (periods.iter().map(|p| (p - dt_us).powi(2)).sum::<f64>() / count).sqrt(),
        jitter_max_us: periods
            .iter()
            .map(|p| (p - dt_us).abs())
            .fold(0.0, f64::max),
        overruns,
    }
}

/// The Omega 7 workspace (on the SDK double unless an SDK is installed) on
/// the wall clock at `rate_hz`, timed by its tracker.
pub(crate) fn omega_loop(rate_hz: f64, seconds: f64) -> Result<LoopFigures, String> {
    let mut ws = Workspace::load(Path::new("workspaces/lwa3-camera-omega7.toml"))
        .map_err(|p| p.to_string())?;
    ws.rate_hz = rate_hz;
    ws.clock = trocar_runtime::ClockMode::Wall;
    timed_run(
        ws,
        seconds,
        "trocar/lwa3-camera-omega7/tracker/metrics",
        "Omega 7 workspace (5 plugins, MCAP + CSV logging)",
    )
}

/// Runs `ws` on the wall clock for `seconds` in real time and reads the
/// loop's timing from its tracker's metrics (`tracker` names their key).
pub(crate) fn timed_run(
    ws: Workspace,
    seconds: f64,
    tracker: &str,
    name: &str,
) -> Result<LoopFigures, String> {
    let rate_hz = ws.rate_hz;
    let dir = std::env::temp_dir().join(format!("trocar-bench-loop-{}", std::process::id()));
    let prepared =
        prepare(check(ws).map_err(|p| p.to_string())?, &dir).map_err(|p| p.to_string())?;
    let mut opts = RunOptions::new(dir.clone());
    opts.duration_s = Some(seconds);
    opts.realtime = true;
    let report = prepared.run(&opts, |_| {});
    let _ = std::fs::remove_dir_all(&dir);
    let m = report
        .metrics
        .get(tracker)
        .ok_or(format!("the workspace published no {tracker}"))?;
    let get = |k: &str| {
        m.iter()
            .find(|(n, _)| n == k)
            .map(|(_, v)| *v)
            .ok_or(format!("tracker metric {k} missing"))
    };
    Ok(LoopFigures {
        name: name.into(),
        rate_hz,
        cycles: report.cycles,
        period_mean_us: get("loop_period_mean_s")? * 1e6,
        period_max_us: get("loop_period_max_s")? * 1e6,
        jitter_rms_us: get("loop_jitter_rms_s")? * 1e6,
        jitter_max_us: get("loop_jitter_max_s")? * 1e6,
        overruns: report.overruns,
    })
}
