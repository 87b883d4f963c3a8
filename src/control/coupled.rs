//! Beyond the paper: a closed-form MPC whose predictions include its own earlier moves.
//!
//! Eq 19 predicts E_k as if dF_1..dF_(k-1) had no effect; here the move dF_k stays on the
//! torque command (the command accumulates), so at step k the tire forces carry the command
//! offset c_k = kappa c_(k-1) + dF_k (c_0 = 0), and the direct yaw moment a' c_k (a: Af's Gz
//! row) changes the yaw rate (Eq 16), which changes the lateral forces (Eq 14, the same
//! sensitivities as the free prediction, frozen at the current state) and the demand Gz*
//! (Eq 17). Linearised about the free prediction of [`super::prediction`]:
//!
//! ```text
//!   dr_(k+1) = phi dr_k + kappa beta a' c_k,  phi = 1 + Ts d / Iz,  beta = Ts / Iz
//!   d = sum_i lever_i dFy_i/dr   (yaw damping of the lateral forces, Nm/(rad/s), < 0)
//!   e_k = E_k - Af c_k - h dr_k,  h = kappa (dFx_CG/dr, dFy_CG/dr, d + P)
//! ```
//!
//! with the stage cost of Eq 10 written on these predictions:
//! e_k' WE e_k + dF_k' Wdf dF_k + (F_k + c_k)' WF_k (F_k + c_k), and a Ws on the first move
//! only, (dF_1 - dF_0)' Ws (dF_1 - dF_0) with dF_0 the previous cycle's move
//! (`coupled_smoothness_weight`). The paper adds
//! Ws inside the horizon "to increase the effect of future control actions on dF_1"; here the
//! predictions carry that effect, and dropping the in-horizon term halves the state (the
//! previous move would be 4 more states) and the solve time.
//! WF_k stays an analytic, state-dependent quadratic weight (no inequality constraints),
//! evaluated at the predicted forces: the free prediction plus the previous cycle's plan
//! (shifted by one step). The problem is an unconstrained LQ problem with state
//! x_k = (c_(k-1), dr_k) (5) and input dF_k (4), solved in O(N) by the Riccati recursion of
//! [`super::riccati`]. kappa = 0 removes every coupling: with Ws = 0 that is Eq 19 exactly.

use nalgebra::{SMatrix, SVector, Vector3, Vector4};

use super::allocation::{penalty_weight, rho2, Weights};
use super::estimator::Estimate;
use super::model::Geometry;
use super::params::{ControllerParams, MAX_HORIZON};
use super::prediction::{lateral_force_sensitivity, predict_lagged, Prediction, Targets};
use super::riccati::{Lq, Products};

/// State dimension: c (4), dr (1).
pub const NX: usize = 5;
/// Input dimension: dF (4).
pub const NU: usize = 4;

/// The structure of the coupled dynamics, x = (c, dr):
/// A = [kappa I, 0; d', phi], B = [I; b'], the same at every stage.
#[derive(Clone, Copy, Debug)]
struct Structure {
    kappa: f64,
    d: Vector4<f64>,
    phi: f64,
    b: Vector4<f64>,
}

fn drow_c(drow: &SMatrix<f64, 1, NX>) -> Vector4<f64> {
    Vector4::new(drow[0], drow[1], drow[2], drow[3])
}

impl Structure {
    /// x_(k+1) = A x_k + B u_k: c' = kappa c + u, dr' = d'c + phi dr + b'u (the sums in the
    /// order of the dense product, which adds only exact zeros besides).
    fn step(&self, x: &SVector<f64, NX>, u: &SVector<f64, NU>) -> SVector<f64, NX> {
        let (k, d, b) = (self.kappa, &self.d, &self.b);
        let ax4 = d[0] * x[0] + d[1] * x[1] + d[2] * x[2] + d[3] * x[3] + self.phi * x[4];
        let bu4 = b[0] * u[0] + b[1] * u[1] + b[2] * u[2] + b[3] * u[3];
        SVector::<f64, NX>::new(
            k * x[0] + u[0],
            k * x[1] + u[1],
            k * x[2] + u[2],
            k * x[3] + u[3],
            ax4 + bu4,
        )
    }

