//! The threads of the parallel pass: the stepping thread and `C − 1` helper
//! threads that wait for work by spinning, so that handing a chunk over costs
//! well under a microsecond instead of a fork-join's wake-up.
//!
//! A step's pass is short (tens of µs); between two passes the helpers would
//! go to sleep in a work-stealing pool, and waking a sleeping thread on a
//! virtual machine takes 10–50 µs, as long as the pass itself or longer.
//! Helpers here spin for a while after each job and only then park, so a run
//! that steps continuously never sleeps, and an idle one costs no CPU.
//!
//! A helper *claims* its part before it touches the job, and the stepping
//! thread takes every part that is still unclaimed when it has done its own
//! (or sooner, through [`Steal`]). A helper that the host has descheduled
//! (another process on its core, a vCPU the hypervisor stopped) then costs
//! the step its part's time on this thread, not the milliseconds until the
//! helper runs again.
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::{self, JoinHandle, Thread};
use std::time::{Duration, Instant};

use crossbeam_utils::CachePadded;

/// How long an idle helper yields (after its 2000 rounds of pure spinning)
/// before it parks.
const SPIN_BEFORE_PARK: Duration = Duration::from_micros(500);

/// One job: called once for each part 0..C, part 0 on the stepping thread,
/// part h on helper h or, when h was late, on the stepping thread; the
/// stepping thread's calls get the [`Steal`] of the run, the helpers' one
/// that takes nothing. It returns the part's [`Report`].
type Job<'a> = dyn Fn(usize, &Steal<'_>) -> Report + Sync + 'a;

/// Words of what a part found, handed back with its end
/// ([`Team::run_reporting`]).
pub const REPORT_WORDS: usize = 6;

/// What a part hands back: on the line its helper signals its end on, so
/// that the stepping thread has it with the signal (a line of its own
/// would be one more move between the cores, each way, every job).
pub type Report = [u64; REPORT_WORDS];

/// What the stepping thread writes to post a job, read by the spinning
/// helpers: one line, so that posting moves one line between the cores.
struct Post {
    /// Bumped by the stepping thread to post a job.
    epoch: AtomicU64,
    /// The current job: a pointer to a `&Job` on the stepping thread's stack,
    /// valid until each part is done or taken by the stepping thread.
    job: AtomicPtr<()>,
}

/// Who holds part h of job e: the claim word is 2e for helper h, 2e + 1 for
/// the stepping thread; at the post of job e it holds job e − 1's.
const BY_CALLER: u64 = 1;

/// One helper's side of the hand-off.
struct Part {
    /// See [`BY_CALLER`]. Written by the helper when it claims, by the
    /// stepping thread only when `progress` shows no start: so in the usual
    /// case the line stays in the helper's cache and the claim costs no
    /// transfer between the cores.
    claim: CachePadded<AtomicU64>,
    /// 2e − 1 once the helper has claimed its part of job e, 2e once it has
    /// finished it (what the stepping thread waits on), with its report.
    progress: CachePadded<Progress>,
}

/// A helper's progress word and its part's report, on one line.
struct Progress {
    word: AtomicU64,
    report: [AtomicU64; REPORT_WORDS],
}

impl Part {
    /// The helper holds its part of job `epoch` (claimed, perhaps finished).
    fn started(&self, epoch: u64) -> bool {
        self.progress.word.load(Ordering::Acquire) >= 2 * epoch - 1
    }
}

/// The state the stepping thread shares with its helpers.
struct Shared {
    post: CachePadded<Post>,
    /// Index h − 1 for helper h.
    parts: Box<[Part]>,
    /// A helper's job panicked.
    panicked: AtomicBool,
    /// Set to stop the helpers.
    quit: AtomicBool,
    /// Helpers that are (about to be) parked.
    parked: AtomicUsize,
}

impl Shared {
    /// Claims part `h` (1..C) of job `epoch` for `who` (0: its helper,
    /// [`BY_CALLER`]); false when the other side holds it.
    fn claim(&self, h: usize, epoch: u64, who: u64) -> bool {
        let word = &*self.parts[h - 1].claim;
        let v = word.load(Ordering::Acquire);
        v >> 1 == epoch - 1
            && word
                .compare_exchange(v, 2 * epoch + who, Ordering::AcqRel, Ordering::Acquire)
                .is_ok()
    }

