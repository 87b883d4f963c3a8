//! The estimator's error against the simulated plant's truth, in the closed loop that
//! `tvgw simulate` runs (Magic Formula plant, relaxation lengths, motor lag, sensor frames
//! with the plant's noise and biases, the gateway's per-cycle core).
//!
//! The plant's tires and roll dynamics are not the estimator's model, so the bounds below
//! are what the estimator achieves, with margin about 2, and fail if it degrades. Measured:
//! step steer (Table 3): |u| error <= 0.03 m/s, v RMS 0.022 m/s, |beta| error <= 0.11 deg,
//! Fz 3.5 % RMS, axle Fy 1.8 % of m g RMS, rho2_max 0.095 RMS; lane change at the limit
//! (100 km/h, 0.7 s preview, mu 0.75): 0.13 m/s, 0.073 m/s, 0.32 deg, 2.4 %, 2.0 %, 0.086.

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::Config;
use tvgw::control::{Estimate, Mode};
use tvgw::gateway::Gateway;
use tvgw::sim::closed_loop::{self, RunResult, SimVehicle};
use tvgw::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};

fn run(name: ScenarioName, mode: Mode, opts: ScenarioOptions) -> (RunResult, Vec<Estimate>) {
    let config = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let scenario = Scenario::build(name, &config.vehicle, opts).unwrap();
    let vehicle = SimVehicle::new(&config.vehicle, &config.plant, scenario, &net, &map).unwrap();
    let mut gw = Gateway::new(&config.core(), net, map, mode).unwrap();
    // The controller's estimate after every cycle.
    let mut estimates = Vec::new();
    let r = closed_loop::run_with(vehicle, &mut gw, |gw| {
        estimates.push(*gw.controller().estimate())
    });
    (r, estimates)
}

#[derive(Debug, Default)]
struct Errors {
    max_u: f64,
    rms_v: f64,
    max_beta_deg: f64,
    /// Relative RMS error of the wheel loads.
    rel_fz: f64,
    /// RMS error of the front and rear axle lateral forces, relative to m g.
    rel_fy_axle: f64,
    /// RMS error of rho2_max.
    rms_rho2_max: f64,
}

fn errors(r: &RunResult, est: &[Estimate], mass_g: f64) -> Errors {
    let mut e = Errors::default();
    let (mut n, mut sv, mut sfz, mut sfy, mut srho) = (0usize, 0.0, 0.0, 0.0, 0.0);
    for (row, es) in r.rows.iter().zip(est) {
        // Skip the first half second (filters start) and cycles before the estimator runs.
        if row.t_s < 0.5 || es.u_mps == 0.0 {
            continue;
        }
        let t = &row.truth;
        n += 1;
        e.max_u = e.max_u.max((es.u_mps - t.u_mps).abs());
        sv += (es.v_mps - t.v_mps).powi(2);
        e.max_beta_deg = e
            .max_beta_deg
            .max((es.beta_rad - t.beta_rad).abs().to_degrees());
        for i in 0..4 {
            sfz += ((es.fz_n[i] - t.fz_n[i]) / t.fz_n[i]).powi(2) / 4.0;
        }
        let yf = (es.fy_n[0] + es.fy_n[1]) - (t.fy_n[0] + t.fy_n[1]);
        let yr = (es.fy_n[2] + es.fy_n[3]) - (t.fy_n[2] + t.fy_n[3]);
        sfy += ((yf / mass_g).powi(2) + (yr / mass_g).powi(2)) / 2.0;
        srho += (es.rho2_max - t.rho2_max()).powi(2);
    }
    let n = n.max(1) as f64;
    e.rms_v = (sv / n).sqrt();
    e.rel_fz = (sfz / n).sqrt();
    e.rel_fy_axle = (sfy / n).sqrt();
    e.rms_rho2_max = (srho / n).sqrt();
    e
}

#[test]
fn estimate_against_the_plant_truth() {
    let config = Config::embedded();
    let mg = config.vehicle.mass_kg * tvgw::vehicle::G;
    let cases = [
        (
            "step steer",
            ScenarioName::StepSteer,
            ScenarioOptions {
                duration_s: Some(4.0),
                ..Default::default()
            },
        ),
        (
            "lane change at the limit",
            ScenarioName::Dlc,
            ScenarioOptions {
                speed_kph: Some(100.0),
                preview_s: Some(0.7),
                duration_s: Some(6.0),
                ..Default::default()
            },
        ),
    ];
    for (what, name, opts) in cases {
        let (r, est) = run(name, Mode::Mpc, opts);
        let e = errors(&r, &est, mg);
        eprintln!("{what}: {e:?}");
        assert!(e.max_u < 0.3, "{what}: {e:?}");
        assert!(e.rms_v < 0.15, "{what}: {e:?}");
        assert!(e.max_beta_deg < 0.7, "{what}: {e:?}");
        assert!(e.rel_fz < 0.07, "{what}: {e:?}");
        assert!(e.rel_fy_axle < 0.04, "{what}: {e:?}");
        assert!(e.rms_rho2_max < 0.18, "{what}: {e:?}");
    }
}
