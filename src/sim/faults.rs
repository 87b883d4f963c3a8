//! Fault injection for the simulated vehicle ECU: pure, time passed in.
//!
//! A [`FaultInjector`] sits between the simulated ECU's frame source and the bus. Every
//! frame the ECU is about to send goes through [`FaultInjector::filter`] (which may drop or
//! alter it), and [`FaultInjector::extra`] adds frames of its own (a flood, a spoofed torque
//! request). Each fault is active from its start time for its duration (or forever).
//!
//! Counters and checksums are those of each message's E2E scheme: tvgw's own `COUNTER` and
//! `CHECKSUM` by default, the signal map's ([`FaultInjector::with_map`]) where it declares
//! one, so a fault acts on a production network's split counter or 4-bit checksum alike.
//!
//! Faults are written `KIND[:ARG]@START_S[+DURATION_S]` (the `--fault` option of
//! `tvgw sim-ecu`, and the tests):
//!
//! | kind | ARG (default) | effect |
//! |---|---|---|
//! | `stop` | message (`IMU`) | the message is no longer sent |
//! | `crc` | message (`WHEEL_SPEEDS`) | every bit of its checksum field(s) inverted |
//! | `counter-freeze` | message (`STEERING`) | its counter stays at its value at the start, checksum valid |
//! | `wrong-length` | message (`IMU`) | the last byte is cut off |
//! | `value` | `MESSAGE.SIGNAL=VALUE` (`IMU.YAW_RATE=250`) | the signal is set to VALUE (DBC units), CRC valid |
//! | `scale` | `MESSAGE.SIGNAL*FACTOR` (`WHEEL_SPEEDS.WHEEL_SPEED_FL*1.5`) | the signal is multiplied, CRC valid |
//! | `flood` | frames per second (`3000`) | frames on identifiers the DBC does not define |
//! | `spoof` | message (`MOTOR_TORQUE_REQ_FL`) | another sender on that message every 5 ms, valid E2E, 1000 Nm |
//! | `motor-status-stop` | - | no `MOTOR_STATUS_*` is sent |
//! | `motor-fault` | message (`MOTOR_STATUS_RL`) | MOTOR_FAULT set, CRC valid |
//!
//! Why this is long: the fault language (parse, print, check against the network) and the
//! injector that acts on it are one concern and change together; a fifth of the file is
//! their unit tests.

use std::fmt;
use std::str::FromStr;

use super::bus::BusFrame;
use crate::can::e2e::Scheme;
use crate::can::frame::{is_fd_len, CANFD_MAX_LEN};
use crate::can::map::SignalMap;
use crate::can::{Bus, CanFrame, Message, Network};

/// What a fault does.
#[derive(Clone, Debug, PartialEq)]
pub enum FaultKind {
    /// Drop every frame of the message.
    Stop(String),
    /// Invert the CHECKSUM byte.
    CorruptCrc(String),
    /// Keep COUNTER at its value when the fault starts (CRC recomputed).
    FreezeCounter(String),
    /// Cut the last byte.
    WrongLength(String),
    /// Set a signal to a value in DBC units (CRC recomputed).
    SetValue {
        message: String,
        signal: String,
        value: f64,
    },
    /// Multiply a signal (CRC recomputed).
    Scale {
        message: String,
        signal: String,
        factor: f64,
    },
    /// Frames on identifiers the DBC does not define, at this rate [1/s].
    Flood(f64),
    /// Another sender on one of tvgw's messages.
    Spoof(String),
    /// Drop every `MOTOR_STATUS_*` frame.
    StopMotorStatus,
    /// Set MOTOR_FAULT in a motor status message.
    MotorFault(String),
}

/// One fault with its timing.
#[derive(Clone, Debug, PartialEq)]
pub struct FaultSpec {
    /// What it does.
    pub kind: FaultKind,
    /// [s] when it starts.
    pub start_s: f64,
    /// [s] how long it lasts; `None`: to the end.
    pub duration_s: Option<f64>,
}

/// A fault specification that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FaultError {
    /// The text does not follow `KIND[:ARG]@START_S[+DURATION_S]`.
    #[error("fault `{spec}`: {reason} (expected KIND[:ARG]@START_S[+DURATION_S])")]
    Syntax { spec: String, reason: String },
    /// A message or signal the network does not have.
    #[error("fault `{spec}`: {what} is not in the DBC")]
    Unknown { spec: String, what: String },
}

