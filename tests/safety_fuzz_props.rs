//! The fuzz targets' properties (`fuzz/props.rs`) under proptest, so that `cargo test` (and
//! CI) checks them on every change: DBC parse and compile, frame decode against our DBC,
//! candump line parsing, the gateway and the controller step with arbitrary,
//! non-finite inputs included. The fuzzers explore; these keep what they found fixed.

#[path = "../fuzz/props.rs"]
mod props;

use proptest::prelude::*;
use tvgw::safety::State;

/// The embedded DBC and the codec's fixtures, the seeds of the DBC mutations.
fn dbc_seeds() -> Vec<String> {
    let mut v = vec![tvgw::can::dbc::EMBEDDED_DBC.to_string()];
    for f in ["float", "long", "motorola_signed", "multiplexed"] {
        let p = format!("{}/tests/fixtures/{f}.dbc", env!("CARGO_MANIFEST_DIR"));
        if let Ok(t) = std::fs::read_to_string(p) {
            v.push(t);
        }
    }
    v
}

#[derive(Clone, Debug)]
enum Edit {
    Delete(usize, usize),
    Flip(usize, u8),
    DuplicateLine(usize),
    Insert(usize, &'static str),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), 1usize..40).prop_map(|(a, n)| Edit::Delete(a, n)),
        (any::<usize>(), any::<u8>()).prop_map(|(a, b)| Edit::Flip(a, b)),
        any::<usize>().prop_map(Edit::DuplicateLine),
        (
            any::<usize>(),
            prop::sample::select(vec![
                " ",
                "\n",
                "|",
                "@",
                "-",
                "+",
                "(",
                ")",
                "[",
                "]",
                "0",
                "99999999999",
                "-1",
                "BO_ 1 X: 9 N\n",
                " SG_ S : 60|8@1+ (1,0) [0|0] \"\" N\n",
                ";",
                "\"",
                "SG_MUL_VAL_",
                " m1 ",
                " M ",
                "1e308",
                "nan",
                "VAL_ 176 ",
                "BA_ \"GenMsgCycleTime\" BO_ 176 0;\n",
            ])
        )
            .prop_map(|(a, s)| Edit::Insert(a, s)),
    ]
}

fn apply(text: &str, edits: &[Edit]) -> Vec<u8> {
    let mut b = text.as_bytes().to_vec();
    for e in edits {
        let n = b.len().max(1);
        match *e {
            Edit::Delete(a, k) => {
                let a = a % n;
                let e = (a + k).min(b.len());
                if a < e {
                    b.drain(a..e);
                }
            }
            Edit::Flip(a, x) => {
                if !b.is_empty() {
                    let i = a % b.len();
                    b[i] ^= x;
                }
            }
            Edit::DuplicateLine(a) => {
                let lines: Vec<&[u8]> = b.split(|&c| c == b'\n').collect();
                let l = lines[a % lines.len()].to_vec();
                let at = a % n;
                let mut ins = l;
                ins.push(b'\n');
                b.splice(at.min(b.len())..at.min(b.len()), ins);
            }
            Edit::Insert(a, s) => {
                let at = (a % n).min(b.len());
                b.splice(at..at, s.bytes());
            }
        }
    }
    b
}

fn candump_line() -> impl Strategy<Value = String> {
    let ts = prop_oneof![
        (0u64..2_000_000_000, 0u32..1_000_000).prop_map(|(s, us)| format!("({s}.{us:06})")),
        "\\([0-9.]{0,20}\\)".prop_map(|s| s),
        Just("(1.5)".to_string()),
        Just("(-1.000000)".to_string()),
    ];
    let iface = prop_oneof![Just("vcan0".to_string()), "[a-z0-9]{0,6}".prop_map(|s| s)];
    let id = prop_oneof![
        (0u32..0x800).prop_map(|i| format!("{i:03X}")),
        (0u32..0x2000_0000).prop_map(|i| format!("{i:08X}")),
        (0u32..0x2000_0000).prop_map(|i| format!("{:08X}", i | 0x2000_0000)),
        "[0-9A-Fa-fx]{0,10}".prop_map(|s| s),
    ];
    let data = prop_oneof![
        prop::collection::vec(any::<u8>(), 0..10)
            .prop_map(|v| v.iter().map(|b| format!("{b:02X}")).collect::<String>()),
        "R[0-9]?".prop_map(|s| s),
        "[0-9A-Fa-f.#]{0,20}".prop_map(|s| s),
    ];
    (ts, iface, id, data, "[ \t]{0,2}[a-z]{0,3}")
        .prop_map(|(t, i, id, d, tail)| format!("{t} {i} {id}#{d}{tail}"))
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn dbc_parse_of_mutated_dbcs(seed in 0usize..5, edits in prop::collection::vec(edit(), 0..6)) {
        let seeds = dbc_seeds();
        let text = &seeds[seed % seeds.len()];
        props::dbc_parse(&apply(text, &edits));
    }

    #[test]
    fn dbc_parse_of_bytes(data in prop::collection::vec(any::<u8>(), 0..512)) {
        props::dbc_parse(&data);
    }

    #[test]
    fn frame_decode_against_our_dbc(data in prop::collection::vec(any::<u8>(), 0..1024)) {
        props::frame_decode(&data);
    }

    #[test]
    fn candump_lines_round_trip(lines in prop::collection::vec(candump_line(), 0..30)) {
        props::candump_lines(lines.join("\n").as_bytes());
    }

    #[test]
    fn candump_bytes(data in prop::collection::vec(any::<u8>(), 0..1024)) {
        props::candump_lines(&data);
    }

    #[test]
    fn controller_step_with_arbitrary_inputs(data in prop::collection::vec(any::<u8>(), 0..2048)) {
        props::controller_step(&data);
    }
}

