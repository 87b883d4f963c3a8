//! A compiled CAN network: a DBC file parsed with `can-dbc` and every signal compiled into a
//! precomputed extractor (see [`crate::can::signal`]).
//!
//! Decoding and encoding are allocation-free: [`Message::decode`] writes physical values into
//! a caller-owned slice, [`Message::encode`] writes payload bytes into a caller-owned buffer.
//! Everything that can be checked once is checked when the DBC is compiled: signals fit their
//! message, do not overlap, multiplexors exist and are integers, floats have 32 or 64 bits.
//! Errors name the file, the message and the signal.
//!
//! Names are the long names where the DBC gives them (`SystemMessageLongSymbol`,
//! `SystemSignalLongSymbol`, `SystemNodeLongSymbol`: the DBC syntax itself cuts names at 32
//! characters). A message is classic CAN (up to 8 bytes) unless its `VFrameFormat` says CAN FD
//! (up to 64 bytes).
//!
//! Two loads: [`Network::parse`] is strict (any bad message refuses the file);
//! [`Network::parse_lenient`] skips a message it cannot compile and says so in a
//! [`DbcWarning`] naming it, as cantools' non-strict load keeps the rest of a file. Every
//! command loads a DBC file leniently: a real car's DBC often has a broken message the
//! gateway never reads. The network remembers what it skipped ([`SkippedMessage`]), so that a
//! map binding such a message is refused with the reason (`crate::config`).

use std::collections::HashMap;
use std::sync::OnceLock;

use super::bus::{Access, Bus, BusInfo, MAIN_BUS_NAME};
pub use super::lenient::{DbcWarning, SkippedMessage};
use super::signal::{self, ByteOrder, Layout, Multiplex, Signal, ValueType};

/// The vehicle network DBC shipped with tvgw, compiled in.
pub const EMBEDDED_DBC: &str = include_str!("../../dbc/tvgw.dbc");

/// Name under which the embedded DBC reports errors.
pub const EMBEDDED_DBC_NAME: &str = "dbc/tvgw.dbc (embedded)";

/// Name of the E2E counter signal (design rule: 4 bits, +1 mod 16 per transmission).
pub const COUNTER_SIGNAL: &str = "COUNTER";
/// Name of the E2E checksum signal (design rule: 8 bits on a byte boundary, CRC-8/SAE-J1850).
pub const CHECKSUM_SIGNAL: &str = "CHECKSUM";

/// A DBC that cannot be used. Every variant names the file (`file`) it came from.
#[derive(Debug, thiserror::Error)]
pub enum DbcError {
    /// The file could not be read.
    #[error("{file}: cannot read: {error}")]
    Io {
        file: String,
        #[source]
        error: std::io::Error,
    },
    /// The text is not a DBC (the parser's message carries line and column).
    #[error("{file}: DBC does not parse: {detail}")]
    Parse { file: String, detail: String },
    /// A message-level problem (bad ID, duplicate, bad length, multiplexing).
    #[error("{file}: message {message}: {detail}")]
    Message {
        file: String,
        message: String,
        detail: String,
    },
    /// A signal-level problem (does not fit, overlaps, bad float size, bad multiplexor).
    #[error("{file}: message {message}: signal {signal}: {detail}")]
    Signal {
        file: String,
        message: String,
        signal: String,
        detail: String,
    },
}

/// A frame that cannot be decoded with its message. Carries no strings, so creating one does
/// not allocate; the caller knows the message's name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The payload is shorter than the message's DBC length.
    #[error("frame 0x{id:X} has {got} data bytes, its message needs {need}")]
    TooShort { id: u32, need: usize, got: usize },
    /// The output slice has fewer slots than the message has signals.
    #[error("output for message 0x{id:X} has {got} slots, it has {need} signals")]
    OutputTooShort { id: u32, need: usize, got: usize },
}

/// Values that cannot be encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// `values` does not have one entry per signal.
    #[error("message 0x{id:X} has {need} signals, {got} values given")]
    ValueCount { id: u32, need: usize, got: usize },
    /// The output buffer is shorter than the message.
    #[error("buffer for message 0x{id:X} has {got} bytes, the message needs {need}")]
    BufferTooShort { id: u32, need: usize, got: usize },
    /// A multiplexor that selects present signals is NaN.
    #[error("message 0x{id:X}: multiplexor signal #{signal} has no value")]
    MultiplexorUnset { id: u32, signal: usize },
}

