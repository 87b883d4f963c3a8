//! The controller against a small nonlinear double-track vehicle written here, independent
//! of the controller's own model: combined-slip Magic Formula tires whose stiffness differs
//! from the controller's parameters, quasi-static load transfer, wheel spin dynamics,
//! first-order motor lag, and noisy, biased sensors. It checks what the estimator gets
//! right against the truth, and that every mode closes the loop stably with the corrected
//! signs.

#![allow(clippy::needless_range_loop)]

use tvgw::control::{Controller, ControllerParams, Inputs, Mode};
use tvgw::vehicle::{VehicleParams, G};

/// Gaussian noise from a seeded generator (Box-Muller on an LCG).
struct Noise(u64);

impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 + 0.5) / ((1u64 << 53) as f64)
    }
    fn gauss(&mut self, sigma: f64) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        sigma * (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
}

struct Plant {
    p: VehicleParams,
    mu: f64,
    u: f64,
    v: f64,
    r: f64,
    omega: [f64; 4],
    torque: [f64; 4],
    ax: f64,
    ay: f64,
    fx: [f64; 4],
    fy: [f64; 4],
    fz: [f64; 4],
}

impl Plant {
    fn new(p: &VehicleParams, u: f64, mu: f64) -> Self {
        Self {
            p: p.clone(),
            mu,
            u,
            v: 0.0,
            r: 0.0,
            omega: [u / p.wheel_radius_m; 4],
            torque: [0.0; 4],
            ax: 0.0,
            ay: 0.0,
            fx: [0.0; 4],
            fy: [0.0; 4],
            fz: [0.0; 4],
        }
    }

    fn rho2_max(&self) -> f64 {
        (0..4)
            .map(|i| (self.fx[i].powi(2) + self.fy[i].powi(2)) / (self.mu * self.fz[i]).powi(2))
            .fold(0.0, f64::max)
    }

    /// One step of `dt` with torque requests and the road-wheel angle.
    fn step(&mut self, dt: f64, req: &[f64; 4], delta: f64) {
        let p = &self.p;
        let (lf, lr, a, h, m, rw) = (
            p.cg_to_front_m,
            p.cg_to_rear_m(),
            0.5 * p.track_m,
            p.cg_height_m,
            p.mass_kg,
            p.wheel_radius_m,
        );
        let l = p.wheelbase_m;
        let (f0, r0) = p.static_wheel_load_n();
        let dlong = m * h * self.ax / (2.0 * l);
        let dlat = m * h * self.ay / p.track_m;
        // Roll stiffness 55 % front (the controller assumes the static split, 52.7 %).
        self.fz = [
            f0 - dlong - 0.55 * dlat,
            f0 - dlong + 0.55 * dlat,
            r0 + dlong - 0.45 * dlat,
            r0 + dlong + 0.45 * dlat,
        ];
        let xs = [lf, lf, -lr, -lr];
        let ys = [a, -a, a, -a];
        let mut fxb = 0.0;
        let mut fyb = 0.0;
        let mut gz = 0.0;
        for i in 0..4 {
            let d = if i < 2 { delta } else { 0.0 };
            let (s, c) = d.sin_cos();
            let vx = self.u - self.r * ys[i];
            let vy = self.v + self.r * xs[i];
            let vl = vx * c + vy * s;
            let vt = -vx * s + vy * c;
            let kappa = (self.omega[i] * rw - vl) / vl.abs().max(1.0);
            let tan_alpha = -vt / vl.abs().max(1.0);
            // Combined slip, Magic Formula B/C/E = 10 / 1.9 / 0.97 on the slip magnitude.
            let sig = (kappa * kappa + tan_alpha * tan_alpha).sqrt();
            let fz = self.fz[i].max(0.0);
            let (b, cc, e) = (10.0, 1.9, 0.97);
            let bx = b * sig;
            let f = self.mu * fz * (cc * (bx - e * (bx - bx.atan())).atan()).sin();
            let (fx, fy) = if sig > 1e-9 {
                (f * kappa / sig, f * tan_alpha / sig)
            } else {
                (0.0, 0.0)
            };
            self.fx[i] = fx;
            self.fy[i] = fy;
            let fbx = fx * c - fy * s;
            let fby = fx * s + fy * c;
            fxb += fbx;
            fyb += fby;
            gz += xs[i] * fby - ys[i] * fbx;
            // Motor lag and wheel spin.
            self.torque[i] += (req[i] - self.torque[i]) * (dt / p.motor_time_constant_s).min(1.0);
            self.omega[i] += dt * (self.torque[i] - rw * fx) / p.wheel_inertia_kgm2;
        }
        self.ax = fxb / m;
        self.ay = fyb / m;
        let udot = self.ax + self.v * self.r;
        let vdot = self.ay - self.u * self.r;
        self.u += dt * udot;
        self.v += dt * vdot;
        self.r += dt * gz / p.yaw_inertia_kgm2;
    }
}

