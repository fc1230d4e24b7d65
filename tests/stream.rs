//! The simulation thread: commands are applied and echoed, samples are
//! never dropped and sit on the phase grid, frames carry only what was
//! requested, pause stops the clock, reset rebuilds the packing, and a
//! live run matches `measure` where both apply.

mod common;

use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use granrheo::protocol::rheometer::{RheometerParams, measure};
use granrheo::stream::live::{LiveEvent, LiveRheometer};
use granrheo::stream::{
    Command, Event, Frame, FrameRequest, RunState, RunnerConfig, SimHandle, Source, spawn,
};

fn start(request: FrameRequest, paused: bool) -> SimHandle {
    start_with(request, paused, None, 1e-2)
}

/// The small packing at P̂ = 1e-3, γ0 = 1e-2, M = 40 and `frequency`, with
/// a live sweep if given.
fn start_with(
    request: FrameRequest,
    paused: bool,
    sweep: Option<granrheo::stream::sweep::LiveSweep>,
    frequency: f64,
) -> SimHandle {
    let world = common::small_packing().world.clone();
    spawn(
        RunnerConfig {
            source: Source::World {
                world: Box::new(world),
                pressure: 1e-3,
                strain_amplitude: 1e-2,
                frequency,
            },
            threads: 1,
            frame_interval: 0.0,
            request,
            paused,
            steps_per_second: None,
            samples_per_cycle: 40,
            sink: None,
            sweep,
        },
        None,
    )
    .expect("thread starts")
}

/// Collects events until `done` says so (or panics after 60 s).
fn until(h: &SimHandle, seen: &mut Vec<Event>, mut done: impl FnMut(&[Event]) -> bool) {
    let t0 = Instant::now();
    while !done(seen) {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "timed out; last events: {:?}",
            &seen[seen.len().saturating_sub(5)..]
        );
        if let Ok(e) = h.events.recv_timeout(Duration::from_millis(50)) {
            seen.push(e);
        }
    }
}

/// The completed cycles among `seen`, in order.
fn cycles_of(seen: &[Event]) -> Vec<granrheo::stream::LiveCycle> {
    seen.iter()
        .filter_map(|e| match e {
            Event::Cycle(c) => Some(*c),
            _ => None,
        })
        .collect()
}

fn last_step(seen: &[Event]) -> Option<u64> {
    seen.iter().rev().find_map(|e| match e {
        Event::Sample { step, .. } => Some(*step),
        _ => None,
    })
}

#[test]
fn pressure_command_is_applied_and_echoed() {
    let h = start(FrameRequest::GRAINS, false);
    let mut seen = Vec::new();
    until(&h, &mut seen, |s| {
        s.iter().any(|e| matches!(e, Event::Controls(_)))
    });
    h.send(Command::SetPressure(2.5e-3));
    until(&h, &mut seen, |s| {
        s.iter()
            .any(|e| matches!(e, Event::Controls(c) if c.pressure == 2.5e-3))
    });
    assert!(
        seen.iter()
            .any(|e| matches!(e, Event::Marker { label, .. } if label.starts_with("P ="))),
        "a marker for the change"
    );
    // Out of range: refused by name, the echo keeps the value in use.
    h.send(Command::SetPressure(-1.0));
    until(&h, &mut seen, |s| {
        s.iter()
            .any(|e| matches!(e, Event::Error(m) if m.contains("pressure")))
    });
    until(&h, &mut seen, |s| {
        matches!(s.iter().rev().find(|e| matches!(e, Event::Controls(_))),
            Some(Event::Controls(c)) if c.pressure == 2.5e-3)
    });
}

#[test]
fn samples_are_never_dropped_and_cycles_complete() {
    let h = start(FrameRequest::GRAINS, false);
    let mut seen = Vec::new();
    // Nobody reads for a while: the samples must still all arrive.
    std::thread::sleep(Duration::from_millis(500));
    until(&h, &mut seen, |s| {
        s.iter().filter(|e| matches!(e, Event::Cycle(_))).count() >= 2
    });
    let samples: Vec<_> = seen
        .iter()
        .filter_map(|e| match e {
            Event::Sample { sample, .. } => Some(*sample),
            _ => None,
        })
        .collect();
    for (g, s) in samples.iter().enumerate() {
        let phase = std::f64::consts::TAU * g as f64 / 40.0;
        assert!((s.phase - phase).abs() < 1e-12, "sample {g} off the grid");
        assert_eq!(s.cycle, (g / 40) as u32);
    }
    let cycles = cycles_of(&seen);
    assert_eq!(cycles[0].cycle, 0);
    assert_eq!(cycles[1].cycle, 1);
    assert!(cycles.iter().all(|c| !c.disturbed));
    assert!(cycles[1].moduli.storage > 0.0);
}

