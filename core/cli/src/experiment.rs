//! `trocar experiment …`: the thesis evaluations.

use std::path::{Path, PathBuf};

use trocar_experiments::controllers;
use trocar_kinematics::load_robot;

use crate::error::{CliError, CliResult};

/// The experiments.
#[derive(Debug, clap::Subcommand)]
pub(crate) enum Command {
    /// §2.5: pinv, damped, filtered and task-priority controllers from the
    /// LWA3's singular start.
    Controllers(ControllersArgs),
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
    /// Robot file (default: the LWA3 of thesis Table 3.1).
    #[arg(
        long,
        value_name = "FILE",
        default_value = "workspaces/robots/schunk-lwa3.toml"
    )]
    robot: PathBuf,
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
    let chain = robot(&a.robot)?;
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
        "§2.5 on {}: start {:?}, target z = {:.4} m ({}), {} Hz, limits {}",
        outcome.robot,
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
