//! `granrheo plot DIR --out FIGDIR`: the paper's figure types from a
//! sweep folder (PNG and SVG, plotters), and the fitted numbers in
//! `DIR/fits.json` (`fits_mu‹μ›.json` for one μ asked for).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use serde_json::json;

mod chart;

use chart::register_font;
pub(crate) use chart::{Figure, Series, figure};

use crate::protocol::fits::{
    Curve, LinearFit, collapse_with_bootstrap, crossing, peak, plateau, residual_modulus_fit,
};

/// Flags of `plot`.
#[derive(Debug, Args)]
pub struct PlotArgs {
    /// A sweep folder (with results.csv and points/), or the folder of one
    /// measurement (with summary.json: its Lissajous loops, time series,
    /// fabric and per-cycle moduli).
    pub dir: PathBuf,
    /// Where to write the figures (default DIR/figures).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// γ0/P below which a point counts in the plateau G′_res.
    #[arg(long, allow_hyphen_values = true, default_value_t = 0.2)]
    pub plateau_ratio: f64,
    /// Bootstrap resamples for the exponents' errors.
    #[arg(long, default_value_t = 200)]
    pub bootstrap: usize,
    /// Friction coefficient to plot (default: the most common in the sweep);
    /// with it the fits go to DIR/fits_mu<μ>.json and the figures (unless
    /// --out) to DIR/figures_mu<μ>.
    #[arg(long, allow_hyphen_values = true)]
    pub friction: Option<f64>,
}

/// G′_res of the curve at `pressure`.
fn plateau_of(curves: &[Curve], pressure: f64, ratio: f64) -> f64 {
    curves
        .iter()
        .find(|c| c.pressure == pressure)
        .map_or(f64::NAN, |c| plateau(c, ratio))
}

/// G″ against Ω̂ = 2πf at the small strains of each pressure (γ0/P̂ at
/// most `ratio`), where the paper finds G″/k_n ∝ Ω̂ ξ̂_n: one entry per
/// pressure and γ0/P̂ measured at two frequencies or more. Each amplitude
/// is fitted on its own because G″ grows with γ0 even at small strain, so
/// pooling amplitudes measured at some frequencies only would bias the
/// slope. Two fits: the log–log slope (1 if G″ ∝ Ω̂) and the straight line
/// G″ = G″_0 + η Ω̂, whose intercept G″_0 is the rate-independent part
/// (sliding contacts) the paper's law leaves out.
fn small_strain_loss(rows: &[Row], mu: f64, ratio: f64) -> Vec<LossAgainstFrequency> {
    // Keyed by the bits of P̂ and of γ0/P̂ rounded to 9 significant digits
    // (the grid's ratio, whatever the round-off of γ0 = ratio × P̂): both
    // positive, so the map's order is by P̂, then γ0/P̂.
    let mut groups: BTreeMap<(u64, u64), BTreeMap<u64, Vec<f64>>> = BTreeMap::new();
    for r in rows
        .iter()
        .filter(|r| r.friction == mu && r.amplitude / r.pressure <= ratio && r.loss > 0.0)
    {
        let rounded: f64 = format!("{:.8e}", r.amplitude / r.pressure)
            .parse()
            .unwrap_or(r.amplitude / r.pressure);
        groups
            .entry((r.pressure.to_bits(), rounded.to_bits()))
            .or_default()
            .entry(r.frequency.to_bits())
            .or_default()
            .push(r.loss);
    }
    groups
        .into_iter()
        .filter(|(_, m)| m.len() >= 2)
        .filter_map(|((p, g), m)| {
            let (omega, loss): (Vec<f64>, Vec<f64>) = m
                .iter()
                .map(|(f, v)| {
                    (
                        2.0 * std::f64::consts::PI * f64::from_bits(*f),
                        v.iter().sum::<f64>() / v.len() as f64,
                    )
                })
                .unzip();
            let ln = |v: &[f64]| v.iter().map(|x| x.ln()).collect::<Vec<_>>();
            let log_fit = crate::protocol::fits::linear_fit(&ln(&omega), &ln(&loss))?;
            let line = crate::protocol::fits::linear_fit(&omega, &loss)?;
            Some(LossAgainstFrequency {
                pressure: f64::from_bits(p),
                gamma0_over_p: f64::from_bits(g),
                frequencies: omega.len(),
                omega,
                loss_modulus: loss,
                slope: log_fit.slope,
                slope_error: log_fit.slope_error,
                loss_at_zero_frequency: line.intercept,
                loss_at_zero_frequency_error: line.intercept_error,
                loss_per_omega: line.slope,
                loss_per_omega_error: line.slope_error,
            })
        })
        .collect()
}

