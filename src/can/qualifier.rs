//! An input's qualifiers (`valid_if` in the map): signals of its message that say whether the
//! sensor itself considers its value valid (a `*_STAT` or `*_DIAG` bit, a status enumeration),
//! and the raw values that mean "valid".

use std::collections::BTreeMap;

use serde::Deserialize;

use super::dbc::Message;
use super::signal::ValueType;

/// One raw value or a list of them.
#[derive(Deserialize)]
#[serde(
    untagged,
    expecting = "a raw value (an integer) or a list of raw values"
)]
pub(crate) enum RawValues {
    One(i64),
    Many(Vec<i64>),
}

/// The most qualifier signals one input may name.
pub const MAX_QUALIFIERS: usize = 4;

/// An input's qualifiers: signals of its message (unsigned, at most 8 bits) and the raw
/// values each may hold for the sensor to be valid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Qualifier {
    signal: [u16; MAX_QUALIFIERS],
    /// Valid raw values 0..=255 as a bit set.
    valid: [[u64; 4]; MAX_QUALIFIERS],
    n: u8,
}

impl Qualifier {
    /// The qualifiers of `table` (signal name to valid raw value or values) in `msg`; the
    /// error says what does not fit.
    pub(crate) fn new(
        table: &BTreeMap<String, RawValues>,
        msg: &Message,
    ) -> Result<Qualifier, String> {
        if table.is_empty() || table.len() > MAX_QUALIFIERS {
            return Err(format!("names 1 to {MAX_QUALIFIERS} qualifier signals"));
        }
        let mut q = Qualifier {
            signal: [0; MAX_QUALIFIERS],
            valid: [[0; 4]; MAX_QUALIFIERS],
            n: table.len() as u8,
        };
        for (k, (name, values)) in table.iter().enumerate() {
            let i = msg
                .signal_index(name)
                .ok_or_else(|| format!("message {} has no signal {name}", msg.name))?;
            let s = &msg.signals[i];
            if s.value_type != ValueType::Unsigned || s.size > 8 {
                return Err(format!(
                    "qualifier {name} must be an unsigned signal of at most 8 bits ({name} has {} bits)",
                    s.size
                ));
            }
            q.signal[k] = i as u16;
            let list = match values {
                RawValues::One(v) => std::slice::from_ref(v),
                RawValues::Many(v) if !v.is_empty() => v.as_slice(),
                RawValues::Many(_) => return Err(format!("{name}: an empty list")),
            };
            for &v in list {
                let max = (1i64 << s.size) - 1;
                if !(0..=max).contains(&v) {
                    return Err(format!(
                        "{name} = {v}: a raw value of its {} bits is 0 to {max}",
                        s.size
                    ));
                }
                q.valid[k][(v / 64) as usize] |= 1 << (v % 64);
            }
        }
        Ok(q)
    }

    /// The qualifier signals (indices into the message's signals).
    pub fn signals(&self) -> impl Iterator<Item = usize> + '_ {
        self.signal[..usize::from(self.n)]
            .iter()
            .map(|&s| usize::from(s))
    }

    fn allows(&self, k: usize, raw: u64) -> bool {
        raw < 256 && self.valid[k][(raw / 64) as usize] & (1 << (raw % 64)) != 0
    }

    /// Whether the sensor reports itself valid in a frame of `msg` decoded into `values`
    /// (physical values, one per signal; NaN for a qualifier the frame does not carry).
    pub fn is_valid(&self, msg: &Message, values: &[f64]) -> bool {
        self.signals().enumerate().all(|(k, i)| {
            let s = &msg.signals[i];
            let raw = ((values[i] - s.offset) / s.factor).round();
            raw.is_finite() && raw >= 0.0 && self.allows(k, raw as u64)
        })
    }

    /// A physical value of each qualifier signal that means "valid" (the smallest raw), for a
    /// sender that reports a healthy sensor.
    pub fn valid_values<'a>(&'a self, msg: &'a Message) -> impl Iterator<Item = (usize, f64)> + 'a {
        self.values(msg, true)
    }

    /// A physical value of each qualifier signal that means "invalid" (the smallest raw its
    /// bits hold that the map does not list), for a sender that reports a failed sensor.
    pub fn invalid_values<'a>(
        &'a self,
        msg: &'a Message,
    ) -> impl Iterator<Item = (usize, f64)> + 'a {
        self.values(msg, false)
    }

    fn values<'a>(
        &'a self,
        msg: &'a Message,
        valid: bool,
    ) -> impl Iterator<Item = (usize, f64)> + 'a {
        self.signals().enumerate().map(move |(k, i)| {
            let s = &msg.signals[i];
            let top = 1u64 << s.size.min(8);
            let raw = (0..top).find(|&r| self.allows(k, r) == valid).unwrap_or(0);
            (i, raw as f64 * s.factor + s.offset)
        })
    }
}

#[cfg(test)]
#[path = "qualifier_tests.rs"]
mod tests;
