//! `granrheo bench accuracy`: run time against the error of G′ and G″.
//!
//! A reference at the paper's settings (N = 4000, f = 1e-4, Δt = 0.05,
//! 10 + 10 cycles, several seeds) for a few state points against cheaper
//! settings, one change at a time and in combination. Each *run* integrates
//! warm-up + measured cycles of the reference's total and keeps every
//! cycle's moduli and wall-clock time; settings with fewer cycles are read
//! off the same trajectory (the observations never change the dynamics, so
//! the first w + m cycles of a run are exactly a run of w + m cycles; a test
//! holds that). Runs and packings are cached in DIR (`super::campaign`), so
//! a rerun only computes what is missing.

use std::path::PathBuf;

use clap::Args;

use super::campaign::{Campaign, Numerics, Outcome, RunKey, RunResult, SweepStep, mean_sd};
use crate::sim::params::SimParams;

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
    /// Friction while the packings are made.
    #[arg(long, value_enum, default_value_t = super::prepare::PreparationArg::Frictionless)]
    pub preparation: super::prepare::PreparationArg,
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
    #[arg(long, alias = "reference-warmup", default_value_t = 10)]
    pub reference_warmup_cycles: u32,
    /// Reference measured cycles.
    #[arg(long, default_value_t = 10)]
    pub reference_cycles: u32,
    /// Samples per cycle M.
    #[arg(long, default_value_t = 200)]
    pub samples_per_cycle: u32,
    /// Amplitude-sweep rows: on each reference packing one sweep up through
    /// the points (ascending γ0, the reference's N, f, Δt), W warm-up and C
    /// measured cycles per step, as `run --amplitudes`; one row per W+C
    /// given.
    #[arg(long, value_delimiter = ',', default_value = "2+5", value_parser = parse_cycles)]
    pub sweep_cycles: Vec<(u32, u32)>,
    /// Only the reference and the amplitude-sweep rows (for a pressure
    /// where the other settings are not wanted).
    #[arg(long)]
    pub only_sweeps: bool,
    /// Worker threads: runs at once, each on one thread (0 = one per core).
    #[arg(long, alias = "jobs", default_value_t = 0)]
    pub threads: usize,
    /// Only print the runs that would be computed.
    #[arg(long)]
    pub dry_run: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// "W+C" as (warm-up, measured) cycles, each measured count at least 1.
fn parse_cycles(text: &str) -> Result<(u32, u32), String> {
    let bad = || format!("{text:?} is not W+C (warm-up and measured cycles, e.g. 2+5)");
    let (w, c) = text.split_once('+').ok_or_else(bad)?;
    let (w, c): (u32, u32) = (
        w.trim().parse().map_err(|_| bad())?,
        c.trim().parse().map_err(|_| bad())?,
    );
    if c == 0 || w.checked_add(c).is_none_or(|total| total > 1000) {
        return Err(format!("{text:?}: needs C >= 1 and W + C <= 1000"));
    }
    Ok((w, c))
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
    /// A step of an amplitude sweep up through the points, not a fresh
    /// packing.
    swept: bool,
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
    let (w, m) = (a.reference_warmup_cycles, a.reference_cycles);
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
        name: "paper (reference)".into(),
        numerics: reference,
        warmup: w,
        cycles: m,
        seeds: all.clone(),
        swept: false,
    }];
    let sweeps = a.sweep_cycles.iter().map(|&(sw, sc)| Setting {
        name: format!("amplitude sweep {sw}+{sc}"),
        numerics: reference,
        warmup: sw,
        cycles: sc,
        seeds: all.clone(),
        swept: true,
    });
    if a.only_sweeps {
        out.extend(sweeps);
        return out;
    }
    let mut push = |name: String, numerics: Numerics, seeds: &[u64]| {
        out.push(Setting {
            name,
            numerics,
            warmup: w,
            cycles: m,
            seeds: seeds.to_vec(),
            swept: false,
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
            let name = if base == "paper" {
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
                swept: false,
            });
        }
    }
    out.extend(sweeps);
    out
}

