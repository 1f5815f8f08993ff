//! `trocar run`, `trocar check`, `trocar plugins`.

use std::io::{IsTerminal, Write};
use std::path::PathBuf;

use trocar_runtime::{RunOptions, prepare};

use crate::inspect::{check_fmus, load_checked};

use crate::error::{CliError, CliResult};
use crate::network::ZenohArgs;

/// Arguments of `trocar run`.
#[derive(Debug, clap::Args)]
pub(crate) struct RunArgs {
    /// The workspace file.
    file: PathBuf,
    /// Run length in seconds (default: the workspace's duration_s, else 10).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Run on the wall clock at the workspace's rate.
    #[arg(long)]
    realtime: bool,
    /// Where run directories go.
    #[arg(long, value_name = "DIR", default_value = "runs")]
    runs_dir: PathBuf,
    /// No progress line.
    #[arg(long, short)]
    quiet: bool,
    /// The bus: `inproc` (one process) or `zenoh` (every port on Zenoh,
    /// on the wall clock; with --node, one process per node).
    #[arg(long, value_enum, default_value = "inproc")]
    bus: BusKind,
    /// Run only this node's instances (repeatable); wait for the others.
    #[arg(long, value_name = "NAME")]
    node: Vec<String>,
    #[command(flatten)]
    zenoh: ZenohArgs,
    /// How long to wait for the other nodes, s.
    #[arg(long, value_name = "S", default_value_t = 30.0)]
    wait: f64,
    /// Serve the run live over the Foxglove WebSocket protocol (default
    /// 127.0.0.1:8765), through this process's sink-logger: in Foxglove,
    /// Open connection → Foxglove WebSocket → ws://ADDR.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    foxglove: Option<String>,
    /// Print the summary as one JSON object on stdout (docs/cli.md); the
    /// notes before it go to stderr.
    #[arg(long)]
    json: bool,
    /// Time every node's steps and print each one's mean (two clock
    /// readings per node and cycle: off unless asked).
    #[arg(long)]
    profile: bool,
}

/// Which bus a run uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum BusKind {
    /// The in-process bus (deterministic on the simulated clock).
    Inproc,
    /// Eclipse Zenoh.
    Zenoh,
}

fn timestamp() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    // UTC date and time from the Unix epoch (civil-from-days, no dependency).
    let days = secs.div_euclid(86_400).cast_signed();
    let rem = secs.rem_euclid(86_400);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// `--foxglove ADDR` (or the workspace's `[foxglove]` table): a
/// sink-logger of this process serves the live view (its `live` key) —
/// the table's `logger`, else the first.
fn serve_live(
    ws: &mut trocar_runtime::Workspace,
    local: &[bool],
    addr: &str,
    named: Option<&str>,
) -> CliResult {
    let logger = ws
        .instances
        .iter_mut()
        .enumerate()
        .find(|(i, inst)| {
            inst.plugin == "sink-logger"
                && named.is_none_or(|n| inst.name == n)
                && local.get(*i).copied().unwrap_or(true)
        })
        .map(|(_, inst)| inst)
        .ok_or_else(|| {
            CliError(match named {
                Some(n) => format!(
                    "[foxglove] logger = \"{n}\" runs on another node: serve the live view there (its `trocar run --node`), or name a logger of this process"
                ),
                None => "--foxglove serves the run through a sink-logger of this process: add one (docs/logs.md#live-in-foxglove)"
                    .into(),
            })
        })?;
    if let Some(old) = logger.config.get("live") {
        eprintln!(
            "note: the live view on {addr} replaces the logger `{}`'s live = {old}",
            logger.name
        );
    }
    logger.config.insert("live".into(), addr.into());
    Ok(())
}

