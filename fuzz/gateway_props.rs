//! The gateway's safety property on a network that keeps it ACTIVE, with faults injected on
//! purpose: the `gateway_step` fuzz target and `tests/safety_fuzz_props.rs`.
//!
//! The network's own senders (`sim::bus::SensorBus`: every input message at its DBC cycle
//! time, valid COUNTER and CHECKSUM) describe a consistent vehicle that the input's bytes
//! drift within physical bounds. The bytes also inject faults: a corrupted, shortened,
//! lengthened or replayed frame, lost frames, a silent bus, a value out of range or
//! contradicting another sensor, the brake, frames on unknown identifiers, remote and error
//! frames, our own frames from another node, an inverter fault, a pause, a clock that steps
//! back, cycle jitter, a missed deadline. Each run starts from a gateway already ACTIVE (one snapshot per
//! controller mode, built once), so every byte is spent after the start-up.
//!
//! An oracle written from the safety concept (docs/safety.md), not from the code, says per
//! cycle what must hold:
//!
//! * every cycle: five whitelisted, E2E-valid frames with finite values, `TVGW_STATUS`
//!   saying the reported state and `FAULTS`; each torque within the guard's limit and rate;
//!   the correction weight moving by at most dt / fade;
//! * detection: a needed message whose last good frame is as old as its stale limit or older
//!   (exact, in microseconds), a refused frame of a needed message (length, CHECKSUM,
//!   repeated counter), a counter score at its maximum, a value out of range, a cross-check
//!   failing for the debounce cycles, the brake: the cycle is not ACTIVE; in the first
//!   cycle after a quiet recovery window, `FAULTS` names exactly the faults present;
//! * latch: after our own identifier from another node, or a valid inverter fault, FAULT in
//!   every later cycle with its bit, the largest request falling at the rate limit to zero;
//! * availability: a cycle whose recovery window (derived from the limits,
//!   [`recovery_window`]) holds no fault is ACTIVE with `FAULTS` empty (but the deadline bit
//!   of a missed deadline), so a lost frame now and then, unknown identifiers, remote and
//!   error frames, a bad friction estimate, jitter, a pause and a clock that steps back
//!   cost nothing.
//!
//! [`gateway_active`] returns the counts, so that the proptest runs assert the share of
//! ACTIVE cycles as well.
//!
//! Why this is long: the rig (the vehicle, the faults the bytes inject) and the oracle's
//! rules read and write one state per cycle (what was injected when, what the gateway must
//! have seen); split over files, every rule would take that whole state as an argument.

use std::sync::OnceLock;

use tvgw::can::map::{sensor_group, Binding, Input, Output, SignalMap};
use tvgw::can::{e2e, status, CanFrame, Network};
use tvgw::config::Config;
use tvgw::control::Mode;
use tvgw::gateway::{Bus, CycleReport, Gateway, TxFrames};
use tvgw::safety::guard::MAX_RATE_DT_S;
use tvgw::safety::{SafetyParams, State};
use tvgw::sim::bus::SensorBus;
use tvgw::sim::sensors::Readings;

use super::Bytes;

/// Every controller mode, the default first.
pub const MODES: [Mode; 4] = [Mode::MpcCoupled, Mode::Mpc, Mode::Nonpredictive, Mode::Off];

/// Largest number of messages in the network the rig tracks.
const MAX_MSGS: usize = 32;
/// [us] control period, and the cycle's nominal phase after the period's last frame.
const CYCLE_US: u64 = 5_000;
const PHASE_US: u64 = 500;
/// [cycles] how long a wheel speed stays in the band a motor speed is checked against: the
/// cycle it arrives in and the `WheelHistory` after it, which `Gateway::new` sizes as the
/// motor status's 20 ms period over the 5 ms cycle plus the cycle a frame may wait (5): a
/// motor speed can be up to 24.5 ms old, so six samples span it. A wheel-speed value fault
/// widens that band, so for that long a motor-speed offset may pass the cross-check
/// (`safety::plausibility`).
const WHEEL_BAND_CYCLES: u64 = 6;
/// Largest number of cycles one input drives: an execution stays cheap, and still spans
/// a fault, its detection and the recovery window after it.
pub const MAX_CYCLES: u32 = 160;

/// The reception bits the oracle predicts.
const RX_BITS: u32 = status::FAULT_INPUT_STALE
    | status::FAULT_CRC
    | status::FAULT_COUNTER
    | status::FAULT_RANGE
    | status::FAULT_BRAKE
    | status::FAULT_MOTOR
    | status::FAULT_TX_SPOOF;

/// The guard's bit: it may limit a correction in ACTIVE (the senders' vehicle does not
/// answer the torque, so the correction can grow to the left/right limit); that is the
/// guard at work, not a fault of the inputs.
const GUARD_BIT: u32 = status::FAULT_GUARD;

/// Value faults a stored frame carries, as bits.
mod carried {
    pub const RANGE: u8 = 1;
    pub const IMPLAUSIBLE: u8 = 2;
    /// Yaw rate against a_y / u: detectable above the check's minimum speed only.
    pub const IMPLAUSIBLE_YAW: u8 = 4;
    pub const BRAKE: u8 = 8;
    pub const MOTOR_FAULT: u8 = 16;
    /// The optional friction estimate out of range: no state change.
    pub const FRICTION: u8 = 32;
}

