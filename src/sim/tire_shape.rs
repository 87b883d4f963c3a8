//! The Magic Formula's shape against normalised slip, tabulated once per tire model so that
//! the plant's per-evaluation cost is a table read instead of three arctangents and two sines
//! per wheel (see [`super::tire`]).

use super::tire::TireParams;

/// The Magic Formula's shape against normalised slip `s` (slip over peak slip):
/// `g(s) = sin(C atan(s X - E (s X - atan(s X))))`, X the peak's `B x`. With normalised slip
/// the force is `D g(s)` whatever the load and the road (B = K / (C D) cancels), so one curve
/// per direction serves every tire at every step. Tabulated once on a fine grid with its exact
/// derivative and read by cubic Hermite interpolation (error below 1e-8 of the peak); beyond
/// the table (deep sliding) it is computed directly.
#[derive(Clone, Debug)]
pub struct ShapeCurve {
    c: f64,
    e: f64,
    x_peak: f64,
    inv_h: f64,
    h: f64,
    g: Vec<f64>,
    dg: Vec<f64>,
}

/// [-] the table's end in normalised slip (40 peak slips).
const SHAPE_S_MAX: f64 = 40.0;
/// [-] the table's step in normalised slip.
const SHAPE_STEP: f64 = 0.005;

impl ShapeCurve {
    fn new(c: f64, e: f64, x_peak: f64) -> Self {
        let n = (SHAPE_S_MAX / SHAPE_STEP).round() as usize + 1;
        let mut g = Vec::with_capacity(n);
        let mut dg = Vec::with_capacity(n);
        for k in 0..n {
            let s = k as f64 * SHAPE_STEP;
            let (v, d) = Self::exact(c, e, x_peak, s);
            g.push(v);
            dg.push(d);
        }
        Self {
            c,
            e,
            x_peak,
            inv_h: 1.0 / SHAPE_STEP,
            h: SHAPE_STEP,
            g,
            dg,
        }
    }

    /// g(s) and dg/ds, computed directly.
    fn exact(c: f64, e: f64, x: f64, s: f64) -> (f64, f64) {
        let bx = s * x;
        let phi = bx - e * (bx - bx.atan());
        let dphi = x * (1.0 - e + e / (1.0 + bx * bx));
        let a = c * phi.atan();
        (a.sin(), a.cos() * c / (1.0 + phi * phi) * dphi)
    }

    /// g(s) for s >= 0.
    #[inline]
    pub fn eval(&self, s: f64) -> f64 {
        let u = s * self.inv_h;
        let k = u as usize;
        if k + 1 >= self.g.len() {
            return Self::exact(self.c, self.e, self.x_peak, s).0;
        }
        let t = u - k as f64;
        let (p0, p1) = (self.g[k], self.g[k + 1]);
        let (m0, m1) = (self.dg[k] * self.h, self.dg[k + 1] * self.h);
        let t2 = t * t;
        let t3 = t2 * t;
        (2.0 * t3 - 3.0 * t2 + 1.0) * p0
            + (t3 - 2.0 * t2 + t) * m0
            + (-2.0 * t3 + 3.0 * t2) * p1
            + (t3 - t2) * m1
    }
}

/// The longitudinal and lateral shape curves of one tire model.
#[derive(Clone, Debug)]
pub struct Shape {
    /// Longitudinal.
    pub x: ShapeCurve,
    /// Lateral.
    pub y: ShapeCurve,
}

impl Shape {
    /// The curves of `tire`.
    pub fn new(tire: &TireParams) -> Self {
        let (px, py) = tire.peak_bx();
        Self {
            x: ShapeCurve::new(tire.pcx1, tire.pex1, px),
            y: ShapeCurve::new(tire.pcy1, tire.pey1, py),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FZ_STATIC: f64 = 5567.0;

    #[test]
    fn tabulated_shape_gives_the_magic_formula() {
        let t = TireParams::default();
        let shape = Shape::new(&t);
        let mut worst: f64 = 0.0;
        for (fz, mu) in [(2000.0, 0.3), (FZ_STATIC, 0.75), (9000.0, 1.0)] {
            let at = t.at_load(fz, mu);
            for i in -300..=300 {
                for j in -300..=300 {
                    let (kappa, ta) = (i as f64 * 0.004, j as f64 * 0.004);
                    let (ex, ey) = at.forces(kappa, ta);
                    let (fx, fy) = at.forces_with(&shape, kappa, ta);
                    worst = worst
                        .max((fx - ex).abs() / at.dx)
                        .max((fy - ey).abs() / at.dy);
                }
            }
            // Deep sliding, beyond the table.
            let (ex, ey) = at.forces(0.0, 50.0);
            assert!((at.forces_with(&shape, 0.0, 50.0).1 - ey).abs() < 1e-12 * at.dy);
            assert_eq!(ex, 0.0);
        }
        assert!(worst < 1e-8, "{worst}");
    }
}
