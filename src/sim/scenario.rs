//! Scenarios: the paper's maneuvers and user-supplied steering profiles and paths.
//!
//! * `step-steer`: paper Table 3. 80 km/h, mu 0.9, no pedal, a 45 deg steering-wheel step at
//!   t = 1.0 s. A hand wheel cannot jump: the step is a ramp of 0.1 s (450 deg/s, inside the
//!   200-500 deg/s of ISO 7401 step inputs).
//! * `dlc`: paper Table 5. 95 km/h entry, mu 0.75, no pedal, an ISO 3888-2 double lane change
//!   whose gate widths come from the vehicle's body width; the gates begin 50 m after the
//!   start. The preview driver (0.7 s by default, see [`DLC_PREVIEW_S`]; the paper's 1.5 s
//!   with `--preview-s 1.5`) follows [`Course::reference_line`]. The default duration covers
//!   the whole course at the entry speed plus 2 s.
//! * `profile`: open-loop steering from a `t_s,steer_wheel_deg` CSV.
//! * `path`: the preview driver following an `x_m,y_m` CSV path (start at the origin, +x).

use super::driver::{Path, PreviewDriver, PreviewSettings, SteerProfile};
use super::pedal::Pedal;
use super::plant::Truth;
use super::road::{FrictionReport, Surface};
use super::sensors::DriverControls;
use super::SimError;
use crate::vehicle::VehicleParams;

/// Which scenario.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScenarioName {
    /// Paper Table 3: 80 km/h, mu 0.9, 45 deg steering-wheel step at 1.0 s.
    StepSteer,
    /// Paper Table 5: 95 km/h, mu 0.75, ISO 3888-2 double lane change, 0.7 s preview driver.
    Dlc,
    /// Open-loop steering from `--steer-profile FILE`.
    Profile,
    /// The preview driver follows `--path FILE`.
    Path,
    /// FMVSS 126 / UN R140 sine with dwell: 80 km/h, 0.7 Hz, 500 ms dwell (`--steer-deg`, 5A).
    SineWithDwell,
    /// FMVSS 126 slowly increasing steer: 80 km/h, 13.5 deg/s (finds A).
    SlowlyIncreasingSteer,
    /// NHTSA fishhook: 6.5A at 720 deg/s, 250 ms, -6.5A held 3 s.
    Fishhook,
    /// NHTSA J-turn: 8A at 1000 deg/s, held.
    JTurn,
    /// ISO 4138 steady-state circular driving: 100 km/h, steering 4 deg/s to 100 deg.
    SteadyCircle,
    /// ISO 7401 step steer: 80 km/h, the angle of a 4 m/s2 steady state within 0.1 s.
    IsoStepSteer,
    /// ISO 7401 frequency response: a 0.2-2 Hz sweep at 80 km/h.
    FrequencySweep,
    /// A friction drop from mu 1.0 to 0.4 in a 0.6 g turn.
    FrictionDrop,
    /// Full drive torque from 20 km/h with the left and right wheels on mu 1.0 and 0.3.
    SplitMu,
    /// ISO 9816 power-off in a 0.7 g turn of 100 m radius.
    ThrottleLift,
}

impl ScenarioName {
    /// The name as typed on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            ScenarioName::StepSteer => "step-steer",
            ScenarioName::Dlc => "dlc",
            ScenarioName::Profile => "profile",
            ScenarioName::Path => "path",
            ScenarioName::SineWithDwell => "sine-with-dwell",
            ScenarioName::SlowlyIncreasingSteer => "slowly-increasing-steer",
            ScenarioName::Fishhook => "fishhook",
            ScenarioName::JTurn => "j-turn",
            ScenarioName::SteadyCircle => "steady-circle",
            ScenarioName::IsoStepSteer => "iso-step-steer",
            ScenarioName::FrequencySweep => "frequency-sweep",
            ScenarioName::FrictionDrop => "friction-drop",
            ScenarioName::SplitMu => "split-mu",
            ScenarioName::ThrottleLift => "throttle-lift",
        }
    }
}

