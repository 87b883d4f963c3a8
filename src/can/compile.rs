//! From the `can-dbc` syntax tree to a compiled [`Network`]: resolve value types
//! (`SIG_VALTYPE_`), value tables, comments, cycle times, frame formats (`VFrameFormat`), long
//! names and multiplexing (simple, extended, cascaded), and check every signal against its
//! message.
//!
//! Strict (the daemon): the first message that cannot be compiled is the error. Lenient
//! (`decode`, `dbc`): such a message is skipped with a [`DbcWarning`] naming it, and a classic
//! message longer than 8 bytes (which no classic bus carries, but which decodes as written) is
//! kept with one.

use std::collections::HashMap;

use can_dbc::{
    AttributeDefinition, AttributeValue, AttributeValueType, Comment, Dbc, MessageId,
    MultiplexIndicator, NumericValue,
};

use super::bus::Bus;
use super::dbc::{self, DbcError, DbcWarning, Network, SkippedMessage};
use super::message_id::{identifier, raw_message_ids, shared_keys, Written};
use super::signal::{ByteOrder, Multiplex, Signal, ValueType, MAX_PAYLOAD};

/// Vector's pseudo-message for signals that belong to no message.
const INDEPENDENT_SIGNALS: &str = "VECTOR__INDEPENDENT_SIG_MSG";

/// `VFrameFormat` values when the DBC defines the attribute as an integer (Vector's order).
const FRAME_FORMATS: [&str; 16] = [
    "StandardCAN",
    "ExtendedCAN",
    "reserved",
    "J1939PG",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "reserved",
    "StandardCAN_FD",
    "ExtendedCAN_FD",
];

/// What the messages of one DBC look up while they are compiled.
struct Context<'a> {
    dbc: &'a Dbc,
    file: &'a str,
    comments_msg: HashMap<MessageId, &'a str>,
    comments_sig: HashMap<(MessageId, &'a str), &'a str>,
    long_msg: HashMap<MessageId, &'a str>,
    long_sig: HashMap<(MessageId, &'a str), &'a str>,
    long_node: HashMap<&'a str, &'a str>,
    /// `VFrameFormat` value names by index, when the DBC defines the attribute.
    frame_formats: Option<Vec<&'a str>>,
}

impl<'a> Context<'a> {
    fn new(dbc: &'a Dbc, file: &'a str) -> Self {
        let mut comments_msg = HashMap::new();
        let mut comments_sig = HashMap::new();
        for c in &dbc.comments {
            match c {
                Comment::Message { id, comment } => {
                    comments_msg.insert(*id, comment.as_str());
                }
                Comment::Signal {
                    message_id,
                    name,
                    comment,
                } => {
                    comments_sig.insert((*message_id, name.as_str()), comment.as_str());
                }
                _ => {}
            }
        }
        let text = |v: &'a AttributeValue| match v {
            AttributeValue::String(s) if !s.is_empty() => Some(s.as_str()),
            _ => None,
        };
        let long_msg = dbc
            .attribute_values_message
            .iter()
            .filter(|a| a.name == "SystemMessageLongSymbol")
            .filter_map(|a| Some((a.message_id, text(&a.value)?)))
            .collect();
        let long_sig = dbc
            .attribute_values_signal
            .iter()
            .filter(|a| a.name == "SystemSignalLongSymbol")
            .filter_map(|a| Some(((a.message_id, a.signal_name.as_str()), text(&a.value)?)))
            .collect();
        let long_node = dbc
            .attribute_values_node
            .iter()
            .filter(|a| a.name == "SystemNodeLongSymbol")
            .filter_map(|a| Some((a.node_name.as_str(), text(&a.value)?)))
            .collect();
        let frame_formats = dbc.attribute_definitions.iter().find_map(|d| match d {
            AttributeDefinition::Message(name, ty) if name == "VFrameFormat" => Some(match ty {
                AttributeValueType::Enum(v) => v.iter().map(String::as_str).collect(),
                _ => FRAME_FORMATS.to_vec(),
            }),
            _ => None,
        });
        Context {
            dbc,
            file,
            comments_msg,
            comments_sig,
            long_msg,
            long_sig,
            long_node,
            frame_formats,
        }
    }

    fn node<'b>(&self, name: &'b str) -> &'b str
    where
        'a: 'b,
    {
        self.long_node.get(name).copied().unwrap_or(name)
    }

    /// Whether the message's `VFrameFormat` (its own or the default) is a CAN FD format.
    fn is_fd(&self, id: MessageId) -> bool {
        let Some(formats) = &self.frame_formats else {
            return false;
        };
        let name = match self.dbc.resolved_message_attribute(id, "VFrameFormat") {
            Some(AttributeValue::String(s)) => Some(s.as_str()),
            Some(AttributeValue::Uint(u)) => usize::try_from(*u)
                .ok()
                .and_then(|i| formats.get(i).copied()),
            Some(AttributeValue::Int(i)) => usize::try_from(*i)
                .ok()
                .and_then(|i| formats.get(i).copied()),
            _ => None,
        };
        name.is_some_and(|n| n.ends_with("CAN_FD"))
    }
}

