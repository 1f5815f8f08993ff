//! `trocar fmu info | simulate | export`: FMUs on their own.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use trocar_fmi::package::camera_rcm;
use trocar_fmi::simulate::{InputTable, Options, Solver};
use trocar_fmi::{Fmu, Interface};

use crate::error::{CliError, CliResult};

mod info;
mod plot;
use info::info;
use plot::plot_result;

impl From<trocar_fmi::Error> for CliError {
    fn from(e: trocar_fmi::Error) -> Self {
        Self(e.to_string())
    }
}

/// `trocar fmu …`.
#[derive(Debug, Subcommand)]
pub(crate) enum Command {
    /// Version, interfaces, platforms, default experiment and every variable of an FMU.
    Info(InfoArgs),
    /// Simulate an FMU on its own (co-simulation or model exchange) and write a CSV in FMPy's layout.
    Simulate(SimulateArgs),
    /// Build an FMI 2.0 (or 3.0) co-simulation FMU of a trocar controller.
    Export(ExportArgs),
}

/// `trocar fmu info`.
#[derive(Debug, Args)]
pub(crate) struct InfoArgs {
    /// The `.fmu` file.
    file: PathBuf,
    /// One JSON object: version, interfaces, platforms, default
    /// experiment and every variable (docs/cli.md).
    #[arg(long)]
    json: bool,
}

/// `trocar fmu simulate`.
#[derive(Debug, Args)]
pub(crate) struct SimulateArgs {
    /// The `.fmu` file.
    file: PathBuf,
    /// Start time [s] (default: the FMU's default experiment, else 0).
    #[arg(long)]
    start: Option<f64>,
    /// Stop time [s] (default: the default experiment, else start + 1).
    #[arg(long)]
    stop: Option<f64>,
    /// Communication step [s] (default as FMPy: the FMU's fixed internal or
    /// default experiment step, else a round step of the run's length).
    #[arg(long)]
    step: Option<f64>,
    /// A start value, `NAME=VALUE` (repeatable).
    #[arg(long = "set", value_name = "NAME=VALUE")]
    set: Vec<String>,
    /// Input signals: a CSV with a `time` column and one column per input.
    #[arg(long)]
    input: Option<PathBuf>,
    /// Relative tolerance passed to the FMU; for model exchange also the
    /// adaptive solver's (default: the default experiment's, else 1e-5).
    #[arg(long)]
    tolerance: Option<f64>,
    /// The interface to run (default: co-simulation if the FMU has it,
    /// else model exchange, as FMPy).
    #[arg(long, value_enum)]
    interface: Option<InterfaceArg>,
    /// The integrator of a model-exchange run: `adaptive` (Dormand–Prince
    /// 5(4), error-controlled, located state events; compared with FMPy's
    /// CVode) or `euler` (FMPy's fixed-step Euler, bit for bit).
    #[arg(long, value_enum, default_value_t = SolverArg::Adaptive)]
    solver: SolverArg,
    /// The CSV to write.
    #[arg(short = 'o', long = "output")]
    output: PathBuf,
    /// Also draw every output against time into this PNG.
    #[arg(long, value_name = "PNG")]
    plot: Option<PathBuf>,
}

/// `--interface`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum InterfaceArg {
    /// Co-simulation: the FMU integrates itself.
    Cs,
    /// Model exchange: trocar integrates the FMU (`--solver`).
    Me,
}

/// `--solver`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum SolverArg {
    /// Dormand–Prince 5(4) with error control.
    Adaptive,
    /// Fixed-step explicit Euler, one step per output interval.
    Euler,
}

