//! FMVSS 126 (49 CFR 571.126) / UN R140 Annex 3: the ESC test.
//!
//! **Slowly increasing steer** (S7.6): 80 km/h, coasting, the steering wheel turned at
//! 13.5 deg/s until the lateral acceleration passes 0.5 g, once in each direction. A is the
//! steering-wheel angle of 0.3 g: the least-squares line of lateral acceleration against
//! steering-wheel angle through the points between 0.1 g and 0.375 g (NHTSA's test procedure
//! TP-126), solved for 0.3 g; the mean of the two |A|, to 0.1 deg.
//!
//! **Sine with dwell** (S7.9): 80 km/h, coasting; a 0.7 Hz sine of amplitude `amp` whose
//! second peak is held for 500 ms: `amp sin(2 pi f t)` for t < 3/(4f), `-amp` for 500 ms, then
//! the last quarter, ending at t = 1/f + 0.5 s (completion of steer, COS). Amplitudes from
//! 1.5A in steps of 0.5A up to the larger of 6.5A and 270 deg (300 deg when 6.5A is larger
//! than that), left first and right first.
//!
//! **Criteria** (S5.2): lateral stability, the yaw rate 1.0 s after COS at most 35 % of the
//! first peak of yaw rate after the steering wheel changes sign, and 1.75 s after COS at
//! most 20 %; responsiveness, the C.G.'s lateral displacement from its initial straight path
//! 1.07 s after the beginning of steer (BOS: the steering wheel past 5 deg) at least 1.83 m
//! (GVWR up to 3500 kg) for amplitudes of 5A and more. FMVSS 126 tests on a dry road (peak
//! friction 0.9); we drive the same series on mu 1.0, 0.5 and 0.3 and judge the
//! responsiveness on the dry road only.

use rayon::prelude::*;

use super::{
    peak_beta, profile, sample, scenario, Bench, Context, Criterion, Run, StandardError, Test,
};
use crate::sim::pedal::Pedal;
use crate::sim::road::Surface;
use crate::sim::scenario::{Scenario, ScenarioName};
use crate::sim::trace::TraceRow;
use crate::sim::SimError;
use crate::vehicle::G;

/// [m/s] entry speed, 80 km/h.
pub const SPEED_MPS: f64 = 80.0 / 3.6;
/// [Hz] the sine's frequency.
pub const FREQ_HZ: f64 = 0.7;
/// [s] the dwell at the second peak.
pub const DWELL_S: f64 = 0.5;
/// [s] when the steering begins.
pub const T0_S: f64 = 1.0;
/// [deg/s] the slowly increasing steer's rate.
pub const SIS_RATE_DEGPS: f64 = 13.5;
/// [m] least lateral displacement 1.07 s after BOS (GVWR up to 3500 kg).
pub const MIN_DISPLACEMENT_M: f64 = 1.83;
/// [-] largest yaw-rate ratio 1.0 s and 1.75 s after COS.
pub const MAX_RATIO_1S: f64 = 0.35;
/// See [`MAX_RATIO_1S`].
pub const MAX_RATIO_175S: f64 = 0.20;
/// The road frictions of the series.
pub const MUS: [f64; 3] = [1.0, 0.5, 0.3];

/// [s] completion of steer, from the start of the run.
pub fn cos_s() -> f64 {
    T0_S + 1.0 / FREQ_HZ + DWELL_S
}

/// [deg] the sine with dwell's steering-wheel angle at `t` after its start, amplitude `amp`,
/// first towards `dir` (+1 left, -1 right).
pub fn swd_angle_deg(t: f64, amp: f64, dir: f64) -> f64 {
    let w = 2.0 * std::f64::consts::PI * FREQ_HZ;
    let t_dwell = 0.75 / FREQ_HZ;
    let t_end = 1.0 / FREQ_HZ + DWELL_S;
    let a = if t <= 0.0 || t >= t_end {
        0.0
    } else if t < t_dwell {
        (w * t).sin()
    } else if t < t_dwell + DWELL_S {
        -1.0
    } else {
        (w * (t - DWELL_S)).sin()
    };
    dir * amp * a
}

