//! `granrheo bench`: step throughput on a jammed, sheared packing.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, Subcommand};

use crate::protocol::prepare::{Packing, PrepareParams, prepare};
use crate::protocol::shear::start_shear;
use crate::sim::observe;
use crate::sim::params::SimParams;
use crate::sim::world::World;

/// Flags of `bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Which benchmark.
    #[command(subcommand)]
    pub which: BenchKind,
}

/// Benchmarks.
#[derive(Debug, Subcommand)]
pub enum BenchKind {
    /// Grain-steps per second on a jammed packing under oscillatory shear
    /// (walls, P̂ = 1e-3, μ = 1), preparation excluded. Prints one JSON object.
    Throughput(ThroughputArgs),
    /// Grain-steps per second of the simulation thread of `view` without a
    /// window: the same runner, frames published at 60 Hz (grains and
    /// chains) and taken by a stand-in consumer. The headless reference of
    /// `view --bench-seconds`. Prints one JSON object.
    Live(LiveArgs),
    /// A Δt scan up to and past the stability bound on one state point:
    /// moduli, energy books and overlaps against Δt, and where blow-up is
    /// detected (a Δt that blows up or is refused says so in its outcome
    /// column, its figures NaN). Writes DIR/stability.csv and
    /// DIR/stability.md.
    Stability(StabilityArgs),
    /// A long run: drift of the energy books and of the walls' position
    /// bookkeeping under oscillatory shear, and of the total momentum in a
    /// periodic box (where it is conserved). Prints one JSON object.
    Drift(DriftArgs),
    /// Run time against the error of G′ and G″: a reference at the paper's
    /// settings (several seeds) against cheaper settings, one change at a
    /// time and in combination, with the Pareto front. Writes
    /// DIR/accuracy.csv, DIR/accuracy.md and DIR/pareto.{png,svg}; runs
    /// are cached in DIR/runs, so a rerun only computes what is missing.
    Accuracy(super::accuracy::AccuracyArgs),
}

/// Flags of `bench drift`.
#[derive(Debug, Args)]
pub struct DriftArgs {
    /// Number of grains.
    #[arg(long, default_value_t = 400)]
    pub grains: usize,
    /// Steps of each of the two runs.
    #[arg(long, default_value_t = 10_000_000)]
    pub steps: u64,
    /// Reuse (or create) a prepared packing at this path.
    #[arg(long)]
    pub packing: Option<PathBuf>,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

/// Flags of `bench stability`.
#[derive(Debug, Args)]
pub struct StabilityArgs {
    /// Number of grains.
    #[arg(long, default_value_t = 400)]
    pub grains: usize,
    /// Reuse (or create) a prepared packing at this path.
    #[arg(long)]
    pub packing: Option<PathBuf>,
    /// γ0 of the state point.
    #[arg(long, allow_hyphen_values = true, default_value_t = 2e-3)]
    pub amplitude: f64,
    /// f of the state point.
    #[arg(long, allow_hyphen_values = true, default_value_t = 1e-3)]
    pub frequency: f64,
    /// Warm-up cycles.
    #[arg(long, default_value_t = 1)]
    pub warmup_cycles: u32,
    /// Measured cycles.
    #[arg(long, default_value_t = 2)]
    pub cycles: u32,
    /// Δt as fractions of the enforced stability bound (values above 1 show
    /// the refusal).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0.0125,0.025,0.05,0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9,1.0,1.05"
    )]
    pub ratios: Vec<f64>,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Output folder.
    #[arg(long, default_value = "bench-stability")]
    pub out: PathBuf,
}

/// Flags of `bench live`.
#[derive(Debug, Args)]
pub struct LiveArgs {
    /// Number of grains.
    #[arg(long, default_value_t = 4000)]
    pub grains: usize,
    /// Seconds measured (after the runner is running).
    #[arg(long, default_value_t = 15.0)]
    pub seconds: f64,
    /// Worker threads of the simulation thread (0 = all cores).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Reuse (or create) a prepared packing at this path.
    #[arg(long)]
    pub packing: Option<PathBuf>,
}

