//! Rerun recordings: a recorder thread owns a `RecordingStream` (file,
//! spawned viewer, remote viewer, or an in-process gRPC server for the web
//! viewer) and logs what the simulation thread hands it through the
//! [`Sink`] trait, so a slow sink never stalls the step loop. Entity layout
//! and blueprint in [`layout`].

pub mod layout;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::thread::JoinHandle;

use crossbeam_channel::{Receiver, Sender};
use rerun::{
    AnnotationContext, AnyValues, LineStrips2D, Points2D, RecordingStream, Rgba32, Scalars,
    SeriesLines, TextDocument,
};

use crate::protocol::fabric::Fabric;
use crate::protocol::rheometer::Sample;
use crate::stream::{Controls, Frame, FrameRequest, LiveCycle, Sink, palette};
use layout::class;

/// Where the recording goes.
#[derive(Clone, Debug, PartialEq)]
pub enum Target {
    /// An `.rrd` file (finalised with its footer when the recorder ends).
    File(PathBuf),
    /// A viewer started from `rerun` on PATH.
    Spawn,
    /// A running viewer or server at a `rerun+http://…/proxy` URL.
    Connect(String),
    /// An in-process gRPC server (for the web viewer).
    Serve {
        /// Address to bind it to (loopback unless the user exposes it).
        bind: String,
        /// gRPC port.
        grpc_port: u16,
        /// Memory the server may buffer for late viewers, bytes.
        memory_limit: u64,
    },
}

/// What to record.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordOptions {
    /// The destination.
    pub target: Target,
    /// Frames per cycle (taken at sample phases; must divide M).
    pub frames_per_cycle: u32,
    /// Record frames only in the last K cycles of a run of known length
    /// (`None`: all cycles). Scalars are always recorded.
    pub frames_from_cycle: Option<u64>,
    /// Force chains in frames.
    pub chains: bool,
    /// Rattler flags (grains coloured as rattlers).
    pub network: bool,
    /// Instantaneous fabric per frame.
    pub fabric_frames: bool,
    /// Fixed recording id (reproducible files) instead of a random one.
    pub recording_id: Option<String>,
    /// The run's parameters, logged as a JSON document and properties.
    pub parameters: serde_json::Value,
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self {
            target: Target::File(PathBuf::from("recordings/run.rrd")),
            frames_per_cycle: 20,
            frames_from_cycle: None,
            chains: true,
            network: false,
            fabric_frames: false,
            recording_id: None,
            parameters: serde_json::Value::Null,
        }
    }
}

/// The application id of every granrheo recording.
pub const APP_ID: &str = "granrheo";

enum Msg {
    Controls(Controls, f64),
    Frame(Box<Frame>),
    Sample(u64, Sample),
    Cycle(LiveCycle),
    Fabric(f64, Box<Fabric>),
    Parameters(Box<serde_json::Value>),
    Finish,
}

/// Counts shared with the recorder thread.
#[derive(Debug, Default)]
struct Counters {
    frames_in_flight: AtomicUsize,
    frames_logged: AtomicU64,
    frames_dropped: AtomicU64,
    samples_logged: AtomicU64,
    errors: AtomicU64,
}

/// Frames allowed to wait for the recorder before new ones are dropped
/// (samples are never dropped).
const MAX_FRAMES_IN_FLIGHT: usize = 64;

/// The simulation side of a recording; implements [`Sink`].
#[derive(Debug)]
pub struct Recorder {
    tx: Sender<Msg>,
    thread: Option<JoinHandle<Result<(), String>>>,
    counters: Arc<Counters>,
    options: RecordOptions,
    description: String,
}

impl std::fmt::Debug for Msg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Msg::Controls(..) => "Controls",
            Msg::Frame(_) => "Frame",
            Msg::Sample(..) => "Sample",
            Msg::Cycle(..) => "Cycle",
            Msg::Fabric(..) => "Fabric",
            Msg::Parameters(_) => "Parameters",
            Msg::Finish => "Finish",
        })
    }
}

