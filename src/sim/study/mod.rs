//! The tuning study behind the controller's defaults: every controller and weight set of a
//! grid driven through the ISO 3888-2 double lane change over a range of entry speeds on two
//! road frictions, and through the step steer, each run the whole closed loop (plant, sensor
//! frames, the gateway's per-cycle core, torque frames). Runs are independent and
//! deterministic, so they run in parallel (rayon) and the result does not depend on the
//! number of threads.
//!
//! Pure: builds the runs, runs them, returns rows; files and plots are the CLI's.

use rayon::prelude::*;

use super::closed_loop::{self, LoopError, LoopParams, Summary};
use super::scenario::{Scenario, ScenarioName, ScenarioOptions};
use crate::can::map::SignalMap;
use crate::can::Network;
use crate::control::{ControllerParams, Mode};

mod report;

pub use report::{
    best_per_mode, figures, markdown_table, write_runs_csv, CandidateFigures, MuFigures,
};

/// [rad] a lane change passes only with peak |beta| under 5 deg (a car that slides that far
/// is not under the driver's control any more, even if its wheels miss the cones).
pub const BETA_LIMIT_RAD: f64 = 5.0 * std::f64::consts::PI / 180.0;

/// The weights that matter, for whichever mode they are applied to. For `nonpredictive` and
/// `mpc` they set `yaw_gain`, `smoothness_weight`, `penalty_gain`, `penalty_exponent`,
/// `horizon`; for `mpc-coupled` their `coupled_*` counterparts and `horizon`. `off` ignores
/// them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weights {
    /// [Nm/(rad/s)] P of Eq 17.
    pub yaw_gain: f64,
    /// [-] Ws (Eq 10; `mpc-coupled`: on dF_1 - dF_0 only).
    pub smoothness: f64,
    /// [-] gamma of the tire-capacity penalty w = gamma (rho^2)^n.
    pub penalty_gain: f64,
    /// [-] n of the penalty.
    pub penalty_exponent: u32,
    /// [-] MPC horizon N.
    pub horizon: usize,
}

impl Weights {
    /// The weights `mode` uses in `p`.
    pub fn of(mode: Mode, p: &ControllerParams) -> Weights {
        match mode {
            Mode::MpcCoupled => Weights {
                yaw_gain: p.coupled_yaw_gain,
                smoothness: p.coupled_smoothness_weight,
                penalty_gain: p.coupled_penalty_gain,
                penalty_exponent: p.coupled_penalty_exponent,
                horizon: p.horizon,
            },
            _ => Weights {
                yaw_gain: p.yaw_gain,
                smoothness: p.smoothness_weight,
                penalty_gain: p.penalty_gain,
                penalty_exponent: p.penalty_exponent,
                horizon: p.horizon,
            },
        }
    }

    /// Write these weights into `p` where `mode` reads them.
    pub fn apply(&self, mode: Mode, p: &mut ControllerParams) {
        p.horizon = self.horizon;
        match mode {
            Mode::MpcCoupled => {
                p.coupled_yaw_gain = self.yaw_gain;
                p.coupled_smoothness_weight = self.smoothness;
                p.coupled_penalty_gain = self.penalty_gain;
                p.coupled_penalty_exponent = self.penalty_exponent;
            }
            _ => {
                p.yaw_gain = self.yaw_gain;
                p.smoothness_weight = self.smoothness;
                p.penalty_gain = self.penalty_gain;
                p.penalty_exponent = self.penalty_exponent;
            }
        }
    }
}

/// One controller with one weight set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    /// The low-level controller.
    pub mode: Mode,
    /// Its weights.
    pub weights: Weights,
}

impl Candidate {
    /// A short label: `mpc P=15000 Ws=80 gamma=0.006 n=6 N=10`.
    pub fn label(&self) -> String {
        if self.mode == Mode::Off {
            return "off".into();
        }
        let w = &self.weights;
        let n = if self.mode == Mode::Nonpredictive {
            String::new()
        } else {
            format!(" N={}", w.horizon)
        };
        let ws = if self.mode == Mode::Nonpredictive {
            String::new()
        } else {
            format!(" Ws={}", w.smoothness)
        };
        format!(
            "{} P={}{ws} gamma={} n={}{n}",
            self.mode.name(),
            w.yaw_gain,
            w.penalty_gain,
            w.penalty_exponent
        )
    }
}

/// The paper's Table 4 weights (P 15000, Ws 80, gamma 0.006, n 6, N 10).
pub fn table4() -> Weights {
    Weights::of(Mode::Mpc, &ControllerParams::paper())
}

