//! Full lock at low speed (docs/stability.md, "What is left").
//!
//! In the ISO 3888-2 attempts where the driver has lost the course, the run ends with the
//! car coasting at full lock at 5-8 m/s, its sideslip the low-speed car's geometric one
//! (L_r / R less the rear slip angle), rising as the car slows. The suite's three runs that
//! missed the "no regression past the passive car" target all peak at their last sample,
//! in that phase. Held at full lock from 40 km/h, without a driver's sawing to shift the
//! phase, the default runs a slightly tighter circle than the passive car and yet no more
//! sideslip at any speed: the tighter circle's larger L_r / R is paid for by a smaller rear
//! slip angle.

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::Config;
use tvgw::control::Mode;
use tvgw::gateway::Gateway;
use tvgw::sim::closed_loop::{self, SimVehicle};
use tvgw::sim::driver::SteerProfile;
use tvgw::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};
use tvgw::sim::standard::suite::BETA_EXCESS_RAD;
use tvgw::sim::trace::TraceRow;

/// [m/s] the speeds compared, from the end of the steering ramp down to near the minimum
/// control speed.
const SPEEDS_MPS: [f64; 6] = [9.0, 8.0, 7.0, 6.0, 5.0, 4.0];

/// Coasting from 40 km/h, the steering wheel turned to `lock_deg` within 0.5 s at 1 s
/// and held for 10 s.
fn full_lock(mode: Mode, mu: f64, lock_deg: f64) -> Vec<TraceRow> {
    let config = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let profile = SteerProfile::from_points_deg(
        &[(0.0, 0.0), (1.0, 0.0), (1.5, lock_deg), (20.0, lock_deg)],
        "full lock",
    )
    .unwrap();
    let opts = ScenarioOptions {
        steer_profile: Some(profile),
        speed_kph: Some(40.0),
        mu: Some(mu),
        duration_s: Some(10.0),
        ..Default::default()
    };
    let scenario = Scenario::build(ScenarioName::Profile, &config.vehicle, opts).unwrap();
    let vehicle = SimVehicle::new(&config.vehicle, &config.plant, scenario, &net, &map).unwrap();
    let mut gw = Gateway::new(&config.core(), net, map, mode).unwrap();
    closed_loop::run(vehicle, &mut gw).rows
}

/// [rad] |beta| and [rad/s] |r| where the car, past the steering ramp, is nearest `u`.
fn at_speed(rows: &[TraceRow], u: f64) -> (f64, f64) {
    let row = rows
        .iter()
        .filter(|r| r.t_s > 2.0)
        .min_by(|a, b| {
            let da = (a.truth.u_mps - u).abs();
            let db = (b.truth.u_mps - u).abs();
            da.total_cmp(&db)
        })
        .unwrap();
    assert!((row.truth.u_mps - u).abs() < 0.1, "{u} m/s not reached");
    (row.truth.beta_rad.abs(), row.truth.r_radps.abs())
}

fn peak(rows: &[TraceRow]) -> f64 {
    rows.iter().fold(0.0, |m, r| m.max(r.truth.beta_rad.abs()))
}

#[test]
fn at_full_lock_the_default_adds_no_sideslip_over_the_passive_car_at_any_speed() {
    for mu in [0.75, 0.5] {
        for lock_deg in [540.0, -540.0] {
            let passive = full_lock(Mode::Off, mu, lock_deg);
            let default = full_lock(Mode::MpcCoupled, mu, lock_deg);
            for u in SPEEDS_MPS {
                let (b_off, r_off) = at_speed(&passive, u);
                let (b, r) = at_speed(&default, u);
                let what = format!(
                    "mu {mu}, {lock_deg} deg, {u} m/s: |beta| {:.2} deg at {:.1} deg/s, the \
                     passive car's {:.2} at {:.1}",
                    b.to_degrees(),
                    r.to_degrees(),
                    b_off.to_degrees(),
                    r_off.to_degrees()
                );
                assert!(b - b_off <= BETA_EXCESS_RAD, "{what}");
            }
            let (p, p_off) = (peak(&default), peak(&passive));
            assert!(
                p - p_off <= BETA_EXCESS_RAD,
                "mu {mu}, {lock_deg} deg: peak |beta| {:.2} deg, the passive car's {:.2}",
                p.to_degrees(),
                p_off.to_degrees()
            );
        }
    }
}
