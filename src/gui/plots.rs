//! The plots (egui_plot): the Lissajous loop building up live with earlier
//! cycles fading, a chosen time series with the control changes marked,
//! G' and G'' per completed cycle, and ζ_N(θ) as a polar curve.

use eframe::egui::{self, Color32};
use egui_plot::{Legend, Line, MarkerShape, Plot, PlotPoints, Points, VLine};

use super::history::History;
use crate::protocol::rheometer::Sample;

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
    Plot::new("lissajous")
        .height(height)
        .x_axis_label(x_label)
        .y_axis_label(y_label)
        .allow_scroll(false)
        // The panel shows through; a software rasteriser fills each pixel once.
        .show_background(false)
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
    Plot::new("series")
        .height(height)
        .x_axis_label("t")
        .y_axis_label(st.series.label())
        .allow_scroll(false)
        .show_background(false)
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
            if st.series == Series::WallPressure && !h.samples.is_empty() {
                let target: PlotPoints = h
                    .samples
                    .iter()
                    .zip(&h.sample_pressure)
                    .map(|(s, &pr)| [s.time, pr])
                    .collect();
                p.line(Line::new("target P", target).color(Color32::GRAY));
            }
            let t0 = h.samples.front().map_or(f64::NEG_INFINITY, |s| s.time);
            for (t, label) in &h.markers {
                if *t >= t0 {
                    p.vline(VLine::new(label.clone(), *t).color(Color32::DARK_GREEN));
                }
            }
        });
}

/// G' and G'' per completed cycle (hollow markers: a control changed during
/// the cycle).
pub fn moduli(ui: &mut egui::Ui, h: &History, st: &PlotState, height: f32) {
    Plot::new("moduli")
        .height(height)
        .legend(Legend::default())
        .x_axis_label("cycle")
        .y_axis_label("modulus")
        .allow_scroll(false)
        .show_background(false)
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
                    Points::new("G'₁", series(&|c| c.moduli.storage_fourier, false))
                        .color(STORAGE)
                        .shape(MarkerShape::Diamond)
                        .radius(3.0),
                );
                p.points(
                    Points::new("G''₁", series(&|c| c.moduli.loss_fourier, false))
                        .color(LOSS)
                        .shape(MarkerShape::Diamond)
                        .radius(3.0),
                );
            }
        });
}

/// ζ_N(θ) as a closed polar curve, with the isotropic 1/2π for reference.
pub fn fabric(ui: &mut egui::Ui, zeta_n: &[f64], height: f32) {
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
