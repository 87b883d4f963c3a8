//! The output guard: the last word on every torque request, independent of the controller.
//!
//! Whatever the controller (or a bug upstream) proposes, the guard sends only values that are
//! finite, within each motor's torque limit, and within the rate limit of the value sent the
//! cycle before; it also bounds |sum - driver request| and the left/right difference, which
//! grows with speed (torque vectoring near standstill only turns the car on the spot).
//! Steps, in order, each counted as a violation when it changes the proposal:
//!
//! 1. non-finite proposal -> the even split of the sum target;
//! 2. sum: shift all four equally onto the sum target (the driver request clamped to what
//!    four motors can give) when they are more than `sum_tolerance_nm` off. While the guard
//!    finds the wheels slipping ([`SafetyParams::wheels_slip`], from the wheel speeds
//!    alone), and for `slip_hold_s` after, the sum may lie anywhere between zero and the
//!    target (shifted onto the nearer end when it is outside): a wheel that spins under
//!    drive, or locks under braking, puts no more on the road however much it is given, so
//!    what the controller's slip limiter takes back is let through. The guard never lets
//!    more than the driver's request, or the opposite sign, through;
//! 3. left/right: move torque from the stronger side to the weaker until |L - R| is within
//!    `lr_diff_limit_nm(speed)` (the sum is kept);
//! 4. per-motor clamp to `max_torque_nm`;
//! 5. rate: step from the last sent value toward the result, all wheels by the same fraction,
//!    so that no wheel moves more than `max_torque_rate_nmps * dt`. A fraction of a step
//!    between two values that both satisfy 3 and 4 satisfies them too.
//!
//! Guarantees (tested with arbitrary proposals): finite, |T| <= max, |dT| <= rate * dt always;
//! |L - R| within the larger of this and the last cycle's limit; the sum within tolerance
//! (of its interval, while the wheels slip) whenever the rate limit did not bind (a driver
//! step faster than the motors' rate is followed at the rate limit) and no motor saturates.
//!
//! [`TxWhitelist`] holds the (ID, length) pairs we may send; anything else is not sent.

use super::state::State;
use super::SafetyParams;
use crate::can::status;
use crate::can::Bus;

/// The guard's two derived limits, on the `[safety]` section itself.
impl SafetyParams {
    /// [Nm] allowed |(FL + RL) - (FR + RR)| at vehicle speed `speed_mps` [m/s]; a non-finite
    /// speed gets the standstill limit.
    pub fn lr_diff_limit_nm(&self, speed_mps: f64) -> f64 {
        let v = if speed_mps.is_finite() {
            speed_mps.abs()
        } else {
            0.0
        };
        (self.lr_diff_min_nm + self.lr_diff_per_mps * v).min(self.lr_diff_max_nm)
    }

    /// [Nm] the sum the four requests should have for a driver request `driver_nm`.
    pub fn sum_target_nm(&self, driver_nm: f64) -> f64 {
        if driver_nm.is_finite() {
            driver_nm.clamp(-4.0 * self.max_torque_nm, 4.0 * self.max_torque_nm)
        } else {
            0.0
        }
    }
}

/// Violation bits of one guard step (and counter indices of [`GuardCounters`]).
pub mod violation {
    /// A non-finite proposal was replaced.
    pub const NONFINITE: u32 = 1 << 0;
    /// The sum was moved onto the target.
    pub const SUM: u32 = 1 << 1;
    /// The left/right difference was reduced.
    pub const LR_DIFF: u32 = 1 << 2;
    /// A motor's torque was clamped.
    pub const TORQUE: u32 = 1 << 3;
    /// The rate limit bound.
    pub const RATE: u32 = 1 << 4;
}

/// Violations counted since start, per kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GuardCounters {
    /// Cycles with a non-finite proposal.
    pub nonfinite: u64,
    /// Cycles with the sum corrected.
    pub sum: u64,
    /// Cycles with the left/right difference reduced.
    pub lr_diff: u64,
    /// Cycles with a motor clamped.
    pub torque: u64,
    /// Cycles with the rate limit binding.
    pub rate: u64,
}

/// What one guard step did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GuardReport {
    /// [Nm] the torque requests to send, FL, FR, RL, RR.
    pub torque_nm: [f64; 4],
    /// `violation::*` bits.
    pub violations: u32,
    /// The wheels (bit 0 FL .. bit 3 RR) whose request differs from the proposal: the guard
    /// limited them.
    pub limited: u8,
}

