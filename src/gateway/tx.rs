//! The transmit side of the [`Gateway`](super::Gateway): one cycle's outputs encoded with
//! each message's E2E counter and checksum (its scheme from the map), on whitelisted
//! identifiers only.

use crate::can::e2e::Scheme;
use crate::can::frame::{CANFD_BRS, CANFD_MAX_LEN};
use crate::can::map::{Output, SignalMap};
use crate::can::{CanFrame, Message, Network};
use crate::control::Outputs;
use crate::safety::{State, TxWhitelist};

use super::own_frames::OwnFrames;
use super::{Bus, Counters, GatewayError};

/// The largest number of frames one cycle sends.
pub const MAX_TX_FRAMES: usize = 5;

/// Frames one cycle sends, in order (torque requests first, then the status), each with the
/// bus it goes to. The one frame buffer between the gateway and every shell.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TxFrames {
    /// The frames; only `frames[..len]` are valid.
    pub frames: [CanFrame; MAX_TX_FRAMES],
    /// The bus of each frame.
    pub buses: [Bus; MAX_TX_FRAMES],
    /// Number of valid frames.
    pub len: usize,
}

impl TxFrames {
    /// The valid frames.
    pub fn as_slice(&self) -> &[CanFrame] {
        &self.frames[..self.len]
    }

    /// The valid frames with their buses.
    pub fn iter(&self) -> impl Iterator<Item = (Bus, &CanFrame)> {
        self.buses[..self.len]
            .iter()
            .copied()
            .zip(&self.frames[..self.len])
    }

    /// Empty it.
    pub fn clear(&mut self) {
        self.len = 0;
    }

    fn push(&mut self, bus: Bus, f: CanFrame) {
        if self.len < MAX_TX_FRAMES {
            self.frames[self.len] = f;
            self.buses[self.len] = bus;
            self.len += 1;
        }
    }
}

/// What one cycle sends, before encoding.
#[derive(Clone, Copy, Debug)]
pub(super) struct Sent<'a> {
    pub state: State,
    pub faults: u32,
    pub outputs: &'a Outputs,
    /// [us] the previous cycle's compute time.
    pub cycle_us: u32,
}

impl Sent<'_> {
    /// The SI value of output `o`; non-finite values are sent as 0.
    fn value(&self, o: Output) -> f64 {
        let out = self.outputs;
        let v = match o {
            Output::TorqueRequestFl => out.torque_nm[0],
            Output::TorqueRequestFr => out.torque_nm[1],
            Output::TorqueRequestRl => out.torque_nm[2],
            Output::TorqueRequestRr => out.torque_nm[3],
            Output::StatusState => f64::from(self.state.code()),
            Output::StatusFaults => f64::from(self.faults),
            Output::StatusYawRateRef => out.yaw_rate_ref_radps,
            Output::StatusYawMomentReq => out.yaw_moment_req_nm,
            Output::StatusRho2Max => out.rho2_max_est,
            Output::StatusCycleTimeUs => f64::from(self.cycle_us),
        };
        if v.is_finite() {
            v
        } else {
            0.0
        }
    }
}

/// One transmitted message, its bus, its E2E scheme and counter.
#[derive(Clone, Debug)]
struct TxSlot {
    message: usize,
    bus: Bus,
    counter: u8,
    e2e: Scheme,
}

/// The transmit side: our messages, their counters, the whitelist.
#[derive(Clone, Debug)]
pub(super) struct TxSide {
    slots: Vec<TxSlot>,
    values: Vec<f64>,
    whitelist: TxWhitelist,
}

impl TxSide {
    /// The messages of `own`, each with its E2E scheme from `map`, on its bus, which must be
    /// one tvgw may write; one cycle sends at most [`MAX_TX_FRAMES`].
    pub fn new(net: &Network, map: &SignalMap, own: &OwnFrames) -> Result<TxSide, GatewayError> {
        let slots = own
            .messages()
            .map(|message| {
                Ok(TxSlot {
                    message,
                    bus: net.messages[message].bus,
                    counter: 0,
                    e2e: super::scheme_of(net, map, message)?,
                })
            })
            .collect::<Result<Vec<TxSlot>, GatewayError>>()?;
        if slots.len() > MAX_TX_FRAMES {
            return Err(GatewayError::TooManyTxMessages { count: slots.len() });
        }
        let mut whitelist = TxWhitelist::default();
        for t in &slots {
            let msg = &net.messages[t.message];
            if !net.writable(t.bus) {
                return Err(GatewayError::OutputOnReadOnlyBus {
                    file: net.source.clone(),
                    message: msg.name.clone(),
                    bus: net.bus(t.bus).map_or_else(String::new, |b| b.name.clone()),
                });
            }
            whitelist.allow(t.bus, msg.id, msg.extended, msg.len);
        }
        let max_signals = net.messages.iter().map(|m| m.signals.len()).max();
        Ok(TxSide {
            slots,
            values: vec![f64::NAN; max_signals.unwrap_or(0)],
            whitelist,
        })
    }

