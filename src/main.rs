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
    SimEcu(Box<cli::sim_ecu::Args>),
    /// The same vehicle and controller in one process, as fast as the CPU allows.
    Simulate(cli::simulate::Args),
    /// Decode a candump log (`candump -L` format) into one JSON object per frame.
    Decode(cli::decode::Args),
    /// List a DBC's messages, senders, cycle times and worst-case bus load.
    Dbc(cli::dbc::Args),
    /// Feed a recorded candump log through the controller offline; write its torque frames.
    Replay(cli::replay::Args),
    /// The tuning sweep: every weight set of the grid through the whole catalogue of standard
    /// tests on every mismatched vehicle, ranked by its worst case.
    ///
    /// The ranking keys, in order: runs unstable where the passive car or a Table 4
    /// controller is stable; runs with peak |beta| more than 0.5 deg above the passive car's;
    /// runs that fail a criterion; the ISO 3888-2 limits; the RMS yaw-rate error. The whole
    /// grid takes about 10 minutes of CPU, 5 of wall time on two cores (docs/tuning.md).
    Sweep(cli::sweep::Args),
    /// The catalogue of standard handling tests for each controller, nominal and mismatched.
    ///
    /// FMVSS 126 sine with dwell (with the slowly increasing steer that finds A), NHTSA
    /// fishhook and J-turn, ISO 3888-2 (limit by bisection and a stability scan), ISO 4138,
    /// ISO 7401 step and frequency response, a friction drop, split-mu acceleration and ISO 9816
    /// throttle lift, for the passive car (always: the baseline of the comparative criteria)
    /// and each controller, on the nominal vehicle and the ten mismatched ones.
    ///
    /// Prints a Markdown table per vehicle set: one row per criterion, each cell `pass n/N
    /// (worst value)`, then the targets across the catalogue and one row per mismatched
    /// vehicle. About 4 s of CPU per controller and vehicle in a release build: the default
    /// (4 controllers, 11 vehicles) takes about 3 minutes of CPU; `--test`, `--mismatch` and
    /// `--controller` run a subset. The procedures, criteria and results:
    /// docs/standard-tests.md.
    Suite(cli::suite::Args),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    if !matches!(cli.command, Command::Run(_) | Command::SimEcu(_)) {
        exit_quietly_on_a_closed_pipe();
    }
    let result = match cli.command {
        Command::Run(a) => cli::run::run(a),
        Command::SimEcu(a) => cli::sim_ecu::run(*a),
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

/// The offline commands write to stdout for a pipe (`tvgw decode LOG | head`): when the reader
/// goes, end as the shell's tools do, by SIGPIPE, instead of a panic in `println!` (Rust's
/// runtime ignores SIGPIPE). Not for the daemon and the simulated ECU: they print only their
/// summary at exit, and no signal but the ones they handle may end a control loop.
fn exit_quietly_on_a_closed_pipe() {
    // SAFETY: called once at start-up, before any thread is spawned; SIG_DFL is a valid
    // disposition for SIGPIPE.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