impl GuardReport {
    /// The `TVGW_STATUS.FAULTS` bits of this step in `state`: `FAULT_GUARD` for any
    /// intervention but the rate limit, and for the rate limit too while ACTIVE (outside
    /// ACTIVE the rate limit is how a fade or a ramp to zero is meant to look);
    /// `FAULT_CONTROLLER` for a non-finite proposal.
    pub fn fault_bits(&self, state: State) -> u32 {
        let v = self.violations;
        let mut bits = 0;
        if v & !violation::RATE != 0 || (v != 0 && state == State::Active) {
            bits |= status::FAULT_GUARD;
        }
        if v & violation::NONFINITE != 0 {
            bits |= status::FAULT_CONTROLLER;
        }
        bits
    }
}

/// The guard: limits and the last torque sent.
#[derive(Clone, Debug, PartialEq)]
pub struct Guard {
    lim: SafetyParams,
    last: [f64; 4],
    /// [s] since the wheels last slipped ([`SafetyParams::wheels_slip`]).
    since_slip_s: f64,
    counters: GuardCounters,
}

/// [s] the largest dt the rate limit grants in one cycle (a stalled clock must not open it).
pub const MAX_RATE_DT_S: f64 = 0.02;
/// [Nm] changes smaller than this are rounding, not violations.
const EPS_NM: f64 = 1e-6;

fn left_minus_right(t: &[f64; 4]) -> f64 {
    (t[0] + t[2]) - (t[1] + t[3])
}

impl Guard {
    /// A guard with the limits of `lim` whose last sent value is zero (motors start at rest).
    pub fn new(lim: &SafetyParams) -> Self {
        Self {
            lim: lim.clone(),
            last: [0.0; 4],
            since_slip_s: f64::INFINITY,
            counters: GuardCounters::default(),
        }
    }

    /// The limits.
    pub fn limits(&self) -> &SafetyParams {
        &self.lim
    }

    /// [Nm] the last torque sent.
    pub fn last(&self) -> [f64; 4] {
        self.last
    }

    /// Violations counted so far.
    pub fn counters(&self) -> &GuardCounters {
        &self.counters
    }

    /// Guard one proposal. `sum_target_nm` [Nm] is what the four should add up to (the
    /// driver request, or zero in FAULT), `speed_mps` [m/s] the vehicle speed (0 when unknown:
    /// the tightest left/right limit), `dt_s` [s] the time since the last call.
    pub fn apply(
        &mut self,
        proposed: [f64; 4],
        sum_target_nm: f64,
        speed_mps: f64,
        dt_s: f64,
    ) -> GuardReport {
        self.apply_slipping(proposed, sum_target_nm, speed_mps, dt_s, false)
    }

    /// [`Guard::apply`], told whether the wheels slip ([`SafetyParams::wheels_slip`] on
    /// trusted wheel speeds): while they do, and for `slip_hold_s` after, the sum may lie
    /// between zero and the target.
    pub fn apply_slipping(
        &mut self,
        proposed: [f64; 4],
        sum_target_nm: f64,
        speed_mps: f64,
        dt_s: f64,
        slipping: bool,
    ) -> GuardReport {
        // The wheels slipped within `slip_hold_s`: the controller ramps its drive back up
        // itself, instead of the guard putting the driver's sum back at once.
        self.since_slip_s = if slipping {
            0.0
        } else {
            self.since_slip_s + dt_s.max(0.0)
        };
        let lim = &self.lim;
        let target = lim.sum_target_nm(sum_target_nm);
        let mut v = 0;
        let mut t = proposed;

        if !t.iter().all(|x| x.is_finite()) {
            t = [target / 4.0; 4];
            v |= violation::NONFINITE;
        }

        let sum: f64 = t.iter().sum();
        let aim = if self.since_slip_s <= lim.slip_hold_s {
            sum.clamp(target.min(0.0), target.max(0.0))
        } else {
            target
        };
        if (sum - aim).abs() > lim.sum_tolerance_nm {
            let shift = (aim - sum) / 4.0;
            t.iter_mut().for_each(|x| *x += shift);
            v |= violation::SUM;
        }

        let lr_limit = lim.lr_diff_limit_nm(speed_mps);
        let d = left_minus_right(&t);
        if d.abs() > lr_limit {
            let excess = (d - lr_limit.copysign(d)) / 4.0;
            t[0] -= excess;
            t[2] -= excess;
            t[1] += excess;
            t[3] += excess;
            v |= violation::LR_DIFF;
        }

        for x in t.iter_mut() {
            // Past the limit by EPS_NM at most is the corrections' rounding, not a violation
            // (an exact bound: `torque_limit_boundary_sweep` tests it to the last bit).
            if x.abs() > lim.max_torque_nm + EPS_NM {
                v |= violation::TORQUE;
            }
            *x = x.clamp(-lim.max_torque_nm, lim.max_torque_nm);
        }

        if self.rate_limit(&mut t, dt_s) {
            v |= violation::RATE;
        }
        // Rounding must never push a value past a hard limit.
        for x in t.iter_mut() {
            *x = x.clamp(-lim.max_torque_nm, lim.max_torque_nm);
        }

        self.count(v);
        self.last = t;
        GuardReport {
            torque_nm: t,
            violations: v,
            limited: limited_wheels(&proposed, &t),
        }
    }

