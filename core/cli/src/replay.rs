//! `trocar replay RUN.mcap`: re-runs a logged workspace in simulated time,
//! feeding the logged outputs of its input instances to the same plugins
//! (or a swapped controller), and compares every other logged output with
//! what the re-run produces.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::Value;
use trocar_experiments::report::{Log, read_log};
use trocar_runtime::{RunOptions, Workspace, check, prepare};

use crate::error::{CliError, CliResult};

/// Arguments of `trocar replay`.
#[derive(Debug, clap::Args)]
pub(crate) struct ReplayArgs {
    /// The run's MCAP log.
    file: PathBuf,
    /// Replace every controller instance's plugin with this one (same ports).
    #[arg(long, value_name = "PLUGIN")]
    controller: Option<String>,
    /// Override an instance's configuration: INSTANCE.KEY=VALUE (TOML value).
    #[arg(long = "set", value_name = "INSTANCE.KEY=VALUE")]
    set: Vec<String>,
    /// Where the re-run's logs go (default: a temporary directory).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Exit non-zero when any output differs from the log.
    #[arg(long)]
    strict: bool,
    /// Print the comparison as one JSON object (docs/cli.md).
    #[arg(long)]
    json: bool,
    /// Trust the log's attached workspace like one of your own: load
    /// plugins from its plugin_dirs and the FMUs it names (a log from
    /// elsewhere could carry any shared library in them).
    #[arg(long)]
    trust_log: bool,
}

/// The plugins whose configuration names a shared library to load (an
/// FMU's binary).
const LOADS_CODE: [&str; 2] = ["driver-fmu", "fmu"];

