//! Tire forces: the Pacejka Magic Formula (MF 2002 pure-slip form, no camber, no shifts),
//! combined by normalised slip, scaled to the road's friction.
//!
//! Pure slip (Pacejka, *Tire and Vehicle Dynamics*, 2nd ed., section 4.3.2):
//! `F = D sin(C atan(B x - E (B x - atan(B x))))` with
//! `Dx = mu_x Fz`, `mu_x = (PDX1 + PDX2 dfz) lambda_x`, `Kx = PKX1 Fz`, `Bx = Kx / (Cx Dx)`,
//! `Dy = mu_y Fz`, `mu_y = (PDY1 + PDY2 dfz) lambda_y`,
//! `Ky = |PKY1| Fz0 sin(2 atan(Fz / (PKY2 Fz0)))`, `By = Ky / (Cy Dy)`, `dfz = (Fz - Fz0) / Fz0`.
//! The lateral slip is `tan(alpha)` as in MF 2002, so no arctangent is needed per step.
//!
//! Road friction: the road's `mu` is the tire's peak friction at its nominal load Fz0, in both
//! directions: `lambda_x = mu / PDX1`, `lambda_y = mu / PDY1`. The slip stiffnesses do not
//! change with `mu` (as MF's `lambda_mu` scaling does), so the linear range, and with it the
//! controller's cornering stiffness, is the same on every road.
//!
//! Combined slip (beyond the paper, which leaves the tire to CarSim): each slip is normalised
//! by its peak slip, `sx = kappa / kappa_m`, `sy = tan(alpha) / alpha_m`, `s = |(sx, sy)|`;
//! then `Fx = Fx0(s kappa_m) sx / s`, `Fy = Fy0(s alpha_m) sy / s`. This reduces to pure slip
//! on either axis, superposes linearly at small slip, and at saturation lies on the friction
//! ellipse `(Fx / Dx)^2 + (Fy / Dy)^2 <= 1` with radii `Dx`, `Dy` (the paper's Eq 5-6 capacity).
//!
//! Evaluation: with normalised slip the force is `D g(s)`, `g` a function of `s` alone (the
//! load and the road cancel out of `B s x_m`), so the plant reads `g` from a table built once
//! ([`Shape`], within 1e-8 of the peak force) instead of three arctangents and two sines per
//! wheel and evaluation; [`TireAtLoad::forces`] computes it directly.
//!
//! Signs: a positive `kappa` (wheel faster than the ground) drives (+Fx); a positive `alpha`
//! (the road moving to the wheel's right in its frame) pushes left (+Fy), ISO 8855 axes.

use serde::{Deserialize, Serialize};

pub use super::tire_shape::{Shape, ShapeCurve};

use crate::vehicle::{require_positive, ParamError};

/// Magic Formula coefficients of one tire (Pacejka 2002 names, ISO sign convention kept as
/// the tire file gives it; only |PKY1| is used). Default: an open 265/70R18 SUV tire model,
/// R0 0.409 m, Fz0 7043 N.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TireParams {
    /// [N] nominal load Fz0.
    pub fz0_n: f64,
    /// [-] longitudinal shape factor Cx (1 < C < 2: the curve has a peak).
    pub pcx1: f64,
    /// [-] longitudinal friction at Fz0, on the tire's test surface.
    pub pdx1: f64,
    /// [-] variation of longitudinal friction with load (per unit dfz).
    pub pdx2: f64,
    /// [-] longitudinal curvature factor Ex (< 1).
    pub pex1: f64,
    /// [-] longitudinal slip stiffness / Fz.
    pub pkx1: f64,
    /// [-] lateral shape factor Cy (1 < C < 2).
    pub pcy1: f64,
    /// [-] lateral friction at Fz0, on the tire's test surface.
    pub pdy1: f64,
    /// [-] variation of lateral friction with load (per unit dfz).
    pub pdy2: f64,
    /// [-] lateral curvature factor Ey (< 1).
    pub pey1: f64,
    /// [-] maximum cornering stiffness / Fz0 (negative in the ISO tire file; |PKY1| is used).
    pub pky1: f64,
    /// [-] load at which the cornering stiffness peaks, / Fz0.
    pub pky2: f64,
}

impl Default for TireParams {
    fn default() -> Self {
        Self {
            fz0_n: 7043.0,
            pcx1: 1.839,
            pdx1: 1.1387,
            pdx2: 0.0,
            pex1: 0.0,
            pkx1: 18.886,
            pcy1: 1.3223,
            pdy1: 1.0141,
            pdy2: -0.1227,
            pey1: -0.638,
            pky1: -19.797,
            pky2: 1.7999,
        }
    }
}

