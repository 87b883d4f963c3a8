//! A network on two buses (`dbc/examples/oem/`): the vehicle maker's chassis bus, which tvgw
//! only reads, and the powertrain bus of the inverters, each with its own DBC. The map's
//! `[buses]` table loads and joins them; the gateway sends only on the powertrain bus, never on
//! the read-only one (whatever the map says), and its spoof check and whitelist are per bus.

use std::path::{Path, PathBuf};

use tvgw::can::map::{Output, SignalMap};
use tvgw::can::{status, Access, Bus, CanFrame, Network};
use tvgw::config::{self, Config, NetworkError};
use tvgw::control::Mode;
use tvgw::gateway::{Gateway, GatewayError, TxFrames};
use tvgw::safety::State;
use tvgw::sim::closed_loop::{self, SimVehicle};
use tvgw::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};

const CHASSIS: Bus = Bus(0);
const POWERTRAIN: Bus = Bus(1);

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("dbc/examples/oem")
        .join(name)
}

fn two_buses() -> (Config, Network, SignalMap) {
    let cfg = Config::embedded();
    let (net, map, _) =
        config::load_network(None, Some(&example("map.toml")), cfg.vehicle.wheel_radius_m).unwrap();
    (cfg, net, map)
}

/// A map in a temporary directory beside copies of the example's DBCs, its text edited.
fn edited_map(from: &str, to: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    for f in ["chassis.dbc", "powertrain.dbc"] {
        std::fs::copy(example(f), dir.path().join(f)).unwrap();
    }
    let text = std::fs::read_to_string(example("map.toml")).unwrap();
    assert!(text.contains(from), "{from}");
    let path = dir.path().join("map.toml");
    std::fs::write(&path, text.replace(from, to)).unwrap();
    (dir, path)
}

#[test]
fn the_map_names_each_bus_with_its_dbc_interface_and_access() {
    let (_, net, map) = two_buses();
    let names: Vec<_> = net.buses.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(names, ["chassis", "powertrain"]);
    assert_eq!(net.buses[0].access, Access::Read);
    assert_eq!(net.buses[1].access, Access::ReadWrite);
    assert_eq!(net.buses[0].iface.as_deref(), Some("can0"));
    assert_eq!(net.buses[1].iface.as_deref(), Some("can1"));
    assert!(net.buses[0].source.ends_with("chassis.dbc"));
    let on = |name: &str| net.messages[net.message_by_name(name).unwrap()].bus;
    for m in ["WHL_SPD11", "SAS11", "ESP12", "EMS_DEMAND", "ROAD_FRICTION"] {
        assert_eq!(on(m), CHASSIS, "{m}");
    }
    for m in ["MOTOR_STATUS_FL", "MOTOR_TORQUE_REQ_RR", "TVGW_STATUS"] {
        assert_eq!(on(m), POWERTRAIN, "{m}");
    }
    for o in Output::ALL {
        assert_eq!(net.messages[map.output(*o).message].bus, POWERTRAIN);
    }
}

#[test]
fn a_bus_without_access_is_read_only_unless_an_output_is_on_it() {
    let (_dir, path) = edited_map("access = \"read\"\n", "");
    let (dir2, path2) = edited_map("access = \"read-write\"\n", "");
    let r = Config::embedded().vehicle.wheel_radius_m;
    let (net, _, _) = config::load_network(None, Some(&path), r).unwrap();
    assert_eq!(net.buses[0].access, Access::Read);
    let (net, _, _) = config::load_network(None, Some(&path2), r).unwrap();
    assert_eq!(net.buses[1].access, Access::ReadWrite);
    drop(dir2);
}

#[test]
fn an_output_on_a_read_only_bus_is_refused_naming_file_key_and_bus() {
    let (_dir, path) = edited_map(
        "[buses.powertrain]\ndbc = \"powertrain.dbc\"\niface = \"can1\"\naccess = \"read-write\"",
        "[buses.powertrain]\ndbc = \"powertrain.dbc\"\niface = \"can1\"\naccess = \"read\"",
    );
    let e = config::load_network(None, Some(&path), 0.35)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("map.toml")
            && e.contains("[outputs] status_cycle_time_us")
            && e.contains("TVGW_STATUS is on bus powertrain, which is read only"),
        "{e}"
    );
}

#[test]
fn a_bus_dbc_that_cannot_be_read_is_named() {
    let (_dir, path) = edited_map("dbc = \"chassis.dbc\"", "dbc = \"nope.dbc\"");
    let e = config::load_network(None, Some(&path), 0.35).unwrap_err();
    assert!(matches!(e, NetworkError::Dbc(_)), "{e:?}");
    assert!(e.to_string().contains("nope.dbc"), "{e}");
    let (_dir, path) = edited_map("access = \"read\"", "access = \"listen\"");
    let e = config::load_network(None, Some(&path), 0.35)
        .unwrap_err()
        .to_string();
    assert!(e.contains("chassis.access") && e.contains("listen"), "{e}");
    let e = config::load_network(
        Some(&example("chassis.dbc")),
        Some(&example("map.toml")),
        0.35,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("--dbc is not used"), "{e}");
}

#[test]
fn the_core_refuses_to_send_on_a_read_only_bus_whatever_the_map() {
    let (cfg, mut net, map) = two_buses();
    // The map was bound while the powertrain bus was writable; the network then says it is
    // read only: the gateway refuses to start rather than send there.
    net.set_access(POWERTRAIN, Access::Read);
    let Err(e) = Gateway::new(&cfg.core(), net, map, Mode::MpcCoupled) else {
        panic!("a gateway that sends on a read-only bus");
    };
    assert!(
        matches!(&e, GatewayError::OutputOnReadOnlyBus { bus, .. } if bus == "powertrain"),
        "{e:?}"
    );
}

