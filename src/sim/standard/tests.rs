//! Unit tests of the catalogue's shared helpers: sampling a trace, the sideslip judgement,
//! the criteria's bounds and the circle driver.

use super::*;

fn row(t: f64, beta_deg: f64, y: f64) -> TraceRow {
    let mut r = TraceRow {
        t_s: t,
        ..TraceRow::default()
    };
    r.truth.beta_rad = beta_deg.to_radians();
    r.truth.y_m = y;
    r
}

#[test]
fn sampling_interpolates_and_holds_the_ends() {
    let rows = [
        row(0.0, 0.0, 0.0),
        row(0.005, 1.0, 2.0),
        row(0.01, -3.0, 4.0),
    ];
    assert_eq!(sample(&rows, -1.0, |r| r.truth.y_m), 0.0);
    assert!((sample(&rows, 0.0025, |r| r.truth.y_m) - 1.0).abs() < 1e-12);
    assert!((sample(&rows, 0.0075, |r| r.truth.y_m) - 3.0).abs() < 1e-12);
    assert_eq!(sample(&rows, 5.0, |r| r.truth.y_m), 4.0);
    assert!((peak_beta(&rows, 0.0).to_degrees() - 3.0).abs() < 1e-9);
    assert!((peak_beta(&rows, 0.004).to_degrees() - 3.0).abs() < 1e-9);
    let run = judge_beta(
        Run::new(Test::Fishhook, "g".into(), "k".into()),
        &rows,
        BETA_STABLE_RAD,
    );
    assert!(run.stable && run.passed());
    let run = judge_beta(
        Run::new(Test::Fishhook, "g".into(), "k".into()),
        &rows,
        2f64.to_radians(),
    );
    assert!(!run.stable && !run.passed());
}

#[test]
fn criteria_pass_inside_their_bounds_only() {
    assert!(Criterion::at_most("x", 1.0, 1.0, "-").passed());
    assert!(!Criterion::at_most("x", 1.01, 1.0, "-").passed());
    assert!(Criterion::at_least("x", 1.83, 1.83, "m").passed());
    assert!(!Criterion::at_least("x", f64::NAN, 1.83, "m").passed());
}

#[test]
fn the_circle_path_has_the_radius() {
    let v = VehicleParams::default();
    let d = circle_driver(&v, 100.0, 30.0, 300.0, -1.0, 1.0).unwrap();
    let p = d.path();
    let last = p.len() - 1;
    let (x, y) = (p.x_m[last] - 30.0, p.y_m[last] + 100.0);
    assert!((x.hypot(y) - 100.0).abs() < 1e-9);
    assert!(p.y_m[last] < 0.0);
}
