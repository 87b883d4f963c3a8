//! Every fault of the safety concept, injected into the frame stream of a steady turn at
//! 20 m/s, through the same `gateway::Gateway` the daemon runs. For each: the cycles from
//! the fault's start until the state changes (detection + reaction), the state and FAULTS bit
//! reached, that no frame sent violated a guard limit or carried a non-finite value, that
//! the gateway kept cycling, and for recoverable faults the cycles back to ACTIVE after the
//! fault ends. `docs/safety.md` tabulates the figures this test asserts.

mod gateway_support;

use gateway_support::Rig;
use tvgw::can::status;
use tvgw::safety::State;

/// [s] fault start (the rig is ACTIVE with the correction fully faded in by then).
const T_FAULT: f64 = 1.0;
/// [s] duration of recoverable faults.
const DURATION: f64 = 0.5;

struct Case {
    /// `sim::faults` spec without timing.
    spec: &'static str,
    state: State,
    bit: u32,
    /// Largest number of cycles from the fault's start to `state` (the first cycle after
    /// the start counts as 1).
    max_cycles: usize,
    /// Whether the state returns to ACTIVE once the fault ends.
    recovers: bool,
}

const CASES: &[Case] = &[
    Case {
        spec: "stop:IMU",
        state: State::Degraded,
        bit: status::FAULT_INPUT_STALE,
        max_cycles: 3,
        recovers: true,
    },
    Case {
        spec: "stop:WHEEL_SPEEDS",
        state: State::Degraded,
        bit: status::FAULT_INPUT_STALE,
        max_cycles: 3,
        recovers: true,
    },
    Case {
        spec: "stop:STEERING",
        state: State::Degraded,
        bit: status::FAULT_INPUT_STALE,
        max_cycles: 3,
        recovers: true,
    },
    Case {
        spec: "stop:DRIVER_DEMAND",
        state: State::Degraded,
        bit: status::FAULT_INPUT_STALE,
        max_cycles: 5,
        recovers: true,
    },
    Case {
        spec: "crc:WHEEL_SPEEDS",
        state: State::Degraded,
        bit: status::FAULT_CRC,
        max_cycles: 1,
        recovers: true,
    },
    Case {
        spec: "crc:IMU",
        state: State::Degraded,
        bit: status::FAULT_CRC,
        max_cycles: 1,
        recovers: true,
    },
    Case {
        spec: "counter-freeze:STEERING",
        state: State::Degraded,
        bit: status::FAULT_COUNTER,
        max_cycles: 2,
        recovers: true,
    },
    Case {
        spec: "counter-freeze:IMU",
        state: State::Degraded,
        bit: status::FAULT_COUNTER,
        max_cycles: 2,
        recovers: true,
    },
    Case {
        spec: "wrong-length:IMU",
        state: State::Degraded,
        bit: status::FAULT_CRC,
        max_cycles: 1,
        recovers: true,
    },
    Case {
        spec: "wrong-length:DRIVER_DEMAND",
        state: State::Degraded,
        bit: status::FAULT_CRC,
        max_cycles: 3,
        recovers: true,
    },
    Case {
        spec: "value:IMU.YAW_RATE=250",
        state: State::Degraded,
        bit: status::FAULT_RANGE,
        max_cycles: 1,
        recovers: true,
    },
    Case {
        spec: "value:STEERING.STEER_WHEEL_ANGLE=-890",
        state: State::Degraded,
        bit: status::FAULT_RANGE,
        max_cycles: 1,
        recovers: true,
    },
    Case {
        spec: "value:IMU.YAW_RATE=-40",
        state: State::Degraded,
        bit: status::FAULT_RANGE,
        max_cycles: 2,
        recovers: true,
    },
    Case {
        spec: "scale:WHEEL_SPEEDS.WHEEL_SPEED_FL*1.5",
        state: State::Degraded,
        bit: status::FAULT_RANGE,
        max_cycles: 2,
        recovers: true,
    },
    Case {
        spec: "value:MOTOR_STATUS_RR.MOTOR_SPEED=0",
        state: State::Degraded,
        bit: status::FAULT_RANGE,
        max_cycles: 6,
        recovers: true,
    },
    Case {
        spec: "stop:MOTOR_STATUS_FL",
        state: State::Degraded,
        bit: status::FAULT_INPUT_STALE,
        max_cycles: 7,
        recovers: true,
    },
    Case {
        spec: "motor-status-stop",
        state: State::Degraded,
        bit: status::FAULT_INPUT_STALE,
        max_cycles: 7,
        recovers: true,
    },
    Case {
        spec: "spoof:MOTOR_TORQUE_REQ_FL",
        state: State::Fault,
        bit: status::FAULT_TX_SPOOF,
        max_cycles: 1,
        recovers: false,
    },
    Case {
        spec: "motor-fault:MOTOR_STATUS_RL",
        state: State::Fault,
        bit: status::FAULT_MOTOR,
        max_cycles: 1,
        recovers: false,
    },
];