/// The small-strain G″ against Ω̂ at one P̂ and γ0/P̂: an entry of
/// `small_strain_loss_vs_frequency` in fits.json (errors `null` from two
/// frequencies).
#[derive(Debug, serde::Serialize)]
struct LossAgainstFrequency {
    pressure: f64,
    gamma0_over_p: f64,
    frequencies: usize,
    omega: Vec<f64>,
    loss_modulus: Vec<f64>,
    slope: f64,
    slope_error: f64,
    loss_at_zero_frequency: f64,
    loss_at_zero_frequency_error: f64,
    loss_per_omega: f64,
    loss_per_omega_error: f64,
}

/// One row of results.csv.
#[derive(Clone, Debug)]
struct Row {
    key: String,
    pressure: f64,
    amplitude: f64,
    friction: f64,
    frequency: f64,
    storage: f64,
    loss: f64,
}

fn read_rows(dir: &Path) -> anyhow::Result<Vec<Row>> {
    let path = dir.join("results.csv");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .context("results.csv is empty")?
        .split(',')
        .collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .with_context(|| format!("results.csv has no column {name}"))
    };
    let (ik, ip, ia, im, ifr, is, il) = (
        col("key")?,
        col("pressure")?,
        col("amplitude")?,
        col("friction")?,
        col("frequency")?,
        col("storage_modulus")?,
        col("loss_modulus")?,
    );
    let mut rows = Vec::new();
    for (n, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let num = |i: usize| -> anyhow::Result<f64> {
            f.get(i).and_then(|s| s.parse().ok()).with_context(|| {
                format!(
                    "results.csv line {}: bad number in column {}",
                    n + 2,
                    header[i]
                )
            })
        };
        rows.push(Row {
            key: f.get(ik).map(|s| (*s).to_owned()).unwrap_or_default(),
            pressure: num(ip)?,
            amplitude: num(ia)?,
            friction: num(im)?,
            frequency: num(ifr)?,
            storage: num(is)?,
            loss: num(il)?,
        });
    }
    anyhow::ensure!(
        !rows.is_empty(),
        "{} has no finished points",
        path.display()
    );
    Ok(rows)
}

/// Mean over seeds (and N) of the rows at each (μ, f, P, γ0).
fn curves(rows: &[Row], friction: f64, frequency: f64, loss: bool) -> Vec<Curve> {
    let mut by_p: BTreeMap<u64, BTreeMap<u64, Vec<f64>>> = BTreeMap::new();
    for r in rows
        .iter()
        .filter(|r| r.friction == friction && r.frequency == frequency)
    {
        let v = if loss { r.loss } else { r.storage };
        by_p.entry(r.pressure.to_bits())
            .or_default()
            .entry(r.amplitude.to_bits())
            .or_default()
            .push(v);
    }
    by_p.into_iter()
        .map(|(p, m)| Curve {
            pressure: f64::from_bits(p),
            points: m
                .into_iter()
                .map(|(g, v)| (f64::from_bits(g), v.iter().sum::<f64>() / v.len() as f64))
                .collect(),
        })
        .collect()
}

pub(crate) fn read_csv(path: &Path) -> anyhow::Result<(Vec<String>, Vec<Vec<f64>>)> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(str::to_owned)
        .collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    Ok((header, rows))
}

/// The index of column `name`, or of its granrheo 0.2 name
/// (`RENAMED_COLUMNS`).
pub(crate) fn column(header: &[String], name: &str) -> anyhow::Result<usize> {
    let old = super::output::RENAMED_COLUMNS
        .iter()
        .chain(&[("strain_over_amplitude", "gamma_over_gamma0")])
        .find(|(new, _)| *new == name)
        .map(|(_, old)| *old);
    header
        .iter()
        .position(|h| h == name)
        .or_else(|| old.and_then(|o| header.iter().position(|h| h == o)))
        .with_context(|| format!("no column {name}"))
}

