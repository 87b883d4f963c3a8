//! The `tvgw` binary: parse the command line and hand over to the subcommand.

mod cli;

use clap::{Parser, Subcommand};

/// Torque-vectoring gateway for four-motor electric vehicles.
#[derive(Parser)]
#[command(name = "tvgw", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The gateway daemon: SocketCAN in, one control cycle every 5 ms, torque requests out.
    Run(cli::run::Args),
    /// The simulated vehicle ECU: a nonlinear vehicle in real time on a CAN interface.
    SimEcu(cli::sim_ecu::Args),
    /// The same vehicle and controller in one process, as fast as the CPU allows.
    Simulate(cli::simulate::Args),
    /// Decode a candump log (`candump -L` format) into one JSON object per frame.
    Decode(cli::decode::Args),
    /// List a DBC's messages, senders, cycle times and worst-case bus load.
    Dbc(cli::dbc::Args),
    /// Feed a recorded candump log through the controller offline; write its torque frames.
    Replay(cli::replay::Args),
    /// The tuning study: every controller and weight set through the lane change and the step steer.
    Sweep(cli::sweep::Args),
    /// The catalogue of standard handling tests for each controller, nominal and mismatched.
    Suite(cli::suite::Args),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(a) => cli::run::run(a),
        Command::SimEcu(a) => cli::sim_ecu::run(a),
        Command::Simulate(a) => cli::simulate::run(a),
        Command::Decode(a) => cli::decode::run(a),
        Command::Dbc(a) => cli::dbc::run(a),
        Command::Replay(a) => cli::replay::run(a),
        Command::Sweep(a) => cli::sweep::run(a),
        Command::Suite(a) => cli::suite::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("tvgw: error: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}
