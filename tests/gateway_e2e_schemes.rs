//! E2E schemes other than tvgw's own, at the gateway level: `tests/fixtures/oem_style.dbc`
//! (a production-style chassis network: split 2-bit counters and checksums, 4-bit XOR and
//! nibble-sum checksums, AUTOSAR Profile 1, a friction message without E2E, qualifier bits,
//! km/h, a unit-less yaw rate) with `oem_style.map.toml`, in the steady 20 m/s turn of
//! `tests/gateway_faults.rs`. Each fault is injected on a message of each network that
//! carries the same sensor, and must be detected in as many cycles, with the same state and
//! FAULTS bit, as on tvgw's own network; the gateway recovers once it ends.

mod gateway_support;

use std::path::Path;

use gateway_support::{Rig, Tamper};
use tvgw::can::map::{Input, SignalMap};
use tvgw::can::status;
use tvgw::config::Config;
use tvgw::safety::State;

const T_FAULT: f64 = 1.0;

fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn oem_rig(map_edit: Option<(&str, &str)>) -> Rig {
    let cfg = Config::embedded();
    let net = tvgw::config::load_dbc(Some(&fixture("oem_style.dbc"))).unwrap();
    let mut text = std::fs::read_to_string(fixture("oem_style.map.toml")).unwrap();
    if let Some((from, to)) = map_edit {
        assert!(text.contains(from), "{from}");
        text = text.replace(from, to);
    }
    let map = SignalMap::parse_for_vehicle(
        &text,
        "oem_style.map.toml",
        &net,
        cfg.vehicle.wheel_radius_m,
    )
    .unwrap();
    Rig::with_network(cfg, net, map, &[])
}

fn message(rig: &Rig, name: &str) -> usize {
    rig.net.message_by_name(name).unwrap()
}

/// What a fault did: cycles from its start to DEGRADED, the FAULTS of that cycle, cycles
/// from its end back to ACTIVE.
#[derive(Debug, PartialEq)]
struct Outcome {
    detect: usize,
    faults: u32,
    recover: usize,
}

fn run(mut rig: Rig, tamper: Tamper) -> Outcome {
    // Up to the step before the fault, so that the frames due at T_FAULT are the first ones
    // tampered with (as `sim::faults` does in tests/gateway_faults.rs).
    rig.run_until(T_FAULT - 0.0005);
    assert_eq!(rig.last().report.state, State::Active, "active before");
    assert_eq!(rig.last().report.correction_weight, 1.0);
    rig.tamper.push(tamper);
    rig.run_until(T_FAULT + 0.5);
    let detect = rig
        .cycles_until(T_FAULT, State::Degraded)
        .unwrap_or_else(|| panic!("{tamper:?}: never degraded"));
    let at = rig
        .cycles
        .iter()
        .filter(|c| c.t_s >= T_FAULT)
        .nth(detect - 1)
        .unwrap();
    let faults = at.faults;
    rig.tamper.clear();
    let end = rig.now_s();
    rig.run_until(end + 1.0);
    let recover = rig
        .cycles_until(end, State::Active)
        .unwrap_or_else(|| panic!("{tamper:?}: did not recover"));
    rig.assert_limits();
    Outcome {
        detect,
        faults,
        recover,
    }
}

fn ours() -> Rig {
    Rig::new(&[])
}

/// The same fault on tvgw's message and on the production-style message of the same
/// sensor: equal detection, state and FAULTS bit, within `bound` cycles.
fn same_as_ours(kind: fn(usize) -> Tamper, ours_msg: &str, oem_msg: &str, bit: u32, bound: usize) {
    let r = ours();
    let a = run(r, kind(message(&ours(), ours_msg)));
    let o = oem_rig(None);
    let m = message(&o, oem_msg);
    let b = run(o, kind(m));
    eprintln!("{ours_msg} {a:?} / {oem_msg} {b:?}");
    assert_ne!(a.faults & bit, 0, "{ours_msg}: {a:?}");
    assert_ne!(b.faults & bit, 0, "{oem_msg}: {b:?}");
    assert_eq!(a.detect, b.detect, "{ours_msg} vs {oem_msg}");
    assert!(b.detect <= bound, "{oem_msg}: {b:?}");
    // The fault bits agree but for UNPROTECTED (the fixture's friction message has no E2E).
    assert_eq!(a.faults, b.faults & !status::FAULT_UNPROTECTED);
    assert_eq!(a.recover, b.recover, "{ours_msg} vs {oem_msg} recovery");
}

fn corrupt(message: usize) -> Tamper {
    Tamper::Corrupt {
        message,
        from_s: T_FAULT,
    }
}

fn freeze(message: usize) -> Tamper {
    Tamper::Freeze {
        message,
        from_s: T_FAULT,
    }
}

fn jump(message: usize) -> Tamper {
    Tamper::Jump {
        message,
        from_s: T_FAULT,
    }
}

