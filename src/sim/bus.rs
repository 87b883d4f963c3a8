//! The simulated vehicle's side of the CAN bus: sensor readings into the DBC's input frames,
//! torque-request frames back into per-motor commands.
//!
//! Every message the signal map reads from (wheel speeds, steering, IMU, driver demand, motor
//! status, road friction) is sent at its `GenMsgCycleTime`, protected by its E2E scheme (the
//! map's; tvgw's own COUNTER and CHECKSUM by default, design.md section 4) and with its
//! qualifier signals saying "valid", the values passing through the DBC codec so that
//! quantisation and range clamping are those of the real bus. The start of each message's schedule is staggered
//! by 1 ms per message, as ECUs on a real bus do not start in the same microsecond.
//!
//! Each inverter accepts its `MOTOR_TORQUE_REQ_*` frame only with a valid checksum and a fresh
//! counter (its message's scheme), and falls back to zero torque when no valid frame arrived for
//! `timeout_cycles` of the message's cycle time (3 by default).
//!
//! No I/O, no clock: time comes in as an argument. Allocation-free after construction.

use super::sensors::Readings;
use crate::can::e2e::Scheme;
use crate::can::frame::CANFD_MAX_LEN;
use crate::can::map::{Input, Output, SignalMap};
use crate::can::{Bus, CanFrame, Network};
use crate::gateway::{data_frame, OwnFrames};

/// A frame and the bus it is on.
pub type BusFrame = (Bus, CanFrame);

/// [s] cycle time assumed for a message without `GenMsgCycleTime` (the default of
/// `[safety] default_period_s`, what the gateway expects of such a message).
const DEFAULT_PERIOD_S: f64 = 0.010;
/// Largest number of signals in one message (8 bytes of 1-bit signals).
const MAX_SIGNALS: usize = 64;

/// The sensor bus could not be built from this network and map.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum BusError {
    /// A message has more signals than a classic CAN frame can carry.
    #[error("message {0}: more than 64 signals")]
    TooManySignals(String),
    /// A message the bus must send or receive has no E2E scheme in the map.
    #[error("message {0}: no E2E scheme in the signal map")]
    NotProtected(String),
}

/// [s] the default spacing of the input messages' schedules ([`SensorBus::stagger_schedule`]).
pub const DEFAULT_STAGGER_S: f64 = 0.001;

#[derive(Clone, Debug)]
struct TxSlot {
    message: usize,
    period_s: f64,
    next_s: f64,
    counter: u8,
    e2e: Scheme,
    /// Sensor groups ([`sensors::group`](super::sensors::group) bits) this message needs.
    groups: u32,
    /// (signal index, logical input, scale) for each signal this message carries.
    signals: Vec<(usize, Input, f64)>,
    /// (signal index, value) of the qualifier signals: a healthy sensor's "valid".
    qualifiers: Vec<(usize, f64)>,
}

/// One inverter: the torque request it follows.
#[derive(Clone, Copy, Debug)]
struct Inverter {
    output: Output,
    /// Its request message's bus and identifier.
    id: (Bus, u32, bool),
    timeout_s: f64,
    torque_nm: f64,
    last_s: f64,
    last_counter: Option<u8>,
}

/// Counters of what the inverters rejected.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BusCounters {
    /// Input frames sent.
    pub sent: u64,
    /// Torque frames accepted.
    pub accepted: u64,
    /// Torque frames with a bad CRC, length or undecodable value.
    pub rejected_crc: u64,
    /// Torque frames repeating the previous counter.
    pub rejected_counter: u64,
    /// Values clamped by the encoder (outside the DBC range).
    pub clamped: u64,
}

/// The plant's end of the bus. See the module documentation.
#[derive(Clone, Debug)]
pub struct SensorBus {
    net: Network,
    tx: Vec<TxSlot>,
    inverters: [Inverter; 4],
    /// Decodes the gateway's frames.
    own: OwnFrames,
    values: [f64; MAX_SIGNALS],
    counters: BusCounters,
    /// [s] the torque requests' cycle time: the gateway's control period.
    control_period_s: f64,
}

