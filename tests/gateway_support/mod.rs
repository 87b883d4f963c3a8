//! A deterministic test rig around `gateway::Gateway`: a scripted vehicle state encoded into
//! the DBC's input frames at their cycle times (with COUNTER and CRC), an optional fault
//! injector between the "ECU" and the gateway, a control cycle every 5 ms, and checks of
//! every frame the gateway sends.
#![allow(dead_code)]

use tvgw::can::e2e::Scheme;
use tvgw::can::map::{Input, SignalMap};
use tvgw::can::{CanFrame, Network};
use tvgw::config::Config;
use tvgw::control::Mode;
use tvgw::gateway::{Bus, CycleReport, Gateway, TxFrames};
use tvgw::safety::State;
use tvgw::sim::faults::{FaultInjector, FaultSpec};

/// The vehicle's true state, in DBC units where the DBC has them.
#[derive(Clone, Copy, Debug)]
pub struct Truth {
    /// [m/s] vehicle speed.
    pub speed_mps: f64,
    /// [rad/s] yaw rate.
    pub yaw_radps: f64,
    /// [deg] steering-wheel angle.
    pub steer_deg: f64,
    /// [Nm] driver's total request.
    pub driver_nm: f64,
    pub brake: bool,
    /// [Nm] motor torque reports.
    pub motor_nm: [f64; 4],
    pub mu: Option<f64>,
}

impl Default for Truth {
    /// A steady left turn at 20 m/s, r = 0.2 rad/s, a_y = u r = 4 m/s2, 400 Nm demand.
    fn default() -> Self {
        Truth {
            speed_mps: 20.0,
            yaw_radps: 0.2,
            steer_deg: 40.0,
            driver_nm: 400.0,
            brake: false,
            motor_nm: [100.0; 4],
            mu: Some(0.9),
        }
    }
}

/// One control cycle as the rig saw it.
#[derive(Clone, Debug)]
pub struct Cycle {
    /// [s] cycle time.
    pub t_s: f64,
    pub report: CycleReport,
    /// [Nm] torque requests decoded from the frames sent.
    pub torque_nm: [f64; 4],
    /// STATE and FAULTS decoded from TVGW_STATUS.
    pub state_code: u8,
    pub faults: u32,
    pub frames: TxFrames,
}

/// Frame tampering between the rig's "ECUs" and the gateway, beyond `sim::faults`: works on any
/// network and E2E scheme (the rig knows each message's scheme from the map).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Tamper {
    /// From `from_s` on, every frame of the message has one payload bit flipped after its
    /// protection (a corrupt frame its checksum must catch).
    Corrupt { message: usize, from_s: f64 },
    /// From `from_s` on, the message's counter stops advancing (a frozen sender).
    Freeze { message: usize, from_s: f64 },
    /// From `from_s` on, the message's counter advances by 3 per frame (lost frames, or a
    /// sender out of step).
    Jump { message: usize, from_s: f64 },
    /// From `from_s` on, the input's sensor reports itself invalid (its qualifier signals hold
    /// a value the map does not list as valid).
    Disown { input: Input, from_s: f64 },
}

pub struct Rig {
    pub net: Network,
    pub map: SignalMap,
    pub gw: Gateway,
    pub cfg: Config,
    pub truth: Truth,
    pub injector: FaultInjector,
    counters: Vec<u8>,
    /// [us] the rig's clock.
    pub t_us: u64,
    pub cycles: Vec<Cycle>,
    tx_counters: Vec<Option<u8>>,
    extra: Vec<(Bus, CanFrame)>,
    pub tamper: Vec<Tamper>,
    /// [us] a window in which no control cycle runs (the frames still arrive): the next
    /// cycle after it comes late.
    pub no_cycles: Option<(u64, u64)>,
}

pub const CYCLE_US: u64 = 5_000;
/// [us] phase of the control cycle within its 5 ms (frames arrive on whole milliseconds).
pub const CYCLE_PHASE_US: u64 = 2_500;
pub const WHEEL_RADIUS_M: f64 = 0.35;
const TRACK_M: f64 = 1.6;

