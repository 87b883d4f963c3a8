//! The double-track geometry the controller reasons with: the C.G. forces and yaw moment of
//! the four tire forces (Eq 16) and their Jacobian with respect to the longitudinal tire
//! forces, Af (Eq 3).
//!
//! Only the front wheels steer, both by the road-wheel angle `delta` (no Ackermann). Tire
//! forces are in each wheel's own frame (x along the wheel heading, y left), wheel order FL,
//! FR, RL, RR, ISO 8855 signs (yaw moment CCW +).

use nalgebra::{Matrix3x4, Vector3};

use crate::vehicle::{VehicleParams, G};

/// Vehicle constants the controller uses, derived once from [`VehicleParams`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Geometry {
    /// [kg] mass m.
    pub mass_kg: f64,
    /// [kg m2] yaw inertia Iz.
    pub yaw_inertia_kgm2: f64,
    /// [m] CG to front axle Lf.
    pub lf_m: f64,
    /// [m] CG to rear axle Lr.
    pub lr_m: f64,
    /// [m] wheelbase L = Lf + Lr.
    pub wheelbase_m: f64,
    /// [m] half the track, w / 2.
    pub half_track_m: f64,
    /// [m] CG height h.
    pub cg_height_m: f64,
    /// [m] effective wheel radius Reff.
    pub wheel_radius_m: f64,
    /// [kg m2] spin inertia of one wheel and motor rotor Jw.
    pub wheel_inertia_kgm2: f64,
    /// [N/rad] cornering stiffness per tire, FL, FR, RL, RR (Eq 11).
    pub cornering_stiffness_npr: [f64; 4],
    /// [rad/(m/s2)] understeer gradient K = k_us / g of the linear bicycle model (Eq 18).
    pub understeer_rad_per_mps2: f64,
    /// [-] steering-wheel angle / road-wheel angle.
    pub steering_ratio: f64,
    /// [N] static vertical load per tire, FL, FR, RL, RR.
    pub static_load_n: [f64; 4],
}

impl Geometry {
    /// Derive the controller's constants from the vehicle parameters.
    pub fn new(p: &VehicleParams) -> Self {
        let (fz_f, fz_r) = p.static_wheel_load_n();
        let cf = p.cornering_stiffness_front_npr;
        let cr = p.cornering_stiffness_rear_npr;
        Self {
            mass_kg: p.mass_kg,
            yaw_inertia_kgm2: p.yaw_inertia_kgm2,
            lf_m: p.cg_to_front_m,
            lr_m: p.cg_to_rear_m(),
            wheelbase_m: p.wheelbase_m,
            half_track_m: 0.5 * p.track_m,
            cg_height_m: p.cg_height_m,
            wheel_radius_m: p.wheel_radius_m,
            wheel_inertia_kgm2: p.wheel_inertia_kgm2,
            cornering_stiffness_npr: [cf, cf, cr, cr],
            understeer_rad_per_mps2: p.understeer_gradient_rad_per_mps2(),
            steering_ratio: p.steering_ratio,
            static_load_n: [fz_f, fz_f, fz_r, fz_r],
        }
    }

    /// [N] total static weight m g.
    pub fn weight_n(&self) -> f64 {
        self.mass_kg * G
    }

    /// Af of Eq 3: d(Fx, Fy, Gz)_CG / d(Fx_FL, Fx_FR, Fx_RL, Fx_RR), a 3x4 matrix (rows Fx,
    /// Fy, Gz; columns FL, FR, RL, RR) whatever the paper's printed layout suggests. The Gz
    /// row is the coefficient of each Fx in Eq 16.
    pub fn af(&self, delta_rad: f64) -> Matrix3x4<f64> {
        let (s, c) = delta_rad.sin_cos();
        let (a, lf) = (self.half_track_m, self.lf_m);
        Matrix3x4::new(
            c,
            c,
            1.0,
            1.0,
            s,
            s,
            0.0,
            0.0,
            -a * c + lf * s,
            a * c + lf * s,
            -a,
            a,
        )
    }

