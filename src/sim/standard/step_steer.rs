//! ISO 7401:2011, lateral transient response, step steer input: at 80 km/h (held by the
//! pedal) the steering wheel is turned within 0.1 s to the angle of a 4 m/s2 steady state
//! (from A of the slowly increasing steer, linear below 0.3 g: 4 / (0.3 g) A) and held 4 s,
//! both directions, on a dry road. Also the paper's Table 3 step (80 km/h, mu 0.9, 45 deg,
//! coasting), which the paper's and the tuning study's figures are quoted on.
//!
//! Figures (ISO 7401 clause 10), times from the instant the steering wheel is at half its
//! final angle: the yaw rate's response time (to 90 % of its steady state), its peak
//! response time and overshoot (the peak over the steady state, the mean of the last second).
//! The Table 3 step coasts at the limit (0.75 g), where the speed and with it the steady
//! state fall through the run: it is read as the tuning study reads it, t90 from the
//! reference r_d passing 10 % of its peak to r at 90 % of r_d, overshoot of r over r_d.
//! ISO 7401 sets no limits; ours: the controller answers no slower than the passive car
//! (response time at most the passive car's, to one 5 ms sample) and overshoots at most 5 %.

use super::{
    hold_speed, peak_beta, profile, scenario, Bench, Context, Criterion, Run, StandardError, Test,
};
use crate::sim::road::Surface;
use crate::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};
use crate::sim::trace::TraceRow;
use crate::sim::SimError;
use crate::vehicle::{VehicleParams, G};

/// [m/s] test speed, 80 km/h.
pub const SPEED_MPS: f64 = 80.0 / 3.6;
/// [m/s2] the steady-state lateral acceleration of the ISO step.
pub const AY_TARGET_MPS2: f64 = 4.0;
/// [%] the largest overshoot of the yaw rate.
pub const MAX_OVERSHOOT_PCT: f64 = 5.0;
const T0_S: f64 = 1.0;
const RAMP_S: f64 = 0.1;
const HOLD_S: f64 = 4.0;
/// [s] the resolution of a time read from the trace: one row.
pub const TIME_RESOLUTION_S: f64 = 0.005;

/// [deg] the ISO step's steering-wheel angle for A = `a_deg`.
pub fn iso_amplitude_deg(a_deg: f64) -> f64 {
    a_deg * AY_TARGET_MPS2 / (0.3 * G)
}

/// The ISO 7401 step of `amp_deg` towards `dir` on `mu`.
pub fn scenario_step(
    v: &VehicleParams,
    amp_deg: f64,
    dir: f64,
    mu: f64,
) -> Result<Scenario, SimError> {
    let pts = [(0.0, 0.0), (T0_S, 0.0), (T0_S + RAMP_S, dir * amp_deg)];
    Ok(scenario(
        ScenarioName::IsoStepSteer,
        SPEED_MPS,
        Surface::Uniform(mu),
        T0_S + RAMP_S + HOLD_S,
        profile(&pts, "iso-step-steer")?,
        hold_speed(v, SPEED_MPS, None),
    ))
}

/// The ISO 7401 figures of a step towards `dir`: (response time [s], peak response time
/// [s], overshoot [%], steady-state yaw rate [rad/s]).
pub fn figures(rows: &[TraceRow], dir: f64) -> (f64, f64, f64, f64) {
    let Some(last) = rows.last() else {
        return (f64::NAN, f64::NAN, f64::NAN, f64::NAN);
    };
    let final_steer = dir * last.steer_wheel_rad;
    let t_half = rows
        .iter()
        .find(|r| dir * r.steer_wheel_rad >= 0.5 * final_steer)
        .map_or(f64::NAN, |r| r.t_s);
    let late: Vec<f64> = rows
        .iter()
        .filter(|r| r.t_s >= last.t_s - 1.0)
        .map(|r| dir * r.truth.r_radps)
        .collect();
    let r_ss = late.iter().sum::<f64>() / late.len().max(1) as f64;
    let after = || rows.iter().filter(|r| r.t_s >= t_half);
    let t90 = after()
        .find(|r| dir * r.truth.r_radps >= 0.9 * r_ss)
        .map_or(f64::NAN, |r| r.t_s - t_half);
    let (t_peak, r_peak) = after().fold((f64::NAN, f64::NEG_INFINITY), |(t, m), r| {
        let x = dir * r.truth.r_radps;
        if x > m {
            (r.t_s, x)
        } else {
            (t, m)
        }
    });
    let overshoot = 100.0 * (r_peak - r_ss) / r_ss;
    (t90, t_peak - t_half, overshoot, r_ss)
}

