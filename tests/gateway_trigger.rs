//! The data-triggered cycle (`gateway::trigger`) on the simulated vehicle, offline and
//! deterministic: which trigger runs each cycle, how long the newest sensor frame waits for
//! it, the deadline's fallback when a sensor goes quiet, and that the supervisor sees the
//! quiet sensor as soon as it does on the deadline alone.

use tvgw::can::map::SignalMap;
use tvgw::can::{CanFrame, Network};
use tvgw::config::Config;
use tvgw::control::Mode;
use tvgw::gateway::{Bus, Gateway, Trigger, TriggerMode, TxFrames};
use tvgw::safety::State;
use tvgw::sim::closed_loop::{self, SimVehicle};
use tvgw::sim::faults::{FaultInjector, FaultSpec};
use tvgw::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};

const P_US: u64 = 5000;

/// One cycle as the loop saw it.
#[derive(Clone, Copy, Debug)]
struct Cycle {
    t_us: u64,
    trigger: Trigger,
    /// [us] age of each member's latest frame of the sensor set at the cycle.
    ages_us: [u64; 3],
    state: State,
}

/// The lane change for `duration_s` [s], the gateway on `mode`, frames of `drop_id` dropped
/// from `drop_from_us` on: every cycle.
fn drive(mode: TriggerMode, drop_id: Option<(u32, u64)>, duration_s: f64) -> Vec<Cycle> {
    let cfg = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let scenario = Scenario::build(
        ScenarioName::Dlc,
        &cfg.vehicle,
        ScenarioOptions {
            duration_s: Some(duration_s),
            ..Default::default()
        },
    )
    .unwrap();
    let mut v = SimVehicle::new(&cfg.vehicle, &cfg.plant, scenario, &net, &map).unwrap();
    let mut gw = Gateway::new(&cfg.core(), net.clone(), map, Mode::MpcCoupled).unwrap();
    gw.set_trigger_mode(mode);
    assert_eq!(gw.sensor_set(), ["WHEEL_SPEEDS", "STEERING", "IMU"]);
    let set_ids: Vec<u32> = gw
        .sensor_set()
        .iter()
        .map(|n| net.messages[net.message_by_name(n).unwrap()].id)
        .collect();
    let steps = (duration_s / v.step_s()).round() as u64;
    let (mut rx, mut tx) = (Vec::<(Bus, CanFrame)>::new(), TxFrames::default());
    let (mut cycles, mut latest) = (Vec::new(), [0u64; 3]);
    let per_cycle = (P_US as f64 * 1e-6 / v.step_s()).round() as u64;
    for n in 0..=steps {
        let t = v.time_us();
        rx.clear();
        v.emit(&mut rx);
        for (bus, f) in &rx {
            if drop_id.is_some_and(|(id, from)| f.raw_id() == id && t >= from) {
                continue;
            }
            if let Some(k) = set_ids.iter().position(|&id| id == f.raw_id()) {
                latest[k] = t;
            }
            gw.on_frame(t, *bus, f);
        }
        let trigger = match mode {
            TriggerMode::Deadline => (n % per_cycle == 0).then_some(Trigger::Deadline),
            TriggerMode::Data => gw.due(t),
        };
        if let Some(tr) = trigger {
            let r = gw.cycle_by(tr, t, 0, &mut tx);
            assert_eq!(r.trigger, tr);
            for (bus, f) in tx.iter() {
                v.on_frame(bus, f);
            }
            cycles.push(Cycle {
                t_us: t,
                trigger: tr,
                ages_us: latest.map(|l| t - l),
                state: r.state,
            });
        }
        v.advance();
    }
    cycles
}

fn max_gap_us(c: &[Cycle]) -> u64 {
    c.windows(2).map(|w| w[1].t_us - w[0].t_us).max().unwrap()
}

#[test]
fn the_complete_sensor_set_runs_the_cycle_without_waiting() {
    let data = drive(TriggerMode::Data, None, 4.0);
    let deadline = drive(TriggerMode::Deadline, None, 4.0);
    // After the first cycle (at once, on the deadline) every cycle is data-triggered, one
    // per sensor period, and runs at the step of the frame that completed the set.
    assert_eq!(data[0].trigger, Trigger::Deadline);
    assert!(data[1..].iter().all(|c| c.trigger == Trigger::Data));
    assert!(data[2..].iter().all(|c| c.ages_us.contains(&0)));
    assert!(data[2..].windows(2).all(|w| w[1].t_us - w[0].t_us == P_US));
    assert!(data.len().abs_diff(deadline.len()) <= 1, "the same rate");
    // The simulated bus sends wheel speeds, steering and IMU at 0, 1 and 2 ms of each
    // period. On the deadline (grid at 0 ms) the cycle sees them 0, 4 and 3 ms old;
    // data-triggered it runs on the IMU frame and sees them 2, 1 and 0 ms old: every input
    // of the cycle from within the set's own 2 ms spread.
    let ages = |c: &[Cycle]| {
        let a: Vec<[u64; 3]> = c[10..].iter().map(|c| c.ages_us).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]), "a fixed phase: {a:?}");
        a[0]
    };
    assert_eq!(ages(&deadline), [0, 4000, 3000]);
    assert_eq!(ages(&data), [2000, 1000, 0]);
    assert!(data
        .iter()
        .all(|c| c.state == State::Active || c.t_us < 200_000));
}

