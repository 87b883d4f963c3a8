//! An in-process bus for tests and benchmarks: two (or more) nodes joined by channels, with
//! the semantics of a CAN bus that the daemon relies on (every frame a node sends reaches
//! every other node, in order, stamped with its arrival time), counted as a socket counts.
//! No kernel CAN needed. Its receive runs on the I/O runtime as a socket's does (a tokio
//! channel in place of the socket), so the benchmarks measure the same hand-over.

use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime};

use tokio::runtime::Handle;
use tokio::sync::mpsc::{unbounded_channel, UnboundedReceiver, UnboundedSender};
use tokio::task::JoinHandle;

use super::rx::Deliver;
use super::transport::{
    bump, BusCounters, BusCountersSnapshot, Received, Transport, TransportError,
};
use crate::can::CanFrame;

/// A frame in flight and the time it was put on the bus.
type Wire = (CanFrame, SystemTime);
/// Every node's inbox, by node index.
type Peers = Arc<Mutex<Vec<(usize, UnboundedSender<Wire>)>>>;

/// One node on a [`bus`].
pub struct Node {
    rx: tokio::sync::Mutex<UnboundedReceiver<Wire>>,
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
        let (tx, rx) = unbounded_channel();
        if let Ok(mut p) = peers.lock() {
            p.push((index, tx));
        }
        nodes.push(Node {
            rx: tokio::sync::Mutex::new(rx),
            peers: peers.clone(),
            index,
            poll,
            counters: BusCounters::default(),
        });
    }
    nodes
}

impl Node {
    /// The next frame; pending while none is there. Every other sender gone: pending forever
    /// (a bus with nobody else on it is silent, not broken).
    async fn recv_async(&self) -> Result<Received<CanFrame>, TransportError> {
        let mut rx = self.rx.lock().await;
        match rx.recv().await {
            Some((frame, rx_time)) => {
                bump(&self.counters.rx_frames);
                Ok(Received::Frame { frame, rx_time })
            }
            None => std::future::pending().await,
        }
    }
}

impl Transport for Node {
    fn recv(&self) -> Result<Option<Received<CanFrame>>, TransportError> {
        let rt = super::io::handle().map_err(|source| TransportError::Receive {
            iface: "loopback".into(),
            source,
        })?;
        let poll = self.poll;
        rt.block_on(async { tokio::time::timeout(poll, self.recv_async()).await })
            .ok()
            .transpose()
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

    fn spawn_receive(self: Arc<Self>, rt: &Handle, deliver: Deliver) -> JoinHandle<()> {
        rt.spawn(async move {
            let node = &*self;
            deliver.run(|| node.recv_async()).await;
        })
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
