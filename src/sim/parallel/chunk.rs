//! One chunk's task in a pass: the cross pairs into it, the kernel's pair
//! loop over its own pairs (with the wall disks and halo grains as its far
//! ends), the integration of its grains and the sums of its wall disks.

use std::sync::atomic::AtomicU64;
use std::time::Instant;

use glam::DVec2;

use super::exchange::{Exports, Kinematics};
use super::partition::Partition;
use crate::sim::contact::{ContactLaw, PairState, evaluate};
use crate::sim::kernel::{
    BUDGET_BLOCK, FarEnds, PairForce, PairSums, Run, StepConstants, StepFlags, at, at_mut, at_ref,
    integrate, j_side_sum, pair_loop,
};
use crate::sim::neighbors::Pair;
use crate::sim::walls::{WallMotion, row_force};

/// Shared read-only inputs of the pass.
#[derive(Clone, Copy)]
pub(super) struct PassInputs<'a> {
    pub(super) law: &'a ContactLaw,
    pub(super) diameter: &'a [f64],
    pub(super) inv_mass: &'a [f64],
    pub(super) inv_inertia: &'a [f64],
    pub(super) ref_pos: &'a [DVec2],
    /// The chunking (bounds, cross pairs, what each chunk exports).
    pub(super) part: &'a Partition,
    /// `exports.shadow` sliced to the grain count, where the pair loop
    /// reads it unchecked.
    pub(super) shadow: &'a [Kinematics],
    /// The boundary, copied before the pass.
    pub(super) exports: &'a Exports,
    /// Grains (the wall disks follow).
    pub(super) n_grains: usize,
    /// Where the wall disks are: the pass computes them from their rows.
    pub(super) walls: WallMotion<'a>,
    pub(super) pair_start: &'a [u32],
    pub(super) j_start: &'a [u32],
    pub(super) j_pairs: &'a [u32],
    pub(super) constants: StepConstants,
    /// Start of the pass and where each chunk books its end time.
    pub(super) started: Instant,
    pub(super) chunk_end_nanos: &'a [AtomicU64],
}

/// The per-chunk mutable slices of the pass.
pub(super) struct PassChunk<'a> {
    /// First chunk index.
    pub(super) chunk: usize,
    pub(super) first: usize,
    pub(super) pos: &'a mut [DVec2],
    pub(super) vel: &'a mut [DVec2],
    pub(super) angle: &'a mut [f64],
    pub(super) omega: &'a mut [f64],
    pub(super) force: &'a mut [DVec2],
    pub(super) torque: &'a mut [f64],
    /// The chunk's blocks of the dissipation (its first grain starts one).
    pub(super) dissipation: &'a mut [[f64; 4]],
    pub(super) pairs: &'a mut [Pair],
    pub(super) out: &'a mut [PairForce],
    pub(super) homed: &'a [u32],
    pub(super) homed_out: &'a mut [(DVec2, f64)],
    /// The wall rows whose home this chunk is (`Partition::row_home`).
    pub(super) rows: [Option<RowOut<'a>>; 2],
    /// The chunk's own copy of the wall disks' positions and velocities
    /// (`Scratch::wall_copy_pos`, `wall_copy_vel`), of the rows it may have
    /// pairs with.
    pub(super) wall_pos: &'a mut [DVec2],
    /// See `wall_pos`.
    pub(super) wall_vel: &'a mut [DVec2],
}

/// A wall row's disks' entries in the force and torque arrays, for the
/// chunk that forms them.
pub(super) struct RowOut<'a> {
    /// The row's first disk.
    pub(super) first: usize,
    pub(super) force: &'a mut [DVec2],
    pub(super) torque: &'a mut [f64],
}

