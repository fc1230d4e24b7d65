//! Cached campaigns of measurements, the machinery of `bench accuracy` and
//! `validate`: many runs (a state point, numerical settings and a packing
//! seed), each on one thread and as many at once as there are jobs. Every
//! finished run is kept as JSON in `DIR/runs/` and every packing as a
//! checkpoint in `DIR/packings/`, so an interrupted campaign resumes where
//! it stopped and a rerun only computes what is missing.
//!
//! A run integrates all its cycles with no warm-up of its own and keeps each
//! cycle's moduli: the observations never change the dynamics, so the first
//! w + m cycles of a run are exactly a run of w warm-up and m measured cycles,
//! and every cycle count is read off one trajectory.
//!
//! A run may be a step of an amplitude sweep: it starts from the state that
//! the steps before it (`RunKey::preceding`) left on the packing, as
//! `run --amplitudes` does. One integration of the longest chain of a sweep
//! caches every step of it.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use crate::protocol::moduli::CycleModuli;
use crate::protocol::prepare::{Packing, Preparation, PrepareParams, prepare_until};
use crate::protocol::rheometer::{MeasureError, RheometerEvent, RheometerParams, measure};
use crate::protocol::shear::{PackingChanges, continue_packing};
use crate::sim::params::SimParams;
use crate::sim::world::World;

/// The numerical settings of one run (the physics, P̂, μ, γ0, is the state
/// point's).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct Numerics {
    /// N.
    pub grains: usize,
    /// f.
    pub frequency: f64,
    /// Δt.
    pub dt: f64,
    /// Neighbour-list skin.
    pub skin: f64,
}

impl Numerics {
    /// The cost of `cycles` cycles.
    pub fn grain_steps(&self, cycles: u32) -> f64 {
        self.grains as f64 * f64::from(cycles) / (self.frequency * self.dt)
    }
}

/// One integration: a state point, numerics and a seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct RunKey {
    /// P̂.
    pub pressure: f64,
    /// μ of the shear.
    pub friction: f64,
    /// How the packing was made.
    pub preparation: Preparation,
    /// γ0.
    pub strain_amplitude: f64,
    /// N, f, Δt, skin.
    pub numerics: Numerics,
    /// Seed of the packing.
    pub seed: u64,
    /// Cycles integrated.
    pub cycles: u32,
    /// Samples per cycle.
    pub samples_per_cycle: u32,
    /// The steps of an amplitude sweep run on the packing before this one,
    /// in order (empty: a fresh packing).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub preceding: Vec<SweepStep>,
}

/// A step of an amplitude sweep run before a run: its γ0 and cycles.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct SweepStep {
    /// γ0.
    pub strain_amplitude: f64,
    /// Cycles integrated.
    pub cycles: u32,
}