/// (detection cycles, recovery cycles after the fault ends) of one case.
fn run_case(c: &Case) -> (usize, Option<usize>) {
    let spec = format!("{}@{T_FAULT}+{DURATION}", c.spec);
    let mut rig = Rig::new(&[spec.as_str()]);
    rig.run_until(T_FAULT);
    assert_eq!(
        rig.last().report.state,
        State::Active,
        "{}: active before",
        c.spec
    );
    assert_eq!(rig.last().report.correction_weight, 1.0);
    rig.run_until(T_FAULT + DURATION + 1.0);

    let n = rig
        .cycles_until(T_FAULT, c.state)
        .unwrap_or_else(|| panic!("{}: never reached {:?}", c.spec, c.state));
    assert!(
        n <= c.max_cycles,
        "{}: {:?} after {n} cycles, bound {}",
        c.spec,
        c.state,
        c.max_cycles
    );
    let at = &rig
        .cycles
        .iter()
        .filter(|x| x.t_s >= T_FAULT)
        .nth(n - 1)
        .unwrap();
    assert_ne!(
        at.faults & c.bit,
        0,
        "{}: FAULTS {:#x} lacks {:#x}",
        c.spec,
        at.faults,
        c.bit
    );
    // Reaction in the same cycle: the correction has started to fade.
    assert!(at.report.correction_weight < 1.0, "{}", c.spec);

    // No frame beyond a limit or non-finite (checked per frame by the rig), and the
    // gateway kept cycling every 5 ms.
    rig.assert_limits();
    let expected = ((T_FAULT + DURATION + 1.0) / 0.005).round() as usize;
    assert_eq!(rig.cycles.len(), expected, "{}: every cycle ran", c.spec);

    // In FAULT the requests ramp to zero at the guard's rate; in DEGRADED they settle on
    // the driver's even split, or on zero when the driver's demand itself is lost.
    let last = rig.last();
    if c.state == State::Fault {
        assert_eq!(last.report.state, State::Fault, "{}: latched", c.spec);
        assert!(
            last.torque_nm.iter().all(|t| t.abs() < 0.051),
            "{}: {:?}",
            c.spec,
            last.torque_nm
        );
        assert_ne!(last.faults & c.bit, 0, "{}: still reported", c.spec);
    }
    let even = if c.spec.contains("DRIVER_DEMAND") {
        0.0
    } else {
        rig.truth.driver_nm / 4.0
    };
    let before_end = rig
        .cycles
        .iter()
        .rev()
        .find(|x| x.t_s < T_FAULT + DURATION)
        .unwrap();
    if c.state == State::Degraded {
        assert_eq!(
            before_end.report.state,
            State::Degraded,
            "{}: held while active",
            c.spec
        );
        assert_eq!(
            before_end.report.correction_weight, 0.0,
            "{}: faded out",
            c.spec
        );
        for t in before_end.torque_nm {
            assert!((t - even).abs() < 0.51, "{}: even split, got {t}", c.spec);
        }
    }
    let recovery = if c.recovers {
        let r = rig
            .cycles_until(T_FAULT + DURATION, State::Active)
            .unwrap_or_else(|| panic!("{}: did not recover", c.spec));
        Some(r)
    } else {
        None
    };
    (n, recovery)
}

