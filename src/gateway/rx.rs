//! The receive store of the [`Gateway`](super::Gateway): one slot per message an input is
//! bound to, each frame's length, E2E (the message's scheme from the signal map) and counter
//! checks (the rules are [`safety::rx`](crate::safety::rx)'s), decode and store; the inputs'
//! qualifiers; the controller's inputs assembled from the stored values.

use crate::can::e2e::Scheme;
use crate::can::map::{Binding, Input, SignalMap};
use crate::can::{CanFrame, Network};
use crate::control::Inputs;
use crate::safety::rx::{CounterVerdict, FrameCheck, RxCheck, RxExpect, RxReject};
use crate::safety::{Reception, SafetyParams, Verdict};

use super::own_frames::OwnFrames;
use super::{Bus, Counters, GatewayError, MessageCounters};

/// One received message: its checks, where its values live, which inputs it carries.
#[derive(Clone, Debug)]
struct RxSlot {
    message: usize,
    check: RxCheck,
    /// The message's E2E scheme.
    e2e: Scheme,
    /// Offset of its signals in `RxStore::values`.
    offset: usize,
    /// `can::map::sensor_group` bits of the inputs it carries.
    groups: u32,
    /// [`Input::bit`]s of the inputs it carries.
    inputs: u32,
}

/// Where a logical input is read: slot, flat value index, scale.
#[derive(Clone, Copy, Debug)]
struct InputSource {
    slot: usize,
    value: usize,
    scale: f64,
}

/// The receive side. See the module documentation.
#[derive(Clone, Debug)]
pub(super) struct RxStore {
    /// Slot index per network message, `None` when the map does not use the message.
    slot_of_message: Vec<Option<usize>>,
    slots: Vec<RxSlot>,
    /// Latest accepted DBC values of every slot's signals, slot after slot.
    values: Vec<f64>,
    /// One frame's decoded values before they are accepted.
    scratch: Vec<f64>,
    /// Per logical input (`Input::index`).
    sources: Vec<Option<InputSource>>,
    /// The map's qualifiers, by input (`Input::index`).
    map: SignalMap,
    safety: SafetyParams,
}

impl RxStore {
    /// A slot for every message `map`'s inputs are bound to; none may be one of `own` and
    /// each must be E2E protected. A message without a DBC cycle time is expected every
    /// `safety.default_period_s`.
    pub fn new(
        net: &Network,
        map: &SignalMap,
        own: &OwnFrames,
        safety: &SafetyParams,
    ) -> Result<RxStore, GatewayError> {
        let default_period_us = (safety.default_period_s * 1e6).round() as u64;
        let mut slot_of_message = vec![None; net.messages.len()];
        let mut slots: Vec<RxSlot> = Vec::new();
        let mut sources = vec![None; Input::ALL.len()];
        let mut offset = 0;
        for &i in Input::ALL {
            let Some(Binding {
                message,
                signal,
                scale,
            }) = map.input(i)
            else {
                continue;
            };
            let msg = &net.messages[message];
            if own.messages().any(|m| m == message) {
                return Err(GatewayError::InputOnOwnMessage {
                    file: net.source.clone(),
                    input: i.name(),
                    message: msg.name.clone(),
                });
            }
            let slot = match slot_of_message[message] {
                Some(s) => s,
                None => {
                    let e2e = super::scheme_of(net, map, message)?;
                    slots.push(RxSlot {
                        message,
                        check: RxCheck::new(RxExpect {
                            len: msg.len,
                            period_us: msg.cycle_time_us().unwrap_or(default_period_us),
                            counter_modulus: e2e.counter.map(|c| c.modulus),
                            counter_step: e2e.counter.map_or(1, |c| c.step),
                        }),
                        e2e,
                        offset,
                        groups: 0,
                        inputs: 0,
                    });
                    offset += msg.signals.len();
                    slot_of_message[message] = Some(slots.len() - 1);
                    slots.len() - 1
                }
            };
            slots[slot].groups |= i.sensor_group();
            slots[slot].inputs |= i.bit();
            sources[i.index()] = Some(InputSource {
                slot,
                value: slots[slot].offset + signal,
                scale,
            });
        }
        let max_signals = net.messages.iter().map(|m| m.signals.len()).max();
        Ok(RxStore {
            slot_of_message,
            values: vec![0.0; offset],
            scratch: vec![0.0; max_signals.unwrap_or(0)],
            slots,
            sources,
            map: map.clone(),
            safety: safety.clone(),
        })
    }

