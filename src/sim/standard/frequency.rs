//! ISO 7401:2011, lateral transient response in the frequency domain: the yaw rate's gain
//! and phase against the steering-wheel angle, from 0.2 to 2 Hz, at 80 km/h (held by the
//! pedal) on a dry road.
//!
//! The input is a frequency sweep (ISO 7401's continuous-sinusoidal method run as one
//! exponential chirp, 0.2 to 2 Hz over 15 s, tapered over its last half second) of the
//! amplitude of the 4 m/s2 step, followed by 3 s straight ahead so that the response dies
//! out. Input and output start and end at rest, so the ratio of their Fourier transforms,
//! taken over the whole record at each frequency of interest, is the transfer function of
//! the (linearised) car: H(f) = R(f) / Delta(f).
//!
//! Figures (ISO 7401 clause 11): the gain at 0.2 Hz (close to the steady state), the
//! resonance (the gain's peak over it) and the phase lag at 1 Hz. ISO 7401 sets no limits;
//! ours: the controller makes the car neither lag more at 1 Hz (by more than 1 deg) nor
//! resonate more (by more than 0.02) than the passive car.

use super::step_steer::iso_amplitude_deg;
use super::{
    hold_speed, peak_beta, profile, scenario, Bench, Context, Criterion, Run, StandardError, Test,
};
use crate::sim::road::Surface;
use crate::sim::scenario::{Scenario, ScenarioName};
use crate::sim::trace::TraceRow;
use crate::sim::SimError;
use crate::vehicle::VehicleParams;

/// [m/s] test speed, 80 km/h.
pub const SPEED_MPS: f64 = 80.0 / 3.6;
/// [Hz] the sweep's first and last frequency.
pub const F0_HZ: f64 = 0.2;
/// See [`F0_HZ`].
pub const F1_HZ: f64 = 2.0;
/// [s] the sweep's length.
pub const SWEEP_S: f64 = 15.0;
const T0_S: f64 = 1.0;
const TAIL_S: f64 = 3.0;
const TAPER_S: f64 = 0.5;
/// [deg] the phase lag at 1 Hz may exceed the passive car's by this much.
pub const LAG_TOLERANCE_DEG: f64 = 1.0;
/// [-] the resonance ratio may exceed the passive car's by this much.
pub const RATIO_TOLERANCE: f64 = 0.02;

/// [-] the sweep's shape at `t` after its start (amplitude 1).
pub fn chirp(t: f64) -> f64 {
    if !(0.0..=SWEEP_S).contains(&t) {
        return 0.0;
    }
    let ln_k = (F1_HZ / F0_HZ).ln();
    let phase =
        2.0 * std::f64::consts::PI * F0_HZ * SWEEP_S / ln_k * ((ln_k * t / SWEEP_S).exp() - 1.0);
    let taper = ((SWEEP_S - t) / TAPER_S).min(1.0);
    let w = 0.5 - 0.5 * (std::f64::consts::PI * taper).cos();
    phase.sin() * w
}

/// The sweep of amplitude `amp_deg` on `mu`.
pub fn scenario_sweep(v: &VehicleParams, amp_deg: f64, mu: f64) -> Result<Scenario, SimError> {
    let n = (SWEEP_S / 0.005).round() as usize;
    let mut pts = vec![(0.0, 0.0)];
    pts.extend((0..=n).map(|k| {
        let t = k as f64 * 0.005;
        (T0_S + t, amp_deg * chirp(t))
    }));
    Ok(scenario(
        ScenarioName::FrequencySweep,
        SPEED_MPS,
        Surface::Uniform(mu),
        T0_S + SWEEP_S + TAIL_S,
        profile(&pts, "frequency-sweep")?,
        hold_speed(v, SPEED_MPS, None),
    ))
}

/// The transfer function from `x` to `y` (both sampled at the rows' times) at `f_hz`:
/// (gain, phase [deg]) from the ratio of their Fourier transforms over the record.
pub fn transfer(
    rows: &[TraceRow],
    f_hz: f64,
    x: impl Fn(&TraceRow) -> f64,
    y: impl Fn(&TraceRow) -> f64,
) -> (f64, f64) {
    let w = 2.0 * std::f64::consts::PI * f_hz;
    let (mut xr, mut xi, mut yr, mut yi) = (0.0, 0.0, 0.0, 0.0);
    for r in rows {
        let (s, c) = (w * r.t_s).sin_cos();
        let (a, b) = (x(r), y(r));
        xr += a * c;
        xi -= a * s;
        yr += b * c;
        yi -= b * s;
    }
    // H = Y / X.
    let den = xr * xr + xi * xi;
    let hr = (yr * xr + yi * xi) / den;
    let hi = (yi * xr - yr * xi) / den;
    (hr.hypot(hi), hi.atan2(hr).to_degrees())
}

