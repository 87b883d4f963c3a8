//! The Magic Formula's shape against normalised slip, tabulated once per tire model so that
//! the plant's per-evaluation cost is a table read instead of three arctangents and two sines
//! per wheel (see [`super::tire`]).

use std::sync::{Arc, Mutex, OnceLock};

use super::tire::TireParams;

/// The Magic Formula's shape against normalised slip `s` (slip over peak slip):
/// `g(s) = sin(C atan(s X - E (s X - atan(s X))))`, X the peak's `B x`. With normalised slip
/// the force is `D g(s)` whatever the load and the road (B = K / (C D) cancels), so one curve
/// per direction serves every tire at every step. Beyond the table of [`Shape`] (deep sliding)
/// it is computed directly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShapeCurve {
    c: f64,
    e: f64,
    x_peak: f64,
}

/// [-] the table's step in normalised slip.
const SHAPE_STEP: f64 = 0.005;

impl ShapeCurve {
    /// g(s) and dg/ds, computed directly.
    fn exact(&self, s: f64) -> (f64, f64) {
        let (c, e, x) = (self.c, self.e, self.x_peak);
        let bx = s * x;
        let phi = bx - e * (bx - bx.atan());
        let dphi = x * (1.0 - e + e / (1.0 + bx * bx));
        let a = c * phi.atan();
        (a.sin(), a.cos() * c / (1.0 + phi * phi) * dphi)
    }

    /// The key of the curve in the table cache: its constants, bit for bit.
    fn key(&self) -> [u64; 3] {
        [self.c.to_bits(), self.e.to_bits(), self.x_peak.to_bits()]
    }
}

/// One knot of the table: both curves' values and slopes times the step (the Hermite
/// tangents), side by side so that one wheel's two reads share a cache line.
type Knot = [f64; 4];
/// Knots per chunk of the table; a chunk is computed the first time a slip reads it.
const CHUNK: usize = 64;
/// Knots in the table: s = 0, SHAPE_STEP, ..., 40 (40 peak slips).
const KNOTS: usize = 8001;

/// The table of one tire model, in chunks computed on first use: a run reads only the slips
/// it reaches (the dlc, the first 5 % of the table), and building the whole table was 3 % of
/// a `tvgw simulate`. A knot's value does not depend on when it is computed.
#[derive(Debug)]
struct Table {
    x: ShapeCurve,
    y: ShapeCurve,
    chunks: Box<[OnceLock<[Knot; CHUNK]>]>,
}

impl Table {
    fn new(x: ShapeCurve, y: ShapeCurve) -> Self {
        Self {
            x,
            y,
            chunks: (0..KNOTS.div_ceil(CHUNK))
                .map(|_| OnceLock::new())
                .collect(),
        }
    }

    /// Knots `k` and `k + 1` (`k + 1 < KNOTS`).
    #[inline]
    fn knots(&self, k: usize) -> (&Knot, &Knot) {
        let (c, j) = (k / CHUNK, k % CHUNK);
        let here = self.chunk(c);
        if j + 1 < CHUNK {
            (&here[j], &here[j + 1])
        } else {
            (&here[j], &self.chunk(c + 1)[0])
        }
    }

    /// Knot `k` (< [`KNOTS`]).
    #[cfg(test)]
    fn knot(&self, k: usize) -> &Knot {
        &self.chunk(k / CHUNK)[k % CHUNK]
    }

    #[inline]
    fn chunk(&self, c: usize) -> &[Knot; CHUNK] {
        match self.chunks[c].get() {
            Some(chunk) => chunk,
            None => self.fill(c),
        }
    }

    #[cold]
    #[inline(never)]
    fn fill(&self, c: usize) -> &[Knot; CHUNK] {
        self.chunks[c].get_or_init(|| self.compute(c))
    }

    fn compute(&self, c: usize) -> [Knot; CHUNK] {
        std::array::from_fn(|j| {
            let s = (c * CHUNK + j) as f64 * SHAPE_STEP;
            let (gx, dx) = self.x.exact(s);
            let (gy, dy) = self.y.exact(s);
            [gx, dx * SHAPE_STEP, gy, dy * SHAPE_STEP]
        })
    }
}

