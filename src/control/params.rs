//! Controller parameters: the paper's Table 4 plus what the estimator and the output stage
//! need. One `[controller]` TOML section; every field has a documented default.

use serde::{Deserialize, Serialize};

use super::Mode;
use crate::vehicle::{require_non_negative, require_positive, ParamError};

/// Largest prediction horizon N the fixed-size MPC storage holds (Eq 10 sums k = 1..N).
pub const MAX_HORIZON: usize = 32;

/// Controller parameters (SI units; yaw rate in rad/s everywhere).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerParams {
    /// [s] control period Ts. Table 4: 5 ms. The MPC's prediction step is the same Ts.
    pub sample_time_s: f64,
    /// [Nm/(rad/s)] proportional gain P of the yaw moment demand Gz* = P (r_d - r) (Eq 17,
    /// with the sign that corrects the error). Table 4: 15000.
    pub yaw_gain: f64,
    /// [-] diagonal of WE, the weight of the C.G. force/moment error E = (Fx, Fy, Gz)
    /// (Eq 1, Eq 10). Table 4: diag(0, 0, 1).
    pub error_weight: [f64; 3],
    /// [-] scalar of Wdf = wdf I, the weight of the control effort dF (Eq 1, Eq 10).
    /// Table 4: 80. Must be > 0: Af' WE Af has rank 1 with WE = diag(0,0,1), so Eq 8 needs it.
    pub effort_weight: f64,
    /// [-] gamma of the tire-capacity penalty w = gamma (rho^2)^n (Eq 7). Table 4: 0.006.
    pub penalty_gain: f64,
    /// [-] exponent n of the tire-capacity penalty (Eq 7). Table 4: 6.
    pub penalty_exponent: u32,
    /// [-] scalar of Ws = ws I, the weight of the change dF_k - dF_(k-1) (Eq 10). Table 4: 80.
    pub smoothness_weight: f64,
    /// [-] MPC horizon N (Eq 10, Eq 19), 1..=32. Table 4: 10.
    pub horizon: usize,
    /// [-] friction coefficient used when the bus has no valid `FRICTION_COEFF`. Default 0.3,
    /// deliberately low: the estimator raises mu to what the car shows (`friction_observer`),
    /// so a low value only stops the controller asking for more yaw than the road has given,
    /// while a high one (a dry-road 0.9 on a wet road) lets it ask for a yaw rate the road
    /// cannot give and spin the car (tests/controller_friction.rs).
    pub default_mu: f64,
    /// [-] mu_x / mu: longitudinal capacity Fxmax = mu_x Fz of Eq 5. Default 1 (a circle).
    pub mu_x_scale: f64,
    /// [-] mu_y / mu: lateral capacity Fymax = mu_y Fz of Eq 5. Default 1.
    pub mu_y_scale: f64,
    /// [m/s] below this estimated speed the yaw controller hands back to the driver's even
    /// split (slip angles and Eq 13-14 divide by u). Default 3 m/s.
    pub min_control_speed_mps: f64,
    /// [m/s2] standard deviation of the longitudinal accelerometer noise (speed filter
    /// process noise). Default 0.3.
    pub speed_accel_noise_mps2: f64,
    /// [m/s] standard deviation of a wheel-speed-derived speed (speed filter measurement
    /// noise, grown with the spread of the four wheels). Default 0.05.
    pub speed_wheel_noise_mps: f64,
    /// [m/s2] standard deviation of the lateral accelerometer noise (lateral velocity
    /// observer process noise). Default 0.3.
    pub lateral_accel_noise_mps2: f64,
    /// [m/s2] standard deviation of the linear bicycle model's lateral acceleration at low
    /// lateral acceleration (observer measurement noise); it grows as |ay| approaches mu g,
    /// where the linear tire no longer holds. Default 0.5.
    pub lateral_model_noise_mps2: f64,
    /// [m/s2/sqrt(s)] random-walk intensity of the accelerometer biases the estimator tracks
    /// (bias variance grows by its square per second). Default 0.02.
    pub accel_bias_walk: f64,
    /// [-] `mpc-coupled` only: how much of the effect of the earlier moves dF_1..dF_(k-1)
    /// the predictions include, 0..=1 (1: all of it; 0: none, the paper's Eq 19).
    pub coupling: f64,
    /// [Nm/(rad/s)] `mpc-coupled` only: the yaw gain P of Eq 17 in that mode (in place of
    /// `yaw_gain`). Table 4's P = 15000 makes the reference moment model
    /// Iz dr/dt = P (r_d - r) slower than the passive car (Iz / P = 0.31 s); the faithful
    /// modes degrade at higher P (they do not predict their own moves), the coupled one
    /// improves: 80000 (Iz / P = 58 ms) passed the lane change at the highest entry speeds of
    /// the tuning study with a step-steer t90 of half the passive car's (150000 tracks closer
    /// but loses stability above 55-85 km/h; 40000 rises no faster than the passive car).
    pub coupled_yaw_gain: f64,
    /// [-] `mpc-coupled` only: gamma of the tire-capacity penalty w = gamma (rho^2)^n.
    /// Scale: the penalty's pull on a wheel is w (F + c), set against the error drive
    /// Af' WE E (about 0.8 E per wheel, E of a few kNm at the limit), not against Wdf alone;
    /// with F about 1 kN it acts once w is of order 1 (gamma 1 with n = 12: w of 0.07 at
    /// rho 0.8, 1 at rho 1). Default 1, from the tuning study (docs/tuning.md): against the
    /// inactive 0.006 it raised the mu 0.5 lane-change limit from 45 to 50 km/h and the speed
    /// up to which the car stays under 5 deg of sideslip from 70 to 115 km/h (mu 0.75) and
    /// from 55 to 65 km/h (mu 0.5). Stronger penalties (gamma 5 and up) take the stabilising
    /// moment away when all four tires saturate and spin the car at mu 0.5.
    pub coupled_penalty_gain: f64,
    /// [-] `mpc-coupled` only: exponent n of the tire-capacity penalty (see above).
    pub coupled_penalty_exponent: u32,
    /// [-] `mpc-coupled` only: scalar of Ws on the first move against the previous one,
    /// (dF_1 - dF_0)' Ws (dF_1 - dF_0) (the coupled mode has no in-horizon Ws: its
    /// predictions carry the effect of later moves). Default 0: 80 raised the RMS yaw-rate
    /// error of the 110 km/h limit lane change from 2.6 to 3.9 deg/s.
    pub coupled_smoothness_weight: f64,
    /// `mpc-coupled` only: the free prediction lets the tire forces approach the torque
    /// command with the motors' first-order lag (`vehicle.motor_time_constant_s`).
    pub coupled_motor_lag: bool,
    /// [Hz] cut-off of the low-pass filter on wheel and yaw accelerations (numerical
    /// derivatives of noisy speeds) used by the force estimate. Default 15 Hz.
    pub derivative_cutoff_hz: f64,
    /// Beyond the paper: the friction in use is never below what the measured acceleration
    /// has shown (see `control::estimator`). Without it, a friction value that reads low, or
    /// a missing one at `default_mu`, caps the reference yaw rate below what the car already
    /// does, and the controller fights the driver (on mu 0.5 at 50 km/h with 0.3 reported:
    /// peak sideslip 29.5 deg, against 0.9 with it). Default on.
    pub friction_observer: bool,
    /// [1/s] how fast the friction the car has shown is forgotten. Default 0.2 per second.
    pub friction_shown_decay_per_s: f64,
    /// Beyond the paper: a wheel-slip limiter in the output stage (yaw-control modes only).
    /// Where the allocation asks a lightly loaded wheel for more than its tire can take, the
    /// wheel spins up. The limiter cuts that wheel's torque and moves it to the others.
    /// Default on.
    pub slip_control: bool,
    /// [-] longitudinal slip beyond which the limiter cuts a wheel's torque. Default 0.08
    /// (it was 0.2, past the tire's peak slip, when it was introduced: it stops a wheel
    /// running away, on mu 0.5 at the lane-change limit a wheel reached 1.27 without it,
    /// 0.31 with it; 0.08 keeps two wheels slipping opposite ways inside the wheel-speed
    /// cross-check).
    pub slip_limit: f64,
    /// [Nm] the cut per unit of slip beyond `slip_limit`, from the wheel's reported torque.
    /// Default 10000 (at 0.13 slip, 500 Nm below what the wheel is given).
    pub slip_torque_gain_nm: f64,
    /// [-] traction (`control::output`): while the driver's sum is out of reach, a wheel that
    /// begins to slip is held below this share of the torque it had then. Default 0.8.
    pub slip_onset_share: f64,
    /// [Nm/s] how fast that hold rises while the wheel does not slip (gone past the motor's
    /// limit). Default 300: on the split-friction launch 1000 gave 13.1 m/s after 4 s, 300
    /// 14.4 (the passive car 15.9, turned 14 deg off its heading).
    pub slip_release_nmps: f64,
    /// Beyond the paper: the stability envelope on the yaw-rate reference (yaw-control modes;
    /// `control::envelope`, docs/stability.md): r_d is held inside the band
    /// |beta' + c1 beta| <= c1 beta_max of the phase plane, measured from the sensors, so that
    /// no friction value lets the controller push the car into a slide. Default on; off in
    /// `--preset paper`.
    pub envelope: bool,
    /// [rad/s] c2 of the envelope: the sideslip rate it allows at the linear car's steady
    /// sideslip (a turn-in, a lane change; the passive car's step steer reaches 3-4 deg/s).
    /// Scaled by the friction the car has shown plus `envelope_mu_margin` (0.3..1.0), which
    /// at a turn-in from straight ahead is its floor: 12 deg/s gives 3.6 deg/s there, the
    /// passive car's rate (6 deg/s held the ISO 7401 step to 0.40 s against its 0.23 s).
    pub envelope_beta_rate_radps: f64,
    /// [rad] how much more sideslip than the linear car's steady sideslip at the same
    /// lateral acceleration the envelope lets the car build (dbeta): at the margin the
    /// allowed sideslip rate is zero.
    pub envelope_beta_margin_rad: f64,
    /// [1/s] c1 of the envelope: past the margin, the sideslip rate demanded back per radian
    /// of excess.
    pub envelope_beta_gain_per_s: f64,
    /// [s] washout of the envelope's kinematic sideslip (the integral of a_y / u - r): how
    /// long a slide the sensors show is remembered, and what bounds the drift of their
    /// biases (1 deg/s of yaw-rate bias: 1 deg of sideslip per second of washout).
    pub envelope_washout_s: f64,
    /// [rad/s] the sideslip rate what is left of sensor biases could show once the
    /// straight-ahead offset is learnt: the kinematic sideslip washes out only inside it.
    /// Slides slower than this are washed out as biases (0.5 deg/s let the friction drop's
    /// slow outward slide be pulled onto the estimator's sideslip, 1 deg short of the truth).
    pub envelope_bias_rate_radps: f64,
    /// [-] the envelope keeps r_d within reach of r: |P (r_d - r)| at most this share of the
    /// yaw moment the four tires give by their longitudinal forces alone, mu m g w / 2 (with
    /// the friction in use), so that a large error does not ask the motors for torque no
    /// tire can transmit (the wheels spin, the wheel-speed cross-check trips).
    pub envelope_moment_share: f64,
    /// [-] the friction of that reach is the one in use, but never more than the friction
    /// the car has shown plus this margin: a bus value that reads high cannot widen it.
    /// While the sideslip is past the envelope's margin the car is at its limit and the
    /// margin is not added (docs/stability.md, "No margin at the limit").
    pub envelope_mu_margin: f64,
    /// While the car slides outward past the linear car's sideslip, the envelope asks for no
    /// more yaw than the car has.
    pub envelope_no_push_while_sliding: bool,
    /// [rad/s] "slides" for that clamp: the sideslip rate outward beyond this, less what an
    /// IMU offset not yet learnt could hide of a slide (`control::offsets`), and never less
    /// than `envelope_bias_rate_radps`. A linear car's sideslip lags its lateral
    /// acceleration, and on a car whose tires or load differ from the model's it runs past
    /// the model's linear sideslip: at 0.25 deg/s the clamp held r_d in a third of the ISO
    /// 7401 sweep's cycles there and raised its resonance; at 1.25 deg/s and more the sine
    /// with dwell on mu 0.3 with 0.9 on the bus slides (docs/stability.md, "The no-push
    /// clamp's slide test").
    pub envelope_slide_rate_radps: f64,
    /// Beyond the paper, off by default: Eq 18's bound takes the friction the car has shown
    /// plus `envelope_mu_margin` where that is more than the friction in use, while the
    /// envelope's sideslip keeps to the linear car's, and the envelope's reach is capped by
    /// that friction (`reference::bound_friction`; docs/stability.md, "Eq 18's friction led
    /// by what the car shows"). It passes the ISO 7401 step with a bus value that reads low
    /// and costs tire saturation in the sine with dwell on mu 0.3 with the true value.
    pub friction_lead: bool,
    /// Beyond the paper: when `control::offsets` takes an IMU offset off the measurements,
    /// what of it the envelope had learnt itself is handed over (not taken off twice) and the
    /// drift it made of the kinematic sideslip is pulled out while the car runs straight
    /// (docs/stability.md, "Sensor offsets", "Handed over"). It passes the ISO 7401 step with
    /// the IMU's biases of opposite sense.
    pub offset_handover: bool,
    /// Learn the gyro's and the lateral accelerometer's offsets while the car runs straight
    /// (and the gyro's at a standstill), take them off the measurements, and do not act on
    /// a yaw-rate error an unlearnt offset could make while going straight
    /// (`control::offsets`, docs/stability.md, "Sensor offsets").
    pub sensor_offset_learning: bool,
}

