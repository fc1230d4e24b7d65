//! The eframe app: controls on the left, plots and numbers on the right,
//! the packing in the middle. The app only talks to the simulation thread
//! through commands, events and the frame mailbox.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use eframe::egui::{self, Color32, Key, RichText};

use super::history::History;
use super::plots::{self, PlotState, Series};
use super::view::{self, ColorMode, ViewState};
use crate::protocol::preset::Preset;
use crate::stream::live::range;
use crate::stream::{Command, Frame, FrameRequest, RunState, RunnerConfig, SimHandle, Sink};

/// Makes a recorder for a path (the `record` front end, when built in).
pub type RecorderFactory = Box<dyn Fn(&Path) -> Result<Box<dyn Sink>, String>>;

/// Scripted behaviour for headless use: screenshots and UI benchmarks.
#[derive(Clone, Debug, Default)]
pub struct Automation {
    /// Save a screenshot here once `after_cycles` cycles completed, then close.
    pub screenshot: Option<PathBuf>,
    /// Cycles to wait for the screenshot.
    pub after_cycles: u64,
    /// Measure frames per second and throughput for this many seconds once
    /// running, print them as JSON, then close.
    pub bench_seconds: Option<f64>,
}

/// What the controls hold (the slider values being edited).
#[derive(Clone, Copy, Debug)]
struct Edit {
    pressure: f64,
    strain_amplitude: f64,
    frequency: f64,
    friction_coeff: f64,
    steps_per_second: f64,
    unlimited: bool,
    grains: usize,
    seed: u64,
}

impl Edit {
    /// P̂, γ0, f and μ; each change is a command.
    fn rheometer_sliders(&mut self, ui: &mut egui::Ui, cmds: &mut Vec<Command>) {
        let e = self;
        let r = ui.add(
            egui::Slider::new(&mut e.pressure, range::PRESSURE.0..=range::PRESSURE.1)
                .logarithmic(true)
                .text("Pressure P"),
        );
        if r.changed() {
            cmds.push(Command::SetPressure(e.pressure));
        }
        let r = ui.add(
            egui::Slider::new(
                &mut e.strain_amplitude,
                range::STRAIN_AMPLITUDE.0..=range::STRAIN_AMPLITUDE.1,
            )
            .logarithmic(true)
            .text("Amplitude γ0"),
        );
        if r.changed() {
            cmds.push(Command::SetStrainAmplitude(e.strain_amplitude));
        }
        let r = ui.add(
            egui::Slider::new(&mut e.frequency, range::FREQUENCY.0..=range::FREQUENCY.1)
                .logarithmic(true)
                .text("Frequency f"),
        );
        if r.changed() {
            cmds.push(Command::SetFrequency(e.frequency));
        }
        let r = ui.add(
            egui::Slider::new(&mut e.friction_coeff, 0.0..=2.0)
                .clamping(egui::SliderClamping::Never)
                .text("Friction μ"),
        );
        if r.changed() {
            cmds.push(Command::SetFriction(e.friction_coeff));
        }
    }

    /// Steps per second, or as fast as the machine goes.
    fn speed(&mut self, ui: &mut egui::Ui, cmds: &mut Vec<Command>) {
        let e = self;
        ui.label("Speed");
        let r = ui.checkbox(&mut e.unlimited, "as fast as possible");
        let r2 = ui.add_enabled(
            !e.unlimited,
            egui::Slider::new(&mut e.steps_per_second, 10.0..=1e6)
                .logarithmic(true)
                .text("steps/s"),
        );
        if r.changed() || r2.changed() {
            cmds.push(Command::SetSpeed(
                (!e.unlimited).then_some(e.steps_per_second),
            ));
        }
    }

    /// N and seed of a new packing, and the accuracy presets.
    fn packing(&mut self, ui: &mut egui::Ui, cmds: &mut Vec<Command>) {
        let e = self;
        ui.horizontal(|ui| {
            let l = ui.label("N");
            ui.add(egui::DragValue::new(&mut e.grains).range(4..=100_000))
                .labelled_by(l.id);
            let l = ui.label("seed");
            ui.add(egui::DragValue::new(&mut e.seed)).labelled_by(l.id);
        });
        if ui.button("reset with N and seed").clicked() {
            cmds.push(Command::Reset {
                grains: e.grains,
                seed: e.seed,
            });
        }
        // A preset sets N and f (its cycles matter to `granrheo run`; here
        // every cycle is shown).
        egui::ComboBox::from_label("preset")
            .selected_text("accuracy preset…")
            .show_ui(ui, |ui| {
                for p in Preset::ALL {
                    let label = format!("{}: {}", p.name(), p.summary());
                    if ui.selectable_label(false, label).clicked() {
                        let s = p.settings();
                        e.grains = s.grains;
                        e.frequency = s.frequency;
                        cmds.push(Command::SetFrequency(s.frequency));
                        cmds.push(Command::Reset {
                            grains: s.grains,
                            seed: e.seed,
                        });
                    }
                }
            });
    }
}

