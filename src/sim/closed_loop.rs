//! The closed loop in one process: plant -> sensors -> bus frames -> gateway -> torque frames
//! -> motors, stepped as fast as the CPU allows and deterministic.
//!
//! [`SimVehicle`] is the vehicle side (plant, sensors, driver, [`SensorBus`], and the faults
//! injected between the vehicle and the bus); it only speaks CAN frames, so the same object
//! drives the gateway in this process ([`run`]) or over a bus in real time
//! ([`super::realtime`]). On the other end is [`Gateway`], the very core `tvgw run` runs, fed
//! frames with their time and cycled every 5 ms. Offline there is no wall clock, so
//! `CYCLE_TIME_US` is sent as 0 and the run stays deterministic.

use super::bus::{BusCounters, BusError, BusFrame, SensorBus};
use super::faults::FaultInjector;
use super::plant::{Plant, Truth};
use super::road::FrictionEcu;
use super::scenario::{Course, LaneScore, Scenario};
use super::sensors::{DriverControls, Sensors};
pub use super::summary::Summary;
use super::trace::{GatewayStatus, TraceRow};
use super::PlantParams;
use crate::can::map::SignalMap;
use crate::can::{CanFrame, Network};
use crate::control::Mode;
use crate::gateway::{
    phase_spread_us, phases_complete_a_set, Bus, CoreParams, Gateway, GatewayError, Trigger,
    TriggerMode, TxFrames,
};
use crate::vehicle::{VehicleParams, G};

/// [s] the controller's cycle (paper Table 4: Ts = 5 ms).
pub const CYCLE_S: f64 = 0.005;
/// [s] how often the path-following driver re-plans.
const DRIVER_UPDATE_S: f64 = 0.005;
/// Missed torque frames after which an inverter falls back to zero torque.
pub const TORQUE_TIMEOUT_CYCLES: u32 = 3;

/// What an offline closed loop is built from: the gateway's sections and the plant's.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LoopParams {
    /// `[vehicle]`, `[controller]`, `[safety]`: the gateway's (the vehicle's also the plant's).
    pub core: CoreParams,
    /// `[plant]`: the simulated vehicle only.
    pub plant: PlantParams,
    /// `[gateway] trigger`: what runs the gateway's cycles (`gateway::trigger`).
    pub trigger: TriggerMode,
}

/// A closed loop that could not be built.
#[derive(Debug, thiserror::Error)]
pub enum LoopError {
    /// The vehicle side could not be built.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The gateway refused the network, the map or the parameters.
    #[error(transparent)]
    Gateway(#[from] GatewayError),
}

/// `scenario` driven through the whole loop with the controller in `mode`: the vehicle of
/// `p` on `net` as bound by `map`, the gateway the daemon runs.
pub fn simulate(
    p: &LoopParams,
    scenario: Scenario,
    net: &Network,
    map: &SignalMap,
    mode: Mode,
) -> Result<RunResult, LoopError> {
    let vehicle = SimVehicle::new(&p.core.vehicle, &p.plant, scenario, net, map)?;
    let mut gw = Gateway::new(&p.core, net.clone(), map.clone(), mode)?;
    gw.set_trigger_mode(p.trigger);
    Ok(run(vehicle, &mut gw))
}

/// The simulated vehicle: plant, sensors, driver and the plant side of the bus.
#[derive(Clone, Debug)]
pub struct SimVehicle {
    vehicle: VehicleParams,
    plant: Plant,
    sensors: Sensors,
    bus: SensorBus,
    scenario: Scenario,
    controls: DriverControls,
    lanes: LaneScore,
    steps: u64,
    driver_every: u64,
    /// Faults between the vehicle and the bus, on scenario time, and their frames in flight.
    faults: Option<(FaultInjector, Vec<BusFrame>)>,
    /// [m] distance the C.G. has travelled (where the surface changes).
    travelled_m: f64,
    /// The friction estimator on the bus.
    friction: FrictionEcu,
}

impl SimVehicle {
    /// The vehicle of `vehicle` and `plant` parameters at the start of `scenario`, speaking
    /// `net` as bound by `map`.
    pub fn new(
        vehicle: &VehicleParams,
        plant: &PlantParams,
        scenario: Scenario,
        net: &Network,
        map: &SignalMap,
    ) -> Result<Self, BusError> {
        let mut p = Plant::new(vehicle, plant, scenario.mu, scenario.speed_mps);
        p.set_wheel_mu(&scenario.surface.wheel_mu(0.0, p.wheel_x_m()));
        let driver_every = ((DRIVER_UPDATE_S / p.step_s()).round() as u64).max(1);
        let friction = FrictionEcu::new(scenario.friction_report, p.mu());
        let mut v = Self {
            vehicle: vehicle.clone(),
            plant: p,
            sensors: Sensors::new(&plant.sensors),
            bus: SensorBus::new(net, map, TORQUE_TIMEOUT_CYCLES)?,
            scenario,
            controls: DriverControls::default(),
            lanes: LaneScore::default(),
            steps: 0,
            driver_every,
            faults: None,
            travelled_m: 0.0,
            friction,
        };
        v.update_driver();
        Ok(v)
    }

