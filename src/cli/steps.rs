//! `run --amplitudes LIST` / `run --frequencies LIST`: an amplitude or
//! frequency sweep on one packing. Each step is a full measurement written
//! as a run folder (`steps/NN_<value>/`: `summary.json`, the CSV files and
//! `state.ckpt`, the world the step left, which the next step continues
//! from), and `steps.csv` holds one row per finished step in the columns of
//! a sweep's `results.csv`. A step's folder appears by an atomic rename only
//! when it is complete, so an interrupted sweep resumes at the first
//! unfinished step from the state before it; the interrupted step's partial
//! results are kept in `steps/NN_interrupted/` until it is redone.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::Context;
use clap::{Args, ValueEnum};

use super::output;
use crate::protocol::prepare::{Packing, PrepareReport};
use crate::protocol::rheometer::{MeasureError, RheometerEvent, RheometerParams, measure};
use crate::protocol::step_sweep::{StepSweep, SweepOrder, SweptQuantity};
use crate::sim::world::World;
use crate::stream::Sink;

use super::feed::{ClockOffset, Feed};

/// The flags of a step sweep (`run`, `record`, `serve`, `view`).
#[derive(Clone, Debug, Default, Args)]
pub struct StepSweepArgs {
    /// Amplitude sweep: measure each γ0 of the list on one packing, each
    /// step continuing from the state the one before left (its own warm-up
    /// and measured cycles, at --frequency).
    #[arg(long, value_delimiter = ',', num_args = 1.., value_name = "G1,G2,...", conflicts_with = "frequencies")]
    pub amplitudes: Vec<f64>,
    /// Frequency sweep: the same with a list of f (at --amplitude).
    #[arg(long, value_delimiter = ',', num_args = 1.., value_name = "F1,F2,...")]
    pub frequencies: Vec<f64>,
    /// Order of the steps.
    #[arg(long, value_enum, default_value_t = OrderArg::Ascending)]
    pub sweep_order: OrderArg,
}

/// `--sweep-order`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum OrderArg {
    /// Smallest value first.
    #[default]
    Ascending,
    /// Largest value first.
    Descending,
}

impl StepSweepArgs {
    /// The sweep asked for, if any.
    pub fn sweep(&self) -> Option<StepSweep> {
        let (quantity, values) = if !self.amplitudes.is_empty() {
            (SweptQuantity::StrainAmplitude, &self.amplitudes)
        } else if !self.frequencies.is_empty() {
            (SweptQuantity::Frequency, &self.frequencies)
        } else {
            return None;
        };
        Some(StepSweep {
            quantity,
            values: values.clone(),
            order: match self.sweep_order {
                OrderArg::Ascending => SweepOrder::Ascending,
                OrderArg::Descending => SweepOrder::Descending,
            },
        })
    }
}

/// What the caller hands a sweep: the world to start from (prepared or
/// read, overrides applied) unless a finished step is there to resume from.
pub(crate) struct SweepRun<'a> {
    pub sweep: StepSweep,
    pub base: RheometerParams,
    pub out: &'a Path,
    pub quiet: bool,
    pub threads: usize,
    pub scene: &'a str,
    /// The scene's Δt, to check the steps before preparing anything.
    pub dt: f64,
    /// The state point and packing as the flags and scene define them
    /// (checked against the folder's like the measurement settings).
    pub state_point: serde_json::Value,
    /// A recording of the steps run now, on the sweep's continuous clock.
    pub sink: Option<&'a mut (dyn Sink + 'static)>,
}

fn step_dir(out: &Path, k: usize, p: &RheometerParams, quantity: SweptQuantity) -> PathBuf {
    let v = quantity.of(p);
    let name = match quantity {
        SweptQuantity::StrainAmplitude => "g",
        SweptQuantity::Frequency => "f",
    };
    out.join("steps").join(format!("{k:02}_{name}{v:e}"))
}

fn is_finished(dir: &Path) -> bool {
    super::sweep::read_summary(dir).is_some_and(|s| s["complete"] == true)
        && dir.join("state.ckpt").is_file()
}