fn syntax(spec: &str, reason: impl Into<String>) -> FaultError {
    FaultError::Syntax {
        spec: spec.to_string(),
        reason: reason.into(),
    }
}

fn parse_time(spec: &str, what: &str, s: &str) -> Result<f64, FaultError> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(syntax(
            spec,
            format!("{what} `{s}` is not a time in seconds >= 0"),
        )),
    }
}

impl FromStr for FaultSpec {
    type Err = FaultError;

    fn from_str(spec: &str) -> Result<Self, FaultError> {
        let (what, when) = spec
            .split_once('@')
            .ok_or_else(|| syntax(spec, "no `@START_S`"))?;
        let (start, dur) = match when.split_once('+') {
            Some((s, d)) => (s, Some(parse_time(spec, "duration", d)?)),
            None => (when, None),
        };
        let start_s = parse_time(spec, "start", start)?;
        let (kind, arg) = match what.split_once(':') {
            Some((k, a)) => (k.trim(), Some(a.trim())),
            None => (what.trim(), None),
        };
        let msg = |default: &str| arg.unwrap_or(default).to_string();
        let sig_arg = |default: &str, sep: char| -> Result<(String, String, f64), FaultError> {
            let a = arg.unwrap_or(default);
            let (path, num) = a.split_once(sep).ok_or_else(|| {
                syntax(spec, format!("`{a}`: expected MESSAGE.SIGNAL{sep}NUMBER"))
            })?;
            let (m, s) = path
                .split_once('.')
                .ok_or_else(|| syntax(spec, format!("`{path}`: expected MESSAGE.SIGNAL")))?;
            let v: f64 = num
                .trim()
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| syntax(spec, format!("`{num}` is not a finite number")))?;
            Ok((m.trim().to_string(), s.trim().to_string(), v))
        };
        let kind = match kind {
            "stop" => FaultKind::Stop(msg("IMU")),
            "crc" => FaultKind::CorruptCrc(msg("WHEEL_SPEEDS")),
            "counter-freeze" => FaultKind::FreezeCounter(msg("STEERING")),
            "wrong-length" => FaultKind::WrongLength(msg("IMU")),
            "value" => {
                let (message, signal, value) = sig_arg("IMU.YAW_RATE=250", '=')?;
                FaultKind::SetValue {
                    message,
                    signal,
                    value,
                }
            }
            "scale" => {
                let (message, signal, factor) = sig_arg("WHEEL_SPEEDS.WHEEL_SPEED_FL*1.5", '*')?;
                FaultKind::Scale {
                    message,
                    signal,
                    factor,
                }
            }
            "flood" => {
                let rate = match arg {
                    None => 3000.0,
                    Some(a) => a
                        .parse::<f64>()
                        .ok()
                        .filter(|r| r.is_finite() && *r > 0.0 && *r <= 1e6)
                        .ok_or_else(|| {
                            syntax(
                                spec,
                                format!("flood rate `{a}` is not in (0, 1e6] frames/s"),
                            )
                        })?,
                };
                FaultKind::Flood(rate)
            }
            "spoof" => FaultKind::Spoof(msg("MOTOR_TORQUE_REQ_FL")),
            "motor-status-stop" => FaultKind::StopMotorStatus,
            "motor-fault" => FaultKind::MotorFault(msg("MOTOR_STATUS_RL")),
            other => return Err(syntax(spec, format!("unknown kind `{other}`"))),
        };
        Ok(FaultSpec {
            kind,
            start_s,
            duration_s: dur,
        })
    }
}

impl fmt::Display for FaultSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.kind {
            FaultKind::Stop(m) => write!(f, "stop:{m}"),
            FaultKind::CorruptCrc(m) => write!(f, "crc:{m}"),
            FaultKind::FreezeCounter(m) => write!(f, "counter-freeze:{m}"),
            FaultKind::WrongLength(m) => write!(f, "wrong-length:{m}"),
            FaultKind::SetValue {
                message,
                signal,
                value,
            } => write!(f, "value:{message}.{signal}={value}"),
            FaultKind::Scale {
                message,
                signal,
                factor,
            } => write!(f, "scale:{message}.{signal}*{factor}"),
            FaultKind::Flood(r) => write!(f, "flood:{r}"),
            FaultKind::Spoof(m) => write!(f, "spoof:{m}"),
            FaultKind::StopMotorStatus => write!(f, "motor-status-stop"),
            FaultKind::MotorFault(m) => write!(f, "motor-fault:{m}"),
        }?;
        write!(f, "@{}", self.start_s)?;
        if let Some(d) = self.duration_s {
            write!(f, "+{d}")?;
        }
        Ok(())
    }
}

