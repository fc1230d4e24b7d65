//! The step's hot phase: contact forces over the pair list and the
//! symplectic-Euler update of the grains, for any number of threads with
//! bitwise identical results.
//!
//! Every disk k receives (Σ over pairs (·, k)) + (Σ over pairs (k, ·)), each
//! sum formed in pair order starting from zero, the second added only if k
//! owns pairs. The grains are split into C contiguous chunks (C = threads);
//! pairs are sorted by i, so a chunk owns one contiguous run of pairs. A
//! *cross pair* (i, k) has i and k in different chunks (i's chunk is the
//! earlier one); wall disks own no pairs and belong to no chunk.
//!
//! - Boundary exports: what one chunk needs of another is the pre-step
//!   state of the other ends of its cross pairs: the k ends (the *halo*
//!   grains) for i's chunk, the i ends and the pairs' histories for k's
//!   chunk. Each chunk copies its own share, from its own grains and pairs,
//!   and stamps it in two parts: the i ends and histories at the start of
//!   its task, the halo grains an eighth into its walk; a chunk waits for
//!   the stamps it needs just before it reads (k's chunk at once, i's chunk
//!   at its first pair with a halo j: between walls, near the end of its
//!   run). No thread copies another core's grains serially before the
//!   pass: such a copy costs ~1.3 µs of a 40 µs two-thread step at
//!   N = 4000. When the tasks may not run at once (rayon's join, used
//!   whenever no team of one thread per chunk is at hand), the stepping
//!   thread exports every share before the pass.
//! - Pass (one parallel task per chunk, on the stepping thread and the
//!   helpers of a [`Team`], or rayon's join): the chunk first
//!   evaluates the cross pairs into its grains from the exports (their
//!   j-side terms come first in pair order), then walks its own pairs once:
//!   i's share summed in registers over its run of pairs, j's share
//!   scattered straight into j when j is in the chunk, stored per pair
//!   otherwise (read back only for wall disks: a grain's chunk forms its
//!   own). Every grain of the
//!   chunk is then complete and the same task integrates them. A cross pair
//!   is evaluated twice, from the same inputs to the same bits; only i's
//!   chunk keeps its new history. No task writes what another reads except
//!   the stamped exports, and no grain waits for a serial phase after the
//!   pass (on two cores such a phase costs more in cache lines fetched from
//!   the other core than in arithmetic).
//! - Wall disks own no pairs: their sums are the j side only. A wall row
//!   whose pairs all lie in one chunk (the usual case: each row touches
//!   only the grains next to it) is that chunk's: it forms the disks' sums
//!   and the row's total in its task and writes them in place. Otherwise a
//!   disk is summed in the chunk holding all its pairs, or after the pass
//!   when they span chunks. The pair loop reads the wall disks from the
//!   chunk's own copy, written at the start of its task from the rows'
//!   motion ([`WallMotion`]), not from the disk arrays: the stepping thread
//!   rewrites those every step (the drive), so reading them would move
//!   ~30 of their lines between the cores with two threads.
//! - Runs of steps ([`run_steps`], what `World::run` uses when the walls'
//!   rows each have a home chunk): one team job steps up to a rebalance, a
//!   health check or a flagged step. After its chunk each thread hands its
//!   outcome (flags, row forces, end time) to the others and steps its own
//!   copy of the walls from all of them, so every thread takes the same
//!   decision and starts the next step at once. A step then costs one
//!   exchange between the cores instead of the join, the stepping thread's
//!   serial walls and prologue, and the next post, each of which moves
//!   lines between far-apart cores for 0.5–1 µs.
//!
//! The per-pair reads of the pass skip the bounds checks: every index is a
//! pair end that `check_pair_tables` checks whenever the list changes, or an
//! offset into a chunk, or a halo grain's entry in `Exports::shadow`, which
//! is sliced to the grain count (this and `team`, which also holds the
//! prefetch hint, are the engine's only `unsafe`).
//! The exports are atomics (plain moves on x86), so that a task may write
//! its share of a buffer that another task holds, without `unsafe`. Their
//! lines were last read (or written) by another core, so a chunk asks for
//! all of them before it writes its share (a prefetch for writing) and
//! reads one word of each line before the loop that uses them: fetched one
//! by one from inside the latency-bound loops, each costs ~0.25 µs when the
//! host puts the two vCPUs far apart.
//!
//! The sums and their order do not depend on C, so neither do the bits; with
//! C = 1 there are no cross pairs and no thread is involved.
//! Everything is monomorphised on `FRICTION`, so μ = 0 runs carry no history,
//! tangential force or torque code at all.

use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use glam::DVec2;

use super::contact::{ContactLaw, PairState, evaluate};
use super::grains::Grains;
use super::neighbors::{NeighborList, Pair};
use super::team::{Backoff, REPORT_WORDS, Report, Steal, Team, cores, prefetch};
use super::walls::{WallMotion, Walls, row_force};

/// What a wall disk j needs of a pair's force.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairForce {
    /// Force on i (j receives the opposite).
    pub force: DVec2,
    /// Signed tangential force (torques follow from it).
    pub tangential: f64,
}

/// The chunking of one pair list for one chunk count. On lines of its own,
/// as [`Exports`].
#[derive(Clone, Debug, Default, PartialEq)]
#[repr(align(128))]
pub struct Partition {
    /// Chunk c holds grains `bounds[c]..bounds[c + 1]`.
    pub bounds: Vec<usize>,
    /// The grains k of the cross pairs (i, k) (i in an earlier chunk),
    /// ascending: i's chunk reads them from their export (`Exports::shadow`).
    pub halo_grains: Vec<u32>,
    /// The cross pairs, by k ascending and, for each k, in pair order (the
    /// order of its j-side sum).
    pub cross_pairs: Vec<u32>,
    /// Chunk c's are `cross_pairs[cross_bounds[c]..cross_bounds[c + 1]]`
    /// (those whose k it holds).
    pub cross_bounds: Vec<usize>,
    /// The grains i of the cross pairs, ascending, each once.
    pub cross_ends: Vec<u32>,
    /// The cross pairs as k's chunk evaluates them, in `cross_pairs` order.
    pub cross: Vec<CrossPair>,
    /// `cross_pairs` in pair order: i's chunk exports their histories in
    /// this order, one run per chunk.
    pub cross_by_pair: Vec<u32>,
    /// Chunk c exports `halo_grains[halo_bounds[c]..halo_bounds[c + 1]]`,
    /// `cross_ends[end_bounds[c]..end_bounds[c + 1]]` and the histories of
    /// `cross_by_pair[history_bounds[c]..history_bounds[c + 1]]` (its own
    /// grains and pairs).
    pub halo_bounds: Vec<usize>,
    /// See `halo_bounds`.
    pub end_bounds: Vec<usize>,
    /// See `halo_bounds`.
    pub history_bounds: Vec<usize>,
    /// Per wall row (bottom, top), the chunk that holds every pair of the
    /// row's disks (any, when they have none): it forms the disks' sums and
    /// the row's total inside its task and writes them in place, so that no
    /// line of them leaves its core. `None`: the row's disks are homed or
    /// shared one by one.
    pub row_home: [Option<usize>; 2],
    /// Wall disks of rows without a home whose pairs all lie in one chunk
    /// (or that have none), grouped by chunk: that chunk sums their forces
    /// inside its task.
    pub homed_walls: Vec<u32>,
    /// Chunk c's are `homed_walls[homed_bounds[c]..homed_bounds[c + 1]]`.
    pub homed_bounds: Vec<usize>,
    /// The wall disks summed after the pass (pairs in several chunks).
    pub shared_walls: Vec<u32>,
    /// (rebuild count, chunks, grains, disks) this partition was made for.
    pub key: (u64, usize, usize, usize),
    /// Share of the pairs each chunk gets (sums to 1); tuned from measured
    /// chunk times so that the chunks finish together. Only the speed
    /// depends on it: the results are the same bits for any partition.
    pub weights: Vec<f64>,
}

impl Partition {
    /// Splits the grains into `chunks` runs of about equal pair counts.
    pub fn build(&mut self, nl: &NeighborList, n_grains: usize, n: usize, chunks: usize) {
        let np = nl.pairs.len();
        // How many cross pairs (and homed or shared wall disks) there are
        // depends on the shares, that is on the measured times: room for as
        // many as there could be, so that no rebalance allocates inside the
        // step loop (reserved, never touched).
        reserve_lists(self, (n_grains, n), np);
        // One chunk needs no shares; keeping those of the last parallel
        // chunking spares re-tuning them when the thread count comes back.
        if chunks > 1 && self.weights.len() != chunks {
            self.weights.clear();
            self.weights.resize(chunks, 1.0 / chunks as f64);
        }
        self.bounds.clear();
        self.bounds.push(0);
        self.bounds
            .extend(inner_bounds(&self.weights[..chunks - 1], nl, n_grains));
        self.bounds.push(n_grains);
        // Pair e's i is below grain b exactly when e < pair_start[b] (pairs
        // in i order): the pairs themselves are not read but for the cross
        // pairs (the earlier chunk's, mostly on this core), since in a
        // parallel run their lines sit, freshly written, in the other
        // cores' caches (reading them all costs a rebalance ~280 µs with
        // distant cores).
        let first_pair = |b: usize| nl.pair_start[b];
        // The chunk of pair e (of its i end).
        let chunk_of_pair = |e: u32, bounds: &[usize]| {
            bounds[1..chunks]
                .iter()
                .take_while(|&&b| first_pair(b) <= e)
                .count()
        };
        self.halo_grains.clear();
        self.cross_pairs.clear();
        self.cross_bounds.clear();
        self.cross_bounds.push(0);
        for c in 0..chunks {
            for k in self.bounds[c]..self.bounds[c + 1] {
                let before = self.cross_pairs.len();
                let run = &nl.j_pairs[nl.j_start[k] as usize..nl.j_start[k + 1] as usize];
                // In pair order, so the earlier chunks' pairs come first.
                self.cross_pairs.extend(
                    run.iter()
                        .copied()
                        .take_while(|&e| e < first_pair(self.bounds[c])),
                );
                if self.cross_pairs.len() > before {
                    self.halo_grains.push(k as u32);
                }
            }
            self.cross_bounds.push(self.cross_pairs.len());
        }
        self.cross_by_pair.clear();
        self.cross_by_pair.extend_from_slice(&self.cross_pairs);
        self.cross_by_pair.sort_unstable();
        // In pair order the i ends ascend: each once, never more than grains.
        self.cross_ends.clear();
        for &e in &self.cross_by_pair {
            let i = nl.pairs[e as usize].i;
            if self.cross_ends.last() != Some(&i) {
                self.cross_ends.push(i);
            }
        }
        self.cross.clear();
        let (ends, by_pair) = (&self.cross_ends, &self.cross_by_pair);
        self.cross.extend(self.cross_pairs.iter().map(|&e| {
            let p = &nl.pairs[e as usize];
            let index_in =
                |v: &[u32], x: u32| v.binary_search(&x).expect("every cross pair is listed") as u32;
            CrossPair {
                k: p.j,
                i: p.i,
                end: index_in(ends, p.i),
                history: index_in(by_pair, e),
                image: p.image,
            }
        }));
        // Each chunk's run of a list sorted by grain (or by pair).
        let runs = |out: &mut Vec<usize>, v: &[u32], start_of: &dyn Fn(usize) -> u32| {
            out.clear();
            out.extend((0..=chunks).map(|c| v.partition_point(|&x| x < start_of(c))));
        };
        let grain_start = |c: usize| self.bounds[c] as u32;
        runs(&mut self.halo_bounds, &self.halo_grains, &grain_start);
        runs(&mut self.end_bounds, &self.cross_ends, &grain_start);
        let pair_start = |c: usize| nl.pair_start[self.bounds[c]];
        runs(&mut self.history_bounds, &self.cross_by_pair, &pair_start);
        // A wall disk owns no pairs (i < j, walls last): its sum is the
        // j side only, and a chunk holding all of it can form it in its task.
        // The one chunk holding every pair (·, k) of the disks `disks`: None
        // when they span chunks, `empty` when they have none.
        let home_of = |disks: Range<usize>, empty: usize| {
            let mut of = disks
                .flat_map(|k| &nl.j_pairs[nl.j_start[k] as usize..nl.j_start[k + 1] as usize])
                .map(|&e| chunk_of_pair(e, &self.bounds));
            let first = of.next().unwrap_or(empty);
            of.all(|c| c == first).then_some(first)
        };
        let home = |k: usize| home_of(k..k + 1, 0);
        // The rows: bottom disks, then top (as many each). A row without
        // pairs sums to zero anywhere: in its own side's chunk.
        let n_disks = (n - n_grains) / 2;
        let row_of = |k: usize| usize::from(k - n_grains >= n_disks);
        self.row_home = [(0, 0), (1, chunks - 1)].map(|(side, empty)| {
            let disks = n_grains + side * n_disks..n_grains + (side + 1) * n_disks;
            (n_disks > 0).then(|| home_of(disks, empty)).flatten()
        });
        let by_disk = |k: &usize| self.row_home[row_of(*k)].is_none();
        self.homed_walls.clear();
        self.homed_bounds.clear();
        self.shared_walls.clear();
        for c in 0..chunks {
            self.homed_bounds.push(self.homed_walls.len());
            self.homed_walls.extend(
                (n_grains..n)
                    .filter(by_disk)
                    .filter(|&k| home(k) == Some(c))
                    .map(|k| k as u32),
            );
        }
        self.homed_bounds.push(self.homed_walls.len());
        self.shared_walls.extend(
            (n_grains..n)
                .filter(by_disk)
                .filter(|&k| home(k).is_none())
                .map(|k| k as u32),
        );
        self.key = (nl.rebuilds, chunks, n_grains, n);
    }

