//! `granrheo view`: the live desktop panel on a scene, a checkpoint or a
//! fresh packing; with `--screenshot` or `--bench-seconds` it runs itself
//! and exits (for documentation images and UI benchmarks).

use std::path::PathBuf;

use clap::Args;

use crate::DEFAULT_SCENE;
use crate::gui::{Automation, RecorderFactory};
use crate::protocol::rheometer::RheometerParams;
use crate::protocol::scene::Scene;
use crate::protocol::step_sweep::SweptQuantity;
use crate::stream::live::range;
use crate::stream::sweep::LiveSweep;
use crate::stream::{FrameRequest, RunnerConfig, Source};

/// Samples per cycle of a checkpoint's live run (a scene sets its own).
const SAMPLES_PER_CYCLE: u32 = 200;

/// Flags of `view`.
#[derive(Debug, Args)]
pub struct ViewArgs {
    /// Scene file (TOML); default: the built-in default scene.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Start from a prepared packing (checkpoint) instead.
    #[arg(long, conflicts_with = "scene")]
    pub packing: Option<PathBuf>,
    /// P̂, γ0, μ, f, N, seed (as for `run`).
    #[command(flatten)]
    pub point: super::run::StatePointArgs,
    /// Worker threads of the simulation (0 = all cores; one core is left
    /// to drawing by default).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Start paused.
    #[arg(long)]
    pub paused: bool,
    /// A step sweep run live on the packing (as `run --amplitudes`,
    /// `--frequencies`), started again on every packing loaded.
    #[command(flatten)]
    pub step_sweep: super::steps::StepSweepArgs,
    /// Warm-up cycles of each step of a sweep [scene: [rheometer]
    /// warmup_cycles; built-in scene: 2].
    #[arg(long)]
    pub warmup_cycles: Option<u32>,
    /// Measured cycles of each step of a sweep [scene: [rheometer] cycles;
    /// built-in scene: 4].
    #[arg(long)]
    pub cycles: Option<u32>,
    /// Save a screenshot of the window after `--after-cycles` cycles, then exit.
    #[arg(long, value_name = "FILE.png")]
    pub screenshot: Option<PathBuf>,
    /// Cycles before the screenshot.
    #[arg(long, default_value_t = 2)]
    pub after_cycles: u64,
    /// Measure frames per second and throughput for S seconds, print JSON, exit.
    #[arg(long, value_name = "S")]
    pub bench_seconds: Option<f64>,
    /// Window size in points, WIDTHxHEIGHT.
    #[arg(long, allow_hyphen_values = true, default_value = "1500x900")]
    pub window: String,
    /// Renderer: glow (OpenGL; 4-5x the frame rate of wgpu on Mesa's software
    /// rasteriser) or wgpu (Vulkan, Metal, DX12 or GL).
    #[arg(long, default_value = "glow", value_parser = ["glow", "wgpu"])]
    pub renderer: String,
}

fn window_size(s: &str) -> anyhow::Result<[f32; 2]> {
    let bad = || {
        anyhow::anyhow!(
            "invalid --window: expected WIDTHxHEIGHT with each in [200, 10000] (got {s})"
        )
    };
    let (w, h) = s.split_once('x').ok_or_else(bad)?;
    let w: f32 = w.trim().parse().map_err(|_| bad())?;
    let h: f32 = h.trim().parse().map_err(|_| bad())?;
    if !(200.0..=10000.0).contains(&w) || !(200.0..=10000.0).contains(&h) {
        return Err(bad());
    }
    Ok([w, h])
}

