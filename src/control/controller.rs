//! The controller: estimate, high level (Eq 17-18), low level (Eq 8 or Eq 19), output stage.
//! One `step` per control cycle; no allocation, no I/O, no clock (the cycle time comes in
//! with the inputs).

use nalgebra::{Vector3, Vector4};

use super::allocation::{nonpredictive_df, Weights};
use super::block_solver::BlockTridiagonal;
use super::coupled::{CoupledMpc, CycleData};
use super::envelope::{linear_sideslip, Envelope, Imu, Motion};
use super::estimator::{Estimate, Estimator};
use super::model::Geometry;
use super::mpc;
use super::offsets::{Learning, SensorOffsets};
use super::output::{MotorLimits, OutputStage, SlipLimit};
use super::params::ControllerParams;
use super::prediction::{predict, Prediction, Targets};
use super::reference::{bound_friction, desired_yaw_rate, friction_lead, yaw_moment_demand};
use super::{Inputs, Mode, Outputs};
use crate::vehicle::VehicleParams;

/// Counters of what the controller had to do besides its job.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ControllerStatus {
    /// Cycles run.
    pub cycles: u64,
    /// Cycles whose inputs had a non-finite value (the driver's even split was sent).
    pub nonfinite_inputs: u64,
    /// Cycles where an intermediate (estimate, dF, torque) was non-finite or the low-level
    /// system was not positive definite: reset to the driver's even split.
    pub nonfinite_resets: u64,
    /// Cycles where a motor limit (torque, power, rate, fault) moved a request.
    pub limited_cycles: u64,
    /// Cycles where the limits made the driver's torque sum unreachable.
    pub sum_unmet_cycles: u64,
    /// Cycles below the minimum control speed (no yaw control).
    pub low_speed_cycles: u64,
}

/// The yaw-stability controller of one vehicle.
#[derive(Clone, Debug)]
pub struct Controller {
    mode: Mode,
    geom: Geometry,
    params: ControllerParams,
    weights: Weights,
    estimator: Estimator,
    output: OutputStage,
    /// The previous cycle's applied dF_1 (dF_0 of Eq 19).
    df_prev: Vector4<f64>,
    prediction: Prediction,
    system: BlockTridiagonal<4>,
    /// The coupled MPC's workspace (boxed once at construction: it is large).
    coupled: Box<CoupledMpc>,
    /// The stability envelope on r_d (beyond the paper).
    envelope: Envelope,
    /// The IMU's learnt offsets (beyond the paper).
    offsets: SensorOffsets,
    /// [s] motor time constant (the coupled MPC's free prediction).
    motor_tau_s: f64,
    status: ControllerStatus,
    initialised: bool,
}

fn inputs_finite(i: &Inputs) -> bool {
    i.dt_s.is_finite()
        && i.wheel_speed_radps.iter().all(|x| x.is_finite())
        && i.steer_wheel_rad.is_finite()
        && i.yaw_rate_radps.is_finite()
        && i.ax_mps2.is_finite()
        && i.ay_mps2.is_finite()
        && i.motor_torque_nm.iter().all(|x| x.is_finite())
        && i.driver_torque_nm.is_finite()
}

