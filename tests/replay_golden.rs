//! Golden replay: `tests/golden/step_steer.log` is what `tvgw run --record` wrote during a
//! step steer driven by `tvgw sim-ecu` over vcan (tools/record-golden; 1.5 s, the gateway
//! starting up, correcting, going DEGRADED when the vehicle stopped sending, then the
//! controlled stop). Replaying its input frames through today's gateway must give the very
//! frames the daemon sent then: torque requests (after quantisation, and bit for bit with
//! counter and CRC) and status frames. A difference means the gateway, the controller or
//! the DBC now behaves differently on the same bus traffic; if that is intended, re-record
//! with tools/record-golden and say why in the commit.

use std::fs::File;
use std::io::BufReader;
use std::path::Path;
use std::process::Command;

use tvgw::can::candump::{Reader, Record};
use tvgw::can::map::{Output, SignalMap};
use tvgw::can::{e2e, Network};

const GOLDEN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/step_steer.log");

fn read(path: &Path) -> Vec<Record> {
    Reader::new(BufReader::new(File::open(path).unwrap()))
        .map(|r| r.unwrap_or_else(|e| panic!("{}: {e}", path.display())))
        .collect()
}

fn own_ids() -> Vec<u32> {
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    Output::ALL
        .iter()
        .map(|&o| net.messages[map.output(o).message].id)
        .collect()
}

#[test]
fn golden_log_replays_to_the_frames_the_daemon_sent() {
    let dir = tempfile::tempdir().unwrap();
    let out_path = dir.path().join("replayed.log");
    let out = Command::new(env!("CARGO_BIN_EXE_tvgw"))
        .args([
            "replay",
            GOLDEN,
            // The controller and the settings tools/record-golden runs.
            "--controller",
            "mpc-coupled",
            "--config",
            concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/step_steer.toml"),
            "-o",
            out_path.to_str().unwrap(),
            "--check",
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("{err}");
    assert!(
        out.status.success(),
        "the replay no longer reproduces the golden log (re-record with tools/record-golden \
         if the change is intended):\n{err}"
    );

    // Bit for bit: every frame tvgw sent, in order, with its cycle time.
    let own = own_ids();
    let recorded: Vec<(u64, u32, Vec<u8>)> = read(Path::new(GOLDEN))
        .into_iter()
        .filter(|r| r.iface != "tvgw-stop" && own.contains(&r.frame.raw_id()))
        .map(|r| (r.t_us, r.frame.raw_id(), r.frame.data().to_vec()))
        .collect();
    let replayed: Vec<(u64, u32, Vec<u8>)> = read(&out_path)
        .into_iter()
        .map(|r| (r.t_us, r.frame.raw_id(), r.frame.data().to_vec()))
        .collect();
    assert!(
        recorded.len() > 5 * 200,
        "{} recorded frames",
        recorded.len()
    );
    assert_eq!(recorded.len(), replayed.len());
    for (i, (a, b)) in recorded.iter().zip(&replayed).enumerate() {
        assert_eq!(a, b, "frame {i} of the daemon's output");
    }
}

#[test]
fn golden_log_is_a_valid_capture() {
    // Every input frame in the golden log passes its E2E check (the sim-ecu sent them), and
    // the log holds the start of the controlled stop.
    let net = Network::embedded();
    let recs = read(Path::new(GOLDEN));
    let mut inputs = 0;
    for r in &recs {
        if r.iface == "tvgw-stop" {
            continue;
        }
        let i = net
            .message_index(r.frame.raw_id(), r.frame.is_extended())
            .unwrap_or_else(|| panic!("unknown frame {:#x}", r.frame.raw_id()));
        e2e::verify(&net.messages[i], r.frame.data()).unwrap();
        inputs += 1;
    }
    assert!(inputs > 1000);
    assert_eq!(recs.iter().filter(|r| r.iface == "tvgw-stop").count(), 1);
    let t: Vec<u64> = recs.iter().map(|r| r.t_us).collect();
    assert!(
        t.windows(2).all(|w| w[1] + 100_000 >= w[0]),
        "time runs forward (the daemon's processing order)"
    );
}