/// The sweep's settings, written once: a rerun with other settings into the
/// same folder is refused instead of mixing two sweeps.
fn check_folder(
    out: &Path,
    sweep: &StepSweep,
    base: &RheometerParams,
    state_point: &serde_json::Value,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(out.join("steps"))
        .with_context(|| format!("creating {}", out.display()))?;
    let mut base = base.clone();
    // The swept field is the list's, not the base's.
    match sweep.quantity {
        SweptQuantity::StrainAmplitude => base.strain_amplitude = 0.0,
        SweptQuantity::Frequency => base.frequency = 0.0,
    }
    let text = serde_json::to_string_pretty(&serde_json::json!({
        "sweep": sweep,
        "measurement": base,
        "state_point": state_point,
    }))?;
    let path = out.join("sweep.json");
    match std::fs::read_to_string(&path) {
        Ok(old) if old.trim() != text.trim() => anyhow::bail!(
            "invalid --out: {} holds a sweep with other settings ({}); use another folder or the same flags",
            out.display(),
            path.display()
        ),
        Ok(_) => Ok(()),
        Err(_) => output::write_atomic(out, "sweep.json", &text),
    }
}

/// Runs the steps not yet finished; `start` makes the world of step 0.
pub(crate) fn run(
    mut s: SweepRun<'_>,
    start: impl FnOnce() -> anyhow::Result<(World, Option<PrepareReport>, String)>,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    // The list is checked before a packing is prepared for it.
    let listed = s.sweep.steps(&s.base, s.dt)?;
    check_folder(s.out, &s.sweep, &s.base, &s.state_point)?;
    let dirs: Vec<PathBuf> = listed
        .iter()
        .enumerate()
        .map(|(k, p)| step_dir(s.out, k, p, s.sweep.quantity))
        .collect();
    let first = dirs
        .iter()
        .position(|d| !is_finished(d))
        .unwrap_or(dirs.len());
    let (mut world, report, mut source) = starting_state(&s, &dirs, first, start)?;
    let dt = world.params.numerics.dt;
    let steps = s.sweep.steps(&s.base, dt)?;
    let mut sink = s.sink.take();
    // A resumed sweep's recording continues the clock of the steps before.
    let mut clock = steps[..first]
        .iter()
        .fold(ClockOffset::default(), |c, p| c.after(p));
    let n = world.n_grains();
    let per_step: Vec<u64> = steps
        .iter()
        .map(|p| {
            let per_cycle = (1.0 / (p.frequency * dt)).round() as u64;
            per_cycle * u64::from(p.total_cycles())
        })
        .collect();
    let bar = super::run::bar(
        s.quiet,
        per_step.iter().sum(),
        "{spinner} [{elapsed_precise}] {bar:30} {percent:>3}% step {msg} ETA {eta}",
    );
    bar.set_position(per_step[..first].iter().sum());
    for (k, p) in steps.iter().enumerate().skip(first) {
        let offset: u64 = per_step[..k].iter().sum();
        let t0 = Instant::now();
        let mut feed = sink
            .as_deref_mut()
            .map(|to| Feed::new(to, p, &world, clock));
        let result = measure(&mut world, p, stop, &mut |e| {
            if let Some(f) = &mut feed {
                f.event(&e);
            }
            if let RheometerEvent::Progress { steps: done, .. } = e {
                bar.set_position(offset + done);
                bar.set_message(format!(
                    "{}/{} (γ0 = {:.3e}, f = {:.3e})",
                    k + 1,
                    steps.len(),
                    p.strain_amplitude,
                    p.frequency
                ));
            }
        });
        drop(feed);
        clock = clock.after(p);
        let wall_seconds = t0.elapsed().as_secs_f64();
        let (r, failure) = match result {
            Ok(r) => (r, None),
            Err(MeasureError::Param(e)) => return Err(e.into()),
            Err(MeasureError::Sim { report, error }) => (*report, Some(error)),
        };
        let info = output::RunInfo {
            scene: format!("{} (sweep step {k})", s.scene),
            source: source.clone(),
            threads: s.threads,
            wall_seconds,
            grains: n,
            failure: failure.as_ref().map(ToString::to_string),
        };
        if let Some(to) = sink.as_deref_mut() {
            for (phase, f) in &r.fabric {
                to.fabric(*phase, f);
            }
        }
        store_step(s.out, k, &dirs, &world, &r, &report, &info, failure)?;
        source = format!("state after step {k}");
        let (g1, _) = r.stat(|c| c.moduli.storage);
        let (g2, _) = r.stat(|c| c.moduli.loss);
        super::say(
            &bar,
            s.quiet,
            format!(
                "step {:>2}/{}: γ0 = {:.3e}  f = {:.3e}  G' = {g1:.5e}  G'' = {g2:.5e}  ({wall_seconds:.1} s)",
                k + 1,
                steps.len(),
                p.strain_amplitude,
                p.frequency
            ),
        );
        if stop.load(Ordering::Relaxed) {
            break;
        }
    }
    bar.finish_and_clear();
    let finished = dirs.iter().filter(|d| is_finished(d)).count();
    anyhow::ensure!(
        finished == dirs.len(),
        "interrupted after {finished} of {} steps: they are kept in {}; rerun the same command to resume",
        dirs.len(),
        s.out.join("steps.csv").display()
    );
    if !s.quiet {
        outln!(
            "{} steps finished; results in {}",
            dirs.len(),
            s.out.join("steps.csv").display()
        );
    }
    Ok(())
}