impl RunKey {
    /// The cache file of the run.
    pub fn file_name(&self) -> String {
        let n = &self.numerics;
        let after: String = self
            .preceding
            .iter()
            .map(|s| format!("_after{}x{}", s.strain_amplitude, s.cycles))
            .collect();
        format!(
            "P{}_mu{}_{}_g{}_N{}_f{}_dt{}_skin{}_c{}_M{}_s{}{after}.json",
            self.pressure,
            self.friction,
            self.preparation,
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

    /// Its cost, with the sweep steps before it.
    pub fn grain_steps(&self) -> f64 {
        let before: u32 = self.preceding.iter().map(|s| s.cycles).sum();
        self.numerics.grain_steps(self.cycles + before)
    }

    /// The sweep steps before this run, then this run as a step: the chain
    /// one integration runs.
    fn chain(&self) -> Vec<SweepStep> {
        let mut chain = self.preceding.clone();
        chain.push(SweepStep {
            strain_amplitude: self.strain_amplitude,
            cycles: self.cycles,
        });
        chain
    }

    /// The run of step `k` of this run's chain (k = the number of steps
    /// before it).
    fn step(&self, k: usize) -> RunKey {
        let chain = self.chain();
        RunKey {
            strain_amplitude: chain[k].strain_amplitude,
            cycles: chain[k].cycles,
            preceding: chain[..k].to_vec(),
            ..self.clone()
        }
    }

    /// Whether this run is an earlier step of `other`'s chain (so that
    /// integrating `other` computes it).
    fn is_earlier_step_of(&self, other: &RunKey) -> bool {
        let k = self.preceding.len();
        other.preceding.len() > k && other.step(k) == *self
    }

    /// The packing it shears: one per (P̂, N, seed), and per μ when the
    /// preparation depends on it.
    fn packing_name(&self) -> String {
        let mu = if self.preparation.depends_on_friction() {
            format!("_mu{}", self.friction)
        } else {
            String::new()
        };
        format!(
            "P{}{mu}_{}_N{}_s{}.ckpt",
            self.pressure, self.preparation, self.numerics.grains, self.seed
        )
    }
}

/// What a run left: every cycle's moduli and seconds, or why it failed.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct RunResult {
    /// The run.
    pub key: RunKey,
    /// Moduli of cycles 0, 1, … (all of them; none is "warm-up" here).
    pub moduli: Vec<CycleModuli>,
    /// Wall-clock seconds of each cycle (one thread).
    pub seconds: Vec<f64>,
    /// Mean fraction of sliding contacts of each cycle.
    #[serde(default)]
    pub sliding_fraction: Vec<f64>,
    /// Mean contacts per grain of each cycle.
    #[serde(default)]
    pub coordination: Vec<f64>,
    /// Steps integrated.
    pub steps: u64,
    /// Empty when the run completed, else the error.
    pub failure: String,
}

impl RunResult {
    fn failed(key: &RunKey, failure: String) -> Self {
        Self {
            key: key.clone(),
            moduli: Vec::new(),
            seconds: Vec::new(),
            sliding_fraction: Vec::new(),
            coordination: Vec::new(),
            steps: 0,
            failure,
        }
    }

    /// The four moduli (G′, G″, G′₁, G″₁) averaged over cycles
    /// `warmup..warmup + cycles`, if the run got that far.
    pub fn moduli(&self, warmup: u32, cycles: u32) -> Option<[f64; 4]> {
        let (w, m) = (warmup as usize, cycles as usize);
        if !self.failure.is_empty() || self.moduli.len() < w + m || m == 0 {
            return None;
        }
        let c = &self.moduli[w..w + m];
        let avg = |f: fn(&CycleModuli) -> f64| c.iter().map(f).sum::<f64>() / m as f64;
        Some([
            avg(|c| c.storage),
            avg(|c| c.loss),
            avg(|c| c.storage_fourier),
            avg(|c| c.loss_fourier),
        ])
    }

    /// Mean sliding fraction and coordination over cycles
    /// `warmup..warmup + cycles`, when the run recorded them.
    pub fn contacts(&self, warmup: u32, cycles: u32) -> Option<(f64, f64)> {
        let range = warmup as usize..(warmup + cycles) as usize;
        let mean = |v: &[f64]| -> Option<f64> {
            let v = v.get(range.clone())?;
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        Some((mean(&self.sliding_fraction)?, mean(&self.coordination)?))
    }
}

/// Mean and sample standard deviation (0 for one value).
pub(crate) fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (mean, var.sqrt())
}

/// What a campaign computed or found cached.
pub(crate) struct Outcome {
    /// One result per key that has one (cached or computed now).
    pub results: Vec<RunResult>,
    /// Keys without a result (interrupted).
    pub missing: usize,
    /// The first error that stopped it, if any.
    pub error: Option<anyhow::Error>,
}

/// A campaign's folder and how it runs.
pub(crate) struct Campaign<'a> {
    /// `runs/` and `packings/` live here.
    pub dir: &'a Path,
    /// Runs at once (0 = one per core).
    pub jobs: usize,
    /// No progress bar or per-run lines.
    pub quiet: bool,
}