/// Which layers show, how grains are coloured, which chains are drawn.
fn layer_controls(ui: &mut egui::Ui, v: &mut ViewState) {
    ui.checkbox(&mut v.grains, "grains");
    ui.checkbox(&mut v.chains, "force chains");
    ui.checkbox(&mut v.walls, "walls");
    ui.checkbox(&mut v.orientation, "rotation marks");
    egui::ComboBox::from_label("colour")
        .selected_text(
            ColorMode::ALL
                .iter()
                .find(|(m, _)| *m == v.color_mode)
                .map_or("", |x| x.1),
        )
        .show_ui(ui, |ui| {
            for (m, label) in ColorMode::ALL {
                ui.selectable_value(&mut v.color_mode, m, label);
            }
        });
    ui.add(egui::Slider::new(&mut v.chain_threshold, 0.0..=3.0).text("chains above × mean |f_n|"));
    ui.add(egui::Slider::new(&mut v.chain_width, 0.5..=8.0).text("chain width (px)"));
    if ui.button("fit to window").clicked() {
        v.zoom = 1.0;
        v.pan = egui::Vec2::ZERO;
    }
}

#[derive(Debug)]
struct Bench {
    start: Instant,
    frames: u64,
    step0: u64,
}

/// The desktop panel.
pub struct GranrheoApp {
    sim: SimHandle,
    frame: Frame,
    /// Everything the plots show.
    pub history: History,
    view: ViewState,
    plots: PlotState,
    edit: Edit,
    sent_request: Option<FrameRequest>,
    fabric_open: bool,
    scenes: Vec<PathBuf>,
    checkpoint_path: String,
    record_path: String,
    recorder: Option<RecorderFactory>,
    frame_times: VecDeque<Instant>,
    frames_taken: u64,
    automation: Automation,
    screenshot_done: Arc<AtomicBool>,
    screenshot_requested: bool,
    bench: Option<Bench>,
    /// The JSON line a benchmark printed, for tests.
    pub bench_report: Option<String>,
    /// Leave the panels and the packing view unfilled and let the window's
    /// clear colour (the panel colour) show through: one full-window fill
    /// less for a software rasteriser. Set by the native window, whose clear
    /// colour this app sets; off in renders that clear to something else.
    pub clear_under_panels: bool,
}

impl std::fmt::Debug for GranrheoApp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GranrheoApp").finish_non_exhaustive()
    }
}

/// `assets/scenes/*.toml` next to the working directory or the crate: those
/// the live rheometer can run (a packing between walls; a scene of grains in
/// a periodic box is for `run --dump`, and would only fail here).
pub fn scene_files() -> Vec<PathBuf> {
    let mut out = Vec::new();
    for dir in [
        PathBuf::from("assets/scenes"),
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes"),
    ] {
        if let Ok(rd) = std::fs::read_dir(&dir) {
            for e in rd.flatten() {
                let p = e.path();
                let runnable =
                    || crate::protocol::scene::Scene::load(&p).is_ok_and(|sc| sc.has_walls());
                if p.extension().is_some_and(|x| x == "toml") && runnable() {
                    out.push(p);
                }
            }
            if !out.is_empty() {
                break;
            }
        }
    }
    out.sort();
    out
}

