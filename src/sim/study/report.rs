//! The study's results: the runs reduced to figures per candidate (lane limits, stable
//! speeds, tracking, tire use, step-steer response), the runs as CSV, the table as Markdown.

use std::io::Write;

use super::{Maneuver, RunRow, StudySpec, BETA_LIMIT_RAD};
use crate::control::Mode;

/// The figures of one candidate on one friction.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MuFigures {
    /// [-] road friction.
    pub mu: f64,
    /// [km/h] highest entry speed up to which every tested speed passed (in the lanes, peak
    /// |beta| under 5 deg); NaN when the lowest one failed.
    pub limit_kph: f64,
    /// [km/h] highest entry speed up to which every attempt of every run kept peak |beta|
    /// under 5 deg (in the lanes or not: stable); NaN when the lowest one did not.
    pub stable_kph: f64,
    /// [rad/s] mean over the speeds of the RMS yaw-rate error.
    pub mean_rms_yaw_err_radps: f64,
    /// [-] mean over the speeds of the peak rho2_max.
    pub mean_peak_rho2_max: f64,
    /// [s] mean over the speeds of the time with rho2_max >= 0.95.
    pub mean_time_saturated_s: f64,
}

/// The figures of one candidate.
#[derive(Clone, Debug, PartialEq)]
pub struct CandidateFigures {
    /// Index into the candidates.
    pub candidate: usize,
    /// Per friction, in the spec's order.
    pub per_mu: Vec<MuFigures>,
    /// [s] step-steer yaw-rate t90 (NaN without the step steer).
    pub t90_s: f64,
    /// [%] step-steer overshoot.
    pub overshoot_pct: f64,
    /// [rad/s] step-steer RMS yaw-rate error.
    pub step_rms_yaw_err_radps: f64,
}

impl CandidateFigures {
    /// Ranking key, larger is better: the sum of the lane-change limits (a NaN limit counts
    /// as 0), then of the stable speeds, then the lower mean RMS yaw-rate error.
    pub fn score(&self) -> (f64, f64, f64) {
        let z = |x: f64| if x.is_finite() { x } else { 0.0 };
        let lim = self.per_mu.iter().map(|m| z(m.limit_kph)).sum();
        let stable = self.per_mu.iter().map(|m| z(m.stable_kph)).sum();
        let err: f64 = self
            .per_mu
            .iter()
            .map(|m| m.mean_rms_yaw_err_radps)
            .sum::<f64>();
        (lim, stable, -err)
    }
}

/// Highest x of the leading run of `ok` values (x ascending); NaN when the first fails.
fn contiguous_limit(points: &[(f64, bool)]) -> f64 {
    let mut lim = f64::NAN;
    for &(x, ok) in points {
        if !ok {
            break;
        }
        lim = x;
    }
    lim
}

/// Reduce the runs to one [`CandidateFigures`] per candidate.
pub fn figures(spec: &StudySpec, rows: &[RunRow]) -> Vec<CandidateFigures> {
    (0..spec.candidates.len())
        .map(|c| {
            let mine: Vec<&RunRow> = rows.iter().filter(|r| r.candidate == c).collect();
            let per_mu = spec
                .mus
                .iter()
                .map(|&mu| {
                    let mut dlc: Vec<(f64, &RunRow)> = mine
                        .iter()
                        .filter_map(|r| match r.maneuver {
                            Maneuver::Dlc { speed_kph, mu: m } if m == mu => Some((speed_kph, *r)),
                            _ => None,
                        })
                        .collect();
                    dlc.sort_by(|a, b| a.0.total_cmp(&b.0));
                    let n = dlc.len().max(1) as f64;
                    let pass: Vec<(f64, bool)> =
                        dlc.iter().map(|(v, r)| (*v, r.passed())).collect();
                    let stable: Vec<(f64, bool)> = dlc
                        .iter()
                        .map(|(v, r)| (*v, r.worst_beta_rad < BETA_LIMIT_RAD))
                        .collect();
                    MuFigures {
                        mu,
                        limit_kph: contiguous_limit(&pass),
                        stable_kph: contiguous_limit(&stable),
                        mean_rms_yaw_err_radps: dlc
                            .iter()
                            .map(|(_, r)| r.summary.rms_yaw_err_radps)
                            .sum::<f64>()
                            / n,
                        mean_peak_rho2_max: dlc
                            .iter()
                            .map(|(_, r)| r.summary.peak_rho2_max)
                            .sum::<f64>()
                            / n,
                        mean_time_saturated_s: dlc
                            .iter()
                            .map(|(_, r)| r.summary.time_saturated_s)
                            .sum::<f64>()
                            / n,
                    }
                })
                .collect();
            let step = mine.iter().find(|r| r.maneuver == Maneuver::StepSteer);
            CandidateFigures {
                candidate: c,
                per_mu,
                t90_s: step.map_or(f64::NAN, |r| r.summary.rise_time_s),
                overshoot_pct: step.map_or(f64::NAN, |r| r.summary.overshoot_pct),
                step_rms_yaw_err_radps: step.map_or(f64::NAN, |r| r.summary.rms_yaw_err_radps),
            }
        })
        .collect()
}