#[test]
fn every_fault_is_detected_in_bounded_time_and_handled_safely() {
    let mut table = String::new();
    for c in CASES {
        let (n, rec) = run_case(c);
        let rec = rec.map_or("latched".to_string(), |r| format!("{r} cycles"));
        table.push_str(&format!(
            "| `{}` | {n} | {} | {rec} |\n",
            c.spec,
            c.state.name()
        ));
    }
    eprintln!("{table}");
}

#[test]
fn recovery_needs_good_frames_then_good_cycles() {
    // After a CRC fault on the 5 ms wheel speeds ends: recovery_frames good frames (25 ms)
    // make the message valid, then recovery_cycles good cycles (100 ms) return to ACTIVE.
    let c = &CASES[4];
    assert_eq!(c.spec, "crc:WHEEL_SPEEDS");
    let (_, rec) = run_case(c);
    let rec = rec.unwrap();
    let cfg = tvgw::config::Config::embedded().safety;
    let frames_cycles = (cfg.recovery_frames as usize * 5).div_ceil(5);
    let need = frames_cycles + cfg.recovery_cycles as usize;
    assert!(
        (need - 1..=need + 2).contains(&rec),
        "recovered after {rec}, expected about {need}"
    );
}

#[test]
fn one_lost_frame_is_tolerated() {
    // Drop one IMU frame (5 ms) every 100 ms: the counter jumps, the score decays.
    let specs: Vec<String> = (0..10)
        .map(|k| format!("stop:IMU@{:.4}+0.003", 0.999 + 0.1 * f64::from(k)))
        .collect();
    let specs: Vec<&str> = specs.iter().map(String::as_str).collect();
    let mut rig = Rig::new(&specs);
    rig.run_until(2.2);
    assert!(
        rig.cycles
            .iter()
            .filter(|c| c.t_s > 0.5)
            .all(|c| c.report.state == State::Active),
        "a lost frame now and then never degrades"
    );
    let imu = rig.gw.counters().message("IMU").unwrap();
    assert_eq!(imu.counter_jump, 10);
    assert_eq!(imu.stale, 0);
}

#[test]
fn flood_of_unrelated_ids_is_counted_and_ignored() {
    let mut rig = Rig::new(&["flood:3000@1"]);
    rig.run_until(2.0);
    assert!(rig
        .cycles
        .iter()
        .filter(|c| c.t_s > 0.5)
        .all(|c| c.report.state == State::Active));
    let n = rig.gw.counters().unknown_id;
    assert!((2900..=3100).contains(&n), "{n} flood frames counted");
    rig.assert_limits();
}

#[test]
fn repeated_crc_errors_do_not_let_corrupt_data_through() {
    // A corrupt frame changes nothing: the stored yaw rate stays that of the last good frame.
    let mut rig = Rig::new(&["crc:IMU@1", "value:IMU.YAW_RATE=90@1"]);
    rig.run_until(1.2);
    let good = rig.truth.yaw_radps;
    for c in rig.cycles.iter().filter(|c| c.t_s > 1.0) {
        assert!((c.report.inputs.yaw_rate_radps - good).abs() < 1e-3);
    }
    let imu = rig.gw.counters().message("IMU").unwrap();
    assert!(imu.checksum >= 39, "{imu:?}");
}

#[test]
fn spoofed_torque_never_reaches_our_frames() {
    let mut rig = Rig::new(&["spoof:MOTOR_TORQUE_REQ_FL@1"]);
    rig.run_until(1.5);
    // Our own requests ramp down from where they were, never toward the spoofer's 1000 Nm.
    let before = rig
        .cycles
        .iter()
        .rev()
        .find(|c| c.t_s < 1.0)
        .unwrap()
        .torque_nm[0];
    for c in rig.cycles.iter().filter(|c| c.t_s >= 1.0) {
        assert!(
            c.torque_nm[0].abs() <= before.abs() + 0.1,
            "{:?}",
            c.torque_nm
        );
    }
    assert!(rig.gw.counters().tx_conflict >= 99);
}

