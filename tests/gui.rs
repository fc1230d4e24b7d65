//! The desktop panel driven through egui_kittest: its widgets send
//! commands to the real simulation thread and show what comes back.
#![cfg(feature = "gui")]

mod common;

use std::time::{Duration, Instant};

use eframe::egui;
use egui::accesskit::Role;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use granrheo::gui::{Automation, GranrheoApp};
use granrheo::stream::{FrameRequest, RunnerConfig, Source};

fn config(source: Source) -> RunnerConfig {
    RunnerConfig {
        source,
        threads: 1,
        frame_interval: 1.0 / 60.0,
        request: FrameRequest::GRAINS,
        paused: false,
        steps_per_second: None,
        samples_per_cycle: 40,
        sink: None,
        sweep: None,
    }
}

fn small() -> Source {
    Source::World {
        world: Box::new(common::small_packing().world.clone()),
        pressure: 1e-3,
        strain_amplitude: 1e-2,
        frequency: 1e-2,
    }
}

fn harness(source: Source) -> Harness<'static, GranrheoApp> {
    harness_of(config(source))
}

fn harness_of(config: RunnerConfig) -> Harness<'static, GranrheoApp> {
    Harness::builder()
        .with_size(egui::vec2(1400.0, 850.0))
        .build_eframe(move |cc| {
            GranrheoApp::new(&cc.egui_ctx, config, None, Automation::default())
                .expect("simulation thread")
        })
}