struct Run {
    /// RMS yaw-rate error against the controller's r_d after the step [rad/s].
    rms_yaw_err: f64,
    peak_beta: f64,
    /// [-] the plant's largest tire utilisation: at most 1 whatever the controller asks,
    /// since this plant's tire saturates on its friction circle.
    peak_rho2: f64,
    /// [-] the largest utilisation the controller asked of a tire: the longitudinal force
    /// of its torque request (T / r_w) with the lateral force the tire carries, against
    /// mu Fz. Unlike `peak_rho2` this exceeds 1 when the requests leave the friction circle.
    peak_rho2_req: f64,
    max_u_err: f64,
    rms_v_err: f64,
    max_sum_err: f64,
    final_r: f64,
    final_rd: f64,
    max_solver_rel_err: f64,
    /// Cycles whose solve was checked against a dense one (the MPC modes only: the
    /// non-predictive allocation Eq 8 has no iterative or structured solve to check).
    solver_checks: usize,
}

/// A step steer: `steer_deg` at the steering wheel from t = 0.5 s, `secs` long.
fn step_steer(mode: Mode, speed_kph: f64, mu: f64, steer_deg: f64, secs: f64) -> Run {
    step_steer_with(mode, speed_kph, mu, steer_deg, secs, |t| t)
}

