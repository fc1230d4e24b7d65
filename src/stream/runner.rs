//! The simulation thread: owns the live rheometer, applies commands between
//! steps, sends every sample and cycle as events, publishes frames at the
//! display rate into the mailbox, and feeds an optional recorder sink.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender};

use super::Sink;
use super::frame::fill_frame;
use super::live::{LiveEvent, LiveRheometer};
use super::mailbox::Mailbox;
use super::message::{Command, Controls, Event, Frame, FrameRequest, LiveCycle, RunState};
use super::sweep::{LiveSweep, SweepAdvance};
use crate::protocol::prepare::{Packing, Preparation, PrepareEvent, PrepareParams, prepare_until};
use crate::protocol::scene::Scene;
use crate::protocol::step_sweep::SweptQuantity;
use crate::sim::walls::WallControl;
use crate::sim::world::World;

/// Where the first world comes from.
#[derive(Debug)]
pub enum Source {
    /// A scene (its packing is prepared in the simulation thread).
    Scene {
        /// The parsed scene.
        scene: Box<Scene>,
        /// Its name in messages.
        origin: String,
    },
    /// A checkpoint file.
    Checkpoint(std::path::PathBuf),
    /// A world at hand (between walls), with the controls to shear it.
    World {
        /// The world.
        world: Box<World>,
        /// P̂.
        pressure: f64,
        /// γ0.
        strain_amplitude: f64,
        /// f.
        frequency: f64,
    },
}

/// How the simulation thread starts.
#[derive(Debug)]
pub struct RunnerConfig {
    /// The first world.
    pub source: Source,
    /// Rayon workers for the step (0 = all cores).
    pub threads: usize,
    /// Minimum wall-clock seconds between UI frames.
    pub frame_interval: f64,
    /// What UI frames contain.
    pub request: FrameRequest,
    /// Start paused.
    pub paused: bool,
    /// Steps per second limit (`None`: as fast as possible).
    pub steps_per_second: Option<f64>,
    /// Samples per cycle M when the source does not say.
    pub samples_per_cycle: u32,
    /// A recorder fed from the start.
    pub sink: Option<Box<dyn Sink>>,
    /// A step sweep run on every packing the thread loads.
    pub sweep: Option<LiveSweep>,
}

impl Default for RunnerConfig {
    fn default() -> Self {
        Self {
            source: Source::Scene {
                scene: Box::new(
                    Scene::parse(crate::DEFAULT_SCENE, "default scene")
                        .expect("the built-in scene parses"),
                ),
                origin: "built-in default scene".into(),
            },
            threads: 0,
            frame_interval: 1.0 / 60.0,
            request: FrameRequest::ALL,
            paused: false,
            steps_per_second: None,
            samples_per_cycle: 200,
            sink: None,
            sweep: None,
        }
    }
}

/// Called after each published frame (the GUI passes `request_repaint`).
pub type Waker = Box<dyn Fn() + Send>;