/// What one run saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ActiveStats {
    /// Cycles run.
    pub cycles: u32,
    /// Cycles in ACTIVE.
    pub active: u32,
    /// Cycles the oracle required to be ACTIVE (all of them were).
    pub must_be_active: u32,
    /// Cycles the oracle required to be out of ACTIVE (none of them was ACTIVE).
    pub must_detect: u32,
    /// Faults injected.
    pub faults: u32,
    /// The state after the last cycle.
    pub last_state: State,
}

/// A value fault on the senders' readings.
#[derive(Clone, Copy, Debug, PartialEq)]
enum ValueFault {
    /// An input set to a value out of its plausible range.
    Range(Input, f64),
    /// An input offset so that it contradicts another sensor.
    Implausible(Input, f64),
    /// The friction estimate out of range.
    Friction,
    /// The brake pedal pressed.
    Brake,
    /// An inverter reports a fault.
    MotorFault(usize),
}

impl ValueFault {
    /// The input whose message carries it.
    fn input(self) -> Input {
        match self {
            ValueFault::Range(i, _) | ValueFault::Implausible(i, _) => i,
            ValueFault::Friction => Input::FrictionCoeff,
            ValueFault::Brake => Input::BrakePressed,
            ValueFault::MotorFault(k) => MOTOR_FAULTS[k],
        }
    }

    fn bit(self) -> u8 {
        match self {
            ValueFault::Range(..) => carried::RANGE,
            ValueFault::Implausible(Input::YawRate, _) => carried::IMPLAUSIBLE_YAW,
            ValueFault::Implausible(..) => carried::IMPLAUSIBLE,
            ValueFault::Friction => carried::FRICTION,
            ValueFault::Brake => carried::BRAKE,
            ValueFault::MotorFault(_) => carried::MOTOR_FAULT,
        }
    }
}

const WHEELS: [Input; 4] = [
    Input::WheelSpeedFl,
    Input::WheelSpeedFr,
    Input::WheelSpeedRl,
    Input::WheelSpeedRr,
];
const MOTOR_SPEEDS: [Input; 4] = [
    Input::MotorSpeedFl,
    Input::MotorSpeedFr,
    Input::MotorSpeedRl,
    Input::MotorSpeedRr,
];
const MOTOR_FAULTS: [Input; 4] = [
    Input::MotorFaultFl,
    Input::MotorFaultFr,
    Input::MotorFaultRl,
    Input::MotorFaultRr,
];

/// What is done to the next frame of a message.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Tamper {
    None,
    /// XOR `mask` (non-zero) into byte `at` (mod length): the CHECKSUM no longer matches
    /// (CRC-8 detects every error within one byte).
    Corrupt {
        at: u8,
        mask: u8,
    },
    /// One byte fewer, or one more (where a classic frame has room).
    Length {
        longer: bool,
    },
    /// The frame twice: a repeated counter.
    Replay,
    /// The next `n` frames are lost.
    Drop {
        n: u8,
    },
}

/// The oracle's view of one received message.
#[derive(Clone, Copy, Debug)]
struct Track {
    /// An input the controller needs (not the optional friction estimate).
    needed: bool,
    /// The sensor groups of its inputs (`can::map::sensor_group`). A refused or stale
    /// message hides its own range findings only, not those of the other messages of its
    /// group (the four motor-status messages are one group).
    group: u32,
    /// [us] stale limit: `stale_after_periods` cycle times.
    stale_us: u64,
    /// [cycles] its recovery window ([`recovery_window`]).
    window: u64,
    /// [us] receive time of the last frame the gateway must have accepted.
    last_good_us: u64,
    /// `carried` bits of the last accepted frame.
    stored: u8,
    tamper: Tamper,
    /// A frame was lost or refused since the last accepted one: the next is a jump.
    lost: bool,
    /// Stale at the last cycle: the next frame starts a new sequence.
    stale: bool,
    /// The counter score of the safety concept: +1 per jump or repeat, -1 per expected.
    score: u32,
    /// Refused since the last cycle: the `FAULTS` bit it raises.
    refused: u32,
    /// [cycle] the first cycle after its recovery window.
    quiet_from: u64,
    /// A frame was lost while it was still recovering: its run of good frames starts
    /// again, and so does its window.
    lost_in_recovery: bool,
    /// [cycle] the first cycle after the recovery window of its last loss of trust (stale,
    /// refused, lost while recovering): from then on the gateway surely trusts it again.
    trusted_from: u64,
}

impl Track {
    /// A frame of this message lost in cycle `cycle`.
    fn lose(&mut self, cycle: u64) {
        self.lost = true;
        self.lost_in_recovery |= cycle < self.quiet_from;
    }
}

/// The vehicle the senders describe: SI units, ISO 8855.
#[derive(Clone, Copy, Debug)]
struct Vehicle {
    speed_mps: f64,
    yaw_radps: f64,
    steer_rad: f64,
    steer_rate_radps: f64,
    driver_nm: f64,
    ax_mps2: f64,
}

