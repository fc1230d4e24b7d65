//! The plots (egui_plot): the Lissajous loop building up live with earlier
//! cycles fading, a chosen time series with the control changes marked,
//! G' and G'' per completed cycle, and ζ_N(θ) as a polar curve.

use std::ops::RangeInclusive;

use eframe::egui::{self, Color32, RichText};
use egui_plot::{GridInput, GridMark, Line, MarkerShape, Plot, PlotPoints, Points, VLine};

use super::history::History;
use crate::protocol::rheometer::Sample;
use crate::protocol::step_sweep::SweptQuantity;
use crate::stream::sweep::SweepPoint;

/// Time series that can be plotted against t.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Series {
    /// σ_xy / P.
    StressOverPressure,
    /// γ.
    Strain,
    /// L_y.
    Height,
    /// φ.
    PackingFraction,
    /// z.
    Coordination,
    /// Wall pressures.
    WallPressure,
}

impl Series {
    /// All, with labels.
    pub const ALL: [(Self, &'static str); 6] = [
        (Self::StressOverPressure, "σ_xy / P"),
        (Self::Strain, "γ"),
        (Self::Height, "L_y"),
        (Self::PackingFraction, "φ"),
        (Self::Coordination, "z"),
        (Self::WallPressure, "P_wall"),
    ];

    fn value(self, s: &Sample, pressure: f64) -> f64 {
        match self {
            Self::StressOverPressure => s.stress_xy / pressure,
            Self::Strain => s.strain,
            Self::Height => s.height,
            Self::PackingFraction => s.packing_fraction,
            Self::Coordination => s.coordination,
            Self::WallPressure => 0.5 * (s.wall_pressure_bottom + s.wall_pressure_top),
        }
    }

    fn label(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(s, _)| *s == self)
            .map_or("", |x| x.1)
    }
}

/// Plot choices.
#[derive(Clone, Debug)]
pub struct PlotState {
    /// x of the loop: γ/γ0 (else γ).
    pub loop_normalised_strain: bool,
    /// y of the loop: σ̃/P (else σ̃).
    pub loop_normalised_stress: bool,
    /// The time series shown.
    pub series: Series,
    /// Show the first-harmonic moduli too.
    pub fourier_moduli: bool,
}

impl Default for PlotState {
    fn default() -> Self {
        Self {
            loop_normalised_strain: true,
            loop_normalised_stress: true,
            series: Series::StressOverPressure,
            fourier_moduli: false,
        }
    }
}

const LOOP: Color32 = Color32::from_rgb(200, 40, 40);
const STORAGE: Color32 = Color32::from_rgb(30, 90, 200);
const LOSS: Color32 = Color32::from_rgb(220, 110, 20);
const MARKER: Color32 = Color32::DARK_GREEN;

/// Grid lines at 1, 2 and 5 × 10^k. egui_plot's default (powers of ten)
/// labels a 160 px plot spanning ±0.4 at 0 only: steps of 0.1 are closer than
/// its 20 px label spacing and the next, 1, has one mark in range.
fn y_grid(input: GridInput) -> Vec<GridMark> {
    grid(input.bounds, input.base_step_size, Y_LABEL_PX, 0.0)
}

/// [`y_grid`] for x, whose labels egui_plot draws from 60 px apart.
fn x_grid(input: GridInput) -> Vec<GridMark> {
    grid(input.bounds, input.base_step_size, X_LABEL_PX, 0.0)
}

/// [`x_grid`] with whole-number steps, for counts (cycles).
fn whole_x_grid(input: GridInput) -> Vec<GridMark> {
    grid(input.bounds, input.base_step_size, X_LABEL_PX, 1.0)
}

/// Spacing of the labelled grid level: a little above where egui_plot
/// starts labelling (20 px on y, 60 px on x).
const Y_LABEL_PX: f64 = 25.0;
const X_LABEL_PX: f64 = 70.0;

/// The smallest 1, 2 or 5 × 10^k at least `x`, and its mantissa (1, 2 or 5).
fn nice_at_least(x: f64) -> (f64, f64) {
    let decade = 10f64.powf(x.log10().floor());
    [1.0, 2.0, 5.0]
        .into_iter()
        .find(|&m| m * decade >= x * (1.0 - 1e-9))
        .map_or((10.0 * decade, 1.0), |m| (m * decade, m))
}

