//! `granrheo run --scene FILE [--dump OUT.json]`: integrate a scene.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use crate::protocol::dump::dump;
use crate::protocol::scene::Scene;
use crate::sim::observe;

/// Flags of `run`.
#[derive(Debug, Default, Args)]
pub struct RunArgs {
    /// Scene file (TOML); default `assets/scenes/default.toml`.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Write the final state as JSON.
    #[arg(long)]
    pub dump: Option<PathBuf>,
    /// Override `[run] steps`.
    #[arg(long)]
    pub steps: Option<u64>,
    /// Override `[run] threads` (0 = all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// The built-in default scene, used when no file is given.
pub const DEFAULT_SCENE: &str = include_str!("../../assets/scenes/default.toml");

pub fn run(a: RunArgs) -> anyhow::Result<()> {
    let scene = match &a.scene {
        Some(p) => Scene::load(p)?,
        None => Scene::parse(DEFAULT_SCENE, "assets/scenes/default.toml (built in)")?,
    };
    let steps = a.steps.unwrap_or(scene.run.steps);
    let threads = a.threads.unwrap_or(scene.run.threads);
    let bar = if a.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(steps)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} steps  {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let t0 = Instant::now();
    let result = super::with_threads(threads, || -> anyhow::Result<_> {
        bar.set_message("building the scene");
        let t_prep = Instant::now();
        let (mut world, prepared) = scene.build(&mut |_| bar.tick())?;
        if let Some(p) = &prepared {
            bar.suspend(|| super::prepare::print_report(&p.report, t_prep.elapsed().as_secs_f64()));
        }
        bar.set_message("");
        let chunk = (steps / 200).max(1);
        let mut done = 0;
        let mut outcome = Ok(());
        while done < steps {
            let k = chunk.min(steps - done);
            if let Err(e) = world.run(k) {
                outcome = Err(e);
                break;
            }
            done += k;
            bar.set_position(done);
        }
        Ok((world, outcome))
    })??;
    bar.finish_and_clear();
    let (world, outcome) = result;
    // Whatever happened, what was computed is written before reporting.
    if let Some(path) = &a.dump {
        let text = serde_json::to_string_pretty(&dump(&world))?;
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    outcome?;
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "ran {} steps of {} grains in {:.2} s: t = {:.3}, E_kin = {:.4e}, E_el = {:.4e}, z = {:.3}, phi = {:.4}",
        steps,
        world.n_grains(),
        secs,
        world.time(),
        observe::kinetic_energy(&world),
        observe::elastic_energy(&world),
        observe::mean_coordination(&world),
        observe::packing_fraction(&world),
    );
    if let Some(p) = &a.dump {
        println!("state written to {}", p.display());
    }
    Ok(())
}
