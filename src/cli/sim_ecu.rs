//! `tvgw sim-ecu`: the simulated vehicle on a real CAN interface, in real time: the very
//! vehicle of `tvgw simulate`, run by `tvgw::sim::realtime` (which see for when the
//! maneuver starts and how the loop keeps up with the wall clock) on one raw socket.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;

use tvgw::config::Config;
use tvgw::gateway::{Bus, OwnFrames};
use tvgw::rt::socket::{BusOptions, CanBus, IdFilter};
use tvgw::rt::Transport;
use tvgw::sim::closed_loop::SimVehicle;
use tvgw::sim::faults::{FaultInjector, FaultSpec};
use tvgw::sim::realtime::{self, VehicleOptions, VehicleRun};
use tvgw::sim::trace::write_trace;
use tvgw::sim::SensorNoise;

use super::args::{init_tracing, NetworkArgs, ScenarioArg, SensorPhaseArgs};

/// Arguments of `tvgw sim-ecu`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// CAN interface to send the vehicle's frames on (e.g. vcan0), for a network of one bus;
    /// a network of several buses takes each one's from `--bus NAME=IFACE` or the map's
    /// `[buses]`.
    #[arg(long)]
    pub iface: Option<String>,
    /// The maneuver.
    #[arg(long, value_enum)]
    pub scenario: ScenarioArg,
    /// Overrides of the scenario's values and its files.
    #[command(flatten)]
    pub scenario_args: super::scenario::ScenarioArgs,
    /// Configuration TOML (vehicle, plant); default: the embedded SUV.
    #[arg(long, alias = "vehicle")]
    pub config: Option<PathBuf>,
    /// The DBC and the signal map.
    #[command(flatten)]
    pub network: NetworkArgs,
    /// Write the trace CSV here.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// [s] longest wait for the gateway's first status frame before the maneuver starts
    /// regardless.
    #[arg(long, default_value_t = 10.0)]
    pub wait_s: f64,
    /// Start at once, without waiting for a gateway.
    #[arg(long)]
    pub no_wait: bool,
    /// Sensors without noise and bias (quantisation by the codec remains).
    #[arg(long)]
    pub ideal_sensors: bool,
    /// Seed of the sensor noise (default: the config's `plant.sensors.seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Inject a fault at a scenario time, `KIND[:ARG]@START_S[+DURATION_S]` (repeatable):
    /// stop, crc, counter-freeze, wrong-length, value, scale, flood, spoof,
    /// motor-status-stop, motor-fault (see `tvgw::sim::faults`).
    #[arg(long = "fault", value_name = "KIND[:ARG]@T_S[+DUR_S]")]
    pub faults: Vec<FaultSpec>,
    /// The sensors' phase.
    #[command(flatten)]
    pub phase: SensorPhaseArgs,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    init_tracing();
    let mut config = Config::load(args.config.as_deref())?;
    if args.ideal_sensors {
        config.plant.sensors = SensorNoise::ideal();
    }
    if let Some(seed) = args.seed {
        config.plant.sensors.seed = seed;
    }
    let (net, map) = args
        .network
        .load(config.vehicle.wheel_radius_m, "sim-ecu")?;
    let scenario = args
        .scenario_args
        .build(args.scenario.into(), &config.vehicle)?;
    anyhow::ensure!(
        args.wait_s.is_finite() && args.wait_s >= 0.0,
        "--wait-s must be a number of seconds >= 0"
    );
    let name = scenario.name;
    let vehicle = SimVehicle::new(&config.vehicle, &config.plant, scenario, &net, &map)?;
    let vehicle = args
        .phase
        .apply(vehicle)?
        .with_faults(FaultInjector::new(&args.faults, &net)?.with_map(&map));
    if let Some(w) = vehicle.sensor_set_spread_warning() {
        tracing::warn!("{w} (of a gateway with `trigger = \"data\"`)");
    }

    // One socket per bus: the gateway's frames there (torque requests, status) in; the input
    // frames of that bus out.
    let own = OwnFrames::new(&net, &map);
    let buses = args
        .network
        .ifaces(&net, args.iface.as_deref())?
        .iter()
        .enumerate()
        .map(|(k, iface)| {
            let filters: Vec<IdFilter> = own
                .ids_on(Bus(k as u8))
                .map(|(id, extended)| IdFilter { id, extended })
                .collect();
            let bus: Arc<dyn Transport> = Arc::new(CanBus::open(
                iface,
                &BusOptions {
                    filters: Some(filters),
                    error_frames: true,
                    recv_own: false,
                    recv_timeout: Some(Duration::from_millis(50)),
                    fd: net.fd_messages(Bus(k as u8)).next().is_some(),
                },
            )?);
            Ok(bus)
        })
        .collect::<anyhow::Result<Vec<_>>>()?;

    let stop = tvgw::rt::io::stop_on_signals(false)?;
    let opts = VehicleOptions {
        wait_s: args.wait_s,
        no_wait: args.no_wait,
        stop,
        log_frames: false,
    };
    let res = realtime::run_buses(vehicle, &net, &map, buses, opts)?;

    if let Some(p) = &args.trace {
        let f =
            std::fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?;
        write_trace(std::io::BufWriter::new(f), &res.rows)
            .with_context(|| format!("cannot write {}", p.display()))?;
    }
    report(&args, name.as_str(), &res);
    Ok(ExitCode::SUCCESS)
}

/// What the run did, on stderr.
fn report(args: &Args, scenario: &str, res: &VehicleRun) {
    if let (false, Some(f)) = (args.faults.is_empty(), &res.faults) {
        let specs: Vec<String> = args.faults.iter().map(|f| f.to_string()).collect();
        eprintln!(
            "sim-ecu: faults {}: frames dropped {}, altered {}, added {}",
            specs.join(" "),
            f.dropped,
            f.altered,
            f.added
        );
    }
    let c = res.bus;
    eprintln!(
        "sim-ecu: {} {:.3} s in real time ({}); {}",
        scenario,
        res.time_s,
        match res.started_after_s {
            Some(t) if res.saw_gateway => format!("started {t:.2} s after the wait began"),
            Some(t) => format!("started after {t:.2} s without a gateway"),
            None => "never started".into(),
        },
        res.summary.line()
    );
    eprintln!(
        "sim-ecu: frames sent {}, send errors {}; torque frames accepted {}, rejected crc {} \
         counter {}; rx queue drops {}; plant steps caught up {}, slipped {} ({:.3} s behind the \
         wall clock); step wake-up lateness {}",
        c.sent,
        res.send_errors,
        c.accepted,
        c.rejected_crc,
        c.rejected_counter,
        res.rx_dropped,
        res.caught_up,
        res.slipped,
        res.slipped as f64 * res.step_s,
        res.lateness
    );
}
