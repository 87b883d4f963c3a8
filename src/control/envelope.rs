//! Beyond the paper: a stability envelope on the yaw-rate reference, in the body sideslip
//! and its rate (the beta / beta-rate phase plane), closed form (docs/stability.md derives it
//! and plots where it acts).
//!
//! Eq 18 bounds the reference r_d by mu g / u with the friction the controller is told. Told
//! a friction the road does not have, or simply tracking the linear car's yaw rate past the
//! tires' limit, the controller asks for more yaw than the lateral force supports; the rear
//! axle runs past its peak and the car slides further than the passive car would. The
//! envelope bounds r_d by what the car is doing, with three closed-form pieces:
//!
//! * **The sideslip rate is kinematic**: beta' = a_y / u - r - beta u' / u (from
//!   v' = a_y - u r), measured by the IMU and the wheel speeds whatever the road, taken as the
//!   sensors give it (not corrected by the estimator's bias, which also takes up its tire
//!   model's error).
//! * **The linear car's sideslip** at the lateral acceleration the car has now,
//!   beta_lin = (L_r / u^2 - m L_f / (L C_r)) a_y: the steady state of the bicycle model Eq 18
//!   is built on (the rear axle's slip angle with its cornering stiffness). No friction enters
//!   it; an understeering car at its front tires' limit runs a little past it (the passive
//!   SUV: -3.5 deg at 0.9 g and 100 km/h where beta_lin is -1.7 deg), and more is rotation the
//!   controller added.
//! * **The band** |beta' + c1 (beta - beta_lin)| <= c2 of the phase plane, c1 = c2 / dbeta,
//!   is invariant and attracting for |beta - beta_lin| <= dbeta: inside it, beta' has the
//!   sign that brings beta back once it is more than dbeta past beta_lin, at the rate c1, and
//!   at the linear car's sideslip it lets beta change at up to c2 (a turn-in, a lane change).
//!   With the yaw loop tracking r_d (r = r_d) the band is a bound on the reference,
//!   a_y / u + c1 (beta - beta_lin) - c2 <= r_d <= a_y / u + c1 (beta - beta_lin) + c2;
//!   past it, the clamped reference is below (above) the yaw rate and Eq 17 turns the error
//!   into a moment that takes yaw out of the slide. In a turn only the edge on the slide's
//!   side is kept (the other could only hold the yaw rate up while a slide comes back, or
//!   ask for yaw into the turn): the envelope never adds yaw the reference did not ask for.
//!
//! beta is a complementary filter: the integral of the measured beta' (less the offset the
//! sensors show while the car goes straight, where beta' is zero), pulled towards the
//! estimator's sideslip (a tire model with the friction it is told) only while |beta'|
//! (low-passed over 0.25 s) is within what sensor biases could show. A slide the estimator
//! misses because the friction reads high is integrated whole; in a steady state the
//! estimate takes over, so that what is left of a bias cannot build up a sideslip. Until the
//! IMU's offsets are learnt going straight (`control::offsets`), the rate they may still
//! make widens that gate and speeds the pull (outward only, in a turn). With
//! `offset_handover` (on by default), when they are learnt, what of them the envelope had
//! learnt itself is handed over (not taken off twice), and what they drifted the integral
//! by is pulled out while the car runs straight. The offset the envelope learns itself is
//! one sum at one speed; at another, what the accelerometer's unlearnt offset may make it
//! off by is integrated as slide ([`Envelope::learn_offset`]).
//!
//! Last, the reference is kept within reach of the yaw rate: |P (r_d - r)| no more than the
//! yaw moment the four tires can give by their longitudinal forces (mu m g w / 2, with the
//! friction the car has shown plus a margin), so that a large error does not ask the motors
//! for torque no tire transmits (the wheels would spin and the wheel-speed cross-check drop
//! the control). Past the sideslip margin ([`Envelope::past_margin`]) the car is at its
//! limit and the friction it shows is the road's: no margin then. Across a dropout of the
//! control the envelope's state is kept (`Controller::reset_after_dropout`).
//!
//! Allocation-free, O(1), deterministic.

use super::params::ControllerParams;

