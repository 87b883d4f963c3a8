//! The SocketCAN transport on a real (virtual) CAN interface: kernel filters, receive
//! timestamps, error frames and bus-off, and a full transmit queue. Runs where `TVGW_VCAN`
//! names a vcan interface (tools/test-all, tools/vcan-vm); see tests/vcan_support.

mod vcan_support;

use std::process::Command;
use std::time::{Duration, Instant, SystemTime};

use embedded_can::Frame as _;
use socketcan::{CanErrorFrame, CanFrame, CanSocket, Socket};
use tvgw::can::frame::{make_id, raw_id};
use tvgw::rt::socket::{BusOptions, CanBus, IdFilter};
use tvgw::rt::{Received, TransportError};

fn frame(id: u32, extended: bool, data: &[u8]) -> CanFrame {
    CanFrame::new(make_id(id, extended).unwrap(), data).unwrap()
}

fn opts(filters: Option<Vec<IdFilter>>, error_frames: bool) -> BusOptions {
    BusOptions {
        filters,
        error_frames,
        recv_own: false,
        recv_timeout: Some(Duration::from_millis(200)),
        fd: false,
    }
}

/// Everything that arrives until the socket is quiet for one receive timeout.
fn drain(bus: &CanBus) -> Vec<Received<CanFrame>> {
    let mut out = Vec::new();
    while let Some(r) = bus.recv::<CanFrame>().unwrap() {
        out.push(r);
    }
    out
}

fn ids(rx: &[Received<CanFrame>]) -> Vec<(u32, bool)> {
    rx.iter()
        .filter_map(|r| match r {
            Received::Frame { frame, .. } => Some((raw_id(frame.id()), frame.is_extended())),
            Received::Error { .. } => None,
        })
        .collect()
}

#[test]
fn kernel_filters_pass_only_the_subscribed_ids() {
    let iface = vcan_iface!("kernel_filters_pass_only_the_subscribed_ids");
    let subscribed = vec![
        IdFilter {
            id: 0x100,
            extended: false,
        },
        IdFilter {
            id: 0x1810_0100,
            extended: true,
        },
    ];
    let rx = CanBus::open(&iface, &opts(Some(subscribed), false)).unwrap();
    let all = CanBus::open(&iface, &opts(None, false)).unwrap();
    let tx = CanBus::open(&iface, &opts(Some(vec![]), false)).unwrap();
    let sent = [
        frame(0x101, false, &[1]),
        frame(0x100, false, &[2, 3]),
        frame(0x100, true, &[4]), // extended 0x100: another identifier
        frame(0x1810_0100, true, &[5; 8]),
        frame(0x0FF, false, &[]),
    ];
    for f in &sent {
        tx.send(f).unwrap();
    }
    assert_eq!(
        ids(&drain(&rx)),
        vec![(0x100, false), (0x1810_0100, true)],
        "filtered socket"
    );
    assert_eq!(ids(&drain(&all)).len(), sent.len(), "unfiltered socket");
    assert_eq!(
        ids(&drain(&tx)).len(),
        0,
        "a transmit-only socket receives nothing"
    );
    assert_eq!(tx.counters().snapshot().tx_frames, sent.len() as u64);
    assert_eq!(rx.counters().snapshot().rx_frames, 2);
}

#[test]
fn payloads_and_remote_frames_arrive_unchanged() {
    let iface = vcan_iface!("payloads_and_remote_frames_arrive_unchanged");
    let rx = CanBus::open(&iface, &opts(None, false)).unwrap();
    let tx = CanBus::open(&iface, &opts(Some(vec![]), false)).unwrap();
    let data = frame(0x7FF, false, &[0xDE, 0xAD, 0xBE, 0xEF, 0, 1, 2, 3]);
    let remote = CanFrame::new_remote(make_id(0x1FFF_FFFF, true).unwrap(), 3).unwrap();
    tx.send(&data).unwrap();
    tx.send(&remote).unwrap();
    let got = drain(&rx);
    assert_eq!(got.len(), 2);
    match (&got[0], &got[1]) {
        (Received::Frame { frame: a, .. }, Received::Frame { frame: b, .. }) => {
            assert_eq!(a.data(), data.data());
            assert_eq!(a.id(), data.id());
            assert!(b.is_remote_frame() && b.is_extended() && b.dlc() == 3);
        }
        other => panic!("expected two frames, got {other:?}"),
    }
}

