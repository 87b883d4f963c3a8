//! `tvgw dbc`: what a DBC defines (messages, senders, cycle times, optionally every signal)
//! and its worst-case bus load with bit stuffing.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use tvgw::can::busload::{bus_load, message_load};
use tvgw::can::{ByteOrder, Network, Signal, ValueType};

/// Arguments of `tvgw dbc`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// DBC file (default: the embedded dbc/tvgw.dbc).
    #[arg(long, value_name = "FILE")]
    pub dbc: Option<PathBuf>,
    /// [bit/s] bus bit rate for the load figures.
    #[arg(long, default_value_t = 500_000, value_name = "BIT/S")]
    pub bitrate: u32,
    /// Also list every signal: layout, scaling, range, unit.
    #[arg(long)]
    pub signals: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.bitrate > 0, "--bitrate must be positive");
    let net = tvgw::config::load_dbc(args.dbc.as_deref())?;
    print!("{}", report(&net, f64::from(args.bitrate), args.signals));
    Ok(ExitCode::SUCCESS)
}

/// The listing as text.
pub fn report(net: &Network, bitrate: f64, signals: bool) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: {} messages, nodes: {}",
        net.source,
        net.messages.len(),
        if net.nodes.is_empty() {
            "-".to_string()
        } else {
            net.nodes.join(" ")
        }
    );
    let _ = writeln!(
        s,
        "{:<12} {:<22} {:>3} {:<14} {:>8} {:>9} {:>5} {:>7}",
        "ID", "MESSAGE", "DLC", "SENDER", "CYCLE", "FRAMES/S", "BITS", "LOAD"
    );
    for m in &net.messages {
        let id = if m.extended {
            format!("0x{:08X}x", m.id)
        } else {
            format!("0x{:03X}", m.id)
        };
        let cycle = m
            .cycle_time_ms
            .map_or_else(|| "-".to_string(), |c| format!("{c} ms"));
        let (fps, bits, load) = match message_load(m, bitrate) {
            Some(l) => (
                format!("{:.1}", l.frames_per_s),
                l.bits.to_string(),
                format!("{:.2} %", 100.0 * l.load),
            ),
            None => ("-".into(), "-".into(), "-".into()),
        };
        let _ = writeln!(
            s,
            "{id:<12} {:<22} {:>3} {:<14} {cycle:>8} {fps:>9} {bits:>5} {load:>7}",
            m.name, m.len, m.sender
        );
        if signals {
            for sig in &m.signals {
                signal_line(&mut s, sig);
            }
        }
    }
    let total = bus_load(net, bitrate);
    let _ = writeln!(
        s,
        "worst-case bus load at {:.0} kbit/s (bit stuffing: 55 + 10 n bits per 11-bit frame, 80 + 10 n per 29-bit frame): {:.1} frames/s, {:.0} bit/s, {:.1} %",
        bitrate / 1000.0,
        total.frames_per_s,
        total.bits_per_s,
        100.0 * total.load
    );
    if total.acyclic > 0 {
        let _ = writeln!(
            s,
            "{} message(s) without GenMsgCycleTime are not counted",
            total.acyclic
        );
    }
    s
}

/// One signal's line: layout, scaling, range, unit.
fn signal_line(s: &mut String, sig: &Signal) {
    let order = match sig.byte_order {
        ByteOrder::Intel => "@1",
        ByteOrder::Motorola => "@0",
    };
    let ty = match sig.value_type {
        ValueType::Unsigned => "+",
        ValueType::Signed => "-",
        ValueType::Float32 => " f32",
        ValueType::Float64 => " f64",
    };
    let range = if sig.has_range() {
        format!("[{} .. {}]", sig.min, sig.max)
    } else {
        "[-]".to_string()
    };
    let _ = writeln!(
        s,
        "    {:<22} {}|{}{order}{ty}  x{} {:+}  {range} {}",
        sig.name, sig.start_bit, sig.size, sig.factor, sig.offset, sig.unit
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_the_embedded_network() {
        let r = report(&Network::embedded(), 500_000.0, true);
        assert!(
            r.contains("WHEEL_SPEEDS") && r.contains("BRAKE_ECU") && r.contains("5 ms"),
            "{r}"
        );
        assert!(r.contains("51.6 %"), "{r}");
        assert!(
            r.contains("STEER_WHEEL_ANGLE") && r.contains("7|16@0-"),
            "{r}"
        );
    }
}