/// [`step_steer`] with `tamper` between the controller's torque requests and the motors
/// (clamped to the motor limit): a deliberately wrong controller, to show a check fails.
fn step_steer_with(
    mode: Mode,
    speed_kph: f64,
    mu: f64,
    steer_deg: f64,
    secs: f64,
    tamper: impl Fn([f64; 4]) -> [f64; 4],
) -> Run {
    let vp = VehicleParams::default();
    let cp = ControllerParams::default();
    let mut c = Controller::new(&vp, &cp, mode);
    let mut plant = Plant::new(&vp, speed_kph / 3.6, mu);
    let mut noise = Noise(42);
    let ts = cp.sample_time_s;
    let sub = 10;
    let mut req = [0.0; 4];
    let mut run = Run {
        rms_yaw_err: 0.0,
        peak_beta: 0.0,
        peak_rho2: 0.0,
        peak_rho2_req: 0.0,
        max_u_err: 0.0,
        rms_v_err: 0.0,
        max_sum_err: 0.0,
        final_r: 0.0,
        final_rd: 0.0,
        max_solver_rel_err: 0.0,
        solver_checks: 0,
    };
    let (mut n_err, mut n_v) = (0usize, 0usize);
    let steps = (secs / ts) as usize;
    for k in 0..steps {
        let t = k as f64 * ts;
        let sw = if t >= 0.5 {
            steer_deg.to_radians()
        } else {
            0.0
        };
        let delta = sw / vp.steering_ratio;
        for _ in 0..sub {
            plant.step(ts / sub as f64, &req, delta);
        }
        let inputs = Inputs {
            dt_s: ts,
            wheel_speed_radps: plant.omega.map(|w| w + noise.gauss(0.02)),
            steer_wheel_rad: sw + noise.gauss(0.002),
            steer_wheel_rate_radps: 0.0,
            yaw_rate_radps: plant.r + noise.gauss(0.002),
            ax_mps2: plant.ax + 0.1 + noise.gauss(0.1),
            ay_mps2: plant.ay + 0.2 + noise.gauss(0.1),
            motor_torque_nm: plant.torque,
            motor_speed_radps: plant.omega,
            motor_fault: [false; 4],
            driver_torque_nm: 0.0,
            brake_pressed: false,
            mu: Some(mu),
        };
        let out = c.step(&inputs);
        if mode == Mode::MpcCoupled && k % 25 == 0 && c.coupled_mpc().lq().n > 0 {
            // The Riccati solve of this real cycle's coupled QP against a dense solve.
            let lq = c.coupled_mpc().lq();
            let (h, g) = lq.to_dense();
            let x = h.cholesky().expect("convex").solve(&(-g));
            let mut err = 0.0f64;
            for i in 0..x.len() {
                err = err.max((lq.u[i / 4][i % 4] - x[i]).abs());
            }
            let rel = err / x.amax().max(1e-300);
            run.max_solver_rel_err = run.max_solver_rel_err.max(rel);
            run.solver_checks += 1;
        }
        if mode == Mode::Mpc && k % 25 == 0 && c.mpc_system().n > 0 {
            // The O(N) solve of this real cycle's Eq 19 against a dense Cholesky.
            let sys = c.mpc_system();
            let (a, b) = sys.to_dense();
            let x = a.cholesky().expect("Eq 19 is SPD").solve(&b);
            let mut err = 0.0f64;
            for i in 0..x.len() {
                err = err.max((sys.x[i / 4][i % 4] - x[i]).abs());
            }
            let rel = err / x.amax().max(1e-300);
            run.max_solver_rel_err = run.max_solver_rel_err.max(rel);
            run.solver_checks += 1;
        }
        for x in out.torque_nm {
            assert!(x.is_finite() && x.abs() <= vp.motor_max_torque_nm + 1e-9);
        }
        let max = vp.motor_max_torque_nm;
        req = tamper(out.torque_nm).map(|t| t.clamp(-max, max));
        for i in 0..4 {
            let fx = req[i] / vp.wheel_radius_m;
            let cap = mu * plant.fz[i].max(1.0);
            let rho2 = (fx * fx + plant.fy[i] * plant.fy[i]) / (cap * cap);
            run.peak_rho2_req = run.peak_rho2_req.max(rho2);
        }
        let e = c.estimate();
        run.max_sum_err = run.max_sum_err.max(req.iter().sum::<f64>().abs());
        run.peak_beta = run.peak_beta.max((plant.v / plant.u).atan().abs());
        run.peak_rho2 = run.peak_rho2.max(plant.rho2_max());
        if std::env::var("TVGW_DEBUG").is_ok() && k % 50 == 0 {
            eprintln!(
                "t {t:.2} u {:.3}/{:.3} v {:.3}/{:.3} b {:.3} ay {:.2} r {:.3} rd {:.3} tq {:?}",
                plant.u,
                e.u_mps,
                plant.v,
                e.v_mps,
                e.ay_bias_mps2,
                plant.ay,
                plant.r,
                out.yaw_rate_ref_radps,
                out.torque_nm.map(|x| x.round())
            );
        }
        if t > 0.2 {
            run.max_u_err = run.max_u_err.max((e.u_mps - plant.u).abs());
            run.rms_v_err += (e.v_mps - plant.v).powi(2);
            n_v += 1;
        }
        if t > 1.0 {
            run.rms_yaw_err += (plant.r - out.yaw_rate_ref_radps).powi(2);
            n_err += 1;
        }
        run.final_r = plant.r;
        run.final_rd = out.yaw_rate_ref_radps;
    }
    run.rms_yaw_err = (run.rms_yaw_err / n_err as f64).sqrt();
    run.rms_v_err = (run.rms_v_err / n_v as f64).sqrt();
    let s = c.status();
    assert_eq!(s.nonfinite_resets + s.nonfinite_inputs, 0, "{s:?}");
    run
}

