//! NHTSA's rollover-resistance maneuvers (NCAP dynamic rollover test, 68 FR 59250, 2003).
//!
//! * **Fishhook** (road-edge recovery): coasting from the entry speed, the steering wheel to
//!   6.5A at 720 deg/s, a 250 ms dwell, then to -6.5A at 720 deg/s, held 3 s, then back to
//!   zero. NHTSA times the dwell to the roll rate; a model without roll takes 250 ms, the
//!   value the procedure's dwell typically comes to for an SUV.
//! * **J-turn**: coasting, the steering wheel to 8A at 1000 deg/s, held 4 s.
//!
//! Entry speeds 35, 40, 45 and 50 mph, both directions, on a dry road (mu 1.0). NHTSA judges
//! two-inch wheel lift; our plant has no roll, so the maneuvers are judged on sideslip: the
//! car spins when its peak |beta| passes 10 deg ([`super::BETA_SPIN_RAD`]).

use rayon::prelude::*;

use super::{
    judge_beta, profile, scenario, Bench, Context, Run, StandardError, Test, BETA_SPIN_RAD,
};
use crate::sim::pedal::Pedal;
use crate::sim::road::Surface;
use crate::sim::scenario::{Scenario, ScenarioName};
use crate::sim::SimError;

/// [km/h] entry speeds: 35, 40, 45, 50 mph.
pub const SPEEDS_KPH: [f64; 4] = [56.3, 64.4, 72.4, 80.5];
/// [s] when the steering begins.
const T0_S: f64 = 1.0;
/// [deg/s] the fishhook's steering rate.
const FISHHOOK_RATE_DEGPS: f64 = 720.0;
/// [s] the fishhook's dwell at the first angle.
const FISHHOOK_DWELL_S: f64 = 0.25;
/// [s] the fishhook's hold at the countersteer.
const FISHHOOK_HOLD_S: f64 = 3.0;
/// [deg/s] the J-turn's steering rate.
const J_TURN_RATE_DEGPS: f64 = 1000.0;
/// [s] the J-turn's hold.
const J_TURN_HOLD_S: f64 = 4.0;

/// The fishhook at `speed_kph`, amplitude 6.5 `a_deg`, first towards `dir`, on `mu`.
pub fn scenario_fishhook(
    speed_kph: f64,
    a_deg: f64,
    dir: f64,
    mu: f64,
) -> Result<Scenario, SimError> {
    let amp = 6.5 * a_deg;
    let t1 = T0_S + amp / FISHHOOK_RATE_DEGPS;
    let t2 = t1 + FISHHOOK_DWELL_S;
    let t3 = t2 + 2.0 * amp / FISHHOOK_RATE_DEGPS;
    let t4 = t3 + FISHHOOK_HOLD_S;
    let t5 = t4 + amp / FISHHOOK_RATE_DEGPS;
    let pts = [
        (0.0, 0.0),
        (T0_S, 0.0),
        (t1, dir * amp),
        (t2, dir * amp),
        (t3, -dir * amp),
        (t4, -dir * amp),
        (t5, 0.0),
    ];
    Ok(scenario(
        ScenarioName::Fishhook,
        speed_kph / 3.6,
        Surface::Uniform(mu),
        t5 + 1.0,
        profile(&pts, "fishhook")?,
        Pedal::coast(),
    ))
}

/// The J-turn at `speed_kph`, amplitude 8 `a_deg`, towards `dir`, on `mu`.
pub fn scenario_j_turn(
    speed_kph: f64,
    a_deg: f64,
    dir: f64,
    mu: f64,
) -> Result<Scenario, SimError> {
    let amp = 8.0 * a_deg;
    let t1 = T0_S + amp / J_TURN_RATE_DEGPS;
    let pts = [(0.0, 0.0), (T0_S, 0.0), (t1, dir * amp)];
    Ok(scenario(
        ScenarioName::JTurn,
        speed_kph / 3.6,
        Surface::Uniform(mu),
        t1 + J_TURN_HOLD_S,
        profile(&pts, "j-turn")?,
        Pedal::coast(),
    ))
}

fn side(dir: f64) -> &'static str {
    if dir > 0.0 {
        "left"
    } else {
        "right"
    }
}

fn series(
    bench: &Bench,
    test: Test,
    build: impl Fn(f64, f64) -> Result<Scenario, SimError> + Sync,
) -> Result<Vec<Run>, StandardError> {
    let jobs: Vec<(f64, f64)> = SPEEDS_KPH
        .iter()
        .flat_map(|&v| [(v, 1.0), (v, -1.0)])
        .collect();
    jobs.par_iter()
        .map(|&(v, dir)| {
            let r = bench.run(build(v, dir)?)?;
            let name = if test == Test::Fishhook {
                "fishhook"
            } else {
                "j-turn"
            };
            let run = Run::new(
                test,
                "mu 1.00".into(),
                format!("{name} {v:.1} km/h {}", side(dir)),
            );
            let mut run = judge_beta(run, &r.rows, BETA_SPIN_RAD);
            run.metrics.push(("speed_kph", v));
            Ok(run)
        })
        .collect()
}

/// Every fishhook of the series.
pub fn run_fishhook(bench: &Bench, ctx: &Context) -> Result<Vec<Run>, StandardError> {
    series(bench, Test::Fishhook, |v, dir| {
        scenario_fishhook(v, ctx.a_deg, dir, 1.0)
    })
}

/// Every J-turn of the series.
pub fn run_j_turn(bench: &Bench, ctx: &Context) -> Result<Vec<Run>, StandardError> {
    series(bench, Test::JTurn, |v, dir| {
        scenario_j_turn(v, ctx.a_deg, dir, 1.0)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::plant::Truth;

    #[test]
    fn fishhook_steers_out_dwells_and_countersteers() {
        let s = scenario_fishhook(72.4, 20.0, 1.0, 1.0).unwrap();
        let mut d = s.driver;
        let at = |d: &mut crate::sim::scenario::Driver, t: f64| {
            d.update(t, &Truth::default(), 0.005)
                .steer_wheel_rad
                .to_degrees()
        };
        // 130 deg at 720 deg/s: reached 0.181 s after the start, held 250 ms.
        assert!((at(&mut d, 1.0 + 130.0 / 720.0 + 0.1) - 130.0).abs() < 1e-9);
        let t3 = 1.0 + 130.0 / 720.0 + 0.25 + 260.0 / 720.0;
        assert!((at(&mut d, t3 + 1.0) + 130.0).abs() < 1e-9);
        assert!(at(&mut d, s.duration_s).abs() < 1e-9);
        let j = scenario_j_turn(56.3, 20.0, -1.0, 1.0).unwrap();
        let mut d = j.driver;
        assert!((at(&mut d, 2.0) + 160.0).abs() < 1e-9);
    }
}
