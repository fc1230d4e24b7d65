//! The physics of a step, without threads: contact forces over a run of the
//! pair list (normal spring–dashpot, tangential spring with history, the
//! Coulomb rescale, torques), the j-side sums, and the symplectic-Euler
//! update of the grains. [`forces_and_integrate`] does it on a whole world;
//! the parallel pass (`sim::parallel`) calls [`pair_loop`] on each chunk.
//!
//! Every disk k receives (Σ over pairs (·, k)) + (Σ over pairs (k, ·)),
//! each sum formed in pair order starting from zero, the second added only
//! if k owns pairs. Pairs are sorted by i with i < j, so walking them once
//! in order does exactly that: j's share is scattered into j as it comes
//! (every pair (·, j) precedes j's own), i's share is summed in registers
//! over i's run and added when the run ends. The parallel pass keeps these
//! sums and their order, hence the bits, for any chunking.
//!
//! Everything is monomorphised on `FRICTION`, so μ = 0 runs carry no
//! history, tangential force or torque code at all, and on `BUDGET`, so the
//! energy books cost nothing when they are off.

use glam::DVec2;

use super::contact::{ContactLaw, PairState, evaluate};
use super::grains::Grains;
use super::neighbors::{NeighborList, Pair};

/// What a pair's force gives its j end (stored per pair when j lies beyond
/// the run the pair loop walks).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PairForce {
    /// Force on i (j receives the opposite).
    pub force: DVec2,
    /// Signed tangential force (torques follow from it).
    pub tangential: f64,
}

/// What one step of the kernel found.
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

/// The step's constants the kernel needs besides the contact law.
#[derive(Clone, Copy, Debug)]
pub struct StepConstants {
    /// Time step Δt.
    pub dt: f64,
    /// (skin / 2)²: a grain that moved farther since the last rebuild flags
    /// one.
    pub half_skin2: f64,
    /// Overlaps beyond this fraction of d_ij flag a blow-up.
    pub max_overlap_fraction: f64,
}

/// Grains per block of the energy books' sums. Chunk bounds are multiples
/// of it, so that every block lies in one chunk and its sum, hence the
/// books, are the same bits for any chunking. Small, so that the load
/// balance keeps its resolution (16 grains: under 1 % of a chunk at
/// N = 4000).
pub const BUDGET_BLOCK: usize = 16;

/// `s[k]` without the bounds check, for the per-pair reads: every index is
/// a pair end (the pair tables are checked whenever the list changes:
/// `parallel::check_pair_tables`) or an offset into a run of grains, read
/// from arrays sliced to the disk count.
#[allow(unsafe_code)]
#[inline(always)]
pub(crate) fn at<T: Copy>(s: &[T], k: usize) -> T {
    debug_assert!(k < s.len());
    // SAFETY: k < s.len(), see above.
    unsafe { *s.get_unchecked(k) }
}

/// `&s[k]` without the bounds check (as [`at`]).
#[allow(unsafe_code)]
#[inline(always)]
pub(crate) fn at_ref<T>(s: &[T], k: usize) -> &T {
    debug_assert!(k < s.len());
    // SAFETY: k < s.len(), see `at`.
    unsafe { s.get_unchecked(k) }
}