impl PassChunk<'_> {
    /// Splits off the grains from `at` (absolute index) and their pairs.
    pub(super) fn split(self, at_chunk: usize, inp: &PassInputs) -> (Self, Self) {
        let at = inp.part.bounds[at_chunk];
        let g = at - self.first;
        let p = (inp.pair_start[at] - inp.pair_start[self.first]) as usize;
        let homed_bounds = &inp.part.homed_bounds;
        let h = homed_bounds[at_chunk] - homed_bounds[self.chunk];
        let (ha, hb) = self.homed.split_at(h);
        let (hoa, hob) = self.homed_out.split_at_mut(h);
        let (pa, pb) = self.pos.split_at_mut(g);
        let (va, vb) = self.vel.split_at_mut(g);
        let (aa, ab) = self.angle.split_at_mut(g);
        let (wa, wb) = self.omega.split_at_mut(g);
        let (fa, fb) = self.force.split_at_mut(g);
        let (ta, tb) = self.torque.split_at_mut(g);
        // Empty when the energy budget is off.
        let (da, db) = if self.dissipation.is_empty() {
            Default::default()
        } else {
            // `at` starts a block, or ends the grains (and the last one).
            debug_assert!(at.is_multiple_of(BUDGET_BLOCK) || at == inp.n_grains);
            let blocks = at.div_ceil(BUDGET_BLOCK) - self.first.div_ceil(BUDGET_BLOCK);
            self.dissipation.split_at_mut(blocks)
        };
        let (qa, qb) = self.pairs.split_at_mut(p);
        let (oa, ob) = self.out.split_at_mut(p);
        let nw = inp.walls.base_x.len();
        let at_copy = (at_chunk - self.chunk) * nw;
        let (wpa, wpb) = self.wall_pos.split_at_mut(at_copy);
        let (wva, wvb) = self.wall_vel.split_at_mut(at_copy);
        let (mut ra, mut rb) = ([None, None], [None, None]);
        for (side, row) in self.rows.into_iter().enumerate() {
            if inp.part.row_home[side].is_some_and(|c| c >= at_chunk) {
                rb[side] = row;
            } else {
                ra[side] = row;
            }
        }
        let a = Self {
            chunk: self.chunk,
            homed: ha,
            homed_out: hoa,
            first: self.first,
            pos: pa,
            vel: va,
            angle: aa,
            omega: wa,
            force: fa,
            torque: ta,
            dissipation: da,
            pairs: qa,
            out: oa,
            rows: ra,
            wall_pos: wpa,
            wall_vel: wva,
        };
        let b = Self {
            chunk: at_chunk,
            homed: hb,
            homed_out: hob,
            first: at,
            pos: pb,
            vel: vb,
            angle: ab,
            omega: wb,
            force: fb,
            torque: tb,
            dissipation: db,
            pairs: qb,
            out: ob,
            rows: rb,
            wall_pos: wpb,
            wall_vel: wvb,
        };
        (a, b)
    }
}

/// What a chunk's task found and formed.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct ChunkOutcome {
    pub(super) flags: StepFlags,
    /// The contact force on each wall row whose home the chunk is.
    pub(super) row_force: [Option<DVec2>; 2],
    /// When the chunk ended, from the start of the pass (ns; for the load
    /// balance, not combined by `|`).
    pub(super) end_nanos: u64,
}

impl std::ops::BitOr for ChunkOutcome {
    type Output = Self;
    fn bitor(self, o: Self) -> Self {
        let [a, b] = self.row_force;
        Self {
            flags: self.flags | o.flags,
            row_force: [a.or(o.row_force[0]), b.or(o.row_force[1])],
            end_nanos: 0,
        }
    }
}

/// The j-side terms of the cross pairs into chunk `c`, from the earlier
/// chunks' exports: they precede the chunk's own pairs in pair order, so
/// they come first. The force is the one i's chunk computes for the same
/// pair.
#[inline(always)]
pub(super) fn cross_terms<const FRICTION: bool>(
    inp: &PassInputs,
    c: usize,
    first: usize,
    (pos, vel, omega): (&[DVec2], &[DVec2], &[f64]),
    (force, torque): (&mut [DVec2], &mut [f64]),
) {
    let Some(range) = inp.part.cross_bounds.get(c..=c + 1) else {
        return;
    };
    for x in &inp.part.cross[range[0]..range[1]] {
        let k = x.k as usize;
        // k lies in the chunk (`Partition::build`).
        let lk = k - first;
        let end = inp.exports.end_state[x.end as usize];
        let (pos_i, vel_i, omega_i) = (end.pos, end.vel, end.omega);
        let history = inp.exports.cross_history[x.history as usize];
        let s = PairState {
            rij: pos_i - at(pos, lk) + x.image,
            di: inp.diameter[x.i as usize],
            dj: at(inp.diameter, k),
            dv: vel_i - at(vel, lk),
            wi: omega_i,
            wj: at(omega, lk),
        };
        if let Some(r) = evaluate::<FRICTION>(inp.law, &s, history) {
            *at_mut(force, lk) -= r.force;
            if FRICTION {
                *at_mut(torque, lk) -= 0.5 * s.dj * r.tangential;
            }
        }
    }
}

