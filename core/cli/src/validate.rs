//! `trocar plugin validate LIB`: a conformance checker in the spirit of
//! clap-validator. Each check runs in a child process (`trocar plugin
//! check`, hidden), so that a plugin that crashes, hangs or corrupts memory
//! fails that check and cannot take the validator down.

use std::io::Read as _;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::error::{CliError, CliResult};

/// `trocar plugin …`.
#[derive(Debug, clap::Subcommand)]
pub(crate) enum PluginCommand {
    /// Check a plugin library against the ABI's rules: descriptor, create
    /// with empty, garbage and unknown-key configurations, step with no,
    /// NaN and wrong-length inputs, valid outputs, create/destroy cycles,
    /// step time and memory over many steps. Each check runs in its own
    /// process; exits 1 when any fails.
    Validate(ValidateArgs),
    /// One check, in this process (what `validate` runs in each child).
    #[command(hide = true)]
    Check(CheckArgs),
}

/// What the plugin is run with.
#[derive(Debug, Clone, clap::Args)]
pub(crate) struct Setup {
    /// The instance's configuration, as TOML text (e.g. 'target = [0.0,
    /// 0.8, 0.0, 0.8, 0.0, 1.5, 0.0]'), for plugins that need keys to be
    /// created.
    #[arg(long, value_name = "TOML", default_value = "")]
    pub(crate) config: String,
    /// The robot model the instance gets in `[robot]`, as robot `robot`
    /// (default: the LWA3 endoscope arm of the thesis, for every kind but
    /// input plugins, which get no robot unless this is given).
    #[arg(long, value_name = "FILE")]
    pub(crate) robot: Option<PathBuf>,
    /// The robot's joint values at start, comma-separated (default: the
    /// LWA3's start of the main workspace).
    #[arg(
        long,
        value_name = "Q,…",
        value_delimiter = ',',
        allow_hyphen_values = true
    )]
    pub(crate) joints: Vec<f64>,
    /// Another robot of the room (same model and joints), in
    /// `[run.robots]` only: for a plugin that follows another arm (e.g.
    /// controller-tool-rcm with `camera = "<NAME>"`).
    #[arg(long, value_name = "NAME")]
    pub(crate) other_robot: Option<String>,
    /// Steps of the performance check.
    #[arg(long, default_value_t = 100_000)]
    pub(crate) steps: u64,
}

/// Arguments of `trocar plugin validate`.
#[derive(Debug, clap::Args)]
pub(crate) struct ValidateArgs {
    /// The plugin library (`libtrocar_plugin_<name>.so`).
    lib: PathBuf,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
    /// Seconds each check may take before it counts as hung.
    #[arg(long, default_value_t = 120.0)]
    timeout: f64,
    #[command(flatten)]
    setup: Setup,
}

/// Arguments of the hidden `trocar plugin check`.
#[derive(Debug, clap::Args)]
pub(crate) struct CheckArgs {
    /// The library.
    lib: PathBuf,
    /// The check's name.
    check: String,
    #[command(flatten)]
    setup: Setup,
}

/// One check's result.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct Outcome {
    /// The check's name.
    pub(crate) name: String,
    /// Whether it passed.
    pub(crate) pass: bool,
    /// Why, in words.
    pub(crate) reason: String,
    /// Figures it measured (name → value).
    #[serde(default)]
    pub(crate) figures: Vec<(String, f64)>,
}

/// The checks, in the order they run.
pub(crate) const CHECKS: &[(&str, &str)] = &[
    (
        "descriptor",
        "ABI version, name, version, kind, ports, declared keys",
    ),
    ("file-name", "the file is named as the host looks it up"),
    (
        "create-empty",
        "create with an empty configuration returns an instance or a reason",
    ),
    (
        "create-garbage",
        "create with bytes that are not TOML returns a reason",
    ),
    (
        "create-unknown-key",
        "a key the plugin does not take is refused",
    ),
    ("step-no-inputs", "steps before any input arrives"),
    (
        "step-nan",
        "inputs carrying NaN do not crash it or leak into outputs",
    ),
    (
        "step-wrong-length",
        "joint vectors of the wrong length do not crash it",
    ),
    (
        "outputs-valid",
        "200 steps with plausible inputs: every write valid, no fault",
    ),
    (
        "lifecycle",
        "200 create/destroy cycles (destroy once each) without memory growth",
    ),
    (
        "performance",
        "step time (median, p99) and memory growth over many steps",
    ),
];

pub(crate) fn run(cmd: &PluginCommand) -> CliResult {
    match cmd {
        PluginCommand::Validate(a) => validate(a),
        PluginCommand::Check(a) => {
            let o = crate::validate_checks::run_check(&a.lib, &a.check, &a.setup);
            println!(
                "{}",
                serde_json::to_string(&o).map_err(|e| CliError(e.to_string()))?
            );
            Ok(())
        }
    }
}