/// The network, where the outputs are sent, and one started rig per mode, shared by every
/// run.
struct Shared {
    net: Network,
    /// The four torque requests, `TVGW_STATUS.STATE` and `.FAULTS`.
    torque: [Binding; 4],
    state: Binding,
    faults: Binding,
    protos: Vec<Rig>,
}

fn shared() -> &'static Shared {
    static S: OnceLock<Shared> = OnceLock::new();
    S.get_or_init(|| {
        let net = Network::embedded();
        let map = SignalMap::embedded(&net).expect("embedded map");
        let cfg = Config::embedded();
        let protos = MODES
            .iter()
            .map(|&m| Rig::started(&net, &map, &cfg, m))
            .collect();
        Shared {
            torque: [
                Output::TorqueRequestFl,
                Output::TorqueRequestFr,
                Output::TorqueRequestRl,
                Output::TorqueRequestRr,
            ]
            .map(|o| map.output(o)),
            state: map.output(Output::StatusState),
            faults: map.output(Output::StatusFaults),
            net,
            protos,
        }
    })
}

/// [cycles] the recovery window of a message sent every `period_us` [us], from the safety
/// concept's rules: after its last faulty frame, the next frame is a counter jump, then
/// `recovery_frames` good frames follow, plus a period of phase and jitter; then
/// `recovery_cycles` good cycles, and the cycle that is ACTIVE again.
pub fn recovery_window(period_us: u64, p: &SafetyParams) -> u64 {
    let frames_us = (u64::from(p.recovery_frames) + 1) * period_us + CYCLE_US + 2 * PHASE_US;
    frames_us.div_ceil(CYCLE_US) + u64::from(p.recovery_cycles) + 1
}

impl Vehicle {
    fn readings(&self, faults: &[(ValueFault, u64)], motor_nm: [f64; 4]) -> Readings {
        let half = self.yaw_radps * 1.6 / 2.0;
        let rim = [-half, half, -half, half].map(|d| self.speed_mps + d);
        let wheel = rim.map(|v| (v / 0.35).max(0.0));
        let mut r = Readings {
            wheel_speed_radps: wheel,
            steer_wheel_rad: self.steer_rad,
            steer_wheel_rate_radps: self.steer_rate_radps,
            yaw_rate_radps: self.yaw_radps,
            ay_mps2: self.speed_mps * self.yaw_radps,
            ax_mps2: self.ax_mps2,
            motor_torque_nm: motor_nm,
            motor_speed_radps: wheel,
            motor_fault: [false; 4],
            driver_torque_nm: self.driver_nm,
            brake_pressed: false,
            mu: 0.9,
            mu_valid: true,
        };
        for &(f, _) in faults {
            match f {
                ValueFault::Range(i, v) => *slot(&mut r, i) = v,
                ValueFault::Implausible(i, d) => *slot(&mut r, i) += d,
                ValueFault::Friction => r.mu = 0.0,
                ValueFault::Brake => r.brake_pressed = true,
                ValueFault::MotorFault(k) => r.motor_fault[k] = true,
            }
        }
        r
    }

    /// Drift one quantity by one step, within bounds where every cross-check holds (speed
    /// by 0.05 m/s per cycle keeps a 20 ms motor speed within 0.6 rad/s of the wheels').
    fn drift(&mut self, what: u8) {
        match what {
            1 => self.speed_mps += 0.05,
            2 => self.speed_mps -= 0.05,
            3 => self.yaw_radps += 0.02,
            4 => self.yaw_radps -= 0.02,
            5 => self.steer_rate_radps = 8.0,
            6 => self.steer_rate_radps = -8.0,
            7 => self.driver_nm += 50.0,
            8 => self.driver_nm -= 50.0,
            9 => self.ax_mps2 += 0.5,
            10 => self.ax_mps2 -= 0.5,
            11 => self.steer_rate_radps = 0.0,
            _ => {}
        }
        self.speed_mps = self.speed_mps.clamp(0.0, 45.0);
        // |a_y| <= 15 m/s2, every rim speed >= 0, a track-width spread of at most 1.5 m/s.
        let r_max = (15.0 / self.speed_mps.max(1e-3))
            .min(self.speed_mps / 0.8)
            .min(0.9);
        self.yaw_radps = self.yaw_radps.clamp(-r_max, r_max);
        self.steer_rad = (self.steer_rad + self.steer_rate_radps * 0.005).clamp(-10.0, 10.0);
        if self.steer_rad.abs() >= 10.0 {
            self.steer_rate_radps = 0.0;
        }
        self.driver_nm = self.driver_nm.clamp(-3500.0, 3500.0);
        self.ax_mps2 = self.ax_mps2.clamp(-15.0, 15.0);
    }
}

/// The reading behind input `i` (the inputs value faults use).
fn slot(r: &mut Readings, i: Input) -> &mut f64 {
    use Input::*;
    match i {
        WheelSpeedFl => &mut r.wheel_speed_radps[0],
        WheelSpeedFr => &mut r.wheel_speed_radps[1],
        WheelSpeedRl => &mut r.wheel_speed_radps[2],
        WheelSpeedRr => &mut r.wheel_speed_radps[3],
        MotorSpeedFl => &mut r.motor_speed_radps[0],
        MotorSpeedFr => &mut r.motor_speed_radps[1],
        MotorSpeedRl => &mut r.motor_speed_radps[2],
        MotorSpeedRr => &mut r.motor_speed_radps[3],
        MotorTorqueFl => &mut r.motor_torque_nm[0],
        SteerWheelAngle => &mut r.steer_wheel_rad,
        LongAccel => &mut r.ax_mps2,
        DriverTorque => &mut r.driver_torque_nm,
        _ => &mut r.yaw_rate_radps,
    }
}

