//! `gateway::Gateway` driven with frames built by the codec: start-up, steady operation,
//! the frames it sends, shutdown, and refusal of unusable networks.

mod gateway_support;

use gateway_support::{Rig, CYCLE_PHASE_US};
use tvgw::can::map::SignalMap;
use tvgw::can::{status, CanFrame, Network};
use tvgw::config::Config;
use tvgw::control::Mode;
use tvgw::gateway::{Bus, Gateway, GatewayError, TxFrames};
use tvgw::safety::State;

#[test]
fn starts_in_init_and_goes_active_after_a_run_of_good_frames() {
    let mut rig = Rig::new(&[]);
    rig.run_until(1.0);
    let first = &rig.cycles[0];
    assert_eq!(first.report.state, State::Init);
    assert_ne!(first.faults & status::FAULT_INPUT_STALE, 0);
    // MOTOR_STATUS (20 ms) is the slowest needed message: five good frames at 0, 20, .. 80 ms
    // (the first at 20 ms, as the rig sends on multiples of the period).
    let n = rig.cycles_until(0.0, State::Active).expect("goes active");
    let t_active = rig.cycles[n - 1].t_s;
    assert!(
        (0.095..=0.110).contains(&t_active),
        "ACTIVE at {t_active} s"
    );
    assert_eq!(rig.last().report.state, State::Active);
    assert_eq!(rig.last().faults, 0, "no fault bit in steady driving");
    rig.assert_limits();
    // The correction fades in over correction_fade_s, never steps.
    let fade = rig.cfg.safety.correction_fade_s;
    let mut prev = 0.0;
    for c in &rig.cycles {
        let w = c.report.correction_weight;
        assert!(w - prev <= 0.005 / fade + 1e-9);
        prev = w;
    }
    assert_eq!(prev, 1.0);
}

#[test]
fn torque_sum_follows_the_driver_and_frames_are_well_formed() {
    let mut rig = Rig::new(&[]);
    rig.run_until(2.0);
    let tol = rig.cfg.safety.sum_tolerance_nm;
    for c in rig.cycles.iter().filter(|c| c.t_s > 0.5) {
        let sum: f64 = c.torque_nm.iter().sum();
        assert!(
            (sum - rig.truth.driver_nm).abs() <= tol + 0.5,
            "t {} sum {sum}",
            c.t_s
        );
    }
    // Frame order: the four torque requests, then the status.
    let net = Network::embedded();
    let names: Vec<&str> = rig
        .last()
        .frames
        .as_slice()
        .iter()
        .map(|f| {
            net.messages[net.message_index(f.raw_id(), false).unwrap()]
                .name
                .as_str()
        })
        .collect();
    assert_eq!(
        names,
        [
            "MOTOR_TORQUE_REQ_FL",
            "MOTOR_TORQUE_REQ_FR",
            "MOTOR_TORQUE_REQ_RL",
            "MOTOR_TORQUE_REQ_RR",
            "TVGW_STATUS"
        ]
    );
    let c = rig.gw.counters();
    assert_eq!(c.totals().problems(), 0, "{c:?}");
    assert_eq!(c.cycles as usize, rig.cycles.len());
    assert!(c.message("IMU").unwrap().accepted >= 390);
}

#[test]
fn brake_yields_and_recovers() {
    let mut rig = Rig::new(&[]);
    rig.run_until(1.0);
    assert_eq!(rig.last().report.state, State::Active);
    rig.truth.brake = true;
    rig.run_until(1.5);
    // DRIVER_DEMAND comes every 10 ms (the next at 1.010 s): the press is seen in the first
    // cycle after that frame, the third after the press at worst.
    let n = rig.cycles_until(1.0, State::Degraded).unwrap();
    assert!(n <= 3, "brake seen after {n} cycles");
    assert_ne!(rig.last().faults & status::FAULT_BRAKE, 0);
    assert_eq!(rig.last().report.correction_weight, 0.0);
    rig.truth.brake = false;
    rig.run_until(2.0);
    let back = rig.cycles_until(1.5, State::Active).unwrap();
    let need = rig.cfg.safety.recovery_cycles as usize;
    assert!(
        (need..=need + 2).contains(&back),
        "ACTIVE again after {back} cycles"
    );
    rig.assert_limits();
}

