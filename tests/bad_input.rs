//! Bad input of every kind: a one-line error naming the field and its
//! range, a non-zero exit, never a panic; blow-ups are detected and named.

mod common;

use glam::DVec2;
use granrheo::sim::{BoxSpec, GrainSpec, SimError, SimParams, World};
use std::process::Command;

fn granrheo(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_granrheo"))
        .args(args)
        .output()
        .expect("binary runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn assert_refused(args: &[&str], needle: &str) {
    let (code, _, err) = granrheo(args);
    assert_ne!(code, 0, "{args:?} was accepted");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    let first = err.lines().next().unwrap_or("");
    assert!(first.starts_with("error"), "{args:?}: {err}");
    assert!(
        first.contains(needle),
        "{args:?}: expected '{needle}' in: {first}"
    );
    assert_eq!(
        err.trim().lines().count(),
        1,
        "{args:?}: not one line: {err}"
    );
}

fn scene(text: &str) -> (tempfile::TempDir, String) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scene.toml");
    std::fs::write(&path, text).unwrap();
    let p = path.display().to_string();
    (dir, p)
}

#[test]
fn prepare_flags_out_of_range_are_refused_by_name() {
    let out = std::env::temp_dir().join("granrheo-never-written.ckpt");
    let out = out.to_str().unwrap();
    assert_refused(&["prepare", "--grains", "10", "--packing", out], "grains");
    assert_refused(
        &["prepare", "--grains", "0", "--packing", out],
        "multiple of 4",
    );
    assert_refused(
        &["prepare", "--friction", "-0.5", "--packing", out],
        "friction_coeff",
    );
    assert_refused(
        &["prepare", "--pressure", "0", "--packing", out],
        "pressure",
    );
    assert_refused(
        &["prepare", "--pressure", "-1e-3", "--packing", out],
        "pressure",
    );
    assert_refused(
        &["prepare", "--dt", "0.6", "--grains", "40", "--packing", out],
        "numerics.dt",
    );
    assert_refused(
        &["prepare", "--grains", "4", "--packing", out],
        "at least 12 grains",
    );
    assert_refused(&["prepare", "--dt", "NaN", "--packing", out], "numerics.dt");
    assert_refused(
        &["prepare", "--dt", "-0.05", "--packing", out],
        "numerics.dt",
    );
    // Valid for a step, too small for a preparation's step-counted jam test.
    assert_refused(
        &[
            "prepare",
            "--dt",
            "1e-6",
            "--grains",
            "40",
            "--packing",
            out,
        ],
        "must be >= 1e-5 for a preparation",
    );
    assert_refused(
        &["prepare", "--grains", "abc", "--packing", out],
        "invalid value",
    );
    assert_refused(
        &[
            "prepare",
            "--threads",
            "5000",
            "--grains",
            "8",
            "--packing",
            out,
        ],
        "threads",
    );
    assert!(!std::path::Path::new(out).exists());
}

#[test]
fn the_dt_bound_message_gives_the_allowed_range() {
    let (_, _, err) = granrheo(&[
        "prepare",
        "--dt",
        "0.6",
        "--grains",
        "40",
        "--packing",
        "/tmp/x.ckpt",
    ]);
    assert!(err.contains("must be in (0, "), "{err}");
    assert!(err.contains("stability bound"), "{err}");
}