/// `trocar fmu export`.
#[derive(Debug, Args)]
pub(crate) struct ExportArgs {
    /// The controller to export (only `camera-rcm`, the thesis' RCM camera controller).
    #[arg(long, value_name = "NAME")]
    controller: String,
    /// The robot: a trocar robot file (`.toml`) or a URDF.
    #[arg(long)]
    robot: PathBuf,
    /// URDF base link (default: the file's root).
    #[arg(long)]
    base_link: Option<String>,
    /// URDF tip link (default: the file's single leaf).
    #[arg(long)]
    tip_link: Option<String>,
    /// Start values of the joint inputs, comma separated [rad or m]; the
    /// trocar is the effector pose at the joints set when initialisation
    /// ends (default: these).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    initial_joints: Option<Vec<f64>>,
    /// K [1/s] (default 0.3 per period).
    #[arg(long)]
    gain: Option<f64>,
    /// The controller period = the communication step [s].
    #[arg(long, default_value_t = 1.0)]
    period: f64,
    /// N, interpolation points.
    #[arg(long, default_value_t = 5)]
    interpolation_points: u32,
    /// e_a, the interpolation threshold.
    #[arg(long, default_value_t = 0.01)]
    interpolation_threshold: f64,
    /// Step tolerance.
    #[arg(long, default_value_t = 0.001)]
    step_tolerance: f64,
    /// Singularity threshold.
    #[arg(long, default_value_t = 0.001)]
    singularity_threshold: f64,
    /// The FMI version of the FMU: 2 (2.0) or 3 (3.0).
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u8).range(2..=3))]
    fmi_version: u8,
    /// The FMU to write.
    #[arg(short = 'o', long = "output")]
    output: PathBuf,
}

pub(crate) fn run(cmd: &Command) -> CliResult {
    match cmd {
        Command::Info(a) => info(a),
        Command::Simulate(a) => simulate(a),
        Command::Export(a) => export(a),
    }
}

fn simulate(a: &SimulateArgs) -> CliResult {
    let mut set = Vec::new();
    for s in &a.set {
        let (n, v) = s
            .split_once('=')
            .ok_or_else(|| CliError(format!("--set {s}: write NAME=VALUE")))?;
        set.push((n.trim().to_string(), v.to_string()));
    }
    let input = a.input.as_deref().map(InputTable::read_csv).transpose()?;
    let mut fmu = Fmu::open(&a.file)?;
    match a.interface {
        Some(InterfaceArg::Cs) => fmu.load_interface(Interface::CoSimulation)?,
        Some(InterfaceArg::Me) => fmu.load_interface(Interface::ModelExchange)?,
        None => fmu.load()?,
    }
    let me = fmu.interface() == Some(Interface::ModelExchange);
    if !me && a.solver != SolverArg::Adaptive {
        eprintln!(
            "--solver: ignored, {} runs as co-simulation (its own integrator); --interface me runs it as model exchange",
            fmu.model.model_name
        );
    }
    let opts = Options {
        start: a.start,
        stop: a.stop,
        step: a.step,
        set,
        input,
        tolerance: a.tolerance,
        solver: match a.solver {
            SolverArg::Adaptive => Solver::Adaptive,
            SolverArg::Euler => Solver::Euler,
        },
    };
    let name = fmu.model.model_name.clone();
    let started = std::time::Instant::now();
    // Progress only for simulations long enough to wait for.
    let mut progress = |f: f64| {
        if started.elapsed().as_secs_f64() > 1.0 {
            eprintln!("simulating {name}: {:>3.0} %", f * 100.0);
        }
    };
    let r = trocar_fmi::simulate::simulate(&fmu, &opts, &mut progress)?;
    std::fs::write(&a.output, r.to_csv())
        .map_err(|e| CliError(format!("{}: cannot write: {e}", a.output.display())))?;
    let (t0, t1) = (
        r.rows.first().map_or(0.0, |r| r.0),
        r.rows.last().map_or(0.0, |r| r.0),
    );
    let steps = if me {
        format!(
            "{} intervals, model exchange with the {} solver{}",
            r.steps,
            opts.solver.as_str(),
            r.solver_steps
                .map(|(a, j)| format!(" in {a} steps ({j} rejected)"))
                .unwrap_or_default()
        )
    } else {
        format!("{} steps", r.steps)
    };
    println!(
        "{}: {} rows, t = {t0} … {t1}, {steps}, {} outputs ({}), {:.3} s",
        a.output.display(),
        r.rows.len(),
        r.names.len(),
        r.names.join(", "),
        started.elapsed().as_secs_f64()
    );
    if let Some(t) = r.terminated_at {
        println!("the FMU ended its run at t = {t}");
    }
    if let Some(png) = &a.plot {
        plot_result(&r, &fmu.model.model_name, png)?;
        println!("{}: the outputs against time", png.display());
    }
    if let Some(e) = r.error {
        return Err(CliError(format!(
            "{e} (the {} rows before it are in {})",
            r.rows.len(),
            a.output.display()
        )));
    }
    Ok(())
}

