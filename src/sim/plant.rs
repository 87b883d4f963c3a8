//! The nonlinear double-track vehicle (ISO 8855: x forward, y left, z up; wheel order FL, FR,
//! RL, RR), integrated with fixed-step RK4 so that a run is repeatable bit for bit.
//!
//! States: body velocities u, v and yaw rate r; position x, y and heading psi on the ground;
//! four wheel spin rates; four relaxed lateral slips (first-order lag, relaxation length
//! sigma: `d(tan a)/dt = |Vx| / sigma (tan a_kin - tan a)`); four delivered motor torques
//! (first-order lag, see [`super::motor`]).
//!
//! Vertical loads are quasi-static: static axle loads plus longitudinal transfer
//! `m ax h / L` and lateral transfer `m ay h / w`, split between the axles by
//! `lateral_transfer_front_share`. The accelerations are those at the end of the previous
//! step (there are no roll or pitch states), held over one step, so the loads, and with them
//! the tire's B, C, D, E, are computed once per step. The end-of-step observation (true
//! forces, accelerations) doubles as the next step's first RK4 stage while the inputs stay
//! the same (they change at the 5 ms control cycle), so a step costs about four evaluations.
//!
//! Both front wheels steer by the road-wheel angle `steer_wheel / steering_ratio` (no
//! Ackermann, no compliance). Rolling resistance `f_r m g` and aerodynamic drag
//! `rho/2 CdA u|u|` act on the body. The per-step path allocates nothing.

use super::motor::Motor;
use super::tire::{Shape, TireAtLoad, TireParams};
use super::PlantParams;
use crate::vehicle::{VehicleParams, G};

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
pub const NX: usize = 18;

type Vector = [f64; NX];

/// The vehicle's true state and what its tires are doing, as of the end of the last step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Truth {
    /// [s] simulated time.
    pub t_s: f64,
    /// [m] CG position on the ground, x (start heading).
    pub x_m: f64,
    /// [m] CG position on the ground, y (left of the start heading).
    pub y_m: f64,
    /// [rad] heading, CCW +.
    pub psi_rad: f64,
    /// [m/s] forward velocity u (body x).
    pub u_mps: f64,
    /// [m/s] lateral velocity v (body y, left +).
    pub v_mps: f64,
    /// [rad/s] yaw rate r, CCW +.
    pub r_radps: f64,
    /// [rad] body sideslip angle beta = atan2(v, u).
    pub beta_rad: f64,
    /// [m/s2] longitudinal acceleration at the CG, body x (what an accelerometer reads).
    pub ax_mps2: f64,
    /// [m/s2] lateral acceleration at the CG, body y, left +.
    pub ay_mps2: f64,
    /// [rad] road-wheel angle of the front wheels, left +.
    pub steer_road_rad: f64,
    /// [rad/s] wheel spin rates, FL, FR, RL, RR.
    pub wheel_speed_radps: [f64; 4],
    /// [Nm] torque each motor delivers at its wheel, drive +.
    pub motor_torque_nm: [f64; 4],
    /// [N] vertical tire loads.
    pub fz_n: [f64; 4],
    /// [N] longitudinal tire forces in the wheel frame, drive +.
    pub fx_n: [f64; 4],
    /// [N] lateral tire forces in the wheel frame, left +.
    pub fy_n: [f64; 4],
    /// [N] longitudinal capacity mu_x Fz of each tire (the Magic Formula's D).
    pub fx_max_n: [f64; 4],
    /// [N] lateral capacity mu_y Fz of each tire.
    pub fy_max_n: [f64; 4],
    /// [-] slip ratios, drive +.
    pub kappa: [f64; 4],
    /// [rad] relaxed slip angles the tires feel, force-left +.
    pub slip_angle_rad: [f64; 4],
    /// [-] tire utilisation rho^2 (Eq 6) from true forces and true capacity.
    pub rho2: [f64; 4],
}

