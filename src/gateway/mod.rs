//! The gateway's per-cycle core: frames in, frames out, time passed in. No I/O, no clock,
//! no allocation after construction.
//!
//! The daemon (`tvgw run`), `tvgw replay` and both simulators (`tvgw simulate` offline,
//! `tvgw sim-ecu`'s peer over a bus) all drive the same [`Gateway`] through the same face:
//! every received frame goes to [`Gateway::on_frame`] with its receive time, and
//! [`Gateway::cycle`] runs once per control period, writes the four `MOTOR_TORQUE_REQ_*`
//! frames and `TVGW_STATUS` into a [`TxFrames`] and returns a [`CycleReport`]. Time is whole
//! microseconds, the shells' own timebase. Feeding it the same frames at the same times gives
//! the same output frames, whichever shell does it.
//!
//! One cycle, a short sequence of calls:
//!
//! 1. the receive store ([`rx`]): freshness of every received message
//!    ([`safety::rx`](crate::safety::rx)), folded into the cycle's reception results;
//! 2. the controller's inputs, assembled from the latest accepted values through the signal
//!    map's scales; their range and cross-checks ([`safety::plausibility`]);
//! 3. the supervisor ([`safety::supervisor`]): state, `FAULTS` word, correction weight, and
//!    which inputs the cycle may use;
//! 4. the controller ([`correction`]), stepped while its inputs are usable; its correction
//!    over the driver's even split applied with the supervisor's weight;
//! 5. the output guard ([`safety::guard`]), independent of the controller's limits;
//! 6. encoding ([`tx`]) with COUNTER and CHECKSUM, on whitelisted identifiers only.
//!
//! Reaction time: a condition seen by a cycle changes that cycle's state and output (the
//! correction starts to fade in that same cycle). Detection time depends on the fault; the
//! table in `docs/safety.md` lists each, measured by `tests/gateway_faults.rs`.
//!
//! A frame on one of our own transmit identifiers is another node sending in our name: FAULT,
//! latched (the supervisor decides). We keep sending (the requests ramp to zero and the status
//! says FAULT) so that the inverters see two interleaved counter sequences and reject both,
//! rather than only the other sender's. The shell must therefore not loop our own frames back
//! into `on_frame` (SocketCAN's `CAN_RAW_RECV_OWN_MSGS` is off by default), and its kernel
//! filters must pass [`Gateway::subscriptions`], which include our transmit identifiers.
//!
//! [`safety::plausibility`]: crate::safety::plausibility
//! [`safety::supervisor`]: crate::safety::supervisor
//! [`safety::guard`]: crate::safety::guard

mod correction;
mod counters;
mod own_frames;
mod rx;
mod trigger;
mod tx;
pub(crate) use tx::data_frame;

pub use counters::{Counters, MessageCounters};
pub use own_frames::{OwnFrame, OwnFrames};
pub use trigger::{
    phase_spread_us, phases_complete_a_set, Trigger, TriggerMode, MIN_GAP_FRACTION, SLACK_FRACTION,
};
pub use tx::{TxFrames, MAX_TX_FRAMES};

use correction::{Correction, Proposal};
use rx::RxStore;
use trigger::Schedule;
use tx::{Sent, TxSide};

use crate::can::e2e::Scheme;
use crate::can::map::{sensor_group, Output, SignalMap};
use crate::can::status;
use crate::can::{CanFrame, Network};
use crate::control::{Controller, ControllerParams, Inputs, Mode, Outputs};
use crate::safety::plausibility::WheelHistory;
use crate::safety::{
    plausibility, Findings, Guard, GuardReport, SafetyParams, State, Supervisor, SupervisorInput,
    TxWhitelist, Verdict,
};
use crate::vehicle::{ParamError, VehicleParams};

/// A CAN bus of the gateway's network: frames in say which bus they arrived on, frames out
/// which bus they go to (`can::bus`).
pub use crate::can::Bus;

/// What the gateway is built from besides the network and the map: the `[vehicle]`,
/// `[controller]` and `[safety]` sections of the configuration, nothing else.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CoreParams {
    /// Physical parameters shared by the controller and the plant.
    pub vehicle: VehicleParams,
    /// The paper's Table 4, the estimator and the output stage.
    pub controller: ControllerParams,
    /// Input validation and output guard limits.
    pub safety: SafetyParams,
}