/// The world step `first` starts from: the state the step before left,
/// or `start`'s packing for a new sweep.
fn starting_state(
    s: &SweepRun<'_>,
    dirs: &[PathBuf],
    first: usize,
    start: impl FnOnce() -> anyhow::Result<(World, Option<PrepareReport>, String)>,
) -> anyhow::Result<(World, PrepareReport, String)> {
    if first > 0 {
        // The state a finished step left holds its preparation report too.
        let from = dirs[first - 1].join("state.ckpt");
        let packing = Packing::load(&from)?;
        if !s.quiet {
            outln!(
                "resuming at step {} of {} from {}",
                first + 1,
                dirs.len(),
                from.display()
            );
        }
        let source = format!("state after step {} ({})", first - 1, from.display());
        Ok((packing.world, packing.report, source))
    } else {
        let (world, report, source) = start()?;
        let report = report.context("a step sweep needs a packing with its preparation report")?;
        Ok((world, report, source))
    }
}

/// Writes step `k`'s results and the state it left, and rewrites
/// `steps.csv`. The folder is written whole into a temporary, then renamed:
/// a step folder is either complete (with the state to continue from) or
/// absent. A failed or interrupted step is kept beside it under its own
/// name and returned as the error.
#[allow(clippy::too_many_arguments)]
fn store_step(
    out: &Path,
    k: usize,
    dirs: &[PathBuf],
    world: &World,
    r: &crate::protocol::rheometer::RheometerReport,
    report: &PrepareReport,
    info: &output::RunInfo,
    failure: Option<crate::sim::error::SimError>,
) -> anyhow::Result<()> {
    let steps = out.join("steps");
    let tmp = steps.join(format!(".{k:02}.{}.partial", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp)?;
    }
    output::write_all(&tmp, world, r, Some(report), info)?;
    let keep = |kind: &str| -> anyhow::Result<PathBuf> {
        let kept = steps.join(format!("{k:02}_{kind}"));
        std::fs::remove_dir_all(&kept).ok();
        std::fs::rename(&tmp, &kept)?;
        rewrite_table(out, dirs)?;
        Ok(kept)
    };
    if let Some(e) = failure {
        let kept = keep("failed")?;
        return Err(anyhow::Error::new(e).context(format!(
            "step {k} failed; its partial results are in {}, the finished steps in {}",
            kept.display(),
            out.join("steps.csv").display()
        )));
    }
    if !r.complete {
        let kept = keep("interrupted")?;
        anyhow::bail!(
            "interrupted in step {k} of {}: its partial results (\"complete\": false) are in {}, the {k} finished step(s) in {}; rerun the same command to resume",
            dirs.len(),
            kept.display(),
            out.join("steps.csv").display()
        );
    }
    Packing::save(&tmp.join("state.ckpt"), world, report)?;
    if dirs[k].exists() {
        std::fs::remove_dir_all(&dirs[k])?;
    }
    std::fs::rename(&tmp, &dirs[k]).with_context(|| format!("finishing {}", dirs[k].display()))?;
    // What an earlier attempt at this step left is superseded.
    for stale in ["interrupted", "failed"] {
        std::fs::remove_dir_all(steps.join(format!("{k:02}_{stale}"))).ok();
    }
    rewrite_table(out, dirs)
}

/// `steps.csv` from the finished step folders, in run order.
fn rewrite_table(out: &Path, dirs: &[PathBuf]) -> anyhow::Result<()> {
    let mut text = format!(
        "step,strain_amplitude,frequency{}",
        super::sweep::result_header()
    );
    for (k, d) in dirs.iter().enumerate() {
        if !is_finished(d) {
            continue;
        }
        let summary = super::sweep::read_summary(d)
            .with_context(|| format!("reading {}", d.join("summary.json").display()))?;
        let param = |key: &str| {
            summary["params"][key]
                .as_f64()
                .map_or(String::new(), |v| format!("{v:e}"))
        };
        text.push_str(&format!(
            "{k},{},{}{}",
            param("strain_amplitude"),
            param("frequency"),
            super::sweep::result_fields(&summary)
        ));
    }
    output::write_atomic(out, "steps.csv", &text)
}
