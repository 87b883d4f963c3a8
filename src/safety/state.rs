//! The state machine and the fade of the torque correction; [`super::supervisor`] decides
//! what it is fed.
//!
//! States (reported in `TVGW_STATUS.STATE`, values of `can::status::STATE_*`):
//!
//! | state | meaning | torque requests |
//! |---|---|---|
//! | INIT | waiting for every needed input to be valid | driver's even split |
//! | ACTIVE | yaw control on | even split + correction (its weight fades to 1) |
//! | DEGRADED | a needed input invalid or implausible, or the driver brakes: yaw control off | even split (the correction fades to 0) |
//! | FAULT | our outputs cannot be trusted (a motor fault, another node on our TX IDs); latched until restart | ramp to 0 Nm |
//!
//! Transitions happen in the cycle the condition is seen (reaction: the same cycle), but the
//! torque correction never steps: its weight moves by at most `dt / correction_fade_s` per
//! cycle. DEGRADED returns to ACTIVE only after `recovery_cycles` consecutive good cycles, on
//! top of each message's own run of good frames. FAULT latches, as opendbc's relay-malfunction
//! check does: once another node has sent on our identifiers, or an inverter has said it cannot
//! follow, nothing short of a restart makes our outputs trustworthy again. A requested
//! shutdown fades the correction out without changing the state.

use crate::can::status;

/// Supervisor state, with the values sent in `TVGW_STATUS.STATE` (the contract's
/// `can::status::STATE_*`, the only place they are written).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum State {
    /// Waiting for valid inputs.
    #[default]
    Init = status::STATE_INIT,
    /// Yaw control on.
    Active = status::STATE_ACTIVE,
    /// A needed input is invalid: yaw control off, driver's even split.
    Degraded = status::STATE_DEGRADED,
    /// Our outputs cannot be trusted: torque ramps to zero.
    Fault = status::STATE_FAULT,
}

impl State {
    /// Every state, in code order.
    pub const ALL: [State; 4] = [State::Init, State::Active, State::Degraded, State::Fault];

    /// The value in `TVGW_STATUS.STATE`.
    pub fn code(self) -> u8 {
        self as u8
    }

    /// From the `TVGW_STATUS.STATE` value.
    pub fn from_code(code: u8) -> Option<State> {
        State::ALL.into_iter().find(|s| s.code() == code)
    }

    /// Upper-case name as in the DBC value table.
    pub fn name(self) -> &'static str {
        status::state_name(self.code()).unwrap_or("?")
    }
}

/// What the state machine is told in one cycle (the supervisor works it out).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Conditions {
    /// [s] time since the previous cycle.
    pub dt_s: f64,
    /// A needed input is invalid or implausible, or the driver brakes.
    pub degrade: bool,
    /// Our outputs cannot be trusted (motor fault, TX conflict).
    pub fatal: bool,
    /// A controlled stop was requested.
    pub shutdown: bool,
}

/// The state machine: state, recovery count and correction weight.
#[derive(Clone, Debug, PartialEq)]
pub struct StateMachine {
    state: State,
    good_cycles: u32,
    weight: f64,
    recovery_cycles: u32,
    fade_s: f64,
}

/// [s] the largest dt one cycle may fade by (a stalled clock must not jump the weight).
const MAX_FADE_DT_S: f64 = 0.02;

impl StateMachine {
    /// A state machine in INIT; `recovery_cycles` [-], `fade_s` [s] from `SafetyParams`.
    pub fn new(recovery_cycles: u32, fade_s: f64) -> Self {
        Self {
            state: State::Init,
            good_cycles: 0,
            weight: 0.0,
            recovery_cycles,
            fade_s,
        }
    }

