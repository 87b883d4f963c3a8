//! Unit tests of the DBC compiler and codec on the embedded network and small inline DBCs.

use super::dbc::{DbcError, DecodeError, Network};
use super::signal::{ByteOrder, ValueType};

const HEADER: &str = "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: A B\n\n";

fn net(body: &str) -> Result<Network, DbcError> {
    Network::parse(&format!("{HEADER}{body}"), "test.dbc")
}

#[test]
fn embedded_network_compiles_with_every_design_message() {
    let net = Network::embedded();
    let expect: &[(&str, &[&str], u32)] = &[
        (
            "WHEEL_SPEEDS",
            &[
                "WHEEL_SPEED_FL",
                "WHEEL_SPEED_FR",
                "WHEEL_SPEED_RL",
                "WHEEL_SPEED_RR",
            ],
            5,
        ),
        ("STEERING", &["STEER_WHEEL_ANGLE", "STEER_WHEEL_RATE"], 5),
        ("IMU", &["YAW_RATE", "LAT_ACCEL", "LONG_ACCEL"], 5),
        ("DRIVER_DEMAND", &["DRIVER_TORQUE_REQ", "BRAKE_PRESSED"], 10),
        (
            "MOTOR_STATUS_FL",
            &["MOTOR_TORQUE_ACTUAL", "MOTOR_SPEED", "MOTOR_FAULT"],
            20,
        ),
        (
            "MOTOR_STATUS_RR",
            &["MOTOR_TORQUE_ACTUAL", "MOTOR_SPEED", "MOTOR_FAULT"],
            20,
        ),
        ("ROAD_FRICTION", &["FRICTION_COEFF", "FRICTION_VALID"], 100),
        ("MOTOR_TORQUE_REQ_FL", &["TORQUE_REQUEST"], 5),
        ("MOTOR_TORQUE_REQ_RR", &["TORQUE_REQUEST"], 5),
        (
            "TVGW_STATUS",
            &[
                "STATE",
                "FAULTS",
                "YAW_RATE_REF",
                "YAW_MOMENT_REQ",
                "RHO2_MAX",
                "CYCLE_TIME_US",
            ],
            5,
        ),
    ];
    for (name, signals, cycle) in expect {
        let m = &net.messages[net
            .message_by_name(name)
            .unwrap_or_else(|| panic!("{name}"))];
        assert_eq!(m.len, 8, "{name}");
        assert_eq!(m.cycle_time_ms, Some(*cycle), "{name}");
        for s in *signals {
            assert!(m.signal_index(s).is_some(), "{name}.{s}");
        }
        assert!(m.counter.is_some() && m.checksum.is_some(), "{name} E2E");
    }
    assert_eq!(net.messages.len(), 14);
    let mut lows: Vec<u32> = net.messages.iter().map(|m| m.id & 0xFF).collect();
    lows.sort_unstable();
    lows.dedup();
    assert_eq!(
        lows.len(),
        net.messages.len(),
        "identifier low bytes must differ (E2E)"
    );
    assert!(net.messages.iter().any(|m| m
        .signals
        .iter()
        .any(|s| s.byte_order == ByteOrder::Motorola)));
    assert!(net.nodes.iter().any(|n| n == "TVGW"));
    let tx: Vec<_> = net
        .messages
        .iter()
        .filter(|m| m.sender == "TVGW")
        .map(|m| m.name.as_str())
        .collect();
    assert_eq!(tx.len(), 5, "{tx:?}");
}

