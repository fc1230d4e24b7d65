//! granrheo: a virtual oscillatory rheometer for frictional granular matter.
//!
//! Data flows `sim` (pure engine) → `protocol` (preparation, measurement,
//! checkpoints, scenes) → `stream` (the simulation thread, its commands,
//! events and frames) → front ends (`gui`, `record`, `cli`). Nothing in
//! `sim`, `protocol` or `stream` imports a front end.
//!
//! # Units
//! Reduced units throughout (spec `model.md`): lengths in d0 (largest grain
//! diameter), masses in m0 (mass of the largest grain), forces in k_n d0,
//! time in sqrt(m0/k_n); 2D stresses and moduli in k_n.
//!
//! # Determinism contract
//! f64 physics; for a given input the state after any number of steps is
//! bitwise identical for any rayon thread count and across a checkpoint
//! round trip. Pair forces are never summed in a thread-dependent order
//! (ARCHITECTURE.md, "Determinism and parallelism").

pub mod cli;
#[cfg(feature = "gui")]
pub mod gui;
pub mod protocol;
#[cfg(feature = "record")]
pub mod record;
pub mod sim;
pub mod stream;

/// The built-in default scene (`assets/scenes/default.toml`), used when no
/// scene file is given.
pub const DEFAULT_SCENE: &str = include_str!("../assets/scenes/default.toml");

/// The crate version, written into checkpoints and summaries.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