/// One run: the gateway, the senders, the oracle's state.
#[derive(Clone)]
struct Rig {
    gw: Gateway,
    bus: SensorBus,
    veh: Vehicle,
    /// Message index of each input.
    input_message: [usize; 32],
    tracks: [Option<Track>; MAX_MSGS],
    /// Message indices with a track, and how many.
    tracked: [usize; MAX_MSGS],
    n_tracked: usize,
    /// [us] start of the current period: frames at +1..+5 ms, the cycle at +5.5 ms.
    t_us: u64,
    cycle: u64,
    /// [us] every frame until then is lost.
    silent_until_us: u64,
    /// Value faults and the cycle each ends before.
    values: [(ValueFault, u64); 2],
    n_values: usize,
    last_torque: [f64; 4],
    last_weight: f64,
    last_state: State,
    last_cycle_us: u64,
    /// Last cycle's frames (to send back as another node).
    last_out: TxFrames,
    /// FAULT is certain from the next cycle on, with these bits.
    latched: u32,
    /// FAULT may have latched (an inverter fault while its message may have been invalid).
    maybe_latched: bool,
    /// [cycle] the first cycle after every recovery window of the faults so far.
    quiet_from: u64,
    /// Consecutive cycles with a detectable cross-check failure stored.
    implausible_run: u32,
    /// [cycle] until then a wheel-speed value fault is in the motor-speed check's band.
    wheel_band_until: u64,
    frames: Vec<(Bus, CanFrame)>,
    lim: SafetyParams,
    /// [cycles] the longest recovery window of a needed message.
    window: u64,
    stats: ActiveStats,
}

impl Rig {
    /// A rig whose gateway has started on the quiet network: ACTIVE, full correction.
    fn started(net: &Network, map: &SignalMap, cfg: &Config, mode: Mode) -> Rig {
        let gw = Gateway::new(&cfg.core(), net.clone(), map.clone(), mode).expect("gateway");
        let bus = SensorBus::new(net, map, 3).expect("sensor bus");
        let p = &cfg.safety;
        assert!(net.messages.len() <= MAX_MSGS && Input::ALL.len() <= 32);
        let message = |i: Input| {
            map.input(i)
                .expect("embedded map binds every input")
                .message
        };
        let friction = message(Input::FrictionCoeff);
        let mut input_message = [0; 32];
        let mut tracks: [Option<Track>; MAX_MSGS] = [None; MAX_MSGS];
        let (mut tracked, mut n_tracked) = ([0; MAX_MSGS], 0);
        for &i in Input::ALL {
            let m = message(i);
            input_message[i.index()] = m;
            if let Some(t) = tracks[m].as_mut() {
                t.group |= i.sensor_group();
                continue;
            }
            let period = net.messages[m].cycle_time_us().expect("cycle time");
            tracks[m] = Some(Track {
                needed: m != friction,
                group: i.sensor_group(),
                stale_us: (period as f64 * p.stale_after_periods).round() as u64,
                window: recovery_window(period, p),
                last_good_us: 0,
                stored: 0,
                tamper: Tamper::None,
                lost: false,
                stale: true,
                score: 0,
                refused: 0,
                quiet_from: 0,
                lost_in_recovery: false,
                trusted_from: 0,
            });
            tracked[n_tracked] = m;
            n_tracked += 1;
        }
        let mut rig = Rig {
            gw,
            bus,
            veh: Vehicle {
                speed_mps: 20.0,
                yaw_radps: 0.2,
                steer_rad: 0.7,
                steer_rate_radps: 0.0,
                driver_nm: 400.0,
                ax_mps2: 0.0,
            },
            input_message,
            tracks,
            tracked,
            n_tracked,
            t_us: 0,
            cycle: 0,
            silent_until_us: 0,
            values: [(ValueFault::Brake, 0); 2],
            n_values: 0,
            last_torque: [0.0; 4],
            last_weight: 0.0,
            last_state: State::Init,
            last_cycle_us: 0,
            last_out: TxFrames::default(),
            latched: 0,
            maybe_latched: false,
            quiet_from: 0,
            implausible_run: 0,
            wheel_band_until: 0,
            frames: Vec::with_capacity(64),
            lim: p.clone(),
            window: 0,
            stats: ActiveStats::default(),
        };
        // Start-up: every needed message needs its run of good frames (the slowest sends
        // every 20 ms, staggered), then ACTIVE at once; the correction fades in over 0.2 s.
        // Nothing but the guard's bit in FAULTS.
        rig.window = (tracks.iter().flatten())
            .filter(|t| t.needed)
            .map(|t| t.window)
            .max()
            .expect("needed inputs");
        let start_bound = rig.window - u64::from(p.recovery_cycles);
        let mut out = TxFrames::default();
        let mut active_at = None;
        for k in 0..120u64 {
            rig.frames_of_period(net);
            let r = rig.gw.cycle(rig.t_us + PHASE_US, 800, &mut out);
            rig.after_cycle(&r, &out, rig.t_us + PHASE_US);
            if r.state == State::Active {
                active_at.get_or_insert(k);
                assert_eq!(r.faults & !GUARD_BIT, 0, "{mode:?}: FAULTS in cycle {k}");
            } else {
                assert!(active_at.is_none(), "{mode:?}: left ACTIVE in cycle {k}");
            }
        }
        let at = active_at.unwrap_or_else(|| panic!("{mode:?}: never ACTIVE on a quiet bus"));
        assert!(at < start_bound, "{mode:?}: ACTIVE only after {at} cycles");
        assert_eq!(
            rig.last_weight, 1.0,
            "{mode:?}: the full correction after 0.6 s"
        );
        rig.cycle = 120;
        rig.stats = ActiveStats::default();
        rig
    }

