//! `trocar kinematics`: pose and Jacobian at one configuration.

use std::path::PathBuf;

use serde_json::json;
use trocar_kinematics::{Manipulability, load_robot};

use crate::error::{CliError, CliResult};

/// Arguments of `trocar kinematics`.
#[derive(Debug, clap::Args)]
pub(crate) struct Args {
    #[command(flatten)]
    model: RobotArgs,
    /// Joint values, comma-separated, in rad (revolute) or m (prismatic).
    #[arg(long, value_name = "Q1,Q2,…", allow_hyphen_values = true)]
    q: String,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

/// The robot a command works on.
#[derive(Debug, clap::Args)]
pub(crate) struct RobotArgs {
    /// Robot model: a trocar robot file (.toml: DH, MDH or URDF-based) or a URDF (.urdf).
    #[arg(long, value_name = "FILE")]
    pub(crate) robot: PathBuf,
    /// URDF only: the link the chain starts from (default: the root link).
    #[arg(long, value_name = "LINK")]
    pub(crate) base: Option<String>,
    /// URDF only: the link the chain ends at (default: the only leaf).
    #[arg(long, value_name = "LINK")]
    pub(crate) tip: Option<String>,
}

impl RobotArgs {
    pub(crate) fn load(&self) -> CliResult<trocar_kinematics::SerialChain> {
        Ok(load_robot(
            &self.robot,
            self.base.as_deref(),
            self.tip.as_deref(),
        )?)
    }
}

/// Parses `--q`: comma-separated finite numbers.
pub(crate) fn parse_q(s: &str) -> CliResult<Vec<f64>> {
    s.split(',')
        .enumerate()
        .map(|(i, v)| {
            let v = v.trim();
            v.parse::<f64>().map_err(|_| {
                CliError(format!(
                    "--q: value {} (`{v}`) is not a number; give joint values as e.g. --q 0,0.75,0,0.75,0,1.5,0",
                    i + 1
                ))
            })
        })
        .collect()
}

/// Runs `trocar kinematics`.
pub(crate) fn run(args: &Args) -> CliResult {
    let chain = args.model.load()?;
    let q = parse_q(&args.q)?;
    chain.check_configuration(&q).map_err(|e| {
        CliError(format!(
            "--q for {} ({}): {e}",
            chain.name(),
            args.model.robot.display()
        ))
    })?;
    if let Err(e) = chain.check_within_limits(&q) {
        eprintln!("warning: {e}; computing anyway");
    }
    let (x, j) = chain.pose_jacobian(&q)?;
    let m = Manipulability::of(&j);
    let t = x.translation();
    let axis = x.rotation_axis();
    let angle = x.rotation_angle();
    if args.json {
        let jacobian: Vec<Vec<f64>> = (0..8).map(|r| j.row(r).iter().copied().collect()).collect();
        let out = json!({
            "robot": chain.name(),
            "q": q,
            "pose": x.to_array(),
            "translation": t,
            "rotation": {"axis": axis, "angle": angle},
            "jacobian": jacobian,
            "sigma": m.singular_values,
            "kappa": finite_or_null(m.kappa),
            "w_dq": m.w_dq,
        });
        println!("{out}");
        return Ok(());
    }
    println!(
        "robot       {} ({} joints, {})",
        chain.name(),
        chain.dof(),
        args.model.robot.display()
    );
    println!("q           {}", fmt_list(&q, 6));
    println!("pose vec8   {}", fmt_list(&x.to_array(), 9));
    println!("translation [{:.6}, {:.6}, {:.6}] m", t[0], t[1], t[2]);
    println!(
        "rotation    {:.6} rad ({:.3}°) about [{:.6}, {:.6}, {:.6}]",
        angle,
        angle.to_degrees(),
        axis[0],
        axis[1],
        axis[2]
    );
    println!("pose Jacobian J (8×{}):", chain.dof());
    for r in 0..8 {
        let row: Vec<f64> = j.row(r).iter().copied().collect();
        println!("  {}", fmt_row(&row));
    }
    println!("singular values {}", fmt_list(&m.singular_values, 6));
    println!(
        "σ_min {:.3e}   κ {}   w_dq {:.3e}",
        m.sigma_min,
        if m.kappa.is_finite() {
            format!("{:.3}", m.kappa)
        } else {
            "∞ (singular)".into()
        },
        m.w_dq
    );
    Ok(())
}

fn finite_or_null(v: f64) -> serde_json::Value {
    if v.is_finite() {
        json!(v)
    } else {
        serde_json::Value::Null
    }
}

fn fmt_list(v: &[f64], digits: usize) -> String {
    let items: Vec<String> = v.iter().map(|x| format!("{x:.digits$}")).collect();
    format!("[{}]", items.join(", "))
}

fn fmt_row(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:>10.6}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Arguments of `trocar urdf`.
#[derive(Debug, clap::Args)]
pub(crate) struct UrdfArgs {
    #[command(flatten)]
    model: RobotArgs,
    /// Where to write the URDF (`-` or absent: standard output). An existing
    /// file is not overwritten unless --force.
    #[arg(short, long, value_name = "OUT.urdf")]
    output: Option<PathBuf>,
    /// Overwrite OUT.urdf.
    #[arg(long)]
    force: bool,
}

/// Runs `trocar urdf`: the chain (with its `[tool]`, drawn) as a URDF whose
/// links are `<robot>_base`, `<robot>_link1`…, `<robot>_effector`.
pub(crate) fn run_urdf(args: &UrdfArgs) -> CliResult {
    let chain = args.model.load()?;
    let tool = trocar_kinematics::load_tool(&args.model.robot)?;
    let xml = trocar_scene::to_urdf(&chain, tool.as_ref())
        .map_err(|e| CliError(format!("{}: {e}", args.model.robot.display())))?;
    match args.output.as_deref() {
        None => println!("{xml}"),
        Some(p) if p.as_os_str() == "-" => println!("{xml}"),
        Some(p) => {
            if p.exists() && !args.force {
                return Err(CliError(format!(
                    "{} exists: give another -o or --force to overwrite it",
                    p.display()
                )));
            }
            std::fs::write(p, format!("{xml}\n"))
                .map_err(|e| CliError(format!("cannot write {}: {e}", p.display())))?;
            eprintln!(
                "{}: {} joints, links {n}_base … {n}_effector",
                p.display(),
                chain.dof(),
                n = chain.name()
            );
        }
    }
    Ok(())
}
