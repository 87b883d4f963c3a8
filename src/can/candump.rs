//! `candump -L` log lines: `(1436509052.249713) vcan0 123#DEADBEEF`.
//!
//! Identifiers: 3 hex digits for standard, 8 for extended frames; error frames are printed as
//! 8 hex digits with `CAN_ERR_FLAG` (0x20000000) set. Data: up to 8 bytes as hex pairs (dots
//! between bytes are accepted), `R` plus an optional length digit for remote frames, nothing
//! for an empty frame. CAN FD frames are written `123##<flags><data>`: one hex digit of flags
//! (`CANFD_BRS` 1, `CANFD_ESI` 2, `CANFD_FDF` 4), then up to 64 bytes at a CAN FD length (0-8,
//! 12, 16, 20, 24, 32, 48, 64).
//!
//! [`Reader`] yields one `Result` per non-empty line; a malformed line is an error carrying its
//! line number, and the next call continues with the next line.

use std::fmt;
use std::io::BufRead;
use std::str::FromStr;

use super::frame::{is_fd_len, CanFrame, CANFD_MAX_LEN, CAN_ERR_FLAG, CAN_ERR_MASK};

/// One logged frame.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Record {
    /// [us] timestamp (candump prints seconds with 6 decimals: exact in microseconds).
    pub t_us: u64,
    /// Interface name (`vcan0`, `can1`, ...).
    pub iface: String,
    /// The frame.
    pub frame: CanFrame,
}

impl Record {
    /// [s] timestamp.
    pub fn t_s(&self) -> f64 {
        self.t_us as f64 * 1e-6
    }
}

/// A malformed log line or a read failure.
#[derive(Debug, thiserror::Error)]
pub enum CandumpError {
    /// The line is not a `candump -L` line.
    #[error("line {line}: {detail}")]
    Syntax { line: usize, detail: String },
    /// The log could not be read.
    #[error("line {line}: read failed: {error}")]
    Io {
        line: usize,
        #[source]
        error: std::io::Error,
    },
}

impl CandumpError {
    /// [1-based] line number where it happened.
    pub fn line(&self) -> usize {
        match self {
            CandumpError::Syntax { line, .. } | CandumpError::Io { line, .. } => *line,
        }
    }
}

/// The pseudo-interface of the line `tvgw run --record` writes where the daemon began its
/// controlled stop: an empty frame with identifier 0, which candump tools read as one more
/// frame of an unknown interface and `tvgw replay` as the stop request.
pub const STOP_MARKER_IFACE: &str = "tvgw-stop";

/// One `candump -L` line without its newline, from borrowed parts (writing it allocates
/// nothing): `(1700000000.123456) vcan0 0A0#0102`.
#[derive(Clone, Copy, Debug)]
pub struct Line<'a> {
    /// [us] timestamp.
    pub t_us: u64,
    /// Interface name.
    pub iface: &'a str,
    /// The frame.
    pub frame: &'a CanFrame,
}

impl fmt::Display for Line<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "({}.{:06}) {} ",
            self.t_us / 1_000_000,
            self.t_us % 1_000_000,
            self.iface
        )?;
        let fr = self.frame;
        if fr.is_error() {
            write!(f, "{:08X}#", fr.raw_id() | CAN_ERR_FLAG)?;
        } else if fr.is_extended() {
            write!(f, "{:08X}#", fr.raw_id())?;
        } else {
            write!(f, "{:03X}#", fr.raw_id())?;
        }
        if fr.is_fd() {
            write!(f, "#{:X}", fr.fd_flags())?;
        }
        if fr.is_remote() {
            f.write_str("R")?;
            if fr.dlc() > 0 {
                write!(f, "{}", fr.dlc())?;
            }
        } else {
            for b in fr.data() {
                write!(f, "{b:02X}")?;
            }
        }
        Ok(())
    }
}

impl fmt::Display for Record {
    /// One `candump -L` line, without the newline.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        Line {
            t_us: self.t_us,
            iface: &self.iface,
            frame: &self.frame,
        }
        .fmt(f)
    }
}

impl FromStr for Record {
    type Err = String;

    /// Parse one line (leading and trailing whitespace ignored). The error says what is wrong.
    fn from_str(line: &str) -> Result<Record, String> {
        let mut parts = line.split_whitespace();
        let (Some(ts), Some(iface), Some(frame)) = (parts.next(), parts.next(), parts.next())
        else {
            return Err(format!("expected `(seconds) iface id#data`, got {line:?}"));
        };
        if let Some(extra) = parts.next() {
            return Err(format!("unexpected text after the frame: {extra:?}"));
        }
        let t_us = parse_timestamp(ts)?;
        let frame = parse_frame(frame)?;
        Ok(Record {
            t_us,
            iface: iface.to_string(),
            frame,
        })
    }
}

