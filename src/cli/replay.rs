//! `tvgw replay LOG`: a recorded candump log through the gateway, offline.
//!
//! The log's input frames (every frame whose identifier tvgw does not send itself) go to
//! `Gateway::on_frame` with their logged time; the cycles run at one of two schedules:
//!
//! - `recorded` (the default when the log holds tvgw's own frames, e.g. `tvgw run --record`
//!   or a candump of the bus): one cycle per run of consecutive tvgw frames in the log, at
//!   the time of the first of them. Frames are taken in file order. A `--record` log is
//!   written in the daemon's processing order, with each cycle's frames stamped with the cycle
//!   time the daemon passed to the gateway, so the replay makes exactly the daemon's calls
//!   and reproduces its frames bit for bit. For a candump of the bus it is the closest
//!   reconstruction: the gateway cycled when its frames appeared.
//! - `periodic` (the default for a log without tvgw frames, e.g. sensors only): inputs in
//!   timestamp order, a cycle every period (the DBC cycle time of the torque messages) from
//!   the first input frame on.
//!
//! Each line's interface says its bus: on a network of several buses (the map's `[buses]`),
//! the interface each bus has there or by `--bus NAME=IFACE`; a line of another interface is
//! skipped and counted as bad. A network of one bus takes every interface as its bus. The
//! replayed frames are written under their bus's interface.
//!
//! A stop marker (the pseudo-interface `tvgw-stop`, written by `--record` when the daemon
//! began its controlled stop) requests the same stop of the replayed gateway.
//!
//! The torque and status frames the replay produces are written as a candump log (`-o`, else
//! stdout). When the log holds recorded tvgw frames, the replayed torque requests are
//! compared with them (decoded, i.e. after quantisation) and the result printed; `--check`
//! makes any difference an error (exit status 1).
//!
//! `--safety-report` prints what the safety layer did over the log instead of the frames
//! (which still go to `-o`): per message the frames received and refused per reason, per
//! output the frames sent, limited and blocked by the guard and how many of those while
//! ACTIVE, the time in each state ([`super::safety_report`]); `--safety-report json` as one
//! JSON object.

use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;

use tvgw::can::candump::{Line, Reader, Record, STOP_MARKER_IFACE};
use tvgw::can::map::Output;
use tvgw::can::status;
use tvgw::can::CanFrame;
use tvgw::config::Config;
use tvgw::gateway::{Bus, Gateway, OwnFrames, TxFrames};
use tvgw::rt::{Histogram, Percentiles};

use super::args::{ModeArg, NetworkArgs};
use super::safety_report::{self, SafetyReport};

/// When the replay runs its cycles.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Schedule {
    /// `recorded` when the log has tvgw's frames, else `periodic`.
    Auto,
    /// At the logged tvgw frames, in file order.
    Recorded,
    /// Every period from the first input frame, inputs in timestamp order.
    Periodic,
}

/// Arguments of `tvgw replay`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The candump -L log (e.g. from `tvgw run --record` or `candump -L`).
    pub log: PathBuf,
    /// The DBC and the signal map.
    #[command(flatten)]
    pub network: NetworkArgs,
    /// Configuration TOML (default: the embedded SUV and controller).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Low-level controller (default: `tvgw run`'s, mpc-coupled).
    #[arg(long, value_enum, default_value_t = ModeArg::default())]
    pub controller: ModeArg,
    /// Write the replayed frames here (candump -L); default stdout.
    #[arg(short = 'o', long)]
    pub output: Option<PathBuf>,
    /// Cycle schedule.
    #[arg(long, value_enum, default_value_t = Schedule::Auto)]
    pub schedule: Schedule,
    /// Fail (exit status 1) unless every replayed torque request equals the recorded one.
    #[arg(long)]
    pub check: bool,
    /// Print the time each cycle took (frames in, gateway, frames out) as percentiles.
    #[arg(long)]
    pub timing: bool,
    /// Print the safety report (receive, transmit, states) to stdout, as a table or as JSON;
    /// the replayed frames then go to `-o` only.
    #[arg(long, value_enum, value_name = "FORMAT", num_args = 0..=1, default_missing_value = "text")]
    pub safety_report: Option<ReportFormat>,
}

/// How `--safety-report` prints.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ReportFormat {
    /// Tables for a reader.
    Text,
    /// One JSON object.
    Json,
}