pub(crate) fn run_run(a: &RunArgs) -> CliResult {
    if let Some(d) = a.duration
        && !(d.is_finite() && d > 0.0 && d <= 1e7)
    {
        return Err(CliError(format!(
            "--duration {d}: write a positive number of seconds, at most 1e7"
        )));
    }
    let mut checked = load_checked(&a.file)?;
    if a.duration.is_some() {
        // Plugins are told the run's length (a logger estimates its CSV).
        checked.workspace.duration_s = a.duration;
    }
    let name = checked.workspace.name.clone();
    let zenoh = a.bus == BusKind::Zenoh;
    if !zenoh && (!a.node.is_empty() || a.zenoh.given()) {
        return Err(CliError(
            "--node, --listen, --connect and --zenoh-config need --bus zenoh".into(),
        ));
    }
    if !(a.wait.is_finite() && a.wait >= 0.0) {
        return Err(CliError(format!(
            "--wait {}: must be a number of seconds ≥ 0",
            a.wait
        )));
    }
    let plan = trocar_runtime::distributed::plan(&checked, &a.node)
        .map_err(|p| CliError(p.to_string()))?;
    // A bad FMU is found here, before a run directory exists (only this
    // process's: another node's FMU file lives on that node's machine).
    check_fmus(&checked.workspace, &plan.local)?;
    if let Some(addr) = &a.foxglove {
        serve_live(&mut checked.workspace, &plan.local, addr, None)?;
    } else if let Some(v) = checked.workspace.foxglove.clone() {
        // In a distributed run only the node of the table's logger serves.
        let here = checked
            .workspace
            .instances
            .iter()
            .zip(&plan.local)
            .any(|(i, l)| *l && i.name == v.logger);
        if here {
            serve_live(
                &mut checked.workspace,
                &plan.local,
                &v.listen,
                Some(&v.logger),
            )?;
        }
    }
    if zenoh && checked.workspace.clock != trocar_runtime::ClockMode::Wall {
        // Other processes cannot follow a simulated clock.
        note(
            a.json,
            &format!(
                "{name}: on Zenoh the run uses the wall clock at {} Hz",
                checked.workspace.rate_hz
            ),
        );
        checked.workspace.clock = trocar_runtime::ClockMode::Wall;
    }
    if a.realtime {
        // The plugins must know too: sinks never wait on the wall clock, and
        // the tracker times the loop only there.
        checked.workspace.clock = trocar_runtime::ClockMode::Wall;
    }
    let wall = checked.workspace.clock == trocar_runtime::ClockMode::Wall;
    let mut run_dir = a.runs_dir.join(format!("{name}-{}", timestamp()));
    let mut k = 1;
    while run_dir.exists() {
        run_dir = a.runs_dir.join(format!("{name}-{}-{k}", timestamp()));
        k += 1;
    }
    let bus = if zenoh {
        // A node presents its own credential, and enforces the access
        // control generated from the graph.
        let identity = (a.node.len() == 1).then(|| a.node[0].as_str());
        let acl = trocar_zenoh::security::acl(&checked).ok();
        let opts = a
            .zenoh
            .options(checked.workspace.security.dir.as_deref(), identity, acl)?;
        if opts.tls.is_some() && a.node.len() != 1 {
            return Err(CliError(
                "a secure run is one node per process (each presents its node's credential): give exactly one --node"
                    .into(),
            ));
        }
        let session = trocar_zenoh::open(&opts).map_err(|e| CliError(e.to_string()))?;
        let bus =
            trocar_zenoh::ZenohBus::new(session, &plan).map_err(|e| CliError(e.to_string()))?;
        if !plan.others.is_empty() {
            let nodes = if a.node.len() == 1 {
                format!("node `{}`", a.node[0])
            } else {
                format!("nodes {}", a.node.join(", "))
            };
            note(
                a.json,
                &format!(
                    "{name}: {nodes} waiting up to {:.0} s for {}",
                    a.wait,
                    plan.others.join(", ")
                ),
            );
            bus.wait_for_nodes(
                &name,
                &plan.others,
                std::time::Duration::from_secs_f64(a.wait),
                |missing, waited| {
                    eprintln!(
                        "{name}: still waiting for {} ({:.1} s)",
                        missing.join(", "),
                        waited.as_secs_f64()
                    );
                },
            )
            .map_err(|e| CliError(e.to_string()))?;
            note(a.json, &format!("{name}: every node is up"));
        }
        Some(bus)
    } else {
        None
    };
    let mut prepared = if zenoh {
        trocar_runtime::prepare_node(checked, &run_dir, &plan)
    } else {
        prepare(checked, &run_dir)
    }
    .map_err(|p| CliError(p.to_string()))?;
    if let Some(bus) = bus {
        prepared.attach(Box::new(bus));
    }
    // SIGINT and SIGTERM end the run after the current cycle: the loop stops,
    // drivers hold, and every sink closes its files (the MCAP gets its index).
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, std::sync::Arc::clone(&stop))
            .map_err(|e| CliError(format!("cannot install the signal handler: {e}")))?;
    }
    let opts = RunOptions {
        duration_s: a.duration,
        realtime: a.realtime,
        run_dir: run_dir.clone(),
        stop: Some(stop),
        replay: Default::default(),
        record: false,
        profile: a.profile,
    };
    // A live progress line on a terminal; nothing in pipes and logs.
    let live = !a.quiet && std::io::stderr().is_terminal();
    let report = prepared.run(&opts, |p| {
        if live {
            #[allow(clippy::cast_precision_loss)]
            let pct = 100.0 * p.cycle as f64 / p.total as f64;
            eprint!("\r{name}: cycle {}/{} ({pct:.0}%)", p.cycle, p.total);
            let _ = std::io::stderr().flush();
        }
    });
    if live {
        eprintln!();
    }
    if a.json {
        let text = serde_json::to_string_pretty(&summary_json(&name, wall, zenoh, &report))
            .map_err(|e| CliError(e.to_string()))?;
        println!("{text}");
    } else {
        print_summary(&name, wall, zenoh, &report);
    }
    let failures = report.failures();
    if failures.is_empty() {
        Ok(())
    } else {
        Err(CliError(format!(
            "the run failed ({}): {} (an instance the workspace marks tolerate_faults = true does not fail it)",
            failures.len(),
            failures.join("; ")
        )))
    }
}

