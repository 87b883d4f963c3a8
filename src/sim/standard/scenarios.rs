//! The catalogue's maneuvers as `tvgw simulate --scenario` names: each test's scenario with
//! the options a user overrides (`--steer-deg`, `--direction`, `--speed-kph`, `--mu`).

use super::{fishhook, frequency, friction_drop, sine_dwell, split_mu, steady_circle};
use super::{step_steer, throttle_lift};
use crate::sim::road::Surface;
use crate::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};
use crate::sim::SimError;
use crate::vehicle::VehicleParams;

/// Which way a maneuver turns first.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Direction {
    /// Left (counterclockwise) first.
    #[default]
    Left,
    /// Right (clockwise) first.
    Right,
}

impl Direction {
    /// +1 left, -1 right.
    pub fn sign(self) -> f64 {
        match self {
            Direction::Left => 1.0,
            Direction::Right => -1.0,
        }
    }
}

/// [deg] A of FMVSS 126 for the default SUV (the passive car's slowly increasing steer),
/// the default amplitude unit of the single maneuvers (`tvgw suite` measures A for the
/// vehicle it drives).
pub const DEFAULT_A_DEG: f64 = 20.0;

/// The scenario of a catalogue maneuver, `None` for the other scenario names. `--steer-deg`
/// sets the amplitude (default: the test's multiple of [`DEFAULT_A_DEG`]), `--direction`
/// the first direction, `--mu` the road, `--speed-kph` the entry speed where the test has a
/// free one, `--duration-s` the length.
pub fn build(
    name: ScenarioName,
    v: &VehicleParams,
    opts: &ScenarioOptions,
) -> Result<Option<Scenario>, SimError> {
    let dir = opts.direction.unwrap_or_default().sign();
    let a = DEFAULT_A_DEG;
    let steer = |k: f64| opts.steer_deg.unwrap_or(k * a);
    let mu = |d: f64| opts.mu.unwrap_or(d);
    let speed = |d: f64| opts.speed_kph.unwrap_or(d);
    let mut s = match name {
        ScenarioName::SineWithDwell => sine_dwell::scenario_swd(steer(5.0), dir, mu(1.0))?,
        ScenarioName::SlowlyIncreasingSteer => sine_dwell::scenario_sis(dir)?,
        ScenarioName::Fishhook => {
            fishhook::scenario_fishhook(speed(72.4), steer(6.5) / 6.5, dir, mu(1.0))?
        }
        ScenarioName::JTurn => {
            fishhook::scenario_j_turn(speed(72.4), steer(8.0) / 8.0, dir, mu(1.0))?
        }
        ScenarioName::SteadyCircle => steady_circle::scenario_circle(v, dir, mu(1.0))?,
        ScenarioName::IsoStepSteer => {
            let amp = opts
                .steer_deg
                .unwrap_or_else(|| step_steer::iso_amplitude_deg(a));
            step_steer::scenario_step(v, amp, dir, mu(1.0))?
        }
        ScenarioName::FrequencySweep => {
            let amp = opts
                .steer_deg
                .unwrap_or_else(|| step_steer::iso_amplitude_deg(a));
            frequency::scenario_sweep(v, amp, mu(1.0))?
        }
        ScenarioName::FrictionDrop => friction_drop::scenario_drop(v, dir)?,
        ScenarioName::SplitMu => split_mu::scenario_split(v, dir)?,
        ScenarioName::ThrottleLift => throttle_lift::scenario_lift(v, 0.7, dir)?,
        ScenarioName::StepSteer
        | ScenarioName::Dlc
        | ScenarioName::Profile
        | ScenarioName::Path => return Ok(None),
    };
    if let (Some(m), Surface::Uniform(_)) = (opts.mu, s.surface) {
        s.surface = Surface::Uniform(m);
        s.mu = m;
    }
    if let Some(d) = opts.duration_s {
        s.duration_s = d;
    }
    Ok(Some(s))
}