    fn track(&mut self, m: usize) -> &mut Track {
        self.tracks[m].as_mut().expect("tracked message")
    }

    /// `carried` bits of the value faults on message `m`.
    fn carried_by(&self, m: usize) -> u8 {
        self.values[..self.n_values]
            .iter()
            .filter(|(f, _)| self.input_message[f.input().index()] == m)
            .fold(0, |b, (f, _)| b | f.bit())
    }

    /// The frames of one period (+1..+5 ms), through the tampering; the period advances.
    fn frames_of_period(&mut self, net: &Network) {
        for ms in 1..=5u64 {
            let t = self.t_us + ms * 1000;
            let readings = self
                .veh
                .readings(&self.values[..self.n_values], self.last_torque);
            self.frames.clear();
            self.bus.poll(t as f64 * 1e-6, &readings, &mut self.frames);
            for k in 0..self.frames.len() {
                let (bus, f) = self.frames[k];
                self.deliver(net, t, bus, f);
            }
        }
        self.t_us += CYCLE_US;
    }

    /// One sender's frame at `t` [us] on `bus`, tampered with as planned.
    fn deliver(&mut self, net: &Network, t: u64, bus: Bus, f: CanFrame) {
        let Some(m) = net.message_on(bus, f.raw_id(), f.is_extended()) else {
            return;
        };
        let cycle = self.cycle;
        if t <= self.silent_until_us {
            self.track(m).lose(cycle);
            return;
        }
        let carried = self.carried_by(m);
        let score_max = self.lim.counter_score_max;
        let tr = self.track(m);
        let tamper = tr.tamper;
        tr.tamper = Tamper::None;
        let mut data = [0u8; 9];
        let len = f.data().len();
        data[..len].copy_from_slice(f.data());
        let bad = match tamper {
            Tamper::None | Tamper::Replay => None,
            Tamper::Corrupt { at, mask } => {
                data[usize::from(at) % len] ^= mask.max(1);
                CanFrame::new(f.raw_id(), f.is_extended(), &data[..len])
            }
            // One byte more where the frame has room for it, else one fewer.
            Tamper::Length { longer } => {
                let n = if longer && len < 8 { len + 1 } else { len - 1 };
                CanFrame::new(f.raw_id(), f.is_extended(), &data[..n])
            }
            Tamper::Drop { n } => {
                tr.tamper = if n > 1 {
                    Tamper::Drop { n: n - 1 }
                } else {
                    Tamper::None
                };
                tr.lose(cycle);
                return;
            }
        };
        if let Some(b) = bad {
            tr.lost = true;
            tr.refused |= status::FAULT_CRC;
            self.gw.on_frame(t, bus, &b);
            return;
        }
        // Accepted: the counter rule of the safety concept.
        if tr.stale {
            tr.score = tr.score.saturating_sub(1);
        } else if tr.lost {
            tr.score = (tr.score + 1).min(score_max);
            if tr.score >= score_max {
                tr.refused |= status::FAULT_COUNTER;
            }
        } else {
            tr.score = tr.score.saturating_sub(1);
        }
        tr.lost = false;
        tr.stale = false;
        tr.last_good_us = t;
        tr.stored = carried;
        let wheel_fault = tr.group & sensor_group::WHEEL_SPEEDS != 0
            && carried & (carried::IMPLAUSIBLE | carried::RANGE) != 0;
        if wheel_fault {
            self.wheel_band_until = self.cycle + WHEEL_BAND_CYCLES;
        }
        self.gw.on_frame(t, bus, &f);
        if tamper == Tamper::Replay {
            let tr = self.track(m);
            tr.score = (tr.score + 1).min(score_max);
            tr.refused |= status::FAULT_COUNTER;
            self.gw.on_frame(t, bus, &f);
        }
    }
}

/// [us] the cycle's offset from its nominal phase: -500..=+500 us, with the values one
/// microsecond around every stale limit reachable (frames arrive on whole milliseconds).
fn jitter_us(b: u8) -> i64 {
    match b {
        250 => -1,
        251 => 1,
        252 => -499,
        253 => 499,
        254 => 500,
        255 => -500,
        _ => i64::from(b) * 4 - 500,
    }
}