/// The lane change closed offline over both buses: every input arrives on its bus, every
/// frame tvgw sends goes to the powertrain bus, none to the chassis bus.
#[test]
fn closed_loop_over_two_buses_sends_only_on_the_writable_one() {
    let (cfg, net, map) = two_buses();
    let scenario =
        Scenario::build(ScenarioName::Dlc, &cfg.vehicle, ScenarioOptions::default()).unwrap();
    let mut vehicle = SimVehicle::new(&cfg.vehicle, &cfg.plant, scenario, &net, &map).unwrap();
    let mut gw = Gateway::new(&cfg.core(), net.clone(), map.clone(), Mode::MpcCoupled).unwrap();
    let mut rx = Vec::new();
    let mut tx = TxFrames::default();
    let (mut in_per_bus, mut out_per_bus) = ([0u64; 2], [0u64; 2]);
    let mut states = Vec::new();
    for n in 0..=2000u64 {
        let t = vehicle.time_us();
        rx.clear();
        vehicle.emit(&mut rx);
        for (bus, f) in &rx {
            in_per_bus[bus.index()] += 1;
            gw.on_frame(t, *bus, f);
        }
        if n % 5 == 0 {
            let report = gw.cycle(t, 0, &mut tx);
            states.push(report.state);
            for (bus, f) in tx.iter() {
                out_per_bus[bus.index()] += 1;
                vehicle.on_frame(bus, f);
            }
        }
        vehicle.advance();
    }
    assert_eq!(out_per_bus[0], 0, "a frame on the read-only chassis bus");
    assert_eq!(
        out_per_bus[1],
        401 * 5,
        "four torque requests and the status per cycle"
    );
    assert!(in_per_bus[0] > 0 && in_per_bus[1] > 0, "{in_per_bus:?}");
    // Active once every input has been seen fresh (the start-up's INIT), and from then on.
    let first = states.iter().position(|&s| s == State::Active).unwrap();
    assert!(first <= 20, "active from cycle {first}");
    assert!(states[first..].iter().all(|&s| s == State::Active));
    let c = gw.counters();
    assert_eq!((c.unknown_id, c.tx_conflict, c.tx_blocked), (0, 0, 0));
    assert_eq!(vehicle.bus_counters().rejected_crc, 0);
}

/// The same maneuver on the two buses and on the one-bus fixture with the same messages:
/// the same run, frame for frame (splitting a network over buses changes nothing else).
#[test]
fn two_buses_drive_as_one_bus_with_the_same_messages() {
    let cfg = Config::embedded();
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let (one_net, one_map, _) = config::load_network(
        Some(&fixtures.join("oem_style.dbc")),
        Some(&fixtures.join("oem_style.map.toml")),
        cfg.vehicle.wheel_radius_m,
    )
    .unwrap();
    let (_, two_net, two_map) = two_buses();
    let run = |net: &Network, map: &SignalMap| {
        let scenario =
            Scenario::build(ScenarioName::Dlc, &cfg.vehicle, ScenarioOptions::default()).unwrap();
        let v = SimVehicle::new(&cfg.vehicle, &cfg.plant, scenario, net, map).unwrap();
        let mut gw = Gateway::new(&cfg.core(), net.clone(), map.clone(), Mode::MpcCoupled).unwrap();
        closed_loop::run(v, &mut gw).summary
    };
    let one = run(&one_net, &one_map);
    let two = run(&two_net, &two_map);
    assert!(one.peak_abs_beta_rad.is_finite() && one.peak_abs_beta_rad > 0.0);
    assert!(
        (one.peak_abs_beta_rad - two.peak_abs_beta_rad).abs() < 0.5f64.to_radians(),
        "peak |beta| {} vs {} rad",
        one.peak_abs_beta_rad,
        two.peak_abs_beta_rad
    );
    assert!(two.lanes.is_some_and(|l| l.reached_end), "{:?}", two.lanes);
}

/// Our torque request's identifier seen on the chassis bus is another bus's message (not a
/// spoof); on the powertrain bus it is another sender in our name: FAULT.
#[test]
fn spoof_detection_is_per_bus() {
    let (cfg, net, map) = two_buses();
    let req = &net.messages[map.output(Output::TorqueRequestFl).message];
    let foreign = CanFrame::new(req.id, req.extended, &[0; 8]).unwrap();
    let mut gw = Gateway::new(&cfg.core(), net.clone(), map.clone(), Mode::Off).unwrap();
    gw.on_frame(0, CHASSIS, &foreign);
    assert_eq!(gw.counters().tx_conflict, 0);
    assert_eq!(
        gw.counters().unknown_id,
        1,
        "nothing of that identifier on the chassis bus"
    );
    let mut tx = TxFrames::default();
    gw.cycle(5_000, 0, &mut tx);
    assert_ne!(gw.state(), State::Fault);
    gw.on_frame(6_000, POWERTRAIN, &foreign);
    assert_eq!(gw.counters().tx_conflict, 1);
    let r = gw.cycle(10_000, 0, &mut tx);
    assert_eq!(r.state, State::Fault);
    assert_ne!(r.faults & status::FAULT_TX_SPOOF, 0);
    // The whitelist holds each frame with its bus.
    assert!(gw
        .tx_whitelist()
        .entries()
        .iter()
        .all(|&(b, ..)| b == POWERTRAIN));
    assert!(gw
        .subscriptions(CHASSIS)
        .iter()
        .all(|&(id, _)| id != req.id));
    assert!(gw
        .subscriptions(POWERTRAIN)
        .contains(&(req.id, req.extended)));
}