    /// Whether the shares give the bounds this partition has (then `build`
    /// would make it again as it is).
    fn shares_give_its_bounds(&self, nl: &NeighborList, n_grains: usize) -> bool {
        let inner = self.weights.len().saturating_sub(1);
        self.bounds.len() == inner + 2
            && inner_bounds(&self.weights[..inner], nl, n_grains)
                .eq(self.bounds[1..=inner].iter().copied())
    }
}

/// The bounds between chunks whose shares of the pairs are `shares` (all
/// but the last chunk's): grain indices, ascending, each on a multiple of
/// [`BUDGET_BLOCK`] or at `n_grains`.
fn inner_bounds<'a>(
    shares: &'a [f64],
    nl: &'a NeighborList,
    n_grains: usize,
) -> impl Iterator<Item = usize> + 'a {
    let mut cumulative = 0.0;
    let mut last = 0;
    shares.iter().map(move |&w| {
        cumulative += w;
        let target = (nl.pairs.len() as f64 * cumulative) as u32;
        let b = nl.pair_start[..=n_grains].partition_point(|&s| s < target);
        last = (b / BUDGET_BLOCK * BUDGET_BLOCK).min(n_grains).max(last);
        last
    })
}

/// Makes room for at least `want` elements, and then a quarter more, so
/// that a buffer sized from the pair list rarely grows inside the step loop.
pub(crate) fn headroom<T>(v: &mut Vec<T>, want: usize) {
    if v.capacity() < want {
        v.reserve(want + want / 4 + 16 - v.len());
    }
}

/// Room in the partition's lists for every grain, wall disk and pair.
fn reserve_lists(part: &mut Partition, (n_grains, n): (usize, usize), n_pairs: usize) {
    headroom(&mut part.homed_walls, n - n_grains);
    headroom(&mut part.shared_walls, n - n_grains);
    headroom(&mut part.halo_grains, n_grains);
    headroom(&mut part.cross_ends, n_grains);
    headroom(&mut part.cross_pairs, n_pairs);
    headroom(&mut part.cross, n_pairs);
    headroom(&mut part.cross_by_pair, n_pairs);
}

/// A cross pair as its k end's chunk evaluates it (fixed with the
/// partition; the per-step inputs are exported by i's chunk).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CrossPair {
    /// The end in this chunk.
    pub k: u32,
    /// The end in an earlier chunk.
    pub i: u32,
    /// i's index in `Partition::cross_ends` (and `Exports::end_state`).
    pub end: u32,
    /// The pair's index in `Partition::cross_by_pair` (and
    /// `Exports::cross_history`).
    pub history: u32,
    /// Periodic image shift of the pair.
    pub image: DVec2,
}

/// A disk's pre-step kinematics as its chunk exports them to another in the
/// same pass. Atomics (plain moves on x86), so that one task may write them
/// while another holds the buffer; the chunk's stamp orders the two.
#[derive(Debug, Default)]
pub struct SharedKinematics {
    pos: [AtomicU64; 2],
    vel: [AtomicU64; 2],
    omega: AtomicU64,
}

impl SharedKinematics {
    #[inline(always)]
    fn store(&self, pos: DVec2, vel: DVec2, omega: f64) {
        let put = |a: &AtomicU64, x: f64| a.store(x.to_bits(), Ordering::Relaxed);
        put(&self.pos[0], pos.x);
        put(&self.pos[1], pos.y);
        put(&self.vel[0], vel.x);
        put(&self.vel[1], vel.y);
        put(&self.omega, omega);
    }

    #[inline(always)]
    fn load(&self) -> (DVec2, DVec2, f64) {
        let get = |a: &AtomicU64| f64::from_bits(a.load(Ordering::Relaxed));
        (
            DVec2::new(get(&self.pos[0]), get(&self.pos[1])),
            DVec2::new(get(&self.vel[0]), get(&self.vel[1])),
            get(&self.omega),
        )
    }
}

/// A chunk's export stamp: how far it has exported its boundary (see
/// [`Exports::stamps`]). Alone on its lines (the other chunks spin on it).
#[derive(Debug, Default)]
#[repr(align(128))]
pub struct Stamp(AtomicU64);

/// The boundary the chunks export to each other in a pass, and the stamps
/// that say it is in. Nothing in it outlives a pass, so a copy of a world
/// starts with none (sized at its first step, which partitions afresh).
/// On lines of its own: every helper reads it at the start of each pass,
/// and a field the stepping thread writes each step beside it would cost
/// the helper one line's move between the cores in each.
#[derive(Debug, Default)]
#[repr(align(128))]
pub struct Exports {
    /// Per grain, the pre-step state of those of `Partition::halo_grains`
    /// (for i's chunks; the other entries are not used). By grain, so that
    /// the pair loop reads it with one index, as it reads the chunk's own.
    pub shadow: Vec<SharedKinematics>,
    /// The pre-step state of `Partition::cross_ends`, for k's chunks.
    pub end_state: Vec<SharedKinematics>,
    /// The pre-step histories of `Partition::cross_by_pair` (bits), for k's
    /// chunks.
    pub cross_history: Vec<AtomicU64>,
    /// Per chunk, how far it has exported: `2p − 1` once pass p's cross
    /// ends and histories are in, `2p` once its halo grains are too
    /// ([`PassInputs::ends_in`], [`PassInputs::all_in`]).
    pub stamps: Vec<Stamp>,
}

impl Exports {
    /// Sized for a new partition, with room for every grain and pair.
    fn fit(&mut self, part: &Partition, n_grains: usize, n_pairs: usize) {
        fit_len(&mut self.shadow, n_grains, n_grains);
        fit_len(&mut self.end_state, part.cross_ends.len(), n_grains);
        fit_len(&mut self.cross_history, part.cross_pairs.len(), n_pairs);
        let chunks = part.bounds.len() - 1;
        if self.stamps.len() != chunks {
            // One stamp per chunk exactly: a waiter waits for every later one.
            self.stamps = (0..chunks).map(|_| Stamp::default()).collect();
        }
    }
}

/// Gives `v` the length `len`, with room for `most` (a later partition with
/// more needs no allocation inside the step loop).
fn fit_len<T: Default>(v: &mut Vec<T>, len: usize, most: usize) {
    headroom(v, most);
    v.resize_with(len, T::default);
}

/// What makes the pass's unchecked per-pair reads sound: the pairs of grain
/// k are `pairs[pair_start[k]..pair_start[k + 1]]` (from 0), each (k, j)
/// with k < j < n, the wall disks (from `n_grains`) own none, and
/// `j_pairs[j_start[k]..j_start[k + 1]]` are pairs (·, k). Checked whenever
/// the list, the chunk count or the disk counts change (the partition's key);
/// the list can only change inside the crate, by a rebuild or a new world. A
/// violation is a bug in the list, not bad input.
fn check_pair_tables(nl: &NeighborList, n_grains: usize, n: usize) {
    let np = nl.pairs.len();
    assert!(
        nl.pair_start.len() > n_grains
            && nl.pair_start[n_grains] as usize == np
            && (0..n_grains).all(|k| {
                let run = nl.pair_start[k] as usize..nl.pair_start[k + 1] as usize;
                run.start <= run.end
                    && run.end <= np
                    && nl.pairs[run]
                        .iter()
                        .all(|p| p.i as usize == k && p.i < p.j && (p.j as usize) < n)
            }),
        "pair list inconsistent with pair_start"
    );
    // The j side: the cross pairs of a chunk are read from these, and their
    // k ends index the chunk's slices unchecked.
    assert!(
        nl.pair_start[0] == 0
            && nl.j_start.len() > n
            && nl.j_start[n] as usize == nl.j_pairs.len()
            && (0..n).all(|k| {
                let run = nl.j_start[k] as usize..nl.j_start[k + 1] as usize;
                run.start <= run.end
                    && run.end <= nl.j_pairs.len()
                    && nl.j_pairs[run]
                        .iter()
                        .all(|&e| nl.pairs.get(e as usize).is_some_and(|p| p.j as usize == k))
            }),
        "pair list inconsistent with j_start"
    );
}

/// Buffers of the kernels, kept between steps so that the step loop does not
/// allocate.
#[derive(Debug, Default)]
pub struct Scratch {
    /// Per pair whose j lies beyond its chunk: the force, read back for the
    /// wall disks' sums (the other entries are written and not read).
    pub pair_force: Vec<PairForce>,
    /// What the chunks export to each other in a pass.
    pub exports: Exports,
    /// Passes so far (the current one's number p: its chunks stamp `2p − 1`
    /// and `2p`, see [`Exports::stamps`]).
    pub passes: u64,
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
    /// Helper threads for the chunks (made on first parallel use).
    pub team: Option<Team>,
}

impl Clone for Scratch {
    /// A clone starts its own timing afresh.
    fn clone(&self) -> Self {
        Self {
            pair_force: self.pair_force.clone(),
            exports: Exports::default(),
            passes: 0,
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
            team: None,
        }
    }
}

/// Steps between two load-balance adjustments of a parallel partition.
const BALANCE_INTERVAL: u32 = 128;

/// Grains per block of the energy books' sums. Chunk bounds are multiples
/// of it, so that every block lies in one chunk and its sum, hence the
/// books, are the same bits for any chunking. Small, so that the load
/// balance keeps its resolution (16 grains: under 1 % of a chunk at
/// N = 4000).
pub const BUDGET_BLOCK: usize = 16;

impl Scratch {
    /// Moves pairs from chunks that finish late to chunks that finish early
    /// (including the time a task waits to start), then re-partitions.
    fn rebalance(&mut self, nl: &NeighborList, n_grains: usize, n: usize) {
        let chunks = self.partition.weights.len();
        self.steps_since_balance = 0;
        let per_chunk = BALANCE_INTERVAL as usize;
        let samples = &mut self.end_samples;
        if chunks < 2 || samples.len() != chunks * per_chunk || samples.contains(&0) {
            samples.fill(0);
            return;
        }
        // The median step, not the sum: one step stalled by the host (a
        // preempted vCPU, milliseconds) would otherwise move the shares for
        // the next hundred steps. Each chunk's median goes to its first slot.
        for s in samples.chunks_exact_mut(per_chunk) {
            let (_, &mut m, _) = s.select_nth_unstable(per_chunk / 2);
            s[0] = m;
        }
        let median = |c: usize| f64::from(samples[c * per_chunk]);
        let mean = (0..chunks).map(median).sum::<f64>() / chunks as f64;
        // Damped: half the correction each time, shares kept within [0.2, 5] / C.
        let w = &mut self.partition.weights;
        for (c, wc) in w.iter_mut().enumerate() {
            *wc *= (mean / median(c)).sqrt();
            *wc = wc.clamp(0.2 / chunks as f64, 5.0 / chunks as f64);
        }
        samples.fill(0);
        let total: f64 = w.iter().sum();
        w.iter_mut().for_each(|x| *x /= total);
        // Most rebalances move no bound: the partition is kept, and the
        // other cores keep its lines.
        if !self.partition.shares_give_its_bounds(nl, n_grains) {
            self.partition.build(nl, n_grains, n, chunks);
        }
    }
}

/// `s[k]` without the bounds check, for the pass's per-pair reads: every
/// index the pass uses is a pair end (checked by [`check_pair_tables`]) or
/// an offset into a chunk, read from arrays sliced to the disk count.
#[allow(unsafe_code)]
#[inline(always)]
fn at<T: Copy>(s: &[T], k: usize) -> T {
    debug_assert!(k < s.len());
    // SAFETY: k < s.len(), see above.
    unsafe { *s.get_unchecked(k) }
}

/// `&s[k]` without the bounds check (as [`at`]).
#[allow(unsafe_code)]
#[inline(always)]
fn at_ref<T>(s: &[T], k: usize) -> &T {
    debug_assert!(k < s.len());
    // SAFETY: k < s.len(), see `at`.
    unsafe { s.get_unchecked(k) }
}