fn open_stream(options: &RecordOptions) -> Result<RecordingStream, String> {
    // Active, not only default: a live viewer would otherwise keep its
    // automatic layout.
    let mut b = rerun::RecordingStreamBuilder::new(APP_ID).with_blueprint(layout::blueprint());
    if let Some(id) = &options.recording_id {
        b = b.recording_id(id.clone());
    }
    let rec = match &options.target {
        Target::File(path) => {
            if let Some(dir) = path.parent()
                && !dir.as_os_str().is_empty()
            {
                std::fs::create_dir_all(dir)
                    .map_err(|e| format!("creating {}: {e}", dir.display()))?;
            }
            b.save(path)
                .map_err(|e| format!("{}: {e}", path.display()))?
        }
        Target::Spawn => b
            .spawn()
            .map_err(|e| format!("spawning the viewer (`rerun` must be on PATH): {e}"))?,
        Target::Connect(url) => b
            .connect_grpc_opts(url.clone())
            .map_err(|e| format!("connecting to {url}: {e}"))?,
        Target::Serve {
            bind,
            grpc_port,
            memory_limit,
        } => b
            .serve_grpc_opts(
                bind.as_str(),
                *grpc_port,
                rerun::ServerOptions {
                    memory_limit: rerun::MemoryLimit::from_bytes(*memory_limit),
                    ..Default::default()
                },
            )
            .map_err(|e| format!("serving gRPC on {bind}:{grpc_port}: {e}"))?,
    };
    if options.recording_id.is_some() {
        rec.set_log_time_enabled(false);
    }
    Ok(rec)
}

impl Recorder {
    /// Opens the destination and starts the recorder thread. `samples_per_cycle`
    /// is the run's M (frames are taken every M/F samples).
    pub fn start(options: RecordOptions, samples_per_cycle: u32) -> Result<Self, String> {
        let f = options.frames_per_cycle;
        if f == 0 || !samples_per_cycle.is_multiple_of(f) {
            return Err(format!(
                "invalid --frames-per-cycle: must divide the samples per cycle {samples_per_cycle} (got {f})"
            ));
        }
        let rec = open_stream(&options)?;
        let description = match &options.target {
            Target::File(p) => p.display().to_string(),
            Target::Spawn => "a spawned viewer".into(),
            Target::Connect(u) => u.clone(),
            Target::Serve {
                bind, grpc_port, ..
            } => {
                format!("rerun+http://{bind}:{grpc_port}/proxy")
            }
        };
        let (tx, rx) = crossbeam_channel::unbounded();
        let counters = Arc::new(Counters::default());
        let c = counters.clone();
        let opts = options.clone();
        let thread = std::thread::Builder::new()
            .name("granrheo-recorder".into())
            .spawn(move || record_loop(rec, rx, &c, &opts))
            .map_err(|e| format!("starting the recorder thread: {e}"))?;
        Ok(Self {
            tx,
            thread: Some(thread),
            counters,
            options,
            description,
        })
    }

    /// Logs the fabric measured at `phase` (fraction of a cycle).
    pub fn log_fabric(&mut self, phase: f64, fabric: &Fabric) {
        let _ = self.tx.send(Msg::Fabric(phase, Box::new(fabric.clone())));
    }

    /// Frames taken, dropped (recorder behind) so far.
    pub fn frame_counts(&self) -> (u64, u64) {
        (
            self.counters.frames_logged.load(Ordering::Relaxed),
            self.counters.frames_dropped.load(Ordering::Relaxed),
        )
    }

    fn close(&mut self) -> Result<(), String> {
        let Some(t) = self.thread.take() else {
            return Ok(());
        };
        let _ = self.tx.send(Msg::Finish);
        t.join()
            .map_err(|_| "the recorder thread panicked".to_owned())?
    }

    /// Whether frames of cycle `cycle` are recorded.
    pub fn records_cycle(&self, cycle: u64) -> bool {
        self.options.frames_from_cycle.is_none_or(|c0| cycle >= c0)
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // Finalise the file even on an early return.
        let _ = self.close();
    }
}