    /// Whether a helper's part panicked, clearing the flag. A load first,
    /// not a swap: the flag's line, where the helpers read `quit` in every
    /// job, stays shared with them while it is clear.
    fn take_panicked(&self) -> bool {
        let p = self.panicked.load(Ordering::Relaxed);
        if p {
            self.panicked.store(false, Ordering::Relaxed);
        }
        p
    }

    /// Takes part `h` of job `epoch` for the stepping thread if its helper
    /// has not started it (read first: the claim's line stays the helper's).
    fn take(&self, h: usize, epoch: u64) -> bool {
        !self.parts[h - 1].started(epoch) && self.claim(h, epoch, BY_CALLER)
    }
}

/// The stepping thread's handle on the parts of the running job: it may take
/// one whose helper has not claimed it yet, and must then run it itself.
pub struct Steal<'t> {
    /// The team and the job's epoch; `None` in the helpers' parts.
    run: Option<(&'t Shared, u64)>,
    /// Bit h: the stepping thread took part h. Kept here, so that the join
    /// reads a helper's claim word (its line: it would have to come back
    /// before the helper's next claim) only when the helper's progress
    /// shows no start: when unwinding, or between its claim and its mark.
    taken: AtomicU64,
}

impl<'t> Steal<'t> {
    /// The stepping thread's handle on job `epoch` of `shared`, or (`None`)
    /// a helper's, which takes nothing.
    fn new(run: Option<(&'t Shared, u64)>) -> Self {
        Self {
            run,
            taken: AtomicU64::new(0),
        }
    }

    /// This is the stepping thread's handle (a helper's takes nothing).
    pub fn active(&self) -> bool {
        self.run.is_some()
    }

    /// Takes part `h` (1..C) for the stepping thread if its helper has not
    /// claimed it: then the caller runs it before its part returns (the team
    /// will not). Always false on a helper.
    pub fn take(&self, h: usize) -> bool {
        let took = self.run.is_some_and(|(shared, epoch)| {
            (1..=shared.parts.len()).contains(&h) && !self.took(h) && shared.take(h, epoch)
        });
        if took {
            self.taken.fetch_or(1 << h, Ordering::Relaxed);
        }
        took
    }

    /// The stepping thread has taken part `h` (always false on a helper,
    /// and for a part the team does not have).
    pub fn took(&self, h: usize) -> bool {
        h <= MAX_HELPERS && self.taken.load(Ordering::Relaxed) & (1 << h) != 0
    }
}

/// Helper threads alive in the process: at most one per spare core, so that
/// several worlds stepping at once (a sweep preparing its packings in
/// parallel) never have more spinning threads than cores; the others use
/// rayon's join, which shares the pool's threads cooperatively.
static HELPERS_ALIVE: AtomicUsize = AtomicUsize::new(0);

/// The machine's cores (asked once: the query reads files on Linux).
pub fn cores() -> usize {
    static CORES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *CORES.get_or_init(|| thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Takes `want` of the `limit` slots counted by `alive`, all or none.
fn reserve(alive: &AtomicUsize, want: usize, limit: usize) -> bool {
    alive
        .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
            (n + want <= limit).then_some(n + want)
        })
        .is_ok()
}

/// Most helpers of a team (the parts taken by the stepping thread are bits
/// of one word).
pub const MAX_HELPERS: usize = 63;

/// The helper threads of one world.
pub struct Team {
    shared: Arc<Shared>,
    /// Slots of `HELPERS_ALIVE` this team holds.
    reserved: usize,
    helpers: Vec<(JoinHandle<()>, Thread)>,
    /// Serialises `run`: two jobs posted at once would share the one job
    /// slot. A world steps from one thread at a time, so this is never
    /// contended; it keeps `run` sound for any caller.
    lock: Mutex<()>,
}

impl std::fmt::Debug for Team {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Team({} helpers)", self.helpers.len())
    }
}

