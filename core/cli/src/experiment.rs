//! `trocar experiment …`: the thesis evaluations.

use std::path::{Path, PathBuf};

use trocar_experiments::{controllers, target_task};
use trocar_kinematics::load_robot;

use crate::error::{CliError, CliResult};

mod rcm_runs;
pub(crate) use rcm_runs::{HelixArgs, InterpolationArgs};
use rcm_runs::{run_helix, run_interpolation};

/// The experiments.
#[derive(Debug, clap::Subcommand)]
pub(crate) enum Command {
    /// §2.5: pinv, damped, filtered and task-priority controllers from the
    /// LWA3's singular start.
    Controllers(ControllersArgs),
    /// §3.3: the RCM controller with N intermediate poses, N ∈ {0, 5, 10, 20, 50, 100}.
    RcmInterpolation(InterpolationArgs),
    /// §3.4: a conical helix with the same controller on two 7-DOF arms.
    Helix(HelixArgs),
    /// §3.5: a scripted surgeon through four targets around an obstacle.
    TargetTask(TargetTaskArgs),
    /// The §3.3 task and the §3.4 helix with the interpolating and the QP controller.
    RcmQp(RcmQpArgs),
}

/// Arguments of `trocar experiment rcm-qp`.
#[derive(Debug, clap::Args)]
pub(crate) struct RcmQpArgs {
    #[command(flatten)]
    out: Output,
}

/// Arguments of `trocar experiment target-task`.
#[derive(Debug, clap::Args)]
pub(crate) struct TargetTaskArgs {
    #[command(flatten)]
    out: Output,
    /// Singularity evasion gain K_c (§3.5: 7); 0 switches it off.
    #[arg(long, default_value_t = 7.0, value_name = "K_C")]
    evasion: f64,
    /// Take the evasion's gradient by forward differences (Eq. 2.32, n + 1
    /// decompositions: the reference) instead of in closed form.
    #[arg(long)]
    numeric_gradient: bool,
    /// Controller gain K, 1/s (§3.5: 60).
    #[arg(long, default_value_t = 60.0)]
    gain: f64,
    /// Control rate, Hz (not given by the thesis).
    #[arg(long, default_value_t = 1000.0)]
    rate: f64,
    /// Seed of the scripted tremor.
    #[arg(long, default_value_t = 18)]
    seed: u64,
    /// Start configuration (default: see docs/experiments.md).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "Q1,Q2,…"
    )]
    start: Option<Vec<f64>>,
}

/// `--setup`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum SetupArg {
    /// `workspaces/robots/schunk-lwa3.toml` (thesis Table 3.1).
    #[value(name = "table3.1")]
    Table31,
    /// `workspaces/robots/schunk-lwa3-dqr2013.toml` (DQ Robotics, 2013).
    Dqr2013,
}

/// Output options every experiment shares.
#[derive(Debug, clap::Args)]
pub(crate) struct Output {
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Write PNG figures into this directory.
    #[arg(long, value_name = "DIR")]
    plot: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum TargetArg {
    /// p_d = k̂ − ε 1.305/2, as printed (beyond the LWA3's reach).
    Printed,
    /// The printed pose at the arm's full stretch (reachable, singular).
    Stretched,
}

/// Arguments of `trocar experiment controllers`.
#[derive(Debug, clap::Args)]
pub(crate) struct ControllersArgs {
    #[command(flatten)]
    out: Output,
    /// Robot file (default: the `--setup`'s).
    #[arg(long, value_name = "FILE", conflicts_with = "setup")]
    robot: Option<PathBuf>,
    /// The robot: the LWA3 of thesis Table 3.1 (the default), or DQ
    /// Robotics' 2013 LWA3 with its gripper (d7 = 0.40049 m), on which
    /// the printed target is the full stretch.
    #[arg(long, value_enum, default_value_t = SetupArg::Table31)]
    setup: SetupArg,
    /// Which target pose.
    #[arg(long, value_enum, default_value = "printed")]
    target: TargetArg,
    /// Do not enforce joint limits (the thesis' ideal simulation).
    #[arg(long)]
    no_limits: bool,
    /// Simulated seconds before a controller is declared not converged.
    #[arg(
        long,
        default_value_t = 60.0,
        value_name = "S",
        allow_hyphen_values = true
    )]
    max_time: f64,
}

