//! The fuzz targets' properties (`fuzz/props.rs`) under proptest, so that `cargo test` (and
//! CI) checks them on every change: DBC parse and compile, frame decode against our DBC,
//! candump line parsing, the gateway and the controller step with arbitrary,
//! non-finite inputs included. The fuzzers explore; these keep what they found fixed.

#[path = "../fuzz/props.rs"]
mod props;

use proptest::prelude::*;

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

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn gateway_with_arbitrary_frames_and_clocks(data in prop::collection::vec(any::<u8>(), 0..6000)) {
        props::gateway_run(&data);
    }
}

/// A long, mostly well-formed run: valid frames of every message, then cycles, repeated, so
/// the gateway goes ACTIVE and the controller runs before the noise arrives.
#[test]
fn gateway_long_run_reaches_active_paths() {
    let mut data = Vec::new();
    for k in 0..3000u32 {
        // op 0 (frame), message k % 14, payload, flags 0 (valid E2E, next counter), dt byte.
        data.extend_from_slice(&[
            0,
            (k % 14) as u8,
            0x10,
            0x20,
            0x30,
            0x40,
            0x00,
            0x00,
            0,
            0,
            0,
            5,
        ]);
        if k % 3 == 0 {
            data.extend_from_slice(&[7, 0x20, 0x03]);
        }
    }
    props::gateway_run(&data);
}