/// What the user may override (design.md section 2). `None`: the scenario's value.
#[derive(Clone, Debug, Default)]
pub struct ScenarioOptions {
    /// [km/h] initial speed.
    pub speed_kph: Option<f64>,
    /// [-] road friction.
    pub mu: Option<f64>,
    /// [s] simulated time.
    pub duration_s: Option<f64>,
    /// [s] preview window of the path-following driver.
    pub preview_s: Option<f64>,
    /// The steering profile (`profile`).
    pub steer_profile: Option<SteerProfile>,
    /// The path (`path`).
    pub path: Option<Path>,
    /// [deg] steering-wheel amplitude of a catalogue maneuver.
    pub steer_deg: Option<f64>,
    /// Which way a catalogue maneuver turns first.
    pub direction: Option<super::standard::Direction>,
}

/// One rectangular gate of a lane-change course: every wheel must stay inside it while the
/// vehicle is between `x0_m` and `x1_m`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gate {
    /// Which section of the course, for messages (ISO 3888-2: 1, 3, 5).
    pub section: u8,
    /// [m] start of the section along x.
    pub x0_m: f64,
    /// [m] end of the section along x.
    pub x1_m: f64,
    /// [m] right boundary (cone line), y.
    pub y_right_m: f64,
    /// [m] left boundary (cone line), y.
    pub y_left_m: f64,
}

/// A course of gates (the cones).
#[derive(Clone, Debug, PartialEq)]
pub struct Course {
    /// The gated sections, in driving order.
    pub gates: Vec<Gate>,
}

impl Course {
    /// ISO 3888-2 (severe lane change, obstacle avoidance) for a vehicle of width `b` [m],
    /// beginning at `x_entry` [m], section 1 centred on y = 0:
    /// 1: 12 m long, 1.1 b + 0.25 wide; 2: 13.5 m open; 3: 11 m long, b + 1 wide, its right
    /// boundary 1 m left of section 1's left boundary; 4: 12.5 m open; 5: 12 m long,
    /// 1.3 b + 0.25 wide (at least 3 m), on section 1's centre line.
    pub fn iso3888_2(b: f64, x_entry: f64) -> Course {
        let w1 = 1.1 * b + 0.25;
        let w3 = b + 1.0;
        let w5 = (1.3 * b + 0.25).max(3.0);
        let y3_right = w1 / 2.0 + 1.0;
        let x = [0.0, 12.0, 25.5, 36.5, 49.0, 61.0].map(|d| x_entry + d);
        Course {
            gates: vec![
                Gate {
                    section: 1,
                    x0_m: x[0],
                    x1_m: x[1],
                    y_right_m: -w1 / 2.0,
                    y_left_m: w1 / 2.0,
                },
                Gate {
                    section: 3,
                    x0_m: x[2],
                    x1_m: x[3],
                    y_right_m: y3_right,
                    y_left_m: y3_right + w3,
                },
                Gate {
                    section: 5,
                    x0_m: x[4],
                    x1_m: x[5],
                    y_right_m: -w5 / 2.0,
                    y_left_m: w5 / 2.0,
                },
            ],
        }
    }

    /// The reference line the dlc driver follows, from x = 0 to `x_end` (points every 0.5 m):
    /// straight on each gate's centre line inside the gate, and across each open section a
    /// quintic transition `y0 + (y1 - y0) (10 s^3 - 15 s^4 + 6 s^5)` from the end of one gate
    /// to the start of the next, so heading and curvature are continuous (zero at both ends).
    /// The line is laid for a preview driver: it begins the transitions no earlier than the
    /// gate ends, since the driver already cuts the corner by about half its preview; with the
    /// default 0.7 s preview the passive car passes on mu 0.75 up to 55 km/h.
    pub fn reference_line(&self, x_end: f64) -> Vec<(f64, f64)> {
        let centre = |g: &Gate| 0.5 * (g.y_left_m + g.y_right_m);
        let y_at = |x: f64| {
            let first = match self.gates.first() {
                Some(g) => g,
                None => return 0.0,
            };
            let mut y = centre(first);
            for w in self.gates.windows(2) {
                let (a, b) = (&w[0], &w[1]);
                if x <= a.x1_m {
                    break;
                }
                let s = ((x - a.x1_m) / (b.x0_m - a.x1_m)).clamp(0.0, 1.0);
                let h = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
                y = centre(a) + (centre(b) - centre(a)) * h;
            }
            y
        };
        let x_end = x_end.max(self.gates.last().map_or(0.0, |g| g.x1_m) + 1.0);
        let n = (x_end / 0.5).ceil() as usize;
        let mut pts = (0..=n)
            .map(|i| {
                let x = (i as f64 * 0.5).min(x_end);
                (x, y_at(x))
            })
            .collect::<Vec<_>>();
        pts.dedup_by(|a, b| (a.0 - b.0).abs() < 1e-9);
        pts
    }