/// The Magic Formula's `B x` at the peak: solves `X - E (X - atan X) = tan(pi / (2 C))`.
fn peak_bx(c: f64, e: f64) -> f64 {
    let target = (std::f64::consts::PI / (2.0 * c)).tan();
    // g(X) = (1 - E) X + E atan X is increasing for E < 1; Newton from the E = 0 solution.
    let mut x = target;
    for _ in 0..30 {
        let g = (1.0 - e) * x + e * x.atan() - target;
        let dg = 1.0 - e + e / (1.0 + x * x);
        let step = g / dg;
        x -= step;
        if step.abs() < 1e-14 * x.abs().max(1.0) {
            break;
        }
    }
    x
}

/// sin(x) for |x| <= pi, the range of `C atan(.)` with C < 2: folded onto [-pi/2, pi/2],
/// then the Taylor series to x^17 (truncation below 5e-14). The tire runs it eight times per
/// derivative evaluation, where libm's general-range sine is a tenth of the simulator's time.
#[inline]
fn sin_bounded(x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    if x.abs() > PI {
        return x.sin();
    }
    let y = if x > FRAC_PI_2 {
        PI - x
    } else if x < -FRAC_PI_2 {
        -PI - x
    } else {
        x
    };
    let z = y * y;
    // 1/(2k+1)! for k = 1..8, Horner from the highest term.
    const C: [f64; 8] = [
        -1.0 / 6.0,
        1.0 / 120.0,
        -1.0 / 5040.0,
        1.0 / 362_880.0,
        -1.0 / 39_916_800.0,
        1.0 / 6_227_020_800.0,
        -1.0 / 1_307_674_368_000.0,
        1.0 / 355_687_428_096_000.0,
    ];
    let mut p = C[7];
    for &c in C[..7].iter().rev() {
        p = p * z + c;
    }
    y + y * z * p
}

/// atan(x): the Cephes rational approximation (S. L. Moshier, Cephes Math Library,
/// `atan.c`), range-reduced to |x| <= 0.66; within one ulp of libm. Inlined here because the
/// tire needs three per wheel and derivative evaluation.
#[inline]
fn atan_fast(x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
    const P: [f64; 5] = [
        -8.750_608_600_031_904e-1,
        -1.615_753_718_733_365e1,
        -7.500_855_792_314_705e1,
        -1.228_866_684_490_136e2,
        -6.485_021_904_942_025e1,
    ];
    const Q: [f64; 5] = [
        2.485_846_490_142_306e1,
        1.650_270_098_316_988e2,
        4.328_810_604_912_903e2,
        4.853_903_996_359_137e2,
        1.945_506_571_482_614e2,
    ];
    const MOREBITS: f64 = 6.123_233_995_736_766e-17;
    const T3P8: f64 = 2.414_213_562_373_095;
    if !x.is_finite() {
        return x.atan();
    }
    let a = x.abs();
    let (base, t, extra) = if a > T3P8 {
        (FRAC_PI_2, -1.0 / a, MOREBITS)
    } else if a > 0.66 {
        (FRAC_PI_4, (a - 1.0) / (a + 1.0), 0.5 * MOREBITS)
    } else {
        (0.0, a, 0.0)
    };
    let z = t * t;
    let p = (((P[0] * z + P[1]) * z + P[2]) * z + P[3]) * z + P[4];
    let q = ((((z + Q[0]) * z + Q[1]) * z + Q[2]) * z + Q[3]) * z + Q[4];
    let r = base + (t * (z * p / q) + t + extra);
    if x < 0.0 {
        -r
    } else {
        r
    }
}

/// `D sin(C atan(B x - E (B x - atan(B x))))`, the pure-slip Magic Formula.
#[inline]
fn magic(b: f64, c: f64, d: f64, e: f64, x: f64) -> f64 {
    let bx = b * x;
    // With E = 0 (the longitudinal default) the inner arctangent drops out.
    let phi = if e == 0.0 {
        bx
    } else {
        bx - e * (bx - atan_fast(bx))
    };
    d * sin_bounded(c * atan_fast(phi))
}

