//! Runs of steps in one job on the team: each thread steps its chunk and its
//! own copy of the walls, one exchange between the cores per step.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use crossbeam_utils::CachePadded;

use super::chunk::{ChunkOutcome, PassChunk, PassInputs};
use super::exchange::Stamp;
use super::on_team::{
    MAX_TEAM_CHUNKS, Pieces, STEAL_AFTER_SPINS, StealExport, export_piece, fill_pieces, piece_of,
};
use super::team::{Backoff, REPORT_WORDS, Report, Steal};
use super::{
    BALANCE_INTERVAL, ChunkHook, NoHook, PassSetup, ReleaseOnUnwind, Scratch, pass_setup, run_chunk,
};
use crate::sim::contact::ContactLaw;
use crate::sim::grains::Grains;
use crate::sim::kernel::{StepConstants, StepFlags};
use crate::sim::neighbors::NeighborList;
use crate::sim::walls::{WallMotion, Walls};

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
pub(super) struct AbortOnUnwind<'a>(&'a AtomicBool);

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
/// are those of single steps: the same phases (`World`'s step), the pass
/// ([`forces_and_integrate`](super::forces_and_integrate)) then
/// [`Walls::step`].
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
    constants: &StepConstants,
    max_steps: u64,
) -> Option<StepsRun> {
    run_steps_hooked::<FRICTION, NoHook>(
        law, walls, lx, first_step, g, nl, scratch, chunks, constants, max_steps,
    )
}

/// [`run_steps`] with a [`ChunkHook`] before each chunk's pass.
#[allow(clippy::too_many_arguments)]
pub(super) fn run_steps_hooked<const FRICTION: bool, H: ChunkHook>(
    law: &ContactLaw,
    walls: &mut Walls,
    lx: f64,
    first_step: u64,
    g: &mut Grains,
    nl: &mut NeighborList,
    scratch: &mut Scratch,
    chunks: usize,
    constants: &StepConstants,
    max_steps: u64,
) -> Option<StepsRun> {
    let StepConstants { dt, half_skin2, .. } = *constants;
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
        constants,
    );
    let base = PassInputs { pass: p0, ..base };
    let inp = &base;
    let mut pieces: Pieces = Default::default();
    fill_pieces(&mut pieces, chunk, chunks, inp);
    // Step k's outcomes in `exchanged[k % 2]`: a slot is written again two
    // steps later, once every thread has read it (it has exchanged step
    // k + 1 since).
    let exchanged: [[CachePadded<[AtomicU64; REPORT_WORDS]>; MAX_TEAM_CHUNKS]; 2] =
        Default::default();
    let done: [CachePadded<AtomicU64>; MAX_TEAM_CHUNKS] = Default::default();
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
                s.store(last_pass_stamp, Ordering::Release);
            }
            Report::default()
        };
        if abort.load(Ordering::Acquire) {
            return leave();
        }
        let Some(mut piece) = piece_of(&pieces[c]).take() else {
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
                    && let Some(p) = piece_of(&pieces[d]).as_ref()
                {
                    export(d, p);
                }
            };
            let publish = |d: usize, o: ChunkOutcome| {
                let slot = &exchanged[(k % 2) as usize][d];
                for (w, r) in slot.iter().zip(o.to_report()) {
                    w.store(r, Ordering::Relaxed);
                }
                done[d].store(k + 1, Ordering::Release);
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
                run_chunk::<FRICTION, false, H>(&step_inp, c, piece.reborrow(), steal),
            );
            // The chunks taken so far, each once this step (one may take
            // another); then everyone's step k, in chunk order, taking the
            // chunk of a helper that has not started.
            let mut ran = [false; MAX_TEAM_CHUNKS];
            let mut run_taken = || {
                while let Some(d) = (1..chunks).find(|&d| team_steal.took(d) && !ran[d]) {
                    ran[d] = true;
                    if taken[d].is_none() {
                        taken[d] = piece_of(&pieces[d]).take();
                    }
                    if let Some(p) = taken[d].as_mut() {
                        publish(
                            d,
                            run_chunk::<FRICTION, false, H>(&step_inp, d, p.reborrow(), steal),
                        );
                    }
                }
            };
            run_taken();
            let mut combined = ChunkOutcome::default();
            for d in 0..chunks {
                let mut wait = Backoff::new();
                let mut spins = 0u32;
                while done[d].load(Ordering::Acquire) <= k {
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
                let slot = &exchanged[(k % 2) as usize][d];
                let o =
                    ChunkOutcome::from_report(slot.each_ref().map(|w| w.load(Ordering::Relaxed)));
                if let Some(s) = samples.as_mut() {
                    let nanos = o.end_nanos.clamp(1, u64::from(u32::MAX));
                    s[d * per_chunk + first_sample + k as usize] = nanos as u32;
                }
                combined = combined | o;
            }
            // The walls' phase, as the single step has it.
            let row_force = combined.row_force.map(Option::unwrap_or_default);
            let next_step = first_step + k + 1;
            let walls_moved =
                my_walls.step(row_force, (lx, dt), next_step, (&ref_walls, half_skin2));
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
