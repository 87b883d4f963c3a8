//! `tvgw dbc`: what a DBC defines (messages, senders, cycle times, optionally every signal)
//! and its worst-case bus load with bit stuffing.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use tvgw::can::busload::{bus_load, message_load};
use tvgw::can::{ByteOrder, Message, Multiplex, Network, ValueType};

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
    let net = load_lenient(args.dbc.as_deref(), "dbc")?;
    print!("{}", report(&net, f64::from(args.bitrate), args.signals));
    Ok(ExitCode::SUCCESS)
}

/// The DBC at `path` (the embedded one without), loaded leniently: each message that cannot
/// be compiled is skipped with a warning naming it on stderr (`tvgw COMMAND: ...`).
pub fn load_lenient(path: Option<&std::path::Path>, command: &str) -> anyhow::Result<Network> {
    let Some(p) = path else {
        return Ok(Network::embedded());
    };
    let (net, warnings) = tvgw::config::load_dbc_lenient(p)?;
    super::args::warn_dbc(command, &warnings);
    Ok(net)
}

/// How a signal is multiplexed, for the listing: `M` for a multiplexor, `m<values> of
/// <multiplexor>` for a multiplexed signal (both for a cascaded one).
fn mux_label(m: &Message, i: usize) -> String {
    let sig = &m.signals[i];
    let mut parts = Vec::new();
    if sig.is_multiplexor {
        parts.push("M".to_string());
    }
    if let Multiplex::Multiplexed { switch, values } = &sig.multiplex {
        let v: Vec<String> = values
            .iter()
            .map(|&(lo, hi)| {
                if lo == hi {
                    lo.to_string()
                } else {
                    format!("{lo}-{hi}")
                }
            })
            .collect();
        parts.push(format!("m{} of {}", v.join(","), m.signals[*switch].name));
    }
    if parts.is_empty() {
        String::new()
    } else {
        format!("  [{}]", parts.join(", "))
    }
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
        "{:<12} {:<22} {:>3} {:<3} {:<14} {:>8} {:>9} {:>5} {:>7}",
        "ID", "MESSAGE", "LEN", "FMT", "SENDER", "CYCLE", "FRAMES/S", "BITS", "LOAD"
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
        let fmt = if m.fd { "FD" } else { "CAN" };
        let _ = writeln!(
            s,
            "{id:<12} {:<22} {:>3} {fmt:<3} {:<14} {cycle:>8} {fps:>9} {bits:>5} {load:>7}",
            m.name, m.len, m.sender
        );
        if signals {
            for i in 0..m.signals.len() {
                signal_line(&mut s, m, i);
            }
        }
    }
    let total = bus_load(net, bitrate);
    let _ = writeln!(
        s,
        "worst-case bus load at {:.0} kbit/s (bit stuffing: 55 + 10 n bits per 11-bit frame, 80 + 10 n per 29-bit frame; CAN FD frames with every bit at this rate): {:.1} frames/s, {:.0} bit/s, {:.1} %",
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
fn signal_line(s: &mut String, m: &Message, i: usize) {
    let sig = &m.signals[i];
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
        "    {:<22} {}|{}{order}{ty}  x{} {:+}  {range} {}{}",
        sig.name,
        sig.start_bit,
        sig.size,
        sig.factor,
        sig.offset,
        sig.unit,
        mux_label(m, i)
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
