//! The figures of one closed-loop run, from its trace: the one-line summary of `tvgw
//! simulate` and the paper's table (peak sideslip, yaw-rate tracking, overshoot, rise time,
//! time at the friction limit, the cones).

use super::scenario::LaneScore;
use super::trace::TraceRow;

/// The figures of one run (the one-line summary and the paper table).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Summary {
    /// [rad] largest |beta|.
    pub peak_abs_beta_rad: f64,
    /// [-] largest rho2_max (true forces and capacity).
    pub peak_rho2_max: f64,
    /// [rad/s] RMS of r - r_d over the run.
    pub rms_yaw_err_radps: f64,
    /// [rad/s] RMS of r - r_d over the last 3 s (after the transient).
    pub rms_yaw_err_settled_radps: f64,
    /// [rad/s] largest |r - r_d|.
    pub peak_yaw_err_radps: f64,
    /// [%] largest excess of r over r_d in r_d's direction, relative to the peak |r_d|.
    pub overshoot_pct: f64,
    /// [rad/s] largest |r_d|.
    pub peak_abs_yaw_ref_radps: f64,
    /// [s] rise time: from r_d first exceeding 10 % of its peak to r first reaching 90 % of
    /// r_d (NaN when it never does). For a step steer, the yaw response's t90.
    pub rise_time_s: f64,
    /// [s] time with rho2_max >= 0.95: some tire at (or sliding past) its friction limit.
    pub time_saturated_s: f64,
    /// [m/s] speed at the end.
    pub final_speed_mps: f64,
    /// The cones (scenarios with a course only).
    pub lanes: Option<LaneScore>,
}

impl Summary {
    /// The figures of a logged run; `lanes` for scenarios with cones.
    pub fn of(rows: &[TraceRow], lanes: Option<LaneScore>) -> Summary {
        let mut s = Summary {
            lanes,
            ..Summary::default()
        };
        let t_end = rows.last().map_or(0.0, |r| r.t_s);
        let (mut sq, mut n, mut sq_late, mut n_late) = (0.0, 0usize, 0.0, 0usize);
        let mut excess: f64 = 0.0;
        let dt = if rows.len() > 1 {
            rows[1].t_s - rows[0].t_s
        } else {
            0.0
        };
        for r in rows {
            let t = &r.truth;
            s.peak_abs_beta_rad = s.peak_abs_beta_rad.max(t.beta_rad.abs());
            s.peak_rho2_max = s.peak_rho2_max.max(t.rho2_max());
            if t.rho2_max() >= 0.95 {
                s.time_saturated_s += dt;
            }
            let rd = r.yaw_rate_ref_radps;
            if !rd.is_finite() {
                continue;
            }
            let e = t.r_radps - rd;
            sq += e * e;
            n += 1;
            if r.t_s >= t_end - 3.0 {
                sq_late += e * e;
                n_late += 1;
            }
            s.peak_yaw_err_radps = s.peak_yaw_err_radps.max(e.abs());
            s.peak_abs_yaw_ref_radps = s.peak_abs_yaw_ref_radps.max(rd.abs());
            if rd.abs() > 1e-3 {
                excess = excess.max(t.r_radps * rd.signum() - rd.abs());
            }
        }
        s.rms_yaw_err_radps = if n > 0 { (sq / n as f64).sqrt() } else { 0.0 };
        s.rms_yaw_err_settled_radps = if n_late > 0 {
            (sq_late / n_late as f64).sqrt()
        } else {
            0.0
        };
        s.overshoot_pct = if s.peak_abs_yaw_ref_radps > 1e-3 {
            100.0 * excess / s.peak_abs_yaw_ref_radps
        } else {
            0.0
        };
        s.final_speed_mps = rows.last().map_or(0.0, |r| r.truth.u_mps);
        s.rise_time_s = f64::NAN;
        let peak = s.peak_abs_yaw_ref_radps;
        if peak > 1e-3 {
            let start = rows
                .iter()
                .find(|r| r.yaw_rate_ref_radps.abs() > 0.1 * peak)
                .map(|r| r.t_s);
            if let Some(t0) = start {
                s.rise_time_s = rows
                    .iter()
                    .filter(|r| r.t_s >= t0 && r.yaw_rate_ref_radps.abs() > 0.1 * peak)
                    .find(|r| {
                        r.truth.r_radps * r.yaw_rate_ref_radps.signum()
                            >= 0.9 * r.yaw_rate_ref_radps.abs()
                    })
                    .map_or(f64::NAN, |r| r.t_s - t0);
            }
        }
        s
    }

