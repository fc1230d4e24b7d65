//! Read-only observables of a `World`. Between steps the world is exactly
//! the configuration the next force evaluation uses, so [`contacts`] returns
//! the very forces (bitwise) that the next step will apply.

use glam::DVec2;

use super::contact::{ContactForce, evaluate, separation_squared};
use super::kernel::pair_state;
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
        let r2 = separation_squared(g.pos[i] - g.pos[j] + p.image);
        (r2 < dij * dij).then(|| (i, j, dij - r2.sqrt()))
    })
}

/// The paper's V_n = (k_n/2) Σ_{i≠j} δ_ij² over ordered grain–grain pairs
/// (= k_n Σ_{i<j} δ²); wall-disk contacts excluded, as in the paper.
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

/// Which contacts the stress sums over.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StressContacts {
    /// Grain–grain contacts only (the choice of docs/model.md).
    #[default]
    GrainGrain,
    /// Grain–grain and grain–wall contacts.
    WithWalls,
}

/// The contact stress tensor and the coupled (antisymmetric) stress.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stress {
    /// σ_xx.
    pub xx: f64,
    /// σ_yy.
    pub yy: f64,
    /// σ_xy = σ_yx (the shear stress).
    pub xy: f64,
    /// R = (1/A) Σ (x_ij f_y − y_ij f_x).
    pub coupled: f64,
}

impl Stress {
    /// P_int = −(σ_xx + σ_yy)/2 (compression positive).
    pub fn pressure(&self) -> f64 {
        -0.5 * (self.xx + self.yy)
    }
}

/// σ_αβ = −(1/(2 L_x L_y)) Σ (x_α f_β + x_β f_α) over the chosen contacts,
/// with x = r_i − r_j and f the force on i (compression negative), and the
/// coupled stress R, at the current state.
pub fn stress(world: &World, which: StressContacts) -> Stress {
    let ng = world.n_grains();
    let area = world.lx * world.height();
    let mut s = Stress::default();
    for c in contacts(world) {
        if c.j >= ng && which == StressContacts::GrainGrain {
            continue;
        }
        let (x, f) = (c.rij, c.force.force);
        s.xx += x.x * f.x;
        s.yy += x.y * f.y;
        s.xy += 0.5 * (x.x * f.y + x.y * f.x);
        s.coupled += x.x * f.y - x.y * f.x;
    }
    Stress {
        xx: -s.xx / area,
        yy: -s.yy / area,
        xy: -s.xy / area,
        coupled: s.coupled / area,
    }
}

/// Counts of the contact network at the current state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Network {
    /// Touching pairs (grain–grain and grain–wall).
    pub contacts: usize,
    /// Of which sliding (|f_t| = μ|f_n|).
    pub sliding: usize,
    /// Mean contacts per grain (see [`mean_coordination`]).
    pub coordination: f64,
    /// Grains left after removing rattlers: repeatedly drop grains with
    /// fewer than 2 contacts (3 when frictionless) among the remaining grains
    /// and the walls.
    pub non_rattlers: usize,
    /// Mean contacts per non-rattler grain.
    pub coordination_non_rattlers: f64,
}

/// The contact network's counts, rattlers removed as in [`Network`].
pub fn network(world: &World) -> Network {
    network_per_grain(world).0
}

/// [`network`] with, per grain, its contact count (walls included) and
/// whether it is a rattler.
pub fn network_per_grain(world: &World) -> (Network, Vec<u32>, Vec<bool>) {
    let ng = world.n_grains();
    let mut count = vec![0u32; ng];
    let mut links: Vec<(usize, usize)> = Vec::new();
    let mut sliding = 0;
    let mut contacts_n = 0;
    for c in contacts(world) {
        contacts_n += 1;
        sliding += usize::from(c.force.sliding);
        if c.i < ng {
            count[c.i] += 1;
        }
        if c.j < ng {
            count[c.j] += 1;
            links.push((c.i, c.j));
        }
    }
    let ends: u32 = count.iter().sum();
    let min = if world.params.material.is_frictionless() {
        3
    } else {
        2
    };
    // Adjacency of grain–grain links, then peel grains below `min`.
    let mut start = vec![0usize; ng + 1];
    for &(a, b) in &links {
        start[a + 1] += 1;
        start[b + 1] += 1;
    }
    for k in 0..ng {
        start[k + 1] += start[k];
    }
    let mut fill = start.clone();
    let mut adjacent = vec![0usize; start[ng]];
    for &(a, b) in &links {
        adjacent[fill[a]] = b;
        fill[a] += 1;
        adjacent[fill[b]] = a;
        fill[b] += 1;
    }
    let contacts_per_grain = count.clone();
    let mut alive: Vec<bool> = (0..ng).map(|i| world.grains.is_mobile(i)).collect();
    let mut queue: Vec<usize> = (0..ng).filter(|&i| alive[i] && count[i] < min).collect();
    while let Some(i) = queue.pop() {
        if !alive[i] {
            continue;
        }
        alive[i] = false;
        for &k in &adjacent[start[i]..start[i + 1]] {
            if alive[k] {
                count[k] -= 1;
                if count[k] < min {
                    queue.push(k);
                }
            }
        }
    }
    let non_rattlers = alive.iter().filter(|&&a| a).count();
    let nr_ends: u32 = (0..ng).filter(|&i| alive[i]).map(|i| count[i]).sum();
    let net = Network {
        contacts: contacts_n,
        sliding,
        coordination: if ng > 0 {
            f64::from(ends) / ng as f64
        } else {
            0.0
        },
        non_rattlers,
        coordination_non_rattlers: if non_rattlers > 0 {
            f64::from(nr_ends) / non_rattlers as f64
        } else {
            0.0
        },
    };
    let rattler = alive.iter().map(|a| !a).collect();
    (net, contacts_per_grain, rattler)
}

/// The Δt bound of the contact network: for each grain, the oscillator
/// bound of its tangential mode (inverse mass 3/m, translation plus
/// rotation) and of its normal mode against all z_i of its contacts at
/// once, k and ξ summed over them. A grain with many contacts is z_i times
/// stiffer and more damped than the single contact of
/// [`super::params::stable_dt_bound`]; above this bound its explicit damping
/// overshoots, and the moduli and the energy books go wrong without a
/// blow-up (`bench stability`, 400 grains at P̂ = 1e-3, docs/performance.md:
/// the books close at Δt = 0.057 and miss by 98 % at 0.065, where this
/// bound is 0.064).
/// Returns (bound, grain, contacts).
pub fn network_dt_bound(world: &World) -> (f64, usize, usize) {
    let (_, z, _) = network_per_grain(world);
    let m = &world.params.material;
    let frictional = !m.is_frictionless();
    let mut best = (f64::INFINITY, 0, 0);
    for (i, &zi) in z.iter().enumerate() {
        if zi == 0 || !world.grains.is_mobile(i) {
            continue;
        }
        let per_mass = f64::from(zi) / world.grains.mass(i);
        let mut bound = super::params::oscillator_dt_bound(
            m.normal_stiffness * per_mass,
            m.normal_damping * per_mass,
        );
        if frictional {
            bound = bound.min(super::params::oscillator_dt_bound(
                3.0 * m.tangential_stiffness * per_mass,
                3.0 * m.tangential_damping * per_mass,
            ));
        }
        if bound < best.0 {
            best = (bound, i, zi as usize);
        }
    }
    best
}
