//! The pass on a [`Team`]: chunk 0 on the stepping thread, chunk c on
//! helper c, a late helper's chunk taken by the stepping thread; and checks
//! run on the threads that hold each chunk's lines.

use std::ops::Range;
use std::sync::atomic::{AtomicBool, Ordering};

use crossbeam_utils::CachePadded;

use super::chunk::{ChunkOutcome, PassChunk, PassInputs};
use super::exchange::export_boundary;
use super::team::{Report, Steal, Team};
use super::{NoHook, ReleaseOnUnwind, Scratch, run_chunk};
use crate::sim::neighbors::NeighborList;

/// Most chunks run on a [`Team`] (beyond, or beyond the cores, rayon's join).
pub(super) const MAX_TEAM_CHUNKS: usize = 8;

/// Called by a chunk on the stepping thread with a chunk whose export it
/// has waited for in vain: takes that chunk from its late helper, if the
/// helper has not claimed it, and exports its boundary at once.
pub(super) type StealExport<'a> = dyn Fn(usize) + Sync + 'a;

/// Spins on a missing export stamp before the stepping thread looks whether
/// the chunk's helper has started at all (it exports first thing, about a
/// µs after the post; the stamp is normally long there).
pub(super) const STEAL_AFTER_SPINS: u32 = 64;

/// The pieces of a pass on a team, chunk c's at `[c]`, each on lines of its
/// own: a helper locks and takes its own, and next to another they would
/// move between the cores.
pub(super) type Pieces<'a> =
    [CachePadded<std::sync::Mutex<Option<PassChunk<'a>>>>; MAX_TEAM_CHUNKS];

/// Exports chunk `d`'s boundary from its piece `p` now (a chunk taken from
/// a late helper): see [`export_boundary`].
pub(super) fn export_piece(inp: &PassInputs, d: usize, p: &PassChunk) {
    let pair0 = inp.pair_start[p.first] as usize;
    let state = (&*p.pos, &*p.vel, &*p.omega);
    export_boundary(inp, d, (p.first, pair0), state, &*p.pairs);
}

/// Splits `chunk` (every grain) into the pieces of `chunks` chunks, in
/// place (through `get_mut`: no other thread sees them before the post).
pub(super) fn fill_pieces<'a>(
    pieces: &mut Pieces<'a>,
    chunk: PassChunk<'a>,
    chunks: usize,
    inp: &PassInputs,
) {
    let mut rest = chunk;
    for c in 1..chunks {
        let (a, b) = rest.split(c, inp);
        *pieces[c - 1].get_mut().unwrap_or_else(|e| e.into_inner()) = Some(a);
        rest = b;
    }
    *pieces[chunks - 1]
        .get_mut()
        .unwrap_or_else(|e| e.into_inner()) = Some(rest);
}

/// Runs the pass with chunk 0 on this thread and chunk c on helper c.
pub(super) fn pass_on_team<const FRICTION: bool, const BUDGET: bool>(
    team: &Team,
    inp: &PassInputs,
    chunks: usize,
    chunk: PassChunk,
) -> ChunkOutcome {
    use std::sync::Mutex;
    let mut pieces: Pieces = Default::default();
    fill_pieces(&mut pieces, chunk, chunks, inp);
    let run_piece = |c: usize, steal: Option<&StealExport>| {
        let piece = piece_of(&pieces[c]).take()?;
        Some(run_chunk::<FRICTION, BUDGET, NoHook>(inp, c, piece, steal))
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
                && let Some(p) = piece_of(&pieces[d]).as_ref()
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
            (1..chunks).find(|&d| team_steal.took(d) && piece_of(&pieces[d]).is_some())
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
pub(super) fn piece_of<'m, 'a>(
    m: &'m std::sync::Mutex<Option<PassChunk<'a>>>,
) -> std::sync::MutexGuard<'m, Option<PassChunk<'a>>> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}