impl TireParams {
    /// Validate every field; the error names the first bad one as `plant.tire.<field>`.
    pub fn validate(&self) -> Result<(), ParamError> {
        require_positive("plant.tire.fz0_n", self.fz0_n)?;
        require_positive("plant.tire.pdx1", self.pdx1)?;
        require_positive("plant.tire.pkx1", self.pkx1)?;
        require_positive("plant.tire.pdy1", self.pdy1)?;
        require_positive("plant.tire.pky2", self.pky2)?;
        for (field, value) in [
            ("plant.tire.pcx1", self.pcx1),
            ("plant.tire.pcy1", self.pcy1),
        ] {
            if !(value.is_finite() && value > 1.0 && value < 2.0) {
                return Err(ParamError {
                    field: field.into(),
                    value,
                    reason: "must lie in (1, 2): the curve must have a peak",
                });
            }
        }
        for (field, value) in [
            ("plant.tire.pex1", self.pex1),
            ("plant.tire.pey1", self.pey1),
        ] {
            if !(value.is_finite() && value < 1.0) {
                return Err(ParamError {
                    field: field.into(),
                    value,
                    reason: "must be a finite number below 1",
                });
            }
        }
        for (field, value) in [
            ("plant.tire.pdx2", self.pdx2),
            ("plant.tire.pdy2", self.pdy2),
            ("plant.tire.pky1", self.pky1),
        ] {
            if !value.is_finite() || (field == "plant.tire.pky1" && value == 0.0) {
                return Err(ParamError {
                    field: field.into(),
                    value,
                    reason: "must be a finite number (PKY1 non-zero)",
                });
            }
        }
        // Friction must stay positive from no load to three times the nominal load.
        for dfz in [-1.0, 2.0] {
            if self.pdx1 + self.pdx2 * dfz <= 0.0 {
                return Err(ParamError {
                    field: "plant.tire.pdx2".into(),
                    value: self.pdx2,
                    reason: "makes the longitudinal friction non-positive between 0 and 3 Fz0",
                });
            }
            if self.pdy1 + self.pdy2 * dfz <= 0.0 {
                return Err(ParamError {
                    field: "plant.tire.pdy2".into(),
                    value: self.pdy2,
                    reason: "makes the lateral friction non-positive between 0 and 3 Fz0",
                });
            }
        }
        Ok(())
    }

    /// [N/rad] cornering stiffness dFy/dalpha at zero slip and load `fz_n` (any road).
    pub fn cornering_stiffness(&self, fz_n: f64) -> f64 {
        if fz_n <= 0.0 {
            return 0.0;
        }
        self.pky1.abs() * self.fz0_n * (2.0 * (fz_n / (self.pky2 * self.fz0_n)).atan()).sin()
    }

    /// [N/-] longitudinal slip stiffness dFx/dkappa at zero slip and load `fz_n`.
    pub fn slip_stiffness(&self, fz_n: f64) -> f64 {
        self.pkx1 * fz_n.max(0.0)
    }

    /// The Magic Formula's `B x` at the longitudinal and the lateral peak. They depend only on
    /// C and E, so a plant computes them once.
    pub fn peak_bx(&self) -> (f64, f64) {
        (peak_bx(self.pcx1, self.pex1), peak_bx(self.pcy1, self.pey1))
    }

    /// The tire at a given load on a road of friction `mu`: everything the force law needs
    /// that does not depend on the slips.
    pub fn at_load(&self, fz_n: f64, mu: f64) -> TireAtLoad {
        self.at_load_with(fz_n, mu, self.peak_bx())
    }

    /// [`TireParams::at_load`] with the peak constants of [`TireParams::peak_bx`] given;
    /// the plant calls this once per integration step and wheel.
    pub fn at_load_with(&self, fz_n: f64, mu: f64, peak: (f64, f64)) -> TireAtLoad {
        let fz = fz_n.max(0.0);
        let dfz = (fz - self.fz0_n) / self.fz0_n;
        let mu_x = (self.pdx1 + self.pdx2 * dfz) * mu / self.pdx1;
        let mu_y = (self.pdy1 + self.pdy2 * dfz) * mu / self.pdy1;
        let dx = mu_x * fz;
        let dy = mu_y * fz;
        let kx = self.slip_stiffness(fz);
        let ky = self.cornering_stiffness(fz);
        // With no load (or no friction) there is no force; keep B finite.
        let bx = if dx > 0.0 { kx / (self.pcx1 * dx) } else { 0.0 };
        let by = if dy > 0.0 { ky / (self.pcy1 * dy) } else { 0.0 };
        let kappa_m = if bx > 0.0 { peak.0 / bx } else { 1.0 };
        let alpha_m = if by > 0.0 { peak.1 / by } else { 1.0 };
        TireAtLoad {
            fz,
            bx,
            cx: self.pcx1,
            dx,
            ex: self.pex1,
            kx,
            kappa_m,
            by,
            cy: self.pcy1,
            dy,
            ey: self.pey1,
            ky,
            alpha_m,
            inv_kappa_m: 1.0 / kappa_m,
            inv_alpha_m: 1.0 / alpha_m,
        }
    }
}

