//! The map's per-message declarations (`[messages.NAME]`): the E2E scheme of a message, which
//! a DBC has no standard place for. See `dbc/README.md`, "The map", for the syntax:
//!
//! ```toml
//! [messages.WHL_SPD11]
//! counter = { signals = ["AliveCounter_LSB", "AliveCounter_MSB"] }   # least significant first
//! checksum = { signals = ["Checksum_LSB", "Checksum_MSB"], algorithm = "bit-count-xor", constant = 9 }
//!
//! [messages.ESP12]
//! e2e = "none"
//! ```
//!
//! Every error names the file, the key (`[messages] NAME.checksum.algorithm`) and what is
//! wrong.

use serde::Deserialize;

use super::dbc::{Message, Network};
use super::e2e::{Algorithm, Counter, DataIdMode, Fields, Scheme};
use super::map::MapError;

/// One `[messages.NAME]` table.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct MessageEntry {
    /// `"none"` (no counter, no checksum) or `"tvgw"` (tvgw's own, the default).
    e2e: Option<String>,
    counter: Option<CounterEntry>,
    checksum: Option<ChecksumEntry>,
}

/// Where a value is: one signal, or several with their order.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CounterEntry {
    signal: Option<String>,
    signals: Option<Vec<String>>,
    /// `"lsb-first"` (default) or `"msb-first"`: the order of `signals`.
    order: Option<String>,
    /// [bit] the counter's width (default: the signals' total).
    width: Option<u32>,
    /// Added per transmission (default 1).
    step: Option<u32>,
    /// Number of counter values (default 2^width; 15 under Profile 1).
    modulus: Option<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ChecksumEntry {
    signal: Option<String>,
    signals: Option<Vec<String>>,
    order: Option<String>,
    algorithm: String,
    data_id: Option<u32>,
    data_id_mode: Option<String>,
    data_id_nibble: Option<String>,
    data_ids: Option<Vec<u32>>,
    constant: Option<u32>,
    include_counter: Option<bool>,
    include_id: Option<bool>,
    include_length: Option<bool>,
    init: Option<u32>,
    xor_out: Option<u32>,
}

/// The algorithm names of the map, in the order of the documentation.
pub const ALGORITHMS: [&str; 10] = [
    "tvgw",
    "e2e-profile1",
    "e2e-profile2",
    "e2e-profile5",
    "crc8-j1850",
    "crc16-ccitt",
    "xor",
    "nibble-sum",
    "byte-sum",
    "bit-count-xor",
];

struct Ctx<'a> {
    file: &'a str,
    name: &'a str,
    msg: &'a Message,
}

impl Ctx<'_> {
    fn err(&self, key: &str, detail: impl Into<String>) -> MapError {
        MapError::Binding {
            file: self.file.to_string(),
            section: "messages",
            key: format!("{}{key}", self.name),
            detail: detail.into(),
        }
    }

    /// Signal indices of `signal` / `signals`, least significant first.
    fn fields(
        &self,
        key: &str,
        signal: &Option<String>,
        signals: &Option<Vec<String>>,
        order: &Option<String>,
    ) -> Result<Vec<usize>, MapError> {
        let names: Vec<&String> = match (signal, signals) {
            (Some(s), None) => vec![s],
            (None, Some(v)) if !v.is_empty() => v.iter().collect(),
            (Some(_), Some(_)) => return Err(self.err(key, "give `signal` or `signals`, not both")),
            _ => return Err(self.err(key, "needs `signal` (or `signals`, a list)")),
        };
        let mut idx = Vec::with_capacity(names.len());
        for n in names {
            idx.push(self.msg.signal_index(n).ok_or_else(|| {
                self.err(key, format!("message {} has no signal {n}", self.msg.name))
            })?);
        }
        match order.as_deref() {
            None | Some("lsb-first") => {}
            Some("msb-first") => idx.reverse(),
            Some(o) => {
                return Err(self.err(
                    &format!("{key}.order"),
                    format!("\"{o}\": use \"lsb-first\" or \"msb-first\""),
                ))
            }
        }
        Ok(idx)
    }
}

fn number(ctx: &Ctx, key: &str, v: u32, max: u32) -> Result<u32, MapError> {
    if v > max {
        return Err(ctx.err(key, format!("{v} is over {max}")));
    }
    Ok(v)
}