    /// The same vehicle with `faults` acting between it and the bus, on scenario time (what
    /// `--fault` of `tvgw sim-ecu` injects).
    pub fn with_faults(mut self, faults: FaultInjector) -> Self {
        self.faults = Some((faults, Vec::new()));
        self
    }

    /// The same vehicle with every sensor message's schedule started `delay_s` [s] later
    /// ([`SensorBus::delay_schedule`]).
    pub fn with_sensor_delay(mut self, delay_s: f64) -> Self {
        self.bus.delay_schedule(delay_s);
        self
    }

    /// The same vehicle with its sensor messages' schedules laid out anew: message k (by
    /// identifier) first sends at `delay_s + k * stagger_s` [s], `k * stagger_s` modulo its
    /// cycle time ([`SensorBus::stagger_schedule`], [`SensorBus::delay_schedule`]).
    pub fn with_sensor_phase(mut self, delay_s: f64, stagger_s: f64) -> Self {
        self.bus.stagger_schedule(stagger_s);
        self.bus.delay_schedule(delay_s);
        self
    }

    /// A warning when the sensor set's phases spread over more than half a control period:
    /// a data-triggered gateway then never completes the set and runs every cycle on the
    /// deadline (`gateway::trigger`); `None` when they can complete it.
    pub fn sensor_set_spread_warning(&self) -> Option<String> {
        let (set, period_us) = self.bus.sensor_set_phases();
        let phases: Vec<u64> = set.iter().map(|&(_, t)| t).collect();
        if phases_complete_a_set(&phases, period_us) {
            return None;
        }
        let names: Vec<&str> = set.iter().map(|&(n, _)| n).collect();
        Some(format!(
            "the sensor set's phases ({}) spread over {:.2} ms, more than half the {:.2} ms \
             period: a data-triggered cycle never completes the set and runs on the deadline",
            names.join(", "),
            phase_spread_us(&phases, period_us) as f64 / 1000.0,
            period_us as f64 / 1000.0
        ))
    }

    /// The fault injector and its counters, when faults were given.
    pub fn faults(&self) -> Option<&FaultInjector> {
        self.faults.as_ref().map(|(f, _)| f)
    }

    /// [s] simulated time.
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.plant.step_s()
    }

    /// [us] simulated time, as the gateway counts it.
    pub fn time_us(&self) -> u64 {
        (self.time_s() * 1e6).round() as u64
    }

    /// [s] the plant's integration step.
    pub fn step_s(&self) -> f64 {
        self.plant.step_s()
    }

    /// The plant's true state.
    pub fn truth(&self) -> &Truth {
        self.plant.truth()
    }

    /// What the driver does now.
    pub fn controls(&self) -> &DriverControls {
        &self.controls
    }

    /// The scenario being driven.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The cones so far.
    pub fn lanes(&self) -> &LaneScore {
        &self.lanes
    }

    /// The bus counters.
    pub fn bus_counters(&self) -> BusCounters {
        self.bus.counters()
    }

    /// [Nm] the torque commands the motors follow now.
    pub fn torque_commands(&self) -> [f64; 4] {
        self.bus.torque_commands(self.time_s())
    }

    /// The sensor frames due now, each with its bus, appended to `out`, after the faults
    /// (dropped, altered and added frames).
    pub fn emit(&mut self, out: &mut Vec<BusFrame>) {
        let t = self.time_s();
        match self.faults.take() {
            None => self.poll_sensors(t, out),
            Some((mut injector, mut sent)) => {
                sent.clear();
                self.poll_sensors(t, &mut sent);
                let net = self.bus.network();
                out.extend(
                    sent.iter()
                        .filter_map(|bf| injector.filter(t, bf, net).map(|f| (bf.0, f))),
                );
                injector.extra(t, net, out);
                self.faults = Some((injector, sent));
            }
        }
    }

