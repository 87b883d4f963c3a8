//! The closed loop as `tvgw simulate` runs it: plant -> sensor frames -> the gateway's
//! per-cycle core -> torque frames -> motors, checked against the paper's claims (step steer,
//! Table 3; double lane change, Table 5) and for repeatability.
//!
//! Where our plant does not show what the paper shows, the test asserts what we measure and
//! says why (docs/paper-reproduced.md has the numbers and the reasons).

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::Config;
use tvgw::control::Mode;
use tvgw::gateway::Gateway;
use tvgw::sim::closed_loop::{self, RunResult, SimVehicle};
use tvgw::sim::driver::SteerProfile;
use tvgw::sim::scenario::{Scenario, ScenarioName, ScenarioOptions};

fn run_with(config: &Config, name: ScenarioName, mode: Mode, opts: ScenarioOptions) -> RunResult {
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let scenario = Scenario::build(name, &config.vehicle, opts).unwrap();
    let vehicle = SimVehicle::new(&config.vehicle, &config.plant, scenario, &net, &map).unwrap();
    let mut gw = Gateway::new(&config.core(), net, map, mode).unwrap();
    closed_loop::run(vehicle, &mut gw)
}

fn run(name: ScenarioName, mode: Mode, opts: ScenarioOptions) -> RunResult {
    run_with(&Config::embedded(), name, mode, opts)
}

const MODES: [Mode; 3] = [Mode::Off, Mode::Nonpredictive, Mode::Mpc];

/// [-] the largest utilisation the torque requests ask of a tire (Eq 6 with the requested
/// longitudinal force T / r_w and the lateral force the tire carries, against its true
/// capacities): above 1 when a request leaves the friction ellipse, which the plant's
/// saturating tire never shows in its own rho2.
fn peak_requested_rho2(rows: &[tvgw::sim::trace::TraceRow], wheel_radius_m: f64) -> f64 {
    let mut peak = 0.0f64;
    for r in rows {
        let t = &r.truth;
        for i in 0..4 {
            let fx = r.torque_request_nm[i] / wheel_radius_m / t.fx_max_n[i].max(1.0);
            let fy = t.fy_n[i] / t.fy_max_n[i].max(1.0);
            peak = peak.max(fx * fx + fy * fy);
        }
    }
    peak
}

#[test]
fn same_seed_same_trace_other_seed_other_trace() {
    let opts = || ScenarioOptions {
        duration_s: Some(3.0),
        ..Default::default()
    };
    let a = run(ScenarioName::Dlc, Mode::Mpc, opts());
    let b = run(ScenarioName::Dlc, Mode::Mpc, opts());
    assert_eq!(a.rows.len(), b.rows.len());
    assert!(a.rows == b.rows, "same seed, different trace");
    let mut buf_a = Vec::new();
    let mut buf_b = Vec::new();
    tvgw::sim::trace::write_trace(&mut buf_a, &a.rows).unwrap();
    tvgw::sim::trace::write_trace(&mut buf_b, &b.rows).unwrap();
    assert_eq!(buf_a, buf_b);
    let mut cfg = Config::embedded();
    cfg.plant.sensors.seed = 99;
    let c = run_with(&cfg, ScenarioName::Dlc, Mode::Mpc, opts());
    assert!(a.rows != c.rows, "the seed must change the sensor noise");
}

#[test]
fn straight_ahead_stays_straight_with_equal_torques() {
    let profile = SteerProfile::from_points_deg(&[(0.0, 0.0)], "zero").unwrap();
    let opts = || ScenarioOptions {
        steer_profile: Some(profile.clone()),
        duration_s: Some(5.0),
        ..Default::default()
    };
    // Ideal sensors: nothing breaks the symmetry, the car runs dead straight on four equal
    // torques (quantised by the bus, the same on every wheel).
    let mut ideal = Config::embedded();
    ideal.plant.sensors = tvgw::sim::SensorNoise::ideal();
    for mode in MODES {
        let r = run_with(&ideal, ScenarioName::Profile, mode, opts());
        for row in &r.rows {
            let t = row.torque_request_nm;
            assert!(
                t.iter().all(|&x| x == t[0]),
                "{mode:?} at {}: {t:?}",
                row.t_s
            );
            assert!(row.truth.y_m.abs() < 1e-9 && row.truth.psi_rad.abs() < 1e-9);
        }
    }
    // Noisy sensors: the controllers answer the noise with small corrections; over 130 m
    // the car stays within 0.5 m and 0.5 deg of straight ahead.
    for mode in MODES {
        let r = run(ScenarioName::Profile, mode, opts());
        let last = r.rows.last().unwrap();
        assert!(last.truth.y_m.abs() < 0.5, "{mode:?}: y {}", last.truth.y_m);
        assert!(last.truth.psi_rad.abs() < 0.5f64.to_radians());
        for row in &r.rows {
            let t = row.torque_request_nm;
            let largest = t.iter().fold(0.0f64, |m, &x| m.max(x.abs()));
            assert!(largest < 50.0, "{mode:?} at {}: {t:?}", row.t_s);
        }
    }
}