#[test]
fn shutdown_fades_out_then_sends_the_even_split() {
    let mut rig = Rig::new(&[]);
    rig.run_until(1.0);
    rig.gw.request_shutdown();
    let t0 = rig.now_s();
    let mut done_at = None;
    while done_at.is_none() && rig.now_s() < t0 + 1.0 {
        rig.run_until(rig.now_s() + 0.005);
        if rig.gw.shutdown_complete() {
            done_at = Some(rig.now_s() - t0);
        }
    }
    let t = done_at.expect("shutdown completes");
    let fade = rig.cfg.safety.correction_fade_s;
    assert!(t <= fade + 0.02, "complete after {t} s");
    let even = rig.truth.driver_nm / 4.0;
    for x in rig.last().torque_nm {
        assert!((x - even).abs() <= 1.0, "{x}");
    }
    // A controlled stop is not a fault: the state stays ACTIVE and TVGW_STATUS reports
    // nothing wrong, only the correction is gone.
    let last = rig.last();
    assert_eq!((last.state_code, last.faults), (State::Active.code(), 0));
    assert_eq!(last.report.correction_weight, 0.0);
    rig.assert_limits();
}

#[test]
fn same_frames_same_output() {
    let mut a = Rig::new(&[]);
    let mut b = Rig::new(&[]);
    a.run_until(1.0);
    b.run_until(1.0);
    for (x, y) in a.cycles.iter().zip(b.cycles.iter()) {
        assert_eq!(x.frames, y.frames);
    }
}

#[test]
fn cycle_with_nothing_received_is_safe() {
    let cfg = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let mut gw = Gateway::new(&cfg.core(), net, map, Mode::Mpc).unwrap();
    let mut out = TxFrames::default();
    for k in 0..100 {
        let r = gw.cycle(k * 5000, 0, &mut out);
        assert_eq!(r.state, State::Init);
        assert_eq!(out.len, 5);
        assert_eq!(r.outputs.torque_nm, [0.0; 4]);
    }
    // A clock that jumps back or far ahead, and garbage frames, change nothing dangerous.
    let junk = CanFrame::new(0x7FF, false, &[0xFF; 8]).unwrap();
    gw.on_frame(0, Bus::MAIN, &junk);
    gw.on_frame(0, Bus(3), &junk);
    assert_eq!(
        gw.counters().unknown_id,
        2,
        "a bus the network does not have"
    );
    let r = gw.cycle(1000, u32::MAX, &mut out);
    assert!(r.outputs.torque_nm.iter().all(|t| t.is_finite()));
    assert_ne!(r.faults & status::FAULT_DEADLINE, 0);
    let r = gw.cycle(u64::MAX, 0, &mut out);
    assert!(r.outputs.torque_nm.iter().all(|t| t.is_finite()));
    assert_eq!(r.state, State::Init);
    let _ = CYCLE_PHASE_US;
}

