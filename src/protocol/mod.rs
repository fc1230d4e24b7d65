//! Experiments built from `sim::World`: preparation of a packing, the
//! oscillatory-shear measurement (moduli, fabric, energy books),
//! checkpoints and scene files.

pub mod checkpoint;
pub mod dump;
pub mod fabric;
pub mod fits;
pub mod moduli;
pub mod prepare;
pub mod preset;
pub mod rheometer;
pub mod rng;
pub mod scene;
pub mod shear;
pub mod step_sweep;
pub mod sweep;