/// Both loads of one DBC text: the lenient ([`Network::parse_lenient`]) and the strict
/// ([`Network::parse`]).
pub type BothLoads = (
    Result<(Network, Vec<DbcWarning>), DbcError>,
    Result<Network, DbcError>,
);

impl Network {
    /// Both loads from one parse. Errors when the text does not parse, as both loads then
    /// do. For a caller comparing the two (the fuzz property), which would otherwise pay the
    /// parse, most of a load's cost, twice.
    pub fn parse_both(text: &str, source: &str) -> Result<BothLoads, DbcError> {
        let dbc = syntax(text, source)?;
        let strict = compile(&dbc, text, source, false).map(|(n, _)| n);
        Ok((compile(&dbc, text, source, true), strict))
    }
}

pub(crate) use super::syntax::syntax;

/// Compile `dbc`, the tree of `text`; `file` names it in errors. With `lenient`, messages
/// that cannot be compiled are skipped (see the module documentation) and listed in the
/// warnings.
pub(crate) fn compile(
    dbc: &Dbc,
    text: &str,
    file: &str,
    lenient: bool,
) -> Result<(Network, Vec<DbcWarning>), DbcError> {
    let ctx = Context::new(dbc, file);
    let mut warnings = Vec::new();
    let mut messages = Vec::with_capacity(dbc.messages.len());
    let mut skipped = Vec::new();
    // The identifiers as written, where each statement pairs with its message.
    let raw = raw_message_ids(text);
    let aligned = raw.len() == dbc.messages.len()
        && raw
            .iter()
            .zip(&dbc.messages)
            .all(|((n, _), m)| *n == m.name);
    let written: Vec<Written> = (dbc.messages.iter().enumerate())
        .map(|(k, m)| Written::of(m.id, aligned.then(|| raw[k].1)))
        .collect();
    let shared = shared_keys(dbc, &written);
    for (k, m) in dbc.messages.iter().enumerate() {
        if m.name == INDEPENDENT_SIGNALS {
            continue;
        }
        let written = written[k];
        match compile_message(&ctx, m, written, lenient) {
            Ok((msg, warning)) => {
                if let Some(other) = shared[k] {
                    warnings.push(DbcWarning {
                        error: DbcError::Message {
                            file: file.to_string(),
                            message: m.name.clone(),
                            detail: format!("the DBC parser keys it by the identifier of message {other} too (both cut to 16 bits): its attributes, value tables, signal types and comments may be that message's"),
                        },
                        skipped: false,
                    });
                }
                messages.push(msg);
                warnings.extend(warning);
            }
            Err(error) if lenient => {
                let (id, extended) = written.best_guess();
                skipped.push(SkippedMessage {
                    bus: Bus(0),
                    name: m.name.clone(),
                    id,
                    extended,
                    reason: error.to_string(),
                });
                warnings.push(DbcWarning {
                    error,
                    skipped: true,
                })
            }
            Err(error) => return Err(error),
        }
    }
    let nodes = dbc
        .nodes
        .iter()
        .map(|n| ctx.node(&n.0).to_string())
        .collect();
    let mut net = Network::assemble(messages, nodes, file, lenient.then_some(&mut warnings))?;
    // In file order: the messages that did not compile, then the identifiers or names taken.
    skipped.append(&mut net.skipped);
    net.skipped = skipped;
    Ok((net, warnings))
}

