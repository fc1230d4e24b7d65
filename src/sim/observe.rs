//! Read-only observables of a `World`. Between steps the world is exactly
//! the configuration the next force evaluation uses, so [`contacts`] returns
//! the very forces (bitwise) that the next step will apply.

use glam::DVec2;

use super::contact::{ContactForce, evaluate};
use super::forces::pair_state;
use super::walls::{BOTTOM, TOP};
use super::world::World;

/// One touching pair and its force.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Contact {
    /// Index in the pair list.
    pub pair: usize,
    /// Lower disk index.
    pub i: usize,
    /// Higher disk index (≥ `n_grains` for a wall disk).
    pub j: usize,
    /// Minimum-image r_i − r_j.
    pub rij: DVec2,
    /// The law's outcome.
    pub force: ContactForce,
}

/// Every current contact with the force the next step will apply, in pair
/// order.
pub fn contacts(world: &World) -> impl Iterator<Item = Contact> + '_ {
    let law = world.law();
    let frictional = !world.params.material.is_frictionless();
    let g = &world.grains;
    world
        .neighbors
        .pairs
        .iter()
        .enumerate()
        .filter_map(move |(k, p)| {
            let s = pair_state(p, &g.pos, &g.vel, &g.omega, &g.diameter);
            let f = if frictional {
                evaluate::<true>(&law, &s, p.history)
            } else {
                evaluate::<false>(&law, &s, p.history)
            }?;
            Some(Contact {
                pair: k,
                i: p.i as usize,
                j: p.j as usize,
                rij: s.rij,
                force: f,
            })
        })
}

/// Overlap δ of every listed pair that touches, with whether it involves a
/// wall disk or a fixed grain: (i, j, δ). Cheaper than [`contacts`].
fn overlaps(world: &World) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
    let g = &world.grains;
    world.neighbors.pairs.iter().filter_map(move |p| {
        let (i, j) = (p.i as usize, p.j as usize);
        let dij = 0.5 * (g.diameter[i] + g.diameter[j]);
        let r2 = (g.pos[i] - g.pos[j] + p.image).length_squared();
        (r2 < dij * dij).then(|| (i, j, dij - r2.sqrt()))
    })
}

/// The seed's V_n = (k_n/2) Σ_{i≠j} δ_ij² over ordered grain–grain pairs
/// (= k_n Σ_{i<j} δ²); wall-disk contacts excluded, as in the seed.
pub fn overlap_energy(world: &World) -> f64 {
    let ng = world.n_grains();
    let kn = world.params.material.normal_stiffness;
    kn * overlaps(world)
        .filter(|&(_, j, _)| j < ng)
        .map(|(_, _, d)| d * d)
        .sum::<f64>()
}

/// Elastic energy stored in all contacts, walls included:
/// Σ (k_n/2) δ² + (k_t/2) s².
pub fn elastic_energy(world: &World) -> f64 {
    let m = &world.params.material;
    let normal: f64 =
        overlaps(world).map(|(_, _, d)| d * d).sum::<f64>() * 0.5 * m.normal_stiffness;
    let tangential: f64 = world
        .neighbors
        .pairs
        .iter()
        .map(|p| p.history * p.history)
        .sum::<f64>()
        * 0.5
        * m.tangential_stiffness;
    normal + tangential
}

/// Translational plus rotational kinetic energy of the mobile grains.
pub fn kinetic_energy(world: &World) -> f64 {
    let g = &world.grains;
    (0..g.n_grains)
        .filter(|&i| g.is_mobile(i))
        .map(|i| {
            0.5 * g.vel[i].length_squared() / g.inv_mass[i]
                + 0.5 * g.omega[i] * g.omega[i] / g.inv_inertia[i]
        })
        .sum()
}

/// Contacts per grain: each grain–grain contact counts for both grains,
/// each grain–wall contact for its grain, divided by the number of grains.
pub fn mean_coordination(world: &World) -> f64 {
    let ng = world.n_grains();
    if ng == 0 {
        return 0.0;
    }
    let ends: usize = overlaps(world)
        .map(|(_, j, _)| if j < ng { 2 } else { 1 })
        .sum();
    ends as f64 / ng as f64
}

/// Area fraction φ = Σ π d²/4 / (L_x L_y) of the grains.
pub fn packing_fraction(world: &World) -> f64 {
    let g = &world.grains;
    let area: f64 = g.diameter[..g.n_grains]
        .iter()
        .map(|d| std::f64::consts::FRAC_PI_4 * d * d)
        .sum();
    area / (world.lx * world.height())
}

/// Pressure the grains exerted on [bottom, top] wall in the last step
/// (positive outward); NaN without walls.
pub fn wall_pressures(world: &World) -> [f64; 2] {
    world.walls.as_ref().map_or([f64::NAN; 2], |w| {
        [
            w.pressure_on(BOTTOM, world.lx),
            w.pressure_on(TOP, world.lx),
        ]
    })
}

/// Total momentum of the mobile grains.
pub fn momentum(world: &World) -> DVec2 {
    let g = &world.grains;
    (0..g.n_grains)
        .filter(|&i| g.is_mobile(i))
        .map(|i| g.vel[i] / g.inv_mass[i])
        .fold(DVec2::ZERO, |a, b| a + b)
}

/// Largest overlap over d_ij among current contacts (0 if none).
pub fn max_overlap_fraction(world: &World) -> f64 {
    let g = &world.grains;
    overlaps(world)
        .map(|(i, j, d)| d / (0.5 * (g.diameter[i] + g.diameter[j])))
        .fold(0.0, f64::max)
}

/// Total contact force and torque on every disk at the current state (what
/// the next step will apply), wall disks included.
pub fn contact_totals(world: &World) -> (Vec<DVec2>, Vec<f64>) {
    let g = &world.grains;
    let mut force = vec![DVec2::ZERO; g.len()];
    let mut torque = vec![0.0; g.len()];
    for c in contacts(world) {
        force[c.i] += c.force.force;
        force[c.j] -= c.force.force;
        torque[c.i] += c.force.torque_on(g.diameter[c.i]);
        torque[c.j] += c.force.torque_on(g.diameter[c.j]);
    }
    (force, torque)
}
