//! The parallel pass: the kernel's step (`sim::kernel`) on C chunks of the
//! grains at once, C = the rayon pool's threads, with the bits of the
//! serial step.
//!
//! Every disk k receives (Σ over pairs (·, k)) + (Σ over pairs (k, ·)), each
//! sum formed in pair order starting from zero, the second added only if k
//! owns pairs. The grains are split into C contiguous chunks (`partition`);
//! pairs are sorted by i, so a chunk owns one contiguous run of pairs. A
//! *cross pair* (i, k) has i and k in different chunks (i's chunk is the
//! earlier one); wall disks own no pairs and belong to no chunk.
//!
//! - Before the pass the stepping thread copies the boundary (`exchange`):
//!   the pre-step state of the halo grains (the k ends, for i's chunk), of
//!   the cross ends (the i ends, for k's chunk) and the cross pairs'
//!   histories. During the pass every chunk reads it and none writes it.
//! - The pass (rayon's join, recursive halving, `chunk`): each chunk first
//!   evaluates the cross pairs into its grains from the copy (their j-side
//!   terms come first in pair order), then walks its own pairs once with
//!   the kernel's pair loop: i's share summed in registers, j's share
//!   scattered into j when j is in the chunk, stored per pair otherwise
//!   (read back only for wall disks: a grain's chunk forms its own). Every
//!   grain of the chunk is then complete and the same task integrates
//!   them. A cross pair is evaluated twice, from the same inputs to the
//!   same bits; only i's chunk keeps its new history.
//! - Wall disks own no pairs: their sums are the j side only. A wall row
//!   whose pairs all lie in one chunk (the usual case) is that chunk's: it
//!   forms the disks' sums and the row's total in its task. Otherwise a
//!   disk is summed in the chunk holding all its pairs, or after the pass
//!   when they span chunks. Each chunk reads the wall disks from its own
//!   copy, written at the start of its task from the rows' motion.
//!
//! No task writes what another reads. The sums and their order do not
//! depend on C, so neither do the bits; one chunk is the kernel's own
//! serial walk.

mod chunk;
mod exchange;
mod partition;
#[cfg(test)]
mod tests;

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use glam::DVec2;

use super::contact::ContactLaw;
use super::grains::Grains;
use super::kernel::{BUDGET_BLOCK, PairForce, StepConstants, StepFlags, j_side_sum};
use super::neighbors::NeighborList;
use super::walls::{WallMotion, row_force};
use chunk::{ChunkOutcome, PassChunk, PassInputs, RowOut, pass_one};
use exchange::Exports;

pub(crate) use partition::{Partition, check_pair_tables, fit_len, headroom};

/// The threads a parallel pass may use: those of the rayon pool it runs in.
pub(crate) fn threads() -> usize {
    rayon::current_num_threads()
}

