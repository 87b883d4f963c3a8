//! State estimation from the bus signals only (the paper assumes "a separate estimation
//! scheme"; the gateway has only what is on the bus).
//!
//! Assumptions: the IMU sits at the C.G. and measures body-frame accelerations
//! (ax = du/dt - v r, ay = dv/dt + u r), each with a slowly drifting bias; only the front
//! wheels steer, both by delta = steering-wheel angle / ratio; wheel speeds are signed.
//!
//! * **u** (forward speed): a two-state Kalman filter on (u, ax bias). Prediction
//!   du/dt = ax - b_ax + v r; measurement: each wheel's speed turned into a C.G. speed,
//!   u_i = (omega_i R - (v + x_i r) sin delta_i) / cos delta_i + y_i r, combined as the mean of
//!   the middle two (robust to one driven and one braked wheel slipping); its noise grows with
//!   the spread of those two.
//! * **v** (lateral speed): a two-state extended Kalman filter on (v, ay bias) that fuses the
//!   kinematic integration dv/dt = ay - b_ay - u r with the bicycle model as a measurement,
//!   ay = (cos(delta) Yf(alpha_f) + Yr(alpha_r)) / m + b_ay, alpha_f = delta - (v + Lf r)/u,
//!   alpha_r = -(v - Lr r)/u, with Fiala (brush) axle tires of the configured cornering
//!   stiffness, the estimated axle load and mu. Near saturation the model's slope dYf/dalpha
//!   vanishes, so v then comes from the integration; the model's noise also grows with
//!   |ay| / (mu g). The bias is learnt only below 0.3 mu g (a "consider" update holds it
//!   above), so that tire-model error at the limit is not read as accelerometer bias. Below
//!   the minimum control speed v decays to zero.
//! * **Fz**: static load plus load transfer, dFz = -+ m ax h / (2L) per wheel front/rear and
//!   -+ m ay h / w split between the axles by static load (no roll-stiffness data).
//! * **Fx** = (T - Jw domega/dt) / R per wheel, T the motor's reported torque, domega/dt a
//!   low-passed finite difference.
//! * **Fy**: the axle forces that satisfy the lateral force balance m ay and the yaw balance
//!   Iz dr/dt (Eq 16) given the Fx, each axle split between its wheels by Fz.
//! * **mu**: the bus value when valid (clamped to 0.05..1.5), else the configured default;
//!   then, beyond the paper (`friction_observer`), never below the friction the car has
//!   shown: the road gives at least |(ax, ay)| / (mu_y g) (filtered, bias-corrected; a peak
//!   that decays at `friction_shown_decay_per_s`). The paper assumes mu known. A friction
//!   value that reads low (or a missing one, at the deliberately low `default_mu`) would cap
//!   Eq 18's reference below the yaw rate the car already has, and the controller would
//!   fight the driver into a spin; with the floor it only stops asking for more than the
//!   road has shown. A value that reads high is not caught: see docs/tuning.md.

use nalgebra::{Matrix2, Vector2};

use super::allocation::rho2;
use super::model::Geometry;
use super::params::ControllerParams;
use super::Inputs;
use crate::vehicle::G;

/// The controller's picture of the vehicle in one cycle (SI, ISO 8855, FL, FR, RL, RR).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Estimate {
    /// [m/s] forward speed u of the C.G.
    pub u_mps: f64,
    /// [m/s] lateral speed v of the C.G., left +.
    pub v_mps: f64,
    /// [rad] sideslip angle beta = atan(v / u), left +.
    pub beta_rad: f64,
    /// [rad/s] yaw rate r (the measured value), CCW +.
    pub yaw_rate_radps: f64,
    /// [rad/s2] yaw acceleration dr/dt (low-passed derivative), CCW +.
    pub yaw_accel_radps2: f64,
    /// [rad] road-wheel angle delta_f = steering-wheel angle / ratio, left +.
    pub delta_rad: f64,
    /// [m/s2] estimated longitudinal accelerometer bias.
    pub ax_bias_mps2: f64,
    /// [m/s2] estimated lateral accelerometer bias.
    pub ay_bias_mps2: f64,
    /// [N] vertical tire loads.
    pub fz_n: [f64; 4],
    /// [N] longitudinal tire forces (wheel frame, forward +).
    pub fx_n: [f64; 4],
    /// [N] lateral tire forces (wheel frame, left +).
    pub fy_n: [f64; 4],
    /// [-] longitudinal slip per wheel, (speed the wheel implies - u) / u: + spinning.
    pub wheel_slip: [f64; 4],
    /// [-] friction coefficient in use.
    pub mu: f64,
    /// Whether `mu` came from the bus (true) or the configured default (false).
    pub mu_from_bus: bool,
    /// [-] the friction the car has shown lately (peak |(a_x, a_y)| / g, decaying): a lower
    /// bound of the road's that no bus value can raise.
    pub mu_shown: f64,
    /// [-] tire utilisation rho^2 of Eq 6 per wheel.
    pub rho2: [f64; 4],
    /// [-] largest rho^2 (Eq 20).
    pub rho2_max: f64,
}

