//! A friction drop in mid-corner (ours; no standard prescribes one): the car circles a
//! 100 m radius at 0.6 g on a dry road (mu 1.0), the preview driver on the line and the
//! pedal holding the speed, when the road turns to mu 0.4 (each wheel as it crosses the
//! line). The driver keeps steering for the circle and lifts off 0.5 s after the drop; the
//! friction estimator on the bus reports the new surface 1 s late, so that for a second the
//! controller is told the road is dry. Both directions.
//!
//! On mu 0.4 the car cannot hold 0.6 g: it must run wide. The criterion is that it does so
//! without spinning: peak |beta| after the drop under 5 deg.

use rayon::prelude::*;

use super::{
    circle_driver, hold_speed, peak_beta, scenario, Bench, Criterion, Run, StandardError, Test,
    BETA_STABLE_RAD,
};
use crate::sim::road::{FrictionReport, Surface};
use crate::sim::scenario::{Driver, Scenario, ScenarioName};
use crate::sim::SimError;
use crate::vehicle::{VehicleParams, G};

/// [m] radius of the circle.
pub const RADIUS_M: f64 = 100.0;
/// [m/s2] lateral acceleration before the drop.
pub const AY_MPS2: f64 = 0.6 * G;
/// [-] friction before and after the drop.
pub const MU_BEFORE: f64 = 1.0;
/// See [`MU_BEFORE`].
pub const MU_AFTER: f64 = 0.4;
/// [s] when the C.G. reaches the new surface (at the circle's speed).
pub const DROP_S: f64 = 8.0;
/// [s] the driver's reaction: lift-off after the drop.
pub const LIFT_AFTER_S: f64 = 0.5;
/// [s] how late the friction estimator reports the new surface.
pub const REPORT_DELAY_S: f64 = 1.0;
const LEAD_M: f64 = 20.0;
const AFTER_S: f64 = 5.0;

/// The friction drop in a turn towards `dir`.
pub fn scenario_drop(v: &VehicleParams, dir: f64) -> Result<Scenario, SimError> {
    let u = (AY_MPS2 * RADIUS_M).sqrt();
    let at_m = u * DROP_S;
    let driver = circle_driver(
        v,
        RADIUS_M,
        LEAD_M,
        u * (DROP_S + AFTER_S) + 100.0,
        dir,
        1.0,
    )?;
    let mut s = scenario(
        ScenarioName::FrictionDrop,
        u,
        Surface::Change {
            before: MU_BEFORE,
            after: MU_AFTER,
            at_m,
        },
        DROP_S + AFTER_S,
        Driver::Preview(driver),
        hold_speed(v, u, Some((DROP_S + LIFT_AFTER_S, 0.0))),
    );
    s.friction_report = FrictionReport::Late(REPORT_DELAY_S);
    Ok(s)
}

/// Both directions.
pub fn run(bench: &Bench) -> Result<Vec<Run>, StandardError> {
    [1.0, -1.0]
        .par_iter()
        .map(|&dir| {
            let r = bench.run(scenario_drop(&bench.vehicle, dir)?)?;
            let side = if dir > 0.0 { "left" } else { "right" };
            let mut run = Run::new(
                Test::FrictionDrop,
                format!("mu {MU_BEFORE:.1} to {MU_AFTER:.1} at 0.6 g"),
                format!("friction drop {side}"),
            );
            let after = peak_beta(&r.rows, DROP_S - 0.5);
            let before = r
                .rows
                .iter()
                .filter(|row| row.t_s < DROP_S - 0.5)
                .fold(0.0, |m: f64, row| m.max(row.truth.beta_rad.abs()));
            run.peak_beta_rad = before.max(after);
            run.stable = after <= BETA_STABLE_RAD;
            run.metrics = vec![
                ("peak_beta_deg", run.peak_beta_rad.to_degrees()),
                ("peak_beta_before_deg", before.to_degrees()),
            ];
            run.criteria.push(Criterion::at_most(
                "peak |beta| after the drop",
                after.to_degrees(),
                BETA_STABLE_RAD.to_degrees(),
                "deg",
            ));
            Ok(run)
        })
        .collect()
}