#[test]
fn decodes_hand_built_frames() {
    let net = Network::embedded();
    let mut out = [0.0; 8];
    // STEERING (Motorola): angle 0x1234 = 466.0 deg, rate 0xFFF6 = -1.0 deg/s.
    let m = &net.messages[net.message_by_name("STEERING").unwrap()];
    m.decode(&[0x12, 0x34, 0xFF, 0xF6, 0, 0, 0x05, 0xAA], &mut out)
        .unwrap();
    assert!(
        (out[0] - 466.0).abs() < 1e-9 && (out[1] + 1.0).abs() < 1e-9,
        "{out:?}"
    );
    assert_eq!(out[2], 5.0);
    assert_eq!(out[3], 170.0);
    // IMU (Motorola): LAT_ACCEL 12 bits = byte 2 and the high nibble of byte 3: 0x800 = -20.48;
    // LONG_ACCEL = low nibble of byte 3 and byte 4: 0x064 = 1.00.
    let m = &net.messages[net.message_by_name("IMU").unwrap()];
    m.decode(&[0x03, 0xE8, 0x80, 0x00, 0x64, 0, 0, 0], &mut out)
        .unwrap();
    assert!((out[0] - 10.0).abs() < 1e-9, "{out:?}");
    assert!(
        (out[1] + 20.48).abs() < 1e-9 && (out[2] - 1.0).abs() < 1e-9,
        "{out:?}"
    );
    // WHEEL_SPEEDS (Intel, 13-bit fields across bytes): FR = raw 0x1FFF = 327.64 rad/s.
    let m = &net.messages[net.message_by_name("WHEEL_SPEEDS").unwrap()];
    m.decode(&[0x01, 0xE0, 0xFF, 0x03, 0, 0, 0, 0], &mut out)
        .unwrap();
    assert!(
        (out[0] - 0.04).abs() < 1e-12 && (out[1] - 327.64).abs() < 1e-9,
        "{out:?}"
    );
}

#[test]
fn short_frames_and_short_outputs_are_errors() {
    let net = Network::embedded();
    let m = &net.messages[net.message_by_name("WHEEL_SPEEDS").unwrap()];
    let mut out = [0.0; 8];
    assert_eq!(
        m.decode(&[0; 7], &mut out),
        Err(DecodeError::TooShort {
            id: m.id,
            need: 8,
            got: 7
        })
    );
    assert!(matches!(
        m.decode(&[0; 8], &mut out[..3]),
        Err(DecodeError::OutputTooShort { .. })
    ));
    assert!(
        m.decode(&[0; 12], &mut out).is_ok(),
        "extra bytes are ignored"
    );
}

#[test]
fn encode_clamps_and_reports() {
    let net = Network::embedded();
    let m = &net.messages[net.message_by_name("MOTOR_TORQUE_REQ_FL").unwrap()];
    let mut data = [0u8; 8];
    let r = m.encode(&[5000.0, 0.0, 0.0], &mut data).unwrap();
    assert_eq!(r.clamped, 1);
    assert_eq!(r.first_clamped, Some(0));
    let mut out = [0.0; 3];
    m.decode(&data, &mut out).unwrap();
    assert_eq!(out[0], 3000.0);
    let r = m.encode(&[-123.44, f64::NAN, f64::NAN], &mut data).unwrap();
    assert!(r.is_clean());
    assert_eq!(r.skipped, 2);
    m.decode(&data, &mut out).unwrap();
    assert!((out[0] + 123.4).abs() < 1e-9);
    assert!(m.encode(&[0.0; 2], &mut data).is_err());
    assert!(m.encode(&[0.0; 3], &mut data[..4]).is_err());
}

const MUX: &str = r#"
BO_ 2365484286 MUXED: 8 A
 SG_ MODE M : 0|4@1+ (1,0) [0|15] "" B
 SG_ ALWAYS : 4|4@1+ (1,0) [0|15] "" B
 SG_ TEMP m0 : 8|16@1- (0.1,-40) [-100|100] "degC" B
 SG_ PRESS m1 : 8|16@1+ (0.5,0) [0|30000] "kPa" B
 SG_ BIG m2 : 8|56@1+ (1,0) [0|0] "" B
 SG_ FLT m3 : 39|32@0- (1,0) [0|0] "" B

BO_ 300 DOUBLE: 8 A
 SG_ D : 0|64@1- (2,1) [0|0] "" B

SIG_VALTYPE_ 2365484286 FLT : 1;
SIG_VALTYPE_ 300 D : 2;
VAL_ 2365484286 MODE 0 "TEMP" 1 "PRESSURE" ;
"#;