#[test]
fn estimator_tracks_the_plant_in_a_step_steer() {
    let run = step_steer(Mode::Off, 80.0, 0.9, 45.0, 3.0);
    eprintln!(
        "u max err {:.3} m/s, v rms err {:.3} m/s",
        run.max_u_err, run.rms_v_err
    );
    // Speed within 0.1 m/s, lateral velocity RMS error under 0.1 m/s (beta 0.26 deg at
    // 80 km/h) while the car reaches 0.77 g at mu 0.9, with a 0.2 m/s2 lateral and a
    // 0.1 m/s2 longitudinal accelerometer bias and noisy sensors.
    assert!(run.max_u_err < 0.1, "u err {}", run.max_u_err);
    assert!(run.rms_v_err < 0.1, "v rms err {}", run.rms_v_err);
}

#[test]
fn estimator_forces_and_loads_match_the_plant_in_a_steady_turn() {
    let vp = VehicleParams::default();
    let cp = ControllerParams::default();
    let mut c = Controller::new(&vp, &cp, Mode::Off);
    let mut plant = Plant::new(&vp, 20.0, 0.9);
    let ts = cp.sample_time_s;
    let delta = 0.04;
    let mut req = [0.0; 4];
    for _ in 0..800 {
        for _ in 0..10 {
            plant.step(ts / 10.0, &req, delta);
        }
        let out = c.step(&Inputs {
            dt_s: ts,
            wheel_speed_radps: plant.omega,
            steer_wheel_rad: delta * vp.steering_ratio,
            yaw_rate_radps: plant.r,
            ax_mps2: plant.ax,
            ay_mps2: plant.ay,
            motor_torque_nm: plant.torque,
            motor_speed_radps: plant.omega,
            driver_torque_nm: 400.0,
            mu: None,
            ..Default::default()
        });
        req = out.torque_nm;
    }
    let e = c.estimate();
    assert!(plant.ay > 0.4 * G, "a real turn: ay {}", plant.ay);
    // Axle lateral forces within 3 % (the plant's steady state satisfies both balances).
    let fyf = e.fy_n[0] + e.fy_n[1];
    let fyr = e.fy_n[2] + e.fy_n[3];
    let tf = plant.fy[0] + plant.fy[1];
    let tr = plant.fy[2] + plant.fy[3];
    assert!((fyf - tf).abs() < 0.03 * tf.abs(), "front {fyf} vs {tf}");
    assert!((fyr - tr).abs() < 0.03 * tr.abs(), "rear {fyr} vs {tr}");
    // Wheel loads within 6 % (the plant's roll stiffness split, 55 % front, differs from the
    // static split the estimator assumes).
    for i in 0..4 {
        assert!(
            (e.fz_n[i] - plant.fz[i]).abs() < 0.06 * plant.fz[i],
            "Fz {i}: {:?} vs {:?}",
            e.fz_n,
            plant.fz
        );
        assert!(
            (e.fx_n[i] - plant.fx[i]).abs() < 30.0,
            "Fx {i}: {:?} vs {:?}",
            e.fx_n,
            plant.fx
        );
    }
    // No friction on the bus: the low default, raised to the friction the turn shows.
    assert!(!e.mu_from_bus);
    let shown = plant.ax.hypot(plant.ay) / G;
    assert!(shown > cp.default_mu);
    assert!((e.mu - shown).abs() < 0.03, "mu {} vs shown {shown}", e.mu);
}

/// [-] the largest requested tire utilisation allowed in the paper's step steer: the
/// friction circle itself.
const UTILISATION_LIMIT: f64 = 1.0;

