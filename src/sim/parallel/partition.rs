//! How the grains are cut into chunks for one pair list and chunk count:
//! the bounds, the cross pairs between chunks, which chunk sums each wall
//! disk, and the load balance that moves the bounds.

use std::ops::Range;

use glam::DVec2;

use super::{BALANCE_INTERVAL, Scratch};
use crate::sim::kernel::BUDGET_BLOCK;
use crate::sim::neighbors::NeighborList;

/// The chunking of one pair list for one chunk count.
#[derive(Clone, Debug, Default, PartialEq)]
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
        // How many cross pairs (and homed or shared wall disks) there are
        // depends on the shares, that is on the measured times: room for as
        // many as there could be, so that no rebalance allocates inside the
        // step loop (reserved, never touched).
        reserve_lists(self, (n_grains, n), nl.pairs.len());
        self.set_bounds(nl, n_grains, chunks);
        self.list_cross_pairs(nl, chunks);
        self.index_cross_pairs(nl);
        self.set_export_bounds(nl, chunks);
        self.home_wall_disks(nl, n_grains, n, chunks);
        self.key = (nl.rebuilds, chunks, n_grains, n);
    }

    /// The chunk bounds from the shares (even shares when the chunk count
    /// changed).
    fn set_bounds(&mut self, nl: &NeighborList, n_grains: usize, chunks: usize) {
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
    }

    /// The cross pairs (i, k) with i in an earlier chunk than k, chunk by
    /// chunk of k (`cross_pairs`, `cross_bounds`), and their k ends
    /// (`halo_grains`).
    fn list_cross_pairs(&mut self, nl: &NeighborList, chunks: usize) {
        self.halo_grains.clear();
        self.cross_pairs.clear();
        self.cross_bounds.clear();
        self.cross_bounds.push(0);
        for c in 0..chunks {
            // Pair e's i lies in an earlier chunk exactly when e is below the
            // chunk's first pair (see `chunk_of_pair`).
            let first_pair = nl.pair_start[self.bounds[c]];
            for k in self.bounds[c]..self.bounds[c + 1] {
                let before = self.cross_pairs.len();
                let run = &nl.j_pairs[nl.j_start[k] as usize..nl.j_start[k + 1] as usize];
                // In pair order, so the earlier chunks' pairs come first.
                self.cross_pairs
                    .extend(run.iter().copied().take_while(|&e| e < first_pair));
                if self.cross_pairs.len() > before {
                    self.halo_grains.push(k as u32);
                }
            }
            self.cross_bounds.push(self.cross_pairs.len());
        }
    }

    /// The cross pairs in pair order (`cross_by_pair`), their i ends
    /// (`cross_ends`), and each as k's chunk evaluates it (`cross`).
    fn index_cross_pairs(&mut self, nl: &NeighborList) {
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
    }

    /// Each chunk's run of the lists it exports: `halo_bounds`,
    /// `end_bounds` (by grain) and `history_bounds` (by pair).
    fn set_export_bounds(&mut self, nl: &NeighborList, chunks: usize) {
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
    }

    /// Which chunk sums the wall disks: a whole row's home (`row_home`),
    /// else each disk's own (`homed_walls`, `homed_bounds`), else none
    /// (`shared_walls`, summed after the pass).
    fn home_wall_disks(&mut self, nl: &NeighborList, n_grains: usize, n: usize, chunks: usize) {
        let inner = &self.bounds[1..chunks];
        let home = |k: usize| sole_chunk(nl, inner, k..k + 1, 0);
        // The rows: bottom disks, then top (as many each). A row without
        // pairs sums to zero anywhere: in its own side's chunk.
        let n_disks = (n - n_grains) / 2;
        let row_of = |k: usize| usize::from(k - n_grains >= n_disks);
        self.row_home = [(0, 0), (1, chunks - 1)].map(|(side, empty)| {
            let disks = n_grains + side * n_disks..n_grains + (side + 1) * n_disks;
            (n_disks > 0)
                .then(|| sole_chunk(nl, inner, disks, empty))
                .flatten()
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
    }

    /// Whether the shares give the bounds this partition has (then `build`
    /// would make it again as it is).
    pub(super) fn shares_give_its_bounds(&self, nl: &NeighborList, n_grains: usize) -> bool {
        let inner = self.weights.len().saturating_sub(1);
        self.bounds.len() == inner + 2
            && inner_bounds(&self.weights[..inner], nl, n_grains)
                .eq(self.bounds[1..=inner].iter().copied())
    }
}

/// The chunk of pair e's i end, given the bounds between chunks (`inner`).
/// Pair e's i is below grain b exactly when e < pair_start[b] (pairs in i
/// order), so the pair itself is not read: in a parallel run its line sits,
/// freshly written, in another core's cache.
fn chunk_of_pair(nl: &NeighborList, inner: &[usize], e: u32) -> usize {
    inner.iter().take_while(|&&b| nl.pair_start[b] <= e).count()
}

/// The one chunk holding every pair (·, k) of the wall disks `disks`: None
/// when they span chunks, `empty` when they have none. A wall disk owns no
/// pairs (i < j, walls last): its sum is the j side only, and a chunk
/// holding all of it can form it in its task.
fn sole_chunk(
    nl: &NeighborList,
    inner: &[usize],
    disks: Range<usize>,
    empty: usize,
) -> Option<usize> {
    let mut of = disks
        .flat_map(|k| &nl.j_pairs[nl.j_start[k] as usize..nl.j_start[k + 1] as usize])
        .map(|&e| chunk_of_pair(nl, inner, e));
    let first = of.next().unwrap_or(empty);
    of.all(|c| c == first).then_some(first)
}

/// The bounds between chunks whose shares of the pairs are `shares` (all
/// but the last chunk's): grain indices, ascending, each on a multiple of
/// [`BUDGET_BLOCK`] or at `n_grains`.
pub(super) fn inner_bounds<'a>(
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
pub(super) fn reserve_lists(part: &mut Partition, (n_grains, n): (usize, usize), n_pairs: usize) {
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

/// Gives `v` the length `len`, with room for `most` (a later partition with
/// more needs no allocation inside the step loop).
pub(crate) fn fit_len<T: Default>(v: &mut Vec<T>, len: usize, most: usize) {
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
pub(crate) fn check_pair_tables(nl: &NeighborList, n_grains: usize, n: usize) {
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

impl Scratch {
    /// Moves pairs from chunks that finish late to chunks that finish early
    /// (including the time a task waits to start), then re-partitions.
    pub(super) fn rebalance(&mut self, nl: &NeighborList, n_grains: usize, n: usize) {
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
