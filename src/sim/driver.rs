//! Driver models: an open-loop steering profile, and a path-following driver with preview.
//!
//! The preview driver is MacAdam's optimal preview control (MacAdam, "Application of an
//! optimal preview control for simulation of closed-loop automobile driving", IEEE SMC 11(6),
//! 1981), the kind of driver model CarSim's path follower is built on: over the preview window
//! `[0, T]` it predicts the vehicle's lateral position with the linear bicycle model (its
//! internal model of the car, built from the vehicle parameters) for a steering angle held
//! constant, and picks the angle that minimises the squared distance to the path at the
//! preview points. The prediction is linear in the steering angle, so the minimiser is
//! closed form: `delta = sum g_k (y_path,k - y_free,k) / sum g_k^2`, with `y_free` the
//! response from the current state with the wheels straight and `g` the response to a unit
//! angle. A steering-rate limit and a hand-wheel angle limit act on the result. No lag
//! (paper Table 5: driver lag time 0).

use super::plant::Truth;
use super::SimError;
use crate::vehicle::VehicleParams;

/// An open-loop steering-wheel angle against time, linearly interpolated, held after its end.
#[derive(Clone, Debug, PartialEq)]
pub struct SteerProfile {
    /// [s] sample times, strictly increasing.
    t_s: Vec<f64>,
    /// [rad] steering-wheel angle at each time, left +.
    angle_rad: Vec<f64>,
}

fn parse_header(line: Option<&str>, expect: [&str; 2], source: &str) -> Result<(), SimError> {
    let line = line.ok_or_else(|| SimError::Input {
        file: source.to_string(),
        line: 1,
        reason: "empty file".into(),
    })?;
    let cols: Vec<&str> = line.split(',').map(str::trim).collect();
    if cols != expect {
        return Err(SimError::Input {
            file: source.to_string(),
            line: 1,
            reason: format!(
                "header must be `{},{}`, found `{}`",
                expect[0],
                expect[1],
                line.trim()
            ),
        });
    }
    Ok(())
}

/// Rows of two finite numbers after a fixed header; blank lines and `#` comments skipped.
fn parse_pairs(text: &str, expect: [&str; 2], source: &str) -> Result<Vec<(f64, f64)>, SimError> {
    let mut lines = text.lines();
    parse_header(
        lines.next().map(|l| l.trim_start_matches('\u{feff}')),
        expect,
        source,
    )?;
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        let n = i + 2;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let bad = |reason: String| SimError::Input {
            file: source.to_string(),
            line: n,
            reason,
        };
        let mut it = line.split(',').map(str::trim);
        let (Some(a), Some(b), None) = (it.next(), it.next(), it.next()) else {
            return Err(bad(format!("expected two columns, found `{line}`")));
        };
        let a: f64 = a
            .parse()
            .map_err(|_| bad(format!("`{a}` is not a number")))?;
        let b: f64 = b
            .parse()
            .map_err(|_| bad(format!("`{b}` is not a number")))?;
        if !a.is_finite() || !b.is_finite() {
            return Err(bad("values must be finite".into()));
        }
        rows.push((a, b));
    }
    if rows.is_empty() {
        return Err(SimError::Input {
            file: source.to_string(),
            line: 1,
            reason: "no data rows".into(),
        });
    }
    Ok(rows)
}

impl SteerProfile {
    /// From (time [s], steering-wheel angle [deg]) points; times strictly increasing.
    pub fn from_points_deg(points: &[(f64, f64)], source: &str) -> Result<Self, SimError> {
        if points.is_empty() {
            return Err(SimError::Input {
                file: source.into(),
                line: 1,
                reason: "no data rows".into(),
            });
        }
        for w in points.windows(2) {
            if w[1].0 <= w[0].0 {
                return Err(SimError::Input {
                    file: source.into(),
                    line: 0,
                    reason: format!("times must increase strictly: {} then {}", w[0].0, w[1].0),
                });
            }
        }
        Ok(Self {
            t_s: points.iter().map(|p| p.0).collect(),
            angle_rad: points.iter().map(|p| p.1.to_radians()).collect(),
        })
    }