/// What [`Message::encode`] had to change: values outside the DBC range (or what the bits hold)
/// were clamped, NaN values and signals of inactive multiplex groups were left at raw 0.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EncodeReport {
    /// Number of signals whose value was clamped.
    pub clamped: usize,
    /// Index of the first clamped signal.
    pub first_clamped: Option<usize>,
    /// Number of signals left out (NaN value, or multiplexed and not selected).
    pub skipped: usize,
}

impl EncodeReport {
    /// Every value was encoded as given (within one resolution step).
    pub fn is_clean(&self) -> bool {
        self.clamped == 0
    }
}

/// A compiled message (`BO_`).
#[derive(Clone, Debug, PartialEq)]
pub struct Message {
    /// Message name as in the DBC.
    pub name: String,
    /// CAN identifier without flags (11 or 29 bits).
    pub id: u32,
    /// 29-bit identifier.
    pub extended: bool,
    /// [byte] payload length: at most 8 for classic CAN, at most 64 for CAN FD.
    pub len: usize,
    /// A CAN FD message (`VFrameFormat` `StandardCAN_FD` / `ExtendedCAN_FD`).
    pub fd: bool,
    /// The bus it is on ([`Network::buses`]).
    pub bus: Bus,
    /// Transmitting node (`Vector__XXX` when none).
    pub sender: String,
    /// [ms] `GenMsgCycleTime`, `None` for messages that are not sent cyclically.
    pub cycle_time_ms: Option<u32>,
    /// Signals in DBC order.
    pub signals: Vec<Signal>,
    /// Index of the E2E `COUNTER` signal, when it follows the design rule (4-bit unsigned, raw).
    pub counter: Option<usize>,
    /// Index of the E2E `CHECKSUM` signal, when it follows the design rule (8-bit unsigned,
    /// raw, on a byte boundary).
    pub checksum: Option<usize>,
    /// `CM_` comment, if any.
    pub comment: Option<String>,
    /// Decode order: multiplexors before the signals they select.
    order: Vec<usize>,
    /// [byte] payload index of the CHECKSUM byte.
    checksum_byte: Option<usize>,
}

impl Message {
    /// [us] the cycle time (`GenMsgCycleTime`), `None` when the DBC gives none (or 0). Every
    /// user of a message's period reads it here and says its own default.
    pub fn cycle_time_us(&self) -> Option<u64> {
        self.cycle_time_ms
            .filter(|&ms| ms > 0)
            .map(|ms| u64::from(ms) * 1000)
    }

    /// Index of the signal called `name`.
    pub fn signal_index(&self, name: &str) -> Option<usize> {
        self.signals.iter().position(|s| s.name == name)
    }

    /// [byte] payload index of the CHECKSUM byte, when the message is E2E protected.
    pub fn checksum_byte(&self) -> Option<usize> {
        self.checksum_byte
    }

    /// Decode a payload: `out[i]` = physical value of `signals[i]`; signals of multiplex groups
    /// not selected by the frame get NaN. No allocation. Bytes beyond `len` are ignored.
    pub fn decode(&self, data: &[u8], out: &mut [f64]) -> Result<(), DecodeError> {
        if data.len() < self.len {
            return Err(DecodeError::TooShort {
                id: self.id,
                need: self.len,
                got: data.len(),
            });
        }
        if out.len() < self.signals.len() {
            return Err(DecodeError::OutputTooShort {
                id: self.id,
                need: self.signals.len(),
                got: out.len(),
            });
        }
        let data = &data[..self.len];
        if self.len <= 8 {
            // One pair of 64-bit views serves every signal of a classic frame.
            let (le, be) = signal::views(data);
            self.decode_with(out, |s| s.raw(le, be));
        } else {
            self.decode_with(out, |s| s.raw_in(data));
        }
        Ok(())
    }

    #[inline]
    fn decode_with(&self, out: &mut [f64], raw: impl Fn(&Signal) -> u64) {
        for &i in &self.order {
            let s = &self.signals[i];
            out[i] = if self.present(s, out, &raw) {
                s.physical(raw(s))
            } else {
                f64::NAN
            };
        }
    }

    /// Whether `s` is present in a frame whose multiplexors were already decoded into `out`.
    #[inline]
    fn present(&self, s: &Signal, out: &[f64], raw: &impl Fn(&Signal) -> u64) -> bool {
        match &s.multiplex {
            Multiplex::Plain => true,
            Multiplex::Multiplexed { switch, values } => {
                if out[*switch].is_nan() {
                    return false;
                }
                let sw = &self.signals[*switch];
                sw.selector(raw(sw))
                    .is_some_and(|r| values.iter().any(|&(lo, hi)| r >= lo && r <= hi))
            }
        }
    }