    /// [Nm] yaw moment about the C.G. of the tire forces, Eq 16's left-hand side, with the
    /// printed typo fixed: the fourth term multiplies Fy_FR (the paper prints Fy_FL again).
    pub fn yaw_moment(&self, delta_rad: f64, fx: &[f64; 4], fy: &[f64; 4]) -> f64 {
        let (s, c) = delta_rad.sin_cos();
        self.yaw_moment_sc(s, c, fx, fy)
    }

    /// [`Geometry::yaw_moment`] with sin and cos of the road-wheel angle given (a caller
    /// that holds the angle over a horizon computes them once).
    pub fn yaw_moment_sc(&self, s: f64, c: f64, fx: &[f64; 4], fy: &[f64; 4]) -> f64 {
        let (a, lf, lr) = (self.half_track_m, self.lf_m, self.lr_m);
        (-a * c + lf * s) * fx[0]
            + (a * s + lf * c) * fy[0]
            + (a * c + lf * s) * fx[1]
            + (-a * s + lf * c) * fy[1]
            - a * fx[2]
            - lr * fy[2]
            + a * fx[3]
            - lr * fy[3]
    }

    /// [N] wheel loads: static load plus longitudinal and lateral load transfer from the
    /// (filtered) accelerations `ax`, `ay` [m/s2], each at least 2 % of the lighter static
    /// load.
    pub fn wheel_loads(&self, ax: f64, ay: f64) -> [f64; 4] {
        let g = self;
        let mh = g.mass_kg * g.cg_height_m;
        let dlong = mh * ax / (2.0 * g.wheelbase_m);
        let dlat_f = mh * ay / (2.0 * g.half_track_m) * g.lr_m / g.wheelbase_m;
        let dlat_r = mh * ay / (2.0 * g.half_track_m) * g.lf_m / g.wheelbase_m;
        let floor = 0.02 * g.static_load_n[0].min(g.static_load_n[2]);
        [
            (g.static_load_n[0] - dlong - dlat_f).max(floor),
            (g.static_load_n[1] - dlong + dlat_f).max(floor),
            (g.static_load_n[2] + dlong - dlat_r).max(floor),
            (g.static_load_n[3] + dlong + dlat_r).max(floor),
        ]
    }

    /// [N] lateral tire forces: Yf (sum of front tire forces, wheel frame) and Yr solve
    ///   cos(d) Yf + Yr = m ay - sin(d) (Fx_FL + Fx_FR)
    ///   (Lf cos(d) + a sin(d) lf) Yf - Lr Yr = Iz rdot - [Eq 16's Fx terms]
    /// with lf = (Fz_FL - Fz_FR) / (Fz_FL + Fz_FR) the front split's asymmetry; each axle's
    /// force split by its loads.
    pub fn lateral_forces(
        &self,
        delta: f64,
        ay: f64,
        rdot: f64,
        fx: &[f64; 4],
        fz: &[f64; 4],
    ) -> [f64; 4] {
        let g = self;
        let (s, c) = delta.sin_cos();
        let lam_f = (fz[0] - fz[1]) / (fz[0] + fz[1]);
        let lam_r = (fz[2] - fz[3]) / (fz[2] + fz[3]);
        let gz_fx = g.yaw_moment(delta, fx, &[0.0; 4]);
        let b1 = g.mass_kg * ay - s * (fx[0] + fx[1]);
        let b2 = g.yaw_inertia_kgm2 * rdot - gz_fx;
        let a11 = c;
        let a21 = g.lf_m * c + g.half_track_m * s * lam_f;
        let det = -a11 * g.lr_m - a21;
        let yf = (-g.lr_m * b1 - b2) / det;
        let yr = (a11 * b2 - a21 * b1) / det;
        [
            0.5 * yf * (1.0 + lam_f),
            0.5 * yf * (1.0 - lam_f),
            0.5 * yr * (1.0 + lam_r),
            0.5 * yr * (1.0 - lam_r),
        ]
    }

