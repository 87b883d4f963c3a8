//! The envelope's unit tests (by hand: the band, the offsets, the washout, the reach).

use super::*;

fn params() -> ControllerParams {
    ControllerParams {
        envelope: true,
        envelope_beta_rate_radps: 2f64.to_radians(),
        envelope_beta_margin_rad: 1f64.to_radians(),
        envelope_washout_s: 1.0,
        envelope_bias_rate_radps: 0.5f64.to_radians(),
        // The clamp's slide test at the bias band (its own test below sets it apart).
        envelope_slide_rate_radps: 0.5f64.to_radians(),
        ..ControllerParams::default()
    }
}

fn motion(r: f64, ay: f64, beta: f64, beta_lin: f64) -> Motion {
    Motion {
        u_mps: 20.0,
        r_radps: r,
        ay_mps2: ay,
        du_dt_mps2: 0.0,
        delta_rad: 0.05,
        beta_est_rad: beta,
        beta_lin_rad: beta_lin,
        reach_radps: f64::INFINITY,
        mu_reach: 1.0,
        rate_offset_unknown_radps: 0.0,
        lat_offset_unknown_mps2: 0.0,
        offsets_learning: false,
        offsets_straight: false,
        offset_change_radps: 0.0,
    }
}

const DEG: f64 = std::f64::consts::PI / 180.0;

#[test]
fn linear_sideslip_by_hand() {
    // m 2000, lf 1.2, lr 1.6, rear axle 100 kN/rad; a_y 4 m/s2 at 20 m/s:
    // 1.6 * 4 / 400 - 2000 * 1.2 * 4 / (2.8 * 100000) = 0.016 - 0.034286.
    let b = linear_sideslip(2000.0, 1.2, 1.6, 100_000.0, 4.0, 20.0);
    assert!((b - (0.016 - 9600.0 / 280_000.0)).abs() < 1e-12, "{b}");
    assert_eq!(linear_sideslip(2000.0, 1.2, 1.6, 100_000.0, -4.0, 20.0), -b);
}

/// `n` cycles of `m` (the complementary filter settles on a steady motion).
fn settle(e: &mut Envelope, p: &ControllerParams, m: &Motion, n: usize) {
    for _ in 0..n {
        e.limit(p, m.r_radps, m, 0.005);
    }
}

#[test]
fn allowance_by_hand() {
    // c2 2 deg/s, dbeta 1 deg, c1 2 1/s.
    let (c2, db, c1) = (2.0 * DEG, 1.0 * DEG, 2.0);
    assert_eq!(allowance(0.5 * DEG, c2, db, c1), c2);
    assert_eq!(allowance(0.0, c2, db, c1), c2);
    assert!((allowance(-0.5 * DEG, c2, db, c1) - 1.0 * DEG).abs() < 1e-15);
    assert!(allowance(-DEG, c2, db, c1).abs() < 1e-15);
    // 2 deg past the margin: 2 * (-1 deg) per second back.
    assert!((allowance(-2.0 * DEG, c2, db, c1) + 2.0 * DEG).abs() < 1e-15);
}

#[test]
fn inside_the_band_the_reference_passes() {
    let p = params();
    let mut e = Envelope::default();
    // Steady left turn at the linear car's sideslip: once the filter has settled on it,
    // the band is a_y / u +- c2 (2 deg/s).
    let m = motion(0.2, 4.0, -2.0 * DEG, -2.0 * DEG);
    settle(&mut e, &p, &m, 2000);
    assert_eq!(e.limit(&p, 0.21, &m, 0.005), 0.21);
    let rep = *e.report();
    assert!(!rep.active);
    assert!((rep.beta_rad + 2.0 * DEG).abs() < 1e-5, "{rep:?}");
    assert!(
        (rep.upper_radps - (0.2 + 2.0 * DEG)).abs() < 1e-5,
        "{rep:?}"
    );
    // In a left turn the lower edge is dropped (one-sided: it could only hold the yaw
    // rate up); the mirror image keeps the lower edge and drops the upper one.
    assert_eq!(rep.lower_radps, f64::NEG_INFINITY, "{rep:?}");
    let mut e = Envelope::default();
    let m = motion(-0.2, -4.0, 2.0 * DEG, 2.0 * DEG);
    settle(&mut e, &p, &m, 2000);
    assert_eq!(e.limit(&p, -0.21, &m, 0.005), -0.21);
    let rep = *e.report();
    assert_eq!(rep.upper_radps, f64::INFINITY, "{rep:?}");
    assert!(
        (rep.lower_radps - (-0.2 - 2.0 * DEG)).abs() < 1e-5,
        "{rep:?}"
    );
}