    /// [m] where the vehicle's CG is when its rear leaves the last gate.
    pub fn end_x_m(&self, v: &VehicleParams) -> f64 {
        self.gates.last().map_or(0.0, |g| g.x1_m) + v.cg_to_rear_m()
    }
}

/// Keeps score of the cones: whether every wheel stayed inside every gate.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LaneScore {
    /// [m] largest distance by which a wheel was outside a gate (0: clean run).
    pub worst_excursion_m: f64,
    /// [s] first time a wheel was outside a gate, and that gate's section number.
    pub first_violation: Option<(f64, u8)>,
    /// The vehicle reached the end of the last gate.
    pub reached_end: bool,
}

impl LaneScore {
    /// The run passed: the end was reached and no cone was touched.
    pub fn in_lanes(&self) -> bool {
        self.reached_end && self.first_violation.is_none()
    }

    /// Score one instant: the wheel contact points (body-width corners at the axles) of the
    /// vehicle `v` at pose `truth` against the gates of `course`.
    pub fn check(&mut self, course: &Course, v: &VehicleParams, truth: &Truth) {
        let (s, c) = truth.psi_rad.sin_cos();
        let half = v.body_width_m / 2.0;
        let corners = [
            (v.cg_to_front_m, half),
            (v.cg_to_front_m, -half),
            (-v.cg_to_rear_m(), half),
            (-v.cg_to_rear_m(), -half),
        ];
        if let Some(last) = course.gates.last() {
            if truth.x_m - v.cg_to_rear_m() * c.abs() >= last.x1_m {
                self.reached_end = true;
            }
        }
        for (bx, by) in corners {
            let x = truth.x_m + bx * c - by * s;
            let y = truth.y_m + bx * s + by * c;
            for g in &course.gates {
                if x < g.x0_m || x > g.x1_m {
                    continue;
                }
                let out = (g.y_right_m - y).max(y - g.y_left_m);
                if out > 0.0 {
                    self.worst_excursion_m = self.worst_excursion_m.max(out);
                    if self.first_violation.is_none() {
                        self.first_violation = Some((truth.t_s, g.section));
                    }
                }
            }
        }
    }
}

/// The driver of a scenario.
#[derive(Clone, Debug)]
pub enum Driver {
    /// Open-loop steering, no pedal.
    Profile(SteerProfile),
    /// Path following with preview, no pedal.
    Preview(PreviewDriver),
    /// Path following until `hold_from_s`, then the steering wheel held where it is (ISO 9816
    /// holds it through the power-off).
    PreviewThenHold {
        /// The driver until the hold.
        driver: PreviewDriver,
        /// [s] when the wheel is held.
        hold_from_s: f64,
    },
}

impl Driver {
    /// The driver's controls at time `t_s`, updated over `dt_s` from the vehicle's state.
    pub fn update(&mut self, t_s: f64, truth: &Truth, dt_s: f64) -> DriverControls {
        let (angle, rate) = match self {
            Driver::Profile(p) => p.at(t_s),
            Driver::Preview(d) => {
                d.update(truth, dt_s);
                d.steer()
            }
            Driver::PreviewThenHold {
                driver,
                hold_from_s,
            } => {
                if t_s < *hold_from_s {
                    driver.update(truth, dt_s);
                    driver.steer()
                } else {
                    (driver.steer().0, 0.0)
                }
            }
        };
        DriverControls {
            steer_wheel_rad: angle,
            steer_wheel_rate_radps: rate,
            driver_torque_nm: 0.0,
            brake_pressed: false,
        }
    }

    /// The path being followed, if any.
    pub fn path(&self) -> Option<&Path> {
        match self {
            Driver::Profile(_) => None,
            Driver::Preview(d) | Driver::PreviewThenHold { driver: d, .. } => Some(d.path()),
        }
    }
}