/// The machine's cores (asked once: the query reads files on Linux).
pub fn cores() -> usize {
    static CORES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *CORES.get_or_init(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Buffers of the kernels, kept between steps so that the step loop does not
/// allocate.
#[derive(Debug, Default)]
pub struct Scratch {
    /// Per pair whose j lies beyond its chunk: the force, read back for the
    /// wall disks' sums (the other entries are written and not read).
    pub pair_force: Vec<PairForce>,
    /// The boundary between the chunks, copied before each pass.
    pub exports: Exports,
    /// Per block of [`BUDGET_BLOCK`] grains, the energy their pairs (k, ·)
    /// dissipated this step: [normal dashpot, tangential (sticking), Coulomb
    /// sliding, spring energy forgotten when a contact opens] (budget runs
    /// only). Each grain's sums are added to its block in grain order by the
    /// chunk that holds the block, so that the step's books (the blocks in
    /// order) are the same bits for any chunking and no core reads another's
    /// grains.
    pub dissipation: Vec<[f64; 4]>,
    /// Per homed wall disk (see `Partition::homed_walls`): its force and
    /// torque, formed by its chunk.
    pub homed_force: Vec<(DVec2, f64)>,
    /// The contact force on each wall row (bottom, top) this step.
    pub row_force: [DVec2; 2],
    /// Per chunk, its copy of the wall disks' positions (all of them, in
    /// order; it writes those of the rows it may meet at the start of its
    /// task).
    pub wall_copy_pos: Vec<DVec2>,
    /// See `wall_copy_pos`.
    pub wall_copy_vel: Vec<DVec2>,
    /// The current chunking.
    pub partition: Partition,
    /// Per chunk, the time from the start of this step's pass to the
    /// chunk's end (nanoseconds), for load balancing.
    pub chunk_end_nanos: Vec<AtomicU64>,
    /// Those times over the steps since the last rebalance, chunk by chunk
    /// (`BALANCE_INTERVAL` per chunk).
    pub end_samples: Vec<u32>,
    /// Steps since the last rebalance.
    pub steps_since_balance: u32,
    /// The list and disk counts (rebuilds, grains, disks) whose pair tables
    /// the serial kernel has checked.
    pub serial_tables_checked: Option<(u64, usize, usize)>,
}

impl Scratch {
    /// One block of the energy books per [`BUDGET_BLOCK`] of `n_grains`
    /// (resized only when the grain count changes).
    pub fn fit_dissipation(&mut self, n_grains: usize) {
        let blocks = n_grains.div_ceil(BUDGET_BLOCK);
        if self.dissipation.len() != blocks {
            self.dissipation.resize(blocks, [0.0; 4]);
        }
    }
}

impl Clone for Scratch {
    /// A clone starts its own timing afresh.
    fn clone(&self) -> Self {
        Self {
            pair_force: self.pair_force.clone(),
            exports: Exports::default(),
            dissipation: self.dissipation.clone(),
            homed_force: self.homed_force.clone(),
            row_force: self.row_force,
            wall_copy_pos: self.wall_copy_pos.clone(),
            wall_copy_vel: self.wall_copy_vel.clone(),
            // A clone's buffers hold their lengths only: partitioned afresh
            // at its first step, it reserves what its rebalances need.
            partition: Partition {
                key: Default::default(),
                ..self.partition.clone()
            },
            chunk_end_nanos: Vec::new(),
            end_samples: Vec::new(),
            steps_since_balance: 0,
            serial_tables_checked: None,
        }
    }
}

/// Steps between two load-balance adjustments of a parallel partition.
const BALANCE_INTERVAL: u32 = 128;

/// Runs the pass on chunks `c0..c1` (recursive halving with `rayon::join`).
fn pass_chunks<const FRICTION: bool, const BUDGET: bool>(
    inp: &PassInputs,
    c0: usize,
    c1: usize,
    chunk: PassChunk,
) -> ChunkOutcome {
    if c1 - c0 == 1 {
        let outcome = run_chunk::<FRICTION, BUDGET>(inp, c0, chunk);
        if let Some(t) = inp.chunk_end_nanos.get(c0) {
            t.store(outcome.end_nanos, Ordering::Relaxed);
        }
        return outcome;
    }
    let cm = (c0 + c1) / 2;
    let (a, b) = chunk.split(cm, inp);
    let (x, y) = rayon::join(
        || pass_chunks::<FRICTION, BUDGET>(inp, c0, cm, a),
        || pass_chunks::<FRICTION, BUDGET>(inp, cm, c1, b),
    );
    x | y
}

/// Chunk c's pass, with its finishing time for the load balance.
fn run_chunk<const FRICTION: bool, const BUDGET: bool>(
    inp: &PassInputs,
    c: usize,
    chunk: PassChunk,
) -> ChunkOutcome {
    debug_assert_eq!(chunk.chunk, c);
    let outcome = pass_one::<FRICTION, BUDGET>(inp, chunk);
    ChunkOutcome {
        end_nanos: inp.started.elapsed().as_nanos() as u64,
        ..outcome
    }
}

/// Copies the boundary between the chunks, then borrows the pass's inputs
/// and its one chunk of every grain (to be split) from the grains, the list
/// and the scratch. The grains must not be empty.
fn pass_setup<'a, const BUDGET: bool>(
    law: &'a ContactLaw,
    walls: WallMotion<'a>,
    (g, nl, scratch): (&'a mut Grains, &'a mut NeighborList, &'a mut Scratch),
    constants: &StepConstants,
) -> (PassInputs<'a>, PassChunk<'a>) {
    let (ng, n) = (g.n_grains, g.len());
    let n_disks = (n - ng) / 2;
    let state = (&g.pos[..ng], &g.vel[..ng], &g.omega[..ng]);
    scratch.exports.copy(&scratch.partition, state, &nl.pairs);
    let Scratch {
        pair_force,
        exports,
        dissipation,
        homed_force,
        wall_copy_pos,
        wall_copy_vel,
        partition,
        chunk_end_nanos,
        ..
    } = scratch;
    // Every per-disk array is sliced to n, so that the unchecked reads
    // of disk indices < n stay inside them.
    let (force, wall_force) = g.force[..n].split_at_mut(ng);
    let (torque, wall_torque) = g.torque[..n].split_at_mut(ng);
    let inp = PassInputs {
        law,
        diameter: &g.diameter[..n],
        inv_mass: &g.inv_mass,
        inv_inertia: &g.inv_inertia,
        ref_pos: &nl.ref_pos,
        part: partition,
        // Sliced, so that the pass's unchecked reads of it (grains j <
        // n_grains) stay inside it whatever resized it.
        shadow: &exports.shadow[..ng],
        exports,
        n_grains: ng,
        walls,
        pair_start: &nl.pair_start,
        j_start: &nl.j_start,
        j_pairs: &nl.j_pairs,
        started: Instant::now(),
        chunk_end_nanos,
        constants: *constants,
    };
    let (bottom_force, top_force) = wall_force.split_at_mut(n_disks);
    let (bottom_torque, top_torque) = wall_torque.split_at_mut(n_disks);
    let row_home = partition.row_home;
    let rows = [(0, bottom_force, bottom_torque), (1, top_force, top_torque)].map(
        |(side, force, torque)| {
            row_home[side].map(|_| RowOut {
                first: ng + side * n_disks,
                force,
                torque,
            })
        },
    );
    let chunk = PassChunk {
        chunk: 0,
        first: 0,
        pos: &mut g.pos[..ng],
        vel: &mut g.vel[..ng],
        angle: &mut g.angle[..ng],
        omega: &mut g.omega[..ng],
        force,
        torque,
        dissipation: if BUDGET { dissipation } else { &mut [] },
        pairs: &mut nl.pairs,
        out: pair_force,
        homed: &partition.homed_walls,
        homed_out: homed_force,
        rows,
        wall_pos: wall_copy_pos,
        wall_vel: wall_copy_vel,
    };
    (inp, chunk)
}

/// Contact forces and grain integration for one step with `chunks` chunks,
/// the bits of [`kernel::forces_and_integrate`](crate::sim::kernel::forces_and_integrate). Fills `force` and `torque` of every disk, wall disks
/// included, and `scratch.row_force` with each wall row's total (as
/// [`row_force`] forms it). The wall disks are where `walls` puts them.
pub fn forces_and_integrate<const FRICTION: bool, const BUDGET: bool>(
    law: &ContactLaw,
    walls: WallMotion,
    g: &mut Grains,
    nl: &mut NeighborList,
    scratch: &mut Scratch,
    chunks: usize,
    constants: &StepConstants,
) -> StepFlags {
    let ng = g.n_grains;
    let n = g.len();
    let chunks = chunks.clamp(1, ng.max(1));
    let repartitioned = if scratch.partition.key != (nl.rebuilds, chunks, ng, n) {
        check_pair_tables(nl, ng, n);
        scratch.partition.build(nl, ng, n, chunks);
        true
    } else if chunks > 1 && scratch.steps_since_balance >= BALANCE_INTERVAL {
        scratch.rebalance(nl, ng, n);
        true
    } else {
        false
    };
    if repartitioned {
        let part = &scratch.partition;
        scratch.exports.fit(part, ng, nl.pairs.len());
        fit_len(&mut scratch.homed_force, part.homed_walls.len(), n - ng);
    }
    let copies = chunks * (n - ng);
    if scratch.wall_copy_pos.len() != copies {
        // Only when the chunk or disk count changes.
        scratch.wall_copy_pos.resize(copies, DVec2::ZERO);
        scratch.wall_copy_vel.resize(copies, DVec2::ZERO);
    }
    if scratch.chunk_end_nanos.len() != chunks {
        scratch.chunk_end_nanos = (0..chunks).map(|_| AtomicU64::new(0)).collect();
        scratch.end_samples = vec![0; chunks * BALANCE_INTERVAL as usize];
        scratch.steps_since_balance = 0;
    }
    scratch.steps_since_balance += 1;
    let np = nl.pairs.len();
    scratch.pair_force.resize(np, PairForce::default());
    if BUDGET {
        // Zeroed by each chunk in its task.
        scratch.fit_dissipation(ng);
    }

    let mut outcome = ChunkOutcome::default();
    let n_disks = (n - ng) / 2;
    assert!(
        walls.n_disks == n_disks && walls.base_x.len() == n - ng,
        "the walls do not match the wall disks"
    );
    if ng > 0 {
        let (inp, chunk) = pass_setup::<BUDGET>(law, walls, (g, nl, scratch), constants);
        outcome = pass_chunks::<FRICTION, BUDGET>(&inp, 0, chunks, chunk);
    }

    // This step's chunk times, for the next rebalance.
    let per_chunk = BALANCE_INTERVAL as usize;
    let step = scratch.steps_since_balance as usize - 1;
    if chunks > 1 && step < per_chunk {
        for (c, t) in scratch.chunk_end_nanos.iter().enumerate() {
            let nanos = t.load(Ordering::Relaxed).clamp(1, u64::from(u32::MAX));
            scratch.end_samples[c * per_chunk + step] = nanos as u32;
        }
    }
    // The wall disks (moved by the walls, not here).
    let homed = scratch.partition.homed_walls.iter();
    for (&k, &(f, t)) in homed.zip(&scratch.homed_force) {
        g.force[k as usize] = f;
        g.torque[k as usize] = t;
    }
    // Wall disks own no pairs: their sum is the j side alone.
    for &k in &scratch.partition.shared_walls {
        let k = k as usize;
        let run = &nl.j_pairs[nl.j_start[k] as usize..nl.j_start[k + 1] as usize];
        let (f, t) = j_side_sum::<FRICTION>(run, |e| scratch.pair_force[e], g.diameter[k]);
        g.force[k] = f;
        g.torque[k] = t;
    }
    for side in [0, 1] {
        let disks = ng + side * n_disks..ng + (side + 1) * n_disks;
        if ng == 0 {
            // No pass, no contacts.
            g.force[disks.clone()].fill(DVec2::ZERO);
            g.torque[disks.clone()].fill(0.0);
        }
        scratch.row_force[side] =
            outcome.row_force[side].unwrap_or_else(|| row_force(&g.force[disks]));
    }
    outcome.flags
}