pub fn run(a: PlotArgs) -> anyhow::Result<()> {
    register_font()?;
    anyhow::ensure!(
        a.plateau_ratio.is_finite() && a.plateau_ratio > 0.0,
        "invalid --plateau-ratio: must be a finite number > 0 (got {})",
        a.plateau_ratio
    );
    anyhow::ensure!(
        (2..=100_000).contains(&a.bootstrap),
        "invalid --bootstrap: must be in [2, 100000] resamples (got {})",
        a.bootstrap
    );
    if !a.dir.join("results.csv").exists() && a.dir.join("summary.json").exists() {
        let out = a.out.clone().unwrap_or_else(|| a.dir.join("figures"));
        let made = super::plot_run::plot_run(&a.dir, &out)?;
        outln!(
            "{} figures (png and svg) written to {}: {}",
            made.len(),
            out.display(),
            made.join(", ")
        );
        return Ok(());
    }
    let rows = read_rows(&a.dir)?;
    // One μ asked for: its own files, so that a plot per μ keeps the others'.
    let suffix = a.friction.map_or(String::new(), |mu| format!("_mu{mu}"));
    let fits_path = a.dir.join(format!("fits{suffix}.json"));
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| a.dir.join(format!("figures{suffix}")));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let study = Study::of(&a, &rows, out)?;
    study.collapse_figures()?;
    study.residual_modulus_figure()?;
    study.frequency_figure()?;
    let at_p0 = study.points_at_first_pressure();
    study.lissajous_figure(&at_p0)?;
    study.fabric_anisotropy_figures()?;
    if let Some(r) = at_p0.last() {
        study.largest_amplitude_figures(r)?;
    }
    let small_strain_loss = small_strain_loss(&rows, study.mu, a.plateau_ratio);
    study.loss_frequency_figure(&small_strain_loss)?;
    study.write_fits(&fits_path, &small_strain_loss)?;
    outln!(
        "figures in {}; fits in {}",
        study.out.display(),
        fits_path.display()
    );
    study.print_fits(&small_strain_loss);
    Ok(())
}

/// A sweep's curves at one friction and frequency, with what the figures
/// and fits share: the plateaus, the collapses and the residual fit.
struct Study<'a> {
    dir: &'a Path,
    rows: &'a [Row],
    out: PathBuf,
    plateau_ratio: f64,
    bootstrap: usize,
    mu: f64,
    freq: f64,
    pressures: Vec<f64>,
    /// G′ and G″ against γ0, one curve per pressure.
    g1: Vec<Curve>,
    /// G′_res per pressure (the plateau of `g1`).
    g_res: Vec<f64>,
    /// G′ and G″ over G′_res.
    n1: Vec<Curve>,
    n2: Vec<Curve>,
    /// The collapse exponents β′ and β″ with their bootstrap errors.
    b1: Option<(f64, f64)>,
    b2: Option<(f64, f64)>,
    res_fit: Option<LinearFit>,
}

impl<'a> Study<'a> {
    fn of(a: &'a PlotArgs, rows: &'a [Row], out: PathBuf) -> anyhow::Result<Self> {
        // The most common friction and frequency carry the scaling figures.
        let mode = |f: &dyn Fn(&Row) -> f64| {
            let mut counts: BTreeMap<u64, usize> = BTreeMap::new();
            rows.iter()
                .for_each(|r| *counts.entry(f(r).to_bits()).or_default() += 1);
            f64::from_bits(
                counts
                    .into_iter()
                    .max_by_key(|&(_, c)| c)
                    .map_or(0, |(k, _)| k),
            )
        };
        let mu = match a.friction {
            Some(m) => {
                anyhow::ensure!(
                    rows.iter().any(|r| r.friction == m),
                    "invalid --friction: the sweep has no point with μ = {m}"
                );
                m
            }
            None => mode(&|r: &Row| r.friction),
        };
        let freq = mode(&|r: &Row| r.frequency);
        let g1 = curves(rows, mu, freq, false);
        let g2 = curves(rows, mu, freq, true);
        let g_res: Vec<f64> = g1.iter().map(|c| plateau(c, a.plateau_ratio)).collect();
        let norm = |cs: &[Curve]| -> Vec<Curve> {
            cs.iter()
                .zip(&g_res)
                .map(|(c, &gr)| Curve {
                    pressure: c.pressure,
                    points: c.points.iter().map(|&(g, y)| (g, y / gr)).collect(),
                })
                .collect()
        };
        let (n1, n2) = (norm(&g1), norm(&g2));
        let collapse = |n: &[Curve], salt: u64| {
            (n.len() >= 2)
                .then(|| collapse_with_bootstrap(n, 0.0, 2.0, a.bootstrap, salt))
                .flatten()
        };
        let (b1, b2) = (collapse(&n1, 1), collapse(&n2, 2));
        let pressures: Vec<f64> = g1.iter().map(|c| c.pressure).collect();
        let res_fit = residual_modulus_fit(&pressures, &g_res);
        Ok(Self {
            dir: &a.dir,
            rows,
            out,
            plateau_ratio: a.plateau_ratio,
            bootstrap: a.bootstrap,
            mu,
            freq,
            pressures,
            g1,
            g_res,
            n1,
            n2,
            b1,
            b2,
            res_fit,
        })
    }

