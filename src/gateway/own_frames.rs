//! tvgw's own frames: the messages the map's outputs are bound to, their identifiers, and a
//! decoder of them for whoever reads them back (the simulated inverters, the real-time
//! vehicle reading `TVGW_STATUS`, `tvgw replay` comparing torque requests).
//!
//! The set of our transmit identifiers is worked out here once: the gateway sends on them
//! (and treats them as another node's when they arrive), `tvgw sim-ecu` and `tvgw replay`
//! recognise our frames by them.

use crate::can::e2e::Scheme;
use crate::can::map::{Binding, Output, SignalMap};
use crate::can::{Bus, CanFrame, Message, Network};

/// Number of logical outputs.
const OUTPUTS: usize = Output::ALL.len();

/// One message we send.
#[derive(Clone, Debug)]
struct OwnMessage {
    /// Index into the network's messages.
    index: usize,
    message: Message,
    /// Its E2E scheme (the map's).
    e2e: Scheme,
    /// The outputs it carries.
    outputs: Vec<(Output, Binding)>,
}

/// The messages tvgw sends, as bound by a signal map. See the module documentation.
#[derive(Clone, Debug)]
pub struct OwnFrames {
    messages: Vec<OwnMessage>,
    /// Decoded DBC values of the frame being decoded (allocation-free per frame).
    scratch: Vec<f64>,
}

/// One of our frames, decoded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OwnFrame {
    /// Index into the network's messages.
    pub message: usize,
    /// Whether it passes its message's E2E check (checksum, counter range).
    pub e2e_ok: bool,
    /// Its E2E counter, `None` when the check failed or the scheme has no counter.
    pub counter: Option<u8>,
    /// SI value per output (`Output::index`); NaN for outputs the frame does not carry.
    values: [f64; OUTPUTS],
}

impl OwnFrame {
    /// The SI value of output `o`, when this frame carries it.
    pub fn get(&self, o: Output) -> Option<f64> {
        let v = self.values[o.index()];
        (!v.is_nan()).then_some(v)
    }
}

impl OwnFrames {
    /// The distinct messages of `map`'s outputs in `net`, in output order.
    pub fn new(net: &Network, map: &SignalMap) -> OwnFrames {
        let mut messages: Vec<OwnMessage> = Vec::new();
        for &o in Output::ALL {
            let b = map.output(o);
            match messages.iter_mut().find(|m| m.index == b.message) {
                Some(m) => m.outputs.push((o, b)),
                None => messages.push(OwnMessage {
                    index: b.message,
                    message: net.messages[b.message].clone(),
                    // The map has a scheme for every message it uses.
                    e2e: map.e2e(b.message).copied().unwrap_or(Scheme::NONE),
                    outputs: vec![(o, b)],
                }),
            }
        }
        let n = messages
            .iter()
            .map(|m| m.message.signals.len())
            .max()
            .unwrap_or(0);
        OwnFrames {
            messages,
            scratch: vec![0.0; n],
        }
    }