fn finite4(v: &[f64; 4]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Controller {
    /// A controller for `vehicle` with `params` (both validated by the caller: their
    /// `validate`) in `mode`.
    ///
    /// `mpc-coupled` runs with `params.coupled_yaw_gain` as its P (Eq 17).
    pub fn new(vehicle: &VehicleParams, params: &ControllerParams, mode: Mode) -> Controller {
        let geom = Geometry::new(vehicle);
        let mut params = params.clone();
        if mode == Mode::MpcCoupled {
            params.yaw_gain = params.coupled_yaw_gain;
        }
        let params = &params;
        Controller {
            mode,
            geom,
            params: params.clone(),
            weights: Weights::new(params.error_weight, params.effort_weight),
            estimator: Estimator::new(geom, params),
            output: OutputStage::new(MotorLimits::new(vehicle), mode != Mode::Off),
            df_prev: Vector4::zeros(),
            prediction: Prediction::default(),
            system: BlockTridiagonal::default(),
            coupled: Box::default(),
            envelope: Envelope::default(),
            offsets: SensorOffsets::default(),
            motor_tau_s: vehicle.motor_time_constant_s,
            status: ControllerStatus::default(),
            initialised: false,
        }
    }

    /// The low-level controller in use.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The latest state estimate.
    pub fn estimate(&self) -> &Estimate {
        self.estimator.estimate()
    }

    /// Counters since construction.
    pub fn status(&self) -> ControllerStatus {
        self.status
    }

    /// The last Eq 19 system and its solution (MPC mode), for verification against an
    /// independent solve.
    pub fn mpc_system(&self) -> &BlockTridiagonal<4> {
        &self.system
    }

    /// The last MPC prediction (MPC mode): predicted E_k, F_k, WF_k, rho^2_k, r_k.
    pub fn prediction(&self) -> &Prediction {
        &self.prediction
    }

    /// The coupled MPC's last problem, free prediction and plan (mpc-coupled mode).
    pub fn coupled_mpc(&self) -> &CoupledMpc {
        &self.coupled
    }

    /// The stability envelope and what it did in the last cycle.
    pub fn envelope(&self) -> &Envelope {
        &self.envelope
    }

    /// The IMU's offsets learnt so far.
    pub fn sensor_offsets(&self) -> &SensorOffsets {
        &self.offsets
    }

    /// The parameters in use.
    pub fn params(&self) -> &ControllerParams {
        &self.params
    }

    /// Back to the driver's even split: the estimator restarts and the next cycle's request
    /// is the even split (rate limits still apply from the last request sent).
    pub fn reset(&mut self) {
        self.estimator.reset();
        self.envelope.reset();
        self.offsets = SensorOffsets::default();
        self.reset_low_level();
    }

    /// The low level and the output's accumulator of [`Controller::reset`].
    fn reset_low_level(&mut self) {
        self.df_prev = Vector4::zeros();
        self.coupled.clear_plan();
        if self.initialised {
            let sum: f64 = self.output.command().iter().sum();
            self.output.set_accumulator([sum / 4.0; 4]);
        }
    }

    /// [`Controller::reset`] after the gateway dropped the control (DEGRADED, its correction
    /// faded out) and takes it up again: the envelope keeps its kinematic sideslip and the
    /// sensors' learnt offsets. It was integrated from the IMU up to the last cycle the
    /// controller ran; a restart from zero in the middle of a slide reads the car inside its
    /// margin where it is far past it (docs/stability.md, "Across a dropout"). The friction
    /// the car has shown (a lower bound from the IMU, decaying) is kept with it, and so are
    /// the IMU's learnt offsets (the sensor's, not the drive's).
    pub fn reset_after_dropout(&mut self) {
        self.estimator.reset_keeping_friction();
        self.reset_low_level();
    }

    /// A cycle the gateway does not step the controller (the control dropped: DEGRADED),
    /// with the IMU still trusted: the envelope carries its kinematic sideslip on from the
    /// IMU ([`Envelope::coast`]), so that [`Controller::reset_after_dropout`] keeps a
    /// sideslip that followed the car through the gap, not the one it had when the control
    /// dropped (docs/stability.md, "Across a dropout"). Allocation-free.
    pub fn track_dropout(&mut self, inputs: &Inputs) {
        let dt = self.cycle_dt(inputs);
        let inputs = &self.offsets.correct(inputs);
        let imu = Imu {
            r_radps: inputs.yaw_rate_radps,
            ay_mps2: inputs.ay_mps2,
            ax_mps2: inputs.ax_mps2,
        };
        if ![imu.r_radps, imu.ay_mps2, imu.ax_mps2]
            .iter()
            .all(|x| x.is_finite())
        {
            self.envelope.reset();
            return;
        }
        let g = self.geom;
        let rear = g.cornering_stiffness_npr[2] + g.cornering_stiffness_npr[3];
        let lin = |u: f64| linear_sideslip(g.mass_kg, g.lf_m, g.lr_m, rear, imu.ay_mps2, u);
        self.envelope.coast(&self.params, &imu, lin, dt);
    }

    /// A cycle the gateway does not step the controller and cannot trust the IMU: the
    /// envelope's kinematic sideslip has lost the car and starts again from zero.
    pub fn forget_envelope(&mut self) {
        self.envelope.reset();
    }

    /// [s] the cycle's time step: the measured one, kept within 0.1-4 sample times (a clock
    /// that stalled or jumped), the sample time when it is not a positive number.
    fn cycle_dt(&self, inputs: &Inputs) -> f64 {
        let ts = self.params.sample_time_s;
        if inputs.dt_s.is_finite() && inputs.dt_s > 0.0 {
            inputs.dt_s.clamp(0.1 * ts, 4.0 * ts)
        } else {
            ts
        }
    }

    /// One control cycle.
    pub fn step(&mut self, inputs: &Inputs) -> Outputs {
        self.status.cycles += 1;
        let dt = self.cycle_dt(inputs);
        let driver = if inputs.driver_torque_nm.is_finite() {
            inputs.driver_torque_nm
        } else {
            0.0
        };
        let even = [driver / 4.0; 4];
        let omega = inputs
            .wheel_speed_radps
            .map(|w| if w.is_finite() { w } else { 0.0 });
        if !self.initialised {
            // The first request starts from the driver's even split (no jump from zero is
            // implied: the rate limit acts from the split).
            self.output.set_command(even);
            self.initialised = true;
        }
        if !inputs_finite(inputs) {
            self.status.nonfinite_inputs += 1;
            self.restart();
            return self.finish(&even, driver, &omega, inputs, dt, 0.0, 0.0, 0.0);
        }
        // The IMU's offsets, learnt where the truth is known, taken off before anything reads
        // the yaw rate or the lateral acceleration (docs/stability.md, "Sensor offsets").
        if self.params.sensor_offset_learning {
            self.offsets.update(&self.geom, inputs, dt);
        }
        let inputs = &self.offsets.correct(inputs);
        let est = *self.estimator.update(inputs, dt);
        if !self.estimator.is_finite() {
            self.status.nonfinite_resets += 1;
            self.restart();
            return self.finish(&even, driver, &omega, inputs, dt, 0.0, 0.0, 0.0);
        }

        let (targets, gz_ref, cg, quiet) = self.high_level(&est, inputs, dt, driver);
        let r_d = targets.yaw_rate_ref;

        let low_speed = est.u_mps.abs() < self.params.min_control_speed_mps;
        if low_speed {
            self.status.low_speed_cycles += 1;
        }
        let df = match self.mode {
            Mode::Off => None,
            _ if low_speed || quiet => None,
            _ => Some(self.low_level(&est, &targets, &cg, gz_ref)),
        };
        let target = self.target_torque(df, even);
        if self.mode != Mode::Off && self.params.slip_control {
            let limit = SlipLimit {
                slip: self.params.slip_limit,
                gain_nm: self.params.slip_torque_gain_nm,
                onset_share: self.params.slip_onset_share,
                release_nmps: self.params.slip_release_nmps,
            };
            self.output
                .limit_slip(&limit, &est.wheel_slip, &inputs.motor_torque_nm, dt);
        }
        self.finish(
            &target,
            driver,
            &omega,
            inputs,
            dt,
            r_d,
            gz_ref,
            est.rho2_max,
        )
    }

    /// High level: Eq 18 (r_d) inside the stability envelope (beyond the paper), Eq 17 (Gz*,
    /// corrected sign), Fx* from the driver, Fy* held; with the C.G. forces of the estimate.
    /// Last, whether the cycle is quiet: the driver goes straight and the yaw-rate error is
    /// within what the gyro's unlearnt offset could make, so no yaw control acts (the
    /// driver's even split) and the car runs straight for the offsets to be learnt.
    fn high_level(
        &mut self,
        est: &Estimate,
        inputs: &Inputs,
        dt: f64,
        driver: f64,
    ) -> (Targets, f64, Vector3<f64>, bool) {
        let g = self.geom;
        // Eq 18's bound with the friction in use, led by what the car shows while its
        // sideslip keeps to the linear car's: a friction value on the bus below the road's
        // then does not hold the reference below the steering's (`reference::friction_lead`).
        // Off by default (`friction_lead`). The lead leans on the friction shown
        // (`friction_observer`) and on the envelope to hold a slide: without either, Eq 18
        // takes the friction in use as it is.
        let p = &self.params;
        let mu_ref = if p.friction_lead && p.envelope && p.friction_observer {
            let last = self.envelope.report();
            let lead = friction_lead(
                p.envelope_mu_margin,
                last.beta_rad - last.beta_lin_rad,
                p.envelope_beta_margin_rad,
            );
            bound_friction(est.mu, est.mu_shown, lead)
        } else {
            est.mu
        };
        let r_d = desired_yaw_rate(
            est.delta_rad,
            est.u_mps,
            g.wheelbase_m,
            g.understeer_rad_per_mps2,
            mu_ref,
        );
        // While the gyro's offset is not yet learnt and the driver goes straight, the error
        // an offset could make is not acted on: tracking it would turn the car and hide the
        // offset from the straight-running check (`offsets`).
        let band = if self.params.sensor_offset_learning {
            self.offsets.deadband_radps(r_d)
        } else {
            0.0
        };
        let error = r_d - est.yaw_rate_radps;
        let quiet = band > 0.0 && error.abs() <= band && self.offsets.learning_pending();
        let r_d = r_d - error.clamp(-band, band);
        let r_d = if self.mode == Mode::Off {
            r_d
        } else {
            let motion = self.motion(est, inputs, mu_ref);
            self.envelope.limit(&self.params, r_d, &motion, dt)
        };
        let gz_ref = yaw_moment_demand(self.params.yaw_gain, r_d, est.yaw_rate_radps);
        let cg = g.cg_forces(est.delta_rad, &est.fx_n, &est.fy_n);
        let targets = Targets {
            fx: driver / g.wheel_radius_m,
            fy: cg.y,
            yaw_rate_ref: r_d,
        };
        (targets, gz_ref, cg, quiet)
    }

    /// What the stability envelope reads from the sensors and the estimate; `mu_ref` the
    /// friction of Eq 18's bound this cycle.
    fn motion(&self, est: &Estimate, inputs: &Inputs, mu_ref: f64) -> Motion {
        let g = self.geom;
        // Past its sideslip margin the car is at its tires' limit: the friction it shows
        // then is the road's, and no margin above it is allowed.
        let margin = if self
            .envelope
            .past_margin(self.params.envelope_beta_margin_rad)
        {
            0.0
        } else {
            self.params.envelope_mu_margin
        };
        // At most the friction of Eq 18's bound: the one in use, or the friction shown with
        // its lead while the car does not slide (a bus value below the road's does not cap it
        // then).
        let mu_reach = mu_ref.min(est.mu_shown + margin);
        // The sensors as they are: the estimator's bias also takes up its tire model's error,
        // and the envelope must not lean on that model (biases of a healthy IMU stay inside
        // `envelope_bias_rate_radps`).
        let ay = inputs.ay_mps2;
        Motion {
            u_mps: est.u_mps,
            r_radps: est.yaw_rate_radps,
            ay_mps2: ay,
            du_dt_mps2: inputs.ax_mps2 + est.v_mps * est.yaw_rate_radps,
            delta_rad: est.delta_rad,
            beta_est_rad: est.beta_rad,
            beta_lin_rad: linear_sideslip(
                g.mass_kg,
                g.lf_m,
                g.lr_m,
                g.cornering_stiffness_npr[2] + g.cornering_stiffness_npr[3],
                ay,
                est.u_mps.abs().max(1.0),
            ),
            reach_radps: self.params.envelope_moment_share
                * mu_reach
                * g.weight_n()
                * g.half_track_m
                / self.params.yaw_gain.max(1.0),
            mu_reach,
            // What the envelope's bias band (what is left of an offset once it is learnt)
            // does not already cover.
            rate_offset_unknown_radps: if self.params.sensor_offset_learning {
                (self.offsets.unknown_rate_radps(est.u_mps) - self.params.envelope_bias_rate_radps)
                    .max(0.0)
            } else {
                0.0
            },
            lat_offset_unknown_mps2: if self.params.sensor_offset_learning {
                self.offsets.unknown_lat_accel_mps2()
            } else {
                0.0
            },
            offsets_learning: self.offsets.learning() != Learning::Held,
            // The hand-over (`offset_handover`, on by default): with it off the envelope
            // is told of no change and keeps its own offset as it learnt it.
            offsets_straight: self.params.offset_handover
                && self.offsets.learning() == Learning::Straight,
            offset_change_radps: if self.params.offset_handover {
                self.offsets.rate_offset_change_radps(est.u_mps)
            } else {
                0.0
            },
        }
    }

    /// The estimator and the low level start afresh (the command is kept).
    fn restart(&mut self) {
        self.estimator.reset();
        self.envelope.reset();
        self.df_prev = Vector4::zeros();
        self.coupled.clear_plan();
    }

    /// The low level's dF_1 (Eq 8, Eq 19 or the coupled MPC) for this cycle's estimate and
    /// targets; `None` when its system is not positive definite.
    fn low_level(
        &mut self,
        est: &Estimate,
        targets: &Targets,
        cg: &Vector3<f64>,
        gz_ref: f64,
    ) -> Option<Vector4<f64>> {
        let g = self.geom;
        match self.mode {
            Mode::Nonpredictive => {
                let af = g.af(est.delta_rad);
                let e = Vector3::new(targets.fx - cg.x, 0.0, gz_ref - cg.z);
                let mut wf = Vector4::zeros();
                for i in 0..4 {
                    wf[i] = super::allocation::penalty_weight(
                        self.params.penalty_gain,
                        self.params.penalty_exponent,
                        est.rho2[i],
                    );
                }
                let f = Vector4::from(est.fx_n);
                nonpredictive_df(&af, &self.weights, &wf, &e, &f)
            }
            Mode::Mpc => {
                let af = g.af(est.delta_rad);
                predict(&g, &self.params, est, targets, &mut self.prediction);
                mpc::solve_df1(
                    &mut self.system,
                    &af,
                    &self.weights,
                    self.params.smoothness_weight,
                    &self.prediction,
                    &self.df_prev,
                )
            }
            Mode::MpcCoupled => {
                let r = g.wheel_radius_m;
                let acc = self.output.accumulator();
                let fx_command = [acc[0] / r, acc[1] / r, acc[2] / r, acc[3] / r];
                let cy = CycleData {
                    geom: &g,
                    params: &self.params,
                    weights: &self.weights,
                    est,
                    targets,
                    fx_command: &fx_command,
                    motor_tau_s: self.motor_tau_s,
                    df0: &self.df_prev,
                };
                self.coupled.solve(&cy)
            }
            // No low level without yaw control.
            Mode::Off => None,
        }
    }

    /// [Nm] the torque the output stage aims at: the accumulated command moved by
    /// `df` (Eq 9), or the even split when there is no yaw control this cycle (`None`) or
    /// the low level failed.
    fn target_torque(&mut self, df: Option<Option<Vector4<f64>>>, even: [f64; 4]) -> [f64; 4] {
        match df {
            // No yaw control this cycle: the driver's even split.
            None => {
                self.df_prev = Vector4::zeros();
                self.coupled.clear_plan();
                even
            }
            Some(Some(df)) if df.iter().all(|x| x.is_finite()) => {
                self.df_prev = df;
                let c = self.output.accumulator();
                let r = self.geom.wheel_radius_m;
                let t = [
                    c[0] + r * df[0],
                    c[1] + r * df[1],
                    c[2] + r * df[2],
                    c[3] + r * df[3],
                ];
                if finite4(&t) {
                    t
                } else {
                    self.status.nonfinite_resets += 1;
                    self.df_prev = Vector4::zeros();
                    even
                }
            }
            // Not SPD or non-finite: count, back to the even split.
            Some(_) => {
                self.status.nonfinite_resets += 1;
                self.df_prev = Vector4::zeros();
                self.coupled.clear_plan();
                even
            }
        }
    }

    /// The output stage and the outputs.
    #[allow(clippy::too_many_arguments)]
    fn finish(
        &mut self,
        target: &[f64; 4],
        driver: f64,
        omega: &[f64; 4],
        inputs: &Inputs,
        dt: f64,
        r_d: f64,
        gz_ref: f64,
        rho2_max: f64,
    ) -> Outputs {
        let (mut torque, report) =
            self.output
                .apply(target, driver, omega, &inputs.motor_fault, dt);
        if !finite4(&torque) {
            // Cannot happen with finite arguments; never send it if it does.
            self.status.nonfinite_resets += 1;
            torque = [driver / 4.0; 4];
            self.output.set_command(torque);
        }
        self.status.limited_cycles += u64::from(report.limited);
        self.status.sum_unmet_cycles += u64::from(report.sum_unmet);
        let clean = |x: f64| if x.is_finite() { x } else { 0.0 };
        Outputs {
            torque_nm: torque,
            yaw_rate_ref_radps: clean(r_d),
            yaw_moment_req_nm: clean(gz_ref),
            rho2_max_est: clean(rho2_max),
        }
    }
}