#[test]
fn refuses_unprotected_messages_and_inputs_on_own_ids() {
    let cfg = Config::embedded();
    // IMU without its CHECKSUM.
    let text = tvgw::can::dbc::EMBEDDED_DBC.replace(
        " SG_ CHECKSUM : 63|8@0+ (1,0) [0|255] \"\" TVGW\n\nBO_ 192",
        "\nBO_ 192",
    );
    assert_ne!(text, tvgw::can::dbc::EMBEDDED_DBC, "edit applied");
    let net = Network::parse(&text, "test.dbc").unwrap();
    // The map refuses it, naming the key and the message, and says what to declare.
    let e = SignalMap::embedded(&net).unwrap_err().to_string();
    assert!(
        e.contains("tvgw.map.toml") && e.contains("IMU") && e.contains("[messages.IMU]"),
        "{e}"
    );
    // Declared without E2E, the gateway runs it and says so in every status frame.
    let map_text = format!(
        "{}\n[messages.IMU]\ne2e = \"none\"\n",
        tvgw::can::map::EMBEDDED_MAP
    );
    let map = SignalMap::parse(&map_text, "test.map.toml", &net).unwrap();
    let mut gw = Gateway::new(&cfg.core(), net, map, Mode::Mpc).unwrap();
    assert_eq!(gw.unprotected_messages(), ["IMU"]);
    let mut out = TxFrames::default();
    let r = gw.cycle(5_000, 0, &mut out);
    assert_ne!(r.faults & status::FAULT_UNPROTECTED, 0);
    // Our own network has none.
    let mut gw = Gateway::new(
        &cfg.core(),
        Network::embedded(),
        SignalMap::embedded(&Network::embedded()).unwrap(),
        Mode::Mpc,
    )
    .unwrap();
    assert!(gw.unprotected_messages().is_empty());
    assert_eq!(
        gw.cycle(5_000, 0, &mut out).faults & status::FAULT_UNPROTECTED,
        0
    );
    // An input bound to one of our own torque request messages.
    let net = Network::embedded();
    let map_text = tvgw::can::map::EMBEDDED_MAP.replace(
        "yaw_rate = { message = \"IMU\", signal = \"YAW_RATE\" }",
        "yaw_rate = { message = \"MOTOR_TORQUE_REQ_FL\", signal = \"TORQUE_REQUEST\", scale = 1.0 }",
    );
    let map = SignalMap::parse(&map_text, "test.map.toml", &net);
    if let Ok(map) = map {
        match Gateway::new(&cfg.core(), net, map, Mode::Mpc) {
            Err(e @ GatewayError::InputOnOwnMessage { .. }) => {
                assert!(e.to_string().contains("yaw_rate"), "{e}");
            }
            Err(e) => panic!("wrong error {e}"),
            Ok(_) => panic!("accepted an input on our own message"),
        }
    }
}

#[test]
fn subscriptions_cover_inputs_and_own_ids() {
    let cfg = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let gw = Gateway::new(&cfg.core(), net.clone(), map, Mode::Mpc).unwrap();
    let subs = gw.subscriptions(Bus::MAIN);
    for m in &net.messages {
        assert!(subs.contains(&(m.id, m.extended)), "{}", m.name);
    }
    assert!(
        gw.subscriptions(Bus(1)).is_empty(),
        "a bus the network does not have"
    );
    assert_eq!(gw.tx_whitelist().entries().len(), 5);
}

#[test]
fn a_map_without_the_friction_inputs_runs_on_the_configured_friction() {
    // The friction estimate is optional: a map may leave both of its inputs out. The gateway
    // then goes ACTIVE as usual, gives the controller no estimate (it uses the configured
    // default), and counts the road-friction frames still on the bus as read by no input.
    let net = Network::embedded();
    let text: String = tvgw::can::map::EMBEDDED_MAP
        .lines()
        .filter(|l| !l.starts_with("friction_"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(
        text.lines().count() + 2,
        tvgw::can::map::EMBEDDED_MAP.lines().count()
    );
    let map = SignalMap::parse(&text, "no-friction.map.toml", &net).unwrap();
    let mut rig = Rig::with_network(Config::embedded(), net, map, &[]);
    rig.truth.mu = Some(0.4);
    rig.run_until(1.0);
    assert_eq!(rig.last().report.state, State::Active);
    assert_eq!(rig.last().faults, 0);
    assert!(rig.cycles.iter().all(|c| c.report.inputs.mu.is_none()));
    // A road-friction frame on the bus is read by no input: counted, and nothing changes.
    let m = &rig.net.messages[rig.net.message_by_name("ROAD_FRICTION").unwrap()];
    let frame = CanFrame::new(m.id, m.extended, &[40, 1, 0, 0, 0, 0, 0, 0]).unwrap();
    assert_eq!(rig.gw.counters().unsubscribed, 0);
    for k in 1..=3 {
        rig.gw.on_frame(rig.t_us + k, Bus(0), &frame);
    }
    assert_eq!(rig.gw.counters().unsubscribed, 3);
    rig.run_until(1.1);
    assert_eq!(rig.last().report.state, State::Active);
    assert!(rig.cycles.iter().all(|c| c.report.inputs.mu.is_none()));

    // The same run with the full map reads the estimate.
    let mut full = Rig::new(&[]);
    full.truth.mu = Some(0.4);
    full.run_until(1.0);
    let mu = full.last().report.inputs.mu.expect("an estimate");
    assert!((mu - 0.4).abs() < 1e-9, "{mu}");
    assert_eq!(full.gw.counters().unsubscribed, 0);
}