#[test]
fn past_the_linear_cars_sideslip_the_reference_is_below_the_yaw_rate() {
    let p = params();
    // Oversteer in a left turn, settled: beta -6 deg where the linear car runs at -2,
    // 3 deg past the margin; upper = a_y / u + c1 (-3 deg) = 0.2 - 6 deg: a clockwise
    // demand below the yaw rate.
    let mut e = Envelope::default();
    let m = motion(0.2, 4.0, -6.0 * DEG, -2.0 * DEG);
    settle(&mut e, &p, &m, 2000);
    let r = e.limit(&p, 0.3, &m, 0.005);
    assert!((r - (0.2 - 6.0 * DEG)).abs() < 1e-5, "{r}");
    assert!(r < m.r_radps && e.report().active);
    // Mirror image: a right turn.
    let mut e = Envelope::default();
    let m = motion(-0.2, -4.0, 6.0 * DEG, 2.0 * DEG);
    settle(&mut e, &p, &m, 2000);
    let r = e.limit(&p, -0.3, &m, 0.005);
    assert!((r + (0.2 - 6.0 * DEG)).abs() < 1e-5, "{r}");
    // Less sideslip than the linear car, 1 deg past the margin: in a turn only the slide
    // side's edge is kept, so nothing asks the car to rotate into the turn beyond the
    // reference (r_d 0.15 passes), and the upper edge is a_y / u + c2.
    let mut u = Envelope::default();
    let m = motion(0.2, 4.0, 0.0, -2.0 * DEG);
    settle(&mut u, &p, &m, 2000);
    assert_eq!(u.limit(&p, 0.15, &m, 0.005), 0.15);
    assert!(u.report().lower_radps == f64::NEG_INFINITY);
    for r_d in [0.3, 0.4] {
        assert!((u.limit(&p, r_d, &m, 0.005) - (0.2 + 2.0 * DEG)).abs() < 1e-6);
    }
    // A slide coming back (beta' > 0 in a left turn, the yaw rate well below a_y / u) is
    // not held up: the reference 0 passes.
    let mut back = Envelope::default();
    let m = motion(0.05, 4.0, -6.0 * DEG, -2.0 * DEG);
    settle(&mut back, &p, &Motion { r_radps: 0.2, ..m }, 2000);
    assert_eq!(back.limit(&p, 0.0, &m, 0.005), 0.0);
    // Straight ahead (|a_y| under 0.5 m/s2) both edges stay.
    let mut s = Envelope::default();
    let m = motion(0.1, 0.2, 0.0, 0.0);
    settle(&mut s, &p, &m, 2000);
    assert!(s.report().lower_radps.is_finite() && s.report().upper_radps.is_finite());
}