impl Default for ControllerParams {
    fn default() -> Self {
        Self {
            sample_time_s: 0.005,
            yaw_gain: 15_000.0,
            error_weight: [0.0, 0.0, 1.0],
            effort_weight: 80.0,
            penalty_gain: 0.006,
            penalty_exponent: 6,
            smoothness_weight: 80.0,
            horizon: 10,
            default_mu: 0.3,
            mu_x_scale: 1.0,
            mu_y_scale: 1.0,
            min_control_speed_mps: 3.0,
            speed_accel_noise_mps2: 0.3,
            speed_wheel_noise_mps: 0.05,
            lateral_accel_noise_mps2: 0.3,
            lateral_model_noise_mps2: 0.5,
            accel_bias_walk: 0.02,
            derivative_cutoff_hz: 15.0,
            friction_observer: true,
            friction_shown_decay_per_s: 0.2,
            slip_control: true,
            slip_limit: 0.08,
            slip_torque_gain_nm: 10_000.0,
            slip_onset_share: 0.8,
            slip_release_nmps: 300.0,
            envelope: true,
            envelope_beta_rate_radps: 12f64.to_radians(),
            envelope_beta_margin_rad: 1f64.to_radians(),
            envelope_beta_gain_per_s: 2.0,
            envelope_washout_s: 6.0,
            envelope_bias_rate_radps: 0.25f64.to_radians(),
            envelope_moment_share: 1.0,
            envelope_mu_margin: 0.2,
            envelope_no_push_while_sliding: true,
            envelope_slide_rate_radps: 0.9f64.to_radians(),
            friction_lead: false,
            offset_handover: true,
            sensor_offset_learning: true,
            coupling: 1.0,
            coupled_yaw_gain: 80_000.0,
            coupled_penalty_gain: 0.006,
            coupled_penalty_exponent: 12,
            coupled_smoothness_weight: 0.0,
            coupled_motor_lag: true,
        }
    }
}

