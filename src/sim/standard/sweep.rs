//! The tuning sweep (`tvgw sweep`): every weight set of a grid through the whole catalogue
//! on every vehicle of the model-mismatch set, scored by its worst case.
//!
//! The score, compared in this order (docs/tuning.md):
//! 1. runs that spin where the passive car or a Table 4 controller (nonpredictive or mpc at
//!    Table 4's weights) on the same vehicle does not: any is disqualifying;
//! 2. runs whose peak sideslip exceeds the passive car's by more than 0.5 deg;
//! 3. runs that fail a criterion of their test;
//! 4. the ISO 3888-2 limits on the nominal vehicle (higher is better);
//! 5. the mean RMS yaw-rate error of the nominal lane changes (tracking).

use std::fmt::Write;

use super::suite::{
    lane_limit_kph, run_suite, table4_runs, verdict, Entrant, EnvelopeTuning, VehicleRuns,
};
use super::{lane_change, StandardError, Test};
use crate::can::map::SignalMap;
use crate::can::Network;
use crate::config::Config;
use crate::control::{ControllerParams, Mode};
use crate::sim::mismatch::Mismatch;
use crate::sim::study::{table4, Weights};

/// One entrant's score over every vehicle.
#[derive(Clone, Debug, PartialEq)]
pub struct Score {
    /// Index into the entrants.
    pub entrant: usize,
    /// Runs unstable where the passive car or a Table 4 controller was stable.
    pub disqualifying: usize,
    /// Runs with peak |beta| more than 0.5 deg above the passive car's.
    pub beta_over: usize,
    /// [rad] the largest excess of peak |beta| over the passive car's, and its run.
    pub worst_excess_rad: f64,
    /// Where: vehicle and run key.
    pub worst_where: String,
    /// Runs that failed a criterion.
    pub failed: usize,
    /// Runs that were not stable.
    pub unstable: usize,
    /// Runs.
    pub runs: usize,
    /// [km/h] ISO 3888-2 limits on the nominal vehicle, per friction of
    /// [`lane_change::MUS`].
    pub limits_kph: Vec<f64>,
    /// [deg/s] mean RMS yaw-rate error of the nominal vehicle's lane changes.
    pub rms_yaw_err_degps: f64,
}

impl Score {
    /// Out of the running.
    pub fn disqualified(&self) -> bool {
        self.disqualifying > 0
    }

    /// Ordering: better first.
    pub fn cmp_rank(&self, o: &Score) -> std::cmp::Ordering {
        let lanes = |s: &Score| -> f64 {
            s.limits_kph
                .iter()
                .map(|l| if l.is_finite() { *l } else { 0.0 })
                .sum()
        };
        self.disqualifying
            .cmp(&o.disqualifying)
            .then(self.beta_over.cmp(&o.beta_over))
            .then(self.failed.cmp(&o.failed))
            .then(lanes(o).total_cmp(&lanes(self)))
            .then(self.rms_yaw_err_degps.total_cmp(&o.rms_yaw_err_degps))
            .then(self.entrant.cmp(&o.entrant))
    }
}