impl Sink for Recorder {
    fn request(&self) -> FrameRequest {
        FrameRequest {
            chains: self.options.chains,
            network: self.options.network,
            fabric: self.options.fabric_frames,
        }
    }

    fn frames_per_cycle(&self) -> u32 {
        self.options.frames_per_cycle
    }

    fn cycles_with_frames(&self, total: u64) -> u64 {
        total - self.options.frames_from_cycle.map_or(0, |c0| c0.min(total))
    }

    fn controls(&mut self, controls: &Controls, time: f64) {
        let _ = self.tx.send(Msg::Controls(*controls, time));
    }

    fn frame(&mut self, frame: &Frame) {
        let cycle = (frame.phase / std::f64::consts::TAU).floor().max(0.0) as u64;
        if !self.records_cycle(cycle) {
            return;
        }
        if self.counters.frames_in_flight.load(Ordering::Relaxed) >= MAX_FRAMES_IN_FLIGHT {
            self.counters.frames_dropped.fetch_add(1, Ordering::Relaxed);
            return;
        }
        self.counters
            .frames_in_flight
            .fetch_add(1, Ordering::Relaxed);
        let _ = self.tx.send(Msg::Frame(Box::new(frame.clone())));
    }

    fn sample(&mut self, step: u64, sample: &Sample) {
        let _ = self.tx.send(Msg::Sample(step, *sample));
    }

    fn cycle(&mut self, cycle: &LiveCycle) {
        let _ = self.tx.send(Msg::Cycle(*cycle));
    }

    fn fabric(&mut self, phase: f64, fabric: &Fabric) {
        self.log_fabric(phase, fabric);
    }

    fn run_parameters(&mut self, parameters: &serde_json::Value) {
        // What the front end said (e.g. its scene) wins over the simulation
        // thread's view of the same key.
        let mut merged = parameters.clone();
        if let (serde_json::Value::Object(m), serde_json::Value::Object(own)) =
            (&mut merged, &self.options.parameters)
        {
            for (k, v) in own {
                m.insert(k.clone(), v.clone());
            }
        }
        let _ = self.tx.send(Msg::Parameters(Box::new(merged)));
    }

    fn describe(&self) -> String {
        self.description.clone()
    }

    fn finish(mut self: Box<Self>) -> Result<String, String> {
        self.close()?;
        let (logged, dropped) = self.frame_counts();
        let samples = self.counters.samples_logged.load(Ordering::Relaxed);
        let size = match &self.options.target {
            Target::File(p) => std::fs::metadata(p)
                .map(|m| format!(", {:.2} MB", m.len() as f64 / 1e6))
                .unwrap_or_default(),
            _ => String::new(),
        };
        Ok(format!(
            "recording {} finalised: {logged} frames ({dropped} dropped), {samples} samples{size}",
            self.description
        ))
    }
}

struct State {
    radii_logged_for: usize,
    loop_points: Vec<[f32; 2]>,
    loop_cycle: u32,
    /// (step, t, Ωt, γ, σ_xy) of the current cycle's samples.
    loop_raw: Vec<RawSample>,
    prev_cycle: u32,
    prev_raw: Vec<RawSample>,
    last_time: f64,
    last_step: u64,
    last_phase: f64,
}

/// (step, t, Ωt, γ, σ_xy) of a sample, kept until its cycle's mean stress
/// is known.
type RawSample = (u64, f64, f64, f64, f64);

/// How long the end of a recording waits for a viewer to take what is left.
const VIEWER_FLUSH_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

