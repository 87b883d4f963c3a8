//! Tests of the signal map: bindings, units, qualifiers, E2E declarations, and that every
//! error names the file, the key and what is wrong.

use super::*;

#[test]
fn embedded_map_binds_everything() {
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    for &i in Input::ALL {
        assert!(map.input(i).is_some(), "{}", i.name());
    }
    let b = map.input(Input::SteerWheelAngle).unwrap();
    assert_eq!(net.messages[b.message].name, "STEERING");
    assert!((b.to_si(180.0) - std::f64::consts::PI).abs() < 1e-12);
    let y = map.input(Input::YawRate).unwrap();
    assert!((y.scale - std::f64::consts::PI / 180.0).abs() < 1e-15);
    let t = map.output(Output::TorqueRequestRr);
    assert_eq!(net.messages[t.message].name, "MOTOR_TORQUE_REQ_RR");
    assert_eq!(t.scale, 1.0);
    let r = map.output(Output::StatusYawRateRef);
    assert!((r.from_si(1.0) - 57.29577951308232).abs() < 1e-9);
}

#[test]
fn errors_name_file_key_message_and_signal() {
    let net = Network::embedded();
    let good = EMBEDDED_MAP;
    let bad = good.replace("signal = \"WHEEL_SPEED_RL\"", "signal = \"WHEEL_SPEED_XX\"");
    let e = SignalMap::parse(&bad, "my.map.toml", &net)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("my.map.toml") && e.contains("wheel_speed_rl") && e.contains("WHEEL_SPEEDS"),
        "{e}"
    );
    assert!(e.contains("WHEEL_SPEED_XX"), "{e}");
    let bad = good.replace("message = \"IMU\"", "message = \"IMU2\"");
    let e = SignalMap::parse(&bad, "m.toml", &net)
        .unwrap_err()
        .to_string();
    assert!(e.contains("IMU2") && e.contains("m.toml"), "{e}");
    let bad = format!("{good}\n[inputs.bogus]\nmessage = \"IMU\"\nsignal = \"YAW_RATE\"\n");
    assert!(SignalMap::parse(&bad, "m.toml", &net).is_err());
}

#[test]
fn missing_required_and_unit_mismatch() {
    let net = Network::embedded();
    let e = SignalMap::parse("[inputs]\n", "m.toml", &net).unwrap_err();
    assert!(e.to_string().contains("missing"), "{e}");
    // A torque bound to an angle signal without a scale: the unit does not fit.
    let bad = EMBEDDED_MAP.replace(
        "driver_torque = { message = \"DRIVER_DEMAND\", signal = \"DRIVER_TORQUE_REQ\" }",
        "driver_torque = { message = \"STEERING\", signal = \"STEER_WHEEL_ANGLE\" }",
    );
    assert_ne!(bad, EMBEDDED_MAP);
    let e = SignalMap::parse(&bad, "m.toml", &net)
        .unwrap_err()
        .to_string();
    assert!(e.contains("deg") && e.contains("driver_torque"), "{e}");
}

const OEM_DBC: &str = include_str!("../../tests/fixtures/oem_style.dbc");
const OEM_MAP: &str = include_str!("../../tests/fixtures/oem_style.map.toml");
const RADIUS: f64 = 0.35;

fn oem() -> Network {
    Network::parse(OEM_DBC, "oem_style.dbc").unwrap()
}

fn oem_map(text: &str) -> Result<SignalMap, MapError> {
    SignalMap::parse_for_vehicle(text, "oem.map.toml", &oem(), RADIUS)
}

