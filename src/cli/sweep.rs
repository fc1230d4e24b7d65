//! `granrheo sweep`: run every point of a plan, resumable and loss-free.
//!
//! Layout of a sweep folder:
//! `plan.toml` (the plan as given), `fingerprint` (of the run settings),
//! `packings/<P,N,seed>.ckpt` (one prepared packing per combination, reused
//! by every amplitude, frequency and, frictionless, every μ), `points/<key>/` (one folder per finished
//! point: `point.json` plus the files of `granrheo run`; a point folder
//! appears by an atomic rename only when complete), `results.csv` (one row per
//! finished point, appended as points finish and rewritten in point order at
//! the start and the end).

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::Context;
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

use crate::protocol::prepare::{
    Packing, PrepareError, PrepareParams, PrepareReport, prepare_until,
};
use crate::protocol::rheometer::{MeasureError, measure};
use crate::protocol::shear::{PackingChanges, continue_packing};
use crate::protocol::sweep::{Plan, Point, RunSettings};
use crate::sim::params::SimParams;
use crate::sim::world::World;

use super::output;

/// Flags of `sweep`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct SweepArgs {
    /// `merge` instead of running a plan.
    #[command(subcommand)]
    pub command: Option<SweepCommand>,
    /// The plan (TOML).
    #[arg(long)]
    pub plan: Option<PathBuf>,
    /// The sweep folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the points with their indices and exit.
    #[arg(long)]
    pub list: bool,
    /// Run only point K (for job arrays of a cluster scheduler).
    #[arg(long)]
    pub point: Option<usize>,
    /// Worker threads in all (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Subcommands of `sweep`.
#[derive(Debug, Subcommand)]
pub enum SweepCommand {
    /// Merge the finished points of several sweep folders into one.
    Merge {
        /// The merged folder.
        #[arg(long)]
        out: PathBuf,
        /// Sweep folders to merge (same run settings).
        #[arg(required = true)]
        sources: Vec<PathBuf>,
    },
}

/// The columns of `results.csv` after the point's parameters: every scalar
/// of `summary.json`.
pub(crate) const RESULT_COLUMNS: [&str; 17] = [
    "storage_modulus",
    "storage_modulus_spread",
    "loss_modulus",
    "loss_modulus_spread",
    "storage_modulus_fourier",
    "storage_modulus_fourier_spread",
    "loss_modulus_fourier",
    "loss_modulus_fourier_spread",
    "i3_over_i1",
    "packing_fraction_mean",
    "coordination_mean",
    "sliding_fraction_mean",
    "coupled_stress_max_normalised",
    "energy_imbalance",
    "steps",
    "wall_seconds",
    "grain_steps_per_second",
];

