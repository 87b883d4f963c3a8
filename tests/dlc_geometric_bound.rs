//! How fast can any car, driver and controller pass our ISO 3888-2 course? An upper bound from
//! geometry and friction alone, against which the lane limits of the tuning study are read.
//!
//! The bound: the smallest peak path curvature with which the wheels of the 1.90 m body can
//! pass every gate, found as a linear program (clarabel), and the largest lateral
//! acceleration the plant's four tires can give at their static loads on the road's mu. A
//! pass needs u^2 kappa_min <= a_max, so u <= sqrt(a_max / kappa_min). It is an upper bound:
//! it ignores the transients (the yaw rate and the tire forces build up with the yaw inertia
//! and the relaxation length), the load transfer (which lowers the axles' capacity), the
//! tracking error of any driver, and the sideslip (the body is taken along its path).
//!
//! Run with `--nocapture` to print the figures quoted in docs/tuning.md.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
};

use tvgw::sim::plant::Truth;
use tvgw::sim::scenario::{Course, Gate, LaneScore, DLC_ENTRY_X_M};
use tvgw::sim::{PlantParams, TireParams};
use tvgw::vehicle::VehicleParams;

/// [m] grid step of the path.
const DX: f64 = 0.25;

/// The minimum-peak-curvature CG path through `course` for the vehicle `v`, on x from
/// 30 m before the first gate to 25 m after the last: (x, y) points and kappa_min [1/m].
///
/// Variables y_0..y_(n-1) and t. The heading is the central difference of y, the curvature
/// the second difference; |curvature_i| <= t; every axle (front at x + lf, rear at x - lr)
/// that is inside a gate keeps both of its wheels, at y + offset * heading +- b/2, between
/// the gate's boundaries. The path starts straight on y = 0 and ends straight. A wheel of a
/// turned body lies up to b/2 sin(psi) ahead of or behind its axle: `reach_m` extends each
/// gate by that much, so that the path passes the exact cone check too.
fn min_curvature_path(course: &Course, v: &VehicleParams, reach_m: f64) -> (Vec<(f64, f64)>, f64) {
    let first = course.gates.first().map_or(0.0, |g| g.x0_m);
    let last = course.gates.last().map_or(0.0, |g| g.x1_m);
    let x0 = first - 30.0;
    let n = ((last + 25.0 - x0) / DX).ceil() as usize + 1;
    let x = |i: usize| x0 + i as f64 * DX;
    let half = v.body_width_m / 2.0;
    let (lf, lr) = (v.cg_to_front_m, v.cg_to_rear_m());
    // Rows of A x + s = b as (coefficients, b); equalities first.
    let mut eq: Vec<(Vec<(usize, f64)>, f64)> = vec![
        (vec![(0, 1.0)], 0.0),
        (vec![(1, 1.0)], 0.0),
        (vec![(n - 1, 1.0), (n - 2, -1.0)], 0.0),
    ];
    let mut ineq: Vec<(Vec<(usize, f64)>, f64)> = Vec::new();
    let t = n;
    for i in 1..n - 1 {
        let k = 1.0 / (DX * DX);
        for s in [1.0, -1.0] {
            ineq.push((
                vec![(i - 1, s * k), (i, -2.0 * s * k), (i + 1, s * k), (t, -1.0)],
                0.0,
            ));
        }
        for off in [lf, -lr] {
            let xa = x(i) + off;
            let inside = |g: &&Gate| xa >= g.x0_m - reach_m && xa <= g.x1_m + reach_m;
            for g in course.gates.iter().filter(inside) {
                let h = off / (2.0 * DX);
                let y_axle = vec![(i, 1.0), (i + 1, h), (i - 1, -h)];
                // Left wheel inside the left boundary, right wheel inside the right one.
                ineq.push((y_axle.clone(), g.y_left_m - half));
                ineq.push((
                    y_axle.iter().map(|&(j, c)| (j, -c)).collect(),
                    -(g.y_right_m + half),
                ));
            }
        }
    }
    let n_eq = eq.len();
    eq.append(&mut ineq);
    let rows = eq;
    // CSC of A (columns = variables).
    let nv = n + 1;
    let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); nv];
    for (r, (coef, _)) in rows.iter().enumerate() {
        for &(j, c) in coef {
            cols[j].push((r, c));
        }
    }
    let mut colptr = vec![0usize];
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    for col in &mut cols {
        col.sort_by_key(|e| e.0);
        for &(r, c) in col.iter() {
            rowval.push(r);
            nzval.push(c);
        }
        colptr.push(rowval.len());
    }
    let a = CscMatrix::new(rows.len(), nv, colptr, rowval, nzval);
    let b: Vec<f64> = rows.iter().map(|r| r.1).collect();
    let p = CscMatrix::zeros((nv, nv));
    let mut q = vec![0.0; nv];
    q[t] = 1.0;
    let cones = [ZeroConeT(n_eq), NonnegativeConeT(rows.len() - n_eq)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .expect("valid settings");
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).expect("valid LP");
    solver.solve();
    assert_eq!(solver.solution.status, SolverStatus::Solved);
    let sol = &solver.solution.x;
    ((0..n).map(|i| (x(i), sol[i])).collect(), sol[t])
}