#[test]
fn a_production_style_network_binds_with_its_units_qualifiers_and_schemes() {
    let net = oem();
    let map = oem_map(OEM_MAP).unwrap();
    // km/h through the rolling radius: 36 km/h = 10 m/s = 10 / 0.35 rad/s.
    let w = map.input(Input::WheelSpeedRr).unwrap();
    assert!((w.to_si(36.0) - 10.0 / RADIUS).abs() < 1e-12);
    // "Deg" is an angle.
    let a = map.input(Input::SteerWheelAngle).unwrap();
    assert!((a.to_si(180.0) - std::f64::consts::PI).abs() < 1e-12);
    // Qualifiers on the IMU values and the steering.
    let q = map.qualifier(Input::YawRate).unwrap();
    let esp = &net.messages[map.input(Input::YawRate).unwrap().message];
    let mut v = vec![0.0; esp.signals.len()];
    assert!(q.is_valid(esp, &v));
    v[esp.signal_index("YAW_RATE_DIAG").unwrap()] = 1.0;
    assert!(!q.is_valid(esp, &v));
    let sas = &net.messages[a.message];
    let valid: Vec<(usize, f64)> = map
        .qualifier(Input::SteerWheelAngle)
        .unwrap()
        .valid_values(sas)
        .collect();
    assert_eq!(valid, [(sas.signal_index("SAS_Stat").unwrap(), 7.0)]);
    // Schemes: declared, tvgw's own by default, and none.
    let scheme = |name: &str| map.e2e(net.message_by_name(name).unwrap()).copied();
    let whl = scheme("WHL_SPD11").unwrap();
    assert_eq!(whl.counter.unwrap().modulus, 16);
    assert_eq!(whl.counter.unwrap().fields.width(), 4);
    assert!(matches!(
        whl.checksum.unwrap().algorithm,
        crate::can::e2e::Algorithm::BitCountXor { constant: 9 }
    ));
    let ems = scheme("EMS_DEMAND").unwrap();
    assert_eq!(ems.counter.unwrap().modulus, 15, "Profile 1 counts 0..=14");
    let motor = net.message_by_name("MOTOR_STATUS_FL").unwrap();
    assert_eq!(
        map.e2e(motor),
        Some(&Scheme::tvgw(&net.messages[motor]).unwrap())
    );
    assert_eq!(scheme("ROAD_FRICTION"), Some(Scheme::NONE));
}

#[test]
fn linear_wheel_speeds_need_the_rolling_radius() {
    let e = SignalMap::parse(OEM_MAP, "oem.map.toml", &oem())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("oem.map.toml")
            && e.contains("wheel_speed_fl")
            && e.contains("km/h")
            && e.contains("rolling radius"),
        "{e}"
    );
}

