//! Traction on a split-friction launch (docs/standard-tests.md, "Split-mu acceleration"):
//! full pedal (4000 Nm) from 20 km/h with one side's wheels on mu 0.3 and the other's on
//! mu 1.0, the steering wheel straight.
//!
//! Before: the low side's wheels spun up within 40 ms, the wheel-speed spread check took
//! the spin for a sensor fault and dropped the control, the even split then spun them to ten
//! times the car's speed, past the wheel-speed range, and the control never came back; the
//! car turned 14 deg towards the high side in 3 s, as the passive car does. Now each wheel's
//! own motor confirms its speed (a spread is slip), the slip limiter's bound holds the
//! request as well as the accumulator under drive, the yaw modes keep their left-right split
//! where the driver's sum is out of reach, and the guard lets a sum below the driver's
//! request through while the wheels slip.

use tvgw::can::map::SignalMap;
use tvgw::can::status::STATE_ACTIVE;
use tvgw::can::Network;
use tvgw::config::Config;
use tvgw::control::Mode;
use tvgw::sim::closed_loop::RunResult;
use tvgw::sim::mismatch;
use tvgw::sim::standard::split_mu::{scenario_split, HEADING_AFTER_S, PEDAL_S};
use tvgw::sim::standard::{sample, Bench};

fn launch(bench: &Bench, low: f64) -> RunResult {
    bench
        .run(scenario_split(&bench.vehicle, low).unwrap())
        .unwrap()
}

/// (heading change [deg] and speed [m/s] 3 s after the pedal, largest wheel slip after the
/// pedal, cycles not ACTIVE after the start).
fn figures(r: &RunResult) -> (f64, f64, f64, usize) {
    let t = PEDAL_S + HEADING_AFTER_S;
    let heading = sample(&r.rows, t, |row| row.truth.psi_rad)
        .to_degrees()
        .abs();
    let speed = sample(&r.rows, t, |row| row.truth.u_mps);
    let after = r.rows.iter().filter(|row| row.t_s >= PEDAL_S);
    let slip = after
        .flat_map(|row| row.truth.kappa)
        .fold(0.0f64, |m, k| m.max(k.abs()));
    let dropped = r
        .rows
        .iter()
        .filter(|row| row.t_s > 0.2 && row.state != STATE_ACTIVE)
        .count();
    (heading, speed, slip, dropped)
}

#[test]
fn the_default_launches_straight_on_split_friction_without_dropping_the_control() {
    let config = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let nominal = &mismatch::documented()[0];
    let passive = nominal.bench(&config, &net, &map, Mode::Off);
    let default = nominal.bench(&config, &net, &map, Mode::MpcCoupled);
    for low in [1.0, -1.0] {
        let (p_heading, p_speed, p_slip, _) = figures(&launch(&passive, low));
        let (heading, speed, slip, dropped) = figures(&launch(&default, low));
        let what = format!(
            "low side {low:+}: heading {heading:.2} deg (passive {p_heading:.2}), speed \
             {speed:.2} m/s (passive {p_speed:.2}), slip {slip:.2} (passive {p_slip:.2}), \
             {dropped} cycles not ACTIVE"
        );
        // The passive car: the low side spins at several times the car's speed and the car
        // turns towards the high side.
        assert!(p_heading > 10.0 && p_slip > 5.0, "{what}");
        // The default: straight, the wheels' slip bounded, the control never dropped.
        assert!(heading < 0.5, "{what}");
        assert!(slip < 1.5, "{what}");
        assert_eq!(dropped, 0, "{what}");
        // And it drives away: from 5.6 m/s, at least 80 % of the passive car's gain in
        // speed, which spins its wheels to get it (measured: 85 %).
        let start = 20.0 / 3.6;
        assert!(speed - start >= 0.8 * (p_speed - start), "{what}");
    }
}
