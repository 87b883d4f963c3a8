//! Shared by the vcan integration tests (tests/vcan_*.rs): which interface to use, and the
//! rule that decides what a test does where SocketCAN is missing.
//!
//! The tests need a real CAN interface. `tools/test-all` runs them in a VM (or a network
//! namespace) that has vcan and sets `TVGW_VCAN` to the interface to use and
//! `TVGW_VCAN_IFACES` to all of them. Without `TVGW_VCAN` a test prints that it did not run
//! and passes, but only outside CI or when `TVGW_VCAN_DEFERRED` says that the vcan step of
//! `tools/test-all` runs it afterwards; under `CI` otherwise it fails, so that no vcan test
//! is ever skipped without notice.

#![allow(dead_code)]

/// The interface a vcan test uses, or `None` (after saying so) when it cannot run here.
pub fn iface(test: &str) -> Option<String> {
    match std::env::var("TVGW_VCAN") {
        Ok(v) if !v.trim().is_empty() => Some(v.trim().to_string()),
        _ => {
            let deferred = std::env::var_os("TVGW_VCAN_DEFERRED").is_some();
            if std::env::var_os("CI").is_some() && !deferred {
                panic!(
                    "{test}: TVGW_VCAN is not set under CI: the vcan tests must run through \
                     tools/test-all (tools/vcan-vm), not be skipped"
                );
            }
            eprintln!(
                "{test}: NOT RUN: no CAN interface (TVGW_VCAN unset){}",
                if deferred {
                    "; the vcan step of tools/test-all runs it"
                } else {
                    "; run tools/test-all or tools/vcan-vm"
                }
            );
            None
        }
    }
}

/// Every interface the harness made (at least the one from [`iface`]).
pub fn ifaces(test: &str) -> Option<Vec<String>> {
    let first = iface(test)?;
    let all: Vec<String> = std::env::var("TVGW_VCAN_IFACES")
        .unwrap_or_default()
        .split_whitespace()
        .map(str::to_string)
        .collect();
    Some(if all.is_empty() { vec![first] } else { all })
}

/// Skip the rest of a test (returning from it) when it cannot run here.
#[macro_export]
macro_rules! vcan_iface {
    ($name:expr) => {
        match vcan_support::iface($name) {
            Some(i) => i,
            None => return,
        }
    };
}

use std::collections::HashMap;
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use tvgw::can::candump::{Reader, Record};

/// The tvgw binary under test. The first call reads it once: in the VM the binary comes over
/// 9p, and its first page faults in the middle of a real-time run would stall the process
/// for seconds; read once, every page is in the guest's page cache.
pub fn tvgw() -> &'static str {
    static WARM: std::sync::Once = std::sync::Once::new();
    let path = env!("CARGO_BIN_EXE_tvgw");
    WARM.call_once(|| {
        let _ = std::fs::read(path);
    });
    path
}

/// A directory for sockets and logs that is local to the machine running the test (in the
/// VM, /tmp is the host's over 9p, where Unix sockets do not work).
pub fn local_tempdir() -> tempfile::TempDir {
    match Path::new("/dev/shm") {
        p if p.is_dir() => tempfile::tempdir_in(p).unwrap(),
        _ => tempfile::tempdir().unwrap(),
    }
}

/// Timing is emulated (QEMU TCG): real-time assertions get their documented slack.
pub fn emulated() -> bool {
    std::env::var("TVGW_VCAN_ACCEL").is_ok_and(|a| a == "tcg")
}

/// A child process that is killed (and reaped) if the test ends without waiting for it.
pub struct Proc {
    pub name: String,
    pub child: Option<Child>,
}

impl Proc {
    /// Spawn `cmd` with stdout and stderr into `dir/name.out` / `dir/name.err`.
    pub fn spawn(name: &str, dir: &Path, cmd: &mut Command) -> Proc {
        let out = File::create(dir.join(format!("{name}.out"))).unwrap();
        let err = File::create(dir.join(format!("{name}.err"))).unwrap();
        let child = cmd
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name}: {e}"));
        Proc {
            name: name.to_string(),
            child: Some(child),
        }
    }

    pub fn pid(&self) -> i32 {
        self.child.as_ref().map_or(0, |c| c.id() as i32)
    }

    /// Send a signal.
    pub fn signal(&self, sig: i32) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(self.pid(), sig) };
    }

    /// Wait at most `limit`; panics (after killing it) when it did not end in time.
    pub fn wait(&mut self, limit: Duration) -> ExitStatus {
        let start = Instant::now();
        let child = self.child.as_mut().expect("waited twice");
        loop {
            if let Some(st) = child.try_wait().unwrap() {
                self.child = None;
                return st;
            }
            if start.elapsed() > limit {
                let _ = child.kill();
                let _ = child.wait();
                self.child = None;
                panic!("{} did not finish within {limit:?}", self.name);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(c) = &mut self.child {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// `candump -L IFACE > dir/candump.log`, given time to open its socket.
pub fn candump(iface: &str, dir: &Path) -> (Proc, PathBuf) {
    let path = dir.join("candump.log");
    let file = File::create(&path).unwrap();
    let child = Command::new("candump")
        // A large receive buffer (-r, SO_RCVBUFFORCE as root): a listener that is descheduled
        // for a while must not drop frames, or the counter checks would blame the sender.
        .args(["-L", "-r", "8388608", iface])
        .stdin(Stdio::null())
        .stdout(file)
        .stderr(Stdio::null())
        .spawn()
        .expect("candump (can-utils) must be installed for the vcan tests");
    std::thread::sleep(Duration::from_millis(if emulated() { 800 } else { 200 }));
    (
        Proc {
            name: "candump".into(),
            child: Some(child),
        },
        path,
    )
}

/// Every record of a candump -L log; a malformed line fails the test.
pub fn read_log(path: &Path) -> Vec<Record> {
    let f = File::open(path).unwrap();
    Reader::new(BufReader::new(f))
        .map(|r| r.unwrap_or_else(|e| panic!("{}: {e}", path.display())))
        .collect()
}

/// A trace CSV: column name -> values.
pub fn read_trace(path: &Path) -> HashMap<String, Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .expect("header")
        .split(',')
        .map(str::to_string)
        .collect();
    let mut cols: HashMap<String, Vec<f64>> =
        header.iter().map(|h| (h.clone(), Vec::new())).collect();
    for l in lines {
        for (h, v) in header.iter().zip(l.split(',')) {
            cols.get_mut(h).unwrap().push(v.parse().unwrap_or(f64::NAN));
        }
    }
    cols
}
