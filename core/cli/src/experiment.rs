//! `trocar experiment …`: the thesis evaluations.

use std::path::{Path, PathBuf};

use trocar_experiments::{controllers, rcm, target_task};
use trocar_kinematics::load_robot;

use crate::error::{CliError, CliResult};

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

/// Arguments of `trocar experiment rcm-interpolation`.
#[derive(Debug, clap::Args)]
pub(crate) struct InterpolationArgs {
    #[command(flatten)]
    out: Output,
    /// Robot file with the endoscope frame (default: LWA3 + Table 3.2).
    #[arg(
        long,
        value_name = "FILE",
        default_value = "workspaces/robots/schunk-lwa3-endoscope.toml"
    )]
    robot: PathBuf,
    /// The N values, comma-separated.
    #[arg(long, value_delimiter = ',', default_values_t = [0usize, 5, 10, 20, 50, 100])]
    n: Vec<usize>,
    /// When a reached intermediate pose is replaced by the next: in the
    /// same iteration (the default) or the next one (the error measured
    /// before the update, the switch applied at k + 1).
    #[arg(long, value_enum, default_value_t = Switch::Same)]
    switch: Switch,
    /// How x_d = x_rcm r_x(0.0872) r_y(0.61) t_z(0.05) is read: as printed
    /// (the default), with the rotations swapped, or both about y.
    #[arg(long, value_enum, default_value_t = ReadingArg::Printed)]
    reading: ReadingArg,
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

/// `--switch`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Switch {
    /// In the iteration whose error fell below the tolerance.
    Same,
    /// In the iteration after.
    Next,
}

/// `--reading`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum ReadingArg {
    /// r_x(0.0872) r_y(0.61), as printed.
    Printed,
    /// r_y(0.61) r_x(0.0872).
    Swapped,
    /// r_y(0.0872) r_y(0.61).
    BothY,
}