impl CoreParams {
    /// Check every section; the error names the first bad field.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.vehicle.validate()?;
        self.controller.validate()?;
        self.safety.validate()
    }
}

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
    /// The wheels (bit 0 FL .. bit 3 RR) whose request the guard limited this cycle.
    pub guard_limited: u8,
    /// What made the cycle run ([`trigger`]).
    pub trigger: Trigger,
    /// A deadline cycle the data trigger could not run: the sensor set had all sent, spread
    /// over more than half a period (`trigger::Schedule::spread_too_wide`).
    pub set_spread_wide: bool,
}

/// A network, map or parameter set the gateway cannot run with.
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    /// A parameter is out of range.
    #[error("{0}")]
    Param(#[from] ParamError),
    /// A message the gateway receives or sends has no E2E scheme in the map.
    #[error("{file}: message {message} has no E2E scheme: the signal map declares one per message (or `e2e = \"none\"`)")]
    NotProtected { file: String, message: String },
    /// An output is bound to a message of a bus tvgw only reads.
    #[error("{file}: output message {message} is on bus {bus}, which tvgw only reads")]
    OutputOnReadOnlyBus {
        file: String,
        message: String,
        bus: String,
    },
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

/// The E2E scheme the map gives message `m` (it gives one to every message it uses).
fn scheme_of(net: &Network, map: &SignalMap, m: usize) -> Result<Scheme, GatewayError> {
    map.e2e(m)
        .copied()
        .ok_or_else(|| GatewayError::NotProtected {
            file: net.source.clone(),
            message: net.messages[m].name.clone(),
        })
}

/// The gateway's pure core. See the module documentation.
#[derive(Clone)]
pub struct Gateway {
    network: Network,
    map: SignalMap,
    rx: RxStore,
    supervisor: Supervisor,
    correction: Correction,
    guard: Guard,
    tx: TxSide,
    safety: SafetyParams,
    wheel_radius_m: f64,
    /// The wheel speeds of the motor status message's last period (its cross-check).
    wheel_history: WheelHistory,
    /// [us] nominal control period (the first torque request message's cycle time).
    period_us: u64,
    /// [us] time of the last cycle.
    last_cycle_us: Option<u64>,
    shutdown: bool,
    counters: Counters,
    /// When cycles run ([`trigger`]).
    schedule: Schedule,
}

impl Gateway {
    /// A gateway for `network` and `map` with the controller in `mode`. Checks `params`, that
    /// every message it receives or sends is E2E protected, and that no input comes from one
    /// of its own messages.
    pub fn new(
        params: &CoreParams,
        network: Network,
        map: SignalMap,
        mode: Mode,
    ) -> Result<Gateway, GatewayError> {
        params.validate()?;
        let own = OwnFrames::new(&network, &map);
        let tx = TxSide::new(&network, &map, &own)?;
        let rx = RxStore::new(&network, &map, &own, &params.safety)?;
        // The control period is the torque messages' cycle time; without one in the DBC, the
        // controller's sample time Ts.
        let ts_us = (params.controller.sample_time_s * 1e6).round() as u64;
        let torque = &network.messages[map.output(Output::TorqueRequestFl).message];
        let counters = Counters {
            messages: rx.message_counters(&network),
            ..Default::default()
        };
        let period_us = torque.cycle_time_us().unwrap_or(ts_us);
        // The motor speeds' message period in cycles, plus the cycle a frame may wait.
        let motor_period_us = map
            .input(crate::can::map::Input::MotorSpeedFl)
            .and_then(|b| network.messages[b.message].cycle_time_us())
            .unwrap_or(period_us);
        let history = (motor_period_us.div_ceil(period_us.max(1)) as usize).saturating_add(1);
        Ok(Gateway {
            wheel_history: WheelHistory::new(history),
            schedule: Schedule::new(period_us, rx.periods_us()),
            supervisor: Supervisor::new(&params.safety, *tx.whitelist()),
            correction: Correction::new(Controller::new(&params.vehicle, &params.controller, mode)),
            guard: Guard::new(&params.safety),
            safety: params.safety.clone(),
            wheel_radius_m: params.vehicle.wheel_radius_m,
            period_us,
            last_cycle_us: None,
            shutdown: false,
            counters,
            rx,
            tx,
            network,
            map,
        })
    }

    /// A frame received on `bus` at `now_us` [us]. A frame that fails any check changes none
    /// of the stored values; one on our own identifiers is another sender.
    pub fn on_frame(&mut self, now_us: u64, bus: Bus, frame: &CanFrame) {
        let c = &mut self.counters;
        c.frames += 1;
        if self.network.bus(bus).is_none() {
            // No such bus in the network: nothing on it is known.
            c.unknown_id += 1;
        } else if frame.is_error() {
            c.error_frames += 1;
        } else if frame.is_remote() {
            c.remote_frames += 1;
        } else if self
            .supervisor
            .sent_by_another(bus, frame.raw_id(), frame.is_extended())
        {
            c.tx_conflict += 1;
        } else {
            self.rx.on_frame(&self.network, now_us, bus, frame, c);
        }
    }

    /// One control cycle at `now_us` [us] on the deadline (a shell that keeps the fixed
    /// period itself); see [`Gateway::cycle_by`].
    pub fn cycle(&mut self, now_us: u64, last_cycle_us: u32, out: &mut TxFrames) -> CycleReport {
        self.cycle_by(Trigger::Deadline, now_us, last_cycle_us, out)
    }

    /// One control cycle at `now_us` [us], run by `trigger` (what [`Gateway::due`] said);
    /// `last_cycle_us` [us] (the previous cycle's compute time) goes into
    /// `TVGW_STATUS.CYCLE_TIME_US`. Writes the torque request frames and `TVGW_STATUS` into
    /// `out`.
    pub fn cycle_by(
        &mut self,
        trigger: Trigger,
        now_us: u64,
        last_cycle_us: u32,
        out: &mut TxFrames,
    ) -> CycleReport {
        self.counters.cycles += 1;
        self.counters.data_triggered += u64::from(trigger == Trigger::Data);
        let set_spread_wide = self.spread_too_wide(trigger);
        self.schedule.ran(trigger, now_us);
        let dt_s = self.dt_s(now_us);
        let reception = self.rx.tick(&self.network, now_us, &mut self.counters);
        let mut inputs = self.rx.inputs(&self.network, dt_s);
        let band = self.wheel_history.band(&inputs.wheel_speed_radps);
        let max_accel = self.safety.wheel_accel_max_radps2;
        let physical = self
            .wheel_history
            .steps_within(&inputs.wheel_speed_radps, dt_s, max_accel);
        self.wheel_history.push(&inputs.wheel_speed_radps, dt_s);
        let findings = self.findings(&inputs, &band, physical);
        let before = self.supervisor.state();
        let mut verdict = self.supervisor.step(&SupervisorInput {
            dt_s,
            reception,
            findings,
            brake_pressed: inputs.brake_pressed,
            motor_fault: inputs.motor_fault.iter().any(|&f| f),
            deadline_missed: u64::from(last_cycle_us) > self.period_us,
            shutdown: self.shutdown,
        });
        if self
            .rx
            .unprotected()
            .chain(self.tx.unprotected())
            .next()
            .is_some()
        {
            verdict.faults |= status::FAULT_UNPROTECTED;
        }
        self.counters.state_changes += u64::from(verdict.state != before);
        self.rx
            .count_findings(findings.out_of_range, &verdict, &mut self.counters);
        if !verdict.trusts(sensor_group::FRICTION) {
            inputs.mu = None;
        }

        let proposal = self.correction.step(&verdict, &inputs);
        self.counters.controller_nonfinite += u64::from(proposal.controller_failed);
        let guarded = self.guard_step(&proposal, &verdict, &inputs, dt_s);
        self.counters.guard = *self.guard.counters();
        verdict.add_output(&guarded, proposal.controller_failed);
        let outputs = self
            .correction
            .outputs(guarded.torque_nm, verdict.correction_weight);

        out.clear();
        let sent = Sent {
            state: verdict.state,
            faults: verdict.faults,
            outputs: &outputs,
            cycle_us: last_cycle_us,
        };
        let (net, map) = (&self.network, &self.map);
        self.tx.encode(net, map, &sent, out, &mut self.counters);
        CycleReport {
            state: verdict.state,
            faults: verdict.faults,
            inputs,
            outputs,
            correction_weight: verdict.correction_weight,
            guard_violations: guarded.violations,
            guard_limited: guarded.limited,
            trigger,
            set_spread_wide,
        }
    }

    /// The guard's step on the proposal, with the vehicle speed and whether the wheels slip
    /// from the wheel speeds while they are trusted (else zero and no).
    fn guard_step(&mut self, p: &Proposal, v: &Verdict, inputs: &Inputs, dt_s: f64) -> GuardReport {
        let rim = inputs.wheel_speed_radps.map(|w| w * self.wheel_radius_m);
        let (speed_mps, slipping) = if v.trusts(sensor_group::WHEEL_SPEEDS) {
            (rim.iter().sum::<f64>() / 4.0, self.safety.wheels_slip(&rim))
        } else {
            (0.0, false)
        };
        self.guard
            .apply_slipping(p.torque_nm, p.sum_target_nm, speed_mps, dt_s, slipping)
    }

    /// Whether the cycle about to run by `trigger` is one the data trigger could not run, its
    /// sensor set spread too wide (`trigger::Schedule::spread_too_wide`); counted.
    fn spread_too_wide(&mut self, trigger: Trigger) -> bool {
        let set = self.rx.rx_times(self.schedule.sensor_set());
        let wide = self.schedule.spread_too_wide(trigger, set);
        self.counters.set_spread_wide += u64::from(wide);
        wide
    }

    /// Run cycles on `mode` ([`trigger`]): the deadline only (the default), or as soon as
    /// the period's sensor set is complete with the deadline as the fallback.
    pub fn set_trigger_mode(&mut self, mode: TriggerMode) {
        self.schedule.set_mode(mode);
    }

    /// The trigger mode.
    pub fn trigger_mode(&self) -> TriggerMode {
        self.schedule.mode()
    }

    /// Whether a cycle is due at `now_us` [us] and by what: ask after every frame and at
    /// every [`Gateway::wake_us`], then run [`Gateway::cycle_by`] with the answer.
    pub fn due(&mut self, now_us: u64) -> Option<Trigger> {
        let set = self.rx.rx_times(self.schedule.sensor_set());
        self.schedule.due(now_us, set)
    }

    /// [us] when a cycle becomes due if no frame arrives before: the shell sleeps until then
    /// or the next frame, whichever comes first.
    pub fn wake_us(&mut self, now_us: u64) -> u64 {
        let set = self.rx.rx_times(self.schedule.sensor_set());
        self.schedule.wake_us(now_us, set)
    }

    /// [us] the next deadline (without a data trigger the cycle runs then).
    pub fn next_deadline_us(&mut self, now_us: u64) -> u64 {
        self.schedule.next_deadline_us(now_us)
    }

    /// Names of the messages of the period's sensor set (those whose DBC cycle time is at
    /// most the control period), whose completion triggers a cycle in `data` mode.
    pub fn sensor_set(&self) -> Vec<&str> {
        self.schedule
            .sensor_set()
            .iter()
            .map(|&s| self.counters.messages[s].name.as_str())
            .collect()
    }

    /// The range and cross-check findings on this cycle's `inputs`, the range findings on
    /// the values of valid messages only; `band` is the wheel speeds' recent band.
    fn findings(&self, inputs: &Inputs, band: &[[f64; 2]; 4], physical: bool) -> Findings {
        let invalid = self.rx.invalid_inputs(&self.network);
        let r = self.wheel_radius_m;
        plausibility::check_aged(inputs, &self.safety, r, band, invalid, physical)
    }

    /// [s] time since the last cycle (the difference of the two times in seconds); the
    /// nominal period for the first cycle and for a clock that did not move forwards.
    fn dt_s(&mut self, now_us: u64) -> f64 {
        let s = |us: u64| us as f64 * 1e-6;
        let dt_s = match self.last_cycle_us {
            Some(t) if now_us > t => s(now_us) - s(t),
            _ => self.period_us as f64 / 1e6,
        };
        self.last_cycle_us = Some(now_us);
        dt_s
    }

    /// Names of the messages received or sent without a checksum or without a counter (the
    /// map declares them so): reported at start and by `FAULTS.UNPROTECTED`.
    pub fn unprotected_messages(&self) -> Vec<&str> {
        self.rx
            .unprotected()
            .chain(self.tx.unprotected())
            .map(|m| self.network.messages[m].name.as_str())
            .collect()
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
                .zip(self.correction.base_last().iter())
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
        self.correction.controller()
    }

    /// [us] the nominal control period (the torque request messages' DBC cycle time).
    pub fn period_us(&self) -> u64 {
        self.period_us
    }

    /// (identifier, extended) of every frame the gateway must see on `bus`: the messages it
    /// reads there and its own transmit identifiers there (to detect another sender on
    /// them). For kernel filters.
    pub fn subscriptions(&self, bus: Bus) -> Vec<(u32, bool)> {
        let mut v: Vec<(u32, bool)> = self.rx.ids_on(&self.network, bus).collect();
        v.extend(
            self.tx
                .whitelist()
                .entries()
                .iter()
                .filter(|&&(b, ..)| b == bus)
                .map(|&(_, id, e, _)| (id, e)),
        );
        v
    }

    /// Whether the gateway receives anything on `bus`, or sends there.
    pub fn uses_bus(&self, bus: Bus) -> bool {
        !self.subscriptions(bus).is_empty()
    }

    /// (bus, identifier, extended, length) of every frame the gateway may send.
    pub fn tx_whitelist(&self) -> &TxWhitelist {
        self.tx.whitelist()
    }
}