/// The front end's end of the simulation thread. Dropping it shuts the
/// thread down (finalising any recording) and joins it.
#[derive(Debug)]
pub struct SimHandle {
    commands: Sender<Command>,
    /// Every event, in order; never dropped.
    pub events: Receiver<Event>,
    /// The newest frame.
    pub frames: Arc<Mailbox>,
    interrupt: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl SimHandle {
    /// Sends a command; a reset or load also interrupts a preparation in
    /// progress so that the newest request wins.
    pub fn send(&self, command: Command) {
        if matches!(
            command,
            Command::Reset { .. }
                | Command::LoadScene(_)
                | Command::LoadCheckpoint(_)
                | Command::Shutdown
        ) {
            self.interrupt.store(true, Ordering::Relaxed);
        }
        // A closed channel means the thread has ended; its last events say why.
        let _ = self.commands.send(command);
    }

    /// Asks the thread to stop and waits for it.
    pub fn shutdown(mut self) {
        self.stop_and_join();
    }

    fn stop_and_join(&mut self) {
        if let Some(t) = self.thread.take() {
            self.send(Command::Shutdown);
            let _ = t.join();
        }
    }

    /// Whether the thread has ended.
    pub fn is_finished(&self) -> bool {
        self.thread.as_ref().is_none_or(|t| t.is_finished())
    }
}

impl Drop for SimHandle {
    fn drop(&mut self) {
        self.stop_and_join();
    }
}

/// Starts the simulation thread.
pub fn spawn(config: RunnerConfig, waker: Option<Waker>) -> std::io::Result<SimHandle> {
    let (cmd_tx, cmd_rx) = crossbeam_channel::unbounded();
    let (ev_tx, ev_rx) = crossbeam_channel::unbounded();
    let mailbox = Arc::new(Mailbox::default());
    let interrupt = Arc::new(AtomicBool::new(false));
    let threads = config.threads;
    let mut runner = Runner {
        live: None,
        failed: false,
        controls: Controls {
            pressure: 1e-3,
            strain_amplitude: 1e-3,
            frequency: 1e-3,
            friction_coeff: 1.0,
            steps_per_second: config.steps_per_second,
            paused: config.paused,
        },
        samples_per_cycle: config.samples_per_cycle,
        preparation: Preparation::default(),
        request: config.request,
        frame_interval: config.frame_interval,
        frame: Frame::default(),
        sink_frame: Frame::default(),
        origin: serde_json::Value::Null,
        mailbox: mailbox.clone(),
        events: ev_tx,
        commands: cmd_rx,
        interrupt: interrupt.clone(),
        waker,
        sink: config.sink,
        sweep: config.sweep,
        steps_left: None,
        live_events: Vec::with_capacity(16),
        throttle: None,
    };
    let source = config.source;
    let thread = std::thread::Builder::new()
        .name("granrheo-sim".into())
        .spawn(move || {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .thread_name(|k| format!("granrheo-sim-worker-{k}"))
                .build();
            match pool {
                Ok(pool) => pool.install(|| runner.main(source)),
                Err(e) => {
                    let _ = runner
                        .events
                        .send(Event::Error(format!("thread pool: {e}")));
                }
            }
        })?;
    Ok(SimHandle {
        commands: cmd_tx,
        events: ev_rx,
        frames: mailbox,
        interrupt,
        thread: Some(thread),
    })
}

struct Runner {
    live: Option<LiveRheometer>,
    failed: bool,
    controls: Controls,
    samples_per_cycle: u32,
    /// How a reset prepares its packing: as the loaded scene or packing was.
    preparation: Preparation,
    /// Where the current packing came from, for recordings.
    origin: serde_json::Value,
    request: FrameRequest,
    frame_interval: f64,
    frame: Frame,
    sink_frame: Frame,
    mailbox: Arc<Mailbox>,
    events: Sender<Event>,
    commands: Receiver<Command>,
    interrupt: Arc<AtomicBool>,
    waker: Option<Waker>,
    sink: Option<Box<dyn Sink>>,
    sweep: Option<LiveSweep>,
    steps_left: Option<u64>,
    live_events: Vec<LiveEvent>,
    /// (instant, shear step) at which the speed limit's clock started.
    throttle: Option<(Instant, u64)>,
}

enum Flow {
    Continue,
    Quit,
}

impl Runner {
    fn send(&self, e: Event) {
        // The receiver is gone only when the front end is shutting down.
        let _ = self.events.send(e);
    }

    fn state(&self) -> RunState {
        if self.failed {
            RunState::Failed("the simulation stopped; reset or load a packing".into())
        } else if self.live.is_none() || self.controls.paused {
            RunState::Paused
        } else {
            RunState::Running
        }
    }

    fn running(&self) -> bool {
        self.live.is_some() && !self.failed && !self.controls.paused
    }

    fn main(&mut self, source: Source) {
        self.load(source);
        let mut rate_mark = (Instant::now(), self.shear_steps());
        let mut next_frame = Instant::now();
        let mut next_state = Instant::now();
        'outer: loop {
            if !self.running() {
                match self.commands.recv_timeout(Duration::from_millis(200)) {
                    Ok(c) => {
                        if let Flow::Quit = self.handle(c) {
                            break 'outer;
                        }
                    }
                    Err(RecvTimeoutError::Timeout) => {}
                    Err(RecvTimeoutError::Disconnected) => break 'outer,
                }
            }
            while let Ok(c) = self.commands.try_recv() {
                if let Flow::Quit = self.handle(c) {
                    break 'outer;
                }
            }
            if self.running() {
                self.run_batch(next_frame);
            }
            let now = Instant::now();
            if now >= next_frame || !self.running() {
                self.publish_frame();
                next_frame = now + Duration::from_secs_f64(self.frame_interval);
            }
            if now >= next_state {
                let steps = self.shear_steps();
                let dt = now.duration_since(rate_mark.0).as_secs_f64();
                let n = self.live.as_ref().map_or(0, |l| l.world.n_grains());
                let rate = if dt > 0.0 && steps >= rate_mark.1 {
                    n as f64 * (steps - rate_mark.1) as f64 / dt
                } else {
                    0.0
                };
                self.send(Event::State {
                    state: self.state(),
                    step: steps,
                    grain_steps_per_second: rate,
                });
                rate_mark = (now, steps);
                next_state = now + Duration::from_millis(500);
            }
        }
        self.stop_recording();
    }