impl Campaign<'_> {
    fn runs_dir(&self) -> PathBuf {
        self.dir.join("runs")
    }

    fn packing_path(&self, key: &RunKey) -> PathBuf {
        self.dir.join("packings").join(key.packing_name())
    }

    /// The cached result of `key`, if any: its own file, or the first
    /// cycles of a longer run of the same key (the same trajectory).
    pub fn cached(&self, key: &RunKey) -> Option<RunResult> {
        let read = |path: &Path| -> Option<RunResult> {
            serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
        };
        if let Some(r) = read(&self.runs_dir().join(key.file_name())).filter(|r| r.key == *key) {
            return Some(r);
        }
        let longer = |r: &RunResult| {
            r.failure.is_empty()
                && r.key.cycles > key.cycles
                && RunKey {
                    cycles: key.cycles,
                    ..r.key.clone()
                } == *key
        };
        let mut best: Option<RunResult> = None;
        for e in std::fs::read_dir(self.runs_dir()).ok()?.flatten() {
            let name = e.file_name();
            let name = name.to_string_lossy();
            // Only files of this key's family: the name up to its cycles.
            let family = key.file_name();
            let stem = family.split("_c").next().unwrap_or(&family);
            if !name.starts_with(stem) || !name.ends_with(".json") {
                continue;
            }
            if let Some(r) = read(&e.path()).filter(longer)
                && best.as_ref().is_none_or(|b| r.key.cycles < b.key.cycles)
            {
                best = Some(r);
            }
        }
        best.map(|mut r| {
            let n = key.cycles as usize;
            r.moduli.truncate(n);
            r.seconds.truncate(n);
            r.sliding_fraction.truncate(n);
            r.coordination.truncate(n);
            r.steps = r.steps * u64::from(key.cycles) / u64::from(r.key.cycles);
            r.key = key.clone();
            r
        })
    }

    /// The keys not cached yet, most expensive first (so that the workers
    /// finish together). A sweep step that a longer chain in the list
    /// computes is left to that chain.
    pub fn todo(&self, keys: &[RunKey]) -> Vec<RunKey> {
        let missing: Vec<RunKey> = keys
            .iter()
            .filter(|k| self.cached(k).is_none())
            .cloned()
            .collect();
        let mut todo: Vec<RunKey> = missing
            .iter()
            .filter(|k| !missing.iter().any(|o| k.is_earlier_step_of(o)))
            .cloned()
            .collect();
        todo.sort_by(|x, y| y.grain_steps().total_cmp(&x.grain_steps()));
        todo
    }

    /// "N runs needed, C cached, M to compute (W grain-steps)" for `todo`
    /// (from [`Self::todo`]), naming the integrations when sweep chains
    /// compute several runs each.
    pub fn plan_line(needed: usize, cached: usize, todo: &[RunKey]) -> String {
        // An empty f64 sum is −0.0, which would print as "-0.00e0".
        let work = 0.0 + todo.iter().map(RunKey::grain_steps).sum::<f64>();
        let missing = needed - cached;
        let chains = if missing == todo.len() {
            String::new()
        } else {
            format!(" in {} integrations", todo.len())
        };
        format!(
            "{needed} runs needed, {cached} cached, {missing} to compute{chains} ({work:.2e} grain-steps)"
        )
    }

    /// Computes every key not cached (each once), and returns all results.
    pub fn run(&self, keys: &[RunKey], stop: &AtomicBool) -> anyhow::Result<Outcome> {
        let runs_dir = self.runs_dir();
        std::fs::create_dir_all(&runs_dir)
            .with_context(|| format!("creating {}", runs_dir.display()))?;
        std::fs::create_dir_all(self.dir.join("packings"))?;
        let mut unique: Vec<RunKey> = Vec::new();
        for k in keys {
            if !unique.contains(k) {
                unique.push(k.clone());
            }
        }
        let mut results: Vec<RunResult> = unique.iter().filter_map(|k| self.cached(k)).collect();
        let todo = self.todo(&unique);
        let work = 0.0 + todo.iter().map(RunKey::grain_steps).sum::<f64>();
        errln!("{}", Self::plan_line(unique.len(), results.len(), &todo));
        let jobs = super::resolve_threads(self.jobs).clamp(1, todo.len().max(1));
        let bar = if self.quiet {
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
        let first_error: Mutex<Option<anyhow::Error>> = Mutex::new(None);
        let fail = |e: anyhow::Error| {
            stop.store(true, Ordering::Relaxed);
            first_error
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .get_or_insert(e);
        };
        // Every packing first, in parallel: a run never waits for another's.
        let mut packings: Vec<&RunKey> = Vec::new();
        for k in &todo {
            if !packings
                .iter()
                .any(|p| p.packing_name() == k.packing_name())
            {
                packings.push(k);
            }
        }
        bar.set_message(format!("preparing {} packing(s)", packings.len()));
        let refused: Mutex<Vec<(String, String)>> = Mutex::new(Vec::new());
        each_on_jobs(jobs, &packings, stop, |k| {
            if let Err(e) = self.ensure_packing(k, stop) {
                if stop.load(Ordering::Relaxed) {
                    return;
                }
                // A setting the preparation refuses is a result, not the end
                // of the campaign (not cached: the cause may be the disk).
                refused
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push((k.packing_name(), format!("refused: {e:#}")));
            }
        });
        let refused = refused.into_inner().unwrap_or_else(|e| e.into_inner());
        bar.set_message("");
        let computed = Mutex::new(Vec::new());
        each_on_jobs(jobs, &todo, stop, |key| {
            if let Some((_, why)) = refused.iter().find(|(p, _)| *p == key.packing_name()) {
                let steps =
                    (0..=key.preceding.len()).map(|k| RunResult::failed(&key.step(k), why.clone()));
                computed
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .extend(steps);
                return;
            }
            match self.compute(key, stop, &bar) {
                Ok(steps) => {
                    if !self.quiet {
                        for r in &steps {
                            bar.println(format!(
                                "done {} in {:.0} s{}",
                                r.key.file_name(),
                                r.seconds.iter().sum::<f64>(),
                                if r.failure.is_empty() {
                                    String::new()
                                } else {
                                    format!(" ({})", r.failure)
                                }
                            ));
                        }
                    }
                    computed
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .extend(steps);
                }
                Err(e) => fail(e),
            }
        });
        bar.finish_and_clear();
        // A chain recomputes its earlier steps even where they were cached.
        for r in computed.into_inner().unwrap_or_else(|e| e.into_inner()) {
            if !results.iter().any(|c| c.key == r.key) {
                results.push(r);
            }
        }
        let missing = unique
            .iter()
            .filter(|k| !results.iter().any(|r| r.key == **k))
            .count();
        Ok(Outcome {
            missing,
            results,
            error: first_error.into_inner().unwrap_or_else(|e| e.into_inner()),
        })
    }

    /// Prepares the key's packing unless it is on disk.
    fn ensure_packing(&self, key: &RunKey, stop: &AtomicBool) -> anyhow::Result<()> {
        let path = self.packing_path(key);
        if path.exists() {
            let c = Packing::load(&path)?;
            anyhow::ensure!(
                c.world.n_grains() == key.numerics.grains
                    && c.report.params.preparation == key.preparation
                    && c.report.params.seed == key.seed,
                "{} is not the {} packing of {} grains, seed {} (delete it to prepare it again)",
                path.display(),
                key.preparation,
                key.numerics.grains,
                key.seed
            );
            return Ok(());
        }
        let prep = PrepareParams {
            grains: key.numerics.grains,
            seed: key.seed,
            pressure: key.pressure,
            preparation: key.preparation,
            ..PrepareParams::default()
        };
        let mut sim = SimParams::default();
        sim.material.friction_coeff = key.friction;
        let prepared = super::with_threads(1, || prepare_until(&prep, &sim, stop, &mut |_| {}))??;
        prepared
            .save(&path, &sim)
            .with_context(|| format!("writing {}", path.display()))
    }

    /// Integrates one run, after the sweep steps before it, and caches each
    /// step: the steps finished (none when interrupted in the first).
    fn compute(
        &self,
        key: &RunKey,
        stop: &AtomicBool,
        bar: &ProgressBar,
    ) -> anyhow::Result<Vec<RunResult>> {
        let mut world = Packing::load(&self.packing_path(key))?.world;
        super::with_threads(1, || self.integrate_chain(&mut world, key, stop, bar))?
    }

    /// [`Self::compute`] on the current (one-thread) pool.
    fn integrate_chain(
        &self,
        world: &mut World,
        key: &RunKey,
        stop: &AtomicBool,
        bar: &ProgressBar,
    ) -> anyhow::Result<Vec<RunResult>> {
        let chain = 0..=key.preceding.len();
        if let Err(why) = start(world, key) {
            // Refused before it started: reported, not cached.
            return Ok(chain
                .map(|k| RunResult::failed(&key.step(k), why.clone()))
                .collect());
        }
        let mut steps = Vec::new();
        for k in chain {
            let Some(r) = integrate(world, &key.step(k), stop, &|d| bar.inc(d))? else {
                return Ok(steps);
            };
            if r.moduli.is_empty() && r.steps == 0 {
                // Refused before it started: reported, not cached.
                steps.push(r);
                return Ok(steps);
            }
            let failure = r.failure.clone();
            steps.push(self.cache(&r)?);
            if !failure.is_empty() {
                // The later steps have no state to start from.
                for later in k + 1..=key.preceding.len() {
                    let why = format!("failed: an earlier sweep step {failure}");
                    steps.push(self.cache(&RunResult::failed(&key.step(later), why))?);
                }
                break;
            }
        }
        Ok(steps)
    }

    /// Writes a result to its cache file and returns what a rerun reads
    /// back, so that the first report and a cached one agree to the last
    /// digit.
    fn cache(&self, r: &RunResult) -> anyhow::Result<RunResult> {
        let path = self.runs_dir().join(r.key.file_name());
        let tmp = path.with_extension(format!("json.{}.tmp", std::process::id()));
        let text = serde_json::to_string_pretty(r)?;
        std::fs::write(&tmp, &text).with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))?;
        Ok(serde_json::from_str(&text)?)
    }
}