#[test]
fn step_steer_both_controllers_track_after_the_transient() {
    let s: Vec<_> = MODES
        .iter()
        .map(|&m| run(ScenarioName::StepSteer, m, ScenarioOptions::default()).summary)
        .collect();
    for (m, x) in MODES.iter().zip(&s) {
        eprintln!("step-steer {m:?}: {}", x.line());
        // Well inside the tire's capacity, as in the paper's Figure 6.
        assert!(x.peak_rho2_max < 0.9, "{m:?}: {}", x.peak_rho2_max);
    }
    let (np, mpc) = (&s[1], &s[2]);
    for x in [np, mpc] {
        // After the transient (the last 3 s of 8) the yaw rate follows r_d within 1 deg/s RMS.
        assert!(
            x.rms_yaw_err_settled_radps.to_degrees() < 1.0,
            "{}",
            x.rms_yaw_err_settled_radps.to_degrees()
        );
    }
    // The paper: "the non-predictive controller shows faster rise, however it also has a
    // larger overshoot". Measured here: both overshoot r_d by about 1.6 % and differ by
    // less than 0.1 percentage points, either way with the sensor-noise seed. With Table 4's
    // gamma = 0.006 the penalty WF is negligible in SI units (below 1e-2 against Wdf = 80),
    // so the MPC and the non-predictive controller are nearly the same allocation and the
    // paper's ordering cannot be resolved on this plant (docs/paper-reproduced.md).
    assert!(
        mpc.overshoot_pct <= np.overshoot_pct + 0.1,
        "mpc {} % vs nonpredictive {} %",
        mpc.overshoot_pct,
        np.overshoot_pct
    );
    assert!(mpc.overshoot_pct < 5.0 && np.overshoot_pct < 5.0);
}

#[test]
fn dlc_paper_settings_report() {
    // Table 5 as given: 95 km/h, mu 0.75, ISO 3888-2, 1.5 s preview driver (the dlc default
    // preview is 0.7 s; the paper's 1.5 s is asked for here).
    let runs: Vec<_> = MODES
        .iter()
        .map(|&m| {
            let opts = ScenarioOptions {
                preview_s: Some(1.5),
                ..Default::default()
            };
            run(ScenarioName::Dlc, m, opts)
        })
        .collect();
    let s: Vec<_> = runs.iter().map(|r| r.summary).collect();
    for (m, x) in MODES.iter().zip(&s) {
        eprintln!("dlc {m:?}: {}", x.line());
    }
    let (off, np, mpc) = (&s[0], &s[1], &s[2]);
    // What the paper claims for MPC and what holds here: |beta| under 4 deg, and every
    // torque request inside the friction ellipse (the plant's own rho2_max cannot exceed 1,
    // its tires saturate; what the controller asks of them can).
    assert!(mpc.peak_abs_beta_rad.to_degrees() < 4.0);
    let wheel_radius = Config::embedded().vehicle.wheel_radius_m;
    let requested = peak_requested_rho2(&runs[2].rows, wheel_radius);
    eprintln!("dlc Mpc: peak requested rho2 {requested:.3}");
    assert!(requested < 1.0, "requested rho2 {requested}");
    // Both controllers reduce the sideslip of the passive car.
    assert!(mpc.peak_abs_beta_rad < off.peak_abs_beta_rad);
    assert!(np.peak_abs_beta_rad < off.peak_abs_beta_rad);
    // Measured difference from the paper: (1) the 1.5 s preview driver averages the ISO
    // 3888-2 offset over 40 m and cuts the course, so the car stays far below the limit
    // (rho2_max about 0.2) and no controller meets the cones; passing the gates at 95 km/h
    // needs more than 1 g of lateral acceleration, the road gives 0.75 g. (2) With Table 4's
    // gamma the penalty WF is negligible in SI units, so MPC and the non-predictive
    // controller act alike (within 5 % on every figure).
    for x in &s {
        let lanes = x.lanes.unwrap();
        assert!(!lanes.in_lanes());
    }
    assert!(mpc.peak_rho2_max < 0.5);
    let close = |a: f64, b: f64| (a - b).abs() <= 0.05 * a.abs().max(b.abs()) + 1e-6;
    assert!(close(mpc.peak_abs_beta_rad, np.peak_abs_beta_rad));
    assert!(close(mpc.peak_rho2_max, np.peak_rho2_max));
    assert!(close(mpc.rms_yaw_err_radps, np.rms_yaw_err_radps));
}

#[test]
fn dlc_at_the_limit_the_controllers_keep_the_car_that_spins_without_them() {
    // The same lane change with a 0.7 s preview: the driver follows the course closely enough
    // to use all of the road's grip. The passive car spins; both controllers hold it.
    let opts = || ScenarioOptions {
        preview_s: Some(0.7),
        ..Default::default()
    };
    let s: Vec<_> = MODES
        .iter()
        .map(|&m| run(ScenarioName::Dlc, m, opts()).summary)
        .collect();
    for (m, x) in MODES.iter().zip(&s) {
        eprintln!("dlc 0.7 s preview {m:?}: {}", x.line());
    }
    assert!(
        s[0].peak_abs_beta_rad.to_degrees() > 20.0,
        "off should spin"
    );
    for x in &s[1..] {
        assert!(x.peak_rho2_max > 0.95, "at the limit: {}", x.peak_rho2_max);
        assert!(x.peak_abs_beta_rad.to_degrees() < 4.0);
    }
}