    fn shear_steps(&self) -> u64 {
        self.live.as_ref().map_or(0, LiveRheometer::shear_steps)
    }

    /// Steps until the frame is due (at most ~20 ms of work), honouring the
    /// speed limit and a pending single-step count.
    fn run_batch(&mut self, frame_due: Instant) {
        let start = Instant::now();
        let deadline = frame_due.min(start + Duration::from_millis(20));
        loop {
            if let Some(sps) = self.controls.steps_per_second {
                let (t0, s0) = *self.throttle.get_or_insert((start, self.shear_steps()));
                let allowed = (t0.elapsed().as_secs_f64() * sps) as u64;
                let done = self.shear_steps().saturating_sub(s0);
                if done >= allowed {
                    let wait = Duration::from_secs_f64(
                        ((done + 1) as f64 / sps) - t0.elapsed().as_secs_f64(),
                    );
                    let until = Instant::now() + wait;
                    if until >= deadline {
                        std::thread::sleep(deadline.saturating_duration_since(Instant::now()));
                        return;
                    }
                    std::thread::sleep(wait);
                }
            }
            if !self.step_once() {
                return;
            }
            if let Some(k) = &mut self.steps_left {
                *k -= 1;
                if *k == 0 {
                    self.steps_left = None;
                    self.controls.paused = true;
                    self.echo();
                    return;
                }
            }
            if Instant::now() >= deadline || !self.commands.is_empty() {
                return;
            }
        }
    }

    /// One step and its samples; false if it failed.
    fn step_once(&mut self) -> bool {
        let Some(live) = &mut self.live else {
            return false;
        };
        let events = &mut self.live_events;
        events.clear();
        if let Err(e) = live.step(&mut |e| events.push(e)) {
            self.failed = true;
            let msg = format!("simulation stopped: {e}");
            self.send(Event::Error(msg));
            self.send(Event::State {
                state: self.state(),
                step: self.shear_steps(),
                grain_steps_per_second: 0.0,
            });
            return false;
        }
        let m = u64::from(live.samples_per_cycle);
        for k in 0..self.live_events.len() {
            match self.live_events[k] {
                LiveEvent::Sample {
                    index,
                    step,
                    sample,
                } => {
                    let _ = self.events.send(Event::Sample { step, sample });
                    if let Some(sink) = &mut self.sink {
                        sink.sample(step, &sample);
                        let per_cycle = u64::from(sink.frames_per_cycle().max(1));
                        let every = (m / per_cycle).max(1);
                        if index % every == 0
                            && let Some(live) = &self.live
                        {
                            fill_frame(
                                &live.world,
                                sink.request(),
                                live.clock(),
                                &mut self.sink_frame,
                            );
                            sink.frame(&self.sink_frame);
                        }
                    }
                }
                LiveEvent::Cycle(c) => {
                    let _ = self.events.send(Event::Cycle(c));
                    if let Some(sink) = &mut self.sink {
                        sink.cycle(&c);
                    }
                    self.advance_sweep(&c);
                }
            }
        }
        true
    }

    fn publish_frame(&mut self) {
        let Some(live) = &self.live else { return };
        if self.frame.step == live.world.step
            && self.frame.request == Some(self.request)
            && !self.frame.positions.is_empty()
        {
            // Nothing new to show.
            return;
        }
        fill_frame(&live.world, self.request, live.clock(), &mut self.frame);
        self.mailbox.publish(&mut self.frame);
        if let Some(w) = &self.waker {
            w();
        }
    }

    /// Sends the controls in effect (`sync_controls` keeps them equal to
    /// the world's after every change).
    fn echo(&self) {
        self.send(Event::Controls(self.controls));
    }