    /// The sensor frames due at `t` [s], appended to `out`.
    fn poll_sensors(&mut self, t: f64, out: &mut Vec<BusFrame>) {
        let need = self.bus.due(t);
        if need != 0 {
            let mu = self.friction.update(t, self.plant.mu());
            let r = self
                .sensors
                .read_some(self.plant.truth(), &self.controls, mu, need);
            self.bus.poll(t, &r, out);
        }
    }

    /// The trace row of now, with what the gateway last said; without a reference yaw rate
    /// from it, Eq 18 on the plant's truth.
    pub fn trace_row(&self, said: &GatewayStatus) -> TraceRow {
        let v = &self.vehicle;
        let truth = *self.truth();
        let steer = self.controls.steer_wheel_rad;
        let r_ref = if said.yaw_rate_ref_radps.is_finite() {
            said.yaw_rate_ref_radps
        } else {
            reference_yaw_rate(v, truth.u_mps, steer / v.steering_ratio, self.scenario.mu)
        };
        TraceRow {
            t_s: self.time_s(),
            truth,
            yaw_rate_ref_radps: r_ref,
            yaw_moment_req_nm: said.yaw_moment_req_nm,
            rho2_max_est: said.rho2_max_est,
            state: said.state,
            faults: said.faults,
            steer_wheel_rad: steer,
            torque_request_nm: self.torque_commands(),
        }
    }

    /// A frame for the motors, received now on `bus`; returns whether an inverter accepted it.
    pub fn on_frame(&mut self, bus: Bus, frame: &CanFrame) -> bool {
        self.bus.on_frame(self.time_s(), bus, frame)
    }

    fn update_driver(&mut self) {
        let t = self.time_s();
        let dt = self.driver_every as f64 * self.plant.step_s();
        self.controls = self.scenario.driver.update(t, self.plant.truth(), dt);
        self.controls.driver_torque_nm = self.scenario.pedal.update(t, self.plant.truth(), dt);
    }

    /// Advance one plant step: the motors follow their commands, the driver steers.
    pub fn advance(&mut self) {
        let cmd = self.bus.torque_commands(self.time_s());
        self.plant.step(&cmd, self.controls.steer_wheel_rad);
        self.steps += 1;
        self.travelled_m += self.plant.truth().u_mps * self.plant.step_s();
        let mu = self
            .scenario
            .surface
            .wheel_mu(self.travelled_m, self.plant.wheel_x_m());
        self.plant.set_wheel_mu(&mu);
        if let Some(course) = &self.scenario.course {
            self.lanes.check(course, &self.vehicle, self.plant.truth());
        }
        if self.steps % self.driver_every == 0 {
            self.update_driver();
        }
    }
}

/// Eq 18 with the plant's truth: r* = delta u / (L + K u^2) limited to mu g / u, with the
/// understeer gradient K of the vehicle parameters (k_us = K g).
pub fn reference_yaw_rate(v: &VehicleParams, u_mps: f64, delta_rad: f64, mu: f64) -> f64 {
    let u = u_mps.max(0.1);
    let k = v.understeer_gradient_rad_per_mps2();
    let r = delta_rad * u / (v.wheelbase_m + k * u * u);
    let lim = mu * G / u;
    r.clamp(-lim, lim)
}

/// A finished run.
#[derive(Clone, Debug)]
pub struct RunResult {
    /// One row per control cycle.
    pub rows: Vec<TraceRow>,
    /// Its figures.
    pub summary: Summary,
    /// The bus counters of the vehicle side.
    pub bus: BusCounters,
    /// The cones, when the scenario has a course.
    pub course: Option<Course>,
    /// Gateway cycles run, and of them those the completed sensor set triggered.
    pub cycles: (u64, u64),
    /// [us] the longest time between two gateway cycles.
    pub max_cycle_gap_us: u64,
    /// Deadline cycles the data trigger could not run: the sensor set spread over more than
    /// half a period (`Counters::set_spread_wide`).
    pub set_spread_wide: u64,
}

