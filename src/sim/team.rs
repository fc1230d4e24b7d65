//! The threads of the parallel pass: the stepping thread and `C − 1` helper
//! threads that wait for work by spinning, so that handing a chunk over costs
//! well under a microsecond instead of a fork-join's wake-up.
//!
//! A step's pass is short (tens of µs); between two passes the helpers would
//! go to sleep in a work-stealing pool, and waking a sleeping thread on a
//! virtual machine takes 10–50 µs, which is where two threads lost most of
//! their speed-up. Helpers here spin for a while after each job and only
//! then park, so a run that steps continuously never sleeps, and an idle one
//! costs no CPU.

use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::{self, JoinHandle, Thread};
use std::time::{Duration, Instant};

/// How long an idle helper yields (after its 2000 rounds of pure spinning)
/// before it parks.
const SPIN_BEFORE_PARK: Duration = Duration::from_micros(500);

/// One job: called once with the helper's index (1..C).
type Job<'a> = dyn Fn(usize) + Sync + 'a;

/// A value alone on its cache lines (two, as the adjacent-line prefetcher
/// pairs them), so that spinning on one does not slow writes to another.
#[repr(align(128))]
struct Line<T>(T);

/// What the stepping thread writes to post a job, read by the spinning
/// helpers: one line, so that posting moves one line between the cores.
struct Post {
    /// Bumped by the stepping thread to post a job.
    epoch: AtomicU64,
    /// The current job: a pointer to a `&Job` on the stepping thread's stack,
    /// valid until `finished` counts every helper for this epoch.
    job: AtomicPtr<()>,
}

/// The state the stepping thread shares with its helpers.
struct Shared {
    post: Line<Post>,
    /// Parts finished by the helpers since the team started (each adds one
    /// per job, so job e is done at e · helpers and nothing is reset).
    finished: Line<AtomicU64>,
    /// A helper's job panicked.
    panicked: AtomicBool,
    /// Set to stop the helpers.
    quit: AtomicBool,
    /// Helpers that are (about to be) parked.
    parked: AtomicUsize,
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
        if !reserve(&HELPERS_ALIVE, helpers, limit) {
            return None;
        }
        let shared = Arc::new(Shared {
            post: Line(Post {
                epoch: AtomicU64::new(0),
                job: AtomicPtr::new(std::ptr::null_mut()),
            }),
            finished: Line(AtomicU64::new(0)),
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
            // No job is posted before the team exists.
            let handle = thread::Builder::new()
                .name(format!("granrheo-helper-{index}"))
                .spawn(move || helper_loop(&shared, index, 0))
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

    /// Runs `job(0)` here and `job(h)` on helper h = 1..C, and returns when
    /// all are done. A panic in a helper's part is re-raised here.
    pub fn run(&self, job: &Job<'_>) {
        let _serial = self.lock.lock().unwrap_or_else(|e| e.into_inner());
        let shared = &*self.shared;
        let job_ref: &Job<'_> = job;
        // A helper's failure in a job whose own part also failed was never
        // reported: it is not this job's.
        shared.panicked.store(false, Ordering::Relaxed);
        let post = &shared.post.0;
        post.job
            .store(&job_ref as *const &Job<'_> as *mut (), Ordering::Relaxed);
        let epoch = post.epoch.fetch_add(1, Ordering::SeqCst) + 1;
        if shared.parked.load(Ordering::SeqCst) > 0 {
            for (_, t) in &self.helpers {
                t.unpark();
            }
        }
        // Whatever happens to our own part, `job` must outlive the helpers'
        // use of it: wait for them before leaving, even when unwinding.
        struct WaitForHelpers<'a>(&'a Shared, u64);
        impl Drop for WaitForHelpers<'_> {
            fn drop(&mut self) {
                let mut wait = Backoff::new();
                while self.0.finished.0.load(Ordering::Acquire) < self.1 {
                    // Never parks: the helpers are working.
                    wait.snooze();
                }
            }
        }
        let wait = WaitForHelpers(shared, epoch * self.helpers.len() as u64);
        job(0);
        drop(wait);
        if shared.panicked.swap(false, Ordering::Relaxed) {
            panic!("a helper thread of the parallel pass panicked");
        }
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        self.shared.quit.store(true, Ordering::SeqCst);
        self.shared.post.0.epoch.fetch_add(1, Ordering::SeqCst);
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
struct Backoff {
    /// When the yielding began (the clock is read only once spinning is over).
    since: Option<Instant>,
    rounds: u32,
}

impl Backoff {
    fn new() -> Self {
        Self {
            since: None,
            rounds: 0,
        }
    }

    /// Waits a little; true once it is time to park.
    fn snooze(&mut self) -> bool {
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

/// A helper: runs part `index` of every job posted after epoch `seen`.
fn helper_loop(shared: &Shared, index: usize, mut seen: u64) {
    loop {
        // Spin, then park, until the epoch moves.
        let mut wait = Backoff::new();
        let epoch = loop {
            let e = shared.post.0.epoch.load(Ordering::Acquire);
            if e != seen {
                break e;
            }
            if wait.snooze() {
                shared.parked.fetch_add(1, Ordering::SeqCst);
                // Re-check after announcing: the poster bumps the epoch and
                // then reads `parked`, so one of us sees the other.
                if shared.post.0.epoch.load(Ordering::SeqCst) == seen {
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
        let ptr = shared.post.0.job.load(Ordering::Acquire) as *const &Job<'static>;
        // SAFETY: `Team::run` stored a pointer to a `&Job` that lives on its
        // stack, then bumped the epoch (release; we read it with acquire), and
        // does not return, even when unwinding, before `finished` counts
        // every helper; so the reference and what it borrows are alive for
        // the whole call below. The 'static is never relied on beyond it.
        #[allow(unsafe_code)]
        let job: &Job<'static> = unsafe { *ptr };
        let ok = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| job(index))).is_ok();
        if !ok {
            shared.panicked.store(true, Ordering::Relaxed);
        }
        shared.finished.0.fetch_add(1, Ordering::Release);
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
            team.run(&|k| {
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
        team.run(&|_| {
            n.fetch_add(1, Ordering::Relaxed);
        });
        thread::sleep(SPIN_BEFORE_PARK * 4);
        team.run(&|_| {
            n.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(n.load(Ordering::Relaxed), 4);
    }

    #[test]
    fn a_helper_panic_reaches_the_caller() {
        let team = Team::within(1, usize::MAX).expect("threads");
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            team.run(&|k| assert!(k == 0, "helper part fails"));
        }));
        assert!(r.is_err());
        // And the team still works.
        let n = AtomicU64::new(0);
        team.run(&|_| {
            n.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(n.load(Ordering::Relaxed), 2);
    }
}