/// The longitudinal and lateral shape curves of one tire model, tabulated on a fine grid with
/// their exact derivatives and read by cubic Hermite interpolation (error below 1e-8 of the
/// peak). Both curves are read at the same normalised slip (the combined slip of
/// [`super::tire`]), so one read finds the knot and the Hermite weights once for both.
///
/// The table depends only on the tire's C, E and peak, so plants of the same tire model share
/// one (a process-wide cache: the sweep builds thousands of plants of a few tire models).
#[derive(Clone, Debug)]
pub struct Shape {
    /// Longitudinal.
    pub x: ShapeCurve,
    /// Lateral.
    pub y: ShapeCurve,
    inv_h: f64,
    table: Arc<Table>,
}

/// Tables already made, by the constants of their two curves.
type TableCache = Mutex<Vec<([u64; 6], Arc<Table>)>>;
static TABLES: OnceLock<TableCache> = OnceLock::new();
/// Tire models kept in the cache (a sweep uses two; beyond that, the oldest goes).
const CACHED_TABLES: usize = 8;

fn table_of(x: ShapeCurve, y: ShapeCurve) -> Arc<Table> {
    let [a, b, c] = x.key();
    let [d, e, f] = y.key();
    let key = [a, b, c, d, e, f];
    let cache = TABLES.get_or_init(|| Mutex::new(Vec::new()));
    // A poisoned cache still holds whole tables (each is inserted complete).
    let mut tables = cache.lock().unwrap_or_else(|p| p.into_inner());
    if let Some((_, t)) = tables.iter().find(|(k, _)| *k == key) {
        return t.clone();
    }
    let t = Arc::new(Table::new(x, y));
    if tables.len() >= CACHED_TABLES {
        tables.remove(0);
    }
    tables.push((key, t.clone()));
    t
}

impl Shape {
    /// The curves of `tire`.
    pub fn new(tire: &TireParams) -> Self {
        let (px, py) = tire.peak_bx();
        let x = ShapeCurve {
            c: tire.pcx1,
            e: tire.pex1,
            x_peak: px,
        };
        let y = ShapeCurve {
            c: tire.pcy1,
            e: tire.pey1,
            x_peak: py,
        };
        Self {
            x,
            y,
            inv_h: 1.0 / SHAPE_STEP,
            table: table_of(x, y),
        }
    }

    /// (g_x(s), g_y(s)) for s >= 0.
    #[inline]
    pub fn eval(&self, s: f64) -> (f64, f64) {
        let u = s * self.inv_h;
        let k = u as usize;
        if k.saturating_add(1) >= KNOTS {
            return (self.x.exact(s).0, self.y.exact(s).0);
        }
        let (&[p0x, m0x, p0y, m0y], &[p1x, m1x, p1y, m1y]) = self.table.knots(k);
        let t = u - k as f64;
        let t2 = t * t;
        let t3 = t2 * t;
        let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
        let h10 = t3 - 2.0 * t2 + t;
        let h01 = -2.0 * t3 + 3.0 * t2;
        let h11 = t3 - t2;
        (
            h00 * p0x + h10 * m0x + h01 * p1x + h11 * m1x,
            h00 * p0y + h10 * m0y + h01 * p1y + h11 * m1y,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FZ_STATIC: f64 = 5567.0;

    #[test]
    fn the_table_spans_its_range() {
        const SHAPE_S_MAX: f64 = 40.0;
        assert_eq!(KNOTS, (SHAPE_S_MAX / SHAPE_STEP).round() as usize + 1);
        let t = TireParams::default();
        let a = Shape::new(&t);
        let b = Shape::new(&t);
        assert!(Arc::ptr_eq(&a.table, &b.table), "one tire model, one table");
        // Knots read in any order hold the same values; the last knot is the end's.
        let last = *a.table.knot(KNOTS - 1);
        assert_eq!(last[0], a.x.exact(SHAPE_S_MAX).0);
        assert_eq!(a.eval(SHAPE_S_MAX + 1.0).0, a.x.exact(SHAPE_S_MAX + 1.0).0);
    }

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