pub(crate) fn run(cmd: &Command) -> CliResult {
    match cmd {
        Command::Controllers(a) => run_controllers(a),
        Command::RcmInterpolation(a) => run_interpolation(a),
        Command::Helix(a) => run_helix(a),
        Command::TargetTask(a) => run_target_task(a),
        Command::RcmQp(a) => run_rcm_qp(a),
    }
}

fn robot(path: &Path) -> CliResult<trocar_kinematics::SerialChain> {
    load_robot(path, None, None).map_err(|e| {
        CliError(format!(
            "{e} (run from the repository root, or pass --robot FILE)"
        ))
    })
}

fn run_controllers(a: &ControllersArgs) -> CliResult {
    if !(a.max_time.is_finite() && a.max_time > 0.0) {
        return Err(CliError(format!(
            "--max-time {}: must be a positive number of seconds",
            a.max_time
        )));
    }
    let file = a.robot.clone().unwrap_or_else(|| {
        PathBuf::from(match a.setup {
            SetupArg::Table31 => "workspaces/robots/schunk-lwa3.toml",
            SetupArg::Dqr2013 => "workspaces/robots/schunk-lwa3-dqr2013.toml",
        })
    });
    let chain = robot(&file)?;
    let opts = controllers::Options {
        target: match a.target {
            TargetArg::Printed => controllers::Target::Printed,
            TargetArg::Stretched => controllers::Target::Stretched,
        },
        limits: !a.no_limits,
        max_time: a.max_time,
    };
    if !a.out.json {
        eprintln!(
            "running §2.5 on {} ({} controllers, up to {} s each)…",
            chain.name(),
            4,
            a.max_time
        );
    }
    let outcome = controllers::run(&chain, &opts)?;
    let plots = match &a.out.plot {
        Some(dir) => controllers::plot(&outcome, &chain, dir)?,
        None => Vec::new(),
    };
    if a.out.json {
        println!(
            "{}",
            serde_json::to_string(&outcome).map_err(|e| CliError(e.to_string()))?
        );
        return Ok(());
    }
    println!(
        "§2.5 on {} (setup {}): start {:?}, target z = {:.4} m ({}), {} Hz, limits {}",
        outcome.robot,
        outcome.setup,
        outcome.start,
        trocar_dq::UnitDualQuaternion::new_unchecked(trocar_dq::DualQuaternion::from_array(
            outcome.target_pose
        ))
        .translation()[2],
        if outcome.target_reachable {
            "reachable".to_string()
        } else {
            format!(
                "NOT reachable: closest pose error {:.3}",
                outcome.closest_reachable_error
            )
        },
        outcome.rate_hz,
        if outcome.limits_enforced {
            "enforced"
        } else {
            "off"
        }
    );
    println!(
        "{:<10} {:>9} {:>9} {:>10} {:>16} {:>16} {:>12} {:<11}",
        "controller",
        "converged",
        "time [s]",
        "iterations",
        "peak θ̇ asked",
        "peak θ̇ applied",
        "final error",
        "metric"
    );
    for r in &outcome.controllers {
        println!(
            "{:<10} {:>9} {:>9} {:>10} {:>16.4} {:>16.4} {:>12.3e} {:<11}",
            r.name,
            if r.converged { "yes" } else { "no" },
            r.time_s
                .map_or_else(|| "—".to_string(), |t| format!("{t:.2}")),
            r.iterations,
            r.peak_joint_velocity,
            r.peak_applied_velocity,
            r.final_error,
            r.error_metric
        );
    }
    for p in plots {
        println!("wrote {}", p.display());
    }
    Ok(())
}

fn print_json<T: serde::Serialize>(v: &T) -> CliResult {
    println!(
        "{}",
        serde_json::to_string(v).map_err(|e| CliError(e.to_string()))?
    );
    Ok(())
}

