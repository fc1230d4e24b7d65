//! Drawing one figure (PNG and SVG) with plotters: series with lines,
//! marks and error bars on linear or log10 axes.

use std::path::Path;

use anyhow::Context;
use plotters::coord::Shift;
use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(127, 127, 127),
];

/// One plotted series.
pub(crate) struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub line: bool,
    pub marks: bool,
    /// Error bars: ± this much in y at each point (none when empty).
    pub y_err: Vec<f64>,
}

/// A figure: axes in log10 when asked, ticks at round values on both kinds.
pub(crate) struct Figure<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    pub log_x: bool,
    pub log_y: bool,
    pub square: bool,
}

/// Draws `series` on `root`: mesh, lines, error bars, marks and legend.
fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    fig: &Figure,
    series: &[Series],
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let tx = |v: f64| if fig.log_x { v.log10() } else { v };
    let ty = |v: f64| if fig.log_y { v.log10() } else { v };
    let ((x0, x1), (y0, y1)) = axis_ranges(fig, series)?;
    let (x_axis, y_axis) = (Axis::new(fig.log_x, x0, x1), Axis::new(fig.log_y, y0, y1));
    let (x_step, y_step) = (x_axis.value_step(), y_axis.value_step());
    let mut chart = ChartBuilder::on(&root)
        .caption(fig.title, ("sans-serif", 28))
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(90)
        .build_cartesian_2d(x_axis, y_axis)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let fmt_x = |v: &f64| tick_label(fig.log_x, *v, x_step);
    let fmt_y = |v: &f64| tick_label(fig.log_y, *v, y_step);
    chart
        .configure_mesh()
        .x_desc(fig.x_label)
        .y_desc(fig.y_label)
        .axis_desc_style(("sans-serif", 22))
        .label_style(("sans-serif", 16))
        .x_label_formatter(&fmt_x)
        .y_label_formatter(&fmt_y)
        .draw()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    for (k, s) in series.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|&&(x, y)| (!fig.log_x || x > 0.0) && (!fig.log_y || y > 0.0))
            .map(|&(x, y)| (tx(x), ty(y)))
            .collect();
        if s.line {
            chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                .map_err(|e| anyhow::anyhow!("{e}"))?
                .label(s.name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
        }
        for (&(x, y), &e) in s.points.iter().zip(&s.y_err) {
            let (lo, hi) = (y - e, y + e);
            if !(e > 0.0) || (fig.log_y && lo <= 0.0) || (fig.log_x && x <= 0.0) {
                continue;
            }
            let (x, lo, hi) = (tx(x), ty(lo), ty(hi));
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(x, lo), (x, hi)],
                    color.stroke_width(2),
                )))
                .map_err(|e| anyhow::anyhow!("{e}"))?;
        }
        if s.marks {
            let a = chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            if !s.line {
                a.label(s.name.as_str())
                    .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
            }
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 18))
        .draw()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}

/// An f64 axis with the ticks of `ticks` and the grid lines of
/// `minor_ticks` (plotters' own ticks are evenly spaced in the plotted
/// coordinate, which on a log axis are rarely round values).
struct Axis {
    coord: RangedCoordf64,
    log: bool,
    ticks: Vec<f64>,
    grid: Vec<f64>,
}

impl Axis {
    fn new(log: bool, lo: f64, hi: f64) -> Self {
        let ticks = ticks(log, lo, hi);
        let grid = minor_ticks(log, lo, hi, value_step(log, &ticks));
        Axis {
            coord: (lo..hi).into(),
            log,
            ticks,
            grid,
        }
    }

    /// See [`value_step`].
    fn value_step(&self) -> f64 {
        value_step(self.log, &self.ticks)
    }
}

impl Ranged for Axis {
    type ValueType = f64;
    type FormatOption = NoDefaultFormatting;

    fn range(&self) -> std::ops::Range<f64> {
        self.coord.range()
    }

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.coord.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.grid.clone()
        } else {
            self.ticks.clone()
        }
    }
}

/// Only the fallback: every figure sets its own label formatter.
impl ValueFormatter<f64> for Axis {
    fn format(value: &f64) -> String {
        format!("{value}")
    }
}

