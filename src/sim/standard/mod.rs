//! The catalogue of standard handling tests: each published procedure as a scenario of the
//! closed loop, with its pass criteria written in code (docs/standard-tests.md cites each).
//!
//! One file per procedure:
//! * [`sine_dwell`]: FMVSS 126 / UN R140 sine with dwell, with the slowly increasing steer
//!   that finds A, the amplitude series from 1.5A to the larger of 6.5A and 270 deg in both
//!   directions;
//! * [`fishhook`]: NHTSA's fishhook and J-turn (rollover resistance), judged on sideslip;
//! * [`lane_change`]: ISO 3888-2, the entry-speed limit by bisection to 1 km/h with the best
//!   of the driver's attempts, and a stability scan over entry speed;
//! * [`steady_circle`]: ISO 4138, steady-state circular driving (understeer gradient);
//! * [`step_steer`]: ISO 7401 step steer (and the paper's Table 3 step);
//! * [`frequency`]: ISO 7401 frequency response: yaw-rate gain and phase against frequency;
//! * [`friction_drop`]: high to low friction in mid-corner;
//! * [`split_mu`]: full drive torque with the left and right wheels on different friction;
//! * [`throttle_lift`]: ISO 9816, power-off in a turn.
//!
//! Every run of the catalogue reduces to a [`Run`]: a key that pairs it with the same run of
//! another controller or vehicle, whether the car stayed laterally stable, its peak sideslip,
//! and the criteria with their measured values and bounds. Criteria the standards do not set
//! (ISO 4138, 7401 and 9816 characterise, they do not judge) are ours and compare with the
//! passive car of the same vehicle: the controller must not make the car worse than it is
//! without it. [`Context::baseline`] carries the passive car's runs for that.
//!
//! Pure apart from rayon: the tests build scenarios and run the closed loop of
//! [`super::closed_loop`] through the gateway's core; files and figures are the CLI's.

use rayon::prelude::*;

use super::closed_loop::{self, RunResult, SimVehicle};
use super::driver::{Path, PreviewDriver, PreviewSettings, SteerProfile};
use super::pedal::{Pedal, PedalMode};
use super::road::{FrictionReport, Surface};
use super::scenario::{Driver, Scenario, ScenarioName};
use super::trace::TraceRow;
use super::{PlantParams, SimError};
use crate::can::map::SignalMap;
use crate::can::Network;
use crate::config::Config;
use crate::control::Mode;
use crate::gateway::{Gateway, GatewayError};
use crate::vehicle::{VehicleParams, G};

pub mod figure;
pub mod fishhook;
pub mod frequency;
pub mod friction_drop;
pub mod lane_change;
pub mod report;
mod scenarios;
pub mod sine_dwell;
pub mod split_mu;
pub mod steady_circle;
pub mod step_steer;
pub mod suite;
pub mod sweep;
pub mod throttle_lift;

pub use scenarios::{build, Direction};

/// [rad] the sideslip under which a run counts as laterally stable in the tests the driver
/// must still control (lane change, ISO 4138/7401/9816, friction drop, split-mu): the
/// tuning study's 5 deg.
pub const BETA_STABLE_RAD: f64 = 5.0 * std::f64::consts::PI / 180.0;
/// [rad] the sideslip past which a limit maneuver at full lock (fishhook, J-turn) counts as
/// a spin: an SUV at its rear tires' limit on a dry road runs at 5-7 deg.
pub const BETA_SPIN_RAD: f64 = 10.0 * std::f64::consts::PI / 180.0;

/// The tests of the catalogue.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Test {
    /// FMVSS 126 S7.6: slowly increasing steer (finds A).
    SlowlyIncreasingSteer,
    /// FMVSS 126 S7.9 / UN R140 Annex 3: sine with dwell.
    SineWithDwell,
    /// NHTSA fishhook (road-edge recovery).
    Fishhook,
    /// NHTSA J-turn.
    JTurn,
    /// ISO 3888-2: the entry-speed limit.
    LaneChange,
    /// ISO 3888-2 over entry speed: stability whatever the driver's attempt.
    LaneChangeStability,
    /// ISO 4138: steady-state circular driving, constant speed.
    SteadyCircle,
    /// ISO 7401: step steer (and the paper's Table 3).
    StepSteer,
    /// ISO 7401: frequency response.
    FrequencyResponse,
    /// Friction drop in mid-corner.
    FrictionDrop,
    /// Split-mu acceleration.
    SplitMu,
    /// ISO 9816: power-off in a turn.
    ThrottleLift,
}

