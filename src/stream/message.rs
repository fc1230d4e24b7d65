//! What crosses the thread boundary: commands (front end → simulation),
//! events (simulation → front end, never dropped) and frames (the heavy
//! picture of the packing, newest wins).

use std::path::PathBuf;

use serde::Serialize;

use crate::protocol::moduli::CycleModuli;
use crate::protocol::rheometer::Sample;

/// The live controls of the rheometer. The simulation echoes them after
/// every change, clamped to what it really uses.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Controls {
    /// Wall pressure P̂.
    pub pressure: f64,
    /// γ0.
    pub strain_amplitude: f64,
    /// f = Ω̂/2π.
    pub frequency: f64,
    /// μ.
    pub friction_coeff: f64,
    /// Steps per wall-clock second; `None` runs as fast as the machine can.
    pub steps_per_second: Option<f64>,
    /// No steps are taken while paused.
    pub paused: bool,
}

/// What a consumer wants in each frame; everything else is neither computed
/// nor sent.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct FrameRequest {
    /// The force-chain segments.
    pub chains: bool,
    /// Per-grain contact counts and rattler flags (needs the contact list).
    pub network: bool,
    /// The instantaneous fabric ζ_N(θ).
    pub fabric: bool,
}

impl FrameRequest {
    /// Everything.
    pub const ALL: Self = Self {
        chains: true,
        network: true,
        fabric: true,
    };
    /// Positions and walls only.
    pub const GRAINS: Self = Self {
        chains: false,
        network: false,
        fabric: false,
    };

    /// The union of two requests.
    pub fn union(self, o: Self) -> Self {
        Self {
            chains: self.chains || o.chains,
            network: self.network || o.network,
            fabric: self.fabric || o.fabric,
        }
    }
}

/// A front end's request to the simulation thread. Applied between steps.
#[derive(Debug)]
pub enum Command {
    /// Wall pressure P̂ (takes effect at the next step).
    SetPressure(f64),
    /// Strain amplitude γ0 (the phase stays continuous).
    SetStrainAmplitude(f64),
    /// Frequency f (the phase stays continuous).
    SetFrequency(f64),
    /// Friction coefficient μ (0 switches to the frictionless kernel).
    SetFriction(f64),
    /// Steps per second, `None` for as fast as possible.
    SetSpeed(Option<f64>),
    /// Stop stepping.
    Pause,
    /// Resume stepping.
    Resume,
    /// Take this many steps, then pause.
    Step(u64),
    /// Prepare a new packing of `grains` grains from `seed` at the current
    /// pressure and friction.
    Reset {
        /// N.
        grains: usize,
        /// Seed.
        seed: u64,
    },
    /// Load a scene file (its packing is prepared, its `[rheometer]`
    /// settings become the controls).
    LoadScene(PathBuf),
    /// Load a prepared packing (checkpoint).
    LoadCheckpoint(PathBuf),
    /// What the UI's frames must contain.
    SetFrameRequest(FrameRequest),
    /// Minimum wall-clock time between UI frames, in seconds.
    SetFrameInterval(f64),
    /// Start feeding a recorder (any [`super::Sink`]).
    StartRecording(Box<dyn super::Sink>),
    /// Stop feeding the recorder and finalise it.
    StopRecording,
    /// End the simulation thread (finalising any recording).
    Shutdown,
}

/// A cycle completed by the live rheometer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LiveCycle {
    /// Cycle index since the shear started.
    pub cycle: u64,
    /// Its moduli, from the samples at the exact phases.
    pub moduli: CycleModuli,
    /// γ0 of the cycle.
    pub strain_amplitude: f64,
    /// A control changed during the cycle (its moduli mix two states).
    pub disturbed: bool,
}

/// What state the simulation thread is in.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum RunState {
    /// Preparing a packing; the message says how far.
    Preparing(String),
    /// Stepping.
    Running,
    /// Not stepping.
    Paused,
    /// The last operation failed; nothing is stepping.
    Failed(String),
}

