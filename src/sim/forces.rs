//! The step's hot phase: contact forces over the pair list and the
//! symplectic-Euler update of the grains, for any number of threads with
//! bitwise identical results.
//!
//! Every disk k receives (Σ over pairs (·, k)) + (Σ over pairs (k, ·)), each
//! sum formed in pair order starting from zero, the second added only if k
//! owns pairs. The grains are split into C contiguous chunks (C = threads);
//! pairs are sorted by i, so a chunk owns one contiguous run of pairs. A
//! grain k is *deferred* when some pair (i, k) has i in another chunk; wall
//! disks always are.
//!
//! - Pass (one parallel task per chunk, on the stepping thread and the
//!   helpers of a [`Team`]; rayon's join beyond the cores): the chunk walks
//!   its pairs once. i's share is summed in registers over its run of pairs;
//!   j's share is scattered straight into j, or stored per pair when j is
//!   deferred. The non-deferred grains of the chunk are then complete, and
//!   the same task integrates every grain of the chunk without a branch (the
//!   deferred ones with partial sums, to be redone). Grains of other chunks
//!   are only ever seen when deferred, and are read from a copy taken before
//!   the pass, so no task reads what another writes.
//! - Deferred grains (serial, few): the j-side sum from the stored pair forces
//!   in pair order plus the i-side sum, then integration from the pre-step
//!   copy. A wall disk's sum (j side only) is formed by the chunk holding all
//!   its pairs, inside that chunk's task; here only when they span chunks.
//!
//! The per-pair reads of the pass skip the bounds checks: every index is a
//! pair end that `check_pair_tables` checks whenever the list changes, or an
//! offset into a chunk (this and `team` are the engine's only `unsafe`).
//!
//! The sums and their order do not depend on C, so neither do the bits; with
//! C = 1 only the wall disks are deferred and no thread is involved.
//! Everything is monomorphised on `FRICTION`, so μ = 0 runs carry no history,
//! tangential force or torque code at all.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use glam::DVec2;

use super::contact::{ContactLaw, PairState, evaluate};
use super::grains::Grains;
use super::neighbors::{NeighborList, Pair};
use super::team::{Team, cores};

/// What a deferred j needs of a pair's force.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairForce {
    /// Force on i (j receives the opposite).
    pub force: DVec2,
    /// Signed tangential force (torques follow from it).
    pub tangential: f64,
}

