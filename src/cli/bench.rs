//! `granrheo bench`: step throughput on a jammed, sheared packing.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, Subcommand};

use crate::protocol::checkpoint;
use crate::protocol::prepare::{PrepareParams, prepare};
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
}

pub fn run(a: BenchArgs) -> anyhow::Result<()> {
    match a.which {
        BenchKind::Throughput(t) => throughput(t),
        BenchKind::Live(l) => live(l),
    }
}

/// A prepared packing of `grains` at P̂ = 1e-3, μ = 1, seed 1, cached at
/// `path` when given.
pub fn bench_packing(grains: usize, path: Option<&std::path::Path>) -> anyhow::Result<World> {
    if let Some(p) = path
        && p.exists()
    {
        let c = checkpoint::load(p)?;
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

fn throughput(a: ThroughputArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.steps > 0, "invalid --steps: must be >= 1");
    let mut world = super::with_threads(0, || bench_packing(a.grains, a.packing.as_deref()))??;
    if let Some(skin) = a.skin {
        let mut numerics = world.params.numerics;
        numerics.skin = skin;
        numerics.validate()?;
        world.params.numerics = numerics;
        world.rebuild_neighbors()?;
    }
    start_shear(&mut world, a.amplitude, a.frequency)?;
    let threads = if a.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        a.threads
    };
    // The machine's speed drifts (frequency, neighbours): time several
    // blocks and report the median block, plus the fastest.
    let blocks = a.blocks.max(1);
    let per_block = (a.steps / blocks).max(1);
    let (mut secs, z, rebuilds) =
        super::with_threads(threads, || -> anyhow::Result<(Vec<f64>, f64, u64)> {
            world.run(1000)?;
            let z = observe::mean_coordination(&world);
            let r0 = world.neighbors.rebuilds;
            let mut secs = Vec::with_capacity(blocks as usize);
            for _ in 0..blocks {
                let t0 = Instant::now();
                world.run(per_block)?;
                secs.push(t0.elapsed().as_secs_f64());
            }
            Ok((secs, z, world.neighbors.rebuilds - r0))
        })??;
    secs.sort_by(f64::total_cmp);
    let median = secs[secs.len() / 2];
    let grain_steps = a.grains as f64 * per_block as f64;
    let out = serde_json::json!({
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
    println!("{out}");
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
            println!(
                "{{\"grains\": {}, \"threads\": {}, \"seconds\": {dt:.2}, \"steps\": {steps}, \"grain_steps_per_second\": {:.4e}, \"ns_per_grain_step\": {:.2}, \"frames\": {frames}}}",
                a.grains,
                a.threads,
                a.grains as f64 * steps as f64 / dt,
                dt * 1e9 / (a.grains as f64 * steps as f64)
            );
            return Ok(());
        }
        std::thread::sleep(std::time::Duration::from_millis(16));
    }
}
