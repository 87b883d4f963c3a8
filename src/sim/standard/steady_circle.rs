//! ISO 4138:2021, steady-state circular driving, the constant-speed method: at 100 km/h
//! (held by the driver's pedal) the steering wheel is turned slowly, 4 deg/s, from straight
//! ahead to 100 deg, so that every instant is close to a steady state (quasi-steady-state
//! continuous-steer variant). Both directions on a dry road (mu 1.0).
//!
//! Figures (ISO 4138 clause 9): the understeer gradient K = d(delta)/d(a_y) - L / u^2 in the
//! linear range (0.1-0.4 g, least squares; delta the road-wheel angle, steering-wheel angle
//! over the plant's steering ratio), in deg/g; the steering-wheel angle gradient; the
//! largest lateral acceleration. ISO 4138 sets no limits. Ours: the car understeers in the
//! linear range (K >= 0: an oversteering car has a critical speed), it stays stable (peak
//! |beta| under 5 deg) as the front tires run out, and the controller keeps at least 98 %
//! of the passive car's largest lateral acceleration.

use super::{
    hold_speed, peak_beta, profile, scenario, Bench, Context, Criterion, Run, StandardError, Test,
    BETA_STABLE_RAD,
};
use crate::sim::road::Surface;
use crate::sim::scenario::{Scenario, ScenarioName};
use crate::sim::trace::TraceRow;
use crate::sim::SimError;
use crate::vehicle::{VehicleParams, G};

/// [m/s] the speed held, 100 km/h.
pub const SPEED_MPS: f64 = 100.0 / 3.6;
/// [deg/s] the steering rate.
pub const STEER_RATE_DEGPS: f64 = 4.0;
/// [deg] the last steering-wheel angle.
pub const END_DEG: f64 = 100.0;
/// [-] the least share of the passive car's largest lateral acceleration.
pub const MIN_AY_SHARE: f64 = 0.98;
const T0_S: f64 = 1.0;

/// The constant-speed steer ramp towards `dir` on `mu`.
pub fn scenario_circle(v: &VehicleParams, dir: f64, mu: f64) -> Result<Scenario, SimError> {
    let t1 = T0_S + END_DEG / STEER_RATE_DEGPS;
    let pts = [(0.0, 0.0), (T0_S, 0.0), (t1, dir * END_DEG)];
    Ok(scenario(
        ScenarioName::SteadyCircle,
        SPEED_MPS,
        Surface::Uniform(mu),
        t1,
        profile(&pts, "steady-circle")?,
        hold_speed(v, SPEED_MPS, None),
    ))
}

/// The figures of one ramp: (understeer gradient [deg/g], steering-wheel angle gradient
/// [deg/(m/s2)], largest |a_y| [m/s2]) for a car of wheelbase `l` and steering ratio `ratio`.
pub fn figures(rows: &[TraceRow], dir: f64, l: f64, ratio: f64) -> (f64, f64, f64) {
    let (mut n, mut sx, mut sy, mut sxx, mut sxy, mut su) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let mut ay_max: f64 = 0.0;
    for r in rows {
        let ay = dir * r.truth.ay_mps2;
        ay_max = ay_max.max(ay);
        if (0.1 * G..=0.4 * G).contains(&ay) {
            let x = ay;
            let y = dir * r.steer_wheel_rad;
            n += 1.0;
            sx += x;
            sy += y;
            sxx += x * x;
            sxy += x * y;
            su += r.truth.u_mps;
        }
    }
    let den = n * sxx - sx * sx;
    if n < 2.0 || den.abs() < 1e-12 {
        return (f64::NAN, f64::NAN, ay_max);
    }
    // d(steering-wheel angle)/d(a_y) [rad/(m/s2)].
    let slope = (n * sxy - sx * sy) / den;
    let u = su / n;
    let k = slope / ratio - l / (u * u);
    ((k * G).to_degrees(), slope.to_degrees(), ay_max)
}

/// Both ramps.
pub fn run(bench: &Bench, ctx: &Context) -> Result<Vec<Run>, StandardError> {
    [1.0, -1.0]
        .iter()
        .map(|&dir| {
            let r = bench.run(scenario_circle(&bench.vehicle, dir, 1.0)?)?;
            let side = if dir > 0.0 { "left" } else { "right" };
            let key = format!("iso4138 {side}");
            let mut run = Run::new(Test::SteadyCircle, "mu 1.00".into(), key.clone());
            let (k, grad, ay_max) = figures(
                &r.rows,
                dir,
                bench.vehicle.wheelbase_m,
                bench.vehicle.steering_ratio,
            );
            run.peak_beta_rad = peak_beta(&r.rows, 0.0);
            run.stable = run.peak_beta_rad <= BETA_STABLE_RAD;
            run.metrics = vec![
                ("understeer_deg_per_g", k),
                ("steer_gradient_deg_per_mps2", grad),
                ("ay_max_mps2", ay_max),
                ("peak_beta_deg", run.peak_beta_rad.to_degrees()),
            ];
            let passive = ctx.baseline_metric(&key, "ay_max_mps2", ay_max);
            run.criteria = vec![
                Criterion::at_least("understeer gradient (0.1-0.4 g)", k, 0.0, "deg/g"),
                Criterion::at_most(
                    "peak |beta|",
                    run.peak_beta_rad.to_degrees(),
                    BETA_STABLE_RAD.to_degrees(),
                    "deg",
                ),
                Criterion::at_least(
                    "largest a_y / passive car's",
                    100.0 * ay_max / passive,
                    100.0 * MIN_AY_SHARE,
                    "%",
                ),
            ];
            Ok(run)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn understeer_gradient_by_hand() {
        // delta_sw = ratio (L / u^2 + K) a_y with K = 0.002 rad/(m/s2), u = 25 m/s.
        let (l, ratio, u, k) = (2.8, 16.0, 25.0, 0.002);
        let rows: Vec<TraceRow> = (0..2000)
            .map(|i| {
                let ay = -(i as f64) * 0.005;
                let mut r = TraceRow {
                    steer_wheel_rad: ratio * (l / (u * u) + k) * ay,
                    ..TraceRow::default()
                };
                r.truth.ay_mps2 = ay;
                r.truth.u_mps = u;
                r
            })
            .collect();
        let (kg, grad, ay_max) = figures(&rows, -1.0, l, ratio);
        assert!((kg - (k * G).to_degrees()).abs() < 1e-9, "{kg}");
        assert!((grad - (ratio * (l / (u * u) + k)).to_degrees()).abs() < 1e-9);
        assert!((ay_max - 1999.0 * 0.005).abs() < 1e-9);
    }
}
