//! The oscillatory drive in the rheometer's terms: strain amplitude γ0 and
//! frequency f = Ω/2π, with γ(t) = γ0 sin(Ωt) and γ0 = 2A/L_0.

use crate::sim::error::ParamError;
use crate::sim::params::{in_range, non_negative};
use crate::sim::world::World;

/// Starts the oscillatory shear at the current step with phase 0: the wall
/// amplitude is A = γ0 L_0 / 2 (L_0 = L_x) and Ω = 2π f.
pub fn start_shear(
    world: &mut World,
    strain_amplitude: f64,
    frequency: f64,
) -> Result<(), ParamError> {
    non_negative("amplitude", strain_amplitude)?;
    in_range("frequency", frequency, 0.0, 1.0)?;
    let amplitude = 0.5 * strain_amplitude * world.lx;
    world.set_drive(amplitude, std::f64::consts::TAU * frequency, 0.0)
}