/// [s] time constant of the low-pass on the sideslip rate that decides the washout.
const RATE_FILTER_S: f64 = 0.25;
/// [m/s2], [rad/s] the car goes straight: |a_y| and |r| below these (a healthy IMU's biases,
/// 0.3 m/s2 and 1 deg/s, stay inside).
const STRAIGHT_AY_MPS2: f64 = 0.5;
/// See [`STRAIGHT_AY_MPS2`].
const STRAIGHT_R_RADPS: f64 = 0.03;
/// [rad] and the road wheels straight (0.2 deg, 3 deg at the steering wheel).
const STRAIGHT_DELTA_RAD: f64 = 0.0035;
/// [s] time constant of the straight-ahead bias learning.
const BIAS_LEARN_S: f64 = 0.5;
/// [s] time constants of the steady-turn check's two low-passes: the car is steady when
/// every signal's fast and slow averages agree (their difference is about the signal's rate
/// times the difference of the two).
const STEADY_FAST_S: f64 = 0.2;
/// See [`STEADY_FAST_S`].
const STEADY_SLOW_S: f64 = 1.0;
/// [rad/s], [m/s2], [rad], [rad] how far the fast and slow averages of the yaw rate, the
/// lateral acceleration, the road-wheel angle and the estimator's sideslip may differ in a
/// steady turn (0.5 deg/s, 0.2 m/s2, 0.05 deg, 0.1 deg: rates of about 0.6 deg/s2,
/// 0.25 m/s3, 0.06 deg/s and 0.12 deg/s). Looser ones (1 deg/s, 0.3 m/s2, 0.15 deg, with
/// a 0.5 s pull) also catch a circle still settling after its turn-in, which these see as
/// steady only after 4 s, but raise the ISO 7401 sweep's resonance to 1.09.
const STEADY_R_RADPS: f64 = 0.0087;
/// See [`STEADY_R_RADPS`].
const STEADY_AY_MPS2: f64 = 0.2;
/// See [`STEADY_R_RADPS`].
const STEADY_DELTA_RAD: f64 = 0.00087;
/// See [`STEADY_R_RADPS`].
const STEADY_BETA_RAD: f64 = 0.00175;
/// [s] time constant of the pull towards the estimator's sideslip while `control::offsets`
/// finds the car running straight and takes an offset off. 0.1-0.3 s all fix the ISO 7401
/// step with the mismatch set's opposite IMU biases (0.5 s left it a t90 of 1.0 s); the
/// suite's figures near a limit move with it (the yaw-rate-offset car's frequency-response
/// resonance 1.00 at 0.1 and 0.15 s, 1.04 at 0.25 s, 1.10 at 0.3 s; the largest sideslip
/// over the passive car's +1.39 deg at 0.1 s, +1.29 at 0.25 s, as without the pull).
const HANDOVER_PULL_S: f64 = 0.25;
/// [m/s2] and the forward speed steady (|du/dt| below this).
const STEADY_DU_MPS2: f64 = 0.3;
/// [s] how long the turn must have been steady before its sideslip rate is taken for the
/// sensors' offset.
const STEADY_HOLD_S: f64 = 0.5;
/// [s] time constant of the steady-turn offset learning.
const TURN_LEARN_S: f64 = 1.0;
/// [s] time constant of the pull towards the estimator's sideslip in a steady turn (the
/// washout's own, `envelope_washout_s`, elsewhere): the kinematic integral carries no
/// information there, and what it drifted by before the offset was learnt goes.
const STEADY_PULL_S: f64 = 1.5;
/// [rad/s], [m/s2] the largest yaw-rate and lateral-acceleration offsets the learnt rate
/// offset may stand for (1.5x a healthy IMU's 1 deg/s and 0.3 m/s2): what a slow slide
/// could still make of it in a steady-looking turn stays within this.
const MAX_R_BIAS_RADPS: f64 = 0.026;
/// See [`MAX_R_BIAS_RADPS`].
const MAX_AY_BIAS_MPS2: f64 = 0.45;

/// [s] the longest dropout of the control over which the kinematic sideslip is carried on
/// ([`Envelope::coast`]): without the estimator's washout and the wheel speeds, what is
/// left of a sensor offset (`envelope_bias_rate_radps`, 0.25 deg/s) drifts it by 0.5 deg
/// in 2 s, the forward speed dead-reckoned from a_x by 0.6 m/s with a healthy IMU's
/// 0.3 m/s2 offset; beyond that the state is forgotten.
const MAX_COAST_S: f64 = 2.0;