impl GranrheoApp {
    /// Starts the simulation thread with `config`; it wakes `ctx` for
    /// every new frame.
    pub fn new(
        ctx: &egui::Context,
        config: RunnerConfig,
        recorder: Option<RecorderFactory>,
        automation: Automation,
    ) -> std::io::Result<Self> {
        let wake = ctx.clone();
        let grains = match &config.source {
            crate::stream::Source::Scene { scene, .. } => scene.packing.map_or(1000, |p| p.grains),
            crate::stream::Source::World { world, .. } => world.n_grains(),
            crate::stream::Source::Checkpoint(_) => 1000,
        };
        let sim = crate::stream::spawn(config, Some(Box::new(move || wake.request_repaint())))?;
        Ok(Self {
            sim,
            frame: Frame::default(),
            history: History::default(),
            view: ViewState::default(),
            plots: PlotState::default(),
            edit: Edit {
                pressure: 1e-3,
                strain_amplitude: 1e-3,
                frequency: 1e-3,
                friction_coeff: 1.0,
                steps_per_second: 1e4,
                unlimited: true,
                grains,
                seed: 1,
            },
            sent_request: None,
            fabric_open: false,
            scenes: scene_files(),
            checkpoint_path: String::new(),
            record_path: "recordings/live.rrd".into(),
            recorder,
            frame_times: VecDeque::with_capacity(128),
            frames_taken: 0,
            automation,
            screenshot_done: Arc::new(AtomicBool::new(false)),
            screenshot_requested: false,
            bench: None,
            bench_report: None,
            clear_under_panels: false,
        })
    }

    /// Sends a command to the simulation.
    pub fn send(&self, c: Command) {
        self.sim.send(c);
    }

    /// The newest frame taken from the simulation.
    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    /// Frames taken from the mailbox so far.
    pub fn frames_taken(&self) -> u64 {
        self.frames_taken
    }

    /// UI frames per second over the last ~2 s.
    pub fn fps(&self) -> f64 {
        match (self.frame_times.front(), self.frame_times.back()) {
            (Some(a), Some(b)) if self.frame_times.len() > 1 => {
                let dt = b.duration_since(*a).as_secs_f64();
                if dt > 0.0 {
                    (self.frame_times.len() - 1) as f64 / dt
                } else {
                    0.0
                }
            }
            _ => 0.0,
        }
    }

    fn pull(&mut self) {
        while let Ok(e) = self.sim.events.try_recv() {
            if let crate::stream::Event::Controls(c) = &e {
                // Show what the simulation uses (a refused value snaps back).
                self.edit.pressure = c.pressure;
                self.edit.strain_amplitude = c.strain_amplitude;
                self.edit.frequency = c.frequency;
                self.edit.friction_coeff = c.friction_coeff;
                if let Some(s) = c.steps_per_second {
                    self.edit.steps_per_second = s;
                }
                self.edit.unlimited = c.steps_per_second.is_none();
            }
            if let crate::stream::Event::World { grains, .. } = &e {
                self.edit.grains = *grains;
            }
            self.history.apply(e);
        }
        if self.sim.frames.take(&mut self.frame) {
            self.frames_taken += 1;
        }
        let request = FrameRequest {
            chains: self.view.chains,
            network: self.view.color_mode.needs_network(),
            fabric: self.fabric_open,
        };
        if self.sent_request != Some(request) {
            self.sim.send(Command::SetFrameRequest(request));
            self.sent_request = Some(request);
        }
    }

    fn paused(&self) -> bool {
        self.history.controls.is_none_or(|c| c.paused)
    }

    fn toggle_pause(&self) {
        self.send(if self.paused() {
            Command::Resume
        } else {
            Command::Pause
        });
    }

    fn reset(&self) {
        self.send(Command::Reset {
            grains: self.edit.grains,
            seed: self.edit.seed,
        });
    }

    fn keyboard(&mut self, ctx: &egui::Context) {
        if ctx.egui_wants_keyboard_input() {
            return;
        }
        let (space, s, r) = ctx.input(|i| {
            (
                i.key_pressed(Key::Space),
                i.key_pressed(Key::S),
                i.key_pressed(Key::R),
            )
        });
        if space {
            self.toggle_pause();
        }
        if s {
            self.send(Command::Step(1));
        }
        if r {
            self.reset();
        }
    }