/// Drive `vehicle` with `gw` for the scenario's duration, on the gateway's trigger mode
/// ([`Gateway::set_trigger_mode`]); log every 5 ms.
///
/// Data-triggered, a cycle falls due at a plant step (the frame that completes the sensor
/// set) or between two: the fallback deadline 1.25 periods after a data cycle, the end of the
/// shortest gap. One due between two steps runs at its own time, as the daemon runs it (no
/// frame arrives in between: the sensors send at plant steps), and its frames reach the motors
/// at the next step, as the real-time vehicle takes them; rounded up to the step, the fallback
/// would let a gap reach 7 ms where the daemon's is at most 6.25 ms.
pub fn run(vehicle: SimVehicle, gw: &mut Gateway) -> RunResult {
    run_with(vehicle, gw, |_| {})
}

/// [`run`], calling `after_cycle` with the gateway after each of its cycles (for what a test
/// wants to see of it, e.g. the estimate).
pub fn run_with(
    mut vehicle: SimVehicle,
    gw: &mut Gateway,
    mut after_cycle: impl FnMut(&Gateway),
) -> RunResult {
    let h = vehicle.step_s();
    let per_cycle = ((CYCLE_S / h).round() as u64).max(1);
    let steps = (vehicle.scenario.duration_s / h).round() as u64;
    let mut rows = Vec::with_capacity((steps / per_cycle + 2) as usize);
    let mut rx: Vec<BusFrame> = Vec::with_capacity(32);
    let mut tx = TxFrames::default();
    let data = gw.trigger_mode() == TriggerMode::Data;
    let mut last = None;
    // The frames of a cycle run between two plant steps, for the next step.
    let mut between: Vec<BusFrame> = Vec::with_capacity(8);
    let (mut last_cycle_us, mut max_cycle_gap_us) = (None::<u64>, 0);
    let mut gap = |t_us: u64| {
        if let Some(t0) = last_cycle_us.replace(t_us) {
            max_cycle_gap_us = max_cycle_gap_us.max(t_us - t0);
        }
    };
    for n in 0..=steps {
        let t_us = vehicle.time_us();
        for (bus, f) in between.drain(..) {
            vehicle.on_frame(bus, &f);
        }
        rx.clear();
        vehicle.emit(&mut rx);
        for (bus, f) in &rx {
            gw.on_frame(t_us, *bus, f);
        }
        // On the deadline: every 5 ms. Data-triggered: at the plant step the sensor set
        // completes (or the deadline that bounds it); the trace keeps its 5 ms rows.
        let trigger = match data {
            false => (n % per_cycle == 0).then_some(Trigger::Deadline),
            true => gw.due(t_us),
        };
        if let Some(trigger) = trigger {
            let report = gw.cycle_by(trigger, t_us, 0, &mut tx);
            gap(t_us);
            after_cycle(gw);
            for (bus, f) in tx.iter() {
                vehicle.on_frame(bus, f);
            }
            last = Some(report);
        }
        if let (0, Some(r)) = (n % per_cycle, &last) {
            rows.push(vehicle.trace_row(&GatewayStatus::of(r)));
        }
        if n < steps {
            let next_us = ((vehicle.time_s() + h) * 1e6).round() as u64;
            let wake_us = if data { gw.wake_us(t_us) } else { next_us };
            if (t_us + 1..next_us).contains(&wake_us) {
                if let Some(trigger) = gw.due(wake_us) {
                    let report = gw.cycle_by(trigger, wake_us, 0, &mut tx);
                    gap(wake_us);
                    after_cycle(gw);
                    between.extend(tx.iter().map(|(bus, f)| (bus, *f)));
                    last = Some(report);
                }
            }
            vehicle.advance();
        }
    }
    let lanes = vehicle.scenario.course.as_ref().map(|_| *vehicle.lanes());
    RunResult {
        summary: Summary::of(&rows, lanes),
        rows,
        bus: vehicle.bus_counters(),
        course: vehicle.scenario.course.clone(),
        cycles: (gw.counters().cycles, gw.counters().data_triggered),
        max_cycle_gap_us,
        set_spread_wide: gw.counters().set_spread_wide,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_is_eq_18_limited_by_friction() {
        let v = VehicleParams::default();
        let k = v.understeer_gradient_rad_per_mps2();
        let r = reference_yaw_rate(&v, 20.0, 0.01, 0.9);
        assert!((r - 0.01 * 20.0 / (v.wheelbase_m + k * 400.0)).abs() < 1e-12);
        assert!((reference_yaw_rate(&v, 20.0, -0.2, 0.9) + 0.9 * G / 20.0).abs() < 1e-12);
    }
}
