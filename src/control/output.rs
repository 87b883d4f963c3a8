//! The output stage: torque accumulation (Eq 9 on the command), motor limits, the torque sum.
//!
//! The low level returns a force change dF; the accumulated command is the previous command
//! plus Reff dF (accumulating on the command, not re-basing on the measured force, which
//! would leak through motor lag and wheel inertia). Two stages follow, each a least-squares
//! move into per-wheel boxes that keeps the sum at the driver's request (where the boxes can
//! reach it; otherwise as close as they allow):
//!
//! 1. the hard limits: each motor's torque limit and power limit |T omega| <= Pmax (zero for
//!    a faulted inverter), and the bounds of the wheel-slip limiter
//!    ([`OutputStage::limit_slip`]) on a wheel that spins or locks. The result is the new
//!    accumulated command (anti-windup: it never runs beyond what the motors and tires can
//!    do);
//! 2. the rate limit around the previous request, inside the motor limits (which win where
//!    the box would be empty; the slip bounds do not narrow this stage, so a cut wheel
//!    follows its accumulated command at the rate limit). The result is the request sent.
//!
//! Keeping the accumulator ahead of the rate limiter lets `reset` put it back on the driver's
//! even split while the request still moves there at the rate limit.

use crate::vehicle::VehicleParams;

/// Per-motor limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorLimits {
    /// [Nm] peak torque, either sign.
    pub max_torque_nm: f64,
    /// [W] peak power, drive and regeneration.
    pub max_power_w: f64,
    /// [Nm/s] largest change of a request per second.
    pub rate_nmps: f64,
}

impl MotorLimits {
    /// The vehicle's motor limits.
    pub fn new(p: &VehicleParams) -> Self {
        Self {
            max_torque_nm: p.motor_max_torque_nm,
            max_power_w: p.motor_max_power_w,
            rate_nmps: p.motor_torque_rate_nmps,
        }
    }

    /// [Nm] the torque magnitude allowed at wheel speed `omega` by the torque and power limits.
    pub fn torque_bound(&self, omega_radps: f64) -> f64 {
        let w = omega_radps.abs();
        if w * self.max_torque_nm > self.max_power_w {
            self.max_power_w / w
        } else {
            self.max_torque_nm
        }
    }
}

/// What the limits did in one cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LimitReport {
    /// A request was moved by a limit (beyond the equal shift that restores the sum).
    pub limited: bool,
    /// The limits made the driver's sum unreachable this cycle.
    pub sum_unmet: bool,
}

/// The torque accumulator and the limits.
#[derive(Clone, Debug)]
pub struct OutputStage {
    limits: MotorLimits,
    /// [Nm] the accumulated command per wheel, inside the hard limits.
    accumulator: [f64; 4],
    /// [Nm] the last request sent per wheel.
    command: [f64; 4],
    /// [Nm] the slip limiter's bounds for the next `apply` (infinite: none).
    slip_lo: [f64; 4],
    slip_hi: [f64; 4],
}

/// The wheel-slip limiter's settings (beyond the paper: in-wheel motors can spin a lightly
/// loaded wheel that the allocation over-asks when the friction it assumes is not there).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlipLimit {
    /// [-] longitudinal slip beyond which a wheel's torque is cut.
    pub slip: f64,
    /// [Nm] torque cut per unit of slip beyond `slip`, from the wheel's reported torque.
    pub gain_nm: f64,
}

/// The least-squares move of `target` into the boxes `[lo, hi]` whose sum is `sum`:
/// T_i = clamp(target_i + lambda, lo_i, hi_i) with the scalar lambda that meets the sum, found
/// exactly on the piecewise-linear sum(lambda). Returns the request and whether `sum` was
/// reachable.
pub fn project_sum(target: &[f64; 4], lo: &[f64; 4], hi: &[f64; 4], sum: f64) -> ([f64; 4], bool) {
    let at = |lam: f64| {
        let mut t = [0.0; 4];
        for i in 0..4 {
            t[i] = (target[i] + lam).clamp(lo[i], hi[i]);
        }
        t
    };
    let total = |t: &[f64; 4]| t.iter().sum::<f64>();
    if sum <= lo.iter().sum::<f64>() {
        return (*lo, (sum - lo.iter().sum::<f64>()).abs() < 1e-9);
    }
    if sum >= hi.iter().sum::<f64>() {
        return (*hi, (sum - hi.iter().sum::<f64>()).abs() < 1e-9);
    }
    let mut bp = [0.0; 8];
    for i in 0..4 {
        bp[2 * i] = lo[i] - target[i];
        bp[2 * i + 1] = hi[i] - target[i];
    }
    bp.sort_unstable_by(f64::total_cmp);
    // sum(lambda) is linear between consecutive breakpoints, sum(bp[0]) = sum(lo) < sum and
    // sum(bp[7]) = sum(hi) > sum: find the segment and interpolate.
    let mut s_prev = total(&at(bp[0]));
    for j in 1..8 {
        let s = total(&at(bp[j]));
        if s >= sum {
            let lam = if s > s_prev {
                bp[j - 1] + (sum - s_prev) / (s - s_prev) * (bp[j] - bp[j - 1])
            } else {
                bp[j]
            };
            return (at(lam), true);
        }
        s_prev = s;
    }
    (*hi, false)
}