/// The axes' ranges in plotted coordinates (log10 where the axis is): every
/// point and error bar's end that the axis can show, padded by 5 %;
/// symmetric about zero for a square figure.
fn axis_ranges(fig: &Figure, series: &[Series]) -> anyhow::Result<((f64, f64), (f64, f64))> {
    let tx = |v: f64| if fig.log_x { v.log10() } else { v };
    let ty = |v: f64| if fig.log_y { v.log10() } else { v };
    let all: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|s| {
            s.points.iter().enumerate().flat_map(|(k, &(x, y))| {
                let e = s.y_err.get(k).copied().filter(|e| *e > 0.0).unwrap_or(0.0);
                [(x, y), (x, y - e), (x, y + e)]
            })
        })
        .filter(|&(x, y)| {
            (!fig.log_x || x > 0.0) && (!fig.log_y || y > 0.0) && x.is_finite() && y.is_finite()
        })
        .map(|(x, y)| (tx(x), ty(y)))
        .collect();
    anyhow::ensure!(!all.is_empty(), "figure '{}' has no data", fig.title);
    let (mut x0, mut x1, mut y0, mut y1) = all.iter().fold(
        (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ),
        |(a, b, c, d), &(x, y)| (a.min(x), b.max(x), c.min(y), d.max(y)),
    );
    if fig.square {
        let r = x0.abs().max(x1.abs()).max(y0.abs()).max(y1.abs());
        (x0, x1, y0, y1) = (-r, r, -r, r);
    }
    // One value alone: half a decade either side on a log axis (log10 of
    // a value of 1 is 0), half the value on a linear one.
    let pad = |a: f64, b: f64, log: bool| {
        let d = if b > a {
            0.05 * (b - a)
        } else if log {
            0.5
        } else {
            0.5 * a.abs().max(1e-12)
        };
        (a - d, b + d)
    };
    Ok((pad(x0, x1, fig.log_x), pad(y0, y1, fig.log_y)))
}

/// Every digit of a decade: the mantissas of a log axis over about one.
const DIGITS: [f64; 9] = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];

/// The smallest difference in value between two neighbouring `ticks` (log10
/// of the values on a log axis): what a label must resolve.
fn value_step(log: bool, ticks: &[f64]) -> f64 {
    let value = |t: f64| if log { 10f64.powf(t) } else { t };
    ticks
        .windows(2)
        .map(|w| (value(w[1]) - value(w[0])).abs())
        .fold(f64::INFINITY, f64::min)
}

/// The 1-2-5 step nearest to `raw` (on a log scale).
fn nice_step(raw: f64) -> f64 {
    let base = 10f64.powf(raw.log10().floor());
    let m = raw / base;
    base * if m < 2f64.sqrt() {
        1.0
    } else if m < 10f64.sqrt() {
        2.0
    } else if m < 50f64.sqrt() {
        5.0
    } else {
        10.0
    }
}

/// Multiples of a 1-2-5 step in [lo, hi], about `target` of them.
fn linear_ticks(lo: f64, hi: f64, target: f64) -> Vec<f64> {
    let step = nice_step((hi - lo) / target);
    let (k0, k1) = ((lo / step).ceil() as i64, (hi / step).floor() as i64);
    (k0..=k1)
        .map(|k| k as f64 * step)
        .filter(|v| (lo..=hi).contains(v))
        .collect()
}

/// Values m·10^e for the mantissas `mantissas`, as log10, inside [lo, hi].
fn log_ticks(lo: f64, hi: f64, mantissas: &[f64]) -> Vec<f64> {
    let (e0, e1) = (lo.floor() as i64, hi.ceil() as i64);
    (e0..=e1)
        .flat_map(|e| mantissas.iter().map(move |m| m.log10() + e as f64))
        .filter(|t| (lo..=hi).contains(t))
        .collect()
}

/// Where an axis over [lo, hi] (log10 of the values on a log axis) has its
/// labelled ticks: at round values, so that a tick's label is its value.
/// A log axis gets powers of ten over several decades, 1-2-5 or every
/// digit over one or two, and, over a fraction of a decade (G′_res against
/// P̂ spans 0.12), the round values a linear axis would get there.
fn ticks(log: bool, lo: f64, hi: f64) -> Vec<f64> {
    if !log {
        return linear_ticks(lo, hi, 8.0);
    }
    let decades = hi - lo;
    let t = if decades >= 3.0 {
        let stride = nice_step(decades / 8.0).max(1.0) as i64;
        (lo.ceil() as i64..=hi.floor() as i64)
            .filter(|e| e.rem_euclid(stride) == 0)
            .map(|e| e as f64)
            .collect()
    } else if decades >= 1.2 {
        log_ticks(lo, hi, &[1.0, 2.0, 5.0])
    } else if decades >= 0.6 {
        log_ticks(lo, hi, &DIGITS)
    } else {
        Vec::new()
    };
    if t.len() >= 2 {
        return t;
    }
    let (a, b) = (10f64.powf(lo), 10f64.powf(hi));
    linear_ticks(a, b, 6.0)
        .into_iter()
        .filter(|v| *v > 0.0)
        .map(f64::log10)
        .filter(|t| (lo..=hi).contains(t))
        .collect()
}

