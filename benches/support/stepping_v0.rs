//! Today's stepping, frozen: the plant of the simulator as it was before the per-step work
//! was cut (tvgw 980c1de: two Hermite reads per wheel from separate tables built whole at
//! start-up). The `simulate` bench runs it side by side with `tvgw::sim::Plant` and checks
//! that both give the same state, bit for bit. Only the bench uses it; it is not maintained
//! beyond that comparison.

#![allow(dead_code)]

use tvgw::sim::motor::Motor;
use tvgw::sim::plant::Truth;
use tvgw::sim::tire::TireAtLoad;
use tvgw::sim::{PlantParams, TireParams};
use tvgw::vehicle::{VehicleParams, G};

/// [`TireAtLoad::forces_with`] as it read the two curves.
#[inline]
fn forces_with(t: &TireAtLoad, shape: &Shape, kappa: f64, tan_alpha: f64) -> (f64, f64) {
    let sx = kappa * t.inv_kappa_m;
    let sy = tan_alpha * t.inv_alpha_m;
    let s = (sx * sx + sy * sy).sqrt();
    if s < 1e-12 {
        return (t.kx * kappa, t.ky * tan_alpha);
    }
    let inv_s = 1.0 / s;
    let fx = t.dx * shape.x.eval(s) * sx * inv_s;
    let fy = t.dy * shape.y.eval(s) * sy * inv_s;
    (fx, fy)
}

/// The Magic Formula's shape against normalised slip `s` (slip over peak slip):
/// `g(s) = sin(C atan(s X - E (s X - atan(s X))))`, X the peak's `B x`. With normalised slip
/// the force is `D g(s)` whatever the load and the road (B = K / (C D) cancels), so one curve
/// per direction serves every tire at every step. Tabulated once on a fine grid with its exact
/// derivative and read by cubic Hermite interpolation (error below 1e-8 of the peak); beyond
/// the table (deep sliding) it is computed directly.
#[derive(Clone, Debug)]
struct ShapeCurve {
    c: f64,
    e: f64,
    x_peak: f64,
    inv_h: f64,
    h: f64,
    g: Vec<f64>,
    dg: Vec<f64>,
}

/// [-] the table's end in normalised slip (40 peak slips).
const SHAPE_S_MAX: f64 = 40.0;
/// [-] the table's step in normalised slip.
const SHAPE_STEP: f64 = 0.005;

impl ShapeCurve {
    fn new(c: f64, e: f64, x_peak: f64) -> Self {
        let n = (SHAPE_S_MAX / SHAPE_STEP).round() as usize + 1;
        let mut g = Vec::with_capacity(n);
        let mut dg = Vec::with_capacity(n);
        for k in 0..n {
            let s = k as f64 * SHAPE_STEP;
            let (v, d) = Self::exact(c, e, x_peak, s);
            g.push(v);
            dg.push(d);
        }
        Self {
            c,
            e,
            x_peak,
            inv_h: 1.0 / SHAPE_STEP,
            h: SHAPE_STEP,
            g,
            dg,
        }
    }

    /// g(s) and dg/ds, computed directly.
    fn exact(c: f64, e: f64, x: f64, s: f64) -> (f64, f64) {
        let bx = s * x;
        let phi = bx - e * (bx - bx.atan());
        let dphi = x * (1.0 - e + e / (1.0 + bx * bx));
        let a = c * phi.atan();
        (a.sin(), a.cos() * c / (1.0 + phi * phi) * dphi)
    }

    /// g(s) for s >= 0.
    #[inline]
    fn eval(&self, s: f64) -> f64 {
        let u = s * self.inv_h;
        let k = u as usize;
        if k + 1 >= self.g.len() {
            return Self::exact(self.c, self.e, self.x_peak, s).0;
        }
        let t = u - k as f64;
        let (p0, p1) = (self.g[k], self.g[k + 1]);
        let (m0, m1) = (self.dg[k] * self.h, self.dg[k + 1] * self.h);
        let t2 = t * t;
        let t3 = t2 * t;
        (2.0 * t3 - 3.0 * t2 + 1.0) * p0
            + (t3 - 2.0 * t2 + t) * m0
            + (-2.0 * t3 + 3.0 * t2) * p1
            + (t3 - t2) * m1
    }
}

/// The longitudinal and lateral shape curves of one tire model.
#[derive(Clone, Debug)]
struct Shape {
    /// Longitudinal.
    x: ShapeCurve,
    /// Lateral.
    y: ShapeCurve,
}

