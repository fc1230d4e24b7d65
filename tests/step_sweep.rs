//! `run --amplitudes` / `--frequencies`: a step sweep is the chain of runs
//! it stands for (each step starting from the state the one before left, bit
//! for bit), it resumes at the first unfinished step, and its folder refuses
//! a sweep with other settings.

use std::path::Path;
use std::process::Command;

/// N = 160, f = 1e-2, 1 + 1 cycles of M = 40: a second per step.
const SMALL: &[&str] = &[
    "run",
    "--frequency",
    "1e-2",
    "--warmup-cycles",
    "1",
    "--cycles",
    "1",
    "--samples-per-cycle",
    "40",
    "--threads",
    "1",
    "--quiet",
];

fn run(args: &[&str], out: &Path) -> (bool, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_granrheo"))
        .args(SMALL)
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr),
    )
}

fn bytes(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn a_sweep_is_its_chain_of_runs_and_resumes_where_it_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Given in any order, run ascending.
    let (ok, said) = run(
        &["--grains", "160", "--amplitudes", "1e-2,1e-3"],
        &d.join("both"),
    );
    assert!(ok, "{said}");
    let both = d.join("both/steps");
    let table = std::fs::read_to_string(d.join("both/steps.csv")).unwrap();
    assert_eq!(table.lines().count(), 3, "{table}");
    assert!(table.lines().nth(1).unwrap().starts_with("0,1e-3,1e-2,"));
    assert!(table.lines().nth(2).unwrap().starts_with("1,1e-2,1e-2,"));

    // The first step alone, then the second as a run of its own from the
    // state the first left: the same bits.
    let (ok, said) = run(
        &["--grains", "160", "--amplitudes", "1e-3"],
        &d.join("first"),
    );
    assert!(ok, "{said}");
    let state = d.join("first/steps/00_g1e-3/state.ckpt");
    assert_eq!(bytes(&state), bytes(&both.join("00_g1e-3/state.ckpt")));
    let (ok, said) = run(
        &["--packing", state.to_str().unwrap(), "--amplitudes", "1e-2"],
        &d.join("second"),
    );
    assert!(ok, "{said}");
    for f in [
        "timeseries.csv",
        "lissajous.csv",
        "fabric.csv",
        "state.ckpt",
    ] {
        assert!(
            bytes(&d.join("second/steps/00_g1e-2").join(f))
                == bytes(&both.join("01_g1e-2").join(f)),
            "{f} differs between the sweep's second step and the run from the first's state"
        );
    }

    // A step lost (as if interrupted in it): the same command redoes only
    // that step, from the state before it, to the same bits.
    let kept = bytes(&both.join("01_g1e-2/timeseries.csv"));
    std::fs::remove_dir_all(both.join("01_g1e-2")).unwrap();
    let (ok, said) = run(
        &["--grains", "160", "--amplitudes", "1e-2,1e-3"],
        &d.join("both"),
    );
    assert!(ok, "{said}");
    assert!(said.is_empty(), "quiet: {said}");
    assert_eq!(bytes(&both.join("01_g1e-2/timeseries.csv")), kept);
    // The same table but for the timings (the last two columns).
    let untimed = |t: &str| -> Vec<String> {
        t.lines()
            .map(|l| l.rsplitn(3, ',').nth(2).unwrap().to_owned())
            .collect()
    };
    let again = std::fs::read_to_string(d.join("both/steps.csv")).unwrap();
    assert_eq!(untimed(&again), untimed(&table));

    // Other settings into the same folder are refused by name.
    let (ok, said) = run(
        &[
            "--grains",
            "160",
            "--amplitudes",
            "1e-2,1e-3",
            "--pressure",
            "2e-3",
        ],
        &d.join("both"),
    );
    assert!(!ok);
    assert!(said.starts_with("error: invalid --out"), "{said}");
    assert_eq!(said.trim().lines().count(), 1, "{said}");
}

#[test]
fn bad_sweeps_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never");
    for (args, needle) in [
        (
            &["--amplitudes", "1e-3,1e-3"][..],
            "invalid amplitudes: must not repeat",
        ),
        (&["--frequencies", "1e-2,5"][..], "invalid frequency"),
        (
            &["--amplitudes", "1e-3", "--frequencies", "1e-2"][..],
            "cannot be used with",
        ),
        (
            &["--amplitudes", "1e-3", "--contacts", "c.dump"][..],
            "not with a step sweep",
        ),
    ] {
        let (ok, said) = run(args, &out);
        assert!(!ok, "{args:?} accepted");
        assert!(said.contains(needle), "{args:?}: {said}");
        assert_eq!(said.trim().lines().count(), 1, "{args:?}: {said}");
    }
    assert!(!out.exists(), "a refused sweep created its folder");
}

/// Ctrl-C in a step: the step's partial results are kept (marked
/// incomplete, under a name resume never reads), its finished folder does
/// not appear, and the command says how to resume.
#[test]
fn ctrl_c_in_a_step_keeps_its_partial_results() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    // From a prepared packing, so that the signal finds the sweep in its
    // first step however slow the machine is at preparing.
    let packing = dir.path().join("p.ckpt");
    let prepared = Command::new(env!("CARGO_BIN_EXE_granrheo"))
        .args(["prepare", "--grains", "160", "--quiet", "--packing"])
        .arg(&packing)
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(prepared.success());
    let child = Command::new(env!("CARGO_BIN_EXE_granrheo"))
        .args(["run", "--packing"])
        .arg(&packing)
        .args([
            "--frequency",
            "1e-2",
            "--warmup-cycles",
            "0",
            "--cycles",
            "100000",
            "--samples-per-cycle",
            "40",
            "--threads",
            "1",
            "--quiet",
            "--amplitudes",
            "1e-3,1e-2",
            "--out",
        ])
        .arg(&out)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while !out.join("sweep.json").exists() {
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(60),
            "no sweep.json"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_millis(1500));
    Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("interrupted in step 0 of 2"), "{err}");
    assert!(err.contains("rerun the same command to resume"), "{err}");
    let partial = out.join("steps/00_interrupted/summary.json");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&partial).unwrap()).unwrap();
    assert_eq!(summary["complete"], false);
    assert!(!out.join("steps/00_g1e-3").exists());
    let table = std::fs::read_to_string(out.join("steps.csv")).unwrap();
    assert_eq!(table.lines().count(), 1, "only the header: {table}");
}