/// The score of every entrant of `vehicles` (from [`run_suite`] with `entrants`).
pub fn scores(vehicles: &[VehicleRuns], entrants: &[Entrant]) -> Vec<Score> {
    (0..entrants.len())
        .map(|e| {
            let mut s = Score {
                entrant: e,
                disqualifying: 0,
                beta_over: 0,
                worst_excess_rad: 0.0,
                worst_where: String::new(),
                failed: 0,
                unstable: 0,
                runs: 0,
                limits_kph: Vec::new(),
                rms_yaw_err_degps: f64::NAN,
            };
            for v in vehicles {
                let table4 = table4_runs(entrants, &v.entrants);
                let x = verdict(&v.entrants[e], &v.passive, &table4);
                s.disqualifying += x.unstable_where_either_stable;
                s.beta_over += x.beta_above_passive;
                s.failed += x.failed_criteria;
                s.unstable += x.unstable;
                s.runs += x.runs;
                if x.worst_beta_excess_rad > s.worst_excess_rad {
                    s.worst_excess_rad = x.worst_beta_excess_rad;
                    s.worst_where = format!("{}: {}", v.mismatch.name, x.worst_beta_key);
                }
            }
            if let Some(nominal) = vehicles.first() {
                let runs = &nominal.entrants[e];
                s.limits_kph = lane_change::MUS
                    .iter()
                    .map(|&mu| lane_limit_kph(runs, mu))
                    .collect();
                let errs: Vec<f64> = runs
                    .iter()
                    .filter(|r| r.test == Test::LaneChangeStability)
                    .map(|r| r.metric("rms_yaw_err_degps"))
                    .filter(|x| x.is_finite())
                    .collect();
                s.rms_yaw_err_degps = errs.iter().sum::<f64>() / errs.len().max(1) as f64;
            }
            s
        })
        .collect()
}

/// The documented grid (15 sets): the passive car; the paper's controllers at Table 4
/// without and with the default envelope (they are also the reference of the disqualifying
/// key); `mpc-coupled` at P 80000 with the tire penalty inactive (gamma 0.006) and acting
/// (gamma 1, n 12), each without the envelope (main's defaults before the envelope) and with
/// three envelopes (dbeta 1 deg with c2 6 and 12 deg/s, dbeta 2 deg with c2 8 deg/s); and at
/// P 150000, gamma 0.006, with the two dbeta 1 deg envelopes.
pub fn documented_grid() -> Vec<Entrant> {
    let t4 = table4();
    let env = |margin_deg: f64, rate_degps: f64| {
        Some(EnvelopeTuning {
            margin_rad: margin_deg.to_radians(),
            rate_radps: rate_degps.to_radians(),
        })
    };
    let defaults = EnvelopeTuning::of(&ControllerParams::default());
    let mut g = vec![Entrant {
        mode: Mode::Off,
        weights: t4,
        envelope: None,
    }];
    for mode in [Mode::Nonpredictive, Mode::Mpc] {
        for envelope in [None, defaults] {
            g.push(Entrant {
                mode,
                weights: t4,
                envelope,
            });
        }
    }
    let coupled = |p: f64, gamma: f64| Weights {
        yaw_gain: p,
        smoothness: 0.0,
        penalty_gain: gamma,
        penalty_exponent: 12,
        horizon: 10,
    };
    for gamma in [0.006, 1.0] {
        for envelope in [None, env(1.0, 6.0), env(1.0, 12.0), env(2.0, 8.0)] {
            g.push(Entrant {
                mode: Mode::MpcCoupled,
                weights: coupled(80_000.0, gamma),
                envelope,
            });
        }
    }
    for envelope in [env(1.0, 6.0), env(1.0, 12.0)] {
        g.push(Entrant {
            mode: Mode::MpcCoupled,
            weights: coupled(150_000.0, 0.006),
            envelope,
        });
    }
    g
}

/// The quick grid: each controller at the configuration's values, and the paper's two at
/// Table 4 without the envelope.
pub fn quick_grid(config: &Config) -> Vec<Entrant> {
    let mut g = vec![Entrant::of(Mode::Off, config)];
    for mode in [Mode::Nonpredictive, Mode::Mpc] {
        g.push(Entrant::of(mode, config));
        g.push(Entrant {
            mode,
            weights: table4(),
            envelope: None,
        });
    }
    g.push(Entrant::of(Mode::MpcCoupled, config));
    g.dedup();
    g
}