/// Arguments of `trocar experiment helix`.
#[derive(Debug, clap::Args)]
pub(crate) struct HelixArgs {
    #[command(flatten)]
    out: Output,
    /// Controller gain K per iteration.
    #[arg(long, default_value_t = 0.3)]
    gain: f64,
    /// Singularity evasion gain K_s (s = 1/κ, s_d = 1); 0 switches it off.
    #[arg(long, default_value_t = 0.0, value_name = "K_S")]
    evasion: f64,
    /// Take the evasion's gradient by forward differences (Eq. 2.32, n + 1
    /// decompositions: the reference) instead of in closed form.
    #[arg(long)]
    numeric_gradient: bool,
    /// Halt when σ_min(N) falls below this.
    #[arg(long, default_value_t = 1e-3, value_name = "SIGMA")]
    singularity_threshold: f64,
    /// The LWA3's start, comma-separated (its trocar is its effector
    /// there): default the §3.3 start; `nearer` is 0,0.7,0,0.85,0,1.45,0,
    /// the trocar 11.6 mm nearer the base, from which the helix completes.
    #[arg(long, value_name = "Q1,…,Q7|nearer", allow_hyphen_values = true)]
    lwa3_start: Option<String>,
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

fn run_interpolation(a: &InterpolationArgs) -> CliResult {
    let chain = robot(&a.robot)?;
    let q0 = rcm::LWA3_START;
    if chain.dof() != q0.len() {
        return Err(CliError(format!(
            "{}: the §3.3 start has 7 joint values, the robot has {} joints",
            a.robot.display(),
            chain.dof()
        )));
    }
    if !a.out.json {
        eprintln!("running §3.3 on {} for N = {:?}…", chain.name(), a.n);
    }
    let switch = match a.switch {
        Switch::Same => trocar_control::rcm::ReferenceSwitch::Same,
        Switch::Next => trocar_control::rcm::ReferenceSwitch::Next,
    };
    let reading = match a.reading {
        ReadingArg::Printed => rcm::Reading::Printed,
        ReadingArg::Swapped => rcm::Reading::Swapped,
        ReadingArg::BothY => rcm::Reading::BothY,
    };
    let outcome = rcm::interpolation_variant(&chain, &q0, &a.n, 200_000, switch, reading)?;
    let plots = match &a.out.plot {
        Some(dir) => rcm::plot_interpolation(&outcome, dir)?,
        None => Vec::new(),
    };
    if a.out.json {
        return print_json(&outcome);
    }
    println!(
        "§3.3 on {}: x_d = {} ({} reading), K = 0.3, step reached at e(k) < 0.001, reference switched in the {} iteration",
        outcome.robot, outcome.x_d, outcome.reading, outcome.switch
    );
    println!(
        "{:>5} {:>10} {:>14} {:>16} {:>16} {:>12}",
        "N", "iterations", "max e(k) [ref]", "max e(k) [x_d]", "max RCM [mm]", "final e(k)"
    );
    for r in &outcome.rows {
        println!(
            "{:>5} {:>10} {:>14.4e} {:>16.4e} {:>16.4} {:>12.3e}{}",
            r.n,
            r.iterations,
            r.max_error,
            r.max_error_final,
            r.max_rcm_error_mm,
            r.final_error,
            if r.converged { "" } else { "  (not converged)" }
        );
    }
    for p in plots {
        println!("wrote {}", p.display());
    }
    Ok(())
}

fn run_helix(a: &HelixArgs) -> CliResult {
    if !(a.gain.is_finite() && a.gain > 0.0) {
        return Err(CliError(format!(
            "--gain {}: must be a positive number",
            a.gain
        )));
    }
    if !(a.singularity_threshold.is_finite() && a.singularity_threshold >= 0.0) {
        return Err(CliError(format!(
            "--singularity-threshold {}: must be a number ≥ 0",
            a.singularity_threshold
        )));
    }
    if !(a.evasion.is_finite() && a.evasion >= 0.0) {
        return Err(CliError(format!(
            "--evasion {}: must be a number ≥ 0",
            a.evasion
        )));
    }
    let lwa3 = robot(Path::new("workspaces/robots/schunk-lwa3-endoscope.toml"))?;
    let panda = robot(Path::new("workspaces/robots/franka-panda-endoscope.toml"))?;
    let evasion = (a.evasion > 0.0).then_some(trocar_control::Evasion {
        measure: trocar_control::Measure::InverseKappa,
        gradient: if a.numeric_gradient {
            trocar_control::Gradient::Numeric
        } else {
            trocar_control::Gradient::Analytic
        },
        desired: 1.0,
        gain: a.evasion,
    });
    let settings = rcm::HelixSettings {
        gain: a.gain,
        evasion,
        singularity_threshold: a.singularity_threshold,
    };
    if !a.out.json {
        eprintln!(
            "running §3.4 helix on {} and {} ({} references)…",
            lwa3.name(),
            panda.name(),
            rcm::Helix::default().len()
        );
    }
    let start: Vec<f64> = match a.lwa3_start.as_deref() {
        None => rcm::LWA3_START.to_vec(),
        Some("nearer") => rcm::LWA3_NEARER_START.to_vec(),
        Some(s) => {
            let q = crate::kinematics::parse_q(s)
                .map_err(|e| CliError(format!("--lwa3-start: {}", e.0)))?;
            if q.len() != lwa3.dof() {
                return Err(CliError(format!(
                    "--lwa3-start: {} values for the LWA3's 7 joints",
                    q.len()
                )));
            }
            lwa3.check_within_limits(&q)
                .map_err(|e| CliError(format!("--lwa3-start: {e}")))?;
            q
        }
    };
    let outcome = rcm::helix_outcome_from(&lwa3, &panda, &settings, &start)?;
    let helix = outcome.helix;
    let plots = match &a.out.plot {
        Some(dir) => rcm::plot_helix(&outcome, dir)?,
        None => Vec::new(),
    };
    if a.out.json {
        return print_json(&outcome);
    }
    println!(
        "§3.4 conical helix: insertion to {:.0} mm, then {} turns, radius 0 → {:.0} mm, depth {:.0} → {:.0} mm, K = {}, K_s = {}",
        helix.depth_start * 1e3,
        helix.turns,
        helix.radius * 1e3,
        helix.depth_start * 1e3,
        helix.depth_end * 1e3,
        a.gain,
        a.evasion
    );
    println!(
        "{:<26} {:>10} {:>14} {:>14} {:>14} {:>14} {:>10}",
        "robot",
        "iterations",
        "max tip [mm]",
        "RMS tip [mm]",
        "max RCM [mm]",
        "RMS RCM [mm]",
        "min σ(N)"
    );
    for r in &outcome.robots {
        println!(
            "{:<26} {:>10} {:>14.4} {:>14.4} {:>14.6} {:>14.6} {:>10.3e}{}",
            r.robot,
            r.iterations,
            r.max_tip_error_mm,
            r.rms_tip_error_mm,
            r.max_rcm_error_mm,
            r.rms_rcm_error_mm,
            r.min_sigma_min,
            r.fault
                .as_ref()
                .map_or_else(String::new, |f| format!("  stopped: {f}"))
        );
    }
    for p in plots {
        println!("wrote {}", p.display());
    }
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