impl Team {
    /// A team with `helpers` helper threads, or `None` when the process has
    /// no spare cores left for them or a thread cannot be started (the
    /// caller then uses the work-stealing pool). Allocates nothing when it
    /// returns `None` for want of cores, so it may be asked every step.
    pub fn new(helpers: usize) -> Option<Self> {
        Self::within(helpers, cores().saturating_sub(1))
    }

    /// As [`Team::new`], with at most `limit` helpers alive in the process.
    pub(crate) fn within(helpers: usize, limit: usize) -> Option<Self> {
        Self::gated(helpers, limit, None)
    }

    /// As [`Team::within`], with helpers that do not start before `gate`
    /// opens (a late helper, for tests).
    pub(crate) fn gated(
        helpers: usize,
        limit: usize,
        gate: Option<Arc<AtomicBool>>,
    ) -> Option<Self> {
        if helpers > MAX_HELPERS || !reserve(&HELPERS_ALIVE, helpers, limit) {
            return None;
        }
        let shared = Arc::new(Shared {
            post: CachePadded::new(Post {
                epoch: AtomicU64::new(0),
                job: AtomicPtr::new(std::ptr::null_mut()),
            }),
            parts: (0..helpers)
                .map(|_| Part {
                    claim: CachePadded::new(AtomicU64::new(0)),
                    progress: CachePadded::new(Progress {
                        word: AtomicU64::new(0),
                        report: Default::default(),
                    }),
                })
                .collect(),
            panicked: AtomicBool::new(false),
            quit: AtomicBool::new(false),
            parked: AtomicUsize::new(0),
        });
        let mut team = Self {
            shared,
            reserved: helpers,
            helpers: Vec::with_capacity(helpers),
            lock: Mutex::new(()),
        };
        for index in 1..=helpers {
            let shared = team.shared.clone();
            let gate = gate.clone();
            // No job is posted before the team exists.
            let handle = thread::Builder::new()
                .name(format!("granrheo-helper-{index}"))
                .spawn(move || {
                    // A team dropped before its gate opened (a failed test)
                    // must still be able to join its helpers.
                    while gate.as_ref().is_some_and(|g| !g.load(Ordering::Acquire))
                        && !shared.quit.load(Ordering::Acquire)
                    {
                        thread::sleep(Duration::from_micros(100));
                    }
                    helper_loop(&shared, index, 0)
                })
                .ok()?;
            let t = handle.thread().clone();
            team.helpers.push((handle, t));
        }
        Some(team)
    }

    /// Helper threads.
    pub fn helpers(&self) -> usize {
        self.helpers.len()
    }