/// Calls `f` on every item, `jobs` at a time, until `stop` is set.
fn each_on_jobs<T: Sync>(jobs: usize, items: &[T], stop: &AtomicBool, f: impl Fn(&T) + Sync) {
    let next = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(items.len()) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= items.len() || stop.load(Ordering::Relaxed) {
                        break;
                    }
                    f(&items[i]);
                }
            });
        }
    });
}

/// Sets the run's μ and numerics on its packing ([`continue_packing`]: the
/// bits of `run --packing` and `sweep` on that packing), or says why they
/// are refused.
fn start(world: &mut World, key: &RunKey) -> Result<(), String> {
    let changes = PackingChanges {
        friction: Some(key.friction),
        dt: Some(key.numerics.dt),
        skin: Some(key.numerics.skin),
        pressure: None,
    };
    continue_packing(world, &changes).map_err(|e| format!("refused: {e}"))
}

/// Integrates one run (one sweep step) on the world as it is, on the
/// current (one-thread) pool.
fn integrate(
    world: &mut World,
    key: &RunKey,
    stop: &AtomicBool,
    progress: &dyn Fn(u64),
) -> anyhow::Result<Option<RunResult>> {
    let params = RheometerParams {
        strain_amplitude: key.strain_amplitude,
        frequency: key.numerics.frequency,
        warmup_cycles: 0,
        cycles: key.cycles,
        samples_per_cycle: key.samples_per_cycle,
        fabric_phases: Vec::new(),
        energy_budget: false,
        // `bench accuracy` runs Δt past the contact network's guard on
        // purpose, to show what the guard prevents.
        unguarded_dt: true,
        ..RheometerParams::default()
    };
    let mut result = RunResult::failed(key, String::new());
    let grains = world.n_grains() as u64;
    let mut last = Instant::now();
    let mut done = 0u64;
    let outcome = measure(world, &params, stop, &mut |e| match e {
        RheometerEvent::Cycle(c) => {
            result.moduli.push(c.moduli);
            result.sliding_fraction.push(c.sliding_fraction);
            result.coordination.push(c.coordination);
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
        Err(MeasureError::Param(e)) => Ok(Some(RunResult::failed(key, format!("refused: {e}")))),
        Err(MeasureError::Sim { report, error }) => {
            result.steps = report.steps;
            result.failure = format!("failed: {error}");
            Ok(Some(result))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run at the packing's own numerics starts from the packing as it is
    /// (the neighbour list and its schedule included), as `run --packing`
    /// does; only another skin rebuilds the list.
    #[test]
    fn a_run_starts_from_its_packing_unchanged_unless_its_skin_differs() {
        let prep = PrepareParams {
            grains: 40,
            seed: 3,
            pressure: 1e-3,
            ..PrepareParams::default()
        };
        let stop = AtomicBool::new(false);
        let packing = prepare_until(&prep, &SimParams::default(), &stop, &mut |_| {})
            .unwrap()
            .world;
        let mut k = key(1e-3, &[]);
        k.numerics.grains = 40;
        k.numerics.skin = packing.params.numerics.skin;
        k.numerics.dt = packing.params.numerics.dt;
        let mut world = packing.clone();
        start(&mut world, &k).unwrap();
        assert_eq!(world.neighbors.rebuilds, packing.neighbors.rebuilds);
        let mut as_run = packing.clone();
        as_run.set_friction_coeff(k.friction).unwrap();
        for _ in 0..200 {
            world.step().unwrap();
            as_run.step().unwrap();
        }
        let bits = |w: &World| -> Vec<u64> {
            w.grains
                .pos
                .iter()
                .flat_map(|p| [p.x.to_bits(), p.y.to_bits()])
                .collect()
        };
        assert_eq!(bits(&world), bits(&as_run));
        // Another skin needs another list.
        let mut wider = packing.clone();
        k.numerics.skin *= 2.0;
        start(&mut wider, &k).unwrap();
        assert_eq!(wider.neighbors.rebuilds, packing.neighbors.rebuilds + 1);
    }

    fn key(amplitude: f64, preceding: &[f64]) -> RunKey {
        RunKey {
            pressure: 1e-3,
            friction: 1.0,
            preparation: Preparation::Frictionless,
            strain_amplitude: amplitude,
            numerics: Numerics {
                grains: 4000,
                frequency: 1e-4,
                dt: 0.05,
                skin: 0.3,
            },
            seed: 1,
            cycles: 7,
            samples_per_cycle: 200,
            preceding: preceding
                .iter()
                .map(|&g| SweepStep {
                    strain_amplitude: g,
                    cycles: 7,
                })
                .collect(),
        }
    }

    #[test]
    fn a_fresh_runs_file_and_json_are_those_of_caches_written_before_sweeps() {
        let k = key(1e-4, &[]);
        assert_eq!(
            k.file_name(),
            "P0.001_mu1_frictionless_g0.0001_N4000_f0.0001_dt0.05_skin0.3_c7_M200_s1.json"
        );
        let json = serde_json::to_string(&k).unwrap();
        assert!(!json.contains("preceding"), "{json}");
        assert_eq!(serde_json::from_str::<RunKey>(&json).unwrap(), k);
    }

    #[test]
    fn a_sweep_step_names_its_chain_and_is_left_to_the_longest_chain() {
        let last = key(1e-2, &[1e-4, 1e-3]);
        assert!(
            last.file_name()
                .ends_with("_s1_after0.0001x7_after0.001x7.json")
        );
        let three_steps = 3.0 * key(1e-4, &[]).grain_steps();
        assert!((last.grain_steps() / three_steps - 1.0).abs() < 1e-12);
        let (first, second) = (key(1e-4, &[]), key(1e-3, &[1e-4]));
        assert_eq!(last.step(0), first);
        assert_eq!(last.step(1), second);
        assert_eq!(last.step(2), last);
        assert!(first.is_earlier_step_of(&last) && second.is_earlier_step_of(&last));
        assert!(!last.is_earlier_step_of(&last) && !last.is_earlier_step_of(&second));
        // Another chain, or a step of other cycles, is not computed by it.
        assert!(!key(1e-3, &[2e-4]).is_earlier_step_of(&last));
        let longer = RunKey {
            cycles: 8,
            ..second.clone()
        };
        assert!(!longer.is_earlier_step_of(&last));
        let dir = tempfile::tempdir().unwrap();
        let campaign = Campaign {
            dir: dir.path(),
            jobs: 1,
            quiet: true,
        };
        let todo = campaign.todo(&[first.clone(), last.clone(), second, key(1e-3, &[])]);
        assert_eq!(todo, vec![last, key(1e-3, &[])]);
    }

    #[test]
    fn mean_and_sample_spread() {
        let (m, sd) = mean_sd(&[1.0, 2.0, 3.0]);
        assert_eq!(m, 2.0);
        assert!((sd - 1.0).abs() < 1e-15);
        assert_eq!(mean_sd(&[4.0]), (4.0, 0.0));
    }
}
