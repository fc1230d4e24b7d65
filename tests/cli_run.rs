//! `granrheo run` as a user drives it: the output files, the flags'
//! validation, and Ctrl-C.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Sends SIGINT after `delay`, waits (at most `limit`) for a non-zero exit
/// and returns the child's stderr.
fn interrupt_after(child: &mut std::process::Child, delay: Duration, limit: Duration) -> String {
    signal_after(child, "-INT", delay, limit)
}

/// [`interrupt_after`] with another signal (`-TERM`, as `timeout` sends).
fn signal_after(
    child: &mut std::process::Child,
    signal: &str,
    delay: Duration,
    limit: Duration,
) -> String {
    std::thread::sleep(delay);
    let killed = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(t0.elapsed() < limit, "the run did not stop after SIGINT");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(!status.success());
    let mut err = String::new();
    std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
    err
}

fn granrheo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granrheo"))
}

/// `cmd`'s output, after checking that it succeeded.
fn succeed(cmd: &mut Command) -> std::process::Output {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// A JSON file's contents.
fn read_json(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

/// The shipped rolling demo does what its comment says: landing while it
/// rolls without slip, the grain keeps vx and omega (no friction acts) and
/// bounces; started without spin, it slides and friction trades vx for spin.
#[test]
fn the_rolling_demo_keeps_its_spin_and_the_sliding_one_does_not() {
    let dir = tempfile::tempdir().unwrap();
    let scene = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/rolling.toml");
    let text = std::fs::read_to_string(&scene).unwrap();
    assert!(text.contains("omega = -0.04"), "the demo's start spin");
    let sliding = dir.path().join("sliding.toml");
    std::fs::write(&sliding, text.replace("omega = -0.04", "omega = 0.0")).unwrap();
    let last_grain = |scene: &std::path::Path, name: &str| {
        let dump = dir.path().join(name);
        succeed(
            granrheo()
                .args(["run", "--scene"])
                .arg(scene)
                .arg("--dump")
                .arg(&dump),
        );
        let d = read_json(&dump);
        let g = d["grains"].as_array().unwrap().last().unwrap().clone();
        let f = |k: &str| g[k].as_f64().unwrap();
        (f("vx"), f("vy"), f("omega"))
    };
    let (vx, vy, omega) = last_grain(&scene, "rolling.json");
    assert!((vx - 0.02).abs() < 0.005 * 0.02, "vx {vx}");
    assert!((omega + 0.04).abs() < 0.005 * 0.04, "omega {omega}");
    assert!(vy > 0.0, "it bounced off the row: vy {vy}");
    let (vx, _, omega) = last_grain(&sliding, "sliding.json");
    assert!(vx < 0.9 * 0.02 && omega < -0.01, "vx {vx}, omega {omega}");
}

/// A scene driven in `[walls]` and measured because of a flag (no
/// `[rheometer]`) is measured at its own drive, not at the defaults.
#[test]
fn a_scene_measured_by_a_flag_keeps_its_walls_drive() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("s.toml");
    std::fs::write(
        &scene,
        "[packing]\ngrains = 40\n\n[walls]\nstrain_amplitude = 2e-3\nfrequency = 1e-3\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    succeed(
        granrheo()
            .args([
                "run",
                "--cycles",
                "1",
                "--warmup-cycles",
                "0",
                "--quiet",
                "--scene",
            ])
            .arg(&scene)
            .arg("--out")
            .arg(&out),
    );
    let summary = read_json(&out.join("summary.json"));
    assert_eq!(
        summary["params"]["frequency"], 1e-3,
        "{}",
        summary["params"]
    );
    assert_eq!(
        summary["params"]["strain_amplitude"], 2e-3,
        "{}",
        summary["params"]
    );
}

/// The README's main command: the bare binary measures the default scene
/// and writes into `granrheo-out/`, nowhere else.
#[test]
fn the_bare_command_measures_the_default_scene_into_granrheo_out() {
    let dir = tempfile::tempdir().unwrap();
    let out = succeed(granrheo().current_dir(dir.path()));
    let entries: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(entries, ["granrheo-out"]);
    let summary = read_json(&dir.path().join("granrheo-out/summary.json"));
    assert_eq!(summary["complete"], true, "{summary}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("results in granrheo-out"), "{stdout}");
    // One line per cycle (2 warm-up, 4 measured), also without a terminal.
    let cycles = stdout.lines().filter(|l| l.starts_with("cycle ")).count();
    assert_eq!(cycles, 6, "{stdout}");
}

#[test]
fn a_measurement_writes_summary_timeseries_fabric_and_loops() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let status = granrheo()
        .args([
            "run",
            "--grains",
            "120",
            "--amplitude",
            "2e-3",
            "--frequency",
            "2e-3",
            "--warmup-cycles",
            "1",
        ])
        .args([
            "--cycles",
            "2",
            "--samples-per-cycle",
            "40",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let summary = read_json(&out.join("summary.json"));
    for key in [
        "storage_modulus",
        "loss_modulus",
        "storage_modulus_fourier",
        "loss_modulus_fourier",
        "i3_over_i1",
        "packing_fraction_mean",
        "coordination_mean",
        "sliding_fraction_mean",
        "coupled_stress_max_normalised",
        "energy_imbalance",
        "steps",
        "wall_seconds",
        "grain_steps_per_second",
    ] {
        assert!(summary[key].is_number(), "{key}: {}", summary[key]);
    }
    assert_eq!(summary["complete"], true);
    assert_eq!(
        summary["storage_modulus_cycles"].as_array().unwrap().len(),
        2
    );
    assert_eq!(summary["fabric_fit"].as_array().unwrap().len(), 4);
    assert_eq!(summary["params"]["seed"], 1);
    assert_eq!(summary["params"]["granrheo_version"], granrheo::VERSION);
    let ts = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    assert!(ts.starts_with(
        "sim_time,phase,cycle,strain,sigma_xy,sigma_xx,sigma_yy,coupled_stress,height,packing_fraction,coordination,"
    ));
    assert_eq!(ts.lines().count(), 1 + 3 * 40);
    let loops = std::fs::read_to_string(out.join("lissajous.csv")).unwrap();
    assert_eq!(loops.lines().count(), 1 + 2 * 40);
    let fabric = std::fs::read_to_string(out.join("fabric.csv")).unwrap();
    assert_eq!(fabric.lines().count(), 1 + 4 * 36);
}

#[test]
fn bad_run_flags_are_refused_by_name() {
    for (args, needle) in [
        (vec!["--amplitude", "-1e-3"], "amplitude"),
        (vec!["--samples-per-cycle", "30"], "samples_per_cycle"),
        (vec!["--cycles", "0"], "cycles"),
        (vec!["--frequency", "0"], "frequency"),
        (vec!["--frequency", "5", "--dt", "0.05"], "frequency"),
        (vec!["--grains", "42"], "grains"),
        (vec!["--packing", "/nonexistent.ckpt"], "packing"),
    ] {
        let out = granrheo()
            .arg("run")
            .args(&args)
            .args(["--quiet", "--out", "/tmp/granrheo-bad"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} accepted");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(
            err.lines().next().unwrap_or("").contains(needle),
            "{args:?}: {err}"
        );
    }
}

/// A measurement of 50 slow cycles into `out`, stderr piped.
fn long_measurement(out: &std::path::Path) -> std::process::Child {
    granrheo()
        .args([
            "run",
            "--grains",
            "120",
            "--amplitude",
            "1e-3",
            "--frequency",
            "1e-4",
            "--cycles",
            "50",
            "--quiet",
        ])
        .arg("--out")
        .arg(out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

#[test]
fn ctrl_c_stops_cleanly_and_keeps_what_was_measured() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut child = long_measurement(&out);
    let err = interrupt_after(
        &mut child,
        Duration::from_millis(2500),
        Duration::from_secs(60),
    );
    assert!(err.contains("interrupted"), "{err}");
    let summary = read_json(&out.join("summary.json"));
    assert_eq!(summary["complete"], false);
    assert!(out.join("timeseries.csv").exists());
}

#[test]
fn sigterm_stops_a_measurement_as_ctrl_c_does() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut child = long_measurement(&out);
    let err = signal_after(
        &mut child,
        "-TERM",
        Duration::from_millis(2500),
        Duration::from_secs(60),
    );
    assert!(err.contains("interrupted"), "{err}");
    let summary = read_json(&out.join("summary.json"));
    assert_eq!(summary["complete"], false);
}

#[test]
fn ctrl_c_stops_an_integration_soon_and_writes_its_state() {
    let dir = tempfile::tempdir().unwrap();
    let dump = dir.path().join("state.json");
    let scene = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes/two_grains.toml");
    let mut child = granrheo()
        .args([
            "run",
            "--scene",
            scene,
            "--steps",
            "100000000000",
            "--quiet",
            "--dump",
        ])
        .arg(&dump)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The flag is polled within the run, not every steps/200 steps (here
    // 5·10⁸ steps, ~45 s).
    let err = interrupt_after(
        &mut child,
        Duration::from_millis(1500),
        Duration::from_secs(20),
    );
    assert!(err.contains("interrupted after"), "{err}");
    let state = read_json(&dump);
    assert!(
        state["grains"].as_array().is_some_and(|g| g.len() == 2),
        "{state}"
    );
}

#[test]
fn an_output_that_names_an_input_is_refused_and_the_input_kept() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("p.ckpt");
    succeed(
        granrheo()
            .args(["prepare", "--grains", "40", "--quiet", "--packing"])
            .arg(&ckpt),
    );
    let before = std::fs::read(&ckpt).unwrap();
    // Another path to the same file.
    let alias = dir.path().join(".").join("p.ckpt");
    let out = granrheo()
        .args(["run", "--cycles", "1", "--quiet", "--packing"])
        .arg(&ckpt)
        .arg("--out")
        .arg(dir.path().join("run"))
        .arg("--save")
        .arg(&alias)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--save") && err.contains("--packing"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert_eq!(std::fs::read(&ckpt).unwrap(), before);
    let scene = dir.path().join("s.toml");
    std::fs::copy(
        concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes/two_grains.toml"),
        &scene,
    )
    .unwrap();
    let text = std::fs::read(&scene).unwrap();
    let out = granrheo()
        .args(["run", "--quiet", "--scene"])
        .arg(&scene)
        .arg("--dump")
        .arg(&scene)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--dump"));
    assert_eq!(std::fs::read(&scene).unwrap(), text);
}

#[test]
fn ctrl_c_during_the_preparation_stops_it_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = granrheo()
        .args([
            "run", "--grains", "8000", "--cycles", "1", "--quiet", "--out",
        ])
        .arg(dir.path().join("run"))
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let err = interrupt_after(
        &mut child,
        Duration::from_millis(1000),
        Duration::from_secs(20),
    );
    assert!(err.contains("interrupted"), "{err}");
}

#[test]
fn a_preset_sets_n_f_and_cycles_and_explicit_flags_override_it() {
    let dir = tempfile::tempdir().unwrap();
    let params = |extra: &[&str]| {
        let out = dir.path().join("out");
        let st = granrheo()
            .args(["run", "--quiet", "--samples-per-cycle", "40", "--out"])
            .arg(&out)
            .args(extra)
            .status()
            .unwrap();
        assert!(st.success(), "{extra:?}");
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        s["params"].clone()
    };
    // The quick preset's N = 4000 is overridden to keep the test small; its
    // f and 1 + 2 cycles stay.
    let p = params(&["--preset", "quick", "--grains", "64"]);
    assert_eq!(p["grains"], 64);
    assert_eq!(p["frequency"], 1e-3);
    assert_eq!(p["warmup_cycles"], 1);
    assert_eq!(p["cycles"], 2);
    let p = params(&[
        "--preset",
        "standard",
        "--grains",
        "64",
        "--frequency",
        "1e-2",
        "--warmup-cycles",
        "1",
        "--cycles",
        "1",
    ]);
    assert_eq!(p["frequency"], 1e-2);
    assert_eq!(
        (p["warmup_cycles"].clone(), p["cycles"].clone()),
        (1.into(), 1.into())
    );
    let st = granrheo()
        .args(["run", "--preset", "fastest"])
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    assert!(!st.status.success());
    assert!(String::from_utf8_lossy(&st.stderr).contains("--preset"));
}

#[test]
fn bench_accuracy_computes_tables_and_reuses_its_cache() {
    // A miniature of the benchmark (N = 64 reference, 2 + 2 cycles, two
    // seeds, one state point): the table, the CSV, the plot, and a rerun
    // that computes nothing.
    let dir = tempfile::tempdir().unwrap();
    // A dry run lists the runs and creates nothing.
    let dry = dir.path().join("dry");
    let listed = granrheo()
        .args(["bench", "accuracy", "--dry-run", "--out"])
        .arg(&dry)
        .output()
        .unwrap();
    assert!(listed.status.success());
    assert!(String::from_utf8_lossy(&listed.stderr).contains("to compute"));
    assert!(!dry.exists(), "a dry run created {}", dry.display());
    let run = || {
        granrheo()
            .args([
                "bench",
                "accuracy",
                "--reference-grains",
                "64",
                "--reference-frequency",
                "1e-2",
                "--reference-warmup-cycles",
                "2",
                "--reference-cycles",
                "2",
                "--seeds",
                "2",
                "--points",
                "1",
                "--samples-per-cycle",
                "40",
                "--quiet",
                "--out",
            ])
            .arg(dir.path())
            .output()
            .unwrap()
    };
    let first = run();
    let err = String::from_utf8_lossy(&first.stderr).into_owned();
    assert!(first.status.success(), "{err}");
    assert!(err.contains(", 0 cached"), "{err}");
    let md = std::fs::read_to_string(dir.path().join("accuracy.md")).unwrap();
    let csv_first = std::fs::read_to_string(dir.path().join("accuracy.csv")).unwrap();
    assert!(md.contains("| paper (reference) |"), "{md}");
    assert!(md.contains("cycles 1+2"), "{md}");
    let csv = std::fs::read_to_string(dir.path().join("accuracy.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let err_col = header.iter().position(|h| *h == "err_storage").unwrap();
    // The reference's own error is exactly zero.
    for line in csv.lines().skip(1) {
        let cols: Vec<&str> = line.split(',').collect();
        if line.contains("paper (reference)") {
            assert_eq!(cols[err_col].parse::<f64>().unwrap(), 0.0);
        }
    }
    assert!(dir.path().join("pareto.png").exists());
    assert!(dir.path().join("pareto.svg").exists());
    let second = run();
    let err = String::from_utf8_lossy(&second.stderr).into_owned();
    assert!(second.status.success(), "{err}");
    // Only the runs the preparation refuses (N = 4 < 12) are recomputed.
    assert!(
        err.contains("to compute") && !err.contains(", 0 cached"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(dir.path().join("accuracy.md")).unwrap(),
        md,
        "a rerun from the cache gives the same table"
    );
    assert_eq!(
        std::fs::read_to_string(dir.path().join("accuracy.csv")).unwrap(),
        csv_first,
        "and the same CSV, to the last digit"
    );
}

#[test]
fn bench_accuracys_sweep_rows_are_the_steps_of_run_amplitudes() {
    // `--only-sweeps`: the reference and one amplitude sweep per packing up
    // through the points. Each step must be, bit for bit, what `run
    // --amplitudes` measures on the same packing, or the rows would not say
    // what the protocol a user runs costs in accuracy.
    let dir = tempfile::tempdir().unwrap();
    let out = succeed(
        granrheo()
            .args([
                "bench",
                "accuracy",
                "--only-sweeps",
                "--sweep-cycles",
                "1+2",
            ])
            .args(["--reference-grains", "64", "--reference-frequency", "1e-2"])
            .args(["--reference-warmup-cycles", "2", "--reference-cycles", "2"])
            .args([
                "--seeds",
                "1",
                "--points",
                "1,0.1",
                "--samples-per-cycle",
                "40",
            ])
            .arg("--quiet")
            .arg("--out")
            .arg(dir.path()),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    // The reference at two points and the sweep's two steps, of which the
    // first is computed by the chain of the second.
    assert!(
        err.contains("4 runs needed, 0 cached, 4 to compute in 3 integrations"),
        "{err}"
    );
    let md = std::fs::read_to_string(dir.path().join("accuracy.md")).unwrap();
    assert!(md.contains("| amplitude sweep 1+2 |"), "{md}");
    assert!(!md.contains("f ×10"), "only the sweep rows: {md}");
    let run_file = |after: bool| {
        let found = std::fs::read_dir(dir.path().join("runs"))
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .find(|p| {
                let name = p.file_name().unwrap().to_string_lossy().into_owned();
                name.contains("_g0.001_") && name.contains("_after") == after
            })
            .unwrap_or_else(|| panic!("no run file (after: {after})"));
        serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(found).unwrap()).unwrap()
    };
    let packing = dir.path().join("packings/P0.001_frictionless_N64_s1.ckpt");
    let steps = dir.path().join("steps");
    succeed(
        granrheo()
            .arg("run")
            .arg("--packing")
            .arg(&packing)
            .args([
                "--friction",
                "1",
                "--frequency",
                "1e-2",
                "--amplitudes",
                "1e-3,1e-4",
            ])
            .args([
                "--warmup-cycles",
                "1",
                "--cycles",
                "2",
                "--samples-per-cycle",
                "40",
            ])
            .args(["--threads", "1", "--quiet", "--out"])
            .arg(&steps),
    );
    let summary = |k: &str| -> serde_json::Value {
        serde_json::from_str(
            &std::fs::read_to_string(steps.join("steps").join(k).join("summary.json")).unwrap(),
        )
        .unwrap()
    };
    let bits = |v: &serde_json::Value| v.as_f64().unwrap().to_bits();
    let swept = run_file(true);
    let measured: Vec<u64> = swept["moduli"].as_array().unwrap()[1..3]
        .iter()
        .map(|c| bits(&c["storage"]))
        .collect();
    let stepped: Vec<u64> = summary("01_g1e-3")["storage_modulus_cycles"]
        .as_array()
        .unwrap()
        .iter()
        .map(bits)
        .collect();
    assert_eq!(measured, stepped, "the sweep's second step");
    // And the step from the fresh packing differs from it: the history counts.
    let fresh = run_file(false);
    assert_ne!(
        bits(&fresh["moduli"][1]["storage"]),
        measured[0],
        "a fresh packing at the same γ0"
    );
}

/// `granrheo bench throughput` with `args` (split at spaces) on the packing
/// at `packing` (made on first use): its JSON, after checking that it
/// succeeded.
fn bench_json(packing: &std::path::Path, args: &str) -> serde_json::Value {
    let out = succeed(
        granrheo()
            .args(["bench", "throughput", "--grains", "200"])
            .args(args.split_whitespace())
            .arg("--packing")
            .arg(packing),
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The one-line error of `granrheo bench throughput` refusing `args`
/// (split at spaces).
fn bench_refusal(packing: &std::path::Path, args: &str) -> String {
    let out = granrheo()
        .args(["bench", "throughput", "--grains", "200", "--steps", "10"])
        .args(args.split_whitespace())
        .arg("--packing")
        .arg(packing)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(err.lines().count(), 1, "{err}");
    err
}

#[test]
fn bench_throughput_times_two_thread_counts_on_one_world() {
    let dir = tempfile::tempdir().unwrap();
    let packing = dir.path().join("p.ckpt");
    let j = bench_json(
        &packing,
        "--steps 400 --blocks 2 --threads 1 --compare-threads 2",
    );
    assert_eq!(j["threads"], 1);
    assert_eq!(j["compare_threads"], 2);
    assert_eq!(j["timed_blocks"], 2);
    for key in [
        "ns_per_grain_step",
        "compare_ns_per_grain_step",
        "speedup_median",
        "speedup_best",
    ] {
        let v = j[key].as_f64().unwrap_or(f64::NAN);
        assert!(v.is_finite() && v > 0.0, "{key} = {v}");
    }
    let f = |key: &str| j[key].as_f64().unwrap();
    let best = f("ns_per_grain_step_best") / f("compare_ns_per_grain_step_best");
    assert!((f("speedup_best") - best).abs() <= 1e-12 * best);
    let range = j["speedup_range"].as_array().unwrap();
    assert!(range[0].as_f64() <= j["speedup_median"].as_f64());
    assert!(j["speedup_median"].as_f64() <= range[1].as_f64());

    let err = bench_refusal(&packing, "--compare-threads 5000");
    assert!(err.contains("--compare-threads"), "{err}");
}

/// The host-capacity harness (an example, not the CLI) runs its rounds and
/// reports them: the copies' capacity, the speed-up, the hand-off and the
/// probes, each positive and finite.
#[test]
fn the_host_capacity_harness_reports_its_rounds() {
    let exe = std::path::Path::new(env!("CARGO_BIN_EXE_granrheo"));
    let example = exe.parent().unwrap().join("examples").join("host_capacity");
    let out = std::process::Command::new(&example)
        .args(["300", "60", "2", "2"])
        .output()
        .unwrap_or_else(|e| panic!("{}: {e}", example.display()));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3, "two rounds and a summary");
    for r in &lines[..2] {
        for key in ["one_thread_ns", "speedup", "capacity", "handoff_ns"] {
            let v = r[key].as_f64().unwrap();
            assert!(v > 0.0 && v.is_finite(), "{key}: {r}");
        }
        for key in ["probe_one", "probe_all"] {
            let p = r[key].as_array().unwrap();
            assert!(p.iter().all(|x| x.as_f64().unwrap() > 0.0), "{key}: {r}");
        }
    }
    assert_eq!(lines[2]["grains"], 300);
    assert!(lines[2]["speedup_median"].as_f64().unwrap() > 0.0);
}

/// `run --help` states each state-point flag's default where a scene sets
/// it, and the built-in scene's values it states are that scene's.
#[test]
fn run_help_states_the_built_in_scenes_defaults() {
    let out = granrheo().args(["run", "--help"]).output().unwrap();
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ");
    let scene =
        granrheo::protocol::scene::Scene::parse(granrheo::DEFAULT_SCENE, "default").unwrap();
    let packing = scene.packing.unwrap();
    let r = scene.rheometer.clone().unwrap();
    let fmt = |v: f64| {
        let s = format!("{v:e}");
        // 1e0 is written 1 in the help, 5e-2 as 0.05 for Δt.
        if v == 1.0 { "1".to_owned() } else { s }
    };
    for stated in [
        format!("built-in scene: {}]", fmt(packing.pressure)),
        format!("built-in scene: {}]", fmt(r.strain_amplitude)),
        format!("built-in scene: {}]", fmt(scene.material.friction_coeff)),
        format!("built-in scene: {}]", fmt(r.frequency)),
        format!("built-in scene: {}]", packing.grains),
        format!("built-in scene: {}]", packing.seed),
        format!("built-in scene: {}]", packing.preparation),
        format!("built-in scene: {}]", r.warmup_cycles),
        format!("built-in scene: {}]", r.cycles),
        format!("built-in scene: {}]", r.samples_per_cycle),
        format!("built-in scene: {}]", scene.numerics.dt),
    ] {
        assert!(
            help.contains(&stated),
            "`run --help` lacks {stated:?}:\n{help}"
        );
    }
    assert_eq!(help.matches("built-in scene:").count(), 12, "{help}");
}