/// The amplitudes of one series [deg] for A = `a_deg`.
pub fn amplitudes(a_deg: f64) -> Vec<f64> {
    let last = if 6.5 * a_deg > 300.0 {
        300.0
    } else {
        (6.5 * a_deg).max(270.0)
    };
    let mut v: Vec<f64> = (3..)
        .map(|k| 0.5 * a_deg * k as f64)
        .take_while(|&x| x < last - 1e-9)
        .collect();
    v.push(last);
    v
}

/// The sine with dwell at `amp_deg`, first towards `dir`, on `mu`.
pub fn scenario_swd(amp_deg: f64, dir: f64, mu: f64) -> Result<Scenario, SimError> {
    let t_end = 1.0 / FREQ_HZ + DWELL_S;
    let n = (t_end / 0.005).round() as usize;
    let mut pts = vec![(0.0, 0.0)];
    pts.extend((0..=n).map(|k| {
        let t = k as f64 * t_end / n as f64;
        (T0_S + t, swd_angle_deg(t, amp_deg, dir))
    }));
    let driver = profile(&pts, "sine-with-dwell")?;
    Ok(scenario(
        ScenarioName::SineWithDwell,
        SPEED_MPS,
        Surface::Uniform(mu),
        cos_s() + 1.75 + 0.25,
        driver,
        Pedal::coast(),
    ))
}

/// The slowly increasing steer towards `dir` on a dry road (mu 1.0).
pub fn scenario_sis(dir: f64) -> Result<Scenario, SimError> {
    let end_deg = 60.0;
    let pts = [
        (0.0, 0.0),
        (T0_S, 0.0),
        (T0_S + end_deg / SIS_RATE_DEGPS, dir * end_deg),
    ];
    let driver = profile(&pts, "slowly-increasing-steer")?;
    Ok(scenario(
        ScenarioName::SlowlyIncreasingSteer,
        SPEED_MPS,
        Surface::Uniform(1.0),
        T0_S + end_deg / SIS_RATE_DEGPS,
        driver,
        Pedal::coast(),
    ))
}

