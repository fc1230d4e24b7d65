//! What the chunks of a pass hand each other: the pre-step state of the
//! other ends of their cross pairs (the halo grains and the cross ends) and
//! the cross pairs' histories, written by the chunk that owns them and
//! stamped, read by the chunk that needs them once the stamp is in.

use std::ops::Range;
use std::sync::atomic::{AtomicU64, Ordering};

use crossbeam_utils::CachePadded;
use glam::DVec2;

use super::chunk::PassInputs;
use super::on_team::{STEAL_AFTER_SPINS, StealExport};
use super::partition::{Partition, fit_len};
use super::team::prefetch;
use crate::sim::neighbors::Pair;

/// A disk's pre-step kinematics as its chunk exports them to another in the
/// same pass. Atomics (plain moves on x86), so that one task may write them
/// while another holds the buffer; the chunk's stamp orders the two.
#[derive(Debug, Default)]
pub struct SharedKinematics {
    pub(super) pos: [AtomicU64; 2],
    pub(super) vel: [AtomicU64; 2],
    pub(super) omega: AtomicU64,
}

impl SharedKinematics {
    #[inline(always)]
    pub(super) fn store(&self, pos: DVec2, vel: DVec2, omega: f64) {
        let put = |a: &AtomicU64, x: f64| a.store(x.to_bits(), Ordering::Relaxed);
        put(&self.pos[0], pos.x);
        put(&self.pos[1], pos.y);
        put(&self.vel[0], vel.x);
        put(&self.vel[1], vel.y);
        put(&self.omega, omega);
    }

    #[inline(always)]
    pub(super) fn load(&self) -> (DVec2, DVec2, f64) {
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
pub type Stamp = CachePadded<AtomicU64>;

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
    pub(super) fn fit(&mut self, part: &Partition, n_grains: usize, n_pairs: usize) {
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

/// Chunk `c`'s share of the boundary, at once: see [`export_ends`] and
/// [`export_halo`].
pub(super) fn export_boundary(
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
pub(super) fn export_ends(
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
    out.stamps[c].store(inp.ends_in(), Ordering::Release);
}

/// Chunk `c`'s late share of the boundary: the pre-step state of its halo
/// grains, which the earlier chunks read near the end of their walks (so a
/// chunk writes it some way into its own, when the lines it asked for are
/// its); then its stamp at [`PassInputs::all_in`].
#[inline(never)]
pub(super) fn export_halo(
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
    out.stamps[c].store(inp.all_in(), Ordering::Release);
}

/// Waits until the stamps of the chunks in `chunks` are at `stamp` or beyond
/// (at once when the boundary was exported before the pass).
#[inline(never)]
pub(super) fn wait_for_exports(
    inp: &PassInputs,
    chunks: std::ops::Range<usize>,
    stamp: u64,
    steal: Option<&StealExport>,
) {
    let first = chunks.start;
    for (d, s) in inp.exports.stamps[chunks].iter().enumerate() {
        let mut rounds = 0u32;
        while s.load(Ordering::Acquire) < stamp {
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
pub(super) fn shadow_lines<'a>(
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
pub(super) fn end_lines<'a>(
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
pub(super) fn fetch_together<'a>(lines: impl Iterator<Item = &'a AtomicU64>) {
    let mut any = 0u64;
    for w in lines {
        any ^= w.load(Ordering::Relaxed);
    }
    std::hint::black_box(any);
}