impl Test {
    /// Every test, in catalogue order.
    pub const ALL: [Test; 12] = [
        Test::SlowlyIncreasingSteer,
        Test::SineWithDwell,
        Test::Fishhook,
        Test::JTurn,
        Test::LaneChange,
        Test::LaneChangeStability,
        Test::SteadyCircle,
        Test::StepSteer,
        Test::FrequencyResponse,
        Test::FrictionDrop,
        Test::SplitMu,
        Test::ThrottleLift,
    ];

    /// A short name.
    pub fn name(self) -> &'static str {
        match self {
            Test::SlowlyIncreasingSteer => "slowly increasing steer",
            Test::SineWithDwell => "sine with dwell",
            Test::Fishhook => "fishhook",
            Test::JTurn => "J-turn",
            Test::LaneChange => "ISO 3888-2 limit",
            Test::LaneChangeStability => "ISO 3888-2 stability",
            Test::SteadyCircle => "steady-state circle",
            Test::StepSteer => "step steer",
            Test::FrequencyResponse => "frequency response",
            Test::FrictionDrop => "friction drop",
            Test::SplitMu => "split-mu acceleration",
            Test::ThrottleLift => "throttle lift",
        }
    }

    /// The name as one command-line word: lower case, words joined by `-`
    /// (`sine-with-dwell`, `iso-3888-2-limit`).
    pub fn slug(self) -> String {
        slug(self.name())
    }

    /// The test whose name or slug is `name` (any case, spaces or `-` between words).
    pub fn from_slug(name: &str) -> Option<Test> {
        let want = slug(name);
        Test::ALL.into_iter().find(|t| t.slug() == want)
    }

    /// The standard the procedure comes from.
    pub fn standard(self) -> &'static str {
        match self {
            Test::SlowlyIncreasingSteer => "FMVSS 126 S7.6",
            Test::SineWithDwell => "FMVSS 126 S5.2, S7.9; UN R140 Annex 3",
            Test::Fishhook | Test::JTurn => "NHTSA NCAP rollover resistance (2003)",
            Test::LaneChange | Test::LaneChangeStability => "ISO 3888-2:2011",
            Test::SteadyCircle => "ISO 4138:2021",
            Test::StepSteer | Test::FrequencyResponse => "ISO 7401:2011",
            Test::FrictionDrop => "ours (mu-jump in a steady turn)",
            Test::SplitMu => "ours, after ISO 14512 (split-mu, here driving)",
            Test::ThrottleLift => "ISO 9816:2018",
        }
    }
}

/// Which way a criterion bounds its value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bound {
    /// Passes when the value is at most this.
    AtMost(f64),
    /// Passes when the value is at least this.
    AtLeast(f64),
}

/// One pass/fail criterion of a run, with what was measured.
#[derive(Clone, Debug, PartialEq)]
pub struct Criterion {
    /// What is measured (the table's row, with the run's group).
    pub name: &'static str,
    /// The measured value, in `unit`.
    pub value: f64,
    /// The bound, in `unit`.
    pub bound: Bound,
    /// The unit of value and bound.
    pub unit: &'static str,
}

impl Criterion {
    /// `value <= limit`.
    pub fn at_most(name: &'static str, value: f64, limit: f64, unit: &'static str) -> Self {
        Self {
            name,
            value,
            bound: Bound::AtMost(limit),
            unit,
        }
    }

    /// `value >= limit`.
    pub fn at_least(name: &'static str, value: f64, limit: f64, unit: &'static str) -> Self {
        Self {
            name,
            value,
            bound: Bound::AtLeast(limit),
            unit,
        }
    }