/// The exporter binary: next to `trocar`, or on `$TROCAR_PLUGIN_PATH`.
fn exporter_library() -> CliResult<PathBuf> {
    let file = format!(
        "{}{}{}",
        std::env::consts::DLL_PREFIX,
        camera_rcm::LIBRARY,
        std::env::consts::DLL_SUFFIX
    );
    let dirs = trocar_runtime::plugin_search_path(&[]);
    dirs.iter()
        .map(|d| d.join(&file))
        .find(|p| p.is_file())
        .ok_or_else(|| {
            CliError(format!(
                "the controller's FMU binary {file} is not in {}: build it with `cargo build --release -p trocar-fmu-camera-rcm` (or --workspace)",
                dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ")
            ))
        })
}

/// The robot's files for `resources/`: the robot file under a fixed name,
/// and for a robot file that points at a URDF, that URDF (the copy's
/// `urdf` key rewritten to it).
fn robot_resources(robot: &Path) -> CliResult<(String, Vec<trocar_fmi::package::FmuFile>)> {
    let read = |p: &Path| std::fs::read(p).map_err(|e| CliError(format!("{}: {e}", p.display())));
    let ext = robot
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if ext == "urdf" || ext == "xml" {
        let name = format!("robot.{ext}");
        return Ok((
            name.clone(),
            vec![(format!("resources/{name}"), read(robot)?)],
        ));
    }
    let text = String::from_utf8(read(robot)?)
        .map_err(|_| CliError(format!("{}: not UTF-8", robot.display())))?;
    let mut table: toml::Table =
        toml::from_str(&text).map_err(|e| CliError(format!("{}: {e}", robot.display())))?;
    let mut files = Vec::new();
    if let Some(toml::Value::String(u)) = table.get("urdf").cloned() {
        let src = robot.parent().unwrap_or(Path::new(".")).join(&u);
        files.push(("resources/robot.urdf".to_string(), read(&src)?));
        table.insert("urdf".into(), toml::Value::String("robot.urdf".into()));
    }
    let text =
        toml::to_string(&table).map_err(|e| CliError(format!("{}: {e}", robot.display())))?;
    files.push(("resources/robot.toml".to_string(), text.into_bytes()));
    Ok(("robot.toml".into(), files))
}

fn export(a: &ExportArgs) -> CliResult {
    println!("{}", write_export(a)?);
    Ok(())
}

/// An FMI 2.0 FMU of the camera controller for `robot` at `initial`, with
/// the thesis' settings (period 1 s, K = 0.3 /s, N = 5), for the bench.
pub(crate) fn camera_fmu(robot: &Path, initial: &[f64], out: &Path) -> CliResult {
    write_export(&ExportArgs {
        controller: "camera-rcm".into(),
        robot: robot.to_path_buf(),
        base_link: None,
        tip_link: None,
        initial_joints: Some(initial.to_vec()),
        gain: None,
        period: 1.0,
        interpolation_points: 5,
        interpolation_threshold: 0.01,
        step_tolerance: 0.001,
        singularity_threshold: 0.001,
        fmi_version: 2,
        output: out.to_path_buf(),
    })
    .map(|_| ())
}