#[test]
fn a_quiet_sensor_falls_back_to_the_deadline_and_is_detected_as_on_the_deadline() {
    let net = Network::embedded();
    let imu = net.messages[net.message_by_name("IMU").unwrap()].id;
    let quiet_from = 1_000_000;
    let data = drive(TriggerMode::Data, Some((imu, quiet_from)), 2.0);
    let deadline = drive(TriggerMode::Deadline, Some((imu, quiet_from)), 2.0);
    let after: Vec<&Cycle> = data.iter().filter(|c| c.t_us > quiet_from).collect();
    assert!(after.iter().all(|c| c.trigger == Trigger::Deadline));
    // No gap over 1.25 periods at the change to the deadline (rounded up to the offline
    // loop's 1 ms plant step), then the fixed period.
    assert!(
        max_gap_us(&data[1..]) <= P_US + P_US / 4 + 1000,
        "{}",
        max_gap_us(&data)
    );
    assert!(after[1..].windows(2).all(|w| w[1].t_us - w[0].t_us == P_US));
    // The supervisor leaves ACTIVE no later than with the deadline alone (within a period:
    // the cycles' phases differ).
    let left = |c: &[Cycle]| {
        c.iter()
            .find(|c| c.t_us > quiet_from && c.state != State::Active)
            .map(|c| c.t_us)
            .unwrap()
    };
    let (t_data, t_deadline) = (left(&data), left(&deadline));
    assert!(t_data <= t_deadline + P_US, "{t_data} vs {t_deadline}");
    assert!(
        t_data - quiet_from < 50_000,
        "detected after {} us",
        t_data - quiet_from
    );
}

#[test]
fn the_offline_loop_runs_the_configured_trigger_and_the_lane_change_still_passes() {
    let cfg = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let mut p = cfg.sim_loop();
    assert_eq!(p.trigger, TriggerMode::Deadline, "the default");
    let run = |p: &closed_loop::LoopParams| {
        let s = Scenario::build(ScenarioName::Dlc, &cfg.vehicle, Default::default()).unwrap();
        closed_loop::simulate(p, s, &net, &map, Mode::MpcCoupled).unwrap()
    };
    let deadline = run(&p);
    p.trigger = TriggerMode::Data;
    let data = run(&p);
    assert_eq!(deadline.cycles.1, 0);
    assert!(data.cycles.1 + 2 >= data.cycles.0, "{:?}", data.cycles);
    assert_eq!(
        data.rows.len(),
        deadline.rows.len(),
        "the trace keeps its 5 ms rows"
    );
    let lanes = |r: &closed_loop::RunResult| r.summary.lanes.unwrap().in_lanes();
    assert_eq!(lanes(&data), lanes(&deadline));
}

#[test]
fn offline_the_fallback_deadline_runs_at_its_own_time_as_in_the_daemon() {
    let cfg = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let run = |faults: &[&str]| {
        let s = Scenario::build(
            ScenarioName::Dlc,
            &cfg.vehicle,
            ScenarioOptions {
                duration_s: Some(2.0),
                ..Default::default()
            },
        )
        .unwrap();
        let specs: Vec<FaultSpec> = faults.iter().map(|f| f.parse().unwrap()).collect();
        let injector = FaultInjector::new(&specs, &net).unwrap().with_map(&map);
        let v = SimVehicle::new(&cfg.vehicle, &cfg.plant, s, &net, &map)
            .unwrap()
            .with_faults(injector);
        let mut gw = Gateway::new(&cfg.core(), net.clone(), map.clone(), Mode::MpcCoupled).unwrap();
        gw.set_trigger_mode(TriggerMode::Data);
        closed_loop::run(v, &mut gw)
    };
    // Every sensor on time: one data cycle per period once locked on.
    let nominal = run(&[]);
    assert_eq!(nominal.max_cycle_gap_us, P_US, "{:?}", nominal.cycles);
    // The IMU quiet from 1 s: the deadline 1.25 periods after the last data cycle runs the
    // next cycle, at 6.25 ms and not at the 7 ms plant step after it, then the fixed period.
    let quiet = run(&["stop@1"]);
    assert_eq!(quiet.max_cycle_gap_us, P_US + P_US / 4);
    assert!(quiet.cycles.1 < nominal.cycles.1, "{:?}", quiet.cycles);
}

#[test]
fn sensors_spread_over_more_than_half_a_period_are_reported_not_silent() {
    let cfg = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let run = |stagger_s: f64| {
        let s = Scenario::build(
            ScenarioName::StepSteer,
            &cfg.vehicle,
            ScenarioOptions {
                duration_s: Some(1.0),
                ..Default::default()
            },
        )
        .unwrap();
        let v = SimVehicle::new(&cfg.vehicle, &cfg.plant, s, &net, &map)
            .unwrap()
            .with_sensor_phase(0.0, stagger_s);
        let warning = v.sensor_set_spread_warning();
        let mut gw = Gateway::new(&cfg.core(), net.clone(), map.clone(), Mode::MpcCoupled).unwrap();
        gw.set_trigger_mode(TriggerMode::Data);
        (warning, closed_loop::run(v, &mut gw))
    };
    // 0, 1 and 2 ms: the set completes, nothing to report.
    let (warning, near) = run(0.001);
    assert_eq!(warning, None);
    assert_eq!(near.set_spread_wide, 0);
    assert!(near.cycles.1 + 2 >= near.cycles.0, "{:?}", near.cycles);
    // 0, 3 and 6 ms, i.e. 0, 3 and 1 ms of the period: 3 ms of spread. Known before the start,
    // and every deadline cycle after the first counted.
    let (warning, wide) = run(0.003);
    let w = warning.expect("a warning at start");
    assert!(
        w.contains("WHEEL_SPEEDS, STEERING, IMU") && w.contains("3.00 ms"),
        "{w}"
    );
    assert_eq!(wide.cycles.1, 0, "never data-triggered");
    assert!(
        wide.set_spread_wide + 2 >= wide.cycles.0,
        "{} of {:?}",
        wide.set_spread_wide,
        wide.cycles
    );
}
