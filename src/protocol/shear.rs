//! The oscillatory drive in the rheometer's terms: strain amplitude γ0 and
//! frequency f = Ω/2π, with γ(t) = γ0 sin(Ωt) and γ0 = 2A/L_0.

use crate::sim::error::ParamError;
use crate::sim::observe;
use crate::sim::params::{in_range, non_negative};
use crate::sim::walls::WallControl;
use crate::sim::world::World;

/// Largest wall displacement per step, in d0. A grain hit at the walls'
/// peak speed v overlaps its neighbour by about v √(m*/k_n) before it
/// rebounds; at 0.025 d0 per step (v = 0.5 at Δt = 0.05) that stays below
/// 0.2 d0 for the lightest pair. γ0 = 10 at f = 1e-2 (0.126 d0 per step,
/// N = 64) blows up within 40 steps; at f = 1e-3 (0.013) it runs.
pub const MAX_WALL_STEP: f64 = 0.025;

/// What a measurement may change on a loaded packing before its shear
/// starts; `None` keeps the packing's value.
#[derive(Clone, Copy, Debug, Default)]
pub struct PackingChanges {
    /// Coulomb μ of the shear (the packing's is that of its preparation).
    pub friction: Option<f64>,
    /// Time step Δt.
    pub dt: Option<f64>,
    /// Verlet skin of the neighbour list.
    pub skin: Option<f64>,
    /// Wall pressure P̂ held during the shear.
    pub pressure: Option<f64>,
}

/// Applies `changes` to a loaded packing, which otherwise continues exactly
/// as it was saved, neighbour list and schedule included, so that every
/// command starting from one packing file gets the same bits. Δt comes
/// first (the tangential spring's stability is checked against it when μ
/// is set); the list is rebuilt only for another skin, since a rebuild
/// wraps the grains that crossed the periodic boundary and restarts the
/// schedule, which changes the round-off of every later step.
pub fn continue_packing(world: &mut World, changes: &PackingChanges) -> Result<(), ParamError> {
    let mut numerics = world.params.numerics;
    if let Some(dt) = changes.dt {
        numerics.dt = dt;
    }
    let new_skin = changes
        .skin
        .is_some_and(|skin| skin.to_bits() != numerics.skin.to_bits());
    if let Some(skin) = changes.skin {
        numerics.skin = skin;
    }
    numerics.validate()?;
    world.params.numerics = numerics;
    if new_skin {
        world
            .rebuild_neighbors()
            .map_err(|e| ParamError::new("numerics.skin", e.to_string()))?;
    }
    if let Some(mu) = changes.friction {
        world.set_friction_coeff(mu)?;
    }
    if let Some(p) = changes.pressure {
        world.set_wall_control(WallControl::Pressure(p))?;
    }
    Ok(())
}

/// Checks that the walls move at most [`MAX_WALL_STEP`] per step at (γ0, f)
/// with the world's Δt.
pub fn check_wall_step(
    world: &World,
    strain_amplitude: f64,
    frequency: f64,
) -> Result<(), ParamError> {
    non_negative("amplitude", strain_amplitude)?;
    in_range("frequency", frequency, 0.0, 1.0)?;
    let dt = world.params.numerics.dt;
    let per_product = 0.5 * world.lx * std::f64::consts::TAU * dt;
    let wall_step = strain_amplitude * frequency * per_product;
    if wall_step > MAX_WALL_STEP {
        return Err(ParamError::new(
            "amplitude",
            format!(
                "with frequency {frequency} and dt {dt} the walls would move {wall_step:.3} d0 per step (at most {MAX_WALL_STEP}): amplitude × frequency must be <= {:.3e} here",
                MAX_WALL_STEP / per_product
            ),
        ));
    }
    Ok(())
}

/// Checks that Δt is below the bound of the packing's contact network
/// ([`observe::network_dt_bound`]).
pub fn check_network_dt(world: &World) -> Result<(), ParamError> {
    let dt = world.params.numerics.dt;
    let (bound, grain, z) = observe::network_dt_bound(world);
    if dt >= bound {
        return Err(ParamError::new(
            "numerics.dt",
            format!(
                "must be below {bound:.4} for this packing (got {dt:.4}): grain {grain} (mass {:.2}, {z} contacts) has a mode this Δt does not resolve, so the moduli would be wrong without a blow-up",
                world.grains.mass(grain)
            ),
        ));
    }
    Ok(())
}

/// Starts the oscillatory shear at the current step with phase 0: the wall
/// amplitude is A = γ0 L_0 / 2 (L_0 = L_x) and Ω = 2π f. Refuses a drive
/// the integration cannot follow ([`check_wall_step`], [`check_network_dt`]).
pub fn start_shear(
    world: &mut World,
    strain_amplitude: f64,
    frequency: f64,
) -> Result<(), ParamError> {
    check_network_dt(world)?;
    start_shear_unguarded(world, strain_amplitude, frequency)
}

/// [`start_shear`] without the network Δt check, for the Δt scan that shows
/// what happens past it.
pub fn start_shear_unguarded(
    world: &mut World,
    strain_amplitude: f64,
    frequency: f64,
) -> Result<(), ParamError> {
    check_wall_step(world, strain_amplitude, frequency)?;
    let amplitude = 0.5 * strain_amplitude * world.lx;
    world.set_drive(amplitude, std::f64::consts::TAU * frequency, 0.0)
}