fn record_loop(
    rec: RecordingStream,
    rx: Receiver<Msg>,
    counters: &Counters,
    options: &RecordOptions,
) -> Result<(), String> {
    let mut st = State {
        radii_logged_for: usize::MAX,
        loop_points: Vec::new(),
        loop_cycle: 0,
        loop_raw: Vec::new(),
        prev_cycle: u32::MAX,
        prev_raw: Vec::new(),
        last_time: 0.0,
        last_step: 0,
        last_phase: 0.0,
    };
    let mut first_error: Option<String> = None;
    let mut note = |r: Result<(), String>| {
        if let Err(e) = r {
            counters.errors.fetch_add(1, Ordering::Relaxed);
            if first_error.is_none() {
                first_error = Some(e);
            }
        }
    };
    note(log_statics(&rec, options));
    while let Ok(msg) = rx.recv() {
        match msg {
            Msg::Finish => break,
            Msg::Controls(c, t) => {
                let _ = t;
                note(log_controls(&rec, &c, &st));
            }
            Msg::Frame(f) => {
                counters.frames_in_flight.fetch_sub(1, Ordering::Relaxed);
                note(log_frame(&rec, &f, &mut st));
                counters.frames_logged.fetch_add(1, Ordering::Relaxed);
            }
            Msg::Sample(step, s) => {
                note(log_sample(&rec, step, &s, &mut st));
                counters.samples_logged.fetch_add(1, Ordering::Relaxed);
            }
            Msg::Cycle(c) => note(log_cycle(&rec, &c, &mut st)),
            Msg::Fabric(phase, f) => note(log_fabric(&rec, phase, &f, &st)),
            Msg::Parameters(p) => note(log_parameters(&rec, &p)),
        }
    }
    match &options.target {
        // A viewer that is not there (or went away) would keep the flush,
        // and the process, waiting for ever, Ctrl-C or not.
        Target::Connect(_) | Target::Spawn => {
            if let Err(e) = rec.flush_with_timeout(VIEWER_FLUSH_TIMEOUT) {
                // Dropping the stream would join its sender thread, which
                // waits for the viewer for ever: let it go with the process.
                std::mem::forget(rec);
                return Err(format!(
                    "the viewer did not take the data within {} s: {e}",
                    VIEWER_FLUSH_TIMEOUT.as_secs()
                ));
            }
        }
        _ => rec.flush_blocking().map_err(|e| format!("flushing: {e}"))?,
    }
    rec.disconnect();
    drop(rec);
    match first_error {
        Some(e) => Err(format!(
            "{} logging errors, the first: {e}",
            counters.errors.load(Ordering::Relaxed)
        )),
        None => Ok(()),
    }
}

/// The run's parameters as a Markdown table, nested keys joined by dots
/// (`material.friction_coeff`), for the viewer's text view.
fn parameters_table(v: &serde_json::Value) -> String {
    fn rows(prefix: &str, v: &serde_json::Value, out: &mut Vec<(String, String)>) {
        match v {
            serde_json::Value::Object(map) => {
                for (k, v) in map {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    rows(&key, v, out);
                }
            }
            serde_json::Value::String(s) => out.push((prefix.to_owned(), s.clone())),
            other => out.push((prefix.to_owned(), other.to_string())),
        }
    }
    let mut list = Vec::new();
    rows("", v, &mut list);
    let mut text = String::from("| parameter | value |\n| --- | --- |\n");
    for (k, v) in list {
        text.push_str(&format!("| `{k}` | {} |\n", v.replace('|', "\\|")));
    }
    text
}

/// The panel's colours (`stream::palette`).
fn rgb([r, g, b]: palette::Rgb) -> Rgba32 {
    Rgba32::from_rgb(r, g, b)
}

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