/// Every entrant of `grid` on every vehicle of `mismatches`, with their scores (best first).
pub fn run_sweep(
    config: &Config,
    net: &Network,
    map: &SignalMap,
    grid: &[Entrant],
    mismatches: &[Mismatch],
) -> Result<(Vec<VehicleRuns>, Vec<Score>), StandardError> {
    let vehicles = run_suite(config, net, map, grid, mismatches)?;
    let mut s = scores(&vehicles, grid);
    s.sort_by(|a, b| a.cmp_rank(b));
    Ok((vehicles, s))
}

fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.0}")
    } else {
        "-".into()
    }
}

/// The ranking as a Markdown table, best first.
pub fn ranking_table(scores: &[Score], grid: &[Entrant]) -> String {
    let mut s = String::from(
        "| rank | controller (weights, envelope) | spins where off / Table 4 do not | \
         \\|beta\\| > off + 0.5 deg | failed criteria | unstable | ISO 3888-2 limit mu 0.75 / 0.5 \
         [km/h] | RMS yaw-rate error [deg/s] | worst sideslip over off |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for (k, x) in scores.iter().enumerate() {
        let limits: Vec<String> = x.limits_kph.iter().map(|l| num(*l)).collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {}/{} | {} | {:.2} | {:+.2} deg ({}) |",
            k + 1,
            grid[x.entrant].label(),
            x.disqualifying,
            x.beta_over,
            x.failed,
            x.unstable,
            x.runs,
            limits.join(" / "),
            x.rms_yaw_err_degps,
            x.worst_excess_rad.to_degrees(),
            x.worst_where,
        );
    }
    s
}

/// One CSV line per entrant and vehicle: the verdict's figures.
pub fn write_csv<W: std::io::Write>(
    mut w: W,
    vehicles: &[VehicleRuns],
    grid: &[Entrant],
) -> std::io::Result<()> {
    writeln!(
        w,
        "entrant,vehicle,runs,failed,unstable,unstable_where_off_stable,\
         unstable_where_table4_stable,beta_over_off,worst_beta_excess_deg,limit_mu075_kph,\
         limit_mu05_kph"
    )?;
    for v in vehicles {
        let table4 = table4_runs(grid, &v.entrants);
        for (e, runs) in grid.iter().zip(&v.entrants) {
            let x = verdict(runs, &v.passive, &table4);
            writeln!(
                w,
                "\"{}\",{},{},{},{},{},{},{},{:.3},{},{}",
                e.label(),
                v.mismatch.name,
                x.runs,
                x.failed_criteria,
                x.unstable,
                x.unstable_where_passive_stable,
                x.unstable_where_table4_stable,
                x.beta_above_passive,
                x.worst_beta_excess_rad.to_degrees(),
                num(lane_limit_kph(runs, lane_change::MUS[0])),
                num(lane_limit_kph(runs, lane_change::MUS[1])),
            )?;
        }
    }
    w.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_is_valid_and_distinct_and_ranks_by_the_worst_case() {
        let g = documented_grid();
        let base = Config::default();
        for (i, a) in g.iter().enumerate() {
            a.config(&base).controller.validate().unwrap();
            assert!(g[i + 1..].iter().all(|b| b != a), "{}", a.label());
        }
        assert_eq!(g[0].mode, Mode::Off);
        let mk = |e: usize, disq: usize, over: usize, lane: f64| Score {
            entrant: e,
            disqualifying: disq,
            beta_over: over,
            worst_excess_rad: 0.0,
            worst_where: String::new(),
            failed: 0,
            unstable: 0,
            runs: 1,
            limits_kph: vec![lane, lane],
            rms_yaw_err_degps: 1.0,
        };
        // Fast but spinning somewhere the passive car does not: last.
        let mut v = [mk(0, 1, 0, 70.0), mk(1, 0, 2, 60.0), mk(2, 0, 0, 50.0)];
        v.sort_by(|a, b| a.cmp_rank(b));
        assert_eq!(v.iter().map(|s| s.entrant).collect::<Vec<_>>(), [2, 1, 0]);
        assert!(v[2].disqualified());
    }
}
