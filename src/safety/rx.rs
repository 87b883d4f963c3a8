//! Per-message reception rules: length, E2E checksum, counter score, freshness, recovery.
//!
//! Each received message declares what it expects ([`RxExpect`]: its length, its DBC cycle
//! time, whether it carries a counter). The caller checks length and CRC (the codec knows the
//! layout) and hands the verdict and the received counter to [`RxCheck::on_frame`] together
//! with the receive time; [`RxCheck::tick`] at each control cycle withdraws trust from a
//! message that went stale. A rejected frame changes none of the message's data: the caller
//! commits decoded values only on `Ok`. Time is whole microseconds, so every limit is exact:
//! a message is fresh up to one microsecond before its stale limit and stale from the limit
//! on (the conservative side of the boundary).
//!
//! Counter rule (after opendbc's `wrong_counters`): the expected counter is
//! `(last + step) mod modulus` (step 1 for most senders). An unexpected counter raises a score by one, an expected one
//! lowers it by one; at `counter_score_max` the message is invalid. One lost frame (a jump of
//! two) is therefore tolerated, and so are occasional losses; frequent ones are not. A
//! repeated counter is never a lost frame, it is a frozen or replaying sender: the frame is
//! refused (its data is not fresh), scores as wrong, and the message loses trust at once, as
//! after a bad CRC.
//!
//! Trust: a message is valid when it has had `recovery_frames` good frames in a row since its
//! last fault (a bad length or CRC, a repeated counter, the counter score reaching its
//! maximum, or staleness), its counter score is below the maximum, and its last accepted frame
//! is younger than `stale_after_periods` cycle times. What first made it lose trust is kept
//! as a `TVGW_STATUS.FAULTS` bit ([`RxCheck::cause`]) until it is valid again.

use super::SafetyParams;
use crate::can::status;

/// What one message is expected to look like on the bus.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RxExpect {
    /// [bytes] the exact payload length.
    pub len: usize,
    /// [us] the sender's cycle time (DBC `GenMsgCycleTime`).
    pub period_us: u64,
    /// Counter modulus (16 for a 4-bit counter); `None` when the message has no counter.
    pub counter_modulus: Option<u16>,
    /// What the sender adds to its counter per frame (1 for most).
    pub counter_step: u16,
}

/// What the caller found in a frame before the counter rule.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameCheck {
    /// Length differs from the DBC's.
    BadLength,
    /// E2E checksum mismatch.
    BadChecksum,
    /// The payload could not be decoded.
    Undecodable,
    /// Length and checksum good; the received counter, if the message has one.
    Ok { counter: Option<u8> },
}

/// Why a frame was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RxReject {
    /// Length differs from the DBC's.
    Length,
    /// E2E checksum mismatch.
    Checksum,
    /// The payload could not be decoded.
    Undecodable,
    /// The counter repeated the previous one (frozen sender).
    RepeatedCounter,
}

impl RxReject {
    /// The `TVGW_STATUS.FAULTS` bit a refusal sets.
    pub fn fault_bit(self) -> u32 {
        match self {
            RxReject::Length | RxReject::Checksum | RxReject::Undecodable => status::FAULT_CRC,
            RxReject::RepeatedCounter => status::FAULT_COUNTER,
        }
    }
}

/// Outcome of an accepted frame for the counter rule.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CounterVerdict {
    /// The expected counter, or the first frame after a gap.
    Expected,
    /// A jump (lost frames); accepted but scored.
    Unexpected,
    /// The message has no counter.
    None,
}

/// Reception state of one message.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RxCheck {
    expect: RxExpect,
    /// [us] receive time of the last accepted frame.
    last_rx_us: Option<u64>,
    last_counter: Option<u8>,
    counter_score: u32,
    good_run: u32,
    trusted: bool,
    stale: bool,
    /// Valid at the last `tick`.
    was_valid: bool,
    /// `status::FAULT_*` bit of what first made it lose trust; 0 once valid again.
    cause: u32,
}

impl RxCheck {
    /// A message never seen: not trusted until `recovery_frames` good frames arrived.
    pub fn new(expect: RxExpect) -> Self {
        Self {
            expect,
            last_rx_us: None,
            last_counter: None,
            counter_score: 0,
            good_run: 0,
            trusted: false,
            stale: true,
            was_valid: false,
            cause: 0,
        }
    }

    /// What this message expects.
    pub fn expect(&self) -> &RxExpect {
        &self.expect
    }