/// [m/s2] the largest steady lateral acceleration of the four tires at their static loads on
/// a road of friction `mu` (each tire at its own peak; no load transfer, no drive force).
fn lateral_capacity_mps2(v: &VehicleParams, tire: &TireParams, mu: f64) -> f64 {
    let (fz_f, fz_r) = v.static_wheel_load_n();
    let peak = |fz: f64| {
        let at = tire.at_load(fz, mu);
        (0..3000)
            .map(|i| at.forces(0.0, i as f64 * 1e-4).1)
            .fold(0.0, f64::max)
    };
    2.0 * (peak(fz_f) + peak(fz_r)) / v.mass_kg
}

#[test]
fn the_course_caps_any_pass_near_the_lane_limits_of_the_study() {
    let v = VehicleParams::default();
    let tire = PlantParams::default().tire;
    let course = Course::iso3888_2(v.body_width_m, DLC_ENTRY_X_M);
    // A wheel lies at most b/2 sin(psi_max) along x from its axle: checked below.
    let (path, kappa) = min_curvature_path(&course, &v, 0.3);
    let (_, kappa_axles) = min_curvature_path(&course, &v, 0.0);
    assert!(
        kappa >= kappa_axles && kappa < 1.1 * kappa_axles,
        "{kappa} vs {kappa_axles}"
    );
    let psi_max = path
        .windows(2)
        .map(|w| ((w[1].1 - w[0].1) / DX).atan().abs())
        .fold(0.0, f64::max);
    assert!(v.body_width_m / 2.0 * psi_max.sin() <= 0.3, "{psi_max}");

    // The path is a real pass: driven through the cone check (exact sin/cos, not the
    // linearised heading of the LP), no wheel leaves a gate by more than a millimetre.
    let mut score = LaneScore::default();
    for w in path.windows(3) {
        let psi = (w[2].1 - w[0].1).atan2(w[2].0 - w[0].0);
        let truth = Truth {
            x_m: w[1].0,
            y_m: w[1].1,
            psi_rad: psi,
            ..Truth::default()
        };
        score.check(&course, &v, &truth);
    }
    assert!(score.reached_end);
    assert!(score.worst_excursion_m < 1e-3, "{score:?}");
    // And it needs the curvature it claims (the LP's t is the peak second difference).
    let peak = path
        .windows(3)
        .map(|w| ((w[2].1 - 2.0 * w[1].1 + w[0].1) / (DX * DX)).abs())
        .fold(0.0, f64::max);
    assert!((peak - kappa).abs() < 1e-6 * kappa.max(1e-9) + 1e-9);

    // The single arc of docs/paper-reproduced.md (0.0149 1/m) ignored the return into
    // section 3; the whole course needs more.
    assert!(kappa > 0.0149, "kappa_min {kappa}");

    let bound_kph = |mu: f64| (lateral_capacity_mps2(&v, &tire, mu) / kappa).sqrt() * 3.6;
    let (b75, b50) = (bound_kph(0.75), bound_kph(0.5));
    println!(
        "kappa_min {kappa:.4} 1/m ({kappa_axles:.4} with the wheels at their axles' x), \
         peak heading {:.1} deg; a_max {:.2} / {:.2} m/s2; upper bound on a pass: \
         {b75:.1} km/h at mu 0.75, {b50:.1} km/h at mu 0.5",
        psi_max.to_degrees(),
        lateral_capacity_mps2(&v, &tire, 0.75),
        lateral_capacity_mps2(&v, &tire, 0.5)
    );
    // The paper's 95 km/h is out of reach on mu 0.75 ...
    assert!(b75 < 95.0);
    // ... and the study's best limits (mpc-coupled 60 / 50 km/h, tests/tuning_closed_loop.rs)
    // lie below the bound but within 20 % of it: the remaining gap is transients and
    // tracking, not a driver that leaves most of the road unused.
    for (limit, bound) in [(60.0, b75), (50.0, b50)] {
        assert!(
            limit < bound && limit > 0.8 * bound,
            "{limit} vs {bound:.1}"
        );
    }
}