/// The envelope's state: the kinematic sideslip.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Envelope {
    /// [rad] integral of a_y / u - r (with the bias-band washout).
    beta_kin_rad: f64,
    /// [m/s] the forward speed of the last cycle (dead-reckoned from a_x across a dropout).
    u_mps: f64,
    /// [s] how long the envelope has been carried on without the controller
    /// ([`Envelope::coast`]).
    coast_s: f64,
    /// [rad/s] the sideslip rate, low-passed (what the washout decision reads: a bias is
    /// steady, the sensors' noise is not).
    rate_lp_radps: f64,
    /// [rad/s] the sensors' sideslip-rate offset, learnt while the car goes straight or
    /// turns steadily.
    rate_bias_radps: f64,
    /// [s/m] 1 / u at which `rate_bias_radps` was learnt (low-passed alike; zero: none).
    inv_u_learnt: f64,
    /// The steady-turn check.
    steady: Steady,
    /// What the last cycle did.
    last: EnvelopeReport,
}

/// Whether the car turns steadily: in a steady state the true sideslip rate is zero
/// (a_y = u r), so what the sensors show then is their offset, in a turn as straight ahead.
/// A slide is not steady: the sideslip grows, so the yaw rate, the lateral acceleration or
/// the estimator's tire-model sideslip moves with it, and the driver steers against it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Steady {
    /// Fast averages of r, a_y, delta, the estimator's beta.
    fast: [f64; 4],
    /// Slow averages of the same.
    slow: [f64; 4],
    /// [s] how long the fast and slow averages have agreed.
    held_s: f64,
    /// The averages have a first sample.
    primed: bool,
}

impl Steady {
    /// [s] how long the car has been steady, after this cycle's motion `m`.
    fn update(&mut self, m: &Motion, dt: f64) -> f64 {
        let x = [m.r_radps, m.ay_mps2, m.delta_rad, m.beta_est_rad];
        if !self.primed {
            (self.fast, self.slow, self.primed) = (x, x, true);
        }
        let (kf, ks) = ((dt / STEADY_FAST_S).min(1.0), (dt / STEADY_SLOW_S).min(1.0));
        let tol = [
            STEADY_R_RADPS,
            STEADY_AY_MPS2,
            STEADY_DELTA_RAD,
            STEADY_BETA_RAD,
        ];
        let mut steady = m.du_dt_mps2.abs() < STEADY_DU_MPS2;
        for i in 0..4 {
            self.fast[i] += kf * (x[i] - self.fast[i]);
            self.slow[i] += ks * (x[i] - self.slow[i]);
            steady &= (self.fast[i] - self.slow[i]).abs() < tol[i];
        }
        self.held_s = if steady { self.held_s + dt } else { 0.0 };
        self.held_s
    }
}

/// What the envelope did in one cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnvelopeReport {
    /// [rad] the sideslip it used.
    pub beta_rad: f64,
    /// [rad] the linear car's steady sideslip at this lateral acceleration.
    pub beta_lin_rad: f64,
    /// [rad/s] the measured sideslip rate a_y / u - r.
    pub beta_rate_radps: f64,
    /// [rad/s] the band on r_d.
    pub lower_radps: f64,
    /// See `lower_radps`.
    pub upper_radps: f64,
    /// The reference was clamped.
    pub active: bool,
}

/// One cycle's IMU readings, as the sensors give them, while the control is dropped.
#[derive(Clone, Copy, Debug)]
pub struct Imu {
    /// [rad/s] yaw rate.
    pub r_radps: f64,
    /// [m/s2] lateral acceleration.
    pub ay_mps2: f64,
    /// [m/s2] longitudinal acceleration.
    pub ax_mps2: f64,
}

