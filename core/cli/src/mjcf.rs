//! `trocar mjcf`: a robot file as the MuJoCo model `driver-mujoco` builds.

use std::path::PathBuf;

use clap::Parser;
use trocar_mujoco::{ModelOptions, Wall, generate, mjcf};

use crate::error::{CliError, CliResult};
use crate::kinematics::{RobotArgs, parse_q};

/// `trocar mjcf`.
#[derive(Debug, Parser)]
pub(crate) struct MjcfArgs {
    #[command(flatten)]
    model: RobotArgs,
    /// The start configuration (the model's keyframe `initial`),
    /// comma-separated; default all zeros.
    #[arg(long, value_name = "Q1,Q2,…", allow_hyphen_values = true)]
    q: Option<String>,
    /// Leave out the abdominal wall (by default it stands at the effector
    /// of the start configuration, as `driver-mujoco` puts it without a
    /// registered trocar).
    #[arg(long)]
    no_wall: bool,
    /// The wall's lateral stiffness, N/m.
    #[arg(long, default_value_t = mjcf::DEFAULT_WALL_STIFFNESS)]
    wall_stiffness: f64,
    /// The wall's lateral damping, N·s/m.
    #[arg(long, default_value_t = mjcf::DEFAULT_WALL_DAMPING)]
    wall_damping: f64,
    /// The physics time step, s.
    #[arg(long, default_value_t = 0.001)]
    timestep: f64,
    /// No gravity compensation (the arm sags on its servos).
    #[arg(long)]
    no_gravity_compensation: bool,
    /// A URDF robot's links as capsules of 2 kg too, not its own inertials.
    #[arg(long)]
    capsules: bool,
    /// Where to write the MJCF (`-` or absent: standard output). An
    /// existing file is not overwritten unless --force.
    #[arg(short, long, value_name = "OUT.xml")]
    output: Option<PathBuf>,
    /// Overwrite OUT.xml.
    #[arg(long)]
    force: bool,
}

/// Runs `trocar mjcf`.
pub(crate) fn run(args: &MjcfArgs) -> CliResult {
    let out = args.output.as_deref().filter(|p| p.as_os_str() != "-");
    if let Some(p) = out
        && p.exists()
        && !args.force
    {
        return Err(CliError(format!(
            "{} exists: give another -o or --force to overwrite it",
            p.display()
        )));
    }
    let chain = args.model.load()?;
    let n = chain.dof();
    let q = match &args.q {
        Some(s) => parse_q(s)?,
        None => vec![0.0; n],
    };
    if q.len() != n {
        return Err(CliError(format!(
            "--q has {} values; {} has {n} joints",
            q.len(),
            chain.name()
        )));
    }
    chain
        .check_within_limits(&q)
        .map_err(|e| CliError(format!("--q: {e}")))?;
    let mut opts = ModelOptions::defaults(n);
    opts.timestep = args.timestep;
    opts.gravity_compensation = !args.no_gravity_compensation;
    let urdf = trocar_kinematics::urdf_source(
        &args.model.robot,
        args.model.base.as_deref(),
        args.model.tip.as_deref(),
    )?;
    if let Some(src) = urdf.as_ref().filter(|_| !args.capsules) {
        opts.inertials = Some(
            trocar_mujoco::urdf_inertials(&chain, src)
                .map_err(|e| CliError(format!("{}: {e}", args.model.robot.display())))?,
        );
    }
    if !args.no_wall {
        let point = chain
            .fkm(&q)
            .map_err(|e| CliError(format!("--q: {e}")))?
            .translation();
        opts.wall = Some(Wall {
            point,
            stiffness: args.wall_stiffness,
            damping: args.wall_damping,
        });
    }
    let model = generate(&chain, &q, &opts)
        .map_err(|e| CliError(format!("{}: {e}", args.model.robot.display())))?;
    match out {
        None => print!("{}", model.xml),
        Some(p) => {
            std::fs::write(p, &model.xml)
                .map_err(|e| CliError(format!("cannot write {}: {e}", p.display())))?;
            eprintln!(
                "{}: {} joints{}{}, keyframe `initial`; load it with mujoco.MjModel.from_xml_path",
                p.display(),
                n,
                if opts.inertials.is_some() {
                    ", the URDF's inertials"
                } else {
                    ", capsule links of 2 kg"
                },
                if model.wall {
                    ", the abdominal wall at the start pose's effector"
                } else {
                    ""
                }
            );
        }
    }
    Ok(())
}
