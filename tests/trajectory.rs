//! The LAMMPS dumps of `--trajectory` and `--contacts`: read back they
//! are the state `--dump` writes, a measurement with them is the same run
//! as without, and OVITO's own Python module loads both (grains, box,
//! contacts as bonds with their forces).

use std::path::Path;
use std::process::Command;

fn granrheo() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granrheo"))
}

fn run_ok(args: &[&str], dir: &Path) -> String {
    let out = granrheo().args(args).current_dir(dir).output().unwrap();
    assert!(
        out.status.success(),
        "granrheo {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[path = "common/lammps.rs"]
mod lammps;
use lammps::frames;

const SCENE: &str = "[packing]\ngrains = 48\nseed = 3\npressure = 1e-3\n\n[walls]\npressure = 1e-3\nstrain_amplitude = 1e-2\nfrequency = 1e-2\n\n[run]\nsteps = 300\nthreads = 1\n";

#[test]
fn the_dumps_hold_the_state_that_dump_writes() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("scene.toml"), SCENE).unwrap();
    let said = run_ok(
        &[
            "run",
            "--scene",
            "scene.toml",
            "--dump",
            "state.json",
            "--trajectory",
            "t.dump",
            "--contacts",
            "c.dump",
            "--trajectory-every",
            "100",
        ],
        dir.path(),
    );
    assert!(
        said.contains("frames written to t.dump and c.dump"),
        "{said}"
    );
    let atoms = frames(&dir.path().join("t.dump"));
    let contacts = frames(&dir.path().join("c.dump"));
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("state.json")).unwrap())
            .unwrap();
    let steps: Vec<u64> = atoms.iter().map(|f| f.step).collect();
    let end = state["step"].as_u64().unwrap();
    assert_eq!(steps, [end - 300, end - 200, end - 100, end]);
    assert_eq!(contacts.iter().map(|f| f.step).collect::<Vec<_>>(), steps);
    let last = atoms.last().unwrap();
    let lx = state["lx"].as_f64().unwrap();
    assert_eq!(last.bounds[0], [0.0, lx]);
    let walls = &state["walls"]["y"];
    assert_eq!(
        last.bounds[1],
        [walls[0].as_f64().unwrap(), walls[1].as_f64().unwrap()]
    );
    // Grains first (type 1), then the wall disks (type 2).
    let grains = state["grains"].as_array().unwrap();
    let types = last.column("type");
    assert!(types[..grains.len()].iter().all(|&t| t == 1.0));
    assert!(types[grains.len()..].iter().all(|&t| t == 2.0));
    assert!(types.len() > grains.len());
    let col = |name| last.column(name);
    let (ids, x, y, radius) = (col("id"), col("x"), col("y"), col("radius"));
    let (fx, fy, tqz, omega) = (col("fx"), col("fy"), col("tqz"), col("omegaz"));
    for (k, g) in grains.iter().enumerate() {
        let v = |key: &str| g[key].as_f64().unwrap();
        assert_eq!(ids[k], (k + 1) as f64);
        assert_eq!(x[k], v("x").rem_euclid(lx), "x of grain {k}");
        assert_eq!(y[k], v("y"));
        assert_eq!(radius[k], 0.5 * v("diameter"));
        assert_eq!((fx[k], fy[k], tqz[k]), (v("fx"), v("fy"), v("torque")));
        assert_eq!(omega[k], v("omega"));
    }
    let c = contacts.last().unwrap();
    let listed = state["contacts"].as_array().unwrap();
    assert!(listed.len() > 40, "{} contacts", listed.len());
    assert_eq!(c.rows.len(), listed.len());
    let (id1, id2, f_n, f_t) = (
        c.column("id1"),
        c.column("id2"),
        c.column("fn"),
        c.column("ft"),
    );
    let (overlap, sliding, wall) = (c.column("overlap"), c.column("sliding"), c.column("wall"));
    for (k, e) in listed.iter().enumerate() {
        let v = |key: &str| e[key].as_f64().unwrap();
        assert_eq!((id1[k], id2[k]), (v("i") + 1.0, v("j") + 1.0));
        assert_eq!(f_n[k], v("normal_force"));
        assert_eq!(f_t[k], v("tangential_force"));
        assert_eq!(overlap[k], v("overlap"));
        assert_eq!(sliding[k] == 1.0, e["sliding"].as_bool().unwrap());
        assert_eq!(wall[k] == 1.0, e["kind"] == "wall");
    }
    assert!(wall.contains(&1.0) && wall.contains(&0.0));
}