    fn automate(&mut self, ctx: &egui::Context) {
        if let Some(RunState::Failed(why)) = &self.history.state
            && (self.automation.screenshot.is_some() || self.automation.bench_seconds.is_some())
        {
            // Nobody is there to reset or load another packing: say why
            // and stop, as the command line does.
            let detail = self
                .history
                .messages
                .iter()
                .rev()
                .find(|m| m.starts_with("error"));
            errln!(
                "error: {}",
                detail.map_or(why.as_str(), |m| m.trim_start_matches("error: "))
            );
            if let Some(p) = &self.automation.screenshot {
                let _ = std::fs::remove_file(p);
            }
            std::process::exit(2);
        }
        if self.screenshot_done.load(Ordering::Relaxed)
            || self.bench_report.is_some() && self.automation.bench_seconds.is_some()
        {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            return;
        }
        if let Some(path) = &self.automation.screenshot
            && !self.screenshot_requested
            && self.history.cycles.len() as u64 >= self.automation.after_cycles
            && self.frames_taken > 0
        {
            self.screenshot_requested = true;
            self.screenshot(ctx, path.clone());
        }
        if let Some(secs) = self.automation.bench_seconds
            && self.history.state == Some(RunState::Running)
        {
            let b = self.bench.get_or_insert(Bench {
                start: Instant::now(),
                frames: 0,
                step0: self.history.step,
            });
            b.frames += 1;
            let dt = b.start.elapsed().as_secs_f64();
            if dt >= secs && self.bench_report.is_none() {
                let steps = self.history.step.saturating_sub(b.step0);
                let report = format!(
                    "{{\"seconds\": {dt:.2}, \"frames\": {}, \"fps\": {:.2}, \"grains\": {}, \"steps\": {steps}, \"grain_steps_per_second\": {:.4e}, \"frames_from_sim\": {}}}",
                    b.frames,
                    b.frames as f64 / dt,
                    self.history.grains,
                    self.history.grains as f64 * steps as f64 / dt,
                    self.frames_taken
                );
                outln!("{report}");
                self.bench_report = Some(report);
            }
            ctx.request_repaint();
        }
    }

    fn screenshot(&self, ctx: &egui::Context, path: PathBuf) {
        let done = self.screenshot_done.clone();
        let close = self.automation.screenshot.is_some();
        let repaint = ctx.clone();
        ctx.request_screenshot(move |img| {
            match save_png(&img, &path) {
                Ok(()) => errln!("screenshot written to {}", path.display()),
                Err(e) => errln!("error: screenshot {}: {e}", path.display()),
            }
            if close {
                done.store(true, Ordering::Relaxed);
            }
            repaint.request_repaint();
        });
    }

