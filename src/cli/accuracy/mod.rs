//! `granrheo bench accuracy`: run time against the error of G′ and G″.
//!
//! A reference at the seed's settings (N = 4000, f = 1e-4, Δt = 0.05,
//! 10 + 10 cycles, several seeds) for a few state points against cheaper
//! settings, one change at a time and in combination. Each *run* integrates
//! warm-up + measured cycles of the reference's total and keeps every
//! cycle's moduli and wall-clock time; settings with fewer cycles are read
//! off the same trajectory (the observations never change the dynamics, so
//! the first w + m cycles of a run are exactly a run of w + m cycles; a test
//! holds that). Runs are cached in `DIR/runs/` so a rerun only computes what
//! is missing; packings in `DIR/packings/`.

use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use crate::protocol::checkpoint;
use crate::protocol::moduli::CycleModuli;
use crate::protocol::prepare::{PrepareParams, prepare_until};
use crate::protocol::rheometer::{MeasureError, RheometerEvent, RheometerParams, measure};
use crate::sim::params::SimParams;
use crate::sim::world::World;

mod report;

use report::write_outputs;

/// Flags of `bench accuracy`.
#[derive(Debug, Args)]
pub struct AccuracyArgs {
    /// Output folder (runs and packings are cached in it).
    #[arg(long, default_value = "bench-accuracy")]
    pub out: PathBuf,
    /// Wall pressure P̂ of every state point.
    #[arg(long, allow_hyphen_values = true, default_value_t = 1e-3)]
    pub pressure: f64,
    /// Friction coefficient μ.
    #[arg(long, allow_hyphen_values = true, default_value_t = 1.0)]
    pub friction: f64,
    /// State points as γ0/P̂ (elastic, crossover, plastic).
    #[arg(long, value_delimiter = ',', default_value = "0.1,1,10")]
    pub points: Vec<f64>,
    /// Seeds of the reference (1..=S), the noise floor is their spread.
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Reference N.
    #[arg(long, default_value_t = 4000)]
    pub reference_grains: usize,
    /// Reference f.
    #[arg(long, allow_hyphen_values = true, default_value_t = 1e-4)]
    pub reference_frequency: f64,
    /// Reference Δt.
    #[arg(long, allow_hyphen_values = true, default_value_t = 0.05)]
    pub reference_dt: f64,
    /// Reference warm-up cycles.
    #[arg(long, default_value_t = 10)]
    pub reference_warmup: u32,
    /// Reference measured cycles.
    #[arg(long, default_value_t = 10)]
    pub reference_cycles: u32,
    /// Samples per cycle M.
    #[arg(long, default_value_t = 200)]
    pub samples_per_cycle: u32,
    /// Runs at once, each on one thread (0 = one per core).
    #[arg(long, default_value_t = 0)]
    pub jobs: usize,
    /// Only print the runs that would be computed.
    #[arg(long)]
    pub dry_run: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// The numerical settings of one run (the physics, P̂, μ, γ0, is the state
/// point's).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
struct Numerics {
    grains: usize,
    frequency: f64,
    dt: f64,
    skin: f64,
}

impl Numerics {
    /// The cost of `cycles` cycles.
    fn grain_steps(&self, cycles: u32) -> f64 {
        self.grains as f64 * f64::from(cycles) / (self.frequency * self.dt)
    }
}

/// One integration: a state point, numerics and a seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct RunKey {
    pressure: f64,
    friction: f64,
    strain_amplitude: f64,
    numerics: Numerics,
    seed: u64,
    cycles: u32,
    samples_per_cycle: u32,
}

impl RunKey {
    fn file_name(&self) -> String {
        let n = &self.numerics;
        format!(
            "P{}_mu{}_g{}_N{}_f{}_dt{}_skin{}_c{}_M{}_s{}.json",
            self.pressure,
            self.friction,
            self.strain_amplitude,
            n.grains,
            n.frequency,
            n.dt,
            n.skin,
            self.cycles,
            self.samples_per_cycle,
            self.seed
        )
    }

    fn grain_steps(&self) -> f64 {
        self.numerics.grain_steps(self.cycles)
    }
}