pub fn run(a: ViewArgs) -> anyhow::Result<()> {
    let size = window_size(&a.window)?;
    if let Some(s) = a.bench_seconds {
        anyhow::ensure!(
            s.is_finite() && s > 0.0,
            "invalid --bench-seconds: must be > 0 (got {s})"
        );
    }
    anyhow::ensure!(
        a.threads <= 1024,
        "invalid --threads: must be in [0, 1024] (got {})",
        a.threads
    );
    // Found out now: once the window is open a failure only shows in it, and
    // `--screenshot` / `--bench-seconds` would wait for it forever.
    anyhow::ensure!(
        !(a.paused && (a.screenshot.is_some() || a.bench_seconds.is_some())),
        "invalid --paused: --screenshot and --bench-seconds need the run going"
    );
    let (source, base, dt) = if let Some(p) = &a.packing {
        let pt = &a.point;
        for (given, flag) in [
            (pt.preset.is_some(), "--preset"),
            (pt.pressure.is_some(), "--pressure"),
            (pt.amplitude.is_some(), "--amplitude"),
            (pt.friction.is_some(), "--friction"),
            (pt.frequency.is_some(), "--frequency"),
            (pt.grains.is_some(), "--grains"),
            (pt.seed.is_some(), "--seed"),
            (pt.preparation.is_some(), "--preparation"),
        ] {
            anyhow::ensure!(
                !given,
                "invalid {flag}: not applied to a --packing in the viewer (it starts from the packing and the sliders' defaults); set it with the sliders, or use --scene"
            );
        }
        let c = crate::protocol::prepare::Packing::load(p)?;
        anyhow::ensure!(
            c.world.walls.is_some(),
            "invalid --packing: {} has no walls; the live rheometer needs a packing between walls",
            p.display()
        );
        // The live run of a checkpoint starts at the sliders' defaults.
        let mut base = Scene::parse(DEFAULT_SCENE, "default scene")?
            .rheometer
            .unwrap_or_default();
        (base.strain_amplitude, base.frequency) = (1e-3, 1e-3);
        base.samples_per_cycle = SAMPLES_PER_CYCLE;
        (
            Source::Checkpoint(p.clone()),
            base,
            c.world.params.numerics.dt,
        )
    } else {
        let (mut scene, origin) = match &a.scene {
            Some(p) => (Scene::load(p)?, p.display().to_string()),
            None => (
                Scene::parse(DEFAULT_SCENE, "default scene")?,
                "built-in default scene".to_owned(),
            ),
        };
        super::run::apply_state_point(&mut scene, &a.point);
        anyhow::ensure!(
            scene.has_walls(),
            "invalid --scene: {origin} has no walls; the live rheometer needs a packing between walls (`granrheo run --scene FILE --dump OUT.json` integrates it)"
        );
        if let Some(p) = scene.packing {
            p.prepare_params().validate()?;
        }
        let r = scene.rheometer.get_or_insert_with(Default::default);
        let r = r.clone();
        scene.sim_params().validate()?;
        r.validate(scene.numerics.dt)?;
        let dt = scene.numerics.dt;
        let source = Source::Scene {
            scene: Box::new(scene),
            origin,
        };
        (source, r, dt)
    };
    let sweep = live_sweep(&a, base, dt)?;
    if let Some(p) = &a.screenshot {
        // Found out now, not after the window has run its cycles.
        std::fs::File::create(p).map_err(|e| {
            anyhow::anyhow!("invalid --screenshot: cannot write {}: {e}", p.display())
        })?;
    }
    let config = RunnerConfig {
        source,
        threads: a.threads,
        frame_interval: 1.0 / 60.0,
        request: FrameRequest::GRAINS,
        paused: a.paused,
        steps_per_second: None,
        samples_per_cycle: SAMPLES_PER_CYCLE,
        sink: None,
        sweep,
    };
    let automation = Automation {
        screenshot: a.screenshot.clone(),
        after_cycles: a.after_cycles,
        bench_seconds: a.bench_seconds,
    };
    let renderer = if a.renderer == "glow" {
        eframe::Renderer::Glow
    } else {
        eframe::Renderer::Wgpu
    };
    crate::gui::run_native(config, recorder_factory(), automation, size, renderer)
}

/// The live sweep of `--amplitudes`/`--frequencies`, each step `base`
/// with its value and the cycle flags, checked against `dt`.
fn live_sweep(
    a: &ViewArgs,
    mut base: RheometerParams,
    dt: f64,
) -> anyhow::Result<Option<LiveSweep>> {
    let Some(sweep) = a.step_sweep.sweep() else {
        for (given, flag) in [
            (a.warmup_cycles.is_some(), "--warmup-cycles"),
            (a.cycles.is_some(), "--cycles"),
        ] {
            anyhow::ensure!(
                !given,
                "invalid {flag}: sets the cycles of each step of a sweep (--amplitudes, --frequencies); the panel shears without end otherwise"
            );
        }
        return Ok(None);
    };
    if let Some(k) = a.warmup_cycles {
        base.warmup_cycles = k;
    }
    if let Some(k) = a.cycles {
        base.cycles = k;
    }
    let steps = sweep.steps(&base, dt)?;
    // What the panel's rheometer takes (a value it refused mid-sweep would
    // be plotted with the moduli of the one before).
    for p in &steps {
        let (name, v, (lo, hi)) = match sweep.quantity {
            SweptQuantity::StrainAmplitude => {
                ("amplitudes", p.strain_amplitude, range::STRAIN_AMPLITUDE)
            }
            SweptQuantity::Frequency => (
                "frequencies",
                p.frequency,
                (
                    range::FREQUENCY.0,
                    range::FREQUENCY
                        .1
                        .min(1.0 / (dt * f64::from(p.samples_per_cycle))),
                ),
            ),
        };
        anyhow::ensure!(
            (lo..=hi).contains(&v),
            "invalid --{name}: the panel takes [{lo:e}, {hi:e}] (got {v:e})"
        );
    }
    Ok(Some(LiveSweep::new(sweep.quantity, steps)))
}

#[cfg(feature = "record")]
fn recorder_factory() -> Option<RecorderFactory> {
    Some(Box::new(|path: &std::path::Path| {
        let o = crate::record::RecordOptions {
            target: crate::record::Target::File(path.to_owned()),
            parameters: serde_json::json!({ "source": "granrheo view" }),
            ..Default::default()
        };
        crate::record::Recorder::start(o, 200).map(|r| Box::new(r) as Box<dyn crate::stream::Sink>)
    }))
}

#[cfg(not(feature = "record"))]
fn recorder_factory() -> Option<RecorderFactory> {
    None
}
