//! Feeding a sink (a recorder) from a measurement's events: samples,
//! frames every M/F samples and cycles, on a clock that a step sweep's
//! steps continue.

use crate::protocol::rheometer::{RheometerEvent, RheometerParams, Sample};
use crate::sim::walls::WallControl;
use crate::sim::world::World;
use crate::stream::frame::fill_frame;
use crate::stream::{Controls, Frame, LiveCycle, Sink};

/// Where a measurement starts on a recording's clock: after the time and
/// cycles of the steps of a sweep before it (zero for a single run), so
/// that one recording holds a whole sweep on continuous timelines.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct ClockOffset {
    /// t of the steps before.
    pub time: f64,
    /// Cycles of the steps before (warm-up included).
    pub cycles: u32,
}

impl ClockOffset {
    /// The offset after a measurement of `params` that started here.
    pub(crate) fn after(self, params: &RheometerParams) -> Self {
        Self {
            time: self.time + f64::from(params.total_cycles()) / params.frequency,
            cycles: self.cycles + params.total_cycles(),
        }
    }

    fn shift(&self, s: &Sample) -> Sample {
        let mut s = *s;
        s.time += self.time;
        s.phase += std::f64::consts::TAU * f64::from(self.cycles);
        s.cycle += self.cycles;
        s
    }
}

/// Feeds a sink from a measurement's events: every sample, frames every
/// M/F samples, every cycle, each shifted by the measurement's
/// [`ClockOffset`].
pub(crate) struct Feed<'a> {
    sink: &'a mut dyn Sink,
    frame: Frame,
    every: u64,
    last: Option<Sample>,
    gamma0: f64,
    offset: ClockOffset,
    /// The measurement's controls, sent with its first sample so that a
    /// recorder stamps them there (not at the last sample before).
    controls: Option<Controls>,
}

impl<'a> Feed<'a> {
    /// Starts feeding `sink` for a measurement of `params` on `world`; the
    /// sink's controls show the measurement's state point from its first
    /// sample on.
    pub(crate) fn new(
        sink: &'a mut dyn Sink,
        params: &RheometerParams,
        world: &World,
        offset: ClockOffset,
    ) -> Self {
        let every = u64::from(params.samples_per_cycle / sink.frames_per_cycle().max(1)).max(1);
        let controls = Controls {
            pressure: match world.walls.as_ref().map(|w| w.control) {
                Some(WallControl::Pressure(p)) => p,
                _ => f64::NAN,
            },
            strain_amplitude: params.strain_amplitude,
            frequency: params.frequency,
            friction_coeff: world.params.material.friction_coeff,
            steps_per_second: None,
            paused: false,
        };
        Self {
            sink,
            frame: Frame::default(),
            every,
            last: None,
            gamma0: params.strain_amplitude,
            offset,
            controls: Some(controls),
        }
    }

    /// Passes one measurement event on to the sink.
    pub(crate) fn event(&mut self, e: &RheometerEvent) {
        match e {
            RheometerEvent::Sample(s) => self.last = Some(self.offset.shift(s)),
            RheometerEvent::Observed { index, world } => {
                let Some(s) = self.last.take() else { return };
                self.sink.sample(world.step, &s);
                if let Some(c) = self.controls.take() {
                    self.sink.controls(&c, s.time);
                }
                if index % self.every == 0 {
                    fill_frame(
                        world,
                        self.sink.request(),
                        (s.time, s.phase, s.strain),
                        &mut self.frame,
                    );
                    self.sink.frame(&self.frame);
                }
            }
            RheometerEvent::Cycle(c) => self.sink.cycle(&LiveCycle {
                cycle: u64::from(c.cycle + self.offset.cycles),
                moduli: c.moduli,
                strain_amplitude: self.gamma0,
                disturbed: false,
            }),
            RheometerEvent::Progress { .. } => {}
        }
    }
}