/// What a run left: every cycle's moduli and seconds, or why it failed.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct RunResult {
    key: RunKey,
    /// Moduli of cycles 0, 1, … (all of them; none is "warm-up" here).
    moduli: Vec<CycleModuli>,
    /// Wall-clock seconds of each cycle (one thread).
    seconds: Vec<f64>,
    /// Steps integrated.
    steps: u64,
    /// Empty when the run completed, else the error.
    failure: String,
}

/// A setting of the table: numerics plus how many warm-up and measured
/// cycles are used, and on which seeds.
#[derive(Clone, Debug)]
struct Setting {
    name: String,
    numerics: Numerics,
    warmup: u32,
    cycles: u32,
    seeds: Vec<u64>,
}

/// The settings compared, in table order: the reference first.
fn settings(a: &AccuracyArgs) -> Vec<Setting> {
    let reference = Numerics {
        grains: a.reference_grains,
        frequency: a.reference_frequency,
        dt: a.reference_dt,
        skin: SimParams::default().numerics.skin,
    };
    let all: Vec<u64> = (1..=a.seeds).collect();
    let (w, m) = (a.reference_warmup, a.reference_cycles);
    let quarter = (a.reference_grains / 16 * 4).max(4);
    let tenth = (a.reference_grains / 40 * 4).max(4);
    let with = |f: f64, n: usize, dt: f64, skin: f64| Numerics {
        grains: n,
        frequency: reference.frequency * f,
        dt: reference.dt * dt,
        skin,
    };
    let skin = reference.skin;
    let mut out = vec![Setting {
        name: "seed (reference)".into(),
        numerics: reference,
        warmup: w,
        cycles: m,
        seeds: all.clone(),
    }];
    let mut push = |name: String, numerics: Numerics, seeds: &[u64]| {
        out.push(Setting {
            name,
            numerics,
            warmup: w,
            cycles: m,
            seeds: seeds.to_vec(),
        })
    };
    let n_ref = a.reference_grains;
    push(format!("N {quarter}"), with(1.0, quarter, 1.0, skin), &all);
    push("f ×10".into(), with(10.0, n_ref, 1.0, skin), &all);
    push("f ×30".into(), with(30.0, n_ref, 1.0, skin), &all);
    push("f ×10, Δt ×1.5".into(), with(10.0, n_ref, 1.5, skin), &all);
    push("f ×10, Δt ×2".into(), with(10.0, n_ref, 2.0, skin), &all);
    // Not cheaper: the convergence check of the reference's Δt.
    push("f ×10, Δt ×0.5".into(), with(10.0, n_ref, 0.5, skin), &all);
    push(
        "f ×10, skin 0.15".into(),
        with(10.0, n_ref, 1.0, 0.15),
        &all[..1],
    );
    push(
        "f ×10, skin 0.6".into(),
        with(10.0, n_ref, 1.0, 0.6),
        &all[..1],
    );
    push(
        format!("N {quarter}, f ×10"),
        with(10.0, quarter, 1.0, skin),
        &all,
    );
    push(
        format!("N {tenth}, f ×10"),
        with(10.0, tenth, 1.0, skin),
        &all,
    );
    // Fewer cycles, read off the runs above.
    let bases: Vec<Setting> = out.clone();
    for (cw, cm) in [(5, 5), (3, 3), (2, 3), (2, 2), (1, 2)] {
        if cw + cm > w + m || (cw, cm) == (w, m) {
            continue;
        }
        for b in bases.iter().filter(|b| b.seeds.len() == all.len()) {
            let base = b.name.trim_end_matches(" (reference)");
            let name = if base == "seed" {
                format!("cycles {cw}+{cm}")
            } else {
                format!("{base}, cycles {cw}+{cm}")
            };
            out.push(Setting {
                name,
                numerics: b.numerics,
                warmup: cw,
                cycles: cm,
                seeds: b.seeds.clone(),
            });
        }
    }
    out
}