/// The chunking of one pair list for one chunk count.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Partition {
    /// Chunk c holds grains `bounds[c]..bounds[c + 1]`.
    pub bounds: Vec<usize>,
    /// Per disk: its j-side sum is formed after the pass.
    pub deferred: Vec<bool>,
    /// The deferred grains (walls excluded), ascending.
    pub deferred_grains: Vec<u32>,
    /// Wall disks whose pairs all lie in one chunk (or that have none),
    /// grouped by chunk: that chunk sums their forces inside its task.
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
        // One chunk needs no shares; keeping those of the last parallel
        // chunking spares re-tuning them when the thread count comes back.
        if chunks > 1 && self.weights.len() != chunks {
            self.weights.clear();
            self.weights.resize(chunks, 1.0 / chunks as f64);
        }
        self.bounds.clear();
        self.bounds.push(0);
        let mut cumulative = 0.0;
        for c in 1..chunks {
            cumulative += self.weights[c - 1];
            let target = (np as f64 * cumulative) as u32;
            let b = nl.pair_start[..=n_grains]
                .partition_point(|&s| s < target)
                .min(n_grains);
            let b = b.max(*self.bounds.last().unwrap_or(&0));
            self.bounds.push(b);
        }
        self.bounds.push(n_grains);
        self.deferred.clear();
        self.deferred.resize(n, false);
        self.deferred[n_grains..].fill(true);
        // 1 + the chunk of grain k (bounds[0] = 0 ≤ k).
        let chunk_of = |k: usize, bounds: &[usize]| bounds.partition_point(|&b| b <= k);
        for p in &nl.pairs {
            let (i, j) = (p.i as usize, p.j as usize);
            if j < n_grains && chunk_of(i, &self.bounds) != chunk_of(j, &self.bounds) {
                self.deferred[j] = true;
            }
        }
        self.deferred_grains.clear();
        self.deferred_grains.extend(
            (0..n_grains)
                .filter(|&k| self.deferred[k])
                .map(|k| k as u32),
        );
        // A wall disk owns no pairs (i < j, walls last): its sum is the
        // j side only, and a chunk holding all of it can form it in its task.
        let home = |k: usize| {
            let mut chunks = nl.j_pairs[nl.j_start[k] as usize..nl.j_start[k + 1] as usize]
                .iter()
                .map(|&e| chunk_of(nl.pairs[e as usize].i as usize, &self.bounds) - 1);
            let first = chunks.next().unwrap_or(0);
            chunks.all(|c| c == first).then_some(first)
        };
        self.homed_walls.clear();
        self.homed_bounds.clear();
        self.shared_walls.clear();
        for c in 0..chunks {
            self.homed_bounds.push(self.homed_walls.len());
            self.homed_walls.extend(
                (n_grains..n)
                    .filter(|&k| home(k) == Some(c))
                    .map(|k| k as u32),
            );
        }
        self.homed_bounds.push(self.homed_walls.len());
        self.shared_walls.extend(
            (n_grains..n)
                .filter(|&k| home(k).is_none())
                .map(|k| k as u32),
        );
        self.key = (nl.rebuilds, chunks, n_grains, n);
    }
}

/// What makes the pass's unchecked per-pair reads sound: the pairs of grain
/// k are `pairs[pair_start[k]..pair_start[k + 1]]`, each (k, j) with
/// k < j < n, and the wall disks (from `n_grains`) own none. Checked whenever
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
}

/// Buffers of the kernels, kept between steps so that the step loop does not
/// allocate.
#[derive(Debug, Default)]
pub struct Scratch {
    /// Per pair whose j is deferred.
    pub pair_force: Vec<PairForce>,
    /// Per grain, the force sum over its pairs (k, ·), for deferred grains.
    pub i_force: Vec<DVec2>,
    /// Per grain, the torque sum over its pairs (k, ·), for deferred grains.
    pub i_torque: Vec<f64>,
    /// Per grain, the energy its pairs (k, ·) dissipated this step:
    /// [normal dashpot, tangential (sticking), Coulomb sliding, spring
    /// energy forgotten when a contact opens] (budget runs only).
    pub dissipation: Vec<[f64; 4]>,
    /// Per homed wall disk (see `Partition::homed_walls`): its force and
    /// torque, formed by its chunk.
    pub homed_force: Vec<(DVec2, f64)>,
    /// Pre-step copy of the deferred grains' positions (other entries unused;
    /// wall disks are read in place).
    pub shadow_pos: Vec<DVec2>,
    /// Pre-step copy of the deferred grains' velocities.
    pub shadow_vel: Vec<DVec2>,
    /// Pre-step copy of the deferred grains' angular velocities.
    pub shadow_omega: Vec<f64>,
    /// Pre-step copy of the deferred grains' angles.
    pub shadow_angle: Vec<f64>,
    /// The current chunking.
    pub partition: Partition,
    /// Per chunk, Σ over recent steps of the time from the start of the pass
    /// to the chunk's end (nanoseconds), for load balancing.
    pub chunk_end_nanos: Vec<AtomicU64>,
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
            i_force: self.i_force.clone(),
            i_torque: self.i_torque.clone(),
            dissipation: self.dissipation.clone(),
            homed_force: self.homed_force.clone(),
            shadow_pos: self.shadow_pos.clone(),
            shadow_vel: self.shadow_vel.clone(),
            shadow_omega: self.shadow_omega.clone(),
            shadow_angle: self.shadow_angle.clone(),
            partition: self.partition.clone(),
            chunk_end_nanos: Vec::new(),
            steps_since_balance: 0,
            team: None,
        }
    }
}