    /// Runs `job(0, steal)` here and `job(h, _)` on helper h = 1..C, or here
    /// for each part whose helper has not claimed it when part 0 is done,
    /// and returns when all are done. A panic in a helper's part is
    /// re-raised here.
    pub fn run(&self, job: &(dyn Fn(usize, &Steal<'_>) + Sync)) {
        self.run_reporting(
            &|h, steal| {
                job(h, steal);
                Report::default()
            },
            &mut [],
        );
    }

    /// As [`Team::run`], with what part h returns in `reports[h]` (for the
    /// parts `reports` has room for). When a helper's part panics, the panic
    /// is re-raised here and `reports` holds nothing of that job's for it.
    pub fn run_reporting(&self, job: &Job<'_>, reports: &mut [Report]) {
        let _serial = self.lock.lock().unwrap_or_else(|e| e.into_inner());
        let shared = &*self.shared;
        let job_ref: &Job<'_> = job;
        // A helper's failure in a job whose own part also failed was never
        // reported: it is not this job's.
        shared.take_panicked();
        let post = &*shared.post;
        post.job
            .store(&job_ref as *const &Job<'_> as *mut (), Ordering::Relaxed);
        let epoch = post.epoch.fetch_add(1, Ordering::SeqCst) + 1;
        if shared.parked.load(Ordering::SeqCst) > 0 {
            for (_, t) in &self.helpers {
                t.unpark();
            }
        }
        let steal = Steal::new(Some((shared, epoch)));
        // Whatever happens to our own part, `job` must outlive the helpers'
        // use of it: settle every part before leaving, even when unwinding.
        struct Settle<'a, 's>(&'a Steal<'s>);
        impl Drop for Settle<'_, '_> {
            fn drop(&mut self) {
                let steal = self.0;
                let Some((shared, epoch)) = steal.run else {
                    return;
                };
                for (h, part) in (1..).zip(&shared.parts) {
                    // Taken here (when unwinding: never to be run), or the
                    // helper's to wait for: its progress line is the only
                    // one of its lines read here once it has started.
                    if steal.took(h) || steal.take(h) {
                        continue;
                    }
                    let mut wait = Backoff::new();
                    while part.progress.word.load(Ordering::Acquire) < 2 * epoch {
                        // Never parks: the helper is working.
                        wait.snooze();
                    }
                }
            }
        }
        let settle = Settle(&steal);
        let mut keep = |h: usize, report: Report| {
            if let Some(r) = reports.get_mut(h) {
                *r = report;
            }
        };
        keep(0, job(0, &steal));
        // A helper that has not claimed its part by now is late (it starts
        // well under a µs after the post when its core is free): its part
        // is run here, where it may take still later parts in turn.
        for h in 1..=shared.parts.len() {
            if steal.take(h) {
                keep(h, job(h, &steal));
            }
        }
        drop(settle);
        // Settled (each helper's end read with acquire): their reports.
        for (h, part) in (1..).zip(&shared.parts) {
            if !steal.took(h) {
                keep(
                    h,
                    part.progress
                        .report
                        .each_ref()
                        .map(|w| w.load(Ordering::Relaxed)),
                );
            }
        }
        if shared.take_panicked() {
            panic!("a helper thread of the parallel pass panicked");
        }
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        self.shared.quit.store(true, Ordering::SeqCst);
        self.shared.post.epoch.fetch_add(1, Ordering::SeqCst);
        for (handle, t) in self.helpers.drain(..) {
            t.unpark();
            let _ = handle.join();
        }
        HELPERS_ALIVE.fetch_sub(self.reserved, Ordering::AcqRel);
    }
}

/// Waiting: a few µs of pure spinning, then spinning that yields the core
/// to any other runnable thread (so that more busy threads than cores, as
/// when several worlds step at once, share the cores instead of fighting
/// for them), and after [`SPIN_BEFORE_PARK`] the advice to park.
pub(crate) struct Backoff {
    /// When the yielding began (the clock is read only once spinning is over).
    since: Option<Instant>,
    rounds: u32,
}

impl Backoff {
    pub(crate) fn new() -> Self {
        Self {
            since: None,
            rounds: 0,
        }
    }

    /// Waits a little; true once it is time to park.
    pub(crate) fn snooze(&mut self) -> bool {
        self.rounds = self.rounds.saturating_add(1);
        if self.rounds < 2000 {
            std::hint::spin_loop();
            false
        } else {
            thread::yield_now();
            self.since.get_or_insert_with(Instant::now).elapsed() > SPIN_BEFORE_PARK
        }
    }
}

/// Bytes of the posting thread's stack, from the job's reference up (into
/// its callers' frames), that a helper asks for at once when it takes a
/// job: the job reaches its inputs through a chain of references into
/// those frames, freshly written on the other core, and each link fetched
/// in turn costs ~0.25 µs when the host puts the cores far apart.
const FRAME_PREFETCH_BYTES: usize = 4096;

/// Asks for the line at `at`, to be read or (`WRITE`) written: a hint that
/// reads and writes nothing and cannot fault, whatever the address; none
/// off x86-64.
#[inline(always)]
pub(crate) fn prefetch<const WRITE: bool>(at: *const u8) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_ET0, _MM_HINT_T0, _mm_prefetch};
        // SAFETY: SSE is part of x86-64, and a prefetch of any address
        // reads and writes nothing.
        #[allow(unsafe_code)]
        unsafe {
            if WRITE {
                _mm_prefetch::<_MM_HINT_ET0>(at.cast());
            } else {
                _mm_prefetch::<_MM_HINT_T0>(at.cast());
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = at;
}

/// A helper: runs part `index` of every job posted after epoch `seen`.
fn helper_loop(shared: &Shared, index: usize, mut seen: u64) {
    loop {
        // Spin, then park, until the epoch moves.
        let mut wait = Backoff::new();
        let epoch = loop {
            let e = shared.post.epoch.load(Ordering::Acquire);
            if e != seen {
                break e;
            }
            if wait.snooze() {
                shared.parked.fetch_add(1, Ordering::SeqCst);
                // Re-check after announcing: the poster bumps the epoch and
                // then reads `parked`, so one of us sees the other.
                if shared.post.epoch.load(Ordering::SeqCst) == seen {
                    thread::park();
                }
                shared.parked.fetch_sub(1, Ordering::SeqCst);
                wait = Backoff::new();
            }
        };
        seen = epoch;
        if shared.quit.load(Ordering::SeqCst) {
            return;
        }
        // Claimed before the job is touched: once the stepping thread has
        // taken the part, it may return and the job be gone.
        if !shared.claim(index, epoch, 0) {
            continue;
        }
        let progress = &*shared.parts[index - 1].progress;
        progress.word.store(2 * epoch - 1, Ordering::Release);
        let ptr = shared.post.job.load(Ordering::Acquire) as *const &Job<'static>;
        for offset in (0..FRAME_PREFETCH_BYTES).step_by(64) {
            prefetch::<false>(ptr.cast::<u8>().wrapping_add(offset));
        }
        // SAFETY: `Team::run_reporting` stored a pointer to a `&Job` that lives on its
        // stack, then bumped the epoch (release; we read it with acquire), and
        // does not return, even when unwinding, before each part is either
        // taken by it or marked finished by its helper; this part is ours (the
        // claim above), so the reference and what it borrows are alive for
        // the whole call below. The 'static is never relied on beyond it.
        #[allow(unsafe_code)]
        let job: &Job<'static> = unsafe { *ptr };
        let none = Steal::new(None);
        match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| job(index, &none))) {
            Ok(report) => {
                for (w, r) in progress.report.iter().zip(report) {
                    w.store(r, Ordering::Relaxed);
                }
            }
            Err(_) => shared.panicked.store(true, Ordering::Relaxed),
        }
        progress.word.store(2 * epoch, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn helpers_are_reserved_all_or_none_up_to_the_limit() {
        let alive = AtomicUsize::new(0);
        assert!(reserve(&alive, 1, 3));
        assert!(reserve(&alive, 2, 3));
        assert!(!reserve(&alive, 1, 3));
        alive.fetch_sub(2, Ordering::AcqRel);
        assert!(!reserve(&alive, 3, 3));
        assert!(reserve(&alive, 2, 3));
        assert_eq!(alive.load(Ordering::Relaxed), 3);
    }

    #[test]
    fn every_part_runs_once_per_job_and_sees_the_callers_data() {
        let team = Team::within(3, usize::MAX).expect("threads");
        for round in 0..2000u64 {
            let hits: Vec<AtomicU64> = (0..4).map(|_| AtomicU64::new(0)).collect();
            team.run(&|k, _| {
                hits[k].fetch_add(round + 1, Ordering::Relaxed);
            });
            for h in &hits {
                assert_eq!(h.load(Ordering::Relaxed), round + 1);
            }
        }
    }

    #[test]
    fn parked_helpers_wake_for_the_next_job() {
        let team = Team::within(1, usize::MAX).expect("threads");
        let n = AtomicU64::new(0);
        team.run(&|_, _| {
            n.fetch_add(1, Ordering::Relaxed);
        });
        thread::sleep(SPIN_BEFORE_PARK * 4);
        team.run(&|_, _| {
            n.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(n.load(Ordering::Relaxed), 4);
    }

    /// Part 0's work in a test: long enough for a running helper to claim
    /// its part before the caller takes it.
    fn busy_long_enough_for_a_helper_to_claim() {
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_micros(50) {
            std::hint::spin_loop();
        }
    }

    /// Helpers that have not started: the caller runs every part, each
    /// once; once they start, they take their parts again.
    #[test]
    fn the_parts_of_late_helpers_are_run_by_the_caller_once() {
        let gate = Arc::new(AtomicBool::new(false));
        let team = Team::gated(3, usize::MAX, Some(gate.clone())).expect("threads");
        let me = thread::current().id();
        let run_counting = |round: u64| {
            let hits: Vec<AtomicU64> = (0..4).map(|_| AtomicU64::new(0)).collect();
            let here = AtomicU64::new(0);
            team.run(&|k, _| {
                hits[k].fetch_add(round + 1, Ordering::Relaxed);
                if k == 0 {
                    busy_long_enough_for_a_helper_to_claim();
                }
                if thread::current().id() == me {
                    here.fetch_add(1, Ordering::Relaxed);
                }
            });
            for h in &hits {
                assert_eq!(h.load(Ordering::Relaxed), round + 1);
            }
            here.load(Ordering::Relaxed)
        };
        for round in 0..200 {
            assert_eq!(run_counting(round), 4, "every part here");
        }
        gate.store(true, Ordering::Release);
        let mut helped = false;
        for round in 0..2000 {
            helped |= run_counting(round) < 4;
            if helped && round > 200 {
                break;
            }
        }
        assert!(helped, "the helpers took parts once started");
    }

    /// Part 0 takes part 2 from its late helper and runs it; the team then
    /// runs parts 1 and 3 (their helpers late too), each once.
    #[test]
    fn part_zero_may_take_a_late_part_and_run_it() {
        let gate = Arc::new(AtomicBool::new(false));
        let team = Team::gated(3, usize::MAX, Some(gate.clone())).expect("threads");
        let hits: Vec<AtomicU64> = (0..4).map(|_| AtomicU64::new(0)).collect();
        let order = std::sync::Mutex::new(Vec::new());
        team.run(&|k, steal| {
            order.lock().unwrap().push(k);
            hits[k].fetch_add(1, Ordering::Relaxed);
            if k == 0 {
                assert!(!steal.take(0) && !steal.take(4), "no such part to take");
                assert!(steal.take(2));
                assert!(!steal.take(2), "taken once");
                order.lock().unwrap().push(2);
                hits[2].fetch_add(1, Ordering::Relaxed);
            }
        });
        assert!(hits.iter().all(|h| h.load(Ordering::Relaxed) == 1));
        assert_eq!(*order.lock().unwrap(), [0, 2, 1, 3]);
        gate.store(true, Ordering::Release);
        // A helper's steal takes nothing.
        let (took, on_helper) = (AtomicBool::new(false), AtomicU64::new(0));
        for _ in 0..2000 {
            team.run(&|k, steal| {
                if k == 0 {
                    busy_long_enough_for_a_helper_to_claim();
                } else if thread::current().name() == Some("granrheo-helper-1") {
                    assert!(!steal.active());
                    took.fetch_or(steal.take(2), Ordering::Relaxed);
                    on_helper.fetch_add(1, Ordering::Relaxed);
                }
            });
            if on_helper.load(Ordering::Relaxed) > 100 {
                break;
            }
        }
        assert!(
            on_helper.load(Ordering::Relaxed) > 0,
            "helper 1 ran its part"
        );
        assert!(!took.load(Ordering::Relaxed));
    }

    /// Each part's report reaches `reports[h]`, whether its helper or the
    /// caller ran it; a part beyond `reports` is run and its report dropped.
    #[test]
    fn every_parts_report_comes_back_whoever_runs_it() {
        let gate = Arc::new(AtomicBool::new(false));
        let team = Team::gated(3, usize::MAX, Some(gate.clone())).expect("threads");
        let report = |round: u64, h: usize| -> Report {
            std::array::from_fn(|w| round << 16 | (h as u64) << 8 | w as u64)
        };
        let me = thread::current().id();
        let mut on_helpers = 0;
        for round in 0..400u64 {
            if round == 200 {
                gate.store(true, Ordering::Release);
            }
            let here = AtomicU64::new(0);
            let mut reports = [Report::default(); 3];
            team.run_reporting(
                &|h, _| {
                    if h == 0 {
                        busy_long_enough_for_a_helper_to_claim();
                    }
                    if thread::current().id() == me {
                        here.fetch_add(1, Ordering::Relaxed);
                    }
                    report(round, h)
                },
                &mut reports,
            );
            for (h, r) in reports.iter().enumerate() {
                assert_eq!(*r, report(round, h), "round {round}, part {h}");
            }
            let here = here.load(Ordering::Relaxed);
            if round < 200 {
                assert_eq!(here, 4, "the helpers are gated: every part here");
            }
            on_helpers += 4 - here;
        }
        assert!(on_helpers > 0, "the helpers reported parts once started");
    }

    /// Part 0 takes part 2 from its late helper and fails: the run settles
    /// (part 1 taken back, part 2 the caller's) and re-raises, and the team
    /// runs every part of the next jobs once.
    #[test]
    fn a_failing_part_zero_holding_a_taken_part_settles_the_team() {
        let gate = Arc::new(AtomicBool::new(false));
        let team = Team::gated(2, usize::MAX, Some(gate.clone())).expect("threads");
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            team.run(&|k, steal| {
                if k == 0 {
                    assert!(steal.take(2));
                    panic!("part 0 fails holding part 2");
                }
            });
        }));
        assert!(r.is_err());
        gate.store(true, Ordering::Release);
        for _ in 0..100 {
            let hits: Vec<AtomicU64> = (0..3).map(|_| AtomicU64::new(0)).collect();
            team.run(&|k, _| {
                hits[k].fetch_add(1, Ordering::Relaxed);
            });
            assert!(hits.iter().all(|h| h.load(Ordering::Relaxed) == 1));
        }
    }

    #[test]
    fn no_team_has_more_helpers_than_the_taken_parts_word_holds() {
        assert!(Team::within(MAX_HELPERS + 1, usize::MAX).is_none());
    }

    /// The largest team: with its helpers held back, the caller takes and
    /// runs every part, the last one on the taken-parts word's top bit;
    /// then, with them free, every part still runs once.
    #[test]
    fn the_largest_team_runs_every_part_once_whoever_runs_it() {
        let gate = Arc::new(AtomicBool::new(false));
        let team = Team::gated(MAX_HELPERS, usize::MAX, Some(gate.clone())).expect("threads");
        let parts = MAX_HELPERS + 1;
        let caller = thread::current().id();
        let mut on_helpers = 0;
        // Held back for 20 rounds; then until the helpers have run parts
        // (63 threads on few cores take a while to start).
        for round in 0..5000 {
            if round == 20 {
                gate.store(true, Ordering::Release);
            }
            let hits: Vec<AtomicU64> = (0..parts).map(|_| AtomicU64::new(0)).collect();
            let here = AtomicU64::new(0);
            team.run(&|k, _| {
                hits[k].fetch_add(1, Ordering::Relaxed);
                if thread::current().id() == caller {
                    here.fetch_add(1, Ordering::Relaxed);
                }
            });
            for (k, h) in hits.iter().enumerate() {
                assert_eq!(h.load(Ordering::Relaxed), 1, "round {round}, part {k}");
            }
            let here = here.load(Ordering::Relaxed);
            if round < 20 {
                assert_eq!(here, parts as u64, "round {round}");
            } else {
                on_helpers += parts as u64 - here;
                if on_helpers > 0 {
                    break;
                }
            }
        }
        assert!(on_helpers > 0, "the helpers ran parts once free");
    }

    #[test]
    fn a_helper_panic_reaches_the_caller() {
        let team = Team::within(1, usize::MAX).expect("threads");
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            team.run(&|k, _| assert!(k == 0, "helper part fails"));
        }));
        assert!(r.is_err());
        // And the team still works.
        let n = AtomicU64::new(0);
        team.run(&|_, _| {
            n.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(n.load(Ordering::Relaxed), 2);
    }
}