    /// The value is finite and inside the bound.
    pub fn passed(&self) -> bool {
        self.value.is_finite()
            && match self.bound {
                Bound::AtMost(l) => self.value <= l,
                Bound::AtLeast(l) => self.value >= l,
            }
    }
}

/// One judged run (or, for the bisection of ISO 3888-2, one judged series).
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    /// The test.
    pub test: Test,
    /// The conditions the table groups by (e.g. `mu 1.00`).
    pub group: String,
    /// Unique in a catalogue: pairs this run with the same run of another controller.
    pub key: String,
    /// [rad] peak |beta| over the run.
    pub peak_beta_rad: f64,
    /// The car stayed laterally stable by the test's own measure.
    pub stable: bool,
    /// The criteria.
    pub criteria: Vec<Criterion>,
    /// Figures kept for the table, the figure and the passive car's comparisons.
    pub metrics: Vec<(&'static str, f64)>,
    /// Points of a curve for the figure (the frequency response: f, gain, phase).
    pub curve: Vec<[f64; 3]>,
}

impl Run {
    /// A run of `test` in `group`, keyed `key`.
    pub fn new(test: Test, group: String, key: String) -> Self {
        Self {
            test,
            group,
            key,
            peak_beta_rad: 0.0,
            stable: true,
            criteria: Vec::new(),
            metrics: Vec::new(),
            curve: Vec::new(),
        }
    }

    /// A figure by name, NaN when absent.
    pub fn metric(&self, name: &str) -> f64 {
        self.metrics
            .iter()
            .find(|(n, _)| *n == name)
            .map_or(f64::NAN, |m| m.1)
    }

    /// Every criterion passed.
    pub fn passed(&self) -> bool {
        self.criteria.iter().all(Criterion::passed)
    }
}

/// A catalogue run could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum StandardError {
    /// A scenario could not be built.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The vehicle side could not be built.
    #[error(transparent)]
    Bus(#[from] super::bus::BusError),
    /// The gateway refused the configuration.
    #[error(transparent)]
    Gateway(#[from] GatewayError),
}

/// One controller on one vehicle: the gateway's configuration (what the controller believes)
/// and the plant (what the car is), which differ under a model mismatch.
#[derive(Clone, Debug)]
pub struct Bench<'a> {
    /// The gateway's configuration: its `vehicle` is the controller's model.
    pub config: &'a Config,
    /// The simulated vehicle's parameters.
    pub vehicle: VehicleParams,
    /// The simulated vehicle's plant-only parameters (tires, sensors).
    pub plant: PlantParams,
    /// What the friction estimator reports, when not what the test says.
    pub friction: Option<FrictionReport>,
    /// The network.
    pub net: &'a Network,
    /// The signal map.
    pub map: &'a SignalMap,
    /// The controller.
    pub mode: Mode,
}

impl Bench<'_> {
    /// The same bench with another controller.
    pub fn with_mode(&self, mode: Mode) -> Self {
        Self {
            mode,
            ..self.clone()
        }
    }

    /// Run `scenario` through the closed loop.
    pub fn run(&self, mut scenario: Scenario) -> Result<RunResult, StandardError> {
        if let Some(f) = self.friction {
            scenario.friction_report = f;
        }
        let vehicle = SimVehicle::new(&self.vehicle, &self.plant, scenario, self.net, self.map)?;
        let mut gw = Gateway::new(
            &self.config.core(),
            self.net.clone(),
            self.map.clone(),
            self.mode,
        )?;
        Ok(closed_loop::run(vehicle, &mut gw))
    }
}

/// What every test of one catalogue run shares.
#[derive(Clone, Copy, Debug)]
pub struct Context<'a> {
    /// [deg] A of FMVSS 126: the steering-wheel angle of 0.3 g in the slowly increasing steer
    /// (of the passive car of this vehicle, so that every controller drives the same inputs).
    pub a_deg: f64,
    /// The passive car's runs on this vehicle, for the criteria that compare with it (`None`
    /// while the passive car itself runs: it is its own baseline).
    pub baseline: Option<&'a [Run]>,
}