#[test]
fn the_production_style_network_runs_active_and_says_what_is_unprotected() {
    let mut rig = oem_rig(None);
    rig.run_until(1.0);
    let last = rig.last();
    assert_eq!(last.report.state, State::Active);
    assert_eq!(last.faults, status::FAULT_UNPROTECTED);
    assert_eq!(rig.gw.unprotected_messages(), ["ROAD_FRICTION"]);
    // km/h through the rolling radius, "Deg", a unit-less yaw rate scaled by the map: the
    // controller sees the same inputs as on tvgw's own network (within the DBC resolution).
    let mut mine = ours();
    mine.run_until(1.0);
    let (a, b) = (&mine.last().report.inputs, &last.report.inputs);
    for w in 0..4 {
        assert!((a.wheel_speed_radps[w] - b.wheel_speed_radps[w]).abs() < 0.05);
    }
    assert!((a.steer_wheel_rad - b.steer_wheel_rad).abs() < 0.002);
    assert!((a.yaw_rate_radps - b.yaw_rate_radps).abs() < 0.0005);
    assert!((a.ay_mps2 - b.ay_mps2).abs() < 0.02);
    assert!((a.driver_torque_nm - b.driver_torque_nm).abs() < 0.3);
    // Every input frame was accepted: no checksum or counter complaint on any scheme.
    for m in &rig.gw.counters().messages {
        assert_eq!(m.problems(), 0, "{m:?}");
        assert!(m.accepted > 0, "{m:?}");
    }
}

#[test]
fn a_corrupt_checksum_is_caught_as_fast_as_on_our_network() {
    let crc = status::FAULT_CRC;
    same_as_ours(corrupt, "WHEEL_SPEEDS", "WHL_SPD11", crc, 1); // bit count, split fields
    same_as_ours(corrupt, "IMU", "ESP12", crc, 1); // nibble sum
    same_as_ours(corrupt, "STEERING", "SAS11", crc, 1); // XOR, 4 bits
    same_as_ours(corrupt, "DRIVER_DEMAND", "EMS_DEMAND", crc, 3); // Profile 1, 10 ms
}

#[test]
fn a_frozen_counter_is_caught_as_fast_as_on_our_network() {
    let c = status::FAULT_COUNTER;
    same_as_ours(freeze, "STEERING", "SAS11", c, 2);
    same_as_ours(freeze, "IMU", "ESP12", c, 2);
    same_as_ours(freeze, "WHEEL_SPEEDS", "WHL_SPD11", c, 2); // split counter
    same_as_ours(freeze, "DRIVER_DEMAND", "EMS_DEMAND", c, 4); // Profile 1 counter 0..=14
}

#[test]
fn a_jumping_counter_is_caught_as_fast_as_on_our_network() {
    let c = status::FAULT_COUNTER;
    // Every frame jumps: the score reaches its maximum on the counter_score_max-th frame,
    // the cycle after it sees the message invalid.
    let bound = Config::embedded().safety.counter_score_max as usize + 1;
    same_as_ours(jump, "IMU", "ESP12", c, bound);
    same_as_ours(jump, "WHEEL_SPEEDS", "WHL_SPD11", c, bound);
    same_as_ours(jump, "DRIVER_DEMAND", "EMS_DEMAND", c, 2 * bound);
}

#[test]
fn a_sensor_that_reports_itself_invalid_counts_as_a_stale_input() {
    for input in [
        Input::YawRate,
        Input::LatAccel,
        Input::SteerWheelAngle,
        Input::BrakePressed,
    ] {
        let o = run(
            oem_rig(None),
            Tamper::Disown {
                input,
                from_s: T_FAULT,
            },
        );
        eprintln!("{input:?} {o:?}");
        // The next frame says so (5 ms; the 10 ms driver demand within 2 cycles); the same
        // state and bit as a message that stopped (tests/gateway_faults.rs: 2-4 cycles).
        assert!(o.detect <= 2, "{input:?}: {o:?}");
        assert_ne!(o.faults & status::FAULT_INPUT_STALE, 0, "{input:?}: {o:?}");
        assert_eq!(o.faults & (status::FAULT_CRC | status::FAULT_COUNTER), 0);
    }
    let mut rig = oem_rig(None);
    rig.tamper.push(Tamper::Disown {
        input: Input::YawRate,
        from_s: 0.5,
    });
    rig.run_until(0.6);
    assert!(rig.gw.counters().message("ESP12").unwrap().disowned > 0);
}

#[test]
fn a_counter_step_other_than_one_is_honoured_on_both_ends() {
    // SAS11 counting in steps of 3 (mod 16): the rig sends so, the gateway expects so.
    let mut rig = oem_rig(Some((
        "counter = { signal = \"MsgCount\" }",
        "counter = { signal = \"MsgCount\", step = 3 }",
    )));
    rig.run_until(1.0);
    assert_eq!(rig.last().report.state, State::Active);
    let sas = rig.gw.counters().message("SAS11").unwrap();
    assert_eq!((sas.counter_jump, sas.counter_repeat), (0, 0));
}