pub fn run(a: SweepArgs) -> anyhow::Result<()> {
    if let Some(SweepCommand::Merge { out, sources }) = a.command {
        return merge(&out, &sources);
    }
    let plan_path = a
        .plan
        .clone()
        .context("invalid --plan: a plan file is required")?;
    let text = std::fs::read_to_string(&plan_path)
        .with_context(|| format!("reading {}", plan_path.display()))?;
    let plan = Plan::parse(&text).with_context(|| format!("plan {}", plan_path.display()))?;
    let points = plan.points();
    if a.list {
        return list_points(&points);
    }
    let out = a
        .out
        .clone()
        .context("invalid --out: a sweep folder is required")?;
    let selected: Vec<usize> = match a.point {
        Some(k) if k >= points.len() => {
            anyhow::bail!(
                "invalid --point: must be in [0, {}] (got {k})",
                points.len() - 1
            )
        }
        Some(k) => vec![k],
        None => (0..points.len()).collect(),
    };
    prepare_folder(&out, &plan, &text)?;
    rewrite_results(&out, Some(&points))?;
    let n_selected = selected.len();
    let todo: Vec<usize> = selected
        .into_iter()
        .filter(|&k| !is_finished(&out, &points[k]))
        .collect();
    let threads = super::resolve_threads(a.threads);
    let stop = super::stop_on_ctrl_c();
    let bar = if a.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(todo.len() as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} points  {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    if todo.is_empty() {
        bar.finish_and_clear();
        if !a.quiet {
            outln!(
                "all {n_selected} selected point(s) are finished in {}",
                out.display()
            );
        }
        return Ok(());
    }

    bar.set_message("preparing the packings");
    prepare_packings(
        &out,
        &plan,
        todo.iter().map(|&k| &points[k]),
        threads,
        &stop,
    )?;

    let (finished, failures) = run_chains(
        &out,
        (&points, &plan),
        &todo,
        threads,
        &stop,
        (&bar, a.quiet),
    )?;
    bar.finish_and_clear();
    rewrite_results(&out, Some(&points))?;
    if !a.quiet {
        outln!(
            "{finished} point(s) finished now; results in {}",
            out.join("results.csv").display()
        );
    }
    if let Some(first) = failures.first() {
        anyhow::bail!(
            "{} point(s) failed (the others are kept); first: {first}",
            failures.len()
        );
    }
    anyhow::ensure!(
        !stop.load(Ordering::Relaxed),
        "interrupted: finished points are kept; rerun the same command to resume"
    );
    Ok(())
}

/// Runs the chains of the unfinished points `todo`, appending each
/// finished point to results.csv; returns how many finished and the
/// failures (one line each); an error only if no thread pool could be
/// made.
fn run_chains(
    out: &Path,
    (points, plan): (&[Point], &Plan),
    todo: &[usize],
    threads: usize,
    stop: &AtomicBool,
    (bar, quiet): (&ProgressBar, bool),
) -> anyhow::Result<(usize, Vec<String>)> {
    // Chains (one point each when fresh) in parallel across cores when
    // there are enough, else inside. One pool for everything: a rayon
    // worker that installs into a second pool spins while it waits, which
    // halves the throughput. A chain runs serially (its world's parallel
    // threshold lifted) when there are enough to fill the cores, else its
    // steps use the whole pool.
    let mut to_run = vec![false; points.len()];
    todo.iter().for_each(|&k| to_run[k] = true);
    let chains: Vec<Vec<usize>> = plan
        .chains()
        .into_iter()
        .filter_map(|c| {
            // Up to the last selected point that is not finished.
            let last = c.iter().rposition(|&k| to_run[k])?;
            Some(c[..=last].to_vec())
        })
        .collect();
    let serial_points = chains.len() >= threads;
    let inner = if serial_points { 1 } else { threads };
    let finished = AtomicUsize::new(0);
    let results_lock = Mutex::new(());
    let failures = Mutex::new(Vec::new());
    let outer = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|k| format!("granrheo-sweep-{k}"))
        .build()?;
    let done = |k: usize, summary: &serde_json::Value, secs: f64| {
        let p = &points[k];
        if let Ok(_guard) = results_lock.lock() {
            append_result(out, k, p, summary).ok();
        }
        let n = finished.fetch_add(1, Ordering::Relaxed) + 1;
        bar.set_position(n as u64);
        super::say(
            bar,
            quiet,
            format!(
                "point {k} {}: G' = {:.4e}  G'' = {:.4e}  ({secs:.1} s)",
                p.key(),
                summary["storage_modulus"].as_f64().unwrap_or(f64::NAN),
                summary["loss_modulus"].as_f64().unwrap_or(f64::NAN),
            ),
        );
    };
    outer.install(|| {
        chains.par_iter().for_each(|chain| {
            if stop.load(Ordering::Relaxed) {
                return;
            }
            if let Err(e) = run_chain(out, chain, (points, plan), inner, stop, &done) {
                failures.lock().map(|mut f| f.push(format!("{e:#}"))).ok();
            }
        });
    });
    Ok((
        finished.load(Ordering::Relaxed),
        failures.into_inner().unwrap_or_default(),
    ))
}

/// `--list`: the plan's points, one tab-separated line each.
fn list_points(points: &[Point]) -> anyhow::Result<()> {
    let context = "writing the list to stdout";
    result_line!("index\tkey\tpressure\tamplitude\tfriction\tfrequency\tgrains\tseed")
        .context(context)?;
    for (k, p) in points.iter().enumerate() {
        result_line!("{k}\t{}", point_fields(p, '\t')).context(context)?;
    }
    Ok(())
}

/// One packing per key of `points`, each prepared once, in parallel (those
/// the folder has are kept).
fn prepare_packings<'a>(
    out: &Path,
    plan: &Plan,
    points: impl Iterator<Item = &'a Point>,
    threads: usize,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    let preparation = plan.run.preparation;
    let mut packings: Vec<&Point> = Vec::new();
    for p in points {
        let key = p.packing_key(preparation);
        if !packings.iter().any(|q| q.packing_key(preparation) == key) {
            packings.push(p);
        }
    }
    super::with_threads(threads, || {
        packings
            .par_iter()
            .try_for_each(|p| ensure_packing(out, p, &plan.run, stop))
    })?
}