fn run_target_task(a: &TargetTaskArgs) -> CliResult {
    for (flag, v, min) in [
        ("--gain", a.gain, f64::MIN_POSITIVE),
        ("--rate", a.rate, f64::MIN_POSITIVE),
        ("--evasion", a.evasion, 0.0),
    ] {
        if !(v.is_finite() && v >= min) {
            return Err(CliError(format!(
                "{flag} {v}: must be a finite number ≥ {min}"
            )));
        }
    }
    let chain = robot(Path::new("workspaces/robots/schunk-lwa3-endoscope.toml"))?;
    let setup = target_task::Setup {
        gain: a.gain,
        evasion_gain: a.evasion,
        numeric_gradient: a.numeric_gradient,
        rate_hz: a.rate,
        seed: a.seed,
        ..target_task::Setup::default()
    };
    let start = a
        .start
        .clone()
        .unwrap_or_else(|| target_task::START.to_vec());
    chain
        .check_within_limits(&start)
        .map_err(|e| CliError(format!("--start: {e}")))?;
    if !a.out.json {
        eprintln!(
            "running §3.5 scripted target task on {} at {} Hz (up to {} s)…",
            chain.name(),
            setup.rate_hz,
            setup.max_time
        );
    }
    let outcome = target_task::run(&chain, &start, &setup)?;
    let plots = match &a.out.plot {
        Some(dir) => target_task::plot(&outcome, dir)?,
        None => Vec::new(),
    };
    if a.out.json {
        return print_json(&outcome);
    }
    let row = |name: &str, v: String| println!("{name:<34} {v}");
    row("robot", outcome.robot.clone());
    row(
        "completed",
        if outcome.completed {
            "yes".into()
        } else {
            "no".into()
        },
    );
    row(
        "completion time [s]",
        outcome
            .completion_time_s
            .map_or_else(|| "—".into(), |t| format!("{t:.2}")),
    );
    row(
        "targets reached at [s]",
        format!("{:.2?}", outcome.target_times_s),
    );
    row(
        "RCM error RMS / max [mm]",
        format!(
            "{:.4} / {:.4}",
            outcome.rms_rcm_error_mm, outcome.max_rcm_error_mm
        ),
    );
    row(
        "tip tracking error RMS / max [mm]",
        format!(
            "{:.4} / {:.4}",
            outcome.rms_tip_error_mm, outcome.max_tip_error_mm
        ),
    );
    row(
        "min shaft–obstacle distance [mm]",
        format!("{:.2}", outcome.min_obstacle_distance_mm),
    );
    if let Some(f) = &outcome.fault {
        row("stopped", f.clone());
    }
    for p in plots {
        println!("wrote {}", p.display());
    }
    Ok(())
}

fn run_rcm_qp(a: &RcmQpArgs) -> CliResult {
    let lwa3 = robot(Path::new("workspaces/robots/schunk-lwa3-endoscope.toml"))?;
    let panda = robot(Path::new("workspaces/robots/franka-panda-endoscope.toml"))?;
    if !a.out.json {
        eprintln!("running §3.3 and the helix with both controllers…");
    }
    let outcome = trocar_experiments::qp::outcome(&lwa3, &panda)?;
    let plots = match &a.out.plot {
        Some(dir) => trocar_experiments::qp::plot(&outcome, dir)?,
        None => Vec::new(),
    };
    if a.out.json {
        return print_json(&outcome);
    }
    println!(
        "QP: RCM radius {} mm; interpolating: §3.2 with N = 5 (§3.3) or direct references (helix)",
        outcome.qp_rcm_radius_mm
    );
    println!(
        "{:<7} {:<24} {:<14} {:>12} {:>12} {:>12} {:>10} {:>10}  outcome",
        "task", "robot", "controller", "max RCM mm", "RMS RCM mm", "tip", "iters", "µs/step"
    );
    for r in &outcome.rows {
        println!(
            "{:<7} {:<24} {:<14} {:>12.5} {:>12.5} {:>12.4} {:>10} {:>10.1}  {}",
            r.task,
            r.robot,
            r.controller,
            r.max_rcm_error_mm,
            r.rms_rcm_error_mm,
            r.tip_error,
            r.iterations,
            r.time_per_step_us,
            r.fault.as_deref().unwrap_or("ok")
        );
    }
    for p in plots {
        println!("wrote {}", p.display());
    }
    Ok(())
}