/// The checksum's algorithm with its parameters; a parameter the algorithm does not use is an
/// error, so that a typo does not pass silently.
fn algorithm(ctx: &Ctx, c: &ChecksumEntry) -> Result<Algorithm, MapError> {
    let alg = match c.algorithm.as_str() {
        "tvgw" => Algorithm::Tvgw,
        "e2e-profile1" => profile1(ctx, c)?,
        "e2e-profile2" => Algorithm::Profile2 {
            data_ids: data_id_list(ctx, c)?,
        },
        "e2e-profile5" => Algorithm::Profile5 {
            data_id: data_id(ctx, c)?,
        },
        "crc16-ccitt" => Algorithm::Crc16Ccitt {
            init: number(ctx, ".checksum.init", c.init.unwrap_or(0), 0xFFFF)? as u16,
            xor_out: number(ctx, ".checksum.xor_out", c.xor_out.unwrap_or(0), 0xFFFF)? as u16,
            include_id: c.include_id.unwrap_or(false),
        },
        "crc8-j1850" => Algorithm::Crc8J1850 {
            init: number(ctx, ".checksum.init", c.init.unwrap_or(0xFF), 255)? as u8,
            xor_out: number(ctx, ".checksum.xor_out", c.xor_out.unwrap_or(0xFF), 255)? as u8,
        },
        "xor" => Algorithm::Xor,
        "nibble-sum" => Algorithm::NibbleSum {
            constant: constant(ctx, c)?,
            include_id: c.include_id.unwrap_or(false),
        },
        "byte-sum" => Algorithm::ByteSum {
            constant: constant(ctx, c)?,
            include_id: c.include_id.unwrap_or(false),
            include_length: c.include_length.unwrap_or(false),
        },
        "bit-count-xor" => Algorithm::BitCountXor {
            constant: constant(ctx, c)?,
        },
        other => {
            return Err(ctx.err(
                ".checksum.algorithm",
                format!("\"{other}\" is not one of {}", ALGORITHMS.join(", ")),
            ))
        }
    };
    let p1 = matches!(alg, Algorithm::Profile1 { .. });
    let p2 = matches!(alg, Algorithm::Profile2 { .. });
    let id = p1 || p2 || matches!(alg, Algorithm::Profile5 { .. });
    let sum = matches!(alg, Algorithm::NibbleSum { .. } | Algorithm::ByteSum { .. });
    let simple = sum || matches!(alg, Algorithm::Xor | Algorithm::BitCountXor { .. });
    let crc16 = matches!(alg, Algorithm::Crc16Ccitt { .. });
    let crc = crc16 || matches!(alg, Algorithm::Crc8J1850 { .. });
    let unused = [
        ("data_id", !id && c.data_id.is_some()),
        ("data_ids", !p2 && c.data_ids.is_some()),
        ("data_id_mode", !p1 && c.data_id_mode.is_some()),
        ("data_id_nibble", !p1 && c.data_id_nibble.is_some()),
        (
            "constant",
            !sum && !matches!(alg, Algorithm::BitCountXor { .. }) && c.constant.is_some(),
        ),
        ("include_counter", !simple && c.include_counter.is_some()),
        ("include_id", !sum && !crc16 && c.include_id.is_some()),
        (
            "include_length",
            !matches!(alg, Algorithm::ByteSum { .. }) && c.include_length.is_some(),
        ),
        ("init", !crc && c.init.is_some()),
        ("xor_out", !crc && c.xor_out.is_some()),
    ];
    match unused.iter().find(|(_, bad)| *bad) {
        Some((name, _)) => Err(ctx.err(
            &format!(".checksum.{name}"),
            format!("not used by algorithm \"{}\"", c.algorithm),
        )),
        None => Ok(alg),
    }
}

/// The 8-bit `constant` of a simple checksum (default 0).
fn constant(ctx: &Ctx, c: &ChecksumEntry) -> Result<u8, MapError> {
    Ok(number(ctx, ".checksum.constant", c.constant.unwrap_or(0), 255)? as u8)
}

/// The 16-bit `data_id` an algorithm needs.
fn data_id(ctx: &Ctx, c: &ChecksumEntry) -> Result<u16, MapError> {
    match c.data_id {
        Some(v) => Ok(number(ctx, ".checksum.data_id", v, 0xFFFF)? as u16),
        None => Err(ctx.err(".checksum", "this algorithm needs `data_id`")),
    }
}

/// AUTOSAR Profile 1: data ID, its mode, and in mode nibble the nibble's signal.
fn profile1(ctx: &Ctx, c: &ChecksumEntry) -> Result<Algorithm, MapError> {
    let mode = match c.data_id_mode.as_deref().unwrap_or("both") {
        "both" => DataIdMode::Both,
        "alt" | "alternating" => DataIdMode::Alternating,
        "low" => DataIdMode::Low,
        "nibble" => DataIdMode::Nibble,
        m => {
            return Err(ctx.err(
                ".checksum.data_id_mode",
                format!("\"{m}\": use \"both\", \"alt\", \"low\" or \"nibble\""),
            ))
        }
    };
    let nibble = match &c.data_id_nibble {
        Some(n) => Some(ctx.msg.signal_index(n).ok_or_else(|| {
            ctx.err(
                ".checksum.data_id_nibble",
                format!("message {} has no signal {n}", ctx.msg.name),
            )
        })? as u16),
        None => None,
    };
    Ok(Algorithm::Profile1 {
        data_id: data_id(ctx, c)?,
        mode,
        nibble,
    })
}