/// `&mut s[k]` without the bounds check (as [`at`]).
#[allow(unsafe_code)]
#[inline(always)]
pub(crate) fn at_mut<T>(s: &mut [T], k: usize) -> &mut T {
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
pub(crate) fn advance_one<const FRICTION: bool>(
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

/// Symplectic Euler for a run of grains (arrays from its first grain);
/// returns whether one moved more than half the skin.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn integrate<const FRICTION: bool>(
    c: &StepConstants,
    (pos, vel, angle, omega): (&mut [DVec2], &mut [DVec2], &mut [f64], &mut [f64]),
    (force, torque): (&[DVec2], &[f64]),
    (inv_mass, inv_inertia): (&[f64], &[f64]),
    ref_pos: &[DVec2],
) -> bool {
    let len = pos.len();
    let (vel, angle, omega) = (&mut vel[..len], &mut angle[..len], &mut omega[..len]);
    let (force, torque) = (&force[..len], &torque[..len]);
    let (inv_mass, inv_inertia, ref_pos) = (&inv_mass[..len], &inv_inertia[..len], &ref_pos[..len]);
    let mut moved = false;
    for k in 0..len {
        moved |= advance_one::<FRICTION>(
            c.dt,
            c.half_skin2,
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
    }
    moved
}

/// The i-side sums in progress when a pair loop stops (it may resume).
#[derive(Clone, Copy)]
pub(crate) struct PairSums {
    /// The grain being summed (`usize::MAX`: none yet).
    pub current: usize,
    pub acc_f: DVec2,
    pub acc_t: f64,
    pub acc_e: [f64; 4],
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

impl PairSums {
    /// Books the grain in progress, if any (`first`: the run's first grain).
    #[inline(always)]
    pub fn finish<const BUDGET: bool>(
        self,
        first: usize,
        (force, torque): (&mut [DVec2], &mut [f64]),
        dissipation: &mut [[f64; 4]],
    ) {
        if self.current != usize::MAX {
            flush::<BUDGET>(
                self.current - first,
                (force, torque),
                (self.acc_f, self.acc_t, self.acc_e),
                dissipation,
            );
        }
    }
}

/// Books the i-side sums of run-local grain k, whose j side is complete.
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

/// The disks a pair loop meets beyond its run of grains (wall disks, and in
/// a parallel pass the grains of other chunks), and where the forces on
/// them go.
pub(crate) trait FarEnds {
    /// Position, velocity and spin of disk `j`, beyond the run.
    fn kinematics(&self, j: usize) -> (DVec2, DVec2, f64);
    /// Takes the force of the walk's `k`-th pair, whose j is beyond the run
    /// (its zero when the pair does not touch).
    fn take(&mut self, k: usize, f: PairForce);
}

/// A run that holds every disk: nothing lies beyond it.
pub(crate) struct NothingFar;

impl FarEnds for NothingFar {
    #[inline(always)]
    fn kinematics(&self, j: usize) -> (DVec2, DVec2, f64) {
        unreachable!("disk {j} beyond a run that holds every disk")
    }

    #[inline(always)]
    fn take(&mut self, _: usize, _: PairForce) {}
}

/// A run of grains as the pair loop sees it: the arrays from its first
/// grain (`first`), one past its last disk being `first + pos.len()`.
pub(crate) struct Run<'a> {
    pub first: usize,
    pub pos: &'a [DVec2],
    pub vel: &'a [DVec2],
    pub omega: &'a [f64],
    pub force: &'a mut [DVec2],
    pub torque: &'a mut [f64],
    /// The run's blocks of the energy books (empty without them).
    pub dissipation: &'a mut [[f64; 4]],
}

/// Kept whole on purpose: it is the hot loop, and one body keeps the
/// current i's running sums in registers without relying on how helpers
/// would be inlined. The loop over a run of pairs whose i ends lie in `run` (in pair
/// order): i's share summed in registers, j's scattered into j when j is in
/// the run, handed to `far` otherwise. `diameter` is indexed by disk. Its
/// own function, so that what its caller does around it does not change
/// how it is compiled. Returns whether a contact overlapped too deeply.
#[inline(never)]
pub(crate) fn pair_loop<const FRICTION: bool, const BUDGET: bool, F: FarEnds>(
    law: &ContactLaw,
    max_overlap_fraction: f64,
    diameter: &[f64],
    run: Run,
    far: &mut F,
    pairs: &mut [Pair],
    sums: &mut PairSums,
) -> bool {
    let Run {
        first,
        pos,
        vel,
        omega,
        force,
        torque,
        dissipation,
    } = run;
    let end = first + pos.len();
    let half_limit = 0.5 * max_overlap_fraction;
    let mut too_deep = false;
    let PairSums {
        mut current,
        mut acc_f,
        mut acc_t,
        mut acc_e,
    } = *sums;
    for (k, p) in pairs.iter_mut().enumerate() {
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
        // Indices: first <= i < end (the run's pairs), i < j < n (the pair
        // tables); a j beyond the run is the caller's.
        let li = i - first;
        let j_here = j < end;
        let (pj, vj, wj) = if j_here {
            let lj = j - first;
            (at(pos, lj), at(vel, lj), at(omega, lj))
        } else {
            far.kinematics(j)
        };
        let s = PairState {
            rij: at(pos, li) - pj + p.image,
            di: at(diameter, i),
            dj: at(diameter, j),
            dv: at(vel, li) - vj,
            wi: at(omega, li),
            wj,
        };
        match evaluate::<FRICTION>(law, &s, p.history) {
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
                    far.take(
                        k,
                        PairForce {
                            force: r.force,
                            tangential: r.tangential,
                        },
                    );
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
                    far.take(k, PairForce::default());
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
pub(crate) fn j_side_sum<const FRICTION: bool>(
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

/// Contact forces on every disk (wall disks included, where the arrays put
/// them) and the update of every grain, on this thread. The pair tables of
/// `nl` must have been checked for this list and these disk counts
/// (`parallel::check_pair_tables`); `dissipation` holds the energy books'
/// blocks (`BUDGET` only).
pub fn forces_and_integrate<const FRICTION: bool, const BUDGET: bool>(
    law: &ContactLaw,
    g: &mut Grains,
    nl: &mut NeighborList,
    dissipation: &mut [[f64; 4]],
    c: &StepConstants,
) -> StepFlags {
    let (ng, n) = (g.n_grains, g.len());
    let (force, torque) = (&mut g.force[..n], &mut g.torque[..n]);
    force.fill(DVec2::ZERO);
    torque.fill(0.0);
    if BUDGET {
        dissipation.fill([0.0; 4]);
    }
    let mut sums = PairSums::default();
    let too_deep = pair_loop::<FRICTION, BUDGET, _>(
        law,
        c.max_overlap_fraction,
        &g.diameter[..n],
        Run {
            first: 0,
            pos: &g.pos[..n],
            vel: &g.vel[..n],
            omega: &g.omega[..n],
            force: &mut *force,
            torque: &mut *torque,
            dissipation: &mut *dissipation,
        },
        &mut NothingFar,
        &mut nl.pairs,
        &mut sums,
    );
    sums.finish::<BUDGET>(0, (&mut *force, &mut *torque), dissipation);
    let moved = integrate::<FRICTION>(
        c,
        (
            &mut g.pos[..ng],
            &mut g.vel[..ng],
            &mut g.angle[..ng],
            &mut g.omega[..ng],
        ),
        (&force[..ng], &torque[..ng]),
        (&g.inv_mass, &g.inv_inertia),
        &nl.ref_pos,
    );
    StepFlags { moved, too_deep }
}
