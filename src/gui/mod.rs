//! The live desktop panel (eframe/egui): a simulation thread streams grains,
//! force chains and samples; the panel draws them and sends the user's
//! changes back as commands.

pub mod app;
pub mod history;
pub mod plots;
pub mod view;

pub use app::{Automation, GranrheoApp, RecorderFactory};

use crate::stream::RunnerConfig;

/// Opens the window (`window_size` in points, drawn by `renderer`) and runs
/// until it is closed.
pub fn run_native(
    config: RunnerConfig,
    recorder: Option<RecorderFactory>,
    automation: Automation,
    window_size: [f32; 2],
    renderer: eframe::Renderer,
) -> anyhow::Result<()> {
    keep_freed_memory();
    give_the_rasteriser_the_free_cores(config.threads);
    let options = eframe::NativeOptions {
        viewport: eframe::egui::ViewportBuilder::default()
            .with_inner_size(window_size)
            .with_title("granrheo — oscillatory shear of frictional grains"),
        // Dithering costs a noise evaluation per pixel, which a software
        // renderer (llvmpipe on machines without a GPU) feels.
        dithering: false,
        renderer,
        ..Default::default()
    };
    eframe::run_native(
        "granrheo",
        options,
        Box::new(move |cc| {
            let mut app = GranrheoApp::new(&cc.egui_ctx, config, recorder, automation)?;
            app.clear_under_panels = true;
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| {
        anyhow::anyhow!(
            "the window could not be opened (no display? try `xvfb-run -a granrheo view …`): {e}"
        )
    })
}

/// Keeps large freed blocks in the heap. By default glibc serves blocks
/// above its mmap threshold with fresh mappings and returns them on free, so
/// the software renderer's per-frame vertex and upload buffers would come
/// back as zeroed pages every frame (page faults in 42 % of the UI thread's
/// samples under `perf`). The same as `MALLOC_MMAP_THRESHOLD_` and
/// `MALLOC_TRIM_THRESHOLD_` in the environment.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[allow(unsafe_code)]
fn keep_freed_memory() {
    // SAFETY: mallopt only changes the allocator's tuning parameters (it
    // takes the arena lock itself); no memory is touched.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 256 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 1 << 30);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn keep_freed_memory() {}

/// Mesa's software rasteriser (llvmpipe, on machines without a GPU) starts
/// one thread per core by default and then competes with the simulation for
/// its cores. So, unless the user set it, `LP_NUM_THREADS` is the cores the
/// simulation does not use (at least 1).
/// GPU drivers ignore it.
#[allow(unsafe_code)]
fn give_the_rasteriser_the_free_cores(sim_threads: usize) {
    if std::env::var_os("LP_NUM_THREADS").is_some() {
        return;
    }
    let cores = crate::sim::cores();
    let sim = if sim_threads == 0 { cores } else { sim_threads };
    let free = cores.saturating_sub(sim).max(1);
    // SAFETY: called before the window, the renderer and the simulation
    // thread exist; no other thread of ours reads the environment here.
    unsafe { std::env::set_var("LP_NUM_THREADS", free.to_string()) };
}