/// Low-passed numerical derivative of a sampled signal.
#[derive(Clone, Copy, Debug, Default)]
struct Derivative {
    prev: f64,
    rate: f64,
}

impl Derivative {
    fn reset(&mut self, x: f64) {
        self.prev = x;
        self.rate = 0.0;
    }

    fn update(&mut self, x: f64, dt: f64, alpha: f64) -> f64 {
        let raw = (x - self.prev) / dt;
        self.prev = x;
        self.rate += alpha * (raw - self.rate);
        self.rate
    }
}

/// The estimator's filter states.
#[derive(Clone, Debug)]
pub struct Estimator {
    geom: Geometry,
    params: ControllerParams,
    initialised: bool,
    /// (u, ax bias) and its covariance.
    xu: Vector2<f64>,
    pu: Matrix2<f64>,
    /// (v, ay bias) and its covariance.
    xv: Vector2<f64>,
    pv: Matrix2<f64>,
    wheel_accel: [Derivative; 4],
    yaw_accel: Derivative,
    /// Low-passed bias-corrected accelerations for the load transfer and Fy.
    ax_f: f64,
    ay_f: f64,
    friction: FrictionObserver,
    /// [s] how long the lateral acceleration has been below the bias-learning level.
    bias_level_held_s: f64,
    est: Estimate,
}

/// The friction check of the module doc: the friction the car has shown lately.
#[derive(Clone, Copy, Debug, Default)]
struct FrictionObserver {
    /// [-] peak of |(ax, ay)| / (mu_y g), decaying at `friction_shown_decay_per_s`.
    mu_shown: f64,
}

impl FrictionObserver {
    /// The friction in use: the given one, raised to what the filtered, bias-corrected
    /// accelerations `a` [m/s2] have shown.
    fn update(&mut self, p: &ControllerParams, mu_given: f64, a: (f64, f64), dt: f64) -> f64 {
        let mu_now = a.0.hypot(a.1) / (p.mu_y_scale * G);
        self.mu_shown = mu_now.max(self.mu_shown - p.friction_shown_decay_per_s * dt);
        if !p.friction_observer {
            return mu_given;
        }
        mu_given.max(self.mu_shown).clamp(0.05, 1.5)
    }
}

/// [-] |ay| / (mu g) below which the lateral accelerometer bias is learnt.
const BIAS_LEARNING_LEVEL: f64 = 0.3;
/// [s] how long |ay| must have stayed below that level: a dip of the lateral acceleration
/// (the friction dropping under a cornering car, a restart in the middle of a slide) is not
/// a stretch inside the linear range, and its model error is not bias.
const BIAS_LEARNING_HOLD_S: f64 = 0.5;

/// Fiala (brush) lateral force of one axle and its slope: cornering stiffness `c` [N/rad],
/// load `fz` [N], friction `mu`, slip angle `alpha` [rad]. F = mu Fz (1 - (1 - s)^3) sign(a),
/// s = |a| / a_sl, a_sl = 3 mu Fz / c; saturated beyond a_sl.
pub fn fiala(c: f64, fz: f64, mu: f64, alpha: f64) -> (f64, f64) {
    let cap = mu * fz.max(0.0);
    if cap <= 0.0 {
        return (0.0, 0.0);
    }
    let a_sl = 3.0 * cap / c;
    let s = alpha.abs() / a_sl;
    if s >= 1.0 {
        (cap * alpha.signum(), 0.0)
    } else {
        let q = 1.0 - s;
        (cap * (1.0 - q * q * q) * alpha.signum(), c * q * q)
    }
}

