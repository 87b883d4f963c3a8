//! The catalogue over several controllers and vehicles (`tvgw suite`, `tvgw sweep`): the
//! passive car first on each vehicle (it is the baseline of the comparative criteria), then
//! every controller, in parallel; and what the targets of docs/standard-tests.md read from
//! the runs: stability, the passive car's sideslip, the Table 4 controllers' stability.

use rayon::prelude::*;

use super::{run_tests, Run, StandardError, Test};
use crate::can::map::SignalMap;
use crate::can::Network;
use crate::config::Config;
use crate::control::Mode;
use crate::sim::mismatch::Mismatch;
use crate::sim::study::Weights;

/// [rad] how much more peak sideslip than the passive car a controller may show in any run.
pub const BETA_EXCESS_RAD: f64 = 0.5 * std::f64::consts::PI / 180.0;

/// The stability envelope's settings an entrant runs with (`None`: off).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvelopeTuning {
    /// [rad] `controller.envelope_beta_margin_rad`.
    pub margin_rad: f64,
    /// [rad/s] `controller.envelope_beta_rate_radps`.
    pub rate_radps: f64,
}

impl EnvelopeTuning {
    /// The settings of `p` (`None` when its envelope is off).
    pub fn of(p: &crate::control::ControllerParams) -> Option<Self> {
        p.envelope.then_some(Self {
            margin_rad: p.envelope_beta_margin_rad,
            rate_radps: p.envelope_beta_rate_radps,
        })
    }
}

/// One controller of a suite: a mode, its weights and its envelope.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Entrant {
    /// The low-level controller.
    pub mode: Mode,
    /// Its weights (see [`Weights::apply`]).
    pub weights: Weights,
    /// Its stability envelope (`None`: off).
    pub envelope: Option<EnvelopeTuning>,
}

impl Entrant {
    /// `mode` with the weights and the envelope `config` gives it.
    pub fn of(mode: Mode, config: &Config) -> Self {
        Self {
            mode,
            weights: Weights::of(mode, &config.controller),
            envelope: EnvelopeTuning::of(&config.controller),
        }
    }

    /// The configuration this entrant runs with.
    pub fn config(&self, base: &Config) -> Config {
        let mut c = base.clone();
        self.weights.apply(self.mode, &mut c.controller);
        c.controller.envelope = self.envelope.is_some();
        if let Some(e) = self.envelope {
            c.controller.envelope_beta_margin_rad = e.margin_rad;
            c.controller.envelope_beta_rate_radps = e.rate_radps;
        }
        c
    }

    /// A short label: the mode, its weights, its envelope.
    pub fn label(&self) -> String {
        let base = crate::sim::study::Candidate {
            mode: self.mode,
            weights: self.weights,
        }
        .label();
        if self.mode == Mode::Off {
            return base;
        }
        match self.envelope {
            None => format!("{base} envelope off"),
            Some(e) => format!(
                "{base} dbeta={:.1} c2={:.0}",
                e.margin_rad.to_degrees(),
                e.rate_radps.to_degrees()
            ),
        }
    }

    /// The mode's name.
    pub fn name(&self) -> &'static str {
        self.mode.name()
    }

    /// One of the paper's controllers (`nonpredictive`, `mpc`) at Table 4's weights, with or
    /// without an envelope: a reference of the "unstable where a Table 4 controller is
    /// stable" target (`tvgw suite` and `tvgw sweep` count it by this one rule).
    pub fn is_table4(&self) -> bool {
        matches!(self.mode, Mode::Nonpredictive | Mode::Mpc)
            && self.weights == crate::sim::study::table4()
    }
}

/// The runs of the Table 4 controllers among `entrants` ([`Entrant::is_table4`]) on one
/// vehicle, from `runs` (per entrant, in the same order).
pub fn table4_runs<'a>(entrants: &[Entrant], runs: &'a [Vec<Run>]) -> Vec<&'a [Run]> {
    entrants
        .iter()
        .zip(runs)
        .filter(|(e, _)| e.is_table4())
        .map(|(_, r)| r.as_slice())
        .collect()
}