impl Shape {
    /// The curves of `tire`.
    fn new(tire: &TireParams) -> Self {
        let (px, py) = tire.peak_bx();
        Self {
            x: ShapeCurve::new(tire.pcx1, tire.pex1, px),
            y: ShapeCurve::new(tire.pcy1, tire.pey1, py),
        }
    }
}

const U: usize = 0;
const V: usize = 1;
const R: usize = 2;
const X: usize = 3;
const Y: usize = 4;
const PSI: usize = 5;
const OMEGA: usize = 6;
const SLIP: usize = 10;
const TORQUE: usize = 14;
/// Number of integrated states.
const NX: usize = 18;

type Vector = [f64; NX];

/// The simulated vehicle.
#[derive(Clone, Debug)]
pub struct Plant {
    mass: f64,
    yaw_inertia: f64,
    wheel_radius: f64,
    wheel_inertia: f64,
    steering_ratio: f64,
    cg_height: f64,
    wheelbase: f64,
    track: f64,
    /// [m] wheel positions relative to the CG, body x.
    pos_x: [f64; 4],
    /// [m] wheel positions relative to the CG, body y.
    pos_y: [f64; 4],
    /// [N] static load of each wheel.
    fz_static: [f64; 4],
    tire: TireParams,
    /// The tire's `B x` at its peaks (constant).
    tire_peak: (f64, f64),
    /// The tire's curve shapes against normalised slip (constant).
    shape: Shape,
    motor: Motor,
    params: PlantParams,
    /// [-] road friction under each wheel.
    mu: [f64; 4],
    state: Vector,
    /// Tire B, C, D, E at this step's loads.
    tires: [TireAtLoad; 4],
    truth: Truth,
    /// The inputs and the derivative of the last observation, reused as the next step's
    /// first RK4 stage when the inputs stay the same.
    last_eval: Option<(f64, [f64; 4], Vector)>,
}

/// Per-derivative evaluation results the observation needs.
#[derive(Clone, Copy, Default)]
struct Eval {
    fx: [f64; 4],
    fy: [f64; 4],
    kappa: [f64; 4],
    ax: f64,
    ay: f64,
}

impl Plant {
    /// A vehicle driving straight at `speed_mps` on a road of friction `mu`, wheels rolling
    /// freely, at the origin heading +x.
    pub fn new(vehicle: &VehicleParams, params: &PlantParams, mu: f64, speed_mps: f64) -> Plant {
        let a = vehicle.cg_to_front_m;
        let b = vehicle.cg_to_rear_m();
        let half = vehicle.track_m / 2.0;
        let (fz_f, fz_r) = vehicle.static_wheel_load_n();
        let mut plant = Plant {
            mass: vehicle.mass_kg,
            yaw_inertia: vehicle.yaw_inertia_kgm2,
            wheel_radius: vehicle.wheel_radius_m,
            wheel_inertia: vehicle.wheel_inertia_kgm2,
            steering_ratio: vehicle.steering_ratio,
            cg_height: vehicle.cg_height_m,
            wheelbase: vehicle.wheelbase_m,
            track: vehicle.track_m,
            pos_x: [a, a, -b, -b],
            pos_y: [half, -half, half, -half],
            fz_static: [fz_f, fz_f, fz_r, fz_r],
            tire: params.tire.clone(),
            tire_peak: params.tire.peak_bx(),
            shape: Shape::new(&params.tire),
            motor: Motor::from_vehicle(vehicle),
            params: params.clone(),
            mu: [mu; 4],
            state: [0.0; NX],
            tires: [TireAtLoad::default(); 4],
            truth: Truth::default(),
            last_eval: None,
        };
        plant.state[U] = speed_mps;
        for i in 0..4 {
            plant.state[OMEGA + i] = speed_mps / vehicle.wheel_radius_m;
        }
        plant.update_tires(0.0, 0.0);
        let e = plant.eval(&plant.state.clone(), (0.0, 1.0), &[0.0; 4], &mut [0.0; NX]);
        plant.observe(0.0, 0.0, &e);
        plant
    }

    /// [s] the integration step.
    pub fn step_s(&self) -> f64 {
        self.params.step_s
    }

    /// [-] the road's friction coefficient: the mean under the four wheels.
    pub fn mu(&self) -> f64 {
        0.25 * self.mu.iter().sum::<f64>()
    }

