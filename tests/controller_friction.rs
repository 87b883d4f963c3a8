//! The yaw controller when the road friction it is given is wrong or missing: the closed
//! loop of `tvgw simulate` (lane change at the mu 0.5 limit, 50 km/h, the default 0.7 s
//! driver), with the `ROAD_FRICTION` frames rewritten or stopped on their way to the
//! gateway by the vehicle's fault injector (what `sim-ecu --fault` uses).
//!
//! The paper assumes mu known. Our estimator keeps mu at or above what the measured
//! acceleration has shown (`friction_observer`), and `default_mu`, used while the friction
//! frame is missing, is low; together they make a low or missing friction value safe.
//! A value that reads high is not caught (docs/tuning.md, "Friction").

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::Config;
use tvgw::control::Mode;
use tvgw::gateway::Gateway;
use tvgw::sim::closed_loop::{self, SimVehicle, Summary};
use tvgw::sim::faults::{FaultInjector, FaultSpec};
use tvgw::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};

/// The lane change on mu 0.5 at `speed_kph` with `fault` (a `--fault` spec, or none) on the
/// way to the gateway, `edit` applied to the configuration.
fn lane_change(speed_kph: f64, fault: Option<&str>, edit: impl Fn(&mut Config)) -> Summary {
    let mut config = Config::embedded();
    edit(&mut config);
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let opts = ScenarioOptions {
        speed_kph: Some(speed_kph),
        mu: Some(0.5),
        ..Default::default()
    };
    let scenario = Scenario::build(ScenarioName::Dlc, &config.vehicle, opts).unwrap();
    let specs: Vec<FaultSpec> = fault.iter().map(|s| s.parse().unwrap()).collect();
    let injector = FaultInjector::new(&specs, &net).unwrap();
    let vehicle = SimVehicle::new(&config.vehicle, &config.plant, scenario, &net, &map)
        .unwrap()
        .with_faults(injector);
    let mut gw = Gateway::new(&config.core(), net, map, Mode::MpcCoupled).unwrap();
    let s = closed_loop::run(vehicle, &mut gw).summary;
    eprintln!("{} km/h, {fault:?}: {}", speed_kph, s.line());
    s
}

const READS_LOW: &str = "value:ROAD_FRICTION.FRICTION_COEFF=0.3@0";
const MISSING: &str = "stop:ROAD_FRICTION@0";

fn deg(x: f64) -> f64 {
    x.to_degrees()
}

#[test]
fn a_friction_value_that_reads_low_stays_safe_with_the_observer_and_spins_without() {
    let with = lane_change(50.0, Some(READS_LOW), |_| {});
    let without = lane_change(50.0, Some(READS_LOW), |c| {
        c.controller.friction_observer = false
    });
    let truth = lane_change(50.0, None, |_| {});
    // With the observer the car passes as it does with the true friction ...
    assert!(
        truth.lanes.is_some_and(|l| l.in_lanes()),
        "{}",
        truth.line()
    );
    assert!(deg(with.peak_abs_beta_rad) < 2.0, "{}", with.line());
    // ... without it the reference is capped at 0.3 g / u and the controller fights the
    // driver into a slide (past the study's 5 deg).
    assert!(deg(without.peak_abs_beta_rad) > 10.0, "{}", without.line());
}

#[test]
fn a_missing_friction_value_is_safe_at_the_low_default() {
    let missing = lane_change(50.0, Some(MISSING), |_| {});
    assert!(deg(missing.peak_abs_beta_rad) < 2.0, "{}", missing.line());
    // Past the limit as well: the car leaves the lanes but does not slide.
    let fast = lane_change(55.0, Some(MISSING), |_| {});
    assert!(deg(fast.peak_abs_beta_rad) < 5.0, "{}", fast.line());
    // A dry-road default (0.9) would be the value that reads high: the reference asks for
    // a yaw rate the road cannot give and, past the limit and without the stability
    // envelope, the car spins; the envelope keeps it to the sideslip of the low default.
    let dry = |envelope: bool| {
        lane_change(55.0, Some(MISSING), |c| {
            c.controller.default_mu = 0.9;
            c.controller.envelope = envelope;
        })
    };
    let without = dry(false);
    assert!(deg(without.peak_abs_beta_rad) > 20.0, "{}", without.line());
    let with = dry(true);
    assert!(deg(with.peak_abs_beta_rad) < 2.0, "{}", with.line());
}
