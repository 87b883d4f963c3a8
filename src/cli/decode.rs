//! `tvgw decode`: a `candump -L` log in, one JSON object per frame out.
//!
//! `{"t": 1436509052.249713, "iface": "vcan0", "id": 291, "extended": false, "name":
//! "WHEEL_SPEEDS", "signals": {"WHEEL_SPEED_FL": 12.34, ...}}`: physical values (factor and
//! offset applied, not value-table labels); `"name": null` and no signals for identifiers the
//! DBC does not know. Protected messages also get `"e2e": "ok"` or the reason the check failed
//! (`"e2e": "none"` for a message the map declares without E2E): their scheme from `--map`
//! where it names one (only its E2E declarations are used), else tvgw's own where the message
//! has COUNTER and CHECKSUM; remote and error frames are marked `"remote": true` / `"error_frame":
//! true`, CAN FD frames `"fd": true` and their `"fd_flags"` (BRS 1, ESI 2, FDF 4); a frame too
//! short for its message gets `"decode_error"`. The DBC is loaded leniently: a message it
//! cannot compile is skipped with a warning naming it on stderr. A map with `[buses]` brings
//! its own DBCs (each loaded as leniently): each line's interface names its bus
//! (the map's `iface`, or `--bus NAME=IFACE`), the message is looked up on that bus, and the
//! object carries `"bus"`; a line of another interface decodes as an unknown frame. Malformed lines go to
//! stderr with their line number and are skipped; the exit status is then 1.

use std::fs::File;
use std::io::{self, BufRead, BufReader, BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use tvgw::can::candump::{Reader, Record};
use tvgw::can::e2e::Scheme;
use tvgw::can::map::SignalMap;
use tvgw::can::map_buses;
use tvgw::can::{Bus, Message, Multiplex, Network, Signal, ValueType};

/// Arguments of `tvgw decode`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// DBC file to decode with (default: the embedded dbc/tvgw.dbc).
    #[arg(long, value_name = "FILE")]
    pub dbc: Option<PathBuf>,
    /// Signal map whose `[messages]` E2E schemes to check frames with (default: tvgw's own
    /// scheme on messages with COUNTER and CHECKSUM).
    #[arg(long, value_name = "FILE")]
    pub map: Option<PathBuf>,
    /// The interface of a bus the map's `[buses]` names (repeatable), over the map's `iface`.
    #[arg(long = "bus", value_name = "NAME=IFACE")]
    pub buses: Vec<String>,
    /// `candump -L` log to read; standard input when absent or `-`.
    #[arg(value_name = "LOG")]
    pub log: Option<PathBuf>,
}

/// Each message's E2E scheme: the map's where it has one, else tvgw's own where the message
/// carries it.
fn schemes(net: &Network, map: Option<&SignalMap>) -> Vec<Option<Scheme>> {
    (0..net.messages.len())
        .map(|i| {
            map.and_then(|m| m.e2e(i).copied())
                .or_else(|| Scheme::tvgw(&net.messages[i]).ok())
        })
        .collect()
}

