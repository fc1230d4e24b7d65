//! `granrheo run`: measure a state point (oscillatory shear at constant
//! pressure: moduli, loops, fabric, energy books) or, for a scene of explicit
//! grains without `[rheometer]`, integrate it and dump the final state.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use crate::protocol::dump::dump;
use crate::protocol::prepare::{Packing, PrepareReport};
use crate::protocol::preset::Preset;
use crate::protocol::rheometer::{MeasureError, RheometerEvent, RheometerParams, measure};
use crate::protocol::scene::{PackingSection, Scene};
use crate::protocol::shear::{PackingChanges, continue_packing};
use crate::sim::observe;
use crate::sim::walls::WallControl;
use crate::sim::world::World;
use crate::stream::Sink;

use super::feed::{ClockOffset, Feed};
use super::output;

/// The state point's flags, shared by `run`, `record`, `serve` and `view`;
/// they override the scene.
#[derive(Clone, Debug, Default, Args)]
pub struct StatePointArgs {
    /// Accuracy preset (N, f, warm-up and measured cycles; explicit flags
    /// override it): quick (10 s per state point, G′ within 1.2 % of the
    /// paper's settings up to γ0/P̂ = 1, G″ unreliable), standard (4 min, G′
    /// and G″ inside the spread between packings up to γ0/P̂ = 1), paper
    /// (8 min, the paper's settings, needed above γ0/P̂ = 1). Measured by
    /// `granrheo bench accuracy`.
    #[arg(long, value_enum)]
    pub preset: Option<PresetArg>,
    /// Wall pressure P̂, held while shearing and used by the preparation
    /// [scene: [walls] pressure or [packing] pressure; built-in scene: 1e-3].
    #[arg(long, allow_hyphen_values = true)]
    pub pressure: Option<f64>,
    /// Strain amplitude γ0 = 2A/L_0 [scene: [rheometer] strain_amplitude;
    /// built-in scene: 2e-3].
    #[arg(long, allow_hyphen_values = true)]
    pub amplitude: Option<f64>,
    /// Friction coefficient μ of the shear [scene: [material]
    /// friction_coeff; built-in scene: 1].
    #[arg(long, allow_hyphen_values = true)]
    pub friction: Option<f64>,
    /// Drive frequency f = Ω̂/2π [scene: [rheometer] frequency; built-in
    /// scene: 1e-3].
    #[arg(long, allow_hyphen_values = true)]
    pub frequency: Option<f64>,
    /// Number of grains of a generated packing [scene: [packing] grains;
    /// built-in scene: 1000].
    #[arg(long)]
    pub grains: Option<usize>,
    /// Seed of a generated packing [scene: [packing] seed; built-in scene: 1].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Friction while a generated packing is made: frictionless (the
    /// paper's protocol) or frictional (for comparison) [scene: [packing]
    /// preparation; built-in scene: frictionless].
    #[arg(long, value_enum)]
    pub preparation: Option<super::prepare::PreparationArg>,
}

/// A preset as a flag value.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum PresetArg {
    /// f = 1e-3, 1 + 2 cycles, N = 4000.
    Quick,
    /// f = 1e-4, 5 + 5 cycles, N = 4000.
    Standard,
    /// f = 1e-4, 10 + 10 cycles, N = 4000: the paper's settings.
    Paper,
    /// A deprecated name of `paper`, accepted with a warning until 0.4.
    #[value(hide = true)]
    Seed,
}

impl From<PresetArg> for Preset {
    fn from(p: PresetArg) -> Self {
        match p {
            PresetArg::Quick => Preset::Quick,
            PresetArg::Standard => Preset::Standard,
            PresetArg::Paper | PresetArg::Seed => Preset::Paper,
        }
    }
}