/// The unlabelled grid lines between the ticks: every digit of each decade
/// on a log axis of a few decades, else a fifth of the step where the
/// ticks are evenly spaced in value (a linear axis, a log axis over a
/// fraction of a decade); `tick_step` is the ticks' [`value_step`].
fn minor_ticks(log: bool, lo: f64, hi: f64, tick_step: f64) -> Vec<f64> {
    let decades = hi - lo;
    if log && (1.2..=6.0).contains(&decades) {
        log_ticks(lo, hi, &DIGITS)
    } else if (log && decades >= 0.6) || !tick_step.is_finite() {
        // Powers of ten over many decades, every digit over one.
        Vec::new()
    } else {
        let (a, b) = if log {
            (10f64.powf(lo), 10f64.powf(hi))
        } else {
            (lo, hi)
        };
        let step = tick_step / 5.0;
        let (k0, k1) = ((a / step).ceil() as i64, (b / step).floor() as i64);
        (k0..=k1)
            .map(|k| k as f64 * step)
            .filter(|v| !log || *v > 0.0)
            .map(|v| if log { v.log10() } else { v })
            .collect()
    }
}

/// A tick's text, with the digits that tell it from a neighbour `step`
/// away in value: on a log axis the tick's value ("2e-3", "3.5e-1"; `ticks`
/// puts them at round values), else at least three decimals or, for the
/// small stresses in units of k_n (below 1e-2), an exponent. The tick at
/// zero of a linear axis comes out of the tick arithmetic as a round-off:
/// it reads 0.
fn tick_label(log: bool, v: f64, step: f64) -> String {
    let value = if log { 10f64.powf(v) } else { v };
    let step = if step.is_finite() && step > 0.0 {
        step
    } else {
        value.abs().max(1e-300) * 1e-3
    };
    // Significant digits of the value that the step still changes.
    let significant = ((value.abs() / step).log10().ceil() as i64 + 1).clamp(1, 12) as usize;
    if log {
        let text = format!("{value:.prec$e}", prec = significant.max(6) - 1);
        let (mantissa, exponent) = text.split_once('e').unwrap_or((&text, "0"));
        let mantissa = if mantissa.contains('.') {
            mantissa.trim_end_matches('0').trim_end_matches('.')
        } else {
            mantissa
        };
        format!("{mantissa}e{exponent}")
    } else if v.abs() <= 1e-6 * step {
        format!("{:.3}", 0.0)
    } else if v.abs() < 1e-2 {
        format!("{v:.prec$e}", prec = (significant - 1).max(2))
    } else {
        let decimals = (-step.log10().floor()).clamp(3.0, 12.0) as usize;
        format!("{v:.decimals$}")
    }
}

/// Makes the bundled font the figures' "sans-serif" (no system fonts are
/// assumed); registering again is harmless.
pub(super) fn register_font() -> anyhow::Result<()> {
    static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
        .map_err(|_| anyhow::anyhow!("the bundled font is unreadable"))
}