    /// One line for a terminal.
    pub fn line(&self) -> String {
        let lanes = match &self.lanes {
            None => String::new(),
            Some(l) if l.in_lanes() => ", in lanes".into(),
            Some(l) if !l.reached_end => ", did not reach the last gate".into(),
            Some(l) => format!(
                ", left the lanes (first in section {} at {:.2} s, worst {:.2} m out)",
                l.first_violation.map_or(0, |v| v.1),
                l.first_violation.map_or(0.0, |v| v.0),
                l.worst_excursion_m
            ),
        };
        format!(
            "peak |beta| {:.2} deg, peak rho2_max {:.3}, RMS yaw-rate error {:.2} deg/s \
             (peak {:.2}, overshoot {:.1} %, t90 {}), {:.2} s saturated{lanes}",
            self.peak_abs_beta_rad.to_degrees(),
            self.peak_rho2_max,
            self.rms_yaw_err_radps.to_degrees(),
            self.peak_yaw_err_radps.to_degrees(),
            self.overshoot_pct,
            if self.rise_time_s.is_finite() {
                format!("{:.2} s", self.rise_time_s)
            } else {
                "-".into()
            },
            self.time_saturated_s,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::plant::Truth;

    fn row(t: f64, r: f64, r_ref: f64, rho2: f64) -> TraceRow {
        let mut truth = Truth {
            r_radps: r,
            u_mps: 20.0,
            v_mps: -0.5,
            ..Truth::default()
        };
        truth.rho2 = [rho2, 0.0, 0.0, 0.0];
        truth.beta_rad = truth.v_mps.atan2(truth.u_mps);
        TraceRow {
            t_s: t,
            truth,
            yaw_rate_ref_radps: r_ref,
            ..TraceRow::default()
        }
    }

    #[test]
    fn summary_figures_of_a_known_response() {
        // Reference steps to 0.2 rad/s at 1 s; the yaw rate ramps to 0.22 by 1.5 s, then
        // settles on the reference; the tire is saturated for 0.1 s.
        let rows: Vec<TraceRow> = (0..=1200)
            .map(|k| {
                let t = k as f64 * 0.005;
                let rd = if t >= 1.0 { 0.2 } else { 0.0 };
                let r = if t < 1.0 {
                    0.0
                } else if t < 1.5 {
                    0.22 * (t - 1.0) / 0.5
                } else if t < 2.0 {
                    0.22
                } else {
                    0.2
                };
                let rho2 = if (1.5..1.6).contains(&t) { 0.97 } else { 0.5 };
                row(t, r, rd, rho2)
            })
            .collect();
        let s = Summary::of(&rows, None);
        assert!((s.overshoot_pct - 10.0).abs() < 1e-9, "{}", s.overshoot_pct);
        assert!((s.peak_yaw_err_radps - 0.2).abs() < 0.01);
        // 90 % of 0.2 = 0.18 is reached at 1 + 0.5 * 0.18 / 0.22 = 1.409 s.
        assert!((s.rise_time_s - 0.41).abs() < 0.006, "{}", s.rise_time_s);
        assert!(
            (s.time_saturated_s - 0.1).abs() < 0.006,
            "{}",
            s.time_saturated_s
        );
        assert!(s.rms_yaw_err_settled_radps < 1e-12);
        assert!((s.peak_abs_beta_rad - 0.025).abs() < 1e-3);
        assert_eq!(s.peak_rho2_max, 0.97);
        assert!(s.line().contains("overshoot 10.0 %"), "{}", s.line());
    }
}