/// A named set of the controller's tuning (`--preset` of `tvgw run` and `tvgw simulate`):
/// which low-level mode runs and the weights it uses. The estimator and limit fields are not
/// part of a preset.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Preset {
    /// The paper exactly: `mpc` (Eq 19) with Table 4's P 15000, WE diag(0,0,1), Wdf 80,
    /// gamma 0.006, n 6, Ws 80, N 10 (also in the `mpc-coupled` fields, for comparison).
    Paper,
    /// The defaults chosen by the tuning study (docs/tuning.md): `mpc-coupled` with its
    /// tuned weights; the faithful modes keep Table 4.
    #[default]
    Tuned,
}

impl Preset {
    /// The low-level mode of the preset.
    pub fn mode(self) -> Mode {
        match self {
            Preset::Paper => Mode::Mpc,
            Preset::Tuned => Mode::default(),
        }
    }

    /// The preset's tuning fields written into `p` (sample time, P, WE, Wdf, the penalties,
    /// Ws, N and the `coupled_*` weights); everything else in `p` is kept.
    pub fn apply(self, p: &mut ControllerParams) {
        let src = match self {
            Preset::Paper => ControllerParams::paper(),
            Preset::Tuned => ControllerParams::default(),
        };
        p.sample_time_s = src.sample_time_s;
        p.yaw_gain = src.yaw_gain;
        p.error_weight = src.error_weight;
        p.effort_weight = src.effort_weight;
        p.penalty_gain = src.penalty_gain;
        p.penalty_exponent = src.penalty_exponent;
        p.smoothness_weight = src.smoothness_weight;
        p.horizon = src.horizon;
        p.coupling = src.coupling;
        p.coupled_yaw_gain = src.coupled_yaw_gain;
        p.coupled_penalty_gain = src.coupled_penalty_gain;
        p.coupled_penalty_exponent = src.coupled_penalty_exponent;
        p.coupled_smoothness_weight = src.coupled_smoothness_weight;
        p.coupled_motor_lag = src.coupled_motor_lag;
        p.envelope = src.envelope;
        p.envelope_beta_rate_radps = src.envelope_beta_rate_radps;
        p.envelope_beta_margin_rad = src.envelope_beta_margin_rad;
        p.envelope_beta_gain_per_s = src.envelope_beta_gain_per_s;
        p.envelope_washout_s = src.envelope_washout_s;
        p.envelope_bias_rate_radps = src.envelope_bias_rate_radps;
        p.envelope_moment_share = src.envelope_moment_share;
        p.envelope_mu_margin = src.envelope_mu_margin;
        p.envelope_no_push_while_sliding = src.envelope_no_push_while_sliding;
        p.envelope_slide_rate_radps = src.envelope_slide_rate_radps;
    }
}