/// Creates the folder or checks that it belongs to a compatible plan.
fn prepare_folder(out: &Path, plan: &Plan, text: &str) -> anyhow::Result<()> {
    std::fs::create_dir_all(out.join("points"))
        .with_context(|| format!("creating {}", out.display()))?;
    std::fs::create_dir_all(out.join("packings"))?;
    let fp_path = out.join("fingerprint");
    let fingerprint = plan.fingerprint();
    match std::fs::read_to_string(&fp_path) {
        Ok(old) if old.trim() != fingerprint => anyhow::bail!(
            "invalid --out: {} holds results of other run settings (fingerprint {} here, {} in the plan): \
             use another folder, or the plan's original [run] section",
            out.display(),
            old.trim(),
            fingerprint
        ),
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            output::write_atomic(out, "fingerprint", &format!("{fingerprint}\n"))?
        }
        Err(e) => return Err(e).with_context(|| format!("reading {}", fp_path.display())),
    }
    output::write_atomic(out, "plan.toml", text)?;
    Ok(())
}

fn point_dir(out: &Path, p: &Point) -> PathBuf {
    out.join("points").join(p.key())
}

fn is_finished(out: &Path, p: &Point) -> bool {
    read_summary(&point_dir(out, p)).is_some_and(|s| s["complete"] == true)
}

/// A run folder's `summary.json`, if it is there and parses.
pub(crate) fn read_summary(dir: &Path) -> Option<serde_json::Value> {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).ok()?).ok()
}

fn packing_path(out: &Path, p: &Point, run: &RunSettings) -> PathBuf {
    out.join("packings")
        .join(format!("{}.ckpt", p.packing_key(run.preparation)))
}

/// Prepares the point's packing unless the folder already has it.
fn ensure_packing(
    out: &Path,
    p: &Point,
    run: &RunSettings,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    let path = packing_path(out, p, run);
    // The points of a job array started at once into one folder share
    // packings: one process prepares each, the others wait for it.
    let _lock = loop {
        if Packing::load(&path).is_ok() || stop.load(Ordering::Relaxed) {
            return Ok(());
        }
        match PackingLock::take(&path)? {
            Some(lock) => break lock,
            None => std::thread::sleep(std::time::Duration::from_millis(200)),
        }
    };
    let prep = PrepareParams {
        grains: p.grains,
        seed: p.seed,
        pressure: p.pressure,
        preparation: run.preparation,
        ..PrepareParams::default()
    };
    let mut sim = SimParams::default();
    sim.material.friction_coeff = p.friction;
    sim.numerics.dt = run.dt;
    let prepared = prepare_until(&prep, &sim, stop, &mut |_| {});
    let prepared = match prepared {
        Err(PrepareError::Interrupted) => return Ok(()),
        other => other.with_context(|| format!("preparing {}", p.packing_key(run.preparation)))?,
    };
    prepared.save(&path, &sim)?;
    Ok(())
}

/// `PACKING.lock`, holding the preparing process's id, removed when dropped.
struct PackingLock(PathBuf);

impl PackingLock {
    /// The lock of the packing at `path`, or `None` while another live
    /// process holds it (a lock whose process is gone is removed).
    fn take(path: &Path) -> anyhow::Result<Option<Self>> {
        use std::io::Write;
        let lock = path.with_extension("ckpt.lock");
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&lock)
        {
            Ok(mut f) => {
                write!(f, "{}", std::process::id())
                    .with_context(|| format!("writing {}", lock.display()))?;
                Ok(Some(Self(lock)))
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let holder = std::fs::read_to_string(&lock).unwrap_or_default();
                let gone = holder
                    .trim()
                    .parse::<u32>()
                    .is_ok_and(|pid| !Path::new(&format!("/proc/{pid}")).exists());
                if gone {
                    std::fs::remove_file(&lock).ok();
                }
                Ok(None)
            }
            Err(e) => Err(e).with_context(|| format!("creating {}", lock.display())),
        }
    }
}