/// The run that gives setting `s` at γ0/P̂ = `ratio` on packing `seed`: a
/// fresh setting reads its cycles off one run of the reference's length; a
/// swept one is the sweep's step at `ratio`, after the steps below it.
fn key_of(a: &AccuracyArgs, s: &Setting, ratio: f64, seed: u64) -> RunKey {
    let step_cycles = s.warmup + s.cycles;
    let preceding = if s.swept {
        let mut below: Vec<f64> = a.points.iter().copied().filter(|&r| r < ratio).collect();
        below.sort_by(f64::total_cmp);
        below
            .into_iter()
            .map(|r| SweepStep {
                strain_amplitude: r * a.pressure,
                cycles: step_cycles,
            })
            .collect()
    } else {
        Vec::new()
    };
    RunKey {
        pressure: a.pressure,
        friction: a.friction,
        preparation: a.preparation.into(),
        strain_amplitude: ratio * a.pressure,
        numerics: s.numerics,
        seed,
        cycles: if s.swept {
            step_cycles
        } else {
            a.reference_warmup_cycles + a.reference_cycles
        },
        samples_per_cycle: a.samples_per_cycle,
        preceding,
    }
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
    /// Per seed, (G′ − G′_ref)/|mean G′_ref| and the same of G″, signed,
    /// against the reference on that seed (empty unless every seed ran).
    per_seed: Vec<[f64; 2]>,
    outcome: String,
}

impl Row {
    /// The figure of merit: the worse of the paper's G′ and G″ errors.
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
    let settings = settings(&a);
    // Every run needed, once.
    let mut keys: Vec<RunKey> = Vec::new();
    for &ratio in &a.points {
        for s in &settings {
            for &seed in &s.seeds {
                let key = key_of(&a, s, ratio, seed);
                if !keys.contains(&key) {
                    keys.push(key);
                }
            }
        }
    }
    let campaign = Campaign {
        dir: &a.out,
        jobs: a.threads,
        quiet: a.quiet,
    };
    if a.dry_run {
        let todo = campaign.todo(&keys);
        let cached = keys.iter().filter(|k| campaign.cached(k).is_some()).count();
        errln!("{}", Campaign::plan_line(keys.len(), cached, &todo));
        for k in &todo {
            errln!("  {} ({:.2e} grain-steps)", k.file_name(), k.grain_steps());
        }
        return Ok(());
    }
    let Outcome {
        results,
        missing,
        error,
    } = campaign.run(&keys, &stop)?;
    let tables = table(&a, &settings, &results);
    write_outputs(&a, &tables)?;
    if let Some(e) = error {
        return Err(e);
    }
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
    let mut sorted = a.points.clone();
    sorted.sort_by(f64::total_cmp);
    anyhow::ensure!(
        sorted.windows(2).all(|w| w[0] != w[1]),
        "invalid --points: must not repeat a value (an amplitude sweep steps through them)"
    );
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
        a.reference_warmup_cycles >= 1 && a.reference_cycles >= 1,
        "invalid --reference-warmup-cycles/--reference-cycles: each must be >= 1"
    );
    anyhow::ensure!(
        a.samples_per_cycle >= 4 && a.samples_per_cycle.is_multiple_of(4),
        "invalid --samples-per-cycle: must be a positive multiple of 4 (got {})",
        a.samples_per_cycle
    );
    anyhow::ensure!(
        a.threads <= 64,
        "invalid --threads: must be in [0, 64] (got {})",
        a.threads
    );
    Ok(())
}

/// One state point's rows and its noise floor.
struct PointTable {
    /// γ0/P̂.
    ratio: f64,
    /// The reference's spread between packings, sd/|mean|, of each modulus.
    floor: [f64; 4],
    /// The reference's moduli averaged over the seeds.
    reference: [f64; 4],
    rows: Vec<Row>,
}

