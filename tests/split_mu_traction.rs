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
//!
//! The traction hold then broke the low side's wheels away every 0.5 s (7 and 6 times from
//! 1 s after the pedal to the end), rising straight back past the torque they broke away at,
//! and the guard's 1 s slip hold expired between two breakaways once they grew apart. The
//! hold now slows to a tenth of its rate just below that torque, the guard holds for 2.5 s,
//! and the wheels break away twice each; the car gains 92 % of the passive car's speed
//! (85 % before).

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

/// [s] from when the breakaways are counted, after the pedal (the first ones find the
/// torque the low side carries).
const SETTLED_S: f64 = 1.0;

/// How often a wheel of the low side (`low`: +1 left, -1 right) breaks away (its slip
/// crosses 0.1) from [`SETTLED_S`] after the pedal on.
fn breakaways(r: &RunResult, low: f64) -> usize {
    let wheels = if low > 0.0 { [0, 2] } else { [1, 3] };
    let rows: Vec<_> = r
        .rows
        .iter()
        .filter(|row| row.t_s >= PEDAL_S + SETTLED_S)
        .collect();
    wheels
        .iter()
        .map(|&i| {
            rows.windows(2)
                .filter(|w| w[0].truth.kappa[i] < 0.1 && w[1].truth.kappa[i] >= 0.1)
                .count()
        })
        .sum()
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
        let run = launch(&default, low);
        let (heading, speed, slip, dropped) = figures(&run);
        let breaks = breakaways(&run, low);
        let what = format!(
            "low side {low:+}: heading {heading:.2} deg (passive {p_heading:.2}), speed \
             {speed:.2} m/s (passive {p_speed:.2}), slip {slip:.2} (passive {p_slip:.2}), \
             {dropped} cycles not ACTIVE, {breaks} breakaways"
        );
        // The passive car: the low side spins at several times the car's speed and the car
        // turns towards the high side.
        assert!(p_heading > 10.0 && p_slip > 5.0, "{what}");
        // The default: straight, the wheels' slip bounded, the control never dropped.
        assert!(heading < 0.5, "{what}");
        assert!(slip < 1.5, "{what}");
        assert_eq!(dropped, 0, "{what}");
        // And it drives away: from 5.6 m/s, at least 90 % of the passive car's gain in
        // speed, which spins its wheels to get it (measured: 92 %), with the low side's
        // two wheels breaking away at most 6 times in all (measured: 4; 13 before).
        let start = 20.0 / 3.6;
        assert!(speed - start >= 0.9 * (p_speed - start), "{what}");
        assert!(breaks <= 6, "{what}");
    }
}