impl OutputStage {
    /// An output stage whose accumulator starts at zero torque.
    pub fn new(limits: MotorLimits) -> Self {
        Self {
            limits,
            accumulator: [0.0; 4],
            command: [0.0; 4],
            slip_lo: [f64::NEG_INFINITY; 4],
            slip_hi: [f64::INFINITY; 4],
        }
    }

    /// Bounds for the next [`OutputStage::apply`] only, from each wheel's longitudinal slip
    /// `slip` [-] and reported torque `torque_nm` [Nm]: a wheel spinning under drive (slip
    /// above the limit) may be asked at most its reported torque less `gain` per unit of the
    /// excess, and never less than zero on that account; a wheel locking under braking, the
    /// mirror image. The sum stays the driver's where the other wheels can take it.
    pub fn limit_slip(&mut self, limit: &SlipLimit, slip: &[f64; 4], torque_nm: &[f64; 4]) {
        for i in 0..4 {
            self.slip_lo[i] = f64::NEG_INFINITY;
            self.slip_hi[i] = f64::INFINITY;
            let (s, t) = (slip[i], torque_nm[i]);
            if !(s.is_finite() && t.is_finite()) {
                continue;
            }
            if s > limit.slip {
                self.slip_hi[i] = (t - limit.gain_nm * (s - limit.slip)).max(0.0);
            } else if s < -limit.slip {
                self.slip_lo[i] = (t + limit.gain_nm * (-s - limit.slip)).min(0.0);
            }
        }
    }

    /// [Nm] the accumulated command per wheel (what the next Reff dF adds to).
    pub fn accumulator(&self) -> &[f64; 4] {
        &self.accumulator
    }

    /// [Nm] the last request sent per wheel.
    pub fn command(&self) -> &[f64; 4] {
        &self.command
    }

    /// Set the accumulator (e.g. to the driver's even split after a reset); the request
    /// follows at the rate limit.
    pub fn set_accumulator(&mut self, accumulator: [f64; 4]) {
        self.accumulator = accumulator;
    }

    /// Set both the accumulator and the last request (the first cycle, when there is no
    /// previous request to limit the rate from).
    pub fn set_command(&mut self, command: [f64; 4]) {
        self.accumulator = command;
        self.command = command;
    }