impl Context<'_> {
    /// The passive car's run of `key`, if there is one.
    pub fn baseline(&self, key: &str) -> Option<&Run> {
        self.baseline?.iter().find(|r| r.key == key)
    }

    /// The passive car's figure `metric` of run `key`, or `own` when the passive car is the
    /// one running (or has no such run).
    pub fn baseline_metric(&self, key: &str, metric: &str, own: f64) -> f64 {
        match self.baseline(key) {
            Some(r) => r.metric(metric),
            None => own,
        }
    }
}

/// `text` as one command-line word: lower case, every run of other characters than letters
/// and digits one `-`, none at the ends.
pub fn slug(text: &str) -> String {
    let mut s = String::with_capacity(text.len());
    for c in text.chars() {
        if c.is_alphanumeric() {
            s.extend(c.to_lowercase());
        } else if !s.is_empty() && !s.ends_with('-') {
            s.push('-');
        }
    }
    s.trim_end_matches('-').to_string()
}

/// Every test of the catalogue on `bench` (lane-change bisection included), runs in a fixed
/// order. The slowly increasing steer runs first, with the passive car, to find A.
pub fn run_catalogue(bench: &Bench, baseline: Option<&[Run]>) -> Result<Vec<Run>, StandardError> {
    run_tests(bench, baseline, &Test::ALL)
}

/// The tests of `tests` on `bench`, in catalogue order (each once): [`run_catalogue`] for a
/// subset. The slowly increasing steer runs whatever `tests` says: it finds the A that the
/// other procedures scale their steering by.
pub fn run_tests(
    bench: &Bench,
    baseline: Option<&[Run]>,
    tests: &[Test],
) -> Result<Vec<Run>, StandardError> {
    let sis = match baseline {
        Some(b) => b
            .iter()
            .filter(|r| r.test == Test::SlowlyIncreasingSteer)
            .cloned()
            .collect(),
        None => sine_dwell::slowly_increasing_steer(&bench.with_mode(Mode::Off))?,
    };
    let a_deg = sine_dwell::a_of(&sis);
    let ctx = Context { a_deg, baseline };
    let tests: Vec<Test> = Test::ALL[1..]
        .iter()
        .copied()
        .filter(|t| tests.contains(t))
        .collect();
    let per_test: Vec<Vec<Run>> = tests
        .par_iter()
        .map(|&t| run_test(bench, &ctx, t))
        .collect::<Result<_, _>>()?;
    let mut runs = sis;
    runs.extend(per_test.into_iter().flatten());
    Ok(runs)
}

/// The runs of one test.
pub fn run_test(bench: &Bench, ctx: &Context, test: Test) -> Result<Vec<Run>, StandardError> {
    match test {
        Test::SlowlyIncreasingSteer => sine_dwell::slowly_increasing_steer(bench),
        Test::SineWithDwell => sine_dwell::run(bench, ctx),
        Test::Fishhook => fishhook::run_fishhook(bench, ctx),
        Test::JTurn => fishhook::run_j_turn(bench, ctx),
        Test::LaneChange => lane_change::run_limits(bench),
        Test::LaneChangeStability => lane_change::run_stability(bench),
        Test::SteadyCircle => steady_circle::run(bench, ctx),
        Test::StepSteer => step_steer::run(bench, ctx),
        Test::FrequencyResponse => frequency::run(bench, ctx),
        Test::FrictionDrop => friction_drop::run(bench),
        Test::SplitMu => split_mu::run(bench, ctx),
        Test::ThrottleLift => throttle_lift::run(bench, ctx),
    }
}

/// [-] the value of `f` at time `t_s`, linearly interpolated between the trace's rows (held
/// beyond its ends).
pub fn sample(rows: &[TraceRow], t_s: f64, f: impl Fn(&TraceRow) -> f64) -> f64 {
    let Some(first) = rows.first() else {
        return f64::NAN;
    };
    if t_s <= first.t_s {
        return f(first);
    }
    let k = rows.partition_point(|r| r.t_s <= t_s);
    if k >= rows.len() {
        return rows.last().map_or(f64::NAN, &f);
    }
    let (a, b) = (&rows[k - 1], &rows[k]);
    let w = (t_s - a.t_s) / (b.t_s - a.t_s);
    f(a) + w * (f(b) - f(a))
}