fn log_statics(rec: &RecordingStream, options: &RecordOptions) -> Result<(), String> {
    rec.log_static(
        "packing",
        &AnnotationContext::new([
            (class::SMALL, "small grain", rgb(palette::SMALL_GRAIN)),
            (class::LARGE, "large grain", rgb(palette::LARGE_GRAIN)),
            (class::CHAIN, "force chain", rgb(palette::CHAIN)),
            (class::SLIDING, "sliding contact", rgb(palette::SLIDING)),
            (class::WALL, "wall disk", rgb(palette::WALL_DISK)),
            (class::RATTLER, "rattler", rgb(palette::RATTLER)),
        ]),
    )
    .map_err(err)?;
    log_parameters(rec, &options.parameters)?;
    rec.log_static(
        format!("{}/sigma_tilde", layout::SERIES),
        &SeriesLines::new().with_names(["σ̃ (σ_xy − cycle mean)"]),
    )
    .map_err(err)?;
    for (path, name) in layout::SCALARS {
        rec.log_static(
            format!("{}/{path}", layout::SERIES),
            &SeriesLines::new().with_names([name]),
        )
        .map_err(err)?;
    }
    for (path, name, color) in [
        ("storage", "G′", [30, 90, 200]),
        ("loss", "G″", [220, 110, 20]),
        ("storage_fourier", "G′₁", [90, 140, 230]),
        ("loss_fourier", "G″₁", [240, 160, 80]),
        ("i3_over_i1", "I₃/I₁", [80, 80, 80]),
    ] {
        rec.log_static(
            format!("{}/{path}", layout::MODULI),
            &rerun::SeriesPoints::new()
                .with_names([name])
                .with_colors([color]),
        )
        .map_err(err)?;
    }
    Ok(())
}

/// Thousandths of a cycle in the `phase` timeline.
pub const PHASE_STEPS_PER_CYCLE: i64 = 1000;

/// The `cycle` and `phase` timeline values of the drive's phase Ωt: cycle
/// ⌊Ωt/2π⌋ and the phase within it in thousandths of a cycle, rounded
/// together so a sample at an exact phase 2πk/M never lands one tick early.
pub fn cycle_and_phase(phase: f64) -> (i64, i64) {
    let ticks =
        (phase.max(0.0) / std::f64::consts::TAU * PHASE_STEPS_PER_CYCLE as f64).round() as i64;
    (
        ticks.div_euclid(PHASE_STEPS_PER_CYCLE),
        ticks.rem_euclid(PHASE_STEPS_PER_CYCLE),
    )
}