/// Steps between two load-balance adjustments of a parallel partition.
const BALANCE_INTERVAL: u32 = 128;

impl Scratch {
    /// Moves pairs from chunks that finish late to chunks that finish early
    /// (including the time a stolen task waits to start), then re-partitions.
    fn rebalance(&mut self, nl: &NeighborList, n_grains: usize, n: usize) {
        let chunks = self.partition.weights.len();
        self.steps_since_balance = 0;
        let ends = &self.chunk_end_nanos;
        let valid = chunks >= 2
            && ends.len() == chunks
            && ends.iter().all(|t| t.load(Ordering::Relaxed) > 0);
        if !valid {
            ends.iter().for_each(|t| t.store(0, Ordering::Relaxed));
            return;
        }
        let mean = ends
            .iter()
            .map(|t| t.load(Ordering::Relaxed) as f64)
            .sum::<f64>()
            / chunks as f64;
        // Damped: half the correction each time, shares kept within [0.2, 5] / C.
        let w = &mut self.partition.weights;
        for (wc, t) in w.iter_mut().zip(ends) {
            let e = t.swap(0, Ordering::Relaxed) as f64;
            *wc *= (mean / e).sqrt();
            *wc = wc.clamp(0.2 / chunks as f64, 5.0 / chunks as f64);
        }
        let total: f64 = w.iter().sum();
        w.iter_mut().for_each(|x| *x /= total);
        self.partition.build(nl, n_grains, n, chunks);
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
struct PassInputs<'a> {
    law: &'a ContactLaw,
    diameter: &'a [f64],
    inv_mass: &'a [f64],
    inv_inertia: &'a [f64],
    ref_pos: &'a [DVec2],
    deferred: &'a [bool],
    shadow_pos: &'a [DVec2],
    shadow_vel: &'a [DVec2],
    shadow_omega: &'a [f64],
    /// Grains (the wall disks follow).
    n_grains: usize,
    wall_pos: &'a [DVec2],
    wall_vel: &'a [DVec2],
    wall_omega: &'a [f64],
    pair_start: &'a [u32],
    j_start: &'a [u32],
    j_pairs: &'a [u32],
    bounds: &'a [usize],
    homed_bounds: &'a [usize],
    dt: f64,
    half_skin2: f64,
    /// Overlaps beyond this fraction of d_ij flag a blow-up.
    max_overlap_fraction: f64,
    /// Start of the pass and where each chunk books its end time.
    started: Instant,
    chunk_end_nanos: &'a [AtomicU64],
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
    i_force: &'a mut [DVec2],
    i_torque: &'a mut [f64],
    dissipation: &'a mut [[f64; 4]],
    pairs: &'a mut [Pair],
    out: &'a mut [PairForce],
    homed: &'a [u32],
    homed_out: &'a mut [(DVec2, f64)],
}

impl PassChunk<'_> {
    /// Splits off the grains from `at` (absolute index) and their pairs.
    fn split(self, at_chunk: usize, inp: &PassInputs) -> (Self, Self) {
        let at = inp.bounds[at_chunk];
        let g = at - self.first;
        let p = (inp.pair_start[at] - inp.pair_start[self.first]) as usize;
        let h = inp.homed_bounds[at_chunk] - inp.homed_bounds[self.chunk];
        let (ha, hb) = self.homed.split_at(h);
        let (hoa, hob) = self.homed_out.split_at_mut(h);
        let (pa, pb) = self.pos.split_at_mut(g);
        let (va, vb) = self.vel.split_at_mut(g);
        let (aa, ab) = self.angle.split_at_mut(g);
        let (wa, wb) = self.omega.split_at_mut(g);
        let (fa, fb) = self.force.split_at_mut(g);
        let (ta, tb) = self.torque.split_at_mut(g);
        let (ia, ib) = self.i_force.split_at_mut(g);
        let (ja, jb) = self.i_torque.split_at_mut(g);
        // Empty when the energy budget is off.
        let (da, db) = if self.dissipation.is_empty() {
            (Default::default(), Default::default())
        } else {
            self.dissipation.split_at_mut(g)
        };
        let (qa, qb) = self.pairs.split_at_mut(p);
        let (oa, ob) = self.out.split_at_mut(p);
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
            i_force: ia,
            i_torque: ja,
            dissipation: da,
            pairs: qa,
            out: oa,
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
            i_force: ib,
            i_torque: jb,
            dissipation: db,
            pairs: qb,
            out: ob,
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

/// Runs the pass on chunks `c0..c1` (recursive halving with `rayon::join`).
fn pass_chunks<const FRICTION: bool, const BUDGET: bool>(
    inp: &PassInputs,
    c0: usize,
    c1: usize,
    chunk: PassChunk,
) -> StepFlags {
    if c1 - c0 == 1 {
        return run_chunk::<FRICTION, BUDGET>(inp, c0, chunk);
    }
    let cm = (c0 + c1) / 2;
    let (a, b) = chunk.split(cm, inp);
    let (x, y) = rayon::join(
        || pass_chunks::<FRICTION, BUDGET>(inp, c0, cm, a),
        || pass_chunks::<FRICTION, BUDGET>(inp, cm, c1, b),
    );
    x | y
}

/// Chunk c's pass, with its finishing time booked for the load balance.
fn run_chunk<const FRICTION: bool, const BUDGET: bool>(
    inp: &PassInputs,
    c: usize,
    chunk: PassChunk,
) -> StepFlags {
    let flags = pass_one::<FRICTION, BUDGET>(inp, chunk);
    if let Some(t) = inp.chunk_end_nanos.get(c) {
        t.fetch_add(inp.started.elapsed().as_nanos() as u64, Ordering::Relaxed);
    }
    flags
}

/// Most chunks run on a [`Team`] (beyond, or beyond the cores, rayon's join).
const MAX_TEAM_CHUNKS: usize = 8;

/// Runs the pass with chunk 0 on this thread and chunk c on helper c.
fn pass_on_team<const FRICTION: bool, const BUDGET: bool>(
    team: &Team,
    inp: &PassInputs,
    chunks: usize,
    chunk: PassChunk,
) -> StepFlags {
    use std::sync::Mutex;
    let pieces: [Mutex<Option<PassChunk>>; MAX_TEAM_CHUNKS] = Default::default();
    let flags: [Mutex<StepFlags>; MAX_TEAM_CHUNKS] = Default::default();
    let mut rest = chunk;
    for c in 1..chunks {
        let (a, b) = rest.split(c, inp);
        *piece_of(&pieces[c - 1]) = Some(a);
        rest = b;
    }
    *piece_of(&pieces[chunks - 1]) = Some(rest);
    team.run(&|c| {
        if let Some(piece) = piece_of(&pieces[c]).take() {
            let f = run_chunk::<FRICTION, BUDGET>(inp, c, piece);
            *flags[c].lock().unwrap_or_else(|e| e.into_inner()) = f;
        }
    });
    flags[..chunks]
        .iter()
        .map(|f| *f.lock().unwrap_or_else(|e| e.into_inner()))
        .fold(StepFlags::default(), |a, b| a | b)
}

/// The lock of a piece (a poisoned lock still holds its piece).
fn piece_of<'m, 'a>(
    m: &'m std::sync::Mutex<Option<PassChunk<'a>>>,
) -> std::sync::MutexGuard<'m, Option<PassChunk<'a>>> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Books the i-side sums of chunk-local grain k: added to its force and
/// torque when every contribution to k is known here, else kept for the
/// deferred gather.
#[inline(always)]
fn flush<const BUDGET: bool>(
    k: usize,
    deferred: bool,
    (force, torque, i_force, i_torque): (&mut [DVec2], &mut [f64], &mut [DVec2], &mut [f64]),
    (acc_f, acc_t, acc_e): (DVec2, f64, [f64; 4]),
    dissipation: &mut [[f64; 4]],
) {
    if deferred {
        i_force[k] = acc_f;
        i_torque[k] = acc_t;
    } else {
        force[k] += acc_f;
        torque[k] += acc_t;
    }
    if BUDGET && let Some(d) = dissipation.get_mut(k) {
        *d = acc_e;
    }
}

/// One chunk: a single loop over its pairs, then the integration of its
/// non-deferred grains.
#[inline(never)]
fn pass_one<const FRICTION: bool, const BUDGET: bool>(inp: &PassInputs, c: PassChunk) -> StepFlags {
    let PassChunk {
        chunk: _,
        first,
        pos,
        vel,
        angle,
        omega,
        force,
        torque,
        i_force,
        i_torque,
        dissipation,
        pairs,
        out,
        homed,
        homed_out,
    } = c;
    let end = first + pos.len();
    force.fill(DVec2::ZERO);
    torque.fill(0.0);
    let deferred = inp.deferred;
    let half_limit = 0.5 * inp.max_overlap_fraction;
    let mut too_deep = false;
    let mut current = usize::MAX;
    let mut acc_f = DVec2::ZERO;
    let mut acc_t = 0.0;
    let mut acc_e = [0.0; 4];
    let law = inp.law;
    for (p, o) in pairs.iter_mut().zip(out.iter_mut()) {
        let (i, j) = (p.i as usize, p.j as usize);
        if i != current {
            if current != usize::MAX {
                flush::<BUDGET>(
                    current - first,
                    at(deferred, current),
                    (&mut *force, &mut *torque, &mut *i_force, &mut *i_torque),
                    (acc_f, acc_t, acc_e),
                    &mut *dissipation,
                );
            }
            current = i;
            acc_f = DVec2::ZERO;
            acc_t = 0.0;
            acc_e = [0.0; 4];
        }
        // Indices: first <= i < end (the chunk's pairs), i < j < n, and a j
        // that is not deferred lies in the chunk (`check_pair_tables`).
        let li = i - first;
        let (pj, vj, wj) = if j < end {
            let lj = j - first;
            (at(pos, lj), at(vel, lj), at(omega, lj))
        } else if j >= inp.n_grains {
            // Wall disks do not move in the pass: read in place.
            let w = j - inp.n_grains;
            (
                at(inp.wall_pos, w),
                at(inp.wall_vel, w),
                at(inp.wall_omega, w),
            )
        } else {
            (
                at(inp.shadow_pos, j),
                at(inp.shadow_vel, j),
                at(inp.shadow_omega, j),
            )
        };
        let s = PairState {
            rij: at(pos, li) - pj + p.image,
            di: at(inp.diameter, i),
            dj: at(inp.diameter, j),
            dv: at(vel, li) - vj,
            wi: at(omega, li),
            wj,
        };
        let j_deferred = at(deferred, j);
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
                if j_deferred {
                    *o = PairForce {
                        force: r.force,
                        tangential: r.tangential,
                    };
                } else {
                    *at_mut(force, j - first) -= r.force;
                    if FRICTION {
                        *at_mut(torque, j - first) -= 0.5 * s.dj * r.tangential;
                    }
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
                if j_deferred {
                    *o = PairForce::default();
                }
            }
        }
    }
    if current != usize::MAX {
        flush::<BUDGET>(
            current - first,
            deferred[current],
            (&mut *force, &mut *torque, &mut *i_force, &mut *i_torque),
            (acc_f, acc_t, acc_e),
            &mut *dissipation,
        );
    }

    // Every non-deferred grain of the chunk is complete now. The deferred ones
    // are advanced too, with their partial sums, so that the loop has no
    // branch and vectorises; the serial pass redoes them from the pre-step
    // copy, and only the others may flag a move here.
    let len = pos.len();
    let (vel, angle, omega) = (&mut vel[..len], &mut angle[..len], &mut omega[..len]);
    let (force, torque) = (&force[..len], &torque[..len]);
    let range = first..first + len;
    let (inv_mass, inv_inertia) = (
        &inp.inv_mass[range.clone()],
        &inp.inv_inertia[range.clone()],
    );
    let (ref_pos, deferred) = (&inp.ref_pos[range.clone()], &deferred[range]);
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
        moved |= m & !deferred[k];
    }
    // The wall disks whose pairs are all here.
    let pair0 = inp.pair_start[first] as usize;
    for (&k, sum) in homed.iter().zip(homed_out.iter_mut()) {
        let k = k as usize;
        let run = &inp.j_pairs[inp.j_start[k] as usize..inp.j_start[k + 1] as usize];
        *sum = j_side_sum::<FRICTION>(run, |e| out[e - pair0], inp.diameter[k]);
    }
    StepFlags { moved, too_deep }
}

