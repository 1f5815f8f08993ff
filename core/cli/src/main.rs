#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

mod bench;
mod bench_camera;
mod bench_cycle;
mod bench_latency;
mod bench_loops;
mod bench_mujoco;
mod bench_qp;
mod bench_zenoh;
mod error;
mod experiment;
mod fmu;
mod info;
mod inspect;
mod introspect;
mod kinematics;
mod mjcf;
mod msgref;
mod network;
mod plan;
mod register;
mod replay;
mod runtime;
mod scaffold;
mod validate;
mod validate_checks;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// trocar: robot-aided laparoscopy with a software remote center of motion.
#[derive(Debug, Parser)]
#[command(name = "trocar", version, about, long_about = None, after_help = LOG_HELP)]
struct Cli {
    /// What the terminal shows: error, warn (the default), info, debug or
    /// trace, for trocar and its plugins (plugin log lines have the target
    /// `plugin`). Overrides TROCAR_LOG.
    #[arg(long, global = true, value_name = "LEVEL", value_parser = ["error", "warn", "info", "debug", "trace"])]
    log_level: Option<String>,
    #[command(subcommand)]
    command: Command,
}

/// The log section of `trocar --help`.
const LOG_HELP: &str = "Logging: warnings and errors by default. `--log-level info` (or \
TROCAR_LOG=info) also shows plugins' info lines (`host->log` at TROCAR_LOG_INFO, \
`ctx.info` in Rust); TROCAR_LOG takes a tracing filter, e.g. TROCAR_LOG=warn,plugin=debug \
for every plugin line and nothing more of trocar's. Every plugin line, at every level, \
also goes into the run's log when `supervisor/log` is bound to a logger: run.mcap's /log \
(foxglove.Log, the run's clock) and supervisor.log.csv; a fault's reason also into events.csv.";

#[derive(Debug, Subcommand)]
enum Command {
    /// Effector pose and pose Jacobian of a robot at one configuration.
    Kinematics(kinematics::Args),
    /// Write any robot file as a URDF (for RViz and Foxglove's URDF layer).
    Urdf(kinematics::UrdfArgs),
    /// Write a robot file as the MuJoCo model driver-mujoco builds (MJCF, with the abdominal wall at its trocar).
    Mjcf(mjcf::MjcfArgs),
    /// Run a workspace: load its robots and plugins, wire them, run the loop.
    Run(runtime::RunArgs),
    /// Send an order to the safety supervisors of a running workspace over
    /// Zenoh: engage, hold, reset or estop.
    Safety(network::SafetyArgs),
    /// The keys of a running workspace on Zenoh, with their message types
    /// and rates (like `ros2 topic list`).
    Topics(introspect::TopicsArgs),
    /// Print the messages on a key of a running workspace, decoded, as
    /// they arrive (like `ros2 topic echo`).
    Echo(introspect::EchoArgs),
    /// Run a Zenoh router in this process (for labs that route through one).
    Router(network::RouterArgs),
    /// Credentials and access control for distributed runs.
    #[command(subcommand)]
    Secure(network::SecureCommand),
    /// Check a workspace file: robots, plugins, bindings; every problem with its line.
    Check(inspect::CheckArgs),
    /// Plan an operating room before anything moves: does each arm reach
    /// its trocar and the cone its task needs, with margins to its limits
    /// and singularities, clear of the other arms? (ok, warn or fail)
    Plan(plan::PlanArgs),
    /// Show a workspace's runtime graph: nodes (supervisors included),
    /// typed edges, the schedule; as text, JSON or Graphviz DOT.
    Graph(inspect::GraphArgs),
    /// List the plugins found, with versions, ports and declared
    /// configuration.
    Plugins(inspect::PluginsArgs),
    /// Start a project: `trocar new plugin NAME --kind K --lang rust|c`.
    #[command(subcommand)]
    New(scaffold::NewCommand),
    /// Check one plugin library: `trocar plugin validate LIB`.
    #[command(subcommand)]
    Plugin(validate::PluginCommand),
    /// Where the plugin SDK is (`trocar sdk path [--c]`).
    #[command(subcommand)]
    Sdk(scaffold::SdkCommand),
    /// Re-run a logged run with its logged inputs; compare the outputs.
    Replay(replay::ReplayArgs),
    /// PNG plots of a logged run (RCM error, tracking error, joints, tip path).
    Report(runtime::ReportArgs),
    /// What a log holds: workspace, clock, duration, channels with their
    /// message counts and rates (like `ros2 bag info`).
    Info(info::InfoArgs),
    /// Measure trocar's figures (table, or JSON with --json).
    Bench(bench::BenchArgs),
    /// A relay process of `trocar bench --zenoh` (started by it).
    #[command(hide = true)]
    BenchRelay(bench_zenoh::RelayArgs),
    /// FMUs on their own: inspect, co-simulate, export a controller as an FMU.
    #[command(subcommand)]
    Fmu(fmu::Command),
    /// Rerun a thesis experiment with its own setup.
    #[command(subcommand)]
    Experiment(experiment::Command),
    /// Surgical navigation: the trocar point from a tracked instrument,
    /// the tracker-to-robot transform (CSV or live over OpenIGTLink).
    #[command(subcommand)]
    Register(register::Command),
}