    /// Applies a control change to the world (when there is one), marks it
    /// on the time axis or reports the refusal, then echoes what is in use.
    fn apply_control(
        &mut self,
        set: impl FnOnce(&mut LiveRheometer) -> Result<String, crate::sim::error::ParamError>,
    ) {
        if let Some(live) = &mut self.live {
            match set(live) {
                Ok(label) => self.marker(label),
                Err(e) => self.refuse(e),
            }
        }
        self.sync_controls();
    }

    fn marker(&self, label: String) {
        if let Some(live) = &self.live {
            self.send(Event::Marker {
                time: live.time(),
                label,
            });
        }
    }

    fn refuse(&self, e: impl std::fmt::Display) {
        self.send(Event::Error(e.to_string()));
    }

    fn handle(&mut self, command: Command) -> Flow {
        match command {
            Command::SetPressure(p) => {
                self.controls.pressure = p;
                self.apply_control(|l| l.set_pressure(p).map(|()| format!("P = {p:.3e}")));
            }
            Command::SetStrainAmplitude(g) => {
                self.controls.strain_amplitude = g;
                self.apply_control(|l| l.set_strain_amplitude(g).map(|()| format!("γ0 = {g:.3e}")));
            }
            Command::SetFrequency(f) => {
                self.controls.frequency = f;
                self.apply_control(|l| l.set_frequency(f).map(|used| format!("f = {used:.3e}")));
            }
            Command::SetFriction(mu) => {
                self.controls.friction_coeff = mu;
                self.apply_control(|l| l.set_friction(mu).map(|()| format!("μ = {mu:.3}")));
            }
            Command::SetSpeed(s) => {
                match s {
                    Some(v) if !(v > 0.0 && v.is_finite()) => self.refuse(format!(
                        "invalid speed: steps per second must be > 0 (got {v})"
                    )),
                    _ => self.controls.steps_per_second = s,
                }
                self.throttle = None;
                self.echo();
            }
            Command::Pause => {
                self.controls.paused = true;
                self.steps_left = None;
                self.echo();
            }
            Command::Resume => {
                self.controls.paused = false;
                self.throttle = None;
                self.echo();
            }
            Command::Step(n) => {
                if n > 0 {
                    self.controls.paused = false;
                    self.steps_left = Some(n);
                    self.throttle = None;
                    self.echo();
                }
            }
            Command::Reset { grains, seed } => self.reset(grains, seed),
            Command::LoadScene(path) => match Scene::load(&path) {
                Ok(scene) => self.load(Source::Scene {
                    scene: Box::new(scene),
                    origin: path.display().to_string(),
                }),
                Err(e) => self.refuse(e),
            },
            Command::LoadCheckpoint(path) => self.load(Source::Checkpoint(path)),
            Command::SetFrameRequest(r) => self.request = r,
            Command::SetFrameInterval(s) => {
                if s.is_finite() && s >= 0.0 {
                    self.frame_interval = s;
                } else {
                    self.refuse(format!("invalid frame interval {s}"));
                }
            }
            Command::StartRecording(sink) => {
                self.stop_recording();
                let mut sink = sink;
                sink.controls(&self.controls, self.live.as_ref().map_or(0.0, |l| l.time()));
                if let Some(p) = self.run_parameters() {
                    sink.run_parameters(&p);
                }
                self.send(Event::RecordingStarted(sink.describe()));
                self.sink = Some(sink);
            }
            Command::StopRecording => self.stop_recording(),
            Command::Shutdown => return Flow::Quit,
        }
        Flow::Continue
    }

    /// Brings the runner's copy of the controls in line with the world's
    /// (a refused value is replaced by the one in use), echoes them and
    /// tells the recorder.
    /// The state point of the loaded world: its size, the model's
    /// parameters, the drive and where the packing came from.
    fn run_parameters(&self) -> Option<serde_json::Value> {
        let live = self.live.as_ref()?;
        let c = live.controls();
        Some(serde_json::json!({
            "granrheo": env!("CARGO_PKG_VERSION"),
            "grains": live.world.n_grains(),
            "lx": live.world.lx,
            "pressure": c.pressure,
            "strain_amplitude": c.strain_amplitude,
            "frequency": c.frequency,
            "friction_coeff": c.friction_coeff,
            "samples_per_cycle": live.samples_per_cycle,
            "sim": live.world.params,
            "packing": self.origin,
        }))
    }

