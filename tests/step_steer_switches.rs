//! ISO 7401 on the mismatched vehicles where a switch of the controller decides whether it
//! answers as the passive car does (docs/standard-tests.md, "Where it is weak";
//! docs/stability.md): `offset_handover`, on by default, in the frequency response with the
//! IMU's biases of opposite sense; `friction_lead`, off by default (the whole suite finds
//! one more run unstable where a Table 4 controller is stable with it), in the step with
//! 0.3 on the bus over a dry road. These tests hold what each one is for: with it on the
//! test passes, with it off it does not; and that the default passes the step with the
//! opposite biases.

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::Config;
use tvgw::control::Mode;
use tvgw::sim::mismatch;
use tvgw::sim::standard::suite::Entrant;
use tvgw::sim::standard::{run_test, sine_dwell, Context, Run, Test};

/// The ISO 7401 steps (both ways) of the default controller on the mismatched vehicle
/// `vehicle`, once as configured and once with `switch` applied, each judged against the
/// passive car's steps on that vehicle (A from its slowly increasing steer, as the suite).
fn iso_steps(vehicle: &str, switch: impl Fn(&mut Config)) -> (Vec<Run>, Vec<Run>) {
    let (as_configured, switched) = iso_runs(vehicle, Test::StepSteer, switch);
    let iso = |runs: Vec<Run>| -> Vec<Run> {
        let runs: Vec<Run> = runs
            .into_iter()
            .filter(|r| r.group.starts_with("ISO"))
            .collect();
        assert_eq!(runs.len(), 2, "{vehicle}: both ways");
        runs
    };
    (iso(as_configured), iso(switched))
}

/// The runs of `test` of the default controller on `vehicle`, as configured and with
/// `switch` applied, judged against the passive car's as the suite judges them.
fn iso_runs(vehicle: &str, test: Test, switch: impl Fn(&mut Config)) -> (Vec<Run>, Vec<Run>) {
    let base = Config::embedded();
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    let m = mismatch::documented()
        .into_iter()
        .find(|m| m.name == vehicle)
        .unwrap();
    let passive_bench = m.bench(&base, &net, &map, Mode::Off);
    let a_deg = sine_dwell::a_of(&sine_dwell::slowly_increasing_steer(&passive_bench).unwrap());
    let ctx = Context {
        a_deg,
        baseline: None,
    };
    let passive = run_test(&passive_bench, &ctx, test).unwrap();
    let ctx = Context {
        a_deg,
        baseline: Some(&passive),
    };
    let default = Entrant::of(Mode::MpcCoupled, &base).config(&base);
    let mut switched = default.clone();
    switch(&mut switched);
    let [as_configured, with_switch] = [default, switched].map(|config| {
        let bench = m.bench(&config, &net, &map, Mode::MpcCoupled);
        run_test(&bench, &ctx, test).unwrap()
    });
    (as_configured, with_switch)
}

/// Each run's failed criteria, named.
fn failures(runs: &[Run]) -> Vec<String> {
    runs.iter()
        .flat_map(|r| {
            r.criteria
                .iter()
                .filter(|c| !c.passed())
                .map(move |c| format!("{}: {} = {:.3} {}", r.key, c.name, c.value, c.unit))
        })
        .collect()
}

#[test]
fn the_default_passes_the_step_with_opposite_imu_biases() {
    // Measured: t90 0.205 / 0.215 s, overshoot 2.3 / 1.7 % (before the clamp's slide test,
    // the learning from the window's averages and the hand-over: 0.695 s to the left, 26.4 %
    // to the right, where the passive car passes).
    let (default, _) = iso_steps("IMU bias opposite", |_| {});
    assert!(failures(&default).is_empty(), "{:#?}", failures(&default));
}

#[test]
fn offset_handover_passes_the_frequency_response_with_opposite_imu_biases() {
    // Measured: resonance 1.000 with the hand-over, 1.167 without (the passive car's
    // + 0.02 is the bound): the offset taken off twice drifts the envelope's sideslip
    // outward and the no-push clamp holds r_d through much of the sweep.
    let (on, off) = iso_runs("IMU bias opposite", Test::FrequencyResponse, |c| {
        c.controller.offset_handover = false
    });
    assert_eq!((on.len(), off.len()), (1, 1));
    assert!(failures(&on).is_empty(), "{:#?}", failures(&on));
    assert!(
        !failures(&off).is_empty(),
        "the sweep passes without the hand-over too: update the docs"
    );
}

#[test]
fn friction_lead_passes_the_step_with_a_low_bus_friction() {
    // Measured: off, t90 0.825 / 0.925 s (the reference held at 0.3 g / u); on,
    // 0.225 / 0.225 s, overshoot 2.2 / 1.6 %.
    let (off, on) = iso_steps("mu reads 0.3", |c| c.controller.friction_lead = true);
    assert!(
        !failures(&off).is_empty(),
        "the default now passes: update the docs"
    );
    assert!(failures(&on).is_empty(), "{:#?}", failures(&on));
}