/// The runs of every entrant on one vehicle.
#[derive(Clone, Debug)]
pub struct VehicleRuns {
    /// The vehicle.
    pub mismatch: Mismatch,
    /// The passive car's runs (the baseline).
    pub passive: Vec<Run>,
    /// Per entrant, in the suite's order.
    pub entrants: Vec<Vec<Run>>,
}

/// The catalogue on each of `mismatches` for the passive car and each of `entrants`, with
/// the controllers configured by `config` (its weights replaced by each entrant's).
pub fn run_suite(
    config: &Config,
    net: &Network,
    map: &SignalMap,
    entrants: &[Entrant],
    mismatches: &[Mismatch],
) -> Result<Vec<VehicleRuns>, StandardError> {
    run_suite_of(config, net, map, entrants, mismatches, &Test::ALL)
}

/// [`run_suite`] with only the tests of `tests` (see [`run_tests`]).
pub fn run_suite_of(
    config: &Config,
    net: &Network,
    map: &SignalMap,
    entrants: &[Entrant],
    mismatches: &[Mismatch],
    tests: &[Test],
) -> Result<Vec<VehicleRuns>, StandardError> {
    let passive: Vec<Vec<Run>> = mismatches
        .par_iter()
        .map(|m| run_tests(&m.bench(config, net, map, Mode::Off), None, tests))
        .collect::<Result<_, _>>()?;
    let configs: Vec<Config> = entrants.iter().map(|e| e.config(config)).collect();
    let jobs: Vec<(usize, usize)> = (0..mismatches.len())
        .flat_map(|v| (0..entrants.len()).map(move |e| (v, e)))
        .collect();
    let runs: Vec<Vec<Run>> = jobs
        .par_iter()
        .map(|&(v, e)| {
            if entrants[e].mode == Mode::Off {
                return Ok(passive[v].clone());
            }
            let bench = mismatches[v].bench(&configs[e], net, map, entrants[e].mode);
            run_tests(&bench, Some(&passive[v]), tests)
        })
        .collect::<Result<_, _>>()?;
    let mut out: Vec<VehicleRuns> = mismatches
        .iter()
        .zip(passive)
        .map(|(m, p)| VehicleRuns {
            mismatch: *m,
            passive: p,
            entrants: Vec::new(),
        })
        .collect();
    for ((v, _), r) in jobs.into_iter().zip(runs) {
        out[v].entrants.push(r);
    }
    Ok(out)
}

/// What one entrant's runs on one vehicle come to, against the passive car and the paper's
/// controllers on the same vehicle.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Verdict {
    /// Runs.
    pub runs: usize,
    /// Runs that failed a criterion.
    pub failed_criteria: usize,
    /// Runs that were not laterally stable.
    pub unstable: usize,
    /// Unstable runs where the passive car was stable.
    pub unstable_where_passive_stable: usize,
    /// Unstable runs where a Table 4 controller was stable.
    pub unstable_where_table4_stable: usize,
    /// Unstable runs where the passive car or a Table 4 controller was stable.
    pub unstable_where_either_stable: usize,
    /// Runs whose peak |beta| exceeds the passive car's by more than [`BETA_EXCESS_RAD`].
    pub beta_above_passive: usize,
    /// [rad] the largest excess of peak |beta| over the passive car's.
    pub worst_beta_excess_rad: f64,
    /// The key of that run.
    pub worst_beta_key: String,
}

impl Verdict {
    /// Out of the running: it spins where the passive car or a Table 4 controller does not.
    pub fn disqualified(&self) -> bool {
        self.unstable_where_either_stable > 0
    }
}