    /// The rows at this friction and frequency.
    fn here(&self) -> impl Iterator<Item = &'a Row> + '_ {
        let (mu, freq) = (self.mu, self.freq);
        self.rows
            .iter()
            .filter(move |r| r.friction == mu && r.frequency == freq)
    }

    fn first_pressure(&self) -> f64 {
        self.pressures.first().copied().unwrap_or(f64::NAN)
    }

    /// G′/G′_res and G″/G′_res against γ0/P^β.
    fn collapse_figures(&self) -> anyhow::Result<()> {
        let (mu, freq) = (self.mu, self.freq);
        let collapse_fig = |name: &str,
                            curves: &[Curve],
                            beta: f64,
                            y_label: &str,
                            what: &str|
         -> anyhow::Result<()> {
            let series: Vec<Series> = curves
                .iter()
                .map(|c| Series {
                    name: format!("P = {:.1e}", c.pressure),
                    points: c
                        .points
                        .iter()
                        .map(|&(g, y)| (g / c.pressure.powf(beta), y))
                        .collect(),
                    line: true,
                    marks: true,
                    y_err: Vec::new(),
                })
                .collect();
            let x_label = format!("γ0 / P^β (β = {beta:.3})");
            figure(
                &self.out,
                name,
                &Figure {
                    title: &format!("{what} collapse, μ = {mu}, f = {freq:e}"),
                    x_label: &x_label,
                    y_label,
                    log_x: true,
                    log_y: true,
                    square: false,
                },
                &series,
            )
        };
        collapse_fig(
            "collapse_storage",
            &self.n1,
            self.b1.map_or(1.0, |b| b.0),
            "G′ / G′_res",
            "storage modulus",
        )?;
        collapse_fig(
            "collapse_loss",
            &self.n2,
            self.b2.map_or(1.0, |b| b.0),
            "G″ / G′_res",
            "loss modulus",
        )
    }

    /// G′_res against P with the fit G′_1 + a P^1/2.
    fn residual_modulus_figure(&self) -> anyhow::Result<()> {
        let pressures = &self.pressures;
        let mut res_series = vec![Series {
            name: "G′_res (plateau)".into(),
            points: pressures
                .iter()
                .copied()
                .zip(self.g_res.iter().copied())
                .collect(),
            line: false,
            marks: true,
            y_err: Vec::new(),
        }];
        if let Some(f) = self.res_fit {
            let (lo, hi) = pressures
                .iter()
                .fold((f64::INFINITY, 0.0f64), |(a, b), &p| (a.min(p), b.max(p)));
            res_series.push(Series {
                name: format!(
                    "G′_1 + a P^1/2: G′_1 = {:.3e}, a = {:.3}",
                    f.intercept, f.slope
                ),
                points: (0..=50)
                    .map(|k| lo * (hi / lo).powf(k as f64 / 50.0))
                    .map(|p| (p, f.intercept + f.slope * p.sqrt()))
                    .collect(),
                line: true,
                marks: false,
                y_err: Vec::new(),
            });
        }
        figure(
            &self.out,
            "residual_modulus",
            &Figure {
                title: "residual storage modulus",
                x_label: "P = P/k_n",
                y_label: "G′_res / k_n",
                log_x: true,
                log_y: true,
                square: false,
            },
            &res_series,
        )
    }