    /// Raw bits of signal `i` of a payload (for counters, checksums and multiplexors).
    /// `None` when the payload is shorter than the message or `i` is out of range.
    pub fn raw(&self, data: &[u8], i: usize) -> Option<u64> {
        if data.len() < self.len {
            return None;
        }
        self.signals.get(i).map(|s| s.raw_in(&data[..self.len]))
    }

    /// Encode physical values (`values[i]` for `signals[i]`) into `out[..len]`; the rest of
    /// `out` is untouched. Bits no signal covers are 0. NaN values, and signals of multiplex
    /// groups the multiplexor does not select, stay raw 0. Values outside the DBC range are
    /// clamped and counted in the report. No allocation.
    pub fn encode(&self, values: &[f64], out: &mut [u8]) -> Result<EncodeReport, EncodeError> {
        if values.len() != self.signals.len() {
            return Err(EncodeError::ValueCount {
                id: self.id,
                need: self.signals.len(),
                got: values.len(),
            });
        }
        if out.len() < self.len {
            return Err(EncodeError::BufferTooShort {
                id: self.id,
                need: self.len,
                got: out.len(),
            });
        }
        let out = &mut out[..self.len];
        if self.len > 8 {
            let mut buf = [0u8; signal::MAX_PAYLOAD];
            let wide = &mut buf[..self.len];
            let report = self.encode_with(values, |s, raw| s.layout.write(wide, raw))?;
            out.copy_from_slice(wide);
            return Ok(report);
        }
        // A classic frame: every signal ORed into the two 64-bit views, merged once.
        let (mut le, mut be) = (0u64, 0u64);
        let report = self.encode_with(values, |s, raw| s.layout.insert(raw, &mut le, &mut be))?;
        signal::merge(le, be, out);
        Ok(report)
    }

    /// Encode every selected, non-NaN value through `put` (signal, raw bits).
    #[inline]
    fn encode_with(
        &self,
        values: &[f64],
        mut put: impl FnMut(&Signal, u64),
    ) -> Result<EncodeReport, EncodeError> {
        let mut report = EncodeReport::default();
        for &i in &self.order {
            let s = &self.signals[i];
            let v = values[i];
            if v.is_nan() || !self.selected(i, values)? {
                report.skipped += 1;
                continue;
            }
            let (raw, clamped) = s.to_raw(v);
            if clamped {
                report.clamped += 1;
                report.first_clamped.get_or_insert(i);
            }
            put(s, raw);
        }
        Ok(report)
    }

    /// Whether the multiplexors in `values` select signal `i` (every level of the chain).
    fn selected(&self, i: usize, values: &[f64]) -> Result<bool, EncodeError> {
        let mut k = i;
        while let Multiplex::Multiplexed {
            switch,
            values: sel,
        } = &self.signals[k].multiplex
        {
            let v = values[*switch];
            if v.is_nan() {
                return Err(EncodeError::MultiplexorUnset {
                    id: self.id,
                    signal: *switch,
                });
            }
            let sw = &self.signals[*switch];
            let (r, _) = sw.to_raw(v);
            let chosen = sw
                .selector(r)
                .is_some_and(|r| sel.iter().any(|&(lo, hi)| r >= lo && r <= hi));
            if !chosen {
                return Ok(false);
            }
            k = *switch;
        }
        Ok(true)
    }

    /// Overwrite the raw bits of signal `i` in `data` (E2E counter and checksum). Returns
    /// `false` when `i` is out of range or `data` is shorter than the message.
    #[inline]
    pub fn write_raw(&self, data: &mut [u8], i: usize, raw: u64) -> bool {
        let Some(s) = self.signals.get(i) else {
            return false;
        };
        if data.len() < self.len {
            return false;
        }
        s.layout.write(&mut data[..self.len], raw);
        true
    }
}

/// Marks an 11-bit identifier without a message.
const NO_MESSAGE: u16 = u16::MAX;

