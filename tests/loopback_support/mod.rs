//! What a real-time closed loop of the daemon and the vehicle in one process (in-process
//! loopback buses) is held to on any host, whatever schedule the host's load made of it.
//!
//! On a loaded host the daemon misses deadlines and the vehicle slips plant steps, so the run
//! is not the offline closed loop's fixed schedule, and how far its trajectory lies from the
//! offline one depends on the load (on the fixed schedule, that agreement is asserted over vcan
//! in the VM's virtual time: tests/vcan_loop.rs). What holds on every schedule, bit for bit:
//!
//! - the vehicle: driven offline through the frames it took at the plant steps it took them
//!   ([`realtime::rerun`]), it gives the real-time run's trace and sends its frames;
//! - the bus: the daemon's record holds, per bus and in order, every frame the vehicle sent
//!   as its inputs, and its own frames in the order the vehicle took them;
//! - the daemon: `tvgw replay --check` of the record reproduces every torque request (the
//!   caller runs it).
//!
//! Together: each half of the real-time loop did exactly what the offline code does with
//! the inputs it got, and each got exactly what the other sent.
#![allow(dead_code)]

use std::path::Path;

use tvgw::can::candump::Reader;
use tvgw::can::map::SignalMap;
use tvgw::can::{CanFrame, Network};
use tvgw::gateway::{Bus, OwnFrames};
use tvgw::sim::closed_loop::SimVehicle;
use tvgw::sim::realtime::{self, VehicleRun};

/// What [`check_exact`] compared.
#[derive(Debug)]
pub struct Exact {
    /// Trace rows reproduced by the offline rerun.
    pub rows: usize,
    /// The vehicle's frames found as the daemon's recorded inputs.
    pub inputs: usize,
    /// The daemon's recorded frames the vehicle took.
    pub taken: usize,
}

/// Frames of one bus, in order.
fn on_bus(frames: impl Iterator<Item = (Bus, CanFrame)>, bus: Bus) -> Vec<CanFrame> {
    frames.filter(|(b, _)| *b == bus).map(|(_, f)| f).collect()
}

/// The checks of the module doc on `run` (run with `log_frames`), `vehicle` being the
/// vehicle it started as, `record` the daemon's `--record` log with bus `k` under `ifaces[k]`
/// (a network of one bus takes any interface as its bus).
pub fn check_exact(
    run: &VehicleRun,
    vehicle: SimVehicle,
    net: &Network,
    map: &SignalMap,
    record: &Path,
    ifaces: &[&str],
) -> Exact {
    let log = run
        .frames
        .as_ref()
        .expect("the run was started with log_frames");
    assert_eq!(
        run.rx_dropped, 0,
        "frames lost between receive and plant loop"
    );
    assert_eq!(run.send_errors, 0);

    let again = realtime::rerun(vehicle, net, map, log);
    assert_eq!(again.rows.len(), run.rows.len());
    for (k, (a, b)) in again.rows.iter().zip(&run.rows).enumerate() {
        // Debug prints each f64 exactly (shortest round trip), NaN included.
        assert_eq!(format!("{a:?}"), format!("{b:?}"), "trace row {k}");
    }
    assert!(again.sent == log.sent, "the rerun sent other frames");

    let own = OwnFrames::new(net, map);
    let text = std::fs::read_to_string(record).unwrap();
    let (mut inputs, mut outputs) = (Vec::new(), Vec::new());
    for rec in Reader::new(text.as_bytes()) {
        let rec = rec.unwrap();
        if rec.iface == "tvgw-stop" {
            continue;
        }
        let bus = match net.buses.len() {
            1 => Bus(0),
            _ => Bus(ifaces.iter().position(|i| *i == rec.iface).unwrap() as u8),
        };
        let f = rec.frame;
        match own.is_ours(bus, f.raw_id(), f.is_extended()) {
            true => outputs.push((bus, f)),
            false => inputs.push((bus, f)),
        }
    }
    let (mut n_in, mut n_taken) = (0, 0);
    for k in 0..net.buses.len() {
        let bus = Bus(k as u8);
        let sent = on_bus(log.sent.iter().copied(), bus);
        let got = on_bus(inputs.iter().copied(), bus);
        assert_eq!(sent.len(), got.len(), "bus {k}: frames sent / recorded");
        assert!(
            sent == got,
            "bus {k}: the record's inputs are not what the vehicle sent"
        );
        let taken = on_bus(log.taken.iter().map(|t| (t.bus, t.frame)), bus);
        let ours = on_bus(outputs.iter().copied(), bus);
        assert!(
            taken.len() <= ours.len(),
            "bus {k}: took more than the daemon sent"
        );
        assert!(
            taken[..] == ours[..taken.len()],
            "bus {k}: the vehicle took other frames than the daemon sent"
        );
        n_in += got.len();
        n_taken += taken.len();
    }
    Exact {
        rows: again.rows.len(),
        inputs: n_in,
        taken: n_taken,
    }
}

/// `replayed` (the frames `tvgw replay` wrote) is, frame for frame and byte for byte, what the
/// daemon sent in `record`: torque requests and status frames alike. The number of frames.
pub fn assert_replayed_bitwise(
    net: &Network,
    map: &SignalMap,
    record: &Path,
    replayed: &Path,
) -> usize {
    let own = OwnFrames::new(net, map);
    let frames = |p: &Path| -> Vec<(String, CanFrame)> {
        let text = std::fs::read_to_string(p).unwrap();
        Reader::new(text.as_bytes())
            .map(|r| r.unwrap())
            .filter(|r| r.iface != "tvgw-stop")
            .filter(|r| {
                let bus = (0..net.buses.len() as u8)
                    .map(Bus)
                    .find(|b| own.is_ours(*b, r.frame.raw_id(), r.frame.is_extended()));
                bus.is_some()
            })
            .map(|r| (r.iface, r.frame))
            .collect()
    };
    let (sent, again) = (frames(record), frames(replayed));
    assert_eq!(sent.len(), again.len(), "frames sent / replayed");
    for (k, (a, b)) in sent.iter().zip(&again).enumerate() {
        assert_eq!(a.1, b.1, "frame {k} of the daemon's");
    }
    sent.len()
}
