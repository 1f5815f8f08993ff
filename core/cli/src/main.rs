#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

mod bench;
mod bench_latency;
mod bench_loops;
mod bench_zenoh;
mod error;
mod experiment;
mod fmu;
mod inspect;
mod kinematics;
mod network;
mod replay;
mod runtime;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// trocar: robot-aided laparoscopy with a software remote center of motion.
#[derive(Debug, Parser)]
#[command(name = "trocar", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Effector pose and pose Jacobian of a robot at one configuration.
    Kinematics(kinematics::Args),
    /// Run a workspace: load its robots and plugins, wire them, run the loop.
    Run(runtime::RunArgs),
    /// Send an order to the safety supervisors of a running workspace over
    /// Zenoh: engage, hold, reset or estop.
    Safety(network::SafetyArgs),
    /// Run a Zenoh router in this process (for labs that route through one).
    Router(network::RouterArgs),
    /// Credentials and access control for distributed runs.
    #[command(subcommand)]
    Secure(network::SecureCommand),
    /// Check a workspace file: robots, plugins, bindings; every problem with its line.
    Check(inspect::CheckArgs),
    /// Show a workspace's runtime graph: nodes (supervisors included),
    /// typed edges, the schedule; as text, JSON or Graphviz DOT.
    Graph(inspect::GraphArgs),
    /// List the plugins found, with versions and ports.
    Plugins(inspect::PluginsArgs),
    /// Re-run a logged run with its logged inputs; compare the outputs.
    Replay(replay::ReplayArgs),
    /// PNG plots of a logged run (RCM error, tracking error, joints, tip path).
    Report(runtime::ReportArgs),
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
}

/// The default log filter: warnings, except two Zenoh says at every secure
/// start that are by design (peers are known by their certificates' node
/// names, not host names; a peer with only outgoing links scouts nothing).
const QUIET: &str = "warn,zenoh_link_tls=error,zenoh::net::runtime::orchestrator=error";

fn main() -> ExitCode {
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_env("TROCAR_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(QUIET));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .init();
    let result = match cli.command {
        Command::Kinematics(args) => kinematics::run(&args),
        Command::Experiment(cmd) => experiment::run(&cmd),
        Command::Fmu(cmd) => fmu::run(&cmd),
        Command::Run(a) => runtime::run_run(&a),
        Command::Check(a) => inspect::run_check(&a),
        Command::Graph(a) => inspect::run_graph(&a),
        Command::Router(a) => network::run_router(&a),
        Command::Safety(a) => network::run_safety(&a),
        Command::Secure(c) => network::run_secure(&c),
        Command::Plugins(a) => inspect::run_plugins(&a),
        Command::Report(a) => runtime::run_report(&a),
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
