//! What this host gives granrheo's parallel pass, round by round: the
//! one-thread speed, the T-thread speed-up on the same world, what T copies
//! stepping at once (one thread each) get (the host's capacity for T
//! independent jobs at that moment), a probe of the contact law over a
//! frozen copy of the pairs on either side of each block, and the time a
//! value takes to cross between two threads (the hand-off).
//!
//!   cargo run --release --example host_capacity -- [GRAINS] [STEPS_PER_BLOCK] [ROUNDS] [T]
//!
//! Prints one JSON object per round and a summary. This is a harness for
//! studying the host, not a measurement the CLI reports: `granrheo bench
//! throughput --compare-threads T` gives the speed-up alone.

use std::sync::Barrier;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use crossbeam_utils::CachePadded;
use granrheo::protocol::prepare::{PrepareParams, prepare};
use granrheo::protocol::shear::start_shear;
use granrheo::sim::contact::{ContactLaw, PairState, evaluate};
use granrheo::sim::kernel::pair_state;
use granrheo::sim::{SimParams, World};

/// Sweeps of [`HostProbe::ns_per_pair`], of which the median is taken.
const PROBE_SWEEPS: usize = 41;
/// A probe within this factor of the run's fastest counts as run on a core
/// that the host gave in full.
const QUIET_PROBE: f64 = 1.1;
/// A round counts as run on free cores when the copies ran at this fraction
/// of one job's speed or better.
const FULL_CAPACITY: f64 = 0.95;
/// Untimed steps before each block (idle helpers park after ~0.5 ms).
const SWITCH_WARMUP_STEPS: u64 = 100;

/// A fixed workload like the step's: the contact law over a frozen copy of
/// the world's pairs. Nothing the run does changes it, so it runs at the same
/// speed whenever the host gives the same core.
struct HostProbe {
    law: ContactLaw,
    pairs: Vec<(PairState, f64)>,
}

impl HostProbe {
    fn new(world: &World) -> Self {
        let g = &world.grains;
        let pairs = world
            .neighbors()
            .pairs
            .iter()
            .map(|p| {
                (
                    pair_state(p, &g.pos, &g.vel, &g.omega, &g.diameter),
                    p.history,
                )
            })
            .collect();
        Self {
            law: world.law(),
            pairs,
        }
    }

    /// ns per pair of one sweep, the median of [`PROBE_SWEEPS`].
    fn ns_per_pair(&self) -> f64 {
        let mut sweeps = [0.0; PROBE_SWEEPS];
        for t in &mut sweeps {
            let t0 = Instant::now();
            let mut sum = glam::DVec2::ZERO;
            for (s, h) in &self.pairs {
                if let Some(f) = evaluate::<true>(&self.law, std::hint::black_box(s), *h) {
                    sum += f.force;
                }
            }
            std::hint::black_box(sum);
            *t = t0.elapsed().as_secs_f64() * 1e9 / self.pairs.len().max(1) as f64;
        }
        sweeps.sort_by(f64::total_cmp);
        sweeps[PROBE_SWEEPS / 2]
    }

    /// [`HostProbe::ns_per_pair`] on `threads` threads at once: the slowest.
    fn ns_per_pair_on(&self, threads: usize) -> f64 {
        side_by_side(&mut vec![(); threads], |_, start| {
            start.wait();
            self.ns_per_pair()
        })
        .into_iter()
        .fold(0.0, f64::max)
    }
}