/// Range findings are judged per message, though the four motor status messages are one
/// sensor group: while one motor's frames are refused, another motor's torque report out of
/// range is still found (`FAULTS.RANGE` beside the refusal's `CRC`) and counted against its
/// own message only; and the refused motor's own last value, out of range, gives no finding
/// (it is old, and the refusal is reported already).
#[test]
fn a_refused_motor_frame_hides_no_other_motors_range_finding() {
    let mut rig = Rig::new(&[
        "crc:MOTOR_STATUS_FL@1+0.5",
        "value:MOTOR_STATUS_FR.MOTOR_TORQUE_ACTUAL=2000@1+0.5",
        "value:MOTOR_STATUS_RL.MOTOR_TORQUE_ACTUAL=2000@2+0.1",
        "crc:MOTOR_STATUS_RL@2.1+0.3",
    ]);
    rig.run_until(1.0);
    assert_eq!(rig.last().faults, 0, "nothing found before the faults");
    rig.run_until(3.0);
    let span = |from: f64, to: f64| {
        rig.cycles
            .iter()
            .filter(move |c| c.t_s > from && c.t_s < to)
    };
    // Both frames of the first period after 1.0 s have arrived by 1.025 s.
    let both = status::FAULT_CRC | status::FAULT_RANGE;
    for c in span(1.025, 1.5) {
        assert_eq!(c.faults & both, both, "t {}: FAULTS {:#x}", c.t_s, c.faults);
        assert_eq!(c.report.state, State::Degraded, "t {}", c.t_s);
        assert!(c.report.inputs.motor_torque_nm[1] > 1500.0);
    }
    let counters = rig.gw.counters();
    let count = |m: &str| counters.message(m).unwrap().range;
    let cycles = span(1.025, 1.5).count() as u64;
    assert!(
        count("MOTOR_STATUS_FR") >= cycles,
        "{}",
        count("MOTOR_STATUS_FR")
    );
    for m in ["MOTOR_STATUS_FL", "MOTOR_STATUS_RR", "WHEEL_SPEEDS", "IMU"] {
        assert_eq!(count(m), 0, "{m}: no value of its own out of range");
    }
    // RL's torque out of range until 2.1 s, then its frames refused: its stored value stays
    // out of range, and only the refusal is reported.
    for c in span(2.025, 2.1) {
        assert_ne!(c.faults & status::FAULT_RANGE, 0, "t {}", c.t_s);
    }
    for c in span(2.125, 2.4) {
        assert_eq!(
            c.faults & both,
            status::FAULT_CRC,
            "t {}: FAULTS {:#x}",
            c.t_s,
            c.faults
        );
        assert!(c.report.inputs.motor_torque_nm[2] > 1500.0, "t {}", c.t_s);
    }
    rig.assert_limits();
}

/// A wheel-speed sensor that jumps to 1.5x is found by the spread check within 2 cycles; a
/// control cycle that then comes 25 ms after the one before (four cycles missed) must not
/// forget it. Each step of the wheel
/// speeds is judged over its own cycle's time: judged over the late cycle's, the 5 ms jump
/// read as physical, the motors "confirmed" the jumped wheel (its motor's speed still inside
/// the wheel's recent band), and the spread was waived with the sensor still wrong
/// (`plausibility::WheelHistory::steps_within`; found by the gateway fuzz property).
#[test]
fn a_wheel_speed_jump_stays_found_across_a_late_cycle() {
    let mut rig = Rig::new(&["scale:WHEEL_SPEEDS.WHEEL_SPEED_FL*1.5@1.0"]);
    let late_from = (T_FAULT * 1e6) as u64 + 3 * gateway_support::CYCLE_US;
    rig.no_cycles = Some((late_from, late_from + 22_000));
    rig.run_until(T_FAULT + 0.1);
    let after: Vec<_> = rig.cycles.iter().filter(|c| c.t_s > T_FAULT).collect();
    let found = after
        .iter()
        .position(|c| c.faults & status::FAULT_RANGE != 0)
        .expect("found");
    assert!(found < 2, "found in cycle {}", found + 1);
    let gap = after
        .windows(2)
        .map(|w| w[1].t_s - w[0].t_s)
        .fold(0.0f64, f64::max);
    assert!(gap > 0.0249, "a cycle came {gap} s after the one before");
    for c in &after[found..] {
        assert_ne!(c.report.state, State::Active, "at {} s", c.t_s);
        assert_ne!(
            c.faults & status::FAULT_RANGE,
            0,
            "at {} s: {:#x}",
            c.t_s,
            c.faults
        );
    }
}
