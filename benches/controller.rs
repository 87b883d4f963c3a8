//! Controller benchmarks: the Eq 19 solve three ways on one real controller instance, and
//! whole controller steps.
//!
//! * `mpc_solve/block_tridiagonal`: the O(N) block Cholesky the controller runs;
//! * `mpc_solve/dense_cholesky`: nalgebra's dense Cholesky of the same 40x40 system
//!   (fixed-size, on the stack);
//! * `mpc_solve/clarabel`: the same QP, min 1/2 x'Hx - b'x, handed to the pure-Rust
//!   interior-point solver clarabel (setup + solve, with inactive box constraints
//!   |x_i| <= 1e6 N, as a general-purpose peer would be used);
//! * `mpc_solve/coupled`: the Riccati solve of the coupled MPC's LQ problem (N = 10,
//!   5 states, 4 inputs) on a real instance;
//! * `controller_step/{nonpredictive,mpc,mpc_coupled}`: estimate + high level + low level +
//!   limits for one cycle of a sinusoidal-steering run.
//!
//! Medians of one run on a quiet 2-core machine (load average under 1; compare the ratios,
//! measured side by side):
//!
//! | benchmark | median | ratio |
//! |---|---|---|
//! | mpc_solve/block_tridiagonal | 0.81 us | 1 |
//! | mpc_solve/dense_cholesky | 5.43 us | 6.7x slower |
//! | mpc_solve/clarabel | 212 us | 263x slower |
//! | mpc_solve/coupled | 1.48 us | 1.8x the paper's solve |
//! | controller_step/nonpredictive | 0.39 us | |
//! | controller_step/mpc | 1.37 us | |
//! | controller_step/mpc_coupled | 2.46 us | |
//!
//! On the same machine busy with compile jobs (load average 6-10) every figure was 2-4x
//! higher (coupled solve 2.4-3.9 us, mpc_coupled step 9.1 us); the ratios stayed within
//! 6.7-8.8x (dense) and 260-400x (clarabel).

use std::time::Duration;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use nalgebra::SMatrix;

use tvgw::control::block_solver::BlockTridiagonal;
use tvgw::control::{Controller, ControllerParams, Inputs, Mode};
use tvgw::vehicle::VehicleParams;

/// Inputs of cycle `k` of a 0.5 Hz sinusoidal steer at 90 km/h near 0.6 g.
fn inputs(k: usize) -> Inputs {
    let t = k as f64 * 0.005;
    let ph = std::f64::consts::TAU * 0.5 * t;
    let r = 0.25 * (ph - 0.3).sin();
    let w = 25.0 / 0.35;
    let dw = r * 0.8 / 0.35;
    Inputs {
        dt_s: 0.005,
        wheel_speed_radps: [w - dw, w + dw, w - dw, w + dw],
        steer_wheel_rad: 1.2 * ph.sin(),
        yaw_rate_radps: r,
        ax_mps2: 0.05,
        ay_mps2: 25.0 * r,
        motor_torque_nm: [
            60.0 - 400.0 * r,
            60.0 + 400.0 * r,
            60.0 - 400.0 * r,
            60.0 + 400.0 * r,
        ],
        motor_speed_radps: [w - dw, w + dw, w - dw, w + dw],
        driver_torque_nm: 240.0,
        mu: Some(0.75),
        ..Default::default()
    }
}

/// A real coupled-MPC instance: the controller's own LQ problem after 150 cycles.
fn real_coupled() -> tvgw::control::coupled::CoupledMpc {
    let mut c = Controller::new(
        &VehicleParams::default(),
        &ControllerParams::default(),
        Mode::MpcCoupled,
    );
    for k in 0..150 {
        c.step(&inputs(k));
    }
    c.coupled_mpc().clone()
}

/// A real Eq 19 instance: the controller's own system after 150 cycles (mid-corner).
fn real_system() -> BlockTridiagonal<4> {
    let params = ControllerParams {
        // A penalty that is not negligible, so that the WF_k blocks differ.
        penalty_gain: 100.0,
        ..Default::default()
    };
    let mut c = Controller::new(&VehicleParams::default(), &params, Mode::Mpc);
    for k in 0..150 {
        c.step(&inputs(k));
    }
    c.mpc_system().clone()
}

const DIM: usize = 40;