/// Deferred disk k's total: the j-side sum in pair order, plus the i-side sum
/// if k owns any pairs.
#[inline(always)]
fn gather_deferred<const FRICTION: bool>(
    nl: &NeighborList,
    s: &Scratch,
    k: usize,
    diameter: f64,
) -> (DVec2, f64) {
    let run = &nl.j_pairs[nl.j_start[k] as usize..nl.j_start[k + 1] as usize];
    let (mut f, mut t) = j_side_sum::<FRICTION>(run, |e| s.pair_force[e], diameter);
    if nl.pair_start[k + 1] > nl.pair_start[k] {
        f += s.i_force[k];
        t += s.i_torque[k];
    }
    (f, t)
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

/// Contact forces and grain integration for one step with `chunks` chunks
/// (1 = serial). Fills `force` and `torque` of every disk, wall disks
/// included.
#[allow(clippy::too_many_arguments)]
pub fn forces_and_integrate<const FRICTION: bool, const BUDGET: bool>(
    law: &ContactLaw,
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
    if scratch.partition.key != (nl.rebuilds, chunks, ng, n) {
        check_pair_tables(nl, ng, n);
        scratch.partition.build(nl, ng, n, chunks);
    } else if chunks > 1 && scratch.steps_since_balance >= BALANCE_INTERVAL {
        scratch.rebalance(nl, ng, n);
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
    if scratch.chunk_end_nanos.len() != chunks {
        scratch.chunk_end_nanos = (0..chunks).map(|_| AtomicU64::new(0)).collect();
        scratch.steps_since_balance = 0;
    }
    scratch.steps_since_balance += 1;
    let np = nl.pairs.len();
    scratch.pair_force.resize(np, PairForce::default());
    scratch.i_force.resize(n, DVec2::ZERO);
    scratch.i_torque.resize(n, 0.0);
    if BUDGET {
        // Grains without pairs (k, ·) dissipate nothing through them.
        scratch.dissipation.clear();
        scratch.dissipation.resize(n, [0.0; 4]);
    }
    let homed = scratch.partition.homed_walls.len();
    scratch.homed_force.resize(homed, (DVec2::ZERO, 0.0));
    scratch.shadow_pos.resize(n, DVec2::ZERO);
    scratch.shadow_vel.resize(n, DVec2::ZERO);
    scratch.shadow_omega.resize(n, 0.0);
    scratch.shadow_angle.resize(n, 0.0);
    // The pass sees deferred grains of other chunks only through this
    // pre-step copy.
    for &k in &scratch.partition.deferred_grains {
        let k = k as usize;
        scratch.shadow_pos[k] = g.pos[k];
        scratch.shadow_vel[k] = g.vel[k];
        scratch.shadow_omega[k] = g.omega[k];
        scratch.shadow_angle[k] = g.angle[k];
    }

    let mut flags = StepFlags::default();
    if ng > 0 {
        // Every per-disk array is sliced to n, so that the unchecked reads
        // of disk indices < n stay inside them.
        let (pos, wall_pos) = g.pos[..n].split_at_mut(ng);
        let (vel, wall_vel) = g.vel[..n].split_at_mut(ng);
        let (omega, wall_omega) = g.omega[..n].split_at_mut(ng);
        let inp = PassInputs {
            law,
            diameter: &g.diameter[..n],
            inv_mass: &g.inv_mass,
            inv_inertia: &g.inv_inertia,
            ref_pos: &nl.ref_pos,
            deferred: &scratch.partition.deferred,
            shadow_pos: &scratch.shadow_pos,
            shadow_vel: &scratch.shadow_vel,
            shadow_omega: &scratch.shadow_omega,
            n_grains: ng,
            wall_pos,
            wall_vel,
            wall_omega,
            pair_start: &nl.pair_start,
            j_start: &nl.j_start,
            j_pairs: &nl.j_pairs,
            bounds: &scratch.partition.bounds,
            homed_bounds: &scratch.partition.homed_bounds,
            started: Instant::now(),
            chunk_end_nanos: if chunks > 1 {
                &scratch.chunk_end_nanos
            } else {
                &[]
            },
            dt,
            half_skin2,
            max_overlap_fraction,
        };
        let chunk = PassChunk {
            chunk: 0,
            first: 0,
            pos,
            vel,
            angle: &mut g.angle[..ng],
            omega,
            force: &mut g.force[..ng],
            torque: &mut g.torque[..ng],
            i_force: &mut scratch.i_force[..ng],
            i_torque: &mut scratch.i_torque[..ng],
            dissipation: if BUDGET {
                &mut scratch.dissipation[..ng]
            } else {
                &mut []
            },
            pairs: &mut nl.pairs,
            out: &mut scratch.pair_force,
            homed: &scratch.partition.homed_walls,
            homed_out: &mut scratch.homed_force,
        };
        flags = match &scratch.team {
            Some(team) if team.helpers() + 1 == chunks => {
                pass_on_team::<FRICTION, BUDGET>(team, &inp, chunks, chunk)
            }
            _ => pass_chunks::<FRICTION, BUDGET>(&inp, 0, chunks, chunk),
        };
    }

    // Deferred grains, then the wall disks (moved by the walls, not here).
    for idx in 0..scratch.partition.deferred_grains.len() {
        let k = scratch.partition.deferred_grains[idx] as usize;
        let (f, t) = gather_deferred::<FRICTION>(nl, scratch, k, g.diameter[k]);
        g.force[k] = f;
        g.torque[k] = t;
        // Undo the pass's advance with the partial sums.
        g.pos[k] = scratch.shadow_pos[k];
        g.vel[k] = scratch.shadow_vel[k];
        g.omega[k] = scratch.shadow_omega[k];
        g.angle[k] = scratch.shadow_angle[k];
        flags.moved |= advance_one::<FRICTION>(
            dt,
            half_skin2,
            &mut g.pos[k],
            &mut g.vel[k],
            &mut g.angle[k],
            &mut g.omega[k],
            f,
            t,
            g.inv_mass[k],
            g.inv_inertia[k],
            nl.ref_pos[k],
        );
    }
    let homed = scratch.partition.homed_walls.iter();
    for (&k, &(f, t)) in homed.zip(&scratch.homed_force) {
        g.force[k as usize] = f;
        g.torque[k as usize] = t;
    }
    for idx in 0..scratch.partition.shared_walls.len() {
        let k = scratch.partition.shared_walls[idx] as usize;
        let (f, t) = gather_deferred::<FRICTION>(nl, scratch, k, g.diameter[k]);
        g.force[k] = f;
        g.torque[k] = t;
    }
    flags
}
