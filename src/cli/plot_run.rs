//! `granrheo plot RUN_DIR`: the figures of one measurement folder: its
//! Lissajous loops, time series, contact-force fabric and per-cycle moduli.

use std::path::Path;

use anyhow::Context;

use super::plot::{Figure, Series, column, figure, read_csv};

/// Figures of the measurement in `dir`, written to `out`. Returns their
/// names.
pub fn plot_run(dir: &Path, out: &Path) -> anyhow::Result<Vec<String>> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut made = Vec::new();
    lissajous(dir, out, &mut made)?;
    time_series(dir, out, &mut made)?;
    fabric(dir, out, &mut made)?;
    moduli(dir, out, &mut made)?;
    Ok(made)
}

fn series(name: String, points: Vec<(f64, f64)>, line: bool) -> Series {
    Series {
        name,
        points,
        line,
        marks: !line,
        y_err: Vec::new(),
    }
}

fn plain<'a>(title: &'a str, x_label: &'a str, y_label: &'a str) -> Figure<'a> {
    Figure {
        title,
        x_label,
        y_label,
        log_x: false,
        log_y: false,
        square: false,
    }
}

/// σ̃ against γ/γ0, one curve per cycle.
fn lissajous(dir: &Path, out: &Path, made: &mut Vec<String>) -> anyhow::Result<()> {
    let (h, rows) = read_csv(&dir.join("lissajous.csv"))?;
    let (c, g, s) = (
        column(&h, "cycle")?,
        column(&h, "strain_over_amplitude")?,
        column(&h, "sigma_tilde")?,
    );
    let mut cycles: Vec<u64> = rows.iter().map(|r| r[c] as u64).collect();
    cycles.dedup();
    let curves: Vec<Series> = cycles
        .iter()
        .map(|&k| {
            let mut points: Vec<(f64, f64)> = rows
                .iter()
                .filter(|r| r[c] as u64 == k)
                .map(|r| (r[g], r[s]))
                .collect();
            // Closed: the loop's last point joins its first.
            if let Some(&p) = points.first() {
                points.push(p);
            }
            series(format!("cycle {}", k + 1), points, true)
        })
        .collect();
    figure(
        out,
        "lissajous",
        &plain(
            "Stress against strain, per measured cycle",
            "γ/γ0",
            "σ̃ (σ_xy minus its cycle's mean)",
        ),
        &curves,
    )?;
    made.push("lissajous".into());
    Ok(())
}

/// σ_xy, γ, L_y, φ and z against time.
fn time_series(dir: &Path, out: &Path, made: &mut Vec<String>) -> anyhow::Result<()> {
    let (h, rows) = read_csv(&dir.join("timeseries.csv"))?;
    let t = column(&h, "sim_time")?;
    for (col, name, label) in [
        ("sigma_xy", "timeseries_stress", "σ_xy"),
        ("strain", "timeseries_strain", "γ"),
        ("height", "timeseries_height", "L_y"),
        ("packing_fraction", "timeseries_packing_fraction", "φ"),
        ("coordination", "timeseries_coordination", "z"),
    ] {
        let k = column(&h, col)?;
        let points = rows.iter().map(|r| (r[t], r[k])).collect();
        let title = format!("{label} against time");
        figure(
            out,
            name,
            &plain(&title, "t", label),
            &[series(label.to_owned(), points, true)],
        )?;
        made.push(name.into());
    }
    Ok(())
}

/// ζ_N(θ) and ζ_T(θ) as polar curves, with their fits, at each phase of
/// the cycle where the fabric was taken.
fn fabric(dir: &Path, out: &Path, made: &mut Vec<String>) -> anyhow::Result<()> {
    let (h, rows) = read_csv(&dir.join("fabric.csv"))?;
    if rows.is_empty() {
        return Ok(());
    }
    let (p, th) = (column(&h, "phase")?, column(&h, "theta")?);
    let mut phases: Vec<f64> = rows.iter().map(|r| r[p]).collect();
    phases.dedup();
    for (col, fit, name, label) in [
        ("zeta_N", "zeta_N_fit", "fabric_normal", "ζ_N"),
        ("zeta_T", "zeta_T_fit", "fabric_tangential", "ζ_T"),
    ] {
        let (v, f) = (column(&h, col)?, column(&h, fit)?);
        let mut curves = Vec::new();
        for &phase in &phases {
            // The bins cover 0 … 2π: closed by repeating the first.
            let polar = |k: usize| {
                let mut pts: Vec<(f64, f64)> = rows
                    .iter()
                    .filter(|r| r[p] == phase)
                    .map(|r| {
                        let (s, c) = r[th].sin_cos();
                        (r[k] * c, r[k] * s)
                    })
                    .collect();
                if let Some(&q) = pts.first() {
                    pts.push(q);
                }
                pts
            };
            let at = format!("Ωt/2π = {phase}");
            curves.push(series(format!("{label}, {at}"), polar(v), false));
            curves.push(series(format!("fit, {at}"), polar(f), true));
        }
        let title = format!("{label}(θ) as a polar curve");
        let (x_label, y_label) = (format!("{label} cos θ"), format!("{label} sin θ"));
        let fig = Figure {
            square: true,
            ..plain(&title, &x_label, &y_label)
        };
        figure(out, name, &fig, &curves)?;
        made.push(name.into());
    }
    Ok(())
}

/// G′ and G″ of every measured cycle.
fn moduli(dir: &Path, out: &Path, made: &mut Vec<String>) -> anyhow::Result<()> {
    let path = dir.join("summary.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let s: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("reading {}", path.display()))?;
    let warmup = s["params"]["warmup_cycles"].as_f64().unwrap_or(0.0);
    let per_cycle = |key: &str| -> Vec<(f64, f64)> {
        s[key]
            .as_array()
            .map(|v| {
                v.iter()
                    .enumerate()
                    .filter_map(|(k, g)| Some((warmup + k as f64 + 1.0, g.as_f64()?)))
                    .collect()
            })
            .unwrap_or_default()
    };
    let curves = vec![
        series("G′".into(), per_cycle("storage_modulus_cycles"), false),
        series("G″".into(), per_cycle("loss_modulus_cycles"), false),
        series(
            "G′₁".into(),
            per_cycle("storage_modulus_fourier_cycles"),
            false,
        ),
        series(
            "G″₁".into(),
            per_cycle("loss_modulus_fourier_cycles"),
            false,
        ),
    ]
    .into_iter()
    .filter(|c| !c.points.is_empty())
    .collect::<Vec<_>>();
    anyhow::ensure!(
        !curves.is_empty(),
        "{} has no per-cycle moduli",
        path.display()
    );
    figure(
        out,
        "moduli_per_cycle",
        &plain("Moduli of each measured cycle", "cycle", "modulus"),
        &curves,
    )?;
    made.push("moduli_per_cycle".into());
    Ok(())
}
