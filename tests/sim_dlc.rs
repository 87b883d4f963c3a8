//! The ISO 3888-2 double lane change as a test of the car, not of the driver: with the default
//! driver (0.7 s preview on the reference line laid for the cones) the passive car passes on
//! mu 0.75 at a moderate speed, and fails near the limit of what the road and the course allow.

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::Config;
use tvgw::control::Mode;
use tvgw::gateway::Gateway;
use tvgw::sim::closed_loop::{self, SimVehicle, Summary};
use tvgw::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};

fn dlc(mode: Mode, speed_kph: f64, mu: f64) -> Summary {
    let config = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let opts = ScenarioOptions {
        speed_kph: Some(speed_kph),
        mu: Some(mu),
        ..Default::default()
    };
    let scenario = Scenario::build(ScenarioName::Dlc, &config.vehicle, opts).unwrap();
    let vehicle = SimVehicle::new(&config.vehicle, &config.plant, scenario, &net, &map).unwrap();
    let mut gw = Gateway::new(&config.core(), net, map, mode).unwrap();
    let s = closed_loop::run(vehicle, &mut gw).summary;
    eprintln!("dlc {mode:?} {speed_kph} km/h mu {mu}: {}", s.line());
    s
}

#[test]
fn default_duration_covers_the_course() {
    let v = Config::embedded().vehicle;
    for kph in [35.0, 60.0, 95.0] {
        let s = Scenario::build(
            ScenarioName::Dlc,
            &v,
            ScenarioOptions {
                speed_kph: Some(kph),
                ..Default::default()
            },
        )
        .unwrap();
        let end = s.course.as_ref().unwrap().end_x_m(&v);
        // The rear leaves the last gate at least 2 s before the end (allowing for the speed
        // the coasting car loses), and not much later than that.
        let at_entry_speed = end / (kph / 3.6);
        assert!(
            s.duration_s > at_entry_speed + 2.0,
            "{kph}: {}",
            s.duration_s
        );
        assert!(
            s.duration_s < 1.5 * at_entry_speed + 2.0,
            "{kph}: {}",
            s.duration_s
        );
    }
}

#[test]
fn passive_car_passes_cleanly_at_50_kph_on_mu_075() {
    let s = dlc(Mode::Off, 50.0, 0.75);
    let lanes = s.lanes.unwrap();
    assert!(
        lanes.reached_end,
        "the default duration must reach the last gate"
    );
    assert!(lanes.in_lanes(), "{}", s.line());
    assert!(s.peak_abs_beta_rad.to_degrees() < 5.0);
}

#[test]
fn slow_entry_still_reaches_the_last_gate() {
    let lanes = dlc(Mode::Off, 30.0, 0.75).lanes.unwrap();
    assert!(lanes.reached_end);
}

#[test]
fn passive_car_fails_near_the_limit() {
    // 70 km/h on mu 0.75: above the fastest pass the course allows (65.5 km/h,
    // tests/dlc_geometric_bound.rs).
    let s = dlc(Mode::Off, 70.0, 0.75);
    let lanes = s.lanes.unwrap();
    assert!(lanes.reached_end);
    assert!(
        !lanes.in_lanes() || s.peak_abs_beta_rad.to_degrees() > 5.0,
        "{}",
        s.line()
    );
}
