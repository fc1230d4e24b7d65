//! Extreme parameters: each either runs correctly (complete, finite moduli,
//! energy books closed, overlaps as the pressure implies) or is refused
//! before anything runs with a one-line error naming the field. P̂ from 1e-6
//! to 1e-1, γ0 up to 10, μ up to 10, N from 4 to 100 000, k_t up to 100 k_n,
//! and Δt past the bounds.

mod common;

use granrheo::protocol::rheometer::{MeasureError, RheometerParams, measure};
use granrheo::sim::{BoxSpec, GrainSpec, SimParams, World};
use std::path::Path;
use std::process::Command;
use std::sync::atomic::AtomicBool;

fn granrheo(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_granrheo"))
        .args(args)
        .output()
        .expect("binary runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A short measurement of a 64-grain packing: 1 + 1 cycles at f = 1e-2
/// unless `extra` overrides a flag.
fn measure_cli(out: &Path, extra: &[&str]) -> (i32, String) {
    let defaults = [
        ("--grains", "64"),
        ("--frequency", "1e-2"),
        ("--warmup-cycles", "1"),
        ("--cycles", "1"),
        ("--samples-per-cycle", "40"),
        ("--threads", "1"),
    ];
    let mut args = vec!["run", "--quiet", "--out", out.to_str().unwrap()];
    for (flag, value) in defaults {
        if !extra.contains(&flag) {
            args.extend([flag, value]);
        }
    }
    args.extend_from_slice(extra);
    granrheo(&args)
}

/// The run finished and its results are physical.
fn assert_runs_correctly(out: &Path, code: i32, err: &str, what: &str) -> serde_json::Value {
    assert_eq!(code, 0, "{what}: {err}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["complete"], true, "{what}");
    for key in [
        "storage_modulus",
        "loss_modulus",
        "storage_modulus_fourier",
        "loss_modulus_fourier",
    ] {
        assert!(s[key].as_f64().unwrap().is_finite(), "{what}: {key}");
    }
    let imbalance = s["energy_imbalance"].as_f64().unwrap();
    assert!(
        imbalance.abs() < 0.1,
        "{what}: energy books miss by {imbalance}"
    );
    s
}

/// 1 + 1 cycles at f = 1e-3 on the shared 200-grain packing.
fn short_measurement(unguarded_dt: bool) -> RheometerParams {
    RheometerParams {
        strain_amplitude: 2e-3,
        frequency: 1e-3,
        warmup_cycles: 1,
        cycles: 1,
        samples_per_cycle: 40,
        unguarded_dt,
        ..RheometerParams::default()
    }
}

fn assert_refused(code: i32, err: &str, field: &str, what: &str) {
    assert_ne!(code, 0, "{what} was accepted");
    assert!(!err.contains("panicked"), "{what}: {err}");
    assert_eq!(err.trim().lines().count(), 1, "{what}: {err}");
    assert!(err.starts_with("error"), "{what}: {err}");
    assert!(err.contains(field), "{what}: expected '{field}' in {err}");
}

#[test]
fn pressures_from_1e_6_to_1e_1_run_with_the_overlap_the_pressure_implies() {
    let dir = tempfile::tempdir().unwrap();
    for p in ["1e-6", "1e-1"] {
        let out = dir.path().join(p);
        let amplitude = format!("{}", 2.0 * p.parse::<f64>().unwrap());
        let (code, err) = measure_cli(&out, &["--pressure", p, "--amplitude", &amplitude]);
        let s = assert_runs_correctly(&out, code, &err, &format!("P = {p}"));
        // ⟨δ⟩ against 2 A P̂ / (N_c ⟨r⟩): 0.73–0.77 from 1e-6 to 1e-1 (the
        // wall layer and the tangential forces carry the rest).
        let ratio = s["overlap"]["mean_over_expected"].as_f64().unwrap();
        assert!(
            (0.5..1.5).contains(&ratio),
            "P = {p}: ⟨δ⟩/expected = {ratio}"
        );
        let max = s["overlap"]["max"].as_f64().unwrap();
        assert!(max < 0.3, "P = {p}: max overlap {max}");
    }
    for p in ["1e-9", "2"] {
        let (code, err) = measure_cli(&dir.path().join("bad"), &["--pressure", p]);
        assert_refused(code, &err, "pressure", &format!("P = {p}"));
    }
}

#[test]
fn amplitude_10_runs_slowly_and_is_refused_when_the_walls_would_jump() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("g10");
    let (code, err) = measure_cli(&out, &["--amplitude", "10", "--frequency", "1e-3"]);
    assert_runs_correctly(&out, code, &err, "γ0 = 10, f = 1e-3");
    // At f = 1e-2 the walls would move 0.1 d0 per step (unchecked, it blows
    // up at step 36): refused before the shear starts.
    let (code, err) = measure_cli(&dir.path().join("bad"), &["--amplitude", "10"]);
    assert_refused(code, &err, "amplitude", "γ0 = 10, f = 1e-2");
    assert!(err.contains("per step"), "{err}");
}

#[test]
fn friction_up_to_10_runs_below_the_tangential_bound_and_is_refused_above() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("mu0");
    let (code, err) = measure_cli(&out, &["--friction", "0"]);
    assert_runs_correctly(&out, code, &err, "μ = 0");
    let (code, err) = measure_cli(&dir.path().join("bad"), &["--friction", "10"]);
    assert_refused(code, &err, "numerics.dt", "μ = 10 at Δt = 0.05");
    let out = dir.path().join("mu10");
    let (code, err) = measure_cli(&out, &["--friction", "10", "--dt", "0.025"]);
    assert_runs_correctly(&out, code, &err, "μ = 10 at Δt = 0.025");
    let (code, err) = measure_cli(&dir.path().join("bad"), &["--friction", "101"]);
    assert_refused(code, &err, "friction_coeff", "μ = 101");
}

#[test]
fn stiff_tangential_springs_run_or_are_refused_by_the_stick_bound() {
    let dir = tempfile::tempdir().unwrap();
    let scene = |kt: f64| {
        let path = dir.path().join(format!("kt{kt}.toml"));
        std::fs::write(
            &path,
            format!(
                "[packing]\ngrains = 64\nseed = 1\npressure = 1e-3\n[material]\nfriction_coeff = 1.0\n\
                 tangential_stiffness = {kt}\n[rheometer]\nstrain_amplitude = 2e-3\nfrequency = 1e-2\n\
                 warmup_cycles = 1\ncycles = 1\nsamples_per_cycle = 40\n"
            ),
        )
        .unwrap();
        path
    };
    // `run --scene` of the scene with k_t, results in `out`.
    let run = |kt: f64, out: &Path| {
        let p = scene(kt);
        granrheo(&[
            "run",
            "--scene",
            p.to_str().unwrap(),
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let out = dir.path().join("kt10");
    let (code, err) = run(10.0, &out);
    assert_runs_correctly(&out, code, &err, "k_t = 10 k_n");
    let (code, err) = run(100.0, &dir.path().join("bad"));
    assert_refused(code, &err, "numerics.dt", "k_t = 100 k_n");
    assert!(err.contains("tangential stick bound"), "{err}");
}

#[test]
fn too_few_grains_are_refused_and_twelve_run() {
    let dir = tempfile::tempdir().unwrap();
    let (code, err) = measure_cli(&dir.path().join("bad"), &["--grains", "4"]);
    assert_refused(code, &err, "grains", "N = 4");
    let (code, err) = measure_cli(&dir.path().join("bad"), &["--grains", "10"]);
    assert_refused(code, &err, "grains", "N = 10");
    let out = dir.path().join("n12");
    let (code, err) = measure_cli(&out, &["--grains", "12"]);
    assert_runs_correctly(&out, code, &err, "N = 12");
}

#[test]
fn a_hundred_thousand_grains_step_and_conserve_momentum() {
    // A 320 × 320 periodic lattice of 100 000 slightly smaller disks with
    // random velocities: collisions everywhere within a few steps.
    let (nx, spacing) = (320usize, 1.0);
    let l = nx as f64 * spacing;
    let mut rng = 12345u64;
    let mut uniform = || {
        rng = rng
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut specs = Vec::with_capacity(100_000);
    for k in 0..100_000 {
        let (ix, iy) = (k % nx, k / nx);
        let mut g = GrainSpec::at_rest(
            glam::DVec2::new((ix as f64 + 0.5) * spacing, (iy as f64 + 0.5) * spacing),
            if k % 2 == 0 { 0.98 } else { 0.9 },
        );
        g.vel = glam::DVec2::new(uniform(), uniform()) * 0.05;
        specs.push(g);
    }
    let mut w = World::new(
        SimParams::default(),
        BoxSpec::Periodic { lx: l, ly: l },
        &specs,
    )
    .expect("a world of 100 000 grains");
    assert_eq!(w.n_grains(), 100_000);
    let momentum = |w: &World| {
        (0..w.n_grains()).fold(glam::DVec2::ZERO, |p, i| {
            p + w.grains.mass(i) * w.grains.vel[i]
        })
    };
    let p0 = momentum(&w);
    w.run(40).expect("40 steps");
    let contacts = granrheo::sim::observe::contacts(&w).count();
    assert!(contacts > 1000, "{contacts} contacts: the lattice collided");
    let drift = (momentum(&w) - p0).length();
    assert!(drift < 1e-11, "momentum drift {drift}");
}

#[test]
fn a_dt_past_the_network_bound_is_refused_and_without_the_guard_blow_up_is_caught() {
    let base = &common::small_packing().world;
    // Below the single-contact bound (0.407) but above the network's.
    let mut w = base.clone();
    w.params.numerics.dt = 0.15;
    match measure(
        &mut w,
        &short_measurement(false),
        &AtomicBool::new(false),
        &mut |_| {},
    ) {
        Err(MeasureError::Param(e)) => {
            let msg = e.to_string();
            assert!(msg.contains("numerics.dt"), "{msg}");
            assert!(msg.contains("for this packing"), "{msg}");
        }
        other => panic!("expected a refusal, got {:?}", other.map(|r| r.steps)),
    }
    // Without the guard, Δt = 0.35 blows up: detected with the step and
    // the pair, before any non-finite value reaches a sample.
    let mut w = base.clone();
    w.params.numerics.dt = 0.35;
    match measure(
        &mut w,
        &short_measurement(true),
        &AtomicBool::new(false),
        &mut |_| {},
    ) {
        Err(MeasureError::Sim { report, error }) => {
            let msg = error.to_string();
            assert!(msg.contains("blow-up at step"), "{msg}");
            assert!(
                report
                    .samples
                    .iter()
                    .all(|s| s.stress_xy.is_finite() && s.height.is_finite())
            );
        }
        other => panic!("expected a blow-up, got {:?}", other.map(|r| r.steps)),
    }
}

#[test]
fn energy_books_that_do_not_close_are_refused_and_close_at_the_default_dt() {
    // Δt between the network bound and the single-contact bound, unguarded
    // in `bench stability`; through `run` the guard refuses it up front, so
    // the energy check is exercised on the library report.
    let base = &common::small_packing().world;
    let mut w = base.clone();
    w.params.numerics.dt = 0.1;
    let report = measure(
        &mut w,
        &short_measurement(true),
        &AtomicBool::new(false),
        &mut |_| {},
    )
    .expect("runs");
    let err = report
        .check_energy_books(0.1)
        .expect_err("books miss")
        .to_string();
    assert!(
        err.contains("numerics.dt") && err.contains("energy books"),
        "{err}"
    );
    // At the default Δt they close.
    let mut w = base.clone();
    let report = measure(
        &mut w,
        &short_measurement(false),
        &AtomicBool::new(false),
        &mut |_| {},
    )
    .expect("runs");
    report
        .check_energy_books(0.05)
        .expect("books close at the default Δt");
}