/// One message; with `lenient`, a classic message over 8 bytes, and an identifier over 0x7FF
/// written without the extended flag, are kept with a warning.
fn compile_message(
    ctx: &Context,
    m: &can_dbc::Message,
    written: Written,
    lenient: bool,
) -> Result<(dbc::Message, Vec<DbcWarning>), DbcError> {
    let file = ctx.file;
    let merr = |detail: String| DbcError::Message {
        file: file.to_string(),
        message: m.name.clone(),
        detail,
    };
    let mut warnings = Vec::new();
    let (id, extended) = identifier(written, lenient, &merr, &mut warnings)?;
    let fd = ctx.is_fd(m.id);
    let len = usize::try_from(m.size).unwrap_or(usize::MAX);
    if len > MAX_PAYLOAD {
        return Err(merr(format!(
            "length {} bytes: CAN FD carries at most 64",
            m.size
        )));
    }
    if len > 8 && !fd {
        let e = merr(format!(
            "length {len} bytes: classic CAN carries at most 8 (a CAN FD message says so with VFrameFormat)"
        ));
        if !lenient {
            return Err(e);
        }
        warnings.push(DbcWarning {
            error: e,
            skipped: false,
        });
    }
    let mut signals = Vec::with_capacity(m.signals.len());
    for s in &m.signals {
        signals.push(compile_signal(ctx, m, s, len)?);
    }
    resolve_multiplexing(ctx.dbc, m, &mut signals, file)?;
    check_overlaps(&m.name, &signals, file)?;
    let order = decode_order(&m.name, &signals, file)?;
    // Long names last: SG_MUL_VAL_, VAL_, SIG_VALTYPE_ and comments name the short ones.
    for s in &mut signals {
        if let Some(long) = ctx.long_sig.get(&(m.id, s.name.as_str())) {
            s.name = long.to_string();
        }
        for r in &mut s.receivers {
            *r = ctx.node(r).to_string();
        }
    }
    let name = ctx
        .long_msg
        .get(&m.id)
        .map_or_else(|| m.name.clone(), |l| l.to_string());
    let msg = dbc::new_message(
        name,
        id,
        extended,
        len,
        fd,
        m.transmitter
            .as_deref()
            .map_or_else(|| "Vector__XXX".to_string(), |t| ctx.node(t).to_string()),
        cycle_time(ctx.dbc, m.id),
        signals,
        ctx.comments_msg.get(&m.id).map(|c| c.to_string()),
        order,
    );
    Ok((msg, warnings))
}

fn number(v: &NumericValue) -> f64 {
    match *v {
        NumericValue::Uint(u) => u as f64,
        NumericValue::Int(i) => i as f64,
        NumericValue::Double(d) => d,
    }
}

