//! `--record`: what the daemon received and sent, as a `candump -L` log.
//!
//! Lines are written in the order the cycle thread processed them: the frames fed to the
//! pipeline before a cycle (stamped with their receive time), then the frames that cycle sent
//! (stamped with the cycle time passed to the pipeline, which is what `tvgw replay` needs to
//! reproduce the cycle). Received frames are written under the interface name, sent ones
//! too (candump -L does not mark direction; the sender is the DBC's). The file is written
//! by a thread of its own: a full queue drops lines (counted), never delays a cycle.
//!
//! The one event that changes the pipeline's behaviour without a frame, the start of the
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

use crate::can::CanFrame;

/// The pseudo-interface of the stop marker line.
pub const STOP_MARKER_IFACE: &str = "tvgw-stop";

/// One log line, formatted on the writer thread.
#[derive(Clone, Copy, Debug)]
pub struct Entry {
    /// [us] since the Unix epoch, in the daemon's timebase.
    pub t_us: u64,
    pub frame: CanFrame,
    /// The controlled stop begins here (the frame is ignored).
    pub stop: bool,
}

/// Write one `candump -L` line: `(1700000000.123456) vcan0 0A0#0102...`.
pub fn write_line<W: Write + ?Sized>(
    w: &mut W,
    iface: &str,
    t_us: u64,
    f: &CanFrame,
) -> io::Result<()> {
    write!(
        w,
        "({}.{:06}) {} ",
        t_us / 1_000_000,
        t_us % 1_000_000,
        iface
    )?;
    let id = if f.is_error() {
        f.raw_id() | crate::can::frame::CAN_ERR_FLAG
    } else {
        f.raw_id()
    };
    if f.is_extended() || f.is_error() {
        write!(w, "{id:08X}#")?;
    } else {
        write!(w, "{id:03X}#")?;
    }
    if f.is_remote() {
        write!(w, "R")?;
        if f.dlc() > 0 {
            write!(w, "{}", f.dlc())?;
        }
    } else {
        for b in f.data() {
            write!(w, "{b:02X}")?;
        }
    }
    writeln!(w)
}

/// The sending half, owned by the cycle thread.
#[derive(Debug)]
pub struct Recorder {
    tx: SyncSender<Entry>,
    dropped: Arc<AtomicU64>,
}

impl Recorder {
    /// Queue one line; a full queue drops it.
    pub fn push(&self, t_us: u64, frame: &CanFrame) {
        self.send(Entry {
            t_us,
            frame: *frame,
            stop: false,
        });
    }

    /// Mark the start of the controlled stop.
    pub fn push_stop(&self, t_us: u64) {
        self.send(Entry {
            t_us,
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

/// Open `path` and start the writer.
pub fn start(path: &Path, iface: &str, queue: usize) -> io::Result<(Recorder, RecordWriter)> {
    let file = File::create(path)?;
    let (tx, rx) = sync_channel(queue.max(1));
    let dropped = Arc::new(AtomicU64::new(0));
    let iface = iface.to_string();
    let handle = std::thread::Builder::new()
        .name("tvgw-record".into())
        .spawn(move || writer(rx, BufWriter::new(file), &iface))?;
    Ok((
        Recorder {
            tx,
            dropped: dropped.clone(),
        },
        RecordWriter { handle, dropped },
    ))
}

fn writer(rx: Receiver<Entry>, mut w: BufWriter<File>, iface: &str) -> io::Result<u64> {
    let mut n = 0;
    // Ends when the cycle thread drops its Recorder.
    for e in rx {
        if e.stop {
            write_line(&mut w, STOP_MARKER_IFACE, e.t_us, &CanFrame::default())?;
        } else {
            write_line(&mut w, iface, e.t_us, &e.frame)?;
        }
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

    fn line(f: &CanFrame, t_us: u64) -> String {
        let mut v = Vec::new();
        write_line(&mut v, "vcan0", t_us, f).unwrap();
        String::from_utf8(v).unwrap()
    }

    #[test]
    fn lines_are_candump_l() {
        let f = CanFrame::new(0xA0, false, &[1, 0xAB, 0, 0xFF]).unwrap();
        assert_eq!(
            line(&f, 1_700_000_000_012_345),
            "(1700000000.012345) vcan0 0A0#01AB00FF\n"
        );
        let e = CanFrame::new(0x1234_5678, true, &[]).unwrap();
        assert_eq!(line(&e, 5), "(0.000005) vcan0 12345678#\n");
        let r = CanFrame::new_remote(0x7FF, false, 3).unwrap();
        assert_eq!(line(&r, 0), "(0.000000) vcan0 7FF#R3\n");
    }

    #[test]
    fn writer_keeps_the_order_and_flushes_on_finish() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rec.log");
        let (rec, w) = start(&path, "can0", 16).unwrap();
        for i in 0..10u8 {
            rec.push(
                u64::from(i) * 5000,
                &CanFrame::new(0x100, false, &[i]).unwrap(),
            );
        }
        drop(rec);
        assert_eq!(w.finish().unwrap(), (10, 0));
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 10);
        assert_eq!(lines[3], "(0.015000) can0 100#03");
    }
}
