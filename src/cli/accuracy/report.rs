//! The tables, the CSV and the Pareto plot of `bench accuracy`.

use std::fmt::Write as _;

use super::super::plot::{Figure, Series, figure};
use super::{AccuracyArgs, PointTable, Row, pareto};

/// Seconds with the digits that mean something.
fn seconds(s: f64) -> String {
    if !s.is_finite() {
        "–".into()
    } else if s < 10.0 {
        format!("{s:.2}")
    } else {
        format!("{s:.0}")
    }
}

/// One setting over all points: its mean cost per run and its worst error.
struct Overall {
    name: String,
    seconds: f64,
    grain_steps: f64,
    error: f64,
    /// Worst error of G′ alone (both definitions) over the points.
    storage_error: f64,
    /// Worst error over the points divided by that point's noise floor.
    error_over_floor: f64,
}

fn overall(tables: &[PointTable]) -> Vec<Overall> {
    let Some(first) = tables.first() else {
        return Vec::new();
    };
    (0..first.rows.len())
        .map(|i| {
            let rows: Vec<&Row> = tables.iter().map(|t| &t.rows[i]).collect();
            let n = rows.len() as f64;
            let ok = rows.iter().all(|r| r.outcome == "ok");
            let nan_unless = |v: f64| if ok { v } else { f64::NAN };
            Overall {
                name: rows[0].setting.name.clone(),
                seconds: nan_unless(rows.iter().map(|r| r.seconds).sum::<f64>() / n),
                grain_steps: rows[0].grain_steps,
                error: nan_unless(rows.iter().map(|r| r.error()).fold(0.0, f64::max)),
                storage_error: nan_unless(
                    rows.iter()
                        .map(|r| r.errors[0].max(r.errors[2]))
                        .fold(0.0, f64::max),
                ),
                error_over_floor: nan_unless(
                    tables
                        .iter()
                        .map(|t| t.rows[i].error() / t.floor[0].max(t.floor[1]))
                        .fold(0.0, f64::max),
                ),
            }
        })
        .collect()
}

/// One row of a point's table, as the CSV and the Markdown both write it.
struct ReportRow<'a> {
    /// P̂ of the study.
    pressure: f64,
    table: &'a PointTable,
    row: &'a Row,
    /// On the point's Pareto front.
    on_front: bool,
}

impl ReportRow<'_> {
    /// The row's CSV line (see the header in [`write_outputs`]).
    fn csv(&self) -> String {
        let (t, r, s) = (self.table, self.row, &self.row.setting);
        format!(
            "{},{},\"{}\",{},{},{},{},{},{},{},{:.4e},{:.2},{},{},{},{},{},{},{},{},{},{},{},{},{},\"{}\"",
            t.ratio,
            t.ratio * self.pressure,
            s.name,
            s.numerics.grains,
            s.numerics.frequency,
            s.numerics.dt,
            s.numerics.skin,
            s.warmup,
            s.cycles,
            s.seeds.len(),
            r.grain_steps,
            r.seconds,
            r.moduli[0],
            r.moduli[1],
            r.moduli[2],
            r.moduli[3],
            r.errors[0],
            r.errors[1],
            r.errors[2],
            r.errors[3],
            t.floor[0],
            t.floor[1],
            t.floor[2],
            t.floor[3],
            self.on_front,
            r.outcome.replace('"', "'")
        )
    }

    /// The row's Markdown line: the moduli and errors of a run that
    /// finished, dashes and the outcome otherwise.
    fn markdown(&self) -> String {
        let (r, s) = (self.row, &self.row.setting);
        let setting = format!(
            "| {} | {} | {:e} | {:.4} | {} | {}+{} | {} | {:.2e} |",
            s.name,
            s.numerics.grains,
            s.numerics.frequency,
            s.numerics.dt,
            s.numerics.skin,
            s.warmup,
            s.cycles,
            s.seeds.len(),
            r.grain_steps,
        );
        if r.outcome == "ok" {
            format!(
                "{setting} {} | {:.4e} | {:.4e} | {:.1e} | {:.1e} | {:.1e} | {:.1e} | {} |",
                seconds(r.seconds),
                r.moduli[0],
                r.moduli[1],
                r.errors[0],
                r.errors[1],
                r.errors[2],
                r.errors[3],
                if self.on_front { "●" } else { "" }
            )
        } else {
            format!("{setting} – | – | – | – | – | – | – | {} |", r.outcome)
        }
    }
}