    /// One cycle: the new state. The weight moves toward its target by at most one fade step.
    pub fn step(&mut self, input: &Conditions) -> State {
        if input.fatal || input.degrade {
            self.good_cycles = 0;
        } else {
            self.good_cycles = self.good_cycles.saturating_add(1);
        }
        let recovered = self.good_cycles >= self.recovery_cycles;
        self.state = match self.state {
            State::Fault => State::Fault,
            _ if input.fatal => State::Fault,
            State::Init if !input.degrade => State::Active,
            State::Init => State::Init,
            State::Active if !input.degrade => State::Active,
            State::Active => State::Degraded,
            State::Degraded if recovered => State::Active,
            State::Degraded => State::Degraded,
        };
        let target = if self.state == State::Active && !input.shutdown {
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

    /// [-] consecutive good cycles so far.
    pub fn good_cycles(&self) -> u32 {
        self.good_cycles
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.005;

    #[derive(Clone, Copy)]
    enum In {
        Good,
        Degrade,
        Fatal,
    }

    fn run(sup: &mut StateMachine, what: In, n: u32) -> State {
        let mut s = sup.state();
        for _ in 0..n {
            s = sup.step(&Conditions {
                dt_s: DT,
                degrade: matches!(what, In::Degrade),
                fatal: matches!(what, In::Fatal),
                shutdown: false,
            });
        }
        s
    }

    #[test]
    fn init_waits_then_active_in_one_cycle() {
        let mut sup = StateMachine::new(20, 0.2);
        assert_eq!(run(&mut sup, In::Degrade, 100), State::Init);
        assert_eq!(run(&mut sup, In::Good, 1), State::Active);
    }

    #[test]
    fn reaction_is_in_the_same_cycle() {
        let mut sup = StateMachine::new(20, 0.2);
        run(&mut sup, In::Good, 10);
        assert_eq!(run(&mut sup.clone(), In::Degrade, 1), State::Degraded);
        assert_eq!(run(&mut sup, In::Fatal, 1), State::Fault);
    }

    #[test]
    fn recovery_cycles_boundary_sweep() {
        for n in [1u32, 5, 20, 50] {
            let mut sup = StateMachine::new(n, 0.2);
            run(&mut sup, In::Good, 3);
            run(&mut sup, In::Degrade, 3);
            assert_eq!(
                run(&mut sup, In::Good, n - 1),
                State::Degraded,
                "n {n} just short"
            );
            assert_eq!(run(&mut sup, In::Good, 1), State::Active, "n {n} reached");
            // A bad cycle within the run restarts it.
            run(&mut sup, In::Degrade, 1);
            run(&mut sup, In::Good, n - 1);
            run(&mut sup, In::Degrade, 1);
            assert_eq!(run(&mut sup, In::Good, n - 1), State::Degraded);
        }
    }

    #[test]
    fn weight_never_steps_and_fades_in_fade_time() {
        for fade in [0.05, 0.2, 1.0] {
            let mut sup = StateMachine::new(20, fade);
            let cycles = (fade / DT).round() as u32;
            let mut prev = sup.correction_weight();
            let script = [
                (In::Good, cycles + 5),
                (In::Degrade, cycles / 2),
                (In::Good, 25),
                (In::Fatal, cycles + 5),
            ];
            for (what, n) in script {
                for _ in 0..n {
                    run(&mut sup, what, 1);
                    let w = sup.correction_weight();
                    assert!((w - prev).abs() <= DT / fade + 1e-12, "fade {fade}");
                    assert!((0.0..=1.0).contains(&w));
                    prev = w;
                }
            }
            assert_eq!(sup.correction_weight(), 0.0);
        }
        // A full fade in takes exactly fade / dt cycles.
        let mut sup = StateMachine::new(20, 0.2);
        run(&mut sup, In::Good, 39);
        assert!(sup.correction_weight() < 1.0);
        run(&mut sup, In::Good, 1);
        assert!((sup.correction_weight() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn huge_or_nan_dt_does_not_jump() {
        let mut sup = StateMachine::new(1, 0.2);
        for dt in [1.0, f64::NAN, f64::INFINITY, -1.0] {
            sup.step(&Conditions {
                dt_s: dt,
                ..Default::default()
            });
            assert!(sup.correction_weight() <= MAX_FADE_DT_S / 0.2 + 1e-12);
        }
    }

    #[test]
    fn shutdown_fades_out_without_leaving_active() {
        let mut sup = StateMachine::new(20, 0.2);
        run(&mut sup, In::Good, 60);
        assert_eq!(sup.correction_weight(), 1.0);
        for _ in 0..40 {
            sup.step(&Conditions {
                dt_s: DT,
                shutdown: true,
                ..Default::default()
            });
        }
        assert_eq!(sup.state(), State::Active);
        assert!(sup.correction_weight().abs() < 1e-9);
    }

    #[test]
    fn fault_latches() {
        for from in [In::Good, In::Degrade] {
            let mut sup = StateMachine::new(20, 0.2);
            run(&mut sup, from, 5);
            assert_eq!(run(&mut sup, In::Fatal, 1), State::Fault);
            assert_eq!(run(&mut sup, In::Good, 1000), State::Fault);
            assert_eq!(sup.correction_weight(), 0.0);
        }
    }

    #[test]
    fn state_codes_round_trip_and_are_the_contract() {
        for s in State::ALL {
            assert_eq!(State::from_code(s.code()), Some(s));
        }
        assert_eq!(State::from_code(4), None);
        let names: Vec<(u8, &str)> = State::ALL.iter().map(|s| (s.code(), s.name())).collect();
        assert_eq!(names, status::STATES);
    }
}