/// `&mut s[k]` without the bounds check (as [`at`]).
#[allow(unsafe_code)]
#[inline(always)]
fn at_mut<T>(s: &mut [T], k: usize) -> &mut T {
    debug_assert!(k < s.len());
    // SAFETY: k < s.len(), see `at`.
    unsafe { s.get_unchecked_mut(k) }
}

/// Reads the kinematics of pair `p` from the arrays.
#[inline(always)]
pub fn pair_state(
    p: &Pair,
    pos: &[DVec2],
    vel: &[DVec2],
    omega: &[f64],
    diameter: &[f64],
) -> PairState {
    let (i, j) = (p.i as usize, p.j as usize);
    PairState {
        rij: pos[i] - pos[j] + p.image,
        di: diameter[i],
        dj: diameter[j],
        dv: vel[i] - vel[j],
        wi: omega[i],
        wj: omega[j],
    }
}

/// Symplectic Euler for one grain; returns true when it has moved more than
/// half the skin since the last rebuild, or its displacement is not finite.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn advance_one<const FRICTION: bool>(
    dt: f64,
    half_skin2: f64,
    pos: &mut DVec2,
    vel: &mut DVec2,
    angle: &mut f64,
    omega: &mut f64,
    force: DVec2,
    torque: f64,
    inv_mass: f64,
    inv_inertia: f64,
    ref_pos: DVec2,
) -> bool {
    *vel += force * (dt * inv_mass);
    if FRICTION {
        *omega += dt * torque * inv_inertia;
    }
    *pos += *vel * dt;
    *angle += *omega * dt;
    let d2 = (*pos - ref_pos).length_squared();
    // NaN compares false: a non-finite grain forces a rebuild, which reports it.
    !(d2 <= half_skin2)
}

/// Shared read-only inputs of the pass.
#[derive(Clone, Copy)]
struct PassInputs<'a> {
    law: &'a ContactLaw,
    diameter: &'a [f64],
    inv_mass: &'a [f64],
    inv_inertia: &'a [f64],
    ref_pos: &'a [DVec2],
    /// The chunking (bounds, cross pairs, what each chunk exports).
    part: &'a Partition,
    /// `exports.shadow` sliced to the grain count, where the pair loop
    /// reads it unchecked.
    shadow: &'a [SharedKinematics],
    exports: &'a Exports,
    /// This pass (`Scratch::passes`).
    pass: u64,
    /// Each chunk exports its boundary inside its task (all tasks run at
    /// once, on a team: [`export_ends`], [`export_halo`]); otherwise it was
    /// exported before the pass.
    export_in_task: bool,
    /// Grains (the wall disks follow).
    n_grains: usize,
    /// Where the wall disks are: the pass computes them from their rows.
    walls: WallMotion<'a>,
    pair_start: &'a [u32],
    j_start: &'a [u32],
    j_pairs: &'a [u32],
    dt: f64,
    half_skin2: f64,
    /// Overlaps beyond this fraction of d_ij flag a blow-up.
    max_overlap_fraction: f64,
    /// Start of the pass and where each chunk books its end time.
    started: Instant,
    chunk_end_nanos: &'a [AtomicU64],
}

impl PassInputs<'_> {
    /// A chunk's stamp once its cross ends and histories are in.
    fn ends_in(&self) -> u64 {
        2 * self.pass - 1
    }

    /// A chunk's stamp once its whole boundary is in.
    fn all_in(&self) -> u64 {
        2 * self.pass
    }
}

/// The per-chunk mutable slices of the pass.
struct PassChunk<'a> {
    /// First chunk index.
    chunk: usize,
    first: usize,
    pos: &'a mut [DVec2],
    vel: &'a mut [DVec2],
    angle: &'a mut [f64],
    omega: &'a mut [f64],
    force: &'a mut [DVec2],
    torque: &'a mut [f64],
    /// The chunk's blocks of the dissipation (its first grain starts one).
    dissipation: &'a mut [[f64; 4]],
    pairs: &'a mut [Pair],
    out: &'a mut [PairForce],
    homed: &'a [u32],
    homed_out: &'a mut [(DVec2, f64)],
    /// The wall rows whose home this chunk is (`Partition::row_home`).
    rows: [Option<RowOut<'a>>; 2],
    /// The chunk's own copy of the wall disks' positions and velocities
    /// (`Scratch::wall_copy_pos`, `wall_copy_vel`), of the rows it may have
    /// pairs with.
    wall_pos: &'a mut [DVec2],
    /// See `wall_pos`.
    wall_vel: &'a mut [DVec2],
}

/// A wall row's disks' entries in the force and torque arrays, for the
/// chunk that forms them.
struct RowOut<'a> {
    /// The row's first disk.
    first: usize,
    force: &'a mut [DVec2],
    torque: &'a mut [f64],
}

impl PassChunk<'_> {
    /// The same slices, for one step of a multi-step run.
    fn reborrow(&mut self) -> PassChunk<'_> {
        PassChunk {
            chunk: self.chunk,
            first: self.first,
            pos: &mut *self.pos,
            vel: &mut *self.vel,
            angle: &mut *self.angle,
            omega: &mut *self.omega,
            force: &mut *self.force,
            torque: &mut *self.torque,
            dissipation: &mut *self.dissipation,
            pairs: &mut *self.pairs,
            out: &mut *self.out,
            homed: self.homed,
            homed_out: &mut *self.homed_out,
            rows: self.rows.each_mut().map(|r| {
                r.as_mut().map(|r| RowOut {
                    first: r.first,
                    force: &mut *r.force,
                    torque: &mut *r.torque,
                })
            }),
            wall_pos: &mut *self.wall_pos,
            wall_vel: &mut *self.wall_vel,
        }
    }

    /// Splits off the grains from `at` (absolute index) and their pairs.
    fn split(self, at_chunk: usize, inp: &PassInputs) -> (Self, Self) {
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

/// What one step of the kernels found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StepFlags {
    /// Some disk moved more than half the skin (or is not finite).
    pub moved: bool,
    /// Some contact overlapped beyond `max_overlap_fraction` of d_ij.
    pub too_deep: bool,
}

impl std::ops::BitOr for StepFlags {
    type Output = Self;
    fn bitor(self, o: Self) -> Self {
        Self {
            moved: self.moved | o.moved,
            too_deep: self.too_deep | o.too_deep,
        }
    }
}

/// What a chunk's task found and formed.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct ChunkOutcome {
    flags: StepFlags,
    /// The contact force on each wall row whose home the chunk is.
    row_force: [Option<DVec2>; 2],
    /// When the chunk ended, from the start of the pass (ns; for the load
    /// balance, not combined by `|`).
    end_nanos: u64,
}

impl ChunkOutcome {
    /// As a helper's report to the stepping thread.
    fn to_report(self) -> Report {
        let [a, b] = self.row_force;
        let bits = u64::from(self.flags.moved)
            | u64::from(self.flags.too_deep) << 1
            | u64::from(a.is_some()) << 2
            | u64::from(b.is_some()) << 3;
        let (a, b) = (a.unwrap_or_default(), b.unwrap_or_default());
        let f = |v: f64| v.to_bits();
        [bits, f(a.x), f(a.y), f(b.x), f(b.y), self.end_nanos]
    }

    /// From [`ChunkOutcome::to_report`].
    fn from_report(r: Report) -> Self {
        let v = |x: u64, y: u64| DVec2::new(f64::from_bits(x), f64::from_bits(y));
        let bit = |k: u32| r[0] >> k & 1 != 0;
        Self {
            flags: StepFlags {
                moved: bit(0),
                too_deep: bit(1),
            },
            row_force: [bit(2).then(|| v(r[1], r[2])), bit(3).then(|| v(r[3], r[4]))],
            end_nanos: r[5],
        }
    }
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

/// Runs the pass on chunks `c0..c1` (recursive halving with `rayon::join`).
fn pass_chunks<const FRICTION: bool, const BUDGET: bool>(
    inp: &PassInputs,
    c0: usize,
    c1: usize,
    chunk: PassChunk,
) -> ChunkOutcome {
    if c1 - c0 == 1 {
        let outcome = run_chunk::<FRICTION, BUDGET>(inp, c0, chunk, None);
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
    steal: Option<&StealExport>,
) -> ChunkOutcome {
    // A chunk that fails before its export must not leave the others
    // waiting for it: the pass is lost anyway, and its failure is reported.
    let own = if inp.export_in_task {
        std::slice::from_ref(&inp.exports.stamps[c])
    } else {
        &[]
    };
    let _release = ReleaseOnUnwind(own, inp.all_in());
    #[cfg(test)]
    tests::fail_if_asked(inp.pass, c);
    let outcome = pass_one::<FRICTION, BUDGET>(inp, chunk, steal);
    ChunkOutcome {
        end_nanos: inp.started.elapsed().as_nanos() as u64,
        ..outcome
    }
}

/// Sets these export stamps to this pass's if the thread unwinds, so that no
/// chunk waits for an export that will not come.
struct ReleaseOnUnwind<'a>(&'a [Stamp], u64);

impl Drop for ReleaseOnUnwind<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            for s in self.0 {
                s.0.store(self.1, Ordering::Release);
            }
        }
    }
}

/// Most chunks run on a [`Team`] (beyond, or beyond the cores, rayon's join).
const MAX_TEAM_CHUNKS: usize = 8;

/// Called by a chunk on the stepping thread with a chunk whose export it
/// has waited for in vain: takes that chunk from its late helper, if the
/// helper has not claimed it, and exports its boundary at once.
type StealExport<'a> = dyn Fn(usize) + Sync + 'a;

/// Spins on a missing export stamp before the stepping thread looks whether
/// the chunk's helper has started at all (it exports first thing, about a
/// µs after the post; the stamp is normally long there).
const STEAL_AFTER_SPINS: u32 = 64;

/// A chunk writes its halo export after `1 / HALO_EXPORT_AFTER` of its own
/// pairs (see [`export_halo`]).
const HALO_EXPORT_AFTER: usize = 8;

/// A value on cache lines of its own (two, as the adjacent-line prefetcher
/// pairs them).
#[derive(Default)]
#[repr(align(128))]
struct Own<T>(T);

/// The pieces of a pass on a team, chunk c's at `[c]`, each on lines of its
/// own: a helper locks and takes its own, and next to another they would
/// move between the cores.
type Pieces<'a> = [Own<std::sync::Mutex<Option<PassChunk<'a>>>>; MAX_TEAM_CHUNKS];

/// Exports chunk `d`'s boundary from its piece `p` now (a chunk taken from
/// a late helper): see [`export_boundary`].
fn export_piece(inp: &PassInputs, d: usize, p: &PassChunk) {
    let pair0 = inp.pair_start[p.first] as usize;
    let state = (&*p.pos, &*p.vel, &*p.omega);
    export_boundary(inp, d, (p.first, pair0), state, &*p.pairs);
}

/// Splits `chunk` (every grain) into the pieces of `chunks` chunks, in
/// place (through `get_mut`: no other thread sees them before the post).
fn fill_pieces<'a>(pieces: &mut Pieces<'a>, chunk: PassChunk<'a>, chunks: usize, inp: &PassInputs) {
    let mut rest = chunk;
    for c in 1..chunks {
        let (a, b) = rest.split(c, inp);
        *pieces[c - 1].0.get_mut().unwrap_or_else(|e| e.into_inner()) = Some(a);
        rest = b;
    }
    *pieces[chunks - 1]
        .0
        .get_mut()
        .unwrap_or_else(|e| e.into_inner()) = Some(rest);
}

