//! ISO 3888-2:2011, the severe lane change (obstacle avoidance), on the course of
//! [`crate::sim::scenario::Course::iso3888_2`], coasting through the gates.
//!
//! * **Limit**: the highest entry speed at which the car passes, found by bisection to
//!   1 km/h between 30 km/h (which every car passes) and 90 km/h (which none does). A speed
//!   passes when one of the driver's attempts (the preview driver at 0.4-1.0 s, as a test
//!   driver gets several runs) keeps every wheel inside every gate with a peak |beta| under
//!   5 deg. Criterion: at least 97 % of the course's bound, the fastest pass any car, driver
//!   or controller could make on that friction (tests/dlc_geometric_bound.rs).
//! * **Stability**: every attempt at 40-70 km/h in 5 km/h steps, in the lanes or not, must
//!   keep its peak |beta| under 5 deg: the driver may miss the cones past the limit, the car
//!   must not slide out of control.
//!
//! Both on mu 0.75 (the paper's Table 5) and mu 0.5.

use rayon::prelude::*;

use super::{judge_beta, Bench, Criterion, Run, StandardError, Test, BETA_STABLE_RAD};
use crate::sim::closed_loop::Summary;
use crate::sim::scenario::{Scenario, ScenarioName, ScenarioOptions, DLC_ENTRY_X_M};

/// The frictions of the lane change.
pub const MUS: [f64; 2] = [0.75, 0.5];
/// [s] the driver's attempts: preview windows.
pub const PREVIEWS_S: [f64; 6] = [0.4, 0.5, 0.6, 0.7, 0.8, 1.0];
/// [km/h] the bisection's bracket.
pub const BRACKET_KPH: (f64, f64) = (30.0, 90.0);
/// [km/h] the stability scan's entry speeds.
pub const SCAN_KPH: [f64; 7] = [40.0, 45.0, 50.0, 55.0, 60.0, 65.0, 70.0];
/// [-] the least share of the course's bound the limit must reach.
pub const MIN_SHARE_OF_BOUND: f64 = 0.97;

/// [km/h] the fastest entry speed at which any car could pass the course on `mu`: the least
/// peak curvature of a path whose wheels clear every gate (0.0228 1/m, a linear program) and
/// the tires' lateral capacity at their static loads (tests/dlc_geometric_bound.rs checks
/// these values against its solve). NaN for a friction it was not solved for.
pub fn course_bound_kph(mu: f64) -> f64 {
    if (mu - 0.75).abs() < 1e-9 {
        65.5
    } else if (mu - 0.5).abs() < 1e-9 {
        53.4
    } else {
        f64::NAN
    }
}

/// [s] how long a lane change runs: until the rear axle is 25 m past the last gate, at least
/// 8 s.
pub fn duration_s(speed_kph: f64) -> f64 {
    ((DLC_ENTRY_X_M + 61.0 + 25.0) / (speed_kph / 3.6)).max(8.0)
}

/// The lane change at `speed_kph` on `mu` with a `preview_s` driver.
pub fn scenario(
    bench: &Bench,
    speed_kph: f64,
    mu: f64,
    preview_s: f64,
) -> Result<Scenario, StandardError> {
    let opts = ScenarioOptions {
        speed_kph: Some(speed_kph),
        mu: Some(mu),
        preview_s: Some(preview_s),
        duration_s: Some(duration_s(speed_kph)),
        ..Default::default()
    };
    Ok(Scenario::build(ScenarioName::Dlc, &bench.vehicle, opts)?)
}

/// A run passed: every wheel inside the gates, peak |beta| under 5 deg.
pub fn passed(s: &Summary) -> bool {
    s.lanes.is_some_and(|l| l.in_lanes()) && s.peak_abs_beta_rad < BETA_STABLE_RAD
}

/// Whether some attempt passes at `speed_kph` on `mu` (stops at the first that does).
fn passes(bench: &Bench, speed_kph: f64, mu: f64) -> Result<bool, StandardError> {
    for &pv in &PREVIEWS_S {
        if passed(&bench.run(scenario(bench, speed_kph, mu, pv)?)?.summary) {
            return Ok(true);
        }
    }
    Ok(false)
}

/// [km/h] the limit on `mu` by bisection to 1 km/h (NaN when the bracket's low end fails,
/// the high end when it passes), and the speeds tried.
pub fn limit_kph(bench: &Bench, mu: f64) -> Result<(f64, Vec<f64>), StandardError> {
    let (mut lo, mut hi) = BRACKET_KPH;
    let mut tried = vec![lo];
    if !passes(bench, lo, mu)? {
        return Ok((f64::NAN, tried));
    }
    tried.push(hi);
    if passes(bench, hi, mu)? {
        return Ok((hi, tried));
    }
    while hi - lo > 1.0 {
        let mid = (0.5 * (lo + hi)).round();
        tried.push(mid);
        if passes(bench, mid, mu)? {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok((lo, tried))
}

/// The limit on each friction of [`MUS`].
pub fn run_limits(bench: &Bench) -> Result<Vec<Run>, StandardError> {
    MUS.par_iter()
        .map(|&mu| {
            let (limit, tried) = limit_kph(bench, mu)?;
            let mut run = Run::new(
                Test::LaneChange,
                format!("mu {mu:.2}"),
                format!("iso3888 limit mu {mu:.2}"),
            );
            let bound = course_bound_kph(mu);
            run.metrics = vec![
                ("limit_kph", limit),
                ("bound_kph", bound),
                ("runs", tried.len() as f64),
            ];
            run.criteria.push(Criterion::at_least(
                "limit / course bound",
                100.0 * limit / bound,
                100.0 * MIN_SHARE_OF_BOUND,
                "%",
            ));
            Ok(run)
        })
        .collect()
}

/// Every attempt of the stability scan on each friction of [`MUS`].
pub fn run_stability(bench: &Bench) -> Result<Vec<Run>, StandardError> {
    let mut jobs = Vec::new();
    for &mu in &MUS {
        for &v in &SCAN_KPH {
            for &pv in &PREVIEWS_S {
                jobs.push((mu, v, pv));
            }
        }
    }
    jobs.par_iter()
        .map(|&(mu, v, pv)| {
            let r = bench.run(scenario(bench, v, mu, pv)?)?;
            let run = Run::new(
                Test::LaneChangeStability,
                format!("mu {mu:.2}"),
                format!("iso3888 mu {mu:.2} {v:.0} km/h preview {pv:.1} s"),
            );
            let mut run = judge_beta(run, &r.rows, BETA_STABLE_RAD);
            run.metrics.push(("speed_kph", v));
            run.metrics
                .push(("in_lanes", f64::from(u8::from(passed(&r.summary)))));
            run.metrics.push((
                "rms_yaw_err_degps",
                r.summary.rms_yaw_err_radps.to_degrees(),
            ));
            Ok(run)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_and_durations() {
        assert_eq!(course_bound_kph(0.75), 65.5);
        assert!(course_bound_kph(0.6).is_nan());
        // 136 m at 60 km/h: 8.16 s; at 90 km/h at least 8 s.
        assert!((duration_s(60.0) - 136.0 / (60.0 / 3.6)).abs() < 1e-9);
        assert_eq!(duration_s(90.0), 8.0);
    }
}