/// `(replace this, with this, in the error: the key, what is wrong)`: each bad map names
/// the file, the key and the fault.
const BAD: &[(&str, &str, &str, &str)] = &[
    (
        "signal = \"YAW_RATE\", scale = 0.017453292519943295,",
        "signal = \"YAW_RATE\",",
        "yaw_rate",
        "DBC unit is empty: give `scale`",
    ),
    (
        "algorithm = \"xor\"",
        "algorithm = \"crc32\"",
        "SAS11.checksum.algorithm",
        "\"crc32\" is not one of tvgw, e2e-profile1",
    ),
    (
        "signals = [\"WHL_SPD_AliveCounter_LSB\", \"WHL_SPD_AliveCounter_MSB\"]",
        "signals = [\"WHL_SPD_AliveCounter_LSB\", \"WHL_SPD_AliveCounter_XSB\"]",
        "WHL_SPD11.counter",
        "has no signal WHL_SPD_AliveCounter_XSB",
    ),
    (
        "algorithm = \"bit-count-xor\", constant = 9",
        "algorithm = \"tvgw\"",
        "WHL_SPD11.checksum",
        "8 bits on whole bytes",
    ),
    (
        "data_id_mode = \"nibble\"",
        "data_id_mode = \"high\"",
        "EMS_DEMAND.checksum.data_id_mode",
        "\"high\"",
    ),
    (
        "data_id = 0x1C0, ",
        "",
        "EMS_DEMAND.checksum",
        "needs `data_id`",
    ),
    (
        "algorithm = \"nibble-sum\" }",
        "algorithm = \"nibble-sum\", data_id = 3 }",
        "ESP12.checksum.data_id",
        "not used by algorithm \"nibble-sum\"",
    ),
    (
        "algorithm = \"nibble-sum\" }",
        "algorithm = \"nibble-sum\", include_length = true }",
        "ESP12.checksum.include_length",
        "not used by algorithm \"nibble-sum\"",
    ),
    (
        "algorithm = \"xor\"",
        "algorithm = \"xor\", include_id = true",
        "SAS11.checksum.include_id",
        "not used by algorithm \"xor\"",
    ),
    (
        "algorithm = \"xor\"",
        "algorithm = \"xor\", xor_out = 0x63",
        "SAS11.checksum.xor_out",
        "not used by algorithm \"xor\"",
    ),
    (
        "algorithm = \"xor\"",
        "algorithm = \"crc16-ccitt\", xor_out = 0x10000",
        "SAS11.checksum.xor_out",
        "65536 is over 65535",
    ),
    (
        "algorithm = \"nibble-sum\" }",
        "algorithm = \"nibble-sum\", constant = 256 }",
        "ESP12.checksum.constant",
        "256 is over 255",
    ),
    (
        "counter = { signal = \"ESP12_AliveCounter\" }",
        "counter = { signal = \"ESP12_AliveCounter\", step = 16 }",
        "ESP12.counter.step",
        "16: must be 1 to 15",
    ),
    (
        "counter = { signal = \"MsgCount\" }",
        "counter = { signal = \"MsgCount\", order = \"big\" }",
        "SAS11.counter.order",
        "\"big\"",
    ),
    (
        "[messages.ROAD_FRICTION]\ne2e = \"none\"",
        "[messages.ROAD_FRICTION]\ne2e = \"off\"",
        "ROAD_FRICTION.e2e",
        "\"off\"",
    ),
    (
        "[messages.ROAD_FRICTION]\ne2e = \"none\"",
        "",
        "friction_coeff",
        "declare its scheme under [messages.ROAD_FRICTION]",
    ),
    (
        "[messages.ROAD_FRICTION]",
        "[messages.ROAD_FRICTIONS]",
        "ROAD_FRICTIONS",
        "message ROAD_FRICTIONS is not in",
    ),
    (
        "valid_if = { YAW_RATE_STAT = 0, YAW_RATE_DIAG = 0 }",
        "valid_if = { YAW_RATE_STAT = 2 }",
        "yaw_rate.valid_if",
        "YAW_RATE_STAT = 2: a raw value of its 1 bits is 0 to 1",
    ),
    (
        "valid_if = { YAW_RATE_STAT = 0, YAW_RATE_DIAG = 0 }",
        "valid_if = {}",
        "yaw_rate.valid_if",
        "names 1 to 4 qualifier signals",
    ),
    (
        "valid_if = { YAW_RATE_STAT = 0, YAW_RATE_DIAG = 0 }",
        "valid_if = { YAW_RATE_STAT = [], YAW_RATE_DIAG = 0 }",
        "yaw_rate.valid_if",
        "YAW_RATE_STAT: an empty list",
    ),
    (
        "valid_if = { SAS_Stat = 7 } }\n# No unit",
        "valid_if = { SAS_Angle = 7 } }\n# No unit",
        "steer_wheel_angle.valid_if",
        "qualifier SAS_Angle must be an unsigned signal of at most 8 bits",
    ),
    (
        "valid_if = { LAT_ACCEL_STAT = 0, LAT_ACCEL_DIAG = 0 }",
        "valid_if = { LAT_ACCEL_STATUS = 0 }",
        "lat_accel.valid_if",
        "has no signal LAT_ACCEL_STATUS",
    ),
    (
        "signal = \"SAS_Angle\",",
        "signal = \"SAS_Speed\",",
        "steer_wheel_angle",
        "DBC unit is empty",
    ),
    (
        "signal = \"CYCLE_TIME_US\" }",
        "signal = \"CYCLE_TIME_US\", valid_if = { STATE = 1 } }",
        "status_cycle_time_us",
        "qualifies inputs only",
    ),
];

#[test]
fn every_map_error_names_the_file_the_key_and_the_fault() {
    for (from, to, key, fault) in BAD {
        assert!(OEM_MAP.contains(from), "the fixture has {from:?}");
        let text = OEM_MAP.replace(from, to);
        let e = oem_map(&text).expect_err(key).to_string();
        assert!(
            e.starts_with("oem.map.toml: [") && e.contains(key) && e.contains(fault),
            "{key}: {e}"
        );
    }
}

#[test]
fn unknown_and_mismatched_units_name_the_unit() {
    let net = Network::embedded();
    let text = EMBEDDED_MAP.replace(
        "yaw_rate = { message = \"IMU\", signal = \"YAW_RATE\" }",
        "yaw_rate = { message = \"IMU\", signal = \"LAT_ACCEL\" }",
    );
    let e = SignalMap::parse(&text, "m.toml", &net)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("m.toml")
            && e.contains("yaw_rate")
            && e.contains("\"m/s2\" is an acceleration, not an angular rate"),
        "{e}"
    );
    let dbc = tvgw_dbc_with_unit("rad/s", "furlong/fortnight");
    let net = Network::parse(&dbc, "u.dbc").unwrap();
    let e = SignalMap::embedded(&net).unwrap_err().to_string();
    assert!(
        e.contains("wheel_speed_fl")
            && e.contains("\"furlong/fortnight\" is not a unit tvgw knows"),
        "{e}"
    );
}