/// A fault resolved against the network.
#[derive(Clone, Debug)]
struct Active {
    spec: FaultSpec,
    /// Message index the fault applies to (spoof: the message sent).
    message: Option<usize>,
    /// Signal index for value faults.
    signal: Option<usize>,
    frozen_counter: Option<u8>,
    /// Frames the fault has added so far (flood, spoof).
    emitted: u64,
    spoof_counter: u8,
}

impl Active {
    fn on(&self, now_s: f64) -> bool {
        now_s >= self.spec.start_s
            && self
                .spec
                .duration_s
                .map_or(true, |d| now_s < self.spec.start_s + d)
    }
}

/// Largest number of frames `extra` adds per call (a long pause must not burst).
pub const MAX_EXTRA_PER_CALL: usize = 256;

/// The fault injector. Holds no clock: every call gets the time.
#[derive(Clone, Debug)]
pub struct FaultInjector {
    faults: Vec<Active>,
    /// Each message's E2E scheme (`None`: it has none that faults could act on).
    schemes: Vec<Option<Scheme>>,
    motor_status: Vec<usize>,
    flood_ids: Vec<u32>,
    /// Frames dropped, altered and added so far.
    pub dropped: u64,
    /// Frames altered so far.
    pub altered: u64,
    /// Frames added so far.
    pub added: u64,
}

impl FaultInjector {
    /// Resolve `specs` against `net`; an unknown message or signal is an error.
    pub fn new(specs: &[FaultSpec], net: &Network) -> Result<Self, FaultError> {
        let unknown = |spec: &FaultSpec, what: String| FaultError::Unknown {
            spec: spec.to_string(),
            what,
        };
        let message = |spec: &FaultSpec, name: &str| {
            net.message_by_name(name)
                .ok_or_else(|| unknown(spec, format!("message {name}")))
        };
        let mut faults = Vec::new();
        for spec in specs {
            let (m, s) = match &spec.kind {
                FaultKind::Stop(n)
                | FaultKind::CorruptCrc(n)
                | FaultKind::FreezeCounter(n)
                | FaultKind::WrongLength(n)
                | FaultKind::Spoof(n) => (Some(message(spec, n)?), None),
                FaultKind::MotorFault(n) => {
                    let m = message(spec, n)?;
                    let s = net.messages[m]
                        .signal_index("MOTOR_FAULT")
                        .ok_or_else(|| unknown(spec, format!("signal {n}.MOTOR_FAULT")))?;
                    (Some(m), Some(s))
                }
                FaultKind::SetValue {
                    message: n, signal, ..
                }
                | FaultKind::Scale {
                    message: n, signal, ..
                } => {
                    let m = message(spec, n)?;
                    let s = net.messages[m]
                        .signal_index(signal)
                        .ok_or_else(|| unknown(spec, format!("signal {n}.{signal}")))?;
                    (Some(m), Some(s))
                }
                FaultKind::Flood(_) | FaultKind::StopMotorStatus => (None, None),
            };
            faults.push(Active {
                spec: spec.clone(),
                message: m,
                signal: s,
                frozen_counter: None,
                emitted: 0,
                spoof_counter: 0,
            });
        }
        let motor_status = net
            .messages
            .iter()
            .enumerate()
            .filter(|(_, m)| m.name.starts_with("MOTOR_STATUS"))
            .map(|(i, _)| i)
            .collect();
        // Standard identifiers the DBC does not use, from the top of the range down (the
        // lowest priority, as diagnostics or another subsystem would use).
        let flood_ids = (0x600u32..0x7FF)
            .rev()
            .filter(|&id| net.message_index(id, false).is_none())
            .take(64)
            .collect();
        Ok(Self {
            faults,
            schemes: net.messages.iter().map(|m| Scheme::tvgw(m).ok()).collect(),
            motor_status,
            flood_ids,
            dropped: 0,
            altered: 0,
            added: 0,
        })
    }

    /// The E2E schemes of `map` where it declares one (else tvgw's own stays).
    pub fn with_map(mut self, map: &SignalMap) -> Self {
        for (m, s) in self.schemes.iter_mut().enumerate() {
            if let Some(e2e) = map.e2e(m) {
                *s = Some(*e2e);
            }
        }
        self
    }

