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
//!    the box would be empty). While the driver asks for drive, a spinning wheel's request
//!    comes down to its slip bound at the rate limit, and while the driver brakes, a locking
//!    wheel's the same way; otherwise (coasting: the yaw moment's torques either way) the
//!    slip bounds do not narrow this stage and a cut wheel follows its accumulated command
//!    at the rate limit. The result is the request sent.
//!
//! **Traction** (beyond the paper). Where the boxes cannot reach the driver's sum (a
//! split-friction launch: the low side's wheels held at what they carry, the high side's at
//! the motors' limit), the yaw-controlled modes keep the left-right split the target asks
//! for and let the sum fall short, instead of sending every wheel to the end of its box,
//! which turned the car towards the high side as much as the passive car
//! ([`project_sum_keeping_split`]). While the sum is out of reach, a wheel that begins to
//! slip is also held below what it had then (`slip_onset_share` of it), the hold rising at
//! `slip_release_nmps`: without that memory the request went back to the motors' limit as
//! soon as the slip had gone, and the four torques swung between zero and 1000 Nm at 5-10 Hz.
//! The passive car (`Mode::Off`) keeps the even split's saturation.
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

/// [-] the traction hold rises at the full `release_nmps` up to this share of the torque at
/// which its wheel last broke away, at [`PROBE_SHARE`] of it from there to [`KNEE_END_SHARE`]
/// of that torque, and at the full rate again beyond (the wheel has gripped past where it
/// broke away: the road gives more now). On a split-friction launch the low side's wheels
/// broke away at the same torque every 0.5 s, the hold rising straight back past it.
const KNEE_SHARE: f64 = 0.95;
/// See [`KNEE_SHARE`]: from 560 Nm, 1.3 s of probing; from 900 Nm, 2.1 s.
const KNEE_END_SHARE: f64 = 1.02;
/// [-] the share of `release_nmps` at which the hold rises through the knee.
const PROBE_SHARE: f64 = 0.1;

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
    /// [Nm] the traction hold per wheel, below (above, braking) which a wheel that slipped
    /// is kept while the driver's sum is out of reach (infinite: none).
    hold_lo: [f64; 4],
    hold_hi: [f64; 4],
    /// [Nm] the torque each wheel had when it last began to slip (under braking negative;
    /// infinite: none since the hold was gone): where the hold slows down.
    onset_lo: [f64; 4],
    onset_hi: [f64; 4],
    /// Each wheel's slip was past the limit in the last call of `limit_slip`.
    slipped: [bool; 4],
    /// The last request could not reach the driver's sum.
    sum_unmet: bool,
    /// Keep the target's left-right split where the sum is out of reach (the yaw modes).
    keep_split: bool,
}

/// The wheel-slip limiter's settings (beyond the paper: in-wheel motors can spin a lightly
/// loaded wheel that the allocation over-asks when the friction it assumes is not there).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlipLimit {
    /// [-] longitudinal slip beyond which a wheel's torque is cut.
    pub slip: f64,
    /// [Nm] torque cut per unit of slip beyond `slip`, from the wheel's reported torque.
    pub gain_nm: f64,
    /// [-] while the driver's sum is out of reach: the share of its reported torque a wheel
    /// is held below when it begins to slip.
    pub onset_share: f64,
    /// [Nm/s] how fast that hold rises while the wheel does not slip.
    pub release_nmps: f64,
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

/// [`project_sum`] where the boxes reach `sum`; where they do not, the sum nearest to it
/// with the target's left-right split (FL + RL - FR - RR, clamped to what the boxes allow),
/// each side then moved into its boxes onto its share. Returns the request and whether `sum`
/// was reachable.
pub fn project_sum_keeping_split(
    target: &[f64; 4],
    lo: &[f64; 4],
    hi: &[f64; 4],
    sum: f64,
) -> ([f64; 4], bool) {
    let (sum_lo, sum_hi) = (lo.iter().sum::<f64>(), hi.iter().sum::<f64>());
    if (sum_lo..=sum_hi).contains(&sum) {
        return project_sum(target, lo, hi, sum);
    }
    let (l_lo, l_hi) = (lo[0] + lo[2], hi[0] + hi[2]);
    let (r_lo, r_hi) = (lo[1] + lo[3], hi[1] + hi[3]);
    let d = (target[0] + target[2] - target[1] - target[3]).clamp(l_lo - r_hi, l_hi - r_lo);
    // The side sums with L - R = d, as far towards `sum` as the boxes allow.
    let left = if sum > sum_hi {
        l_hi.min(r_hi + d)
    } else {
        l_lo.max(r_lo + d)
    };
    let side = |a: usize, b: usize, s: f64| {
        let (p, _) = project_sum(
            &[target[a], target[b], 0.0, 0.0],
            &[lo[a], lo[b], 0.0, 0.0],
            &[hi[a], hi[b], 0.0, 0.0],
            s,
        );
        (p[0], p[1])
    };
    let (fl, rl) = side(0, 2, left);
    let (fr, rr) = side(1, 3, left - d);
    ([fl, fr, rl, rr], false)
}