    fn sync_controls(&mut self) {
        if let Some(live) = &self.live {
            let l = live.controls();
            self.controls.pressure = l.pressure;
            self.controls.strain_amplitude = l.strain_amplitude;
            self.controls.frequency = l.frequency;
            self.controls.friction_coeff = l.friction_coeff;
            let t = live.time();
            if let Some(s) = &mut self.sink {
                s.controls(&self.controls, t);
            }
        }
        self.echo();
    }

    fn stop_recording(&mut self) {
        if let Some(sink) = self.sink.take() {
            match sink.finish() {
                Ok(msg) => self.send(Event::RecordingStopped(msg)),
                Err(msg) => self.send(Event::Error(format!("recording: {msg}"))),
            }
        }
    }

    fn preparing(&self, msg: String) {
        self.send(Event::State {
            state: RunState::Preparing(msg),
            step: 0,
            grain_steps_per_second: 0.0,
        });
    }

    fn progress_message(e: &PrepareEvent) -> String {
        match e {
            PrepareEvent::Relax {
                stage,
                stages,
                packing_fraction,
                ..
            } => format!("growth {stage}/{stages}, φ = {packing_fraction:.4}"),
            PrepareEvent::FrictionOff { stage } => {
                format!("friction off at stage {stage} (jammed)")
            }
            PrepareEvent::Compress {
                steps,
                wall_pressure,
                ..
            } => format!("compression, {steps} steps, P_w = {:.3e}", wall_pressure[1]),
        }
    }

    fn reset(&mut self, grains: usize, seed: u64) {
        let sim = match &self.live {
            Some(l) => l.world.params,
            None => {
                let mut s = Scene::parse(crate::DEFAULT_SCENE, "default scene")
                    .expect("the built-in scene parses")
                    .sim_params();
                s.material.friction_coeff = self.controls.friction_coeff;
                s
            }
        };
        let prep = PrepareParams {
            grains,
            seed,
            pressure: self.controls.pressure,
            preparation: self.preparation,
            ..PrepareParams::default()
        };
        if let Err(e) = prep.validate() {
            self.refuse(e);
            return;
        }
        self.interrupt.store(false, Ordering::Relaxed);
        self.preparing(format!("{grains} grains, seed {seed}"));
        let result = prepare_until(&prep, &sim, &self.interrupt, &mut |e| {
            self.preparing(Self::progress_message(e));
        });
        match result {
            Ok(p) => {
                self.origin = serde_json::json!({
                    "kind": "prepared in the viewer",
                    "preparation": p.report.params,
                });
                self.install(
                    p.world,
                    self.controls.pressure,
                    self.controls.strain_amplitude,
                    self.controls.frequency,
                    format!("prepared packing, N = {grains}, seed {seed}"),
                )
            }
            Err(e) => self.fail_load(e),
        }
    }

    fn fail_load(&mut self, e: impl std::fmt::Display) {
        self.refuse(e);
        if self.live.is_none() {
            self.failed = true;
        }
        self.send(Event::State {
            state: self.state(),
            step: self.shear_steps(),
            grain_steps_per_second: 0.0,
        });
    }

    fn load(&mut self, source: Source) {
        match source {
            Source::World {
                world,
                pressure,
                strain_amplitude,
                frequency,
            } => {
                self.origin = serde_json::json!({ "kind": "a prepared world" });
                self.install(
                    *world,
                    pressure,
                    strain_amplitude,
                    frequency,
                    "a prepared world".into(),
                )
            }
            Source::Checkpoint(path) => self.load_checkpoint(&path),
            Source::Scene { scene, origin } => {
                self.interrupt.store(false, Ordering::Relaxed);
                self.preparing(format!("scene {origin}"));
                let built = scene.build_until(&self.interrupt, &mut |e| {
                    self.preparing(Self::progress_message(e));
                });
                let (world, _) = match built {
                    Ok(w) => w,
                    Err(e) => return self.fail_load(e),
                };
                let r = scene.rheometer.clone();
                let pressure = scene
                    .walls
                    .pressure
                    .or(scene.packing.map(|p| p.pressure))
                    .unwrap_or(self.controls.pressure);
                let (gamma0, f) = match &r {
                    Some(r) => (r.strain_amplitude, r.frequency),
                    None if scene.walls.strain_amplitude > 0.0 => {
                        (scene.walls.strain_amplitude, scene.walls.frequency)
                    }
                    None => (self.controls.strain_amplitude, self.controls.frequency),
                };
                if let Some(r) = &r {
                    self.samples_per_cycle = r.samples_per_cycle;
                }
                if let Some(p) = scene.packing {
                    self.preparation = p.preparation;
                }
                self.origin = serde_json::json!({
                    "kind": "scene",
                    "scene": origin,
                    "preparation": scene.packing.map(|p| p.prepare_params()),
                });
                self.install(world, pressure, gamma0, f, origin);
            }
        }
    }