impl ControllerParams {
    /// The paper's Table 4 exactly (Ts 5 ms, P 15000, WE diag(0, 0, 1), Wdf 80, gamma 0.006,
    /// n 6, Ws 80, N 10), with the same P, penalty and Ws in the `mpc-coupled` fields; the
    /// estimator settings are the defaults (the paper has none).
    pub fn paper() -> Self {
        Self {
            sample_time_s: 0.005,
            yaw_gain: 15_000.0,
            error_weight: [0.0, 0.0, 1.0],
            effort_weight: 80.0,
            penalty_gain: 0.006,
            penalty_exponent: 6,
            smoothness_weight: 80.0,
            horizon: 10,
            coupled_yaw_gain: 15_000.0,
            coupled_penalty_gain: 0.006,
            coupled_penalty_exponent: 6,
            coupled_smoothness_weight: 80.0,
            envelope: false,
            ..Self::default()
        }
    }
}

impl ControllerParams {
    /// Validate every field; the error names the first bad one as `controller.<field>`.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.validate_weights()?;
        self.validate_estimator_and_limits()
    }

    /// The sample time, Table 4's weights and their `coupled_*` counterparts, N.
    fn validate_weights(&self) -> Result<(), ParamError> {
        require_positive("controller.sample_time_s", self.sample_time_s)?;
        require_non_negative("controller.yaw_gain", self.yaw_gain)?;
        for (i, w) in self.error_weight.iter().enumerate() {
            require_non_negative(&format!("controller.error_weight[{i}]"), *w)?;
        }
        require_positive("controller.effort_weight", self.effort_weight)?;
        require_non_negative("controller.penalty_gain", self.penalty_gain)?;
        if self.penalty_exponent > 32 {
            return Err(ParamError {
                field: "controller.penalty_exponent".into(),
                value: f64::from(self.penalty_exponent),
                reason: "must be an integer from 0 to 32",
            });
        }
        require_non_negative("controller.smoothness_weight", self.smoothness_weight)?;
        if !(0.0..=1.0).contains(&self.coupling) {
            return Err(ParamError {
                field: "controller.coupling".into(),
                value: self.coupling,
                reason: "must be a number from 0 to 1",
            });
        }
        require_non_negative("controller.coupled_yaw_gain", self.coupled_yaw_gain)?;
        require_non_negative("controller.coupled_penalty_gain", self.coupled_penalty_gain)?;
        require_non_negative(
            "controller.coupled_smoothness_weight",
            self.coupled_smoothness_weight,
        )?;
        if self.coupled_penalty_exponent > 32 {
            return Err(ParamError {
                field: "controller.coupled_penalty_exponent".into(),
                value: f64::from(self.coupled_penalty_exponent),
                reason: "must be an integer from 0 to 32",
            });
        }
        if self.horizon == 0 || self.horizon > MAX_HORIZON {
            return Err(ParamError {
                field: "controller.horizon".into(),
                value: self.horizon as f64,
                reason: "must be an integer from 1 to 32",
            });
        }
        Ok(())
    }

    /// The estimator's and the output stage's fields.
    fn validate_estimator_and_limits(&self) -> Result<(), ParamError> {
        require_positive("controller.default_mu", self.default_mu)?;
        require_positive("controller.mu_x_scale", self.mu_x_scale)?;
        require_positive("controller.mu_y_scale", self.mu_y_scale)?;
        require_positive(
            "controller.min_control_speed_mps",
            self.min_control_speed_mps,
        )?;
        let positive = [
            (
                "controller.speed_accel_noise_mps2",
                self.speed_accel_noise_mps2,
            ),
            (
                "controller.speed_wheel_noise_mps",
                self.speed_wheel_noise_mps,
            ),
            (
                "controller.lateral_accel_noise_mps2",
                self.lateral_accel_noise_mps2,
            ),
            (
                "controller.lateral_model_noise_mps2",
                self.lateral_model_noise_mps2,
            ),
            ("controller.accel_bias_walk", self.accel_bias_walk),
            ("controller.derivative_cutoff_hz", self.derivative_cutoff_hz),
            (
                "controller.friction_shown_decay_per_s",
                self.friction_shown_decay_per_s,
            ),
            ("controller.slip_limit", self.slip_limit),
            ("controller.slip_torque_gain_nm", self.slip_torque_gain_nm),
            ("controller.slip_release_nmps", self.slip_release_nmps),
            (
                "controller.envelope_beta_rate_radps",
                self.envelope_beta_rate_radps,
            ),
            (
                "controller.envelope_beta_margin_rad",
                self.envelope_beta_margin_rad,
            ),
            (
                "controller.envelope_beta_gain_per_s",
                self.envelope_beta_gain_per_s,
            ),
            ("controller.envelope_washout_s", self.envelope_washout_s),
            (
                "controller.envelope_bias_rate_radps",
                self.envelope_bias_rate_radps,
            ),
            (
                "controller.envelope_moment_share",
                self.envelope_moment_share,
            ),
            ("controller.envelope_mu_margin", self.envelope_mu_margin),
            (
                "controller.envelope_slide_rate_radps",
                self.envelope_slide_rate_radps,
            ),
        ];
        for (field, value) in positive {
            require_positive(field, value)?;
        }
        if !(0.0..=1.0).contains(&self.slip_onset_share) {
            return Err(ParamError {
                field: "controller.slip_onset_share".into(),
                value: self.slip_onset_share,
                reason: "must be a number from 0 to 1",
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_preset_is_table_4_and_valid() {
        let p = ControllerParams::paper();
        p.validate().unwrap();
        assert_eq!(p.yaw_gain, 15_000.0);
        assert_eq!(p.error_weight, [0.0, 0.0, 1.0]);
        assert_eq!((p.effort_weight, p.smoothness_weight), (80.0, 80.0));
        assert_eq!((p.penalty_gain, p.penalty_exponent), (0.006, 6));
        assert_eq!((p.horizon, p.sample_time_s), (10, 0.005));
        assert_eq!(p.coupled_yaw_gain, 15_000.0);
        ControllerParams::default().validate().unwrap();
        let mut q = ControllerParams::default();
        Preset::Paper.apply(&mut q);
        assert_eq!(q, p);
        Preset::Tuned.apply(&mut q);
        assert_eq!(q, ControllerParams::default());
        assert_eq!(Preset::Paper.mode(), Mode::Mpc);
    }

    #[test]
    fn validation_names_the_field() {
        let cases: [(ControllerParams, &str); 4] = [
            (
                ControllerParams {
                    horizon: 0,
                    ..Default::default()
                },
                "controller.horizon",
            ),
            (
                ControllerParams {
                    horizon: 33,
                    ..Default::default()
                },
                "controller.horizon",
            ),
            (
                ControllerParams {
                    effort_weight: 0.0,
                    ..Default::default()
                },
                "controller.effort_weight",
            ),
            (
                ControllerParams {
                    sample_time_s: f64::NAN,
                    ..Default::default()
                },
                "controller.sample_time_s",
            ),
        ];
        for (p, field) in cases {
            assert_eq!(p.validate().unwrap_err().field, field);
        }
    }

    #[test]
    fn toml_section_round_trips_and_rejects_unknown_fields() {
        let p: ControllerParams = toml::from_str("horizon = 5\nyaw_gain = 30000.0\n").unwrap();
        assert_eq!((p.horizon, p.yaw_gain), (5, 30_000.0));
        assert_eq!(p.effort_weight, 80.0);
        assert!(toml::from_str::<ControllerParams>("horizn = 5\n").is_err());
    }
}