#[test]
fn multiplexed_float_and_long_signals() {
    let net = net(MUX).unwrap();
    let m = &net.messages[net.message_by_name("MUXED").unwrap()];
    assert!(m.extended);
    assert_eq!(m.id, 0x0CFE_6CFE);
    assert_eq!(net.message_index(0x0CFE_6CFE, true), Some(0));
    assert_eq!(net.message_index(0x0CFE_6CFE, false), None);
    assert_eq!(net.message_index(300, false), Some(1));
    assert_eq!(net.message_index(300, true), None);
    assert_eq!(net.message_index(5000, false), None);
    assert_eq!(m.signals[0].label(1), Some("PRESSURE"));
    assert_eq!(m.signals[5].value_type, ValueType::Float32);
    let mut out = [0.0; 6];
    // MODE 0: TEMP = raw -400 * 0.1 - 40 = -80 degC.
    let raw = (-400i16).to_le_bytes();
    m.decode(&[0x50, raw[0], raw[1], 0, 0, 0, 0, 0], &mut out)
        .unwrap();
    assert_eq!(out[0], 0.0);
    assert_eq!(out[1], 5.0);
    assert!((out[2] + 80.0).abs() < 1e-9);
    assert!(out[3].is_nan() && out[4].is_nan() && out[5].is_nan());
    // MODE 2: 56-bit unsigned.
    m.decode(&[0x02, 1, 2, 3, 4, 5, 6, 7], &mut out).unwrap();
    assert_eq!(out[4], 0x07_0605_0403_0201u64 as f64);
    assert!(out[2].is_nan());
    // MODE 3: Motorola float32 in bytes 4..8.
    let f = 1.5f32.to_be_bytes();
    m.decode(&[0x03, 0, 0, 0, f[0], f[1], f[2], f[3]], &mut out)
        .unwrap();
    assert_eq!(out[5], 1.5);
    // Encode selects by MODE and skips the others.
    let mut data = [0u8; 8];
    let r = m
        .encode(&[1.0, 2.0, 25.0, 1234.5, 9.0, 1.0], &mut data)
        .unwrap();
    assert_eq!(r.skipped, 3);
    m.decode(&data, &mut out).unwrap();
    assert_eq!((out[0], out[1], out[3]), (1.0, 2.0, 1234.5));
    let d = &net.messages[net.message_by_name("DOUBLE").unwrap()];
    let mut o = [0.0];
    d.decode(&(-2.25f64).to_le_bytes(), &mut o).unwrap();
    assert_eq!(o[0], -2.25 * 2.0 + 1.0);
}