/// Three nested levels around the labelled one, the smallest 1-2-5 step at
/// least `label_px` apart. `min_step` is egui_plot's step for 8 px; no step
/// is below `floor`. Nested, so that no labelled mark falls between others
/// (0.05 among 0.04 and 0.06).
fn grid((lo, hi): (f64, f64), min_step: f64, label_px: f64, floor: f64) -> Vec<GridMark> {
    if !(min_step > 0.0 && min_step.is_finite() && lo < hi) {
        return Vec::new();
    }
    let (label, mantissa) = nice_at_least((min_step * label_px / 8.0).max(floor));
    let fine = label / if mantissa == 5.0 { 5.0 } else { 2.0 };
    let finest = if fine >= min_step.max(floor) * (1.0 - 1e-9) {
        fine
    } else {
        label
    };
    let levels = [10.0 * label, label, finest];
    let mut marks: Vec<GridMark> = Vec::new();
    // Coarsest first: a value on several levels keeps the largest step, which
    // decides its line's weight and whether it gets a label.
    for (i, &step) in levels.iter().enumerate() {
        let (k0, k1) = ((lo / step).ceil() as i64, (hi / step).floor() as i64);
        if k1 - k0 > 1000 || (i > 0 && step == levels[i - 1]) {
            continue;
        }
        for k in k0..=k1 {
            let value = k as f64 * step;
            let on_coarser = levels[..i].iter().any(|&c| {
                let q = value / c;
                (q - q.round()).abs() < 1e-6
            });
            if !on_coarser {
                marks.push(GridMark {
                    value,
                    step_size: step,
                });
            }
        }
    }
    marks.sort_by(|a, b| a.value.total_cmp(&b.value));
    marks
}

/// Tick labels with the step's decimals, or in scientific notation once
/// that would take more than three (moduli of order 1e-3 read "0.002" at
/// best, "0" at worst).
fn tick_label(mark: GridMark, _range: &RangeInclusive<f64>) -> String {
    let decimals = (-mark.step_size.log10().floor()).max(0.0) as usize;
    if mark.value == 0.0 {
        "0".into()
    } else if decimals <= 3 {
        format!("{:.*}", decimals, mark.value)
    } else {
        let exp = mark.step_size.log10().floor();
        let digits = (mark.value.abs().log10().floor() - exp).max(0.0) as usize;
        format!("{:.*e}", digits, mark.value)
    }
}

/// A plot with this panel's axes: 1-2-5 grid, readable tick labels, no
/// scroll zoom (the panel scrolls), no background (the panel shows through;
/// a software rasteriser fills each pixel once).
fn plot(id: &str, height: f32) -> Plot<'static> {
    Plot::new(id)
        .height(height)
        .x_grid_spacer(x_grid)
        .y_grid_spacer(y_grid)
        .x_axis_formatter(tick_label)
        .y_axis_formatter(tick_label)
        .allow_scroll(false)
        .show_background(false)
}

/// How an entry of a plot's key is drawn: as in the plot.
#[derive(Clone, Copy)]
enum Glyph {
    Line,
    VLine,
    Disk,
    Ring,
    Diamond,
}

/// One entry of a key drawn above a plot: its glyph painted in the plot's
/// colour (the default font has no ● or ◆), then what it stands for. A key
/// outside the plot never covers the newest points (egui_plot's legend sits
/// over the latest cycles).
fn key(ui: &mut egui::Ui, glyph: Glyph, color: Color32, what: &str) {
    let (rect, _) = ui.allocate_exact_size(egui::vec2(14.0, 12.0), egui::Sense::hover());
    let c = rect.center();
    let p = ui.painter();
    let stroke = egui::Stroke::new(2.0, color);
    match glyph {
        Glyph::Line => p.line_segment([c - egui::vec2(6.0, 0.0), c + egui::vec2(6.0, 0.0)], stroke),
        Glyph::VLine => {
            p.line_segment([c - egui::vec2(0.0, 6.0), c + egui::vec2(0.0, 6.0)], stroke)
        }
        Glyph::Disk => p.circle_filled(c, 3.5, color),
        Glyph::Ring => p.circle_stroke(c, 3.5, egui::Stroke::new(1.0, color)),
        Glyph::Diamond => p.add(egui::Shape::convex_polygon(
            vec![
                c + egui::vec2(0.0, -4.5),
                c + egui::vec2(4.5, 0.0),
                c + egui::vec2(0.0, 4.5),
                c + egui::vec2(-4.5, 0.0),
            ],
            color,
            egui::Stroke::NONE,
        )),
    };
    ui.label(RichText::new(what).small());
}