/// One signal of a message, every check with the error that names it.
///
/// Why this is long: the checks run in the order a DBC author reads the signal line, each
/// with its own message; split up they would pass the same six values around.
fn compile_signal(
    ctx: &Context,
    m: &can_dbc::Message,
    s: &can_dbc::Signal,
    len: usize,
) -> Result<Signal, DbcError> {
    let serr = |detail: String| DbcError::Signal {
        file: ctx.file.to_string(),
        message: m.name.clone(),
        signal: s.name.clone(),
        detail,
    };
    let byte_order = match s.byte_order {
        can_dbc::ByteOrder::LittleEndian => ByteOrder::Intel,
        can_dbc::ByteOrder::BigEndian => ByteOrder::Motorola,
    };
    let mut value_type = match s.value_type {
        can_dbc::ValueType::Signed => ValueType::Signed,
        can_dbc::ValueType::Unsigned => ValueType::Unsigned,
    };
    match ctx.dbc.extended_value_type_for_signal(m.id, &s.name) {
        Some(can_dbc::SignalExtendedValueType::IEEEfloat32Bit) => value_type = ValueType::Float32,
        Some(can_dbc::SignalExtendedValueType::IEEEdouble64bit) => value_type = ValueType::Float64,
        Some(can_dbc::SignalExtendedValueType::SignedOrUnsignedInteger) | None => {}
    }
    let start_bit =
        u32::try_from(s.start_bit).map_err(|_| serr("start bit out of range".into()))?;
    let size = u32::try_from(s.size).map_err(|_| serr("length out of range".into()))?;
    if size == 0 || size > 64 {
        return Err(serr(format!("length {size} bits: must be 1 to 64")));
    }
    match (value_type, size) {
        (ValueType::Float32, 32) | (ValueType::Float64, 64) => {}
        (ValueType::Float32, _) => return Err(serr(format!("float32 signal with {size} bits"))),
        (ValueType::Float64, _) => return Err(serr(format!("float64 signal with {size} bits"))),
        _ => {}
    }
    if !s.factor.is_finite() || !s.offset.is_finite() {
        return Err(serr("factor and offset must be finite".into()));
    }
    if s.factor == 0.0 {
        return Err(serr("factor is 0".into()));
    }
    let layout = dbc::layout(byte_order, start_bit, size, len).ok_or_else(|| {
        let order = match byte_order {
            ByteOrder::Intel => "Intel",
            ByteOrder::Motorola => "Motorola",
        };
        serr(format!(
            "{order} start bit {start_bit}, {size} bits does not fit the message's {len} bytes"
        ))
    })?;
    let choices = ctx
        .dbc
        .value_descriptions_for_signal(m.id, &s.name)
        .map(|v| v.iter().map(|d| (d.id, d.description.clone())).collect())
        .unwrap_or_default();
    Ok(Signal {
        name: s.name.clone(),
        start_bit,
        size,
        byte_order,
        value_type,
        factor: s.factor,
        offset: s.offset,
        min: number(&s.min),
        max: number(&s.max),
        unit: s.unit.clone(),
        receivers: s.receivers.clone(),
        multiplex: Multiplex::Plain,
        is_multiplexor: matches!(
            s.multiplexer_indicator,
            MultiplexIndicator::Multiplexor
                | MultiplexIndicator::MultiplexorAndMultiplexedSignal(_)
        ),
        choices,
        comment: ctx
            .comments_sig
            .get(&(m.id, s.name.as_str()))
            .map(|c| c.to_string()),
        layout,
    })
}

/// Attach every multiplexed signal to its multiplexor: by `SG_MUL_VAL_` (extended
/// multiplexing, which may cascade: a multiplexor that is itself multiplexed) where given,
/// else to the message's single `M` signal.
///
/// Why this is long: both ways of naming a multiplexor and their errors are resolved in
/// one pass over the message, so that each error can say which way was used.
fn resolve_multiplexing(
    dbc: &Dbc,
    m: &can_dbc::Message,
    signals: &mut [Signal],
    file: &str,
) -> Result<(), DbcError> {
    let serr = |sig: &str, detail: String| DbcError::Signal {
        file: file.to_string(),
        message: m.name.clone(),
        signal: sig.to_string(),
        detail,
    };
    let switches: Vec<usize> = signals
        .iter()
        .enumerate()
        .filter(|(_, s)| s.is_multiplexor)
        .map(|(i, _)| i)
        .collect();
    for &i in &switches {
        if !matches!(
            signals[i].value_type,
            ValueType::Unsigned | ValueType::Signed
        ) {
            return Err(serr(
                &signals[i].name,
                "a multiplexor must be an integer".into(),
            ));
        }
    }
    let extended: Vec<&can_dbc::ExtendedMultiplex> = dbc
        .extended_multiplex
        .iter()
        .filter(|e| e.message_id == m.id)
        .collect();
    for (i, src) in m.signals.iter().enumerate() {
        let ext = extended.iter().find(|e| e.signal_name == src.name);
        // A multiplexor written `M` that SG_MUL_VAL_ places under another multiplexor is
        // cascaded too (as some tools write it, and as cantools reads it).
        let value = match (src.multiplexer_indicator, ext) {
            (MultiplexIndicator::MultiplexedSignal(v), _)
            | (MultiplexIndicator::MultiplexorAndMultiplexedSignal(v), _) => v,
            (MultiplexIndicator::Multiplexor, Some(_)) => 0,
            (MultiplexIndicator::Plain | MultiplexIndicator::Multiplexor, _) => continue,
        };
        let (switch, values) = if let Some(e) = ext {
            let sw = signals
                .iter()
                .position(|s| s.name == e.multiplexor_signal_name && s.is_multiplexor)
                .ok_or_else(|| {
                    serr(
                        &src.name,
                        format!(
                            "SG_MUL_VAL_ names {} which is not a multiplexor",
                            e.multiplexor_signal_name
                        ),
                    )
                })?;
            (
                sw,
                e.mappings
                    .iter()
                    .map(|r| (r.min_value, r.max_value))
                    .collect(),
            )
        } else {
            let plain: Vec<usize> = switches
                .iter()
                .copied()
                .filter(|&j| {
                    j != i && m.signals[j].multiplexer_indicator == MultiplexIndicator::Multiplexor
                })
                .collect();
            match plain.as_slice() {
                [sw] => (*sw, vec![(value, value)]),
                [] => {
                    return Err(serr(
                        &src.name,
                        "multiplexed, but the message has no multiplexor".into(),
                    ))
                }
                _ => {
                    return Err(serr(
                        &src.name,
                        "several multiplexors and no SG_MUL_VAL_ entry saying which one selects it"
                            .into(),
                    ))
                }
            }
        };
        if switch == i {
            return Err(serr(&src.name, "multiplexed by itself".into()));
        }
        signals[i].multiplex = Multiplex::Multiplexed { switch, values };
    }
    Ok(())
}