/// The embedded DBC with the wheel speeds' unit replaced.
fn tvgw_dbc_with_unit(from: &str, to: &str) -> String {
    crate::can::dbc::EMBEDDED_DBC.replace(
        &format!("[0|327.64] \"{from}\""),
        &format!("[0|327.64] \"{to}\""),
    )
}

#[test]
fn wheel_speeds_in_km_h_mph_and_m_s() {
    for (unit, per_mps) in [
        ("km/h", 3.6),
        ("KM/H", 3.6),
        ("mph", 1.0 / 0.44704),
        ("m/s", 1.0),
    ] {
        let net = Network::parse(&tvgw_dbc_with_unit("rad/s", unit), "u.dbc").unwrap();
        let map = SignalMap::parse_for_vehicle(EMBEDDED_MAP, "m.toml", &net, 0.4).unwrap();
        let b = map.input(Input::WheelSpeedFl).unwrap();
        // 10 m/s on a 0.4 m wheel: 25 rad/s.
        assert!((b.to_si(10.0 * per_mps) - 25.0).abs() < 1e-9, "{unit}");
    }
}

#[test]
fn malformed_entries_name_the_file_the_line_and_the_key() {
    // Errors of the TOML's shape come from the TOML reader: the file, the line and column,
    // the line itself with the key, and what was expected.
    for (from, to, key, fault) in [
        (
            "algorithm = \"xor\"",
            "algorithm = \"xor\", polynom = 3",
            "polynom",
            "unknown field `polynom`",
        ),
        (
            "constant = 9",
            "constant = \"nine\"",
            "constant",
            "expected u32",
        ),
        (
            "[messages.SAS11]",
            "[messages.SAS11]\nbus = \"chassis\"",
            "bus",
            "unknown field `bus`",
        ),
        (
            "valid_if = { SAS_Stat = 7 }",
            "valid_if = { SAS_Stat = \"ok\" }",
            "SAS_Stat",
            "a raw value (an integer) or a list of raw values",
        ),
    ] {
        let text = OEM_MAP.replacen(from, to, 1);
        let e = oem_map(&text).unwrap_err().to_string();
        assert!(
            e.starts_with("oem.map.toml: TOML parse error at line") && e.contains(fault),
            "{e}"
        );
        assert!(e.contains(key), "{key}: {e}");
    }
}

/// The embedded DBC with `extra` messages appended, loaded leniently.
fn lenient_with(extra: &str, edit: impl Fn(String) -> String) -> Network {
    let text = format!(
        "{}\n{extra}\n",
        edit(crate::can::dbc::EMBEDDED_DBC.to_string())
    );
    Network::parse_lenient(&text, "car.dbc").unwrap().0
}

/// A message whose two signals share bits: a DBC error that strict loading refuses.
const BROKEN: &str =
    "BO_ 1500 BODY_STATUS: 8 BCM\n SG_ DOOR : 0|16@1+ (1,0) [0|0] \"\" XXX\n SG_ LAMP : 8|8@1+ (1,0) [0|0] \"\" XXX\n";

#[test]
fn a_broken_message_the_map_does_not_bind_is_skipped_and_remembered() {
    // A real car's DBC: one broken message among those the gateway reads. The lenient load
    // leaves it out and says why; the map binds everything else.
    let net = lenient_with(BROKEN, |t| t);
    assert!(net.message_by_name("BODY_STATUS").is_none());
    assert_eq!(net.skipped.len(), 1, "{:?}", net.skipped);
    let s = &net.skipped[0];
    assert_eq!(
        (s.name.as_str(), s.id, s.extended),
        ("BODY_STATUS", 1500, false)
    );
    assert!(
        s.reason.contains("car.dbc") && s.reason.contains("shares bits"),
        "{s:?}"
    );
    let map = SignalMap::embedded(&net).unwrap();
    let w = map.input(Input::WheelSpeedFl).unwrap();
    assert_eq!(net.messages[w.message].name, "WHEEL_SPEEDS");
    // Strictly loaded, the same file is refused whole.
    let strict = format!("{}\n{BROKEN}\n", crate::can::dbc::EMBEDDED_DBC);
    assert!(Network::parse(&strict, "car.dbc").is_err());
}