fn input_value(r: &Readings, i: Input) -> f64 {
    let flag = |b: bool| if b { 1.0 } else { 0.0 };
    match i {
        Input::WheelSpeedFl => r.wheel_speed_radps[0],
        Input::WheelSpeedFr => r.wheel_speed_radps[1],
        Input::WheelSpeedRl => r.wheel_speed_radps[2],
        Input::WheelSpeedRr => r.wheel_speed_radps[3],
        Input::SteerWheelAngle => r.steer_wheel_rad,
        Input::SteerWheelRate => r.steer_wheel_rate_radps,
        Input::YawRate => r.yaw_rate_radps,
        Input::LatAccel => r.ay_mps2,
        Input::LongAccel => r.ax_mps2,
        Input::DriverTorque => r.driver_torque_nm,
        Input::BrakePressed => flag(r.brake_pressed),
        Input::MotorTorqueFl => r.motor_torque_nm[0],
        Input::MotorTorqueFr => r.motor_torque_nm[1],
        Input::MotorTorqueRl => r.motor_torque_nm[2],
        Input::MotorTorqueRr => r.motor_torque_nm[3],
        Input::MotorSpeedFl => r.motor_speed_radps[0],
        Input::MotorSpeedFr => r.motor_speed_radps[1],
        Input::MotorSpeedRl => r.motor_speed_radps[2],
        Input::MotorSpeedRr => r.motor_speed_radps[3],
        Input::MotorFaultFl => flag(r.motor_fault[0]),
        Input::MotorFaultFr => flag(r.motor_fault[1]),
        Input::MotorFaultRl => flag(r.motor_fault[2]),
        Input::MotorFaultRr => flag(r.motor_fault[3]),
        Input::FrictionCoeff => r.mu,
        Input::FrictionValid => flag(r.mu_valid),
    }
}

fn period_s(net: &Network, message: usize) -> f64 {
    net.messages[message]
        .cycle_time_us()
        .map_or(DEFAULT_PERIOD_S, |us| us as f64 / 1e6)
}

impl SensorBus {
    /// The bus for `net` as bound by `map`; inverters time out after `timeout_cycles` missed
    /// torque frames.
    pub fn new(net: &Network, map: &SignalMap, timeout_cycles: u32) -> Result<Self, BusError> {
        let mut tx: Vec<TxSlot> = Vec::new();
        for &input in Input::ALL {
            let Some(b) = map.input(input) else { continue };
            let slot = match tx.iter_mut().position(|s| s.message == b.message) {
                Some(k) => &mut tx[k],
                None => {
                    let msg = &net.messages[b.message];
                    if msg.signals.len() > MAX_SIGNALS {
                        return Err(BusError::TooManySignals(msg.name.clone()));
                    }
                    let Some(&e2e) = map.e2e(b.message) else {
                        return Err(BusError::NotProtected(msg.name.clone()));
                    };
                    tx.push(TxSlot {
                        message: b.message,
                        period_s: period_s(net, b.message),
                        next_s: 0.0,
                        counter: 0,
                        e2e,
                        groups: 0,
                        signals: Vec::new(),
                        qualifiers: Vec::new(),
                    });
                    let k = tx.len() - 1;
                    &mut tx[k]
                }
            };
            slot.signals.push((b.signal, input, b.scale));
            if let Some(q) = map.qualifier(input) {
                slot.qualifiers
                    .extend(q.valid_values(&net.messages[b.message]));
            }
            slot.groups |= input.sensor_group();
        }
        // Stagger the schedules (`stagger_schedule`): message k starts k ms late (modulo its
        // period).
        tx.sort_by_key(|s| net.messages[s.message].id);
        let outputs = [
            Output::TorqueRequestFl,
            Output::TorqueRequestFr,
            Output::TorqueRequestRl,
            Output::TorqueRequestRr,
        ];
        let mut control_period_s = DEFAULT_PERIOD_S;
        let mut inverters = [Inverter {
            output: Output::TorqueRequestFl,
            id: (Bus::MAIN, 0, false),
            timeout_s: 0.0,
            torque_nm: 0.0,
            last_s: f64::NEG_INFINITY,
            last_counter: None,
        }; 4];
        for (inv, o) in inverters.iter_mut().zip(outputs) {
            let b = map.output(o);
            let msg = &net.messages[b.message];
            if msg.signals.len() > MAX_SIGNALS {
                return Err(BusError::TooManySignals(msg.name.clone()));
            }
            if map.e2e(b.message).is_none() {
                return Err(BusError::NotProtected(msg.name.clone()));
            }
            inv.output = o;
            inv.id = (msg.bus, msg.id, msg.extended);
            // Half a period of margin so that a frame exactly on time never times out.
            inv.timeout_s = (f64::from(timeout_cycles) + 0.5) * period_s(net, b.message);
            control_period_s = period_s(net, b.message);
        }
        let mut bus = Self {
            net: net.clone(),
            tx,
            inverters,
            own: OwnFrames::new(net, map),
            values: [f64::NAN; MAX_SIGNALS],
            counters: BusCounters::default(),
            control_period_s,
        };
        bus.stagger_schedule(DEFAULT_STAGGER_S);
        Ok(bus)
    }