/// Flags of `run`. Flags override the scene.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Scene file (TOML); default: the built-in `assets/scenes/default.toml`.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// P̂, γ0, μ, f, N, seed.
    #[command(flatten)]
    pub point: StatePointArgs,
    /// Cycles discarded before measuring, N_ini [scene: [rheometer]
    /// warmup_cycles; built-in scene: 2].
    #[arg(long)]
    pub warmup_cycles: Option<u32>,
    /// Cycles measured, N_T [scene: [rheometer] cycles; built-in scene: 4].
    #[arg(long)]
    pub cycles: Option<u32>,
    /// Samples per cycle in timeseries.csv and for the moduli, a multiple
    /// of 4 [scene: [rheometer] samples_per_cycle; built-in scene: 200].
    #[arg(long)]
    pub samples_per_cycle: Option<u32>,
    /// Time step Δt [scene: [numerics] dt; built-in scene: 0.05].
    #[arg(long, allow_hyphen_values = true)]
    pub dt: Option<f64>,
    /// Worker threads, 0 = all cores [scene: [run] threads; built-in
    /// scene: 0].
    #[arg(long)]
    pub threads: Option<usize>,
    /// Reuse a prepared packing (a checkpoint of `granrheo prepare`).
    #[arg(long)]
    pub packing: Option<PathBuf>,
    /// Output folder of a measurement.
    #[arg(long, default_value = "granrheo-out")]
    pub out: PathBuf,
    /// Integration mode: steps to run [scene: [run] steps, default 1000].
    #[arg(long)]
    pub steps: Option<u64>,
    /// Integration mode: write the final state as JSON.
    #[arg(long)]
    pub dump: Option<PathBuf>,
    /// No progress bar or per-cycle lines.
    #[arg(long)]
    pub quiet: bool,
    /// Write a Rerun recording of the run to FILE.rrd (`run`: with
    /// `record`'s default content; `record`: default
    /// recordings/<scene>.rrd).
    #[arg(long, alias = "record", value_name = "FILE.rrd")]
    pub save: Option<PathBuf>,
    /// LAMMPS dumps of the run (OVITO).
    #[command(flatten)]
    pub dumps: TrajectoryArgs,
    /// Amplitude or frequency sweep on one packing.
    #[command(flatten)]
    pub step_sweep: super::steps::StepSweepArgs,
}

use super::trajectory::{Trajectory, TrajectoryArgs};
use crate::DEFAULT_SCENE;

/// A progress bar of `len` with `template`, hidden with `--quiet`.
pub(super) fn bar(quiet: bool, len: u64, template: &str) -> ProgressBar {
    let b = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(len)
    };
    b.set_style(
        ProgressStyle::with_template(template).unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    b
}