impl Rig {
    pub fn new(faults: &[&str]) -> Rig {
        Self::with_config(Config::embedded(), faults)
    }

    pub fn with_config(cfg: Config, faults: &[&str]) -> Rig {
        let net = Network::embedded();
        let map = SignalMap::embedded(&net).expect("embedded map");
        Self::with_network(cfg, net, map, faults)
    }

    /// A rig on another network: its map says where every logical value goes, and each
    /// message's E2E scheme.
    pub fn with_network(cfg: Config, net: Network, map: SignalMap, faults: &[&str]) -> Rig {
        let gw = Gateway::new(&cfg.core(), net.clone(), map.clone(), Mode::Mpc).expect("gateway");
        let specs: Vec<FaultSpec> = faults.iter().map(|s| s.parse().expect("fault")).collect();
        let injector = FaultInjector::new(&specs, &net).expect("faults");
        Rig {
            counters: vec![0; net.messages.len()],
            tx_counters: vec![None; net.messages.len()],
            net,
            map,
            gw,
            cfg,
            truth: Truth::default(),
            injector,
            t_us: 0,
            cycles: Vec::new(),
            extra: Vec::new(),
            tamper: Vec::new(),
            no_cycles: None,
        }
    }

    /// The true value of a logical input, SI.
    fn logical(&self, i: Input) -> f64 {
        let t = &self.truth;
        let half = t.yaw_radps * TRACK_M / 2.0;
        let side = |right: bool| (t.speed_mps + if right { half } else { -half }) / WHEEL_RADIUS_M;
        let flag = |b: bool| f64::from(u8::from(b));
        use Input::*;
        match i {
            WheelSpeedFl | WheelSpeedRl | MotorSpeedFl | MotorSpeedRl => side(false),
            WheelSpeedFr | WheelSpeedRr | MotorSpeedFr | MotorSpeedRr => side(true),
            SteerWheelAngle => t.steer_deg.to_radians(),
            SteerWheelRate | LongAccel => 0.0,
            YawRate => t.yaw_radps,
            LatAccel => t.speed_mps * t.yaw_radps,
            DriverTorque => t.driver_nm,
            BrakePressed => flag(t.brake),
            MotorTorqueFl => t.motor_nm[0],
            MotorTorqueFr => t.motor_nm[1],
            MotorTorqueRl => t.motor_nm[2],
            MotorTorqueRr => t.motor_nm[3],
            MotorFaultFl | MotorFaultFr | MotorFaultRl | MotorFaultRr => 0.0,
            FrictionCoeff => t.mu.unwrap_or(0.0),
            FrictionValid => flag(t.mu.is_some()),
        }
    }

    /// The signal values of an input message for the current truth, in DBC units: every
    /// input the map binds to it, and its qualifiers saying "valid" (unless disowned).
    fn values(&self, m: usize) -> Vec<f64> {
        let msg = &self.net.messages[m];
        let mut v = vec![0.0; msg.signals.len()];
        let t = self.now_s();
        // Values and healthy qualifiers first, then the disowned sensors' qualifiers (two
        // inputs may share one qualifier signal).
        let mut disowned = Vec::new();
        for &i in Input::ALL {
            let Some(b) = self.map.input(i).filter(|b| b.message == m) else {
                continue;
            };
            v[b.signal] = b.from_si(self.logical(i));
            if let Some(q) = self.map.qualifier(i) {
                for (s, valid) in q.valid_values(msg) {
                    v[s] = valid;
                }
                let off = self.tamper.iter().any(
                    |x| matches!(*x, Tamper::Disown { input, from_s } if input == i && t >= from_s),
                );
                if off {
                    disowned.extend(q.invalid_values(msg));
                }
            }
        }
        for (s, invalid) in disowned {
            v[s] = invalid;
        }
        v
    }

    /// The scheme of message `m`.
    pub fn scheme(&self, m: usize) -> Scheme {
        *self
            .map
            .e2e(m)
            .expect("every message the map uses has a scheme")
    }

