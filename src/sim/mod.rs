//! The engine: a pure 2D discrete-element model of frictional disks between
//! rough, pressure-controlled walls (docs/model.md, Units to Integrator). No
//! files, no UI, and no threads outside `parallel`: `kernel` is the physics
//! of a step, `parallel` runs it on chunks of the grains at once.

pub mod contact;
pub mod error;
pub mod grains;
mod health;
pub mod kernel;
pub mod neighbors;
pub mod observe;
pub(crate) mod parallel;
pub mod params;
pub mod walls;
pub mod world;

pub use error::{ParamError, SimError};
pub use grains::{GrainSpec, Grains};
pub use parallel::cores;
pub use params::{Material, Numerics, SimParams, WallParams};
pub use walls::{ShearDrive, WallControl, Walls};
pub use world::{BoxSpec, EnergyBudget, World};