#[test]
fn receive_timestamps_are_taken_by_the_kernel() {
    let iface = vcan_iface!("receive_timestamps_are_taken_by_the_kernel");
    let rx = CanBus::open(&iface, &opts(None, false)).unwrap();
    let tx = CanBus::open(&iface, &opts(Some(vec![]), false)).unwrap();
    let before = SystemTime::now();
    tx.send(&frame(0x123, false, &[1])).unwrap();
    // Read late on purpose: the timestamp must say when the frame arrived, not when it was read.
    std::thread::sleep(Duration::from_millis(50));
    let got = rx.recv::<CanFrame>().unwrap().expect("a frame");
    let read_at = SystemTime::now();
    let Received::Frame { rx_time, .. } = got else {
        panic!("expected a data frame, got {got:?}")
    };
    let after_send = rx_time
        .duration_since(before)
        .expect("stamped after the send began");
    let before_read = read_at
        .duration_since(rx_time)
        .expect("stamped before it was read");
    assert!(
        after_send < Duration::from_millis(20),
        "stamped {after_send:?} after the send"
    );
    assert!(
        before_read >= Duration::from_millis(45),
        "stamped only {before_read:?} before the read: a user-space timestamp?"
    );
}

#[test]
fn error_frames_are_reported_and_bus_off_is_counted() {
    let iface = vcan_iface!("error_frames_are_reported_and_bus_off_is_counted");
    let with = CanBus::open(&iface, &opts(None, true)).unwrap();
    let without = CanBus::open(&iface, &opts(None, false)).unwrap();
    // A CAN controller driver reports bus-off with an error frame; on vcan a raw socket can
    // inject one the same way.
    let raw = CanSocket::open(&iface).unwrap();
    let busoff = CanErrorFrame::new_error(libc::CAN_ERR_BUSOFF, &[]).unwrap();
    raw.write_frame(&CanFrame::Error(busoff)).unwrap();
    raw.write_frame(&frame(0x321, false, &[9])).unwrap();

    let got = drain(&with);
    assert_eq!(got.len(), 2, "{got:?}");
    match &got[0] {
        Received::Error { error, .. } => {
            assert!(error.bus_off, "{error:?}");
            assert!(!error.description.is_empty());
        }
        other => panic!("expected the error frame first, got {other:?}"),
    }
    assert_eq!(ids(&got), vec![(0x321, false)]);
    let c = with.counters().snapshot();
    assert_eq!((c.rx_error_frames, c.bus_off, c.rx_frames), (1, 1, 1));

    let quiet = drain(&without);
    assert_eq!(ids(&quiet), vec![(0x321, false)]);
    assert_eq!(quiet.len(), 1, "no error frames without the error filter");
}

#[test]
fn a_full_transmit_queue_is_enobufs_and_is_counted() {
    let Some(all) = vcan_support::ifaces("a_full_transmit_queue_is_enobufs_and_is_counted") else {
        return;
    };
    // A queueing discipline that drains slowly and holds little: the next frames find the
    // queue full, exactly as on a real controller whose bus is busy.
    let iface = all.last().unwrap().clone();
    let tc = |args: &[&str]| {
        let st = Command::new("tc")
            .args(args)
            .status()
            .expect("tc (iproute2) runs");
        assert!(st.success(), "tc {args:?} failed");
    };
    tc(&[
        "qdisc", "replace", "dev", &iface, "root", "tbf", "rate", "8kbit", "burst", "200", "limit",
        "100",
    ]);
    let tx = CanBus::open(&iface, &opts(Some(vec![]), false)).unwrap();
    let mut full = 0;
    let start = Instant::now();
    for i in 0..200u32 {
        match tx.send(&frame(0x200 + (i % 16), false, &[i as u8; 8])) {
            Ok(()) => {}
            Err(TransportError::QueueFull { iface: name }) => {
                assert_eq!(name, iface);
                full += 1;
            }
            Err(e) => panic!("unexpected send error: {e}"),
        }
    }
    // The sends alone: the `tc` process started below is no part of them (under virtual time
    // its start, loaded from the host, can take seconds of the guest's clock).
    let sending = start.elapsed();
    tc(&["qdisc", "del", "dev", &iface, "root"]);
    let c = tx.counters().snapshot();
    assert!(full > 100, "only {full} of 200 sends found the queue full");
    assert_eq!(c.tx_queue_full, full);
    assert_eq!(c.tx_frames + c.tx_queue_full, 200);
    assert_eq!(c.tx_errors, 0);
    assert!(
        sending < Duration::from_millis(100),
        "200 sends took {sending:?}: sends must not block"
    );
}