/// Arguments of `trocar report`.
#[derive(Debug, clap::Args)]
pub(crate) struct ReportArgs {
    /// The run's MCAP log (runs/<name>-<timestamp>/run.mcap).
    file: PathBuf,
    /// Where the PNGs go.
    #[arg(short, long, value_name = "DIR")]
    out: PathBuf,
    /// Print what was read and written as one JSON object (docs/cli.md).
    #[arg(long)]
    json: bool,
}

pub(crate) fn run_report(a: &ReportArgs) -> CliResult {
    let log = trocar_experiments::report::read_log(&a.file).map_err(|e| CliError(e.to_string()))?;
    let files = trocar_experiments::report::write_report(&log, &a.out)?;
    if a.json {
        let out = serde_json::json!({
            "file": a.file.display().to_string(),
            "workspace": log.metadata.get("workspace"),
            "topics": log.topics.len(),
            "messages": log.topics.values().map(Vec::len).sum::<usize>(),
            "wrote": files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
        });
        let text = serde_json::to_string_pretty(&out).map_err(|e| CliError(e.to_string()))?;
        println!("{text}");
        return Ok(());
    }
    println!(
        "{}: workspace `{}`, {} topics, {} messages",
        a.file.display(),
        log.metadata.get("workspace").map_or("?", String::as_str),
        log.topics.len(),
        log.topics.values().map(Vec::len).sum::<usize>()
    );
    for f in files {
        println!("wrote {}", f.display());
    }
    Ok(())
}

/// A line before the summary: on stdout, or on stderr under `--json`.
fn note(json: bool, line: &str) {
    if json {
        eprintln!("{line}");
    } else {
        println!("{line}");
    }
}

/// The end of a run, for people.
fn print_summary(name: &str, wall: bool, zenoh: bool, report: &trocar_runtime::RunReport) {
    if report.stopped {
        println!(
            "{name}: stopped by a signal after {} cycles; robots held, logs closed",
            report.cycles
        );
    }
    println!(
        "{name}: {} cycles, {:.3} s {}, wall {:.3} s{}",
        report.cycles,
        report.time_s,
        if wall {
            "on the wall clock"
        } else {
            "simulated"
        },
        report.wall_s,
        if wall {
            format!(", {} cycles over their period", report.overruns)
        } else {
            String::new()
        }
    );
    let profile = report.profile();
    if !profile.is_empty() {
        println!("time per cycle, by node (--profile):");
        for (node, ns) in &profile {
            println!("    {node:<24} {:>10.3} µs", ns / 1e3);
        }
    }
    for (key, values) in &report.metrics {
        println!("{key}:");
        for (k, v) in values {
            if let Some(base) = k.strip_suffix("_m") {
                println!("    {:<24} {:>14.6} mm", base, v * 1e3);
            } else {
                println!("    {k:<24} {v:>14.6}");
            }
        }
    }
    for s in &report.safety {
        let c = s.counts;
        println!(
            "safety `{}`: {} at the end; {} commands forwarded, {} scaled to the limits, {} refused, {} dropped, {} transitions",
            s.robot,
            s.state.name(),
            c.forwarded,
            c.scaled,
            c.refused,
            c.dropped,
            s.transitions.len()
        );
        for t in s
            .transitions
            .iter()
            .filter(|t| t.from != t.to || t.kind != trocar_msg::EventKind::Info)
            .take(8)
        {
            #[allow(clippy::cast_precision_loss)]
            let ts = t.time_ns as f64 * 1e-9;
            println!(
                "    t = {ts:.3} s  {} → {}: {}",
                t.from.name(),
                t.to.name(),
                t.reason
            );
        }
    }
    for r in &report.refused {
        println!(
            "{}: {} writes refused by the host (on {})",
            r.instance,
            r.count,
            r.ports.join(", ")
        );
    }
    if zenoh {
        println!(
            "zenoh: {} messages received ({} more superseded by a newer one in the same cycle)",
            report.received, report.superseded
        );
    }
    for (key, (n, why)) in &report.dropped {
        println!("{key}: {n} messages from the network dropped (last: {why})");
    }
    println!("logs: {}", report.run_dir.display());
    // What the closed files hold (the loggers' metrics are those of their
    // last cycle, before their writers finished).
    for (file, info) in closed_logs(&report.run_dir) {
        println!(
            "  {}: {} messages in {} channels, {:.1} MB, closed{}",
            file.strip_prefix(&report.run_dir)
                .unwrap_or(&file)
                .display(),
            info.messages,
            info.channels.len(),
            info.bytes as f64 / 1e6,
            if info.summary {
                ""
            } else {
                " without its summary"
            }
        );
    }
}