/// One cycle's measurements and the car's constants the envelope reads.
#[derive(Clone, Copy, Debug)]
pub struct Motion {
    /// [m/s] forward speed.
    pub u_mps: f64,
    /// [rad/s] measured yaw rate.
    pub r_radps: f64,
    /// [m/s2] measured lateral acceleration.
    pub ay_mps2: f64,
    /// [m/s2] the forward speed's rate du/dt = a_x + v r.
    pub du_dt_mps2: f64,
    /// [rad] the road-wheel angle.
    pub delta_rad: f64,
    /// [rad] the estimator's sideslip.
    pub beta_est_rad: f64,
    /// [rad] the linear car's steady sideslip at `ay_mps2` ([`linear_sideslip`]).
    pub beta_lin_rad: f64,
    /// [rad/s] how far from the yaw rate the reference may lie (infinite: no bound).
    pub reach_radps: f64,
    /// [-] the friction the car has shown plus a margin (at most the one of Eq 18's bound,
    /// `reference::bound_friction`).
    pub mu_reach: f64,
    /// [rad/s] the sideslip-rate offset the IMU may still have, not yet learnt going
    /// straight (`control::offsets`), beyond `envelope_bias_rate_radps` (zero when the
    /// offsets are not learnt at all).
    pub rate_offset_unknown_radps: f64,
    /// [m/s2] the lateral-acceleration offset the accelerometer may still have, not yet
    /// learnt going straight (zero when the offsets are not learnt at all): the envelope's
    /// own offset, learnt as a sum at one speed, is off by up to this times the change of
    /// 1 / u since.
    pub lat_offset_unknown_mps2: f64,
    /// `control::offsets` learns the IMU's offsets this cycle: the envelope does not learn
    /// the same offset straight ahead as well (it would be taken off twice).
    pub offsets_learning: bool,
    /// `control::offsets` finds the car running straight this cycle (its four sensors
    /// agree): the true sideslip rate is zero.
    pub offsets_straight: bool,
    /// [rad/s] how much the sideslip-rate offset `control::offsets` takes off the
    /// measurements (a_y / u - r, at this speed) changed this cycle (zero without
    /// `sensor_offset_learning` or `offset_handover`).
    pub offset_change_radps: f64,
}

/// [rad] the steady-state sideslip of the linear bicycle model at lateral acceleration
/// `ay` [m/s2] and speed `u` [m/s]: (L_r / u^2 - m L_f / (L C_r)) a_y, for mass `mass_kg`,
/// C.G. to axles `lf_m`, `lr_m` and rear axle cornering stiffness `rear_npr` [N/rad].
pub fn linear_sideslip(mass_kg: f64, lf_m: f64, lr_m: f64, rear_npr: f64, ay: f64, u: f64) -> f64 {
    let l = lf_m + lr_m;
    (lr_m / (u * u) - mass_kg * lf_m / (l * rear_npr)) * ay
}

/// [rad/s] how fast the sideslip may move away from the linear car's, for a sideslip `e`
/// [rad] already that far on the same side (negative: the other side): c2 while it is on the
/// other side, shrinking to zero at the margin `dbeta`, and past the margin a recovery
/// demand of `c1` per radian of excess (negative: the sideslip must come back).
pub fn allowance(e: f64, c2: f64, dbeta: f64, c1: f64) -> f64 {
    if e >= 0.0 {
        c2
    } else if e > -dbeta {
        c2 * (1.0 + e / dbeta)
    } else {
        c1 * (e + dbeta)
    }
}

/// [rad/s] the outward sideslip rate past which the car slides, for the no-push clamp:
/// `envelope_slide_rate_radps` (past a linear car's transient sideslip lag, and a tire or
/// load that differ from the model's), less what an IMU offset not yet learnt (`unknown`,
/// beyond the bias band) could hide of a slide, and at least the bias band itself. Where the
/// offsets are learnt, as after any straight, a linear transient does not trip it; where
/// they are not (a corner entered with no straight before it), the clamp acts from the bias
/// band, as a slide may then read slower than it is (docs/stability.md, "The no-push
/// clamp's slide test").
pub fn slide_rate(p: &ControllerParams, unknown: f64) -> f64 {
    (p.envelope_slide_rate_radps - unknown).max(p.envelope_bias_rate_radps)
}

/// The band [`lower`, `upper`] kept within `reach` of the yaw rate `r`; where the band lies
/// beyond it, its near edge.
fn within_reach(lower: f64, upper: f64, r: f64, reach: f64) -> (f64, f64) {
    let (lo_r, hi_r) = (r - reach, r + reach);
    if upper < lo_r {
        (lo_r, lo_r)
    } else if lower > hi_r {
        (hi_r, hi_r)
    } else {
        (lower.max(lo_r), upper.min(hi_r))
    }
}