#[test]
fn the_utilisation_check_fails_on_a_controller_that_overdrives_the_tires() {
    // A wrong controller: the default's corrections three times over (a gain or units error
    // in the allocation), within the motor limit. The plant's own utilisation stays at or
    // below 1 (its tire saturates), so a check on it passes; the requested one does not.
    let broken = step_steer_with(Mode::MpcCoupled, 80.0, 0.9, 45.0, 4.0, |t| {
        t.map(|x| 3.0 * x)
    });
    eprintln!(
        "broken: plant rho2 {:.3}, requested {:.3}",
        broken.peak_rho2, broken.peak_rho2_req
    );
    assert!(broken.peak_rho2 <= 1.0 + 1e-9);
    assert!(
        broken.peak_rho2_req > UTILISATION_LIMIT,
        "{}",
        broken.peak_rho2_req
    );
}

#[test]
fn every_mode_tracks_the_reference_stably_in_the_paper_step_steer() {
    // Paper Table 3: 80 km/h, mu 0.9, 45 deg at the steering wheel.
    let off = step_steer(Mode::Off, 80.0, 0.9, 45.0, 4.0);
    let mut rms = Vec::new();
    for mode in [Mode::Nonpredictive, Mode::Mpc, Mode::MpcCoupled] {
        let run = step_steer(mode, 80.0, 0.9, 45.0, 4.0);
        eprintln!(
            "{mode:?}: r {:.4} r_d {:.4} rms {:.4} (off {:.4} r {:.4}) beta {:.2} deg rho2 {:.3} \
             requested {:.3}",
            run.final_r,
            run.final_rd,
            run.rms_yaw_err,
            off.rms_yaw_err,
            off.final_r,
            run.peak_beta.to_degrees(),
            run.peak_rho2,
            run.peak_rho2_req
        );
        // Stable, and at the end closer to r_d than the passive car (Table 4's P = 15000 is
        // slow, so the transient is not faster than the passive car's). The coupled mode's
        // penalty acts on the total force from rho of about 0.8, and trades part of the
        // steady yaw-rate error for tire capacity.
        let err = (run.final_r - run.final_rd).abs();
        let off_err = (off.final_r - off.final_rd).abs();
        let share = if mode == Mode::MpcCoupled { 0.9 } else { 0.5 };
        assert!(
            err < share * off_err,
            "{mode:?}: {err} vs passive {off_err}"
        );
        // (Table 4's slow P with the stability envelope on: 0.037 rad/s for the paper's
        // modes, whose reference the envelope holds near a_y / u + c2 in the turn-in.)
        assert!(run.rms_yaw_err < 0.04, "{mode:?}: {}", run.rms_yaw_err);
        assert!(run.peak_beta < 3f64.to_radians(), "{mode:?}");
        // Torque vectoring redistributes: the sum stays at the driver's zero.
        assert!(run.max_sum_err < 1e-6, "{mode:?}: sum {}", run.max_sum_err);
        // Every torque request fits the friction circle with the lateral force the tire
        // carries (the low-level controller's purpose, Eq 20); the plant's own utilisation
        // cannot show it, its tire saturates at 1 (see the broken controller below).
        assert!(
            run.peak_rho2_req < UTILISATION_LIMIT,
            "{mode:?}: requested {}",
            run.peak_rho2_req
        );
        // Every 25th cycle of the MPC modes' solves against a dense one: 32 of the 800
        // cycles, less those before the first system: the first cycle, and the straight
        // running before the step while the IMU's offsets are learnt (no yaw control acts
        // then: docs/stability.md, "Sensor offsets"), about 0.5 s.
        let checks = if mode == Mode::Nonpredictive { 0 } else { 27 };
        assert!(
            run.solver_checks >= checks,
            "{mode:?}: {} checks",
            run.solver_checks
        );
        assert!(run.max_solver_rel_err < 1e-9, "{}", run.max_solver_rel_err);
        rms.push(run.rms_yaw_err);
    }
    // The coupled MPC (with its own P, which the faithful modes cannot use) tracks r_d
    // better than the passive car and both of the paper's modes: RMS about 0.0014 rad/s
    // against 0.013 passive and 0.021 for Table 4's tuning.
    assert!(
        rms[2] < 0.5 * off.rms_yaw_err,
        "{rms:?} vs passive {}",
        off.rms_yaw_err
    );
    assert!(rms[2] < 0.5 * rms[0].min(rms[1]), "{rms:?}");
}
