//! Shared by the vcan integration tests (tests/vcan_*.rs, tests/*_vcan_*.rs): which interface
//! to use, the rule that decides what a test does where SocketCAN is missing, the run
//! directory and the processes; [`timing`] holds the timing limits every test asserts and
//! [`latency`] the input-to-torque latency measured on the bus.
//!
//! The tests need a real CAN interface. `tools/test-all` runs them in a VM (or a network
//! namespace) that has vcan and sets `TVGW_VCAN` to the interface to use and
//! `TVGW_VCAN_IFACES` to all of them. Without `TVGW_VCAN` a test prints that it did not run
//! and passes, but only outside CI or when `TVGW_VCAN_DEFERRED` says that the vcan step of
//! `tools/test-all` runs it afterwards; under `CI` otherwise it fails, so that no vcan test
//! is ever skipped without notice.

#![allow(dead_code)]

pub mod latency;
pub mod timing;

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

/// The directory of one test's run: sockets, captures, records, traces, process output.
///
/// It lives on a tmpfs of the machine running the test (/dev/shm): in the VM, /tmp is the
/// host's over 9p, where Unix sockets do not work, and under virtual time a process that
/// writes a file there waits on the host and counts that wait as its own time. When the test
/// ends (passed or failed) and `TVGW_VCAN_ARTIFACTS` names a directory, the files are copied
/// into `TVGW_VCAN_ARTIFACTS/<test>/`, off the clock.
pub struct RunDir {
    dir: tempfile::TempDir,
    test: String,
}

impl RunDir {
    pub fn path(&self) -> &Path {
        self.dir.path()
    }
}

impl Drop for RunDir {
    fn drop(&mut self) {
        let Some(out) = std::env::var_os("TVGW_VCAN_ARTIFACTS") else {
            return;
        };
        let dest = Path::new(&out).join(&self.test);
        let copied = std::fs::create_dir_all(&dest).and_then(|()| {
            for e in std::fs::read_dir(self.dir.path())? {
                let e = e?;
                if e.file_type()?.is_file() {
                    std::fs::copy(e.path(), dest.join(e.file_name()))?;
                }
            }
            Ok(())
        });
        if let Err(e) = copied {
            eprintln!(
                "{}: cannot copy the run's files to {}: {e}",
                self.test,
                dest.display()
            );
        }
    }
}

/// A fresh [`RunDir`] for `test`.
pub fn run_dir(test: &str) -> RunDir {
    let dir = match Path::new("/dev/shm") {
        p if p.is_dir() => tempfile::tempdir_in(p).unwrap(),
        _ => tempfile::tempdir().unwrap(),
    };
    RunDir {
        dir,
        test: test.to_string(),
    }
}

/// The `[gateway]` settings of a deployment with a 5 ms deadline to keep, as
/// tools/tvgw.service allows them: the cycle thread at SCHED_FIFO, all memory locked.
pub const DEPLOYED_CONFIG: &str = "[gateway]\nrt_priority = 50\nmlockall = true\n";

/// `tvgw run --iface IFACE --json-summary --config DIR/gateway.toml` ([`DEPLOYED_CONFIG`]):
/// the daemon under test, configured as deployed. The caller adds what else it needs.
pub fn gateway(iface: &str, dir: &Path) -> Command {
    let mut c = Command::new(tvgw());
    c.args(["run", "--iface", iface, "--json-summary"])
        .arg("--config")
        .arg(deployed_config(dir));
    c
}

/// [`DEPLOYED_CONFIG`] written to `dir/gateway.toml`.
pub fn deployed_config(dir: &Path) -> PathBuf {
    let p = dir.join("gateway.toml");
    std::fs::write(&p, DEPLOYED_CONFIG).unwrap();
    p
}

/// Run `cmd` as test equipment, at the lowest CPU priority (nice 19): the simulated vehicle and
/// the bus listener stand for other nodes of the network, which on a vehicle have CPUs of
/// their own. Sharing the VM's one vCPU with the gateway, they must not preempt it; at nice
/// 19 every wake-up of the gateway's threads preempts them. (They use a small share of the
/// CPU, so they keep their own timing: the vehicle's slip is asserted to be zero.)
pub fn equipment(cmd: &mut Command) -> &mut Command {
    use std::os::unix::process::CommandExt;
    // SAFETY: setpriority(2) is async-signal-safe; it runs in the child before exec.
    unsafe {
        cmd.pre_exec(|| {
            if libc::setpriority(libc::PRIO_PROCESS, 0, 19) == 0 {
                Ok(())
            } else {
                Err(std::io::Error::last_os_error())
            }
        })
    }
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

/// `candump -L IFACE > dir/candump.log`, once it listens.
pub fn candump(iface: &str, dir: &Path) -> (Proc, PathBuf) {
    let path = dir.join("candump.log");
    let file = File::create(&path).unwrap();
    let child = equipment(&mut Command::new("candump"))
        // A large receive buffer (-r, SO_RCVBUFFORCE as root): a listener that is descheduled
        // for a while must not drop frames, or the counter checks would blame the sender.
        .args(["-L", "-r", "8388608", iface])
        .stdin(Stdio::null())
        .stdout(file)
        .stderr(Stdio::null())
        .spawn()
        .expect("candump (can-utils) must be installed for the vcan tests");
    let p = Proc {
        name: "candump".into(),
        child: Some(child),
    };
    wait_listening(&p);
    (p, path)
}

/// Wait until `p` has a socket open and sleeps (candump in its select loop). A fixed delay
/// would not do: under virtual time the guest's clock runs on while a process loads from
/// the host.
fn wait_listening(p: &Proc) {
    let pid = p.pid();
    let start = Instant::now();
    loop {
        let has_socket = std::fs::read_dir(format!("/proc/{pid}/fd"))
            .map(|d| {
                d.flatten().any(|e| {
                    std::fs::read_link(e.path())
                        .is_ok_and(|l| l.to_string_lossy().starts_with("socket:"))
                })
            })
            .unwrap_or(false);
        let sleeping = std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .ok()
            .and_then(|s| {
                s.rsplit(')')
                    .next()
                    .map(|r| r.trim_start().starts_with('S'))
            })
            .unwrap_or(false);
        if has_socket && sleeping {
            return;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "{} never started listening",
            p.name
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Plant steps that `tvgw sim-ecu` let slip behind the clock, from its summary on stderr.
pub fn sim_slipped(sim_err: &str) -> u64 {
    sim_err
        .split("slipped ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no slip figure in the sim-ecu summary: {sim_err}"))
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