/// A scenario, ready to run.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// Which scenario.
    pub name: ScenarioName,
    /// [m/s] initial speed.
    pub speed_mps: f64,
    /// [-] road friction.
    pub mu: f64,
    /// [s] simulated time.
    pub duration_s: f64,
    /// The driver model.
    pub driver: Driver,
    /// The cones, when the scenario has any.
    pub course: Option<Course>,
    /// The road under the wheels (`mu` everywhere unless a test says otherwise).
    pub surface: Surface,
    /// The driver's pedal (coasting unless a test says otherwise).
    pub pedal: Pedal,
    /// What the friction estimator reports on the bus (the truth unless a test or a
    /// mismatch says otherwise).
    pub friction_report: FrictionReport,
}

/// [m] where the double lane change's first gate begins.
pub const DLC_ENTRY_X_M: f64 = 50.0;

/// [s] default preview of the dlc driver. Not the paper's 1.5 s (Table 5, still available
/// with `--preview-s 1.5`): a 1.5 s MacAdam driver averages the 3.6 m offset over 40 m ahead
/// and misses the gates at any speed. 0.7 s, a practised test driver's look-ahead, passes
/// the course with the passive car on mu 0.75 at moderate speed (40-55 km/h).
pub const DLC_PREVIEW_S: f64 = 0.7;

/// [m/s2] coasting deceleration the dlc duration allows for (no pedal: rolling resistance
/// and drag, about 0.24 m/s2 at 80 km/h, more with the tires' cornering drag).
const DLC_COAST_DECEL_MPS2: f64 = 0.3;

/// [s] default dlc duration: the time for the coasting car (entry speed `u` [m/s], slowing
/// at [`DLC_COAST_DECEL_MPS2`]) to cover `x_m`, plus 2 s; capped at 60 s for a car too slow
/// to get there.
fn dlc_duration_s(x_m: f64, u: f64) -> f64 {
    let a = DLC_COAST_DECEL_MPS2;
    let disc = u * u - 2.0 * a * x_m;
    let t = if disc > 0.0 {
        (u - disc.sqrt()) / a
    } else {
        58.0
    };
    (t + 2.0).min(60.0)
}

fn check_option(name: ScenarioName, what: &str, v: f64, lo: f64, hi: f64) -> Result<(), SimError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(SimError::Scenario {
            scenario: name.as_str().into(),
            reason: format!("{what} = {v} is outside [{lo}, {hi}]"),
        })
    }
}