#[test]
fn a_slide_the_estimator_misses_is_integrated_from_the_sensors() {
    let p = params();
    let mut e = Envelope::default();
    // The estimator says beta 0 while the yaw rate runs 0.1 rad/s ahead of a_y / u for
    // 0.5 s: the kinematic sideslip reaches -0.1 * 0.5, no washout (a slide).
    let m = motion(0.3, 4.0, 0.0, 0.0);
    for _ in 0..100 {
        e.limit(&p, 0.3, &m, 0.005);
    }
    assert!(
        (e.report().beta_rad + 0.05).abs() < 1e-4,
        "{:?}",
        e.report()
    );
    assert!(e.report().active);
    // A sideslip rate of a bias's size (0.3 deg/s) washes out: at most rate * T, and in
    // a steady turn, with the offset learnt, onto the estimate (0).
    let mut b = Envelope::default();
    let biased = motion(0.2 + 0.3 * DEG, 4.0, 0.0, 0.0);
    for _ in 0..2000 {
        b.limit(&p, 0.2, &biased, 0.005);
    }
    let beta = b.report().beta_rad;
    assert!(
        beta <= 0.0 && beta > -0.3 * DEG * 0.5,
        "{}",
        beta.to_degrees()
    );
    // Off, or below the control speed: the reference passes.
    let off = ControllerParams {
        envelope: false,
        ..p.clone()
    };
    assert_eq!(e.limit(&off, 0.3, &m, 0.005), 0.3);
    let slow = Motion { u_mps: 1.0, ..m };
    assert_eq!(e.limit(&p, 0.3, &slow, 0.005), 0.3);
    e.reset();
    assert_eq!(e.report(), &EnvelopeReport::default());
}

#[test]
fn the_offset_shown_straight_ahead_is_learnt_and_a_slide_gets_no_push() {
    let p = params();
    let mut e = Envelope::default();
    // Straight ahead with a yaw-rate bias of 0.3 deg/s: the sensors show beta' = -0.3
    // deg/s; learnt as their offset, the rate the envelope reads goes to zero.
    let straight = Motion {
        delta_rad: 0.0,
        ..motion(0.3 * DEG, 0.0, 0.0, 0.0)
    };
    settle(&mut e, &p, &straight, 1000);
    assert!(e.report().beta_rate_radps.abs() < 1e-6, "{:?}", e.report());
    // A left turn in which the car slides outward past the linear car's sideslip
    // (beta' -0.02 rad/s for 0.3 s): no reference above the yaw rate it has.
    let mut s = Envelope::default();
    let m = motion(0.22, 4.0, 0.0, 0.0);
    for _ in 0..60 {
        s.limit(&p, 0.35, &m, 0.005);
    }
    assert!((s.limit(&p, 0.35, &m, 0.005) - m.r_radps).abs() < 1e-12);
    let off = ControllerParams {
        envelope_no_push_while_sliding: false,
        ..p.clone()
    };
    let mut t = Envelope::default();
    for _ in 0..60 {
        t.limit(&off, 0.35, &m, 0.005);
    }
    // Without that rule, early in the slide the band still allows a push.
    assert!(
        t.limit(&off, 0.35, &m, 0.005) > m.r_radps,
        "{:?}",
        t.report()
    );
}

#[test]
fn slide_rate_by_hand() {
    // 0.9 deg/s, the bias band 0.25: an unlearnt offset of 0.4 deg/s lowers it to 0.5,
    // one of 1 deg/s to the band.
    let p = ControllerParams {
        envelope_slide_rate_radps: 0.9 * DEG,
        envelope_bias_rate_radps: 0.25 * DEG,
        ..ControllerParams::default()
    };
    assert!((slide_rate(&p, 0.0) - 0.9 * DEG).abs() < 1e-15);
    assert!((slide_rate(&p, 0.4 * DEG) - 0.5 * DEG).abs() < 1e-15);
    assert_eq!(slide_rate(&p, 1.0 * DEG), 0.25 * DEG);
}

