//! The gateway's per-cycle core: frames in, frames out, time passed in. No I/O, no clock,
//! no allocation after construction.
//!
//! The daemon (`tvgw run`), `tvgw replay` and the offline `tvgw simulate` all drive the same
//! [`Gateway`]: every received frame goes to [`Gateway::on_frame`] with its receive time, and
//! [`Gateway::cycle`] runs once per control period and writes the four `MOTOR_TORQUE_REQ_*`
//! frames and `TVGW_STATUS`. Feeding it the same frames at the same times gives the same
//! output frames, whichever shell does it.
//!
//! One cycle:
//!
//! 1. freshness of every received message ([`safety::rx`]): a message is trusted after a
//!    run of good frames and stale after `stale_after_periods` of its DBC cycle times;
//! 2. the controller's inputs, assembled from the latest accepted values through the signal
//!    map's scales; range and cross-checks ([`safety::plausibility`]);
//! 3. the supervisor ([`safety::state`]): INIT / ACTIVE / DEGRADED / FAULT and the weight of
//!    the torque correction, which fades and never steps;
//! 4. the controller, stepped while its inputs are usable; its correction over the driver's
//!    even split is applied with the supervisor's weight (held and faded out when the inputs
//!    are not usable);
//! 5. the output guard ([`safety::guard`]), independent of the controller's limits;
//! 6. encoding with COUNTER and CHECKSUM, on whitelisted identifiers only.
//!
//! Reaction time: a condition seen by a cycle changes that cycle's state and output (the
//! correction starts to fade in that same cycle). Detection time depends on the fault; the
//! table in `docs/safety.md` lists each, measured by `tests/pipeline_faults.rs`.
//!
//! A frame on one of our own transmit identifiers is another node sending in our name: FAULT,
//! latched. We keep sending (the requests ramp to zero and the status says FAULT) so that the
//! inverters see two interleaved counter sequences and reject both, rather than only the
//! other sender's. The shell must therefore not loop our own frames back into `on_frame`
//! (SocketCAN's `CAN_RAW_RECV_OWN_MSGS` is off by default), and its kernel filters must pass
//! [`Gateway::subscriptions`], which include our transmit identifiers.

mod counters;
mod rx;
mod tx;

pub use counters::{Counters, MessageCounters};
pub use tx::TxFrames;

use rx::{InputSource, RxSlot};
use tx::TxSlot;

use crate::can::e2e;
use crate::can::map::{Binding, Input, Output, SignalMap};
use crate::can::status;
use crate::can::Network;
use crate::config::Config;
use crate::control::{Controller, Inputs, Mode, Outputs};
use crate::safety::guard::{violation, Guard, TxWhitelist};
use crate::safety::plausibility::{self, group, PlausibilityLimits, WheelHistory};
use crate::safety::rx::{RxCheck, RxExpect, RxLimits};
use crate::safety::state::{State, Supervisor, SupervisorInput};
use crate::safety::SafetyParams;
use crate::vehicle::ParamError;

/// The largest number of frames one cycle sends.
pub const MAX_TX_FRAMES: usize = 5;

/// What one cycle did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CycleReport {
    /// Supervisor state after the cycle.
    pub state: State,
    /// `TVGW_STATUS.FAULTS` bits sent (`can::status::FAULT_*`).
    pub faults: u32,
    /// The controller's inputs as assembled from the bus (whether or not they were usable).
    pub inputs: Inputs,
    /// What was sent: guarded torque requests, the reference yaw rate, the yaw moment demand
    /// scaled by the correction weight, and the controller's rho^2 estimate.
    pub outputs: Outputs,
    /// [-] weight of the torque correction in [0, 1].
    pub correction_weight: f64,
    /// `safety::guard::violation` bits of this cycle.
    pub guard_violations: u32,
}