    /// The limited request for this cycle and its report.
    ///
    /// `target` [Nm] is the accumulated request (previous request + Reff dF, or the even
    /// split), `driver_nm` the driver's total, `omega` [rad/s] the wheel speeds (power limit),
    /// `fault` the inverters that must get zero torque, `dt` [s] the cycle time (rate limit).
    /// Every argument must be finite; the result is then finite.
    pub fn apply(
        &mut self,
        target: &[f64; 4],
        driver_nm: f64,
        omega: &[f64; 4],
        fault: &[bool; 4],
        dt: f64,
    ) -> ([f64; 4], LimitReport) {
        let step = self.limits.rate_nmps * dt;
        let mut hard_lo = [0.0; 4];
        let mut hard_hi = [0.0; 4];
        let mut lo = [0.0; 4];
        let mut hi = [0.0; 4];
        for i in 0..4 {
            let bound = if fault[i] {
                0.0
            } else {
                self.limits.torque_bound(omega[i])
            };
            // The slip bounds shape the accumulated command only: the request follows it
            // at the rate limit, which a motor must not exceed.
            hard_lo[i] = (-bound).max(self.slip_lo[i].min(bound));
            hard_hi[i] = bound.min(self.slip_hi[i].max(-bound));
            let prev = self.command[i];
            lo[i] = (-bound).max((prev - step).min(bound));
            hi[i] = bound.min((prev + step).max(-bound));
        }
        let (acc, _) = project_sum(target, &hard_lo, &hard_hi, driver_nm);
        let (t, reachable) = project_sum(&acc, &lo, &hi, driver_nm);
        // Limited: the result is not target shifted equally.
        let shift = (driver_nm - target.iter().sum::<f64>()) / 4.0;
        let limited = (0..4).any(|i| (t[i] - (target[i] + shift)).abs() > 1e-6);
        self.accumulator = acc;
        self.command = t;
        self.slip_lo = [f64::NEG_INFINITY; 4];
        self.slip_hi = [f64::INFINITY; 4];
        (
            t,
            LimitReport {
                limited,
                sum_unmet: !reachable,
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stage() -> OutputStage {
        OutputStage::new(MotorLimits::new(&VehicleParams::default()))
    }

    #[test]
    fn power_limit_by_hand() {
        let l = MotorLimits::new(&VehicleParams::default());
        // 75 kW at 100 rad/s -> 750 Nm; at 50 rad/s the 1000 Nm torque limit holds.
        assert!((l.torque_bound(100.0) - 750.0).abs() < 1e-12);
        assert_eq!(l.torque_bound(-50.0), 1000.0);
    }

    #[test]
    fn free_projection_is_an_equal_shift() {
        let (t, ok) = project_sum(
            &[100.0, -100.0, 50.0, 0.0],
            &[-1000.0; 4],
            &[1000.0; 4],
            450.0,
        );
        // sum 50 -> 450: +100 each.
        assert!(ok);
        let expect = [200.0, 0.0, 150.0, 100.0];
        for i in 0..4 {
            assert!((t[i] - expect[i]).abs() < 1e-9, "{t:?}");
        }
    }

    #[test]
    fn projection_redistributes_around_a_saturated_wheel() {
        // FL wants 950 + shift but its box ends at 1000: the others take the rest.
        let (t, ok) = project_sum(&[950.0, 0.0, 0.0, 0.0], &[-1000.0; 4], &[1000.0; 4], 1350.0);
        assert!(ok);
        assert_eq!(t[0], 1000.0);
        for x in &t[1..] {
            assert!((x - 350.0 / 3.0).abs() < 1e-9, "{t:?}");
        }
        assert!((t.iter().sum::<f64>() - 1350.0).abs() < 1e-9);
    }

    #[test]
    fn unreachable_sum_saturates_every_wheel() {
        let (t, ok) = project_sum(&[0.0; 4], &[-1000.0; 4], &[1000.0; 4], 5000.0);
        assert!(!ok);
        assert_eq!(t, [1000.0; 4]);
    }

    #[test]
    fn rate_limit_and_fault() {
        let mut s = stage();
        // 20 kNm/s over 5 ms: 100 Nm per cycle from zero.
        let (t, r) = s.apply(&[1000.0; 4], 4000.0, &[0.0; 4], &[false; 4], 0.005);
        assert_eq!(t, [100.0; 4]);
        assert!(r.sum_unmet && r.limited);
        // A faulted motor gets zero at once, whatever the rate limit.
        let (t, _) = s.apply(
            &[100.0; 4],
            400.0,
            &[0.0; 4],
            &[true, false, false, false],
            0.005,
        );
        assert_eq!(t[0], 0.0);
        assert!((t[1..].iter().sum::<f64>() - 400.0).abs() < 1e-9, "{t:?}");
    }

    #[test]
    fn hard_limit_beats_the_rate_limit() {
        let mut s = stage();
        s.set_command([1000.0; 4]);
        // At 150 rad/s the power limit is 500 Nm: drop there at once.
        let (t, _) = s.apply(&[1000.0; 4], 4000.0, &[150.0; 4], &[false; 4], 0.005);
        for x in t {
            assert!((x - 500.0).abs() < 1e-9);
        }
    }

    #[test]
    fn a_spinning_wheel_gives_its_torque_to_the_others_at_the_rate_limit() {
        let mut s = stage();
        s.set_command([300.0; 4]);
        let limit = SlipLimit {
            slip: 0.2,
            gain_nm: 5000.0,
        };
        // RL spins at 0.3 slip while it reports 300 Nm: at most 300 - 5000 * 0.1 = -200,
        // so no more than zero (the limiter only takes drive torque away).
        s.limit_slip(&limit, &[0.0, 0.05, 0.3, -0.1], &[300.0; 4]);
        let (t, _) = s.apply(&[300.0; 4], 1200.0, &[50.0; 4], &[false; 4], 0.005);
        // The accumulated command moves at once; the request follows at 100 Nm per cycle.
        assert_eq!(s.accumulator()[2], 0.0);
        assert!((t[2] - 200.0).abs() < 1e-9, "{t:?}");
        assert!((t.iter().sum::<f64>() - 1200.0).abs() < 1e-9, "{t:?}");
        // The bounds last one cycle: without a new call the wheel is free again.
        let (t, _) = s.apply(&[300.0; 4], 1200.0, &[50.0; 4], &[false; 4], 0.005);
        assert!((t[2] - 300.0).abs() < 1e-9, "{t:?}");
        // A locking wheel under braking is held from below the same way.
        s.set_command([-300.0; 4]);
        s.limit_slip(&limit, &[-0.3, 0.0, 0.0, 0.0], &[-300.0; 4]);
        s.apply(&[-300.0; 4], -1200.0, &[50.0; 4], &[false; 4], 0.005);
        assert_eq!(s.accumulator()[0], 0.0);
    }
}
