//! Split-mu acceleration (ours, after ISO 14512, which brakes on a split-friction road; a car
//! with a motor per wheel is as exposed when it drives away). From 20 km/h on a straight
//! road with the left wheels on mu 1.0 and the right on mu 0.3 (and the mirror image), the
//! driver asks for 4000 Nm at the wheels (full pedal: 4 x 1000 Nm) within 0.2 s and holds
//! the steering wheel straight for 4 s.
//!
//! The even split spins the low-friction wheels and pulls the car towards the high side.
//! Criteria: the car stays stable (peak |beta| under 5 deg) and the controller pulls the car
//! off its heading no more than the passive car does (heading change 3 s after the pedal, to
//! 0.5 deg).

use rayon::prelude::*;

use super::{
    peak_beta, profile, sample, scenario, Bench, Context, Criterion, Run, StandardError, Test,
    BETA_STABLE_RAD,
};
use crate::sim::pedal::{Pedal, PedalMode};
use crate::sim::road::Surface;
use crate::sim::scenario::{Scenario, ScenarioName};
use crate::sim::SimError;
use crate::vehicle::VehicleParams;

/// [m/s] initial speed, 20 km/h.
pub const SPEED_MPS: f64 = 20.0 / 3.6;
/// [-] the high and the low friction.
pub const MU_HIGH: f64 = 1.0;
/// See [`MU_HIGH`].
pub const MU_LOW: f64 = 0.3;
/// [Nm] total drive torque requested.
pub const TORQUE_NM: f64 = 4000.0;
/// [s] when the pedal goes down.
pub const PEDAL_S: f64 = 0.5;
/// [s] when the heading is read, after the pedal.
pub const HEADING_AFTER_S: f64 = 3.0;
/// [deg] the heading change may exceed the passive car's by this much.
pub const HEADING_TOLERANCE_DEG: f64 = 0.5;

/// Full pedal with the low friction under the wheels on side `low` (+1 left, -1 right).
pub fn scenario_split(v: &VehicleParams, low: f64) -> Result<Scenario, SimError> {
    let (left, right) = if low > 0.0 {
        (MU_LOW, MU_HIGH)
    } else {
        (MU_HIGH, MU_LOW)
    };
    let pedal = Pedal::new(
        PedalMode::Torque {
            from_s: PEDAL_S,
            ramp_s: 0.2,
            torque_nm: TORQUE_NM,
        },
        v.mass_kg,
        v.wheel_radius_m,
        0.0,
    );
    Ok(scenario(
        ScenarioName::SplitMu,
        SPEED_MPS,
        Surface::Split { left, right },
        PEDAL_S + 4.0,
        profile(&[(0.0, 0.0), (1.0, 0.0)], "split-mu")?,
        pedal,
    ))
}

/// Both sides.
pub fn run(bench: &Bench, ctx: &Context) -> Result<Vec<Run>, StandardError> {
    [1.0, -1.0]
        .par_iter()
        .map(|&low| {
            let r = bench.run(scenario_split(&bench.vehicle, low)?)?;
            let side = if low > 0.0 { "left" } else { "right" };
            let key = format!("split-mu low {side}");
            let mut run = Run::new(
                Test::SplitMu,
                format!("mu {MU_HIGH:.1} / {MU_LOW:.1}"),
                key.clone(),
            );
            let t = PEDAL_S + HEADING_AFTER_S;
            let heading = sample(&r.rows, t, |row| row.truth.psi_rad)
                .to_degrees()
                .abs();
            let speed = sample(&r.rows, t, |row| row.truth.u_mps) * 3.6;
            run.peak_beta_rad = peak_beta(&r.rows, 0.0);
            run.stable = run.peak_beta_rad <= BETA_STABLE_RAD;
            run.metrics = vec![
                ("heading_deg", heading),
                ("speed_kph", speed),
                ("lateral_m", sample(&r.rows, t, |row| row.truth.y_m).abs()),
                ("peak_beta_deg", run.peak_beta_rad.to_degrees()),
            ];
            let passive = ctx.baseline_metric(&key, "heading_deg", heading);
            run.criteria = vec![
                Criterion::at_most(
                    "peak |beta|",
                    run.peak_beta_rad.to_degrees(),
                    BETA_STABLE_RAD.to_degrees(),
                    "deg",
                ),
                Criterion::at_most(
                    "heading change 3 s after the pedal",
                    heading,
                    passive + HEADING_TOLERANCE_DEG,
                    "deg",
                ),
            ];
            Ok(run)
        })
        .collect()
}