/// Writes `name.png` and `name.svg`.
pub(crate) fn figure(
    out: &Path,
    name: &str,
    fig: &Figure,
    series: &[Series],
) -> anyhow::Result<()> {
    register_font()?;
    let size = if fig.square { (900, 900) } else { (1200, 850) };
    let png = out.join(format!("{name}.png"));
    draw(
        BitMapBackend::new(&png, size).into_drawing_area(),
        fig,
        series,
    )
    .with_context(|| format!("drawing {}", png.display()))?;
    let svg = out.join(format!("{name}.svg"));
    draw(SVGBackend::new(&svg, size).into_drawing_area(), fig, series)
        .with_context(|| format!("drawing {}", svg.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use plotters::coord::ranged1d::{BoldPoints, LightPoints, Ranged};

    use super::{Axis, Figure, Series, axis_ranges, tick_label, ticks};

    /// The labels of an axis over [lo, hi] (values, log or linear).
    fn labels(log: bool, lo: f64, hi: f64) -> Vec<(f64, String)> {
        let (a, b) = if log {
            (lo.log10(), hi.log10())
        } else {
            (lo, hi)
        };
        let axis = Axis::new(log, a, b);
        let step = axis.value_step();
        axis.ticks
            .iter()
            .map(|&t| {
                (
                    if log { 10f64.powf(t) } else { t },
                    tick_label(log, t, step),
                )
            })
            .collect()
    }

    #[test]
    fn a_round_off_tick_at_zero_reads_zero_and_small_stresses_keep_their_exponent() {
        assert_eq!(tick_label(false, -2.220446049250313e-16, 0.2), "0.000");
        assert_eq!(tick_label(false, 0.0, 0.2), "0.000");
        assert_eq!(tick_label(false, 2.5e-3, 5e-4), "2.50e-3");
        assert_eq!(tick_label(false, -1.0e-4, 1e-4), "-1.00e-4");
        assert_eq!(tick_label(false, 0.2, 0.2), "0.200");
        assert_eq!(tick_label(true, 2.0, 90.0), "1e2");
    }

    #[test]
    fn every_log_tick_is_a_round_value_and_its_label_says_which() {
        // From a fifth of a decade (G′_res against P̂: 0.267 to 0.350) to
        // twelve decades, anywhere on the axis.
        for &(lo, hi) in &[
            (0.267f64, 0.35f64),
            (398.0, 820.0),
            (1e-4, 6e-4),
            (2e-5, 6e-3),
            (0.009, 110.0),
            (3e-9, 2e3),
            (0.99, 1.01),
            (6e-4, 7e-3),
        ] {
            let (a, b) = (lo.log10(), hi.log10());
            let t = ticks(true, a, b);
            assert!((2..=12).contains(&t.len()), "{lo}..{hi}: {t:?}");
            let grid = Axis::new(true, a, b).grid;
            assert!(grid.len() <= 60, "{lo}..{hi}: {} grid lines", grid.len());
            for (value, label) in labels(true, lo, hi) {
                let inside = value >= lo * (1.0 - 1e-12) && value <= hi * (1.0 + 1e-12);
                assert!(inside, "{lo}..{hi}: tick {value} outside");
                let back: f64 = label.parse().unwrap();
                assert!(
                    (back / value - 1.0).abs() < 1e-9,
                    "{lo}..{hi}: label {label} is not the tick's value {value}"
                );
                let mantissa = label.split('e').next().unwrap();
                let digits = mantissa.chars().filter(char::is_ascii_digit).count();
                assert!(digits <= 4, "{lo}..{hi}: {label} is not round");
            }
        }
        assert_eq!(tick_label(true, 0.35f64.log10(), 0.01), "3.5e-1");
        assert_eq!(tick_label(true, -3.0 + 2f64.log10(), 1e-3), "2e-3");
        // Sixty decades: powers of ten a round number of decades apart.
        let wide = ticks(true, -30.0, 30.0);
        assert!(wide.iter().all(|t| (t / 10.0).fract() == 0.0), "{wide:?}");
    }

    #[test]
    fn neighbouring_labels_differ_however_narrow_the_axis() {
        for &(log, lo, hi) in &[
            (false, 0.998, 1.002),
            (false, 0.9995e-3, 1.0005e-3),
            (false, -3.7e-3, 0.0),
            (false, 2e4, 2.0001e4),
            (true, 0.99999, 1.00001),
        ] {
            let l = labels(log, lo, hi);
            for w in l.windows(2) {
                assert_ne!(w[0].1, w[1].1, "{lo}..{hi}: {l:?}");
            }
            for (value, label) in &l {
                let back: f64 = label.parse().unwrap();
                let step = (l[1].0 - l[0].0).abs();
                assert!(
                    (back - value).abs() < 0.01 * step,
                    "{lo}..{hi}: {label} for {value}"
                );
            }
        }
    }

    #[test]
    fn a_single_value_on_a_log_axis_gets_half_a_decade_each_side() {
        let fig = Figure {
            title: "one point",
            x_label: "x",
            y_label: "y",
            log_x: true,
            log_y: true,
            square: false,
        };
        let one = Series {
            name: "one".into(),
            points: vec![(1.0, 1.0)],
            line: false,
            marks: true,
            y_err: Vec::new(),
        };
        let ((x0, x1), _) = axis_ranges(&fig, &[one]).unwrap();
        assert_eq!((x0, x1), (-0.5, 0.5));
        let l = labels(true, 10f64.powf(x0), 10f64.powf(x1));
        assert!(l.len() >= 2 && l.iter().any(|(_, s)| s == "1e0"), "{l:?}");
    }

    #[test]
    fn the_axis_labels_its_ticks_and_draws_its_grid_lines_light() {
        let axis = Axis::new(true, -3.0, 0.0);
        assert_eq!(axis.key_points(BoldPoints(100)), axis.ticks);
        assert_eq!(axis.key_points(LightPoints::new(10, 100)), axis.grid);
        assert!(axis.grid.len() > axis.ticks.len());
    }

    #[test]
    fn linear_ticks_step_by_one_two_or_five_and_include_zero_when_it_is_inside() {
        let t = ticks(false, -1.05, 1.05);
        assert!(
            t.contains(&0.0) && t.contains(&1.0) && t.contains(&-1.0),
            "{t:?}"
        );
        let t = ticks(false, 0.0, 3.7e-3);
        assert_eq!(t.len(), 8, "{t:?}");
        assert!((t[1] - 5e-4).abs() < 1e-18, "{t:?}");
    }
}