/// Runs the pass with chunk 0 on this thread and chunk c on helper c.
fn pass_on_team<const FRICTION: bool, const BUDGET: bool>(
    team: &Team,
    inp: &PassInputs,
    chunks: usize,
    chunk: PassChunk,
) -> ChunkOutcome {
    use std::sync::Mutex;
    let mut pieces: Pieces = Default::default();
    fill_pieces(&mut pieces, chunk, chunks, inp);
    let run_piece = |c: usize, steal: Option<&StealExport>| {
        let piece = piece_of(&pieces[c].0).take()?;
        Some(run_chunk::<FRICTION, BUDGET>(inp, c, piece, steal))
    };
    // The outcomes of the chunks the stepping thread ran (only it touches
    // them); a helper's comes back as its part's report.
    let mine: [Mutex<Option<ChunkOutcome>>; MAX_TEAM_CHUNKS] = Default::default();
    let mut reports = [Report::default(); MAX_TEAM_CHUNKS];
    let job = |c: usize, team_steal: &Steal| {
        if !team_steal.active() {
            return run_piece(c, None).map_or_else(Report::default, ChunkOutcome::to_report);
        }
        // Takes chunk d from its late helper, exporting its boundary now,
        // since the chunk that waited for it goes on before d runs.
        let steal = |d: usize| {
            if team_steal.take(d)
                && let Some(p) = piece_of(&pieces[d].0).as_ref()
            {
                export_piece(inp, d, p);
            }
        };
        // Should this part fail, a chunk it took would never export, and a
        // helper waiting for that export would keep the team from settling:
        // every stamp is set then (the pass is lost anyway).
        let _release = ReleaseOnUnwind(&inp.exports.stamps, inp.all_in());
        let run_here = |d: usize| {
            if let Some(f) = run_piece(d, Some(&steal)) {
                *mine[d].lock().unwrap_or_else(|e| e.into_inner()) = Some(f);
            }
        };
        run_here(c);
        // What this part took, it runs, each piece once (it leaves its
        // lock), until none is left: a taken chunk may take another.
        while let Some(d) =
            (1..chunks).find(|&d| team_steal.took(d) && piece_of(&pieces[d].0).is_some())
        {
            run_here(d);
        }
        Report::default()
    };
    team.run_reporting(&job, &mut reports);
    let mut outcome = ChunkOutcome::default();
    for (c, (here, report)) in mine.iter().zip(reports).take(chunks).enumerate() {
        let here = here.lock().unwrap_or_else(|e| e.into_inner()).take();
        let f = here.unwrap_or_else(|| ChunkOutcome::from_report(report));
        if let Some(t) = inp.chunk_end_nanos.get(c) {
            t.store(f.end_nanos, Ordering::Relaxed);
        }
        outcome = outcome | f;
    }
    outcome
}

/// Runs `check(grains, pairs)` for every chunk of the current partition,
/// each on the thread that steps the chunk (where its grains' and pairs'
/// lines are; here, when that chunk's helper is late), and tells whether
/// all passed; `None` when the pass has no
/// team for that partition (a serial run, rayon's join, a stale partition).
pub(crate) fn on_pass_threads(
    scratch: &Scratch,
    nl: &NeighborList,
    (n_grains, n): (usize, usize),
    check: &(dyn Fn(Range<usize>, Range<usize>) -> bool + Sync),
) -> Option<bool> {
    let part = &scratch.partition;
    let team = scratch.team.as_ref()?;
    let chunks = part.bounds.len().checked_sub(1)?;
    if part.key != (nl.rebuilds, chunks, n_grains, n) || team.helpers() + 1 != chunks {
        return None;
    }
    let passed: [AtomicBool; MAX_TEAM_CHUNKS] = Default::default();
    team.run(&|c, _| {
        let (a, b) = (part.bounds[c], part.bounds[c + 1]);
        let pairs = nl.pair_start[a] as usize..nl.pair_start[b] as usize;
        passed[c].store(check(a..b, pairs), Ordering::Relaxed);
    });
    Some(passed[..chunks].iter().all(|p| p.load(Ordering::Relaxed)))
}

/// The lock of a piece (a poisoned lock still holds its piece).
fn piece_of<'m, 'a>(
    m: &'m std::sync::Mutex<Option<PassChunk<'a>>>,
) -> std::sync::MutexGuard<'m, Option<PassChunk<'a>>> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Books the i-side sums of chunk-local grain k, whose j side is complete.
#[inline(always)]
fn flush<const BUDGET: bool>(
    k: usize,
    (force, torque): (&mut [DVec2], &mut [f64]),
    (acc_f, acc_t, acc_e): (DVec2, f64, [f64; 4]),
    dissipation: &mut [[f64; 4]],
) {
    *at_mut(force, k) += acc_f;
    *at_mut(torque, k) += acc_t;
    if BUDGET && let Some(d) = dissipation.get_mut(k / BUDGET_BLOCK) {
        for (d, e) in d.iter_mut().zip(acc_e) {
            *d += e;
        }
    }
}

/// Chunk `c`'s share of the boundary, at once: see [`export_ends`] and
/// [`export_halo`].
fn export_boundary(
    inp: &PassInputs,
    c: usize,
    (first, pair0): (usize, usize),
    state: (&[DVec2], &[DVec2], &[f64]),
    pairs: &[Pair],
) {
    export_ends(inp, c, (first, pair0), state, pairs);
    export_halo(inp, c, first, state);
}

/// Chunk `c`'s early share of the boundary: the pre-step state of its cross
/// ends and the histories of its cross pairs, which the later chunks read
/// first thing; then its stamp at [`PassInputs::ends_in`]. `pos`, `vel` and
/// `omega` hold the grains from `first`, `pairs` the pairs from `pair0`.
/// Its own grains and pairs only: read from its own cache, so that only
/// what the other chunks use crosses between cores.
#[inline(never)]
fn export_ends(
    inp: &PassInputs,
    c: usize,
    (first, pair0): (usize, usize),
    (pos, vel, omega): (&[DVec2], &[DVec2], &[f64]),
    pairs: &[Pair],
) {
    let (part, out) = (inp.part, inp.exports);
    // The other core read these lines in the last pass: ask for them all
    // before the stores queue up behind one another's ownership requests.
    for w in end_lines(part, out, c..c + 1) {
        prefetch::<true>((w as *const AtomicU64).cast());
    }
    for e in part.end_bounds[c]..part.end_bounds[c + 1] {
        let i = part.cross_ends[e] as usize - first;
        out.end_state[e].store(pos[i], vel[i], omega[i]);
    }
    for x in part.history_bounds[c]..part.history_bounds[c + 1] {
        let history = pairs[part.cross_by_pair[x] as usize - pair0].history;
        out.cross_history[x].store(history.to_bits(), Ordering::Relaxed);
    }
    out.stamps[c].0.store(inp.ends_in(), Ordering::Release);
}

/// Chunk `c`'s late share of the boundary: the pre-step state of its halo
/// grains, which the earlier chunks read near the end of their walks (so a
/// chunk writes it some way into its own, when the lines it asked for are
/// its); then its stamp at [`PassInputs::all_in`].
#[inline(never)]
fn export_halo(
    inp: &PassInputs,
    c: usize,
    first: usize,
    (pos, vel, omega): (&[DVec2], &[DVec2], &[f64]),
) {
    let (part, out) = (inp.part, inp.exports);
    let halo = &part.halo_grains[part.halo_bounds[c]..part.halo_bounds[c + 1]];
    for &k in halo {
        let (k, lk) = (k as usize, k as usize - first);
        out.shadow[k].store(pos[lk], vel[lk], omega[lk]);
    }
    out.stamps[c].0.store(inp.all_in(), Ordering::Release);
}

/// Waits until the stamps of the chunks in `chunks` are at `stamp` or beyond
/// (at once when the boundary was exported before the pass).
#[inline(never)]
fn wait_for_exports(
    inp: &PassInputs,
    chunks: std::ops::Range<usize>,
    stamp: u64,
    steal: Option<&StealExport>,
) {
    let first = chunks.start;
    for (d, s) in inp.exports.stamps[chunks].iter().enumerate() {
        let mut rounds = 0u32;
        while s.0.load(Ordering::Acquire) < stamp {
            // The other chunk's task is running on another core (a team
            // has one thread per core); yield only if it seems not to be.
            rounds = rounds.saturating_add(1);
            if rounds == STEAL_AFTER_SPINS
                && let Some(steal) = steal
            {
                steal(first + d);
            }
            if rounds < 4000 {
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
    }
}

/// A word on each line of the halo grains' exports of `chunks`: an
/// entry's first and last (its 40 bytes may span two lines).
fn shadow_lines<'a>(
    part: &'a Partition,
    out: &'a Exports,
    chunks: Range<usize>,
) -> impl Iterator<Item = &'a AtomicU64> + 'a {
    let halo = &part.halo_grains[part.halo_bounds[chunks.start]..part.halo_bounds[chunks.end]];
    halo.iter().flat_map(|&k| {
        let e = &out.shadow[k as usize];
        [&e.pos[0], &e.omega]
    })
}

/// A word on each line of the cross ends' states and the cross pairs'
/// histories that `chunks` export: every 40-byte entry's first word (each
/// line holds one's start) and every eighth 8-byte word.
fn end_lines<'a>(
    part: &'a Partition,
    out: &'a Exports,
    chunks: Range<usize>,
) -> impl Iterator<Item = &'a AtomicU64> + 'a {
    let ends = part.end_bounds[chunks.start]..part.end_bounds[chunks.end];
    let histories = part.history_bounds[chunks.start]..part.history_bounds[chunks.end];
    let states = out.end_state[ends].iter().map(|e| &e.pos[0]);
    states.chain(out.cross_history[histories].iter().step_by(8))
}

/// Reads one word of each line of `lines` at once, so that lines another
/// core has just written arrive side by side (a few hundred ns when the
/// host puts the cores far apart), not one by one from inside a loop whose
/// latency-bound chain lets only a few misses be in flight.
#[inline(always)]
fn fetch_together<'a>(lines: impl Iterator<Item = &'a AtomicU64>) {
    let mut any = 0u64;
    for w in lines {
        any ^= w.load(Ordering::Relaxed);
    }
    std::hint::black_box(any);
}