/// A quiet network in every mode: ACTIVE with empty FAULTS in every cycle, each of them one
/// the oracle required.
#[test]
fn gateway_quiet_network_stays_active_in_every_mode() {
    for mode in 0..props::MODES.len() as u8 {
        let mut data = vec![mode];
        data.extend(std::iter::repeat([0u8, 125]).take(200).flatten());
        let s = props::gateway_active(&data);
        assert_eq!(
            s.cycles,
            props::MAX_CYCLES,
            "{:?}",
            props::MODES[usize::from(mode)]
        );
        assert_eq!((s.active, s.must_be_active), (s.cycles, s.cycles), "{s:?}");
    }
}

/// One fault op (its bytes after the op byte) after 5 quiet cycles, then quiet cycles.
fn one_fault(mode: u8, op: u8, args: &[u8]) -> Vec<u8> {
    let mut data = vec![mode];
    data.extend(std::iter::repeat([0u8, 125]).take(5).flatten());
    data.extend_from_slice(&[op, 125]);
    data.extend_from_slice(args);
    data.extend(std::iter::repeat([0u8, 125]).take(200).flatten());
    data
}

/// Each fault the property injects, alone, in the default mode: detected when the safety
/// concept says it must be (and with its own FAULTS bit: the oracle checks that in the first
/// cycle of a fault after a quiet window), tolerated when it says so, ACTIVE again within
/// the recovery window (latching faults: FAULT to the end).
#[test]
fn gateway_each_injected_fault_alone() {
    // (op, args, detected, latched)
    let cases: &[(&str, u8, &[u8], bool, bool)] = &[
        ("corrupt WHEEL_SPEEDS", 6, &[0, 3, 0x10], true, false),
        ("corrupt MOTOR_STATUS", 6, &[5, 0, 0x01], true, false),
        ("short IMU", 7, &[2], true, false),
        ("long DRIVER_DEMAND", 7, &[0x83], true, false),
        ("replay STEERING", 8, &[1], true, false),
        ("lose one IMU frame", 9, &[2, 0], false, false),
        ("lose three IMU frames", 9, &[2, 2], true, false),
        ("yaw rate out of range", 10, &[0, 3], true, false),
        ("steering out of range", 10, &[1, 3], true, false),
        ("wheel speed out of range", 10, &[0x20, 3], true, false),
        ("a_x out of range", 10, &[3, 3], true, false),
        ("driver torque out of range", 10, &[4, 3], true, false),
        ("motor torque report out of range", 10, &[5, 7], true, false),
        ("one wheel implausible", 10, &[0x1A, 3], true, false),
        ("one motor speed implausible", 10, &[0x25, 7], true, false),
        ("yaw rate implausible", 10, &[8, 3], true, false),
        ("friction out of range", 10, &[9, 7], false, false),
        ("brake", 11, &[3], true, false),
        ("unknown identifier", 12, &[0], false, false),
        ("remote frame", 12, &[1], false, false),
        ("error frame", 12, &[2], false, false),
        ("bus silent 3 ms", 13, &[2], false, false),
        ("bus silent 30 ms", 13, &[29], true, false),
        ("everything paused 30 ms", 13, &[0x80 | 29], false, false),
        ("clock back 5 ms", 14, &[0x80 | 50], false, false),
        ("missed deadline", 14, &[10], false, false),
        ("our torque request from another node", 15, &[0], true, true),
        (
            "our status from another node, corrupt",
            15,
            &[12],
            true,
            true,
        ),
        ("inverter fault", 15, &[130], true, true),
    ];
    for &(name, op, args, detected, latched) in cases {
        eprintln!("{name}");
        let s = props::gateway_active(&one_fault(0, op, args));
        assert_eq!(s.cycles, props::MAX_CYCLES, "{name}");
        assert_eq!(s.must_detect > 0, detected, "{name}: {s:?}");
        if latched {
            // FAULT from the cycle the frame arrived before, to the end.
            assert_eq!((s.active, s.last_state), (5, State::Fault), "{name}: {s:?}");
        } else {
            // ACTIVE again, and required to be, within the longest recovery window (47
            // cycles for the 20 ms motor status) after the fault's end (at most 8 cycles
            // after its onset in 6).
            assert_eq!(s.last_state, State::Active, "{name}: {s:?}");
            assert!(s.must_be_active >= s.cycles - 14 - 47, "{name}: {s:?}");
        }
    }
}