    /// A and B as dense matrices.
    fn dense(&self) -> (SMatrix<f64, NX, NX>, SMatrix<f64, NX, NU>) {
        let mut am = SMatrix::<f64, NX, NX>::zeros();
        let mut bm = SMatrix::<f64, NX, NU>::zeros();
        for i in 0..4 {
            am[(i, i)] = self.kappa;
            am[(4, i)] = self.d[i];
            bm[(i, i)] = 1.0;
            bm[(4, i)] = self.b[i];
        }
        am[(4, 4)] = self.phi;
        (am, bm)
    }

    /// A'PA, B'PB, B'PA, A'p, B'p from the blocks of P = [P11, p12; p12', p22] and
    /// p = (p1, p2): outer products instead of 5x5 matrix products.
    fn products(&self, pm: &SMatrix<f64, NX, NX>, pv: &SVector<f64, NX>) -> Products<NX, NU> {
        let (k, d, phi, b) = (self.kappa, self.d, self.phi, self.b);
        let p11: SMatrix<f64, 4, 4> = pm.fixed_view::<4, 4>(0, 0).into();
        let p12: Vector4<f64> = pm.fixed_view::<4, 1>(0, 4).into();
        let p22 = pm[(4, 4)];
        let p1: Vector4<f64> = pv.fixed_rows::<4>(0).into();
        let p2 = pv[4];
        // Rows of PA: top (4x5) = [k P11 + p12 d', phi p12], bottom = [k p12' + p22 d', phi p22].
        let pa_top = p11 * k + p12 * d.transpose();
        let pa_bot = p12 * k + d * p22; // as a column: (k p12' + p22 d')'
        let mut apa = SMatrix::<f64, NX, NX>::zeros();
        let apa11 = pa_top * k + d * pa_bot.transpose();
        let apa12 = (p12 * k + d * p22) * phi;
        apa.fixed_view_mut::<4, 4>(0, 0).copy_from(&apa11);
        apa.fixed_view_mut::<4, 1>(0, 4).copy_from(&apa12);
        apa.fixed_view_mut::<1, 4>(4, 0)
            .copy_from(&apa12.transpose());
        apa[(4, 4)] = phi * phi * p22;
        let bpb = p11 + p12 * b.transpose() + b * p12.transpose() + b * b.transpose() * p22;
        let mut bpa = SMatrix::<f64, NU, NX>::zeros();
        bpa.fixed_view_mut::<4, 4>(0, 0)
            .copy_from(&(pa_top + b * pa_bot.transpose()));
        bpa.fixed_view_mut::<4, 1>(0, 4)
            .copy_from(&((p12 + b * p22) * phi));
        let mut ap = SVector::<f64, NX>::zeros();
        ap.fixed_rows_mut::<4>(0).copy_from(&(p1 * k + d * p2));
        ap[4] = phi * p2;
        Products {
            apa,
            bpb,
            bpa,
            ap,
            bp: p1 + b * p2,
        }
    }
}

/// The coupled MPC's workspace and its plan from the previous cycle.
#[derive(Clone, Debug)]
pub struct CoupledMpc {
    /// The LQ problem of the last cycle: its stage costs and solution. The dynamics, the
    /// same at every stage, are kept once in `structure`, not in the stages' `a` and `b`
    /// (see [`CoupledMpc::lq`] for the full problem).
    lq: Lq<NX, NU>,
    /// The free prediction of the last cycle (the trajectory; its `rho2` and `wf` are not
    /// filled: the coupled MPC's own are in `rho2`).
    pub prediction: Prediction,
    /// [N] planned command offsets c_k for this cycle's steps (the last plan, shifted).
    plan_c: [Vector4<f64>; MAX_HORIZON],
    /// [rad/s] planned yaw-rate changes dr_k.
    plan_dr: [f64; MAX_HORIZON],
    /// [-] predicted rho^2 per step and wheel at the planned forces (last cycle).
    pub rho2: [Vector4<f64>; MAX_HORIZON],
    /// The last problem's dynamics structure.
    structure: Structure,
}

impl Default for CoupledMpc {
    fn default() -> Self {
        Self {
            lq: Lq::default(),
            prediction: Prediction::default(),
            plan_c: [Vector4::zeros(); MAX_HORIZON],
            plan_dr: [0.0; MAX_HORIZON],
            rho2: [Vector4::zeros(); MAX_HORIZON],
            structure: Structure {
                kappa: 0.0,
                d: Vector4::zeros(),
                phi: 1.0,
                b: Vector4::zeros(),
            },
        }
    }
}