/// The rows of every setting at every point.
fn table(a: &AccuracyArgs, settings: &[Setting], results: &[RunResult]) -> Vec<PointTable> {
    let find = |s: &Setting, ratio: f64, seed: u64| {
        let key = key_of(a, s, ratio, seed);
        results.iter().find(|r| r.key == key)
    };
    let reference = &settings[0];
    let mut tables = Vec::new();
    for &ratio in &a.points {
        let mut rows = Vec::new();
        let ref_moduli = |seed: u64| {
            find(reference, ratio, seed).and_then(|r| r.moduli(reference.warmup, reference.cycles))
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
                let Some(r) = find(s, ratio, seed) else {
                    outcome = "not computed".into();
                    continue;
                };
                if !r.failure.is_empty() {
                    outcome.clone_from(&r.failure);
                    continue;
                }
                let n = (s.warmup + s.cycles) as usize;
                seconds.push(r.seconds.iter().take(n).sum::<f64>());
                if let (Some(v), Some(rv)) = (r.moduli(s.warmup, s.cycles), ref_moduli(seed)) {
                    per_seed.push(v);
                    ref_seed.push(rv);
                }
            }
            let complete = per_seed.len() == s.seeds.len();
            let mean =
                |v: &[[f64; 4]], k: usize| v.iter().map(|x| x[k]).sum::<f64>() / v.len() as f64;
            let mut moduli = [f64::NAN; 4];
            let mut errors = [f64::NAN; 4];
            let mut differences = Vec::new();
            if complete && !all_ref.is_empty() {
                for k in 0..4 {
                    moduli[k] = mean(&per_seed, k);
                    errors[k] = (moduli[k] - mean(&ref_seed, k)).abs() / ref_mean[k].abs();
                }
                differences = per_seed
                    .iter()
                    .zip(&ref_seed)
                    .map(|(v, rv)| [0, 1].map(|k| (v[k] - rv[k]) / ref_mean[k].abs()))
                    .collect();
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
                per_seed: differences,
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
    use clap::Parser;

    use super::{AccuracyArgs, RunResult, key_of, pareto, settings, table};
    use crate::protocol::moduli::CycleModuli;

    #[derive(Parser)]
    struct Command {
        #[command(flatten)]
        args: AccuracyArgs,
    }

    /// A run whose every cycle has G′ = `storage`, G″ = `loss`.
    fn result(
        a: &AccuracyArgs,
        s: &super::Setting,
        seed: u64,
        storage: f64,
        loss: f64,
    ) -> RunResult {
        let key = key_of(a, s, a.points[0], seed);
        let cycle = CycleModuli {
            storage,
            loss,
            storage_fourier: storage,
            loss_fourier: loss,
            ..CycleModuli::default()
        };
        RunResult {
            moduli: vec![cycle; key.cycles as usize],
            seconds: vec![1.0; key.cycles as usize],
            sliding_fraction: Vec::new(),
            coordination: Vec::new(),
            steps: 1,
            failure: String::new(),
            key,
        }
    }

    /// Each sweep step is compared with the reference on its own packing,
    /// signed, over the reference's mean.
    #[test]
    fn a_sweeps_differences_are_taken_seed_by_seed_against_the_reference() {
        let a = Command::parse_from(["x", "--only-sweeps", "--points", "1", "--seeds", "2"]).args;
        let all = settings(&a);
        let (reference, sweep) = (&all[0], &all[1]);
        assert!(sweep.swept);
        // The packings differ (1.0 and 1.2); the sweep is 10 % high on both.
        let results = vec![
            result(&a, reference, 1, 1.0, 0.1),
            result(&a, reference, 2, 1.2, 0.1),
            result(&a, sweep, 1, 1.1, 0.09),
            result(&a, sweep, 2, 1.32, 0.11),
        ];
        let t = &table(&a, &all, &results)[0];
        let row = &t.rows[1];
        assert_eq!(row.outcome, "ok");
        let close = |x: f64, y: f64| (x - y).abs() < 1e-12;
        assert!(close(row.per_seed[0][0], 0.1 / 1.1), "{:?}", row.per_seed);
        assert!(close(row.per_seed[1][0], 0.12 / 1.1), "{:?}", row.per_seed);
        assert!(close(row.per_seed[0][1], -0.1), "{:?}", row.per_seed);
        assert!(close(row.per_seed[1][1], 0.1), "{:?}", row.per_seed);
        // The mean |difference| is the signed mean's size.
        assert!(close(row.errors[0], 0.11 / 1.1) && close(row.errors[1], 0.0));
        assert!(t.rows[0].per_seed.iter().all(|d| d == &[0.0, 0.0]));
    }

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
}
