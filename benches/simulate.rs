//! Real-time factor of `tvgw simulate`: the double lane change (paper Table 5, 8 s) through
//! the whole loop (plant at 1 kHz, sensor frames, the gateway core every 5 ms, torque frames),
//! with each controller; the plant alone, today's stepping (`support/stepping_v0.rs`, frozen)
//! side by side with the current one; and `tvgw simulate` as a whole process, with and
//! without `--trace`, beside the same process of an earlier build when `TVGW_BENCH_BEFORE`
//! names its binary (say, one built from main before a change). Runs the cases interleaved, several rounds, and prints the median of
//! each and their ratios (shared machines are noisy; compare within one run). Wall-clock and
//! CPU time are both reported: on a loaded machine the CPU time is the figure of the code, the
//! wall time that of the machine. `cargo bench --bench simulate`.

#[path = "support/stepping_v0.rs"]
mod stepping_v0;
#[allow(dead_code)]
mod support;

use std::hint::black_box;
use std::process::Command;
use std::time::Instant;

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::Config;
use tvgw::control::Mode;
use tvgw::gateway::Gateway;
use tvgw::sim::closed_loop::{self, SimVehicle};
use tvgw::sim::plant::{Plant, Truth};
use tvgw::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};

use support::load_average;

/// [s] the double lane change's simulated time.
fn dlc_duration(cfg: &Config) -> f64 {
    Scenario::build(ScenarioName::Dlc, &cfg.vehicle, ScenarioOptions::default())
        .expect("dlc scenario")
        .duration_s
}

fn dlc_loop(cfg: &Config, net: &Network, map: &SignalMap, mode: Mode) -> f64 {
    let scenario = Scenario::build(ScenarioName::Dlc, &cfg.vehicle, ScenarioOptions::default())
        .expect("dlc scenario");
    let duration = scenario.duration_s;
    let vehicle =
        SimVehicle::new(&cfg.vehicle, &cfg.plant, scenario, net, map).expect("sensor bus");
    let mut gw = Gateway::new(&cfg.core(), net.clone(), map.clone(), mode).expect("gateway");
    let r = closed_loop::run(vehicle, &mut gw);
    black_box(r.summary.peak_rho2_max);
    duration
}

/// The inputs of plant step `i`: a steering sine and opposed torques, changed every step
/// (`hold` 1) or held over `hold` steps as the 5 ms control cycle holds them.
fn inputs(i: usize, hold: usize) -> ([f64; 4], f64) {
    let k = (i / hold * hold) as f64;
    let steer = 0.5 * (k * 1e-3).sin();
    let t = 100.0 + 50.0 * (k * 3e-3).cos();
    ([t, -t, t, -t], steer)
}

/// 8 s of the plant alone with one of the two steppings: (simulated s, final state).
trait Stepping {
    fn run(cfg: &Config, hold: usize, each: &mut dyn FnMut(&Truth)) -> f64;
}

struct Now;
struct TodaysStepping;

const PLANT_MU: f64 = 0.75;
const PLANT_SPEED_MPS: f64 = 95.0 / 3.6;

impl Stepping for Now {
    fn run(cfg: &Config, hold: usize, each: &mut dyn FnMut(&Truth)) -> f64 {
        let mut p = Plant::new(&cfg.vehicle, &cfg.plant, PLANT_MU, PLANT_SPEED_MPS);
        let steps = (8.0 / p.step_s()).round() as usize;
        for i in 0..steps {
            let (cmd, steer) = inputs(i, hold);
            p.step(black_box(&cmd), steer);
            each(p.truth());
        }
        8.0
    }
}

impl Stepping for TodaysStepping {
    fn run(cfg: &Config, hold: usize, each: &mut dyn FnMut(&Truth)) -> f64 {
        let mut p = stepping_v0::Plant::new(&cfg.vehicle, &cfg.plant, PLANT_MU, PLANT_SPEED_MPS);
        let steps = (8.0 / p.step_s()).round() as usize;
        for i in 0..steps {
            let (cmd, steer) = inputs(i, hold);
            p.step(black_box(&cmd), steer);
            each(p.truth());
        }
        8.0
    }
}

/// Whether the two steppings give the same state after every step, bit for bit.
fn same_bits(cfg: &Config, hold: usize) -> bool {
    let mut now = Vec::new();
    Now::run(cfg, hold, &mut |t| now.push(format!("{t:?}")));
    let mut k = 0;
    let mut same = true;
    TodaysStepping::run(cfg, hold, &mut |t| {
        same &= now.get(k).is_some_and(|n| *n == format!("{t:?}"));
        k += 1;
    });
    same && k == now.len()
}

/// [s] CPU time of the calling thread.
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// [s] user + system CPU time of the waited-for children so far.
fn children_cpu_s() -> f64 {
    // SAFETY: an all-zero rusage is a valid value for getrusage to overwrite.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: getrusage writes one rusage through a valid pointer.
    if unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut ru) } != 0 {
        return f64::NAN;
    }
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