    /// Draws the whole app into `ui` (the eframe entry point calls this; so
    /// do the tests).
    pub fn show(&mut self, ui: &mut egui::Ui) {
        let now = Instant::now();
        if self.frame_times.len() == 120 {
            self.frame_times.pop_front();
        }
        self.frame_times.push_back(now);
        self.pull();
        let ctx = ui.ctx().clone();
        self.keyboard(&ctx);
        self.automate(&ctx);

        let mut panel_frame = egui::Frame::side_top_panel(ui.style());
        if self.clear_under_panels {
            panel_frame = panel_frame.fill(Color32::TRANSPARENT);
        }
        egui::Panel::top("bar")
            .frame(panel_frame)
            .show(ui, |ui| self.top_bar(ui));
        // The side panels' widths follow the window's, so that a narrower
        // window keeps room for the packing (content wider than that still
        // widens a panel: at 400 px the packing is drawn over the right one).
        let width = ui.available_width();
        egui::Panel::left("controls")
            .frame(panel_frame)
            .resizable(true)
            .default_size(270f32.min(0.25 * width))
            .max_size(0.4 * width)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.controls(ui));
            });
        egui::Panel::right("plots")
            .frame(panel_frame)
            .resizable(true)
            .default_size(430f32.min(0.4 * width))
            .max_size(0.5 * width)
            .show(ui, |ui| {
                let space = ui.available_height();
                egui::ScrollArea::vertical().show(ui, |ui| self.plots(ui, space));
            });
        // No panel fill under the view: it paints its own background, and
        // on a software renderer every filled pixel counts.
        self.view.fill_background = !self.clear_under_panels;
        egui::CentralPanel::default()
            .frame(egui::Frame::NONE)
            .show(ui, |ui| {
                view::show(ui, &self.frame, &mut self.view);
            });
    }

    fn top_bar(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.strong("granrheo");
            let state = match &self.history.state {
                Some(RunState::Preparing(m)) => format!("preparing: {m}"),
                Some(RunState::Running) => "running".into(),
                Some(RunState::Paused) => "paused".into(),
                Some(RunState::Failed(m)) => format!("failed: {m}"),
                None => "starting".into(),
            };
            ui.label(state);
            ui.separator();
            let label = if self.paused() { "resume" } else { "pause" };
            if ui.button(label).on_hover_text("space").clicked() {
                self.toggle_pause();
            }
            if ui.button("step").on_hover_text("s").clicked() {
                self.send(Command::Step(1));
            }
            if ui
                .button("reset")
                .on_hover_text("r: new packing with N and seed")
                .clicked()
            {
                self.reset();
            }
            ui.separator();
            if let Some(factory) = &self.recorder {
                if self.history.recording.is_some() {
                    if ui.button("stop recording").clicked() {
                        self.send(Command::StopRecording);
                    }
                } else {
                    ui.add(
                        egui::TextEdit::singleline(&mut self.record_path)
                            .desired_width(150.0)
                            .hint_text("file.rrd"),
                    )
                    .on_hover_text("recording file");
                    if ui.button("record").clicked() {
                        match factory(Path::new(&self.record_path)) {
                            Ok(sink) => self.send(Command::StartRecording(sink)),
                            Err(e) => self.history.messages.push_back(format!("error: {e}")),
                        }
                    }
                }
            }
            if ui.button("screenshot").clicked() {
                let path = PathBuf::from(format!("granrheo-screenshot-{}.png", self.frame.step));
                self.screenshot(ui.ctx(), path);
            }
            ui.separator();
            ui.label(format!("{:.0} fps", self.fps()));
        });
    }

    /// The side panel: rheometer settings, speed, packing, layers and the
    /// messages; every change is sent to the simulation thread as a command.
    fn controls(&mut self, ui: &mut egui::Ui) {
        ui.heading("Rheometer");
        let mut cmds = Vec::new();
        self.edit.rheometer_sliders(ui, &mut cmds);
        if let Some(c) = &self.history.controls {
            ui.label(
                RichText::new(format!(
                    "in use: P = {:.3e}, γ0 = {:.3e}, f = {:.3e}, μ = {:.3}",
                    c.pressure, c.strain_amplitude, c.frequency, c.friction_coeff
                ))
                .small(),
            );
        }
        ui.separator();
        self.edit.speed(ui, &mut cmds);
        ui.separator();
        ui.heading("Packing");
        self.edit.packing(ui, &mut cmds);
        self.load_controls(ui, &mut cmds);
        ui.separator();
        ui.heading("Layers");
        layer_controls(ui, &mut self.view);
        ui.separator();
        for m in &self.history.messages {
            let color = if m.starts_with("error") {
                Color32::RED
            } else {
                ui.visuals().text_color()
            };
            ui.label(RichText::new(m).small().color(color));
        }
        for c in cmds {
            self.sim.send(c);
        }
    }

    /// Loading a bundled scene or a checkpoint file.
    fn load_controls(&mut self, ui: &mut egui::Ui, cmds: &mut Vec<Command>) {
        egui::ComboBox::from_label("scene")
            .selected_text("load a scene…")
            .show_ui(ui, |ui| {
                for p in &self.scenes {
                    let name = p
                        .file_stem()
                        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
                    if ui.selectable_label(false, name).clicked() {
                        cmds.push(Command::LoadScene(p.clone()));
                    }
                }
            });
        ui.horizontal(|ui| {
            ui.add(
                egui::TextEdit::singleline(&mut self.checkpoint_path)
                    .desired_width(150.0)
                    .hint_text("packing.ckpt"),
            )
            .on_hover_text("checkpoint file");
            if ui.button("load").clicked() && !self.checkpoint_path.is_empty() {
                cmds.push(Command::LoadCheckpoint(PathBuf::from(
                    &self.checkpoint_path,
                )));
            }
        });
    }

    /// The plots, sized to share `space` (the panel's height) so that all
    /// of them show without scrolling from about 800 px up.
    fn plots(&mut self, ui: &mut egui::Ui, space: f32) {
        // What is not plot (numbers, headers, the plots' own controls and
        // keys) takes about 330 px; the loop gets the most of the rest.
        let room = (space - 330.0).max(0.0);
        let loop_height = (0.4 * room).clamp(140.0, 400.0);
        let series_height = (0.3 * room).clamp(100.0, 300.0);
        egui::CollapsingHeader::new("Numbers")
            .default_open(true)
            .show(ui, |ui| self.numbers(ui));
        egui::CollapsingHeader::new("Stress-strain loop")
            .default_open(true)
            .show(ui, |ui| {
                ui.horizontal(|ui| {
                    ui.checkbox(&mut self.plots.loop_normalised_strain, "γ/γ0");
                    ui.checkbox(&mut self.plots.loop_normalised_stress, "(σ - mean)/P");
                });
                plots::lissajous(ui, &self.history, &self.plots, loop_height);
            });
        egui::CollapsingHeader::new("Time series")
            .default_open(true)
            .show(ui, |ui| {
                egui::ComboBox::from_label("series")
                    .selected_text(
                        Series::ALL
                            .iter()
                            .find(|(s, _)| *s == self.plots.series)
                            .map_or("", |x| x.1),
                    )
                    .show_ui(ui, |ui| {
                        for (s, label) in Series::ALL {
                            ui.selectable_value(&mut self.plots.series, s, label);
                        }
                    });
                plots::time_series(ui, &self.history, &self.plots, series_height);
            });
        egui::CollapsingHeader::new("G', G'' per cycle")
            .default_open(true)
            .show(ui, |ui| {
                ui.checkbox(
                    &mut self.plots.fourier_moduli,
                    "first harmonics G'_1, G''_1",
                );
                plots::moduli(ui, &self.history, &self.plots, series_height);
            });
        if self.history.sweep_step.is_some() {
            egui::CollapsingHeader::new("Sweep: G', G'' per step")
                .default_open(true)
                .show(ui, |ui| plots::sweep(ui, &self.history, series_height));
        }
        let fabric = egui::CollapsingHeader::new("Fabric ζ_N(θ)")
            .default_open(false)
            .show(ui, |ui| plots::fabric(ui, &self.frame.zeta_n, loop_height));
        self.fabric_open = fabric.body_returned.is_some();
    }

    fn numbers(&self, ui: &mut egui::Ui) {
        let h = &self.history;
        let last = h.last();
        let m = h.samples_per_cycle.max(1);
        let cycle_pos = last.map_or(0.0, |s| s.phase / std::f64::consts::TAU);
        let (g1, g2) = h
            .cycles
            .back()
            .map_or((f64::NAN, f64::NAN), |c| (c.moduli.storage, c.moduli.loss));
        // Two quantities a row: the plots below then fit a 900 px window
        // without scrolling.
        egui::Grid::new("numbers")
            .num_columns(4)
            .spacing([10.0, 2.0])
            .show(ui, |ui| {
                let mut row = |pairs: [(&str, String); 2]| {
                    for (k, v) in pairs {
                        ui.label(RichText::new(k).weak());
                        ui.label(v);
                    }
                    ui.end_row();
                };
                row([
                    ("N", format!("{}", h.grains)),
                    ("t", format!("{:.1}", last.map_or(0.0, |s| s.time))),
                ]);
                row([
                    ("cycle", format!("{cycle_pos:.2}")),
                    ("samples/cycle", format!("{m}")),
                ]);
                row([
                    (
                        "φ",
                        format!("{:.4}", last.map_or(f64::NAN, |s| s.packing_fraction)),
                    ),
                    (
                        "z",
                        format!("{:.3}", last.map_or(f64::NAN, |s| s.coordination)),
                    ),
                ]);
                row([
                    (
                        "P_wall",
                        format!(
                            "{:.4e}",
                            last.map_or(f64::NAN, |s| 0.5
                                * (s.wall_pressure_bottom + s.wall_pressure_top))
                        ),
                    ),
                    ("grain-steps/s", format!("{:.3e}", h.grain_steps_per_second)),
                ]);
                row([
                    ("G' (last cycle)", format!("{g1:.4e}")),
                    ("G''", format!("{g2:.4e}")),
                ]);
            });
        ui.label(
            RichText::new(format!(
                "drawn: {} grains, {} chains · source: {}",
                self.view.drawn.0, self.view.drawn.1, h.source
            ))
            .small(),
        );
    }
}

impl eframe::App for GranrheoApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.show(ui);
    }

    fn clear_color(&self, visuals: &egui::Visuals) -> [f32; 4] {
        visuals.panel_fill.to_normalized_gamma_f32()
    }
}

/// Writes an egui image as PNG.
pub fn save_png(img: &egui::ColorImage, path: &Path) -> Result<(), String> {
    if let Some(dir) = path.parent()
        && !dir.as_os_str().is_empty()
    {
        std::fs::create_dir_all(dir).map_err(|e| e.to_string())?;
    }
    let [w, h] = img.size;
    let rgba: Vec<u8> = img
        .pixels
        .iter()
        .flat_map(|c| c.to_srgba_unmultiplied())
        .collect();
    let buf = image::RgbaImage::from_raw(w as u32, h as u32, rgba)
        .ok_or_else(|| "image size mismatch".to_owned())?;
    buf.save(path).map_err(|e| e.to_string())
}