    /// Parse a CSV with header `t_s,steer_wheel_deg`; `source` names it in errors.
    pub fn from_csv(text: &str, source: &str) -> Result<Self, SimError> {
        let rows = parse_pairs(text, ["t_s", "steer_wheel_deg"], source)?;
        // Name the offending line for a non-increasing time.
        for (i, w) in rows.windows(2).enumerate() {
            if w[1].0 <= w[0].0 {
                return Err(SimError::Input {
                    file: source.into(),
                    line: i + 3,
                    reason: format!("t_s must increase strictly: {} after {}", w[1].0, w[0].0),
                });
            }
        }
        Self::from_points_deg(&rows, source)
    }

    /// [rad] steering-wheel angle and [rad/s] its rate at time `t_s`.
    pub fn at(&self, t_s: f64) -> (f64, f64) {
        let n = self.t_s.len();
        if t_s <= self.t_s[0] {
            return (self.angle_rad[0], 0.0);
        }
        if t_s >= self.t_s[n - 1] {
            return (self.angle_rad[n - 1], 0.0);
        }
        // Few points: the partition point is cheap and allocation-free.
        let k = self.t_s.partition_point(|&t| t <= t_s);
        let (t0, t1) = (self.t_s[k - 1], self.t_s[k]);
        let (a0, a1) = (self.angle_rad[k - 1], self.angle_rad[k]);
        let rate = (a1 - a0) / (t1 - t0);
        (a0 + rate * (t_s - t0), rate)
    }
}

/// A path on the ground as a polyline.
#[derive(Clone, Debug, PartialEq)]
pub struct Path {
    /// [m] points, x.
    pub x_m: Vec<f64>,
    /// [m] points, y (left of the start heading).
    pub y_m: Vec<f64>,
}

impl Path {
    /// From points; at least two, consecutive points distinct.
    pub fn new(points: &[(f64, f64)], source: &str) -> Result<Self, SimError> {
        if points.len() < 2 {
            return Err(SimError::Input {
                file: source.into(),
                line: 0,
                reason: "a path needs at least two points".into(),
            });
        }
        for (i, w) in points.windows(2).enumerate() {
            if (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1) < 1e-6 {
                return Err(SimError::Input {
                    file: source.into(),
                    line: i + 3,
                    reason: "repeats the previous point".into(),
                });
            }
        }
        Ok(Self {
            x_m: points.iter().map(|p| p.0).collect(),
            y_m: points.iter().map(|p| p.1).collect(),
        })
    }

    /// Parse a CSV with header `x_m,y_m`.
    pub fn from_csv(text: &str, source: &str) -> Result<Self, SimError> {
        let rows = parse_pairs(text, ["x_m", "y_m"], source)?;
        Self::new(&rows, source)
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.x_m.len()
    }

    /// A path always has points.
    pub fn is_empty(&self) -> bool {
        self.x_m.is_empty()
    }
}

/// Settings of the preview driver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PreviewSettings {
    /// [s] preview window (paper Table 5: 1.5 s).
    pub preview_s: f64,
    /// Number of preview points spread evenly over the window.
    pub points: usize,
    /// [rad/s] steering-wheel rate limit (a practised test driver: about 800 deg/s).
    pub max_rate_radps: f64,
    /// [rad] steering-wheel angle limit.
    pub max_angle_rad: f64,
}

impl Default for PreviewSettings {
    fn default() -> Self {
        Self {
            preview_s: 1.5,
            points: 30,
            max_rate_radps: 800f64.to_radians(),
            max_angle_rad: 540f64.to_radians(),
        }
    }
}

/// The driver's internal model: the linear single-track (bicycle) model.
#[derive(Clone, Copy, Debug)]
struct Bicycle {
    m: f64,
    iz: f64,
    a: f64,
    b: f64,
    cf: f64,
    cr: f64,
    ratio: f64,
}

/// MacAdam's optimal preview driver following a [`Path`].
#[derive(Clone, Debug)]
pub struct PreviewDriver {
    path: Path,
    settings: PreviewSettings,
    model: Bicycle,
    /// Index of the path segment nearest the vehicle (only moves forward).
    cursor: usize,
    /// [rad] current steering-wheel angle.
    angle_rad: f64,
    /// [rad/s] current steering-wheel rate.
    rate_radps: f64,
}

/// [s] longest integration step of the driver's internal prediction.
const PREDICT_DT: f64 = 0.02;

