//! A biased IMU (docs/standard-tests.md, docs/stability.md, "Sensor offsets").
//!
//! * The friction drop: the circle before the drop is a long corner with no straight to learn
//!   the sensors' offsets on. Before the envelope learnt the offset in a steady turn, the
//!   mismatch set's IMU (yaw rate +1 deg/s, lateral acceleration +0.3 m/s2) slid to 17 deg
//!   where the passive car stays at 2.3; before the envelope's integral allowed for the
//!   offsets not yet learnt, the biases of opposite sense (+1 deg/s, -0.3 m/s2) slid to
//!   10.0 deg to the right and the yaw-rate offset alone to 5.2 deg.
//!   The biases of opposite sense to the right slid 0.63 deg past the passive car (2.97 deg
//!   against 2.34) once the wheel-speed spread check no longer dropped the control at full
//!   lock: the offset the envelope learnt in the circle at 24 m/s is the sum a_y's offset /
//!   u - r's, and by the time the car had slowed to 20 m/s at full lock it read the slide
//!   0.15-0.3 deg/s slower than it was. The envelope now counts what an offset learnt at
//!   another speed may be off by as slide: 2.73 deg, +0.39.
//! * The ISO 4138 circle to the right with the biases of opposite sense spun (141 deg of
//!   sideslip) while the controller held the true yaw rate 1 deg/s above Eq 18's reference;
//!   its second of straight running before the steering now separates both offsets.

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::Config;
use tvgw::control::Mode;
use tvgw::gateway::Gateway;
use tvgw::sim::closed_loop::{self, SimVehicle};
use tvgw::sim::mismatch;
use tvgw::sim::standard::steady_circle::scenario_circle;
use tvgw::sim::standard::suite::BETA_EXCESS_RAD;
use tvgw::sim::standard::{friction_drop, peak_beta, BETA_STABLE_RAD};

/// [deg/s], [m/s2] the IMU biases checked: the mismatch set's three and the other signs.
const BIASES: [(f64, f64); 5] = [
    (1.0, 0.3),
    (1.0, -0.3),
    (1.0, 0.0),
    (-1.0, -0.3),
    (-1.0, 0.3),
];

#[test]
fn a_biased_imu_does_not_slide_past_the_passive_car_in_the_friction_drop() {
    let config = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let nominal = &mismatch::documented()[0];
    let passive = friction_drop::run(&nominal.bench(&config, &net, &map, Mode::Off)).unwrap();
    for (r_bias_deg, ay_bias) in BIASES {
        let mut bench = nominal.bench(&config, &net, &map, Mode::MpcCoupled);
        bench.plant.sensors.yaw_rate_bias_radps = f64::to_radians(r_bias_deg);
        bench.plant.sensors.lat_accel_bias_mps2 = ay_bias;
        for run in friction_drop::run(&bench).unwrap() {
            let p = passive.iter().find(|p| p.key == run.key).unwrap();
            let what = format!(
                "yaw rate {r_bias_deg:+} deg/s, a_y {ay_bias:+} m/s2, {}: peak |beta| {:.2} deg \
                 against the passive car's {:.2}",
                run.key,
                run.peak_beta_rad.to_degrees(),
                p.peak_beta_rad.to_degrees()
            );
            assert!(run.stable && run.peak_beta_rad < BETA_STABLE_RAD, "{what}");
            assert!(
                run.peak_beta_rad - p.peak_beta_rad <= BETA_EXCESS_RAD,
                "{what}"
            );
        }
    }
}

#[test]
fn the_straight_before_the_iso_4138_circle_separates_both_offsets() {
    let config = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let opposite = mismatch::documented()
        .into_iter()
        .find(|m| m.slug() == "imu-bias-opposite")
        .unwrap();
    let (vehicle, plant) = opposite.plant_of(&config);
    let (r_bias, ay_bias) = (
        plant.sensors.yaw_rate_bias_radps,
        plant.sensors.lat_accel_bias_mps2,
    );
    let peak = |mode: Mode, plant| {
        let s = scenario_circle(&vehicle, -1.0, 1.0).unwrap();
        let v = SimVehicle::new(&vehicle, plant, s, &net, &map).unwrap();
        let mut gw = Gateway::new(&config.core(), net.clone(), map.clone(), mode).unwrap();
        let mut learnt = None;
        let mut cycles = 0;
        let r = closed_loop::run_with(v, &mut gw, |gw| {
            cycles += 1;
            // 1.0 s: the end of the straight, the steering begins.
            if cycles == 200 {
                let o = gw.controller().sensor_offsets();
                learnt = Some((o.yaw_rate_radps(), o.lat_accel_mps2()));
            }
        });
        (peak_beta(&r.rows, 0.0), learnt.unwrap())
    };
    let (passive, _) = peak(Mode::Off, &plant);
    let (beta, (r_learnt, ay_learnt)) = peak(Mode::MpcCoupled, &plant);
    // Learnt within 0.1 deg/s and 0.05 m/s2 in the second of straight running.
    assert!(
        (r_learnt - r_bias).abs() < 0.1f64.to_radians(),
        "yaw-rate offset {:.3} deg/s, learnt {:.3}",
        r_bias.to_degrees(),
        r_learnt.to_degrees()
    );
    assert!(
        (ay_learnt - ay_bias).abs() < 0.05,
        "a_y offset {ay_bias}, learnt {ay_learnt:.3}"
    );
    assert!(
        beta - passive <= BETA_EXCESS_RAD,
        "peak |beta| {:.2} deg against the passive car's {:.2}",
        beta.to_degrees(),
        passive.to_degrees()
    );
}