/// [rad] peak |beta| over the rows from `from_s` on.
pub fn peak_beta(rows: &[TraceRow], from_s: f64) -> f64 {
    rows.iter()
        .filter(|r| r.t_s >= from_s)
        .fold(0.0, |m, r| m.max(r.truth.beta_rad.abs()))
}

/// A run judged only on its sideslip: stable under `limit_rad` over the whole run; the
/// peak recorded as a figure and a criterion.
fn judge_beta(mut run: Run, rows: &[TraceRow], limit_rad: f64) -> Run {
    let beta = peak_beta(rows, 0.0);
    run.peak_beta_rad = beta;
    run.stable = beta <= limit_rad;
    run.metrics.push(("peak_beta_deg", beta.to_degrees()));
    run.criteria.push(Criterion::at_most(
        "peak |beta|",
        beta.to_degrees(),
        limit_rad.to_degrees(),
        "deg",
    ));
    run
}

/// [N] the road load of the default plant at `u_mps` (rolling resistance and drag): the
/// speed-holding driver's feed forward. A driver knows roughly what the car needs; the PI
/// law takes out the rest.
fn road_load_n(v: &VehicleParams, u_mps: f64) -> f64 {
    let p = PlantParams::default();
    p.rolling_resistance * v.mass_kg * G
        + 0.5 * p.air_density_kgpm3 * p.drag_area_m2 * u_mps * u_mps
}

/// A scenario of the catalogue: `driver` and `pedal` on `surface`, from `speed_mps`, for
/// `duration_s`.
fn scenario(
    name: ScenarioName,
    speed_mps: f64,
    surface: Surface,
    duration_s: f64,
    driver: Driver,
    pedal: Pedal,
) -> Scenario {
    Scenario {
        name,
        speed_mps,
        mu: surface.start_mu(),
        duration_s,
        driver,
        course: None,
        surface,
        pedal,
        friction_report: FrictionReport::Truth,
    }
}

/// An open-loop steering profile from (t [s], angle [deg]) points that are known to be
/// strictly increasing in time.
fn profile(points: &[(f64, f64)], name: &str) -> Result<Driver, SimError> {
    Ok(Driver::Profile(SteerProfile::from_points_deg(
        points, name,
    )?))
}

/// A driver holding `speed_mps` (PI on the speed, the road load fed forward).
fn hold_speed(v: &VehicleParams, speed_mps: f64, lift: Option<(f64, f64)>) -> Pedal {
    let (lift_at_s, lift_to_nm) = match lift {
        Some((at, to)) => (Some(at), to),
        None => (None, 0.0),
    };
    Pedal::new(
        PedalMode::HoldSpeed {
            speed_mps,
            lift_at_s,
            lift_to_nm,
            lift_ramp_s: 0.1,
        },
        v.mass_kg,
        v.wheel_radius_m,
        road_load_n(v, speed_mps),
    )
}

/// A preview driver on a circle of `radius_m`, entered after a straight of `lead_m` from the
/// origin; `dir` +1 left, -1 right. Points every 0.5 m over `length_m` of arc.
fn circle_driver(
    v: &VehicleParams,
    radius_m: f64,
    lead_m: f64,
    length_m: f64,
    dir: f64,
    preview_s: f64,
) -> Result<PreviewDriver, SimError> {
    let mut pts: Vec<(f64, f64)> = (0..(lead_m / 0.5) as usize)
        .map(|i| (i as f64 * 0.5, 0.0))
        .collect();
    let n = (length_m / 0.5).ceil() as usize;
    for i in 0..=n {
        let phi = i as f64 * 0.5 / radius_m;
        pts.push((
            lead_m + radius_m * phi.sin(),
            dir * radius_m * (1.0 - phi.cos()),
        ));
    }
    pts.dedup_by(|a, b| (a.0 - b.0).hypot(a.1 - b.1) < 1e-6);
    let path = Path::new(&pts, "circle")?;
    let settings = PreviewSettings {
        preview_s,
        ..PreviewSettings::default()
    };
    Ok(PreviewDriver::new(path, v, settings))
}

#[cfg(test)]
mod tests;