impl OutputStage {
    /// An output stage whose accumulator starts at zero torque; `keep_split` for the yaw
    /// modes ([`project_sum_keeping_split`]), not for the passive car.
    pub fn new(limits: MotorLimits, keep_split: bool) -> Self {
        Self {
            limits,
            accumulator: [0.0; 4],
            command: [0.0; 4],
            slip_lo: [f64::NEG_INFINITY; 4],
            slip_hi: [f64::INFINITY; 4],
            hold_lo: [f64::NEG_INFINITY; 4],
            hold_hi: [f64::INFINITY; 4],
            onset_lo: [f64::NEG_INFINITY; 4],
            onset_hi: [f64::INFINITY; 4],
            slipped: [false; 4],
            sum_unmet: false,
            keep_split,
        }
    }

    /// Bounds for the next [`OutputStage::apply`] only, from each wheel's longitudinal slip
    /// `slip` [-] and reported torque `torque_nm` [Nm]: a wheel spinning under drive (slip
    /// above the limit) may be asked at most its reported torque less `gain` per unit of the
    /// excess, and never less than zero on that account; a wheel locking under braking, the
    /// mirror image. The sum stays the driver's where the other wheels can take it. While
    /// the last request could not reach it, the traction hold applies too (set when a wheel
    /// begins to slip, rising at `release_nmps` over the cycle `dt` [s] while it does not).
    pub fn limit_slip(
        &mut self,
        limit: &SlipLimit,
        slip: &[f64; 4],
        torque_nm: &[f64; 4],
        dt: f64,
    ) {
        let release = limit.release_nmps * dt;
        let max = self.limits.max_torque_nm;
        for i in 0..4 {
            self.slip_lo[i] = f64::NEG_INFINITY;
            self.slip_hi[i] = f64::INFINITY;
            let (s, t) = (slip[i], torque_nm[i]);
            if !(s.is_finite() && t.is_finite()) {
                continue;
            }
            let onset = !self.slipped[i];
            self.slipped[i] = s.abs() > limit.slip;
            if s > limit.slip {
                if onset {
                    self.onset_hi[i] = t.max(0.0);
                    self.hold_hi[i] = self.hold_hi[i].min(limit.onset_share * t.max(0.0));
                }
                self.slip_hi[i] = (t - limit.gain_nm * (s - limit.slip)).max(0.0);
            } else if s < -limit.slip {
                if onset {
                    self.onset_lo[i] = t.min(0.0);
                    self.hold_lo[i] = self.hold_lo[i].max(limit.onset_share * t.min(0.0));
                }
                self.slip_lo[i] = (t + limit.gain_nm * (-s - limit.slip)).min(0.0);
            } else {
                // No slip: the hold rises, at the full rate up to just below the torque at
                // which the wheel last broke away, slowly through it (the road may give more
                // as the load or the surface changes) and at the full rate again once past;
                // past the motor's limit it is gone.
                let rise = |hold: f64, onset: f64| {
                    if (KNEE_SHARE * onset..KNEE_END_SHARE * onset).contains(&hold) {
                        PROBE_SHARE * release
                    } else {
                        release
                    }
                };
                self.hold_hi[i] += rise(self.hold_hi[i], self.onset_hi[i]);
                self.hold_lo[i] -= rise(-self.hold_lo[i], -self.onset_lo[i]);
                if self.hold_hi[i] > max {
                    self.hold_hi[i] = f64::INFINITY;
                    self.onset_hi[i] = f64::INFINITY;
                }
                if self.hold_lo[i] < -max {
                    self.hold_lo[i] = f64::NEG_INFINITY;
                    self.onset_lo[i] = f64::NEG_INFINITY;
                }
            }
            if self.sum_unmet {
                self.slip_hi[i] = self.slip_hi[i].min(self.hold_hi[i]);
                self.slip_lo[i] = self.slip_lo[i].max(self.hold_lo[i]);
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
            // Under drive a spinning wheel's request comes down to its slip bound at the
            // rate limit (meeting the sum would push it back up when the others are at
            // their limit); under braking a locking wheel's, the same.
            if driver_nm > 0.0 {
                hi[i] = hi[i].min(self.slip_hi[i].max(lo[i]));
            } else if driver_nm < 0.0 {
                lo[i] = lo[i].max(self.slip_lo[i].min(hi[i]));
            }
        }
        let project = if self.keep_split {
            project_sum_keeping_split
        } else {
            project_sum
        };
        let (acc, _) = project(target, &hard_lo, &hard_hi, driver_nm);
        let (t, reachable) = project(&acc, &lo, &hi, driver_nm);
        self.sum_unmet = !reachable;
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
mod tests;