    /// [-] the friction under each wheel, FL, FR, RL, RR.
    pub fn wheel_mu(&self) -> &[f64; 4] {
        &self.mu
    }

    /// [m] each wheel's position ahead of the C.G. (negative: behind), FL, FR, RL, RR.
    pub fn wheel_x_m(&self) -> &[f64; 4] {
        &self.pos_x
    }

    /// Change the road's friction under every wheel, from the next step on.
    pub fn set_mu(&mut self, mu: f64) {
        self.set_wheel_mu(&[mu; 4]);
    }

    /// Change the friction under each wheel (a split or a change of surface), from the next
    /// step on; nothing to do when it is what the wheels are on already.
    pub fn set_wheel_mu(&mut self, mu: &[f64; 4]) {
        if *mu == self.mu {
            return;
        }
        self.mu = *mu;
        self.update_tires(self.truth.ax_mps2, self.truth.ay_mps2);
        self.last_eval = None;
    }

    /// The true state as of the end of the last step.
    pub fn truth(&self) -> &Truth {
        &self.truth
    }

    /// [N] rolling resistance plus aerodynamic drag at forward speed `u_mps` (opposing it).
    pub fn resistance_n(&self, u_mps: f64) -> f64 {
        // Below 0.5 m/s rolling resistance fades out linearly through standstill instead of
        // chattering (no transcendental: this runs four times per step).
        let roll = self.params.rolling_resistance * self.mass * G * (u_mps / 0.5).clamp(-1.0, 1.0);
        let drag =
            0.5 * self.params.air_density_kgpm3 * self.params.drag_area_m2 * u_mps * u_mps.abs();
        roll + drag
    }

    /// Quasi-static wheel loads from the accelerations, then the tires at those loads.
    fn update_tires(&mut self, ax: f64, ay: f64) {
        let m = self.mass;
        let h = self.cg_height;
        let d_long = m * ax * h / self.wheelbase / 2.0;
        let d_lat = m * ay * h / self.track;
        let share = self.params.lateral_transfer_front_share;
        let d_lat_f = d_lat * share;
        let d_lat_r = d_lat * (1.0 - share);
        let dz = [
            -d_long - d_lat_f,
            -d_long + d_lat_f,
            d_long - d_lat_r,
            d_long + d_lat_r,
        ];
        for (i, dz) in dz.iter().enumerate() {
            let fz = (self.fz_static[i] + dz).max(0.0);
            self.tires[i] = self.tire.at_load_with(fz, self.mu[i], self.tire_peak);
        }
    }

    /// The state derivative at `s` with the front road-wheel angle's (sin, cos) `delta` and
    /// the motor
    /// commands `cmd`; writes it into `ds` and returns forces for the observation.
    #[inline]
    fn eval(&self, s: &Vector, delta: (f64, f64), cmd: &[f64; 4], ds: &mut Vector) -> Eval {
        let (sd, cd) = delta;
        let (u, v, r) = (s[U], s[V], s[R]);
        let vmin = self.params.min_slip_speed_mps;
        let inv_sigma = 1.0 / self.params.relaxation_length_m;
        let mut e = Eval::default();
        let (mut fxb_sum, mut fyb_sum, mut mz) = (0.0, 0.0, 0.0);
        for i in 0..4 {
            let (si, ci) = if i < 2 { (sd, cd) } else { (0.0, 1.0) };
            let vx = u - r * self.pos_y[i];
            let vy = v + r * self.pos_x[i];
            let vxw = vx * ci + vy * si;
            let vyw = -vx * si + vy * ci;
            let denom = vxw.abs().max(vmin);
            let inv_denom = 1.0 / denom;
            let omega = s[OMEGA + i];
            let kappa = (omega * self.wheel_radius - vxw) * inv_denom;
            let tan_kin = -vyw * inv_denom;
            let tan_a = s[SLIP + i];
            let (fx, fy) = forces_with(&self.tires[i], &self.shape, kappa, tan_a);
            let fxb = fx * ci - fy * si;
            let fyb = fx * si + fy * ci;
            fxb_sum += fxb;
            fyb_sum += fyb;
            mz += self.pos_x[i] * fyb - self.pos_y[i] * fxb;
            let torque = s[TORQUE + i];
            ds[OMEGA + i] = (torque - fx * self.wheel_radius) / self.wheel_inertia;
            ds[SLIP + i] = denom * inv_sigma * (tan_kin - tan_a);
            ds[TORQUE + i] = self.motor.torque_rate(torque, cmd[i], omega);
            e.fx[i] = fx;
            e.fy[i] = fy;
            e.kappa[i] = kappa;
        }
        let ax = (fxb_sum - self.resistance_n(u)) / self.mass;
        let ay = fyb_sum / self.mass;
        let (sp, cp) = s[PSI].sin_cos();
        ds[U] = ax + v * r;
        ds[V] = ay - u * r;
        ds[R] = mz / self.yaw_inertia;
        ds[X] = u * cp - v * sp;
        ds[Y] = u * sp + v * cp;
        ds[PSI] = r;
        e.ax = ax;
        e.ay = ay;
        e
    }