/// The documented grid of the study (docs/tuning.md), 27 weight sets: `off`; the paper's two
/// controllers at P 15000 (Table 4) and 40000, each with Table 4's penalty and an acting one
/// (gamma 100, which puts WF at Wdf near rho^2 = 1); `mpc` at Table 4 with Ws 8, N 5 and
/// N 20; `mpc-coupled` at P 40000 / 80000 / 150000, each with gamma 0.006 (inactive) and 1
/// (acting) at n 12, Ws 80 on the first move, N 5 and N 20.
pub fn default_grid() -> Vec<Candidate> {
    let t4 = table4();
    let mut g = vec![Candidate {
        mode: Mode::Off,
        weights: t4,
    }];
    for mode in [Mode::Nonpredictive, Mode::Mpc] {
        for p in [15_000.0, 40_000.0] {
            for gamma in [0.006, 100.0] {
                g.push(Candidate {
                    mode,
                    weights: Weights {
                        yaw_gain: p,
                        penalty_gain: gamma,
                        ..t4
                    },
                });
            }
        }
    }
    for (ws, n) in [(8.0, 10), (80.0, 5), (80.0, 20)] {
        g.push(Candidate {
            mode: Mode::Mpc,
            weights: Weights {
                smoothness: ws,
                horizon: n,
                ..t4
            },
        });
    }
    for p in [40_000.0, 80_000.0, 150_000.0] {
        for (gamma, ws, n) in [
            (0.006, 0.0, 10),
            (1.0, 0.0, 10),
            (0.006, 80.0, 10),
            (0.006, 0.0, 5),
            (0.006, 0.0, 20),
        ] {
            g.push(Candidate {
                mode: Mode::MpcCoupled,
                weights: Weights {
                    yaw_gain: p,
                    smoothness: ws,
                    penalty_gain: gamma,
                    penalty_exponent: 12,
                    horizon: n,
                },
            });
        }
    }
    g
}

/// What to run.
#[derive(Clone, Debug)]
pub struct StudySpec {
    /// [km/h] double-lane-change entry speeds.
    pub speeds_kph: Vec<f64>,
    /// [-] road frictions of the lane change.
    pub mus: Vec<f64>,
    /// [s] the preview windows the lane-change driver tries; each lane change counts the
    /// driver's best attempt (passed, then the smallest cone excursion, then the smallest
    /// peak |beta|), as an ISO 3888-2 result is a test driver's best of several runs.
    pub previews_s: Vec<f64>,
    /// Run the step steer (paper Table 3) too.
    pub step_steer: bool,
    /// The controllers and weights.
    pub candidates: Vec<Candidate>,
}

impl StudySpec {
    /// The documented study: 40-120 km/h in 5 km/h steps (no pass of the course is possible
    /// above 65.5 km/h at mu 0.75 and 53.4 km/h at mu 0.5, tests/dlc_geometric_bound.rs), mu 0.75 and 0.5, the preview
    /// driver's best attempt of 0.4-1.0 s in 0.1 s steps but 0.9 (the paper's 1.5 s cuts the course), the
    /// step steer, [`default_grid`].
    pub fn documented() -> StudySpec {
        StudySpec {
            speeds_kph: (0..=16).map(|k| 40.0 + 5.0 * f64::from(k)).collect(),
            mus: vec![0.75, 0.5],
            previews_s: vec![0.4, 0.5, 0.6, 0.7, 0.8, 1.0],
            step_steer: true,
            candidates: default_grid(),
        }
    }
}

/// Which maneuver a run drove.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Maneuver {
    /// ISO 3888-2 at this entry speed [km/h] and friction.
    Dlc {
        /// [km/h] entry speed.
        speed_kph: f64,
        /// [-] road friction.
        mu: f64,
    },
    /// Paper Table 3: 80 km/h, mu 0.9, 45 deg step.
    StepSteer,
}

/// One finished run.
#[derive(Clone, Debug)]
pub struct RunRow {
    /// Index into [`StudySpec::candidates`].
    pub candidate: usize,
    /// The maneuver.
    pub maneuver: Maneuver,
    /// Its figures.
    pub summary: Summary,
    /// [s] the driver preview of the attempt kept (NaN for the step steer).
    pub preview_s: f64,
    /// [rad] the largest peak |beta| of all the driver's attempts (stability whatever the
    /// driver does).
    pub worst_beta_rad: f64,
}

impl RunRow {
    /// The run stayed in the lanes with peak |beta| under 5 deg.
    pub fn passed(&self) -> bool {
        self.summary.lanes.is_some_and(|l| l.in_lanes())
            && self.summary.peak_abs_beta_rad < BETA_LIMIT_RAD
    }
}

