//! Experiments built from `sim::World`: preparation of a packing,
//! checkpoints and scene files.

pub mod checkpoint;
pub mod dump;
pub mod prepare;
pub mod rng;
pub mod scene;
pub mod shear;
