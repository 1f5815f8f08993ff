#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

mod error;
mod experiment;
mod kinematics;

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
    /// Rerun a thesis experiment with its own setup.
    #[command(subcommand)]
    Experiment(experiment::Command),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Kinematics(args) => kinematics::run(&args),
        Command::Experiment(cmd) => experiment::run(&cmd),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
