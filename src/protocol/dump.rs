//! The JSON state dump of `granrheo run --dump`: every grain and every
//! contact at the final state, with the forces the contact law gives there.

use serde::Serialize;

use crate::sim::observe;
use crate::sim::world::World;

/// One grain.
#[derive(Clone, Debug, Serialize)]
pub struct GrainDump {
    /// Index.
    pub index: usize,
    /// x (wrapped into the box at the last neighbour rebuild only).
    pub x: f64,
    /// y.
    pub y: f64,
    /// vx.
    pub vx: f64,
    /// vy.
    pub vy: f64,
    /// Rotation angle θ.
    pub angle: f64,
    /// ω.
    pub omega: f64,
    /// Diameter.
    pub diameter: f64,
    /// Fixed (infinite mass).
    pub fixed: bool,
    /// Total contact force, x.
    pub fx: f64,
    /// Total contact force, y.
    pub fy: f64,
    /// Total contact torque.
    pub torque: f64,
}

/// One contact.
#[derive(Clone, Debug, Serialize)]
pub struct ContactDump {
    /// Lower disk index.
    pub i: usize,
    /// Higher disk index (≥ number of grains for a wall disk).
    pub j: usize,
    /// `grain` or `wall`.
    pub kind: &'static str,
    /// δ.
    pub overlap: f64,
    /// Signed normal force (positive = repulsive).
    pub normal_force: f64,
    /// Signed tangential force along t = ẑ × n.
    pub tangential_force: f64,
    /// Force on i, x.
    pub fx: f64,
    /// Force on i, y.
    pub fy: f64,
    /// Tangential history s after this evaluation.
    pub history: f64,
    /// The contact slides.
    pub sliding: bool,
}

/// The walls.
#[derive(Clone, Debug, Serialize)]
pub struct WallsDump {
    /// [bottom, top] wall lines.
    pub y: [f64; 2],
    /// y velocities.
    pub vy: [f64; 2],
    /// x offsets x_G.
    pub x_offset: [f64; 2],
    /// Pressure of the grains on each wall in the last step.
    pub pressure: [f64; 2],
    /// Disks per wall.
    pub disks_per_wall: usize,
}

/// The whole dump.
#[derive(Clone, Debug, Serialize)]
pub struct StateDump {
    /// granrheo version.
    pub version: &'static str,
    /// Steps taken.
    pub step: u64,
    /// t = step · Δt.
    pub time: f64,
    /// x period.
    pub lx: f64,
    /// Wall separation or y period.
    pub ly: f64,
    /// Walls, if any.
    pub walls: Option<WallsDump>,
    /// Kinetic energy.
    pub kinetic_energy: f64,
    /// Elastic energy of all contacts.
    pub elastic_energy: f64,
    /// Mean contacts per grain.
    pub coordination: f64,
    /// Grains.
    pub grains: Vec<GrainDump>,
    /// Contacts.
    pub contacts: Vec<ContactDump>,
}

/// Takes the dump of `world`.
pub fn dump(world: &World) -> StateDump {
    let g = &world.grains;
    let (force, torque) = observe::contact_totals(world);
    let ng = g.n_grains;
    let grains = (0..ng)
        .map(|i| GrainDump {
            index: i,
            x: g.pos[i].x,
            y: g.pos[i].y,
            vx: g.vel[i].x,
            vy: g.vel[i].y,
            angle: g.angle[i],
            omega: g.omega[i],
            diameter: g.diameter[i],
            fixed: !g.is_mobile(i),
            fx: force[i].x,
            fy: force[i].y,
            torque: torque[i],
        })
        .collect();
    let contacts = observe::contacts(world)
        .map(|c| ContactDump {
            i: c.i,
            j: c.j,
            kind: if c.j < ng { "grain" } else { "wall" },
            overlap: c.force.overlap,
            normal_force: c.force.normal,
            tangential_force: c.force.tangential,
            fx: c.force.force.x,
            fy: c.force.force.y,
            history: c.force.history,
            sliding: c.force.sliding,
        })
        .collect();
    let walls = world.walls.as_ref().map(|w| WallsDump {
        y: w.y,
        vy: w.vy,
        x_offset: w.x_offset,
        pressure: observe::wall_pressures(world),
        disks_per_wall: w.n_disks,
    });
    StateDump {
        version: crate::VERSION,
        step: world.step,
        time: world.time(),
        lx: world.lx,
        ly: world.height(),
        walls,
        kinetic_energy: observe::kinetic_energy(world),
        elastic_energy: observe::elastic_energy(world),
        coordination: observe::mean_coordination(world),
        grains,
        contacts,
    }
}