fn parse_timestamp(ts: &str) -> Result<u64, String> {
    let inner = ts
        .strip_prefix('(')
        .and_then(|t| t.strip_suffix(')'))
        .ok_or_else(|| format!("timestamp {ts:?} is not in parentheses"))?;
    let (secs, frac) = inner.split_once('.').unwrap_or((inner, ""));
    let bad = || format!("timestamp {ts:?} is not seconds.microseconds");
    if secs.is_empty()
        || !secs.bytes().all(|b| b.is_ascii_digit())
        || !frac.bytes().all(|b| b.is_ascii_digit())
    {
        return Err(bad());
    }
    if frac.len() > 9 {
        return Err(bad());
    }
    let s: u64 = secs.parse().map_err(|_| bad())?;
    // Up to 6 digits are microseconds; finer digits (some tools write ns) are truncated.
    let mut us = 0u64;
    for i in 0..6 {
        let d = frac.as_bytes().get(i).map_or(0, |b| u64::from(b - b'0'));
        us = us * 10 + d;
    }
    s.checked_mul(1_000_000)
        .and_then(|v| v.checked_add(us))
        .ok_or_else(bad)
}

fn parse_frame(text: &str) -> Result<CanFrame, String> {
    let (id_text, data) = text
        .split_once('#')
        .ok_or_else(|| format!("frame {text:?} has no '#' between identifier and data"))?;
    if id_text.is_empty() || !id_text.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(format!("identifier {id_text:?} is not hexadecimal"));
    }
    let id = u32::from_str_radix(id_text, 16)
        .map_err(|_| format!("identifier {id_text:?} is too long"))?;
    let (extended, error) = match id_text.len() {
        3 => (false, false),
        8 if id & CAN_ERR_FLAG != 0 => (true, true),
        8 => (true, false),
        n => {
            return Err(format!(
                "identifier {id_text:?} has {n} digits: 3 (standard) or 8 (extended)"
            ))
        }
    };
    if extended && id & !(CAN_ERR_MASK | CAN_ERR_FLAG) != 0 {
        return Err(format!(
            "identifier {id_text:?} has bits above the 29-bit range"
        ));
    }
    if let Some(fd) = data.strip_prefix('#') {
        return parse_fd(id, extended, error, fd, text);
    }
    if let Some(rest) = data.strip_prefix('R').or_else(|| data.strip_prefix('r')) {
        if error {
            return Err("an error frame cannot be a remote frame".to_string());
        }
        let dlc = match rest {
            "" => 0,
            d if d.len() == 1 => d
                .parse::<usize>()
                .ok()
                .filter(|&n| n <= 8)
                .ok_or_else(|| format!("remote frame length {d:?} is not 0-8"))?,
            d => return Err(format!("remote frame length {d:?} is not 0-8")),
        };
        return CanFrame::new_remote(id, extended, dlc)
            .ok_or_else(|| format!("bad identifier {id_text:?}"));
    }
    // Classic frames with a DLC over 8 are written `..._<dlc>`: the payload is still 8 bytes.
    let data = match data.split_once('_') {
        Some((d, dlc)) if dlc.len() == 1 && dlc.bytes().all(|b| b.is_ascii_hexdigit()) => d,
        Some(_) => return Err(format!("bad length suffix in {text:?}")),
        None => data,
    };
    let mut bytes = [0u8; 8];
    let n = parse_bytes(data, &mut bytes).map_err(|e| match e {
        BytesError::TooLong => {
            format!("data {data:?} has more than 8 bytes (a CAN FD frame is written `##`)")
        }
        BytesError::Odd => format!("data {data:?} has an odd number of hex digits"),
        BytesError::NotHex => format!("data {data:?} is not hexadecimal"),
    })?;
    let frame = if error {
        CanFrame::new_error(id & CAN_ERR_MASK, &bytes[..n])
    } else {
        CanFrame::new(id, extended, &bytes[..n])
    };
    frame.ok_or_else(|| format!("bad identifier {id_text:?}"))
}