/// `granrheo run`.
impl RunArgs {
    /// The files the run reads, by flag (what no output may overwrite).
    pub(crate) fn input_files(&self) -> [(&'static str, Option<&Path>); 2] {
        [
            ("--scene", self.scene.as_deref()),
            ("--packing", self.packing.as_deref()),
        ]
    }
}

pub fn run(a: RunArgs) -> anyhow::Result<()> {
    let record = a.save.clone();
    run_with_sink(
        a,
        None,
        move |scene, params, run| match &record {
            Some(path) => Ok(Some(super::record_sink(path, scene, params, run)?)),
            None => Ok(None),
        },
        |_| {},
    )
}

/// `run` with an optional sink made once the settings are known, and
/// `after` called (with the Ctrl-C flag) when the run ended, before the
/// sink is finalised. `command` names a caller that needs a measurement
/// (`record`, `serve`): it refuses a scene to integrate.
pub(crate) fn run_with_sink(
    a: RunArgs,
    command: Option<&str>,
    make_sink: impl FnOnce(&Scene, &RheometerParams, &RunArgs) -> anyhow::Result<Option<Box<dyn Sink>>>,
    after: impl FnOnce(&AtomicBool),
) -> anyhow::Result<()> {
    let (mut scene, origin) = match &a.scene {
        Some(p) => (Scene::load(p)?, p.display().to_string()),
        None => (
            Scene::parse(DEFAULT_SCENE, "default scene")?,
            "built-in default scene".to_owned(),
        ),
    };
    apply_overrides(&mut scene, &a);
    if command == Some("serve") {
        anyhow::ensure!(
            a.save.is_none(),
            "invalid --save: `granrheo serve` streams the run to the web viewer (`granrheo record --save FILE.rrd` writes a file)"
        );
    }
    let mut outputs = vec![("--save", a.save.as_deref()), ("--dump", a.dump.as_deref())];
    outputs.extend(a.dumps.outputs());
    super::refuse_overwriting_inputs(&a.input_files(), &outputs)?;
    let threads = a.threads.unwrap_or(scene.run.threads);
    let stop = super::stop_on_ctrl_c();
    if scene.rheometer.is_none() && a.packing.is_none() {
        if let Some(command) = command {
            anyhow::bail!(
                "granrheo {command} needs a measurement: a scene with [rheometer] or a --packing (`run --scene ... --dump` integrates a scene)"
            );
        }
        anyhow::ensure!(
            a.save.is_none(),
            "invalid --save: a recording needs a measurement: a scene with [rheometer] or a --packing"
        );
        return integrate(&scene, &a, threads, &stop);
    }
    // Flags of the other mode would be ignored: refused instead.
    for (given, flag) in [(a.dump.is_some(), "--dump"), (a.steps.is_some(), "--steps")] {
        anyhow::ensure!(
            !given,
            "invalid {flag}: only for integrating a scene of explicit grains without [rheometer]; a measurement writes its results to --out"
        );
    }
    if let Some(path) = &a.packing {
        for (given, flag) in [
            (a.point.grains.is_some(), "--grains"),
            (a.point.seed.is_some(), "--seed"),
            (a.point.preparation.is_some(), "--preparation"),
        ] {
            anyhow::ensure!(
                !given,
                "invalid {flag}: only for a generated packing; the grains come from --packing {}",
                path.display()
            );
        }
    }
    // The engine's parameters first: the rheometer's bounds are derived
    // from Δt, and a negative Δt would be reported as a bad sample count.
    scene.sim_params().validate()?;
    let params = scene.rheometer.clone().unwrap_or_default();
    params.validate(scene.numerics.dt)?;
    let mut sink = make_sink(&scene, &params, &a)?;
    let result = super::with_threads(threads, || {
        rheometer(&scene, &origin, params, &a, threads, &stop, &mut sink)
    })
    .and_then(|r| r);
    if sink.is_some() {
        after(&stop);
    }
    // The recording is finalised whatever happened to the run.
    let finished = sink.map(Sink::finish);
    if let Some(Ok(msg)) = &finished
        && !a.quiet
    {
        outln!("{msg}");
    }
    result?;
    if let Some(Err(e)) = finished {
        anyhow::bail!("recording: {e}");
    }
    Ok(())
}

/// The state point's flags override the scene's values.
pub(crate) fn apply_state_point(scene: &mut Scene, a: &StatePointArgs) {
    if matches!(a.preset, Some(PresetArg::Seed)) {
        errln!(
            "warning: --preset seed is now called --preset paper; the old name goes in the next release"
        );
    }
    if let Some(p) = a.preset {
        apply_preset(scene, p.into());
    }
    if let Some(mu) = a.friction {
        scene.material.friction_coeff = mu;
    }
    let wants_packing =
        a.grains.is_some() || a.seed.is_some() || a.pressure.is_some() || a.preparation.is_some();
    if wants_packing && scene.grains.is_empty() {
        let p = scene.packing.get_or_insert_with(PackingSection::default);
        if let Some(n) = a.grains {
            p.grains = n;
        }
        if let Some(s) = a.seed {
            p.seed = s;
        }
        if let Some(prep) = a.preparation {
            p.preparation = prep.into();
        }
        if let Some(pr) = a.pressure {
            p.pressure = pr;
        }
    }
    if let Some(pr) = a.pressure {
        scene.walls.pressure = Some(pr);
    }
    if a.amplitude.is_some() || a.frequency.is_some() {
        let r = rheometer_section(scene);
        if let Some(g) = a.amplitude {
            r.strain_amplitude = g;
        }
        if let Some(f) = a.frequency {
            r.frequency = f;
        }
    }
}

/// The scene's `[rheometer]`, made when a flag asks for a measurement of a
/// scene without one: its drive is then the `[walls]` drive where the scene
/// sets one (the defaults would silently replace it).
fn rheometer_section(scene: &mut Scene) -> &mut RheometerParams {
    let walls = scene.walls;
    scene.rheometer.get_or_insert_with(|| {
        let mut r = RheometerParams::default();
        if walls.strain_amplitude != 0.0 {
            r.strain_amplitude = walls.strain_amplitude;
        }
        if walls.frequency != 0.0 {
            r.frequency = walls.frequency;
        }
        r
    })
}

/// A preset's N (for a generated packing), f and cycles, over the scene's.
fn apply_preset(scene: &mut Scene, preset: Preset) {
    let s = preset.settings();
    if scene.grains.is_empty() {
        scene
            .packing
            .get_or_insert_with(PackingSection::default)
            .grains = s.grains;
    }
    let r = rheometer_section(scene);
    r.frequency = s.frequency;
    r.warmup_cycles = s.warmup_cycles;
    r.cycles = s.cycles;
}

/// `run`'s flags override the scene's values.
fn apply_overrides(scene: &mut Scene, a: &RunArgs) {
    apply_state_point(scene, &a.point);
    if let Some(dt) = a.dt {
        scene.numerics.dt = dt;
    }
    let measuring =
        a.cycles.is_some() || a.warmup_cycles.is_some() || a.samples_per_cycle.is_some();
    if measuring || (scene.rheometer.is_none() && a.packing.is_some()) {
        rheometer_section(scene);
    }
    if let Some(r) = &mut scene.rheometer {
        if let Some(k) = a.warmup_cycles {
            r.warmup_cycles = k;
        }
        if let Some(m) = a.cycles {
            r.cycles = m;
        }
        if let Some(s) = a.samples_per_cycle {
            r.samples_per_cycle = s;
        }
    }
}

/// The world of a measurement, its preparation report printed (with the
/// time it took when it was prepared here).
fn measurement_world(
    scene: &Scene,
    a: &RunArgs,
    stop: &AtomicBool,
) -> anyhow::Result<(World, Option<PrepareReport>, String)> {
    let t_prep = Instant::now();
    let made = load_or_prepare(scene, a, stop)?;
    if let Some(r) = &made.1
        && !a.quiet
    {
        let secs = a.packing.is_none().then(|| t_prep.elapsed().as_secs_f64());
        super::prepare::print_report(r, secs);
    }
    Ok(made)
}

/// The world of a measurement: the checkpoint, or the scene's packing.
fn load_or_prepare(
    scene: &Scene,
    a: &RunArgs,
    stop: &AtomicBool,
) -> anyhow::Result<(World, Option<PrepareReport>, String)> {
    if let Some(path) = &a.packing {
        let packing = Packing::load(path)?;
        let report = Some(packing.report);
        let mut world = packing.world;
        anyhow::ensure!(
            world.walls.is_some(),
            "the packing {} has no walls: prepare it with `granrheo prepare`",
            path.display()
        );
        let changes = PackingChanges {
            friction: a.point.friction,
            dt: a.dt,
            skin: None,
            pressure: a.point.pressure,
        };
        continue_packing(&mut world, &changes)?;
        if let Some(p) = a.point.preset {
            let n = Preset::from(p).settings().grains;
            if n != world.n_grains() && !a.quiet {
                errln!(
                    "note: the packing has {} grains; the preset's N = {n} applies to generated packings only",
                    world.n_grains()
                );
            }
        }
        return Ok((world, report, format!("checkpoint {}", path.display())));
    }
    anyhow::ensure!(
        scene.packing.is_some(),
        "a measurement needs a packing: give --packing FILE or a [packing] section"
    );
    let bar = bar(a.quiet, 0, "{spinner} [{elapsed_precise}] preparing: {msg}");
    let (world, prepared) = scene.build_until(stop, &mut |e| {
        if let crate::protocol::prepare::PrepareEvent::Relax {
            stage,
            stages,
            packing_fraction,
            ..
        } = e
        {
            bar.set_message(format!(
                "growth {stage}/{stages}, φ = {packing_fraction:.4}"
            ));
        } else if let crate::protocol::prepare::PrepareEvent::Compress {
            steps,
            wall_pressure,
            ..
        } = e
        {
            bar.set_message(format!(
                "compression, {steps} steps, P_w = {:.4e}",
                wall_pressure[1]
            ));
        }
        bar.tick();
    })?;
    bar.finish_and_clear();
    let report = prepared.map(|p| p.report);
    Ok((world, report, "generated packing".to_owned()))
}

/// Measures one state point (or, with --amplitudes/--frequencies, a step
/// sweep) and writes its results; what was measured is written before any
/// error is returned.
fn rheometer(
    scene: &Scene,
    origin: &str,
    params: RheometerParams,
    a: &RunArgs,
    threads: usize,
    stop: &AtomicBool,
    sink: &mut Option<Box<dyn Sink>>,
) -> anyhow::Result<()> {
    if let Some(sweep) = a.step_sweep.sweep() {
        anyhow::ensure!(
            !a.dumps.any(),
            "invalid --trajectory/--contacts: not with a step sweep (--amplitudes, --frequencies); dump one step as its own run"
        );
        let run = super::steps::SweepRun {
            sweep,
            base: params,
            out: &a.out,
            quiet: a.quiet,
            threads,
            scene: origin,
            dt: scene.numerics.dt,
            state_point: serde_json::json!({
                "scene": Scene { rheometer: None, ..scene.clone() },
                "packing_file": a.packing,
            }),
            sink: sink.as_deref_mut(),
        };
        return super::steps::run(run, || measurement_world(scene, a, stop), stop);
    }
    // The settings were checked against the scene's Δt before any sink or
    // preparation (`run_with_sink`); again here with the packing's own Δt.
    let (mut world, prep_report, source) = measurement_world(scene, a, stop)?;
    params.validate(world.params.numerics.dt)?;
    let n = world.n_grains();
    let total_cycles = params.total_cycles();
    if !a.quiet {
        print_comparability(&world, &params, prep_report.as_ref());
        if let Some(s) = sink.as_deref() {
            announce_recording(s, &world, &params);
        }
    }
    let stride = if a.dumps.any() {
        a.dumps.sample_stride(params.samples_per_cycle)?
    } else {
        1
    };
    let mut trajectory = Trajectory::open(&a.dumps)?;
    let shear = shear_with_progress(
        &mut world,
        &params,
        a.quiet,
        stop,
        sink.as_deref_mut(),
        trajectory.as_mut().map(|t| (t, stride)),
    );
    let (report, failure) = match shear.result {
        Ok(r) => (r, None),
        Err(MeasureError::Param(e)) => return Err(e.into()),
        Err(MeasureError::Sim { report, error }) => (*report, Some(error)),
    };
    // Whatever stopped the run, what was measured is written first.
    let info = output::RunInfo {
        scene: origin.to_owned(),
        source,
        threads,
        wall_seconds: shear.wall_seconds,
        grains: n,
        failure: failure.as_ref().map(ToString::to_string),
    };
    output::write_all(&a.out, &world, &report, prep_report.as_ref(), &info)?;
    if let Some(t) = trajectory {
        finish_dumps(t, shear.dump_error, &world, &a.out, a.quiet)?;
    }
    if let Some(s) = sink.as_deref_mut() {
        for (phase, f) in &report.fabric {
            s.fabric(*phase, f);
        }
    }
    if let Some(e) = failure {
        return Err(anyhow::Error::new(e)
            .context(format!("partial results written to {}", a.out.display())));
    }
    if !a.quiet {
        print_moduli(&report, shear.wall_seconds, &a.out);
    }
    anyhow::ensure!(
        report.complete,
        "interrupted after {} of {total_cycles} cycles: partial results (\"complete\": false) written to {}",
        report.cycles.len(),
        a.out.display()
    );
    report
        .check_energy_books(world.params.numerics.dt)
        .with_context(|| format!("results written to {} but unreliable", a.out.display()))?;
    Ok(())
}

/// One line: how much a recording of this measurement will hold.
fn announce_recording(sink: &dyn Sink, world: &World, params: &RheometerParams) {
    let total_cycles = params.total_cycles();
    let frames =
        sink.cycles_with_frames(u64::from(total_cycles)) * u64::from(sink.frames_per_cycle());
    let samples = u64::from(total_cycles) * u64::from(params.samples_per_cycle);
    let est = crate::stream::frame::estimate_bytes(
        world.n_grains(),
        observe::mean_coordination(world),
        frames,
        samples,
        sink.request().chains,
    );
    outln!(
        "recording to {}: {frames} frames, {samples} samples, about {:.1} MB",
        sink.describe(),
        est as f64 / 1e6
    );
}

/// What [`shear_with_progress`] hands back.
struct Shear {
    result: Result<crate::protocol::rheometer::RheometerReport, MeasureError>,
    wall_seconds: f64,
    /// The first write error of the dumps, which stops the dumps but not
    /// the measurement; reported once the results are written.
    dump_error: Option<anyhow::Error>,
}

/// Runs the measurement with a progress bar and a line per cycle, feeding
/// the sink and, every `stride` samples, the dumps.
fn shear_with_progress(
    world: &mut World,
    params: &RheometerParams,
    quiet: bool,
    stop: &AtomicBool,
    sink: Option<&mut (dyn Sink + 'static)>,
    mut dumps: Option<(&mut Trajectory, u64)>,
) -> Shear {
    let n = world.n_grains();
    let total_cycles = params.total_cycles();
    let bar = bar(
        quiet,
        1,
        "{spinner} [{elapsed_precise}] {bar:30} {percent:>3}% cycle {msg} ETA {eta}",
    );
    let mut dump_error: Option<anyhow::Error> = None;
    let mut feed = sink.map(|s| Feed::new(s, params, &*world, ClockOffset::default()));
    let t0 = Instant::now();
    let result = measure(world, params, stop, &mut |e| {
        if let Some(f) = &mut feed {
            f.event(&e);
        }
        if let (RheometerEvent::Observed { index, world }, Some((t, stride))) = (&e, &mut dumps)
            && index.is_multiple_of(*stride)
            && dump_error.is_none()
            && let Err(err) = t.frame(world)
        {
            dump_error = Some(err);
        }
        match e {
            RheometerEvent::Progress {
                steps,
                total,
                cycle,
            } => {
                bar.set_length(total);
                bar.set_position(steps);
                let rate = n as f64 * steps as f64 / t0.elapsed().as_secs_f64().max(1e-9);
                bar.set_message(format!(
                    "{}/{total_cycles}, {:.2e} grain-steps/s",
                    (cycle + 1).min(total_cycles),
                    rate
                ));
            }
            RheometerEvent::Cycle(c) => {
                let kind = if c.measured { "measured" } else { "warm-up" };
                super::say(
                    &bar,
                    quiet,
                    format!(
                        "cycle {:>3}/{total_cycles} ({kind}): G' = {:.5e}  G'' = {:.5e}  G'_1 = {:.5e}  G''_1 = {:.5e}  phi = {:.5}  z = {:.3}",
                        c.cycle + 1,
                        c.moduli.storage,
                        c.moduli.loss,
                        c.moduli.storage_fourier,
                        c.moduli.loss_fourier,
                        c.packing_fraction,
                        c.coordination
                    ),
                );
            }
            RheometerEvent::Sample(_) | RheometerEvent::Observed { .. } => {}
        }
    });
    drop(feed);
    bar.finish_and_clear();
    Shear {
        result,
        wall_seconds: t0.elapsed().as_secs_f64(),
        dump_error,
    }
}

/// Writes the dumps' last frame (the state after the shear, or where it
/// stopped) and closes them.
fn finish_dumps(
    mut t: Trajectory,
    mut dump_error: Option<anyhow::Error>,
    world: &World,
    out: &Path,
    quiet: bool,
) -> anyhow::Result<()> {
    if dump_error.is_none() && t.last_step() != Some(world.step) {
        dump_error = t.frame(world).err();
    }
    let written = t.finish();
    if let Some(e) = dump_error {
        return Err(e.context(format!(
            "results written to {}; the dumps stopped",
            out.display()
        )));
    }
    let written = written?;
    if !quiet {
        outln!("{written}");
    }
    Ok(())
}

/// The closing line: the moduli over the measured cycles with their spread.
fn print_moduli(
    report: &crate::protocol::rheometer::RheometerReport,
    wall_seconds: f64,
    out: &Path,
) {
    let (g1, s1) = report.stat(|c| c.moduli.storage);
    let (g2, s2) = report.stat(|c| c.moduli.loss);
    let measured = report.measured().count();
    // One cycle has no spread to quote.
    let spread = |s: f64| {
        if measured > 1 {
            format!(" ± {s:.1e}")
        } else {
            String::new()
        }
    };
    outln!(
        "G' = {g1:.5e}{}, G'' = {g2:.5e}{} over {measured} measured cycles ({:.1} s, {} steps); results in {}",
        spread(s1),
        spread(s2),
        wall_seconds,
        report.steps,
        out.display()
    );
}

/// One line: the state point, and whether its moduli compare with the paper's.
fn print_comparability(world: &World, params: &RheometerParams, prep: Option<&PrepareReport>) {
    let pressure = match world.walls.as_ref().map(|w| w.control) {
        Some(WallControl::Pressure(p)) => p,
        _ => f64::NAN,
    };
    outln!(
        "shear: N = {}, P̂ = {pressure:e}, μ = {}, γ0 = {:e} (γ0/P̂ = {}), f = {:e}, Δt = {}, {} + {} cycles",
        world.n_grains(),
        world.params.material.friction_coeff,
        params.strain_amplitude,
        crate::protocol::preset::round_ratio(params.strain_amplitude / pressure),
        params.frequency,
        world.params.numerics.dt,
        params.warmup_cycles,
        params.cycles
    );
    let c = crate::protocol::preset::comparability(
        world.n_grains(),
        params.frequency,
        world.params.numerics.dt,
        params.warmup_cycles,
        params.cycles,
        params.strain_amplitude / pressure,
        prep.map(|p| p.params.preparation),
    );
    let say = |r: &Result<(), String>| match r {
        Ok(()) => "yes".to_owned(),
        Err(why) => format!("no ({why})"),
    };
    outln!(
        "comparable with the paper (--preset standard up to γ0/P̂ = 1, paper above): G' {}; G'' {}",
        say(&c.storage),
        say(&c.loss)
    );
}

/// Integration mode for scenes of explicit grains.
fn integrate(scene: &Scene, a: &RunArgs, threads: usize, stop: &AtomicBool) -> anyhow::Result<()> {
    let steps = a.steps.unwrap_or(scene.run.steps);
    let bar = bar(
        a.quiet,
        steps,
        "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} steps",
    );
    a.dumps.check_every()?;
    let mut trajectory = Trajectory::open(&a.dumps)?;
    let every = a.dumps.trajectory_every;
    let t0 = Instant::now();
    let (world, outcome, ran) = super::with_threads(threads, || -> anyhow::Result<_> {
        let (mut world, _) = scene.build(&mut |_| bar.tick())?;
        // A bar step, and a look at the stop flag, at least every ~2·10⁶
        // grain-steps (a fraction of a second).
        let most = (2_000_000 / world.grains.len().max(1) as u64).max(1);
        let chunk = (steps / 200).clamp(1, most);
        let mut done = 0;
        let mut outcome = Ok(());
        if let Some(t) = &mut trajectory {
            t.frame(&world)?;
        }
        while done < steps && !stop.load(Ordering::Relaxed) {
            let mut k = chunk.min(steps - done);
            if trajectory.is_some() {
                k = k.min(every - done % every);
            }
            if let Err(e) = world.run(k) {
                outcome = Err(e);
                break;
            }
            done += k;
            if let Some(t) = &mut trajectory
                && done.is_multiple_of(every)
            {
                t.frame(&world)?;
            }
            bar.set_position(done);
        }
        Ok((world, outcome, done))
    })??;
    bar.finish_and_clear();
    if let Some(path) = &a.dump {
        write_dump(path, &world)?;
    }
    if let Some(mut t) = trajectory {
        // The last state, whatever stopped the run.
        if t.last_step() != Some(world.step) {
            t.frame(&world)?;
        }
        let written = t.finish()?;
        if !a.quiet {
            outln!("{written}");
        }
    }
    outcome?;
    anyhow::ensure!(
        ran >= steps,
        "interrupted after {ran} of {steps} steps: {}",
        a.dump
            .as_ref()
            .map_or("nothing written (no --dump)".to_owned(), |p| format!(
                "the state at step {} written to {}",
                world.step,
                p.display()
            ))
    );
    outln!(
        "ran {} steps of {} grains in {:.2} s: t = {:.3}, E_kin = {:.4e}, E_el = {:.4e}, z = {:.3}, phi = {:.4}",
        world.step,
        world.n_grains(),
        t0.elapsed().as_secs_f64(),
        world.time(),
        observe::kinetic_energy(&world),
        // + 0.0: no "-0.0000e0" for a world without contacts.
        observe::elastic_energy(&world) + 0.0,
        observe::mean_coordination(&world),
        observe::packing_fraction(&world),
    );
    if let Some(p) = &a.dump {
        outln!("state written to {}", p.display());
    }
    Ok(())
}

fn write_dump(path: &Path, world: &World) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(&dump(world))?;
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}