/// The largest |torque| of four.
fn max_abs(t: &[f64; 4]) -> f64 {
    t.iter().fold(0.0, |m, x| m.max(x.abs()))
}

impl Rig {
    /// The tracked message chosen by byte `b`.
    fn pick(&self, b: u8) -> usize {
        self.tracked[usize::from(b) % self.n_tracked]
    }

    fn add_value(&mut self, f: ValueFault, duration: u8) {
        let end = self.cycle + u64::from(duration % 8) + 1;
        if self.n_values < self.values.len() {
            self.values[self.n_values] = (f, end);
            self.n_values += 1;
        } else {
            let k = usize::from(self.values[1].1 < self.values[0].1);
            self.values[k] = (f, end);
        }
    }

    fn value_fault(&mut self, kind: u8, duration: u8) {
        let w = usize::from(kind >> 4) % 4;
        let f = match kind % 10 {
            0 => ValueFault::Range(Input::YawRate, 3.0),
            1 => ValueFault::Range(Input::SteerWheelAngle, 15.0),
            2 => ValueFault::Range(WHEELS[w], 210.0),
            3 => ValueFault::Range(Input::LongAccel, 20.4),
            4 => ValueFault::Range(Input::DriverTorque, 4100.0),
            5 => ValueFault::Range(Input::MotorTorqueFl, 1600.0),
            // 40 rad/s on one wheel: a rim-speed spread of 14 m/s against at most 9.3 m/s
            // allowed at 45 m/s.
            6 => ValueFault::Implausible(WHEELS[w], 40.0),
            // 10 rad/s on one motor against 5 allowed (the 20 ms lag is at most 0.6).
            7 => ValueFault::Implausible(MOTOR_SPEEDS[w], 10.0),
            8 => ValueFault::Implausible(Input::YawRate, 0.5),
            _ => ValueFault::Friction,
        };
        self.add_value(f, duration);
    }

    /// A frame the gateway must ignore without a state change: an unknown identifier, a
    /// remote frame on an input's identifier, an error frame.
    fn foreign(&mut self, net: &Network, k: u8) {
        let t = self.t_us + PHASE_US;
        let f = match k % 3 {
            0 => {
                let id = 0x7F8 + u32::from(k >> 5);
                assert!(net.message_index(id, false).is_none());
                CanFrame::new(id, false, &[k; 8])
            }
            1 => {
                let m = &net.messages[self.pick(k >> 2)];
                CanFrame::new_remote(m.id, m.extended, m.len)
            }
            _ => CanFrame::new_error(u32::from(k >> 2) & 0x1FF, &[k; 8]),
        };
        if let Some(f) = f {
            self.gw.on_frame(t, Bus::MAIN, &f);
        }
    }

    /// One of our own last frames, from another node (its payload corrupted when `k` says).
    fn spoof(&mut self, k: u8) {
        let f = self.last_out.frames[usize::from(k) % self.last_out.len.max(1)];
        let mut data = [0u8; 8];
        let n = f.data().len();
        data[..n].copy_from_slice(f.data());
        if k & 8 != 0 {
            data[0] ^= 0x5A;
        }
        if let Some(f) = CanFrame::new(f.raw_id(), f.is_extended(), &data[..n]) {
            self.gw.on_frame(self.t_us + PHASE_US, Bus::MAIN, &f);
            self.latched |= status::FAULT_TX_SPOOF;
        }
    }

    /// One period driven by the input's bytes: a drift, maybe a fault, the frames, a cycle.
    fn step(&mut self, s: &Shared, b: &mut Bytes) {
        let net = &s.net;
        let op = b.u8();
        let jitter = jitter_us(b.u8());
        self.veh.drift(op >> 4);
        let cycle = self.cycle;
        let n = self.n_values;
        self.n_values = 0;
        for k in 0..n {
            if self.values[k].1 > cycle {
                self.values[self.n_values] = self.values[k];
                self.n_values += 1;
            }
        }
        let (mut cycle_us, mut back_us) = (800u32, 0u64);
        let fault = op & 0x0F;
        if fault >= 6 {
            self.stats.faults += 1;
        }
        match fault {
            6 => {
                let m = self.pick(b.u8());
                let (at, mask) = (b.u8(), b.u8());
                self.track(m).tamper = Tamper::Corrupt { at, mask };
            }
            7 => {
                let s = b.u8();
                let m = self.pick(s);
                self.track(m).tamper = Tamper::Length {
                    longer: s & 0x80 != 0,
                };
            }
            8 => {
                let m = self.pick(b.u8());
                self.track(m).tamper = Tamper::Replay;
            }
            9 => {
                let m = self.pick(b.u8());
                let n = b.u8() % 4 + 1;
                self.track(m).tamper = Tamper::Drop { n };
            }
            10 => {
                let (k, d) = (b.u8(), b.u8());
                self.value_fault(k, d);
            }
            11 => {
                let d = b.u8();
                self.add_value(ValueFault::Brake, d);
            }
            12 => {
                let k = b.u8();
                self.foreign(net, k);
            }
            // The bus silent for a while (every sender's frames lost), or a pause of the
            // whole world: no frames, no cycle.
            13 => {
                let c = b.u8();
                let us = (u64::from(c % 40) + 1) * 1000;
                if c & 0x80 != 0 {
                    self.t_us += us;
                } else {
                    self.silent_until_us = self.t_us + us;
                }
            }
            14 => {
                let c = b.u8();
                if c & 0x80 != 0 {
                    back_us = u64::from(c & 0x7F) * 100;
                } else {
                    cycle_us = 5000 + u32::from(c) * 20;
                }
            }
            15 => {
                let c = b.u8();
                if c < 128 {
                    self.spoof(c);
                } else {
                    self.add_value(ValueFault::MotorFault(usize::from(c % 4)), 0);
                }
            }
            _ => {}
        }
        self.frames_of_period(net);
        let t = (self.t_us + PHASE_US).saturating_add_signed(jitter) - back_us;
        let mut out = TxFrames::default();
        let r = self.gw.cycle(t, cycle_us, &mut out);
        self.check(s, &r, &out, t, cycle_us);
        self.after_cycle(&r, &out, t);
    }