#[test]
fn a_map_binding_a_skipped_message_names_the_binding_and_why() {
    let overlap = lenient_with("", |t| {
        t.replace("WHEEL_SPEED_FR : 13|13@1+", "WHEEL_SPEED_FR : 12|13@1+")
    });
    let e = SignalMap::embedded(&overlap).unwrap_err().to_string();
    assert!(
        e.contains("[inputs] wheel_speed_fl")
            && e.contains("WHEEL_SPEEDS cannot be used")
            && e.contains("car.dbc")
            && e.contains("shares bits with signal WHEEL_SPEED_FL"),
        "{e}"
    );
}

#[test]
fn a_bound_message_whose_identifier_or_name_another_message_takes_is_refused() {
    // The second message with 0xB0 (WHEEL_SPEEDS) is skipped: a frame 0xB0 could be either.
    let id = lenient_with(
        "BO_ 176 OTHER_WHEELS: 8 XXX\n SG_ A : 0|16@1+ (1,0) [0|0] \"\" XXX\n",
        |t| t,
    );
    assert_eq!(id.skipped.len(), 1);
    let e = SignalMap::embedded(&id).unwrap_err().to_string();
    assert!(
        e.contains("wheel_speed_fl") && e.contains("0xB0") && e.contains("OTHER_WHEELS"),
        "{e}"
    );
    // A second WHEEL_SPEEDS under another identifier: the map's name could be either.
    let name = lenient_with(
        "BO_ 1900 WHEEL_SPEEDS: 8 XXX\n SG_ A : 0|16@1+ (1,0) [0|0] \"\" XXX\n",
        |t| t,
    );
    let e = SignalMap::embedded(&name).unwrap_err().to_string();
    assert!(
        e.contains("two messages called WHEEL_SPEEDS") && e.contains("0x76C"),
        "{e}"
    );
    // The same twin of a message the map does not bind is only a warning.
    let unbound = lenient_with(
        "BO_ 1500 OTHER: 8 XXX\n SG_ A : 0|16@1+ (1,0) [0|0] \"\" XXX\n",
        |t| format!("{t}\n{BROKEN}\n"),
    );
    assert_eq!(unbound.skipped.len(), 1, "{:?}", unbound.skipped);
    assert!(SignalMap::embedded(&unbound).is_ok());
}

#[test]
fn a_bound_classic_message_over_8_bytes_is_refused() {
    // Kept by the lenient load (it decodes as written), but no classic bus carries it.
    let net = lenient_with("", |t| {
        t.replace("BO_ 176 WHEEL_SPEEDS: 8", "BO_ 176 WHEEL_SPEEDS: 16")
    });
    let e = SignalMap::embedded(&net).unwrap_err().to_string();
    assert!(
        e.contains("wheel_speed_fl") && e.contains("16 bytes") && e.contains("at most 8"),
        "{e}"
    );
}

#[test]
fn the_vehicle_makers_sums_are_declared_with_their_options() {
    // Honda's nibble sum (8 less the sum, the identifier's nibbles in it) and a Toyota-style
    // byte sum (identifier, length) on the fixture's messages.
    let text = OEM_MAP
        .replace(
            "algorithm = \"nibble-sum\" }",
            "algorithm = \"nibble-sum\", constant = 8, include_id = true }",
        )
        .replace(
            "algorithm = \"xor\"",
            "algorithm = \"byte-sum\", include_id = true, include_length = true, include_counter = true",
        );
    let net = oem();
    let map = oem_map(&text).unwrap();
    let alg = |name: &str| {
        map.e2e(net.message_by_name(name).unwrap())
            .and_then(|s| s.checksum)
            .map(|c| (c.algorithm, c.covers_counter))
    };
    assert_eq!(
        alg("ESP12").map(|a| a.0),
        Some(crate::can::e2e::Algorithm::NibbleSum {
            constant: 8,
            include_id: true
        })
    );
    assert_eq!(
        alg("SAS11"),
        Some((
            crate::can::e2e::Algorithm::ByteSum {
                constant: 0,
                include_id: true,
                include_length: true
            },
            true
        ))
    );
}
