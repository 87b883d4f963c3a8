//! The road under the wheels and what the friction estimator on the bus says about it.
//!
//! * [`Surface`]: the friction under each wheel, uniform, split left/right (split-mu tests),
//!   or changing where the car has travelled a given distance (a friction drop: each wheel
//!   meets the new surface as it reaches the line, the rear wheels a wheelbase later).
//! * [`FrictionReport`] and [`FrictionEcu`]: the value `ROAD_FRICTION` carries. A real
//!   friction estimate is another ECU's guess: it may be right, late, fixed at a wrong value
//!   or missing, and the controller must survive each (docs/stability.md).
//!
//! Pure and allocation-free; time and distance come in as arguments.

/// The friction under the four wheels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Surface {
    /// One friction coefficient everywhere.
    Uniform(f64),
    /// The left wheels (FL, RL) on `left`, the right wheels (FR, RR) on `right`.
    Split {
        /// [-] friction under the left wheels.
        left: f64,
        /// [-] friction under the right wheels.
        right: f64,
    },
    /// `before` up to a line the car's C.G. reaches after travelling `at_m`, `after` beyond it;
    /// each wheel changes surface when it crosses the line.
    Change {
        /// [-] friction before the line.
        before: f64,
        /// [-] friction beyond the line.
        after: f64,
        /// [m] distance travelled by the C.G. when it reaches the line.
        at_m: f64,
    },
}

impl Surface {
    /// [-] the friction under each wheel (FL, FR, RL, RR) once the C.G. has travelled
    /// `travelled_m`, with the wheels `wheel_x_m` ahead of the C.G. (negative: behind).
    pub fn wheel_mu(&self, travelled_m: f64, wheel_x_m: &[f64; 4]) -> [f64; 4] {
        match *self {
            Surface::Uniform(mu) => [mu; 4],
            Surface::Split { left, right } => [left, right, left, right],
            Surface::Change {
                before,
                after,
                at_m,
            } => wheel_x_m.map(|x| {
                if travelled_m + x >= at_m {
                    after
                } else {
                    before
                }
            }),
        }
    }

    /// [-] the friction the run starts on (the mean of the four wheels at the start).
    pub fn start_mu(&self) -> f64 {
        match *self {
            Surface::Uniform(mu) => mu,
            Surface::Split { left, right } => 0.5 * (left + right),
            Surface::Change { before, .. } => before,
        }
    }
}

/// What the friction estimator reports on `ROAD_FRICTION`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum FrictionReport {
    /// The mean friction under the four wheels, at once.
    #[default]
    Truth,
    /// The true value, but each change reported only this many seconds later (an estimator
    /// needs excitation to notice a new surface).
    Late(f64),
    /// Always this value, whatever the road.
    Fixed(f64),
    /// Nothing valid: `FRICTION_VALID` is 0.
    Missing,
}

/// The friction estimator ECU: turns the truth into what [`FrictionReport`] says is sent.
#[derive(Clone, Copy, Debug)]
pub struct FrictionEcu {
    report: FrictionReport,
    /// [-] the value being reported.
    reported: f64,
    /// A true value not reported yet and the time it appeared.
    pending: Option<(f64, f64)>,
}

impl FrictionEcu {
    /// An estimator reporting `report`, starting on a road of `mu`.
    pub fn new(report: FrictionReport, mu: f64) -> Self {
        Self {
            report,
            reported: mu,
            pending: None,
        }
    }

    /// What is sent at `t_s` when the road's mean friction is `true_mu`: `None` when nothing
    /// valid is.
    pub fn update(&mut self, t_s: f64, true_mu: f64) -> Option<f64> {
        match self.report {
            FrictionReport::Truth => Some(true_mu),
            FrictionReport::Fixed(v) => Some(v),
            FrictionReport::Missing => None,
            FrictionReport::Late(delay_s) => {
                match self.pending {
                    Some((v, since)) if v == true_mu => {
                        if t_s - since >= delay_s {
                            self.reported = v;
                            self.pending = None;
                        }
                    }
                    _ if true_mu == self.reported => self.pending = None,
                    _ => self.pending = Some((true_mu, t_s)),
                }
                Some(self.reported)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_wheel_meets_the_new_surface_as_it_crosses_the_line() {
        let s = Surface::Change {
            before: 1.0,
            after: 0.3,
            at_m: 100.0,
        };
        let x = [1.35, 1.35, -1.505, -1.505];
        assert_eq!(s.wheel_mu(98.0, &x), [1.0; 4]);
        assert_eq!(s.wheel_mu(99.0, &x), [0.3, 0.3, 1.0, 1.0]);
        assert_eq!(s.wheel_mu(101.6, &x), [0.3; 4]);
        let split = Surface::Split {
            left: 1.0,
            right: 0.2,
        };
        assert_eq!(split.wheel_mu(0.0, &x), [1.0, 0.2, 1.0, 0.2]);
        assert!((split.start_mu() - 0.6).abs() < 1e-12);
    }

    #[test]
    fn a_late_estimator_reports_a_change_after_its_delay() {
        let mut e = FrictionEcu::new(FrictionReport::Late(0.5), 1.0);
        assert_eq!(e.update(0.0, 1.0), Some(1.0));
        assert_eq!(e.update(1.0, 0.3), Some(1.0));
        assert_eq!(e.update(1.4, 0.3), Some(1.0));
        assert_eq!(e.update(1.5, 0.3), Some(0.3));
        assert_eq!(e.update(2.0, 0.3), Some(0.3));
        let mut f = FrictionEcu::new(FrictionReport::Fixed(0.9), 0.5);
        assert_eq!(f.update(0.0, 0.5), Some(0.9));
        let mut m = FrictionEcu::new(FrictionReport::Missing, 0.5);
        assert_eq!(m.update(0.0, 0.5), None);
    }
}