/// What the log holds, in order.
enum Item {
    /// An input frame, its time [us] and its bus.
    Input(u64, Bus, CanFrame),
    /// One cycle: its time [us] and the frames tvgw sent in it, with their buses.
    Cycle(u64, Vec<(Bus, CanFrame)>),
    /// The daemon began its controlled stop here (`tvgw run --record` marks it).
    Stop,
}

/// Where a log line's interface is: every interface is the one bus of a one-bus network;
/// on several buses, each bus's interface names it.
struct Ifaces {
    /// Each bus's interface; empty for a one-bus network until the log names one.
    names: Vec<String>,
    several: bool,
}

impl Ifaces {
    fn bus_of(&self, iface: &str) -> Option<Bus> {
        if !self.several {
            return Some(Bus::MAIN);
        }
        self.names
            .iter()
            .position(|n| n == iface)
            .map(|k| Bus(k as u8))
    }

    /// The interface frames of `bus` are written under.
    fn name(&self, bus: Bus) -> &str {
        self.names.get(bus.index()).map_or("can0", String::as_str)
    }
}

/// Reads the log; malformed lines, and lines of an interface that is none of the network's
/// buses, are reported with their number and skipped.
fn read_log(input: impl BufRead, own: &OwnFrames, ifaces: &mut Ifaces) -> (Vec<Item>, usize) {
    let mut items: Vec<Item> = Vec::new();
    let mut bad = 0;
    let mut in_cycle = false;
    for r in Reader::new(input) {
        let rec: Record = match r {
            Ok(rec) => rec,
            Err(e) => {
                bad += 1;
                if bad <= 10 {
                    eprintln!("tvgw replay: skipped: {e}");
                }
                in_cycle = false;
                continue;
            }
        };
        if rec.iface == STOP_MARKER_IFACE {
            items.push(Item::Stop);
            in_cycle = false;
            continue;
        }
        if ifaces.names.is_empty() {
            ifaces.names.push(rec.iface.clone());
        }
        let Some(bus) = ifaces.bus_of(&rec.iface) else {
            bad += 1;
            if bad <= 10 {
                eprintln!(
                    "tvgw replay: skipped the frame at {:.6} s: interface {} is none of the buses' ({})",
                    rec.t_s(),
                    rec.iface,
                    ifaces.names.join(", ")
                );
            }
            in_cycle = false;
            continue;
        };
        let f = rec.frame;
        if f.is_error() || f.is_remote() {
            in_cycle = false;
            continue;
        }
        if own.is_ours(bus, f.raw_id(), f.is_extended()) {
            // A cycle's frames are consecutive and each identifier appears once in it; a
            // repeated identifier begins the next cycle (back-to-back cycles of a late
            // gateway have no input frames between them).
            match (in_cycle, items.last_mut()) {
                (true, Some(Item::Cycle(_, frames)))
                    if !frames.iter().any(|(b, g)| {
                        *b == bus && g.raw_id() == f.raw_id() && g.is_extended() == f.is_extended()
                    }) =>
                {
                    frames.push((bus, f))
                }
                _ => items.push(Item::Cycle(rec.t_us, vec![(bus, f)])),
            }
            in_cycle = true;
        } else {
            items.push(Item::Input(rec.t_us, bus, f));
            in_cycle = false;
        }
    }
    (items, bad)
}

/// The torque requests [Nm] of the wheels, FL, FR, RL, RR.
const TORQUE: [Output; 4] = [
    Output::TorqueRequestFl,
    Output::TorqueRequestFr,
    Output::TorqueRequestRl,
    Output::TorqueRequestRr,
];

/// The `last_cycle_us` the daemon passed for the cycle of a recorded status frame. The
/// frame carries it as CYCLE_TIME_US, saturated at the signal's maximum (4094 us); the
/// gateway uses it for that field and for FAULT_DEADLINE (over one period), so a saturated
/// value with FAULT_DEADLINE set stands for "more than a period".
fn cycle_time_us(own: &mut OwnFrames, bus: Bus, f: &CanFrame, period_us: u64) -> Option<u32> {
    let d = own.decode(bus, f)?;
    let v = d.get(Output::StatusCycleTimeUs)?;
    let us = (v.is_finite() && v >= 0.0).then(|| v.round().min(f64::from(u32::MAX)) as u32)?;
    let faults = d.get(Output::StatusFaults).unwrap_or(f64::NAN);
    let deadline = faults.is_finite() && (faults as u64) & u64::from(status::FAULT_DEADLINE) != 0;
    let over = u32::try_from(period_us + 1).unwrap_or(u32::MAX);
    Some(if deadline { us.max(over) } else { us })
}