/// σ̃ = σ − cycle mean: the completed cycle's own mean, else the last one's.
fn cycle_mean(h: &History, cycle: u32) -> f64 {
    let mut last = None;
    for c in h.cycles.iter().rev() {
        if c.cycle == u64::from(cycle) {
            return c.moduli.mean_stress;
        }
        if last.is_none() {
            last = Some(c.moduli.mean_stress);
        }
    }
    last.unwrap_or_else(|| {
        // No cycle yet: the mean of what there is.
        let n = h.samples.len().max(1) as f64;
        h.samples.iter().map(|s| s.stress_xy).sum::<f64>() / n
    })
}

/// The Lissajous loop: σ̃ against γ (or γ/γ0), the current cycle bold.
pub fn lissajous(ui: &mut egui::Ui, h: &History, st: &PlotState, height: f32) {
    let ranges = h.loop_ranges();
    let n = ranges.len();
    let x_label = if st.loop_normalised_strain {
        "γ/γ0"
    } else {
        "γ"
    };
    let y_label = if st.loop_normalised_stress {
        "(σ - mean)/P"
    } else {
        "σ - mean"
    };
    plot("lissajous", height)
        .x_axis_label(x_label)
        .y_axis_label(y_label)
        .show(ui, |p| {
            for (k, r) in ranges.into_iter().enumerate() {
                let Some(first) = h.samples.get(r.start) else {
                    continue;
                };
                let mean = cycle_mean(h, first.cycle);
                let pts: PlotPoints = r
                    .map(|i| {
                        let s = &h.samples[i];
                        let g0 = h.sample_gamma0[i];
                        let x = if st.loop_normalised_strain {
                            s.strain / g0
                        } else {
                            s.strain
                        };
                        let y = (s.stress_xy - mean)
                            / if st.loop_normalised_stress {
                                h.sample_pressure[i]
                            } else {
                                1.0
                            };
                        [x, y]
                    })
                    .collect();
                let age = (n - 1 - k) as f32;
                let alpha = (255.0 * 0.75f32.powf(age) * if age > 0.0 { 0.6 } else { 1.0 }) as u8;
                let color = Color32::from_rgba_unmultiplied(LOOP.r(), LOOP.g(), LOOP.b(), alpha);
                let name = format!("cycle {}", first.cycle + 1);
                p.line(
                    Line::new(name, pts)
                        .color(color)
                        .width(if age == 0.0 { 2.0 } else { 1.2 }),
                );
            }
        });
}

/// The chosen series against t, with the control changes as vertical lines.
pub fn time_series(ui: &mut egui::Ui, h: &History, st: &PlotState, height: f32) {
    let t0 = h.samples.front().map_or(f64::NEG_INFINITY, |s| s.time);
    let target = st.series == Series::WallPressure && !h.samples.is_empty();
    let markers = h.markers.iter().any(|(t, _)| *t >= t0);
    if target || markers {
        ui.horizontal_wrapped(|ui| {
            key(ui, Glyph::Line, STORAGE, st.series.label());
            if target {
                key(ui, Glyph::Line, Color32::GRAY, "target P");
            }
            if markers {
                key(
                    ui,
                    Glyph::VLine,
                    MARKER,
                    "control changed (hover for which)",
                );
            }
        });
    }
    plot("series", height)
        .x_axis_label("t")
        .y_axis_label(st.series.label())
        .show(ui, |p| {
            // At most ~2000 points: egui_plot tessellates every point of
            // every frame.
            let stride = h.samples.len().div_ceil(2000).max(1);
            let pts: PlotPoints = h
                .samples
                .iter()
                .zip(&h.sample_pressure)
                .step_by(stride)
                .map(|(s, &pr)| [s.time, st.series.value(s, pr)])
                .collect();
            p.line(Line::new(st.series.label(), pts).color(STORAGE));
            if target {
                let target: PlotPoints = h
                    .samples
                    .iter()
                    .zip(&h.sample_pressure)
                    .map(|(s, &pr)| [s.time, pr])
                    .collect();
                p.line(Line::new("target P", target).color(Color32::GRAY));
            }
            for (t, label) in &h.markers {
                if *t >= t0 {
                    p.vline(VLine::new(label.clone(), *t).color(MARKER));
                }
            }
        });
}