/// The band [lower, upper] on r_d of the phase plane for the sideslip `beta` [rad] and the
/// motion `m`, both edges (before the one-sided rule and the reach). `offset` [rad/s] is the
/// sensors' sideslip-rate offset: the band bounds the true beta' = a_y / u - r, and with
/// the measured a_y and r that is their a_y / u - r less the offset.
fn phase_band(p: &ControllerParams, m: &Motion, beta: f64, offset: f64) -> (f64, f64) {
    // The sideslip rate the tires can make, and take back, scales with the friction the
    // car has shown (plus a margin, capped at the dry road's).
    let c2 = p.envelope_beta_rate_radps * m.mu_reach.clamp(0.3, 1.0);
    let allow = |e: f64| {
        allowance(
            e,
            c2,
            p.envelope_beta_margin_rad,
            p.envelope_beta_gain_per_s,
        )
    };
    let e = beta - m.beta_lin_rad;
    let kinematic = m.ay_mps2 / m.u_mps - offset;
    // beta' >= -A(e) and beta' <= A(-e): r_d <= a_y / u + A(e), r_d >= a_y / u - A(-e).
    let mut upper = kinematic + allow(e);
    let mut lower = kinematic - allow(-e);
    if lower > upper {
        // Past the margin the recovery demand wins over the push allowance.
        if e > 0.0 {
            upper = lower;
        } else {
            lower = upper;
        }
    }
    (lower, upper)
}

impl Envelope {
    /// Forget the kinematic sideslip.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// What the last cycle did.
    pub fn report(&self) -> &EnvelopeReport {
        &self.last
    }

    /// The last cycle found the sideslip past the linear car's by more than the margin
    /// `dbeta` of the band (either way): the rear axle is at its limit.
    pub fn past_margin(&self, dbeta: f64) -> bool {
        (self.last.beta_rad - self.last.beta_lin_rad).abs() > dbeta
    }

    /// [m/s] the forward speed the envelope last used (dead-reckoned across a dropout).
    pub fn speed_mps(&self) -> f64 {
        self.u_mps
    }

    /// One cycle in which the controller does not run (the gateway dropped the control:
    /// DEGRADED) but the IMU is trusted: the kinematic sideslip is carried on, so that when
    /// the control comes back the envelope knows where the car went meanwhile
    /// (docs/stability.md, "Across a dropout"). beta' = a_y / u - r - beta u' / u as in
    /// [`Envelope::limit`], less the learnt offset, with no washout (the estimator is not
    /// running) and the forward speed dead-reckoned, u' = a_x + v r with v = u beta (the
    /// wheel speeds are what usually failed). `beta_lin` gives the linear car's sideslip at
    /// the speed [m/s] for [`Envelope::past_margin`]. After [`MAX_COAST_S`] of it, or below
    /// `min_control_speed_mps`, the state is forgotten.
    pub fn coast(
        &mut self,
        p: &ControllerParams,
        imu: &Imu,
        beta_lin: impl FnOnce(f64) -> f64,
        dt: f64,
    ) {
        let u = self.u_mps;
        self.coast_s += dt;
        if !p.envelope || u.abs() < p.min_control_speed_mps || self.coast_s > MAX_COAST_S {
            self.reset();
            return;
        }
        let du = imu.ax_mps2 + u * self.beta_kin_rad * imu.r_radps;
        let rate =
            imu.ay_mps2 / u - imu.r_radps - self.rate_bias_radps - self.beta_kin_rad * du / u;
        self.rate_lp_radps += (dt / RATE_FILTER_S).min(1.0) * (rate - self.rate_lp_radps);
        self.beta_kin_rad += dt * rate;
        self.u_mps = u + dt * du;
        // A dropout is not a steady turn: the check starts again.
        self.steady.held_s = 0.0;
        self.last = EnvelopeReport {
            beta_rad: self.beta_kin_rad,
            beta_lin_rad: beta_lin(self.u_mps.abs().max(1.0)),
            beta_rate_radps: rate,
            lower_radps: f64::NEG_INFINITY,
            upper_radps: f64::INFINITY,
            active: false,
        };
    }