pub(super) fn write_outputs(a: &AccuracyArgs, tables: &[PointTable]) -> anyhow::Result<()> {
    let mut csv = String::from(
        "gamma0_over_P,strain_amplitude,setting,grains,frequency,dt,skin,warmup_cycles,cycles,seeds,grain_steps,seconds,G_storage,G_loss,G_storage_fourier,G_loss_fourier,err_storage,err_loss,err_storage_fourier,err_loss_fourier,floor_storage,floor_loss,floor_storage_fourier,floor_loss_fourier,pareto,outcome\n",
    );
    let mut md = format!(
        "# Run time against error\n\nP̂ = {}, μ = {}; reference: N = {}, f = {}, Δt = {}, {} + {} cycles, M = {}, seeds 1–{}. \
         Errors are |Δ|/|G_ref| against the reference on the same seeds; the noise floor is the reference's \
         spread between packings (sd/|mean|). Seconds: one thread per run, two runs sharing the two cores, mean per seed. \
         Settings with fewer cycles are read off the first w + m cycles of the same runs. An amplitude sweep W+C is \
         one sweep per seed up through the points in ascending γ0 on the reference's packing, W + C cycles per step \
         as `run --amplitudes` runs it; its cost is one step's. Δt ×1.5 and ×2 are run \
         without the contact network's Δt guard, which refuses them in `run` (bound 0.064 for these packings).\n",
        a.pressure,
        a.friction,
        a.reference_grains,
        a.reference_frequency,
        a.reference_dt,
        a.reference_warmup_cycles,
        a.reference_cycles,
        a.samples_per_cycle,
        a.seeds
    );
    let mut series = Vec::new();
    for t in tables {
        series.push(point_section(a, t, (&mut md, &mut csv)));
    }
    sweep_section(tables, &mut md);
    let fronts = overall_section(tables, &mut md);
    std::fs::create_dir_all(&a.out)?;
    std::fs::write(a.out.join("accuracy.csv"), csv)?;
    std::fs::write(a.out.join("accuracy.md"), &md)?;
    pareto_figure(a, tables, series, fronts)?;
    out!("{md}");
    Ok(())
}

/// Point `t`'s Markdown section and CSV rows; its series of the plot.
fn point_section(
    a: &AccuracyArgs,
    t: &PointTable,
    (md, csv): (&mut String, &mut String),
) -> Series {
    let points: Vec<(f64, f64)> = t.rows.iter().map(|r| (r.seconds, r.error())).collect();
    let front = pareto(&points);
    let _ = write!(
        md,
        "\n## γ0/P̂ = {} (γ0 = {:e})\n\nReference G′ = {:.5e}, G″ = {:.5e}, G′₁ = {:.5e}, G″₁ = {:.5e}; \
         noise floor G′ {:.1e}, G″ {:.1e}, G′₁ {:.1e}, G″₁ {:.1e}.\n\n\
         | setting | N | f | Δt | skin | cycles | seeds | grain-steps | s | G′ | G″ | ΔG′/G′ | ΔG″/G″ | ΔG′₁/G′₁ | ΔG″₁/G″₁ | front |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        t.ratio,
        t.ratio * a.pressure,
        t.reference[0],
        t.reference[1],
        t.reference[2],
        t.reference[3],
        t.floor[0],
        t.floor[1],
        t.floor[2],
        t.floor[3]
    );
    for (i, r) in t.rows.iter().enumerate() {
        let row = ReportRow {
            pressure: a.pressure,
            table: t,
            row: r,
            on_front: front.contains(&i),
        };
        let _ = writeln!(csv, "{}", row.csv());
        let _ = writeln!(md, "{}", row.markdown());
    }
    Series {
        name: format!("γ0/P = {}", t.ratio),
        points,
        line: false,
        marks: true,
        y_err: Vec::new(),
    }
}