    /// A frame the ECU sends at `now_s` [s], on its bus: the frame to put on that bus, or
    /// `None` when a fault drops it.
    pub fn filter(&mut self, now_s: f64, sent: &BusFrame, net: &Network) -> Option<CanFrame> {
        let &(bus, ref frame) = sent;
        let Some(m) = net.message_on(bus, frame.raw_id(), frame.is_extended()) else {
            return Some(*frame);
        };
        let msg = &net.messages[m];
        // Up to 64 bytes: faults on a CAN FD message keep it a CAN FD frame.
        let mut data = [0u8; CANFD_MAX_LEN];
        let len = frame.data().len();
        data[..len].copy_from_slice(frame.data());
        let mut len_out = len;
        let mut changed = false;
        let mut reprotect = None::<u8>;
        for f in self.faults.iter_mut() {
            if !f.on(now_s) {
                continue;
            }
            let targets = f.message == Some(m);
            match &f.spec.kind {
                FaultKind::Stop(_) if targets => {
                    self.dropped += 1;
                    return None;
                }
                FaultKind::StopMotorStatus if self.motor_status.contains(&m) => {
                    self.dropped += 1;
                    return None;
                }
                FaultKind::CorruptCrc(_) if targets => {
                    changed |= corrupt_checksum(self.schemes[m].as_ref(), msg, &mut data);
                }
                FaultKind::FreezeCounter(_) if targets => {
                    let current = counter_of(self.schemes[m].as_ref(), msg, &data);
                    if let Some(c) = current {
                        let frozen = *f.frozen_counter.get_or_insert(c);
                        reprotect = Some(frozen);
                    }
                }
                FaultKind::WrongLength(_) if targets => {
                    len_out = shorter(frame);
                    changed = true;
                }
                FaultKind::SetValue { value, .. } if targets => {
                    if let (Some(s), Some(c)) =
                        (f.signal, counter_of(self.schemes[m].as_ref(), msg, &data))
                    {
                        set_signal(msg, &mut data, s, |_| *value);
                        reprotect.get_or_insert(c);
                    }
                }
                FaultKind::Scale { factor, .. } if targets => {
                    if let (Some(s), Some(c)) =
                        (f.signal, counter_of(self.schemes[m].as_ref(), msg, &data))
                    {
                        set_signal(msg, &mut data, s, |v| v * factor);
                        reprotect.get_or_insert(c);
                    }
                }
                FaultKind::MotorFault(_) if targets => {
                    if let (Some(s), Some(c)) =
                        (f.signal, counter_of(self.schemes[m].as_ref(), msg, &data))
                    {
                        set_signal(msg, &mut data, s, |_| 1.0);
                        reprotect.get_or_insert(c);
                    }
                }
                _ => {}
            }
        }
        if let Some(c) = reprotect {
            changed |= self.reprotect(now_s, m, msg, c, &mut data[..len]);
        }
        if changed {
            self.altered += 1;
        }
        with_data(frame, &data[..len_out])
    }

    /// E2E protection again with counter `c` after a value was changed; whether it was
    /// applied. A CRC fault on the same frame still wins: protect first, corrupt after.
    fn reprotect(&self, now_s: f64, m: usize, msg: &Message, c: u8, data: &mut [u8]) -> bool {
        let crc_fault = self.faults.iter().any(|f| {
            f.on(now_s) && f.message == Some(m) && matches!(f.spec.kind, FaultKind::CorruptCrc(_))
        });
        let scheme = self.schemes[m].as_ref();
        let protected = scheme.is_some_and(|s| s.protect(msg, c, data).is_ok());
        if crc_fault {
            corrupt_checksum(scheme, msg, data);
        }
        protected
    }