/// Everything the coupled MPC needs from the controller in one cycle.
pub struct CycleData<'a> {
    /// Vehicle constants.
    pub geom: &'a Geometry,
    /// Controller parameters.
    pub params: &'a ControllerParams,
    /// WE and Wdf.
    pub weights: &'a Weights,
    /// This cycle's estimate.
    pub est: &'a Estimate,
    /// The targets (Fx*, Fy*, r_d).
    pub targets: &'a Targets,
    /// [N] the torque command over Reff per wheel (what the forces converge to).
    pub fx_command: &'a [f64; 4],
    /// [s] motor time constant (for the free prediction's lag).
    pub motor_tau_s: f64,
    /// [N] dF_0, the previous cycle's applied move.
    pub df0: &'a Vector4<f64>,
}

impl CoupledMpc {
    /// Forget the plan (after a reset or a cycle without control).
    pub fn clear_plan(&mut self) {
        self.plan_c = [Vector4::zeros(); MAX_HORIZON];
        self.plan_dr = [0.0; MAX_HORIZON];
    }

    /// Solve the stored LQ problem (built by [`CoupledMpc::solve`]) with the structured
    /// Riccati recursion; `false` if it failed. The controller's solve, exposed for
    /// benchmarks.
    pub fn solve_lq(&mut self) -> bool {
        let st = self.structure;
        self.lq
            .solve_with(|_, pm, pv| st.products(pm, pv), |_, x, u| st.step(x, u))
    }

    /// The last cycle's LQ problem in full, every stage's dynamics A, B filled in, and its
    /// solution (a copy: for verification against a dense solve).
    pub fn lq(&self) -> Lq<NX, NU> {
        let mut lq = self.lq.clone();
        let (am, bm) = self.structure.dense();
        for st in &mut lq.stages[..lq.n] {
            st.a = am;
            st.b = bm;
        }
        lq
    }

    /// Build and solve this cycle's problem; dF_1, or `None` if it could not be solved.
    pub fn solve(&mut self, cy: &CycleData) -> Option<Vector4<f64>> {
        let (p, est) = (cy.params, cy.est);
        let ts = p.sample_time_s;
        let lag = if p.coupled_motor_lag {
            (-ts / cy.motor_tau_s).exp()
        } else {
            1.0
        };
        predict_lagged(
            cy.geom,
            p,
            est,
            cy.targets,
            cy.fx_command,
            lag,
            &mut self.prediction,
        );
        let fr = Frozen::of(cy);
        self.fill_stages(cy, &fr);
        self.lq.x1 = SVector::<f64, NX>::zeros();
        self.structure = Structure {
            kappa: fr.kappa,
            d: drow_c(&fr.drow),
            phi: fr.phi,
            b: fr.brow,
        };
        if !self.solve_lq() {
            self.clear_plan();
            return None;
        }
        self.shift_plan(fr.kappa);
        Some(self.lq.u[0])
    }

    /// Every stage's cost and dynamics: WF_k at the predicted forces (the free prediction
    /// plus the plan), Ws on the first move.
    fn fill_stages(&mut self, cy: &CycleData, fr: &Frozen) {
        let (p, est, kappa) = (cy.params, cy.est, fr.kappa);
        let ws = SMatrix::<f64, 4, 4>::identity() * p.coupled_smoothness_weight;
        let mux = est.mu * p.mu_x_scale;
        let muy = est.mu * p.mu_y_scale;
        let n = self.prediction.n;
        self.lq.n = n;
        for k in 0..n {
            // WF_k at the predicted forces: free prediction plus the plan.
            let mut wf = Vector4::zeros();
            for i in 0..4 {
                let fx = self.prediction.f[k][i] + kappa * self.plan_c[k][i];
                let fy = self.prediction.fy[k][i] + kappa * fr.sens[i] * self.plan_dr[k];
                let rho = rho2(fx, fy, est.fz_n[i], mux, muy);
                self.rho2[k][i] = rho;
                wf[i] = penalty_weight(p.coupled_penalty_gain, p.coupled_penalty_exponent, rho);
            }
            // With W = diag(wf) and Cx = [kappa I, 0]: Cx' W Cx, W Cx and Cx' W f have
            // only the diagonal entries below; the rest are exact zeros.
            let e = self.prediction.e[k];
            let wf_f = wf.component_mul(&self.prediction.f[k]);
            let mut cwc = SMatrix::<f64, NX, NX>::zeros();
            let mut wc = SMatrix::<f64, 4, NX>::zeros();
            let mut r = fr.r_base;
            let mut cwf = SVector::<f64, NX>::zeros();
            for i in 0..4 {
                cwc[(i, i)] = kappa * wf[i] * kappa;
                wc[(i, i)] = wf[i] * kappa;
                r[(i, i)] += wf[i];
                cwf[i] = kappa * wf_f[i];
            }
            let st = &mut self.lq.stages[k];
            st.q = fr.q_base + cwc;
            st.s = fr.s_base + wc;
            st.r = r;
            st.qv = -(fr.gt_we * e) + cwf;
            st.rv = -(fr.at_we * e) + wf_f;
            if k == 0 {
                // (dF_1 - dF_0)' Ws (dF_1 - dF_0), dF_0 known.
                st.r += ws;
                st.rv -= ws * cy.df0;
            }
        }
    }