fn dense_of(sys: &BlockTridiagonal<4>) -> (SMatrix<f64, DIM, DIM>, SMatrix<f64, DIM, 1>) {
    let (a, b) = sys.to_dense();
    assert_eq!(a.nrows(), DIM, "the benchmark assumes N = 10");
    (
        SMatrix::<f64, DIM, DIM>::from_fn(|i, j| a[(i, j)]),
        SMatrix::<f64, DIM, 1>::from_fn(|i, _| b[i]),
    )
}

fn clarabel_solve(a: &SMatrix<f64, DIM, DIM>, b: &SMatrix<f64, DIM, 1>) -> Vec<f64> {
    // P: upper triangle of H in CSC.
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..DIM {
        for i in 0..=j {
            if a[(i, j)] != 0.0 {
                rowval.push(i);
                nzval.push(a[(i, j)]);
            }
        }
        colptr.push(rowval.len());
    }
    let p = CscMatrix::new(DIM, DIM, colptr, rowval, nzval);
    let q: Vec<f64> = b.iter().map(|x| -x).collect();
    // Box |x| <= 1e6 as A x + s = c, s >= 0: rows [I; -I].
    let mut colptr = vec![0usize];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for j in 0..DIM {
        rowval.extend([j, DIM + j]);
        nzval.extend([1.0, -1.0]);
        colptr.push(rowval.len());
    }
    let ac = CscMatrix::new(2 * DIM, DIM, colptr, rowval, nzval);
    let c = vec![1e6; 2 * DIM];
    let cones = [NonnegativeConeT(2 * DIM)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .expect("valid settings");
    let mut solver = DefaultSolver::new(&p, &q, &ac, &c, &cones, settings).expect("valid QP data");
    solver.solve();
    solver.solution.x.clone()
}

fn bench_solve(cr: &mut Criterion) {
    let sys = real_system();
    let (a, b) = dense_of(&sys);
    // The three agree before they race.
    let mut check = sys.clone();
    assert!(check.solve());
    let dense = a.cholesky().expect("SPD").solve(&b);
    let clar = clarabel_solve(&a, &b);
    let scale = dense.amax();
    for i in 0..DIM {
        assert!((check.x[i / 4][i % 4] - dense[i]).abs() < 1e-9 * scale);
        assert!(
            (clar[i] - dense[i]).abs() < 1e-5 * scale,
            "clarabel differs at {i}"
        );
    }

    let mut g = cr.benchmark_group("mpc_solve");
    g.measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1));
    let mut work = sys.clone();
    g.bench_function("block_tridiagonal", |bch| {
        bch.iter(|| {
            let ok = black_box(&mut work).solve();
            black_box((ok, work.x[0]))
        })
    });
    g.bench_function("dense_cholesky", |bch| {
        bch.iter(|| {
            let x = black_box(a).cholesky().map(|c| c.solve(black_box(&b)));
            black_box(x)
        })
    });
    let mut cm = real_coupled();
    assert!(cm.solve_lq());
    let lq = cm.lq();
    let (h, gv) = lq.to_dense();
    let u = h.cholesky().expect("convex").solve(&(-gv));
    for i in 0..u.len() {
        assert!((lq.u[i / 4][i % 4] - u[i]).abs() < 1e-9 * u.amax());
    }
    g.bench_function("coupled", |bch| {
        bch.iter(|| {
            let ok = black_box(&mut cm).solve_lq();
            black_box(ok)
        })
    });
    g.sample_size(20);
    g.bench_function("clarabel", |bch| {
        bch.iter(|| black_box(clarabel_solve(black_box(&a), black_box(&b))))
    });
    g.finish();
}

fn bench_step(cr: &mut Criterion) {
    let mut g = cr.benchmark_group("controller_step");
    g.measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1));
    let ring: Vec<Inputs> = (0..400).map(inputs).collect();
    for (name, mode) in [
        ("nonpredictive", Mode::Nonpredictive),
        ("mpc", Mode::Mpc),
        ("mpc_coupled", Mode::MpcCoupled),
    ] {
        let mut c = Controller::new(
            &VehicleParams::default(),
            &ControllerParams::default(),
            mode,
        );
        for i in &ring {
            c.step(i);
        }
        let mut k = 0usize;
        g.bench_function(name, |bch| {
            bch.iter(|| {
                k = (k + 1) % ring.len();
                black_box(c.step(black_box(&ring[k])))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench_solve, bench_step);
criterion_main!(benches);