#[test]
fn a_linear_transient_gets_its_push_unless_an_unlearnt_offset_could_hide_a_slide() {
    // The band wide (c2 12 deg/s, the default), so that only the clamp holds r_d at r.
    let p = ControllerParams {
        envelope_beta_rate_radps: 12.0 * DEG,
        envelope_slide_rate_radps: 0.9 * DEG,
        envelope_bias_rate_radps: 0.25 * DEG,
        ..params()
    };
    // A left turn at 20 m/s, a_y 4 m/s2, the sideslip growing outward at `rate` past the
    // linear car's (0) for 0.5 s; Eq 18 asks for 0.35 rad/s.
    let clamp = |rate: f64, unknown: f64| {
        let m = Motion {
            rate_offset_unknown_radps: unknown,
            ..motion(0.2 + rate, 4.0, 0.0, 0.0)
        };
        let mut e = Envelope::default();
        for _ in 0..100 {
            e.limit(&p, 0.35, &m, 0.005);
        }
        let out = e.limit(&p, 0.35, &m, 0.005);
        let r = e.report();
        assert!(
            r.beta_rad < -0.2 * DEG && r.upper_radps >= m.r_radps,
            "{r:?}"
        );
        (out - m.r_radps).abs() < 1e-12
    };
    // 0.6 deg/s outward, within what a linear car's lag (and a tire unlike the model's)
    // shows: not a slide, the band still lets r_d above the yaw rate.
    assert!(!clamp(0.6 * DEG, 0.0));
    // 1.5 deg/s: a slide, no push.
    assert!(clamp(1.5 * DEG, 0.0));
    // 0.6 deg/s with 0.5 deg/s of offset not yet learnt (a slide may read slower than it
    // is): the clamp acts.
    assert!(clamp(0.6 * DEG, 0.5 * DEG));
}

#[test]
fn the_offset_learnt_before_control_offsets_takes_it_off_is_handed_over() {
    let p = params();
    let mut e = Envelope::default();
    // Straight ahead with a yaw-rate offset of 1 deg/s that `control::offsets` has not yet
    // learnt (it owns the straight-ahead learning): the envelope's own learning takes most
    // of it (0.3 s of it, 0.5 s time constant), and the integral drifts meanwhile.
    let before = Motion {
        delta_rad: 0.0,
        ..motion(DEG, 0.0, 0.0, 0.0)
    };
    settle(&mut e, &p, &before, 60);
    let learnt = e.rate_bias_radps;
    assert!(learnt < -0.4 * DEG, "{learnt}");
    assert!(e.report().beta_rad < -0.05 * DEG, "{:?}", e.report());
    // Then `control::offsets` finds the car straight and takes the offset off over 0.5 s:
    // the measurements read zero at the end, and what the envelope had learnt of the offset
    // is handed over, not taken off a second time.
    let learning = Motion {
        offsets_learning: true,
        offsets_straight: true,
        offset_change_radps: -0.01 * DEG,
        ..before
    };
    for k in 1..=100 {
        let taken = Motion {
            r_radps: DEG * (1.0 - 0.01 * k as f64),
            ..learning
        };
        e.limit(&p, 0.0, &taken, 0.005);
    }
    assert!(e.rate_bias_radps.abs() < 1e-12, "{}", e.rate_bias_radps);
    assert!(e.report().beta_rate_radps.abs() < 1e-9, "{:?}", e.report());
    // What the integral drifted by before the offset was learnt is pulled out while the
    // learning converges (0.25 s pull): within a tenth of what it was after 0.5 s.
    let drift = e.report().beta_rad;
    assert!(drift < -0.05 * DEG, "{drift}");
    let converging = Motion {
        r_radps: 0.0,
        offset_change_radps: -1e-6 * DEG,
        ..learning
    };
    settle(&mut e, &p, &converging, 100);
    assert!(
        e.report().beta_rad.abs() < 0.15 * drift.abs(),
        "{:?}",
        e.report()
    );
    let done = Motion {
        r_radps: 0.0,
        ..before
    };
    settle(&mut e, &p, &done, 20);
    assert!(e.report().beta_rate_radps.abs() < 1e-9, "{:?}", e.report());
    // A right turn begins: the envelope reads no slide, so the reference passes.
    let turn = Motion {
        delta_rad: -0.02,
        ..motion(-0.2, -4.0, 0.0, 0.0)
    };
    settle(&mut e, &p, &turn, 20);
    assert_eq!(e.limit(&p, -0.21, &turn, 0.005), -0.21, "{:?}", e.report());
}

