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
    /// What the host gives the threads at that moment is studied by the
    /// harness `cargo run --release --example host_capacity`.
    #[arg(long)]
    pub compare_threads: Option<usize>,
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
/// thread count (100 steps at N = 4000 take 4–8 ms).
const SWITCH_WARMUP_STEPS: u64 = 100;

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
    let grain_steps = a.grains as f64 * per_block as f64;
    let (mut secs, mut compare_secs, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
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
    // After a switch of thread count the pool's threads wake from sleep and
    // the data sits in the other core's cache: steps that a run on one
    // thread count never has, so they are not timed.
    let switch_warmup = if compare_pool.is_some() {
        SWITCH_WARMUP_STEPS
    } else {
        0
    };
    for _ in 0..blocks {
        main_pool.install(|| world.run(switch_warmup))?;
        let main = timed(&mut world, &main_pool)?;
        secs.push(main);
        if let Some(p) = &compare_pool {
            p.install(|| world.run(switch_warmup))?;
            let other = timed(&mut world, p)?;
            compare_secs.push(other);
            ratios.push(main / other);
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
            sweep: None,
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
    use crate::protocol::rheometer::RheometerParams;
    use crate::sim::params::stable_dt_bound;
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
        rows.push(scan_row(&base, ratio, bound, &params, a.threads)?);
    }
    write_scan(&a, &rows, (base.n_grains(), bound, network))
}

/// The Δt scan at `ratio` of the stability bound: refused, or run without
/// the network guard (whose verdict the row states).
fn scan_row(
    base: &World,
    ratio: f64,
    bound: f64,
    params: &crate::protocol::rheometer::RheometerParams,
    threads: usize,
) -> anyhow::Result<ScanRow> {
    use crate::protocol::rheometer::{MeasureError, measure};
    use std::sync::atomic::AtomicBool;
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
        return Ok(row);
    }
    world.params.numerics = numerics;
    // The network guard's verdict, then the run without it, to show
    // what it prevents.
    row.guard = match crate::protocol::shear::check_network_dt(&world) {
        Ok(()) => "passes".into(),
        Err(_) => "refuses".into(),
    };
    let t0 = Instant::now();
    let result = super::with_threads(threads, || {
        measure(&mut world, params, &AtomicBool::new(false), &mut |_| {})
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
            return Ok(row);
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
    Ok(row)
}

/// `stability.csv` and `stability.md` of the scan, deviations against the
/// smallest Δt that completed.
fn write_scan(
    a: &StabilityArgs,
    rows: &[ScanRow],
    (grains, bound, network): (usize, f64, f64),
) -> anyhow::Result<()> {
    use std::fmt::Write as _;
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
        grains, a.amplitude, a.frequency, a.warmup_cycles, a.cycles
    );
    for r in rows {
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

/// Wall steps between the drift checks' observations.
const DRIFT_CHUNK: u64 = 100_000;

/// `bench drift`: the energy books and wall kinematics of a long sheared
/// run, and momentum conservation in a periodic box, as one JSON line.
fn drift(a: DriftArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        (1..=1_000_000_000).contains(&a.steps),
        "invalid --steps: must be in [1, 1e9] (got {})",
        a.steps
    );
    let (params, sheared) = drift_sheared(&a)?;
    let periodic = drift_periodic(&a, params)?;
    result_line!(
        "{}",
        serde_json::json!({
            "grains": a.grains,
            "steps": a.steps,
            "sheared": sheared,
            "periodic": periodic,
        })
    )
    .context("writing the report to stdout")?;
    Ok(())
}

/// A sheared packing between walls, energy books over the whole run: the
/// books' imbalance and how far the wall disks stray from their drive.
fn drift_sheared(a: &DriftArgs) -> anyhow::Result<(SimParams, serde_json::Value)> {
    use crate::sim::world::EnergyBudget;
    let t0 = Instant::now();
    let mut world = super::with_threads(0, || bench_packing(a.grains, a.packing.as_deref()))??;
    start_shear(&mut world, 2e-3, 1e-3)?;
    // A packing's count includes its preparation's rebuilds.
    let rebuilds_before = world.neighbors.rebuilds;
    let e0 = observe::kinetic_energy(&world) + observe::elastic_energy(&world);
    world.budget = EnergyBudget {
        enabled: true,
        ..EnergyBudget::default()
    };
    let mut wall_error = 0.0f64;
    let mut offset_error = 0.0f64;
    super::with_threads(a.threads, || -> anyhow::Result<()> {
        let mut done = 0;
        while done < a.steps {
            let k = DRIFT_CHUNK.min(a.steps - done);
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
    })??;
    let b = world.budget;
    let e1 = observe::kinetic_energy(&world) + observe::elastic_energy(&world);
    let scale = b.wall_work.abs().max(b.dissipated());
    let imbalance = ((e1 - e0) - (b.wall_work - b.dissipated())) / scale;
    let report = serde_json::json!({
        "cycles": a.steps as f64 * world.params.numerics.dt * 1e-3,
        "energy_start": e0,
        "energy_end": e1,
        "wall_work": b.wall_work,
        "dissipated": b.dissipated(),
        "relative_imbalance": imbalance,
        "max_wall_disk_position_error": wall_error,
        "max_wall_offset_error": offset_error,
        "neighbor_rebuilds": world.neighbors.rebuilds - rebuilds_before,
        "seconds": t0.elapsed().as_secs_f64(),
    });
    Ok((world.params, report))
}

/// A periodic bidisperse gas (no walls) with zero total momentum: how far
/// the momentum drifts over the run.
fn drift_periodic(a: &DriftArgs, params: SimParams) -> anyhow::Result<serde_json::Value> {
    use crate::sim::grains::{GrainSpec, mass_of_diameter};
    use crate::sim::world::BoxSpec;
    use glam::DVec2;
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
        .map(|g| g.vel * mass_of_diameter(g.diameter))
        .fold(DVec2::ZERO, |x, y| x + y);
    let mass: f64 = specs.iter().map(|g| mass_of_diameter(g.diameter)).sum();
    for g in &mut specs {
        g.vel -= total / mass;
    }
    let mut gas = World::new(params, BoxSpec::Periodic { lx: l, ly: l }, &specs)?;
    let p0 = observe::momentum(&gas);
    let mut p_max = 0.0f64;
    let t1 = Instant::now();
    super::with_threads(a.threads, || -> anyhow::Result<()> {
        let mut done = 0;
        while done < a.steps {
            let k = DRIFT_CHUNK.min(a.steps - done);
            gas.run(k)?;
            done += k;
            p_max = p_max.max((observe::momentum(&gas) - p0).length());
        }
        Ok(())
    })??;
    Ok(serde_json::json!({
        "box": l,
        "momentum_start": [p0.x, p0.y],
        "max_momentum_drift": p_max,
        "momentum_scale": mass * 0.1,
        "kinetic_energy_end": observe::kinetic_energy(&gas),
        "seconds": t1.elapsed().as_secs_f64(),
    }))
}