    /// Scale the step from the last request down to the rate limit over `dt_s` (clamped to
    /// `[0, MAX_RATE_DT_S]`, 0 when not finite); whether it had to.
    fn rate_limit(&self, t: &mut [f64; 4], dt_s: f64) -> bool {
        let dt = if dt_s.is_finite() {
            dt_s.clamp(0.0, MAX_RATE_DT_S)
        } else {
            0.0
        };
        let max_step = self.lim.max_torque_rate_nmps * dt;
        let largest = t
            .iter()
            .zip(self.last.iter())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        if largest <= max_step + EPS_NM {
            return false;
        }
        // largest > max_step + EPS_NM > 0 here.
        let s = max_step / largest;
        for (x, last) in t.iter_mut().zip(self.last.iter()) {
            *x = last + s * (*x - last);
        }
        true
    }

    fn count(&mut self, v: u32) {
        let c = &mut self.counters;
        let bump = |n: &mut u64, bit: u32| {
            if v & bit != 0 {
                *n += 1;
            }
        };
        bump(&mut c.nonfinite, violation::NONFINITE);
        bump(&mut c.sum, violation::SUM);
        bump(&mut c.lr_diff, violation::LR_DIFF);
        bump(&mut c.torque, violation::TORQUE);
        bump(&mut c.rate, violation::RATE);
    }
}

/// The frames we may send: (bus, raw ID, extended, length). Fixed capacity, no allocation.
/// Per bus: an identifier we send on one bus is another message on another bus.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TxWhitelist {
    entries: [(Bus, u32, bool, usize); TxWhitelist::CAPACITY],
    len: usize,
}

impl TxWhitelist {
    /// Largest number of entries.
    pub const CAPACITY: usize = 16;

    /// Add an entry; `false` when full.
    pub fn allow(&mut self, bus: Bus, id: u32, extended: bool, len: usize) -> bool {
        if self.len == Self::CAPACITY {
            return false;
        }
        self.entries[self.len] = (bus, id, extended, len);
        self.len += 1;
        true
    }

    /// Whether a frame with this ID and length may be sent on `bus`.
    pub fn allows(&self, bus: Bus, id: u32, extended: bool, len: usize) -> bool {
        self.entries[..self.len].contains(&(bus, id, extended, len))
    }

    /// Whether `id` on `bus` is one of ours (any length): seeing it from another node is a
    /// conflict.
    pub fn is_ours(&self, bus: Bus, id: u32, extended: bool) -> bool {
        self.entries[..self.len]
            .iter()
            .any(|&(b, i, e, _)| b == bus && i == id && e == extended)
    }

    /// The entries.
    pub fn entries(&self) -> &[(Bus, u32, bool, usize)] {
        &self.entries[..self.len]
    }
}