    /// Frames the faults add between their start and `now_s` [s] (flood on the first bus,
    /// spoofed requests on their message's bus), at most [`MAX_EXTRA_PER_CALL`] per call.
    pub fn extra(&mut self, now_s: f64, net: &Network, out: &mut Vec<BusFrame>) {
        let mut budget = MAX_EXTRA_PER_CALL;
        for f in self.faults.iter_mut() {
            if !f.on(now_s) || budget == 0 {
                continue;
            }
            let rate = match &f.spec.kind {
                FaultKind::Flood(r) => *r,
                FaultKind::Spoof(_) => 200.0,
                _ => continue,
            };
            let due = ((now_s - f.spec.start_s) * rate).floor().max(0.0) as u64 + 1;
            let n = due.saturating_sub(f.emitted).min(budget as u64);
            for _ in 0..n {
                let k = f.emitted;
                f.emitted += 1;
                let frame = match (&f.spec.kind, f.message) {
                    (FaultKind::Flood(_), _) => {
                        let id = self.flood_ids[(k as usize) % self.flood_ids.len().max(1)];
                        let b = (k as u32).to_le_bytes();
                        CanFrame::new(id, false, &[b[0], b[1], b[2], b[3], 0xA5, 0x5A, 0, 0xFF])
                            .map(|f| (Bus::MAIN, f))
                    }
                    (FaultKind::Spoof(_), Some(m)) => {
                        let msg = &net.messages[m];
                        let mut values = vec![f64::NAN; msg.signals.len()];
                        for (i, s) in msg.signals.iter().enumerate() {
                            if Some(i) != msg.counter && Some(i) != msg.checksum {
                                values[i] = if s.name.contains("TORQUE") {
                                    1000.0
                                } else {
                                    0.0
                                };
                            }
                        }
                        let mut data = [0u8; 8];
                        let scheme = self.schemes[m];
                        let ok = msg.encode(&values, &mut data).is_ok()
                            && scheme.is_some_and(|s| {
                                s.protect(msg, f.spoof_counter, &mut data).is_ok()
                            });
                        f.spoof_counter = scheme.map_or(0, |s| s.next_counter(f.spoof_counter));
                        if ok {
                            CanFrame::new(msg.id, msg.extended, &data[..msg.len.min(8)])
                                .map(|f| (msg.bus, f))
                        } else {
                            None
                        }
                    }
                    _ => None,
                };
                if let Some(fr) = frame {
                    out.push(fr);
                    self.added += 1;
                    budget -= 1;
                }
            }
        }
    }

    /// Whether any fault is active at `now_s` [s].
    pub fn any_active(&self, now_s: f64) -> bool {
        self.faults.iter().any(|f| f.on(now_s))
    }
}

/// The counter of `data` under `scheme`, if it has one.
fn counter_of(scheme: Option<&Scheme>, msg: &Message, data: &[u8]) -> Option<u8> {
    let c = scheme?.counter?;
    Some(c.fields.read(msg, data) as u8)
}

/// Invert every bit of the checksum field(s) of `scheme` in `data` (a whole classic payload):
/// under any of the algorithms a changed checksum is a wrong one. Whether there was one.
fn corrupt_checksum(scheme: Option<&Scheme>, msg: &Message, data: &mut [u8]) -> bool {
    let Some(cs) = scheme.and_then(|s| s.checksum) else {
        return false;
    };
    let mask = (1u32 << cs.fields.width().min(16)) - 1;
    let v = cs.fields.read(msg, data);
    cs.fields.write(msg, data, v ^ mask as u16);
    true
}

/// The length of a wrong-length fault on `frame`: one byte short, or for a CAN FD frame the
/// next shorter CAN FD length.
fn shorter(frame: &CanFrame) -> usize {
    let len = frame.data().len();
    (0..len)
        .rev()
        .find(|&l| !frame.is_fd() || is_fd_len(l))
        .unwrap_or(0)
}

/// `frame` with `data` in place of its payload, CAN FD (with its flags) if it was.
fn with_data(frame: &CanFrame, data: &[u8]) -> Option<CanFrame> {
    let (id, ext) = (frame.raw_id(), frame.is_extended());
    if frame.is_fd() {
        CanFrame::new_fd(id, ext, data, frame.fd_flags())
    } else {
        CanFrame::new(id, ext, data)
    }
}

/// Decode `data`, replace signal `s` by `f(value)`, encode back (counter and CRC are
/// rewritten by the caller).
fn set_signal(
    msg: &crate::can::Message,
    data: &mut [u8; CANFD_MAX_LEN],
    s: usize,
    f: impl Fn(f64) -> f64,
) {
    let mut values = vec![0.0; msg.signals.len()];
    let n = msg.len.min(CANFD_MAX_LEN);
    if msg.decode(&data[..n], &mut values).is_err() {
        return;
    }
    values[s] = f(values[s]);
    let mut out = *data;
    if msg.encode(&values, &mut out[..n]).is_ok() {
        *data = out;
    }
}

#[cfg(test)]
mod tests;
