//! `granrheo run` as a user drives it: the output files, the flags'
//! validation, and Ctrl-C.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Sends SIGINT after `delay`, waits (at most `limit`) for a non-zero exit
/// and returns the child's stderr.
fn interrupt_after(child: &mut std::process::Child, delay: Duration, limit: Duration) -> String {
    std::thread::sleep(delay);
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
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
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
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
    assert!(ts.starts_with("t,phase,cycle,gamma,sigma_xy,sigma_xx,sigma_yy,R,L_y,phi,z,"));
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

#[test]
fn ctrl_c_stops_cleanly_and_keeps_what_was_measured() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut child = granrheo()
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
        .arg(&out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let err = interrupt_after(
        &mut child,
        Duration::from_millis(2500),
        Duration::from_secs(60),
    );
    assert!(err.contains("interrupted"), "{err}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["complete"], false);
    assert!(out.join("timeseries.csv").exists());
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