/// [Hz] the frequencies of the Bode plot: 0.2 to 2 Hz, ten per decade.
pub fn frequencies() -> Vec<f64> {
    (0..=10)
        .map(|j| F0_HZ * 10f64.powf(j as f64 / 10.0))
        .collect()
}

/// The sweep, its Bode points and criteria.
pub fn run(bench: &Bench, ctx: &Context) -> Result<Vec<Run>, StandardError> {
    let amp = iso_amplitude_deg(ctx.a_deg);
    let r = bench.run(scenario_sweep(&bench.vehicle, amp, 1.0)?)?;
    let steer = |r: &TraceRow| r.steer_wheel_rad.to_degrees();
    let yaw = |r: &TraceRow| r.truth.r_radps.to_degrees();
    let key = "iso7401 frequency response".to_string();
    let mut run = Run::new(
        Test::FrequencyResponse,
        "80 km/h, mu 1.00".into(),
        key.clone(),
    );
    run.curve = frequencies()
        .into_iter()
        .map(|f| {
            let (g, p) = transfer(&r.rows, f, steer, yaw);
            [f, g, p]
        })
        .collect();
    let g_low = run.curve[0][1];
    let g_peak = run.curve.iter().map(|p| p[1]).fold(0.0, f64::max);
    let (_, phase_1hz) = transfer(&r.rows, 1.0, steer, yaw);
    let ratio = g_peak / g_low;
    let lag = -phase_1hz;
    run.peak_beta_rad = peak_beta(&r.rows, 0.0);
    run.metrics = vec![
        ("gain_0_2hz", g_low),
        ("resonance_ratio", ratio),
        ("lag_1hz_deg", lag),
        ("peak_beta_deg", run.peak_beta_rad.to_degrees()),
    ];
    let passive_lag = ctx.baseline_metric(&key, "lag_1hz_deg", lag);
    let passive_ratio = ctx.baseline_metric(&key, "resonance_ratio", ratio);
    run.criteria = vec![
        Criterion::at_most(
            "yaw-rate phase lag at 1 Hz",
            lag,
            passive_lag + LAG_TOLERANCE_DEG,
            "deg",
        ),
        Criterion::at_most(
            "yaw-rate resonance (peak / 0.2 Hz gain)",
            ratio,
            passive_ratio + RATIO_TOLERANCE,
            "-",
        ),
    ];
    Ok(vec![run])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transfer_of_a_known_first_order_lag() {
        // y' = (x - y) / tau driven by the chirp: gain 1 / sqrt(1 + (w tau)^2), phase
        // -atan(w tau).
        let tau = 0.1;
        let dt = 0.005;
        let (mut y, mut x_prev) = (0.0, 0.0);
        let rows: Vec<TraceRow> = (0..((SWEEP_S + 4.0) / dt) as usize)
            .map(|k| {
                let t = k as f64 * dt;
                let x = chirp(t);
                // Exact discretisation of the lag with the previous x held over the step.
                y = x_prev + (y - x_prev) * (-dt / tau).exp();
                x_prev = x;
                let mut r = TraceRow {
                    t_s: t,
                    steer_wheel_rad: x,
                    ..TraceRow::default()
                };
                r.truth.r_radps = y;
                r
            })
            .collect();
        for f in [0.3, 1.0, 1.8] {
            let (g, p) = transfer(&rows, f, |r| r.steer_wheel_rad, |r| r.truth.r_radps);
            let wt = 2.0 * std::f64::consts::PI * f * tau;
            assert!((g - 1.0 / (1.0 + wt * wt).sqrt()).abs() < 0.02, "{f}: {g}");
            // The held input adds half a sample of delay: 360 f dt / 2 deg.
            let expect = -wt.atan().to_degrees() - 180.0 * f * dt;
            assert!((p - expect).abs() < 1.5, "{f}: {p} vs {expect}");
        }
        assert_eq!(frequencies().len(), 11);
        assert!((frequencies()[10] - 2.0).abs() < 1e-12);
    }
}