/// The network and the map of `args`, with each bus's interface when the map has several
/// buses (else empty: every interface is the one bus).
fn network(args: &Args) -> anyhow::Result<(Network, Option<SignalMap>, Vec<String>)> {
    // Wheel speeds in linear units need a radius; the E2E schemes do not depend on it.
    let radius = tvgw::config::Config::embedded().vehicle.wheel_radius_m;
    if let Some(p) = &args.map {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))?;
        if !map_buses::declared(&text, &p.display().to_string())?.is_empty() {
            let (net, map) =
                super::args::load_network(args.dbc.as_deref(), Some(p), radius, "decode")?;
            let ifaces = tvgw::config::bus_ifaces(&net, None, &args.buses)?;
            return Ok((net, Some(map), ifaces));
        }
    }
    let net = super::dbc::load_lenient(args.dbc.as_deref(), "decode")?;
    let map = match &args.map {
        Some(p) => Some(tvgw::config::load_map(Some(p), &net, radius)?),
        None => None,
    };
    Ok((net, map, Vec::new()))
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let (net, map, ifaces) = network(&args)?;
    let schemes = schemes(&net, map.as_ref());
    let input: Box<dyn BufRead> = match &args.log {
        Some(p) if p.as_os_str() != "-" => {
            let f = File::open(p).with_context(|| format!("{}: cannot open", p.display()))?;
            Box::new(BufReader::new(f))
        }
        _ => Box::new(BufReader::new(io::stdin().lock())),
    };
    let log_name = args
        .log
        .as_ref()
        .map_or_else(|| "<stdin>".to_string(), |p| p.display().to_string());
    let stdout = io::stdout().lock();
    let mut out = BufWriter::new(stdout);
    let mut slots = vec![
        0.0;
        net.messages
            .iter()
            .map(|m| m.signals.len())
            .max()
            .unwrap_or(0)
    ];
    let mut bad = 0usize;
    let mut line = String::with_capacity(256);
    for item in Reader::new(input) {
        match item {
            Ok(rec) => {
                line.clear();
                let bus = match ifaces.as_slice() {
                    [] => Some(Bus::MAIN),
                    several => several
                        .iter()
                        .position(|i| *i == rec.iface)
                        .map(|k| Bus(k as u8)),
                };
                frame_json(&net, &schemes, &rec, bus, &mut slots, &mut line);
                if let Err(e) = writeln!(out, "{line}") {
                    return finish_on_write_error(e);
                }
            }
            Err(e) => {
                bad += 1;
                eprintln!("tvgw decode: {log_name}: {e} (skipped)");
            }
        }
    }
    if let Err(e) = out.flush() {
        return finish_on_write_error(e);
    }
    if bad > 0 {
        eprintln!("tvgw decode: {log_name}: {bad} malformed line(s) skipped");
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}

/// A closed pipe (`tvgw decode log | head`) is a normal way to stop.
fn finish_on_write_error(e: io::Error) -> anyhow::Result<ExitCode> {
    if e.kind() == io::ErrorKind::BrokenPipe {
        Ok(ExitCode::SUCCESS)
    } else {
        Err(anyhow::Error::new(e).context("writing standard output"))
    }
}

fn json_str(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_else(|_| "\"?\"".to_string())
}

/// A physical value: integers of integer-scaled signals without a fraction, else the
/// shortest decimal that reads back as the same f64; `null` for non-finite floats.
fn json_value(sig: &Signal, v: f64) -> String {
    let integral = matches!(sig.value_type, ValueType::Unsigned | ValueType::Signed)
        && sig.factor.fract() == 0.0
        && sig.offset.fract() == 0.0;
    if integral && v.is_finite() {
        format!("{v:.0}")
    } else if v.is_finite() {
        serde_json::to_string(&v).unwrap_or_else(|_| "null".to_string())
    } else {
        "null".to_string()
    }
}