/// G' and G'' per completed cycle (hollow markers: a control changed during
/// the cycle).
pub fn moduli(ui: &mut egui::Ui, h: &History, st: &PlotState, height: f32) {
    ui.horizontal_wrapped(|ui| {
        key(ui, Glyph::Disk, STORAGE, "G'");
        key(ui, Glyph::Disk, LOSS, "G''");
        if st.fourier_moduli {
            key(ui, Glyph::Diamond, STORAGE, "G'_1");
            key(ui, Glyph::Diamond, LOSS, "G''_1");
        }
        if h.cycles.iter().any(|c| c.disturbed) {
            key(
                ui,
                Glyph::Ring,
                Color32::GRAY,
                "control changed in the cycle",
            );
        }
    });
    plot("moduli", height)
        .x_grid_spacer(whole_x_grid)
        .x_axis_label("cycle")
        .y_axis_label("modulus / k_n")
        .show(ui, |p| {
            let series =
                |f: &dyn Fn(&crate::stream::LiveCycle) -> f64, disturbed: bool| -> PlotPoints {
                    h.cycles
                        .iter()
                        .filter(|c| c.disturbed == disturbed)
                        .map(|c| [(c.cycle + 1) as f64, f(c)])
                        .collect()
                };
            for (name, color, f) in [
                (
                    "G'",
                    STORAGE,
                    (|c: &crate::stream::LiveCycle| c.moduli.storage) as fn(&_) -> f64,
                ),
                ("G''", LOSS, |c| c.moduli.loss),
            ] {
                p.points(
                    Points::new(name, series(&f, false))
                        .color(color)
                        .radius(3.0)
                        .filled(true),
                );
                p.points(
                    Points::new(name, series(&f, true))
                        .color(color)
                        .radius(3.0)
                        .filled(false),
                );
            }
            if st.fourier_moduli {
                p.points(
                    Points::new("G'_1", series(&|c| c.moduli.storage_fourier, false))
                        .color(STORAGE)
                        .shape(MarkerShape::Diamond)
                        .filled(true)
                        .radius(3.5),
                );
                p.points(
                    Points::new("G''_1", series(&|c| c.moduli.loss_fourier, false))
                        .color(LOSS)
                        .shape(MarkerShape::Diamond)
                        .filled(true)
                        .radius(3.5),
                );
            }
        });
}

/// A live sweep's curve: the mean G′ and G″ of each finished step against
/// its γ0 (or f), both axes log10.
pub fn sweep(ui: &mut egui::Ui, h: &History, height: f32) {
    ui.horizontal_wrapped(|ui| {
        key(ui, Glyph::Disk, STORAGE, "G'");
        key(ui, Glyph::Disk, LOSS, "G''");
        if let Some((step, steps, _, value)) = h.sweep_step {
            ui.label(format!("step {}/{steps} at {value:.3e}", step + 1));
        }
    });
    let x_label = match h.sweep_step.map(|s| s.2) {
        Some(SweptQuantity::Frequency) => "log10 f",
        _ => "log10 γ0",
    };
    plot("sweep", height)
        .x_axis_label(x_label)
        .y_axis_label("log10 modulus / k_n")
        .show(ui, |p| {
            let curve = |f: &dyn Fn(&SweepPoint) -> f64| -> Vec<[f64; 2]> {
                h.sweep_points
                    .iter()
                    .filter(|s| s.value > 0.0 && f(s) > 0.0)
                    .map(|s| [s.value.log10(), f(s).log10()])
                    .collect()
            };
            for (name, color, pts) in [
                ("G'", STORAGE, curve(&|s| s.storage)),
                ("G''", LOSS, curve(&|s| s.loss)),
            ] {
                p.line(Line::new(name, PlotPoints::from(pts.clone())).color(color));
                p.points(
                    Points::new(name, PlotPoints::from(pts))
                        .color(color)
                        .radius(3.0)
                        .filled(true),
                );
            }
        });
}