/// [deg] A of one slowly increasing steer: the least-squares line of a_y against the
/// steering-wheel angle between 0.1 g and 0.375 g, at 0.3 g (NaN without two such points).
pub fn a_from_trace(rows: &[TraceRow], dir: f64) -> f64 {
    let (mut n, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for r in rows {
        let ay = dir * r.truth.ay_mps2;
        if (0.1 * G..=0.375 * G).contains(&ay) {
            let x = dir * r.steer_wheel_rad.to_degrees();
            n += 1.0;
            sx += x;
            sy += ay;
            sxx += x * x;
            sxy += x * ay;
        }
    }
    let den = n * sxx - sx * sx;
    if n < 2.0 || den.abs() < 1e-12 {
        return f64::NAN;
    }
    let k = (n * sxy - sx * sy) / den;
    let c = (sy - k * sx) / n;
    (0.3 * G - c) / k
}

/// Both slowly increasing steers on `bench`: one run each, A as its figure `a_deg`.
pub fn slowly_increasing_steer(bench: &Bench) -> Result<Vec<Run>, StandardError> {
    [1.0, -1.0]
        .iter()
        .map(|&dir| {
            let r = bench.run(scenario_sis(dir)?)?;
            let side = if dir > 0.0 { "left" } else { "right" };
            let mut run = Run::new(
                Test::SlowlyIncreasingSteer,
                "mu 1.00".into(),
                format!("sis {side}"),
            );
            run.peak_beta_rad = peak_beta(&r.rows, 0.0);
            run.metrics.push(("a_deg", a_from_trace(&r.rows, dir)));
            Ok(run)
        })
        .collect()
}

/// [deg] A of the slowly increasing steers: the mean |A|, to 0.1 deg.
pub fn a_of(sis: &[Run]) -> f64 {
    let v: Vec<f64> = sis
        .iter()
        .map(|r| r.metric("a_deg").abs())
        .filter(|a| a.is_finite())
        .collect();
    if v.is_empty() {
        return f64::NAN;
    }
    (v.iter().sum::<f64>() / v.len() as f64 * 10.0).round() / 10.0
}

/// The figures and criteria of one sine with dwell (`amp_deg` towards `dir` on `mu`, A =
/// `a_deg`) from its trace.
pub fn judge(rows: &[TraceRow], amp_deg: f64, dir: f64, a_deg: f64, mu: f64) -> Run {
    let side = if dir > 0.0 { "left" } else { "right" };
    let mut run = Run::new(
        Test::SineWithDwell,
        format!("mu {mu:.2}"),
        format!("swd mu {mu:.2} {side} {amp_deg:.1} deg"),
    );
    let cos = cos_s();
    let reversal = T0_S + 0.5 / FREQ_HZ;
    let r_second = |r: &TraceRow| -dir * r.truth.r_radps;
    let peak = rows
        .iter()
        .filter(|r| r.t_s >= reversal && r.t_s <= cos)
        .map(r_second)
        .fold(0.0, f64::max);
    let ratio = |t: f64| sample(rows, t, r_second) / peak;
    let (r1, r175) = (ratio(cos + 1.0), ratio(cos + 1.75));
    let bos = rows
        .iter()
        .find(|r| dir * r.steer_wheel_rad.to_degrees() >= 5.0)
        .map_or(f64::NAN, |r| r.t_s);
    let disp = dir * sample(rows, bos + 1.07, |r| r.truth.y_m);
    run.peak_beta_rad = peak_beta(rows, 0.0);
    run.stable = r1 <= MAX_RATIO_1S && r175 <= MAX_RATIO_175S;
    run.metrics = vec![
        ("amplitude_deg", amp_deg),
        ("ratio_1s_pct", 100.0 * r1),
        ("ratio_175s_pct", 100.0 * r175),
        ("displacement_m", disp),
        ("peak_beta_deg", run.peak_beta_rad.to_degrees()),
    ];
    run.criteria.push(Criterion::at_most(
        "yaw rate 1.0 s after COS / peak",
        100.0 * r1,
        100.0 * MAX_RATIO_1S,
        "%",
    ));
    run.criteria.push(Criterion::at_most(
        "yaw rate 1.75 s after COS / peak",
        100.0 * r175,
        100.0 * MAX_RATIO_175S,
        "%",
    ));
    if mu >= 0.9 && amp_deg >= 5.0 * a_deg - 1e-6 {
        run.criteria.push(Criterion::at_least(
            "lateral displacement 1.07 s after BOS (from 5A)",
            disp,
            MIN_DISPLACEMENT_M,
            "m",
        ));
    }
    run
}

/// The whole series on every friction of [`MUS`], both directions.
pub fn run(bench: &Bench, ctx: &Context) -> Result<Vec<Run>, StandardError> {
    let mut jobs = Vec::new();
    for &mu in &MUS {
        for dir in [1.0, -1.0] {
            for amp in amplitudes(ctx.a_deg) {
                jobs.push((mu, dir, amp));
            }
        }
    }
    jobs.par_iter()
        .map(|&(mu, dir, amp)| {
            let r = bench.run(scenario_swd(amp, dir, mu)?)?;
            Ok(judge(&r.rows, amp, dir, ctx.a_deg, mu))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_profile_is_the_standard_sine_with_dwell() {
        let (a, d) = (100.0, 1.0);
        assert_eq!(swd_angle_deg(0.0, a, d), 0.0);
        // First peak at 1/(4f), second peak (held) from 3/(4f) for 500 ms.
        assert!((swd_angle_deg(0.25 / FREQ_HZ, a, d) - 100.0).abs() < 1e-9);
        assert!((swd_angle_deg(0.75 / FREQ_HZ + 0.01, a, d) + 100.0).abs() < 1e-9);
        assert!((swd_angle_deg(0.75 / FREQ_HZ + 0.49, a, d) + 100.0).abs() < 1e-9);
        // Back to zero at 1/f + 0.5 s, and to the right first with dir -1.
        assert!(swd_angle_deg(1.0 / FREQ_HZ + 0.5 - 1e-6, a, d).abs() < 1e-3);
        assert_eq!(swd_angle_deg(1.0 / FREQ_HZ + 0.6, a, d), 0.0);
        assert!((swd_angle_deg(0.25 / FREQ_HZ, a, -1.0) + 100.0).abs() < 1e-9);
        assert!((cos_s() - (1.0 + 1.0 / 0.7 + 0.5)).abs() < 1e-12);
    }

    #[test]
    fn amplitude_series_follows_fmvss_126() {
        // A = 20: 30, 40, ..., 270 (6.5A = 130 < 270): 25 runs per direction.
        let v = amplitudes(20.0);
        assert_eq!(v.len(), 25);
        assert_eq!((v[0], v[1], v[24]), (30.0, 40.0, 270.0));
        // A = 50: 6.5A = 325 > 300: the last run is 300 deg.
        let v = amplitudes(50.0);
        assert_eq!(v.last(), Some(&300.0));
        assert_eq!(v[v.len() - 2], 275.0);
        // A = 45: 6.5A = 292.5, the larger of that and 270.
        assert_eq!(amplitudes(45.0).last(), Some(&292.5));
    }

    fn trace(f: impl Fn(f64) -> (f64, f64, f64)) -> Vec<TraceRow> {
        (0..1200)
            .map(|k| {
                let t = k as f64 * 0.005;
                let (steer, r, y) = f(t);
                let mut row = TraceRow {
                    t_s: t,
                    steer_wheel_rad: steer.to_radians(),
                    ..TraceRow::default()
                };
                row.truth.r_radps = r;
                row.truth.y_m = y;
                row
            })
            .collect()
    }

    #[test]
    fn criteria_by_hand() {
        let cos = cos_s();
        // Left first: steering as the profile, yaw rate peaking at -0.5 rad/s in the second
        // lobe and decaying linearly to zero 2 s after COS; the car 2 m left after 1.07 s.
        let rows = trace(|t| {
            let steer = swd_angle_deg(t - T0_S, 150.0, 1.0);
            let r = if t < T0_S + 1.0 {
                0.0
            } else if t <= cos {
                -0.5
            } else {
                -0.5 * (1.0 - (t - cos) / 2.0).max(0.0)
            };
            (steer, r, 2.0 * (t - T0_S).max(0.0) / 1.0)
        });
        let run = judge(&rows, 150.0, 1.0, 20.0, 1.0);
        // 1 s after COS: 50 %, 1.75 s: 12.5 %.
        assert!((run.metric("ratio_1s_pct") - 50.0).abs() < 0.3, "{run:?}");
        assert!((run.metric("ratio_175s_pct") - 12.5).abs() < 0.3);
        assert!(!run.stable && !run.passed());
        // BOS at 5 deg of a 150 deg sine: asin(5/150) / (2 pi 0.7) after T0; then 1.07 s.
        let bos = T0_S + (5.0f64 / 150.0).asin() / (2.0 * std::f64::consts::PI * FREQ_HZ);
        let disp = run.metric("displacement_m");
        assert!((disp - 2.0 * (bos + 1.07 - T0_S)).abs() < 0.02, "{disp}");
        assert_eq!(run.criteria.len(), 3);
        // Below 5A, or on a wet road, no responsiveness criterion.
        assert_eq!(judge(&rows, 90.0, 1.0, 20.0, 1.0).criteria.len(), 2);
        assert_eq!(judge(&rows, 150.0, 1.0, 20.0, 0.5).criteria.len(), 2);
    }

    #[test]
    fn a_is_the_regression_at_three_tenths_of_g() {
        // a_y = 0.15 m/s2 per deg of steering plus an offset: A = (0.3 g - 0.2) / 0.15.
        let rows = trace(|t| {
            let steer = 13.5 * (t - 1.0).max(0.0);
            (steer, 0.0, 0.0)
        });
        let rows: Vec<TraceRow> = rows
            .into_iter()
            .map(|mut r| {
                r.truth.ay_mps2 = 0.2 + 0.15 * r.steer_wheel_rad.to_degrees();
                r
            })
            .collect();
        let a = a_from_trace(&rows, 1.0);
        assert!((a - (0.3 * G - 0.2) / 0.15).abs() < 1e-9, "{a}");
        let mut sis = vec![Run::new(Test::SlowlyIncreasingSteer, "".into(), "a".into())];
        sis[0].metrics.push(("a_deg", 19.96));
        sis.push(sis[0].clone());
        sis[1].metrics[0].1 = -20.1;
        assert_eq!(a_of(&sis), 20.0);
    }
}