#[test]
fn frames_carry_only_what_is_requested() {
    let h = start(FrameRequest::GRAINS, false);
    let mut frame = Frame::default();
    let t0 = Instant::now();
    while !h.frames.take(&mut frame) {
        assert!(t0.elapsed() < Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(frame.positions.len(), 200);
    assert!(frame.chains.is_empty() && frame.contacts.is_empty() && frame.zeta_n.is_empty());
    h.send(Command::SetFrameRequest(FrameRequest::ALL));
    let t0 = Instant::now();
    loop {
        assert!(t0.elapsed() < Duration::from_secs(60));
        if h.frames.take(&mut frame) && frame.request == Some(FrameRequest::ALL) {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(!frame.chains.is_empty());
    assert_eq!(frame.contacts.len(), 200);
    assert_eq!(frame.rattler.len(), 200);
    assert_eq!(frame.zeta_n.len(), 36);
    h.send(Command::SetFrameRequest(FrameRequest::GRAINS));
    let t0 = Instant::now();
    loop {
        assert!(t0.elapsed() < Duration::from_secs(60));
        if h.frames.take(&mut frame) && frame.request == Some(FrameRequest::GRAINS) {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(frame.chains.is_empty(), "chains stop when the layer is off");
}

#[test]
fn pause_stops_the_clock_and_step_advances_it() {
    let h = start(FrameRequest::GRAINS, false);
    let mut seen = Vec::new();
    until(&h, &mut seen, |s| last_step(s).is_some_and(|k| k > 200));
    h.send(Command::Pause);
    until(&h, &mut seen, |s| {
        s.iter()
            .any(|e| matches!(e, Event::Controls(c) if c.paused))
    });
    std::thread::sleep(Duration::from_millis(100));
    let mut frame = Frame::default();
    while h.frames.take(&mut frame) {}
    let _ = h.frames.take(&mut frame);
    let a = frame.step;
    std::thread::sleep(Duration::from_millis(400));
    let got = h.frames.take(&mut frame);
    assert!(!got || frame.step == a, "no steps while paused");
    h.send(Command::Step(7));
    let t0 = Instant::now();
    loop {
        assert!(t0.elapsed() < Duration::from_secs(60));
        if h.frames.take(&mut frame) && frame.step == a + 7 {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(300));
    let _ = h.frames.take(&mut frame);
    assert_eq!(frame.step, a + 7, "seven steps, then paused again");
}

#[test]
fn reset_with_another_n_rebuilds_the_packing() {
    let h = start(FrameRequest::GRAINS, false);
    let mut seen = Vec::new();
    until(&h, &mut seen, |s| {
        s.iter().any(|e| matches!(e, Event::World { .. }))
    });
    h.send(Command::Reset {
        grains: 64,
        seed: 3,
    });
    until(&h, &mut seen, |s| {
        s.iter()
            .any(|e| matches!(e, Event::World { grains: 64, .. }))
    });
    assert!(seen.iter().any(|e| matches!(
        e,
        Event::State {
            state: RunState::Preparing(_),
            ..
        }
    )));
    let mut frame = Frame::default();
    let t0 = Instant::now();
    loop {
        assert!(t0.elapsed() < Duration::from_secs(60));
        if h.frames.take(&mut frame) && frame.positions.len() == 64 {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    // Bad reset: refused by name, the current packing stays.
    h.send(Command::Reset { grains: 1, seed: 3 });
    until(&h, &mut seen, |s| {
        s.iter()
            .any(|e| matches!(e, Event::Error(m) if m.contains("grains")))
    });
}

/// The live rheometer samples the same states as `measure` (same phases,
/// same interpolation): with no control changes the first cycle's samples
/// agree to rounding.
#[test]
fn live_samples_match_measure() {
    let world = common::small_packing().world.clone();
    let params = RheometerParams {
        strain_amplitude: 1e-2,
        frequency: 7e-3,
        warmup_cycles: 0,
        cycles: 1,
        samples_per_cycle: 40,
        energy_budget: false,
        ..RheometerParams::default()
    };
    let mut w1 = world.clone();
    let report = measure(&mut w1, &params, &AtomicBool::new(false), &mut |_| {}).unwrap();
    let mut live = LiveRheometer::new(world, 1e-3, 1e-2, 7e-3, 40).unwrap();
    let mut samples = Vec::new();
    live.collect(&mut |e| {
        if let LiveEvent::Sample { sample, .. } = e {
            samples.push(sample);
        }
    });
    while samples.len() < 40 {
        live.step(&mut |e| {
            if let LiveEvent::Sample { sample, .. } = e {
                samples.push(sample);
            }
        })
        .unwrap();
    }
    for (a, b) in report.samples.iter().zip(&samples) {
        assert!((a.phase - b.phase).abs() < 1e-12);
        assert!(
            (a.stress_xy - b.stress_xy).abs() <= 1e-12 * a.stress_xy.abs().max(1e-12),
            "σ_xy {} vs {}",
            a.stress_xy,
            b.stress_xy
        );
    }
}

/// A live amplitude or frequency the integrator cannot follow (the walls
/// moving more than `MAX_WALL_STEP` per step) is refused with the field
/// named, and the drive keeps its old values.
#[test]
fn live_controls_refuse_a_drive_the_walls_cannot_follow() {
    use granrheo::protocol::shear::MAX_WALL_STEP;
    let world = common::small_packing().world.clone();
    let per_product = 0.5 * world.lx * std::f64::consts::TAU * world.params.numerics.dt;
    // γ0 f at which the walls move MAX_WALL_STEP per step.
    let limit = MAX_WALL_STEP / per_product;
    let mut live = LiveRheometer::new(world, 1e-3, 0.5, 0.2 * limit, 40).unwrap();
    let e = live
        .set_frequency(4.0 * limit)
        .expect_err("γ0 f = 2 × the bound");
    assert!(e.to_string().contains("amplitude"), "{e}");
    live.set_strain_amplitude(1.0).unwrap();
    let e = live
        .set_frequency(1.8 * limit)
        .expect_err("γ0 f = 1.8 × the bound");
    assert!(e.to_string().contains("walls would move"), "{e}");
    let c = live.controls();
    assert_eq!((c.strain_amplitude, c.frequency), (1.0, 0.2 * limit));
    live.set_strain_amplitude(0.5).unwrap();
    live.set_frequency(1.6 * limit).unwrap();
    let e = live
        .set_strain_amplitude(1.0)
        .expect_err("γ0 f = 1.6 × the bound");
    assert!(e.to_string().contains("amplitude"), "{e}");
    let c = live.controls();
    assert_eq!((c.strain_amplitude, c.frequency), (0.5, 1.6 * limit));
    for _ in 0..50 {
        live.step(&mut |_| {}).unwrap();
    }
}

/// A live sweep runs its steps on the packing in order: each step starts
/// with its value in the controls, lasts its warm-up and measured cycles,
/// and reports the mean moduli of its measured cycles as they were sent.
#[test]
fn a_live_sweep_steps_through_its_values_and_reports_each_step() {
    use granrheo::protocol::step_sweep::{StepSweep, SweepOrder, SweptQuantity};
    use granrheo::stream::sweep::LiveSweep;
    let base = RheometerParams {
        strain_amplitude: 1e-2,
        frequency: 1e-2,
        warmup_cycles: 1,
        cycles: 2,
        samples_per_cycle: 40,
        ..RheometerParams::default()
    };
    let sweep = StepSweep {
        quantity: SweptQuantity::StrainAmplitude,
        values: vec![2e-2, 5e-3],
        order: SweepOrder::Ascending,
    };
    let h = start_with(
        FrameRequest::GRAINS,
        false,
        Some(LiveSweep::new(
            sweep.quantity,
            sweep.steps(&base, 0.05).unwrap(),
        )),
        1e-2,
    );
    let mut seen = Vec::new();
    until(&h, &mut seen, |s| {
        s.iter()
            .filter(|e| matches!(e, Event::SweepPoint(_)))
            .count()
            == 2
    });
    let steps: Vec<(usize, f64)> = seen
        .iter()
        .filter_map(|e| match e {
            Event::SweepStep { step, value, .. } => Some((*step, *value)),
            _ => None,
        })
        .collect();
    assert_eq!(steps, [(0, 5e-3), (1, 2e-2)]);
    // The first step ran at its own value, not the source's 1e-2.
    let first_controls = seen.iter().find_map(|e| match e {
        Event::Controls(c) => Some(c.strain_amplitude),
        _ => None,
    });
    assert_eq!(first_controls, Some(5e-3));
    let cycles = cycles_of(&seen);
    let points: Vec<_> = seen
        .iter()
        .filter_map(|e| match e {
            Event::SweepPoint(p) => Some(*p),
            _ => None,
        })
        .collect();
    // A step changes γ0 between cycles: no cycle mixes two amplitudes.
    assert!(cycles[..6].iter().all(|c| !c.disturbed), "{cycles:?}");
    for (k, p) in points.iter().enumerate() {
        let measured = &cycles[3 * k + 1..3 * k + 3];
        assert!(measured.iter().all(|c| c.strain_amplitude == p.value));
        let mean = measured.iter().map(|c| c.moduli.storage).sum::<f64>() / 2.0;
        assert_eq!((p.value, p.cycles), (steps[k].1, 2));
        assert_eq!(p.storage, mean, "step {k}");
    }
}

/// A change of γ0 inside a cycle flags that cycle as disturbed (its moduli
/// mix two amplitudes); one between a cycle's last sample and the next
/// one's first leaves both whole.
#[test]
fn only_a_change_inside_a_cycle_disturbs_it() {
    let world = common::small_packing().world.clone();
    let mut live = LiveRheometer::new(world, 1e-3, 1e-2, 1e-2, 40).unwrap();
    let mut cycles = Vec::new();
    let mut samples = 0u64;
    live.collect(&mut |_| {});
    let mut run_until = |live: &mut LiveRheometer, done: &dyn Fn(u64, usize) -> bool| {
        while !done(samples, cycles.len()) {
            live.step(&mut |e| match e {
                LiveEvent::Sample { .. } => samples += 1,
                LiveEvent::Cycle(c) => cycles.push(c),
            })
            .unwrap();
        }
    };
    // Cycle 0 ends; the change falls before cycle 1's first sample.
    run_until(&mut live, &|_, c| c == 1);
    live.set_strain_amplitude(2e-2).unwrap();
    // Half of cycle 1; a change there disturbs it.
    run_until(&mut live, &|s, _| s >= 60);
    live.set_strain_amplitude(1e-2).unwrap();
    run_until(&mut live, &|_, c| c == 3);
    assert!(!cycles[0].disturbed && !cycles[2].disturbed, "{cycles:?}");
    assert!(cycles[1].disturbed, "{cycles:?}");
    assert_eq!(cycles[2].strain_amplitude, 1e-2);
}

/// A step the panel refuses (the walls would move too far per step) stops
/// the sweep with a message instead of plotting that step at the value
/// before it.
#[test]
fn a_refused_step_stops_the_live_sweep() {
    use granrheo::protocol::step_sweep::SweptQuantity;
    use granrheo::stream::sweep::LiveSweep;
    let step = |g: f64| RheometerParams {
        strain_amplitude: g,
        // An amplitude sweep keeps the live run's f, the source's 0.1.
        frequency: 0.1,
        warmup_cycles: 0,
        cycles: 1,
        samples_per_cycle: 40,
        ..RheometerParams::default()
    };
    let h = start_with(
        FrameRequest::GRAINS,
        false,
        Some(LiveSweep::new(
            SweptQuantity::StrainAmplitude,
            vec![step(1e-2), step(1.0)],
        )),
        0.1,
    );
    let mut seen = Vec::new();
    until(&h, &mut seen, |s| {
        s.iter()
            .any(|e| matches!(e, Event::Error(m) if m.contains("the sweep stopped at step 2")))
    });
    // Two more cycles at the value in use, and no point for the refused step.
    let cycles = cycles_of(&seen).len();
    until(&h, &mut seen, |s| cycles_of(s).len() >= cycles + 2);
    let points: Vec<f64> = seen
        .iter()
        .filter_map(|e| match e {
            Event::SweepPoint(p) => Some(p.value),
            _ => None,
        })
        .collect();
    assert_eq!(points, [1e-2]);
    assert!(cycles_of(&seen).iter().all(|c| c.strain_amplitude == 1e-2));
}