    /// Advance one integration step ([`Plant::step_s`]) with the motor torque commands
    /// `torque_cmd_nm` (FL, FR, RL, RR, drive +) and the steering-wheel angle
    /// `steer_wheel_rad` (left +), both held over the step.
    pub fn step(&mut self, torque_cmd_nm: &[f64; 4], steer_wheel_rad: f64) {
        let h = self.params.step_s;
        let delta = steer_wheel_rad / self.steering_ratio;
        let sc = delta.sin_cos();
        let s0 = self.state;
        let mut k1 = [0.0; NX];
        let mut k2 = [0.0; NX];
        let mut k3 = [0.0; NX];
        let mut k4 = [0.0; NX];
        let mut tmp = [0.0; NX];
        // The observation at the end of the last step was evaluated at this very state with
        // these tires: with the same inputs it is this step's first stage.
        let same_inputs = self.last_eval.as_ref().is_some_and(|(d, c, _)| {
            d.to_bits() == delta.to_bits()
                && c.iter()
                    .zip(torque_cmd_nm)
                    .all(|(a, b)| a.to_bits() == b.to_bits())
        });
        match (&self.last_eval, same_inputs) {
            (Some((_, _, ds)), true) => k1 = *ds,
            _ => {
                self.eval(&s0, sc, torque_cmd_nm, &mut k1);
            }
        }
        for j in 0..NX {
            tmp[j] = s0[j] + 0.5 * h * k1[j];
        }
        self.eval(&tmp, sc, torque_cmd_nm, &mut k2);
        for j in 0..NX {
            tmp[j] = s0[j] + 0.5 * h * k2[j];
        }
        self.eval(&tmp, sc, torque_cmd_nm, &mut k3);
        for j in 0..NX {
            tmp[j] = s0[j] + h * k3[j];
        }
        let e4 = self.eval(&tmp, sc, torque_cmd_nm, &mut k4);
        for j in 0..NX {
            self.state[j] = s0[j] + h / 6.0 * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j]);
        }
        // Loads for the next step from the accelerations of the last stage (the end of this
        // step to first order): the quasi-static load transfer lags by one step.
        self.update_tires(e4.ax, e4.ay);
        let t = self.truth.t_s + h;
        let s = self.state;
        let e = self.eval(&s, sc, torque_cmd_nm, &mut tmp);
        self.last_eval = Some((delta, *torque_cmd_nm, tmp));
        self.observe(t, delta, &e);
    }

    fn observe(&mut self, t: f64, delta: f64, e: &Eval) {
        let s = &self.state;
        let tr = &mut self.truth;
        tr.t_s = t;
        tr.x_m = s[X];
        tr.y_m = s[Y];
        tr.psi_rad = s[PSI];
        tr.u_mps = s[U];
        tr.v_mps = s[V];
        tr.r_radps = s[R];
        tr.beta_rad = s[V].atan2(s[U]);
        tr.ax_mps2 = e.ax;
        tr.ay_mps2 = e.ay;
        tr.steer_road_rad = delta;
        for i in 0..4 {
            let tire = &self.tires[i];
            tr.wheel_speed_radps[i] = s[OMEGA + i];
            tr.motor_torque_nm[i] = s[TORQUE + i];
            tr.fz_n[i] = tire.fz;
            tr.fx_n[i] = e.fx[i];
            tr.fy_n[i] = e.fy[i];
            tr.fx_max_n[i] = tire.dx;
            tr.fy_max_n[i] = tire.dy;
            tr.kappa[i] = e.kappa[i];
            tr.slip_angle_rad[i] = s[SLIP + i].atan();
            tr.rho2[i] = tire.rho2(e.fx[i], e.fy[i]);
        }
    }
}