/// Flags of `bench throughput`.
#[derive(Debug, Args)]
pub struct ThroughputArgs {
    /// Number of grains.
    #[arg(long, default_value_t = 4000)]
    pub grains: usize,
    /// Timed steps.
    #[arg(long, default_value_t = 20_000)]
    pub steps: u64,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// The timed steps are split into this many blocks; the median block is
    /// reported (the fastest too).
    #[arg(long, default_value_t = 5)]
    pub blocks: u64,
    /// Reuse (or create) a prepared packing at this path.
    #[arg(long)]
    pub packing: Option<PathBuf>,
    /// Strain amplitude γ0 of the shear.
    #[arg(long, allow_hyphen_values = true, default_value_t = 0.01)]
    pub amplitude: f64,
    /// Verlet skin (default: the packing's, 0.3).
    #[arg(long, allow_hyphen_values = true)]
    pub skin: Option<f64>,
    /// Drive frequency f = Ω/2π.
    #[arg(long, allow_hyphen_values = true, default_value_t = 1e-4)]
    pub frequency: f64,
    /// Also time this many threads, alternating blocks with `--threads` on
    /// the same world, and report the speed-up block pair by block pair
    /// (robust against the machine's drift, which separate runs are not).
    #[arg(long)]
    pub compare_threads: Option<usize>,
    /// With `--threads 1 --compare-threads T`: also time, in each round, T
    /// copies of the world stepping at once, one thread each, to measure what
    /// the host gives T independent jobs at that moment (T when it has T
    /// free cores; less when it shares them), and report the speed-up
    /// against it. Also probe the host on either side of each block (the
    /// contact law over a frozen copy of the pairs, on one thread and on T
    /// at once), and report the one-thread speed and the speed-up in the
    /// rounds that the probes show run on cores the host gave in full.
    #[arg(long)]
    pub capacity: bool,
}

pub fn run(a: BenchArgs) -> anyhow::Result<()> {
    match a.which {
        BenchKind::Throughput(t) => throughput(t),
        BenchKind::Live(l) => live(l),
        BenchKind::Stability(st) => stability(st),
        BenchKind::Drift(d) => drift(d),
        BenchKind::Accuracy(x) => super::accuracy::run(x),
    }
}

