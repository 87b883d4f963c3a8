//! `Gateway::on_frame` and `Gateway::cycle` allocate nothing after construction, on every
//! path: start-up, ACTIVE, corrupt and short frames, unknown identifiers, DEGRADED and
//! recovery, a spoofed torque request and FAULT. A counting global allocator is read around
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

#[test]
fn no_allocation_per_frame_or_cycle() {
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