    /// The sensor set a data-triggered gateway waits for (the input messages whose cycle time
    /// is at most the control period, `gateway::trigger`), each with the phase [us] of its
    /// schedule; and the control period [us].
    pub fn sensor_set_phases(&self) -> (Vec<(&str, u64)>, u64) {
        let period_us = (self.control_period_s * 1e6).round() as u64;
        let set = self
            .tx
            .iter()
            .filter(|s| (s.period_s * 1e6).round() as u64 <= period_us)
            .map(|s| {
                let name = self.net.messages[s.message].name.as_str();
                (name, (s.next_s * 1e6).round() as u64)
            })
            .collect();
        (set, period_us)
    }

    /// Lay the input messages' schedules out anew: message k (by identifier) first sends at
    /// `k * stagger_s` [s], modulo its cycle time (1 ms by default: on tvgw's network wheel
    /// speeds, steering and IMU at 0, 1 and 2 ms of each period). Before any frame was sent;
    /// [`SensorBus::delay_schedule`] after it adds to it.
    pub fn stagger_schedule(&mut self, stagger_s: f64) {
        for (k, s) in self.tx.iter_mut().enumerate() {
            s.next_s = (k as f64 * stagger_s) % s.period_s;
        }
    }

    /// Start every message's schedule `delay_s` [s] later: the sensors' phase against the
    /// gateway's cycles (a study of the sampling delay; 0 by default).
    pub fn delay_schedule(&mut self, delay_s: f64) {
        for s in &mut self.tx {
            s.next_s += delay_s;
        }
    }

    /// Whether any input frame is due at `now_s` (read the sensors only then).
    pub fn any_due(&self, now_s: f64) -> bool {
        self.due(now_s) != 0
    }

    /// The sensor groups ([`sensors::group`](super::sensors::group) bits) the frames due at
    /// `now_s` need; 0: none due.
    pub fn due(&self, now_s: f64) -> u32 {
        self.tx
            .iter()
            .filter(|s| now_s + 1e-9 >= s.next_s)
            .fold(0, |m, s| m | s.groups)
    }

    /// Append every input frame due at `now_s`, built from `readings`, to `out`, each with
    /// its message's bus.
    pub fn poll(&mut self, now_s: f64, readings: &Readings, out: &mut Vec<BusFrame>) {
        for slot in &mut self.tx {
            if now_s + 1e-9 < slot.next_s {
                continue;
            }
            // Catch up without bursts if the caller skipped time.
            while slot.next_s <= now_s + 1e-9 {
                slot.next_s += slot.period_s;
            }
            let msg = &self.net.messages[slot.message];
            let n = msg.signals.len();
            let values = &mut self.values[..n];
            values.fill(f64::NAN);
            for &(sig, input, scale) in &slot.signals {
                values[sig] = input_value(readings, input) / scale;
            }
            for &(sig, v) in &slot.qualifiers {
                values[sig] = v;
            }
            // Up to 64 bytes: a CAN FD message of the DBC goes out as a CAN FD frame.
            let mut data = [0u8; CANFD_MAX_LEN];
            let Ok(report) = msg.encode(values, &mut data[..msg.len]) else {
                continue;
            };
            self.counters.clamped += report.clamped as u64;
            if slot.e2e.protect(msg, slot.counter, &mut data).is_err() {
                continue;
            }
            slot.counter = slot.e2e.next_counter(slot.counter);
            if let Some(f) = data_frame(msg, &data) {
                out.push((msg.bus, f));
                self.counters.sent += 1;
            }
        }
    }

