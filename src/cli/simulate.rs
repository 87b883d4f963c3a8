//! `tvgw simulate`: the simulated vehicle and the gateway in one process, as fast as the CPU
//! allows: plant -> sensor frames -> `Gateway::on_frame`, `Gateway::cycle` every 5 ms ->
//! torque frames -> motors. Writes the trace CSV, draws the paper's figures, prints a
//! one-line summary.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::control::envelope::EnvelopeReport;
use tvgw::control::Mode;
use tvgw::gateway::{Gateway, TriggerMode};
use tvgw::sim::closed_loop::{self, LoopParams, RunResult, SimVehicle};
use tvgw::sim::envelope_plot::{self, EnvelopeRun};
use tvgw::sim::plot::{self, FigureFormat, PlotRun};
use tvgw::sim::scenario::Scenario;
use tvgw::sim::trace;

use super::args::{mode_of, ModeArg, PresetArg, ScenarioArg, SensorPhaseArgs, TriggerArg};

/// Arguments of `tvgw simulate`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The maneuver: step-steer (paper Table 3), dlc (Table 5, ISO 3888-2), profile, path.
    #[arg(long, value_enum)]
    pub scenario: ScenarioArg,
    /// The low-level controller (default: the preset's, mpc-coupled for `tuned`).
    #[arg(long, value_enum)]
    pub controller: Option<ModeArg>,
    /// Run every controller (off, nonpredictive, mpc, mpc-coupled) and overlay them.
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
    /// `-nonpredictive`, `-mpc`, `-mpc-coupled` before the extension).
    #[arg(long, value_name = "FILE")]
    pub trace: Option<PathBuf>,
    /// Draw the figures here (.svg or .png).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Draw where the stability envelope acted here (.svg or .png): the sideslip phase plane
    /// with the band, and the reference against time.
    #[arg(long, value_name = "FILE")]
    pub envelope_plot: Option<PathBuf>,
    /// DBC file (default: the embedded dbc/tvgw.dbc).
    #[arg(long, value_name = "FILE")]
    pub dbc: Option<PathBuf>,
    /// Signal map (default: the embedded dbc/tvgw.map.toml).
    #[arg(long, value_name = "FILE")]
    pub map: Option<PathBuf>,
    /// What runs the gateway's cycles (default: the configuration's `[gateway] trigger`).
    #[arg(long, value_enum)]
    pub trigger: Option<TriggerArg>,
    /// The sensors' phase.
    #[command(flatten)]
    pub phase: SensorPhaseArgs,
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
    phase: SensorPhaseArgs,
}

fn setup(scenario: ScenarioArg, args: &Options) -> anyhow::Result<Setup> {
    let mut config = super::args::load_config(args.vehicle.as_deref(), args.preset, args.seed)?;
    let (net, map) = super::args::load_network(
        args.dbc.as_deref(),
        args.map.as_deref(),
        config.vehicle.wheel_radius_m,
        "simulate",
    )?;
    let scenario = args.scenario.build(scenario.into(), &config.vehicle)?;
    if let Some(t) = args.trigger {
        config.gateway.trigger = t.into();
    }
    Ok(Setup {
        params: config.sim_loop(),
        net,
        map,
        scenario,
        phase: args.phase,
    })
}

/// One closed-loop run of `s` with controller `mode`: the gateway the daemon runs on the
/// simulated vehicle; with the envelope's report of each cycle.
fn run_one(s: &Setup, mode: Mode) -> anyhow::Result<(RunResult, Vec<EnvelopeReport>)> {
    let p = &s.params;
    let vehicle = SimVehicle::new(
        &p.core.vehicle,
        &p.plant,
        s.scenario.clone(),
        &s.net,
        &s.map,
    )?;
    let vehicle = s.phase.apply(vehicle)?;
    if p.trigger == TriggerMode::Data {
        if let Some(w) = vehicle.sensor_set_spread_warning() {
            eprintln!("tvgw simulate: warning: {w}");
        }
    }
    let mut gw = Gateway::new(&p.core, s.net.clone(), s.map.clone(), mode)?;
    gw.set_trigger_mode(p.trigger);
    let mut reports = Vec::new();
    let r = closed_loop::run_with(vehicle, &mut gw, |gw| {
        reports.push(*gw.controller().envelope().report());
    });
    Ok((r, reports))
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    // A figure format we cannot write is an error before minutes of simulation, not after.
    for p in [&args.opts.plot, &args.opts.envelope_plot]
        .into_iter()
        .flatten()
    {
        FigureFormat::of(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
    }
    let s = setup(args.scenario, &args.opts)?;
    let modes: Vec<Mode> = if args.compare {
        Mode::ALL.to_vec()
    } else {
        vec![mode_of(args.controller, args.opts.preset)]
    };
    let mut runs = Vec::new();
    for &mode in &modes {
        let (r, reports) = run_one(&s, mode)?;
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
        let trigger = match s.params.trigger {
            TriggerMode::Deadline => String::new(),
            TriggerMode::Data if r.set_spread_wide > 0 => format!(
                " ({} of {} cycles data-triggered; in {} the sensor set had sent but spread over \
                 more than half a period)",
                r.cycles.1, r.cycles.0, r.set_spread_wide
            ),
            TriggerMode::Data => {
                format!(" ({} of {} cycles data-triggered)", r.cycles.1, r.cycles.0)
            }
        };
        println!(
            "{} {}: {}{trigger}",
            s.scenario.name.as_str(),
            mode.name(),
            r.summary.line()
        );
        runs.push((mode, r, reports));
    }
    let conditions = format!(
        "{} at {:.0} km/h, mu {:.2}",
        s.scenario.name.as_str(),
        s.scenario.speed_mps * 3.6,
        s.scenario.mu
    );
    if let Some(path) = &args.opts.plot {
        let plot_runs: Vec<PlotRun> = runs
            .iter()
            .map(|(m, r, _)| PlotRun {
                label: m.name(),
                rows: &r.rows,
            })
            .collect();
        let course = runs.first().and_then(|(_, r, _)| r.course.as_ref());
        plot::draw(
            path,
            &conditions,
            &plot_runs,
            course,
            s.scenario.driver.path(),
        )
        .with_context(|| format!("{}: cannot draw", path.display()))?;
    }
    if let Some(path) = &args.opts.envelope_plot {
        draw_envelope(path, &conditions, &s, &runs)?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The envelope's figure (`--envelope-plot`) of `runs`.
fn draw_envelope(
    path: &std::path::Path,
    conditions: &str,
    s: &Setup,
    runs: &[(Mode, RunResult, Vec<EnvelopeReport>)],
) -> anyhow::Result<()> {
    let env_runs: Vec<EnvelopeRun> = runs
        .iter()
        .map(|(m, r, e)| EnvelopeRun {
            label: m.name(),
            rows: &r.rows,
            reports: e,
        })
        .collect();
    let title = format!("Stability envelope: {conditions}");
    envelope_plot::draw(path, &title, &s.params.core.controller, &env_runs)
        .with_context(|| format!("{}: cannot draw", path.display()))
}