/// A configuration the pipeline cannot run with.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// A parameter is out of range.
    #[error("{0}")]
    Param(#[from] ParamError),
    /// A message the gateway receives or sends has no E2E COUNTER/CHECKSUM.
    #[error("{file}: message {message} has no E2E COUNTER and CHECKSUM signals; tvgw accepts and sends only protected messages")]
    NotProtected { file: String, message: String },
    /// The map binds an input to a message the gateway sends itself.
    #[error("{file}: input {input} is bound to {message}, which tvgw sends itself")]
    InputOnOwnMessage {
        file: String,
        input: &'static str,
        message: String,
    },
    /// The outputs span more messages than one cycle sends.
    #[error("the map's outputs span {count} messages; at most {MAX_TX_FRAMES} are sent per cycle")]
    TooManyTxMessages { count: usize },
}

/// Signal groups of the inputs, as bits: which messages carry what.
mod input_group {
    pub use crate::can::map::sensor_group::*;
    /// Groups without which yaw control is off.
    pub const NEEDED: u32 = WHEEL_SPEEDS | STEERING | IMU | DRIVER | MOTORS;
}

/// Input groups distrusted by plausibility findings (`plausibility::group` bits).
fn input_groups_of_findings(bits: u32) -> u32 {
    let mut g = 0;
    let pairs = [
        (group::WHEEL_SPEED, input_group::WHEEL_SPEEDS),
        (group::STEER, input_group::STEERING),
        (group::YAW_RATE | group::ACCEL, input_group::IMU),
        (group::DRIVER, input_group::DRIVER),
        (
            group::MOTOR_TORQUE | group::MOTOR_SPEED,
            input_group::MOTORS,
        ),
        (group::FRICTION, input_group::FRICTION),
    ];
    for (p, i) in pairs {
        if bits & p != 0 {
            g |= i;
        }
    }
    g
}

/// The gateway's pure core. See the module documentation.
pub struct Gateway {
    network: Network,
    map: SignalMap,
    controller: Controller,
    supervisor: Supervisor,
    guard: Guard,
    rx_limits: RxLimits,
    plausibility: PlausibilityLimits,
    debounce_cycles: u32,
    /// The wheel speeds of the motor status message's last period (its cross-check).
    wheel_history: WheelHistory,
    wheel_radius_m: f64,
    /// [s] nominal control period (the first torque request message's cycle time).
    period_s: f64,
    /// Slot index per network message, `None` when the map does not use the message.
    slot_of_message: Vec<Option<usize>>,
    slots: Vec<RxSlot>,
    values: Vec<f64>,
    scratch: Vec<f64>,
    sources: Vec<Option<InputSource>>,
    tx: Vec<TxSlot>,
    tx_values: Vec<f64>,
    whitelist: TxWhitelist,
    counters: Counters,
    last_cycle_s: Option<f64>,
    implausible_run: u32,
    tx_conflict: bool,
    /// `FAULT_MOTOR` / `FAULT_TX_SPOOF` once seen: latched with the FAULT state.
    fatal_bits: u32,
    shutdown: bool,
    /// [Nm] the controller's last correction over the even split, per wheel.
    correction: [f64; 4],
    /// The controller's last outputs (held while it is not stepped).
    ctrl_out: Outputs,
    /// The controller was reset since it last ran with its correction applied.
    controller_reset: bool,
    /// [Nm] the even split the last cycle aimed at (for `shutdown_complete`).
    base_last: [f64; 4],
}