fn validate(a: &ValidateArgs) -> CliResult {
    if !a.lib.is_file() {
        return Err(CliError(format!(
            "{}: no such file; give the plugin library (libtrocar_plugin_<name>.so)",
            a.lib.display()
        )));
    }
    if !(a.timeout.is_finite() && a.timeout > 0.0) {
        return Err(CliError(format!(
            "--timeout {}: give a positive number of seconds",
            a.timeout
        )));
    }
    let exe = std::env::current_exe().map_err(|e| CliError(e.to_string()))?;
    let mut outcomes = Vec::new();
    for (k, (name, what)) in CHECKS.iter().enumerate() {
        if !a.json {
            eprint!("[{}/{}] {name}: {what} … ", k + 1, CHECKS.len());
        }
        let o = run_child(&exe, a, name);
        if !a.json {
            eprintln!("{}", if o.pass { "pass" } else { "FAIL" });
        }
        outcomes.push(o);
    }
    let failed = outcomes.iter().filter(|o| !o.pass).count();
    if a.json {
        let report = serde_json::json!({
            "library": a.lib.display().to_string(),
            "checks": outcomes,
            "passed": outcomes.len() - failed,
            "failed": failed,
        });
        println!("{report}");
    } else {
        println!("{}:", a.lib.display());
        for o in &outcomes {
            let figures = o
                .figures
                .iter()
                .map(|(k, v)| format!("{k} {v:.3}"))
                .collect::<Vec<_>>()
                .join(", ");
            println!(
                "  {} {:<20} {}{}",
                if o.pass { "pass" } else { "FAIL" },
                o.name,
                o.reason,
                if figures.is_empty() {
                    String::new()
                } else {
                    format!(" [{figures}]")
                }
            );
        }
        println!(
            "{} of {} checks passed",
            outcomes.len() - failed,
            outcomes.len()
        );
    }
    if failed > 0 {
        return Err(CliError(format!(
            "{failed} check(s) failed: {}",
            outcomes
                .iter()
                .filter(|o| !o.pass)
                .map(|o| o.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    Ok(())
}

/// Runs one check in a child process; a crash, a hang or garbage on its
/// stdout is that check's failure.
fn run_child(exe: &std::path::Path, a: &ValidateArgs, name: &str) -> Outcome {
    let fail = |reason: String| Outcome {
        name: name.to_string(),
        pass: false,
        reason,
        figures: Vec::new(),
    };
    let mut cmd = Command::new(exe);
    cmd.arg("plugin")
        .arg("check")
        .arg(&a.lib)
        .arg(name)
        .arg("--config")
        .arg(&a.setup.config)
        .arg("--steps")
        .arg(a.setup.steps.to_string());
    if let Some(r) = &a.setup.robot {
        cmd.arg("--robot").arg(r);
    }
    if let Some(r) = &a.setup.other_robot {
        cmd.arg("--other-robot").arg(r);
    }
    if !a.setup.joints.is_empty() {
        cmd.arg(format!(
            "--joints={}",
            a.setup
                .joints
                .iter()
                .map(f64::to_string)
                .collect::<Vec<_>>()
                .join(",")
        ));
    }
    let mut child = match cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
    {
        Ok(c) => c,
        Err(e) => return fail(format!("cannot start the check process: {e}")),
    };
    let deadline = Instant::now() + Duration::from_secs_f64(a.timeout);
    let status = loop {
        match child.try_wait() {
            Ok(Some(s)) => break s,
            Ok(None) if Instant::now() > deadline => {
                let _ = child.kill();
                let _ = child.wait();
                return fail(format!(
                    "hung: no answer in {} s (a step or create that never returns)",
                    a.timeout
                ));
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => return fail(format!("cannot wait for the check process: {e}")),
        }
    };
    let mut out = String::new();
    let mut err = String::new();
    if let Some(mut o) = child.stdout.take() {
        let _ = o.read_to_string(&mut out);
    }
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    if !status.success() {
        let how = signal_of(&status).map_or_else(
            || format!("exited with {status}"),
            |s| format!("crashed: killed by signal {s} ({})", signal_name(s)),
        );
        let last = err
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or("");
        return fail(if last.is_empty() {
            how
        } else {
            format!("{how}; its last words: {}", last.trim())
        });
    }
    out.lines()
        .rev()
        .find_map(|l| serde_json::from_str::<Outcome>(l).ok())
        .unwrap_or_else(|| fail(format!("the check printed no result: {}", out.trim())))
}

#[cfg(unix)]
fn signal_of(s: &std::process::ExitStatus) -> Option<i32> {
    std::os::unix::process::ExitStatusExt::signal(s)
}

#[cfg(not(unix))]
fn signal_of(_: &std::process::ExitStatus) -> Option<i32> {
    None
}

fn signal_name(s: i32) -> &'static str {
    match s {
        4 => "SIGILL",
        6 => "SIGABRT: an abort, a failed assertion or a double free",
        7 => "SIGBUS",
        8 => "SIGFPE",
        9 => "SIGKILL",
        11 => "SIGSEGV: a bad memory access",
        _ => "a signal",
    }
}