/// AUTOSAR Profile 2's data-ID list: 16 values, or one `data_id` for every counter value.
fn data_id_list(ctx: &Ctx, c: &ChecksumEntry) -> Result<[u8; 16], MapError> {
    match (&c.data_ids, c.data_id) {
        (Some(v), None) if v.len() == 16 => {
            let mut ids = [0u8; 16];
            for (k, (slot, &x)) in ids.iter_mut().zip(v).enumerate() {
                *slot = number(ctx, &format!(".checksum.data_ids[{k}]"), x, 255)? as u8;
            }
            Ok(ids)
        }
        (Some(v), None) => Err(ctx.err(
            ".checksum.data_ids",
            format!(
                "{} values: Profile 2 needs 16, one per counter value",
                v.len()
            ),
        )),
        (None, Some(one)) => Ok([number(ctx, ".checksum.data_id", one, 255)? as u8; 16]),
        _ => Err(ctx.err(
            ".checksum",
            "Profile 2 needs `data_ids` (16 values) or one `data_id` for all counters",
        )),
    }
}

fn counter(ctx: &Ctx, c: &CounterEntry, profile1: bool) -> Result<Counter, MapError> {
    let key = ".counter";
    let idx = ctx.fields(key, &c.signal, &c.signals, &c.order)?;
    let fields = Fields::new(ctx.msg, &idx).map_err(|e| ctx.err(key, e))?;
    let total = fields.width();
    if total > 8 {
        return Err(ctx.err(key, format!("{total} bits: a counter has at most 8")));
    }
    let width = match c.width {
        Some(w) if (1..=total).contains(&w) => w,
        Some(w) => {
            return Err(ctx.err(
                ".counter.width",
                format!("{w} bits: the counter's signals hold 1 to {total}"),
            ))
        }
        None => total,
    };
    let default_modulus = if profile1 && width == 4 {
        15
    } else {
        1 << width
    };
    let modulus = c.modulus.unwrap_or(default_modulus);
    if modulus < 2 || modulus > 1 << width {
        return Err(ctx.err(
            ".counter.modulus",
            format!(
                "{modulus}: a {width}-bit counter has 2 to {} values",
                1u32 << width
            ),
        ));
    }
    let step = c.step.unwrap_or(1);
    if step == 0 || step >= modulus {
        return Err(ctx.err(
            ".counter.step",
            format!("{step}: must be 1 to {}", modulus - 1),
        ));
    }
    Ok(Counter {
        fields,
        modulus: modulus as u16,
        step: step as u16,
    })
}

/// The scheme one `[messages.NAME]` table declares for `msg`.
fn scheme(ctx: &Ctx, e: &MessageEntry) -> Result<Scheme, MapError> {
    match (e.e2e.as_deref(), &e.counter, &e.checksum) {
        (Some("none"), None, None) => return Ok(Scheme::NONE),
        (Some("tvgw"), None, None) => {
            return Scheme::tvgw(ctx.msg).map_err(|_| {
                ctx.err(
                    ".e2e",
                    format!(
                        "message {} has no COUNTER (4 bits) and CHECKSUM (8 bits on a byte) for tvgw's own scheme",
                        ctx.msg.name
                    ),
                )
            })
        }
        (Some("none" | "tvgw"), _, _) => {
            return Err(ctx.err(
                ".e2e",
                "`e2e` names a whole scheme: leave out `counter` and `checksum`, or `e2e`",
            ))
        }
        (Some(other), _, _) => {
            return Err(ctx.err(
                ".e2e",
                format!("\"{other}\": use \"none\" or \"tvgw\", or declare `counter` and `checksum`"),
            ))
        }
        (None, None, None) => {
            return Err(ctx.err(
                "",
                "declares nothing: give `counter` and `checksum`, or `e2e = \"none\"`",
            ))
        }
        (None, _, _) => {}
    }
    let alg = e.checksum.as_ref().map(|c| algorithm(ctx, c)).transpose()?;
    let profile1 = matches!(alg, Some(Algorithm::Profile1 { .. }));
    let counter = e
        .counter
        .as_ref()
        .map(|c| counter(ctx, c, profile1))
        .transpose()?;
    let checksum = match (&e.checksum, alg) {
        (Some(c), Some(a)) => Some((
            ctx.fields(".checksum", &c.signal, &c.signals, &c.order)?,
            a,
            c.include_counter.unwrap_or(false),
        )),
        _ => None,
    };
    Scheme::new(
        ctx.msg,
        counter,
        checksum.as_ref().map(|(s, a, i)| (s.as_slice(), *a, *i)),
    )
    .map_err(|e| ctx.err(".checksum", e))
}

/// The declared scheme of every message the `[messages]` table names, by message index.
pub(crate) fn declared(
    file: &str,
    table: &std::collections::BTreeMap<String, MessageEntry>,
    net: &Network,
) -> Result<Vec<Option<Scheme>>, MapError> {
    let mut out = vec![None; net.messages.len()];
    for (name, entry) in table {
        let m = net.message_named(name).map_err(|why| MapError::Binding {
            file: file.to_string(),
            section: "messages",
            key: name.clone(),
            detail: why.to_string(),
        })?;
        let ctx = Ctx {
            file,
            name,
            msg: &net.messages[m],
        };
        out[m] = Some(scheme(&ctx, entry)?);
    }
    Ok(out)
}