/// A prepared packing of `grains` at P̂ = 1e-3, μ = 1, seed 1, cached at
/// `path` when given.
pub fn bench_packing(grains: usize, path: Option<&std::path::Path>) -> anyhow::Result<World> {
    if let Some(p) = path
        && p.exists()
    {
        let c = Packing::load(p)?;
        anyhow::ensure!(
            c.world.n_grains() == grains,
            "{} holds {} grains, not {grains}",
            p.display(),
            c.world.n_grains()
        );
        return Ok(c.world);
    }
    let prep = PrepareParams {
        grains,
        seed: 1,
        pressure: 1e-3,
        ..PrepareParams::default()
    };
    let sim = SimParams::default();
    let prepared = prepare(&prep, &sim, &mut |_| {})?;
    if let Some(p) = path {
        prepared
            .save(p, &sim)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(prepared.world)
}

/// Untimed steps before each block when `--compare-threads` alternates the
/// thread count (idle helpers park after about half a millisecond; 100
/// steps at N = 4000 take 4–8 ms).
const SWITCH_WARMUP_STEPS: u64 = 100;

/// One round of `--capacity`.
#[derive(serde::Serialize)]
struct CapacityRound {
    /// The copies' summed speed over the one-thread block's.
    capacity: f64,
    /// The one-thread block's time over the compared thread count's.
    speedup: f64,
    /// See [`handoff_ns`].
    handoff_ns: f64,
    /// The one-thread block's ns per grain-step.
    one_thread_ns: f64,
    /// [`HostProbe`] on one thread just before and just after the
    /// one-thread block, ns per pair.
    probe_one: [f64; 2],
    /// [`HostProbe`] on T threads at once (the slowest of them) just before
    /// and just after the T-thread block, ns per pair.
    probe_all: [f64; 2],
}

/// A block ran on cores the host gave in full: the probes on either side of
/// it (`probe_one` or `probe_all`) ran within [`QUIET_PROBE`] of the fastest.
fn quiet(probes: &[f64; 2], probe_best: f64) -> bool {
    probes.iter().all(|&p| p <= QUIET_PROBE * probe_best)
}

/// A probe within this factor of the run's fastest counts as run on a
/// core that the host gave in full.
const QUIET_PROBE: f64 = 1.1;

/// Sweeps of [`HostProbe::ns_per_pair`], of which the median is taken
/// (41 sweeps at N = 4000: about 2 ms).
const PROBE_SWEEPS: usize = 41;

/// A fixed workload like the step's, timed on either side of each block of
/// `--capacity` to tell the engine's speed from the host's: the contact law
/// over a frozen copy of the world's pairs, laid out in a row. Nothing the
/// run does changes it, so it runs at the same speed whenever the host gives
/// the same core; a shared core (a time slice, a guest on the sibling
/// hardware thread or in the caches) slows it as it slows the step. The
/// capacity copies cannot tell that: they are measured against the
/// one-thread block, and when the host slows both alike a round looks
/// free while its speed-up is inflated.
struct HostProbe {
    law: crate::sim::contact::ContactLaw,
    pairs: Vec<(crate::sim::contact::PairState, f64)>,
}

impl HostProbe {
    fn new(world: &World) -> Self {
        let g = &world.grains;
        let pairs = world
            .neighbors
            .pairs
            .iter()
            .map(|p| {
                let s = crate::sim::forces::pair_state(p, &g.pos, &g.vel, &g.omega, &g.diameter);
                (s, p.history)
            })
            .collect();
        Self {
            law: world.law(),
            pairs,
        }
    }

    /// ns per pair of one sweep of the law over the pairs, the median of
    /// [`PROBE_SWEEPS`] sweeps.
    fn ns_per_pair(&self) -> f64 {
        use crate::sim::contact::evaluate;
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

    /// [`HostProbe::ns_per_pair`] on `threads` threads at once, started
    /// together: the slowest thread's.
    fn ns_per_pair_on(&self, threads: usize) -> f64 {
        side_by_side(&mut vec![(); threads], |_, start| {
            start.wait();
            self.ns_per_pair()
        })
        .into_iter()
        // A probe thread that panicked measured nothing: infinitely slow.
        .map(|r| r.unwrap_or(f64::INFINITY))
        .fold(0.0, f64::max)
    }
}

/// A round counts as run on free cores when the host stepped the
/// `--capacity` copies at this fraction of one job's speed or better.
const FULL_CAPACITY: f64 = 0.95;

/// `job` on each of `items`, each on a thread of its own, all at once; the
/// barrier (one place for every thread) lets them start together. One
/// result per item, `Err` where its thread panicked.
fn side_by_side<T: Send, R: Send>(
    items: &mut [T],
    job: impl Fn(&mut T, &std::sync::Barrier) -> R + Sync,
) -> Vec<std::thread::Result<R>> {
    let start = std::sync::Barrier::new(items.len());
    std::thread::scope(|s| {
        let handles: Vec<_> = items
            .iter_mut()
            .map(|item| {
                let (start, job) = (&start, &job);
                s.spawn(move || job(item, start))
            })
            .collect();
        handles.into_iter().map(|h| h.join()).collect()
    })
}

/// Seconds each copy takes for `steps` steps (after `warmup` untimed ones),
/// all stepping at once, each on a thread of its own.
fn concurrent_secs(copies: &mut [World], warmup: u64, steps: u64) -> anyhow::Result<Vec<f64>> {
    side_by_side(copies, |w, start| {
        let warmed = w.run(warmup);
        // Every copy reaches the barrier, failed or not.
        start.wait();
        warmed?;
        let t0 = Instant::now();
        w.run(steps)?;
        Ok::<_, crate::sim::error::SimError>(t0.elapsed().as_secs_f64())
    })
    .into_iter()
    .map(|r| {
        let secs = r.map_err(|_| anyhow::anyhow!("a --capacity copy panicked"))?;
        Ok(secs?)
    })
    .collect()
}

/// Round trips of [`handoff_ns`]: blocks of this many, timed together
/// (one trip is close to the clock's resolution).
const HANDOFF_TRIPS_PER_BLOCK: u64 = 100;
/// Blocks of [`handoff_ns`].
const HANDOFF_BLOCKS: u64 = 21;

/// The time one thread takes to see a value another thread has just
/// written (nanoseconds, half a ping-pong's round trip over one cache line,
/// the median of blocks of trips): what a two-thread step pays at each
/// hand-off, and what tells two cores near each other from two far apart on
/// a shared host.
fn handoff_ns() -> f64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    #[repr(align(128))]
    struct Line(AtomicU64);
    let ball = Line(AtomicU64::new(0));
    // Spins until the ball holds `value`, yielding now and then: with
    // fewer free cores than threads the other side must get to run.
    let wait_for = |value: u64| {
        let mut rounds = 0u32;
        while ball.0.load(Ordering::Acquire) != value {
            rounds = rounds.wrapping_add(1);
            if rounds.is_multiple_of(1024) {
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        }
    };
    // The pong side: answers every odd value with the next even one.
    let trips = HANDOFF_TRIPS_PER_BLOCK * HANDOFF_BLOCKS;
    let pong = || {
        for k in 0..trips {
            wait_for(2 * k + 1);
            ball.0.store(2 * k + 2, Ordering::Release);
        }
    };
    std::thread::scope(|s| {
        s.spawn(pong);
        let mut blocks = Vec::with_capacity(HANDOFF_BLOCKS as usize);
        for b in 0..HANDOFF_BLOCKS {
            let t0 = Instant::now();
            for k in b * HANDOFF_TRIPS_PER_BLOCK..(b + 1) * HANDOFF_TRIPS_PER_BLOCK {
                ball.0.store(2 * k + 1, Ordering::Release);
                wait_for(2 * k + 2);
            }
            blocks.push(t0.elapsed().as_secs_f64() / HANDOFF_TRIPS_PER_BLOCK as f64);
        }
        // The median: the first block waits for the other thread to start,
        // and the host may stop either thread in any block.
        blocks.sort_by(f64::total_cmp);
        0.5e9 * blocks[blocks.len() / 2]
    })
}

fn throughput(a: ThroughputArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.steps > 0, "invalid --steps: must be >= 1");
    anyhow::ensure!(
        a.blocks >= 1 && a.blocks <= a.steps,
        "invalid --blocks: must be in [1, --steps = {}] (got {})",
        a.steps,
        a.blocks
    );
    let mut world = super::with_threads(0, || bench_packing(a.grains, a.packing.as_deref()))??;
    if let Some(skin) = a.skin {
        let mut numerics = world.params.numerics;
        numerics.skin = skin;
        numerics.validate()?;
        world.params.numerics = numerics;
        world.rebuild_neighbors()?;
    }
    start_shear(&mut world, a.amplitude, a.frequency)?;
    let threads = super::resolve_threads(a.threads);
    let compare = a.compare_threads.map(super::resolve_threads);
    // The machine's speed drifts (frequency, neighbours): time several
    // blocks and report the median block, plus the fastest.
    let blocks = a.blocks;
    let per_block = a.steps / blocks;
    let main_pool = super::thread_pool("threads", threads)?;
    let compare_pool = compare
        .map(|t| super::thread_pool("compare-threads", t))
        .transpose()?;
    main_pool.install(|| world.run(1000))?;
    let z = observe::mean_coordination(&world);
    let mut copies = Vec::new();
    if a.capacity {
        let t = compare.unwrap_or(0);
        anyhow::ensure!(
            threads == 1 && t >= 2,
            "invalid --capacity: needs --threads 1 and --compare-threads >= 2 (got {threads} and {})",
            a.compare_threads
                .map_or("none".to_string(), |c| c.to_string())
        );
        copies = (0..t)
            .map(|_| {
                let mut copy = world.clone();
                // One chunk: the copy is one single-thread job.
                copy.parallel_min_pairs = usize::MAX;
                copy
            })
            .collect();
    }
    let grain_steps = a.grains as f64 * per_block as f64;
    let (mut secs, mut compare_secs, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    let mut rounds: Vec<CapacityRound> = Vec::new();
    let mut rebuilds = 0;
    // Seconds for `per_block` steps on `pool`, counting their rebuilds.
    let mut timed = |world: &mut World, pool: &rayon::ThreadPool| -> anyhow::Result<f64> {
        let r0 = world.neighbors.rebuilds;
        let t0 = Instant::now();
        pool.install(|| world.run(per_block))?;
        let secs = t0.elapsed().as_secs_f64();
        rebuilds += world.neighbors.rebuilds - r0;
        Ok(secs)
    };
    // After a switch of thread count the helper threads wake from sleep and
    // the data sits in the other core's cache: steps that a run on one
    // thread count never has, so they are not timed.
    let switch_warmup = if compare_pool.is_some() {
        SWITCH_WARMUP_STEPS
    } else {
        0
    };
    let probe = (!copies.is_empty()).then(|| HostProbe::new(&world));
    let probe_one = || probe.as_ref().map_or(f64::NAN, HostProbe::ns_per_pair);
    let probe_threads = copies.len();
    let probe_all = || {
        probe
            .as_ref()
            .map_or(f64::NAN, |p| p.ns_per_pair_on(probe_threads))
    };
    for _ in 0..blocks {
        main_pool.install(|| world.run(switch_warmup))?;
        let one_before = probe_one();
        let main = timed(&mut world, &main_pool)?;
        let one_after = probe_one();
        secs.push(main);
        if let Some(p) = &compare_pool {
            p.install(|| world.run(switch_warmup))?;
            let all_before = probe_all();
            let other = timed(&mut world, p)?;
            let all_after = probe_all();
            compare_secs.push(other);
            ratios.push(main / other);
            if !copies.is_empty() {
                let each = concurrent_secs(&mut copies, switch_warmup, per_block)?;
                rounds.push(CapacityRound {
                    capacity: each.iter().map(|t| main / t).sum(),
                    speedup: main / other,
                    handoff_ns: handoff_ns(),
                    one_thread_ns: main * 1e9 / grain_steps,
                    probe_one: [one_before, one_after],
                    probe_all: [all_before, all_after],
                });
            }
        }
    }
    let median_of = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let median = median_of(&mut secs);
    let mut out = serde_json::json!({
        "grains": a.grains,
        "steps": per_block * blocks,
        "threads": threads,
        "contacts_per_grain": z,
        "packing_fraction": observe::packing_fraction(&world),
        "ns_per_grain_step": median * 1e9 / grain_steps,
        "ns_per_grain_step_best": secs[0] * 1e9 / grain_steps,
        "grain_steps_per_second": grain_steps / median,
        "pairs_listed": world.neighbors.pairs.len(),
        "neighbor_rebuilds": rebuilds,
        "timed_blocks": blocks,
    });
    if let Some(t) = compare {
        let m = median_of(&mut compare_secs);
        out["compare_threads"] = t.into();
        out["compare_ns_per_grain_step"] = (m * 1e9 / grain_steps).into();
        out["compare_ns_per_grain_step_best"] = (compare_secs[0] * 1e9 / grain_steps).into();
        // Time with `threads` over time with `compare_threads`, per block pair.
        out["speedup_median"] = median_of(&mut ratios).into();
        out["speedup_range"] = serde_json::json!([ratios[0], ratios[ratios.len() - 1]]);
        // The fastest block of each: the speed-up the host's noise leaves
        // alone most (episodes of contention slow whole blocks).
        out["speedup_best"] = (secs[0] / compare_secs[0]).into();
    }
    if !rounds.is_empty() {
        let median =
            |f: fn(&CapacityRound) -> f64| median_of(&mut rounds.iter().map(f).collect::<Vec<_>>());
        let capacity = rounds.iter().map(|r| r.capacity);
        let range = [
            capacity.clone().fold(f64::INFINITY, f64::min),
            capacity.fold(0.0, f64::max),
        ];
        let median_or_null = |mut v: Vec<f64>| {
            if v.is_empty() {
                serde_json::Value::Null
            } else {
                median_of(&mut v).into()
            }
        };
        // Rounds in which the host ran the copies at full speed (within 5 %):
        // it had that many free cores then.
        let full: Vec<f64> = rounds
            .iter()
            .filter(|r| r.capacity >= FULL_CAPACITY * copies.len() as f64)
            .map(|r| r.speedup)
            .collect();
        out["capacity_rounds"] = serde_json::to_value(&rounds)?;
        out["capacity_median"] = median(|r| r.capacity).into();
        out["capacity_range"] = serde_json::json!(range);
        out["efficiency_median"] = median(|r| r.speedup / r.capacity).into();
        out["handoff_ns_median"] = median(|r| r.handoff_ns).into();
        out["full_capacity_rounds"] = full.len().into();
        out["speedup_median_at_full_capacity"] = median_or_null(full);
        // Blocks the host ran on cores it gave in full, by the probes
        // around them (against the fastest probe of the run).
        let probe_best = rounds
            .iter()
            .flat_map(|r| r.probe_one.iter().chain(&r.probe_all))
            .copied()
            .fold(f64::INFINITY, f64::min);
        let quiet_one = rounds.iter().filter(|r| quiet(&r.probe_one, probe_best));
        let both = quiet_one
            .clone()
            .filter(|r| quiet(&r.probe_all, probe_best));
        out["probe_ns_best"] = probe_best.into();
        out["quiet_one_thread_rounds"] = quiet_one.clone().count().into();
        out["quiet_rounds"] = both.clone().count().into();
        out["ns_per_grain_step_quiet"] =
            median_or_null(quiet_one.map(|r| r.one_thread_ns).collect());
        out["speedup_median_quiet"] = median_or_null(both.map(|r| r.speedup).collect());
    }
    result_line!("{out}").context("writing the report to stdout")?;
    Ok(())
}

fn live(a: LiveArgs) -> anyhow::Result<()> {
    use crate::stream::{Event, Frame, FrameRequest, RunState, RunnerConfig, Source};
    anyhow::ensure!(
        a.seconds.is_finite() && a.seconds > 0.0,
        "invalid --seconds: must be > 0 (got {})",
        a.seconds
    );
    anyhow::ensure!(
        a.threads <= 1024,
        "invalid --threads: must be in [0, 1024] (got {})",
        a.threads
    );
    let world = bench_packing(a.grains, a.packing.as_deref())?;
    let h = crate::stream::spawn(
        RunnerConfig {
            source: Source::World {
                world: Box::new(world),
                pressure: 1e-3,
                strain_amplitude: 1e-3,
                frequency: 1e-3,
            },
            threads: a.threads,
            frame_interval: 1.0 / 60.0,
            request: FrameRequest {
                chains: true,
                network: false,
                fabric: false,
            },
            paused: false,
            steps_per_second: None,
            samples_per_cycle: 200,
            sink: None,
        },
        None,
    )?;
    let mut frame = Frame::default();
    let mut start: Option<(Instant, u64)> = None;
    let mut frames = 0u64;
    let mut last = (Instant::now(), 0u64);
    loop {
        while let Ok(e) = h.events.try_recv() {
            match e {
                Event::State {
                    state: RunState::Running,
                    step,
                    ..
                } => {
                    last = (Instant::now(), step);
                    if start.is_none() {
                        start = Some(last);
                    }
                }
                Event::Error(m) => anyhow::bail!("{m}"),
                _ => {}
            }
        }
        if h.frames.take(&mut frame) && start.is_some() {
            frames += 1;
        }
        if let Some((t0, s0)) = start
            && last.0.duration_since(t0).as_secs_f64() >= a.seconds
        {
            let dt = last.0.duration_since(t0).as_secs_f64();
            let steps = last.1 - s0;
            result_line!(
                "{{\"grains\": {}, \"threads\": {}, \"seconds\": {dt:.2}, \"steps\": {steps}, \"grain_steps_per_second\": {:.4e}, \"ns_per_grain_step\": {:.2}, \"frames\": {frames}}}",
                a.grains,
                a.threads,
                a.grains as f64 * steps as f64 / dt,
                dt * 1e9 / (a.grains as f64 * steps as f64)
            )
            .context("writing the report to stdout")?;
            return Ok(());
        }
        std::thread::sleep(std::time::Duration::from_millis(16));
    }
}

/// One row of the Δt scan.
struct ScanRow {
    /// Whether the contact network's Δt check would let the run start.
    guard: String,
    ratio: f64,
    dt: f64,
    outcome: String,
    steps: u64,
    seconds: f64,
    storage: f64,
    loss: f64,
    storage_fourier: f64,
    loss_fourier: f64,
    imbalance: f64,
    max_overlap: f64,
    mean_overlap: f64,
}

fn stability(a: StabilityArgs) -> anyhow::Result<()> {
    use crate::protocol::rheometer::{MeasureError, RheometerParams, measure};
    use crate::sim::params::stable_dt_bound;
    use std::fmt::Write as _;
    use std::sync::atomic::AtomicBool;
    anyhow::ensure!(!a.ratios.is_empty(), "invalid --ratios: give at least one");
    for &r in &a.ratios {
        anyhow::ensure!(
            r.is_finite() && r > 0.0 && r <= 10.0,
            "invalid --ratios: each must be in (0, 10] (got {r})"
        );
    }
    let base = super::with_threads(0, || bench_packing(a.grains, a.packing.as_deref()))??;
    let bound = stable_dt_bound(&base.params.material, base.grains.min_reduced_mass());
    let network = observe::network_dt_bound(&base).0;
    let params = RheometerParams {
        strain_amplitude: a.amplitude,
        frequency: a.frequency,
        warmup_cycles: a.warmup_cycles,
        cycles: a.cycles,
        samples_per_cycle: 200,
        unguarded_dt: true,
        ..RheometerParams::default()
    };
    // The drive's own flags are checked once, at the scan's smallest Δt:
    // what a larger Δt refuses is the scan's finding, reported per row.
    let smallest = a.ratios.iter().copied().fold(f64::INFINITY, f64::min);
    params.validate(smallest * bound).map_err(|e| {
        // "invalid warmup_cycles: …" names the flag --warmup-cycles.
        let msg = e.to_string();
        match msg.strip_prefix("invalid ").and_then(|m| m.split_once(':')) {
            Some((field, rest)) => {
                anyhow::anyhow!("invalid --{}:{rest}", field.replace('_', "-"))
            }
            None => anyhow::anyhow!(msg),
        }
    })?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut rows = Vec::new();
    for &ratio in &a.ratios {
        let dt = ratio * bound;
        let mut world = base.clone();
        let mut numerics = world.params.numerics;
        numerics.dt = dt;
        let mut row = ScanRow {
            ratio,
            dt,
            outcome: String::new(),
            guard: String::new(),
            steps: 0,
            seconds: 0.0,
            storage: f64::NAN,
            loss: f64::NAN,
            storage_fourier: f64::NAN,
            loss_fourier: f64::NAN,
            imbalance: f64::NAN,
            max_overlap: f64::NAN,
            mean_overlap: f64::NAN,
        };
        let refused = numerics
            .validate()
            .err()
            .map(|e| e.to_string())
            .or_else(|| {
                (dt > bound * (1.0 + 1e-12))
                    .then(|| format!("dt: must be <= the stability bound {bound:.6} (got {dt:.6})"))
            });
        if let Some(msg) = refused {
            row.outcome = format!("refused: {msg}");
            errln!("Δt = {dt:.5} ({ratio} of the bound): {}", row.outcome);
            rows.push(row);
            continue;
        }
        world.params.numerics = numerics;
        // The network guard's verdict, then the run without it, to show
        // what it prevents.
        row.guard = match crate::protocol::shear::check_network_dt(&world) {
            Ok(()) => "passes".into(),
            Err(_) => "refuses".into(),
        };
        let t0 = Instant::now();
        let result = super::with_threads(a.threads, || {
            measure(&mut world, &params, &AtomicBool::new(false), &mut |_| {})
        })?;
        row.seconds = t0.elapsed().as_secs_f64();
        let report = match result {
            Ok(r) => {
                row.outcome = "ok".into();
                r
            }
            Err(MeasureError::Param(e)) => {
                row.outcome = format!("refused: {e}");
                errln!("Δt = {dt:.5} ({ratio} of the bound): {}", row.outcome);
                rows.push(row);
                continue;
            }
            Err(MeasureError::Sim { report, error }) => {
                // Detected before any NaN reached the results.
                let finite = report
                    .samples
                    .iter()
                    .all(|s| s.stress_xy.is_finite() && s.packing_fraction.is_finite());
                anyhow::ensure!(
                    finite,
                    "a non-finite sample reached the results at Δt = {dt}"
                );
                row.outcome = format!("blow-up detected: {error}");
                *report
            }
        };
        row.steps = report.steps;
        if report.complete {
            row.storage = report.stat(|c| c.moduli.storage).0;
            row.loss = report.stat(|c| c.moduli.loss).0;
            row.storage_fourier = report.stat(|c| c.moduli.storage_fourier).0;
            row.loss_fourier = report.stat(|c| c.moduli.loss_fourier).0;
            row.imbalance = report.energy.map_or(f64::NAN, |e| e.relative_imbalance);
            let overlaps: Vec<f64> = observe::contacts(&world).map(|c| c.force.overlap).collect();
            if !overlaps.is_empty() {
                row.max_overlap = overlaps.iter().copied().fold(0.0, f64::max);
                row.mean_overlap = overlaps.iter().sum::<f64>() / overlaps.len() as f64;
            }
        }
        errln!(
            "Δt = {dt:.5} ({ratio} of the bound): {}, G' = {:.5e}, G'' = {:.5e}, imbalance {:.2e}, {:.1} s",
            row.outcome,
            row.storage,
            row.loss,
            row.imbalance,
            row.seconds
        );
        rows.push(row);
    }
    // Deviations from the smallest Δt that completed.
    let reference = rows
        .iter()
        .filter(|r| r.storage.is_finite())
        .min_by(|x, y| x.dt.total_cmp(&y.dt))
        .map(|r| (r.storage, r.loss));
    let mut csv = String::from(
        "dt_over_bound,dt,network_guard,outcome,steps,seconds,G_storage,G_loss,G_storage_fourier,G_loss_fourier,rel_dev_storage,rel_dev_loss,energy_imbalance,max_overlap,mean_overlap\n",
    );
    let mut md = format!(
        "Δt scan: N = {}, P = 1e-3, μ = 1, γ0 = {}, f = {}, {} + {} cycles; stability bound Δt_max = {bound:.6}, network bound {network:.4} (runs below it pass the guard; the runs here are made without it)\n\n| Δt/Δt_max | Δt | network guard | outcome (unguarded) | steps | s | G′ | G″ | ΔG′/G′ | ΔG″/G″ | energy imbalance | max δ | mean δ |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        base.n_grains(),
        a.amplitude,
        a.frequency,
        a.warmup_cycles,
        a.cycles
    );
    for r in &rows {
        let (d1, d2) = reference.map_or((f64::NAN, f64::NAN), |(g1, g2)| {
            ((r.storage - g1) / g1, (r.loss - g2) / g2)
        });
        let _ = writeln!(
            csv,
            "{},{},{},\"{}\",{},{:.3},{},{},{},{},{},{},{},{},{}",
            r.ratio,
            r.dt,
            r.guard,
            r.outcome.replace('"', "'"),
            r.steps,
            r.seconds,
            r.storage,
            r.loss,
            r.storage_fourier,
            r.loss_fourier,
            d1,
            d2,
            r.imbalance,
            r.max_overlap,
            r.mean_overlap
        );
        let _ = writeln!(
            md,
            "| {} | {:.5} | {} | {} | {} | {:.1} | {:.5e} | {:.5e} | {:+.2e} | {:+.2e} | {:+.2e} | {:.2e} | {:.2e} |",
            r.ratio,
            r.dt,
            r.guard,
            r.outcome,
            r.steps,
            r.seconds,
            r.storage,
            r.loss,
            d1,
            d2,
            r.imbalance,
            r.max_overlap,
            r.mean_overlap
        );
    }
    std::fs::write(a.out.join("stability.csv"), csv)?;
    std::fs::write(a.out.join("stability.md"), &md)?;
    out!("{md}");
    Ok(())
}

fn drift(a: DriftArgs) -> anyhow::Result<()> {
    use crate::sim::grains::GrainSpec;
    use crate::sim::world::{BoxSpec, EnergyBudget};
    use glam::DVec2;
    anyhow::ensure!(
        (1..=1_000_000_000).contains(&a.steps),
        "invalid --steps: must be in [1, 1e9] (got {})",
        a.steps
    );
    let t0 = Instant::now();
    // 1. Sheared packing between walls, energy books over the whole run.
    let mut world = super::with_threads(0, || bench_packing(a.grains, a.packing.as_deref()))??;
    start_shear(&mut world, 2e-3, 1e-3)?;
    // A packing's count includes its preparation's rebuilds.
    let rebuilds_before = world.neighbors.rebuilds;
    let e0 = observe::kinetic_energy(&world) + observe::elastic_energy(&world);
    world.budget = EnergyBudget {
        enabled: true,
        ..EnergyBudget::default()
    };
    let chunk = 100_000u64;
    let mut wall_error = 0.0f64;
    let mut offset_error = 0.0f64;
    let outcome = super::with_threads(a.threads, || -> anyhow::Result<()> {
        let mut done = 0;
        while done < a.steps {
            let k = chunk.min(a.steps - done);
            world.run(k)?;
            done += k;
            let w = world.walls.as_ref().expect("a packing has walls");
            let dt = world.params.numerics.dt;
            let phase = w.drive.phase_at(world.step, dt);
            let expected = w.drive.amplitude * phase.sin();
            offset_error = offset_error
                .max((w.x_offset[1] - expected).abs())
                .max((w.x_offset[0] + expected).abs());
            // Every wall disk sits on its lattice site, shifted by the offset,
            // modulo L_x (the base positions are re-wrapped at rebuilds).
            let ng = world.n_grains();
            for k in 0..2 * w.n_disks {
                let side = k / w.n_disks;
                let ideal = (k % w.n_disks) as f64 * w.spacing + w.x_offset[side];
                let mut d = world.grains.pos[ng + k].x - ideal;
                d -= world.lx * (d / world.lx).round();
                wall_error = wall_error.max(d.abs());
            }
        }
        Ok(())
    })?;
    outcome?;
    let b = world.budget;
    let e1 = observe::kinetic_energy(&world) + observe::elastic_energy(&world);
    let scale = b.wall_work.abs().max(b.dissipated());
    let imbalance = ((e1 - e0) - (b.wall_work - b.dissipated())) / scale;
    let sheared_seconds = t0.elapsed().as_secs_f64();

    // 2. A periodic box (no walls): total momentum is conserved.
    let side = (a.grains as f64).sqrt().ceil() as usize;
    let spacing = 1.25;
    let l = side as f64 * spacing;
    let mut rng = crate::protocol::rng::Rng::seed_from_u64(7);
    let mut specs: Vec<GrainSpec> = (0..a.grains)
        .map(|k| {
            let d = if k % 2 == 0 { 1.0 } else { 0.7 };
            let mut g = GrainSpec::at_rest(
                DVec2::new((k % side) as f64 + 0.5, (k / side) as f64 + 0.5) * spacing,
                d,
            );
            g.vel = DVec2::new(rng.uniform() - 0.5, rng.uniform() - 0.5) * 0.2;
            g.omega = (rng.uniform() - 0.5) * 0.2;
            g
        })
        .collect();
    let total: DVec2 = specs
        .iter()
        .map(|g| g.vel * crate::sim::grains::mass_of_diameter(g.diameter))
        .fold(DVec2::ZERO, |x, y| x + y);
    let mass: f64 = specs
        .iter()
        .map(|g| crate::sim::grains::mass_of_diameter(g.diameter))
        .sum();
    for g in &mut specs {
        g.vel -= total / mass;
    }
    let mut gas = World::new(world.params, BoxSpec::Periodic { lx: l, ly: l }, &specs)?;
    let p0 = observe::momentum(&gas);
    let mut p_max = 0.0f64;
    let t1 = Instant::now();
    super::with_threads(a.threads, || -> anyhow::Result<()> {
        let mut done = 0;
        while done < a.steps {
            let k = chunk.min(a.steps - done);
            gas.run(k)?;
            done += k;
            p_max = p_max.max((observe::momentum(&gas) - p0).length());
        }
        Ok(())
    })??;
    let kinetic = observe::kinetic_energy(&gas);
    result_line!(
        "{}",
        serde_json::json!({
            "grains": a.grains,
            "steps": a.steps,
            "sheared": {
                "cycles": a.steps as f64 * world.params.numerics.dt * 1e-3,
                "energy_start": e0,
                "energy_end": e1,
                "wall_work": b.wall_work,
                "dissipated": b.dissipated(),
                "relative_imbalance": imbalance,
                "max_wall_disk_position_error": wall_error,
                "max_wall_offset_error": offset_error,
                "neighbor_rebuilds": world.neighbors.rebuilds - rebuilds_before,
                "seconds": sheared_seconds,
            },
            "periodic": {
                "box": l,
                "momentum_start": [p0.x, p0.y],
                "max_momentum_drift": p_max,
                "momentum_scale": mass * 0.1,
                "kinetic_energy_end": kinetic,
                "seconds": t1.elapsed().as_secs_f64(),
            },
        })
    )
    .context("writing the report to stdout")?;
    Ok(())
}