/// `id##<flags><data>`: `fd` is what follows the `##`.
fn parse_fd(
    id: u32,
    extended: bool,
    error: bool,
    fd: &str,
    text: &str,
) -> Result<CanFrame, String> {
    if error {
        return Err("an error frame cannot be a CAN FD frame".to_string());
    }
    let mut chars = fd.bytes();
    let flags = chars
        .next()
        .and_then(hex)
        .ok_or_else(|| format!("CAN FD frame {text:?} has no flags digit after `##`"))?;
    let data = &fd[1..];
    let mut bytes = [0u8; CANFD_MAX_LEN];
    let n = parse_bytes(data, &mut bytes).map_err(|e| match e {
        BytesError::TooLong => format!("CAN FD data {data:?} has more than 64 bytes"),
        BytesError::Odd => format!("CAN FD data {data:?} has an odd number of hex digits"),
        BytesError::NotHex => format!("CAN FD data {data:?} is not hexadecimal"),
    })?;
    if !is_fd_len(n) {
        return Err(format!(
            "CAN FD data {data:?} has {n} bytes: a CAN FD frame has 0-8, 12, 16, 20, 24, 32, 48 or 64"
        ));
    }
    CanFrame::new_fd(id, extended, &bytes[..n], flags).ok_or_else(|| format!("bad frame {text:?}"))
}

enum BytesError {
    TooLong,
    Odd,
    NotHex,
}

/// Hex byte pairs (dots between bytes allowed) into `out`; the number of bytes.
fn parse_bytes(data: &str, out: &mut [u8]) -> Result<usize, BytesError> {
    let mut n = 0;
    let mut digits = data.bytes().filter(|&b| b != b'.');
    while let Some(hi) = digits.next() {
        let lo = digits.next().ok_or(BytesError::Odd)?;
        let (Some(h), Some(l)) = (hex(hi), hex(lo)) else {
            return Err(BytesError::NotHex);
        };
        let slot = out.get_mut(n).ok_or(BytesError::TooLong)?;
        *slot = (h << 4) | l;
        n += 1;
    }
    Ok(n)
}

fn hex(b: u8) -> Option<u8> {
    (b as char).to_digit(16).map(|d| d as u8)
}

/// Iterator over the records of a `candump -L` log. Empty lines are skipped; a malformed line
/// yields an error with its line number and iteration goes on; a read error ends it.
pub struct Reader<R: BufRead> {
    input: R,
    line: usize,
    buf: String,
    done: bool,
}

impl<R: BufRead> Reader<R> {
    /// Read records from `input`.
    pub fn new(input: R) -> Self {
        Reader {
            input,
            line: 0,
            buf: String::new(),
            done: false,
        }
    }

    /// [1-based] number of the last line read.
    pub fn line(&self) -> usize {
        self.line
    }
}

impl<R: BufRead> Iterator for Reader<R> {
    type Item = Result<Record, CandumpError>;