/// The packing a run starts from, prepared (or loaded) once per (N, seed).
fn packing(a: &AccuracyArgs, grains: usize, seed: u64, stop: &AtomicBool) -> anyhow::Result<World> {
    let dir = a.out.join("packings");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join(format!(
        "P{}_mu{}_N{grains}_s{seed}.ckpt",
        a.pressure, a.friction
    ));
    if path.exists() {
        let c = checkpoint::load(&path)
            .with_context(|| format!("reading the packing {}", path.display()))?;
        anyhow::ensure!(
            c.world.n_grains() == grains && c.world.params.material.friction_coeff == a.friction,
            "{} is not a packing of {grains} grains at μ = {} (delete it to prepare it again)",
            path.display(),
            a.friction
        );
        return Ok(c.world);
    }
    let prep = PrepareParams {
        grains,
        seed,
        pressure: a.pressure,
        ..PrepareParams::default()
    };
    let mut sim = SimParams::default();
    sim.material.friction_coeff = a.friction;
    let prepared = super::with_threads(1, || prepare_until(&prep, &sim, stop, &mut |_| {}))??;
    prepared
        .save(&path, &sim)
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(prepared.world)
}

/// Integrates one run on the current (one-thread) pool.
fn integrate(
    mut world: World,
    key: &RunKey,
    samples_per_cycle: u32,
    stop: &AtomicBool,
    progress: &dyn Fn(u64),
) -> anyhow::Result<Option<RunResult>> {
    let mut numerics = world.params.numerics;
    numerics.dt = key.numerics.dt;
    numerics.skin = key.numerics.skin;
    let mut result = RunResult {
        key: key.clone(),
        moduli: Vec::new(),
        seconds: Vec::new(),
        steps: 0,
        failure: String::new(),
    };
    if let Err(e) = numerics.validate() {
        result.failure = format!("refused: {e}");
        return Ok(Some(result));
    }
    world.params.numerics = numerics;
    if let Err(e) = world.rebuild_neighbors() {
        result.failure = format!("refused: {e}");
        return Ok(Some(result));
    }
    let params = RheometerParams {
        strain_amplitude: key.strain_amplitude,
        frequency: key.numerics.frequency,
        warmup_cycles: 0,
        cycles: key.cycles,
        samples_per_cycle,
        fabric_phases: Vec::new(),
        energy_budget: false,
        // Δt ×1.5 and ×2 are past the network guard of these packings (Δt
        // = 0.064 at N = 4000): run anyway, to show what the guard prevents.
        unguarded_dt: true,
        ..RheometerParams::default()
    };
    let grains = world.n_grains() as u64;
    let mut last = Instant::now();
    let mut done = 0u64;
    let outcome = measure(&mut world, &params, stop, &mut |e| match e {
        RheometerEvent::Cycle(c) => {
            result.moduli.push(c.moduli);
            result.seconds.push(last.elapsed().as_secs_f64());
            last = Instant::now();
        }
        RheometerEvent::Progress { steps, .. } => {
            progress((steps - done) * grains);
            done = steps;
        }
        _ => {}
    });
    match outcome {
        Ok(r) if r.complete => {
            result.steps = r.steps;
            Ok(Some(result))
        }
        Ok(_) => Ok(None),
        Err(MeasureError::Param(e)) => {
            result.failure = format!("refused: {e}");
            Ok(Some(result))
        }
        Err(MeasureError::Sim { report, error }) => {
            result.steps = report.steps;
            result.failure = format!("failed: {error}");
            Ok(Some(result))
        }
    }
}

/// Mean and sample standard deviation.
fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (mean, var.sqrt())
}

/// The four moduli of a setting on one seed: means over its measured cycles.
fn moduli_of(r: &RunResult, warmup: u32, cycles: u32) -> Option<[f64; 4]> {
    let (w, m) = (warmup as usize, cycles as usize);
    if !r.failure.is_empty() || r.moduli.len() < w + m {
        return None;
    }
    let c = &r.moduli[w..w + m];
    let avg = |f: fn(&CycleModuli) -> f64| c.iter().map(f).sum::<f64>() / m as f64;
    Some([
        avg(|c| c.storage),
        avg(|c| c.loss),
        avg(|c| c.storage_fourier),
        avg(|c| c.loss_fourier),
    ])
}

/// One row of the table.
#[derive(Clone, Debug)]
struct Row {
    setting: Setting,
    /// Mean seconds per seed (one thread).
    seconds: f64,
    /// Grain-steps per seed.
    grain_steps: f64,
    /// G′, G″, G′₁, G″₁ averaged over the seeds.
    moduli: [f64; 4],
    /// |Δ|/|reference| of each, against the reference on the same seeds.
    errors: [f64; 4],
    outcome: String,
}