#[test]
fn compile_errors_name_file_message_and_signal() {
    let e = net("BO_ 1 M1: 8 A\n SG_ S1 : 60|8@1+ (1,0) [0|0] \"\" B\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("test.dbc") && e.contains("M1") && e.contains("S1") && e.contains("fit"),
        "{e}"
    );
    let e = net("BO_ 1 M1: 2 A\n SG_ S1 : 7|17@0+ (1,0) [0|0] \"\" B\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("Motorola") && e.contains("S1"), "{e}");
    let e = net(
        "BO_ 1 M1: 8 A\n SG_ S1 : 0|8@1+ (1,0) [0|0] \"\" B\n SG_ S2 : 4|8@1+ (1,0) [0|0] \"\" B\n",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("S2") && e.contains("S1") && e.contains("shares"),
        "{e}"
    );
    let e = net("BO_ 1 M1: 8 A\n SG_ S1 : 0|16@1- (1,0) [0|0] \"\" B\nSIG_VALTYPE_ 1 S1 : 1;\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("float32") && e.contains("S1"), "{e}");
    let e = net("BO_ 1 M1: 8 A\n SG_ S1 m1 : 0|8@1+ (1,0) [0|0] \"\" B\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("no multiplexor"), "{e}");
    let e = net("BO_ 1 M1: 9 A\n").unwrap_err().to_string();
    assert!(e.contains("M1") && e.contains("8"), "{e}");
    let e = net("BO_ 1 M1: 8 A\nBO_ 1 M2: 8 A\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("M2") && e.contains("identifier"), "{e}");
    let e = Network::parse("BO_ x\n", "broken.dbc")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("broken.dbc") && e.contains("does not parse"),
        "{e}"
    );
}

#[test]
fn write_raw_touches_only_its_bits() {
    let net = Network::embedded();
    let m = &net.messages[net.message_by_name("IMU").unwrap()];
    let mut data = [0xFFu8; 8];
    let c = m.counter.unwrap();
    assert!(m.write_raw(&mut data, c, 0));
    assert_eq!(data, [0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xF0, 0xFF]);
    assert_eq!(m.raw(&data, c), Some(0));
    assert!(m.write_raw(&mut data, c, 9));
    assert_eq!(m.raw(&data, c), Some(9));
    assert!(!m.write_raw(&mut data[..4], c, 1));
}

const EXT_MUX: &str = r#"
BO_ 2566844926 EXT_MUX: 8 A
 SG_ MODE M : 0|4@1+ (1,0) [0|15] "" B
 SG_ SUB m1M : 4|4@1+ (1,0) [0|15] "" B
 SG_ X m2 : 8|8@1+ (1,0) [0|255] "" B
 SG_ Z m3 : 24|8@1+ (1,0) [0|0] "" B

SG_MUL_VAL_ 2566844926 SUB MODE 1-1;
SG_MUL_VAL_ 2566844926 X MODE 2-4, 6-6;
SG_MUL_VAL_ 2566844926 Z SUB 3-5;
"#;

#[test]
fn nested_multiplexing_decodes_and_encodes_each_level() {
    let net = net(EXT_MUX).unwrap();
    let m = &net.messages[0];
    let mut out = [0.0; 4];
    m.decode(&[0x41, 0, 0, 9, 0, 0, 0, 0], &mut out).unwrap();
    assert_eq!((out[0], out[1], out[3]), (1.0, 4.0, 9.0));
    assert!(out[2].is_nan());
    m.decode(&[0x21, 7, 0, 9, 0, 0, 0, 0], &mut out).unwrap();
    assert_eq!(out[1], 2.0);
    assert!(out[3].is_nan(), "SUB = 2 does not select Z");
    m.decode(&[0x46, 7, 0, 9, 0, 0, 0, 0], &mut out).unwrap();
    assert_eq!(out[2], 7.0);
    assert!(
        out[1].is_nan() && out[3].is_nan(),
        "MODE = 6 selects neither SUB nor Z"
    );
    // MODE 2 deselects SUB and with it Z, even though SUB's value would select Z.
    let mut data = [0u8; 8];
    let r = m.encode(&[2.0, 4.0, 5.0, 9.0], &mut data).unwrap();
    assert_eq!(r.skipped, 2);
    assert_eq!(data, [0x02, 5, 0, 0, 0, 0, 0, 0]);
    let r = m.encode(&[1.0, 4.0, 5.0, 9.0], &mut data).unwrap();
    assert_eq!(r.skipped, 1);
    assert_eq!(data, [0x41, 0, 0, 9, 0, 0, 0, 0]);
    assert!(m
        .encode(&[f64::NAN, 4.0, f64::NAN, f64::NAN], &mut data)
        .is_err());
}

/// A J1939 message written without the extended flag (bit 31), as hand-written DBCs and
/// opendbc's Honda files do, beside one written with it.
const UNFLAGGED: &str = "BO_ 217056256 EEC1: 8 A\n SG_ EngSpeed : 24|16@1+ (0.125,0) [0|8031.875] \"rpm\" B\n\nBO_ 2365584382 EEC2: 8 A\n SG_ Pedal : 8|8@1+ (0.4,0) [0|100] \"%\" B\n\nBO_ 1024 OTHER: 8 A\n SG_ X : 0|8@1+ (1,0) [0|255] \"\" B\n";

#[test]
fn an_identifier_over_0x7ff_without_the_extended_flag_is_never_cut_to_16_bits() {
    // The parser's tree cuts 217056256 (0x0CF00400) to 0x0400, the identifier of OTHER: read
    // so, OTHER's frames would decode as EEC1. Strictly it is an error naming the number and
    // how an extended identifier is written.
    let e = net(UNFLAGGED).unwrap_err().to_string();
    assert!(
        e.contains("message EEC1")
            && e.contains("0xCF00400 is over 0x7FF")
            && e.contains("2364539904"),
        "{e}"
    );
    // Leniently it is the 29-bit identifier it can only be, with a warning.
    let text = format!("{HEADER}{UNFLAGGED}");
    let (net, warnings) = Network::parse_lenient(&text, "j1939.dbc").unwrap();
    // The identifier read as extended; and the parser keys EEC1's statements (attributes,
    // value tables) by 0x400, OTHER's identifier: both are told.
    assert_eq!(warnings.len(), 3, "{warnings:?}");
    let told: Vec<String> = warnings.iter().map(|w| w.to_string()).collect();
    let keyed: Vec<&String> = told.iter().filter(|w| w.contains("keys it")).collect();
    assert!(
        keyed.len() == 2 && keyed[0].contains("EEC1") && keyed[0].contains("of message OTHER"),
        "{keyed:?}"
    );
    let w = told.iter().find(|w| w.contains("read as")).unwrap();
    assert!(
        w.contains("EEC1")
            && w.contains("read as the extended identifier 0xCF00400")
            && w.contains("message kept"),
        "{w}"
    );
    let eec1 = net.message_by_name("EEC1").unwrap();
    assert_eq!(
        (net.messages[eec1].id, net.messages[eec1].extended),
        (0x0CF0_0400, true)
    );
    assert_eq!(net.message_index(0x0CF0_0400, true), Some(eec1));
    assert_eq!(
        net.message_index(0x400, false),
        net.message_by_name("OTHER")
    );
    let eec2 = net.message_by_name("EEC2").unwrap();
    assert_eq!(
        (net.messages[eec2].id, net.messages[eec2].extended),
        (0x0CFF_F3FE, true)
    );
}

#[test]
fn identifiers_cut_alike_honda_s_and_those_past_29_bits() {
    // Two 29-bit identifiers the parser cuts to the 16 bits of OTHER's (0x0F00_0400,
    // 0x0CF0_0400, 0x400): each of the three kept, with a warning that the DBC's
    // per-identifier statements may be another's.
    let twins = format!(
        "{HEADER}BO_ 251659264 A1: 8 A\n SG_ X : 0|8@1+ (1,0) [0|255] \"\" B\n\n{UNFLAGGED}"
    );
    let (net, w) = Network::parse_lenient(&twins, "twins.dbc").unwrap();
    assert_eq!(net.messages.len(), 4);
    let shared: Vec<String> = w
        .iter()
        .map(|w| w.to_string())
        .filter(|w| w.contains("keys it"))
        .collect();
    assert_eq!(shared.len(), 3, "{w:?}");
    assert!(
        shared[0].contains("message A1") && shared[0].contains("of message EEC1"),
        "{shared:?}"
    );
    // Honda's LKAS_HUD_A, 13274: the extended 0x33DA.
    let honda =
        format!("{HEADER}BO_ 13274 LKAS_HUD_A: 5 A\n SG_ X : 0|8@1+ (1,0) [0|255] \"\" B\n");
    let (net, w) = Network::parse_lenient(&honda, "honda.dbc").unwrap();
    assert_eq!(
        (net.messages[0].id, net.messages[0].extended, w.len()),
        (0x33DA, true, 1)
    );
    // Past 29 bits, with or without the flag, the message is skipped, naming the number.
    for (id, says) in [("4294967295", "29 bits"), ("536870912", "is over 0x7FF")] {
        let text = format!("{HEADER}BO_ {id} BIG: 8 A\n SG_ X : 0|8@1+ (1,0) [0|255] \"\" B\n");
        let (net, w) = Network::parse_lenient(&text, "big.dbc").unwrap();
        assert!(
            net.messages.is_empty() && w.len() == 1 && w[0].skipped,
            "{w:?}"
        );
        assert!(w[0].to_string().contains(says), "{}", w[0]);
    }
}