    /// G′ and G″ against γ0 for each frequency, at the first pressure.
    fn frequency_figure(&self) -> anyhow::Result<()> {
        let (rows, mu, p0) = (self.rows, self.mu, self.first_pressure());
        let mut freqs: Vec<f64> = rows
            .iter()
            .filter(|r| r.friction == mu && r.pressure == p0)
            .map(|r| r.frequency)
            .collect();
        freqs.sort_by(f64::total_cmp);
        freqs.dedup();
        let mut fseries = Vec::new();
        for &f in &freqs {
            for (loss, sym) in [(false, "G′"), (true, "G″")] {
                if let Some(c) = curves(rows, mu, f, loss)
                    .into_iter()
                    .find(|c| c.pressure == p0)
                {
                    fseries.push(Series {
                        name: format!("{sym}, f = {f:e}"),
                        points: c.points,
                        line: true,
                        marks: true,
                        y_err: Vec::new(),
                    });
                }
            }
        }
        figure(
            &self.out,
            "moduli_frequency",
            &Figure {
                title: &format!("moduli against γ0, P = {p0:e}"),
                x_label: "γ0",
                y_label: "G / k_n",
                log_x: true,
                log_y: true,
                square: false,
            },
            &fseries,
        )
    }

    /// G″ against Ω̂ at the smallest γ0/P̂ of each pressure measured at
    /// several frequencies, beside the paper's G″ ∝ Ω̂ through the first
    /// pressure's fastest point (slope 1 on these axes); only when some
    /// pressure has several frequencies.
    fn loss_frequency_figure(&self, fits: &[LossAgainstFrequency]) -> anyhow::Result<()> {
        if fits.is_empty() {
            return Ok(());
        }
        // Sorted by P̂, then γ0/P̂: the first of each pressure is its
        // smallest amplitude.
        let mut smallest: Vec<&LossAgainstFrequency> = fits.iter().collect();
        smallest.dedup_by(|b, a| a.pressure == b.pressure);
        let mut series: Vec<Series> = smallest
            .iter()
            .map(|e| Series {
                name: format!("P = {:e}, γ0/P = {}", e.pressure, e.gamma0_over_p),
                points: e
                    .omega
                    .iter()
                    .copied()
                    .zip(e.loss_modulus.iter().copied())
                    .collect(),
                line: true,
                marks: true,
                y_err: Vec::new(),
            })
            .collect();
        let (w_lo, w_hi) = series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), w| {
                (a.min(w), b.max(w))
            });
        if let Some(&(w, g)) = series
            .first()
            .and_then(|s| s.points.iter().max_by(|a, b| a.0.total_cmp(&b.0)))
        {
            series.push(Series {
                name: "∝ Ω (the paper's G″/k_n ∝ Ω ξ_n)".to_owned(),
                points: vec![(w_lo, g * w_lo / w), (w_hi, g * w_hi / w)],
                line: true,
                marks: false,
                y_err: Vec::new(),
            });
        }
        figure(
            &self.out,
            "loss_frequency",
            &Figure {
                title: &format!("small-strain loss modulus against Ω, μ = {}", self.mu),
                x_label: "Ω = 2π f",
                y_label: "G″ / k_n",
                log_x: true,
                log_y: true,
                square: false,
            },
            &series,
        )
    }

    /// The points at the first pressure, one per amplitude, ascending.
    fn points_at_first_pressure(&self) -> Vec<&'a Row> {
        let p0 = self.first_pressure();
        let mut at_p0: Vec<&Row> = self.here().filter(|r| r.pressure == p0).collect();
        at_p0.sort_by(|x, y| x.amplitude.total_cmp(&y.amplitude));
        at_p0.dedup_by(|x, y| x.amplitude == y.amplitude);
        at_p0
    }

    /// The last cycle's stress–strain loop of each point in `at_p0`.
    fn lissajous_figure(&self, at_p0: &[&Row]) -> anyhow::Result<()> {
        let p0 = self.first_pressure();
        let mut loops = Vec::new();
        for r in at_p0 {
            let dir = self.dir.join("points").join(&r.key);
            let (h, data) = read_csv(&dir.join("lissajous.csv"))?;
            let (ic, ig, is) = (
                column(&h, "cycle")?,
                column(&h, "strain_over_amplitude")?,
                column(&h, "sigma_tilde")?,
            );
            let last = data.iter().map(|d| d[ic]).fold(f64::NEG_INFINITY, f64::max);
            let pts: Vec<(f64, f64)> = data
                .iter()
                .filter(|d| d[ic] == last)
                .map(|d| (d[ig], d[is]))
                .collect();
            let scale = pts
                .iter()
                .map(|p| p.1.abs())
                .fold(0.0, f64::max)
                .max(1e-300);
            let mut pts: Vec<(f64, f64)> = pts.into_iter().map(|(x, y)| (x, y / scale)).collect();
            if let Some(&first) = pts.first() {
                pts.push(first);
            }
            loops.push(Series {
                name: format!("γ0 = {:.0e}", r.amplitude),
                points: pts,
                line: true,
                marks: false,
                y_err: Vec::new(),
            });
        }
        figure(
            &self.out,
            "lissajous",
            &Figure {
                title: &format!("stress–strain loops, P = {p0:e}"),
                x_label: "γ / γ0",
                y_label: "σ̃ / max|σ̃|",
                log_x: false,
                log_y: false,
                square: false,
            },
            &loops,
        )
    }

    /// The fabric's b and c (at Ωt = π/2) against γ0/P̂, one curve per
    /// pressure.
    fn fabric_anisotropy_figures(&self) -> anyhow::Result<()> {
        let mu = self.mu;
        let mut b_series = Vec::new();
        let mut c_series = Vec::new();
        for &p in &self.pressures {
            let mut pts: Vec<(f64, f64, f64)> = Vec::new();
            for r in self.here().filter(|r| r.pressure == p) {
                let path = self.dir.join("points").join(&r.key).join("summary.json");
                let summary: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(&path)?)?;
                if let Some(q) = summary["fabric_fit"]
                    .as_array()
                    .and_then(|v| v.iter().find(|f| f["phase"] == 0.25))
                {
                    let get = |k: &str| q[k].as_f64().unwrap_or(f64::NAN);
                    pts.push((r.amplitude / p, get("b"), get("c")));
                }
            }
            pts.sort_by(|x, y| x.0.total_cmp(&y.0));
            let name = format!("P = {p:.1e}");
            b_series.push(Series {
                name: name.clone(),
                points: pts.iter().map(|t| (t.0, t.1)).collect(),
                line: true,
                marks: true,
                y_err: Vec::new(),
            });
            c_series.push(Series {
                name,
                points: pts.iter().map(|t| (t.0, t.2)).collect(),
                line: true,
                marks: true,
                y_err: Vec::new(),
            });
        }
        for (name, y, series) in [
            ("fabric_b", "b (ζ_N ≈ a + b sin 2θ)", &b_series),
            ("fabric_c", "c (ζ_T ≈ c cos 2θ)", &c_series),
        ] {
            figure(
                &self.out,
                name,
                &Figure {
                    title: &format!("fabric anisotropy at Ωt = π/2, μ = {mu}"),
                    x_label: "γ0 / P",
                    y_label: y,
                    log_x: true,
                    log_y: false,
                    square: false,
                },
                series,
            )?;
        }
        Ok(())
    }

    /// The fabric (Cartesian and polar) and the coupled stress of the
    /// point `r` (the largest amplitude at the first pressure); the coupled
    /// stress only where the point kept its `timeseries.csv`.
    fn largest_amplitude_figures(&self, r: &Row) -> anyhow::Result<()> {
        let p0 = self.first_pressure();
        let dir = self.dir.join("points").join(&r.key);
        let (h, data) = read_csv(&dir.join("fabric.csv"))?;
        let (ip, it, izn, izt, ifn, ift) = (
            column(&h, "phase")?,
            column(&h, "theta")?,
            column(&h, "zeta_N")?,
            column(&h, "zeta_T")?,
            column(&h, "zeta_N_fit")?,
            column(&h, "zeta_T_fit")?,
        );
        let at: Vec<&Vec<f64>> = data.iter().filter(|d| d[ip] == 0.25).collect();
        let s = |i: usize, name: &str, line: bool| Series {
            name: name.into(),
            points: at.iter().map(|d| (d[it], d[i])).collect(),
            line,
            marks: !line,
            y_err: Vec::new(),
        };
        figure(
            &self.out,
            "fabric",
            &Figure {
                title: &format!("ζ_N, ζ_T at Ωt = π/2, γ0 = {:e}, P = {p0:e}", r.amplitude),
                x_label: "θ (rad)",
                y_label: "ζ",
                log_x: false,
                log_y: false,
                square: false,
            },
            &[
                s(izn, "ζ_N", false),
                s(ifn, "a + b sin 2θ", true),
                s(izt, "ζ_T", false),
                s(ift, "c cos 2θ", true),
            ],
        )?;
        let polar = |i: usize, name: &str, line: bool| Series {
            name: name.into(),
            points: at
                .iter()
                .map(|d| (d[i] * d[it].cos(), d[i] * d[it].sin()))
                .chain(at.first().map(|d| (d[i] * d[it].cos(), d[i] * d[it].sin())))
                .collect(),
            line,
            marks: !line,
            y_err: Vec::new(),
        };
        figure(
            &self.out,
            "fabric_polar",
            &Figure {
                title: "ζ_N(θ) (polar)",
                x_label: "ζ_N cos θ",
                y_label: "ζ_N sin θ",
                log_x: false,
                log_y: false,
                square: true,
            },
            &[polar(izn, "ζ_N", false), polar(ifn, "a + b sin 2θ", true)],
        )?;
        let series = dir.join("timeseries.csv");
        if !series.exists() {
            // A study folder kept small (docs/validation/paper/) drops the
            // time series; every other figure and the fits need none.
            eprintln!(
                "warning: coupled_stress not made: {} is missing",
                series.display()
            );
            return Ok(());
        }
        let (h, data) = read_csv(&series)?;
        let (ig, ir, ixx, iyy, ic) = (
            column(&h, "strain")?,
            column(&h, "coupled_stress")?,
            column(&h, "sigma_xx")?,
            column(&h, "sigma_yy")?,
            column(&h, "cycle")?,
        );
        let last = data.iter().map(|d| d[ic]).fold(f64::NEG_INFINITY, f64::max);
        let pts: Vec<(f64, f64)> = data
            .iter()
            .filter(|d| d[ic] == last)
            .map(|d| (d[ig] / r.amplitude, d[ir] / (-0.5 * (d[ixx] + d[iyy]))))
            .collect();
        figure(
            &self.out,
            "coupled_stress",
            &Figure {
                title: &format!("coupled stress, γ0 = {:e}, P = {p0:e}", r.amplitude),
                x_label: "γ / γ0",
                y_label: "R / P_int",
                log_x: false,
                log_y: false,
                square: false,
            },
            &[Series {
                name: "R̂".into(),
                points: pts,
                line: true,
                marks: false,
                y_err: Vec::new(),
            }],
        )
    }

    /// `fits.json`: the exponents, the residual fit, per pressure the
    /// plateau, bending point and loss peak, and the small-strain G″.
    fn write_fits(
        &self,
        path: &Path,
        small_strain_loss: &[LossAgainstFrequency],
    ) -> anyhow::Result<()> {
        let (b1, b2, res_fit) = (self.b1, self.b2, self.res_fit);
        let per_p: Vec<_> = self
            .n1
            .iter()
            .zip(&self.n2)
            .zip(&self.g_res)
            .map(|((s, l), gr)| {
                json!({
                    "pressure": s.pressure,
                    "residual_storage_modulus": gr,
                    "bending_point_gamma0_over_p": crossing(s, 0.5),
                    "loss_peak_gamma0_over_p": peak(l),
                })
            })
            .collect();
        let fits = json!({
            "friction_coeff": self.mu,
            "frequency": self.freq,
            "plateau_ratio": self.plateau_ratio,
            "collapse_measure": "mean squared difference of log(G/G'_res) between each point and every other pressure's curve interpolated (log-log) at the same gamma0/P^beta",
            "beta_storage": b1.map(|b| b.0),
            "beta_storage_error": b1.map(|b| b.1),
            "beta_loss": b2.map(|b| b.0),
            "beta_loss_error": b2.map(|b| b.1),
            "bootstrap_resamples": self.bootstrap,
            "residual_modulus_fit": res_fit.map(|f| json!({
                "form": "G'_res = G'_1 + a P^(1/2)",
                "g1": f.intercept, "g1_error": f.intercept_error, "a": f.slope, "a_error": f.slope_error,
            })),
            "per_pressure": per_p,
            "small_strain_loss_vs_frequency": small_strain_loss,
        });
        std::fs::write(path, serde_json::to_string_pretty(&fits)?)
            .with_context(|| format!("writing {}", path.display()))
    }

    /// The fitted numbers, a line each.
    fn print_fits(&self, small_strain_loss: &[LossAgainstFrequency]) {
        let (n1, n2) = (&self.n1, &self.n2);
        // The collapse exponent is searched in [0, 2]: at an end of it, no
        // collapse was found inside.
        let edge = |b: f64| {
            if b <= 1e-6 || b >= 2.0 - 1e-6 {
                " (at the end of the searched range [0, 2]: no collapse found inside it)"
            } else {
                ""
            }
        };
        if let Some((b, e)) = self.b1 {
            outln!("beta' = {b:.3} ± {e:.3}{}", edge(b));
        }
        if let Some((b, e)) = self.b2 {
            outln!("beta'' = {b:.3} ± {e:.3}{}", edge(b));
        }
        for (s, l) in n1.iter().zip(n2) {
            let at = |v: Option<f64>| v.map_or("–".to_owned(), |x| format!("{x:.3}"));
            outln!(
                "P = {:e}: G'_res = {:.4e}, bending point of G' at gamma0/P = {}, peak of G'' at gamma0/P = {}",
                s.pressure,
                plateau_of(&self.g1, s.pressure, self.plateau_ratio),
                at(crossing(s, 0.5)),
                at(peak(l))
            );
        }
        // Two frequencies fix both fits and leave no error estimate.
        let err = |v: f64| {
            if v.is_finite() {
                format!(" ± {v:.1e}")
            } else {
                String::new()
            }
        };
        for e in small_strain_loss {
            outln!(
                "small-strain G'' against Omega at P = {:e}, gamma0/P = {}: log-log slope {:.3}{} over {} frequencies (the paper: G''/k_n ∝ Omega xi_n, slope 1); G'' = {:.3e}{} + {:.3e}{} Omega",
                e.pressure,
                e.gamma0_over_p,
                e.slope,
                err(e.slope_error),
                e.frequencies,
                e.loss_at_zero_frequency,
                err(e.loss_at_zero_frequency_error),
                e.loss_per_omega,
                err(e.loss_per_omega_error),
            );
        }
        if let Some(f) = self.res_fit {
            // Two pressures fix the line and leave nothing to estimate its
            // errors from.
            let err = |e: f64| {
                if e.is_finite() {
                    format!(" ± {e:.1e}")
                } else {
                    " (no error estimate from two pressures)".to_owned()
                }
            };
            outln!(
                "G'_res = G'_1 + a P^1/2: G'_1 = {:.4e}{}, a = {:.4}{}",
                f.intercept,
                err(f.intercept_error),
                f.slope,
                err(f.slope_error)
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(pressure: f64, ratio: f64, frequency: f64, loss: f64) -> Row {
        Row {
            key: format!("P{pressure}_g{ratio}_f{frequency}"),
            pressure,
            amplitude: ratio * pressure,
            friction: 1.0,
            frequency,
            storage: 0.3,
            loss,
        }
    }

    /// G″ = G″_0(γ0) + η Ω̂ on a grid where the largest small amplitude is
    /// measured at one frequency only (as `paper.toml` with
    /// `paper_frequency.toml`): each amplitude is fitted alone, so a purely
    /// viscous G″ gives slope 1 and G″_0 = 0, and a rate-independent part is
    /// recovered as the intercept.
    #[test]
    fn small_strain_loss_fits_each_amplitude_on_its_own() {
        let eta = 0.38;
        let mut rows = Vec::new();
        for (p, base) in [(2e-5, 0.0), (1e-3, 9e-5)] {
            for f in [1e-4, 3e-4, 1e-3] {
                let omega = 2.0 * std::f64::consts::PI * f;
                for (ratio, grow) in [(0.01, 1.0), (0.03, 2.0)] {
                    rows.push(row(p, ratio, f, base * grow + eta * omega));
                }
            }
            // Only at the plan's own frequency, with a larger G″.
            rows.push(row(p, 0.1, 1e-4, 5e-3));
            // Above the small-strain limit: left out.
            rows.push(row(p, 1.0, 1e-4, 1e-2));
            rows.push(row(p, 1.0, 1e-3, 2e-2));
        }
        let fits = serde_json::to_value(small_strain_loss(&rows, 1.0, 0.2)).unwrap();
        let fits = fits.as_array().unwrap();
        assert_eq!(fits.len(), 4, "{fits:#?}");
        for e in fits {
            let num = |k: &str| e[k].as_f64().unwrap();
            assert_eq!(e["frequencies"], 3);
            let ratio = num("gamma0_over_p");
            assert!(ratio == 0.01 || ratio == 0.03, "{ratio}");
            let grow = if ratio == 0.01 { 1.0 } else { 2.0 };
            assert!((num("loss_per_omega") - eta).abs() < 1e-9 * eta, "{e}");
            if num("pressure") == 2e-5 {
                assert!((num("slope") - 1.0).abs() < 1e-12, "{e}");
                assert!(num("loss_at_zero_frequency").abs() < 1e-15, "{e}");
            } else {
                assert!(num("slope") < 0.95, "{e}");
                assert!(
                    (num("loss_at_zero_frequency") - 9e-5 * grow).abs() < 1e-12,
                    "{e}"
                );
            }
        }
    }
}
