//! The supervisor state machine and the fade of the torque correction.
//!
//! States (reported in `TVGW_STATUS.STATE`):
//!
//! | state | meaning | torque requests |
//! |---|---|---|
//! | INIT | waiting for every needed input to be valid | driver's even split |
//! | ACTIVE | yaw control on | even split + correction (weight fades to 1) |
//! | DEGRADED | a needed input invalid: yaw control off | even split (correction fades to 0) |
//! | FAULT | our own outputs cannot be trusted (motor fault, another node on our TX IDs) | ramp to 0 Nm |
//!
//! Transitions happen in the cycle the condition is seen (reaction time: the same cycle), but
//! the torque correction never steps: its weight moves by at most `dt / correction_fade_s` per
//! cycle. DEGRADED returns to ACTIVE only after `recovery_cycles` consecutive good cycles
//! (on top of each message's own run of good frames); a motor fault clears the same way; a TX
//! conflict latches until restart (as opendbc's relay-malfunction check). A pressed brake, and a
//! requested shutdown, fade the correction out without changing the state.

use super::faults;

/// Supervisor state, with the values sent in `TVGW_STATUS.STATE`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum State {
    /// Waiting for valid inputs.
    #[default]
    Init = 0,
    /// Yaw control on.
    Active = 1,
    /// A needed input is invalid: yaw control off, driver's even split.
    Degraded = 2,
    /// Our outputs cannot be trusted: torque ramps to zero.
    Fault = 3,
}

impl State {
    /// The value in `TVGW_STATUS.STATE`.
    pub fn code(self) -> u8 {
        self as u8
    }

    /// From the `TVGW_STATUS.STATE` value.
    pub fn from_code(code: u8) -> Option<State> {
        match code {
            0 => Some(State::Init),
            1 => Some(State::Active),
            2 => Some(State::Degraded),
            3 => Some(State::Fault),
            _ => None,
        }
    }

    /// Upper-case name as in the DBC value table.
    pub fn name(self) -> &'static str {
        match self {
            State::Init => "INIT",
            State::Active => "ACTIVE",
            State::Degraded => "DEGRADED",
            State::Fault => "FAULT",
        }
    }
}

/// What the supervisor sees in one cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SupervisorInput {
    /// [s] time since the previous cycle.
    pub dt_s: f64,
    /// `faults::*` bits that hold this cycle.
    pub faults: u32,
    /// The driver brakes (valid driver-demand input only).
    pub brake: bool,
    /// A controlled stop was requested.
    pub shutdown: bool,
}

/// The supervisor: state, recovery count and correction weight.
#[derive(Clone, Debug, PartialEq)]
pub struct Supervisor {
    state: State,
    good_cycles: u32,
    weight: f64,
    latched: u32,
    recovery_cycles: u32,
    fade_s: f64,
}

/// [s] the largest dt one cycle may fade by (a stalled clock must not jump the weight).
const MAX_FADE_DT_S: f64 = 0.02;

impl Supervisor {
    /// A supervisor in INIT; `recovery_cycles` [-], `fade_s` [s] from `SafetyParams`.
    pub fn new(recovery_cycles: u32, fade_s: f64) -> Self {
        Self {
            state: State::Init,
            good_cycles: 0,
            weight: 0.0,
            latched: 0,
            recovery_cycles,
            fade_s,
        }
    }

    /// One cycle: the new state. The weight moves toward its target by at most one fade step.
    pub fn step(&mut self, input: &SupervisorInput) -> State {
        self.latched |= input.faults & faults::TX_CONFLICT;
        let all = input.faults | self.latched;
        let fatal = all & faults::FATAL != 0;
        let needed_ok = all & faults::NEEDED == 0;
        if fatal || !needed_ok {
            self.good_cycles = 0;
        } else {
            self.good_cycles = self.good_cycles.saturating_add(1);
        }
        let recovered = self.good_cycles >= self.recovery_cycles;
        self.state = match self.state {
            _ if fatal => State::Fault,
            State::Init if needed_ok => State::Active,
            State::Init => State::Init,
            State::Active if needed_ok => State::Active,
            State::Active => State::Degraded,
            State::Degraded | State::Fault if recovered => State::Active,
            State::Degraded => State::Degraded,
            State::Fault if needed_ok => State::Fault,
            State::Fault => State::Degraded,
        };
        let target = if self.state == State::Active && !input.brake && !input.shutdown {
            1.0
        } else {
            0.0
        };
        let dt = if input.dt_s.is_finite() {
            input.dt_s.clamp(0.0, MAX_FADE_DT_S)
        } else {
            0.0
        };
        let step = dt / self.fade_s;
        self.weight += (target - self.weight).clamp(-step, step);
        self.weight = self.weight.clamp(0.0, 1.0);
        self.state
    }

    /// The state after the last step.
    pub fn state(&self) -> State {
        self.state
    }

    /// [-] weight of the torque correction in [0, 1].
    pub fn correction_weight(&self) -> f64 {
        self.weight
    }

    /// Latched fault bits (TX conflict), reported in every later status frame.
    pub fn latched(&self) -> u32 {
        self.latched
    }