/// The verdict on `runs` against the passive car's `passive` and the Table 4 controllers'
/// `table4` runs on the same vehicle (pairs by key; the lane-change limit, a series rather
/// than a run, has no sideslip of its own and is left out of the sideslip comparison).
pub fn verdict(runs: &[Run], passive: &[Run], table4: &[&[Run]]) -> Verdict {
    let find = |set: &[Run], key: &str| set.iter().position(|r| r.key == key);
    let mut v = Verdict::default();
    for r in runs {
        v.runs += 1;
        v.failed_criteria += usize::from(!r.passed());
        let p = find(passive, &r.key).map(|i| &passive[i]);
        if !r.stable {
            v.unstable += 1;
            if p.is_some_and(|p| p.stable) {
                v.unstable_where_passive_stable += 1;
            }
            let t4 = table4
                .iter()
                .any(|set| find(set, &r.key).is_some_and(|i| set[i].stable));
            v.unstable_where_table4_stable += usize::from(t4);
            v.unstable_where_either_stable += usize::from(t4 || p.is_some_and(|p| p.stable));
        }
        if let Some(p) = p {
            if r.test == Test::LaneChange {
                continue;
            }
            let excess = r.peak_beta_rad - p.peak_beta_rad;
            if excess > BETA_EXCESS_RAD {
                v.beta_above_passive += 1;
            }
            if excess > v.worst_beta_excess_rad {
                v.worst_beta_excess_rad = excess;
                v.worst_beta_key = r.key.clone();
            }
        }
    }
    v
}

/// [km/h] an entrant's ISO 3888-2 limit on `mu` from its runs (NaN when absent).
pub fn lane_limit_kph(runs: &[Run], mu: f64) -> f64 {
    runs.iter()
        .find(|r| r.test == Test::LaneChange && r.key == format!("iso3888 limit mu {mu:.2}"))
        .map_or(f64::NAN, |r| r.metric("limit_kph"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(key: &str, beta_deg: f64, stable: bool) -> Run {
        let mut r = Run::new(Test::Fishhook, "g".into(), key.into());
        r.peak_beta_rad = beta_deg.to_radians();
        r.stable = stable;
        r
    }

    #[test]
    fn a_table4_reference_is_a_paper_controller_at_table4_with_or_without_the_envelope() {
        let config = Config::embedded();
        let np = Entrant::of(Mode::Nonpredictive, &config);
        assert!(np.is_table4() && Entrant::of(Mode::Mpc, &config).is_table4());
        assert!(Entrant {
            envelope: None,
            ..np
        }
        .is_table4());
        // Other weights, or another mode, are not the paper's controller.
        let mut w = np.weights;
        w.yaw_gain = 40_000.0;
        assert!(!Entrant { weights: w, ..np }.is_table4());
        assert!(!Entrant::of(Mode::MpcCoupled, &config).is_table4());
        assert!(!Entrant::of(Mode::Off, &config).is_table4());
        let entrants = [Entrant::of(Mode::Off, &config), np];
        let runs = vec![vec![run("a", 1.0, false)], vec![run("a", 1.0, true)]];
        let t4 = table4_runs(&entrants, &runs);
        assert_eq!(t4.len(), 1);
        assert!(t4[0][0].stable);
    }

    #[test]
    fn verdict_pairs_runs_by_key() {
        let passive = vec![
            run("a", 2.0, true),
            run("b", 30.0, false),
            run("c", 1.0, true),
        ];
        let t4 = vec![
            run("a", 1.0, true),
            run("b", 3.0, true),
            run("c", 1.0, true),
        ];
        // "a": 0.4 deg above the passive car (allowed); "b": spins where mpc at Table 4
        // does not (the passive car spins too); "c": spins where both are stable.
        let mine = vec![
            run("a", 2.4, true),
            run("b", 40.0, false),
            run("c", 12.0, false),
        ];
        let v = verdict(&mine, &passive, &[&t4]);
        assert_eq!(v.runs, 3);
        assert_eq!(v.unstable, 2);
        assert_eq!(v.unstable_where_passive_stable, 1);
        assert_eq!(v.unstable_where_table4_stable, 2);
        assert_eq!(v.unstable_where_either_stable, 2);
        assert_eq!(v.beta_above_passive, 2);
        assert_eq!(v.worst_beta_key, "c");
        assert!((v.worst_beta_excess_rad.to_degrees() - 11.0).abs() < 1e-9);
        assert!(v.disqualified());
        let ok = verdict(&passive, &passive, &[]);
        assert!(!ok.disqualified() && ok.beta_above_passive == 0);
    }
}
