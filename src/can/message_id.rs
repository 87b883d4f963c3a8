//! A message's identifier as the DBC text writes it: `BO_ ID NAME:`, bit 31 the extended flag.
//! `can-dbc` makes the number a `MessageId` and cuts one without the flag to 16 bits
//! (217056256, 0x0CF00400, becomes 0x0400, possibly another message's identifier), so the
//! compiler reads the numbers from the text itself and pairs them with the tree's messages
//! (`crate::can::compile`).

use std::collections::HashMap;

use can_dbc::MessageId;

use super::dbc::{DbcError, DbcWarning};

/// Each message statement's identifier as the text writes it, in order, with its name: what
/// `BO_ ID NAME:` says before `can-dbc` makes it a `MessageId`, which cuts an identifier
/// without the extended flag (bit 31) to 16 bits (217056256, 0x0CF00400, became 0x0400). Only
/// statements that start their line are read; the compiler pairs them with the tree's
/// messages by position and name (`crate::can::compile`).
pub(crate) fn raw_message_ids(text: &str) -> Vec<(&str, u64)> {
    let mut out = Vec::new();
    for line in text.lines() {
        let Some(rest) = line.trim_start().strip_prefix("BO_") else {
            continue;
        };
        if !rest.starts_with([' ', '\t']) {
            continue;
        }
        let mut words = rest.split_whitespace();
        let (Some(id), Some(name)) = (words.next(), words.next()) else {
            continue;
        };
        let name = name.split(':').next().unwrap_or(name);
        if let Ok(id) = id.parse::<u64>() {
            out.push((name, id));
        }
    }
    out
}

/// [bit] the extended flag of a DBC identifier.
const EXTENDED_FLAG: u64 = 1 << 31;
/// The largest 29-bit identifier.
const MAX_EXTENDED: u64 = 0x1FFF_FFFF;

/// A message's identifier as the DBC text writes it (bit 31: extended), or as `can-dbc` gave
/// it where the statement could not be paired with the tree's message.
#[derive(Clone, Copy)]
pub(crate) struct Written(u64);

impl Written {
    pub(crate) fn of(parsed: MessageId, raw: Option<u64>) -> Written {
        Written(raw.unwrap_or(match parsed {
            MessageId::Standard(id) => u64::from(id),
            MessageId::Extended(id) => u64::from(id) | EXTENDED_FLAG,
        }))
    }

    /// The identifier and whether it is extended, for a message that could not be compiled.
    pub(crate) fn best_guess(self) -> (u32, bool) {
        let id = (self.0 & MAX_EXTENDED) as u32;
        (id, self.0 & EXTENDED_FLAG != 0 || u64::from(id) > 0x7FF)
    }
}

/// The identifier of message `m` written `w`, and whether it is extended. A number over 0x7FF
/// without the extended flag is a 29-bit identifier written without it (hand-written J1939
/// DBCs, opendbc's Honda files): an error strictly, leniently read as such with a warning.
pub(crate) fn identifier(
    w: Written,
    lenient: bool,
    merr: &dyn Fn(String) -> DbcError,
    warnings: &mut Vec<DbcWarning>,
) -> Result<(u32, bool), DbcError> {
    let v = w.0;
    if v & EXTENDED_FLAG != 0 {
        let id = v & !EXTENDED_FLAG;
        return match u32::try_from(id) {
            Ok(id) if u64::from(id) <= MAX_EXTENDED => Ok((id, true)),
            _ => Err(merr(format!(
                "identifier {v}: an extended identifier has 29 bits (below 0x{:X})",
                EXTENDED_FLAG | (MAX_EXTENDED + 1)
            ))),
        };
    }
    if v <= 0x7FF {
        return Ok((v as u32, false));
    }
    let flagged = v | EXTENDED_FLAG;
    let detail = format!(
        "standard identifier 0x{v:X} is over 0x7FF (an extended one is written with bit 31 set: {flagged})"
    );
    if v > MAX_EXTENDED || !lenient {
        return Err(merr(detail));
    }
    warnings.push(DbcWarning {
        error: merr(format!("{detail}: read as the extended identifier 0x{v:X}")),
        skipped: false,
    });
    Ok((v as u32, true))
}

/// For each message of `dbc` (identifiers `written`, in order), another message whose
/// identifier `can-dbc` keys alike although the text writes them apart (both cut to the same
/// 16 bits): the attributes (cycle time, frame format), value tables, signal types and
/// comments the DBC gives by identifier are looked up by that key, and may be the other's.
pub(crate) fn shared_keys<'a>(dbc: &'a can_dbc::Dbc, written: &[Written]) -> Vec<Option<&'a str>> {
    let ms = &dbc.messages;
    let mut by_key: HashMap<MessageId, Vec<usize>> = HashMap::new();
    for (i, m) in ms.iter().enumerate() {
        by_key.entry(m.id).or_default().push(i);
    }
    (0..ms.len())
        .map(|i| {
            by_key[&ms[i].id]
                .iter()
                .find(|&&j| written[j].0 != written[i].0)
                .map(|&j| ms[j].name.as_str())
        })
        .collect()
}