/// One tire at one load and road: the Magic Formula's B, C, D, E in both directions and the
/// peak slips.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TireAtLoad {
    /// [N] vertical load.
    pub fz: f64,
    /// [-] longitudinal stiffness factor.
    pub bx: f64,
    /// [-] longitudinal shape factor.
    pub cx: f64,
    /// [N] longitudinal peak force (capacity), mu_x Fz.
    pub dx: f64,
    /// [-] longitudinal curvature factor.
    pub ex: f64,
    /// [N] longitudinal slip stiffness.
    pub kx: f64,
    /// [-] slip ratio at the longitudinal peak.
    pub kappa_m: f64,
    /// [1/rad] lateral stiffness factor.
    pub by: f64,
    /// [-] lateral shape factor.
    pub cy: f64,
    /// [N] lateral peak force (capacity), mu_y Fz.
    pub dy: f64,
    /// [-] lateral curvature factor.
    pub ey: f64,
    /// [N/rad] cornering stiffness.
    pub ky: f64,
    /// [-] tan(slip angle) at the lateral peak.
    pub alpha_m: f64,
    /// 1 / kappa_m.
    pub inv_kappa_m: f64,
    /// 1 / alpha_m.
    pub inv_alpha_m: f64,
}

impl TireAtLoad {
    /// [N] (Fx, Fy) in the wheel frame for slip ratio `kappa` and lateral slip `tan_alpha`.
    #[inline]
    pub fn forces(&self, kappa: f64, tan_alpha: f64) -> (f64, f64) {
        let sx = kappa * self.inv_kappa_m;
        let sy = tan_alpha * self.inv_alpha_m;
        let s = (sx * sx + sy * sy).sqrt();
        if s < 1e-12 {
            return (self.kx * kappa, self.ky * tan_alpha);
        }
        let inv_s = 1.0 / s;
        let fx = magic(self.bx, self.cx, self.dx, self.ex, s * self.kappa_m) * sx * inv_s;
        let fy = magic(self.by, self.cy, self.dy, self.ey, s * self.alpha_m) * sy * inv_s;
        (fx, fy)
    }

    /// [`TireAtLoad::forces`] with the curve shapes read from `shape` (same result within
    /// 1e-8 of the peak force, see [`Shape`]); what the plant runs per evaluation.
    #[inline]
    pub fn forces_with(&self, shape: &Shape, kappa: f64, tan_alpha: f64) -> (f64, f64) {
        let sx = kappa * self.inv_kappa_m;
        let sy = tan_alpha * self.inv_alpha_m;
        let s = (sx * sx + sy * sy).sqrt();
        if s < 1e-12 {
            return (self.kx * kappa, self.ky * tan_alpha);
        }
        let inv_s = 1.0 / s;
        let (gx, gy) = shape.eval(s);
        let fx = self.dx * gx * sx * inv_s;
        let fy = self.dy * gy * sy * inv_s;
        (fx, fy)
    }