/// ζ_N(θ) as a closed polar curve, with the isotropic 1/2π for reference.
pub fn fabric(ui: &mut egui::Ui, zeta_n: &[f64], height: f32) {
    ui.horizontal_wrapped(|ui| {
        key(ui, Glyph::Line, LOOP, "ζ_N(θ) = ρ F_N / <F_N>");
        key(ui, Glyph::Line, Color32::GRAY, "isotropic 1/2π");
    });
    Plot::new("fabric")
        .height(height)
        .data_aspect(1.0)
        .allow_scroll(false)
        .show_axes(false)
        .show(ui, |p| {
            if zeta_n.is_empty() {
                return;
            }
            let n = zeta_n.len();
            let polar = |r: &dyn Fn(usize) -> f64| -> PlotPoints {
                (0..=n)
                    .map(|k| {
                        let th = std::f64::consts::TAU * (k as f64 + 0.5) / n as f64;
                        let v = r(k % n);
                        [v * th.cos(), v * th.sin()]
                    })
                    .collect()
            };
            let iso = 1.0 / std::f64::consts::TAU;
            p.line(Line::new("isotropic", polar(&|_| iso)).color(Color32::GRAY));
            p.line(
                Line::new("ζ_N(θ)", polar(&|k| zeta_n[k]))
                    .color(LOOP)
                    .width(2.0),
            );
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 160 px plot spanning ±0.4 (a σ/P loop) gets its ticks labelled at
    /// every 0.1; powers of ten alone label only 0.
    #[test]
    fn a_small_plot_gets_several_labelled_ticks() {
        let px_per_unit = 160.0 / 0.8;
        let marks = grid((-0.4, 0.4), 8.0 / px_per_unit, Y_LABEL_PX, 0.0);
        let labelled: Vec<f64> = marks
            .iter()
            .filter(|m| m.step_size * px_per_unit > 20.0)
            .map(|m| m.value)
            .collect();
        assert!(labelled.len() >= 5, "{labelled:?}");
        // Nested levels: every mark of a level is a mark of the finest.
        let finest = marks.iter().map(|m| m.step_size).fold(f64::MAX, f64::min);
        for m in &marks {
            let k = m.value / finest;
            assert!((k - k.round()).abs() < 1e-6, "{m:?} off the finest grid");
        }
        assert!(
            marks.windows(2).all(|w| w[0].value < w[1].value),
            "a value twice"
        );
        // Cycles: whole steps however far one zooms in.
        let cycles = grid((0.5, 2.5), 0.01, X_LABEL_PX, 1.0);
        assert!(
            cycles
                .iter()
                .all(|m| m.value.fract() == 0.0 && m.step_size >= 1.0)
        );
        assert_eq!(cycles.len(), 2, "{cycles:?}");
        // A 330 px wide loop spanning γ/γ0 in [-1.1, 1.1] (150 px a unit):
        // x labels need 60 px, so every 0.5.
        let x: Vec<f64> = grid((-1.1, 1.1), 8.0 / 150.0, X_LABEL_PX, 0.0)
            .iter()
            .filter(|m| m.step_size * 150.0 > 60.0)
            .map(|m| m.value)
            .collect();
        assert_eq!(x, [-1.0, -0.5, 0.0, 0.5, 1.0]);
    }

    #[test]
    fn tick_labels_keep_small_moduli_readable() {
        let label = |value, step_size| tick_label(GridMark { value, step_size }, &(0.0..=1.0));
        assert_eq!(label(0.15, 0.05), "0.15");
        assert_eq!(label(0.002, 0.001), "0.002");
        assert_eq!(label(0.0006, 0.0002), "6e-4");
        assert_eq!(label(0.0012, 0.0002), "1.2e-3");
        assert_eq!(label(0.0, 0.0002), "0");
        assert_eq!(label(1500.0, 500.0), "1500");
    }
}
