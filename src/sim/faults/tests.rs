use super::*;
use crate::can::e2e;

fn frame_of(net: &Network, name: &str, counter: u8, set: &[(&str, f64)]) -> CanFrame {
    let m = net.message_by_name(name).unwrap();
    let msg = &net.messages[m];
    let mut values = vec![0.0; msg.signals.len()];
    for (s, v) in set {
        values[msg.signal_index(s).unwrap()] = *v;
    }
    let mut data = [0u8; 8];
    msg.encode(&values, &mut data).unwrap();
    e2e::protect(msg, counter, &mut data).unwrap();
    CanFrame::new(msg.id, msg.extended, &data[..msg.len]).unwrap()
}

#[test]
fn parse_and_display_round_trip() {
    for s in [
        "stop:IMU@1",
        "crc:WHEEL_SPEEDS@0.5+1",
        "counter-freeze:STEERING@2",
        "wrong-length:IMU@2",
        "value:IMU.YAW_RATE=250@2",
        "scale:WHEEL_SPEEDS.WHEEL_SPEED_FL*1.5@2",
        "flood:3000@2+0.5",
        "spoof:MOTOR_TORQUE_REQ_FL@2",
        "motor-status-stop@2",
        "motor-fault:MOTOR_STATUS_RL@2",
    ] {
        let f: FaultSpec = s.parse().unwrap();
        assert_eq!(f.to_string(), s);
    }
    let d: FaultSpec = "stop@1".parse().unwrap();
    assert_eq!(d.kind, FaultKind::Stop("IMU".into()));
    for bad in [
        "stop",
        "stop@x",
        "stop@-1",
        "nope@1",
        "value:IMU=3@1",
        "flood:0@1",
        "value:IMU.YAW_RATE=nan@1",
    ] {
        let e = bad.parse::<FaultSpec>().unwrap_err();
        assert!(e.to_string().contains(bad), "{e}");
    }
    let net = Network::embedded();
    let e = FaultInjector::new(&["stop:NOPE@1".parse().unwrap()], &net).unwrap_err();
    assert!(e.to_string().contains("NOPE"), "{e}");
}

#[test]
fn each_fault_does_what_it_says() {
    let net = Network::embedded();
    let imu = frame_of(&net, "IMU", 3, &[("YAW_RATE", 10.0)]);
    let imu_msg = &net.messages[net.message_by_name("IMU").unwrap()];
    let inj = |s: &str| FaultInjector::new(&[s.parse().unwrap()], &net).unwrap();

    // Before the start nothing changes.
    assert_eq!(
        inj("stop:IMU@1").filter(0.5, &(Bus::MAIN, imu), &net),
        Some(imu)
    );
    assert_eq!(inj("stop:IMU@1").filter(1.5, &(Bus::MAIN, imu), &net), None);
    assert_eq!(
        inj("stop:IMU@1+0.2").filter(1.3, &(Bus::MAIN, imu), &net),
        Some(imu)
    );

    let f = inj("crc:IMU@0")
        .filter(0.0, &(Bus::MAIN, imu), &net)
        .unwrap();
    assert!(e2e::verify(imu_msg, f.data()).is_err());

    let f = inj("wrong-length:IMU@0")
        .filter(0.0, &(Bus::MAIN, imu), &net)
        .unwrap();
    assert_eq!(f.data().len(), imu_msg.len - 1);

    let f = inj("value:IMU.YAW_RATE=250@0")
        .filter(0.0, &(Bus::MAIN, imu), &net)
        .unwrap();
    assert_eq!(e2e::verify(imu_msg, f.data()), Ok(3));
    let mut v = vec![0.0; imu_msg.signals.len()];
    imu_msg.decode(f.data(), &mut v).unwrap();
    assert!((v[imu_msg.signal_index("YAW_RATE").unwrap()] - 250.0).abs() < 0.01);

    let mut fr = inj("counter-freeze:IMU@0");
    for c in 3..10u8 {
        let src = frame_of(&net, "IMU", c, &[]);
        let f = fr.filter(0.0, &(Bus::MAIN, src), &net).unwrap();
        assert_eq!(e2e::verify(imu_msg, f.data()), Ok(3), "frozen at the first");
    }

    let mut ms = inj("motor-status-stop@0");
    let st = frame_of(&net, "MOTOR_STATUS_FR", 0, &[]);
    assert_eq!(ms.filter(0.0, &(Bus::MAIN, st), &net), None);
    assert_eq!(ms.filter(0.0, &(Bus::MAIN, imu), &net), Some(imu));
}

#[test]
fn extra_frames_at_their_rate() {
    let net = Network::embedded();
    let mut fl = FaultInjector::new(&["flood:1000@1+1".parse().unwrap()], &net).unwrap();
    let mut out = Vec::new();
    let mut t = 0.0;
    while t < 3.0 {
        fl.extra(t, &net, &mut out);
        t += 0.001;
    }
    assert!((990..=1002).contains(&out.len()), "{}", out.len());
    assert!(out
        .iter()
        .all(|(b, f)| *b == Bus::MAIN && net.message_index(f.raw_id(), false).is_none()));

    let mut sp = FaultInjector::new(&["spoof@0".parse().unwrap()], &net).unwrap();
    let mut out = Vec::new();
    sp.extra(0.1, &net, &mut out);
    assert_eq!(out.len(), 21);
    let m = &net.messages[net.message_by_name("MOTOR_TORQUE_REQ_FL").unwrap()];
    for (i, (b, f)) in out.iter().enumerate() {
        assert_eq!((*b, f.raw_id()), (m.bus, m.id));
        assert_eq!(e2e::verify(m, f.data()), Ok((i % 16) as u8));
    }
}

/// On a production-style network the faults act on each message's own scheme: a 4-bit
/// XOR checksum, a checksum and a counter each split over two 2-bit fields.
#[test]
fn faults_follow_the_maps_e2e_schemes() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let net = crate::config::load_dbc(Some(&dir.join("oem_style.dbc"))).unwrap();
    let text = std::fs::read_to_string(dir.join("oem_style.map.toml")).unwrap();
    let map = SignalMap::parse_for_vehicle(&text, "oem_style.map.toml", &net, 0.35).unwrap();
    let inj = |s: &str| {
        FaultInjector::new(&[s.parse().unwrap()], &net)
            .unwrap()
            .with_map(&map)
    };
    for name in ["SAS11", "WHL_SPD11"] {
        let m = net.message_by_name(name).unwrap();
        let (msg, scheme) = (&net.messages[m], map.e2e(m).unwrap());
        let mut data = [0u8; 8];
        scheme.protect(msg, 5, &mut data).unwrap();
        let good = CanFrame::new(msg.id, false, &data[..msg.len]).unwrap();
        let bad = inj(&format!("crc:{name}@0"))
            .filter(0.0, &(Bus::MAIN, good), &net)
            .unwrap();
        assert_eq!(scheme.verify(msg, good.data()), Ok(Some(5)), "{name}");
        assert!(scheme.verify(msg, bad.data()).is_err(), "{name}: corrupt");
        let mut frozen = inj(&format!("counter-freeze:{name}@0"));
        for c in 5..9u8 {
            scheme.protect(msg, c, &mut data).unwrap();
            let f = CanFrame::new(msg.id, false, &data[..msg.len]).unwrap();
            let out = frozen.filter(0.0, &(Bus::MAIN, f), &net).unwrap();
            assert_eq!(
                scheme.verify(msg, out.data()),
                Ok(Some(5)),
                "{name}: frozen"
            );
        }
    }
}
