//! The engine: a pure 2D discrete-element model of frictional disks between
//! rough, pressure-controlled walls (docs/model.md, Units to Integrator). No
//! files, no threads but the parallel pass's (`team`, or rayon), no UI.

pub mod contact;
pub mod error;
pub(crate) mod forces;
pub mod grains;
pub mod neighbors;
pub mod observe;
pub mod params;
pub mod team;
pub mod walls;
pub mod world;

pub use error::{ParamError, SimError};
pub use grains::{GrainSpec, Grains};
pub use params::{Material, Numerics, SimParams, WallParams};
pub use walls::{ShearDrive, WallControl, Walls};
pub use world::{BoxSpec, EnergyBudget, World};