/// A signed relative difference as a percentage with its sign.
fn percent(v: f64) -> String {
    let p = 100.0 * v;
    if p.abs() < 0.005 {
        "0.00 %".into()
    } else if p.abs() < 0.05 {
        format!("{p:.2} %")
    } else {
        format!("{p:+.1} %")
    }
    .replace('-', "−")
}

/// The amplitude-sweep rows against the fresh reference, packing by
/// packing: whether a step's difference is the same sign on every packing
/// (the sweep's own bias) or scattered about zero (the spread between
/// trajectories), and whether the mean lies inside the spread between
/// packings. Nothing when no row is swept.
fn sweep_section(tables: &[PointTable], md: &mut String) {
    fn swept(t: &PointTable) -> impl Iterator<Item = &Row> {
        t.rows
            .iter()
            .filter(|r| r.setting.swept && r.outcome == "ok")
    }
    if tables.iter().all(|t| swept(t).next().is_none()) {
        return;
    }
    let _ = write!(
        md,
        "\n## Amplitude sweeps against fresh packings, packing by packing\n\n\
         Each step's (G − G_ref)/G_ref on each packing against the reference on the same packing, their mean, \
         and the spread between packings; *inside* when the mean's magnitude is below the spread.\n\n\
         | γ0/P̂ | setting | modulus | mean | per packing | spread between packings | |\n|---|---|---|---|---|---|---|\n"
    );
    for t in tables {
        for row in swept(t) {
            for (k, modulus) in ["G′", "G″"].iter().enumerate() {
                let values: Vec<f64> = row.per_seed.iter().map(|d| d[k]).collect();
                let mean = values.iter().sum::<f64>() / values.len().max(1) as f64;
                let list: Vec<String> = values.iter().map(|&v| percent(v)).collect();
                let inside = if mean.abs() < t.floor[k] {
                    "inside"
                } else if t.floor[k].is_finite() {
                    "outside"
                } else {
                    ""
                };
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | {} | {} | {:.1} % | {} |",
                    t.ratio,
                    row.setting.name,
                    modulus,
                    percent(mean),
                    list.join(", "),
                    100.0 * t.floor[k],
                    inside
                );
            }
        }
    }
}

/// The two Pareto fronts over all points, as (points, front indices): on
/// the worse of G′ and G″, and on G′ alone.
type Fronts = ((Vec<(f64, f64)>, Vec<usize>), (Vec<(f64, f64)>, Vec<usize>));

/// The section of all points (mean seconds, worst error) and its fronts.
fn overall_section(tables: &[PointTable], md: &mut String) -> Fronts {
    let all = overall(tables);
    let points: Vec<(f64, f64)> = all.iter().map(|o| (o.seconds, o.error)).collect();
    let front = pareto(&points);
    let storage_points: Vec<(f64, f64)> =
        all.iter().map(|o| (o.seconds, o.storage_error)).collect();
    let storage_front = pareto(&storage_points);
    let _ = write!(
        md,
        "\n## All points: mean seconds per run, worst error over the points\n\n\
         Two fronts: on the worse of G′ and G″ (●), and on G′ alone (○).\n\n\
         | setting | grain-steps | s | max(ΔG′/G′, ΔG″/G″) | over the noise floor | max ΔG′/G′ (both definitions) | front |\n|---|---|---|---|---|---|---|\n"
    );
    for (i, o) in all.iter().enumerate() {
        let _ = writeln!(
            md,
            "| {} | {:.2e} | {} | {:.1e} | {:.2} | {:.1e} | {}{} |",
            o.name,
            o.grain_steps,
            seconds(o.seconds),
            o.error,
            o.error_over_floor,
            o.storage_error,
            if front.contains(&i) { "●" } else { "" },
            if storage_front.contains(&i) {
                "○"
            } else {
                ""
            }
        );
    }
    ((points, front), (storage_points, storage_front))
}