/// The j-side terms of the cross pairs into chunk `c`, from the earlier
/// chunks' exports: they precede the chunk's own pairs in pair order, so
/// they come first. The force is the one i's chunk computes for the same
/// pair.
#[inline(always)]
fn cross_terms<const FRICTION: bool>(
    inp: &PassInputs,
    c: usize,
    first: usize,
    (pos, vel, omega): (&[DVec2], &[DVec2], &[f64]),
    (force, torque): (&mut [DVec2], &mut [f64]),
    steal: Option<&StealExport>,
) {
    let Some(range) = inp.part.cross_bounds.get(c..=c + 1) else {
        return;
    };
    wait_for_exports(inp, 0..c, inp.ends_in(), steal);
    fetch_together(end_lines(inp.part, inp.exports, 0..c));
    for x in &inp.part.cross[range[0]..range[1]] {
        let k = x.k as usize;
        // k lies in the chunk (`Partition::build`).
        let lk = k - first;
        let (pos_i, vel_i, omega_i) = inp.exports.end_state[x.end as usize].load();
        let history = inp.exports.cross_history[x.history as usize].load(Ordering::Relaxed);
        let history = f64::from_bits(history);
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

/// One chunk: its boundary export, the cross pairs into it, one walk over
/// its own pairs (paused before those with a halo j until their export is
/// in), then the integration of its grains and the sums of its wall disks.
#[inline(never)]
fn pass_one<const FRICTION: bool, const BUDGET: bool>(
    inp: &PassInputs,
    c: PassChunk,
    steal: Option<&StealExport>,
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
    let end = first + pos.len();
    let pair0 = inp.pair_start[first] as usize;
    // (A chunk taken from a late helper was exported when taken.)
    let exported = inp.exports.stamps[chunk].0.load(Ordering::Acquire);
    if inp.export_in_task && exported < inp.ends_in() {
        export_ends(inp, chunk, (first, pair0), (pos, vel, omega), pairs);
    }
    let halo_due = inp.export_in_task && exported < inp.all_in();
    force.fill(DVec2::ZERO);
    torque.fill(0.0);
    if BUDGET {
        dissipation.fill([0.0; 4]);
    }
    let nw = inp.walls.base_x.len();
    let (wall_pos, wall_vel) = (&mut wall_pos[..nw], &mut wall_vel[..nw]);
    // The wall disks this chunk may meet, where their rows put them, in a
    // copy of its own: the stepping thread rewrites the disk arrays every
    // step (the drive), so reading them would move ~30 lines between the
    // cores.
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
        cross_terms::<FRICTION>(inp, chunk, first, (pos, vel, omega), (force, torque), steal);
    }
    if halo_due {
        // The lines of the halo export, an eighth into the walk: here by
        // then. Asked for only here, so that the reads of the cross terms
        // just before do not queue behind them.
        for w in shadow_lines(inp.part, inp.exports, chunk..chunk + 1) {
            prefetch::<true>((w as *const AtomicU64).cast());
        }
    }
    // From the first pair whose j another chunk exports (a halo grain) on,
    // the loop reads exports; between walls those pairs are the chunk's
    // last (its top rows), met when the export is long done.
    let part = inp.part;
    let exports = &part.cross_by_pair[part.history_bounds[chunk]..part.history_bounds[chunk + 1]];
    let split = exports.first().map_or(pairs.len(), |&e| e as usize - pair0);
    let (pairs_here, pairs_halo) = pairs.split_at_mut(split);
    let (out_here, out_halo) = out.split_at_mut(split);
    let mut sums = PairSums::default();
    // One walk over a run of the pairs, with or without halo reads.
    let mut walk = |pairs: &mut [Pair], out: &mut [PairForce], halo: bool| {
        let run = if halo {
            pair_loop::<FRICTION, BUDGET, true>
        } else {
            pair_loop::<FRICTION, BUDGET, false>
        };
        run(
            inp,
            (first, end),
            pos,
            vel,
            omega,
            wall_pos,
            wall_vel,
            force,
            torque,
            dissipation,
            pairs,
            out,
            &mut sums,
        )
    };
    // The halo export, an eighth into the walk: long before the earlier
    // chunks need it, late enough for its lines to be here.
    let has_halo = inp.part.halo_bounds[chunk] < inp.part.halo_bounds[chunk + 1];
    let early = if halo_due && has_halo {
        pairs_here.len() / HALO_EXPORT_AFTER
    } else {
        0
    };
    let (pairs_early, pairs_here) = pairs_here.split_at_mut(early);
    let (out_early, out_here) = out_here.split_at_mut(early);
    let mut too_deep = walk(pairs_early, out_early, false);
    if halo_due {
        export_halo(inp, chunk, first, (pos, vel, omega));
    }
    too_deep |= walk(pairs_here, out_here, false);
    if !pairs_halo.is_empty() {
        let later = chunk + 1..inp.exports.stamps.len();
        wait_for_exports(inp, later.clone(), inp.all_in(), steal);
        fetch_together(shadow_lines(part, inp.exports, later));
        too_deep |= walk(pairs_halo, out_halo, true);
    }
    if sums.current != usize::MAX {
        flush::<BUDGET>(
            sums.current - first,
            (&mut *force, &mut *torque),
            (sums.acc_f, sums.acc_t, sums.acc_e),
            &mut *dissipation,
        );
    }

    // Every grain of the chunk is complete now.
    let len = pos.len();
    let (vel, angle, omega) = (&mut vel[..len], &mut angle[..len], &mut omega[..len]);
    let (force, torque) = (&force[..len], &torque[..len]);
    let range = first..first + len;
    let (inv_mass, inv_inertia) = (
        &inp.inv_mass[range.clone()],
        &inp.inv_inertia[range.clone()],
    );
    let ref_pos = &inp.ref_pos[range];
    let mut moved = false;
    for k in 0..len {
        let m = advance_one::<FRICTION>(
            inp.dt,
            inp.half_skin2,
            &mut pos[k],
            &mut vel[k],
            &mut angle[k],
            &mut omega[k],
            force[k],
            torque[k],
            inv_mass[k],
            inv_inertia[k],
            ref_pos[k],
        );
        moved |= m;
    }
    // The wall disks whose pairs are all here.
    let wall_sum = |k: usize| {
        let run = &inp.j_pairs[inp.j_start[k] as usize..inp.j_start[k + 1] as usize];
        j_side_sum::<FRICTION>(run, |e| out[e - pair0], inp.diameter[k])
    };
    for (&k, sum) in homed.iter().zip(homed_out.iter_mut()) {
        *sum = wall_sum(k as usize);
    }
    // The rows whose pairs are all here, disk by disk, then as rows.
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
    ChunkOutcome {
        flags: StepFlags { moved, too_deep },
        row_force: row_total,
        end_nanos: 0,
    }
}

/// The i-side sums in progress when a pair loop stops (it may resume).
#[derive(Clone, Copy)]
struct PairSums {
    /// The grain being summed (`usize::MAX`: none yet).
    current: usize,
    acc_f: DVec2,
    acc_t: f64,
    acc_e: [f64; 4],
}

impl Default for PairSums {
    fn default() -> Self {
        Self {
            current: usize::MAX,
            acc_f: DVec2::ZERO,
            acc_t: 0.0,
            acc_e: [0.0; 4],
        }
    }
}

/// The pass's hot loop over a run of a chunk's pairs: i's share summed in
/// registers, j's scattered into j when j is in the chunk (`first..end`),
/// stored per pair otherwise. Its own function, so that what the chunk does
/// around it does not change how it is compiled; with `HALO` its run may
/// hold pairs whose j is a halo grain (the chunk's last pairs), without it
/// none, and the loop carries no halo code (97 % of the pairs at N = 4000
/// on two chunks, all on one). Returns whether a contact overlapped too
/// deeply.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn pair_loop<const FRICTION: bool, const BUDGET: bool, const HALO: bool>(
    inp: &PassInputs,
    (first, end): (usize, usize),
    // Each slice a parameter of its own (not in tuples): only then does the
    // compiler know that the stores into `force` leave `pos` alone.
    pos: &[DVec2],
    vel: &[DVec2],
    omega: &[f64],
    wall_pos: &[DVec2],
    wall_vel: &[DVec2],
    force: &mut [DVec2],
    torque: &mut [f64],
    dissipation: &mut [[f64; 4]],
    pairs: &mut [Pair],
    out: &mut [PairForce],
    sums: &mut PairSums,
) -> bool {
    let half_limit = 0.5 * inp.max_overlap_fraction;
    let mut too_deep = false;
    let PairSums {
        mut current,
        mut acc_f,
        mut acc_t,
        mut acc_e,
    } = *sums;
    let law = inp.law;
    for (p, o) in pairs.iter_mut().zip(out.iter_mut()) {
        let (i, j) = (p.i as usize, p.j as usize);
        if i != current {
            if current != usize::MAX {
                flush::<BUDGET>(
                    current - first,
                    (&mut *force, &mut *torque),
                    (acc_f, acc_t, acc_e),
                    &mut *dissipation,
                );
            }
            current = i;
            acc_f = DVec2::ZERO;
            acc_t = 0.0;
            acc_e = [0.0; 4];
        }
        // Indices: first <= i < end (the chunk's pairs), i < j < n
        // (`check_pair_tables`); a j beyond the chunk is a wall disk or a
        // halo grain.
        let li = i - first;
        let (pj, vj, wj) = if j < end {
            let lj = j - first;
            (at(pos, lj), at(vel, lj), at(omega, lj))
        } else if j >= inp.n_grains {
            // Wall disks, from the chunk's copy of them (they do not turn);
            // w < n - n_grains = wall_pos.len() (`check_pair_tables`).
            // (Computing them here from the rows, rather than reading them,
            // costs the loop 4 % on one thread: it is compiled worse.)
            let w = j - inp.n_grains;
            (at(wall_pos, w), at(wall_vel, w), 0.0)
        } else if HALO {
            // A grain beyond the chunk is a halo grain (`Partition::build`);
            // j < n_grains ≤ shadow.len().
            at_ref(inp.shadow, j).load()
        } else {
            // The run stops before the first pair with a halo j.
            unreachable!("pair ({i}, {j}) reaches beyond its chunk before the halo pairs")
        };
        let s = PairState {
            rij: at(pos, li) - pj + p.image,
            di: at(inp.diameter, i),
            dj: at(inp.diameter, j),
            dv: at(vel, li) - vj,
            wi: at(omega, li),
            wj,
        };
        let j_here = j < end;
        match evaluate::<FRICTION>(inp.law, &s, p.history) {
            Some(r) => {
                too_deep |= r.overlap > half_limit * (s.di + s.dj);
                if BUDGET {
                    // Normal dashpot: ξ_n u_n² Δt. Tangential: the work of the
                    // tangential force on the relative motion minus the change
                    // of the spring energy, −f_t u_t Δt − Δ(k_t s²/2), booked as
                    // damping while the contact sticks and as Coulomb sliding
                    // while it slides (where the dashpot alone would
                    // overstate the loss).
                    acc_e[0] += law.xi_n * r.normal_speed * r.normal_speed * law.dt;
                    if FRICTION {
                        let spring_change =
                            0.5 * law.kt * (r.history * r.history - p.history * p.history);
                        let loss = -r.tangential * r.tangential_speed * law.dt - spring_change;
                        acc_e[if r.sliding { 2 } else { 1 }] += loss;
                    }
                }
                acc_f += r.force;
                if FRICTION {
                    p.history = r.history;
                    acc_t -= 0.5 * s.di * r.tangential;
                }
                if j_here {
                    *at_mut(force, j - first) -= r.force;
                    if FRICTION {
                        *at_mut(torque, j - first) -= 0.5 * s.dj * r.tangential;
                    }
                } else {
                    // Read back only for wall disks; j's chunk forms its own.
                    *o = PairForce {
                        force: r.force,
                        tangential: r.tangential,
                    };
                }
            }
            None => {
                if FRICTION {
                    if BUDGET {
                        // The spring is forgotten with its energy.
                        acc_e[3] += 0.5 * law.kt * p.history * p.history;
                    }
                    p.history = 0.0;
                }
                if !j_here {
                    *o = PairForce::default();
                }
            }
        }
    }
    *sums = PairSums {
        current,
        acc_f,
        acc_t,
        acc_e,
    };
    too_deep
}

/// Σ over the pairs (·, k) listed in `run`, in pair order from zero, of what
/// j = k receives: the opposite force, and the torque of the tangential force.
#[inline(always)]
fn j_side_sum<const FRICTION: bool>(
    run: &[u32],
    pair_force: impl Fn(usize) -> PairForce,
    diameter: f64,
) -> (DVec2, f64) {
    let mut f = DVec2::ZERO;
    let mut t = 0.0;
    for &e in run {
        let pf = pair_force(e as usize);
        f -= pf.force;
        if FRICTION {
            t -= 0.5 * diameter * pf.tangential;
        }
    }
    (f, t)
}

/// The pass's inputs and its one chunk of every grain (to be split), with
/// the fields of the scratch the pass does not borrow.
struct PassSetup<'a> {
    inp: PassInputs<'a>,
    chunk: PassChunk<'a>,
    team: Option<&'a Team>,
    end_samples: &'a mut [u32],
}

/// Borrows the pass's inputs (pass `scratch.passes`) and chunk from the
/// grains, the list and the scratch. The grains must not be empty.
fn pass_setup<'a, const BUDGET: bool>(
    law: &'a ContactLaw,
    walls: WallMotion<'a>,
    (g, nl, scratch): (&'a mut Grains, &'a mut NeighborList, &'a mut Scratch),
    (export_in_task, chunk_times): (bool, bool),
    (dt, half_skin2, max_overlap_fraction): (f64, f64, f64),
) -> PassSetup<'a> {
    let (ng, n) = (g.n_grains, g.len());
    let n_disks = (n - ng) / 2;
    let Scratch {
        pair_force,
        exports,
        passes,
        dissipation,
        homed_force,
        wall_copy_pos,
        wall_copy_vel,
        partition,
        chunk_end_nanos,
        end_samples,
        team,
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
        pass: *passes,
        export_in_task,
        n_grains: ng,
        walls,
        pair_start: &nl.pair_start,
        j_start: &nl.j_start,
        j_pairs: &nl.j_pairs,
        started: Instant::now(),
        chunk_end_nanos: if chunk_times { chunk_end_nanos } else { &[] },
        dt,
        half_skin2,
        max_overlap_fraction,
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
    PassSetup {
        inp,
        chunk,
        team: team.as_ref(),
        end_samples,
    }
}

/// Contact forces and grain integration for one step with `chunks` chunks
/// (1 = serial). Fills `force` and `torque` of every disk, wall disks
/// included, and `scratch.row_force` with each wall row's total (as
/// [`row_force`] forms it). The wall disks are where `walls` puts them.
#[allow(clippy::too_many_arguments)]
pub fn forces_and_integrate<const FRICTION: bool, const BUDGET: bool>(
    law: &ContactLaw,
    walls: WallMotion,
    g: &mut Grains,
    nl: &mut NeighborList,
    scratch: &mut Scratch,
    chunks: usize,
    dt: f64,
    half_skin2: f64,
    max_overlap_fraction: f64,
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
    if chunks > 1
        && chunks <= MAX_TEAM_CHUNKS.min(cores())
        && scratch.team.as_ref().map(Team::helpers) != Some(chunks - 1)
    {
        // Without cores to spare (other worlds hold them), the pass falls
        // back on rayon's join; asking again costs one atomic operation.
        scratch.team = None;
        scratch.team = Team::new(chunks - 1);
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
    if BUDGET && scratch.dissipation.len() != ng.div_ceil(BUDGET_BLOCK) {
        // Zeroed by each chunk in its task.
        scratch
            .dissipation
            .resize(ng.div_ceil(BUDGET_BLOCK), [0.0; 4]);
    }
    scratch.passes += 1;
    let on_team = matches!(&scratch.team, Some(t) if t.helpers() + 1 == chunks);

    let mut outcome = ChunkOutcome::default();
    let n_disks = (n - ng) / 2;
    assert!(
        walls.n_disks == n_disks && walls.base_x.len() == n - ng,
        "the walls do not match the wall disks"
    );
    if ng > 0 {
        let chunk_times = chunks > 1;
        let PassSetup {
            inp, chunk, team, ..
        } = pass_setup::<BUDGET>(
            law,
            walls,
            (g, nl, scratch),
            (on_team, chunk_times),
            (dt, half_skin2, max_overlap_fraction),
        );
        if !on_team && chunks > 1 {
            // rayon's join may run the tasks one after the other: export
            // every chunk's boundary before any of them starts.
            let (pos, vel, omega) = (&*chunk.pos, &*chunk.vel, &*chunk.omega);
            for c in 0..chunks {
                export_boundary(&inp, c, (0, 0), (pos, vel, omega), &*chunk.pairs);
            }
        }
        outcome = match team {
            Some(team) if on_team => pass_on_team::<FRICTION, BUDGET>(team, &inp, chunks, chunk),
            _ => pass_chunks::<FRICTION, BUDGET>(&inp, 0, chunks, chunk),
        };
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

/// What [`run_steps`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StepsRun {
    /// Steps taken (at least one).
    pub steps: u64,
    /// The last step's flags (the earlier ones were clear).
    pub flags: StepFlags,
    /// A wall moved more than half the skin in the last step.
    pub walls_moved: bool,
}

/// Sets `abort` if the thread unwinds, so that no part of a multi-step run
/// waits for a step this one will not exchange.
struct AbortOnUnwind<'a>(&'a AtomicBool);

impl Drop for AbortOnUnwind<'_> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            self.0.store(true, Ordering::Release);
        }
    }
}