impl PreviewDriver {
    /// A driver for the vehicle `v` following `path`.
    pub fn new(path: Path, v: &VehicleParams, settings: PreviewSettings) -> Self {
        Self {
            path,
            settings,
            model: Bicycle {
                m: v.mass_kg,
                iz: v.yaw_inertia_kgm2,
                a: v.cg_to_front_m,
                b: v.cg_to_rear_m(),
                cf: 2.0 * v.cornering_stiffness_front_npr,
                cr: 2.0 * v.cornering_stiffness_rear_npr,
                ratio: v.steering_ratio,
            },
            cursor: 0,
            angle_rad: 0.0,
            rate_radps: 0.0,
        }
    }

    /// The path being followed.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// [rad] steering-wheel angle and [rad/s] rate as of the last update.
    pub fn steer(&self) -> (f64, f64) {
        (self.angle_rad, self.rate_radps)
    }

    /// Advance the nearest-segment cursor to the vehicle at (x, y).
    fn advance_cursor(&mut self, x: f64, y: f64) {
        let p = &self.path;
        while self.cursor + 2 < p.len() {
            let (x0, y0) = (p.x_m[self.cursor], p.y_m[self.cursor]);
            let (x1, y1) = (p.x_m[self.cursor + 1], p.y_m[self.cursor + 1]);
            // Past the end of this segment (projection beyond its far end): move on.
            let along = (x - x0) * (x1 - x0) + (y - y0) * (y1 - y0);
            let len2 = (x1 - x0).powi(2) + (y1 - y0).powi(2);
            if along > len2 {
                self.cursor += 1;
            } else {
                break;
            }
        }
    }

    /// The path's lateral offset [m] in the vehicle frame at local longitudinal distance
    /// `ahead` [m], searching forward from segment `from`; returns it and the segment index.
    fn path_offset(&self, pose: (f64, f64, f64), ahead: f64, from: usize) -> (f64, usize) {
        let (x, y, psi) = pose;
        let (s, c) = psi.sin_cos();
        let local = |i: usize| {
            let dx = self.path.x_m[i] - x;
            let dy = self.path.y_m[i] - y;
            (dx * c + dy * s, -dx * s + dy * c)
        };
        let n = self.path.len();
        let mut i = from;
        let mut p0 = local(i);
        while i + 1 < n {
            let p1 = local(i + 1);
            if p1.0 >= ahead && p1.0 > p0.0 {
                let f = ((ahead - p0.0) / (p1.0 - p0.0)).clamp(0.0, 1.0);
                return (p0.1 + f * (p1.1 - p0.1), i);
            }
            p0 = p1;
            i += 1;
        }
        // Beyond the path's end: continue along its last segment.
        let a = local(n - 2);
        let b = local(n - 1);
        let dxl = b.0 - a.0;
        let slope = if dxl.abs() > 1e-9 {
            (b.1 - a.1) / dxl
        } else {
            0.0
        };
        (b.1 + slope * (ahead - b.0), n - 2)
    }

