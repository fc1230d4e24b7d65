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