    /// [us] the age at which the message is stale (fresh below it).
    pub fn stale_after_us(&self, p: &SafetyParams) -> u64 {
        (self.expect.period_us as f64 * p.stale_after_periods).round() as u64
    }

    /// A frame received at `now_us` [us]. `Ok` means the caller may commit its decoded values.
    pub fn on_frame(
        &mut self,
        now_us: u64,
        check: FrameCheck,
        p: &SafetyParams,
    ) -> Result<CounterVerdict, RxReject> {
        let counter = match check {
            FrameCheck::BadLength => return Err(self.lose_trust(RxReject::Length)),
            FrameCheck::BadChecksum => return Err(self.lose_trust(RxReject::Checksum)),
            FrameCheck::Undecodable => return Err(self.lose_trust(RxReject::Undecodable)),
            FrameCheck::Ok { counter } => counter,
        };
        let verdict = match (self.expect.counter_modulus, counter) {
            (Some(modulus), Some(c)) => {
                let fresh_sequence = self.stale || self.last_counter.is_none();
                match self.last_counter {
                    Some(last) if !fresh_sequence && c == last => {
                        self.raise_score(p);
                        return Err(self.lose_trust(RxReject::RepeatedCounter));
                    }
                    Some(last)
                        if !fresh_sequence
                            && u16::from(c)
                                != (u16::from(last) + self.expect.counter_step)
                                    % modulus.max(1) =>
                    {
                        self.raise_score(p);
                        self.good_run = 0;
                        if self.counter_score >= p.counter_score_max && self.cause == 0 {
                            self.cause = status::FAULT_COUNTER;
                        }
                        CounterVerdict::Unexpected
                    }
                    _ => {
                        self.counter_score = self.counter_score.saturating_sub(1);
                        CounterVerdict::Expected
                    }
                }
            }
            _ => CounterVerdict::None,
        };
        self.last_counter = counter;
        self.last_rx_us = Some(now_us);
        self.stale = false;
        if verdict != CounterVerdict::Unexpected {
            self.good_run = self.good_run.saturating_add(1);
        }
        if self.good_run >= p.recovery_frames && self.counter_score < p.counter_score_max {
            self.trusted = true;
        }
        Ok(verdict)
    }

    /// Freshness at control time `now_us` [us]: a message whose last accepted frame is as old
    /// as its stale limit or older loses trust and must recover with a run of good frames. Returns
    /// whether it went stale in this tick after being valid at the last one.
    pub fn tick(&mut self, now_us: u64, p: &SafetyParams) -> bool {
        let stale = match self.last_rx_us {
            None => true,
            // A clock that went backwards gives age 0: fresh.
            Some(t) => now_us.saturating_sub(t) >= self.stale_after_us(p),
        };
        if stale {
            self.stale = true;
            self.trusted = false;
            self.good_run = 0;
        }
        let valid = self.is_valid(p);
        if valid {
            self.cause = 0;
        }
        let went_stale = self.was_valid && self.stale;
        self.was_valid = valid;
        went_stale
    }

    /// Whether the message may be used (as of the last `on_frame` / `tick`).
    pub fn is_valid(&self, p: &SafetyParams) -> bool {
        self.trusted && !self.stale && self.counter_score < p.counter_score_max
    }

    /// The `TVGW_STATUS.FAULTS` bit of what first made the message lose trust since it was
    /// last valid (`FAULT_CRC` for a bad length, checksum or payload, `FAULT_COUNTER` for a
    /// repeated counter or too many jumps); 0 when nothing but time or a first run of good
    /// frames stands between it and trust.
    pub fn cause(&self) -> u32 {
        self.cause
    }

    /// Whether the last `tick` found the message stale.
    pub fn is_stale(&self) -> bool {
        self.stale
    }

    /// The current wrong-counter score.
    pub fn counter_score(&self) -> u32 {
        self.counter_score
    }

    /// [us] receive time of the last accepted frame.
    pub fn last_rx_us(&self) -> Option<u64> {
        self.last_rx_us
    }

    fn raise_score(&mut self, p: &SafetyParams) {
        self.counter_score = self
            .counter_score
            .saturating_add(1)
            .min(p.counter_score_max);
        if self.counter_score >= p.counter_score_max {
            self.trusted = false;
        }
    }