/// Bytes for `cycles` periods in which each period injects a fault with probability
/// `p_fault` (the fault and its arguments from `rng`), the rest drift and jitter only.
fn gateway_input(mode: u8, cycles: usize, p_fault: f64, rng: &mut impl FnMut() -> u64) -> Vec<u8> {
    let mut data = vec![mode];
    for _ in 0..cycles {
        let drift = (rng() % 16) as u8;
        let jitter = (rng() % 256) as u8;
        let fault = if (rng() % 10_000) as f64 / 10_000.0 < p_fault {
            6 + (rng() % 10) as u8
        } else {
            0
        };
        data.extend_from_slice(&[drift << 4 | fault, jitter]);
        let args = match fault {
            6 => 3,
            9 | 10 => 2,
            7 | 8 | 11..=15 => 1,
            _ => 0,
        };
        data.extend((0..args).map(|_| (rng() % 256) as u8));
    }
    data
}

fn xorshift(seed: u64) -> impl FnMut() -> u64 {
    let mut x = seed.max(1);
    move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    }
}

/// Many runs in every mode with a fault in one period of 60 on average: the oracle holds in
/// every cycle, and over all runs the gateway is ACTIVE in most cycles and the oracle
/// required ACTIVE in many (a property that never sees ACTIVE checks nothing).
#[test]
fn gateway_share_of_active_cycles_with_sparse_faults() {
    for (k, mode) in props::MODES.iter().enumerate() {
        let mut rng = xorshift(0x9E37_79B9 + k as u64);
        let mut total = props::ActiveStats::default();
        for _ in 0..24 {
            let s = props::gateway_active(&gateway_input(k as u8, 160, 1.0 / 60.0, &mut rng));
            total.cycles += s.cycles;
            total.active += s.active;
            total.must_be_active += s.must_be_active;
            total.must_detect += s.must_detect;
            total.faults += s.faults;
        }
        let share = |n: u32| f64::from(n) / f64::from(total.cycles);
        eprintln!(
            "{mode:?}: {total:?}, ACTIVE {:.2}, required {:.2}",
            share(total.active),
            share(total.must_be_active)
        );
        assert!(total.faults >= 40, "{mode:?}: {total:?}");
        assert!(total.must_detect >= 20, "{mode:?}: {total:?}");
        assert!(share(total.active) >= 0.6, "{mode:?}: {total:?}");
        assert!(share(total.must_be_active) >= 0.3, "{mode:?}: {total:?}");
    }
}

/// Found by `gateway_with_frequent_faults`: a CHECKSUM refused on one motor-status message in
/// the cycle where another motor reports a torque out of range. The four motor messages are one
/// sensor group, and a finding on a group whose messages are invalid this cycle is not
/// reported (FAULTS says CRC, not CRC and RANGE); the oracle judged per message.
#[test]
fn a_refused_motor_frame_hides_another_motors_range_finding_in_that_cycle() {
    let mut rng = xorshift(6_286_972_802_271_637_914);
    props::gateway_active(&gateway_input(0, 160, 0.1, &mut rng));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Any bytes, as the fuzzer gives them: faults as dense as the bytes make them.
    #[test]
    fn gateway_with_arbitrary_bytes(data in prop::collection::vec(any::<u8>(), 0..800)) {
        props::gateway_active(&data);
    }

    /// A fault in one period of 10 on average, in a chosen mode.
    #[test]
    fn gateway_with_frequent_faults(mode in 0u8..4, seed in any::<u64>()) {
        let mut rng = xorshift(seed);
        props::gateway_active(&gateway_input(mode, 160, 0.1, &mut rng));
    }
}
