//! `tvgw simulate`: the simulated vehicle and the gateway in one process, as fast as the CPU
//! allows: plant -> sensor frames -> `Gateway::on_frame`, `Gateway::cycle` every 5 ms ->
//! torque frames -> motors. Writes the trace CSV, draws the paper's figures, prints a
//! one-line summary.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::{self, Config};
use tvgw::control::{Mode, Preset};
use tvgw::sim::closed_loop::{self, LoopParams, RunResult};
use tvgw::sim::plot::{self, FigureFormat, PlotRun};
use tvgw::sim::scenario::Scenario;
use tvgw::sim::trace;

use super::args::{mode_of, ModeArg, PresetArg, ScenarioArg};

/// Arguments of `tvgw simulate`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The maneuver: step-steer (paper Table 3), dlc (Table 5, ISO 3888-2), profile, path.
    #[arg(long, value_enum)]
    pub scenario: ScenarioArg,
    /// The low-level controller (default: the preset's, mpc-coupled for `tuned`).
    #[arg(long, value_enum)]
    pub controller: Option<ModeArg>,
    /// Run off, nonpredictive and mpc and overlay them.
    #[arg(long)]
    pub compare: bool,
    /// Overrides, files and outputs (boxed: keeps the subcommand enum small).
    #[command(flatten)]
    pub opts: Box<Options>,
}

/// The options of `tvgw simulate` beyond the scenario and the controller.
#[derive(clap::Args, Debug)]
pub struct Options {
    /// Overrides of the scenario's values and its files.
    #[command(flatten)]
    pub scenario: super::scenario::ScenarioArgs,
    /// Configuration TOML (vehicle, controller, plant, ...); default: the embedded SUV.
    #[arg(long, value_name = "FILE")]
    pub vehicle: Option<PathBuf>,
    /// Controller tuning: `paper` (Table 4, mpc) or `tuned` (the study's defaults); without
    /// it, the configuration's `[controller]` values.
    #[arg(long, value_enum)]
    pub preset: Option<PresetArg>,
    /// Seed of the sensor noise (default: the config's `plant.sensors.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Write the trace CSV here (with --compare: one file per controller, `-off`,
    /// `-nonpredictive`, `-mpc` before the extension).
    #[arg(long, value_name = "FILE")]
    pub trace: Option<PathBuf>,
    /// Draw the figures here (.svg or .png).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// DBC file (default: the embedded dbc/tvgw.dbc).
    #[arg(long, value_name = "FILE")]
    pub dbc: Option<PathBuf>,
    /// Signal map (default: the embedded dbc/tvgw.map.toml).
    #[arg(long, value_name = "FILE")]
    pub map: Option<PathBuf>,
}

/// `name.csv` -> `name-mpc.csv`.
fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let stem = path
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    let name = match path.extension() {
        Some(ext) => format!("{stem}-{suffix}.{}", ext.to_string_lossy()),
        None => format!("{stem}-{suffix}"),
    };
    path.with_file_name(name)
}

/// Everything a run needs, loaded and validated once.
struct Setup {
    params: LoopParams,
    net: Network,
    map: SignalMap,
    scenario: Scenario,
}

fn setup(scenario: ScenarioArg, args: &Options) -> anyhow::Result<Setup> {
    let mut config = Config::load(args.vehicle.as_deref())?;
    if let Some(p) = args.preset {
        Preset::from(p).apply(&mut config.controller);
    }
    if let Some(seed) = args.seed {
        config.plant.sensors.seed = seed;
    }
    let (net, map) = config::load_network(args.dbc.as_deref(), args.map.as_deref())?;
    let scenario = args.scenario.build(scenario.into(), &config.vehicle)?;
    Ok(Setup {
        params: config.sim_loop(),
        net,
        map,
        scenario,
    })
}

/// One closed-loop run of `s` with controller `mode`: the gateway the daemon runs on the
/// simulated vehicle.
fn run_one(s: &Setup, mode: Mode) -> anyhow::Result<RunResult> {
    Ok(closed_loop::simulate(
        &s.params,
        s.scenario.clone(),
        &s.net,
        &s.map,
        mode,
    )?)
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    // A figure format we cannot write is an error before minutes of simulation, not after.
    if let Some(p) = &args.opts.plot {
        FigureFormat::of(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
    }
    let s = setup(args.scenario, &args.opts)?;
    let modes: Vec<Mode> = if args.compare {
        vec![Mode::Off, Mode::Nonpredictive, Mode::Mpc]
    } else {
        vec![mode_of(args.controller, args.opts.preset)]
    };
    let mut runs = Vec::new();
    for &mode in &modes {
        let r = run_one(&s, mode)?;
        if let Some(path) = &args.opts.trace {
            let path = if args.compare {
                with_suffix(path, mode.name())
            } else {
                path.clone()
            };
            let f = std::fs::File::create(&path)
                .with_context(|| format!("{}: cannot create", path.display()))?;
            trace::write_trace(std::io::BufWriter::new(f), &r.rows)
                .with_context(|| format!("{}: cannot write", path.display()))?;
        }
        println!(
            "{} {}: {}",
            s.scenario.name.as_str(),
            mode.name(),
            r.summary.line()
        );
        runs.push((mode, r));
    }
    if let Some(path) = &args.opts.plot {
        let plot_runs: Vec<PlotRun> = runs
            .iter()
            .map(|(m, r)| PlotRun {
                label: m.name(),
                rows: &r.rows,
            })
            .collect();
        let title = format!(
            "{} at {:.0} km/h, mu {:.2}",
            s.scenario.name.as_str(),
            s.scenario.speed_mps * 3.6,
            s.scenario.mu
        );
        let course = runs.first().and_then(|(_, r)| r.course.as_ref());
        plot::draw(path, &title, &plot_runs, course, s.scenario.driver.path())
            .with_context(|| format!("{}: cannot draw", path.display()))?;
    }
    Ok(ExitCode::SUCCESS)
}