    /// Offer a frame received on `bus` to the inverters; returns whether one accepted it.
    /// Each inverter takes its request only on its message's bus, with a valid CRC, a counter
    /// other than the last one it took, and a finite value.
    pub fn on_frame(&mut self, now_s: f64, bus: Bus, frame: &CanFrame) -> bool {
        if frame.is_remote() || frame.is_error() {
            return false;
        }
        let key = (bus, frame.raw_id(), frame.is_extended());
        let Some(k) = self.inverters.iter().position(|i| i.id == key) else {
            return false;
        };
        let decoded = self.own.decode(bus, frame);
        let inv = &mut self.inverters[k];
        let Some(d) = decoded.filter(|d| d.e2e_ok) else {
            self.counters.rejected_crc += 1;
            return false;
        };
        let counter = d.counter;
        if counter.is_some() && inv.last_counter == counter {
            self.counters.rejected_counter += 1;
            return false;
        }
        match d.get(inv.output).filter(|t| t.is_finite()) {
            Some(t) => {
                inv.torque_nm = t;
                inv.last_s = now_s;
                inv.last_counter = counter;
                self.counters.accepted += 1;
                true
            }
            None => {
                self.counters.rejected_crc += 1;
                false
            }
        }
    }

    /// [Nm] the torque command each motor follows at `now_s`: the last accepted request, or
    /// zero once its frames stopped for longer than the timeout.
    pub fn torque_commands(&self, now_s: f64) -> [f64; 4] {
        self.inverters.map(|s| {
            if now_s - s.last_s <= s.timeout_s {
                s.torque_nm
            } else {
                0.0
            }
        })
    }

    /// What was sent, accepted and rejected so far.
    pub fn counters(&self) -> BusCounters {
        self.counters
    }

