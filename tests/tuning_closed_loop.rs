//! Closed-loop checks of the tuned defaults (docs/tuning.md), the whole loop as `tvgw sweep`
//! runs it: the ISO 3888-2 lane change driven by the preview driver's best attempt and the
//! step steer, `mpc-coupled` at the defaults against the paper's `nonpredictive` and `mpc`
//! at Table 4 (`--preset paper`) and the uncontrolled car. Speeds are the ones around the
//! limits the study found; a handful of runs, so they run in a debug build.

use tvgw::can::map::SignalMap;
use tvgw::can::Network;
use tvgw::config::Config;
use tvgw::control::{ControllerParams, Mode};
use tvgw::sim::closed_loop::LoopParams;
use tvgw::sim::study::{self, Candidate, Maneuver, RunRow, StudySpec, Weights};

struct Bench {
    params: LoopParams,
    net: Network,
    map: SignalMap,
}

fn bench() -> Bench {
    let net = Network::embedded();
    let map = SignalMap::embedded(&net).unwrap();
    Bench {
        params: Config::embedded().sim_loop(),
        net,
        map,
    }
}

/// The bench of the paper's controllers: the paper exactly, without the stability envelope
/// (`ControllerParams::paper()`).
fn paper_bench() -> Bench {
    let mut b = bench();
    b.params.core.controller.envelope = false;
    b
}

fn tuned(mode: Mode) -> Candidate {
    Candidate {
        mode,
        weights: Weights::of(mode, &ControllerParams::default()),
    }
}

fn paper(mode: Mode) -> Candidate {
    Candidate {
        mode,
        weights: Weights::of(mode, &ControllerParams::paper()),
    }
}

/// The best attempt over `previews` of `c` in the lane change at `speed_kph`, `mu`.
fn dlc(b: &Bench, c: Candidate, speed_kph: f64, mu: f64, previews: &[f64]) -> RunRow {
    let spec = StudySpec {
        previews_s: previews.to_vec(),
        candidates: vec![c],
        ..StudySpec::documented()
    };
    study::best_attempt(
        &b.params,
        &b.net,
        &b.map,
        &spec,
        0,
        Maneuver::Dlc { speed_kph, mu },
    )
    .unwrap()
}

fn all_previews() -> Vec<f64> {
    StudySpec::documented().previews_s
}

fn describe(r: &RunRow) -> String {
    format!("preview {} s: {}", r.preview_s, r.summary.line())
}

/// mu 0.75: the coupled MPC passes at 55 km/h (with the stability envelope its ISO 3888-2
/// limit by bisection is 57 km/h; 60 without it); neither paper controller passes at
/// 55 km/h with any of the driver's attempts (their limit is 50).
#[test]
fn coupled_passes_faster_than_the_paper_controllers_at_mu_075() {
    let b = bench();
    let c = dlc(&b, tuned(Mode::MpcCoupled), 55.0, 0.75, &all_previews());
    assert!(c.passed(), "mpc-coupled at 55 km/h: {}", describe(&c));
    let b = paper_bench();
    for mode in [Mode::Nonpredictive, Mode::Mpc] {
        let r = dlc(&b, paper(mode), 55.0, 0.75, &all_previews());
        assert!(!r.passed(), "{mode:?} at 55 km/h passed: {}", describe(&r));
    }
}

/// mu 0.5: the coupled MPC passes at 50 km/h; neither paper controller passes at 45 km/h
/// (their limit in the study is 40).
#[test]
fn coupled_passes_faster_than_the_paper_controllers_at_mu_05() {
    let b = bench();
    let c = dlc(&b, tuned(Mode::MpcCoupled), 50.0, 0.5, &all_previews());
    assert!(c.passed(), "mpc-coupled at 50 km/h: {}", describe(&c));
    let b = paper_bench();
    for mode in [Mode::Nonpredictive, Mode::Mpc] {
        let r = dlc(&b, paper(mode), 45.0, 0.5, &all_previews());
        assert!(!r.passed(), "{mode:?} at 45 km/h passed: {}", describe(&r));
    }
}

/// mu 0.75, 50 km/h, the same driver (the default 0.7 s preview): all three pass; the
/// coupled MPC does it with less tire utilisation and less time at the limit. (At mu 0.5 it
/// does not: it passes by using the tires' whole capacity longer, see docs/tuning.md.)
#[test]
fn coupled_uses_less_of_the_tires_at_mu_075() {
    let b = bench();
    let c = dlc(&b, tuned(Mode::MpcCoupled), 50.0, 0.75, &[0.7]);
    assert!(c.passed(), "mpc-coupled: {}", describe(&c));
    let pb = paper_bench();
    for mode in [Mode::Nonpredictive, Mode::Mpc] {
        let r = dlc(&pb, paper(mode), 50.0, 0.75, &[0.7]);
        assert!(r.passed(), "{mode:?}: {}", describe(&r));
        assert!(
            c.summary.peak_rho2_max < r.summary.peak_rho2_max,
            "peak rho2_max: mpc-coupled {:.4} against {mode:?} {:.4}",
            c.summary.peak_rho2_max,
            r.summary.peak_rho2_max
        );
        assert!(
            c.summary.time_saturated_s < 0.5 * r.summary.time_saturated_s,
            "time saturated: mpc-coupled {:.3} s against {mode:?} {:.3} s",
            c.summary.time_saturated_s,
            r.summary.time_saturated_s
        );
    }
}

/// Step steer (Table 3): the coupled MPC's yaw-rate t90 is no slower than the passive car's
/// (the bound; measured 0.295 s against 0.320 s, overshoot 2.9 %); the paper's
/// controllers at Table 4 are about 3x.
#[test]
fn coupled_step_steer_rises_no_slower_than_the_passive_car() {
    let b = bench();
    let run = |c: Candidate| {
        study::run_one(&b.params, &b.net, &b.map, &c, Maneuver::StepSteer, 1.5).unwrap()
    };
    let off = run(tuned(Mode::Off));
    let coupled = run(tuned(Mode::MpcCoupled));
    assert!(off.rise_time_s.is_finite() && coupled.rise_time_s.is_finite());
    eprintln!(
        "t90: mpc-coupled {:.3} s, off {:.3} s, overshoot {:.2} %",
        coupled.rise_time_s, off.rise_time_s, coupled.overshoot_pct
    );
    assert!(
        coupled.rise_time_s <= off.rise_time_s,
        "t90: mpc-coupled {:.3} s, off {:.3} s",
        coupled.rise_time_s,
        off.rise_time_s
    );
    assert!(
        coupled.overshoot_pct < 5.0,
        "overshoot {:.1} %",
        coupled.overshoot_pct
    );
    assert!(coupled.peak_abs_beta_rad < study::BETA_LIMIT_RAD);
}