    /// Indices of the messages sent without a checksum or a counter.
    pub fn unprotected(&self) -> impl Iterator<Item = usize> + '_ {
        self.slots
            .iter()
            .filter(|t| !t.e2e.is_complete())
            .map(|t| t.message)
    }

    /// (bus, identifier, extended, length) of every frame we may send.
    pub fn whitelist(&self) -> &TxWhitelist {
        &self.whitelist
    }

    /// Encode `sent` into `out`; a value the encoder clamps and a frame it cannot build or
    /// the whitelist refuses are counted. A frame for a bus tvgw only reads is never put
    /// into `out` (the constructor refuses such a map; this holds whatever the map).
    pub fn encode(
        &mut self,
        net: &Network,
        map: &SignalMap,
        sent: &Sent,
        out: &mut TxFrames,
        counters: &mut Counters,
    ) {
        for t in self.slots.iter_mut() {
            let msg = &net.messages[t.message];
            let values = &mut self.values[..msg.signals.len()];
            values.fill(f64::NAN);
            for &o in Output::ALL {
                let b = map.output(o);
                if b.message == t.message {
                    values[b.signal] = b.from_si(sent.value(o));
                }
            }
            let mut data = [0u8; CANFD_MAX_LEN];
            match msg.encode(values, &mut data) {
                Ok(report) => counters.tx_clamped += report.clamped as u64,
                Err(_) => {
                    counters.tx_blocked += 1;
                    continue;
                }
            }
            if t.e2e.protect(msg, t.counter, &mut data).is_err() {
                counters.tx_blocked += 1;
                continue;
            }
            t.counter = t.e2e.next_counter(t.counter);
            let frame = data_frame(msg, &data);
            match frame {
                Some(f)
                    if net.writable(t.bus)
                        && self.whitelist.allows(t.bus, msg.id, msg.extended, msg.len) =>
                {
                    out.push(t.bus, f)
                }
                _ => counters.tx_blocked += 1,
            }
        }
    }
}

/// The frame of `msg` with its first `msg.len` bytes of `data`: a CAN FD frame (bit rate
/// switch on) where the DBC says so, else a classic one.
pub(crate) fn data_frame(msg: &Message, data: &[u8]) -> Option<CanFrame> {
    let payload = data.get(..msg.len)?;
    if msg.fd {
        CanFrame::new_fd(msg.id, msg.extended, payload, CANFD_BRS)
    } else {
        CanFrame::new(msg.id, msg.extended, payload)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_output_frame_is_can_fd_exactly_where_its_message_is() {
        let text = "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: TVGW\n\n\
                    BO_ 256 WIDE: 16 TVGW\n SG_ A : 0|8@1+ (1,0) [0|255] \"\" TVGW\n\n\
                    BO_ 257 NARROW: 8 TVGW\n SG_ B : 0|8@1+ (1,0) [0|255] \"\" TVGW\n\n\
                    BA_DEF_ BO_ \"VFrameFormat\" ENUM \"StandardCAN\",\"ExtendedCAN\",\"StandardCAN_FD\";\n\
                    BA_DEF_DEF_ \"VFrameFormat\" \"StandardCAN\";\nBA_ \"VFrameFormat\" BO_ 256 2;\n";
        let net = Network::parse(text, "tx-test.dbc").unwrap();
        let data: Vec<u8> = (1..=CANFD_MAX_LEN as u8).collect();
        let (wide, narrow) = (&net.messages[0], &net.messages[1]);
        assert!(wide.fd && !narrow.fd);
        let f = data_frame(wide, &data).unwrap();
        assert!(f.is_fd() && f.fd_flags() == CANFD_BRS);
        assert_eq!((f.raw_id(), f.data()), (256, &data[..16]));
        let f = data_frame(narrow, &data).unwrap();
        assert!(!f.is_fd());
        assert_eq!((f.raw_id(), f.data()), (257, &data[..8]));
        // Fewer bytes than the message: no frame.
        assert_eq!(data_frame(wide, &data[..15]), None);
    }
}