impl Row {
    /// The figure of merit: the worse of the seed's G′ and G″ errors.
    fn error(&self) -> f64 {
        self.errors[0].max(self.errors[1])
    }
}

/// Indices of the rows on the Pareto front of (cost, error): nothing else is
/// both cheaper and more accurate.
fn pareto(points: &[(f64, f64)]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].0.is_finite() && points[i].1.is_finite())
        .collect();
    idx.sort_by(|&i, &j| points[i].0.total_cmp(&points[j].0));
    let mut front = Vec::new();
    let mut best = f64::INFINITY;
    for i in idx {
        if points[i].1 < best {
            best = points[i].1;
            front.push(i);
        }
    }
    front
}

/// Runs the benchmark.
pub fn run(a: AccuracyArgs) -> anyhow::Result<()> {
    validate(&a)?;
    let stop = super::stop_on_ctrl_c();
    let runs_dir = a.out.join("runs");
    // A dry run only reads the cache: it creates nothing.
    if !a.dry_run {
        std::fs::create_dir_all(&runs_dir)
            .with_context(|| format!("creating {}", runs_dir.display()))?;
    }
    let settings = settings(&a);
    let total_cycles = a.reference_warmup + a.reference_cycles;
    // Every run needed, once.
    let mut keys: Vec<RunKey> = Vec::new();
    for &ratio in &a.points {
        for s in &settings {
            for &seed in &s.seeds {
                let key = RunKey {
                    pressure: a.pressure,
                    friction: a.friction,
                    strain_amplitude: ratio * a.pressure,
                    numerics: s.numerics,
                    seed,
                    cycles: total_cycles,
                    samples_per_cycle: a.samples_per_cycle,
                };
                if !keys.contains(&key) {
                    keys.push(key);
                }
            }
        }
    }
    let cached = |k: &RunKey| -> Option<RunResult> {
        let text = std::fs::read_to_string(runs_dir.join(k.file_name())).ok()?;
        let r: RunResult = serde_json::from_str(&text).ok()?;
        (r.key == *k).then_some(r)
    };
    let mut results: Vec<RunResult> = Vec::new();
    let mut todo: Vec<RunKey> = Vec::new();
    for k in &keys {
        match cached(k) {
            Some(r) => results.push(r),
            None => todo.push(k.clone()),
        }
    }
    // Longest first, so the two workers finish together.
    todo.sort_by(|x, y| y.grain_steps().total_cmp(&x.grain_steps()));
    let work: f64 = todo.iter().map(RunKey::grain_steps).sum();
    errln!(
        "{} runs needed, {} cached, {} to compute ({:.2e} grain-steps)",
        keys.len(),
        results.len(),
        todo.len(),
        work
    );
    if a.dry_run {
        for k in &todo {
            errln!("  {} ({:.2e} grain-steps)", k.file_name(), k.grain_steps());
        }
        return Ok(());
    }
    let jobs = super::resolve_threads(a.jobs).min(todo.len().max(1));
    let bar = if a.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(work as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {percent}% grain-steps, eta {eta} {msg}",
        )
        .expect("static template")
        .progress_chars("=> "),
    );
    let next = AtomicUsize::new(0);
    let computed = Mutex::new(Vec::new());
    let first_error: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    let packing_lock = Mutex::new(());
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= todo.len() || stop.load(Ordering::Relaxed) {
                        break;
                    }
                    let key = &todo[i];
                    let job = || -> anyhow::Result<Option<RunResult>> {
                        let world = {
                            let _guard = packing_lock.lock().unwrap_or_else(|e| e.into_inner());
                            packing(&a, key.numerics.grains, key.seed, &stop)
                        };
                        let world = match world {
                            Ok(w) => w,
                            // A setting the preparation refuses is a row of the
                            // table, not the end of the benchmark (not cached:
                            // the cause may be the file system).
                            Err(e) if !stop.load(Ordering::Relaxed) => {
                                return Ok(Some(RunResult {
                                    key: key.clone(),
                                    moduli: Vec::new(),
                                    seconds: Vec::new(),
                                    steps: 0,
                                    failure: format!("refused: {e}"),
                                }));
                            }
                            Err(e) => return Err(e),
                        };
                        let r = super::with_threads(1, || {
                            integrate(world, key, a.samples_per_cycle, &stop, &|d| bar.inc(d))
                        })??;
                        if let Some(r) = r.as_ref().filter(|r| !r.moduli.is_empty() || r.steps > 0)
                        {
                            let path = runs_dir.join(key.file_name());
                            let tmp = path.with_extension("json.tmp");
                            let text = serde_json::to_string_pretty(r)?;
                            std::fs::write(&tmp, &text)?;
                            std::fs::rename(&tmp, &path)?;
                            // The table uses what a rerun will read: serde_json's
                            // default parser can be 1 ulp off what it wrote, so
                            // in-memory values would make the first table differ
                            // from the cached one in the last digit.
                            return Ok(Some(serde_json::from_str(&text)?));
                        }
                        Ok(r)
                    };
                    match job() {
                        Ok(Some(r)) => {
                            bar.println(format!(
                                "done {} in {:.0} s{}",
                                key.file_name(),
                                r.seconds.iter().sum::<f64>(),
                                if r.failure.is_empty() {
                                    String::new()
                                } else {
                                    format!(" ({})", r.failure)
                                }
                            ));
                            computed.lock().unwrap_or_else(|e| e.into_inner()).push(r);
                        }
                        Ok(None) => {}
                        Err(e) => {
                            stop.store(true, Ordering::Relaxed);
                            first_error
                                .lock()
                                .unwrap_or_else(|e| e.into_inner())
                                .get_or_insert(e);
                        }
                    }
                }
            });
        }
    });
    bar.finish_and_clear();
    results.extend(computed.into_inner().unwrap_or_else(|e| e.into_inner()));
    let tables = table(&a, &settings, &results);
    write_outputs(&a, &tables)?;
    if let Some(e) = first_error.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(e);
    }
    let missing = keys.len() - results.len();
    anyhow::ensure!(
        missing == 0,
        "interrupted: {missing} runs not computed (the table holds what was); rerun to continue"
    );
    Ok(())
}

