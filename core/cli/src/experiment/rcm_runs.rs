//! `trocar experiment rcm-interpolation` (§3.3, with its variants) and
//! `trocar experiment helix` (§3.4).

use std::path::{Path, PathBuf};

use trocar_experiments::rcm;

use super::{Output, print_json, robot};
use crate::error::{CliError, CliResult};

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

pub(super) fn run_interpolation(a: &InterpolationArgs) -> CliResult {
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

pub(super) fn run_helix(a: &HelixArgs) -> CliResult {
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