impl Gateway {
    /// A gateway for `network` and `map` with the controller in `mode`. Checks that every
    /// message it receives or sends is E2E protected, that no input comes from one of its own
    /// messages, and the configuration's parameters.
    pub fn new(
        config: &Config,
        network: Network,
        map: SignalMap,
        mode: Mode,
    ) -> Result<Gateway, PipelineError> {
        config.validate()?;
        let sp: &SafetyParams = &config.safety;
        let source = network.source.clone();

        // Transmit side: distinct messages of the outputs, in output order.
        let mut tx: Vec<TxSlot> = Vec::new();
        for &o in Output::ALL {
            let m = map.output(o).message;
            if !tx.iter().any(|t| t.message == m) {
                tx.push(TxSlot {
                    message: m,
                    counter: 0,
                });
            }
        }
        if tx.len() > MAX_TX_FRAMES {
            return Err(PipelineError::TooManyTxMessages { count: tx.len() });
        }
        let mut whitelist = TxWhitelist::default();
        for t in &tx {
            let msg = &network.messages[t.message];
            if e2e::check(msg).is_err() {
                return Err(PipelineError::NotProtected {
                    file: source,
                    message: msg.name.clone(),
                });
            }
            whitelist.allow(msg.id, msg.extended, msg.len);
        }

        // Receive side: one slot per message an input is bound to.
        let mut slot_of_message = vec![None; network.messages.len()];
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
            let msg = &network.messages[message];
            if tx.iter().any(|t| t.message == message) {
                return Err(PipelineError::InputOnOwnMessage {
                    file: source,
                    input: i.name(),
                    message: msg.name.clone(),
                });
            }
            let slot = match slot_of_message[message] {
                Some(s) => s,
                None => {
                    if e2e::check(msg).is_err() {
                        return Err(PipelineError::NotProtected {
                            file: source,
                            message: msg.name.clone(),
                        });
                    }
                    let period_s = msg
                        .cycle_time_ms
                        .filter(|&ms| ms > 0)
                        .map(|ms| f64::from(ms) / 1000.0)
                        .unwrap_or(sp.default_period_s);
                    let counter_modulus = msg.counter.map(|c| {
                        let bits = msg.signals[c].size.min(15);
                        1u16 << bits
                    });
                    slots.push(RxSlot {
                        message,
                        check: RxCheck::new(RxExpect {
                            len: msg.len,
                            period_s,
                            counter_modulus,
                        }),
                        offset,
                        groups: 0,
                        cause: 0,
                        was_valid: false,
                    });
                    offset += msg.signals.len();
                    slot_of_message[message] = Some(slots.len() - 1);
                    slots.len() - 1
                }
            };
            slots[slot].groups |= i.sensor_group();
            sources[i.index()] = Some(InputSource {
                slot,
                value: slots[slot].offset + signal,
                scale,
            });
        }
        let max_signals = network
            .messages
            .iter()
            .map(|m| m.signals.len())
            .max()
            .unwrap_or(0);
        let messages = slots
            .iter()
            .map(|s| {
                let m = &network.messages[s.message];
                MessageCounters {
                    name: m.name.clone(),
                    id: m.id,
                    ..Default::default()
                }
            })
            .collect();
        let period_s = network.messages[map.output(Output::TorqueRequestFl).message]
            .cycle_time_ms
            .filter(|&ms| ms > 0)
            .map(|ms| f64::from(ms) / 1000.0)
            .unwrap_or(0.005);

        // The motor speeds' message period in cycles, plus the cycle a frame may wait.
        let motor_period_s = sources[Input::MotorSpeedFl.index()]
            .map_or(period_s, |src| slots[src.slot].check.expect().period_s);
        let history = ((motor_period_s / period_s).ceil() as usize).saturating_add(1);