#[test]
fn a_steady_turns_offset_is_learnt_and_the_sideslip_stays_on_the_estimate() {
    // The defaults: bias band 0.25 deg/s, washout 6 s.
    let p = ControllerParams {
        envelope: true,
        ..ControllerParams::default()
    };
    // A steady left turn at the linear car's sideslip, -2 deg, where the sensors show a
    // sideslip rate of -0.3 deg/s (a yaw rate reading 0.3 deg/s high): beyond the band,
    // so without the steady-turn learning it would drift 0.3 deg/s for as long as the
    // turn lasts.
    let m = motion(0.2 + 0.3 * DEG, 4.0, -2.0 * DEG, -2.0 * DEG);
    let mut e = Envelope::default();
    settle(&mut e, &p, &m, 2000);
    let rep = *e.report();
    assert!((rep.beta_rad + 2.0 * DEG).abs() < 0.1 * DEG, "{rep:?}");
    assert!(rep.beta_rate_radps.abs() < 0.02 * DEG, "{rep:?}");
    // The band bounds the true rate: its upper edge is a_y / u less the offset + c2.
    let c2 = p.envelope_beta_rate_radps;
    assert!(
        (rep.upper_radps - (0.2 + 0.3 * DEG + c2)).abs() < 0.02 * DEG,
        "{rep:?}"
    );
    // An offset beyond what an IMU's can make of it (5 deg/s) is learnt only up to that:
    // 1.5 deg/s + 0.45 m/s2 / 20 m/s.
    let far = motion(0.2 + 5.0 * DEG, 4.0, -2.0 * DEG, -2.0 * DEG);
    let mut f = Envelope::default();
    settle(&mut f, &p, &far, 2000);
    let max = MAX_R_BIAS_RADPS + MAX_AY_BIAS_MPS2 / 20.0;
    let rate = f.report().beta_rate_radps;
    assert!((rate - (-5.0 * DEG + max)).abs() < 1e-4, "{rate} {max}");
}

/// The sideslip after `n` cycles of `m` with the steering winding on (not a steady turn),
/// from an envelope that learnt a steady turn's offset at 20 m/s.
fn after_the_speed_changed(p: &ControllerParams, m: Motion, n: usize) -> f64 {
    let mut e = Envelope::default();
    // A steady left turn at 20 m/s whose sensors show -0.3 deg/s of sideslip rate.
    let learnt = Motion {
        lat_offset_unknown_mps2: m.lat_offset_unknown_mps2,
        ..motion(0.2 + 0.3 * DEG, 4.0, -2.0 * DEG, -2.0 * DEG)
    };
    settle(&mut e, p, &learnt, 2000);
    let mut m = m;
    for _ in 0..n {
        m.delta_rad += 0.005 * 0.5 * DEG;
        e.limit(p, m.r_radps, &m, 0.005);
    }
    e.report().beta_rad
}

#[test]
fn an_offset_learnt_at_another_speed_is_counted_as_slide_by_what_it_may_be_off() {
    let p = ControllerParams {
        envelope: true,
        ..ControllerParams::default()
    };
    // The same sideslip rate shown at 16 m/s (a_y 3.2 m/s2): the learnt sum a_y's offset /
    // u - r's is right if it is all the gyro's; with 0.45 m/s2 of the accelerometer's
    // unknown, it may be off by 0.45 (1 / 16 - 1 / 20) = 0.32 deg/s, counted outward
    // (more slide: negative in a left turn) for 1 s of a turn that is not steady.
    let slower = |unknown: f64| Motion {
        u_mps: 16.0,
        lat_offset_unknown_mps2: unknown,
        ..motion(0.2 + 0.3 * DEG, 3.2, -2.0 * DEG, -2.0 * DEG)
    };
    let counted = after_the_speed_changed(&p, slower(0.45), 200);
    let known = after_the_speed_changed(&p, slower(0.0), 200);
    // The steady check takes about 0.2 s to see the steering wind on, and learns at the new
    // speed meanwhile: some 7 % of the error goes before the turn is not steady.
    let err = 0.45 * (1.0 / 16.0 - 1.0 / 20.0f64).to_degrees();
    let moved = (counted - known).to_degrees();
    assert!(moved < -0.9 * err && moved > -err, "{moved}");
    assert!(
        (known + 2.0 * DEG).abs() < 0.01 * DEG,
        "{}",
        known.to_degrees()
    );
    // At the speed it was learnt at, nothing is counted.
    let same = |unknown: f64| Motion {
        lat_offset_unknown_mps2: unknown,
        ..motion(0.2 + 0.3 * DEG, 4.0, -2.0 * DEG, -2.0 * DEG)
    };
    let a = after_the_speed_changed(&p, same(0.45), 200);
    assert!(
        (a - after_the_speed_changed(&p, same(0.0), 200)).abs() < 1e-9,
        "{a}"
    );
    // A right turn counts it the other way (outward is positive there).
    let right = Motion {
        u_mps: 16.0,
        lat_offset_unknown_mps2: 0.45,
        ..motion(-(0.2 + 0.3 * DEG), -3.2, 2.0 * DEG, 2.0 * DEG)
    };
    let mut e = Envelope::default();
    let learnt = Motion {
        lat_offset_unknown_mps2: 0.45,
        ..motion(-(0.2 + 0.3 * DEG), -4.0, 2.0 * DEG, 2.0 * DEG)
    };
    settle(&mut e, &p, &learnt, 2000);
    let mut m = right;
    for _ in 0..200 {
        m.delta_rad -= 0.005 * 0.5 * DEG;
        e.limit(&p, m.r_radps, &m, 0.005);
    }
    let b = e.report().beta_rad.to_degrees() - 2.0;
    assert!(b > 0.9 * err && b < err, "{b}");
}