    fn lose_trust(&mut self, why: RxReject) -> RxReject {
        self.trusted = false;
        self.good_run = 0;
        if self.cause == 0 {
            self.cause = why.fault_bit();
        }
        why
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lim() -> SafetyParams {
        SafetyParams {
            stale_after_periods: 2.5,
            counter_score_max: 5,
            recovery_frames: 5,
            ..SafetyParams::default()
        }
    }
    const EXP: RxExpect = RxExpect {
        len: 8,
        period_us: 10_000,
        counter_modulus: Some(16),
        counter_step: 1,
    };

    /// Feeds `n` good frames from counter `c0` at 10 ms spacing from `t0` [us]; returns the
    /// next time.
    fn good(rx: &mut RxCheck, t0: u64, c0: u8, n: u32) -> u64 {
        let p = lim();
        let mut t = t0;
        for i in 0..n {
            let c = ((u32::from(c0) + i) % 16) as u8;
            rx.on_frame(t, FrameCheck::Ok { counter: Some(c) }, &p)
                .unwrap();
            rx.tick(t, &p);
            t += EXP.period_us;
        }
        t
    }

    #[test]
    fn a_refused_frame_is_not_a_received_one() {
        let p = lim();
        let mut rx = RxCheck::new(EXP);
        assert_eq!((rx.expect(), rx.last_rx_us()), (&EXP, None));
        let t = good(&mut rx, 1_000, 0, 3);
        let last = t - EXP.period_us;
        assert_eq!(rx.last_rx_us(), Some(last));
        for bad in [FrameCheck::BadLength, FrameCheck::BadChecksum] {
            assert!(rx.on_frame(t, bad, &p).is_err());
            assert_eq!(rx.last_rx_us(), Some(last), "{bad:?}");
        }
        // A repeated counter is refused too, and leaves the time of the last good frame.
        let again = FrameCheck::Ok { counter: Some(2) };
        assert_eq!(rx.on_frame(t, again, &p), Err(RxReject::RepeatedCounter));
        assert_eq!(rx.last_rx_us(), Some(last));
    }

    #[test]
    fn needs_a_run_of_good_frames_to_be_trusted() {
        for frames in 1..8 {
            let p = SafetyParams {
                recovery_frames: frames,
                ..lim()
            };
            let mut rx = RxCheck::new(EXP);
            for i in 0..frames {
                assert!(!rx.is_valid(&p));
                rx.on_frame(
                    10_000 * u64::from(i),
                    FrameCheck::Ok {
                        counter: Some(i as u8),
                    },
                    &p,
                )
                .unwrap();
            }
            assert!(rx.is_valid(&p), "trusted after exactly {frames} frames");
        }
    }

    #[test]
    fn fresh_one_microsecond_before_the_limit_and_stale_at_it() {
        let p = lim();
        let mut rx = RxCheck::new(EXP);
        let t = good(&mut rx, 0, 0, 5);
        let last = t - EXP.period_us;
        let limit = rx.stale_after_us(&p);
        assert_eq!(limit, 25_000);
        let mut before = rx;
        assert!(!before.tick(last + limit - 1, &p));
        assert!(
            before.is_valid(&p) && !before.is_stale(),
            "fresh one microsecond before its limit"
        );
        let mut outside = rx;
        assert!(
            outside.tick(last + limit, &p),
            "went stale at exactly its limit"
        );
        assert!(!outside.is_valid(&p) && outside.is_stale());
        assert_eq!(outside.cause(), 0, "staleness has no cause bit of its own");
        assert!(!outside.tick(last + limit + 1, &p), "counted once");
        // After staleness a fresh run is needed, with any starting counter.
        let t2 = good(&mut outside, last + 1_000_000, 9, 4);
        assert!(!outside.is_valid(&p));
        good(&mut outside, t2, 13, 1);
        assert!(outside.is_valid(&p));
    }

    #[test]
    fn one_lost_frame_is_tolerated_a_frozen_counter_is_not() {
        let p = lim();
        let mut rx = RxCheck::new(EXP);
        let mut t = good(&mut rx, 0, 0, 10);
        // Counter 10 lost: 11 arrives.
        assert_eq!(
            rx.on_frame(t, FrameCheck::Ok { counter: Some(11) }, &p),
            Ok(CounterVerdict::Unexpected)
        );
        rx.tick(t, &p);
        assert!(rx.is_valid(&p), "one jump keeps the message valid");
        t += 10_000;
        // Frozen at 11: each repeat is refused, scores, and the first already drops trust.
        for i in 1..=5u32 {
            assert_eq!(
                rx.on_frame(t, FrameCheck::Ok { counter: Some(11) }, &p),
                Err(RxReject::RepeatedCounter)
            );
            assert_eq!(rx.counter_score(), (1 + i).min(5));
            assert!(!rx.is_valid(&p));
            assert_eq!(rx.cause(), status::FAULT_COUNTER);
            t += 10_000;
        }
        assert!(!rx.is_valid(&p));
        // Left frozen, it also goes stale and never regains trust.
        for _ in 0..50 {
            let _ = rx.on_frame(t, FrameCheck::Ok { counter: Some(11) }, &p);
            rx.tick(t, &p);
            assert!(!rx.is_valid(&p));
            t += 10_000;
        }
    }

    #[test]
    fn counter_score_boundary_sweep() {
        // score_max - 1 wrong counters keep the message valid, score_max make it invalid.
        for max in 2..8u32 {
            let p = SafetyParams {
                counter_score_max: max,
                ..lim()
            };
            for wrong in [max - 1, max] {
                let mut rx = RxCheck::new(EXP);
                let mut c = 0u8;
                let mut t = 0;
                for _ in 0..p.recovery_frames {
                    rx.on_frame(t, FrameCheck::Ok { counter: Some(c) }, &p)
                        .unwrap();
                    c = (c + 1) % 16;
                    t += 10_000;
                }
                for _ in 0..wrong {
                    c = (c + 2) % 16; // each frame skips one
                    rx.on_frame(t, FrameCheck::Ok { counter: Some(c) }, &p)
                        .unwrap();
                    t += 10_000;
                }
                assert_eq!(rx.is_valid(&p), wrong < max, "max {max} wrong {wrong}");
                let cause = if wrong < max {
                    0
                } else {
                    status::FAULT_COUNTER
                };
                assert_eq!(rx.cause(), cause, "max {max} wrong {wrong}");
            }
        }
    }

    #[test]
    fn alternating_losses_decay() {
        // A jump then a good frame, repeatedly: the score never builds up.
        let p = lim();
        let mut rx = RxCheck::new(EXP);
        let mut t = good(&mut rx, 0, 0, 5);
        let mut c = 4u8;
        for _ in 0..50 {
            c = (c + 2) % 16;
            rx.on_frame(t, FrameCheck::Ok { counter: Some(c) }, &p)
                .unwrap();
            c = (c + 1) % 16;
            rx.on_frame(t + 10_000, FrameCheck::Ok { counter: Some(c) }, &p)
                .unwrap();
            t += 20_000;
            assert!(rx.counter_score() <= 1);
        }
    }

    #[test]
    fn bad_frames_drop_trust_at_once_and_need_a_run() {
        let p = lim();
        for bad in [
            FrameCheck::BadLength,
            FrameCheck::BadChecksum,
            FrameCheck::Undecodable,
        ] {
            let mut rx = RxCheck::new(EXP);
            let t = good(&mut rx, 0, 0, 5);
            assert!(rx.is_valid(&p));
            assert!(rx.on_frame(t, bad, &p).is_err());
            assert!(!rx.is_valid(&p), "{bad:?}");
            assert_eq!(rx.cause(), status::FAULT_CRC, "{bad:?}");
            // The refused frame carried counter 5: 6 is a jump, then a run of five is needed.
            let t = good(&mut rx, t + 10_000, 6, 5);
            assert!(!rx.is_valid(&p));
            assert_eq!(rx.cause(), status::FAULT_CRC, "kept until valid again");
            good(&mut rx, t, 11, 1);
            assert!(rx.is_valid(&p));
            assert_eq!(rx.cause(), 0);
        }
    }

    #[test]
    fn a_clock_that_goes_back_keeps_the_message_fresh() {
        let p = lim();
        let mut rx = RxCheck::new(EXP);
        let t = good(&mut rx, 1_000_000, 0, 5);
        rx.tick(t - 500_000, &p);
        assert!(rx.is_valid(&p));
        rx.tick(u64::MAX, &p);
        assert!(!rx.is_valid(&p), "and a far future one makes it stale");
    }

    #[test]
    fn message_without_counter() {
        let p = lim();
        let exp = RxExpect {
            counter_modulus: None,
            counter_step: 1,
            ..EXP
        };
        let mut rx = RxCheck::new(exp);
        for i in 0..5 {
            assert_eq!(
                rx.on_frame(10_000 * i, FrameCheck::Ok { counter: None }, &p),
                Ok(CounterVerdict::None)
            );
        }
        assert!(rx.is_valid(&p));
    }
}