/// The run's parameters as the `run/parameters` table and the recording
/// property `parameters` (a later call replaces both).
fn log_parameters(rec: &RecordingStream, parameters: &serde_json::Value) -> Result<(), String> {
    let text = parameters_table(parameters);
    rec.log_static(
        layout::PARAMETERS,
        &TextDocument::new(text).with_media_type(rerun::MediaType::markdown()),
    )
    .map_err(err)?;
    if let serde_json::Value::Object(map) = parameters {
        let mut props = AnyValues::default();
        for (k, v) in map {
            let s = match v {
                serde_json::Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            let field = rerun::external::re_types_core::ComponentIdentifier::try_new(k)
                .map_err(|e| format!("property {k}: {e}"))?;
            props = props.with_component::<rerun::components::Text>(field, [s]);
        }
        rec.send_property("parameters", &props).map_err(err)?;
    }
    Ok(())
}

fn set_time(rec: &RecordingStream, step: u64, time: f64, phase: f64) {
    rec.set_time_sequence("step", step as i64);
    rec.set_duration_secs("sim_time", time.max(0.0));
    let (cycle, in_cycle) = cycle_and_phase(phase);
    rec.set_time_sequence("cycle", cycle);
    rec.set_time_sequence("phase", in_cycle);
}

fn log_controls(rec: &RecordingStream, c: &Controls, st: &State) -> Result<(), String> {
    set_time(rec, st.last_step, st.last_time, st.last_phase);
    for (k, v) in [
        ("pressure", c.pressure),
        ("strain_amplitude", c.strain_amplitude),
        ("frequency", c.frequency),
        ("friction_coeff", c.friction_coeff),
    ] {
        rec.log(format!("controls/{k}"), &Scalars::single(v))
            .map_err(err)?;
    }
    Ok(())
}

fn log_frame(rec: &RecordingStream, f: &Frame, st: &mut State) -> Result<(), String> {
    set_time(rec, f.step, f.time, f.phase);
    let n = f.positions.len();
    if st.radii_logged_for != n {
        let r_max = f.radii.iter().copied().fold(0.0, f32::max);
        rec.log_static(
            layout::GRAINS,
            &Points2D::update_fields()
                .with_radii(f.radii.iter().copied())
                .with_class_ids(f.radii.iter().map(|&r| {
                    if r >= 0.85 * r_max {
                        class::LARGE
                    } else {
                        class::SMALL
                    }
                })),
        )
        .map_err(err)?;
        st.radii_logged_for = n;
    }
    let mut grains = Points2D::update_fields().with_positions(f.positions.iter().copied());
    if !f.rattler.is_empty() {
        let r_max = f.radii.iter().copied().fold(0.0, f32::max);
        grains = grains.with_class_ids(f.rattler.iter().zip(&f.radii).map(|(&rat, &r)| {
            if rat {
                class::RATTLER
            } else if r >= 0.85 * r_max {
                class::LARGE
            } else {
                class::SMALL
            }
        }));
    }
    rec.log(layout::GRAINS, &grains).map_err(err)?;
    rec.log(
        layout::GRAINS,
        &AnyValues::default()
            .with_component::<rerun::components::Scalar>(
                "angle",
                f.angles.iter().map(|&a| f64::from(a)),
            )
            .with_component::<rerun::components::Scalar>(
                "omega",
                f.omegas.iter().map(|&w| f64::from(w)),
            ),
    )
    .map_err(err)?;
    if f.wall_y[0].is_finite() {
        let nw = f.wall_base_x.len() / 2;
        let lx = f.lx as f32;
        let pts: Vec<[f32; 2]> = f
            .wall_base_x
            .iter()
            .enumerate()
            .map(|(k, &bx)| {
                let side = usize::from(k >= nw);
                let mut x = bx + f.wall_x[side] as f32;
                x -= lx * (x / lx).floor();
                [x, f.wall_y[side] as f32]
            })
            .collect();
        rec.log(
            layout::WALLS,
            &Points2D::new(pts)
                .with_radii([0.5 * f.wall_disk_diameter as f32])
                .with_class_ids([class::WALL])
                .with_show_labels(false),
        )
        .map_err(err)?;
        let (y0, y1) = (f.wall_y[0] as f32, f.wall_y[1] as f32);
        rec.log(
            layout::BOX,
            &LineStrips2D::new([[[0.0, y0], [0.0, y1]], [[lx, y0], [lx, y1]]])
                .with_radii([0.02])
                .with_colors([Rgba32::from_rgb(60, 60, 60)]),
        )
        .map_err(err)?;
    }
    if f.request.is_some_and(|r| r.chains) {
        let mean = f.mean_normal_force.max(f32::MIN_POSITIVE);
        rec.log(
            layout::CHAINS,
            &LineStrips2D::new(f.chains.iter().map(|c| [c.from, c.to]))
                .with_radii(
                    f.chains
                        .iter()
                        .map(|c| (0.08 * c.normal_force / mean).clamp(0.005, 0.4)),
                )
                .with_class_ids(f.chains.iter().map(|c| {
                    if c.sliding {
                        class::SLIDING
                    } else {
                        class::CHAIN
                    }
                }))
                .with_show_labels(false)
                // Over the grains (points default to a higher order).
                .with_draw_order(40.0),
        )
        .map_err(err)?;
        rec.log(layout::CHAINS, &chain_values(&f.chains))
            .map_err(err)?;
    }
    if !f.zeta_n.is_empty() {
        rec.log(format!("{}/now", layout::FABRIC), &polar(&f.zeta_n))
            .map_err(err)?;
    }
    Ok(())
}

/// The contact data of the chain strips, instance by instance: the strip
/// radius is a display choice, these are the numbers (docs/outputs.md).
fn chain_values(chains: &[crate::stream::Chain]) -> AnyValues {
    use rerun::external::arrow::array::{BooleanArray, Float32Array, UInt32Array};
    let f32s = |v: fn(&crate::stream::Chain) -> f32| {
        std::sync::Arc::new(Float32Array::from_iter_values(chains.iter().map(v)))
    };
    let u32s = |v: fn(&crate::stream::Chain) -> u32| {
        std::sync::Arc::new(UInt32Array::from_iter_values(chains.iter().map(v)))
    };
    AnyValues::default()
        .with_component_from_data("normal_force", f32s(|c| c.normal_force))
        .with_component_from_data("tangential_force", f32s(|c| c.tangential_force))
        .with_component_from_data("i", u32s(|c| c.i))
        .with_component_from_data("j", u32s(|c| c.j))
        .with_component_from_data(
            "sliding",
            std::sync::Arc::new(
                chains
                    .iter()
                    .map(|c| Some(c.sliding))
                    .collect::<BooleanArray>(),
            ),
        )
}

fn polar(zeta: &[f64]) -> LineStrips2D {
    let n = zeta.len();
    let strip: Vec<[f32; 2]> = (0..=n)
        .map(|k| {
            let th = std::f64::consts::TAU * (k as f64 + 0.5) / n as f64;
            let r = zeta[k % n];
            [(r * th.cos()) as f32, (r * th.sin()) as f32]
        })
        .collect();
    LineStrips2D::new([strip]).with_radii([0.002])
}

fn log_sample(rec: &RecordingStream, step: u64, s: &Sample, st: &mut State) -> Result<(), String> {
    set_time(rec, step, s.time, s.phase);
    st.last_step = step;
    st.last_time = s.time;
    st.last_phase = s.phase;
    let values = [
        s.stress_xy,
        s.stress_xx,
        s.stress_yy,
        s.coupled_stress,
        s.strain,
        s.height,
        s.packing_fraction,
        s.coordination,
        s.non_rattlers,
        s.sliding_fraction,
        s.wall_pressure_bottom,
        s.wall_pressure_top,
        s.kinetic_energy,
        s.elastic_energy,
    ];
    for ((path, _), v) in layout::SCALARS.iter().zip(values) {
        rec.log(format!("{}/{path}", layout::SERIES), &Scalars::single(v))
            .map_err(err)?;
    }
    // The loop of the current cycle, drawn when it completes.
    if s.cycle != st.loop_cycle {
        std::mem::swap(&mut st.loop_raw, &mut st.prev_raw);
        st.prev_cycle = st.loop_cycle;
        st.loop_raw.clear();
        st.loop_cycle = s.cycle;
    }
    st.loop_raw
        .push((step, s.time, s.phase, s.strain, s.stress_xy));
    Ok(())
}

fn log_cycle(rec: &RecordingStream, c: &LiveCycle, st: &mut State) -> Result<(), String> {
    set_time(rec, st.last_step, st.last_time, st.last_phase);
    for (path, v) in [
        ("storage", c.moduli.storage),
        ("loss", c.moduli.loss),
        ("storage_fourier", c.moduli.storage_fourier),
        ("loss_fourier", c.moduli.loss_fourier),
        ("i3_over_i1", c.moduli.i3_over_i1),
    ] {
        rec.log(format!("{}/{path}", layout::MODULI), &Scalars::single(v))
            .map_err(err)?;
    }
    // Live runs end a cycle with its last sample, measured runs with the
    // next cycle's first.
    let raw = if u64::from(st.loop_cycle) == c.cycle {
        &st.loop_raw
    } else if u64::from(st.prev_cycle) == c.cycle {
        &st.prev_raw
    } else {
        return Ok(());
    };
    if !raw.is_empty() {
        // Both axes in [−1, 1], so the loop's shape shows in a 2D view:
        // γ/γ0 against σ̃/max|σ̃|.
        let mean = c.moduli.mean_stress;
        let peak = raw
            .iter()
            .map(|&(_, _, _, _, s)| (s - mean).abs())
            .fold(0.0, f64::max)
            .max(f64::MIN_POSITIVE);
        st.loop_points.clear();
        st.loop_points.extend(
            raw.iter().map(|&(_, _, _, g, s)| {
                [(g / c.strain_amplitude) as f32, ((s - mean) / peak) as f32]
            }),
        );
        if let Some(&first) = st.loop_points.first() {
            st.loop_points.push(first);
        }
        // σ̃ = σ − cycle mean is known only now: the cycle's samples are
        // sent as columns at their own times.
        let steps = rerun::TimeColumn::new_sequence("step", raw.iter().map(|r| r.0 as i64));
        let times =
            rerun::TimeColumn::new_duration_secs("sim_time", raw.iter().map(|r| r.1.max(0.0)));
        let cycles =
            rerun::TimeColumn::new_sequence("cycle", raw.iter().map(|r| cycle_and_phase(r.2).0));
        let phases =
            rerun::TimeColumn::new_sequence("phase", raw.iter().map(|r| cycle_and_phase(r.2).1));
        rec.send_columns(
            format!("{}/sigma_tilde", layout::SERIES),
            [steps, times, cycles, phases],
            Scalars::new(raw.iter().map(|r| r.4 - mean))
                .columns_of_unit_batches()
                .map_err(err)?,
        )
        .map_err(err)?;
        rec.log(
            // Numbered from 0, as in the CSV files.
            format!("{}/cycle_{:04}", layout::LISSAJOUS, c.cycle),
            &LineStrips2D::new([st.loop_points.clone()])
                .with_radii([0.004])
                .with_colors([Rgba32::from_rgb(200, 40, 40)]),
        )
        .map_err(err)?;
    }
    Ok(())
}

fn log_fabric(rec: &RecordingStream, phase: f64, f: &Fabric, st: &State) -> Result<(), String> {
    set_time(rec, st.last_step, st.last_time, st.last_phase);
    rec.log(
        format!("{}/phase_{phase:.3}", layout::FABRIC),
        &polar(&f.zeta_n),
    )
    .map_err(err)?;
    rec.log(
        format!("{}/phase_{phase:.3}", layout::FABRIC),
        &AnyValues::default()
            .with_component::<rerun::components::Scalar>("a", [f.a])
            .with_component::<rerun::components::Scalar>("b", [f.b])
            .with_component::<rerun::components::Scalar>("c", [f.c]),
    )
    .map_err(err)
}

#[cfg(test)]
mod tests {
    #[test]
    fn sample_phases_land_on_their_cycle_and_thousandth() {
        use std::f64::consts::TAU;
        let m = 200u32;
        for cycle in [0u32, 1, 7, 123] {
            for k in 0..m {
                // The phase as the rheometer accumulates it: step by step,
                // so it is off the exact 2π(c + k/M) by rounding.
                let exact = TAU * (f64::from(cycle) + f64::from(k) / f64::from(m));
                for phase in [exact, exact * (1.0 + 1e-15), exact * (1.0 - 1e-15)] {
                    assert_eq!(
                        super::cycle_and_phase(phase),
                        (i64::from(cycle), i64::from(5 * k)),
                        "cycle {cycle}, sample {k}"
                    );
                }
            }
        }
        assert_eq!(super::cycle_and_phase(-1e-12), (0, 0));
        assert_eq!(super::cycle_and_phase(TAU * 0.9996), (1, 0));
    }

    #[test]
    fn parameters_read_as_a_table() {
        let v = serde_json::json!({
            "strain_amplitude": 2e-3,
            "material": {"friction_coeff": 1.0, "k_t": 0.5},
            "preparation": "frictionless",
            "fabric_phases": [0.0, 0.25],
        });
        let t = super::parameters_table(&v);
        assert!(
            t.starts_with("| parameter | value |\n| --- | --- |\n"),
            "{t}"
        );
        assert!(t.contains("| `material.friction_coeff` | 1.0 |"), "{t}");
        assert!(t.contains("| `preparation` | frictionless |"), "{t}");
        assert!(t.contains("| `fabric_phases` | [0.0,0.25] |"), "{t}");
        assert!(t.contains("| `strain_amplitude` | 0.002 |"), "{t}");
    }
}
