//! The scenario options shared by `tvgw simulate` and `tvgw sim-ecu` (design.md section 2):
//! declared once, read once, turned into a `sim::scenario::Scenario` in one place.

use std::path::{Path, PathBuf};

use anyhow::Context;
use tvgw::sim::driver::{Path as DrivePath, SteerProfile};
use tvgw::sim::road::FrictionReport;
use tvgw::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};
use tvgw::vehicle::VehicleParams;

/// Overrides of a scenario's values and the files some scenarios need.
#[derive(clap::Args, Debug)]
pub struct ScenarioArgs {
    /// [km/h] initial speed (default: the scenario's).
    #[arg(long)]
    pub speed_kph: Option<f64>,
    /// [-] road friction coefficient (default: the scenario's).
    #[arg(long)]
    pub mu: Option<f64>,
    /// [s] simulated time (default: the scenario's).
    #[arg(long)]
    pub duration_s: Option<f64>,
    /// [s] preview window of the path-following driver (default: dlc 0.7, path 1.5; paper
    /// Table 5: 1.5).
    #[arg(long)]
    pub preview_s: Option<f64>,
    /// Steering profile CSV `t_s,steer_wheel_deg` (scenario profile).
    #[arg(long, value_name = "FILE")]
    pub steer_profile: Option<PathBuf>,
    /// Path CSV `x_m,y_m` for the preview driver (scenario path).
    #[arg(long, value_name = "FILE")]
    pub path: Option<PathBuf>,
    /// [deg] steering-wheel amplitude of a catalogue maneuver (sine-with-dwell, fishhook,
    /// j-turn, iso-step-steer, frequency-sweep; default: the test's multiple of A = 20 deg).
    #[arg(long)]
    pub steer_deg: Option<f64>,
    /// Which way a catalogue maneuver turns first (split-mu: the low-friction side).
    #[arg(long, value_enum)]
    pub direction: Option<super::args::DirectionArg>,
    /// What the friction estimator reports on ROAD_FRICTION instead of the road's friction:
    /// a value, or `missing` (FRICTION_VALID 0).
    #[arg(long, value_name = "MU|missing")]
    pub mu_reported: Option<String>,
}

/// `0.9` or `missing` as a friction report.
fn friction_report(text: &str) -> anyhow::Result<FrictionReport> {
    if text == "missing" {
        return Ok(FrictionReport::Missing);
    }
    match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 1.5 => Ok(FrictionReport::Fixed(v)),
        _ => anyhow::bail!("--mu-reported {text}: expected a friction in (0, 1.5] or `missing`"),
    }
}

fn read(path: &Path) -> anyhow::Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("{}: cannot read", path.display()))
}

impl ScenarioArgs {
    /// Read the files these options name and build scenario `name` for `vehicle`.
    pub fn build(&self, name: ScenarioName, vehicle: &VehicleParams) -> anyhow::Result<Scenario> {
        let steer_profile = match &self.steer_profile {
            Some(p) => Some(SteerProfile::from_csv(&read(p)?, &p.display().to_string())?),
            None => None,
        };
        let path = match &self.path {
            Some(p) => Some(DrivePath::from_csv(&read(p)?, &p.display().to_string())?),
            None => None,
        };
        let opts = ScenarioOptions {
            speed_kph: self.speed_kph,
            mu: self.mu,
            duration_s: self.duration_s,
            preview_s: self.preview_s,
            steer_profile,
            path,
            steer_deg: self.steer_deg,
            direction: self.direction.map(Into::into),
        };
        let mut s = Scenario::build(name, vehicle, opts)?;
        if let Some(t) = &self.mu_reported {
            s.friction_report = friction_report(t)?;
        }
        Ok(s)
    }
}