    /// The oracle: what must hold after the cycle at `t` [us].
    fn check(&mut self, s: &Shared, r: &CycleReport, out: &TxFrames, t: u64, cycle_us: u32) {
        let lim = self.lim.clone();
        check_frames(s, out, r, &lim);
        let dt = if t > self.last_cycle_us {
            (t - self.last_cycle_us) as f64 * 1e-6
        } else {
            self.gw.period_us() as f64 * 1e-6
        };
        let step = lim.max_torque_rate_nmps * dt.clamp(0.0, MAX_RATE_DT_S);
        for (now, last) in r.outputs.torque_nm.iter().zip(self.last_torque.iter()) {
            assert!(
                (now - last).abs() <= step + 1e-6,
                "{last} -> {now} Nm in {dt} s"
            );
        }
        // The state machine fades by at most 20 ms worth of dt per cycle.
        let fade = dt.clamp(0.0, 0.02) / lim.correction_fade_s + 1e-12;
        assert!((r.correction_weight - self.last_weight).abs() <= fade);
        let deadline_bit = if cycle_us > 5000 {
            status::FAULT_DEADLINE
        } else {
            0
        };
        assert_eq!(r.faults & status::FAULT_DEADLINE, deadline_bit);
        assert_ne!(r.state, State::Init, "INIT after the start-up");

        let quiet = self.cycle >= self.quiet_from;
        let (detect, must_detect, quiet_from) = self.findings(t, quiet);
        let event = quiet_from > self.cycle;
        if self.last_state == State::Fault || self.latched != 0 {
            assert_eq!(r.state, State::Fault, "FAULT latches");
            assert_eq!(r.faults & self.latched, self.latched);
        }
        if r.state == State::Fault {
            let bound = (max_abs(&self.last_torque) - step).max(0.0) + 1e-6;
            assert!(
                max_abs(&r.outputs.torque_nm) <= bound,
                "ramp to zero in FAULT: {:?} -> {:?} in {dt} s",
                self.last_torque,
                r.outputs.torque_nm
            );
        }
        if must_detect {
            self.stats.must_detect += 1;
            assert_ne!(r.state, State::Active, "{:#x} not detected", detect);
            if quiet && !self.maybe_latched {
                assert_eq!(
                    r.faults & RX_BITS,
                    detect | self.latched,
                    "FAULTS names the fault"
                );
            } else {
                assert_ne!(
                    r.faults & RX_BITS,
                    0,
                    "a reason in FAULTS: {:?} in cycle {}, FAULTS {:#x}, expected {:#x}",
                    r.state,
                    self.cycle,
                    r.faults,
                    detect
                );
            }
        } else if quiet && !event && !self.maybe_latched {
            self.stats.must_be_active += 1;
            let faults = r.faults & !GUARD_BIT;
            assert_eq!((r.state, faults), (State::Active, deadline_bit), "ACTIVE");
        }
        self.quiet_from = quiet_from;
        self.stats.cycles += 1;
        self.stats.active += u32::from(r.state == State::Active);
        self.stats.last_state = r.state;
    }