/// Two signals may share bits only when they can never be in the same frame: both selected by
/// the same multiplexor with disjoint value ranges.
fn check_overlaps(message: &str, signals: &[Signal], file: &str) -> Result<(), DbcError> {
    let bits: Vec<_> = signals.iter().map(|s| s.layout.payload_bits()).collect();
    for (i, a) in signals.iter().enumerate() {
        for (j, b) in signals.iter().enumerate().skip(i + 1) {
            if bits[i].iter().zip(&bits[j]).all(|(x, y)| x & y == 0) {
                continue;
            }
            let exclusive = match (&a.multiplex, &b.multiplex) {
                (
                    Multiplex::Multiplexed {
                        switch: sa,
                        values: va,
                    },
                    Multiplex::Multiplexed {
                        switch: sb,
                        values: vb,
                    },
                ) => {
                    if sa == sb {
                        va.iter()
                            .all(|&(l1, h1)| vb.iter().all(|&(l2, h2)| h1 < l2 || h2 < l1))
                    } else {
                        // Nested multiplexing: selected by different multiplexors; cannot be
                        // decided statically without the tree, accept.
                        true
                    }
                }
                _ => false,
            };
            if !exclusive {
                return Err(DbcError::Signal {
                    file: file.to_string(),
                    message: message.to_string(),
                    signal: b.name.clone(),
                    detail: format!("shares bits with signal {}", a.name),
                });
            }
        }
    }
    Ok(())
}

/// Multiplexors before the signals they select (a topological order; cycles are errors).
fn decode_order(message: &str, signals: &[Signal], file: &str) -> Result<Vec<usize>, DbcError> {
    let n = signals.len();
    let mut depth = vec![0usize; n];
    for (i, d) in depth.iter_mut().enumerate() {
        let mut k = i;
        let mut steps = 0;
        while let Multiplex::Multiplexed { switch, .. } = &signals[k].multiplex {
            k = *switch;
            steps += 1;
            if steps > n {
                return Err(DbcError::Signal {
                    file: file.to_string(),
                    message: message.to_string(),
                    signal: signals[i].name.clone(),
                    detail: "multiplexor chain loops".into(),
                });
            }
        }
        *d = steps;
    }
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&i| depth[i]);
    Ok(order)
}

/// [ms] `GenMsgCycleTime` of a message (its own value or the attribute default); 0 or absent
/// means "not cyclic".
fn cycle_time(dbc: &Dbc, id: MessageId) -> Option<u32> {
    let v = match dbc.resolved_message_attribute(id, "GenMsgCycleTime")? {
        AttributeValue::Uint(u) => u32::try_from(*u).ok()?,
        AttributeValue::Int(i) => u32::try_from(*i).ok()?,
        AttributeValue::Double(d) if d.is_finite() && *d >= 0.0 && *d <= f64::from(u32::MAX) => {
            d.round() as u32
        }
        _ => return None,
    };
    (v > 0).then_some(v)
}