/// The best candidate of each mode that the spec holds (by [`CandidateFigures::score`]),
/// in the order off, nonpredictive, mpc, mpc-coupled.
pub fn best_per_mode(spec: &StudySpec, figs: &[CandidateFigures]) -> Vec<usize> {
    let mut out = Vec::new();
    for mode in [Mode::Off, Mode::Nonpredictive, Mode::Mpc, Mode::MpcCoupled] {
        let best = figs
            .iter()
            .filter(|f| spec.candidates[f.candidate].mode == mode)
            .max_by(|a, b| {
                let (x, y) = (a.score(), b.score());
                x.0.total_cmp(&y.0)
                    .then(x.1.total_cmp(&y.1))
                    .then(x.2.total_cmp(&y.2))
                    // Ties go to the earlier candidate (the grid lists the simpler first).
                    .then(b.candidate.cmp(&a.candidate))
            });
        if let Some(b) = best {
            out.push(b.candidate);
        }
    }
    out
}

/// The per-run CSV: one line per run, SI-free units a tuning engineer reads (deg, deg/s).
pub fn write_runs_csv<W: Write>(
    mut w: W,
    spec: &StudySpec,
    rows: &[RunRow],
) -> std::io::Result<()> {
    writeln!(
        w,
        "controller,yaw_gain,smoothness,penalty_gain,penalty_exponent,horizon,maneuver,\
         speed_kph,mu,preview_s,in_lanes,passed,peak_abs_beta_deg,rms_yaw_err_degps,\
         peak_yaw_err_degps,overshoot_pct,t90_s,peak_rho2_max,time_saturated_s,\
         worst_excursion_m,worst_attempt_beta_deg"
    )?;
    for r in rows {
        let c = &spec.candidates[r.candidate];
        let wt = &c.weights;
        let (man, v, mu, pv) = match r.maneuver {
            Maneuver::Dlc { speed_kph, mu } => ("dlc", speed_kph, mu, r.preview_s),
            Maneuver::StepSteer => ("step-steer", 80.0, 0.9, f64::NAN),
        };
        let s = &r.summary;
        let (in_lanes, exc) = match s.lanes {
            Some(l) => (if l.in_lanes() { "1" } else { "0" }, l.worst_excursion_m),
            None => ("", f64::NAN),
        };
        writeln!(
            w,
            "{},{},{},{},{},{},{man},{v},{mu},{pv},{in_lanes},{},{:.3},{:.3},{:.3},{:.2},{:.3},\
             {:.4},{:.3},{:.3},{:.3}",
            c.mode.name(),
            wt.yaw_gain,
            wt.smoothness,
            wt.penalty_gain,
            wt.penalty_exponent,
            wt.horizon,
            u8::from(r.passed()),
            s.peak_abs_beta_rad.to_degrees(),
            s.rms_yaw_err_radps.to_degrees(),
            s.peak_yaw_err_radps.to_degrees(),
            s.overshoot_pct,
            s.rise_time_s,
            s.peak_rho2_max,
            s.time_saturated_s,
            exc,
            r.worst_beta_rad.to_degrees(),
        )?;
    }
    Ok(())
}

fn kph(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.0}")
    } else {
        "-".into()
    }
}

/// The study's table (Markdown): one line per candidate, best-scoring first within each
/// mode; t90 also as the ratio to `off`'s.
pub fn markdown_table(spec: &StudySpec, figs: &[CandidateFigures]) -> String {
    let off_t90 = figs
        .iter()
        .find(|f| spec.candidates[f.candidate].mode == Mode::Off)
        .map_or(f64::NAN, |f| f.t90_s);
    let mut s = String::from("| controller |");
    for m in &spec.mus {
        s += &format!(
            " limit mu {m} [km/h] | stable mu {m} [km/h] | RMS err mu {m} [deg/s] | \
             rho2 peak mu {m} | sat. mu {m} [s] |"
        );
    }
    s += " t90 [s] | t90 / off | overshoot [%] |\n|---|";
    for _ in &spec.mus {
        s += "---|---|---|---|---|";
    }
    s += "---|---|---|\n";
    let mut order: Vec<&CandidateFigures> = figs.iter().collect();
    order.sort_by(|a, b| {
        let (ma, mb) = (
            spec.candidates[a.candidate].mode as u8,
            spec.candidates[b.candidate].mode as u8,
        );
        let (x, y) = (a.score(), b.score());
        ma.cmp(&mb).then(
            y.0.total_cmp(&x.0)
                .then(y.1.total_cmp(&x.1))
                .then(y.2.total_cmp(&x.2)),
        )
    });
    for f in order {
        s += &format!("| {} |", spec.candidates[f.candidate].label());
        for m in &f.per_mu {
            s += &format!(
                " {} | {} | {:.2} | {:.3} | {:.2} |",
                kph(m.limit_kph),
                kph(m.stable_kph),
                m.mean_rms_yaw_err_radps.to_degrees(),
                m.mean_peak_rho2_max,
                m.mean_time_saturated_s
            );
        }
        s += &format!(
            " {:.3} | {:.2} | {:.1} |\n",
            f.t90_s,
            f.t90_s / off_t90,
            f.overshoot_pct
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contiguous_limit_stops_at_the_first_failure() {
        let pts = [(50.0, true), (55.0, true), (60.0, false), (65.0, true)];
        assert_eq!(contiguous_limit(&pts), 55.0);
        assert!(contiguous_limit(&[(50.0, false)]).is_nan());
    }
}
