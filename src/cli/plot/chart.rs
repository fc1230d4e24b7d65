//! Drawing one figure (PNG and SVG) with plotters: series with lines,
//! marks and error bars on linear or log10 axes.

use std::path::Path;

use anyhow::Context;
use plotters::coord::Shift;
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

/// A figure: axes in log10 when asked (ticks printed as powers of ten).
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
    let mut chart = ChartBuilder::on(&root)
        .caption(fig.title, ("sans-serif", 28))
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(90)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let fmt_x = |v: &f64| tick_label(fig.log_x, *v, x1 - x0);
    let fmt_y = |v: &f64| tick_label(fig.log_y, *v, y1 - y0);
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
    let pad = |a: f64, b: f64| {
        let d = if b > a {
            0.05 * (b - a)
        } else {
            0.5 * a.abs().max(1e-12)
        };
        (a - d, b + d)
    };
    Ok((pad(x0, x1), pad(y0, y1)))
}

/// A tick's text: powers of ten on a log axis, else three decimals or, for
/// the small stresses in units of k_n (1e-3 and below), an exponent. The
/// tick at zero of a linear axis spanning `span` comes out of the tick
/// arithmetic as a round-off (−2.2e-16 on [−1, 1]): it reads 0.
///
/// A log axis is drawn in log10 coordinates with ticks evenly spaced there,
/// so its ticks are rarely round numbers: on an axis spanning a fraction of
/// a decade (G′_res against P̂) two digits would misstate a tick by more
/// than its distance to the next. The mantissa gets as many digits as keep
/// the rounding below a twentieth of the spacing of about ten ticks.
fn tick_label(log: bool, v: f64, span: f64) -> String {
    if log {
        let relative_step = (span.abs() / 10.0 * std::f64::consts::LN_10).max(1e-12);
        let digits = ((20.0 / relative_step).log10().ceil() as i64 - 1).clamp(1, 6) as usize;
        format!("{:.digits$e}", 10f64.powf(v))
    } else if v.abs() <= 1e-9 * span.abs() {
        format!("{:.3}", 0.0)
    } else if v.abs() < 1e-2 {
        format!("{v:.2e}")
    } else {
        format!("{v:.3}")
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
    use super::tick_label;

    #[test]
    fn a_round_off_tick_at_zero_reads_zero_and_small_stresses_keep_their_exponent() {
        assert_eq!(tick_label(false, -2.220446049250313e-16, 2.0), "0.000");
        assert_eq!(tick_label(false, 0.0, 2.0), "0.000");
        assert_eq!(tick_label(false, 2.5e-3, 5e-3), "2.50e-3");
        assert_eq!(tick_label(false, -1.0e-4, 1e-3), "-1.00e-4");
        assert_eq!(tick_label(false, 0.2, 2.0), "0.200");
        assert_eq!(tick_label(true, 2.0, 4.0), "1.0e2");
    }

    #[test]
    fn a_log_tick_on_a_narrow_axis_keeps_the_digits_that_tell_it_from_the_next() {
        // G′_res from 0.267 to 0.350: 0.12 decades, ticks 2.8 % apart.
        let span = (0.35f64 / 0.267).log10() * 1.1;
        assert_eq!(tick_label(true, 0.3467f64.log10(), span), "3.47e-1");
        assert_eq!(tick_label(true, 0.2882f64.log10(), span), "2.88e-1");
        // Four decades: half-decade ticks keep two digits.
        assert_eq!(tick_label(true, -1.5, 4.4), "3.2e-2");
    }
}
