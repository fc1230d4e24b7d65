//! `granrheo plot` on a small sweep: every figure is produced (PNG and SVG,
//! not empty) and fits.json holds the fitted numbers.

use std::process::Command;

#[test]
fn a_small_sweep_gives_every_figure_and_the_fits() {
    let dir = tempfile::tempdir().unwrap();
    let plan = dir.path().join("plan.toml");
    std::fs::write(
        &plan,
        "[grid]\npressure = [1e-3, 3e-4]\namplitude = [1e-4, 1e-3, 1e-2]\nfriction = [1.0]\nfrequency = [2e-3, 6e-3]\n\
         grains = [120]\nseed = [1]\n[run]\nwarmup_cycles = 1\ncycles = 2\nsamples_per_cycle = 40\n",
    )
    .unwrap();
    let out = dir.path().join("sweep");
    let s = Command::new(env!("CARGO_BIN_EXE_granrheo"))
        .args([
            "sweep",
            "--quiet",
            "--plan",
            plan.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let figs = dir.path().join("figs");
    let p = Command::new(env!("CARGO_BIN_EXE_granrheo"))
        .args([
            "plot",
            out.to_str().unwrap(),
            "--out",
            figs.to_str().unwrap(),
            "--bootstrap",
            "20",
        ])
        .output()
        .unwrap();
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    for name in [
        "collapse_storage",
        "collapse_loss",
        "residual_modulus",
        "moduli_frequency",
        "loss_frequency",
        "lissajous",
        "fabric",
        "fabric_polar",
        "fabric_b",
        "fabric_c",
        "coupled_stress",
    ] {
        for ext in ["png", "svg"] {
            let f = figs.join(format!("{name}.{ext}"));
            let size = std::fs::metadata(&f)
                .unwrap_or_else(|_| panic!("{} missing", f.display()))
                .len();
            assert!(size > 5_000, "{} is only {size} bytes", f.display());
        }
        let svg = std::fs::read_to_string(figs.join(format!("{name}.svg"))).unwrap();
        assert!(
            svg.matches("<polyline").count() + svg.matches("<circle").count() > 3,
            "{name}.svg draws no data"
        );
    }
    let fits: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("fits.json")).unwrap()).unwrap();
    assert!(
        fits["beta_storage"].is_number() && fits["beta_loss"].is_number(),
        "{fits}"
    );
    assert!(fits["residual_modulus_fit"]["g1"].is_number());
    assert_eq!(fits["per_pressure"].as_array().unwrap().len(), 2);
    // Two frequencies: G″ against Ω̂ at the one small strain (γ0/P̂ = 0.1 at
    // P̂ = 1e-3; 0.33 at 3e-4 is above --plateau-ratio).
    let loss = fits["small_strain_loss_vs_frequency"].as_array().unwrap();
    assert_eq!(loss.len(), 1, "{loss:?}");
    assert_eq!(loss[0]["pressure"], 1e-3);
    assert_eq!(loss[0]["gamma0_over_p"], 0.1);
    assert_eq!(loss[0]["frequencies"], 2);
    assert!(loss[0]["slope"].is_number() && loss[0]["loss_per_omega"].is_number());

    // One μ asked for: its own fits and figures, the others' kept.
    let plot = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_granrheo"))
            .arg("plot")
            .arg(&out)
            .args(args)
            .output()
            .unwrap()
    };
    let p = plot(&["--friction", "1", "--bootstrap", "20"]);
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    assert!(out.join("fits_mu1.json").exists());
    assert!(out.join("figures_mu1/collapse_storage.png").exists());
    assert!(
        out.join("fits.json").exists(),
        "the plot without --friction is kept"
    );
    // A folder kept without its time series (as docs/validation/paper/):
    // every figure but the coupled stress, the fits, and a line naming the
    // missing file.
    for point in std::fs::read_dir(out.join("points")).unwrap() {
        std::fs::remove_file(point.unwrap().path().join("timeseries.csv")).unwrap();
    }
    let trimmed = dir.path().join("figs_trimmed");
    let p = plot(&["--out", trimmed.to_str().unwrap(), "--bootstrap", "20"]);
    let err = String::from_utf8_lossy(&p.stderr);
    assert!(p.status.success(), "{err}");
    assert!(
        err.contains("coupled_stress not made") && err.contains("timeseries.csv"),
        "{err}"
    );
    assert!(!trimmed.join("coupled_stress.png").exists());
    for name in ["collapse_storage", "lissajous", "fabric", "fabric_polar"] {
        assert!(
            trimmed.join(format!("{name}.svg")).exists(),
            "{name} missing"
        );
    }
    for (args, flag) in [
        (&["--plateau-ratio", "-1"][..], "--plateau-ratio"),
        (&["--plateau-ratio", "nan"][..], "--plateau-ratio"),
        (&["--bootstrap", "0"][..], "--bootstrap"),
    ] {
        let p = plot(args);
        let err = String::from_utf8_lossy(&p.stderr);
        assert!(!p.status.success(), "{args:?} accepted");
        assert!(
            err.contains(flag) && err.trim().lines().count() == 1,
            "{err}"
        );
    }
}