/// Comparison of replayed and recorded torque requests.
#[derive(Default, Debug)]
struct Comparison {
    frames: u64,
    equal: u64,
    max_diff_nm: f64,
    first_diff: Option<(u64, usize, f64, f64)>,
    missing: u64,
}

/// The replay's running state.
struct Replay<'a> {
    gw: Gateway,
    own: OwnFrames,
    out: &'a mut dyn Write,
    ifaces: &'a Ifaces,
    tx: TxFrames,
    timing: Histogram,
    cmp: Comparison,
    cycles: u64,
    inputs: u64,
    report: Option<SafetyReport>,
}

impl Replay<'_> {
    /// One cycle at `t_us` [us]: its frames written, timed from `start`.
    fn cycle(&mut self, t_us: u64, last_cycle_us: u32, start: Instant) -> io::Result<()> {
        let r = self.gw.cycle(t_us, last_cycle_us, &mut self.tx);
        self.timing.record(start.elapsed().as_micros() as u64);
        if let Some(report) = &mut self.report {
            report.on_cycle(t_us, &r, &self.tx);
        }
        self.cycles += 1;
        for (bus, f) in self.tx.iter() {
            let line = Line {
                t_us,
                iface: self.ifaces.name(bus),
                frame: f,
            };
            writeln!(self.out, "{line}")?;
        }
        Ok(())
    }

    /// The daemon's calls, in file order; each cycle compared with what it sent.
    fn recorded(&mut self, items: &[Item]) -> io::Result<()> {
        let period_us = self.gw.period_us();
        let mut pending_inputs_since: Option<Instant> = None;
        for item in items {
            match item {
                Item::Input(t, bus, f) => {
                    pending_inputs_since.get_or_insert_with(Instant::now);
                    self.gw.on_frame(*t, *bus, f);
                    self.inputs += 1;
                }
                Item::Stop => self.gw.request_shutdown(),
                Item::Cycle(t, recorded) => {
                    let last_cycle_us = recorded
                        .iter()
                        .find_map(|(b, f)| cycle_time_us(&mut self.own, *b, f, period_us))
                        .unwrap_or(0);
                    let start = pending_inputs_since.take().unwrap_or_else(Instant::now);
                    self.cycle(*t, last_cycle_us, start)?;
                    self.compare(recorded);
                }
            }
        }
        Ok(())
    }

    /// The inputs in timestamp order, a cycle every period from the first one.
    fn periodic(&mut self, items: &[Item]) -> io::Result<()> {
        let period_us = self.gw.period_us();
        let mut inputs: Vec<(u64, Bus, CanFrame)> = items
            .iter()
            .filter_map(|i| match i {
                Item::Input(t, b, f) => Some((*t, *b, *f)),
                Item::Cycle(..) | Item::Stop => None,
            })
            .collect();
        // Stable: frames with equal timestamps keep their file order.
        inputs.sort_by_key(|(t, ..)| *t);
        let (Some(&(first, ..)), Some(&(last, ..))) = (inputs.first(), inputs.last()) else {
            return Ok(());
        };
        let mut next = first + period_us;
        let mut k = 0;
        while next <= last + period_us {
            let start = Instant::now();
            while k < inputs.len() && inputs[k].0 <= next {
                let (t, bus, f) = &inputs[k];
                self.gw.on_frame(*t, *bus, f);
                k += 1;
                self.inputs += 1;
            }
            self.cycle(next, 0, start)?;
            next += period_us;
        }
        Ok(())
    }

    /// Compare the torque requests just replayed with the `recorded` ones (decoded, i.e.
    /// after quantisation).
    fn compare(&mut self, recorded: &[(Bus, CanFrame)]) {
        let cmp = &mut self.cmp;
        let mut replayed = [None; 4];
        for (bus, f) in self.tx.iter() {
            if let Some(d) = self.own.decode(bus, f) {
                for (w, &o) in TORQUE.iter().enumerate() {
                    replayed[w] = d.get(o).or(replayed[w]);
                }
            }
        }
        for (bus, f) in recorded {
            let Some(d) = self.own.decode(*bus, f) else {
                continue;
            };
            for (w, &o) in TORQUE.iter().enumerate() {
                let Some(rec) = d.get(o) else { continue };
                cmp.frames += 1;
                match replayed[w] {
                    Some(rep) if rep == rec => cmp.equal += 1,
                    Some(rep) => {
                        cmp.max_diff_nm = cmp.max_diff_nm.max((rep - rec).abs());
                        cmp.first_diff.get_or_insert((self.cycles, w, rec, rep));
                    }
                    None => cmp.missing += 1,
                }
            }
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let config = Config::load(args.config.as_deref())?;
    let (net, map) = args.network.load(config.vehicle.wheel_radius_m, "replay")?;
    let own = OwnFrames::new(&net, &map);
    let gw = Gateway::new(&config.core(), net, map, args.controller.into())?;
    super::run::report_unprotected(&gw);

    let file =
        File::open(&args.log).with_context(|| format!("cannot open {}", args.log.display()))?;
    let several = gw.network().buses.len() > 1;
    let mut ifaces = Ifaces {
        names: if several || !args.network.buses.is_empty() {
            args.network.ifaces(gw.network(), None)?
        } else {
            Vec::new()
        },
        several,
    };
    let (items, bad) = read_log(BufReader::new(file), &own, &mut ifaces);
    let has_cycles = items.iter().any(|i| matches!(i, Item::Cycle(..)));
    let schedule = match args.schedule {
        Schedule::Auto if has_cycles => Schedule::Recorded,
        Schedule::Auto => Schedule::Periodic,
        s => s,
    };
    anyhow::ensure!(
        schedule != Schedule::Recorded || has_cycles,
        "{}: --schedule recorded needs tvgw's own frames in the log; there are none",
        args.log.display()
    );

    let mut out = trace_output(&args)?;
    let report = args.safety_report.map(|_| SafetyReport::new(&gw));
    let mut r = Replay {
        gw,
        own,
        out: &mut *out,
        ifaces: &ifaces,
        tx: TxFrames::default(),
        timing: Histogram::new(),
        cmp: Comparison::default(),
        cycles: 0,
        inputs: 0,
        report,
    };
    match schedule {
        Schedule::Periodic => r.periodic(&items)?,
        Schedule::Recorded | Schedule::Auto => r.recorded(&items)?,
    }
    r.out.flush()?;
    eprintln!(
        "tvgw replay: {} ({:?} schedule): {} input frames, {} cycles, {bad} bad lines",
        args.log.display(),
        schedule,
        r.inputs,
        r.cycles
    );
    if let (Some(format), Some(report)) = (args.safety_report, &r.report) {
        let report = report.finish(&args.log.display().to_string(), r.gw.counters());
        print_safety_report(format, &report)?;
    }
    if args.timing {
        eprintln!(
            "tvgw replay: per cycle (inputs since the last cycle, gateway, frames out): {}; mean {:.1} us",
            Percentiles::from(&r.timing),
            r.timing.mean_us()
        );
    }
    let ok = schedule != Schedule::Recorded || report_comparison(&r.cmp);
    if args.check && !ok {
        eprintln!(
            "tvgw replay: --check: the replay does not reproduce the recorded torque requests"
        );
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}

/// Where the trace goes: `--output`, else stdout, or nowhere when stdout carries the safety
/// report.
fn trace_output(args: &Args) -> anyhow::Result<Box<dyn Write>> {
    Ok(match &args.output {
        Some(p) => Box::new(BufWriter::new(
            File::create(p).with_context(|| format!("cannot create {}", p.display()))?,
        )),
        None if args.safety_report.is_some() => Box::new(io::sink()),
        None => Box::new(BufWriter::new(io::stdout().lock())),
    })
}

/// The safety report on stdout, as text or one JSON line.
fn print_safety_report(format: ReportFormat, report: &safety_report::Report) -> anyhow::Result<()> {
    let mut stdout = io::stdout().lock();
    match format {
        ReportFormat::Text => write!(stdout, "{report}")?,
        ReportFormat::Json => writeln!(stdout, "{}", serde_json::to_string(report)?)?,
    }
    stdout.flush()?;
    Ok(())
}

/// Print the comparison; whether every recorded torque request was reproduced.
fn report_comparison(cmp: &Comparison) -> bool {
    eprintln!(
        "tvgw replay: torque requests: {} compared, {} equal, {} missing, max |difference| {:.3} Nm",
        cmp.frames, cmp.equal, cmp.missing, cmp.max_diff_nm
    );
    if let Some((cycle, wheel, rec, rep)) = cmp.first_diff {
        eprintln!(
            "tvgw replay: first difference in cycle {cycle}, wheel {}: recorded {rec:.3} Nm, replayed {rep:.3} Nm",
            tvgw::vehicle::WHEELS[wheel]
        );
    }
    cmp.frames > 0 && cmp.equal == cmp.frames && cmp.missing == 0
}