impl Scenario {
    /// Build scenario `name` for vehicle `v` with the user's overrides.
    pub fn build(
        name: ScenarioName,
        v: &VehicleParams,
        opts: ScenarioOptions,
    ) -> Result<Scenario, SimError> {
        if let Some(s) = super::standard::build(name, v, &opts)? {
            return Ok(s);
        }
        let (speed_kph, mu, duration_s) = match name {
            ScenarioName::StepSteer => (80.0, 0.9, 8.0),
            // Duration: filled in below from the speed (the whole course plus 2 s).
            ScenarioName::Dlc => (95.0, 0.75, f64::NAN),
            _ => (80.0, 0.9, 10.0),
        };
        let speed_kph = opts.speed_kph.unwrap_or(speed_kph);
        let mu = opts.mu.unwrap_or(mu);
        check_option(name, "--speed-kph", speed_kph, 10.0, 250.0)?;
        let dlc_course = Course::iso3888_2(v.body_width_m, DLC_ENTRY_X_M);
        let duration_s = match (opts.duration_s, name) {
            (Some(d), _) => d,
            // Long enough to pass the last gate, and 2 s more to see how it settles.
            (None, ScenarioName::Dlc) => dlc_duration_s(dlc_course.end_x_m(v), speed_kph / 3.6),
            (None, _) => duration_s,
        };
        check_option(name, "--mu", mu, 0.05, 1.5)?;
        check_option(name, "--duration-s", duration_s, 0.01, 3600.0)?;
        let mut preview = PreviewSettings::default();
        if name == ScenarioName::Dlc {
            preview.preview_s = DLC_PREVIEW_S;
        }
        if let Some(p) = opts.preview_s {
            check_option(name, "--preview-s", p, 0.1, 5.0)?;
            preview.preview_s = p;
        }
        let missing = |what: &str| SimError::Scenario {
            scenario: name.as_str().into(),
            reason: format!("needs {what}"),
        };
        let mut course = None;
        let driver = match name {
            ScenarioName::StepSteer => Driver::Profile(SteerProfile::from_points_deg(
                &[(0.0, 0.0), (1.0, 0.0), (1.1, 45.0)],
                "step-steer",
            )?),
            ScenarioName::Dlc => {
                let c = dlc_course;
                let x_end = speed_kph / 3.6 * duration_s + 200.0;
                let path = Path::new(&c.reference_line(x_end), "dlc")?;
                course = Some(c);
                Driver::Preview(PreviewDriver::new(path, v, preview))
            }
            ScenarioName::Profile => Driver::Profile(
                opts.steer_profile
                    .ok_or_else(|| missing("--steer-profile FILE"))?,
            ),
            ScenarioName::Path => Driver::Preview(PreviewDriver::new(
                opts.path.ok_or_else(|| missing("--path FILE"))?,
                v,
                preview,
            )),
            // Built by `standard::build` above.
            _ => return Err(missing("a catalogue maneuver's own settings")),
        };
        Ok(Scenario {
            name,
            speed_mps: speed_kph / 3.6,
            mu,
            duration_s,
            driver,
            course,
            surface: Surface::Uniform(mu),
            pedal: Pedal::coast(),
            friction_report: FrictionReport::Truth,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iso_gates_for_the_suv() {
        let c = Course::iso3888_2(1.9, 0.0);
        let g = &c.gates;
        assert!((g[0].y_left_m - g[0].y_right_m - 2.34).abs() < 1e-9);
        assert!((g[1].y_right_m - g[0].y_left_m - 1.0).abs() < 1e-9);
        assert!((g[1].y_left_m - g[1].y_right_m - 2.9).abs() < 1e-9);
        // 1.3 b + 0.25 = 2.72 < 3: the minimum width applies.
        assert!((g[2].y_left_m - g[2].y_right_m - 3.0).abs() < 1e-9);
        assert_eq!(
            (g[1].x0_m, g[1].x1_m, g[2].x0_m, g[2].x1_m),
            (25.5, 36.5, 49.0, 61.0)
        );
        let line = c.reference_line(200.0);
        assert_eq!(line.first(), Some(&(0.0, 0.0)));
        assert!(line.windows(2).all(|w| w[1].0 > w[0].0));
        // On each gate's centre inside the gate; smooth (small second differences) between.
        for &(x, y) in &line {
            for gate in g {
                if x >= gate.x0_m && x <= gate.x1_m {
                    assert!((y - 0.5 * (gate.y_left_m + gate.y_right_m)).abs() < 1e-9);
                }
            }
        }
        let y3 = 0.5 * (g[1].y_left_m + g[1].y_right_m);
        // The shorter open section (12.5 m) bends the most: 10/sqrt(3) y3 / L^2.
        let peak_curv = 5.78 * y3 / 12.5f64.powi(2);
        for w in line.windows(3) {
            let curv = (w[2].1 - 2.0 * w[1].1 + w[0].1) / 0.25;
            assert!(curv.abs() <= peak_curv * 1.01, "{curv} at {}", w[1].0);
        }
    }

    #[test]
    fn lane_score() {
        let v = VehicleParams::default();
        let c = Course::iso3888_2(v.body_width_m, 10.0);
        let mut s = LaneScore::default();
        let mut t = Truth {
            x_m: 15.0,
            ..Truth::default()
        };
        s.check(&c, &v, &t);
        assert_eq!(s.first_violation, None);
        t.y_m = 0.5;
        t.t_s = 1.0;
        s.check(&c, &v, &t);
        assert_eq!(s.first_violation, Some((1.0, 1)));
        assert!((s.worst_excursion_m - (0.5 + 0.95 - 1.17)).abs() < 1e-9);
        assert!(!s.in_lanes());
    }

    #[test]
    fn options_are_checked() {
        let v = VehicleParams::default();
        let e = Scenario::build(
            ScenarioName::Dlc,
            &v,
            ScenarioOptions {
                mu: Some(-1.0),
                ..Default::default()
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("--mu"), "{e}");
        let e = Scenario::build(ScenarioName::Profile, &v, ScenarioOptions::default()).unwrap_err();
        assert!(e.to_string().contains("--steer-profile"), "{e}");
        let s = Scenario::build(ScenarioName::StepSteer, &v, ScenarioOptions::default()).unwrap();
        assert_eq!((s.mu, s.duration_s), (0.9, 8.0));
        assert!((s.speed_mps - 80.0 / 3.6).abs() < 1e-12);
    }
}