/// A message from the simulation thread. Events are never dropped.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    /// The controls in effect (after every command that changes them).
    Controls(Controls),
    /// A new world was loaded: N and the sample grid.
    World {
        /// Grains.
        grains: usize,
        /// L_x.
        lx: f64,
        /// Samples per cycle.
        samples_per_cycle: u32,
        /// Where it came from.
        source: String,
    },
    /// A sample at an exact phase 2πk/M.
    Sample {
        /// Step of the sample (the later of the two interpolated).
        step: u64,
        /// The sample.
        sample: Sample,
    },
    /// A completed cycle.
    Cycle(LiveCycle),
    /// A control changed at sim time `time` (marks the plots' time axis).
    Marker {
        /// t since the shear started.
        time: f64,
        /// What changed.
        label: String,
    },
    /// The run state, with throughput (grain-steps per wall-clock second).
    State {
        /// State.
        state: RunState,
        /// Steps since the shear started.
        step: u64,
        /// Grain-steps per second over the last second.
        grain_steps_per_second: f64,
    },
    /// A step of a live sweep began.
    SweepStep {
        /// Its index in run order.
        step: usize,
        /// Steps in the sweep.
        steps: usize,
        /// What is swept.
        quantity: crate::protocol::step_sweep::SweptQuantity,
        /// Its γ0 or f.
        value: f64,
    },
    /// A step of a live sweep finished.
    SweepPoint(super::sweep::SweepPoint),
    /// A recording started (its description, e.g. a path).
    RecordingStarted(String),
    /// A recording ended.
    RecordingStopped(String),
    /// A command was refused or an operation failed (one line).
    Error(String),
}

/// A force-chain segment: from the centre of grain i to the centre of its
/// contact partner (the minimum image, so it may leave the box).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Chain {
    /// Grain i (the lower index).
    pub i: u32,
    /// Disk j: a grain, or wall disk j − N when j ≥ N.
    pub j: u32,
    /// Centre of i.
    pub from: [f32; 2],
    /// Centre of j's image next to i.
    pub to: [f32; 2],
    /// |f_n|.
    pub normal_force: f32,
    /// Signed f_t along t = ẑ × n (0 without friction).
    pub tangential_force: f32,
    /// At the Coulomb limit.
    pub sliding: bool,
    /// j is a wall disk.
    pub wall: bool,
}

/// The picture of the packing at one step. Buffers are reused: a frame is
/// refilled in place, never reallocated once it has grown.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Frame {
    /// Step since the world was made.
    pub step: u64,
    /// t since the shear started.
    pub time: f64,
    /// Phase Ωt.
    pub phase: f64,
    /// γ = γ0 sin(phase) with the current γ0.
    pub strain: f64,
    /// L_x.
    pub lx: f64,
    /// Wall lines [bottom, top] (NaN without walls).
    pub wall_y: [f64; 2],
    /// Wall x offsets [bottom, top].
    pub wall_x: [f64; 2],
    /// Wall disk diameter.
    pub wall_disk_diameter: f64,
    /// Wall disk x (without offset), bottom row then top row.
    pub wall_base_x: Vec<f32>,
    /// Centres, wrapped into [0, L_x).
    pub positions: Vec<[f32; 2]>,
    /// Radii.
    pub radii: Vec<f32>,
    /// Rotation angles.
    pub angles: Vec<f32>,
    /// Angular velocities.
    pub omegas: Vec<f32>,
    /// Contacts per grain (empty unless requested).
    pub contacts: Vec<u16>,
    /// Rattlers (empty unless requested).
    pub rattler: Vec<bool>,
    /// Force chains (empty unless requested).
    pub chains: Vec<Chain>,
    /// Largest |f_n| among the chains.
    pub max_normal_force: f32,
    /// Mean |f_n| among the chains.
    pub mean_normal_force: f32,
    /// ζ_N(θ) over the bins (empty unless requested).
    pub zeta_n: Vec<f64>,
    /// What this frame holds.
    pub request: Option<FrameRequest>,
}
