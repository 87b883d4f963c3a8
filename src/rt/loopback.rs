//! An in-process bus for tests and benchmarks: two (or more) nodes joined by channels, with
//! the semantics of a CAN bus that the daemon relies on (every frame a node sends reaches
//! every other node, in order, stamped with its arrival time), counted as a socket counts.
//! No kernel CAN needed.

use std::sync::mpsc::{channel, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime};

use super::transport::{
    bump, BusCounters, BusCountersSnapshot, Received, Transport, TransportError,
};
use crate::can::CanFrame;

/// A frame in flight and the time it was put on the bus.
type Wire = (CanFrame, SystemTime);
/// Every node's inbox, by node index.
type Peers = Arc<Mutex<Vec<(usize, Sender<Wire>)>>>;

/// One node on a [`bus`].
pub struct Node {
    rx: Mutex<Receiver<Wire>>,
    peers: Peers,
    index: usize,
    poll: Duration,
    counters: BusCounters,
}

/// A bus of `n` nodes; `recv` on each blocks for at most `poll`.
pub fn bus(n: usize, poll: Duration) -> Vec<Node> {
    let peers: Peers = Arc::new(Mutex::new(Vec::with_capacity(n)));
    let mut nodes = Vec::with_capacity(n);
    for index in 0..n {
        let (tx, rx) = channel();
        if let Ok(mut p) = peers.lock() {
            p.push((index, tx));
        }
        nodes.push(Node {
            rx: Mutex::new(rx),
            peers: peers.clone(),
            index,
            poll,
            counters: BusCounters::default(),
        });
    }
    nodes
}

impl Transport for Node {
    fn recv(&self) -> Result<Option<Received<CanFrame>>, TransportError> {
        let rx = self.rx.lock().map_err(|_| TransportError::Receive {
            iface: "loopback".into(),
            source: std::io::Error::other("poisoned"),
        })?;
        match rx.recv_timeout(self.poll) {
            Ok((frame, rx_time)) => {
                bump(&self.counters.rx_frames);
                Ok(Some(Received::Frame { frame, rx_time }))
            }
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => {
                std::thread::sleep(self.poll);
                Ok(None)
            }
        }
    }

    fn send(&self, frame: &CanFrame) -> Result<(), TransportError> {
        let now = SystemTime::now();
        let peers = self.peers.lock().map_err(|_| TransportError::Send {
            iface: "loopback".into(),
            source: std::io::Error::other("poisoned"),
        })?;
        for (i, p) in peers.iter() {
            if *i != self.index {
                // A node that has gone away just misses the frame, as on a bus.
                let _ = p.send((*frame, now));
            }
        }
        bump(&self.counters.tx_frames);
        Ok(())
    }

    fn counters(&self) -> BusCountersSnapshot {
        self.counters.snapshot()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_other_node_gets_each_frame_in_order() {
        let nodes = bus(3, Duration::from_millis(10));
        for i in 0..3u8 {
            nodes[0]
                .send(&CanFrame::new(0x10, false, &[i]).unwrap())
                .unwrap();
        }
        for n in &nodes[1..] {
            for i in 0..3u8 {
                match n.recv().unwrap() {
                    Some(Received::Frame { frame, .. }) => assert_eq!(frame.data(), &[i]),
                    other => panic!("{other:?}"),
                }
            }
        }
        assert!(nodes[0].recv().unwrap().is_none(), "no echo to the sender");
        assert_eq!(nodes[0].counters().tx_frames, 3);
        assert_eq!(nodes[2].counters().rx_frames, 3);
    }
}