    /// The next frame of input message `m`, protected by its scheme, tampered as asked.
    pub fn frame(&mut self, m: usize) -> CanFrame {
        let values = self.values(m);
        let scheme = self.scheme(m);
        let t = self.now_s();
        let active = |x: &Tamper| match *x {
            Tamper::Corrupt { message, from_s }
            | Tamper::Freeze { message, from_s }
            | Tamper::Jump { message, from_s } => message == m && t >= from_s,
            Tamper::Disown { .. } => false,
        };
        let tamper: Vec<Tamper> = self.tamper.iter().copied().filter(active).collect();
        let msg = &self.net.messages[m];
        let mut data = [0u8; 8];
        msg.encode(&values, &mut data).expect("encode");
        scheme
            .protect(msg, self.counters[m], &mut data)
            .expect("protect");
        let mut next = scheme.next_counter(self.counters[m]);
        for x in tamper {
            match x {
                Tamper::Corrupt { .. } => data[2] ^= 0x10,
                Tamper::Freeze { .. } => next = self.counters[m],
                Tamper::Jump { .. } => {
                    next = scheme.next_counter(scheme.next_counter(next));
                }
                Tamper::Disown { .. } => {}
            }
        }
        self.counters[m] = next;
        CanFrame::new(msg.id, msg.extended, &data[..msg.len]).expect("frame")
    }

    pub fn now_s(&self) -> f64 {
        self.t_us as f64 * 1e-6
    }

    /// Input messages: those not sent by tvgw that the map reads (it gives their scheme).
    fn inputs(&self) -> Vec<usize> {
        (0..self.net.messages.len())
            .filter(|&m| self.net.messages[m].sender != "TVGW" && self.map.e2e(m).is_some())
            .collect()
    }

    /// Run to `t_end_s` in 0.5 ms steps: input frames on their cycle times (through the
    /// injector), extra frames, a control cycle every 5 ms. Checks every cycle's frames.
    pub fn run_until(&mut self, t_end_s: f64) {
        let inputs = self.inputs();
        let end_us = (t_end_s * 1e6).round() as u64;
        while self.t_us < end_us {
            self.t_us += 500;
            let t = self.now_s();
            for &m in &inputs {
                let period_us = u64::from(self.net.messages[m].cycle_time_ms.unwrap_or(10)) * 1000;
                if self.t_us % period_us == 0 {
                    let f = self.frame(m);
                    let bus = self.net.messages[m].bus;
                    if let Some(f) = self.injector.filter(t, &(bus, f), &self.net) {
                        self.gw.on_frame(self.t_us, bus, &f);
                    }
                }
            }
            self.extra.clear();
            self.injector.extra(t, &self.net, &mut self.extra);
            for (bus, f) in std::mem::take(&mut self.extra) {
                self.gw.on_frame(self.t_us, bus, &f);
            }
            let paused = self
                .no_cycles
                .is_some_and(|(from, to)| (from..to).contains(&self.t_us));
            if self.t_us % CYCLE_US == CYCLE_PHASE_US && !paused {
                let mut out = TxFrames::default();
                let report = self.gw.cycle(self.t_us, 800, &mut out);
                let c = self.check_frames(t, report, out);
                self.cycles.push(c);
            }
        }
    }