    /// One driver update of length `dt_s` from the vehicle's true state (the driver sees the
    /// road and feels the car, not the bus). Returns the steering-wheel angle [rad].
    pub fn update(&mut self, truth: &Truth, dt_s: f64) -> f64 {
        let u = truth.u_mps.max(1.0);
        self.advance_cursor(truth.x_m, truth.y_m);
        let md = self.model;
        // Linear bicycle in the vehicle's current frame: states v, r, psi, Y.
        let a11 = -(md.cf + md.cr) / (md.m * u);
        let a12 = -(md.a * md.cf - md.b * md.cr) / (md.m * u) - u;
        let a21 = -(md.a * md.cf - md.b * md.cr) / (md.iz * u);
        let a22 = -(md.a * md.a * md.cf + md.b * md.b * md.cr) / (md.iz * u);
        let b1 = md.cf / md.m;
        let b2 = md.a * md.cf / md.iz;
        let (mut vf, mut rf, mut pf, mut yf) = (truth.v_mps, truth.r_radps, 0.0, 0.0);
        let (mut vg, mut rg, mut pg, mut yg) = (0.0, 0.0, 0.0, 0.0);
        let pts = self.settings.points.max(1);
        // Semi-implicit Euler is stable for steps well below 2 / |eigenvalue|.
        let fastest = a11.abs().max(a22.abs()).max(1e-3);
        let steps_total = (self.settings.preview_s / PREDICT_DT.min(0.5 / fastest))
            .ceil()
            .max(pts as f64) as usize;
        let dt = self.settings.preview_s / steps_total as f64;
        let (mut num, mut den) = (0.0, 0.0);
        let mut seg = self.cursor;
        let pose = (truth.x_m, truth.y_m, truth.psi_rad);
        let mut next_point = 1;
        for step in 1..=steps_total {
            // Semi-implicit Euler: velocities first, then positions.
            let dvf = a11 * vf + a12 * rf;
            let drf = a21 * vf + a22 * rf;
            vf += dt * dvf;
            rf += dt * drf;
            pf += dt * rf;
            yf += dt * (vf + u * pf);
            let dvg = a11 * vg + a12 * rg + b1;
            let drg = a21 * vg + a22 * rg + b2;
            vg += dt * dvg;
            rg += dt * drg;
            pg += dt * rg;
            yg += dt * (vg + u * pg);
            if step * pts >= next_point * steps_total {
                next_point += 1;
                let t = step as f64 * dt;
                let (y_path, s) = self.path_offset(pose, u * t, seg);
                seg = s;
                num += yg * (y_path - yf);
                den += yg * yg;
            }
        }
        let delta = if den > 0.0 { num / den } else { 0.0 };
        let target =
            (delta * md.ratio).clamp(-self.settings.max_angle_rad, self.settings.max_angle_rad);
        let max_step = self.settings.max_rate_radps * dt_s;
        let change = (target - self.angle_rad).clamp(-max_step, max_step);
        self.angle_rad += change;
        self.rate_radps = if dt_s > 0.0 { change / dt_s } else { 0.0 };
        self.angle_rad
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_interpolates_and_holds() {
        let p = SteerProfile::from_csv("t_s,steer_wheel_deg\n0,0\n1,10\n# c\n\n2,10\n", "p.csv")
            .unwrap();
        assert_eq!(p.at(-1.0).0, 0.0);
        let (a, r) = p.at(0.5);
        assert!((a - 5f64.to_radians()).abs() < 1e-12);
        assert!((r - 10f64.to_radians()).abs() < 1e-12);
        assert_eq!(p.at(5.0), (10f64.to_radians(), 0.0));
    }

    #[test]
    fn bad_files_name_file_and_line() {
        let e = SteerProfile::from_csv("t,deg\n0,0\n", "p.csv").unwrap_err();
        assert!(e.to_string().contains("p.csv:1"), "{e}");
        let e = SteerProfile::from_csv("t_s,steer_wheel_deg\n0,0\n1,x\n", "p.csv").unwrap_err();
        assert!(
            e.to_string().contains("p.csv:3") && e.to_string().contains("`x`"),
            "{e}"
        );
        let e = SteerProfile::from_csv("t_s,steer_wheel_deg\n0,0\n0,1\n", "p.csv").unwrap_err();
        assert!(e.to_string().contains("p.csv:3"), "{e}");
        let e = Path::from_csv("x_m,y_m\n0,0\n", "q.csv").unwrap_err();
        assert!(e.to_string().contains("two points"), "{e}");
        let e = Path::from_csv("x_m,y_m\n0,0\n1,2,3\n", "q.csv").unwrap_err();
        assert!(e.to_string().contains("q.csv:3"), "{e}");
    }

    #[test]
    fn straight_path_straight_wheel_offset_path_steers_towards_it() {
        let v = VehicleParams::default();
        let path = Path::new(&[(0.0, 0.0), (500.0, 0.0)], "t").unwrap();
        let mut d = PreviewDriver::new(path, &v, PreviewSettings::default());
        let truth = Truth {
            u_mps: 20.0,
            ..Truth::default()
        };
        for _ in 0..100 {
            assert_eq!(d.update(&truth, 0.005), 0.0);
        }
        let path = Path::new(&[(0.0, 2.0), (500.0, 2.0)], "t").unwrap();
        let mut d = PreviewDriver::new(path, &v, PreviewSettings::default());
        let a = d.update(&truth, 0.005);
        // Left of the car: steer left, within the rate limit.
        assert!(a > 0.0 && a <= 800f64.to_radians() * 0.005 + 1e-12, "{a}");
        for _ in 0..200 {
            d.update(&truth, 0.005);
        }
        let (a, _) = d.steer();
        // A modest angle for a 2 m offset seen 30 m ahead.
        assert!(a > 0.0 && a < 90f64.to_radians(), "{}", a.to_degrees());
    }
}