/// A compiled network: every message of a DBC, or of one DBC per bus
/// ([`Network::join`](crate::can::bus)).
#[derive(Clone, Debug)]
pub struct Network {
    /// Messages in DBC order (bus after bus).
    pub messages: Vec<Message>,
    /// Node names (`BU_`).
    pub nodes: Vec<String>,
    /// Where the DBC came from (file name, or each bus's), for messages.
    pub source: String,
    /// The messages the lenient load left out (none from a strict load).
    pub skipped: Vec<SkippedMessage>,
    /// The buses, by [`Bus`] index: one for a network compiled from one DBC.
    pub buses: Vec<BusInfo>,
    /// Per bus, the message index per 11-bit identifier (`NO_MESSAGE` where none): one load
    /// per lookup on the receive path.
    by_std_id: Vec<Box<[u16; 2048]>>,
    /// Extended identifiers by (bus, identifier), sorted, for a binary search.
    by_ext_id: Vec<(u8, u32, usize)>,
    /// Every message of a name (one per bus at most).
    by_name: HashMap<String, Vec<usize>>,
}

impl Network {
    /// Parse and compile DBC text strictly: any message that cannot be compiled is an error.
    /// `source` names the file in errors.
    pub fn parse(text: &str, source: &str) -> Result<Network, DbcError> {
        Network::parse_with(text, source, false).map(|(n, _)| n)
    }

    /// Parse and compile DBC text, skipping (or keeping, where it can be decoded as written)
    /// each message that cannot be compiled strictly, with a warning naming it. Errors only
    /// for what spoils the whole file (it does not parse).
    pub fn parse_lenient(text: &str, source: &str) -> Result<(Network, Vec<DbcWarning>), DbcError> {
        Network::parse_with(text, source, true)
    }

    fn parse_with(
        text: &str,
        source: &str,
        lenient: bool,
    ) -> Result<(Network, Vec<DbcWarning>), DbcError> {
        let dbc = super::compile::syntax(text, source)?;
        super::compile::compile(&dbc, text, source, lenient)
    }

    /// The network compiled into tvgw (`dbc/tvgw.dbc`), compiled once per process and cloned.
    /// A test guarantees it compiles, so this does not fail in a tested build.
    pub fn embedded() -> Network {
        static EMBEDDED: OnceLock<Network> = OnceLock::new();
        EMBEDDED
            .get_or_init(|| match Network::parse(EMBEDDED_DBC, EMBEDDED_DBC_NAME) {
                Ok(n) => n,
                // Covered by `codec_tests::embedded_network_compiles_with_every_design_message`.
                Err(e) => panic!("the embedded DBC does not compile: {e}"),
            })
            .clone()
    }

    /// Index of the message with this identifier on the first bus ([`Bus::MAIN`], the only
    /// one of a network compiled from one DBC); [`Network::message_on`] for another bus.
    pub fn message_index(&self, id: u32, extended: bool) -> Option<usize> {
        self.message_on(Bus::MAIN, id, extended)
    }

    /// Index of the message with this identifier on `bus`.
    pub fn message_on(&self, bus: Bus, id: u32, extended: bool) -> Option<usize> {
        if extended {
            self.by_ext_id
                .binary_search_by_key(&(bus.0, id), |&(b, k, _)| (b, k))
                .ok()
                .map(|p| self.by_ext_id[p].2)
        } else {
            let table = self.by_std_id.get(bus.index())?;
            let i = *table.get(usize::try_from(id).ok()?)?;
            (i != NO_MESSAGE).then_some(usize::from(i))
        }
    }

    /// Index of the message called `name` (`BUS.NAME` where several buses have one of that
    /// name); [`Network::message_named`] says why there is none.
    pub fn message_by_name(&self, name: &str) -> Option<usize> {
        match self.by_name.get(name).map(Vec::as_slice) {
            Some([m]) => Some(*m),
            Some(_) => None,
            None if name.contains('.') => self.message_named(name).ok(),
            None => None,
        }
    }

