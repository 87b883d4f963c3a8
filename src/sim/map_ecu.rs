//! A bare ECU for the offline loop: decodes the input frames through the signal map into the
//! controller's [`Inputs`], runs a control law, encodes the four torque requests (COUNTER and
//! CHECKSUM included). It checks CRCs but none of the gateway's rules (freshness, plausibility,
//! state machine, output guard): it is for studying the plant and the control law alone;
//! `tvgw simulate` runs the gateway's own per-cycle core.

use super::closed_loop::{Ecu, EcuReport, CYCLE_S};
use crate::can::map::{Input, Output, SignalMap};
use crate::can::{e2e, CanFrame, Network};
use crate::control::{Controller, Inputs, Outputs};

/// A control law: one cycle from inputs to outputs.
pub trait ControlLaw {
    /// One control cycle.
    fn step(&mut self, inputs: &Inputs) -> Outputs;
}

impl ControlLaw for Controller {
    fn step(&mut self, inputs: &Inputs) -> Outputs {
        Controller::step(self, inputs)
    }
}

/// No control: the driver's torque request split evenly over the four wheels.
#[derive(Clone, Copy, Debug, Default)]
pub struct EvenSplit;

impl ControlLaw for EvenSplit {
    fn step(&mut self, inputs: &Inputs) -> Outputs {
        Outputs {
            torque_nm: [inputs.driver_torque_nm / 4.0; 4],
            yaw_rate_ref_radps: f64::NAN,
            yaw_moment_req_nm: 0.0,
            rho2_max_est: f64::NAN,
        }
    }
}

fn set_input(x: &mut Inputs, mu: &mut (f64, bool), i: Input, v: f64) {
    match i {
        Input::WheelSpeedFl => x.wheel_speed_radps[0] = v,
        Input::WheelSpeedFr => x.wheel_speed_radps[1] = v,
        Input::WheelSpeedRl => x.wheel_speed_radps[2] = v,
        Input::WheelSpeedRr => x.wheel_speed_radps[3] = v,
        Input::SteerWheelAngle => x.steer_wheel_rad = v,
        Input::SteerWheelRate => x.steer_wheel_rate_radps = v,
        Input::YawRate => x.yaw_rate_radps = v,
        Input::LatAccel => x.ay_mps2 = v,
        Input::LongAccel => x.ax_mps2 = v,
        Input::DriverTorque => x.driver_torque_nm = v,
        Input::BrakePressed => x.brake_pressed = v != 0.0,
        Input::MotorTorqueFl => x.motor_torque_nm[0] = v,
        Input::MotorTorqueFr => x.motor_torque_nm[1] = v,
        Input::MotorTorqueRl => x.motor_torque_nm[2] = v,
        Input::MotorTorqueRr => x.motor_torque_nm[3] = v,
        Input::MotorSpeedFl => x.motor_speed_radps[0] = v,
        Input::MotorSpeedFr => x.motor_speed_radps[1] = v,
        Input::MotorSpeedRl => x.motor_speed_radps[2] = v,
        Input::MotorSpeedRr => x.motor_speed_radps[3] = v,
        Input::MotorFaultFl => x.motor_fault[0] = v != 0.0,
        Input::MotorFaultFr => x.motor_fault[1] = v != 0.0,
        Input::MotorFaultRl => x.motor_fault[2] = v != 0.0,
        Input::MotorFaultRr => x.motor_fault[3] = v != 0.0,
        Input::FrictionCoeff => mu.0 = v,
        Input::FrictionValid => mu.1 = v != 0.0,
    }
}

const TORQUE_OUTPUTS: [Output; 4] = [
    Output::TorqueRequestFl,
    Output::TorqueRequestFr,
    Output::TorqueRequestRl,
    Output::TorqueRequestRr,
];

/// See the module documentation.
#[derive(Clone, Debug)]
pub struct MapEcu<L> {
    net: Network,
    map: SignalMap,
    law: L,
    /// For each message index: (signal, input, scale) of the inputs it carries.
    by_message: Vec<Vec<(usize, Input, f64)>>,
    values: Vec<f64>,
    inputs: Inputs,
    mu: (f64, bool),
    last_cycle_s: Option<f64>,
    counters: [u8; 4],
    /// Frames dropped for a bad CRC or length.
    pub rejected: u64,
}

impl<L: ControlLaw> MapEcu<L> {
    /// An ECU speaking `net` as bound by `map`, running `law`.
    pub fn new(net: &Network, map: &SignalMap, law: L) -> Self {
        let mut by_message = vec![Vec::new(); net.messages.len()];
        for &i in Input::ALL {
            if let Some(b) = map.input(i) {
                by_message[b.message].push((b.signal, i, b.scale));
            }
        }
        let most = net
            .messages
            .iter()
            .map(|m| m.signals.len())
            .max()
            .unwrap_or(0);
        Self {
            net: net.clone(),
            map: map.clone(),
            law,
            by_message,
            values: vec![0.0; most],
            inputs: Inputs::default(),
            mu: (f64::NAN, false),
            last_cycle_s: None,
            counters: [0; 4],
            rejected: 0,
        }
    }

    /// The control law.
    pub fn law(&self) -> &L {
        &self.law
    }
}

impl<L: ControlLaw> Ecu for MapEcu<L> {
    fn on_frame(&mut self, _now_s: f64, frame: &CanFrame) {
        let Some(mi) = self.net.message_index(frame.raw_id(), frame.is_extended()) else {
            return;
        };
        let msg = &self.net.messages[mi];
        if e2e::verify(msg, frame.data()).is_err() {
            self.rejected += 1;
            return;
        }
        let n = msg.signals.len();
        if msg.decode(frame.data(), &mut self.values[..n]).is_err() {
            self.rejected += 1;
            return;
        }
        for &(sig, input, scale) in &self.by_message[mi] {
            let v = self.values[sig] * scale;
            if v.is_finite() {
                set_input(&mut self.inputs, &mut self.mu, input, v);
            }
        }
    }

    fn cycle(&mut self, now_s: f64, out: &mut Vec<CanFrame>) -> EcuReport {
        self.inputs.dt_s = self.last_cycle_s.map_or(CYCLE_S, |t| now_s - t);
        self.last_cycle_s = Some(now_s);
        self.inputs.mu = (self.mu.1 && self.mu.0.is_finite()).then_some(self.mu.0);
        let o = self.law.step(&self.inputs);
        for (k, output) in TORQUE_OUTPUTS.into_iter().enumerate() {
            let b = self.map.output(output);
            let msg = &self.net.messages[b.message];
            let n = msg.signals.len();
            let values = &mut self.values[..n];
            values.fill(f64::NAN);
            values[b.signal] = b.from_si(o.torque_nm[k]);
            let mut data = [0u8; 8];
            if msg.encode(values, &mut data).is_err()
                || e2e::protect(msg, self.counters[k], &mut data).is_err()
            {
                continue;
            }
            self.counters[k] = e2e::counter_next(self.counters[k]);
            if let Some(f) = CanFrame::new(msg.id, msg.extended, &data[..msg.len]) {
                out.push(f);
            }
        }
        EcuReport {
            yaw_rate_ref_radps: o.yaw_rate_ref_radps,
            yaw_moment_req_nm: o.yaw_moment_req_nm,
            rho2_max_est: o.rho2_max_est,
            state: crate::can::status::STATE_ACTIVE,
            faults: 0,
        }
    }
}