    /// [-] rho^2 of Eq 6 for forces (fx, fy): (Fx / Fx_max)^2 + (Fy / Fy_max)^2 with this
    /// tire's true capacity. A tire without load reports 0.
    #[inline]
    pub fn rho2(&self, fx: f64, fy: f64) -> f64 {
        if self.dx <= 0.0 || self.dy <= 0.0 {
            return 0.0;
        }
        let x = fx / self.dx;
        let y = fy / self.dy;
        x * x + y * y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FZ_STATIC: f64 = 5567.0;

    #[test]
    fn fast_arctangent_matches_libm() {
        let mut worst: f64 = 0.0;
        for i in -200_000..=200_000 {
            let x = i as f64 * 1e-4;
            let y = (i as f64 * 1e-2).powi(3);
            worst = worst.max((atan_fast(x) - x.atan()).abs());
            worst = worst.max((atan_fast(y) - y.atan()).abs());
        }
        assert!(worst < 1e-15, "{worst}");
        assert_eq!(atan_fast(0.0), 0.0);
        assert_eq!(atan_fast(f64::INFINITY), std::f64::consts::FRAC_PI_2);
    }

    #[test]
    fn bounded_sine_matches_libm() {
        let mut worst: f64 = 0.0;
        for i in -100_000..=100_000 {
            let x = i as f64 * std::f64::consts::PI / 100_000.0;
            worst = worst.max((sin_bounded(x) - x.sin()).abs());
        }
        assert!(worst < 1e-13, "{worst}");
        assert_eq!(sin_bounded(4.0), 4f64.sin());
    }

    #[test]
    fn cornering_stiffness_matches_the_coefficients() {
        let t = TireParams::default();
        // Pacejka 2002: Ky = PKY1 Fz0 sin(2 atan(Fz / (PKY2 Fz0))), about 103 kN/rad here.
        let ky = t.cornering_stiffness(FZ_STATIC);
        assert!((ky - 102_600.0).abs() < 500.0, "{ky}");
        // ... and it is the slope of the force law at zero slip, on any road.
        for mu in [0.3, 0.75, 1.0] {
            let at = t.at_load(FZ_STATIC, mu);
            let h = 1e-6;
            let slope = (at.forces(0.0, h).1 - at.forces(0.0, -h).1) / (2.0 * h);
            assert!((slope / ky - 1.0).abs() < 1e-6, "mu {mu}: {slope} vs {ky}");
            let kx = (at.forces(h, 0.0).0 - at.forces(-h, 0.0).0) / (2.0 * h);
            assert!((kx / (18.886 * FZ_STATIC) - 1.0).abs() < 1e-6, "{kx}");
        }
    }

    #[test]
    fn peak_friction_matches_the_coefficients() {
        let t = TireParams::default();
        // On the tire's own test surface (mu = PDY1 at Fz0) the static-load peaks are
        // mu_y = PDY1 + PDY2 dfz (about 1.04) and mu_x = PDX1 (about 1.14).
        let at = t.at_load(FZ_STATIC, t.pdy1);
        let dfz = (FZ_STATIC - t.fz0_n) / t.fz0_n;
        let mu_y = t.pdy1 + t.pdy2 * dfz;
        let peak_y = (0..4000)
            .map(|i| at.forces(0.0, i as f64 * 1e-4).1)
            .fold(0.0, f64::max);
        assert!(
            (peak_y / FZ_STATIC - mu_y).abs() < 1e-4,
            "{}",
            peak_y / FZ_STATIC
        );
        assert!((mu_y - 1.04).abs() < 0.005);
        let at = t.at_load(FZ_STATIC, t.pdx1);
        let peak_x = (0..5000)
            .map(|i| at.forces(i as f64 * 1e-4, 0.0).0)
            .fold(0.0, f64::max);
        assert!((peak_x / FZ_STATIC - t.pdx1).abs() < 1e-4);
        // The peaks lie where the peak slips say.
        let fy_m = at.forces(0.0, at.alpha_m).1;
        assert!((fy_m - at.dy).abs() < 1e-6 * at.dy);
        let fx_m = at.forces(at.kappa_m, 0.0).0;
        assert!((fx_m - at.dx).abs() < 1e-6 * at.dx);
    }

    #[test]
    fn road_friction_scales_the_peak_not_the_slope() {
        let t = TireParams::default();
        let at = t.at_load(t.fz0_n, 0.75);
        assert!((at.dy / t.fz0_n - 0.75).abs() < 1e-12);
        assert!((at.dx / t.fz0_n - 0.75).abs() < 1e-12);
        assert_eq!(at.ky, t.at_load(t.fz0_n, 1.0).ky);
    }

    #[test]
    fn combined_slip_stays_inside_the_friction_ellipse() {
        let t = TireParams::default();
        let at = t.at_load(FZ_STATIC, 0.9);
        let mut max_rho2: f64 = 0.0;
        for i in -20..=20 {
            for j in -20..=20 {
                let kappa = i as f64 * 0.02;
                let ta = j as f64 * 0.02;
                let (fx, fy) = at.forces(kappa, ta);
                let r = at.rho2(fx, fy);
                assert!(r <= 1.0 + 1e-9, "kappa {kappa} tan_a {ta}: rho2 {r}");
                max_rho2 = max_rho2.max(r);
                // Signs follow the slips.
                assert!(fx * kappa >= 0.0 && fy * ta >= 0.0);
            }
        }
        assert!(max_rho2 > 0.999);
        // Braking or driving hard takes lateral force away.
        let fy_free = at.forces(0.0, 0.05).1;
        let fy_drive = at.forces(0.1, 0.05).1;
        assert!(fy_drive < 0.7 * fy_free, "{fy_drive} vs {fy_free}");
    }

    #[test]
    fn no_load_no_force() {
        let at = TireParams::default().at_load(-10.0, 0.9);
        assert_eq!(at.forces(0.2, 0.1), (0.0, 0.0));
        assert_eq!(at.rho2(0.0, 0.0), 0.0);
    }
}