    /// [N, N, Nm] C.G. forces and yaw moment F_CG = (Fx, Fy, Gz) of the tire forces (the
    /// vector compared with F*_CG in Eq 2).
    pub fn cg_forces(&self, delta_rad: f64, fx: &[f64; 4], fy: &[f64; 4]) -> Vector3<f64> {
        let (s, c) = delta_rad.sin_cos();
        self.cg_forces_sc(s, c, fx, fy)
    }

    /// [`Geometry::cg_forces`] with sin and cos of the road-wheel angle given.
    pub fn cg_forces_sc(&self, s: f64, c: f64, fx: &[f64; 4], fy: &[f64; 4]) -> Vector3<f64> {
        let x = c * (fx[0] + fx[1]) - s * (fy[0] + fy[1]) + fx[2] + fx[3];
        let y = s * (fx[0] + fx[1]) + c * (fy[0] + fy[1]) + fy[2] + fy[3];
        Vector3::new(x, y, self.yaw_moment_sc(s, c, fx, fy))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geom() -> Geometry {
        Geometry::new(&VehicleParams::default())
    }

    #[test]
    fn af_straight_ahead_is_the_lever_arms() {
        let g = geom();
        let af = g.af(0.0);
        let expect = Matrix3x4::new(1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, -0.8, 0.8, -0.8, 0.8);
        assert!((af - expect).abs().max() < 1e-12, "{af}");
    }

    #[test]
    fn af_is_the_jacobian_of_the_cg_forces() {
        let g = geom();
        let delta = 0.07;
        let fx = [300.0, -200.0, 150.0, 50.0];
        let fy = [4000.0, 3500.0, 3000.0, 2800.0];
        let af = g.af(delta);
        for j in 0..4 {
            let mut plus = fx;
            plus[j] += 1.0;
            let d = g.cg_forces(delta, &plus, &fy) - g.cg_forces(delta, &fx, &fy);
            for i in 0..3 {
                assert!((d[i] - af[(i, j)]).abs() < 1e-9, "row {i} col {j}");
            }
        }
    }

    #[test]
    fn eq16_by_hand_with_the_typo_fixed() {
        let g = geom();
        // delta = 0.1 rad: s = 0.0998334, c = 0.9950042; w/2 = 0.8, Lf = 1.35, Lr = 1.505.
        let fx = [100.0, 200.0, 300.0, 400.0];
        let fy = [1000.0, 2000.0, 3000.0, 4000.0];
        let (s, c) = (0.1f64.sin(), 0.1f64.cos());
        let by_hand = (-0.8 * c + 1.35 * s) * 100.0
            + (0.8 * s + 1.35 * c) * 1000.0
            + (0.8 * c + 1.35 * s) * 200.0
            + (-0.8 * s + 1.35 * c) * 2000.0
            - 0.8 * 300.0
            - 1.505 * 3000.0
            + 0.8 * 400.0
            - 1.505 * 4000.0;
        assert!((g.yaw_moment(0.1, &fx, &fy) - by_hand).abs() < 1e-9);
        // Straight ahead, equal front lateral forces: the typo (Fy_FL twice) would make the
        // moment depend on Fy_FR not at all; here 1 N more at FR adds Lf to Gz.
        let base = g.yaw_moment(0.0, &[0.0; 4], &[1000.0, 1000.0, 0.0, 0.0]);
        let more = g.yaw_moment(0.0, &[0.0; 4], &[1000.0, 1001.0, 0.0, 0.0]);
        assert!((more - base - 1.35).abs() < 1e-9);
        // Numerical value: 2 * 1000 N * 1.35 m = 2700 Nm.
        assert!((base - 2700.0).abs() < 1e-9);
    }
}
