//! A step sweep in the live panel: the simulation thread steps γ0 (or f)
//! through a list on the packing it shows, each step its own warm-up and
//! measured cycles, as `run --amplitudes` does on a file. This module owns
//! the schedule and the per-step means; the runner applies the values.

use crate::protocol::rheometer::RheometerParams;
use crate::protocol::step_sweep::SweptQuantity;

use super::LiveCycle;

/// A finished step of a live sweep: the swept value and the moduli over its
/// measured cycles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepPoint {
    /// γ0 or f.
    pub quantity: SweptQuantity,
    /// The step's value.
    pub value: f64,
    /// Mean G′ over the step's measured cycles.
    pub storage: f64,
    /// Mean G″ over the step's measured cycles.
    pub loss: f64,
    /// Measured cycles in the means.
    pub cycles: u32,
}

/// The schedule of a live sweep and where it stands.
#[derive(Clone, Debug)]
pub struct LiveSweep {
    quantity: SweptQuantity,
    /// Every step in run order (from `StepSweep::steps`, already checked).
    steps: Vec<RheometerParams>,
    step: usize,
    cycles_in_step: u32,
    storage_sum: f64,
    loss_sum: f64,
    measured: u32,
    /// A control changed in this step: its later cycles are not the
    /// scheduled state.
    disturbed: bool,
}

/// What a completed cycle did to the sweep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SweepAdvance {
    /// The step goes on.
    Continue,
    /// A step finished: its point, and the next step's index and value.
    Next(SweepPoint, usize, f64),
    /// The last step finished; the run goes on at its value.
    Finished(SweepPoint),
    /// The sweep had already finished.
    Done,
}

impl LiveSweep {
    /// A sweep through `steps` (in run order, at least one).
    pub fn new(quantity: SweptQuantity, steps: Vec<RheometerParams>) -> Self {
        Self {
            quantity,
            steps,
            step: 0,
            cycles_in_step: 0,
            storage_sum: 0.0,
            loss_sum: 0.0,
            measured: 0,
            disturbed: false,
        }
    }

    /// What is swept.
    pub fn quantity(&self) -> SweptQuantity {
        self.quantity
    }

    /// Number of steps.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// Whether the sweep has no steps.
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// The swept value of step `k`.
    pub fn value(&self, k: usize) -> f64 {
        self.quantity.of(&self.steps[k])
    }

    /// Back to the first step (a new packing starts the sweep again);
    /// returns its value.
    pub fn restart(&mut self) -> f64 {
        self.step = 0;
        self.clear_step();
        self.value(0)
    }

    fn clear_step(&mut self) {
        self.cycles_in_step = 0;
        self.storage_sum = 0.0;
        self.loss_sum = 0.0;
        self.measured = 0;
        self.disturbed = false;
    }

    /// Ends the sweep where it is (the run goes on at the value in use).
    pub fn stop(&mut self) {
        self.step = self.steps.len();
    }

    /// Counts a completed cycle: past the step's warm-up its moduli go into
    /// the step's means, unless a user's change disturbed it or a cycle
    /// before it in the step (from then on the state is not the scheduled
    /// one).
    pub fn on_cycle(&mut self, c: &LiveCycle) -> SweepAdvance {
        let Some(p) = self.steps.get(self.step) else {
            return SweepAdvance::Done;
        };
        let (warmup, total) = (p.warmup_cycles, p.total_cycles());
        self.cycles_in_step += 1;
        self.disturbed |= c.disturbed;
        if self.cycles_in_step > warmup && !self.disturbed {
            self.storage_sum += c.moduli.storage;
            self.loss_sum += c.moduli.loss;
            self.measured += 1;
        }
        if self.cycles_in_step < total {
            return SweepAdvance::Continue;
        }
        let n = f64::from(self.measured);
        let point = SweepPoint {
            quantity: self.quantity,
            value: self.value(self.step),
            storage: if self.measured > 0 {
                self.storage_sum / n
            } else {
                f64::NAN
            },
            loss: if self.measured > 0 {
                self.loss_sum / n
            } else {
                f64::NAN
            },
            cycles: self.measured,
        };
        self.step += 1;
        self.clear_step();
        if self.step < self.steps.len() {
            SweepAdvance::Next(point, self.step, self.value(self.step))
        } else {
            SweepAdvance::Finished(point)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::moduli::CycleModuli;

    fn cycle(storage: f64, disturbed: bool) -> LiveCycle {
        LiveCycle {
            cycle: 0,
            moduli: CycleModuli {
                storage,
                loss: storage / 10.0,
                ..CycleModuli::default()
            },
            strain_amplitude: 1e-3,
            disturbed,
        }
    }

    /// Each step averages its measured cycles only (not its warm-up, not a
    /// disturbed cycle nor any after it) and hands over to the next value
    /// after its last; a stopped sweep is done.
    #[test]
    fn steps_average_their_measured_cycles_and_hand_over() {
        let step = |g: f64| RheometerParams {
            strain_amplitude: g,
            warmup_cycles: 1,
            cycles: 2,
            ..RheometerParams::default()
        };
        let mut s = LiveSweep::new(SweptQuantity::StrainAmplitude, vec![step(1e-4), step(1e-3)]);
        assert_eq!(s.restart(), 1e-4);
        assert_eq!(s.on_cycle(&cycle(9.0, false)), SweepAdvance::Continue);
        assert_eq!(s.on_cycle(&cycle(2.0, false)), SweepAdvance::Continue);
        let SweepAdvance::Next(p, 1, next) = s.on_cycle(&cycle(4.0, false)) else {
            panic!("the first step ends after 3 cycles");
        };
        assert_eq!((p.value, p.storage, p.cycles, next), (1e-4, 3.0, 2, 1e-3));
        s.on_cycle(&cycle(9.0, false));
        s.on_cycle(&cycle(5.0, true));
        let SweepAdvance::Finished(p) = s.on_cycle(&cycle(1.0, false)) else {
            panic!("the last step ends the sweep");
        };
        // After the disturbed cycle the state is not the scheduled one.
        assert_eq!((p.value, p.cycles), (1e-3, 0));
        assert!(p.storage.is_nan());
        assert_eq!(s.on_cycle(&cycle(1.0, false)), SweepAdvance::Done);
        assert_eq!(s.restart(), 1e-4);
        s.stop();
        assert_eq!(s.on_cycle(&cycle(1.0, false)), SweepAdvance::Done);
    }
}