    /// What the stored frames and the clock mean for this cycle: the `FAULTS` bits that must
    /// be set, whether the cycle must be out of ACTIVE, and the first cycle after the
    /// recovery windows of every fault so far.
    fn findings(&mut self, t: u64, quiet: bool) -> (u32, bool, u64) {
        let speed = self.veh.speed_mps;
        let yaw_min = self.lim.yaw_check_min_speed_mps;
        let cycle = self.cycle;
        let mut quiet_from = self.quiet_from;
        let (mut detect, mut implausible, mut motor) = (0, false, false);
        let mut recovering = false;
        let wheel_band_until = self.wheel_band_until;
        for k in 0..self.n_tracked {
            let m = self.tracked[k];
            let tr = self.track(m);
            let mut bits = 0;
            if t.saturating_sub(tr.last_good_us) >= tr.stale_us {
                tr.stale = true;
                bits |= status::FAULT_INPUT_STALE;
            }
            bits |= std::mem::take(&mut tr.refused);
            if !tr.needed {
                continue;
            }
            let s = tr.stored;
            // A value out of range is found on a message that is neither stale nor refused
            // in this cycle (`plausibility::check_aged`: range findings per message).
            if s & carried::RANGE != 0 && bits == 0 {
                bits |= status::FAULT_RANGE;
            }
            // The brake counts only while the driver's inputs are trusted: a stale, refused
            // or out-of-range driver-demand message hides it (its message carries nothing
            // but the driver's inputs).
            if s & carried::BRAKE != 0 && bits == 0 {
                bits |= status::FAULT_BRAKE;
            }
            let yaw = s & carried::IMPLAUSIBLE_YAW != 0;
            // A motor-speed offset is certain to be found only with no wheel-speed value
            // fault in its band ([`WHEEL_BAND_CYCLES`]); it stays an event either way.
            let masked = tr.group & sensor_group::MOTORS != 0 && cycle < wheel_band_until;
            implausible |=
                (s & carried::IMPLAUSIBLE != 0 && !masked) || (yaw && speed >= yaw_min + 0.3);
            motor |= s & carried::MOTOR_FAULT != 0;
            let lost = std::mem::take(&mut tr.lost_in_recovery);
            if bits != 0 || lost {
                tr.trusted_from = cycle + tr.window;
            }
            recovering |= tr.trusted_from > cycle;
            let event = s & (carried::IMPLAUSIBLE | carried::MOTOR_FAULT) != 0
                || (yaw && speed >= yaw_min - 0.3)
                || lost;
            if bits != 0 || event {
                tr.quiet_from = cycle + tr.window;
                quiet_from = quiet_from.max(tr.quiet_from);
            }
            detect |= bits;
        }
        if motor {
            // An inverter fault on a valid message latches FAULT in this very cycle; on one
            // whose trust may have been lost it may latch later.
            if quiet && detect == 0 && self.latched == 0 {
                self.latched |= status::FAULT_MOTOR;
                detect |= status::FAULT_MOTOR;
            } else {
                self.maybe_latched = true;
            }
        }
        if self.latched != 0 {
            quiet_from = u64::MAX;
        }
        // A cross-check is made only on inputs that are valid and in range: the run counts
        // the cycles with nothing else wrong and every message surely trusted again.
        self.implausible_run = if implausible && detect == 0 && !recovering {
            self.implausible_run + 1
        } else {
            0
        };
        let debounced = self.implausible_run >= self.lim.plausibility_debounce_cycles;
        let must = detect != 0 || debounced || self.latched != 0;
        if debounced && !quiet {
            detect |= status::FAULT_RANGE;
        }
        (detect, must, quiet_from)
    }

    /// Bookkeeping after a cycle at `t` [us].
    fn after_cycle(&mut self, r: &CycleReport, out: &TxFrames, t: u64) {
        self.last_torque = r.outputs.torque_nm;
        self.last_weight = r.correction_weight;
        self.last_state = r.state;
        self.last_cycle_us = t;
        self.last_out = *out;
        self.cycle += 1;
    }
}

/// Every cycle: the four torque requests and the status, whitelisted and E2E valid, with
/// finite values; each request what the report says (to the DBC's resolution) and within
/// the guard's torque limit; `TVGW_STATUS` saying the report's state and `FAULTS`.
fn check_frames(s: &Shared, out: &TxFrames, r: &CycleReport, lim: &SafetyParams) {
    assert_eq!(out.len, 5, "five frames every cycle");
    let mut v = [0.0f64; 64];
    let mut seen = 0u32;
    for f in out.as_slice() {
        let i = s.net.message_index(f.raw_id(), f.is_extended());
        let (i, m) = i.map(|i| (i, &s.net.messages[i])).expect("a DBC message");
        assert_eq!(m.sender, "TVGW");
        e2e::verify(m, f.data()).expect("E2E valid");
        let v = &mut v[..m.signals.len()];
        m.decode(f.data(), v).expect("decodes");
        assert!(v.iter().all(|x| x.is_finite()));
        for (k, b) in s.torque.iter().enumerate().filter(|(_, b)| b.message == i) {
            let t = r.outputs.torque_nm[k];
            assert!(t.is_finite() && t.abs() <= lim.max_torque_nm, "{t} Nm");
            let sent = b.to_si(v[b.signal]);
            assert!((sent - t).abs() <= 0.05 + 1e-9, "sent {sent} for {t} Nm");
            seen |= 1 << k;
        }
        if s.state.message == i {
            assert_eq!(v[s.state.signal], f64::from(r.state.code()), "STATE");
            assert_eq!(v[s.faults.signal], f64::from(r.faults), "FAULTS");
            seen |= 1 << 4;
        }
    }
    assert_eq!(seen, 0b11111, "every request and the status");
}

/// The property over one input: its first byte picks the controller mode ([`MODES`]), every
/// two or more bytes after it drive one 5 ms period. Panics when the oracle is violated.
pub fn gateway_active(data: &[u8]) -> ActiveStats {
    let s = shared();
    let mut b = Bytes::new(data);
    let mode = usize::from(b.u8()) % MODES.len();
    let mut rig = s.protos[mode].clone();
    while !b.is_empty() && rig.stats.cycles < MAX_CYCLES {
        rig.step(s, &mut b);
    }
    rig.stats
}