    fn next(&mut self) -> Option<Self::Item> {
        while !self.done {
            self.buf.clear();
            self.line += 1;
            match self.input.read_line(&mut self.buf) {
                Ok(0) => self.done = true,
                Ok(_) => {
                    let text = self.buf.trim();
                    if text.is_empty() {
                        continue;
                    }
                    return Some(
                        text.parse::<Record>()
                            .map_err(|detail| CandumpError::Syntax {
                                line: self.line,
                                detail,
                            }),
                    );
                }
                Err(error) => {
                    self.done = true;
                    return Some(Err(CandumpError::Io {
                        line: self.line,
                        error,
                    }));
                }
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_are_candump_l() {
        let line = |f: &CanFrame, t_us| {
            Line {
                t_us,
                iface: "vcan0",
                frame: f,
            }
            .to_string()
        };
        let f = CanFrame::new(0xA0, false, &[1, 0xAB, 0, 0xFF]).unwrap();
        assert_eq!(
            line(&f, 1_700_000_000_012_345),
            "(1700000000.012345) vcan0 0A0#01AB00FF"
        );
        let e = CanFrame::new(0x1234_5678, true, &[]).unwrap();
        assert_eq!(line(&e, 5), "(0.000005) vcan0 12345678#");
        let r = CanFrame::new_remote(0x7FF, false, 3).unwrap();
        assert_eq!(line(&r, 0), "(0.000000) vcan0 7FF#R3");
    }

    const LOG: &str = "\
(1436509052.249713) vcan0 123#DEADBEEF
(1436509052.250000) vcan0 12345678#0102030405060708

(1436509052.250100) can1 7FF#
(1436509052.250200) vcan0 123#R
(1436509052.250300) vcan0 00000123#R8
(1436509052.250400) vcan0 20000004#0004000000000000
(1436509052.250500) vcan0 123#DE.AD.BE.EF
garbage
(1436509052.250600) vcan0 800#00
(1436509052.250700) vcan0 123#0102030405060708090A
(1436509052.250800) vcan0 123##1DEADBEEF0102030405060708
(1436509052.250900) vcan0 123#ABC
(1436509052.251000) vcan0 0B0#0011223344556677
";

    #[test]
    fn reads_every_kind_of_frame_and_reports_bad_lines() {
        let items: Vec<_> = Reader::new(LOG.as_bytes()).collect();
        assert_eq!(items.len(), 13);
        let r0 = items[0].as_ref().unwrap();
        assert_eq!(r0.t_us, 1_436_509_052_249_713);
        assert!((r0.t_s() - 1436509052.249713).abs() < 1e-6);
        assert_eq!(r0.iface, "vcan0");
        assert_eq!((r0.frame.raw_id(), r0.frame.is_extended()), (0x123, false));
        assert_eq!(r0.frame.data(), &[0xDE, 0xAD, 0xBE, 0xEF]);
        let r1 = items[1].as_ref().unwrap();
        assert!(
            r1.frame.is_extended()
                && r1.frame.raw_id() == 0x1234_5678
                && r1.frame.data().len() == 8
        );
        let r2 = items[2].as_ref().unwrap();
        assert!(r2.frame.data().is_empty() && r2.iface == "can1" && r2.frame.raw_id() == 0x7FF);
        let r3 = items[3].as_ref().unwrap();
        assert!(r3.frame.is_remote() && r3.frame.dlc() == 0);
        let r4 = items[4].as_ref().unwrap();
        assert!(r4.frame.is_remote() && r4.frame.is_extended() && r4.frame.dlc() == 8);
        let r5 = items[5].as_ref().unwrap();
        assert!(r5.frame.is_error() && r5.frame.raw_id() == 4 && r5.frame.data()[1] == 4);
        assert_eq!(items[6].as_ref().unwrap().frame.data(), r0.frame.data());
        let errs: Vec<usize> = items
            .iter()
            .filter_map(|r| r.as_ref().err().map(|e| e.line()))
            .collect();
        assert_eq!(errs, vec![9, 10, 11, 13]);
        let fd = items[10].as_ref().unwrap();
        assert!(fd.frame.is_fd() && fd.frame.fd_flags() == 1 && fd.frame.data().len() == 12);
        assert_eq!(fd.frame.data()[..4], [0xDE, 0xAD, 0xBE, 0xEF]);
        assert!(items[12].is_ok(), "reading goes on after bad lines");
        let msg = items[7].as_ref().unwrap_err().to_string();
        assert!(msg.starts_with("line 9:"), "{msg}");
    }

    #[test]
    fn display_round_trips() {
        for r in Reader::new(LOG.as_bytes()).flatten() {
            let line = r.to_string();
            let back: Record = line.parse().unwrap();
            assert_eq!(back, r, "{line}");
        }
        let r: Record = "(0.000001) vcan0 0A0#00".parse().unwrap();
        assert_eq!(r.to_string(), "(0.000001) vcan0 0A0#00");
        let r: Record = "(5.1) vcan0 20000004#0004000000000000".parse().unwrap();
        assert_eq!(r.to_string(), "(5.100000) vcan0 20000004#0004000000000000");
    }

    #[test]
    fn can_fd_lines() {
        let data: String = (0..64u8).map(|b| format!("{b:02X}")).collect();
        let line = format!("(1.000000) can0 18DAF110##5{data}");
        let r: Record = line.parse().unwrap();
        assert!(r.frame.is_fd() && r.frame.is_extended() && r.frame.fd_flags() == 5);
        assert_eq!(r.frame.data().len(), 64);
        assert_eq!(r.to_string(), line);
        let r: Record = "(1.000000) can0 123##0".parse().unwrap();
        assert!(r.frame.is_fd() && r.frame.data().is_empty());
        assert_eq!(r.to_string(), "(1.000000) can0 123##0");
        for bad in [
            "(1.0) can0 123##",
            "(1.0) can0 123##G00",
            "(1.0) can0 123##1001122334455667788", // 9 bytes: not an FD length
            "(1.0) can0 123##10",                  // odd digits
            "(1.0) can0 20000004##100",            // error frame
        ] {
            assert!(bad.parse::<Record>().is_err(), "{bad}");
        }
        let long = format!("(1.0) can0 123##0{data}00");
        assert!(long.parse::<Record>().unwrap_err().contains("64 bytes"));
    }

    #[test]
    fn bad_timestamps() {
        for bad in [
            "1.0 vcan0 123#",
            "(x.1) vcan0 123#",
            "(1.2.3) vcan0 123#",
            "(1.5) vcan0",
            "(1.5) a b c",
        ] {
            assert!(bad.parse::<Record>().is_err(), "{bad}");
        }
    }
}
