#![doc = include_str!("../README.md")]

mod error;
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
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Kinematics(args) => kinematics::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