/// What a chunk's pair loop meets beyond its grains: wall disks, from the
/// chunk's own copy of them (they do not turn), and with `HALO` the grains
/// of later chunks, from their export; the forces of those pairs go to
/// `out` (read back only for the wall disks: a grain's chunk forms its
/// own).
struct ChunkFar<'a, const HALO: bool> {
    n_grains: usize,
    wall_pos: &'a [DVec2],
    wall_vel: &'a [DVec2],
    /// By grain, the halo grains' exports (sliced to the grain count).
    shadow: &'a [Kinematics],
    /// The walk's pairs' forces, by its pair index.
    out: &'a mut [PairForce],
}

impl<'a> ChunkFar<'a, false> {
    /// The same far ends, halo grains included.
    fn with_halo(self) -> ChunkFar<'a, true> {
        let Self {
            n_grains,
            wall_pos,
            wall_vel,
            shadow,
            out,
        } = self;
        ChunkFar {
            n_grains,
            wall_pos,
            wall_vel,
            shadow,
            out,
        }
    }
}

impl<const HALO: bool> FarEnds for ChunkFar<'_, HALO> {
    #[inline(always)]
    fn kinematics(&self, j: usize) -> (DVec2, DVec2, f64) {
        if j >= self.n_grains {
            // w < n - n_grains = wall_pos.len() (the pair tables).
            // (Computing them here from the rows, rather than reading them,
            // costs the loop 4 % on one thread: it is compiled worse.)
            let w = j - self.n_grains;
            (at(self.wall_pos, w), at(self.wall_vel, w), 0.0)
        } else if HALO {
            // A grain beyond the chunk is a halo grain (`Partition::build`);
            // j < n_grains = shadow.len().
            let k = at_ref(self.shadow, j);
            (k.pos, k.vel, k.omega)
        } else {
            // The walk stops before the first pair with a halo j.
            unreachable!("a pair reaches grain {j} beyond its chunk before the halo pairs")
        }
    }

    #[inline(always)]
    fn take(&mut self, k: usize, f: PairForce) {
        self.out[k] = f;
    }
}