/// `plot RUN_DIR` on one measurement's folder: every figure of the run.
#[test]
fn plot_of_a_single_run_writes_its_figures() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_granrheo"))
        .args([
            "run",
            "--grains",
            "40",
            "--frequency",
            "1e-2",
            "--warmup-cycles",
            "1",
            "--cycles",
            "2",
            "--quiet",
            "--out",
        ])
        .arg(d.join("run"))
        .output()
        .unwrap();
    assert!(run.status.success(), "{run:?}");
    let plot = || {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_granrheo"))
            .arg("plot")
            .arg(d.join("run"))
            .output()
            .unwrap();
        assert!(out.status.success(), "{out:?}");
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let said = plot();
    assert!(said.contains("9 figures"), "{said}");
    for name in [
        "lissajous",
        "timeseries_stress",
        "timeseries_strain",
        "timeseries_height",
        "timeseries_packing_fraction",
        "timeseries_coordination",
        "fabric_normal",
        "fabric_tangential",
        "moduli_per_cycle",
    ] {
        for ext in ["png", "svg"] {
            let p = d.join("run/figures").join(format!("{name}.{ext}"));
            let size = std::fs::metadata(&p)
                .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
                .len();
            assert!(size > 1000, "{} is {size} bytes", p.display());
        }
    }
    // The per-cycle moduli figure shows both measured cycles' G′.
    let svg = std::fs::read_to_string(d.join("run/figures/moduli_per_cycle.svg")).unwrap();
    assert!(svg.contains("G′") && svg.contains("G″"));
    // A folder with granrheo 0.2's column names still plots to the same
    // figures.
    let old_names = [
        ("strain_over_amplitude", "gamma_over_gamma0"),
        ("coupled_stress", "R"),
        ("sim_time", "t"),
        ("strain", "gamma"),
        ("height", "L_y"),
        ("packing_fraction", "phi"),
        ("coordination", "z"),
    ];
    for file in ["timeseries.csv", "lissajous.csv"] {
        let path = d.join("run").join(file);
        let text = std::fs::read_to_string(&path).unwrap();
        let (head, rest) = text.split_once('\n').unwrap();
        let head = head
            .split(',')
            .map(|c| {
                old_names
                    .iter()
                    .find(|(n, _)| *n == c)
                    .map_or(c, |(_, o)| *o)
            })
            .collect::<Vec<_>>()
            .join(",");
        std::fs::write(&path, format!("{head}\n{rest}")).unwrap();
    }
    std::fs::remove_dir_all(d.join("run/figures")).unwrap();
    assert!(plot().contains("9 figures"));
    let svg_old = std::fs::read_to_string(d.join("run/figures/timeseries_strain.svg")).unwrap();
    assert!(svg_old.contains("γ"));
}