        Ok(Gateway {
            wheel_history: WheelHistory::new(history),
            controller: Controller::new(&config.vehicle, &config.controller, mode),
            supervisor: Supervisor::new(sp.recovery_cycles, sp.correction_fade_s),
            guard: Guard::new(sp.guard_limits()),
            rx_limits: sp.rx_limits(),
            plausibility: sp.plausibility_limits(config.vehicle.wheel_radius_m),
            debounce_cycles: sp.plausibility_debounce_cycles,
            wheel_radius_m: config.vehicle.wheel_radius_m,
            period_s,
            slot_of_message,
            values: vec![0.0; offset],
            scratch: vec![0.0; max_signals],
            slots,
            sources,
            tx_values: vec![f64::NAN; max_signals],
            tx,
            whitelist,
            counters: Counters {
                messages,
                ..Default::default()
            },
            last_cycle_s: None,
            implausible_run: 0,
            tx_conflict: false,
            fatal_bits: 0,
            shutdown: false,
            correction: [0.0; 4],
            ctrl_out: Outputs::default(),
            controller_reset: true,
            base_last: [0.0; 4],
            network,
            map,
        })
    }

    /// One control cycle at `now_s` [s]; `last_cycle_us` [us] (the previous cycle's compute
    /// time) goes into `TVGW_STATUS.CYCLE_TIME_US`. Writes the torque request frames and
    /// `TVGW_STATUS` into `out`.
    pub fn cycle(&mut self, now_s: f64, last_cycle_us: u32, out: &mut TxFrames) -> CycleReport {
        self.counters.cycles += 1;
        let dt = match self.last_cycle_s {
            Some(t) if (now_s - t).is_finite() && now_s > t => now_s - t,
            _ => self.period_s,
        };
        if now_s.is_finite() {
            self.last_cycle_s = Some(now_s);
        }

        // 1. Freshness.
        let mut invalid_groups = 0;
        let mut wire = 0;
        for (s, slot) in self.slots.iter_mut().enumerate() {
            slot.check.tick(now_s, &self.rx_limits);
            let valid = slot.check.is_valid(&self.rx_limits);
            if slot.was_valid && slot.check.is_stale() {
                self.counters.messages[s].stale += 1;
            }
            if valid {
                slot.cause = 0;
            } else {
                invalid_groups |= slot.groups;
                if slot.groups & input_group::NEEDED != 0 {
                    // Stale, and the cause that made it lose trust (a message whose frames
                    // are all refused goes stale too); a message still on its first run of
                    // good frames counts as not yet fresh.
                    if slot.check.is_stale() || slot.cause == 0 {
                        wire |= status::FAULT_INPUT_STALE;
                    }
                    wire |= slot.cause;
                }
            }
            slot.was_valid = valid;
        }

        // 2. Inputs, ranges, cross-checks (only on groups whose messages are valid).
        let mut inputs = self.assemble(dt);
        let band = self.wheel_history.band(&inputs.wheel_speed_radps);
        self.wheel_history.push(&inputs.wheel_speed_radps);
        let findings = plausibility::check_aged(&inputs, &self.plausibility, &band);
        let range_groups = input_groups_of_findings(findings.range) & !invalid_groups;
        let implausible_groups = input_groups_of_findings(findings.implausible) & !invalid_groups;
        if implausible_groups & input_group::NEEDED != 0 {
            self.implausible_run = self.implausible_run.saturating_add(1);
        } else {
            self.implausible_run = 0;
        }
        let implausible = self.implausible_run >= self.debounce_cycles;
        for (s, slot) in self.slots.iter().enumerate() {
            if slot.groups & range_groups != 0 {
                self.counters.messages[s].range += 1;
            }
            if implausible && slot.groups & implausible_groups != 0 {
                self.counters.messages[s].implausible += 1;
            }
        }
        if range_groups & input_group::FRICTION != 0 {
            inputs.mu = None;
        }
        let needed_range = range_groups & input_group::NEEDED != 0;
        if needed_range || implausible {
            wire |= status::FAULT_RANGE;
        }
        let driver_valid =
            invalid_groups & input_group::DRIVER == 0 && range_groups & input_group::DRIVER == 0;
        let brake = driver_valid && inputs.brake_pressed;
        if brake {
            wire |= status::FAULT_BRAKE;
        }
        let motor_fault = inputs.motor_fault.iter().any(|&f| f);
        if motor_fault {
            wire |= status::FAULT_MOTOR;
        }
        if self.tx_conflict {
            wire |= status::FAULT_TX_SPOOF;
        }
        // The cause of a FAULT stays reported as long as the FAULT (until restart).
        self.fatal_bits |= wire & (status::FAULT_MOTOR | status::FAULT_TX_SPOOF);
        wire |= self.fatal_bits;
        if f64::from(last_cycle_us) > self.period_s * 1e6 {
            wire |= status::FAULT_DEADLINE;
        }
        let usable = invalid_groups & input_group::NEEDED == 0 && !needed_range && !implausible;

        // 3. Supervisor.
        let before = self.supervisor.state();
        let state = self.supervisor.step(&SupervisorInput {
            dt_s: dt,
            degrade: !usable || brake,
            fatal: motor_fault || self.tx_conflict,
            shutdown: self.shutdown,
        });
        if state != before {
            self.counters.state_changes += 1;
        }
        let w = self.supervisor.correction_weight();

        // 4. Controller and the faded correction.
        let driver = if driver_valid {
            inputs.driver_torque_nm
        } else {
            0.0
        };
        let even = [driver / 4.0; 4];
        if usable && state != State::Fault {
            let o = self.controller.step(&inputs);
            let finite = o.torque_nm.iter().all(|x| x.is_finite())
                && o.yaw_rate_ref_radps.is_finite()
                && o.yaw_moment_req_nm.is_finite()
                && o.rho2_max_est.is_finite();
            if finite {
                for ((c, t), e) in self.correction.iter_mut().zip(o.torque_nm).zip(even) {
                    *c = t - e;
                }
                self.ctrl_out = o;
                self.controller_reset = false;
            } else {
                self.counters.controller_nonfinite += 1;
                wire |= status::FAULT_CONTROLLER;
                self.controller.reset();
                self.correction = [0.0; 4];
            }
        } else if w == 0.0 && !self.controller_reset {
            // Faded out: start afresh when the inputs return.
            self.controller.reset();
            self.controller_reset = true;
            self.correction = [0.0; 4];
        }
        let (base, sum_target) = match state {
            State::Fault => ([0.0; 4], 0.0),
            _ => (even, driver),
        };
        let mut proposal = base;
        if state != State::Fault {
            for (p, c) in proposal.iter_mut().zip(self.correction) {
                *p += w * c;
            }
        }
        self.base_last = base;

        // 5. Guard.
        let speed = if invalid_groups & input_group::WHEEL_SPEEDS == 0
            && range_groups & input_group::WHEEL_SPEEDS == 0
        {
            inputs.wheel_speed_radps.iter().sum::<f64>() / 4.0 * self.wheel_radius_m
        } else {
            0.0
        };
        let g = self.guard.apply(proposal, sum_target, speed, dt);
        self.counters.guard = *self.guard.counters();
        if g.violations & !violation::RATE != 0 || (g.violations != 0 && state == State::Active) {
            wire |= status::FAULT_GUARD;
        }
        if g.violations & violation::NONFINITE != 0 {
            wire |= status::FAULT_CONTROLLER;
        }

        let outputs = Outputs {
            torque_nm: g.torque_nm,
            yaw_rate_ref_radps: self.ctrl_out.yaw_rate_ref_radps,
            yaw_moment_req_nm: self.ctrl_out.yaw_moment_req_nm * w,
            rho2_max_est: self.ctrl_out.rho2_max_est,
        };
        let faults = wire & status::FAULT_ALL;

        // 6. Encode.
        out.len = 0;
        self.encode(state, faults, &outputs, last_cycle_us, out);

        CycleReport {
            state,
            faults,
            inputs,
            outputs,
            correction_weight: w,
            guard_violations: g.violations,
        }
    }

    /// Begin a controlled stop: the correction fades to zero, then the driver's even split
    /// is sent.
    pub fn request_shutdown(&mut self) {
        self.shutdown = true;
    }

    /// A requested stop is complete: no correction left and the requests at the even split
    /// (or at zero in FAULT) within 1 Nm.
    pub fn shutdown_complete(&self) -> bool {
        self.shutdown
            && self.supervisor.correction_weight() == 0.0
            && self
                .guard
                .last()
                .iter()
                .zip(self.base_last.iter())
                .all(|(a, b)| (a - b).abs() < 1.0)
    }

    /// Counters per message and per kind.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The supervisor state after the last cycle.
    pub fn state(&self) -> State {
        self.supervisor.state()
    }

    /// The network in use.
    pub fn network(&self) -> &Network {
        &self.network
    }

    /// The signal map in use.
    pub fn map(&self) -> &SignalMap {
        &self.map
    }

    /// The controller (for its estimate and status).
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// [s] the nominal control period (the torque request messages' DBC cycle time).
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// (identifier, extended) of every frame the gateway must see: the messages it reads
    /// and its own transmit identifiers (to detect another sender on them). For kernel
    /// filters.
    pub fn subscriptions(&self) -> Vec<(u32, bool)> {
        let mut v: Vec<(u32, bool)> = self
            .slots
            .iter()
            .map(|s| {
                let m = &self.network.messages[s.message];
                (m.id, m.extended)
            })
            .collect();
        v.extend(self.whitelist.entries().iter().map(|&(id, e, _)| (id, e)));
        v
    }

    /// (identifier, extended, length) of every frame the gateway may send.
    pub fn tx_whitelist(&self) -> &TxWhitelist {
        &self.whitelist
    }
}