/// One record, received on `bus` (`None`: none of the network's), as a JSON object (no
/// newline); `schemes` holds each message's E2E scheme.
pub fn frame_json(
    net: &Network,
    schemes: &[Option<Scheme>],
    rec: &Record,
    bus: Option<Bus>,
    slots: &mut [f64],
    s: &mut String,
) {
    use std::fmt::Write as _;
    let f = &rec.frame;
    let _ = write!(
        s,
        "{{\"t\":{}.{:06},\"iface\":{},\"id\":{},\"extended\":{}",
        rec.t_us / 1_000_000,
        rec.t_us % 1_000_000,
        json_str(&rec.iface),
        f.raw_id(),
        f.is_extended()
    );
    if let (Some(b), true) = (bus.and_then(|b| net.bus(b)), net.buses.len() > 1) {
        let _ = write!(s, ",\"bus\":{}", json_str(&b.name));
    }
    let index = match bus {
        Some(b) if !f.is_error() => net.message_on(b, f.raw_id(), f.is_extended()),
        _ => None,
    };
    let msg = index.map(|i| &net.messages[i]);
    match msg {
        None => s.push_str(",\"name\":null,\"signals\":{}"),
        Some(m) if f.is_remote() => {
            let _ = write!(s, ",\"name\":{},\"signals\":{{}}", json_str(&m.name));
        }
        Some(m) => {
            let _ = write!(s, ",\"name\":{},\"signals\":{{", json_str(&m.name));
            match m.decode(f.data(), slots) {
                Ok(()) => {
                    let mut first = true;
                    for (i, sig) in m.signals.iter().enumerate() {
                        let v = slots[i];
                        if v.is_nan() && !present_float(m, f.data(), slots, i) {
                            continue; // multiplexed out
                        }
                        let sep = if first { "" } else { "," };
                        let _ = write!(s, "{sep}{}:{}", json_str(&sig.name), json_value(sig, v));
                        first = false;
                    }
                    s.push('}');
                    match index.and_then(|i| schemes.get(i).copied().flatten()) {
                        Some(Scheme {
                            counter: None,
                            checksum: None,
                        }) => s.push_str(",\"e2e\":\"none\""),
                        Some(scheme) => match scheme.verify(m, f.data()) {
                            Ok(_) => s.push_str(",\"e2e\":\"ok\""),
                            Err(e) => {
                                let _ = write!(s, ",\"e2e\":{}", json_str(&e.to_string()));
                            }
                        },
                        None => {}
                    }
                }
                Err(e) => {
                    let detail = format!("{}: {e}", m.name);
                    let _ = write!(s, "}},\"decode_error\":{}", json_str(&detail));
                }
            }
        }
    }
    if f.is_fd() {
        let _ = write!(s, ",\"fd\":true,\"fd_flags\":{}", f.fd_flags());
    }
    if f.is_remote() {
        s.push_str(",\"remote\":true");
    }
    if f.is_error() {
        s.push_str(",\"error_frame\":true");
    }
    s.push('}');
}

/// A NaN that a present float signal really carries (not a multiplexed-out signal).
fn present_float(m: &Message, data: &[u8], slots: &[f64], i: usize) -> bool {
    let sig = &m.signals[i];
    if !matches!(sig.value_type, ValueType::Float32 | ValueType::Float64) {
        return false;
    }
    match &sig.multiplex {
        Multiplex::Plain => true,
        Multiplex::Multiplexed { switch, values } => {
            !slots[*switch].is_nan()
                && m.raw(data, *switch)
                    .is_some_and(|r| values.iter().any(|&(lo, hi)| r >= lo && r <= hi))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_lines() {
        let net = Network::embedded();
        let schemes = schemes(&net, None);
        let mut slots = vec![0.0; 16];
        let mut s = String::new();
        let rec: Record = "(1436509052.249713) vcan0 0B0#0100000000000000"
            .parse()
            .unwrap();
        frame_json(&net, &schemes, &rec, Some(Bus::MAIN), &mut slots, &mut s);
        let v: serde_json::Value = serde_json::from_str(&s).unwrap();
        assert_eq!(v["t"].as_f64(), Some(1436509052.249713));
        assert_eq!(v["id"], 176);
        assert_eq!(v["name"], "WHEEL_SPEEDS");
        assert_eq!(v["signals"]["WHEEL_SPEED_FL"].as_f64(), Some(0.04));
        assert!(v["e2e"].as_str().unwrap().contains("CHECKSUM"));
        s.clear();
        let rec: Record = "(1.000000) vcan0 7FF#00".parse().unwrap();
        frame_json(&net, &schemes, &rec, Some(Bus::MAIN), &mut slots, &mut s);
        assert_eq!(
            s,
            r#"{"t":1.000000,"iface":"vcan0","id":2047,"extended":false,"name":null,"signals":{}}"#
        );
        s.clear();
        let rec: Record = "(1.000000) vcan0 0B0#0100".parse().unwrap();
        frame_json(&net, &schemes, &rec, Some(Bus::MAIN), &mut slots, &mut s);
        let v: serde_json::Value = serde_json::from_str(&s).unwrap();
        assert!(
            v["decode_error"].as_str().unwrap().contains("WHEEL_SPEEDS"),
            "{s}"
        );
    }
}