    /// The plan for the next cycle: its step j is this cycle's step j + 1, relative to the
    /// command after this cycle's move (c_0 = dF_1).
    fn shift_plan(&mut self, kappa: f64) {
        let n = self.lq.n;
        let c_at = |lq: &Lq<NX, NU>, j: usize| {
            let x = &lq.x[j];
            Vector4::new(x[0], x[1], x[2], x[3]) * kappa + lq.u[j]
        };
        let c0 = c_at(&self.lq, 0);
        for j in 0..n {
            let jj = (j + 1).min(n - 1);
            self.plan_c[j] = c_at(&self.lq, jj) - c0;
            self.plan_dr[j] = self.lq.x[jj][4];
        }
    }
}

/// What stays the same over one cycle's horizon: the coupling coefficients (frozen at the
/// current state), the stage costs' fixed parts and the dynamics.
struct Frozen {
    kappa: f64,
    /// [N/(rad/s)] dFy_i/dr per wheel (Eq 14).
    sens: [f64; 4],
    phi: f64,
    at_we: SMatrix<f64, 4, 3>,
    gt_we: SMatrix<f64, NX, 3>,
    r_base: SMatrix<f64, 4, 4>,
    q_base: SMatrix<f64, NX, NX>,
    s_base: SMatrix<f64, 4, NX>,
    drow: SMatrix<f64, 1, NX>,
    brow: Vector4<f64>,
}

impl Frozen {
    fn of(cy: &CycleData) -> Frozen {
        let (g, p, est) = (cy.geom, cy.params, cy.est);
        let ts = p.sample_time_s;
        let kappa = p.coupling;
        // Coupling coefficients, frozen over the horizon.
        let delta = est.delta_rad;
        let (sd, cd) = delta.sin_cos();
        let sens = lateral_force_sensitivity(g, est.u_mps, est.v_mps, est.yaw_rate_radps);
        let a = g.half_track_m;
        let lever = [
            a * sd + g.lf_m * cd,
            -a * sd + g.lf_m * cd,
            -g.lr_m,
            -g.lr_m,
        ];
        let d: f64 = (0..4).map(|i| lever[i] * sens[i]).sum();
        let phi = 1.0 + ts * d / g.yaw_inertia_kgm2;
        let beta = ts / g.yaw_inertia_kgm2;
        let h = Vector3::new(
            -sd * (sens[0] + sens[1]),
            cd * (sens[0] + sens[1]) + sens[2] + sens[3],
            d + p.yaw_gain,
        ) * kappa;
        let af = g.af(delta);
        let agz = Vector4::new(af[(2, 0)], af[(2, 1)], af[(2, 2)], af[(2, 3)]);
        let we = cy.weights.we;
        let wdf = cy.weights.wdf;

        // Selectors: c = Cx x + u, dr = e_dr' x.
        let mut cx = SMatrix::<f64, 4, NX>::zeros();
        for i in 0..4 {
            cx[(i, i)] = kappa;
        }
        let mut e_dr = SVector::<f64, NX>::zeros();
        e_dr[4] = 1.0;
        // G = Af Cx + h e_dr': e = E - G x - Af u.
        let gm = af * cx + h * e_dr.transpose();
        let at_we = af.transpose() * we;
        let gt_we = gm.transpose() * we;

        // Dynamics (the same every stage): the rows of A and B that are not selectors.
        let drow = agz.transpose() * cx * (kappa * beta);
        let brow = agz * (kappa * beta);
        Frozen {
            kappa,
            sens,
            phi,
            r_base: at_we * af + wdf,
            q_base: gt_we * gm,
            s_base: at_we * gm,
            at_we,
            gt_we,
            drow,
            brow,
        }
    }
}