/// One scalar-measurement Kalman update of a two-state filter; skipped when degenerate.
fn kalman_update(x: &mut Vector2<f64>, p: &mut Matrix2<f64>, h: Vector2<f64>, z: f64, r: f64) {
    kalman_update_masked(x, p, h, z, r, Vector2::new(1.0, 1.0));
}

/// As [`kalman_update`], with the gain of the states whose `mask` is 0 forced to zero (a
/// "consider" update: those states are held, their covariance stays consistent through the
/// Joseph form, which is valid for any gain).
fn kalman_update_masked(
    x: &mut Vector2<f64>,
    p: &mut Matrix2<f64>,
    h: Vector2<f64>,
    z: f64,
    r: f64,
    mask: Vector2<f64>,
) {
    let ph = *p * h;
    let s = h.dot(&ph) + r;
    if !(s.is_finite() && s > 0.0) {
        return;
    }
    let k = (ph / s).component_mul(&mask);
    *x += k * (z - h.dot(x));
    // Joseph form keeps P symmetric positive definite.
    let i_kh = Matrix2::identity() - k * h.transpose();
    *p = i_kh * *p * i_kh.transpose() + k * k.transpose() * r;
}

/// Mean of the middle two of four values and their spread.
fn robust_mean(mut c: [f64; 4]) -> (f64, f64) {
    c.sort_unstable_by(f64::total_cmp);
    (0.5 * (c[1] + c[2]), (c[2] - c[1]).abs())
}

impl Estimator {
    /// A fresh estimator; it initialises itself from the first inputs.
    pub fn new(geom: Geometry, params: &ControllerParams) -> Self {
        Self {
            geom,
            params: params.clone(),
            initialised: false,
            xu: Vector2::zeros(),
            pu: Matrix2::identity(),
            xv: Vector2::zeros(),
            pv: Matrix2::identity(),
            wheel_accel: [Derivative::default(); 4],
            yaw_accel: Derivative::default(),
            ax_f: 0.0,
            ay_f: 0.0,
            friction: FrictionObserver::default(),
            bias_level_held_s: 0.0,
            est: Estimate::default(),
        }
    }

    /// Forget everything; the next update starts afresh.
    pub fn reset(&mut self) {
        let (geom, params) = (self.geom, self.params.clone());
        *self = Self::new(geom, &params);
    }

    /// [`Estimator::reset`], the friction the car has shown kept: after a dropout of the
    /// control that lower bound is still true (it came from the IMU, and it decays).
    pub fn reset_keeping_friction(&mut self) {
        let friction = self.friction;
        self.reset();
        self.friction = friction;
    }

    /// The latest estimate.
    pub fn estimate(&self) -> &Estimate {
        &self.est
    }

    /// Whether every filter state is finite.
    pub fn is_finite(&self) -> bool {
        self.xu.iter().chain(self.xv.iter()).all(|x| x.is_finite())
            && self.pu.iter().chain(self.pv.iter()).all(|x| x.is_finite())
            && [self.ax_f, self.ay_f, self.yaw_accel.rate]
                .iter()
                .all(|x| x.is_finite())
            && self.wheel_accel.iter().all(|d| d.rate.is_finite())
    }

    /// [m/s] the C.G. forward speed each wheel implies (see the module doc).
    fn wheel_speed_candidates(&self, inp: &Inputs, delta: f64, v: f64) -> [f64; 4] {
        let g = &self.geom;
        let r = inp.yaw_rate_radps;
        let (s, c) = delta.sin_cos();
        let x = [g.lf_m, g.lf_m, -g.lr_m, -g.lr_m];
        let y = [
            g.half_track_m,
            -g.half_track_m,
            g.half_track_m,
            -g.half_track_m,
        ];
        let mut out = [0.0; 4];
        for i in 0..4 {
            let vw = inp.wheel_speed_radps[i] * g.wheel_radius_m;
            out[i] = if i < 2 {
                (vw - (v + x[i] * r) * s) / c + y[i] * r
            } else {
                vw + y[i] * r
            };
        }
        out
    }