#[test]
fn a_measurement_with_dumps_is_the_same_run_and_ovito_reads_them() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    run_ok(
        &[
            "prepare",
            "--grains",
            "80",
            "--pressure",
            "1e-3",
            "--seed",
            "2",
            "--quiet",
            "--packing",
            "p.ckpt",
        ],
        d,
    );
    let shear = [
        "run",
        "--packing",
        "p.ckpt",
        "--amplitude",
        "1e-2",
        "--frequency",
        "1e-2",
        "--warmup-cycles",
        "0",
        "--cycles",
        "1",
        "--samples-per-cycle",
        "40",
        "--threads",
        "1",
        "--quiet",
    ];
    let with = [
        &shear[..],
        &[
            "--out",
            "with",
            "--trajectory",
            "t.dump",
            "--contacts",
            "c.dump",
            "--trajectory-frames",
            "8",
        ],
    ]
    .concat();
    run_ok(&with, d);
    run_ok(&[&shear[..], &["--out", "without"]].concat(), d);
    let read = |p: &str| std::fs::read(d.join(p)).unwrap();
    assert!(
        read("with/timeseries.csv") == read("without/timeseries.csv"),
        "the dumps changed the run"
    );
    let atoms = frames(&d.join("t.dump"));
    // 8 frames per cycle from the shear's start, and the state after it.
    assert_eq!(atoms.len(), 9);

    let python = std::env::var("GRANRHEO_PYTHON").unwrap_or_else(|_| "python3".into());
    let script = r#"
import sys
try:
    from ovito.io import import_file
    from ovito.modifiers import LoadTrajectoryModifier
except ImportError as e:
    sys.exit(f"OVITO's Python module is missing ({e}); scripts/test.sh installs ovito==3.17.0")
p = import_file("t.dump")
m = LoadTrajectoryModifier()
m.source.load("c.dump", columns=["Particle Identifiers.1", "Particle Identifiers.2",
    "Force Normal", "Force Tangential", "Overlap", "Sliding", "Wall"])
p.modifiers.append(m)
n = p.source.num_frames
d = p.compute(n - 1)
b = d.particles.bonds
print(n, d.particles.count, d.cell[0, 0], b.count, float(max(b["Force Normal"])))
"#;
    let out = Command::new(&python)
        .args(["-c", script])
        .current_dir(d)
        .output()
        .unwrap_or_else(|e| panic!("{python} not found ({e}); scripts/test.sh installs it"));
    assert!(
        out.status.success(),
        "OVITO could not read the dumps:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let said = String::from_utf8_lossy(&out.stdout);
    let v: Vec<f64> = said
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    let last = atoms.last().unwrap();
    let contacts = frames(&d.join("c.dump"));
    let c = contacts.last().unwrap();
    assert_eq!(v[0], 9.0, "frames: {said}");
    assert_eq!(v[1], last.rows.len() as f64, "particles: {said}");
    assert!((v[2] - last.bounds[0][1]).abs() < 1e-9, "cell: {said}");
    assert_eq!(v[3], c.rows.len() as f64, "bonds: {said}");
    let max_fn = c.column("fn").into_iter().fold(f64::MIN, f64::max);
    assert!((v[4] - max_fn).abs() <= 1e-9 * max_fn, "|f_n|: {said}");
}

#[test]
fn frames_that_do_not_divide_a_cycle_are_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let out = granrheo()
        .args([
            "run",
            "--grains",
            "40",
            "--frequency",
            "1e-2",
            "--trajectory",
            "t.dump",
            "--trajectory-frames",
            "7",
            "--quiet",
        ])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("--trajectory-frames 7") && err.contains("[1, 200]"),
        "{err}"
    );
}