impl Truth {
    /// [-] rho2_max of Eq 20.
    pub fn rho2_max(&self) -> f64 {
        self.rho2.iter().copied().fold(0.0, f64::max)
    }
}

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
        // Lane-wise over the four wheels in three passes (kinematics, tire forces, derivatives)
        // rather than one wheel after another, so that the compiler can run two wheels per
        // vector instruction in the first and the last; each wheel's operations and their
        // order are those of one wheel at a time, so the results are the same bit for bit.
        let si = [sd, sd, 0.0, 0.0];
        let ci = [cd, cd, 1.0, 1.0];
        let (mut vxw, mut vyw) = ([0.0; 4], [0.0; 4]);
        let (mut denom, mut inv_denom) = ([0.0; 4], [0.0; 4]);
        let mut tan_kin = [0.0; 4];
        for i in 0..4 {
            let vx = u - r * self.pos_y[i];
            let vy = v + r * self.pos_x[i];
            vxw[i] = vx * ci[i] + vy * si[i];
            vyw[i] = -vx * si[i] + vy * ci[i];
        }
        for i in 0..4 {
            denom[i] = vxw[i].abs().max(vmin);
            inv_denom[i] = 1.0 / denom[i];
        }
        for i in 0..4 {
            e.kappa[i] = (s[OMEGA + i] * self.wheel_radius - vxw[i]) * inv_denom[i];
            tan_kin[i] = -vyw[i] * inv_denom[i];
        }
        for i in 0..4 {
            (e.fx[i], e.fy[i]) = self.tires[i].forces_with(&self.shape, e.kappa[i], s[SLIP + i]);
        }
        let (mut fxb, mut fyb) = ([0.0; 4], [0.0; 4]);
        for i in 0..4 {
            fxb[i] = e.fx[i] * ci[i] - e.fy[i] * si[i];
            fyb[i] = e.fx[i] * si[i] + e.fy[i] * ci[i];
        }
        let (mut fxb_sum, mut fyb_sum, mut mz) = (0.0, 0.0, 0.0);
        for i in 0..4 {
            fxb_sum += fxb[i];
            fyb_sum += fyb[i];
            mz += self.pos_x[i] * fyb[i] - self.pos_y[i] * fxb[i];
        }
        for i in 0..4 {
            ds[OMEGA + i] = (s[TORQUE + i] - e.fx[i] * self.wheel_radius) / self.wheel_inertia;
            ds[SLIP + i] = denom[i] * inv_sigma * (tan_kin[i] - s[SLIP + i]);
        }
        for i in 0..4 {
            ds[TORQUE + i] = self.motor.torque_rate(s[TORQUE + i], cmd[i], s[OMEGA + i]);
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

#[cfg(test)]
mod tests {
    use super::*;

    fn plant(speed: f64, mu: f64) -> Plant {
        Plant::new(
            &VehicleParams::default(),
            &PlantParams::default(),
            mu,
            speed,
        )
    }

    /// Torque per wheel that holds speed `u` against rolling resistance and drag.
    fn cruise_torque(p: &Plant, u: f64) -> [f64; 4] {
        [p.resistance_n(u) * p.wheel_radius / 4.0; 4]
    }

    #[test]
    fn straight_with_zero_steer_and_equal_torques() {
        let mut p = plant(25.0, 0.9);
        for _ in 0..5000 {
            p.step(&[150.0; 4], 0.0);
        }
        let t = p.truth();
        assert!(t.y_m.abs() < 1e-9 && t.psi_rad.abs() < 1e-12 && t.r_radps.abs() < 1e-12);
        assert!(t.u_mps > 25.0, "150 Nm per wheel accelerates: {}", t.u_mps);
        assert!(t.kappa.iter().all(|&k| k > 0.0 && k < 0.02));
    }

    #[test]
    fn coasting_decelerates_plausibly() {
        // 80 km/h, no torque: rolling resistance (0.012 g) plus drag (CdA 1.1 m2) give about
        // 0.26 m/s2; coast-down tests of SUVs show 0.2-0.4 m/s2 at this speed.
        let mut p = plant(80.0 / 3.6, 0.9);
        for _ in 0..10_000 {
            p.step(&[0.0; 4], 0.0);
        }
        let dv = 80.0 / 3.6 - p.truth().u_mps;
        let decel = dv / 10.0;
        assert!((0.2..0.35).contains(&decel), "{decel} m/s2");
        // The wheels roll freely.
        let t = p.truth();
        for w in t.wheel_speed_radps {
            assert!((w * 0.35 / t.u_mps - 1.0).abs() < 1e-3);
        }
    }

    #[test]
    fn static_loads_sum_to_weight_and_match_the_vehicle() {
        let p = plant(20.0, 0.9);
        let t = p.truth();
        let v = VehicleParams::default();
        let (f, r) = v.static_wheel_load_n();
        assert!((t.fz_n.iter().sum::<f64>() - v.mass_kg * G).abs() < 1e-6);
        assert!((t.fz_n[0] - f).abs() < 1e-6 && (t.fz_n[3] - r).abs() < 1e-6);
    }

    #[test]
    fn vehicle_defaults_are_the_tire_slope_at_static_load() {
        let v = VehicleParams::default();
        let tire = TireParams::default();
        let (f, r) = v.static_wheel_load_n();
        let cf = tire.cornering_stiffness(f);
        let cr = tire.cornering_stiffness(r);
        assert!(
            (cf / v.cornering_stiffness_front_npr - 1.0).abs() < 0.01,
            "{cf}"
        );
        assert!(
            (cr / v.cornering_stiffness_rear_npr - 1.0).abs() < 0.01,
            "{cr}"
        );
    }

    #[test]
    fn linear_range_yaw_gain_matches_the_bicycle_model() {
        let v = VehicleParams::default();
        let k = v.understeer_gradient_rad_per_mps2();
        for (kph, steer_deg) in [(40.0, 30.0), (80.0, 15.0), (120.0, 8.0)] {
            let u0: f64 = kph / 3.6;
            let mut p = plant(u0, 0.9);
            let steer = f64::to_radians(steer_deg);
            let ramp = 1000;
            for i in 0..6000 {
                let s = steer * (i.min(ramp) as f64 / ramp as f64);
                let cmd = cruise_torque(&p, p.truth().u_mps);
                p.step(&cmd, s);
            }
            let t = p.truth();
            assert!(t.ay_mps2.abs() < 0.3 * G, "ay {} at {kph} km/h", t.ay_mps2);
            let delta = steer / v.steering_ratio;
            let analytic = t.u_mps / (v.wheelbase_m + k * t.u_mps * t.u_mps);
            let gain = t.r_radps / delta;
            assert!(
                (gain / analytic - 1.0).abs() < 0.05,
                "{kph} km/h: r/delta {gain:.4} vs u/(L+Ku2) {analytic:.4}"
            );
        }
    }

    #[test]
    fn same_inputs_same_trajectory_bit_for_bit() {
        let run = || {
            let mut p = plant(26.0, 0.75);
            for i in 0..3000 {
                let s = (i as f64 * 0.003).sin() * 1.5;
                p.step(&[100.0, -100.0, 200.0, -200.0], s);
            }
            *p.truth()
        };
        let a = run();
        let b = run();
        assert_eq!(a, b);
        assert_eq!(a.x_m.to_bits(), b.x_m.to_bits());
    }

    #[test]
    fn past_the_limit_the_tires_saturate_and_rho2_stays_near_one() {
        // A big steer at 100 km/h on mu 0.5: the front saturates (plough) and rho2 of the
        // fronts reaches about 1; the lateral acceleration is bounded by the road.
        let mut p = plant(100.0 / 3.6, 0.5);
        let mut max_rho2: f64 = 0.0;
        let mut max_ay: f64 = 0.0;
        for i in 0..3000 {
            let s = f64::to_radians(120.0) * (i.min(300) as f64 / 300.0);
            p.step(&[0.0; 4], s);
            max_rho2 = max_rho2.max(p.truth().rho2_max());
            max_ay = max_ay.max(p.truth().ay_mps2.abs());
        }
        assert!(max_rho2 > 0.9 && max_rho2 <= 1.0 + 1e-9, "{max_rho2}");
        assert!(max_ay < 0.56 * G, "{max_ay}");
    }

    #[test]
    fn yaw_moment_from_torque_difference_turns_left() {
        let mut p = plant(20.0, 0.9);
        for _ in 0..1000 {
            p.step(&[-300.0, 300.0, -300.0, 300.0], 0.0);
        }
        assert!(p.truth().r_radps > 0.01, "{}", p.truth().r_radps);
    }
}