/// Makes a logged workspace harmless unless the log is trusted: plugins
/// only from the installed directories, no FMU (its binary is code). What
/// it writes is kept inside the run directory by `check` in any case.
fn distrust(ws: &mut Workspace, file: &Path) -> CliResult {
    if !ws.plugin_dirs.is_empty() {
        eprintln!(
            "note: {}: the log's workspace names plugin_dirs ({}); plugins load only from the installed directories (--trust-log to use them)",
            file.display(),
            ws.plugin_dirs
                .iter()
                .map(|d| d.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
        ws.plugin_dirs.clear();
    }
    if let Some(i) = ws
        .instances
        .iter()
        .find(|i| LOADS_CODE.contains(&i.plugin.as_str()))
    {
        return Err(fail(format!(
            "{}: instance `{}` ({}) loads the FMU its log names, a shared library: replay it with --trust-log only if you trust where the log comes from",
            file.display(),
            i.name,
            i.plugin
        )));
    }
    Ok(())
}

/// The outcome of a replay.
#[derive(Debug)]
pub(crate) struct Comparison {
    pub(crate) compared: usize,
    pub(crate) mismatches: usize,
    pub(crate) per_topic: BTreeMap<String, (usize, usize)>,
}

fn fail(m: impl Into<String>) -> CliError {
    CliError(m.into())
}

/// Writes the logged workspace and the robot models it names into `dir`,
/// and returns the workspace, loaded, with its models pointing there.
fn restore_workspace(log: &Log, file: &Path, dir: &Path) -> CliResult<Workspace> {
    let ws_name = log.metadata.get("workspace_file").ok_or_else(|| {
        fail(format!(
            "{}: the log does not name its workspace file; it cannot be replayed",
            file.display()
        ))
    })?;
    let text = log.attachments.get(ws_name).ok_or_else(|| {
        fail(format!(
            "{}: the workspace file {ws_name} is not attached",
            file.display()
        ))
    })?;
    let text = String::from_utf8_lossy(text).into_owned();
    // Parse it as it was, where it was, to resolve its robot paths; then
    // point every model at its attached copy.
    let mut ws = Workspace::parse(Path::new(ws_name), &text)
        .map_err(|p| fail(format!("{}: logged workspace: {p}", file.display())))?;
    for (i, r) in ws.robots.iter_mut().enumerate() {
        let logged = std::fs::canonicalize(&r.model).unwrap_or_else(|_| r.model.clone());
        let data = log
            .attachments
            .get(&logged.display().to_string())
            .or_else(|| log.attachments.get(&r.model.display().to_string()))
            .ok_or_else(|| {
                fail(format!(
                    "{}: robot model {} is not attached",
                    file.display(),
                    r.model.display()
                ))
            })?;
        let name = r.model.file_name().map_or_else(
            || format!("robot{i}.toml"),
            |n| n.to_string_lossy().into_owned(),
        );
        let copy = dir.join(format!("{i}-{name}"));
        std::fs::write(&copy, data).map_err(|e| fail(format!("{}: {e}", copy.display())))?;
        r.model = copy;
    }
    Ok(ws)
}

fn type_id(schema: &str) -> Option<u8> {
    (1..=6u8).find(|t| trocar_msg::json::schema_name(*t) == schema)
}

/// A logged camera frame (Foxglove's image JSON, as the logger writes it)
/// against a re-run's Image (trocar's JSON): the same pixels (both base64)
/// at the same time.
fn same_image(logged: &Value, new: &Value) -> bool {
    let stamp = |v: &Value| {
        v["timestamp"]["sec"].as_u64().unwrap_or(0) * 1_000_000_000
            + v["timestamp"]["nsec"].as_u64().unwrap_or(0)
    };
    logged["data"] == new["data"] && stamp(logged) == new["time_ns"].as_u64().unwrap_or(u64::MAX)
}

/// Runs the replay; returns the comparison.
pub(crate) fn replay(a: &ReplayArgs) -> CliResult<Comparison> {
    let log = read_log(&a.file).map_err(|e| fail(e.to_string()))?;
    let dir = a.out.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("trocar-replay-{}", std::process::id()))
    });
    std::fs::create_dir_all(&dir).map_err(|e| fail(format!("{}: {e}", dir.display())))?;
    let mut ws = restore_workspace(&log, &a.file, &dir)?;
    if !a.trust_log {
        distrust(&mut ws, &a.file)?;
    }
    for s in &a.set {
        let (lhs, value) = s
            .split_once('=')
            .ok_or_else(|| fail(format!("--set {s}: write INSTANCE.KEY=VALUE")))?;
        let (inst, key) = lhs
            .split_once('.')
            .ok_or_else(|| fail(format!("--set {s}: write INSTANCE.KEY=VALUE")))?;
        let v: toml::Value = toml::from_str::<toml::Table>(&format!("v = {value}"))
            .map_err(|e| fail(format!("--set {s}: {}", e.message())))?
            .remove("v")
            .ok_or_else(|| fail(format!("--set {s}: no value")))?;
        let i = ws
            .instances
            .iter_mut()
            .find(|i| i.name == inst)
            .ok_or_else(|| fail(format!("--set {s}: no instance `{inst}`")))?;
        i.config.insert(key.to_string(), v);
    }
    let checked = check(ws.clone()).map_err(|p| fail(p.to_string()))?;
    // Which instances are replayed from the log: the inputs (the surgeon).
    let kinds: Vec<u8> = checked.libraries.iter().map(|l| l.info().kind).collect();
    let mut ws = checked.workspace;
    if let Some(c) = &a.controller {
        for (inst, kind) in ws.instances.iter_mut().zip(&kinds) {
            if *kind == trocar_plugin_api::raw::KIND_CONTROLLER {
                inst.plugin.clone_from(c);
            }
        }
    }
    let checked = check(ws).map_err(|p| {
        fail(format!(
            "with --controller {}: {p}",
            a.controller.as_deref().unwrap_or("")
        ))
    })?;
    let ws = &checked.workspace;
    let mut opts = RunOptions::new(dir.join("run"));
    opts.record = true;
    let mut replayed_topics = Vec::new();
    for (inst, lib) in ws.instances.iter().zip(&checked.libraries) {
        if lib.info().kind != trocar_plugin_api::raw::KIND_INPUT {
            continue;
        }
        let mut msgs = Vec::new();
        for p in lib.info().ports.iter().filter(|p| !p.input) {
            let key = ws.key(&inst.name, &p.name);
            let bound = ws
                .bindings
                .iter()
                .any(|b| b.from.0 == inst.name && b.from.1 == p.name);
            let Some(logged) = log.topics.get(&key) else {
                if bound {
                    return Err(fail(format!(
                        "{}: cannot replay `{}`: its output {key} was not logged (bind it to the logger)",
                        a.file.display(),
                        inst.name
                    )));
                }
                // Unbound and unlogged (e.g. a script's safety_command that
                // published no order): replayed as silent, and said so.
                eprintln!(
                    "note: {key} is neither bound nor logged; replayed as silent (bind it to the logger if it carried messages)"
                );
                continue;
            };
            let t = log
                .schemas
                .get(&key)
                .and_then(|s| type_id(s))
                .ok_or_else(|| fail(format!("{key}: unknown schema")))?;
            for (_, v) in logged {
                let bytes =
                    trocar_msg::json::from_json(t, v).map_err(|e| fail(format!("{key}: {e}")))?;
                let time = v["time_ns"].as_u64().unwrap_or(0);
                msgs.push((time, p.name.clone(), bytes));
            }
            replayed_topics.push(key);
        }
        opts.replay.insert(inst.name.clone(), msgs);
    }
    // As long as the logged run: its last message.
    #[allow(clippy::cast_precision_loss)]
    let end = log
        .topics
        .values()
        .flat_map(|v| v.iter().map(|(t, _)| *t))
        .fold(0.0f64, f64::max);
    opts.duration_s = Some(end + 1.0 / ws.rate_hz);
    let prepared = prepare(checked, &dir.join("run")).map_err(|p| fail(p.to_string()))?;
    let report = prepared.run(&opts, |_| {});
    if !report.faults.is_empty() {
        eprintln!("warning: the replay faulted: {:?}", report.faults);
    }
    // Compare every logged topic that the re-run also produced.
    let mut rerun: BTreeMap<String, Vec<Value>> = BTreeMap::new();
    for (key, _, bytes) in &report.recorded {
        if let Ok(v) = trocar_msg::json::to_json(bytes) {
            rerun.entry(key.clone()).or_default().push(v);
        }
    }
    let mut cmp = Comparison {
        compared: 0,
        mismatches: 0,
        per_topic: BTreeMap::new(),
    };
    for (topic, logged) in &log.topics {
        if replayed_topics.contains(topic) {
            continue;
        }
        let Some(new) = rerun.get(topic) else {
            continue;
        };
        let n = logged.len().max(new.len());
        let image = log
            .schemas
            .get(topic)
            .is_some_and(|s| s == "foxglove.CompressedImage" || s == "foxglove.RawImage");
        let differ = (0..n)
            .filter(|i| match (logged.get(*i).map(|(_, v)| v), new.get(*i)) {
                (Some(a), Some(b)) if image => !same_image(a, b),
                (a, b) => a != b,
            })
            .count();
        cmp.compared += n;
        cmp.mismatches += differ;
        cmp.per_topic.insert(topic.clone(), (n, differ));
    }
    Ok(cmp)
}