    /// One cycle: `inp` the validated bus signals, `dt` [s] the time since the last cycle.
    pub fn update(&mut self, inp: &Inputs, dt: f64) -> &Estimate {
        let g = self.geom;
        let p = &self.params;
        let delta = inp.steer_wheel_rad / g.steering_ratio;
        let r = inp.yaw_rate_radps;
        let mu_given = match inp.mu {
            Some(m) if m.is_finite() => m.clamp(0.05, 1.5),
            _ => p.default_mu,
        };
        let alpha = dt / (dt + 1.0 / (2.0 * std::f64::consts::PI * p.derivative_cutoff_hz));
        if !self.initialised {
            self.initialise(inp, delta);
        }
        let (u, wheel_slip) = self.update_speed(inp, delta, dt);

        // --- loads (from the previous cycle's bias estimates).
        self.ax_f += alpha * (inp.ax_mps2 - self.xu[1] - self.ax_f);
        self.ay_f += alpha * (inp.ay_mps2 - self.xv[1] - self.ay_f);
        let (ax, ay) = (self.ax_f, self.ay_f);
        let mu = self.friction.update(&self.params, mu_given, (ax, ay), dt);
        let fz = g.wheel_loads(ax, ay);

        self.update_lateral_speed(inp, delta, u, mu, &fz, dt);
        let v = self.xv[0];

        // --- longitudinal forces.
        let mut fx = [0.0; 4];
        for i in 0..4 {
            let wdot = self.wheel_accel[i].update(inp.wheel_speed_radps[i], dt, alpha);
            fx[i] = (inp.motor_torque_nm[i] - g.wheel_inertia_kgm2 * wdot) / g.wheel_radius_m;
        }
        let rdot = self.yaw_accel.update(r, dt, alpha);
        let fy = g.lateral_forces(delta, ay, rdot, &fx, &fz);

        let p = &self.params;
        let mut rho = [0.0; 4];
        for i in 0..4 {
            rho[i] = rho2(fx[i], fy[i], fz[i], mu * p.mu_x_scale, mu * p.mu_y_scale);
        }
        let beta = if u.abs() > 0.5 { (v / u).atan() } else { 0.0 };
        self.est = Estimate {
            u_mps: u,
            v_mps: v,
            beta_rad: beta,
            yaw_rate_radps: r,
            yaw_accel_radps2: rdot,
            delta_rad: delta,
            ax_bias_mps2: self.xu[1],
            ay_bias_mps2: self.xv[1],
            fz_n: fz,
            fx_n: fx,
            fy_n: fy,
            wheel_slip,
            mu,
            mu_from_bus: matches!(inp.mu, Some(m) if m.is_finite()),
            mu_shown: self.friction.mu_shown,
            rho2: rho,
            rho2_max: rho.iter().copied().fold(0.0, f64::max),
        };
        &self.est
    }

    /// The filters' start: u from the wheels, v zero, the derivatives from the first sample.
    fn initialise(&mut self, inp: &Inputs, delta: f64) {
        let (u0, _) = robust_mean(self.wheel_speed_candidates(inp, delta, 0.0));
        self.xu = Vector2::new(u0, 0.0);
        self.pu = Matrix2::new(1.0, 0.0, 0.0, 0.25);
        self.xv = Vector2::zeros();
        self.pv = Matrix2::new(1.0, 0.0, 0.0, 0.25);
        for (d, w) in self.wheel_accel.iter_mut().zip(inp.wheel_speed_radps) {
            d.reset(w);
        }
        self.yaw_accel.reset(inp.yaw_rate_radps);
        self.ax_f = inp.ax_mps2;
        self.ay_f = inp.ay_mps2;
        self.initialised = true;
    }