/// Up to `max_steps` steps of the pass and the walls in one job on the
/// team: each chunk's thread steps its chunk, hands its outcome to the
/// others, and steps its own copy of the walls from everyone's row forces,
/// so that a step costs one exchange between the cores instead of a join,
/// the serial walls and a post (with the cores far apart each of these
/// moves lines between them for ~0.5–1 µs). Every thread takes the same
/// decision from the same outcomes: the run stops after a step that flags
/// (a grain or a wall moved beyond half the skin, a contact too deep) or
/// at `max_steps`, and the caller goes on as after single steps. The bits
/// are those of single steps ([`forces_and_integrate`], then
/// [`Walls::integrate`] and the drive).
///
/// `None`, having done nothing, when the run is not set up for it: no team
/// for `chunks`, a partition to make or rebalance, a wall row without a
/// home chunk. A helper that has not started the job when the stepping
/// thread needs its chunk loses that chunk to it for the rest of the job.
#[allow(clippy::too_many_arguments)]
pub fn run_steps<const FRICTION: bool>(
    law: &ContactLaw,
    walls: &mut Walls,
    lx: f64,
    first_step: u64,
    g: &mut Grains,
    nl: &mut NeighborList,
    scratch: &mut Scratch,
    chunks: usize,
    dt: f64,
    half_skin2: f64,
    max_overlap_fraction: f64,
    max_steps: u64,
) -> Option<StepsRun> {
    use std::sync::Mutex;
    let ng = g.n_grains;
    let n = g.len();
    let n_disks = (n - ng) / 2;
    let part = &scratch.partition;
    let ready = chunks > 1
        && ng > 0
        && part.key == (nl.rebuilds, chunks, ng, n)
        && scratch.steps_since_balance < BALANCE_INTERVAL
        && !nl.needs_rebuild
        && part.row_home.iter().all(Option::is_some)
        && part.homed_walls.is_empty()
        && part.shared_walls.is_empty()
        && matches!(&scratch.team, Some(t) if t.helpers() + 1 == chunks)
        && walls.n_disks == n_disks
        && walls.base_x.len() == n - ng
        && scratch.pair_force.len() == nl.pairs.len()
        && scratch.wall_copy_pos.len() == chunks * (n - ng)
        && scratch.end_samples.len() == chunks * BALANCE_INTERVAL as usize;
    let k_max = max_steps.min(u64::from(BALANCE_INTERVAL - scratch.steps_since_balance));
    if !ready || k_max == 0 {
        return None;
    }
    let ref_walls = nl.ref_walls;
    let p0 = scratch.passes + 1;
    // Every pass of the job is reserved at once: the stamps a failing part
    // sets on unwinding (the job's last pass) stay below any later pass's.
    scratch.passes += k_max;
    let last_pass_stamp = 2 * (p0 + k_max - 1);
    let per_chunk = BALANCE_INTERVAL as usize;
    let first_sample = scratch.steps_since_balance as usize;

    let walls_ref = &*walls;
    let PassSetup {
        inp: base,
        chunk,
        team,
        end_samples,
    } = pass_setup::<false>(
        law,
        walls_ref.motion(),
        (g, nl, scratch),
        // Chunk times are booked from the exchanged outcomes.
        (true, false),
        (dt, half_skin2, max_overlap_fraction),
    );
    let base = PassInputs { pass: p0, ..base };
    let inp = &base;
    let mut pieces: Pieces = Default::default();
    fill_pieces(&mut pieces, chunk, chunks, inp);
    // Step k's outcomes in `exchanged[k % 2]`: a slot is written again two
    // steps later, once every thread has read it (it has exchanged step
    // k + 1 since).
    let exchanged: [[Own<[AtomicU64; REPORT_WORDS]>; MAX_TEAM_CHUNKS]; 2] = Default::default();
    let done: [Own<AtomicU64>; MAX_TEAM_CHUNKS] = Default::default();
    let abort = AtomicBool::new(false);
    // The stepping thread's alone (locked once).
    let samples = Mutex::new(end_samples);
    let result: Mutex<Option<(StepsRun, Walls)>> = Mutex::new(None);
    let team = team?;

    let job = |c: usize, team_steal: &Steal| -> Report {
        // The stamps this part answers for: its chunk's, and on the stepping
        // thread every chunk's (it may hold any). Leaving the run early (a
        // part failed), it sets them to the job's last pass, so that no
        // chunk still running waits for an export that will not come.
        let answers: &[Stamp] = if team_steal.active() {
            &inp.exports.stamps
        } else {
            std::slice::from_ref(&inp.exports.stamps[c])
        };
        let leave = || {
            for s in answers {
                s.0.store(last_pass_stamp, Ordering::Release);
            }
            Report::default()
        };
        if abort.load(Ordering::Acquire) {
            return leave();
        }
        let Some(mut piece) = piece_of(&pieces[c].0).take() else {
            return leave();
        };
        let _abort = AbortOnUnwind(&abort);
        let _release = ReleaseOnUnwind(answers, last_pass_stamp);
        let mut samples = team_steal
            .active()
            .then(|| samples.lock().unwrap_or_else(|e| e.into_inner()));
        let mut my_walls = walls_ref.state_copy();
        // Chunks taken from helpers that never started the job.
        let mut taken: [Option<PassChunk>; MAX_TEAM_CHUNKS] = Default::default();
        let mut known_started = [false; MAX_TEAM_CHUNKS];
        for k in 0..k_max {
            let step_inp = PassInputs {
                walls: WallMotion {
                    n_disks,
                    base_x: &walls_ref.base_x,
                    rows: my_walls.rows(),
                },
                pass: p0 + k,
                started: Instant::now(),
                ..*inp
            };
            let export = |d: usize, p: &PassChunk| export_piece(&step_inp, d, p);
            let steal = |d: usize| {
                if team_steal.take(d)
                    && let Some(p) = piece_of(&pieces[d].0).as_ref()
                {
                    export(d, p);
                }
            };
            let publish = |d: usize, o: ChunkOutcome| {
                let slot = &exchanged[(k % 2) as usize][d].0;
                for (w, r) in slot.iter().zip(o.to_report()) {
                    w.store(r, Ordering::Relaxed);
                }
                done[d].0.store(k + 1, Ordering::Release);
            };
            // A taken chunk exports first: this one may wait for it.
            for (d, p) in taken.iter().enumerate() {
                if let Some(p) = p {
                    export(d, p);
                }
            }
            let steal: Option<&StealExport> = team_steal.active().then_some(&steal);
            publish(
                c,
                run_chunk::<FRICTION, false>(&step_inp, c, piece.reborrow(), steal),
            );
            // The chunks taken so far, each once this step (one may take
            // another); then everyone's step k, in chunk order, taking the
            // chunk of a helper that has not started.
            let mut ran = [false; MAX_TEAM_CHUNKS];
            let mut run_taken = || {
                while let Some(d) = (1..chunks).find(|&d| team_steal.took(d) && !ran[d]) {
                    ran[d] = true;
                    if taken[d].is_none() {
                        taken[d] = piece_of(&pieces[d].0).take();
                    }
                    if let Some(p) = taken[d].as_mut() {
                        publish(
                            d,
                            run_chunk::<FRICTION, false>(&step_inp, d, p.reborrow(), steal),
                        );
                    }
                }
            };
            run_taken();
            let mut combined = ChunkOutcome::default();
            for d in 0..chunks {
                let mut wait = Backoff::new();
                let mut spins = 0u32;
                while done[d].0.load(Ordering::Acquire) <= k {
                    if abort.load(Ordering::Acquire) {
                        // A part failed: the run is lost, and its failure
                        // reaches the caller through the team.
                        return leave();
                    }
                    spins = spins.saturating_add(1);
                    if let Some(steal) = steal
                        && spins > STEAL_AFTER_SPINS
                    {
                        // Chunk d may wait for a later chunk whose helper
                        // has not started: take every such chunk.
                        let later = known_started.iter_mut().enumerate();
                        for (e, known) in later.take(chunks).skip(1) {
                            if !*known && !team_steal.took(e) {
                                steal(e);
                                *known = !team_steal.took(e);
                            }
                        }
                        run_taken();
                    }
                    wait.snooze();
                }
                let slot = &exchanged[(k % 2) as usize][d].0;
                let o =
                    ChunkOutcome::from_report(slot.each_ref().map(|w| w.load(Ordering::Relaxed)));
                if let Some(s) = samples.as_mut() {
                    let nanos = o.end_nanos.clamp(1, u64::from(u32::MAX));
                    s[d * per_chunk + first_sample + k as usize] = nanos as u32;
                }
                combined = combined | o;
            }
            // The walls as the single step moves them.
            let row_force = combined.row_force.map(Option::unwrap_or_default);
            my_walls.integrate(row_force, lx, dt);
            let step = first_step + k + 1;
            let phase = my_walls.drive.phase_at(step, dt);
            my_walls.drive_to(phase);
            let walls_moved = !(my_walls.displacement2_from(&ref_walls) <= half_skin2);
            let flags = combined.flags;
            if flags.moved || flags.too_deep || walls_moved || k + 1 == k_max {
                if team_steal.active() {
                    let run = StepsRun {
                        steps: k + 1,
                        flags,
                        walls_moved,
                    };
                    *result.lock().unwrap_or_else(|e| e.into_inner()) = Some((run, my_walls));
                }
                break;
            }
        }
        Report::default()
    };
    team.run_reporting(&job, &mut []);
    let (run, stepped) = result
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .expect("the stepping thread's part ends with the result unless a part failed, and then run_reporting re-raised the failure");
    walls.take_state(stepped);
    scratch.row_force = walls.force;
    scratch.steps_since_balance += run.steps as u32;
    scratch.passes = p0 + run.steps - 1;
    Some(run)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::grains::GrainSpec;
    use crate::sim::neighbors::Geometry;

    /// A helper's outcome survives its report bit for bit, rows or none.
    #[test]
    fn a_chunk_outcome_goes_through_a_report_unchanged() {
        let rows = [
            [None, None],
            [Some(DVec2::new(-0.0, 1e-300)), None],
            [None, Some(DVec2::new(f64::MAX, -3.25))],
            [Some(DVec2::new(1.5, -2.0)), Some(DVec2::new(-7.0, 0.125))],
        ];
        for (k, row_force) in rows.into_iter().enumerate() {
            for (moved, too_deep) in [(false, false), (true, false), (false, true), (true, true)] {
                let o = ChunkOutcome {
                    flags: StepFlags { moved, too_deep },
                    row_force,
                    end_nanos: 123_456_789 + k as u64,
                };
                let back = ChunkOutcome::from_report(o.to_report());
                assert_eq!(back.flags, o.flags);
                assert_eq!(back.end_nanos, o.end_nanos);
                let bits =
                    |r: [Option<DVec2>; 2]| r.map(|v| v.map(|v| (v.x.to_bits(), v.y.to_bits())));
                assert_eq!(bits(back.row_force), bits(o.row_force));
            }
        }
    }

    /// A dense periodic packing of 120 grains (jittered lattice), so that
    /// pairs cross every chunk boundary and the periodic seam.
    fn packed_list() -> (Grains, NeighborList) {
        let mut seed = 12345u64;
        let mut jitter = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.1
        };
        let specs: Vec<GrainSpec> = (0..120)
            .map(|k| {
                let (x, y) = ((k % 10) as f64, (k / 10) as f64);
                GrainSpec::at_rest(DVec2::new(x + jitter(), y + jitter()), 1.0)
            })
            .collect();
        let mut g = Grains::new(&specs, 0, 1.0);
        let mut nl = NeighborList::default();
        let geo = Geometry {
            lx: 10.0,
            ly_period: Some(12.0),
        };
        nl.rebuild(&mut g, None, geo, 0.3).expect("rebuild");
        (g, nl)
    }

    /// One stalled step must not move the shares; a chunk that is slower
    /// step after step must lose work.
    #[test]
    fn shares_follow_the_typical_step_and_ignore_one_stalled_step() {
        let (g, nl) = packed_list();
        let per_chunk = BALANCE_INTERVAL as usize;
        let mut scratch = Scratch {
            partition: Partition {
                weights: vec![0.5, 0.5],
                ..Partition::default()
            },
            ..Scratch::default()
        };
        let mut shares_after = |chunk0: &dyn Fn(usize) -> u32, chunk1: &dyn Fn(usize) -> u32| {
            scratch.partition.weights = vec![0.5, 0.5];
            scratch.end_samples = (0..per_chunk)
                .map(chunk0)
                .chain((0..per_chunk).map(chunk1))
                .collect();
            scratch.rebalance(&nl, g.n_grains, g.len());
            assert!(
                scratch.end_samples.iter().all(|&t| t == 0),
                "samples restart"
            );
            scratch.partition.weights.clone()
        };
        let stalled = shares_after(&|s| if s == 7 { 10_000_000 } else { 40_000 }, &|_| 40_000);
        assert!((stalled[0] - 0.5).abs() < 1e-12, "{stalled:?}");
        let slower = shares_after(&|_| 40_000, &|_| 60_000);
        // Half the correction: 0.5 · sqrt(mean / time), renormalised.
        let (a, b) = (0.5 * (50.0f64 / 40.0).sqrt(), 0.5 * (50.0f64 / 60.0).sqrt());
        assert!((slower[0] - a / (a + b)).abs() < 1e-12, "{slower:?}");
    }

    #[test]
    fn a_rebalance_keeps_the_lists_where_no_bound_moves_and_makes_them_anew_where_one_does() {
        let (g, nl) = packed_list();
        let (ng, n) = (g.n_grains, g.len());
        let fresh = |weights: Vec<f64>| {
            let mut p = Partition {
                weights,
                ..Partition::default()
            };
            p.build(&nl, ng, n, 2);
            p
        };
        let per_chunk = BALANCE_INTERVAL as usize;
        let mut scratch = Scratch {
            partition: fresh(vec![0.5, 0.5]),
            ..Scratch::default()
        };
        let before = scratch.partition.clone();
        // Chunks that finish together keep their shares, bounds and lists.
        scratch.end_samples = vec![40_000; 2 * per_chunk];
        scratch.rebalance(&nl, ng, n);
        assert!(scratch.partition.shares_give_its_bounds(&nl, ng));
        assert_eq!(scratch.partition, before);
        // A late chunk 0 gives pairs away: its bound moves down, and every
        // list is what a fresh build with the new shares makes.
        scratch.end_samples = (0..2 * per_chunk)
            .map(|s| if s < per_chunk { 90_000 } else { 30_000 })
            .collect();
        scratch.rebalance(&nl, ng, n);
        assert!(scratch.partition.bounds[1] < before.bounds[1]);
        assert_eq!(scratch.partition, fresh(scratch.partition.weights.clone()));
    }

    #[test]
    fn each_chunk_is_checked_once_on_the_pass_threads_and_a_stale_partition_is_not() {
        use std::sync::Mutex;
        let (g, nl) = packed_list();
        let (ng, n) = (g.n_grains, g.len());
        let mut scratch = Scratch::default();
        scratch.partition.weights = vec![0.5, 0.5];
        scratch.partition.build(&nl, ng, n, 2);
        // No team: the caller checks serially.
        assert_eq!(on_pass_threads(&scratch, &nl, (ng, n), &|_, _| true), None);
        scratch.team = Team::within(1, usize::MAX);
        assert!(scratch.team.is_some(), "a helper thread");
        let seen = Mutex::new(Vec::new());
        let record = |grains: Range<usize>, pairs: Range<usize>| {
            seen.lock().unwrap().push((grains.clone(), pairs));
            !grains.contains(&(ng - 1))
        };
        // The last grain (the helper's chunk) fails: so does the check.
        assert_eq!(
            on_pass_threads(&scratch, &nl, (ng, n), &record),
            Some(false)
        );
        let mut seen = seen.into_inner().unwrap();
        seen.sort_by_key(|s| s.0.start);
        let bounds = &scratch.partition.bounds;
        let np = nl.pairs.len();
        assert_eq!(seen.len(), 2);
        assert_eq!(
            (seen[0].0.clone(), seen[1].0.clone()),
            (0..bounds[1], bounds[1]..ng)
        );
        assert_eq!(seen[0].1.start, 0);
        assert_eq!(seen[0].1.end, seen[1].1.start);
        assert_eq!(seen[1].1.end, np);
        assert_eq!(
            on_pass_threads(&scratch, &nl, (ng, n), &|_, _| true),
            Some(true)
        );
        // A list rebuilt since the partition: not this partition's chunks.
        let mut rebuilt = nl.clone();
        rebuilt.rebuilds += 1;
        assert_eq!(
            on_pass_threads(&scratch, &rebuilt, (ng, n), &|_, _| true),
            None
        );
    }

    /// A wall row goes to the chunk that holds every pair of its disks;
    /// where none does, each disk goes to the chunk that holds every pair
    /// it has (or to chunk 0 with none), or is shared: as a brute-force
    /// scan of the pairs' i ends finds.
    #[test]
    fn wall_rows_and_disks_are_homed_in_the_chunk_of_all_their_pairs_or_shared() {
        use crate::sim::params::WallParams;
        use crate::sim::walls::Walls;
        let specs: Vec<GrainSpec> = (0..120)
            .map(|k| {
                let (x, y) = ((k % 10) as f64 + 0.05 * (k % 3) as f64, (k / 10) as f64);
                GrainSpec::at_rest(DVec2::new(x, y), 0.98)
            })
            .collect();
        let mut walls = Walls::new(10.0, -0.95, 11.95, &WallParams::default());
        let mut g = Grains::new(&specs, 2 * walls.n_disks, 1.0);
        let ng = g.n_grains;
        let n = g.len();
        walls.write_disks(&mut g.pos[ng..], &mut g.vel[ng..]);
        let mut nl = NeighborList::default();
        let geo = Geometry {
            lx: 10.0,
            ly_period: None,
        };
        nl.rebuild(&mut g, Some(&mut walls), geo, 0.3)
            .expect("rebuild");
        assert!(nl.pairs.iter().any(|p| p.j as usize >= ng), "wall pairs");
        let (mut seen_rows, mut seen_by_disk) = (0, 0);
        for (chunks, weights) in [
            (2, vec![0.5, 0.5]),
            (3, vec![0.3, 0.3, 0.4]),
            (3, vec![0.1, 0.8, 0.1]),
            (4, vec![0.04, 0.32, 0.32, 0.32]),
            (5, vec![0.02, 0.02, 0.3, 0.3, 0.36]),
            (7, vec![0.02, 0.02, 0.02, 0.3, 0.3, 0.3, 0.04]),
        ] {
            let mut part = Partition {
                weights,
                ..Partition::default()
            };
            part.build(&nl, ng, n, chunks);
            let chunk_of = |i: usize| part.bounds.partition_point(|&b| b <= i) - 1;
            let chunks_of = |disks: Range<usize>| {
                let mut of: Vec<usize> = nl
                    .pairs
                    .iter()
                    .filter(|p| disks.contains(&(p.j as usize)))
                    .map(|p| chunk_of(p.i as usize))
                    .collect();
                of.sort_unstable();
                of.dedup();
                of
            };
            let nd = walls.n_disks;
            let mut want_rows = [None; 2];
            let (mut homed, mut shared) = (vec![Vec::new(); chunks], Vec::new());
            for (side, want) in want_rows.iter_mut().enumerate() {
                let disks = ng + side * nd..ng + (side + 1) * nd;
                match chunks_of(disks.clone()).as_slice() {
                    [] => *want = Some(if side == 0 { 0 } else { chunks - 1 }),
                    [c] => *want = Some(*c),
                    _ => {
                        for k in disks {
                            match chunks_of(k..k + 1).as_slice() {
                                [] => homed[0].push(k as u32),
                                [c] => homed[*c].push(k as u32),
                                _ => shared.push(k as u32),
                            }
                        }
                    }
                }
            }
            assert_eq!(
                part.row_home, want_rows,
                "{chunks} chunks, {:?}",
                part.bounds
            );
            for (c, want) in homed.iter().enumerate() {
                let got = &part.homed_walls[part.homed_bounds[c]..part.homed_bounds[c + 1]];
                assert_eq!(got, want.as_slice(), "{chunks} chunks, chunk {c}");
            }
            assert_eq!(part.shared_walls, shared, "{chunks} chunks");
            seen_rows += part.row_home.iter().flatten().count();
            seen_by_disk += part.homed_walls.len() + part.shared_walls.len();
        }
        // Both ways were met.
        assert!(
            seen_rows > 0 && seen_by_disk > 0,
            "{seen_rows} {seen_by_disk}"
        );
    }

    /// Every chunking (a team, rayon's join, rows with and without a home)
    /// gives the serial run's bits for every disk, wall disks included, and
    /// for the rows' totals, with the wall disks' entries of the arrays set
    /// to NaN before every step: the pass neither reads them nor leaves one
    /// unwritten.
    /// One step of the walled box's pass (friction, no energy budget,
    /// overlaps up to half a diameter).
    fn box_step(
        law: &ContactLaw,
        walls: &crate::sim::walls::Walls,
        (g, nl, scratch): (&mut Grains, &mut NeighborList, &mut Scratch),
        chunks: usize,
        dt: f64,
        half_skin2: f64,
    ) -> StepFlags {
        forces_and_integrate::<true, false>(
            law,
            walls.motion(),
            g,
            nl,
            scratch,
            chunks,
            dt,
            half_skin2,
            0.5,
        )
    }

    /// 120 grains in rows between sheared walls (fixed in y, period 10),
    /// with their list: the walled box of the chunking tests.
    fn walled_box() -> (crate::sim::walls::Walls, Grains, NeighborList) {
        use crate::sim::params::WallParams;
        use crate::sim::walls::{ShearDrive, Walls};
        let specs: Vec<GrainSpec> = (0..120)
            .map(|k| {
                let (x, y) = ((k % 10) as f64 + 0.05 * (k % 3) as f64, (k / 10) as f64);
                let mut s = GrainSpec::at_rest(DVec2::new(x, y), 1.03);
                s.vel = DVec2::new(0.01 * (k % 7) as f64 - 0.03, 0.02 * (k % 5) as f64 - 0.04);
                s.omega = 0.01 * (k % 4) as f64;
                s
            })
            .collect();
        let mut walls = Walls::new(10.0, -0.9, 11.9, &WallParams::default());
        walls.drive = ShearDrive {
            amplitude: 0.2,
            angular_freq: 0.05,
            ..ShearDrive::NONE
        };
        walls.vy = [0.01, -0.02];
        let mut g = Grains::new(&specs, 2 * walls.n_disks, 1.0);
        let ng = g.n_grains;
        let mut nl = NeighborList::default();
        let geo = Geometry {
            lx: 10.0,
            ly_period: None,
        };
        walls.write_disks(&mut g.pos[ng..], &mut g.vel[ng..]);
        nl.rebuild(&mut g, Some(&mut walls), geo, 0.6)
            .expect("rebuild");
        (walls, g, nl)
    }

    #[test]
    fn every_chunking_gives_the_serial_bits_without_reading_the_wall_disk_arrays() {
        use crate::sim::params::Material;
        use std::sync::Arc;
        let dt = 0.05;
        let law = ContactLaw::new(&Material::default(), dt);
        // `late`: a team whose helpers start only after ten steps, so that
        // the stepping thread takes their chunks until then.
        let run = |chunks: usize, weights: Vec<f64>, late: bool| {
            let (mut walls, mut g, mut nl) = walled_box();
            let (ng, n) = (g.n_grains, g.len());
            let mut scratch = Scratch::default();
            scratch.partition.weights = weights;
            let gate = Arc::new(AtomicBool::new(false));
            if late {
                scratch.team = Team::gated(chunks - 1, usize::MAX, Some(gate.clone()));
                assert!(scratch.team.is_some(), "helper threads");
            }
            let mut seen = Vec::new();
            for step in 0..20 {
                if step == 10 {
                    gate.store(true, Ordering::Release);
                }
                walls.drive_to(walls.drive.phase_at(step, dt));
                for k in ng..n {
                    g.pos[k] = DVec2::NAN;
                    g.vel[k] = DVec2::NAN;
                    g.omega[k] = f64::NAN;
                    g.force[k] = DVec2::NAN;
                    g.torque[k] = f64::NAN;
                }
                let state = (&mut g, &mut nl, &mut scratch);
                box_step(&law, &walls, state, chunks, dt, 1.0);
                let bits = |v: DVec2| (v.x.to_bits(), v.y.to_bits());
                seen.extend(g.pos[..ng].iter().map(|&v| bits(v)));
                seen.extend(g.force.iter().map(|&v| bits(v)));
                seen.extend(g.torque.iter().map(|&t| (t.to_bits(), 0)));
                seen.extend(scratch.row_force.iter().map(|&v| bits(v)));
            }
            assert!(
                scratch.row_force.iter().all(|f| f.y != 0.0),
                "both rows in contact: {:?}",
                scratch.row_force
            );
            (seen, scratch.partition.row_home)
        };
        let (serial, _) = run(1, Vec::new(), false);
        let mut homeless = 0;
        for (chunks, weights) in [
            (2, vec![0.5, 0.5]),
            (2, vec![0.2, 0.8]),
            (3, vec![0.3, 0.3, 0.4]),
            (4, vec![0.04, 0.32, 0.32, 0.32]),
            (7, vec![0.02, 0.02, 0.02, 0.3, 0.3, 0.3, 0.04]),
        ] {
            let (got, homes) = run(chunks, weights.clone(), false);
            homeless += homes.iter().filter(|h| h.is_none()).count();
            assert!(got == serial, "{chunks} chunks, rows at home in {homes:?}");
            let (late, _) = run(chunks, weights, true);
            assert!(late == serial, "{chunks} chunks, helpers late");
        }
        assert!(homeless > 0, "a row summed disk by disk was met");
    }

    /// `(pass, chunk)` whose task panics before its pass (tests of failing
    /// parts; passes from `FAILING_PASSES` up are no other test's).
    static FAIL_AT: std::sync::Mutex<Option<(u64, usize)>> = std::sync::Mutex::new(None);
    const FAILING_PASSES: u64 = 1 << 40;

    pub(super) fn fail_if_asked(pass: u64, chunk: usize) {
        if pass >= FAILING_PASSES
            && *FAIL_AT.lock().unwrap_or_else(|e| e.into_inner()) == Some((pass, chunk))
        {
            panic!("chunk {chunk} fails at pass {pass} (asked by a test)");
        }
    }

    /// A chunk failing in the middle of a run of steps, on a helper or on
    /// the stepping thread, with 2 to 4 chunks: the failure reaches the
    /// caller and no part waits for ever (the test would hang). Whether a
    /// part sees the abort before its export (the stamps it then sets) is
    /// left to timing here.
    #[test]
    fn a_chunk_failing_inside_a_run_of_steps_reaches_the_caller() {
        use crate::sim::params::Material;
        let dt = 0.05;
        let law = ContactLaw::new(&Material::default(), dt);
        for (chunks, weights) in [
            (2, vec![0.5, 0.5]),
            (3, vec![0.3, 0.3, 0.4]),
            (4, vec![0.04, 0.32, 0.32, 0.32]),
        ] {
            for failing in 0..chunks {
                let (mut walls, mut g, mut nl) = walled_box();
                let mut scratch = Scratch::default();
                scratch.partition.weights = weights.clone();
                scratch.team = Team::within(chunks - 1, usize::MAX);
                assert!(scratch.team.is_some(), "helper threads");
                // One step makes the partition; the run starts at pass p0.
                scratch.passes = FAILING_PASSES + 100 * (chunks * 8 + failing) as u64;
                let state = (&mut g, &mut nl, &mut scratch);
                box_step(&law, &walls, state, chunks, dt, 1.0);
                if scratch.partition.row_home.iter().any(Option::is_none) {
                    continue;
                }
                let p0 = scratch.passes + 1;
                *FAIL_AT.lock().unwrap_or_else(|e| e.into_inner()) = Some((p0 + 3, failing));
                let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    run_steps::<true>(
                        &law,
                        &mut walls,
                        10.0,
                        1,
                        &mut g,
                        &mut nl,
                        &mut scratch,
                        chunks,
                        dt,
                        1.0,
                        0.5,
                        20,
                    )
                }));
                assert!(r.is_err(), "{chunks} chunks, chunk {failing} failed");
            }
        }
    }

    /// Steps run on the team in jobs of many ([`run_steps`]) give the bits
    /// of single steps followed by the walls' step, with the helpers on
    /// time or late (the stepping thread then runs their chunks for the
    /// whole job, and the helpers join the next job).
    #[test]
    fn runs_of_steps_on_the_team_give_the_bits_of_single_steps() {
        use crate::sim::params::Material;
        use std::sync::Arc;
        let dt = 0.05;
        let (lx, steps) = (10.0, 60u64);
        let law = ContactLaw::new(&Material::default(), dt);
        // `jobs`: None steps one at a time; Some(late) in runs of steps on
        // a team whose helpers start after the first job when `late`.
        // A grain beyond half the skin from where the list was made flags
        // its step (the list is not rebuilt here): the runs stop there, the
        // first after some steps, then at every step.
        let half_skin2 = 0.02 * 0.02;
        let run = |chunks: usize, weights: Vec<f64>, jobs: Option<bool>| {
            let (mut walls, mut g, mut nl) = walled_box();
            walls.control = crate::sim::walls::WallControl::Pressure(2e-3);
            let (ng, n) = (g.n_grains, g.len());
            let mut scratch = Scratch::default();
            scratch.partition.weights = weights;
            let gate = Arc::new(AtomicBool::new(false));
            if jobs.is_some() {
                let late = jobs == Some(true);
                let gate = late.then(|| gate.clone());
                scratch.team = Team::gated(chunks - 1, usize::MAX, gate);
                assert!(scratch.team.is_some(), "helper threads");
            }
            let (mut step, mut in_jobs, mut longest, mut flagged) = (0u64, 0u64, 0u64, 0u64);
            while step < steps {
                let ran = jobs.and_then(|_| {
                    run_steps::<true>(
                        &law,
                        &mut walls,
                        lx,
                        step,
                        &mut g,
                        &mut nl,
                        &mut scratch,
                        chunks,
                        dt,
                        half_skin2,
                        0.5,
                        (steps - step).min(25),
                    )
                });
                match ran {
                    Some(r) => {
                        flagged += u64::from(r.flags.moved);
                        step += r.steps;
                        in_jobs += r.steps;
                        longest = longest.max(r.steps);
                        gate.store(true, Ordering::Release);
                    }
                    None => {
                        let state = (&mut g, &mut nl, &mut scratch);
                        box_step(&law, &walls, state, chunks, dt, half_skin2);
                        walls.integrate(scratch.row_force, lx, dt);
                        step += 1;
                        walls.drive_to(walls.drive.phase_at(step, dt));
                    }
                }
            }
            let bits = |v: DVec2| (v.x.to_bits(), v.y.to_bits());
            let mut seen: Vec<(u64, u64)> = Vec::new();
            seen.extend(g.pos[..ng].iter().map(|&v| bits(v)));
            seen.extend(g.vel[..ng].iter().map(|&v| bits(v)));
            seen.extend(g.omega[..ng].iter().map(|&w| (w.to_bits(), 0)));
            seen.extend(g.angle[..ng].iter().map(|&a| (a.to_bits(), 0)));
            seen.push((scratch.passes, u64::from(scratch.steps_since_balance)));
            seen.extend(g.force[..n].iter().map(|&v| bits(v)));
            seen.extend(g.torque[..n].iter().map(|&t| (t.to_bits(), 0)));
            seen.extend(walls.force.iter().map(|&v| bits(v)));
            for s in 0..2 {
                seen.push((walls.y[s].to_bits(), walls.vy[s].to_bits()));
                seen.push((walls.x_offset[s].to_bits(), walls.vx[s].to_bits()));
            }
            (
                seen,
                scratch.partition.row_home,
                in_jobs,
                (longest, flagged),
            )
        };
        let (single, ..) = run(1, Vec::new(), None);
        let mut on_team = 0;
        for (chunks, weights) in [
            (2, vec![0.5, 0.5]),
            (2, vec![0.2, 0.8]),
            (3, vec![0.3, 0.3, 0.4]),
            (4, vec![0.04, 0.32, 0.32, 0.32]),
        ] {
            for late in [false, true] {
                let (got, homes, in_jobs, (longest, flagged)) =
                    run(chunks, weights.clone(), Some(late));
                assert!(
                    got == single,
                    "{chunks} chunks, late {late}, homes {homes:?}"
                );
                if homes.iter().all(Option::is_some) {
                    // All but the first step (which makes the partition).
                    assert_eq!(in_jobs, steps - 1, "{chunks} chunks, late {late}");
                    assert!(longest > 1, "{chunks} chunks, late {late}");
                    assert!(flagged > 1, "runs stopped at a flagged step");
                    on_team += 1;
                }
            }
        }
        assert!(on_team >= 4, "runs of steps were met: {on_team}");
        // The bottom wall moved under pressure control.
        let (bottom_y, _) = single[single.len() - 4];
        assert_ne!(bottom_y, (-0.9f64).to_bits());
    }

    #[test]
    fn cross_pairs_are_every_pair_between_chunks_once_in_the_order_of_k_sums() {
        let (g, nl) = packed_list();
        let ng = g.n_grains;
        for (chunks, weights) in [
            (2, vec![0.5, 0.5]),
            (2, vec![0.3, 0.7]),
            (3, vec![0.2, 0.5, 0.3]),
            (5, vec![0.2; 5]),
        ] {
            let mut part = Partition {
                weights,
                ..Partition::default()
            };
            part.build(&nl, ng, g.len(), chunks);
            // Inner bounds start blocks of the energy books.
            assert!(
                part.bounds[1..chunks]
                    .iter()
                    .all(|&b| b.is_multiple_of(BUDGET_BLOCK) || b == ng),
                "{:?}",
                part.bounds
            );
            let chunk_of = |k: usize| part.bounds.partition_point(|&b| b <= k) - 1;
            // By brute force: (k, e) for every grain pair across chunks.
            let mut want: Vec<(usize, u32)> = nl
                .pairs
                .iter()
                .enumerate()
                .filter(|(_, p)| chunk_of(p.i as usize) != chunk_of(p.j as usize))
                .map(|(e, p)| (p.j as usize, e as u32))
                .collect();
            want.sort_unstable();
            assert!(
                want.len() > 10,
                "{chunks} chunks: {} cross pairs",
                want.len()
            );
            let got: Vec<(usize, u32)> = part
                .cross_pairs
                .iter()
                .map(|&e| (nl.pairs[e as usize].j as usize, e))
                .collect();
            assert_eq!(got, want, "{chunks} chunks");
            for c in 0..chunks {
                for &e in &part.cross_pairs[part.cross_bounds[c]..part.cross_bounds[c + 1]] {
                    let p = &nl.pairs[e as usize];
                    assert_eq!(
                        chunk_of(p.j as usize),
                        c,
                        "k in the chunk that evaluates it"
                    );
                    assert!(chunk_of(p.i as usize) < c, "i in an earlier chunk");
                }
            }
            let mut halo: Vec<u32> = want.iter().map(|&(k, _)| k as u32).collect();
            halo.dedup();
            assert_eq!(part.halo_grains, halo);
            assert_eq!(part.cross.len(), part.cross_pairs.len());
            for (&e, x) in part.cross_pairs.iter().zip(&part.cross) {
                let p = &nl.pairs[e as usize];
                assert_eq!((x.i, x.k, x.image), (p.i, p.j, p.image));
                assert_eq!(part.cross_ends[x.end as usize], p.i);
                assert_eq!(part.cross_by_pair[x.history as usize], e);
            }
            assert!(part.cross_ends.windows(2).all(|w| w[0] < w[1]));
            assert!(part.cross_by_pair.windows(2).all(|w| w[0] < w[1]));
            // What each chunk exports is its own: grains it holds, pairs it owns.
            for c in 0..chunks {
                let own = part.bounds[c]..part.bounds[c + 1];
                let runs = [
                    (&part.halo_grains, &part.halo_bounds),
                    (&part.cross_ends, &part.end_bounds),
                ];
                for (list, b) in runs {
                    assert!(
                        list[b[c]..b[c + 1]]
                            .iter()
                            .all(|&k| own.contains(&(k as usize)))
                    );
                }
                let by_pair = &part.cross_by_pair;
                let histories = &by_pair[part.history_bounds[c]..part.history_bounds[c + 1]];
                assert!(
                    histories
                        .iter()
                        .all(|&e| own.contains(&(nl.pairs[e as usize].i as usize)))
                );
            }
            for b in [&part.halo_bounds, &part.end_bounds, &part.history_bounds] {
                assert_eq!((b.len(), b[0]), (chunks + 1, 0));
            }
            assert_eq!(part.halo_bounds[chunks], part.halo_grains.len());
            assert_eq!(part.end_bounds[chunks], part.cross_ends.len());
            assert_eq!(part.history_bounds[chunks], part.cross_by_pair.len());
        }
    }
}