    /// Indices of the messages received without a checksum or a counter.
    pub fn unprotected(&self) -> impl Iterator<Item = usize> + '_ {
        self.slots
            .iter()
            .filter(|s| !s.e2e.is_complete())
            .map(|s| s.message)
    }

    /// Empty counters of every slot's message, in slot order.
    pub fn message_counters(&self, net: &Network) -> Vec<MessageCounters> {
        self.slots
            .iter()
            .map(|s| {
                let m = &net.messages[s.message];
                MessageCounters {
                    name: m.name.clone(),
                    id: m.id,
                    ..Default::default()
                }
            })
            .collect()
    }

    /// (identifier, extended) of every message it receives on `bus`.
    pub fn ids_on<'a>(
        &'a self,
        net: &'a Network,
        bus: Bus,
    ) -> impl Iterator<Item = (u32, bool)> + 'a {
        self.slots
            .iter()
            .map(move |s| &net.messages[s.message])
            .filter(move |m| m.bus == bus)
            .map(|m| (m.id, m.extended))
    }

    /// A data frame (not one of ours) received on `bus` at `now_us` [us]: length (and CAN FD
    /// or classic, as the DBC says), E2E and counter checks, decode, store. A frame that fails
    /// any check changes none of the stored values.
    pub fn on_frame(
        &mut self,
        net: &Network,
        now_us: u64,
        bus: Bus,
        frame: &CanFrame,
        c: &mut Counters,
    ) {
        let Some(m) = net.message_on(bus, frame.raw_id(), frame.is_extended()) else {
            c.unknown_id += 1;
            return;
        };
        let Some(s) = self.slot_of_message[m] else {
            c.unsubscribed += 1;
            return;
        };
        let msg = &net.messages[m];
        let slot = &mut self.slots[s];
        let count = &mut c.messages[s];
        let data = frame.data();
        let n = msg.signals.len();
        let check = if data.len() != msg.len || frame.is_fd() != msg.fd {
            FrameCheck::BadLength
        } else {
            match slot.e2e.verify(msg, data) {
                Err(_) => FrameCheck::BadChecksum,
                Ok(counter) => match msg.decode(data, &mut self.scratch[..n]) {
                    Err(_) => FrameCheck::Undecodable,
                    Ok(()) => FrameCheck::Ok { counter },
                },
            }
        };
        match slot.check.on_frame(now_us, check, &self.safety) {
            Ok(verdict) => {
                count.accepted += 1;
                if verdict == CounterVerdict::Unexpected {
                    count.counter_jump += 1;
                }
                self.values[slot.offset..slot.offset + n].copy_from_slice(&self.scratch[..n]);
            }
            Err(why) => match why {
                RxReject::Length => count.length += 1,
                RxReject::Checksum => count.checksum += 1,
                RxReject::Undecodable => count.undecodable += 1,
                RxReject::RepeatedCounter => count.counter_repeat += 1,
            },
        }
    }

    /// Freshness of every message at control time `now_us` [us], folded into the cycle's
    /// reception results; messages that went stale are counted.
    pub fn tick(&mut self, net: &Network, now_us: u64, c: &mut Counters) -> Reception {
        let mut reception = Reception::default();
        for (slot, count) in self.slots.iter_mut().zip(c.messages.iter_mut()) {
            if slot.check.tick(now_us, &self.safety) {
                count.stale += 1;
            }
            reception.add(slot.groups, &slot.check, &self.safety);
        }
        // A sensor that reports itself invalid (its qualifier) counts as a stale input.
        for &i in Input::ALL {
            let Some(src) = self.sources[i.index()] else {
                continue;
            };
            if self.map.qualifier(i).is_some()
                && self.slots[src.slot].check.is_valid(&self.safety)
                && !self.qualified(net, i, src)
            {
                reception.disown(i.sensor_group());
                c.messages[src.slot].disowned += 1;
            }
        }
        reception
    }

    /// Whether input `i`'s sensor reports itself valid in the latest stored frame (true
    /// without qualifiers).
    fn qualified(&self, net: &Network, i: Input, src: InputSource) -> bool {
        let Some(q) = self.map.qualifier(i) else {
            return true;
        };
        let slot = &self.slots[src.slot];
        let msg = &net.messages[slot.message];
        q.is_valid(
            msg,
            &self.values[slot.offset..slot.offset + msg.signals.len()],
        )
    }

    /// The inputs ([`Input::bit`]s) this cycle may not read: those of messages that are not
    /// valid, those whose sensor disowns them, and those the map leaves out. A range check
    /// skips them (`plausibility::check_aged`).
    pub fn invalid_inputs(&self, net: &Network) -> u32 {
        Input::ALL
            .iter()
            .filter(|&&i| !self.input_valid(net, i))
            .fold(0, |m, i| m | i.bit())
    }

    /// Count the range findings against the messages that carried the values out of range,
    /// and the supervisor's cross-check findings against the messages of the groups it named.
    pub fn count_findings(&self, out_of_range: u32, v: &Verdict, c: &mut Counters) {
        for (slot, count) in self.slots.iter().zip(c.messages.iter_mut()) {
            if slot.inputs & out_of_range != 0 {
                count.range += 1;
            }
            if slot.groups & v.implausible_groups != 0 {
                count.implausible += 1;
            }
        }
    }

    fn input(&self, i: Input) -> f64 {
        match self.sources[i.index()] {
            Some(src) => self.values[src.value] * src.scale,
            None => f64::NAN,
        }
    }

    fn input_valid(&self, net: &Network, i: Input) -> bool {
        match self.sources[i.index()] {
            Some(src) => {
                self.slots[src.slot].check.is_valid(&self.safety) && self.qualified(net, i, src)
            }
            None => false,
        }
    }

    /// The controller's inputs from the latest stored values, `mu` only when valid.
    pub fn inputs(&self, net: &Network, dt_s: f64) -> Inputs {
        use Input::*;
        let four = |a, b, c, d| [self.input(a), self.input(b), self.input(c), self.input(d)];
        let friction_valid = self.input_valid(net, FrictionCoeff)
            && self.input_valid(net, FrictionValid)
            && self.input(FrictionValid) > 0.5;
        Inputs {
            dt_s,
            wheel_speed_radps: four(WheelSpeedFl, WheelSpeedFr, WheelSpeedRl, WheelSpeedRr),
            steer_wheel_rad: self.input(SteerWheelAngle),
            steer_wheel_rate_radps: self.input(SteerWheelRate),
            yaw_rate_radps: self.input(YawRate),
            ax_mps2: self.input(LongAccel),
            ay_mps2: self.input(LatAccel),
            motor_torque_nm: four(MotorTorqueFl, MotorTorqueFr, MotorTorqueRl, MotorTorqueRr),
            motor_speed_radps: four(MotorSpeedFl, MotorSpeedFr, MotorSpeedRl, MotorSpeedRr),
            motor_fault: [MotorFaultFl, MotorFaultFr, MotorFaultRl, MotorFaultRr]
                .map(|i| self.input_valid(net, i) && self.input(i) > 0.5),
            driver_torque_nm: self.input(DriverTorque),
            brake_pressed: self.input(BrakePressed) > 0.5,
            mu: friction_valid.then(|| self.input(FrictionCoeff)),
        }
    }

    /// [us] the expected period of every slot's message, in slot order.
    pub fn periods_us(&self) -> impl Iterator<Item = u64> + '_ {
        self.slots.iter().map(|s| s.check.expect().period_us)
    }

    /// [us] the oldest and the newest receive time of the latest accepted frames of
    /// `slots`; `None` while one of them has none.
    pub fn rx_times(&self, slots: &[usize]) -> Option<(u64, u64)> {
        slots.iter().try_fold((u64::MAX, 0), |(lo, hi), &s| {
            let t = self.slots[s].check.last_rx_us()?;
            Some((lo.min(t), hi.max(t)))
        })
    }
}