#[test]
fn a_slow_slide_is_not_learnt_and_not_washed_in() {
    let p = ControllerParams {
        envelope: true,
        ..ControllerParams::default()
    };
    // A left turn in which the driver winds on steering (0.5 deg/s of road-wheel angle)
    // while the car slides outward at 0.2 deg/s, inside the bias band; the tire model
    // says the sideslip stays at -2 deg. Not steady: no offset is learnt, and the
    // estimate does not pull the sideslip back in: it integrates the slide.
    let mut e = Envelope::default();
    let mut m = motion(0.2 + 0.2 * DEG, 4.0, -2.0 * DEG, -2.0 * DEG);
    m.beta_est_rad = -2.0 * DEG;
    // Start on the estimate.
    settle(&mut e, &p, &motion(0.2, 4.0, -2.0 * DEG, -2.0 * DEG), 2000);
    for _ in 0..1000 {
        m.delta_rad += 0.005 * 0.5 * DEG;
        e.limit(&p, m.r_radps, &m, 0.005);
    }
    let beta = e.report().beta_rad;
    // 5 s at -0.2 deg/s from -2 deg is -3 deg. The steady check needs about 0.2 s to see
    // the ramp start, and takes that long for steady: the offset learnt meanwhile
    // (0.2 deg/s over 0.2 s of its 1 s time constant) costs a quarter of the slide.
    assert!(
        beta < -2.7 * DEG && beta > -3.0 * DEG,
        "{}",
        beta.to_degrees()
    );
    // An estimate further out than the integral does pull it out (the washout's 6 s).
    let mut out = Envelope::default();
    settle(
        &mut out,
        &p,
        &motion(0.2, 4.0, -2.0 * DEG, -2.0 * DEG),
        2000,
    );
    let mut m = motion(0.2, 4.0, -4.0 * DEG, -2.0 * DEG);
    for _ in 0..200 {
        m.delta_rad += 0.005 * 0.5 * DEG;
        out.limit(&p, m.r_radps, &m, 0.005);
    }
    let beta = out.report().beta_rad;
    assert!(
        beta < -2.2 * DEG && beta > -2.5 * DEG,
        "{}",
        beta.to_degrees()
    );
}

#[test]
fn the_reference_stays_within_reach_of_the_yaw_rate() {
    let p = params();
    let mut e = Envelope::default();
    // Understeer with room in the sideslip band, but only 0.05 rad/s of reach.
    let m = Motion {
        reach_radps: 0.05,
        ..motion(0.15, 4.0, 0.0, -2.0 * DEG)
    };
    assert!((e.limit(&p, 0.4, &m, 0.005) - 0.2).abs() < 1e-12);
    // A slide whose band lies beyond the reach: its near edge, r - reach.
    let m = Motion {
        reach_radps: 0.05,
        ..motion(0.4, 4.0, -15.0 * DEG, -2.0 * DEG)
    };
    assert!((e.limit(&p, 0.4, &m, 0.005) - 0.35).abs() < 1e-12);
}