/// The wheels (bit 0 FL .. bit 3 RR) whose request differs from the proposal by more than
/// `EPS_NM`, or whose proposal was NaN.
fn limited_wheels(proposed: &[f64; 4], sent: &[f64; 4]) -> u8 {
    (0..4)
        .filter(|&k| proposed[k].is_nan() || (sent[k] - proposed[k]).abs() > EPS_NM)
        .fold(0, |m, k| m | 1 << k)
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.005;

    fn lim() -> SafetyParams {
        SafetyParams::default()
    }

    /// A guard that has settled on `t` (many cycles of the same proposal).
    fn settled(t: [f64; 4], sum: f64, speed: f64) -> Guard {
        let mut g = Guard::new(&lim());
        for _ in 0..400 {
            g.apply(t, sum, speed, DT);
        }
        g
    }

    #[test]
    fn keeps_the_limits_it_was_given() {
        let p = SafetyParams {
            max_torque_nm: 321.0,
            ..lim()
        };
        assert_eq!(Guard::new(&p).limits(), &p);
    }

    #[test]
    fn nominal_proposal_passes_unchanged() {
        let t = [300.0, 100.0, 300.0, 100.0];
        let g = settled(t, 800.0, 20.0);
        let mut g2 = g.clone();
        let r = g2.apply(t, 800.0, 20.0, DT);
        assert_eq!(r.violations, 0);
        assert_eq!(r.torque_nm, t);
    }

    /// `limited` (the frames the safety report counts as limited) names exactly the wheels
    /// whose request differs from the proposal: by more than `EPS_NM` (less is rounding), or
    /// from a NaN proposal.
    #[test]
    fn limited_names_exactly_the_wheels_the_guard_changed() {
        let t = [300.0, 100.0, 300.0, 100.0];
        let g = settled(t, 800.0, 20.0);
        assert_eq!(g.clone().apply(t, 800.0, 20.0, DT).limited, 0);
        let mut nan = t;
        nan[2] = f64::NAN;
        let r = g.clone().apply(nan, 800.0, 20.0, DT);
        assert_eq!(r.torque_nm, [200.0; 4], "the even split of the target");
        assert_eq!(r.limited, 0b1111, "the NaN wheel included");
        for k in 0..4 {
            for (d, want) in [
                (EPS_NM, 0),
                (EPS_NM.next_up(), 1 << k),
                (-EPS_NM.next_up(), 1 << k),
            ] {
                let mut sent = [0.0; 4];
                sent[k] = d;
                assert_eq!(limited_wheels(&[0.0; 4], &sent), want, "wheel {k} by {d}");
            }
        }
    }

    #[test]
    fn torque_limit_boundary_sweep() {
        let l = lim();
        for wheel in 0..4 {
            for sign in [1.0, -1.0] {
                let at = l.max_torque_nm + EPS_NM;
                let cases = [
                    (l.max_torque_nm, true),
                    (at, true),
                    (at.next_up(), false),
                    (l.max_torque_nm * (1.0 + 1e-3), false),
                ];
                for (x, ok) in cases {
                    let mut t = [0.0; 4];
                    t[wheel] = sign * x;
                    // Balance left/right and sum so only the torque limit can bind.
                    let partner = match wheel {
                        0 => 2,
                        1 => 3,
                        2 => 0,
                        _ => 1,
                    };
                    t[partner] = -t[wheel];
                    let mut g = Guard::new(&SafetyParams {
                        max_torque_rate_nmps: 1e9,
                        ..l.clone()
                    });
                    let r = g.apply(t, 0.0, 50.0, DT);
                    assert_eq!(r.violations & violation::TORQUE == 0, ok, "w{wheel} {x}");
                    assert!(r.torque_nm.iter().all(|x| x.abs() <= l.max_torque_nm));
                }
            }
        }
    }

    #[test]
    fn rate_limit_boundary_sweep() {
        let l = lim();
        let step = l.max_torque_rate_nmps * DT;
        for wheel in 0..4 {
            for (k, ok) in [(1.0 - 1e-6, true), (1.0 + 1e-3, false)] {
                let mut g = Guard::new(&SafetyParams {
                    sum_tolerance_nm: 1e9,
                    ..l.clone()
                });
                let mut t = [0.0; 4];
                t[wheel] = k * step;
                let r = g.apply(t, 0.0, 50.0, DT);
                assert_eq!(r.violations & violation::RATE == 0, ok, "w{wheel} k{k}");
                assert!(r.torque_nm[wheel] <= step + 1e-9);
            }
        }
    }

    #[test]
    fn sum_tolerance_boundary_sweep() {
        let l = lim();
        for driver in [-2000.0, 0.0, 1200.0] {
            for sign in [1.0, -1.0] {
                for (k, ok) in [(1.0 - 1e-6, true), (1.0 + 1e-3, false)] {
                    let per = (driver + sign * k * l.sum_tolerance_nm) / 4.0;
                    let g0 = settled([driver / 4.0; 4], driver, 20.0);
                    let mut g = g0.clone();
                    let r = g.apply([per; 4], driver, 20.0, DT);
                    assert_eq!(
                        r.violations & violation::SUM == 0,
                        ok,
                        "{driver} {sign} {k}"
                    );
                    let s: f64 = r.torque_nm.iter().sum();
                    // Outside the tolerance the four are shifted equally onto the target.
                    let err = if ok { l.sum_tolerance_nm } else { 1e-9 };
                    assert!((s - driver).abs() <= err, "{driver} {sign} {k}: sum {s}");
                    let shift = r.torque_nm.map(|x| x - per);
                    assert!(shift.iter().all(|&x| (x - shift[0]).abs() < 1e-9));
                }
            }
        }
    }

    #[test]
    fn lr_limit_boundary_sweep_over_speed() {
        let l = lim();
        for speed in [0.0, 2.0, 5.0, 10.0, 13.0, 20.0, 40.0] {
            let limit = l.lr_diff_limit_nm(speed);
            for sign in [1.0, -1.0] {
                // Exactly at the limit (a quarter of it is exact in binary) is within it.
                for (k, ok) in [(1.0 - 1e-6, true), (1.0, true), (1.0 + 1e-3, false)] {
                    let d = sign * k * limit / 4.0; // per wheel: L - R = 4 d
                    let t = [d, -d, d, -d];
                    let mut g = Guard::new(&SafetyParams {
                        max_torque_rate_nmps: 1e9,
                        ..l.clone()
                    });
                    let r = g.apply(t, 0.0, speed, DT);
                    assert_eq!(r.violations & violation::LR_DIFF == 0, ok, "v{speed} k{k}");
                    // Limited to the limit itself, on the proposal's side: the least change.
                    let want = if ok { 4.0 * d } else { sign * limit };
                    let got = left_minus_right(&r.torque_nm);
                    assert!((got - want).abs() <= 1e-6, "v{speed} k{k}: {got} vs {want}");
                    let s: f64 = r.torque_nm.iter().sum();
                    assert!(s.abs() < 1e-6, "the sum is kept");
                }
            }
        }
        assert_eq!(l.lr_diff_limit_nm(f64::NAN), l.lr_diff_min_nm);
        assert_eq!(l.lr_diff_limit_nm(1e6), l.lr_diff_max_nm);
    }

    #[test]
    fn nonfinite_is_replaced_by_even_split() {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut g = settled([250.0; 4], 1000.0, 20.0);
            let r = g.apply([bad, 0.0, 0.0, 0.0], 1000.0, 20.0, DT);
            // The even split of the target: nothing else to correct.
            assert_eq!(r.violations, violation::NONFINITE);
            assert_eq!(r.torque_nm, [250.0; 4]);
            let r = g.apply([0.0; 4], bad, bad, bad);
            assert!(r.torque_nm.iter().all(|x| x.is_finite()));
            assert_eq!(r.torque_nm, [250.0; 4], "NaN dt allows no change");
        }
    }

    #[test]
    fn driver_step_is_followed_at_the_rate_limit() {
        let l = lim();
        let mut g = Guard::new(&l);
        let step = l.max_torque_rate_nmps * DT;
        let mut prev = [0.0; 4];
        for n in 1..=20 {
            let r = g.apply([750.0; 4], 3000.0, 20.0, DT);
            for (now, before) in r.torque_nm.iter().zip(prev.iter()) {
                assert!((now - before).abs() <= step + 1e-9);
            }
            let want = (step * f64::from(n)).min(750.0);
            assert!((r.torque_nm[0] - want).abs() < 1e-9, "n {n}");
            prev = r.torque_nm;
        }
    }

    #[test]
    fn fault_bits_of_an_intervention() {
        let r = |violations| GuardReport {
            torque_nm: [0.0; 4],
            violations,
            limited: 0,
        };
        assert_eq!(r(0).fault_bits(State::Active), 0);
        assert_eq!(r(violation::RATE).fault_bits(State::Degraded), 0);
        assert_eq!(
            r(violation::RATE).fault_bits(State::Active),
            status::FAULT_GUARD
        );
        assert_eq!(
            r(violation::SUM).fault_bits(State::Init),
            status::FAULT_GUARD
        );
        assert_eq!(
            r(violation::NONFINITE).fault_bits(State::Fault),
            status::FAULT_GUARD | status::FAULT_CONTROLLER
        );
    }

    #[test]
    fn whitelist() {
        let mut w = TxWhitelist::default();
        let pt = Bus(1);
        assert!(w.allow(pt, 0x100, false, 8));
        assert!(w.allows(pt, 0x100, false, 8));
        assert!(!w.allows(pt, 0x100, false, 7));
        assert!(!w.allows(pt, 0x100, true, 8));
        assert!(!w.allows(pt, 0x101, false, 8));
        assert!(!w.allows(Bus(0), 0x100, false, 8), "another bus");
        assert!(w.is_ours(pt, 0x100, false));
        assert!(
            !w.is_ours(Bus(0), 0x100, false),
            "another bus, another message"
        );
        for i in 1..TxWhitelist::CAPACITY as u32 {
            assert!(w.allow(pt, 0x200 + i, false, 8));
        }
        assert!(!w.allow(pt, 0x300, false, 8));
        assert_eq!(w.entries().len(), TxWhitelist::CAPACITY);
    }
}
