//! `Gateway::on_frame` and `Gateway::cycle` allocate nothing after construction, on every
//! path: start-up, ACTIVE, corrupt and short frames, unknown identifiers, DEGRADED and
//! recovery, a spoofed torque request and FAULT; and on a network with other E2E schemes and
//! qualifier signals. A counting global allocator is read around
//! a replay of pre-built frames.

mod alloc_support;
mod gateway_support;

use alloc_support::{allocations, Counting};
use gateway_support::Rig;
use tvgw::can::map::SignalMap;
use tvgw::can::{CanFrame, Network};
use tvgw::config::Config;
use tvgw::control::Mode;
use tvgw::gateway::{Bus, Gateway, TxFrames};
use tvgw::safety::State;

#[global_allocator]
static GLOBAL: Counting = Counting::all_threads();

/// What happens, at its time [us].
enum Event {
    Frame(u64, CanFrame),
    Cycle(u64),
}

// One test: the allocator counts every thread, so the two runs must not overlap.
#[test]
fn no_allocation_per_frame_or_cycle() {
    on_our_network();
    with_other_e2e_schemes_and_qualifiers();
}

fn on_our_network() {
    // Build every event first (the rig allocates freely).
    let mut rig = Rig::new(&[]);
    let net = Network::embedded();
    let imu = net.message_by_name("IMU").unwrap();
    let spoof_id = net.messages[net.message_by_name("MOTOR_TORQUE_REQ_FL").unwrap()].id;
    let mut events = Vec::new();
    for k in 1..=4000u64 {
        let t_us = k * 500;
        let t = t_us as f64 * 1e-6;
        for m in 0..net.messages.len() {
            let msg = &net.messages[m];
            let period = u64::from(msg.cycle_time_ms.unwrap_or(10)) * 1000;
            if msg.sender == "TVGW" || t_us % period != 0 {
                continue;
            }
            let mut f = rig.frame(m);
            if m == imu && (1.0..1.1).contains(&t) {
                let mut d = [0u8; 8];
                d.copy_from_slice(f.data());
                d[7] ^= 0xFF;
                f = CanFrame::new(f.raw_id(), false, &d).unwrap();
            }
            if m == imu && (1.2..1.21).contains(&t) {
                f = CanFrame::new(f.raw_id(), false, &f.data()[..5]).unwrap();
            }
            events.push(Event::Frame(t_us, f));
        }
        if (1.3..1.4).contains(&t) {
            events.push(Event::Frame(
                t_us,
                CanFrame::new(0x7A0, false, &[1, 2, 3]).unwrap(),
            ));
        }
        if t >= 1.9 && t_us % 5000 == 0 {
            events.push(Event::Frame(
                t_us,
                CanFrame::new(spoof_id, false, &[0; 8]).unwrap(),
            ));
        }
        if t_us % 5000 == 2500 {
            events.push(Event::Cycle(t_us));
        }
    }
    let cfg = Config::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let mut gw = Gateway::new(&cfg.core(), net.clone(), map, Mode::Mpc).unwrap();
    let mut out = TxFrames::default();
    let mut seen = [false; 4];

    let before = allocations();
    for e in &events {
        match e {
            Event::Frame(t, f) => gw.on_frame(*t, Bus::MAIN, f),
            Event::Cycle(t) => {
                let r = gw.cycle(*t, 900, &mut out);
                seen[usize::from(r.state.code())] = true;
            }
        }
    }
    let allocated = allocations() - before;

    assert_eq!(allocated, 0, "allocations during {} events", events.len());
    assert!(seen.iter().all(|&s| s), "every state visited: {seen:?}");
    assert_eq!(gw.state(), State::Fault);
}

fn with_other_e2e_schemes_and_qualifiers() {
    // The production-style fixture network: split counters and checksums, XOR, nibble sum,
    // Profile 1, a message without E2E, qualifiers; a corrupt IMU frame, a frozen steering
    // counter, a disowned yaw rate.
    use gateway_support::Tamper;
    use tvgw::can::map::Input;
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    let cfg = Config::embedded();
    let net = tvgw::config::load_dbc(Some(&dir.join("oem_style.dbc"))).unwrap();
    let map = tvgw::config::load_map(
        Some(&dir.join("oem_style.map.toml")),
        &net,
        cfg.vehicle.wheel_radius_m,
    )
    .unwrap();
    let mut rig = Rig::with_network(cfg.clone(), net.clone(), map.clone(), &[]);
    let (esp, sas) = (
        net.message_by_name("ESP12").unwrap(),
        net.message_by_name("SAS11").unwrap(),
    );
    rig.tamper = vec![
        Tamper::Corrupt {
            message: esp,
            from_s: 1.0,
        },
        Tamper::Freeze {
            message: sas,
            from_s: 1.4,
        },
        Tamper::Disown {
            input: Input::YawRate,
            from_s: 1.8,
        },
    ];
    let mut events = Vec::new();
    for k in 1..=5000u64 {
        let t_us = k * 500;
        let t = t_us as f64 * 1e-6;
        rig.t_us = t_us;
        // Each fault for a tenth of a second, then recovery.
        let on = |from: f64| (from..from + 0.1).contains(&t);
        let active: Vec<Tamper> = rig
            .tamper
            .iter()
            .copied()
            .filter(|x| match *x {
                Tamper::Corrupt { from_s, .. }
                | Tamper::Freeze { from_s, .. }
                | Tamper::Jump { from_s, .. }
                | Tamper::Disown { from_s, .. } => on(from_s),
            })
            .collect();
        let saved = std::mem::replace(&mut rig.tamper, active);
        for m in 0..net.messages.len() {
            let msg = &net.messages[m];
            let period = u64::from(msg.cycle_time_ms.unwrap_or(10)) * 1000;
            if msg.sender == "TVGW" || t_us % period != 0 {
                continue;
            }
            events.push(Event::Frame(t_us, rig.frame(m)));
        }
        rig.tamper = saved;
        if t_us % 5000 == 2500 {
            events.push(Event::Cycle(t_us));
        }
    }
    let mut gw = Gateway::new(&cfg.core(), net, map, Mode::Mpc).unwrap();
    let mut out = TxFrames::default();
    let mut degraded = 0;
    let before = allocations();
    for e in &events {
        match e {
            Event::Frame(t, f) => gw.on_frame(*t, Bus::MAIN, f),
            Event::Cycle(t) => {
                degraded += usize::from(gw.cycle(*t, 900, &mut out).state == State::Degraded)
            }
        }
    }
    let allocated = allocations() - before;
    assert_eq!(allocated, 0, "allocations during {} events", events.len());
    assert!(degraded > 0, "the faults degraded");
    assert_eq!(gw.state(), State::Active, "and it recovered");
}