impl Drop for PackingLock {
    fn drop(&mut self) {
        std::fs::remove_file(&self.0).ok();
    }
}

/// Where a chain of points starts: the world, its preparation report and
/// where it came from (the packing, or the state the last finished point
/// of the chain left).
struct ChainStart {
    world: World,
    report: PrepareReport,
    source: String,
}

/// The start of `chain` (indices into `points`) at its `first` unfinished
/// point: the packing, with the point's μ and pressure control, or the
/// previous point's final state.
fn chain_start(
    out: &Path,
    chain: &[usize],
    first: usize,
    points: &[Point],
    plan: &Plan,
) -> anyhow::Result<ChainStart> {
    if first > 0 {
        let from = point_dir(out, &points[chain[first - 1]]).join("state.ckpt");
        let packing = Packing::load(&from)?;
        let report = packing.report;
        return Ok(ChainStart {
            world: packing.world,
            report,
            source: format!(
                "state after point {} ({})",
                chain[first - 1],
                from.display()
            ),
        });
    }
    let p = &points[chain[0]];
    let pack = packing_path(out, p, &plan.run);
    let packing = Packing::load(&pack)?;
    let mut report = packing.report;
    // A frictionless packing serves every μ: report the one this point runs.
    report.friction_coeff = p.friction;
    let mut world = packing.world;
    let changes = PackingChanges {
        friction: Some(p.friction),
        pressure: Some(p.pressure),
        ..PackingChanges::default()
    };
    continue_packing(&mut world, &changes)?;
    Ok(ChainStart {
        world,
        report,
        source: format!("packing {}", pack.display()),
    })
}

/// Runs the unfinished points of `chain` in order, each continuing from the
/// world the one before left; `done` gets each finished point's summary and
/// time. Stops, keeping nothing of it, at a point that Ctrl-C interrupts.
fn run_chain(
    out: &Path,
    chain: &[usize],
    (points, plan): (&[Point], &Plan),
    threads: usize,
    stop: &AtomicBool,
    done: &(dyn Fn(usize, &serde_json::Value, f64) + Sync),
) -> anyhow::Result<()> {
    let Some(first) = chain.iter().position(|&k| !is_finished(out, &points[k])) else {
        return Ok(());
    };
    let ChainStart {
        mut world,
        report,
        mut source,
    } = chain_start(out, chain, first, points, plan)?;
    if threads == 1 {
        world.parallel_min_pairs = usize::MAX;
    }
    // A chain of more than one point keeps each point's final state, where
    // the next continues after an interruption.
    let keep_state = chain.len() > 1;
    for &k in &chain[first..] {
        if stop.load(Ordering::Relaxed) {
            return Ok(());
        }
        let p = &points[k];
        let t0 = Instant::now();
        let run = PointRun {
            index: k,
            point: p,
            source: &source,
            report: &report,
            threads,
            keep_state,
        };
        let Some(summary) = run_point(out, &run, plan, &mut world, stop)
            .with_context(|| format!("point {k} {}", p.key()))?
        else {
            return Ok(());
        };
        done(k, &summary, t0.elapsed().as_secs_f64());
        source = format!("state after point {k}");
    }
    Ok(())
}

/// One point of a chain, as [`run_point`] runs it.
struct PointRun<'a> {
    index: usize,
    point: &'a Point,
    /// Where the world came from, for the summary.
    source: &'a str,
    report: &'a PrepareReport,
    threads: usize,
    /// Save the final state as `state.ckpt` in the point's folder.
    keep_state: bool,
}

