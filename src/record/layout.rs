//! Entity paths, colours and the default blueprint of granrheo recordings
//! (documented in docs/outputs.md).

use rerun::blueprint::{
    Blueprint, Horizontal, Spatial2DView, Tabs, TextDocumentView, TimePanel, TimeSeriesView,
    Vertical,
};

/// Grains (Points2D: positions per frame, radii and size classes static;
/// per-frame `angle` and `omega` components alongside).
pub const GRAINS: &str = "packing/grains";
/// Wall disks (Points2D per frame).
pub const WALLS: &str = "packing/walls";
/// Force chains (LineStrips2D per frame, radius ∝ |f_n|, class 3 = sliding),
/// with per-strip `normal_force` (|f_n|), `tangential_force` (signed f_t),
/// `i`, `j` (grain instances; j ≥ N is wall disk j − N) and `sliding`.
pub const CHAINS: &str = "packing/chains";
/// The periodic box's x edges (LineStrips2D per frame).
pub const BOX: &str = "packing/box";
/// Scalars, one entity each, under this prefix.
pub const SERIES: &str = "series";
/// Moduli per cycle, one entity each, under this prefix.
pub const MODULI: &str = "moduli";
/// One Lissajous loop per cycle, (γ/γ0, σ̃/max|σ̃|): `lissajous/cycle_0007`
/// (numbered from 0, as in the CSV files).
pub const LISSAJOUS: &str = "lissajous";
/// ζ_N(θ) polar curves: `fabric/phase_0.25` (measured) or `fabric/now`.
pub const FABRIC: &str = "fabric";
/// The run parameters as a Markdown table.
pub const PARAMETERS: &str = "run/parameters";

/// Annotation class ids on `packing`.
pub mod class {
    /// Small grain.
    pub const SMALL: u16 = 0;
    /// Large grain.
    pub const LARGE: u16 = 1;
    /// A force chain segment.
    pub const CHAIN: u16 = 2;
    /// A sliding contact.
    pub const SLIDING: u16 = 3;
    /// A wall disk.
    pub const WALL: u16 = 4;
    /// A rattler.
    pub const RATTLER: u16 = 5;
}

/// The scalar entities (path under [`SERIES`], series name).
pub const SCALARS: [(&str, &str); 14] = [
    ("sigma_xy", "σ_xy"),
    ("sigma_xx", "σ_xx"),
    ("sigma_yy", "σ_yy"),
    ("coupled_stress", "R"),
    ("strain", "γ"),
    ("height", "L_y"),
    ("packing_fraction", "φ"),
    ("coordination", "z"),
    ("non_rattlers", "non-rattlers"),
    ("sliding_fraction", "sliding fraction"),
    ("wall_pressure/bottom", "P_wall bottom"),
    ("wall_pressure/top", "P_wall top"),
    ("energy/kinetic", "E_kin"),
    ("energy/elastic", "E_el"),
];

/// A time-series view of the given entities (paths under `/`).
fn series(name: &str, paths: &[&str]) -> TimeSeriesView {
    TimeSeriesView::new(name).with_contents(paths.iter().map(|p| format!("+ /{p}")))
}

/// The layout: the packing and the run's parameters left; the loop, every
/// series, the moduli, the fabric and the controls right, grouped in tabs
/// of quantities that share a scale. Every logged entity is in a view.
pub fn blueprint() -> Blueprint {
    Blueprint::new(
        Horizontal::new([
            Vertical::new([
                Spatial2DView::new("Packing").with_origin("/packing").into(),
                TextDocumentView::new("Parameters")
                    .with_origin(format!("/{PARAMETERS}"))
                    .into(),
            ])
            .with_row_shares([4.0, 1.0])
            .into(),
            Vertical::new([
                Spatial2DView::new("Lissajous loops (γ/γ0, σ̃/max|σ̃|)")
                    .with_origin(format!("/{LISSAJOUS}"))
                    .into(),
                Tabs::new([
                    series("σ_xy, σ̃", &["series/sigma_xy", "series/sigma_tilde"]).into(),
                    series(
                        "σ_xx, σ_yy, R, P_wall",
                        &[
                            "series/sigma_xx",
                            "series/sigma_yy",
                            "series/coupled_stress",
                            "series/wall_pressure/**",
                        ],
                    )
                    .into(),
                    series("γ", &["series/strain"]).into(),
                    series("L_y", &["series/height"]).into(),
                    series("φ", &["series/packing_fraction"]).into(),
                    series("z", &["series/coordination"]).into(),
                    series("non-rattlers", &["series/non_rattlers"]).into(),
                    series("sliding fraction", &["series/sliding_fraction"]).into(),
                    series("energies", &["series/energy/**"]).into(),
                ])
                .into(),
                Tabs::new([
                    series(
                        "G′, G″ per cycle",
                        &[
                            "moduli/storage",
                            "moduli/loss",
                            "moduli/storage_fourier",
                            "moduli/loss_fourier",
                        ],
                    )
                    .into(),
                    series("I3/I1 per cycle", &["moduli/i3_over_i1"]).into(),
                    Spatial2DView::new("Fabric ζ_N(θ)")
                        .with_origin(format!("/{FABRIC}"))
                        .into(),
                    series("P̂ (control)", &["controls/pressure"]).into(),
                    series("γ0 (control)", &["controls/strain_amplitude"]).into(),
                    series("f (control)", &["controls/frequency"]).into(),
                    series("μ (control)", &["controls/friction_coeff"]).into(),
                ])
                .into(),
            ])
            .into(),
        ])
        .with_column_shares([2.0, 1.0]),
    )
    .with_time_panel(TimePanel::new().with_timeline("sim_time"))
}
