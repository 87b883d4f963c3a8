//! ISO 9816:2018, power-off reactions of a vehicle in a turn: the car circles a 100 m radius
//! at a steady lateral acceleration (the preview driver on the line, the pedal holding the
//! speed), then the driver lifts off at once (the torque request to zero within 0.1 s) and
//! holds the steering wheel where it is. At 0.5 g and 0.7 g on a dry road, both directions.
//!
//! Figures (ISO 9816 clause 9), 1 s after the lift-off: the yaw-rate ratio r(t0 + 1) / r(t0)
//! (above 1: the car tucks in) and the change of sideslip. ISO 9816 sets no limits; ours: the
//! car stays stable (peak |beta| after the lift under 5 deg) and tucks in no more than the
//! passive car, or 5 % where the passive car tucks in less.

use rayon::prelude::*;

use super::{
    circle_driver, hold_speed, peak_beta, sample, scenario, Bench, Context, Criterion, Run,
    StandardError, Test, BETA_STABLE_RAD,
};
use crate::sim::road::Surface;
use crate::sim::scenario::{Driver, Scenario, ScenarioName};
use crate::sim::SimError;
use crate::vehicle::{VehicleParams, G};

/// [m] radius of the circle.
pub const RADIUS_M: f64 = 100.0;
/// [g] the lateral accelerations of the series.
pub const AY_G: [f64; 2] = [0.5, 0.7];
/// [s] when the driver lifts off.
pub const LIFT_S: f64 = 8.0;
/// [-] the tuck-in allowed where the passive car tucks in less.
pub const MAX_RATIO_FLOOR: f64 = 1.05;
const LEAD_M: f64 = 20.0;
const AFTER_S: f64 = 3.0;

/// The lift-off at `ay_g` in a turn towards `dir`.
pub fn scenario_lift(v: &VehicleParams, ay_g: f64, dir: f64) -> Result<Scenario, SimError> {
    let u = (ay_g * G * RADIUS_M).sqrt();
    let driver = circle_driver(
        v,
        RADIUS_M,
        LEAD_M,
        u * (LIFT_S + AFTER_S) + 100.0,
        dir,
        1.0,
    )?;
    Ok(scenario(
        ScenarioName::ThrottleLift,
        u,
        Surface::Uniform(1.0),
        LIFT_S + AFTER_S,
        Driver::PreviewThenHold {
            driver,
            hold_from_s: LIFT_S,
        },
        hold_speed(v, u, Some((LIFT_S, 0.0))),
    ))
}

/// Every lift-off of the series.
pub fn run(bench: &Bench, ctx: &Context) -> Result<Vec<Run>, StandardError> {
    let jobs: Vec<(f64, f64)> = AY_G.iter().flat_map(|&a| [(a, 1.0), (a, -1.0)]).collect();
    jobs.par_iter()
        .map(|&(ay_g, dir)| {
            let r = bench.run(scenario_lift(&bench.vehicle, ay_g, dir)?)?;
            let side = if dir > 0.0 { "left" } else { "right" };
            let key = format!("iso9816 {ay_g:.1} g {side}");
            let mut run = Run::new(
                Test::ThrottleLift,
                format!("{ay_g:.1} g, mu 1.00"),
                key.clone(),
            );
            let yaw = |t: f64| dir * sample(&r.rows, t, |row| row.truth.r_radps);
            let beta = |t: f64| dir * sample(&r.rows, t, |row| row.truth.beta_rad);
            let ratio = yaw(LIFT_S + 1.0) / yaw(LIFT_S);
            let d_beta = (beta(LIFT_S + 1.0) - beta(LIFT_S)).to_degrees();
            let after = peak_beta(&r.rows, LIFT_S);
            run.peak_beta_rad = peak_beta(&r.rows, 0.0);
            run.stable = after <= BETA_STABLE_RAD;
            run.metrics = vec![
                ("yaw_ratio", ratio),
                ("beta_change_deg", d_beta),
                ("peak_beta_deg", run.peak_beta_rad.to_degrees()),
            ];
            let passive = ctx.baseline_metric(&key, "yaw_ratio", ratio);
            run.criteria = vec![
                Criterion::at_most(
                    "peak |beta| after the lift-off",
                    after.to_degrees(),
                    BETA_STABLE_RAD.to_degrees(),
                    "deg",
                ),
                Criterion::at_most(
                    "yaw-rate ratio 1 s after the lift-off",
                    ratio,
                    passive.max(MAX_RATIO_FLOOR),
                    "-",
                ),
            ];
            Ok(run)
        })
        .collect()
}