    /// Indices (into the network's messages) of the messages we send, in output order.
    pub fn messages(&self) -> impl Iterator<Item = usize> + '_ {
        self.messages.iter().map(|m| m.index)
    }

    /// (bus, identifier, extended) of every message we send.
    pub fn ids(&self) -> impl Iterator<Item = (Bus, u32, bool)> + '_ {
        self.messages
            .iter()
            .map(|m| (m.message.bus, m.message.id, m.message.extended))
    }

    /// (identifier, extended) of every message we send on `bus`.
    pub fn ids_on(&self, bus: Bus) -> impl Iterator<Item = (u32, bool)> + '_ {
        self.ids()
            .filter(move |&(b, ..)| b == bus)
            .map(|(_, id, e)| (id, e))
    }

    /// Whether a frame with this identifier on `bus` is one of ours.
    pub fn is_ours(&self, bus: Bus, id: u32, extended: bool) -> bool {
        self.ids().any(|k| k == (bus, id, extended))
    }

    /// `frame`, received on `bus`, decoded, when it is one of ours and its payload decodes
    /// (its E2E verdict is in [`OwnFrame::counter`]).
    pub fn decode(&mut self, bus: Bus, frame: &CanFrame) -> Option<OwnFrame> {
        if frame.is_error() || frame.is_remote() {
            return None;
        }
        let key = (bus, frame.raw_id(), frame.is_extended());
        let m = self
            .messages
            .iter()
            .find(|m| (m.message.bus, m.message.id, m.message.extended) == key)?;
        let values = &mut self.scratch[..m.message.signals.len()];
        m.message.decode(frame.data(), values).ok()?;
        let verdict = m.e2e.verify(&m.message, frame.data());
        let mut out = OwnFrame {
            message: m.index,
            e2e_ok: verdict.is_ok(),
            counter: verdict.ok().flatten(),
            values: [f64::NAN; OUTPUTS],
        };
        for (o, b) in &m.outputs {
            out.values[o.index()] = b.to_si(values[b.signal]);
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::e2e;

    #[test]
    fn our_messages_identifiers_and_values() {
        let net = Network::embedded();
        let map = SignalMap::embedded(&net).unwrap();
        let mut own = OwnFrames::new(&net, &map);
        let names: Vec<&str> = own
            .messages()
            .map(|m| net.messages[m].name.as_str())
            .collect();
        assert_eq!(
            names,
            [
                "MOTOR_TORQUE_REQ_FL",
                "MOTOR_TORQUE_REQ_FR",
                "MOTOR_TORQUE_REQ_RL",
                "MOTOR_TORQUE_REQ_RR",
                "TVGW_STATUS"
            ]
        );
        let b = map.output(Output::TorqueRequestRl);
        let msg = &net.messages[b.message];
        assert!(own.is_ours(Bus::MAIN, msg.id, msg.extended));
        assert!(!own.is_ours(Bus::MAIN, msg.id, !msg.extended));
        assert!(!own.is_ours(Bus(1), msg.id, msg.extended));
        let mut v = vec![f64::NAN; msg.signals.len()];
        v[b.signal] = b.from_si(-123.4);
        let mut data = [0u8; 8];
        msg.encode(&v, &mut data).unwrap();
        e2e::protect(msg, 7, &mut data).unwrap();
        let f = CanFrame::new(msg.id, msg.extended, &data[..msg.len]).unwrap();
        let d = own.decode(Bus::MAIN, &f).unwrap();
        assert_eq!(d.counter, Some(7));
        assert!(d.e2e_ok);
        assert!((d.get(Output::TorqueRequestRl).unwrap() + 123.4).abs() < 0.05);
        assert_eq!(d.get(Output::TorqueRequestFl), None);
        data[1] ^= 0x10;
        let bad = CanFrame::new(msg.id, msg.extended, &data[..msg.len]).unwrap();
        let broken = own.decode(Bus::MAIN, &bad).unwrap();
        assert!(!broken.e2e_ok && broken.counter.is_none(), "E2E broken");
        let other = CanFrame::new(0x7FF, false, &[0; 8]).unwrap();
        assert_eq!(own.decode(Bus::MAIN, &other), None);
        assert_eq!(
            own.decode(Bus(1), &f),
            None,
            "our identifier on another bus"
        );
        // A remote or error frame on our identifier carries no values.
        let remote = CanFrame::new_remote(msg.id, msg.extended, msg.len).unwrap();
        assert_eq!(own.decode(Bus::MAIN, &remote), None);
        let error = CanFrame::new_error(msg.id, &[0; 8]).unwrap();
        assert_eq!(own.decode(Bus::MAIN, &error), None);
        // Per bus: all five on the main bus, none on another.
        let main: Vec<(u32, bool)> = own.ids_on(Bus::MAIN).collect();
        let all: Vec<(u32, bool)> = own.ids().map(|(_, id, e)| (id, e)).collect();
        assert_eq!((main.len(), &main), (5, &all));
        assert_eq!(own.ids_on(Bus(1)).count(), 0);
    }
}