    /// Every message called `name`, one per bus at most.
    pub(crate) fn messages_called<'a>(&'a self, name: &str) -> impl Iterator<Item = usize> + 'a {
        self.by_name.get(name).into_iter().flatten().copied()
    }

    /// A network of messages already checked per bus (each bus's identifiers and names
    /// distinct), with its lookup tables.
    pub(crate) fn from_buses(
        messages: Vec<Message>,
        nodes: Vec<String>,
        buses: Vec<BusInfo>,
    ) -> Network {
        let mut by_std_id = vec![Box::new([NO_MESSAGE; 2048]); buses.len()];
        let mut by_ext_id = Vec::new();
        let mut by_name: HashMap<String, Vec<usize>> = HashMap::new();
        for (i, m) in messages.iter().enumerate() {
            if m.extended {
                by_ext_id.push((m.bus.0, m.id, i));
            } else if let Some(slot) = by_std_id
                .get_mut(m.bus.index())
                .and_then(|t| t.get_mut(m.id as usize))
            {
                *slot = i as u16;
            }
            by_name.entry(m.name.clone()).or_default().push(i);
        }
        by_ext_id.sort_unstable();
        Network {
            messages,
            nodes,
            source: super::bus::joined_source(&buses),
            skipped: Vec::new(),
            buses,
            by_std_id,
            by_ext_id,
            by_name,
        }
    }

    /// Build the lookup tables; used by the compiler. A message whose identifier or name is
    /// already taken is an error, or, with `lenient` warnings, skipped with a warning.
    pub(crate) fn assemble(
        messages: Vec<Message>,
        nodes: Vec<String>,
        source: &str,
        mut lenient: Option<&mut Vec<DbcWarning>>,
    ) -> Result<Network, DbcError> {
        let mut by_id = HashMap::new();
        let mut by_name = HashMap::new();
        let mut kept = Vec::with_capacity(messages.len());
        let mut skipped = Vec::new();
        for m in messages {
            let taken = if by_id.contains_key(&(m.id, m.extended)) {
                Some(format!(
                    "identifier 0x{:X} is used by another message",
                    m.id
                ))
            } else if by_name.contains_key(&m.name) {
                Some("name is used by another message".to_string())
            } else {
                None
            };
            if let Some(detail) = taken {
                let error = DbcError::Message {
                    file: source.to_string(),
                    message: m.name.clone(),
                    detail,
                };
                match lenient.as_deref_mut() {
                    Some(w) => {
                        skipped.push(SkippedMessage {
                            bus: Bus(0),
                            name: m.name.clone(),
                            id: m.id,
                            extended: m.extended,
                            reason: error.to_string(),
                        });
                        w.push(DbcWarning {
                            error,
                            skipped: true,
                        });
                        continue;
                    }
                    None => return Err(error),
                }
            }
            by_id.insert((m.id, m.extended), kept.len());
            by_name.insert(m.name.clone(), kept.len());
            kept.push(m);
        }
        if kept.len() >= usize::from(NO_MESSAGE) {
            return Err(DbcError::Parse {
                file: source.to_string(),
                detail: format!(
                    "{} messages: at most {} are supported",
                    kept.len(),
                    NO_MESSAGE - 1
                ),
            });
        }
        let bus = BusInfo::new(MAIN_BUS_NAME, source, Access::ReadWrite);
        let mut net = Network::from_buses(kept, nodes, vec![bus]);
        net.skipped = skipped;
        Ok(net)
    }
}

/// Build a [`Message`]; used by the compiler.
#[allow(clippy::too_many_arguments)]
pub(crate) fn new_message(
    name: String,
    id: u32,
    extended: bool,
    len: usize,
    fd: bool,
    sender: String,
    cycle_time_ms: Option<u32>,
    signals: Vec<Signal>,
    comment: Option<String>,
    order: Vec<usize>,
) -> Message {
    let counter = signals
        .iter()
        .position(|s| s.name == COUNTER_SIGNAL && is_raw_unsigned(s) && s.size == 4);
    let checksum = signals.iter().position(|s| {
        s.name == CHECKSUM_SIGNAL && is_raw_unsigned(s) && s.size == 8 && s.layout.shift % 8 == 0
    });
    let checksum_byte = checksum.and_then(|i| {
        let bits = signals[i].layout.payload_bits();
        let w = bits.iter().position(|&b| b != 0)?;
        Some(w * 8 + bits[w].trailing_zeros() as usize / 8)
    });
    Message {
        name,
        id,
        extended,
        len,
        fd,
        bus: Bus::MAIN,
        sender,
        cycle_time_ms,
        signals,
        counter,
        checksum,
        comment,
        order,
        checksum_byte,
    }
}

fn is_raw_unsigned(s: &Signal) -> bool {
    s.value_type == ValueType::Unsigned
        && s.factor == 1.0
        && s.offset == 0.0
        && s.multiplex == Multiplex::Plain
}

/// Compile one signal's layout; `None` when it does not fit `len` bytes.
pub(crate) fn layout(order: ByteOrder, start: u32, size: u32, len: usize) -> Option<Layout> {
    Layout::new(order, start, size, len)
}