/// Measures one point on `world` and writes its folder whole; `None` when
/// interrupted (nothing is kept of it).
fn run_point(
    out: &Path,
    run: &PointRun,
    plan: &Plan,
    world: &mut World,
    stop: &AtomicBool,
) -> anyhow::Result<Option<serde_json::Value>> {
    let p = run.point;
    let params = plan.measurement(p);
    let t0 = Instant::now();
    let report = match measure(world, &params, stop, &mut |_| {}) {
        Ok(r) => r,
        Err(MeasureError::Param(e)) => return Err(e.into()),
        Err(MeasureError::Sim { error, .. }) => return Err(error.into()),
    };
    if !report.complete {
        return Ok(None);
    }
    let info = output::RunInfo {
        scene: format!("sweep point {}", run.index),
        source: run.source.to_owned(),
        threads: run.threads,
        wall_seconds: t0.elapsed().as_secs_f64(),
        grains: world.n_grains(),
        failure: None,
    };
    let final_dir = point_dir(out, p);
    let tmp = out
        .join("points")
        .join(format!(".{}.{}.partial", p.key(), std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp)?;
    }
    output::write_all(&tmp, world, &report, Some(run.report), &info)?;
    std::fs::write(
        tmp.join("point.json"),
        serde_json::to_string_pretty(
            &serde_json::json!({ "index": run.index, "key": p.key(), "point": p }),
        )?,
    )?;
    if run.keep_state {
        Packing::save(&tmp.join("state.ckpt"), world, run.report)?;
    }
    if final_dir.exists() {
        std::fs::remove_dir_all(&final_dir)?;
    }
    std::fs::rename(&tmp, &final_dir)
        .with_context(|| format!("finishing {}", final_dir.display()))?;
    read_summary(&final_dir)
        .map(Some)
        .context("reading back the point's summary")
}

/// key, P̂, γ0, μ, f, N, seed of a point, separated by `sep`.
fn point_fields(p: &Point, sep: char) -> String {
    [
        p.key(),
        format!("{:e}", p.pressure),
        format!("{:e}", p.amplitude),
        p.friction.to_string(),
        format!("{:e}", p.frequency),
        p.grains.to_string(),
        p.seed.to_string(),
    ]
    .join(&sep.to_string())
}

fn header() -> String {
    let mut h =
        String::from("index,key,pressure,amplitude,friction,frequency,grains,seed,preparation");
    h.push_str(&result_header());
    h
}

/// `,column` for each of [`RESULT_COLUMNS`], and the line's end.
pub(crate) fn result_header() -> String {
    let mut h: String = RESULT_COLUMNS.iter().map(|c| format!(",{c}")).collect();
    h.push('\n');
    h
}

/// `,value` of each of [`RESULT_COLUMNS`] in `summary` (empty when absent),
/// and the line's end.
pub(crate) fn result_fields(summary: &serde_json::Value) -> String {
    let mut r = String::new();
    for c in RESULT_COLUMNS {
        r.push(',');
        if let Some(v) = summary[c].as_f64() {
            r.push_str(&v.to_string());
        }
    }
    r.push('\n');
    r
}

fn row(index: usize, p: &Point, summary: &serde_json::Value) -> String {
    let mut r = format!("{index},{}", point_fields(p, ','));
    r.push(',');
    r.push_str(summary["params"]["preparation"].as_str().unwrap_or(""));
    r.push_str(&result_fields(summary));
    r
}

fn append_result(
    out: &Path,
    index: usize,
    p: &Point,
    summary: &serde_json::Value,
) -> anyhow::Result<()> {
    use std::io::Write;
    let _lock = ResultsLock::take(out)?;
    let path = out.join("results.csv");
    let existing = std::fs::read_to_string(&path).unwrap_or_default();
    // Another process's rewrite may already hold this point's row.
    if existing
        .lines()
        .any(|l| l.split(',').nth(1) == Some(p.key().as_str()))
    {
        return Ok(());
    }
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)?;
    if existing.is_empty() {
        f.write_all(header().as_bytes())?;
    }
    f.write_all(row(index, p, summary).as_bytes())?;
    f.sync_data()?;
    Ok(())
}

/// An exclusive lock on the folder's `results.csv` across processes: the
/// points of a job array share one table, and a rewrite that read the point
/// folders before another process finished its point must not replace the
/// table after that process appended its row (nor take an append into the
/// file it replaces). The lock is on the `points` directory, which is never
/// replaced, so no lock file is left in the folder. Released when dropped.
struct ResultsLock(std::fs::File);

impl ResultsLock {
    fn take(out: &Path) -> anyhow::Result<Self> {
        let points = out.join("points");
        let dir = std::fs::File::open(&points)
            .with_context(|| format!("opening {}", points.display()))?;
        dir.lock()
            .with_context(|| format!("locking {}", points.display()))?;
        Ok(Self(dir))
    }
}

impl Drop for ResultsLock {
    fn drop(&mut self) {
        self.0.unlock().ok();
    }
}