    fn load_checkpoint(&mut self, path: &Path) {
        match Packing::load(path) {
            Ok(c) => {
                self.preparation = c.report.params.preparation;
                self.origin = serde_json::json!({
                    "kind": "checkpoint",
                    "checkpoint": path.display().to_string(),
                    "preparation": c.report.params,
                    "packing_fraction": c.report.packing_fraction,
                    "coordination": c.report.coordination,
                });
                let pressure = match c.world.walls.as_ref().map(|w| w.control) {
                    Some(WallControl::Pressure(p)) => p,
                    _ => self.controls.pressure,
                };
                self.install(
                    c.world,
                    pressure,
                    self.controls.strain_amplitude,
                    self.controls.frequency,
                    format!("checkpoint {}", path.display()),
                );
            }
            Err(e) => self.fail_load(e),
        }
    }

    /// Counts a completed cycle in the sweep; at a step's end reports its
    /// point and sets the next step's value as a user's change would.
    fn advance_sweep(&mut self, c: &LiveCycle) {
        let Some(s) = &mut self.sweep else { return };
        let (quantity, steps) = (s.quantity(), s.len());
        match s.on_cycle(c) {
            SweepAdvance::Continue | SweepAdvance::Done => {}
            SweepAdvance::Finished(point) => self.send(Event::SweepPoint(point)),
            SweepAdvance::Next(point, step, value) => {
                self.send(Event::SweepPoint(point));
                self.send(Event::SweepStep {
                    step,
                    steps,
                    quantity,
                    value,
                });
                self.handle(match quantity {
                    SweptQuantity::StrainAmplitude => Command::SetStrainAmplitude(value),
                    SweptQuantity::Frequency => Command::SetFrequency(value),
                });
                // Refused (the walls would move too far per step): the
                // sweep stops rather than plot this step at another value.
                let in_use = match quantity {
                    SweptQuantity::StrainAmplitude => self.controls.strain_amplitude,
                    SweptQuantity::Frequency => self.controls.frequency,
                };
                if in_use != value {
                    if let Some(s) = &mut self.sweep {
                        s.stop();
                    }
                    self.refuse(format!(
                        "the sweep stopped at step {}: {value:e} was not taken",
                        step + 1
                    ));
                }
            }
        }
    }

    fn install(&mut self, world: World, pressure: f64, gamma0: f64, f: f64, source: String) {
        let n = world.n_grains();
        let lx = world.lx;
        // A sweep starts again on every new packing, at its first value.
        let (mut gamma0, mut f) = (gamma0, f);
        if let Some(s) = &mut self.sweep {
            let v = s.restart();
            match s.quantity() {
                SweptQuantity::StrainAmplitude => gamma0 = v,
                SweptQuantity::Frequency => f = v,
            }
        }
        match LiveRheometer::new(world, pressure, gamma0, f, self.samples_per_cycle) {
            Ok(mut live) => {
                self.failed = false;
                self.steps_left = None;
                self.throttle = None;
                self.send(Event::World {
                    grains: n,
                    lx,
                    samples_per_cycle: live.samples_per_cycle,
                    source,
                });
                let tx = self.events.clone();
                live.collect(&mut |e| {
                    if let LiveEvent::Sample { step, sample, .. } = e {
                        let _ = tx.send(Event::Sample { step, sample });
                    }
                });
                self.live = Some(live);
                if let (Some(p), Some(sink)) = (self.run_parameters(), &mut self.sink) {
                    sink.run_parameters(&p);
                }
                self.frame.positions.clear();
                self.sync_controls();
                if let Some(s) = &self.sweep {
                    self.send(Event::SweepStep {
                        step: 0,
                        steps: s.len(),
                        quantity: s.quantity(),
                        value: s.value(0),
                    });
                }
                self.publish_frame();
                self.send(Event::State {
                    state: self.state(),
                    step: 0,
                    grain_steps_per_second: 0.0,
                });
            }
            Err(e) => self.fail_load(e),
        }
    }
}