fn validate(a: &AccuracyArgs) -> anyhow::Result<()> {
    let positive = |name: &str, v: f64| {
        anyhow::ensure!(
            v.is_finite() && v > 0.0,
            "invalid --{name}: must be a positive number (got {v})"
        );
        Ok(())
    };
    positive("pressure", a.pressure)?;
    positive("reference-frequency", a.reference_frequency)?;
    positive("reference-dt", a.reference_dt)?;
    // The reference must run: refused now, not after the packings are made.
    // Its stiffest pair: a smallest grain on a wall disk (reduced mass m).
    let mut sim = SimParams::default();
    sim.material.friction_coeff = a.friction;
    sim.numerics.dt = a.reference_dt;
    let smallest = crate::protocol::prepare::DIAMETERS
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    crate::sim::world::check_dt(&sim, crate::sim::grains::mass_of_diameter(smallest))
        .map_err(|e| anyhow::anyhow!("invalid --reference-dt: {}", e.message))?;
    anyhow::ensure!(
        a.friction.is_finite() && a.friction >= 0.0,
        "invalid --friction: must be >= 0 (got {})",
        a.friction
    );
    anyhow::ensure!(!a.points.is_empty(), "invalid --points: give at least one");
    for &p in &a.points {
        positive("points", p)?;
    }
    anyhow::ensure!(
        (1..=100).contains(&a.seeds),
        "invalid --seeds: must be in [1, 100] (got {})",
        a.seeds
    );
    anyhow::ensure!(
        a.reference_grains >= 4 && a.reference_grains.is_multiple_of(4),
        "invalid --reference-grains: must be a positive multiple of 4 (got {})",
        a.reference_grains
    );
    anyhow::ensure!(
        a.reference_warmup >= 1 && a.reference_cycles >= 1,
        "invalid --reference-warmup/--reference-cycles: each must be >= 1"
    );
    anyhow::ensure!(
        a.samples_per_cycle >= 4 && a.samples_per_cycle.is_multiple_of(4),
        "invalid --samples-per-cycle: must be a positive multiple of 4 (got {})",
        a.samples_per_cycle
    );
    anyhow::ensure!(
        a.jobs <= 64,
        "invalid --jobs: must be in [0, 64] (got {})",
        a.jobs
    );
    Ok(())
}