    /// The sensors' sideslip-rate offset learnt from the rate `raw` [rad/s] the sensors
    /// show: straight ahead (`straight`) or in a steady turn (`steady`), less what
    /// `control::offsets` took off since the last cycle. Returns [rad/s] what the offset
    /// may be off by at this speed, signed outward in a turn (zero straight ahead): the
    /// offset learnt is the sum a_y's offset / u - r's at the speed it was learnt at, and at
    /// another speed it is off by up to the accelerometer's unknown offset times the change
    /// of 1 / u. Without it, the friction drop's circle with the mismatch set's opposite
    /// IMU biases (learnt at 24 m/s) read a slide 0.15 deg/s slower than it was once the car
    /// had slowed to 20 m/s at full lock, and slid 0.63 deg past the passive car
    /// (docs/stability.md, "An offset learnt at one speed").
    fn learn_offset(&mut self, m: &Motion, raw: f64, straight: bool, steady: bool, dt: f64) -> f64 {
        // What it takes off the measurements, of an offset learnt here already (straight
        // ahead before it began, or in a steady turn), is handed over: the envelope's offset
        // is the part the measurements still carry, and without the hand-over it was taken
        // off a second time (docs/stability.md, "Sensor offsets").
        let taken = m.offset_change_radps;
        if taken * self.rate_bias_radps > 0.0 {
            self.rate_bias_radps -= taken.signum() * taken.abs().min(self.rate_bias_radps.abs());
        }
        let inv_u = 1.0 / m.u_mps.abs();
        let k = if straight {
            (dt / BIAS_LEARN_S).min(1.0)
        } else if steady {
            (dt / TURN_LEARN_S).min(1.0)
        } else {
            0.0
        };
        if k > 0.0 {
            if self.inv_u_learnt == 0.0 {
                self.inv_u_learnt = inv_u;
            }
            self.rate_bias_radps += k * (raw - self.rate_bias_radps);
            self.inv_u_learnt += k * (inv_u - self.inv_u_learnt);
        }
        if steady && !straight {
            // In a steady turn too (a long corner has no straight to learn on), bounded by
            // what an IMU's offsets can make of the rate at this speed.
            let max = MAX_R_BIAS_RADPS + MAX_AY_BIAS_MPS2 * inv_u;
            self.rate_bias_radps = self.rate_bias_radps.clamp(-max, max);
        }
        if self.inv_u_learnt == 0.0 || m.ay_mps2.abs() < STRAIGHT_AY_MPS2 {
            return 0.0;
        }
        -m.ay_mps2.signum() * m.lat_offset_unknown_mps2 * (inv_u - self.inv_u_learnt).abs()
    }

    /// The kinematic sideslip's step for the motion `m` over `dt` [s] (the offsets learnt,
    /// the rate integrated, the washout); its rate [rad/s], offset removed.
    fn update_sideslip(&mut self, p: &ControllerParams, m: &Motion, dt: f64) -> f64 {
        let washout = (dt / p.envelope_washout_s).min(1.0);
        // beta' = v' / u - v u' / u^2 with v' = a_y - u r (small angles).
        let raw = m.ay_mps2 / m.u_mps - m.r_radps;
        // Straight ahead the true rate is zero: what the sensors show then is their bias.
        let straight = m.ay_mps2.abs() < STRAIGHT_AY_MPS2
            && m.r_radps.abs() < STRAIGHT_R_RADPS
            && m.delta_rad.abs() < STRAIGHT_DELTA_RAD;
        let steady_s = self.steady.update(m, dt);
        let steady = steady_s >= STEADY_HOLD_S;
        // In the cycles `control::offsets` learns the IMU's offsets, the straight-ahead one
        // is not learnt here as well (it would be taken off twice).
        let learn_straight = straight && !m.offsets_learning;
        let taken = m.offset_change_radps;
        let outward_err = self.learn_offset(m, raw, learn_straight, steady, dt);
        let rate = raw - self.rate_bias_radps - self.beta_kin_rad * m.du_dt_mps2 / m.u_mps;
        self.rate_lp_radps += (dt / RATE_FILTER_S).min(1.0) * (rate - self.rate_lp_radps);
        // In a turn, outside a steady state, the estimate may pull the sideslip outward
        // (towards more slide) but not back in: a slow slide at a bias's rate, which the
        // tire model misses at the limit (its slope is gone there), is not washed out onto
        // the model's smaller sideslip.
        let turn = m.ay_mps2.signum();
        let outward = (m.beta_est_rad - self.beta_kin_rad) * turn <= 0.0;
        let in_turn = m.ay_mps2.abs() >= STRAIGHT_AY_MPS2;
        // An IMU offset not yet learnt drifts the integral by up to that rate: a rate within
        // it may be the offset, and the pull (outward, or straight ahead) is fast enough to
        // hold what such a drift leaves to half the margin dbeta. Without it the friction
        // drop's circle (no straight before it) drifted 5 deg inward of the car with the
        // mismatch set's opposite IMU biases, and the envelope saw margin the car did not
        // have (docs/stability.md, "Sensor offsets").
        let unknown = m.rate_offset_unknown_radps;
        let unknown_pull = (dt * unknown / (0.5 * p.envelope_beta_margin_rad)).min(1.0);
        let leak = if m.offsets_straight && taken != 0.0 {
            // Running straight as `control::offsets` checks it (the true sideslip rate is
            // zero) while it takes an offset off: what the offset drifted the integral by
            // before it was learnt goes.
            washout.max((dt / HANDOVER_PULL_S).min(1.0))
        } else if self.rate_lp_radps.abs() > p.envelope_bias_rate_radps + unknown {
            0.0
        } else if steady {
            washout.max((dt / STEADY_PULL_S).min(1.0)).max(unknown_pull)
        } else if outward || !in_turn {
            washout.max(unknown_pull)
        } else {
            0.0
        };
        // A complementary filter: the kinematic rate integrated, pulled towards the
        // estimator's sideslip only while the rate is a bias's (and, in a turn, outside a
        // steady state, only outward).
        self.beta_kin_rad +=
            dt * (rate + outward_err) + leak * (m.beta_est_rad - self.beta_kin_rad);
        rate
    }

