//! `--record`: what the daemon received and sent, as a `candump -L` log.
//!
//! Lines are written in the order the cycle thread processed them: the frames fed to the
//! gateway before a cycle (stamped with their receive time), then the frames that cycle sent
//! (stamped with the cycle time passed to the gateway, which is what `tvgw replay` needs to
//! reproduce the cycle). Each frame is written under the interface name of its bus, received
//! and sent ones alike (candump -L does not mark direction; the sender is the DBC's). The file is written
//! by a thread of its own: a full queue drops lines (counted), never delays a cycle.
//!
//! The one event that changes the gateway's behaviour without a frame, the start of the
//! controlled stop (SIGINT/SIGTERM), is logged as an empty frame with identifier 0 on the
//! pseudo-interface [`STOP_MARKER_IFACE`], at the time of the cycle that began it: candump
//! tools read it as one more frame of an unknown interface, and `tvgw replay` requests the
//! stop there, as the daemon did.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;

use crate::can::candump::{Line, STOP_MARKER_IFACE};
use crate::can::{Bus, CanFrame};

/// One log line, formatted on the writer thread.
#[derive(Clone, Copy, Debug)]
struct Entry {
    /// [us] since the Unix epoch, in the daemon's timebase.
    t_us: u64,
    bus: Bus,
    frame: CanFrame,
    /// The controlled stop begins here (the frame is ignored).
    stop: bool,
}

/// The sending half, owned by the cycle thread.
#[derive(Debug)]
pub struct Recorder {
    tx: SyncSender<Entry>,
    dropped: Arc<AtomicU64>,
}

impl Recorder {
    /// Queue one line, a frame of `bus`; a full queue drops it.
    pub fn push(&self, t_us: u64, bus: Bus, frame: &CanFrame) {
        self.send(Entry {
            t_us,
            bus,
            frame: *frame,
            stop: false,
        });
    }

    /// Mark the start of the controlled stop.
    pub fn push_stop(&self, t_us: u64) {
        self.send(Entry {
            t_us,
            bus: Bus::MAIN,
            frame: CanFrame::default(),
            stop: true,
        });
    }

    fn send(&self, e: Entry) {
        match self.tx.try_send(e) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// The writer thread; [`RecordWriter::finish`] flushes and reports.
#[derive(Debug)]
pub struct RecordWriter {
    handle: JoinHandle<io::Result<u64>>,
    dropped: Arc<AtomicU64>,
}

/// Open `path` and start the writer, for a network of one bus on `iface`.
pub fn start(path: &Path, iface: &str, queue: usize) -> io::Result<(Recorder, RecordWriter)> {
    start_buses(path, vec![iface.to_string()], queue)
}

/// Open `path` and start the writer; bus `k`'s frames are written under `ifaces[k]`.
pub fn start_buses(
    path: &Path,
    ifaces: Vec<String>,
    queue: usize,
) -> io::Result<(Recorder, RecordWriter)> {
    let file = File::create(path)?;
    let (tx, rx) = sync_channel(queue.max(1));
    let dropped = Arc::new(AtomicU64::new(0));
    let handle = std::thread::Builder::new()
        .name("tvgw-record".into())
        .spawn(move || writer(rx, BufWriter::new(file), &ifaces))?;
    Ok((
        Recorder {
            tx,
            dropped: dropped.clone(),
        },
        RecordWriter { handle, dropped },
    ))
}

fn writer(rx: Receiver<Entry>, mut w: BufWriter<File>, ifaces: &[String]) -> io::Result<u64> {
    let mut n = 0;
    // Ends when the cycle thread drops its Recorder.
    for e in rx {
        let iface = match ifaces.get(e.bus.index()) {
            _ if e.stop => STOP_MARKER_IFACE,
            Some(i) => i.as_str(),
            // Not a bus of the network: the gateway counts such frames; keep them visible.
            None => "unknown-bus",
        };
        writeln!(
            w,
            "{}",
            Line {
                t_us: e.t_us,
                iface,
                frame: &e.frame,
            }
        )?;
        n += 1;
    }
    w.flush()?;
    w.get_ref().sync_all()?;
    Ok(n)
}

impl RecordWriter {
    /// Wait for the writer (after the Recorder is dropped); lines written and dropped.
    pub fn finish(self) -> io::Result<(u64, u64)> {
        let written = self
            .handle
            .join()
            .map_err(|_| io::Error::other("the record writer thread panicked"))??;
        Ok((written, self.dropped.load(Ordering::Relaxed)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writer_keeps_the_order_and_flushes_on_finish() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rec.log");
        let (rec, w) = start(&path, "can0", 16).unwrap();
        for i in 0..10u8 {
            rec.push(
                u64::from(i) * 5000,
                Bus::MAIN,
                &CanFrame::new(0x100, false, &[i]).unwrap(),
            );
        }
        rec.push_stop(50_000);
        drop(rec);
        assert_eq!(w.finish().unwrap(), (11, 0));
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 11);
        assert_eq!(lines[3], "(0.015000) can0 100#03");
        assert_eq!(lines[10], "(0.050000) tvgw-stop 000#");
    }

    #[test]
    fn each_frame_is_written_under_its_bus_interface() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rec.log");
        let (rec, w) = start_buses(&path, vec!["vcan0".into(), "vcan1".into()], 16).unwrap();
        let f = CanFrame::new(0x100, false, &[1]).unwrap();
        rec.push(0, Bus(1), &f);
        rec.push(5000, Bus(0), &f);
        rec.push(10_000, Bus(2), &f);
        drop(rec);
        assert_eq!(w.finish().unwrap(), (3, 0));
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines,
            [
                "(0.000000) vcan1 100#01",
                "(0.005000) vcan0 100#01",
                "(0.010000) unknown-bus 100#01"
            ]
        );
    }
}