/// Every finished point of `out`, with the index it was run with (in the
/// folder's order).
fn finished_points(out: &Path) -> anyhow::Result<Vec<(usize, Point, serde_json::Value)>> {
    let mut rows = Vec::new();
    let Ok(entries) = std::fs::read_dir(out.join("points")) else {
        return Ok(rows);
    };
    for e in entries.flatten() {
        let dir = e.path();
        if e.file_name().to_string_lossy().starts_with('.') {
            continue;
        }
        let (Some(summary), Ok(meta)) = (
            read_summary(&dir),
            std::fs::read_to_string(dir.join("point.json")),
        ) else {
            continue;
        };
        let meta: serde_json::Value = serde_json::from_str(&meta)?;
        let (Some(index), Ok(point)) = (
            meta["index"].as_u64(),
            serde_json::from_value::<Point>(meta["point"].clone()),
        ) else {
            continue;
        };
        if summary["complete"] == true {
            rows.push((index as usize, point, summary));
        }
    }
    Ok(rows)
}

/// Rewrites `results.csv` from the finished point folders (the source of
/// truth): no duplicate and no lost row whatever happened before. With the
/// plan's points, a point is numbered as the plan numbers it now (a grown
/// plan renumbers the points after the new ones); a point the plan no
/// longer holds keeps the index it was run with.
fn rewrite_results(out: &Path, plan: Option<&[Point]>) -> anyhow::Result<()> {
    let current: std::collections::HashMap<String, usize> = plan
        .unwrap_or_default()
        .iter()
        .enumerate()
        .map(|(k, p)| (p.key(), k))
        .collect();
    let _lock = ResultsLock::take(out)?;
    let mut rows = finished_points(out)?;
    for r in &mut rows {
        if let Some(&k) = current.get(&r.1.key()) {
            r.0 = k;
        }
    }
    rows.sort_by_key(|r| (r.0, r.1.key()));
    let mut text = header();
    for (index, p, summary) in rows {
        text.push_str(&row(index, &p, &summary));
    }
    output::write_atomic(out, "results.csv", &text)
}

/// `sweep merge`: copies the finished points of `sources` into `out`.
fn merge(out: &Path, sources: &[PathBuf]) -> anyhow::Result<()> {
    let mut fingerprint: Option<String> = None;
    for s in sources {
        let fp = std::fs::read_to_string(s.join("fingerprint"))
            .with_context(|| format!("{} is not a sweep folder (no fingerprint)", s.display()))?;
        let fp = fp.trim().to_owned();
        if let Some(f) = &fingerprint {
            anyhow::ensure!(
                *f == fp,
                "cannot merge {}: other run settings (fingerprint {fp}, expected {f})",
                s.display()
            );
        }
        fingerprint = Some(fp);
    }
    let fp = fingerprint.context("invalid sources: give at least one sweep folder")?;
    let writing = || format!("writing {}", out.display());
    std::fs::create_dir_all(out.join("points")).with_context(writing)?;
    match std::fs::read_to_string(out.join("fingerprint")) {
        Ok(old) => anyhow::ensure!(
            old.trim() == fp,
            "cannot merge into {}: other run settings",
            out.display()
        ),
        Err(_) => {
            std::fs::write(out.join("fingerprint"), format!("{fp}\n")).with_context(writing)?
        }
    }
    let mut copied = 0;
    for s in sources {
        for (_, p, _) in finished_points(s)? {
            let dest = point_dir(out, &p);
            if dest.exists() {
                continue;
            }
            let tmp = out
                .join("points")
                .join(format!(".{}.merge.partial", p.key()));
            copy_dir(&point_dir(s, &p), &tmp)?;
            std::fs::rename(&tmp, &dest)?;
            copied += 1;
        }
        if let Ok(text) = std::fs::read_to_string(s.join("plan.toml"))
            && !out.join("plan.toml").exists()
        {
            std::fs::write(out.join("plan.toml"), text)?;
        }
    }
    // Numbered as the merged folder's plan numbers them, if it has one.
    let plan = std::fs::read_to_string(out.join("plan.toml"))
        .ok()
        .and_then(|t| Plan::parse(&t).ok())
        .map(|p| p.points());
    rewrite_results(out, plan.as_deref())?;
    outln!("merged {copied} point(s) into {}", out.display());
    Ok(())
}

fn copy_dir(from: &Path, to: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(to)?;
    for e in std::fs::read_dir(from)? {
        let e = e?;
        std::fs::copy(e.path(), to.join(e.file_name()))?;
    }
    Ok(())
}