    /// [rad/s] the reference `r_d` clamped to the band for the motion `m`, over a cycle of
    /// `dt` [s]. Below `min_control_speed_mps` (or with the envelope off) `r_d` passes and
    /// the kinematic sideslip decays.
    pub fn limit(&mut self, p: &ControllerParams, r_d: f64, m: &Motion, dt: f64) -> f64 {
        let washout = (dt / p.envelope_washout_s).min(1.0);
        self.u_mps = m.u_mps;
        self.coast_s = 0.0;
        if !p.envelope || m.u_mps.abs() < p.min_control_speed_mps {
            self.beta_kin_rad *= 1.0 - washout;
            self.last = EnvelopeReport::default();
            return r_d;
        }
        let rate = self.update_sideslip(p, m, dt);
        let beta = self.beta_kin_rad;
        let turn = m.ay_mps2.signum();
        let (mut lower, mut upper) = phase_band(p, m, beta, self.rate_bias_radps);
        // In a turn, only the edge on the slide's side is kept: it holds off and takes back
        // an outward slide. The other edge would hold the yaw rate up at a_y / u - c2 while a
        // slide comes back, or ask for more yaw into the turn than the car has: the envelope
        // never adds yaw the reference did not ask for (docs/stability.md, "One-sided").
        if m.ay_mps2.abs() >= STRAIGHT_AY_MPS2 {
            if turn > 0.0 {
                lower = f64::NEG_INFINITY;
            } else {
                upper = f64::INFINITY;
            }
        }
        // While the car slides outward past the linear car's sideslip, no reference asks for
        // more yaw than it has.
        let sliding = self.rate_lp_radps * turn < -slide_rate(p, m.rate_offset_unknown_radps)
            && (beta - m.beta_lin_rad) * turn < 0.0;
        if sliding && p.envelope_no_push_while_sliding {
            if turn > 0.0 {
                upper = upper.min(m.r_radps);
            } else {
                lower = lower.max(m.r_radps);
            }
            if lower > upper {
                (lower, upper) = (upper, upper);
            }
        }
        let (lower, upper) = within_reach(lower, upper, m.r_radps, m.reach_radps);
        let out = r_d.clamp(lower, upper);
        self.last = EnvelopeReport {
            beta_rad: beta,
            beta_lin_rad: m.beta_lin_rad,
            beta_rate_radps: rate,
            lower_radps: lower,
            upper_radps: upper,
            active: out != r_d,
        };
        out
    }
}

#[cfg(test)]
mod tests;
