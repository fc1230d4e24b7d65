//! Filling a [`Frame`] from a world: only what the request asks for, into
//! buffers that keep their capacity from frame to frame.

use super::message::{Chain, Frame, FrameRequest};
use crate::protocol::fabric::FabricHistogram;
use crate::sim::observe::{self, StressContacts};
use crate::sim::world::World;

/// Bins of the fabric sent with frames.
pub const FRAME_FABRIC_BINS: usize = 36;

/// Refills `frame` with the state of `world`. `time`, `phase` and `strain`
/// are the rheometer's clock.
pub fn fill_frame(world: &World, request: FrameRequest, clock: (f64, f64, f64), frame: &mut Frame) {
    let g = &world.grains;
    let ng = world.n_grains();
    let lx = world.lx;
    frame.step = world.step;
    (frame.time, frame.phase, frame.strain) = clock;
    frame.lx = lx;
    frame.request = Some(request);
    match &world.walls {
        Some(w) => {
            frame.wall_y = w.y;
            frame.wall_x = w.x_offset;
            frame.wall_disk_diameter = world.params.walls.disk_diameter;
            frame.wall_base_x.clear();
            frame.wall_base_x.extend(w.base_x.iter().map(|&x| x as f32));
        }
        None => {
            frame.wall_y = [f64::NAN; 2];
            frame.wall_x = [0.0; 2];
            frame.wall_base_x.clear();
        }
    }
    frame.positions.clear();
    frame.positions.extend(g.pos[..ng].iter().map(|p| {
        let x = p.x - lx * (p.x / lx).floor();
        [x as f32, p.y as f32]
    }));
    frame.radii.clear();
    frame
        .radii
        .extend(g.diameter[..ng].iter().map(|&d| (0.5 * d) as f32));
    frame.angles.clear();
    frame.angles.extend(g.angle[..ng].iter().map(|&a| a as f32));
    frame.omegas.clear();
    frame.omegas.extend(g.omega[..ng].iter().map(|&w| w as f32));

    frame.chains.clear();
    frame.max_normal_force = 0.0;
    frame.mean_normal_force = 0.0;
    if request.chains {
        let mut sum = 0.0f64;
        for c in observe::contacts(world) {
            let i = c.i;
            let pi = frame.positions[i];
            // r_j = r_i − r_ij on the minimum image next to i.
            let to = [pi[0] - c.rij.x as f32, pi[1] - c.rij.y as f32];
            let fnorm = c.force.normal.abs() as f32;
            sum += f64::from(fnorm);
            frame.max_normal_force = frame.max_normal_force.max(fnorm);
            frame.chains.push(Chain {
                i: i as u32,
                j: c.j as u32,
                from: pi,
                to,
                normal_force: fnorm,
                tangential_force: c.force.tangential as f32,
                sliding: c.force.sliding,
                wall: c.j >= ng,
            });
        }
        if !frame.chains.is_empty() {
            frame.mean_normal_force = (sum / frame.chains.len() as f64) as f32;
        }
    }
    frame.contacts.clear();
    frame.rattler.clear();
    if request.network {
        let (_, counts, rattler) = observe::network_per_grain(world);
        frame
            .contacts
            .extend(counts.iter().map(|&c| c.min(u32::from(u16::MAX)) as u16));
        frame.rattler.extend_from_slice(&rattler);
    }
    frame.zeta_n.clear();
    if request.fabric {
        let mut h = FabricHistogram::new(FRAME_FABRIC_BINS);
        h.add_world(world, StressContacts::GrainGrain);
        frame.zeta_n.extend_from_slice(&h.fabric().zeta_n);
    }
}

/// An upper bound of a recording's size before compression: per frame N
/// positions, angles and ω, and ~z N/2 chains; per sample 14 scalars.
pub fn estimate_bytes(
    grains: usize,
    contacts_per_grain: f64,
    frames: u64,
    samples: u64,
    chains: bool,
) -> u64 {
    let per_grain = 8 + 8 + 8;
    // Segment, radius, class, overhead; then f_n, f_t, i, j, sliding.
    let per_chain = 16 + 4 + 2 + 8 + 17;
    let chains_n = if chains {
        (contacts_per_grain * grains as f64 * 0.5) as u64
    } else {
        0
    };
    let frame = grains as u64 * per_grain + chains_n * per_chain + 400;
    let sample = 14 * (8 + 16 + 40);
    frames * frame + samples * sample
}