/// `job` on each of `items`, each on a thread of its own, started together.
fn side_by_side<T: Send, R: Send>(
    items: &mut [T],
    job: impl Fn(&mut T, &Barrier) -> R + Sync,
) -> Vec<R> {
    let start = Barrier::new(items.len());
    std::thread::scope(|s| {
        let handles: Vec<_> = items
            .iter_mut()
            .map(|item| {
                let (start, job) = (&start, &job);
                s.spawn(move || job(item, start))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a probe thread panicked"))
            .collect()
    })
}

/// Half a ping-pong's round trip over one cache line (ns), the median of 21
/// blocks of 100 trips.
fn handoff_ns() -> f64 {
    const TRIPS: u64 = 100;
    const BLOCKS: u64 = 21;
    let ball = CachePadded::new(AtomicU64::new(0));
    let wait_for = |value: u64| {
        let mut rounds = 0u32;
        while ball.load(Ordering::Acquire) != value {
            rounds = rounds.wrapping_add(1);
            if rounds.is_multiple_of(1024) {
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        }
    };
    std::thread::scope(|s| {
        s.spawn(|| {
            for k in 0..TRIPS * BLOCKS {
                wait_for(2 * k + 1);
                ball.store(2 * k + 2, Ordering::Release);
            }
        });
        let mut blocks = Vec::new();
        for b in 0..BLOCKS {
            let t0 = Instant::now();
            for k in b * TRIPS..(b + 1) * TRIPS {
                ball.store(2 * k + 1, Ordering::Release);
                wait_for(2 * k + 2);
            }
            blocks.push(t0.elapsed().as_secs_f64() / TRIPS as f64);
        }
        blocks.sort_by(f64::total_cmp);
        0.5e9 * blocks[blocks.len() / 2]
    })
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn main() -> anyhow::Result<()> {
    let arg = |k: usize, default: u64| -> anyhow::Result<u64> {
        std::env::args()
            .nth(k)
            .map_or(Ok(default), |s| s.parse().map_err(anyhow::Error::from))
    };
    let grains = arg(1, 4000)? as usize;
    let steps = arg(2, 2000)?;
    let rounds = arg(3, 5)?;
    let threads = arg(4, 2)? as usize;
    anyhow::ensure!(threads >= 2, "T must be at least 2");
    // The packing of `granrheo bench throughput`: P̂ = 1e-3, μ = 1, seed 1.
    let prep = PrepareParams {
        grains,
        seed: 1,
        pressure: 1e-3,
        ..PrepareParams::default()
    };
    let mut world = prepare(&prep, &SimParams::default(), &mut |_| {})?.world;
    start_shear(&mut world, 0.01, 1e-4)?;
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let many = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    one.install(|| world.run(1000))?;
    let mut copies: Vec<World> = (0..threads)
        .map(|_| {
            let mut copy = world.clone();
            // One chunk: each copy is one single-thread job.
            copy.parallel_min_pairs = usize::MAX;
            copy
        })
        .collect();
    let probe = HostProbe::new(&world);
    let grain_steps = (grains as u64 * steps) as f64;
    let timed = |w: &mut World, pool: &rayon::ThreadPool| -> anyhow::Result<f64> {
        pool.install(|| w.run(SWITCH_WARMUP_STEPS))?;
        let t0 = Instant::now();
        pool.install(|| w.run(steps))?;
        Ok(t0.elapsed().as_secs_f64())
    };
    let mut all = Vec::new();
    for round in 0..rounds {
        let probe_one = [probe.ns_per_pair(), 0.0];
        let main = timed(&mut world, &one)?;
        let probe_one = [probe_one[0], probe.ns_per_pair()];
        let probe_all = [probe.ns_per_pair_on(threads), 0.0];
        let other = timed(&mut world, &many)?;
        let probe_all = [probe_all[0], probe.ns_per_pair_on(threads)];
        let each = side_by_side(&mut copies, |w, start| {
            let warmed = w.run(SWITCH_WARMUP_STEPS);
            start.wait();
            warmed?;
            let t0 = Instant::now();
            w.run(steps)?;
            Ok::<_, granrheo::sim::SimError>(t0.elapsed().as_secs_f64())
        })
        .into_iter()
        .collect::<Result<Vec<_>, _>>()?;
        let capacity: f64 = each.iter().map(|t| main / t).sum();
        let r = serde_json::json!({
            "round": round,
            "one_thread_ns": main * 1e9 / grain_steps,
            "speedup": main / other,
            "capacity": capacity,
            "handoff_ns": handoff_ns(),
            "probe_one": probe_one,
            "probe_all": probe_all,
        });
        println!("{r}");
        all.push((
            main * 1e9 / grain_steps,
            main / other,
            capacity,
            probe_one,
            probe_all,
        ));
    }
    let best = all
        .iter()
        .flat_map(|r| r.3.iter().chain(&r.4))
        .copied()
        .fold(f64::INFINITY, f64::min);
    let quiet = |p: &[f64; 2]| p.iter().all(|&x| x <= QUIET_PROBE * best);
    let full: Vec<f64> = all
        .iter()
        .filter(|r| r.2 >= FULL_CAPACITY * threads as f64)
        .map(|r| r.1)
        .collect();
    let summary = serde_json::json!({
        "grains": grains,
        "threads": threads,
        "one_thread_ns_median": median(all.iter().map(|r| r.0).collect()),
        "speedup_median": median(all.iter().map(|r| r.1).collect()),
        "capacity_median": median(all.iter().map(|r| r.2).collect()),
        "full_capacity_rounds": full.len(),
        "speedup_median_at_full_capacity": median(full),
        "one_thread_ns_quiet": median(all.iter().filter(|r| quiet(&r.3)).map(|r| r.0).collect()),
        "speedup_median_quiet": median(all.iter().filter(|r| quiet(&r.3) && quiet(&r.4)).map(|r| r.1).collect()),
    });
    println!("{summary}");
    Ok(())
}
