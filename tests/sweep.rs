//! `granrheo sweep`: job-array points, resume without duplicates or losses,
//! refusal of incompatible plans, merge.

use std::path::Path;
use std::process::Command;

const PLAN: &str = r#"
[grid]
pressure = [1e-3]
amplitude = [1e-4, 1e-2]
friction = [1.0]
frequency = [2e-3]
grains = [120]
seed = [1, 2]

[run]
warmup_cycles = 1
cycles = 2
samples_per_cycle = 40
"#;

fn sweep(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_granrheo"))
        .arg("sweep")
        .args(args)
        .arg("--quiet")
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

fn rows(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("results.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(str::to_owned)
        .collect()
}

fn setup() -> (tempfile::TempDir, String) {
    let dir = tempfile::tempdir().unwrap();
    let plan = dir.path().join("plan.toml");
    std::fs::write(&plan, PLAN).unwrap();
    let p = plan.display().to_string();
    (dir, p)
}

#[test]
fn job_array_points_then_a_full_run_resume_without_duplicates() {
    let (dir, plan) = setup();
    let out = dir.path().join("sweep");
    let o = out.to_str().unwrap();
    let (ok, listing, _) = sweep(&["--plan", &plan, "--list"]);
    assert!(ok);
    assert_eq!(listing.lines().count(), 1 + 4);
    for k in ["0", "3"] {
        let (ok, _, err) = sweep(&["--plan", &plan, "--out", o, "--point", k]);
        assert!(ok, "{err}");
    }
    let first = rows(&out);
    assert_eq!(first.len(), 2);
    assert!(
        first[0].starts_with("0,") && first[1].starts_with("3,"),
        "{first:?}"
    );
    let summary0 = std::fs::read(
        out.join("points")
            .join(first[0].split(',').nth(1).unwrap())
            .join("summary.json"),
    )
    .unwrap();

    // A crash left a half-written point and a duplicated row behind.
    std::fs::create_dir_all(out.join("points").join(".half.partial")).unwrap();
    let mut csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    csv.push_str(&first[0]);
    csv.push('\n');
    std::fs::write(out.join("results.csv"), csv).unwrap();

    let (ok, _, err) = sweep(&["--plan", &plan, "--out", o]);
    assert!(ok, "{err}");
    let all = rows(&out);
    assert_eq!(all.len(), 4, "{all:?}");
    for (k, r) in all.iter().enumerate() {
        assert!(r.starts_with(&format!("{k},")), "{all:?}");
    }
    // Finished points were not run again.
    let again = std::fs::read(
        out.join("points")
            .join(first[0].split(',').nth(1).unwrap())
            .join("summary.json"),
    )
    .unwrap();
    assert_eq!(summary0, again);
    let (ok, stdout, _) = Command::new(env!("CARGO_BIN_EXE_granrheo"))
        .args(["sweep", "--plan", &plan, "--out", o])
        .output()
        .map(|x| {
            (
                x.status.success(),
                String::from_utf8_lossy(&x.stdout).into_owned(),
                (),
            )
        })
        .unwrap();
    assert!(
        ok && stdout.contains("all 4 selected point(s) are finished"),
        "{stdout}"
    );
    // A job array's finished point says it is one, not the whole plan.
    let again = Command::new(env!("CARGO_BIN_EXE_granrheo"))
        .args(["sweep", "--plan", &plan, "--out", o, "--point", "3"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&again.stdout);
    assert!(
        again.status.success() && stdout.contains("all 1 selected point(s) are finished"),
        "{stdout}"
    );
}

#[test]
fn a_plan_with_other_run_settings_is_refused() {
    let (dir, plan) = setup();
    let out = dir.path().join("sweep");
    let o = out.to_str().unwrap();
    assert!(sweep(&["--plan", &plan, "--out", o, "--point", "1"]).0);
    let other = dir.path().join("other.toml");
    std::fs::write(&other, PLAN.replace("cycles = 2", "cycles = 3")).unwrap();
    let (ok, _, err) = sweep(&["--plan", other.to_str().unwrap(), "--out", o]);
    assert!(!ok);
    assert!(err.contains("other run settings"), "{err}");
    let (ok, _, err) = sweep(&["--plan", &plan, "--out", o, "--point", "9"]);
    assert!(!ok && err.contains("--point"), "{err}");
}

#[test]
fn two_partial_folders_merge_into_one() {
    let (dir, plan) = setup();
    let a = dir.path().join("a");
    let b = dir.path().join("b");
    let m = dir.path().join("merged");
    assert!(
        sweep(&[
            "--plan",
            &plan,
            "--out",
            a.to_str().unwrap(),
            "--point",
            "0"
        ])
        .0
    );
    assert!(
        sweep(&[
            "--plan",
            &plan,
            "--out",
            b.to_str().unwrap(),
            "--point",
            "2"
        ])
        .0
    );
    assert!(
        sweep(&[
            "--plan",
            &plan,
            "--out",
            b.to_str().unwrap(),
            "--point",
            "3"
        ])
        .0
    );
    let out = Command::new(env!("CARGO_BIN_EXE_granrheo"))
        .args([
            "sweep",
            "merge",
            "--out",
            m.to_str().unwrap(),
            a.to_str().unwrap(),
            b.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let merged = rows(&m);
    assert_eq!(merged.len(), 3);
    assert!(
        merged[0].starts_with("0,") && merged[1].starts_with("2,") && merged[2].starts_with("3,")
    );
    // The merged folder resumes like any other.
    assert!(sweep(&["--plan", &plan, "--out", m.to_str().unwrap()]).0);
    assert_eq!(rows(&m).len(), 4);
}

/// A plan that grows renumbers the points after the new ones, and
/// `results.csv` follows it: every index once, as `--list` gives it.
#[test]
fn a_grown_plan_renumbers_results_as_its_list_does() {
    let (dir, plan) = setup();
    let out = dir.path().join("sweep");
    let o = out.to_str().unwrap();
    let (ok, _, err) = sweep(&["--plan", &plan, "--out", o, "--point", "1"]);
    assert!(ok, "{err}");
    // An amplitude before the finished point's: it becomes point 2.
    let grown = dir.path().join("grown.toml");
    std::fs::write(&grown, PLAN.replace("[1e-4, 1e-2]", "[1e-4, 1e-3, 1e-2]")).unwrap();
    let g = grown.to_str().unwrap();
    let (ok, _, err) = sweep(&["--plan", g, "--out", o, "--point", "0"]);
    assert!(ok, "{err}");
    let keys: Vec<String> = rows(&out)
        .iter()
        .map(|r| r.split(',').take(2).collect::<Vec<_>>().join(","))
        .collect();
    let (ok, listing, _) = sweep(&["--plan", g, "--list"]);
    assert!(ok);
    let listed: Vec<String> = listing
        .lines()
        .skip(1)
        .map(|l| l.split('\t').take(2).collect::<Vec<_>>().join(","))
        .collect();
    assert_eq!(keys.len(), 2, "{keys:?}");
    for k in &keys {
        assert!(
            listed.contains(k),
            "{k} is not numbered as --list numbers it: {listed:?}"
        );
    }
}

/// Every point of a plan started at once into one new folder, as a job
/// array does: each packing is prepared once (the others wait for it), and
/// every point gets its folder and its row, with no temporary left behind.
#[test]
fn every_point_started_at_once_into_one_folder_finishes() {
    const SHARED: &str = r#"
[grid]
pressure = [1e-3]
amplitude = [1e-4, 1e-3, 1e-2]
friction = [1.0, 0.1]
frequency = [1e-2]
grains = [40]
seed = [1]

[run]
warmup_cycles = 1
cycles = 1
samples_per_cycle = 40
"#;
    let dir = tempfile::tempdir().unwrap();
    let plan = dir.path().join("plan.toml");
    std::fs::write(&plan, SHARED).unwrap();
    for trial in 0..8 {
        let out = dir.path().join(format!("sweep{trial}"));
        let children: Vec<_> = (0..6)
            .map(|k| {
                Command::new(env!("CARGO_BIN_EXE_granrheo"))
                    .args(["sweep", "--quiet", "--threads", "1", "--plan"])
                    .arg(&plan)
                    .arg("--out")
                    .arg(&out)
                    .args(["--point", &k.to_string()])
                    .stderr(std::process::Stdio::piped())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for (k, c) in children.into_iter().enumerate() {
            let o = c.wait_with_output().unwrap();
            assert!(
                o.status.success(),
                "trial {trial}, point {k}: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        // One frictionless packing serves all six points.
        let packings: Vec<_> = std::fs::read_dir(out.join("packings"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            packings,
            vec!["P1e-3_N40_seed1.ckpt".to_owned()],
            "trial {trial}"
        );
        let points = std::fs::read_dir(out.join("points")).unwrap().count();
        assert_eq!(points, 6, "trial {trial}");
        // The rows appended by six processes, and the table rebuilt from the
        // point folders, hold every point once.
        assert_eq!(rows(&out).len(), 6, "trial {trial}: {:?}", rows(&out));
        let (ok, _, err) = sweep(&[
            "--plan",
            plan.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(ok, "{err}");
        assert_eq!(rows(&out).len(), 6);
        let leftovers: Vec<_> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with('.') || n.ends_with(".lock") || n.contains("partial"))
            .collect();
        assert!(leftovers.is_empty(), "{leftovers:?}");
    }
}

/// A plan of three points on one 120-grain packing, run as a step sweep.
fn step_sweep_plan(amplitude: &str, frequency: &str, protocol: &str) -> String {
    format!(
        r#"
[grid]
pressure = [1e-3]
amplitude = {amplitude}
friction = [1.0]
frequency = {frequency}
grains = [120]
seed = [1]

[run]
warmup_cycles = 1
cycles = 2
samples_per_cycle = 40
protocol = "{protocol}"
"#
    )
}

fn storage_bits(dir: &Path) -> u64 {
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    s["storage_modulus"].as_f64().unwrap().to_bits()
}

/// One step sweep of a plan against `run`'s on the same packing.
struct StepSweepCase {
    plan: String,
    /// The point folders in the sweep's order.
    keys: [&'static str; 3],
    /// `run`'s flags: the fixed drive and the swept list (in the plan's
    /// order, which `run` sorts as the plan does).
    run_flags: [&'static str; 4],
    /// `run`'s step folders, in the sweep's order.
    steps: [&'static str; 3],
}

/// A plan's step sweep runs its points on one packing in ascending order,
/// each from the state the one before left: its points are, bit for bit,
/// the steps of `run --amplitudes` (or `--frequencies`) on the same
/// packing, and a point lost after a crash is redone from the state its
/// predecessor kept.
fn plan_sweep_is_the_step_sweep_of_run_and_resumes(case: &StepSweepCase) {
    let dir = tempfile::tempdir().unwrap();
    let plan = dir.path().join("plan.toml");
    std::fs::write(&plan, &case.plan).unwrap();
    let out = dir.path().join("sweep");
    let (p, o) = (plan.to_str().unwrap(), out.to_str().unwrap());
    let (ok, _, err) = sweep(&["--plan", p, "--out", o]);
    assert!(ok, "{err}");
    assert_eq!(rows(&out).len(), 3);
    let points = out.join("points");
    for key in case.keys {
        assert!(points.join(key).join("state.ckpt").exists(), "{key}");
    }

    let reference = dir.path().join("steps");
    let packing = out.join("packings").join("P1e-3_N120_seed1.ckpt");
    let run = Command::new(env!("CARGO_BIN_EXE_granrheo"))
        .args(["run", "--packing", packing.to_str().unwrap()])
        .args(["--pressure", "1e-3", "--friction", "1"])
        .args(case.run_flags)
        .args([
            "--warmup-cycles",
            "1",
            "--cycles",
            "2",
            "--samples-per-cycle",
            "40",
        ])
        .args(["--out", reference.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    for (key, step) in case.keys.iter().zip(case.steps) {
        assert_eq!(
            storage_bits(&points.join(key)),
            storage_bits(&reference.join("steps").join(step)),
            "{key}"
        );
    }

    // The last point lost: redone from the second's state, to the same bits.
    let last = points.join(case.keys[2]);
    let bits = storage_bits(&last);
    std::fs::remove_dir_all(&last).unwrap();
    let (ok, _, err) = sweep(&["--plan", p, "--out", o]);
    assert!(ok, "{err}");
    assert_eq!(storage_bits(&last), bits);
    assert_eq!(rows(&out).len(), 3);
}

#[test]
fn a_plans_amplitude_sweep_is_the_step_sweep_of_run_and_resumes() {
    plan_sweep_is_the_step_sweep_of_run_and_resumes(&StepSweepCase {
        plan: step_sweep_plan("[1e-2, 1e-4, 1e-3]", "[2e-3]", "amplitude_sweep"),
        keys: [
            "P1e-3_mu1_N120_seed1_f2e-3_g1e-4",
            "P1e-3_mu1_N120_seed1_f2e-3_g1e-3",
            "P1e-3_mu1_N120_seed1_f2e-3_g1e-2",
        ],
        run_flags: ["--frequency", "2e-3", "--amplitudes", "1e-2,1e-4,1e-3"],
        steps: ["00_g1e-4", "01_g1e-3", "02_g1e-2"],
    });
}

#[test]
fn a_plans_frequency_sweep_is_the_step_sweep_of_run_and_resumes() {
    plan_sweep_is_the_step_sweep_of_run_and_resumes(&StepSweepCase {
        plan: step_sweep_plan("[1e-3]", "[4e-3, 1e-3, 2e-3]", "frequency_sweep"),
        keys: [
            "P1e-3_mu1_N120_seed1_f1e-3_g1e-3",
            "P1e-3_mu1_N120_seed1_f2e-3_g1e-3",
            "P1e-3_mu1_N120_seed1_f4e-3_g1e-3",
        ],
        run_flags: ["--amplitude", "1e-3", "--frequencies", "4e-3,1e-3,2e-3"],
        steps: ["00_f1e-3", "01_f2e-3", "02_f4e-3"],
    });
}

/// A mixed plan sweeps the amplitudes below `fresh_from_ratio` on one
/// packing and measures those at or above it from the fresh packing: the
/// swept points are the amplitude sweep's, the fresh one the fresh plan's,
/// bit for bit.
#[test]
fn a_mixed_plan_sweeps_below_its_ratio_and_starts_fresh_above() {
    let dir = tempfile::tempdir().unwrap();
    let run_plan = |name: &str, text: String| {
        let plan = dir.path().join(format!("{name}.toml"));
        std::fs::write(&plan, text).unwrap();
        let out = dir.path().join(name);
        let (ok, _, err) = sweep(&[
            "--plan",
            plan.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(ok, "{name}: {err}");
        out.join("points")
    };
    let amplitudes = "[1e-2, 1e-4, 1e-3]";
    let mixed = run_plan(
        "mixed",
        step_sweep_plan(amplitudes, "[2e-3]", "amplitude_sweep") + "fresh_from_ratio = 5\n",
    );
    let swept = run_plan(
        "swept",
        step_sweep_plan(amplitudes, "[2e-3]", "amplitude_sweep"),
    );
    let fresh = run_plan("fresh", step_sweep_plan(amplitudes, "[2e-3]", "fresh"));
    let key = |g: &str| format!("P1e-3_mu1_N120_seed1_f2e-3_g{g}");
    for g in ["1e-4", "1e-3"] {
        assert_eq!(
            storage_bits(&mixed.join(key(g))),
            storage_bits(&swept.join(key(g))),
            "{g}"
        );
    }
    let g = key("1e-2");
    assert_eq!(storage_bits(&mixed.join(&g)), storage_bits(&fresh.join(&g)));
    assert_ne!(storage_bits(&mixed.join(&g)), storage_bits(&swept.join(&g)));
    assert!(
        !mixed.join(&g).join("state.ckpt").exists(),
        "a fresh point keeps no state"
    );
}