/// Writes the FMU `a` asks for; returns what to tell the user.
fn write_export(a: &ExportArgs) -> CliResult<String> {
    if a.controller != "camera-rcm" {
        return Err(CliError(format!(
            "--controller {}: the controller that can be exported is camera-rcm (the RCM camera controller)",
            a.controller
        )));
    }
    let chain =
        trocar_kinematics::load_robot(&a.robot, a.base_link.as_deref(), a.tip_link.as_deref())?;
    let n = chain.dof();
    let q0 = a.initial_joints.clone().unwrap_or_else(|| vec![0.0; n]);
    if q0.len() != n {
        return Err(CliError(format!(
            "--initial-joints: {} values for the {n}-joint robot {}",
            q0.len(),
            chain.name()
        )));
    }
    let gain = a.gain.unwrap_or(0.3 / a.period);
    let config = trocar_control::rcm::RcmConfig {
        gain,
        period: a.period,
        interpolation_points: a.interpolation_points as usize,
        interpolation_threshold: a.interpolation_threshold,
        step_tolerance: a.step_tolerance,
        singularity_threshold: a.singularity_threshold,
        ..trocar_control::rcm::RcmConfig::default()
    };
    // The same checks the FMU makes when it initialises, made now.
    trocar_control::rcm::RcmController::new(chain.clone(), &q0, config)?;
    let lib = exporter_library()?;
    let binary = std::fs::read(&lib).map_err(|e| CliError(format!("{}: {e}", lib.display())))?;
    let (robot_file, mut files) = robot_resources(&a.robot)?;
    let settings = camera_rcm::Settings {
        joint_names: chain.joints().iter().map(|j| j.name.clone()).collect(),
        initial_joints: q0.clone(),
        gain,
        period: a.period,
        interpolation_points: a.interpolation_points,
        interpolation_threshold: a.interpolation_threshold,
        step_tolerance: a.step_tolerance,
        singularity_threshold: a.singularity_threshold,
        robot_name: chain.name().to_string(),
        prismatic: chain
            .joints()
            .iter()
            .map(|j| j.kind == trocar_kinematics::JointKind::Prismatic)
            .collect(),
    };
    // The guid is a digest of everything in the FMU but itself.
    let version = if a.fmi_version == 3 {
        trocar_fmi::FmiVersion::V3
    } else {
        trocar_fmi::FmiVersion::V2
    };
    let mut digest = camera_rcm::description(&settings, "{GUID}", version).into_bytes();
    digest.extend_from_slice(&binary);
    for (_, b) in &files {
        digest.extend_from_slice(b);
    }
    let guid = trocar_fmi::package::content_guid(&digest);
    let md = camera_rcm::description(&settings, &guid, version);
    let mut s = toml::Table::new();
    s.insert("guid".into(), guid.clone().into());
    s.insert("robot".into(), robot_file.into());
    if let Some(b) = &a.base_link {
        s.insert("base_link".into(), b.clone().into());
    }
    if let Some(t) = &a.tip_link {
        s.insert("tip_link".into(), t.clone().into());
    }
    s.insert(
        "initial_joints".into(),
        toml::Value::Array(q0.iter().map(|v| (*v).into()).collect()),
    );
    s.insert("gain".into(), gain.into());
    s.insert("period".into(), a.period.into());
    s.insert(
        "interpolation_points".into(),
        i64::from(a.interpolation_points).into(),
    );
    s.insert(
        "interpolation_threshold".into(),
        a.interpolation_threshold.into(),
    );
    s.insert("step_tolerance".into(), a.step_tolerance.into());
    s.insert(
        "singularity_threshold".into(),
        a.singularity_threshold.into(),
    );
    let s = toml::to_string(&s).map_err(|e| CliError(e.to_string()))?;
    files.push((
        format!("resources/{}", camera_rcm::SETTINGS_FILE),
        s.into_bytes(),
    ));
    let platform = match (version, std::env::consts::ARCH) {
        (trocar_fmi::FmiVersion::V2, "x86_64") => "linux64",
        (trocar_fmi::FmiVersion::V3, "x86_64") => "x86_64-linux",
        (_, "aarch64") => "aarch64-linux",
        (_, other) => return Err(CliError(format!("exporting on {other} is not supported"))),
    };
    files.push((
        format!(
            "binaries/{platform}/{}{}",
            camera_rcm::MODEL_IDENTIFIER,
            std::env::consts::DLL_SUFFIX
        ),
        binary,
    ));
    trocar_fmi::package::write_fmu(&a.output, &md, &files)?;
    Ok(format!(
        "{}: FMI {} co-simulation FMU of the RCM camera controller for {} ({n} joints, period {} s, K = {gain}/s, N = {}), guid {guid}",
        a.output.display(),
        version.as_str(),
        chain.name(),
        a.period,
        a.interpolation_points
    ) + &format!(
        "\n  inputs u_alpha u_beta u_gamma u_z q_1…q_{n}; outputs q_cmd_1…q_cmd_{n} rcm_error task_error halted; see `trocar fmu info {}`",
        a.output.display()
    ))
}