#[test]
fn past_the_margin_either_way_is_seen() {
    let p = params();
    let db = p.envelope_beta_margin_rad;
    // Inside the margin (0.5 deg from the linear car's sideslip), and 3 deg past it on the
    // slide's side and on the other.
    for (beta, past) in [(-2.5, false), (-5.0, true), (1.0, true)] {
        let mut e = Envelope::default();
        settle(&mut e, &p, &motion(0.2, 4.0, beta * DEG, -2.0 * DEG), 2000);
        assert_eq!(e.past_margin(db), past, "{beta}: {:?}", e.report());
    }
    assert!(!Envelope::default().past_margin(db));
}

#[test]
fn across_a_dropout_the_sideslip_follows_the_imu() {
    let p = params();
    let mut e = Envelope::default();
    // In a steady left turn at 20 m/s on the estimate (0.2 deg), within the margin.
    let m = motion(0.2, 4.0, 0.2 * DEG, 0.0);
    settle(&mut e, &p, &m, 400);
    let beta0 = e.report().beta_rad;
    assert!(!e.past_margin(p.envelope_beta_margin_rad));
    assert_eq!(e.speed_mps(), 20.0);
    // The control drops; for 0.4 s the IMU shows the car sliding outward at
    // a_y / u - r = 0.2 - 0.3 = -0.1 rad/s, coasting at a_x -1 m/s2.
    let imu = Imu {
        r_radps: 0.3,
        ay_mps2: 4.0,
        ax_mps2: -1.0,
    };
    for _ in 0..80 {
        e.coast(&p, &imu, |_| 0.0, 0.005);
    }
    // beta' = a_y / u - r - beta u' / u with u dead-reckoned (20 -> about 19.6 m/s).
    let u = e.speed_mps();
    assert!((u - 19.56).abs() < 0.05, "{u}");
    let moved = (e.report().beta_rad - beta0) / DEG;
    let by_hand = (4.0 / 19.8 - 0.3) * 0.4 / DEG;
    assert!((moved - by_hand).abs() < 0.1, "{moved} against {by_hand}");
    // The envelope sees the car past its margin (the reach loses its margin, the band
    // demands the slide back) before the controller runs again.
    assert!(e.past_margin(p.envelope_beta_margin_rad));
    // The next controlled cycle starts from there, not from where the control dropped.
    let m = motion(0.3, 4.0, 0.0, 0.0);
    let out = e.limit(&p, 0.4, &m, 0.005);
    assert!(e.report().beta_rad < -2.0 * DEG, "{}", e.report().beta_rad);
    assert!(out < m.r_radps, "{out}: the recovery edge takes yaw out");
}

#[test]
fn a_long_or_slow_dropout_forgets_the_sideslip() {
    let p = params();
    let imu = Imu {
        r_radps: 0.3,
        ay_mps2: 4.0,
        ax_mps2: 0.0,
    };
    let mut e = Envelope::default();
    settle(&mut e, &p, &motion(0.3, 4.0, -2.0 * DEG, 0.0), 200);
    // 2 s of dropout are carried on; beyond, the state is forgotten.
    for _ in 0..390 {
        e.coast(&p, &imu, |_| 0.0, 0.005);
    }
    assert_ne!(e.report().beta_rad, 0.0);
    for _ in 0..20 {
        e.coast(&p, &imu, |_| 0.0, 0.005);
    }
    assert_eq!(e, Envelope::default());
    // Below the minimum control speed there is no sideslip to carry on.
    let mut slow = motion(0.3, 4.0, -2.0 * DEG, 0.0);
    slow.u_mps = 0.5 * p.min_control_speed_mps;
    e.limit(&p, 0.3, &slow, 0.005);
    e.coast(&p, &imu, |_| 0.0, 0.005);
    assert_eq!(e, Envelope::default());
}