/// The default log filter: warnings, except two Zenoh says at every secure
/// start that are by design (peers are known by their certificates' node
/// names, not host names; a peer with only outgoing links scouts nothing).
const QUIET: &str = "warn,zenoh_link_tls=error,zenoh::net::runtime::orchestrator=error";

fn main() -> ExitCode {
    let cli = Cli::parse();
    let filter = match &cli.log_level {
        Some(l) => tracing_subscriber::EnvFilter::new(format!(
            "{QUIET},plugin={l},trocar={l},trocar_runtime={l},trocar_zenoh={l},trocar_fmi={l}"
        )),
        None => tracing_subscriber::EnvFilter::try_from_env("TROCAR_LOG")
            .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(QUIET)),
    };
    // `trocar plugins | head`: a closed stdout ends the program quietly, as
    // it does for other Unix tools, instead of a panic message.
    let default_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let text = info
            .payload()
            .downcast_ref::<String>()
            .map(String::as_str)
            .or_else(|| info.payload().downcast_ref::<&str>().copied())
            .unwrap_or("");
        if text.contains("failed printing to stdout") && text.contains("Broken pipe") {
            std::process::exit(141);
        }
        default_hook(info);
    }));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .init();
    let result = match cli.command {
        Command::Kinematics(args) => kinematics::run(&args),
        Command::Urdf(args) => kinematics::run_urdf(&args),
        Command::Mjcf(args) => mjcf::run(&args),
        Command::Experiment(cmd) => experiment::run(&cmd),
        Command::Fmu(cmd) => fmu::run(&cmd),
        Command::Register(cmd) => register::run(&cmd),
        Command::Run(a) => runtime::run_run(&a),
        Command::Check(a) => inspect::run_check(&a),
        Command::Graph(a) => inspect::run_graph(&a),
        Command::Plan(a) => plan::run_plan(&a),
        Command::Router(a) => network::run_router(&a),
        Command::Safety(a) => network::run_safety(&a),
        Command::Secure(c) => network::run_secure(&c),
        Command::Plugins(a) => inspect::run_plugins(&a),
        Command::New(c) => scaffold::run_new(&c),
        Command::Plugin(c) => validate::run(&c),
        Command::Sdk(c) => scaffold::run_sdk(&c),
        Command::Report(a) => runtime::run_report(&a),
        Command::Info(a) => info::run_info(&a),
        Command::Topics(a) => introspect::run_topics(&a),
        Command::Echo(a) => introspect::run_echo(&a),
        Command::Replay(a) => replay::run_replay(&a),
        Command::Bench(a) => bench::run_bench(&a),
        Command::BenchRelay(a) => bench_zenoh::run_relay(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line per problem, each one grep-able on its own.
            for line in e.to_string().lines() {
                eprintln!("error: {line}");
            }
            ExitCode::FAILURE
        }
    }
}