    /// The network this bus speaks.
    pub fn network(&self) -> &Network {
        &self.net
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::e2e;

    fn bus() -> (Network, SignalMap, SensorBus) {
        let net = Network::embedded();
        let map = SignalMap::embedded(&net).unwrap();
        let bus = SensorBus::new(&net, &map, 3).unwrap();
        (net, map, bus)
    }

    fn torque_frame(net: &Network, map: &SignalMap, o: Output, nm: f64, counter: u8) -> CanFrame {
        let b = map.output(o);
        let msg = &net.messages[b.message];
        let mut values = vec![f64::NAN; msg.signals.len()];
        values[b.signal] = b.from_si(nm);
        let mut data = [0u8; 8];
        msg.encode(&values, &mut data).unwrap();
        e2e::protect(msg, counter, &mut data).unwrap();
        CanFrame::new(msg.id, msg.extended, &data[..msg.len]).unwrap()
    }

    #[test]
    fn sends_each_message_at_its_cycle_time_through_the_codec() {
        let (net, map, mut bus) = bus();
        let r = Readings {
            wheel_speed_radps: [63.5, 63.4, 63.3, 63.2],
            steer_wheel_rad: 45f64.to_radians(),
            yaw_rate_radps: 0.2,
            ay_mps2: 5.0,
            mu: 0.75,
            mu_valid: true,
            ..Readings::default()
        };
        let mut out = Vec::new();
        let mut per_id = std::collections::BTreeMap::new();
        for k in 0..1000 {
            out.clear();
            bus.poll(k as f64 * 0.001, &r, &mut out);
            for (bus, f) in &out {
                assert_eq!(*bus, Bus::MAIN);
                *per_id.entry(f.raw_id()).or_insert(0) += 1;
                let mi = net.message_index(f.raw_id(), false).unwrap();
                e2e::verify(&net.messages[mi], f.data()).unwrap();
            }
        }
        // One second: 5 ms messages 200 times, 10 ms 100, 20 ms 50, 100 ms 10.
        for (id, n) in &per_id {
            let mi = net.message_index(*id, false).unwrap();
            let period = net.messages[mi].cycle_time_ms.unwrap();
            assert_eq!(*n, 1000 / period, "{}", net.messages[mi].name);
        }
        assert_eq!(per_id.len(), 9);
        // Decoding gives back the values, quantised by the DBC.
        let b = map.input(Input::YawRate).unwrap();
        out.clear();
        let mut bus2 = SensorBus::new(&net, &map, 3).unwrap();
        bus2.poll(0.0, &r, &mut out);
        bus2.poll(0.002, &r, &mut out);
        let f = out
            .iter()
            .find(|(_, f)| f.raw_id() == net.messages[b.message].id)
            .map(|(_, f)| f)
            .unwrap();
        let mut vals = vec![0.0; net.messages[b.message].signals.len()];
        net.messages[b.message].decode(f.data(), &mut vals).unwrap();
        assert!((b.to_si(vals[b.signal]) - 0.2).abs() < 0.01f64.to_radians());
    }

    /// [ms] when each of the three 5 ms messages first sends.
    fn first_sends_ms(bus: &mut SensorBus, net: &Network) -> Vec<(String, u64)> {
        let mut out = Vec::new();
        let mut first = std::collections::BTreeMap::new();
        for k in 0..10u64 {
            out.clear();
            bus.poll(k as f64 * 0.001, &Readings::default(), &mut out);
            for (_, f) in &out {
                let m = &net.messages[net.message_index(f.raw_id(), false).unwrap()];
                if m.cycle_time_ms == Some(5) {
                    first.entry(m.name.clone()).or_insert(k);
                }
            }
        }
        first.into_iter().collect()
    }

    #[test]
    fn the_schedule_staggers_and_delays_by_identifier_modulo_the_period() {
        let (net, _, mut default_bus) = bus();
        let ms = |v: &[(&str, u64)]| -> Vec<(String, u64)> {
            v.iter().map(|(n, t)| (n.to_string(), *t)).collect()
        };
        let default = ms(&[("IMU", 2), ("STEERING", 1), ("WHEEL_SPEEDS", 0)]);
        assert_eq!(first_sends_ms(&mut default_bus, &net), default);
        let (_, _, mut spread) = bus();
        spread.stagger_schedule(0.003);
        spread.delay_schedule(0.002);
        // 0, 3, 6 ms modulo 5, then 2 ms later: the set spreads over 3 ms of the period.
        let want = ms(&[("IMU", 3), ("STEERING", 5), ("WHEEL_SPEEDS", 2)]);
        assert_eq!(first_sends_ms(&mut spread, &net), want);
    }

    #[test]
    fn torque_requests_checked_and_timed_out() {
        let (net, map, mut bus) = bus();
        let f = torque_frame(&net, &map, Output::TorqueRequestFr, 123.4, 1);
        assert!(bus.on_frame(0.100, Bus::MAIN, &f));
        assert_eq!(bus.torque_commands(0.101)[1], 123.4);
        assert_eq!(bus.torque_commands(0.101)[0], 0.0);
        // The same counter again is rejected; a corrupt frame too.
        assert!(!bus.on_frame(0.105, Bus::MAIN, &f));
        let mut data = [0u8; 8];
        data.copy_from_slice(f.data());
        data[0] ^= 1;
        let bad = CanFrame::new(f.raw_id(), false, &data).unwrap();
        assert!(!bus.on_frame(0.105, Bus::MAIN, &bad));
        let c = bus.counters();
        assert_eq!((c.accepted, c.rejected_counter, c.rejected_crc), (1, 1, 1));
        // Held for 3 cycles (+ half), then zero.
        assert_eq!(bus.torque_commands(0.117)[1], 123.4);
        assert_eq!(bus.torque_commands(0.118)[1], 0.0);
    }
}