/// A study could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// A scenario could not be built.
    #[error(transparent)]
    Sim(#[from] super::SimError),
    /// The loop could not be built.
    #[error(transparent)]
    Loop(#[from] LoopError),
}

/// [m] the lane change's runs last until the rear axle is 20 m past the last gate (at least
/// the scenario's 8 s): at 40 km/h 8 s do not reach it.
fn dlc_duration_s(speed_kph: f64) -> f64 {
    ((super::scenario::DLC_ENTRY_X_M + 61.0 + 25.0) / (speed_kph / 3.6)).max(8.0)
}

/// One closed-loop run of `c` through `m` with `params`.
pub fn run_one(
    params: &LoopParams,
    net: &Network,
    map: &SignalMap,
    c: &Candidate,
    m: Maneuver,
    preview_s: f64,
) -> Result<Summary, StudyError> {
    let mut p = params.clone();
    c.weights.apply(c.mode, &mut p.core.controller);
    let (name, opts) = match m {
        Maneuver::Dlc { speed_kph, mu } => (
            ScenarioName::Dlc,
            ScenarioOptions {
                speed_kph: Some(speed_kph),
                mu: Some(mu),
                preview_s: Some(preview_s),
                duration_s: Some(dlc_duration_s(speed_kph)),
                ..Default::default()
            },
        ),
        Maneuver::StepSteer => (ScenarioName::StepSteer, ScenarioOptions::default()),
    };
    let scenario = Scenario::build(name, &p.core.vehicle, opts)?;
    Ok(closed_loop::simulate(&p, scenario, net, map, c.mode)?.summary)
}

/// Every run of `spec`, in parallel on rayon's current pool; rows in a fixed order
/// (candidate, then maneuver).
pub fn run_study(
    params: &LoopParams,
    net: &Network,
    map: &SignalMap,
    spec: &StudySpec,
) -> Result<Vec<RunRow>, StudyError> {
    let mut maneuvers = Vec::new();
    for &mu in &spec.mus {
        for &speed_kph in &spec.speeds_kph {
            maneuvers.push(Maneuver::Dlc { speed_kph, mu });
        }
    }
    if spec.step_steer {
        maneuvers.push(Maneuver::StepSteer);
    }
    let jobs: Vec<(usize, Maneuver)> = (0..spec.candidates.len())
        .flat_map(|c| maneuvers.iter().map(move |&m| (c, m)))
        .collect();
    jobs.par_iter()
        .map(|&(c, m)| best_attempt(params, net, map, spec, c, m))
        .collect()
}

/// The lane change driven with each of the spec's previews, the best attempt kept; the
/// step steer once.
pub fn best_attempt(
    params: &LoopParams,
    net: &Network,
    map: &SignalMap,
    spec: &StudySpec,
    c: usize,
    m: Maneuver,
) -> Result<RunRow, StudyError> {
    let cand = &spec.candidates[c];
    if m == Maneuver::StepSteer || spec.previews_s.is_empty() {
        let summary = run_one(params, net, map, cand, m, 1.5)?;
        return Ok(RunRow {
            candidate: c,
            maneuver: m,
            preview_s: f64::NAN,
            worst_beta_rad: summary.peak_abs_beta_rad,
            summary,
        });
    }
    let mut best: Option<RunRow> = None;
    let mut worst_beta: f64 = 0.0;
    for &pv in &spec.previews_s {
        let summary = run_one(params, net, map, cand, m, pv)?;
        worst_beta = worst_beta.max(summary.peak_abs_beta_rad);
        let row = RunRow {
            candidate: c,
            maneuver: m,
            summary,
            preview_s: pv,
            worst_beta_rad: 0.0,
        };
        let key = |r: &RunRow| {
            (
                !r.passed(),
                r.summary
                    .lanes
                    .map_or(f64::INFINITY, |l| l.worst_excursion_m),
                r.summary.peak_abs_beta_rad,
            )
        };
        let better = match &best {
            None => true,
            Some(b) => {
                let (x, y) = (key(&row), key(b));
                x.0.cmp(&y.0)
                    .then(x.1.total_cmp(&y.1))
                    .then(x.2.total_cmp(&y.2))
                    .is_lt()
            }
        };
        if better {
            best = Some(row);
        }
    }
    let mut best = best.expect("at least one preview");
    best.worst_beta_rad = worst_beta;
    Ok(best)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_round_trip_through_the_mode_fields() {
        let w = Weights {
            yaw_gain: 1.0,
            smoothness: 2.0,
            penalty_gain: 3.0,
            penalty_exponent: 4,
            horizon: 5,
        };
        for mode in [Mode::Mpc, Mode::MpcCoupled] {
            let mut p = ControllerParams::default();
            w.apply(mode, &mut p);
            assert_eq!(Weights::of(mode, &p), w);
        }
        let mut p = ControllerParams::default();
        w.apply(Mode::MpcCoupled, &mut p);
        assert_eq!(p.yaw_gain, ControllerParams::default().yaw_gain);
    }

    #[test]
    fn the_documented_grid_is_valid_and_distinct() {
        let g = default_grid();
        for (i, a) in g.iter().enumerate() {
            let mut p = ControllerParams::default();
            a.weights.apply(a.mode, &mut p);
            p.validate().unwrap();
            assert!(g[i + 1..].iter().all(|b| b != a), "{}", a.label());
        }
        assert_eq!(StudySpec::documented().speeds_kph.last(), Some(&120.0));
    }
}