/// The end of a run, for scripts: the same facts as [`print_summary`].
fn summary_json(
    name: &str,
    wall: bool,
    zenoh: bool,
    report: &trocar_runtime::RunReport,
) -> serde_json::Value {
    use serde_json::json;
    let metrics: serde_json::Map<String, serde_json::Value> = report
        .metrics
        .iter()
        .map(|(key, values)| {
            let m: serde_json::Map<String, serde_json::Value> =
                values.iter().map(|(k, v)| (k.clone(), json!(v))).collect();
            (key.clone(), serde_json::Value::Object(m))
        })
        .collect();
    json!({
        "workspace": name,
        "clock": if wall { "wall" } else { "simulated" },
        "cycles": report.cycles,
        "time_s": report.time_s,
        "wall_s": report.wall_s,
        "profile": report.profile().into_iter().map(|(node, ns)| json!({"node": node, "mean_ns": ns})).collect::<Vec<_>>(),
        "cycles_over_period": wall.then_some(report.overruns),
        "stopped_by_signal": report.stopped,
        "metrics": metrics,
        "safety": report.safety.iter().map(|s| json!({
            "robot": s.robot,
            "state": s.state.name(),
            "forwarded": s.counts.forwarded,
            "scaled": s.counts.scaled,
            "refused": s.counts.refused,
            "dropped": s.counts.dropped,
            "transitions": s.transitions.iter().map(|t| json!({
                "time_s": t.time_ns as f64 * 1e-9,
                "from": t.from.name(),
                "to": t.to.name(),
                "reason": t.reason,
            })).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
        "refused_writes": report.refused.iter().map(|r| json!({
            "instance": r.instance, "count": r.count, "ports": r.ports,
        })).collect::<Vec<_>>(),
        "faults": report.faults.iter().map(|f| json!({
            "instance": f.instance, "time_s": f.time_s, "reason": f.reason,
        })).collect::<Vec<_>>(),
        "zenoh": zenoh.then(|| json!({
            "received": report.received,
            "superseded": report.superseded,
            "dropped": report.dropped.iter().map(|(k, (n, why))| json!({
                "key": k, "count": n, "last_reason": why,
            })).collect::<Vec<_>>(),
        })),
        "failures": report.failures(),
        "logs": report.run_dir.display().to_string(),
        "mcap": closed_logs(&report.run_dir).iter().map(|(f, i)| json!({
            "file": f.display().to_string(),
            "messages": i.messages,
            "channels": i.channels.len(),
            "bytes": i.bytes,
            "summary": i.summary,
        })).collect::<Vec<_>>(),
    })
}

/// Every `run.mcap` in the run directory (and a logger's sub-directory),
/// read back after the run: what the files really hold.
fn closed_logs(run_dir: &std::path::Path) -> Vec<(PathBuf, trocar_experiments::log_info::LogInfo)> {
    let mut files = vec![run_dir.join("run.mcap")];
    if let Ok(entries) = std::fs::read_dir(run_dir) {
        let mut subs: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path().join("run.mcap")))
            .collect();
        subs.sort();
        files.extend(subs);
    }
    files
        .into_iter()
        .filter(|f| f.is_file())
        .filter_map(|f| {
            trocar_experiments::log_info::log_info(&f)
                .ok()
                .map(|i| (f, i))
        })
        .collect()
}