    /// [-] consecutive good cycles so far.
    pub fn good_cycles(&self) -> u32 {
        self.good_cycles
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.005;

    fn run(sup: &mut Supervisor, faults: u32, n: u32) -> State {
        let mut s = sup.state();
        for _ in 0..n {
            s = sup.step(&SupervisorInput {
                dt_s: DT,
                faults,
                ..Default::default()
            });
        }
        s
    }

    #[test]
    fn init_waits_then_active_in_one_cycle() {
        let mut sup = Supervisor::new(20, 0.2);
        assert_eq!(run(&mut sup, faults::IMU, 100), State::Init);
        assert_eq!(run(&mut sup, 0, 1), State::Active);
    }

    #[test]
    fn each_needed_input_degrades_in_the_same_cycle() {
        for (bit, name) in faults::NAMES {
            let mut sup = Supervisor::new(20, 0.2);
            run(&mut sup, 0, 10);
            let s = run(&mut sup, bit, 1);
            let want = if bit & faults::FATAL != 0 {
                State::Fault
            } else if bit & faults::NEEDED != 0 {
                State::Degraded
            } else {
                State::Active
            };
            assert_eq!(s, want, "{name}");
        }
    }

    #[test]
    fn recovery_cycles_boundary_sweep() {
        for n in [1u32, 5, 20, 50] {
            let mut sup = Supervisor::new(n, 0.2);
            run(&mut sup, 0, 3);
            run(&mut sup, faults::WHEEL_SPEEDS, 3);
            assert_eq!(run(&mut sup, 0, n - 1), State::Degraded, "n {n} just short");
            assert_eq!(run(&mut sup, 0, 1), State::Active, "n {n} reached");
            // A bad cycle within the run restarts it.
            run(&mut sup, faults::IMU, 1);
            run(&mut sup, 0, n - 1);
            run(&mut sup, faults::IMU, 1);
            assert_eq!(run(&mut sup, 0, n - 1), State::Degraded);
        }
    }

    #[test]
    fn weight_never_steps_and_fades_in_fade_time() {
        for fade in [0.05, 0.2, 1.0] {
            let mut sup = Supervisor::new(20, fade);
            let cycles = (fade / DT).round() as u32;
            let mut prev = sup.correction_weight();
            let mut script = vec![(0u32, cycles + 5), (faults::IMU, cycles / 2), (0, 5)];
            script.push((faults::MOTOR_FAULT, cycles + 5));
            for (f, n) in script {
                for _ in 0..n {
                    sup.step(&SupervisorInput {
                        dt_s: DT,
                        faults: f,
                        ..Default::default()
                    });
                    let w = sup.correction_weight();
                    assert!((w - prev).abs() <= DT / fade + 1e-12, "fade {fade}");
                    assert!((0.0..=1.0).contains(&w));
                    prev = w;
                }
            }
            assert_eq!(sup.correction_weight(), 0.0);
        }
        // Full fade in takes exactly fade / dt cycles.
        let mut sup = Supervisor::new(20, 0.2);
        run(&mut sup, 0, 39);
        assert!(sup.correction_weight() < 1.0);
        run(&mut sup, 0, 1);
        assert!((sup.correction_weight() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn huge_or_nan_dt_does_not_jump() {
        let mut sup = Supervisor::new(1, 0.2);
        for dt in [1.0, f64::NAN, f64::INFINITY, -1.0] {
            sup.step(&SupervisorInput {
                dt_s: dt,
                ..Default::default()
            });
            assert!(sup.correction_weight() <= MAX_FADE_DT_S / 0.2 + 1e-12);
        }
    }

    #[test]
    fn brake_and_shutdown_yield_without_leaving_active() {
        let mut sup = Supervisor::new(20, 0.2);
        run(&mut sup, 0, 60);
        assert_eq!(sup.correction_weight(), 1.0);
        for (brake, shutdown) in [(true, false), (false, true)] {
            let mut s = sup.clone();
            for _ in 0..40 {
                s.step(&SupervisorInput {
                    dt_s: DT,
                    faults: 0,
                    brake,
                    shutdown,
                });
            }
            assert_eq!(s.state(), State::Active);
            assert!(s.correction_weight().abs() < 1e-9);
        }
    }

    #[test]
    fn tx_conflict_latches_motor_fault_recovers() {
        let mut sup = Supervisor::new(20, 0.2);
        run(&mut sup, 0, 5);
        assert_eq!(run(&mut sup, faults::TX_CONFLICT, 1), State::Fault);
        assert_eq!(run(&mut sup, 0, 1000), State::Fault);
        assert_ne!(sup.latched() & faults::TX_CONFLICT, 0);

        let mut sup = Supervisor::new(20, 0.2);
        run(&mut sup, 0, 5);
        assert_eq!(run(&mut sup, faults::MOTOR_FAULT, 3), State::Fault);
        assert_eq!(run(&mut sup, 0, 19), State::Fault);
        assert_eq!(run(&mut sup, 0, 1), State::Active);
        // Cleared motor fault but an invalid input: DEGRADED.
        run(&mut sup, faults::MOTOR_FAULT, 1);
        assert_eq!(run(&mut sup, faults::IMU, 1), State::Degraded);
    }

    #[test]
    fn state_codes_round_trip() {
        for s in [State::Init, State::Active, State::Degraded, State::Fault] {
            assert_eq!(State::from_code(s.code()), Some(s));
        }
        assert_eq!(State::from_code(4), None);
    }
}