    /// Every frame sent: whitelisted message, valid CRC, counter +1, finite values.
    fn check_frames(&mut self, t_s: f64, report: CycleReport, frames: TxFrames) -> Cycle {
        assert_eq!(
            frames.len, 5,
            "four torque requests and the status every cycle"
        );
        let mut torque = [f64::NAN; 4];
        let mut state_code = 255;
        let mut faults = u32::MAX;
        for f in frames.as_slice() {
            let m = self
                .net
                .message_index(f.raw_id(), f.is_extended())
                .expect("known id");
            let msg = &self.net.messages[m];
            assert_eq!(msg.sender, "TVGW", "{} is not ours", msg.name);
            assert_eq!(f.data().len(), msg.len);
            let scheme = *self.map.e2e(m).expect("scheme");
            let c = scheme
                .verify(msg, f.data())
                .expect("valid CRC")
                .expect("a counter");
            if let Some(prev) = self.tx_counters[m] {
                assert_eq!(c, scheme.next_counter(prev), "{} counter", msg.name);
            }
            self.tx_counters[m] = Some(c);
            let mut v = vec![0.0; msg.signals.len()];
            msg.decode(f.data(), &mut v).expect("decode");
            assert!(
                v.iter().all(|x| x.is_finite()),
                "{} carries a non-finite value",
                msg.name
            );
            let get = |n: &str| v[msg.signal_index(n).expect("signal")];
            match msg.name.as_str() {
                "MOTOR_TORQUE_REQ_FL" => torque[0] = get("TORQUE_REQUEST"),
                "MOTOR_TORQUE_REQ_FR" => torque[1] = get("TORQUE_REQUEST"),
                "MOTOR_TORQUE_REQ_RL" => torque[2] = get("TORQUE_REQUEST"),
                "MOTOR_TORQUE_REQ_RR" => torque[3] = get("TORQUE_REQUEST"),
                "TVGW_STATUS" => {
                    state_code = get("STATE") as u8;
                    faults = get("FAULTS") as u32;
                }
                other => panic!("unexpected frame {other}"),
            }
        }
        assert!(torque.iter().all(|x| x.is_finite()));
        assert_eq!(state_code, report.state.code());
        assert_eq!(faults, report.faults);
        Cycle {
            t_s,
            report,
            torque_nm: torque,
            state_code,
            faults,
            frames,
        }
    }

    /// The guard's limits hold on every cycle sent (decoded values, 0.1 Nm resolution).
    pub fn assert_limits(&self) {
        let lim = &self.cfg.safety;
        let q = 0.1 + 1e-6;
        let mut prev: Option<&Cycle> = None;
        for c in &self.cycles {
            for t in c.torque_nm {
                assert!(t.abs() <= lim.max_torque_nm + q, "t {} torque {t}", c.t_s);
            }
            // Within the limit at the speed the gateway saw, or (in a rate-limited
            // transition onto a tighter limit) not growing.
            let lr = (c.torque_nm[0] + c.torque_nm[2]) - (c.torque_nm[1] + c.torque_nm[3]);
            let w = c.report.inputs.wheel_speed_radps;
            let speed = w.iter().sum::<f64>() / 4.0 * WHEEL_RADIUS_M;
            let limit = lim.lr_diff_limit_nm(if speed.is_finite() { speed } else { 0.0 });
            let prev_lr = prev.map_or(0.0, |p| {
                ((p.torque_nm[0] + p.torque_nm[2]) - (p.torque_nm[1] + p.torque_nm[3])).abs()
            });
            assert!(
                lr.abs() <= limit.max(prev_lr) + 4.0 * q,
                "t {} L-R {lr} limit {limit} prev {prev_lr}",
                c.t_s
            );
            if let Some(p) = prev {
                let dt = c.t_s - p.t_s;
                for w in 0..4 {
                    let d = (c.torque_nm[w] - p.torque_nm[w]).abs();
                    assert!(
                        d <= lim.max_torque_rate_nmps * dt + 2.0 * q,
                        "t {} wheel {w} step {d}",
                        c.t_s
                    );
                }
            }
            prev = Some(c);
        }
    }

    /// Cycles (counted from the first cycle at or after `t_s`) until the state is `state`;
    /// `None` if never.
    pub fn cycles_until(&self, t_s: f64, state: State) -> Option<usize> {
        self.cycles
            .iter()
            .filter(|c| c.t_s >= t_s)
            .position(|c| c.report.state == state)
            .map(|n| n + 1)
    }

    /// Cycles from `t_s` until a FAULTS bit is set.
    pub fn cycles_until_fault_bit(&self, t_s: f64, bit: u32) -> Option<usize> {
        self.cycles
            .iter()
            .filter(|c| c.t_s >= t_s)
            .position(|c| c.faults & bit != 0)
            .map(|n| n + 1)
    }

    pub fn last(&self) -> &Cycle {
        self.cycles.last().expect("a cycle")
    }
}