/// The run of one step with its response time `t90` [s] and overshoot [%].
fn judge(key: String, group: &str, figs: (f64, f64, f64, f64), beta: f64, ctx: &Context) -> Run {
    let mut run = Run::new(Test::StepSteer, group.into(), key.clone());
    let (t90, t_peak, overshoot, r_ss) = figs;
    run.peak_beta_rad = beta;
    run.metrics = vec![
        ("response_time_s", t90),
        ("peak_time_s", t_peak),
        ("overshoot_pct", overshoot),
        ("steady_yaw_rate_degps", r_ss.to_degrees()),
        ("peak_beta_deg", run.peak_beta_rad.to_degrees()),
    ];
    let passive = ctx.baseline_metric(&key, "response_time_s", t90);
    run.criteria = vec![
        Criterion::at_most(
            "yaw-rate response time (90 %)",
            t90,
            passive + TIME_RESOLUTION_S,
            "s",
        ),
        Criterion::at_most("yaw-rate overshoot", overshoot, MAX_OVERSHOOT_PCT, "%"),
    ];
    run
}

/// The ISO steps in both directions and the paper's Table 3 step.
pub fn run(bench: &Bench, ctx: &Context) -> Result<Vec<Run>, StandardError> {
    let amp = iso_amplitude_deg(ctx.a_deg);
    let mut runs = Vec::new();
    for dir in [1.0, -1.0] {
        let r = bench.run(scenario_step(&bench.vehicle, amp, dir, 1.0)?)?;
        let side = if dir > 0.0 { "left" } else { "right" };
        runs.push(judge(
            format!("iso7401 step {side}"),
            "ISO, 4 m/s2, mu 1.00",
            figures(&r.rows, dir),
            peak_beta(&r.rows, 0.0),
            ctx,
        ));
    }
    let paper = Scenario::build(
        ScenarioName::StepSteer,
        &bench.vehicle,
        ScenarioOptions::default(),
    )?;
    let r = bench.run(paper)?;
    let s = &r.summary;
    runs.push(judge(
        "paper table 3 step".into(),
        "Table 3, 45 deg, mu 0.90 (against r_d)",
        (s.rise_time_s, f64::NAN, s.overshoot_pct, f64::NAN),
        s.peak_abs_beta_rad,
        ctx,
    ));
    Ok(runs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iso_figures_by_hand() {
        // Steering ramps 0 -> -20 deg over 1.0-1.1 s (half at 1.05 s); the yaw rate (to the
        // right) rises linearly to -0.22 rad/s at 1.45 s, then settles on -0.2.
        let rows: Vec<TraceRow> = (0..1000)
            .map(|k| {
                let t = k as f64 * 0.005;
                let steer = -20f64.to_radians() * ((t - 1.0) / 0.1).clamp(0.0, 1.0);
                let r = if t < 1.05 {
                    0.0
                } else if t < 1.45 {
                    -0.22 * (t - 1.05) / 0.4
                } else if t < 2.0 {
                    -0.22
                } else {
                    -0.2
                };
                let mut row = TraceRow {
                    t_s: t,
                    steer_wheel_rad: steer,
                    ..TraceRow::default()
                };
                row.truth.r_radps = r;
                row
            })
            .collect();
        let (t90, t_peak, overshoot, r_ss) = figures(&rows, -1.0);
        assert!((r_ss - 0.2).abs() < 1e-12);
        // 90 % of 0.2 = 0.18 at 0.4 * 0.18 / 0.22 = 0.327 s after the half-steer instant.
        assert!((t90 - 0.4 * 0.18 / 0.22).abs() < 0.006, "{t90}");
        assert!((t_peak - 0.4).abs() < 0.006, "{t_peak}");
        assert!((overshoot - 10.0).abs() < 1e-9, "{overshoot}");
        assert!((iso_amplitude_deg(20.0) - 20.0 * 4.0 / (0.3 * G)).abs() < 1e-12);
    }
}