/// One state point's rows and its noise floor.
struct PointTable {
    /// γ0/P̂.
    ratio: f64,
    /// The reference's seed-to-seed spread, sd/|mean|, of each modulus.
    floor: [f64; 4],
    /// The reference's moduli averaged over the seeds.
    reference: [f64; 4],
    rows: Vec<Row>,
}

/// The rows of every setting at every point.
fn table(a: &AccuracyArgs, settings: &[Setting], results: &[RunResult]) -> Vec<PointTable> {
    let find = |ratio: f64, n: &Numerics, seed: u64| {
        results.iter().find(|r| {
            r.key.strain_amplitude == ratio * a.pressure
                && r.key.numerics == *n
                && r.key.seed == seed
        })
    };
    let reference = &settings[0];
    let mut tables = Vec::new();
    for &ratio in &a.points {
        let mut rows = Vec::new();
        let ref_moduli = |seed: u64| {
            find(ratio, &reference.numerics, seed)
                .and_then(|r| moduli_of(r, reference.warmup, reference.cycles))
        };
        let all_ref: Vec<[f64; 4]> = (1..=a.seeds).filter_map(ref_moduli).collect();
        let mut floor = [f64::NAN; 4];
        let mut ref_mean = [f64::NAN; 4];
        if !all_ref.is_empty() {
            for k in 0..4 {
                let v: Vec<f64> = all_ref.iter().map(|x| x[k]).collect();
                let (m, sd) = mean_sd(&v);
                ref_mean[k] = m;
                if v.len() >= 2 {
                    floor[k] = sd / m.abs();
                }
            }
        }
        for s in settings {
            let mut per_seed = Vec::new();
            let mut ref_seed = Vec::new();
            let mut seconds = Vec::new();
            let mut outcome = String::new();
            for &seed in &s.seeds {
                let Some(r) = find(ratio, &s.numerics, seed) else {
                    outcome = "not computed".into();
                    continue;
                };
                if !r.failure.is_empty() {
                    outcome.clone_from(&r.failure);
                    continue;
                }
                let n = (s.warmup + s.cycles) as usize;
                seconds.push(r.seconds.iter().take(n).sum::<f64>());
                if let (Some(v), Some(rv)) = (moduli_of(r, s.warmup, s.cycles), ref_moduli(seed)) {
                    per_seed.push(v);
                    ref_seed.push(rv);
                }
            }
            let complete = per_seed.len() == s.seeds.len();
            let mean =
                |v: &[[f64; 4]], k: usize| v.iter().map(|x| x[k]).sum::<f64>() / v.len() as f64;
            let mut moduli = [f64::NAN; 4];
            let mut errors = [f64::NAN; 4];
            if complete && !all_ref.is_empty() {
                for k in 0..4 {
                    moduli[k] = mean(&per_seed, k);
                    errors[k] = (moduli[k] - mean(&ref_seed, k)).abs() / ref_mean[k].abs();
                }
                outcome = "ok".into();
            }
            let grain_steps = s.numerics.grain_steps(s.warmup + s.cycles);
            rows.push(Row {
                setting: s.clone(),
                seconds: if seconds.is_empty() {
                    f64::NAN
                } else {
                    mean_sd(&seconds).0
                },
                grain_steps,
                moduli,
                errors,
                outcome,
            });
        }
        tables.push(PointTable {
            ratio,
            floor,
            reference: ref_mean,
            rows,
        });
    }
    tables
}

#[cfg(test)]
mod tests {
    use super::{mean_sd, pareto};

    #[test]
    fn the_front_keeps_what_nothing_beats_on_both_cost_and_error() {
        // (cost, error): 1 is beaten by 0, 3 by 2; NaN rows never qualify.
        let points = [
            (1.0, 0.5),
            (2.0, 0.6),
            (3.0, 0.1),
            (4.0, 0.2),
            (0.5, f64::NAN),
            (10.0, 0.0),
        ];
        assert_eq!(pareto(&points), vec![0, 2, 5]);
    }

    #[test]
    fn mean_and_sample_spread() {
        let (m, sd) = mean_sd(&[1.0, 2.0, 3.0]);
        assert_eq!(m, 2.0);
        assert!((sd - 1.0).abs() < 1e-15);
        assert_eq!(mean_sd(&[4.0]), (4.0, 0.0));
    }
}