/// Steps the UI until `done` holds (panics after 60 s).
fn until(h: &mut Harness<'static, GranrheoApp>, what: &str, done: impl Fn(&GranrheoApp) -> bool) {
    let t0 = Instant::now();
    loop {
        h.step();
        if done(h.state()) {
            return;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn pressure_slider_sends_the_command_and_shows_the_echo() {
    let mut h = harness(small());
    until(&mut h, "the first echo", |a| a.history.controls.is_some());
    h.get_by_role_and_label(Role::Slider, "Pressure P")
        .set_value_accesskit(3e-3);
    until(&mut h, "the echoed pressure", |a| {
        a.history
            .controls
            .is_some_and(|c| (c.pressure / 3e-3 - 1.0).abs() < 1e-6)
    });
    h.step();
    assert!(
        h.query_by_label_contains("P = 3.000e-3").is_some(),
        "the value in use is shown"
    );
    assert!(
        h.state()
            .history
            .markers
            .iter()
            .any(|(_, l)| l.starts_with("P =")),
        "the change is marked on the time axis"
    );
}

#[test]
fn hiding_the_chains_layer_stops_chain_frames() {
    let mut h = harness(small());
    until(&mut h, "a frame with chains", |a| {
        !a.frame().chains.is_empty()
    });
    h.get_by_label("force chains").click();
    until(&mut h, "frames without chains", |a| {
        a.frame().request.is_some_and(|r| !r.chains) && a.frame().chains.is_empty()
    });
    // And they stay off.
    for _ in 0..10 {
        h.step();
        std::thread::sleep(Duration::from_millis(20));
        assert!(h.state().frame().chains.is_empty());
    }
}

#[test]
fn pause_stops_the_step_counter() {
    let mut h = harness(small());
    until(&mut h, "running", |a| a.frame().step > 100);
    h.key_press(egui::Key::Space);
    until(&mut h, "paused", |a| {
        a.history.controls.is_some_and(|c| c.paused)
    });
    // Let the last frame arrive, then nothing moves.
    for _ in 0..10 {
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    let step = h.state().frame().step;
    for _ in 0..20 {
        h.step();
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(h.state().frame().step, step);
    h.get_by_label_contains("resume").click();
    until(&mut h, "running again", |a| a.frame().step > step);
}

#[test]
fn reset_with_another_n_rebuilds_the_packing() {
    let mut h = harness(small());
    until(&mut h, "the first frame", |a| {
        a.frame().positions.len() == 200
    });
    h.get_by_role_and_label(Role::SpinButton, "N")
        .set_value_accesskit(64.0);
    h.step();
    h.get_by_label("reset with N and seed").click();
    until(&mut h, "a packing of 64 grains", |a| {
        a.history.grains == 64 && a.frame().positions.len() == 64
    });
}

/// The default scene after two cycles, rendered by kittest's wgpu renderer
/// (llvmpipe on a CPU-only machine). Written to the target folder, and to
/// `assets/screenshots/view.png` with `GRANRHEO_UPDATE_SCREENSHOT=1`.
#[test]
fn screenshot_of_the_default_scene_is_not_blank() {
    let mut cfg = config(Source::Scene {
        scene: Box::new(
            granrheo::protocol::scene::Scene::parse(granrheo::DEFAULT_SCENE, "default").unwrap(),
        ),
        origin: "built-in default scene".into(),
    });
    cfg.samples_per_cycle = 200;
    cfg.threads = 0;
    let mut h = Harness::builder()
        .with_size(egui::vec2(1500.0, 900.0))
        .wgpu()
        .build_eframe(move |cc| {
            GranrheoApp::new(&cc.egui_ctx, cfg, None, Automation::default()).unwrap()
        });
    let t0 = Instant::now();
    loop {
        h.step();
        if h.state().history.cycles.len() >= 2 {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(300), "two cycles");
        std::thread::sleep(Duration::from_millis(50));
    }
    for _ in 0..3 {
        h.step();
    }
    let img = h.render().expect("render");
    let (w, hgt) = img.dimensions();
    assert!(w >= 1000 && hgt >= 600);
    let mut colours = std::collections::HashSet::new();
    let bg = img.get_pixel(w / 2, 5).0;
    let mut differing = 0u64;
    for p in img.pixels() {
        colours.insert(p.0);
        if p.0 != bg {
            differing += 1;
        }
    }
    let frac = differing as f64 / (f64::from(w) * f64::from(hgt));
    assert!(colours.len() > 50, "only {} colours", colours.len());
    assert!(
        frac > 0.2,
        "only {frac:.3} of the pixels differ from the background"
    );
    let out = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("view.png");
    img.save(&out).unwrap();
    if std::env::var_os("GRANRHEO_UPDATE_SCREENSHOT").is_some() {
        let dst =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/screenshots/view.png");
        std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
        img.save(&dst).unwrap();
    }
}

/// The record button uses the same recorder as `granrheo record`: a click
/// starts it, another stops it, and the file verifies with the Rerun CLI.
#[cfg(feature = "record")]
#[test]
fn the_record_button_writes_a_recording_that_verifies() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("button.rrd");
    let target = rrd.clone();
    let factory: granrheo::gui::RecorderFactory = Box::new(move |_path| {
        let o = granrheo::record::RecordOptions {
            target: granrheo::record::Target::File(target.clone()),
            frames_per_cycle: 10,
            ..Default::default()
        };
        granrheo::record::Recorder::start(o, 40)
            .map(|r| Box::new(r) as Box<dyn granrheo::stream::Sink>)
    });
    let mut h = Harness::builder()
        .with_size(egui::vec2(1400.0, 850.0))
        .build_eframe(move |cc| {
            GranrheoApp::new(
                &cc.egui_ctx,
                config(small()),
                Some(factory),
                Automation::default(),
            )
            .expect("simulation thread")
        });
    until(&mut h, "running", |a| a.frame().step > 10);
    h.get_by_role_and_label(Role::Button, "record").click();
    until(&mut h, "recording", |a| a.history.recording.is_some());
    let step = h.state().frame().step;
    // At least one cycle (2000 steps at f = 1e-2) recorded.
    until(&mut h, "a cycle recorded", |a| a.frame().step > step + 2500);
    h.get_by_role_and_label(Role::Button, "stop recording")
        .click();
    until(&mut h, "the recording finalised", |a| {
        a.history.recording.is_none() && a.history.messages.iter().any(|m| m.contains("finalised"))
    });
    let rerun = std::env::var_os("GRANRHEO_RERUN").unwrap_or_else(|| "rerun".into());
    let ok = std::process::Command::new(&rerun)
        .args(["rrd", "verify"])
        .arg(&rrd)
        .status()
        .unwrap_or_else(|e| panic!("{rerun:?} not found ({e}); scripts/test.sh installs it"));
    assert!(ok.success(), "rerun rrd verify");
}

#[test]
fn a_preset_from_the_menu_sets_f_and_rebuilds_with_its_n() {
    let mut h = harness(small());
    until(&mut h, "the first frame", |a| {
        a.frame().positions.len() == 200
    });
    h.get_by_label("preset").click();
    for _ in 0..3 {
        h.step();
    }
    h.get_by_label_contains("quick:").click();
    // f is echoed at once; the 4000-grain packing is then being prepared
    // (not waited for: that takes ~17 s on one core).
    until(&mut h, "f = 1e-3 in use and N = 4000 preparing", |a| {
        let f_ok = a
            .history
            .controls
            .as_ref()
            .is_some_and(|c| c.frequency == 1e-3);
        let preparing = a.history.grains == 4000
            || matches!(&a.history.state, Some(granrheo::stream::RunState::Preparing(m)) if m.contains("4000 grains"));
        f_ok && preparing
    });
}

/// A live sweep shows its step and, as steps finish, their moduli against
/// γ0 in a plot of its own.
#[test]
fn a_live_sweep_plots_each_finished_step() {
    use granrheo::protocol::rheometer::RheometerParams;
    use granrheo::protocol::step_sweep::SweptQuantity;
    use granrheo::stream::sweep::LiveSweep;
    let step = |g: f64| RheometerParams {
        strain_amplitude: g,
        frequency: 1e-2,
        warmup_cycles: 0,
        cycles: 1,
        samples_per_cycle: 40,
        ..RheometerParams::default()
    };
    let mut c = config(small());
    c.sweep = Some(LiveSweep::new(
        SweptQuantity::StrainAmplitude,
        vec![step(5e-3), step(2e-2)],
    ));
    let mut h = harness_of(c);
    until(&mut h, "both steps", |a| a.history.sweep_points.len() == 2);
    h.step();
    assert!(
        h.query_by_label_contains("Sweep: G', G'' per step")
            .is_some()
    );
    assert!(h.query_by_label_contains("step 2/2 at 2.000e-2").is_some());
    let points = &h.state().history.sweep_points;
    let g: Vec<f64> = points.iter().map(|p| p.value).collect();
    assert_eq!(g, [5e-3, 2e-2]);
    // Each step's one cycle counts: the change falls between cycles.
    assert!(
        points
            .iter()
            .all(|p| p.cycles == 1 && p.storage.is_finite())
    );
}