/// Large μ at a Δt above the tangential stick bound would blow up in the
/// preparation; it is refused before anything runs, naming the bound.
#[test]
fn large_friction_needs_the_tangential_dt_bound() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p.ckpt");
    let out = out.to_str().unwrap();
    let (code, _, err) = granrheo(&[
        "prepare",
        "--friction",
        "10",
        "--grains",
        "40",
        "--packing",
        out,
    ]);
    assert_ne!(code, 0);
    assert!(err.contains("numerics.dt"), "{err}");
    assert!(err.contains("tangential stick bound"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    // Below the bound it runs.
    let (code, _, err) = granrheo(&[
        "prepare",
        "--friction",
        "10",
        "--dt",
        "0.025",
        "--grains",
        "40",
        "--packing",
        out,
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn scene_errors_name_the_offending_entry() {
    let base = "[box]\nkind = \"periodic\"\nlx = 10.0\nly = 10.0\n";
    let (_d, p) = scene(&format!(
        "{base}[[grain]]\nx = 1.0\ny = 1.0\n[[grain]]\nx = 1.5\ny = 1.0\n"
    ));
    assert_refused(&["run", "--scene", &p], "grain[1]");
    let walls = "[box]\nkind = \"walls\"\nlx = 10.0\nly = 6.0\n";
    let (_d, p) = scene(&format!("{walls}[[grain]]\nx = 1.0\ny = 4.0\n"));
    assert_refused(&["run", "--scene", &p], "grain[0].y");
    let (_d, p) = scene(&format!(
        "{base}[material]\nfriction_coeff = -1\n[[grain]]\nx = 1.0\ny = 1.0\n"
    ));
    assert_refused(&["run", "--scene", &p], "material.friction_coeff");
    let (_d, p) = scene(&format!(
        "{base}[material]\nfrictoin = 0.3\n[[grain]]\nx = 1.0\ny = 1.0\n"
    ));
    assert_refused(&["run", "--scene", &p], "frictoin");
    let (_d, p) =
        scene("[box]\nkind = \"periodic\"\nlx = 2.0\nly = 10.0\n[[grain]]\nx = 1.0\ny = 1.0\n");
    assert_refused(&["run", "--scene", &p], "box.lx");
    let (_d, p) = scene(&format!(
        "{base}[[grain]]\nx = 1.0\ny = 1.0\ndiameter = -1\n"
    ));
    assert_refused(&["run", "--scene", &p], "grain[0].diameter");
    let (_d, p) = scene(&format!(
        "{base}[numerics]\ndt = 0\n[[grain]]\nx = 1.0\ny = 1.0\n"
    ));
    assert_refused(&["run", "--scene", &p], "numerics.dt");
    // A grain that would cross half its diameter in one step could pass
    // through another unseen; one spun past a radian per step likewise.
    let (_d, p) = scene(&format!(
        "{base}[[grain]]\nx = 1.0\ny = 1.0\nvx = 100.0\n[[grain]]\nx = 5.0\ny = 1.0\nvx = -1.0\n"
    ));
    assert_refused(&["run", "--scene", &p], "grain[0].vx");
    let (_d, p) = scene(&format!(
        "{base}[[grain]]\nx = 1.0\ny = 1.0\n[[grain]]\nx = 5.0\ny = 1.0\nomega = 1e300\n"
    ));
    assert_refused(&["run", "--scene", &p], "grain[1].omega");
    let (_d, p) = scene("this is = not [valid toml");
    assert_refused(&["run", "--scene", &p], "scene");
    let (_d, p) = scene(base);
    assert_refused(&["run", "--scene", &p], "no grains");
    // Boxes too large to size a grid or a wall row for: refused before
    // anything is allocated (sizing them would abort the process, out of
    // memory).
    let grain = "[[grain]]\nx = 1.0\ny = 1.0\n";
    for (text, field) in [
        ("kind = \"periodic\"\nlx = 1e12\nly = 10.0", "box.lx"),
        ("kind = \"periodic\"\nlx = 10.0\nly = 1e12", "box.ly"),
        ("kind = \"walls\"\nlx = 1e12\nly = 10.0", "box.lx"),
        ("kind = \"walls\"\nlx = 10.0\nly = 1e12", "box.walls"),
    ] {
        let (_d, p) = scene(&format!("[box]\n{text}\n{grain}"));
        assert_refused(&["run", "--scene", &p], field);
    }
    // The largest box allowed, nearly empty, runs (on a coarser grid).
    let (_d, p) = scene(&format!(
        "[box]\nkind = \"periodic\"\nlx = 1e5\nly = 1e5\n[run]\nsteps = 20\n{grain}"
    ));
    let (code, _, err) = granrheo(&["run", "--scene", &p]);
    assert_eq!(code, 0, "{err}");
    assert_refused(
        &["run", "--scene", "/nonexistent/scene.toml"],
        "No such file",
    );
}

#[test]
fn bad_checkpoints_and_bench_flags_are_refused() {
    let (_d, p) = scene("not a checkpoint at all");
    assert_refused(
        &[
            "bench",
            "throughput",
            "--grains",
            "8",
            "--packing",
            &p,
            "--steps",
            "10",
        ],
        "not a granrheo checkpoint",
    );
    assert_refused(&["bench", "throughput", "--steps", "0"], "steps");
    assert_refused(&["bench", "throughput", "--blocks", "0"], "--blocks");
    for (flag, value) in [("--cycles", "0"), ("--frequency", "0")] {
        assert_refused(
            &[
                "bench",
                "stability",
                "--grains",
                "40",
                "--ratios",
                "0.5",
                flag,
                value,
            ],
            flag,
        );
    }
    assert_refused(
        &["bench", "throughput", "--steps", "3", "--blocks", "4"],
        "--blocks",
    );
}

/// What the parser refuses is one line naming the flag, like the rest.
#[test]
fn command_line_errors_are_one_line_naming_the_flag() {
    assert_refused(
        &["run", "--grains", "-4"],
        "for '--grains <GRAINS>': must be a whole number >= 0",
    );
    assert_refused(&["run", "--seed", "abc"], "--seed");
    // A negative number reaches the flag's own range check (not clap's
    // unknown-flag message).
    assert_refused(
        &["bench", "live", "--seconds", "-0.5"],
        "invalid --seconds: must be > 0 (got -0.5)",
    );
    // Port 0 would bind a port the printed addresses do not name.
    if cfg!(feature = "record") {
        assert_refused(&["serve", "--grpc-port", "0"], "invalid --grpc-port");
    }
    assert_refused(
        &["plot", "nowhere", "--bootstrap", "1000000000"],
        "invalid --bootstrap: must be in [2, 100000]",
    );
    assert_refused(&["run", "--preset", "bogus"], "possible values: quick");
    for cycles in ["5", "2+0", "4000000000+4000000000", "a+b"] {
        assert_refused(
            &["bench", "accuracy", "--dry-run", "--sweep-cycles", cycles],
            "--sweep-cycles",
        );
    }
    assert_refused(
        &["bench", "accuracy", "--dry-run", "--points", "1,0.1,1"],
        "invalid --points: must not repeat a value",
    );
    assert_refused(&["prepare"], "--packing");
    assert_refused(&["run", "--no-such-flag"], "--no-such-flag");
    // clap's suggestion stays on the line.
    assert_refused(
        &["run", "--presure", "1e-3"],
        "a similar argument exists: '--pressure'",
    );
    assert_refused(
        &[
            "prepare",
            "--packing",
            "x.ckpt",
            "--preparation",
            "frictionles",
        ],
        "[possible values: frictionless, frictional]",
    );
    assert_refused(&["frobnicate"], "frobnicate");
    let (code, out, _) = granrheo(&["run", "--help"]);
    assert_eq!(code, 0);
    assert!(out.contains("Usage"), "{out}");
}

/// The viewer's inputs are checked before its window opens (a failure shown
/// only in the window would hang --screenshot and --bench-seconds).
#[cfg(feature = "gui")]
#[test]
fn viewer_inputs_are_refused_before_the_window_opens() {
    let rolling = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/scenes/rolling.toml");
    assert_refused(&["view", "--scene", rolling], "has no walls");
    // A negative size is named as the window's, not read as an unknown flag
    // (clap's generic message).
    assert_refused(
        &["view", "--window", "-5x900"],
        "invalid --window: expected WIDTHxHEIGHT with each in [200, 10000] (got -5x900)",
    );
    // A state-point flag with --packing is refused, not silently ignored.
    assert_refused(
        &[
            "view",
            "--packing",
            "/nonexistent.ckpt",
            "--frequency",
            "1e-2",
        ],
        "invalid --frequency: not applied to a --packing",
    );
    assert_refused(
        &["view", "--pressure", "0", "--bench-seconds", "2"],
        "invalid pressure",
    );
    assert_refused(
        &["view", "--paused", "--bench-seconds", "2"],
        "invalid --paused",
    );
    assert_refused(
        &[
            "view",
            "--packing",
            "/nonexistent.ckpt",
            "--bench-seconds",
            "2",
        ],
        "reading the packing /nonexistent.ckpt",
    );
    assert_refused(
        &["view", "--amplitudes", "1e-3,1e-3", "--bench-seconds", "2"],
        "invalid amplitudes: must not repeat",
    );
    assert_refused(
        &["view", "--cycles", "3", "--bench-seconds", "2"],
        "invalid --cycles",
    );
    assert_refused(
        &["view", "--amplitudes", "1e-3,2", "--bench-seconds", "2"],
        "invalid --amplitudes: the panel takes",
    );
}

/// Flags that the chosen mode would ignore are refused, not dropped.
#[test]
fn run_flags_of_the_other_mode_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let packing = dir.path().join("p.ckpt");
    let (code, _, err) = granrheo(&[
        "prepare",
        "--grains",
        "40",
        "--packing",
        packing.to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    let p = packing.to_str().unwrap();
    let out = dir.path().join("never");
    let o = out.to_str().unwrap();
    for (flag, value) in [
        ("--dump", "d.json"),
        ("--steps", "10"),
        ("--grains", "400"),
        ("--seed", "7"),
    ] {
        assert_refused(&["run", "--packing", p, flag, value, "--out", o], flag);
    }
    // A negative Δt is named as Δt, not as the sample count derived from it.
    assert_refused(&["run", "--dt", "-0.05", "--out", o], "numerics.dt");
    assert!(!out.exists());
}

#[test]
fn a_blow_up_stops_with_the_step_and_the_pair_and_the_dump_is_still_written() {
    // Two grains at enormous speed: the spring cannot stop them in time.
    let text = "[box]\nkind = \"periodic\"\nlx = 10.0\nly = 10.0\n[material]\nfriction_coeff = 0.0\n\
                [run]\nsteps = 100\n[[grain]]\nx = 4.0\ny = 5.0\nvx = 4.0\n[[grain]]\nx = 6.0\ny = 5.0\nvx = -4.0\n";
    let (dir, p) = scene(text);
    let dump = dir.path().join("out.json");
    let (code, _, err) = granrheo(&["run", "--scene", &p, "--dump", dump.to_str().unwrap()]);
    assert_ne!(code, 0);
    assert!(err.contains("blow-up at step"), "{err}");
    assert!(err.contains("grains 0 and 1"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    let d: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dump).unwrap()).unwrap();
    assert_eq!(d["grains"].as_array().unwrap().len(), 2);
}

#[test]
fn a_non_finite_state_is_caught_in_the_step_it_appears() {
    let mut w = common::periodic_world(SimParams::default(), 40, 12.0, 0.1, 0.0, 1);
    w.run(10).unwrap();
    w.grains.vel[7].x = f64::NAN;
    let e = w.step().unwrap_err();
    assert!(matches!(e, SimError::NonFinite { grain: 7, .. }), "{e}");
    assert!(e.to_string().contains("step 11"), "{e}");
}

/// `specs` between walls 6 apart in a box 6 wide (6 disks a row).
fn walled_world(specs: &[GrainSpec]) -> World {
    let walls = BoxSpec::Walls {
        lx: 6.0,
        y_bottom: -3.0,
        y_top: 3.0,
    };
    World::new(SimParams::default(), walls, specs).unwrap()
}

#[test]
fn a_grain_pushed_through_a_wall_is_reported() {
    let specs = [GrainSpec {
        pos: DVec2::new(2.0, 0.0),
        // Just below the speed limit (half a diameter per step).
        vel: DVec2::new(0.0, -9.5),
        omega: 0.0,
        diameter: 1.0,
        fixed: false,
    }];
    let mut w = walled_world(&specs);
    let e = w.run(200).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(
            e,
            SimError::Escaped { grain: 0, .. } | SimError::Overlap { i: 0, .. }
        ),
        "{msg}"
    );
}

/// A grain set moving faster than half its diameter per step (from
/// outside, where the scene's check cannot see it) is stopped by the health
/// check, named, before it can pass through another unseen.
#[test]
fn a_grain_too_fast_for_the_step_is_reported() {
    let specs = [GrainSpec {
        pos: DVec2::new(2.0, 0.0),
        vel: DVec2::ZERO,
        omega: 0.0,
        diameter: 1.0,
        fixed: false,
    }];
    let mut w = walled_world(&specs);
    w.grains.vel[0] = DVec2::new(1e3, 0.0);
    let e = w.run(200).unwrap_err();
    assert!(matches!(e, SimError::TooFast { grain: 0, .. }), "{e}");
    assert!(e.to_string().contains("half its diameter per step"), "{e}");
}

/// The walls and the grain arrays are public: a world whose walls no
/// longer match its wall disks stops with an error naming both counts, not
/// a panic, and the state is left as it was.
#[test]
fn walls_changed_behind_the_worlds_back_are_refused_by_the_step() {
    let specs = [GrainSpec::at_rest(DVec2::new(2.0, 0.0), 1.0)];
    let walled = walled_world(&specs);
    let mut w = walled.clone();
    w.walls = None;
    let e = w.step().unwrap_err();
    assert!(
        matches!(
            e,
            SimError::WallsMismatch {
                walls: 0,
                disks: 12,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("12 wall disks"), "{e}");
    assert_eq!(w.state_hash(), {
        let mut before = walled.clone();
        before.walls = None;
        before.state_hash()
    });
    let mut w = walled.clone();
    w.walls.as_mut().unwrap().base_x.pop();
    assert!(matches!(w.step(), Err(SimError::WallsMismatch { .. })));
    let mut w = walled;
    w.step().unwrap();
}

/// A checkpoint whose wall disk could move (a non-zero inverse mass, here
/// the smallest subnormal) is refused when it is read: a rebuild would give
/// the disk pairs of its own, which the pass's tables forbid.
#[test]
fn a_checkpoint_with_a_movable_wall_disk_is_refused() {
    let mut w = walled_world(&[GrainSpec::at_rest(DVec2::new(2.0, 0.0), 1.0)]);
    let ng = w.grains.n_grains;
    w.grains.inv_mass[ng] = 5e-324;
    let bytes = granrheo::protocol::checkpoint::encode(&w, None, "{}");
    let e = granrheo::protocol::checkpoint::decode(&bytes).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("wall disk") && !msg.contains('\n'), "{msg}");
    w.grains.inv_mass[ng] = 0.0;
    w.grains.inv_inertia[ng + 3] = 1.0;
    let bytes = granrheo::protocol::checkpoint::encode(&w, None, "{}");
    assert!(granrheo::protocol::checkpoint::decode(&bytes).is_err());
    w.grains.inv_inertia[ng + 3] = 0.0;
    let bytes = granrheo::protocol::checkpoint::encode(&w, None, "{}");
    let mut back = granrheo::protocol::checkpoint::decode(&bytes).expect("a sound world loads");
    back.world.run(2).expect("and steps");
}

/// A reader that leaves before the output ends (`granrheo … | head -1`;
/// here a pipe whose reader is closed before the command starts) is no
/// error: the job finishes, writes its files and exits 0, without the panic
/// `println!` gives on a closed pipe. A failed write of a result to stdout
/// (a full disk) fails the command with one line.
#[test]
fn a_closed_stdout_pipe_neither_panics_nor_stops_the_job() {
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("p40.ckpt");
    let ckpt_s = ckpt.to_str().unwrap().to_owned();
    let out_dir = dir.path().join("run");
    let out_s = out_dir.to_str().unwrap().to_owned();
    let jobs: [Vec<&str>; 4] = [
        vec![
            "prepare",
            "--grains",
            "40",
            "--seed",
            "3",
            "--packing",
            &ckpt_s,
        ],
        vec![
            "run",
            "--packing",
            &ckpt_s,
            "--warmup-cycles",
            "0",
            "--cycles",
            "1",
            "--out",
            &out_s,
        ],
        vec!["sweep", "--plan", "assets/plans/paper.toml", "--list"],
        vec!["bench", "throughput", "--grains", "40", "--steps", "20"],
    ];
    for args in jobs {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let out = Command::new(env!("CARGO_BIN_EXE_granrheo"))
            .args(&args)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .stdout(Stdio::from(writer))
            .stderr(Stdio::piped())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
        assert!(out.status.success(), "{args:?}: {err}");
    }
    assert!(ckpt.is_file());
    assert!(out_dir.join("summary.json").is_file());
    {
        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .expect("/dev/full (Linux)");
        let out = Command::new(env!("CARGO_BIN_EXE_granrheo"))
            .args(["sweep", "--plan", "assets/plans/paper.toml", "--list"])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .stdout(Stdio::from(full))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains("writing the list to stdout"), "{err}");
    }
}

/// In a parallel run each chunk's thread checks its own grains and pairs
/// (the step's blow-up check); a fault among the helper thread's grains is
/// found there and named exactly as a one-thread run names it.
#[test]
fn a_fault_in_the_second_chunk_is_named_as_on_one_thread() {
    let mut w = common::small_packing().world.clone();
    w.parallel_min_pairs = 0;
    let n = w.grains.n_grains;
    // A contact between two of the last grains (the last chunk's), pressed
    // 0.05 deeper: less than half the skin (no rebuild), past a limit of
    // 0.03 that every other contact is far below.
    let g = &w.grains;
    let (i, push) = w
        .neighbors()
        .pairs
        .iter()
        .rev()
        .filter(|p| (p.j as usize) < n && (p.i as usize) > 3 * n / 4)
        .find_map(|p| {
            let (i, j) = (p.i as usize, p.j as usize);
            let rij = g.pos[i] - g.pos[j] + p.image;
            (rij.length() < 0.5 * (g.diameter[i] + g.diameter[j]))
                .then(|| (i, -0.05 * rij.normalize()))
        })
        .expect("a contact among the last grains");
    w.grains.pos[i] += push;
    w.params.numerics.max_overlap_fraction = 0.03;
    let fault = |threads: usize| {
        let mut w = w.clone();
        common::on_threads(threads, || w.step().unwrap_err())
    };
    let one = fault(1);
    assert!(
        matches!(one, SimError::Overlap { i: k, .. } | SimError::Overlap { j: k, .. } if k == i),
        "{one}"
    );
    assert_eq!(fault(2), one);
}

/// A deprecated flag name still works, with a one-line note naming the
/// current one; the current names give no note.
#[test]
fn renamed_flags_work_under_their_old_names_with_a_note() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("p.ckpt");
    let c = ckpt.to_str().unwrap();
    let (code, _, err) = granrheo(&["prepare", "--grains", "40", "--quiet", "--out", c]);
    assert_eq!(code, 0, "{err}");
    assert!(ckpt.exists());
    assert_eq!(
        err.trim(),
        "note: --out of `granrheo prepare` is now --packing (the old name is accepted until 0.4)"
    );
    let args = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let notes = granrheo::cli::deprecation_notes(&args(&[
        "bench",
        "accuracy",
        "--jobs=2",
        "--reference-warmup",
        "3",
    ]));
    assert_eq!(notes.len(), 2, "{notes:?}");
    assert!(notes[0].contains("--jobs of `granrheo bench accuracy` is now --threads"));
    assert!(notes[1].contains("is now --reference-warmup-cycles"));
    let notes = granrheo::cli::deprecation_notes(&args(&["run", "--record", "x.rrd"]));
    assert_eq!(notes.len(), 1);
    assert!(notes[0].contains("is now --save"));
    // `--out` is a folder of `run`, and the new names are quiet.
    assert!(granrheo::cli::deprecation_notes(&args(&["run", "--out", "d"])).is_empty());
    assert!(
        granrheo::cli::deprecation_notes(&args(&["prepare", "--packing", "p.ckpt"])).is_empty()
    );
}