pub(crate) fn run_replay(a: &ReplayArgs) -> CliResult {
    let cmp = replay(a)?;
    if cmp.compared == 0 {
        return Err(fail(format!(
            "{}: nothing to compare: no logged output of a replayed instance",
            a.file.display()
        )));
    }
    if a.json {
        let topics: Vec<Value> = cmp
            .per_topic
            .iter()
            .map(|(t, (n, d))| serde_json::json!({"topic": t, "messages": n, "mismatches": d}))
            .collect();
        let out = serde_json::json!({
            "file": a.file.display().to_string(),
            "compared": cmp.compared,
            "mismatches": cmp.mismatches,
            "topics": topics,
        });
        let text = serde_json::to_string_pretty(&out).map_err(|e| fail(e.to_string()))?;
        println!("{text}");
    } else {
        for (topic, (n, d)) in &cmp.per_topic {
            println!("{topic:<60} {n:>7} messages, {d:>6} mismatches");
        }
        println!(
            "replay: {} messages compared, mismatches = {}",
            cmp.compared, cmp.mismatches
        );
    }
    if a.strict && cmp.mismatches > 0 {
        return Err(fail(format!(
            "{} of {} replayed messages differ from the log",
            cmp.mismatches, cmp.compared
        )));
    }
    Ok(())
}
