//! What the plots show, collected from the simulation's events: bounded
//! sample history, the loops of the last cycles, moduli per cycle, markers.

use std::collections::VecDeque;

use crate::protocol::rheometer::Sample;
use crate::protocol::step_sweep::SweptQuantity;
use crate::stream::sweep::SweepPoint;
use crate::stream::{Controls, Event, LiveCycle, RunState};

/// Cycles of loops kept (the oldest fade out).
pub const LOOP_CYCLES: usize = 6;
/// Samples kept for the time series.
pub const SERIES_SAMPLES: usize = 20_000;
/// Cycles kept for the moduli plot.
pub const MODULI_CYCLES: usize = 5_000;

/// Everything the panels need, updated from events.
#[derive(Debug, Default)]
pub struct History {
    /// Recent samples (oldest first), at most [`SERIES_SAMPLES`].
    pub samples: VecDeque<Sample>,
    /// Pressure in effect at each sample (for σ/P).
    pub sample_pressure: VecDeque<f64>,
    /// γ0 in effect at each sample (for γ/γ0).
    pub sample_gamma0: VecDeque<f64>,
    /// Completed cycles, at most [`MODULI_CYCLES`].
    pub cycles: VecDeque<LiveCycle>,
    /// (t, label) of control changes.
    pub markers: Vec<(f64, String)>,
    /// Controls as echoed by the simulation.
    pub controls: Option<Controls>,
    /// Run state.
    pub state: Option<RunState>,
    /// Steps since the shear started (from state events).
    pub step: u64,
    /// Grain-steps per second, as the simulation measures it.
    pub grain_steps_per_second: f64,
    /// Grains of the current world.
    pub grains: usize,
    /// Samples per cycle of the current world.
    pub samples_per_cycle: u32,
    /// Where the world came from.
    pub source: String,
    /// Recording in progress (its description).
    pub recording: Option<String>,
    /// Last messages (errors, recordings), newest last.
    pub messages: VecDeque<String>,
    /// Samples received since the world was loaded (none are dropped).
    pub samples_received: u64,
    /// The finished steps of a live sweep on this packing, in run order.
    pub sweep_points: Vec<SweepPoint>,
    /// The live sweep's current step: (index, steps, quantity, value).
    pub sweep_step: Option<(usize, usize, SweptQuantity, f64)>,
}

impl History {
    /// Applies one event.
    pub fn apply(&mut self, e: Event) {
        match e {
            Event::Controls(c) => self.controls = Some(c),
            Event::World {
                grains,
                samples_per_cycle,
                source,
                ..
            } => {
                self.samples.clear();
                self.sample_pressure.clear();
                self.sample_gamma0.clear();
                self.cycles.clear();
                self.markers.clear();
                self.sweep_points.clear();
                self.sweep_step = None;
                self.samples_received = 0;
                self.grains = grains;
                self.samples_per_cycle = samples_per_cycle;
                self.source = source;
            }
            Event::Sample { sample, .. } => {
                self.samples_received += 1;
                if self.samples.len() == SERIES_SAMPLES {
                    self.samples.pop_front();
                    self.sample_pressure.pop_front();
                    self.sample_gamma0.pop_front();
                }
                let c = self.controls;
                self.samples.push_back(sample);
                self.sample_pressure
                    .push_back(c.map_or(f64::NAN, |c| c.pressure));
                self.sample_gamma0
                    .push_back(c.map_or(f64::NAN, |c| c.strain_amplitude));
            }
            Event::Cycle(c) => {
                if self.cycles.len() == MODULI_CYCLES {
                    self.cycles.pop_front();
                }
                self.cycles.push_back(c);
            }
            Event::Marker { time, label } => self.markers.push((time, label)),
            Event::State {
                state,
                step,
                grain_steps_per_second,
            } => {
                self.state = Some(state);
                self.step = step;
                if grain_steps_per_second > 0.0 {
                    self.grain_steps_per_second = grain_steps_per_second;
                }
            }
            Event::RecordingStarted(s) => {
                self.message(format!("recording to {s}"));
                self.recording = Some(s);
            }
            Event::RecordingStopped(s) => {
                self.message(s);
                self.recording = None;
            }
            Event::SweepStep {
                step,
                steps,
                quantity,
                value,
            } => self.sweep_step = Some((step, steps, quantity, value)),
            Event::SweepPoint(p) => self.sweep_points.push(p),
            Event::Error(s) => self.message(format!("error: {s}")),
        }
    }

    fn message(&mut self, s: String) {
        if self.messages.len() == 8 {
            self.messages.pop_front();
        }
        self.messages.push_back(s);
    }

    /// The newest sample.
    pub fn last(&self) -> Option<&Sample> {
        self.samples.back()
    }

    /// The index range of each of the last `LOOP_CYCLES` cycles' samples
    /// (oldest first), the current one last and possibly partial.
    pub fn loop_ranges(&self) -> Vec<std::ops::Range<usize>> {
        let mut out = Vec::new();
        let n = self.samples.len();
        if n == 0 {
            return out;
        }
        let mut end = n;
        while end > 0 && out.len() < LOOP_CYCLES {
            let c = self.samples[end - 1].cycle;
            let mut start = end - 1;
            while start > 0 && self.samples[start - 1].cycle == c {
                start -= 1;
            }
            // Close each loop with the next cycle's first sample.
            let stop = (end + 1).min(n);
            out.push(start..stop);
            end = start;
        }
        out.reverse();
        out
    }
}