/// `pareto.png`/`.svg`: every point's settings, both fronts and the largest
/// noise floor.
fn pareto_figure(
    a: &AccuracyArgs,
    tables: &[PointTable],
    mut series: Vec<Series>,
    ((points, front), (storage_points, storage_front)): Fronts,
) -> anyhow::Result<()> {
    series.push(Series {
        name: "front: max(ΔG′/G′, ΔG″/G″), worst point".into(),
        points: front.iter().map(|&i| points[i]).collect(),
        line: true,
        marks: true,
        y_err: Vec::new(),
    });
    series.push(Series {
        name: "front: ΔG′/G′ only, worst point".into(),
        points: storage_front.iter().map(|&i| storage_points[i]).collect(),
        line: true,
        marks: true,
        y_err: Vec::new(),
    });
    let floor = tables
        .iter()
        .map(|t| t.floor[0].max(t.floor[1]))
        .filter(|f| f.is_finite())
        .fold(f64::NAN, f64::max);
    let xs: Vec<f64> = points
        .iter()
        .map(|p| p.0)
        .filter(|x| x.is_finite())
        .collect();
    if floor.is_finite() && !xs.is_empty() {
        let (lo, hi) = xs
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(l, h), &x| (l.min(x), h.max(x)));
        series.push(Series {
            name: "noise floor (largest)".into(),
            points: vec![(lo, floor), (hi, floor)],
            line: true,
            marks: false,
            y_err: Vec::new(),
        });
    }
    let has_data = series.iter().any(|s| {
        s.points
            .iter()
            .any(|&(x, y)| x > 0.0 && y > 0.0 && x.is_finite() && y.is_finite())
    });
    if has_data {
        figure(
            &a.out,
            "pareto",
            &Figure {
                title: "run time against error",
                x_label: "seconds per run (one thread)",
                y_label: "max(|ΔG′|/G′, |ΔG″|/G″)",
                log_x: true,
                log_y: true,
                square: false,
            },
            &series,
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::{PointTable, Row, Setting};
    use super::sweep_section;
    use crate::cli::campaign::Numerics;

    fn row(name: &str, swept: bool, per_seed: Vec<[f64; 2]>) -> Row {
        Row {
            setting: Setting {
                name: name.into(),
                numerics: Numerics {
                    grains: 4000,
                    frequency: 1e-4,
                    dt: 0.05,
                    skin: 0.3,
                },
                warmup: 2,
                cycles: 5,
                seeds: vec![1, 2, 3],
                swept,
            },
            seconds: 1.0,
            grain_steps: 1.0,
            moduli: [1.0; 4],
            errors: [0.0; 4],
            per_seed,
            outcome: "ok".into(),
        }
    }

    #[test]
    fn a_sweep_step_reads_inside_or_outside_the_spread_from_its_signed_mean() {
        let table = PointTable {
            ratio: 10.0,
            floor: [0.01, 0.05, 0.01, 0.05],
            reference: [1.0; 4],
            rows: vec![
                row("paper (reference)", false, vec![[0.0; 2]; 3]),
                row(
                    "amplitude sweep 2+5",
                    true,
                    vec![[0.10, -0.02], [0.12, 0.03], [0.08, 0.0]],
                ),
            ],
        };
        let mut md = String::new();
        sweep_section(std::slice::from_ref(&table), &mut md);
        assert!(
            md.contains("| 10 | amplitude sweep 2+5 | G′ | +10.0 % | +10.0 %, +12.0 %, +8.0 % | 1.0 % | outside |"),
            "{md}"
        );
        // Scattered about zero: a mean of +0.3 % against a 5 % spread.
        assert!(
            md.contains("| G″ | +0.3 % | −2.0 %, +3.0 %, 0.00 % | 5.0 % | inside |"),
            "{md}"
        );
        assert!(!md.contains("paper (reference)"), "{md}");
        // No swept rows, no section.
        let mut none = String::new();
        let fresh = PointTable {
            rows: vec![row("paper (reference)", false, Vec::new())],
            ..table
        };
        sweep_section(std::slice::from_ref(&fresh), &mut none);
        assert!(none.is_empty());
    }
}