/// One chunk: the cross pairs into it, one walk over its own pairs (those
/// with a halo j last, the only ones that read the exports), then the
/// integration of its grains and the sums of its wall disks.
#[inline(never)]
pub(super) fn pass_one<const FRICTION: bool, const BUDGET: bool>(
    inp: &PassInputs,
    c: PassChunk,
) -> ChunkOutcome {
    let PassChunk {
        chunk,
        first,
        pos,
        vel,
        angle,
        omega,
        force,
        torque,
        dissipation,
        pairs,
        out,
        homed,
        homed_out,
        rows,
        wall_pos,
        wall_vel,
    } = c;

    let pair0 = inp.pair_start[first] as usize;
    force.fill(DVec2::ZERO);
    torque.fill(0.0);
    if BUDGET {
        dissipation.fill([0.0; 4]);
    }
    let nw = inp.walls.base_x.len();
    let (wall_pos, wall_vel) = (&mut wall_pos[..nw], &mut wall_vel[..nw]);
    // The wall disks this chunk may meet, where their rows put them, in a
    // copy of its own (the disk arrays are not the chunk's to read).
    for side in [0, 1] {
        if inp.part.row_home[side].is_none_or(|home| home == chunk) {
            let disks = side * inp.walls.n_disks..(side + 1) * inp.walls.n_disks;
            for w in disks {
                (wall_pos[w], wall_vel[w]) = inp.walls.disk(w);
            }
        }
    }
    let (wall_pos, wall_vel) = (&*wall_pos, &*wall_vel);
    if chunk > 0 {
        cross_terms::<FRICTION>(inp, chunk, first, (pos, vel, omega), (force, torque));
    }
    // From the first pair whose j is a later chunk's (a halo grain) on, the
    // loop reads the exports; between walls those pairs are the chunk's
    // last (its top rows).
    let part = inp.part;
    let exports = &part.cross_by_pair[part.history_bounds[chunk]..part.history_bounds[chunk + 1]];
    let split = exports.first().map_or(pairs.len(), |&e| e as usize - pair0);
    let (pairs_here, pairs_halo) = pairs.split_at_mut(split);
    let (out_here, out_halo) = out.split_at_mut(split);
    let mut sums = PairSums::default();
    let law = inp.law;
    let (limit, diameter) = (inp.constants.max_overlap_fraction, inp.diameter);
    // One walk over a run of the pairs, with or without halo reads.
    let mut walk = |pairs: &mut [Pair], out: &mut [PairForce], halo: bool| {
        let run = Run {
            first,
            pos,
            vel,
            omega,
            force: &mut *force,
            torque: &mut *torque,
            dissipation: &mut *dissipation,
        };
        let far = ChunkFar::<false> {
            n_grains: inp.n_grains,
            wall_pos,
            wall_vel,
            shadow: inp.shadow,
            out,
        };
        if halo {
            let mut far = far.with_halo();
            pair_loop::<FRICTION, BUDGET, _>(law, limit, diameter, run, &mut far, pairs, &mut sums)
        } else {
            let mut far = far;
            pair_loop::<FRICTION, BUDGET, _>(law, limit, diameter, run, &mut far, pairs, &mut sums)
        }
    };
    let mut too_deep = walk(pairs_here, out_here, false);
    if !pairs_halo.is_empty() {
        too_deep |= walk(pairs_halo, out_halo, true);
    }
    sums.finish::<BUDGET>(first, (&mut *force, &mut *torque), &mut *dissipation);

    // Every grain of the chunk is complete now.
    let range = first..first + pos.len();
    let moved = integrate::<FRICTION>(
        &inp.constants,
        (pos, vel, angle, omega),
        (force, torque),
        (
            &inp.inv_mass[range.clone()],
            &inp.inv_inertia[range.clone()],
        ),
        &inp.ref_pos[range],
    );
    ChunkOutcome {
        flags: StepFlags { moved, too_deep },
        row_force: wall_sums::<FRICTION>(inp, (out, pair0), (homed, homed_out), rows),
        end_nanos: 0,
    }
}

/// The sums of the wall disks whose pairs are all in this chunk, from its
/// pairs' forces `out` (from pair `pair0`): the `homed` disks one by one,
/// then the rows homed here, disk by disk and as rows (their totals).
fn wall_sums<const FRICTION: bool>(
    inp: &PassInputs,
    (out, pair0): (&[PairForce], usize),
    (homed, homed_out): (&[u32], &mut [(DVec2, f64)]),
    rows: [Option<RowOut>; 2],
) -> [Option<DVec2>; 2] {
    let wall_sum = |k: usize| {
        let run = &inp.j_pairs[inp.j_start[k] as usize..inp.j_start[k + 1] as usize];
        j_side_sum::<FRICTION>(run, |e| out[e - pair0], inp.diameter[k])
    };
    for (&k, sum) in homed.iter().zip(homed_out.iter_mut()) {
        *sum = wall_sum(k as usize);
    }
    let mut row_total = [None; 2];
    for (side, row) in rows.into_iter().enumerate() {
        let Some(RowOut {
            first: k0,
            force,
            torque,
        }) = row
        else {
            continue;
        };
        for (w, (f, t)) in force.iter_mut().zip(torque.iter_mut()).enumerate() {
            (*f, *t) = wall_sum(k0 + w);
        }
        row_total[side] = Some(row_force(force));
    }
    row_total
}