/// One `tvgw simulate --scenario dlc` as a process of the binary `bin` (with `extra`
/// arguments); its CPU time is read from the children's usage, so the case reports it
/// instead of the thread's.
fn process(bin: &str, args: &[&str]) {
    let status = Command::new(bin)
        .args(["simulate", "--scenario", "dlc"])
        .args(args)
        .stdout(std::process::Stdio::null())
        .status()
        .expect("tvgw simulate runs");
    assert!(status.success(), "tvgw simulate failed: {status}");
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

type Case<'a> = (String, bool, Box<dyn Fn() -> f64 + 'a>);

fn main() {
    let cfg = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).expect("embedded map");
    let dlc_s = dlc_duration(&cfg);
    let trace =
        std::env::temp_dir().join(format!("tvgw-bench-simulate-{}.csv", std::process::id()));
    let trace_arg = trace.to_string_lossy().into_owned();
    let (cfg, net, map, trace_arg) = (&cfg, &net, &map, trace_arg.as_str());
    let with_trace = ["--trace", trace_arg];
    let mut cases: Vec<Case> = Vec::new();
    for (hold, inputs) in [(1, "inputs every step"), (5, "5 ms inputs")] {
        cases.push((
            format!("plant, {inputs}, today's"),
            false,
            Box::new(move || TodaysStepping::run(cfg, hold, &mut |_| {})),
        ));
        cases.push((
            format!("plant, {inputs}, now"),
            false,
            Box::new(move || Now::run(cfg, hold, &mut |_| {})),
        ));
    }
    for mode in Mode::ALL {
        cases.push((
            format!("dlc loop, {}", mode.name()),
            false,
            Box::new(move || dlc_loop(cfg, net, map, mode)),
        ));
    }
    // The earlier build's process cases, when given, come last (indices 10, 11).
    let before = std::env::var("TVGW_BENCH_BEFORE")
        .ok()
        .filter(|b| !b.is_empty());
    let mut bins = vec![("", env!("CARGO_BIN_EXE_tvgw").to_string())];
    bins.extend(before.map(|b| (", before", b)));
    for (label, bin) in bins {
        for args in [&[][..], &with_trace[..]] {
            let bin = bin.clone();
            cases.push((
                format!(
                    "process{label}: simulate dlc {}",
                    args.first().unwrap_or(&"")
                ),
                true,
                Box::new(move || {
                    process(&bin, args);
                    dlc_s
                }),
            ));
        }
    }
    // `cargo bench` passes --bench; `cargo test --all-targets` does not: then one round, as a
    // smoke test that the bench still runs.
    let rounds = if std::env::args().any(|a| a == "--bench") {
        9
    } else {
        1
    };
    let mut wall = vec![Vec::new(); cases.len()];
    let mut cpu = vec![Vec::new(); cases.len()];
    let mut sim_s = vec![0.0; cases.len()];
    for (k, (_, _, f)) in cases.iter().enumerate() {
        sim_s[k] = f(); // warm-up
    }
    for _ in 0..rounds {
        for (k, (_, child, f)) in cases.iter().enumerate() {
            let clock = || {
                if *child {
                    children_cpu_s()
                } else {
                    thread_cpu_s()
                }
            };
            let c0 = clock();
            let t0 = Instant::now();
            f();
            wall[k].push(t0.elapsed().as_secs_f64());
            cpu[k].push(clock() - c0);
        }
    }
    let _ = std::fs::remove_file(&trace);
    println!(
        "simulate: median of {rounds} interleaved rounds (real-time factor = simulated / elapsed); \
         load average {}",
        load_average()
    );
    let mut med_cpu = Vec::new();
    let mut med_wall = Vec::new();
    for (k, (name, _, _)) in cases.iter().enumerate() {
        let w = median(&mut wall[k]);
        let c = median(&mut cpu[k]);
        med_cpu.push(c);
        med_wall.push(w);
        println!(
            "  {name:34} cpu {:7.2} ms = {:6.0}x real time | wall {:7.2} ms = {:6.0}x",
            c * 1e3,
            sim_s[k] / c,
            w * 1e3,
            sim_s[k] / w
        );
    }
    let same = |hold| {
        if same_bits(cfg, hold) {
            "same"
        } else {
            "DIFFERENT"
        }
    };
    println!(
        "  plant, today's / now: cpu {:.2}x (inputs every step), {:.2}x (held 5 ms); state after \
         every step bit for bit: {}, {}",
        med_cpu[0] / med_cpu[1],
        med_cpu[2] / med_cpu[3],
        same(1),
        same(5)
    );
    println!(
        "  cpu ratios: mpc-coupled loop / off loop {:.2}, mpc-coupled loop / plant {:.2}; \
         process / in-process loop (mpc-coupled) {:.2}, --trace / without {:.2} (wall {:.2}, {:.2})",
        med_cpu[7] / med_cpu[4],
        med_cpu[7] / med_cpu[3],
        med_cpu[8] / med_cpu[7],
        med_cpu[9] / med_cpu[8],
        med_wall[8] / med_wall[7],
        med_wall[9] / med_wall[8],
    );
    if med_cpu.len() == 12 {
        println!(
            "  process, before / now: cpu {:.2}x without --trace, {:.2}x with (wall {:.2}x, {:.2}x)",
            med_cpu[10] / med_cpu[8],
            med_cpu[11] / med_cpu[9],
            med_wall[10] / med_wall[8],
            med_wall[11] / med_wall[9],
        );
    }
}
