//! The simulation thread and what it sends: a named thread owns the live
//! rheometer (`live`), takes [`Command`]s over a crossbeam channel between
//! steps, sends every sample and cycle as an [`Event`] (never dropped) and
//! publishes [`Frame`]s newest-wins into a [`Mailbox`] at the display rate.
//! Front ends (`gui`, `record`) consume these; nothing here knows them.

pub mod frame;
pub mod live;
pub mod mailbox;
pub mod message;
pub mod palette;
pub mod runner;
pub mod sweep;

pub use mailbox::Mailbox;
pub use message::{Chain, Command, Controls, Event, Frame, FrameRequest, LiveCycle, RunState};
pub use runner::{RunnerConfig, SimHandle, Source, Waker, spawn};

use crate::protocol::rheometer::Sample;

/// A consumer of a run's data besides the UI (a recorder). Called on the
/// simulation thread, so implementations hand the data to a thread of their
/// own and return at once.
pub trait Sink: Send + std::fmt::Debug {
    /// What its frames must contain.
    fn request(&self) -> FrameRequest;
    /// Frames per cycle it wants (taken at sample phases; M/F samples apart).
    fn frames_per_cycle(&self) -> u32;
    /// Of a run of `total` cycles, how many get frames (all by default).
    fn cycles_with_frames(&self, total: u64) -> u64 {
        total
    }
    /// The controls now in effect, from sim time `time` on.
    fn controls(&mut self, controls: &Controls, time: f64);
    /// A frame at a sample phase.
    fn frame(&mut self, frame: &Frame);
    /// Every sample.
    fn sample(&mut self, step: u64, sample: &Sample);
    /// Every completed cycle.
    fn cycle(&mut self, cycle: &LiveCycle);
    /// The fabric measured at `phase` (fraction of a cycle), averaged over
    /// the measured cycles (only runs of known length send it).
    fn fabric(&mut self, phase: f64, fabric: &crate::protocol::fabric::Fabric) {
        let _ = (phase, fabric);
    }
    /// The state point and the packing's origin, as the simulation thread
    /// knows them (see [`runner`]'s `run_parameters`): sent when the sink is
    /// attached and whenever a new packing is loaded while it records.
    fn run_parameters(&mut self, parameters: &serde_json::Value) {
        let _ = parameters;
    }
    /// What it writes to, for messages.
    fn describe(&self) -> String;
    /// Flushes and finalises; returns a one-line summary or error.
    fn finish(self: Box<Self>) -> Result<String, String>;
}
