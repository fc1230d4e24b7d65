//! `granrheo prepare`: the preparation protocol with a progress bar, saved
//! as a checkpoint.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};

use crate::protocol::prepare::{Preparation, PrepareEvent, PrepareParams, PrepareReport, prepare};
use crate::sim::params::SimParams;

/// How friction enters the preparation, as a flag value.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum PreparationArg {
    /// Growth and compression at μ = 0, the run's μ switched on for the
    /// shear (the paper's protocol).
    #[default]
    Frictionless,
    /// Growth with μ until the packing jams, compression with μ (for
    /// comparison; not the paper's protocol).
    Frictional,
}

impl From<PreparationArg> for Preparation {
    fn from(a: PreparationArg) -> Self {
        match a {
            PreparationArg::Frictionless => Self::Frictionless,
            PreparationArg::Frictional => Self::Frictional,
        }
    }
}

/// Flags of `prepare`.
#[derive(Debug, Args)]
pub struct PrepareArgs {
    /// Target wall pressure P̂ = P/k_n.
    #[arg(long, allow_hyphen_values = true, default_value_t = 1e-3)]
    pub pressure: f64,
    /// Coulomb friction coefficient μ the packing is handed over with (the
    /// frictionless preparation switches it on at the end; a run's
    /// --friction replaces it).
    #[arg(long, allow_hyphen_values = true, default_value_t = 1.0)]
    pub friction: f64,
    /// Number of grains N (a positive multiple of 4).
    #[arg(long, default_value_t = 1000)]
    pub grains: usize,
    /// Seed of the random placement.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The checkpoint file to write (what `run --packing` reads).
    #[arg(long, alias = "out", value_name = "FILE.ckpt")]
    pub packing: PathBuf,
    /// Friction while the packing is made.
    #[arg(long, value_enum, default_value_t = PreparationArg::Frictionless)]
    pub preparation: PreparationArg,
    /// Time step Δt.
    #[arg(long, allow_hyphen_values = true, default_value_t = 0.05)]
    pub dt: f64,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Builds the protocol settings from the flags.
pub fn settings(a: &PrepareArgs) -> (PrepareParams, SimParams) {
    let prep = PrepareParams {
        grains: a.grains,
        seed: a.seed,
        pressure: a.pressure,
        preparation: a.preparation.into(),
        ..PrepareParams::default()
    };
    let mut sim = SimParams::default();
    sim.material.friction_coeff = a.friction;
    sim.numerics.dt = a.dt;
    (prep, sim)
}

pub fn run(a: PrepareArgs) -> anyhow::Result<()> {
    let (prep, sim) = settings(&a);
    prep.validate()?;
    sim.validate()?;
    let bar = if a.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(prep.stages() as u64 + 1)
    };
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let t0 = Instant::now();
    let prepared = super::with_threads(a.threads, || {
        prepare(&prep, &sim, &mut |e| match *e {
            PrepareEvent::Relax {
                stage,
                stages,
                packing_fraction,
                overlap_energy_per_grain,
                steps,
            } => {
                bar.set_position(stage as u64 - 1);
                bar.set_message(format!(
                    "growth {stage}/{stages}  φ = {packing_fraction:.4}  V_n/N = {overlap_energy_per_grain:.2e}  steps {steps}"
                ));
            }
            PrepareEvent::FrictionOff { stage } => {
                super::say(
                    &bar,
                    a.quiet,
                    format!(
                        "stage {stage}: frictional packing jammed, growing without friction from here"
                    ),
                );
            }
            PrepareEvent::Compress {
                steps,
                overlap_energy_per_grain,
                relative_change,
                wall_pressure,
                packing_fraction,
            } => {
                bar.set_position(prep.stages() as u64);
                bar.set_message(format!(
                    "compress  φ = {packing_fraction:.4}  V_n/N = {overlap_energy_per_grain:.3e}  ΔV/V = {relative_change:.1e}  P_w = {:.4e} {:.4e}  steps {steps}",
                    wall_pressure[0], wall_pressure[1]
                ));
            }
        })
    })??;
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    let r = &prepared.report;
    prepared
        .save(&a.packing, &sim)
        .with_context(|| format!("writing {}", a.packing.display()))?;
    print_report(r, Some(secs));
    outln!("checkpoint: {}", a.packing.display());
    Ok(())
}

/// Prints what a preparation did and reached; `secs` is its wall time, when
/// it ran in this process (not for a packing read from a checkpoint).
pub fn print_report(r: &PrepareReport, secs: Option<f64>) {
    let c = &r.compression;
    outln!(
        "prepared {} grains, P̂ = {:e}, μ = {} {} ({} steps)",
        r.params.grains,
        r.params.pressure,
        r.friction_coeff,
        secs.map_or("earlier (read from the packing)".to_owned(), |s| format!(
            "in {s:.1} s"
        )),
        r.total_steps
    );
    outln!(
        "preparation: {}{} ({})",
        r.params.preparation,
        if r.params.preparation == Preparation::Frictionless {
            ", as in the paper"
        } else {
            ", NOT the paper's protocol (friction on while the packing jams)"
        },
        r.growth_path
    );
    outln!(
        "compression: {} after {} steps (|ΔV_n|/V_n = {:.2e} over {} steps, tol {:e}; wall pressure tol {:e}; E_kin/V_n < {:e})",
        if c.converged {
            "converged"
        } else {
            "NOT converged (step cap)"
        },
        c.steps,
        c.relative_change,
        r.params.compress_window,
        r.params.compress_tol,
        r.params.compress_pressure_tol,
        r.params.compress_kinetic_ratio
    );
    outln!("phi = {:.5}", r.packing_fraction);
    outln!("z = {:.4}", r.coordination);
    outln!("L_y = {:.5}  (L_0 = {:.5})", r.height, r.box_length);
    outln!(
        "wall pressure = {:.6e} (bottom), {:.6e} (top)",
        c.wall_pressure[0],
        c.wall_pressure[1]
    );
}