    /// u: predict with ax, correct with the wheels. The new u [m/s] and each wheel's
    /// longitudinal slip: the C.G. speed it implies against the estimate.
    fn update_speed(&mut self, inp: &Inputs, delta: f64, dt: f64) -> (f64, [f64; 4]) {
        let p = &self.params;
        let r = inp.yaw_rate_radps;
        let v_prev = self.xv[0];
        let fu = Matrix2::new(1.0, -dt, 0.0, 1.0);
        self.xu = Vector2::new(
            self.xu[0] + dt * (inp.ax_mps2 - self.xu[1] + v_prev * r),
            self.xu[1],
        );
        let qa = (p.speed_accel_noise_mps2 * dt).powi(2);
        let qb = p.accel_bias_walk.powi(2) * dt;
        self.pu = fu * self.pu * fu.transpose() + Matrix2::new(qa, 0.0, 0.0, qb);
        let candidates = self.wheel_speed_candidates(inp, delta, v_prev);
        let (uw, spread) = robust_mean(candidates);
        let p = &self.params;
        let ru = p.speed_wheel_noise_mps.powi(2) + spread * spread;
        kalman_update(&mut self.xu, &mut self.pu, Vector2::new(1.0, 0.0), uw, ru);
        let u = self.xu[0];
        let slip_den = u.abs().max(p.min_control_speed_mps);
        (u, candidates.map(|c| (c - u) / slip_den))
    }

    /// v: integrate ay - u r, correct with the bicycle model (Fiala axle tires) at speed
    /// `u` [m/s], friction `mu` [-] and loads `fz` [N].
    fn update_lateral_speed(
        &mut self,
        inp: &Inputs,
        delta: f64,
        u: f64,
        mu: f64,
        fz: &[f64; 4],
        dt: f64,
    ) {
        let (g, p) = (self.geom, &self.params);
        let r = inp.yaw_rate_radps;
        let fast_enough = u.abs() >= p.min_control_speed_mps;
        if !fast_enough {
            // Too slow for slip angles (or no speed): let v decay (0.2 s), keep the bias.
            self.xv[0] *= 1.0 - (dt / 0.2).min(1.0);
            return;
        }
        let fv = Matrix2::new(1.0, -dt, 0.0, 1.0);
        let qv = (p.lateral_accel_noise_mps2 * dt).powi(2);
        let qb = p.accel_bias_walk.powi(2) * dt;
        self.xv = Vector2::new(
            self.xv[0] + dt * (inp.ay_mps2 - self.xv[1] - u * r),
            self.xv[1],
        );
        let level = (inp.ay_mps2 - self.xv[1]).abs() / (mu * p.mu_y_scale * G);
        // The bias is learnt only well inside the linear range; above it, it is held
        // (no process noise, no gain) so that tire-model error is not read as bias.
        self.bias_level_held_s = if level < BIAS_LEARNING_LEVEL {
            self.bias_level_held_s + dt
        } else {
            0.0
        };
        let learn_bias = self.bias_level_held_s >= BIAS_LEARNING_HOLD_S;
        let qbv = if learn_bias { qb } else { 0.0 };
        self.pv = fv * self.pv * fv.transpose() + Matrix2::new(qv, 0.0, 0.0, qbv);
        let v0 = self.xv[0];
        let muy = mu * p.mu_y_scale;
        let cd = delta.cos();
        let af = delta - (v0 + g.lf_m * r) / u;
        let ar = -(v0 - g.lr_m * r) / u;
        let (yf, dyf) = fiala(2.0 * g.cornering_stiffness_npr[0], fz[0] + fz[1], muy, af);
        let (yr, dyr) = fiala(2.0 * g.cornering_stiffness_npr[2], fz[2] + fz[3], muy, ar);
        let m = g.mass_kg;
        let h_model = (cd * yf + yr) / m;
        let dh_dv = -(cd * dyf + dyr) / (m * u);
        let sigma = p.lateral_model_noise_mps2 * (1.0 + 4.0 * level * level);
        // Linearised about v0: z - h(v0) = dh/dv (v - v0) + b.
        let z = inp.ay_mps2 - h_model + dh_dv * v0;
        let mask = if learn_bias { 1.0 } else { 0.0 };
        kalman_update_masked(
            &mut self.xv,
            &mut self.pv,
            Vector2::new(dh_dv, 1.0),
            z,
            sigma * sigma,
            Vector2::new(1.0, mask),
        );
    }
}

#[cfg(test)]
mod tests;
